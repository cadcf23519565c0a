// The one way poi_motion components write /diagnostics key/values: integers
// as they are, reals with six significant digits, booleans as true/false;
// keys name their unit in brackets ("latency p99 [ms]").
#pragma once

#include <diagnostic_msgs/KeyValue.h>
#include <ros/time.h>

#include <cstdio>
#include <string>
#include <type_traits>

namespace poi_motion_ros {

//! A real as diagnostics print it: "%.6g" ("nan", "inf" for non-finite values).
inline std::string diag_number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

inline diagnostic_msgs::KeyValue diag_kv(const std::string& key, const std::string& value) {
  diagnostic_msgs::KeyValue k;
  k.key = key;
  k.value = value;
  return k;
}
inline diagnostic_msgs::KeyValue diag_kv(const std::string& key, const char* value) {
  return diag_kv(key, std::string(value));
}
inline diagnostic_msgs::KeyValue diag_kv(const std::string& key, double value) {
  return diag_kv(key, diag_number(value));
}
inline diagnostic_msgs::KeyValue diag_kv(const std::string& key, bool value) {
  return diag_kv(key, std::string(value ? "true" : "false"));
}
template <class T, std::enable_if_t<std::is_integral_v<T> && !std::is_same_v<T, bool>, int> = 0>
diagnostic_msgs::KeyValue diag_kv(const std::string& key, T value) {
  return diag_kv(key, std::to_string(value));
}

//! Wall-time log throttle: true (and restarts) when every_s have passed since
//! *last.  The simulators log with it: ROS_*_THROTTLE runs on the simulated
//! clock, which stands still while they wait.
inline bool due(ros::WallTime* last, double every_s = 2.0) {
  const ros::WallTime now = ros::WallTime::now();
  if ((now - *last).toSec() < every_s) return false;
  *last = now;
  return true;
}

}  // namespace poi_motion_ros
