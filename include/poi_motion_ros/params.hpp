// Parameters of every poi_motion node: one scenario file (the same YAML the
// single-process runner reads) and a few overrides, validated on start.
#pragma once

#include <ros/ros.h>

#include <string>

#include "poi_motion/experiment/scenario.hpp"

namespace poi_motion_ros {

//! Reads ~scenario_file (required) and the optional overrides ~machine
//! (synthetic|full), ~seed, ~h_vision_ms, ~fusion and ~bias (empty = the
//! file's value) from the private node handle and loads the scenario; the
//! overrides go through the file parser, so they are checked the same way.
//! Throws poi_motion::ConfigError (or std::runtime_error) whose message names
//! the parameter or the file key, the value and the accepted range.
poi_motion::Scenario load_scenario_from_params(const ros::NodeHandle& pnh, std::uint64_t* seed_out = nullptr);

}  // namespace poi_motion_ros
