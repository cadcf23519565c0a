// The body of a node's main(): a shell around one wrapper class.
#pragma once

#include <ros/ros.h>

#include <exception>

namespace poi_motion_ros {

//! ros::init, builds Wrapper(nh, pnh) and spins; 1 on a construction error
//! (the wrapper has reported it with ROS_FATAL, naming the parameter).
//! `done` (optional) is asked after construction: true skips the spin.
template <class Wrapper, class Done>
int run_node(int argc, char** argv, const char* name, Done done) {
  ros::init(argc, argv, name);
  ros::NodeHandle nh, pnh("~");
  try {
    Wrapper w(nh, pnh);
    if (!done(w)) ros::spin();
  } catch (const std::exception& e) {
    ROS_FATAL("%s: %s", name, e.what());
    return 1;
  }
  return 0;
}

template <class Wrapper>
int run_node(int argc, char** argv, const char* name) {
  return run_node<Wrapper>(argc, argv, name, [](const Wrapper&) { return false; });
}

}  // namespace poi_motion_ros
