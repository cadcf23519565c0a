// The body of a node's main(): a shell around one wrapper class.
#pragma once

#include <ros/ros.h>

#include <exception>

namespace poi_motion_ros {

// The rule for errors, the same for every component: the wrapper throws (a
// poi_motion::ConfigError naming the parameter, the value and the range) and
// does not log; this shell, or the nodelet shell (nodelets.cpp), logs it
// once with ROS_FATAL and fails: exit status 1 here, a failed load there.

//! ros::init, builds Wrapper(nh, pnh) and spins.  `done` is asked after
//! construction (true skips the spin); `status` gives the exit status after
//! the spin (0 = the run did what it should).  1 on a construction error.
template <class Wrapper, class Done, class Status>
int run_node(int argc, char** argv, const char* name, Done done, Status status) {
  ros::init(argc, argv, name);
  ros::NodeHandle nh, pnh("~");
  try {
    Wrapper w(nh, pnh);
    if (!done(w)) ros::spin();
    return status(w);
  } catch (const std::exception& e) {
    ROS_FATAL("%s: %s", name, e.what());
    return 1;
  }
}

template <class Wrapper, class Done>
int run_node(int argc, char** argv, const char* name, Done done) {
  return run_node<Wrapper>(argc, argv, name, done, [](const Wrapper&) { return 0; });
}

template <class Wrapper>
int run_node(int argc, char** argv, const char* name) {
  return run_node<Wrapper>(argc, argv, name, [](const Wrapper&) { return false; });
}

}  // namespace poi_motion_ros
