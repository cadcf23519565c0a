// The flexible machine's trial controller as a node (see trial_controller_ros.hpp).
#include "poi_motion_ros/node_main.hpp"
#include "poi_motion_ros/trial_controller_ros.hpp"

int main(int argc, char** argv) {
  return poi_motion_ros::run_node<poi_motion_ros::TrialControllerRos>(argc, argv, "trial_controller");
}
