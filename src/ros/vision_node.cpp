// Vision node: the die localiser on camera frames (see vision_ros.hpp).
#include "poi_motion_ros/node_main.hpp"
#include "poi_motion_ros/vision_ros.hpp"

int main(int argc, char** argv) {
  return poi_motion_ros::run_node<poi_motion_ros::VisionRos>(argc, argv, "vision");
}
