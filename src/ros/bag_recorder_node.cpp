// The bag recorder as a node: a shell around BagRecorderRos (see its header).
#include "poi_motion_ros/node_main.hpp"
#include "poi_motion_ros/bag_recorder_ros.hpp"

int main(int argc, char** argv) {
  return poi_motion_ros::run_node<poi_motion_ros::BagRecorderRos>(argc, argv, "recorder");
}
