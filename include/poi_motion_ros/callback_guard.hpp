// The rule at every ROS callback: no exception leaves it.  guard_callback runs
// the body; an exception is caught, counted (*errors, for /diagnostics) and
// logged once a second with the node and the callback, and the node goes on
// (a throwing callback would end a node, and in a nodelet manager every
// nodelet with it).
#pragma once

#include <ros/console.h>

#include <atomic>
#include <cstdint>
#include <exception>

namespace poi_motion_ros {

template <class F>
bool guard_callback(const char* node, const char* callback, std::atomic<std::uint64_t>* errors, F&& body) {
  try {
    body();
    return true;
  } catch (const std::exception& e) {
    const std::uint64_t n = ++*errors;
    ROS_ERROR_THROTTLE(1.0, "%s: %s: %s (refused; %llu callback errors so far)", node, callback, e.what(),
                       static_cast<unsigned long long>(n));
  } catch (...) {
    const std::uint64_t n = ++*errors;
    ROS_ERROR_THROTTLE(1.0, "%s: %s: an unknown exception (refused; %llu callback errors so far)", node, callback,
                       static_cast<unsigned long long>(n));
  }
  return false;
}

}  // namespace poi_motion_ros
