// The flexible machine's simulator as a node (see wirebonder_sim_ros.hpp).
#include "poi_motion_ros/node_main.hpp"
#include "poi_motion_ros/wirebonder_sim_ros.hpp"

int main(int argc, char** argv) {
  return poi_motion_ros::run_node<poi_motion_ros::WirebonderSimRos>(argc, argv, "wirebonder_sim");
}
