// Controller node: estimator, PID and ILC at h_encoder (see controller_ros.hpp).
#include "poi_motion_ros/node_main.hpp"
#include "poi_motion_ros/controller_ros.hpp"

int main(int argc, char** argv) {
  return poi_motion_ros::run_node<poi_motion_ros::ControllerRos>(argc, argv, "controller");
}
