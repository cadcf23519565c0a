// Parameters of every poi_motion node: one scenario file (the same YAML the
// single-process runner reads) and a few overrides, validated on start.
#pragma once

#include <ros/ros.h>

#include <string>
#include <vector>

#include "poi_motion/experiment/scenario.hpp"
#include "poi_motion/validation.hpp"

namespace poi_motion_ros {

//! Reads ~scenario_file (required) and the optional overrides ~machine
//! (synthetic|full), ~seed, ~h_vision_ms, ~fusion and ~bias (empty = the
//! file's value) from the private node handle and loads the scenario; the
//! overrides go through the file parser, so they are checked the same way.
//! Throws poi_motion::ConfigError (or std::runtime_error) whose message names
//! the parameter or the file key, the value and the accepted range.
poi_motion::Scenario load_scenario_from_params(const ros::NodeHandle& pnh, std::uint64_t* seed_out = nullptr);

//! An optional private parameter of type T (fallback when absent); present
//! with the wrong type throws poi_motion::ConfigError "<name>: must be <type>".
template <class T>
T optional_param(const ros::NodeHandle& pnh, const std::string& name, const T& fallback, const char* type) {
  if (!pnh.hasParam(name)) return fallback;
  T v{};
  if (!pnh.getParam(name, v)) throw poi_motion::ConfigError(pnh.resolveName(name) + ": must be " + type);
  return v;
}

//! The same for a number, then checked to lie in [lo, hi]: "<name> = <value>:
//! must lie in [lo, hi]".
template <class T>
T optional_param(const ros::NodeHandle& pnh, const std::string& name, const T& fallback, const char* type, double lo,
                 double hi) {
  const T v = optional_param<T>(pnh, name, fallback, type);
  poi_motion::require_in_range(pnh.resolveName(name), static_cast<double>(v), lo, hi);
  return v;
}

//! The one way every poi_motion component reads its parameters: the two
//! above and this.  A required string parameter; throws
//! poi_motion::ConfigError naming it.
std::string required_string_param(const ros::NodeHandle& pnh, const std::string& name, const char* what);

//! A list of topic names, given as a list or as one space-separated string
//! (what roslaunch passes most easily); throws poi_motion::ConfigError when
//! required and absent or empty, or of another type.
std::vector<std::string> topic_list_param(const ros::NodeHandle& pnh, const std::string& key, bool required,
                                          const std::vector<std::string>& fallback);

}  // namespace poi_motion_ros
