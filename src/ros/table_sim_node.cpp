// The table simulator as a node: a shell around TableSimRos (see its header).
// Exit status 1 also when the run failed (no controller came).
#include "poi_motion_ros/node_main.hpp"
#include "poi_motion_ros/table_sim_ros.hpp"

int main(int argc, char** argv) {
  return poi_motion_ros::run_node<poi_motion_ros::TableSimRos>(
      argc, argv, "table_sim", [](const poi_motion_ros::TableSimRos&) { return false; },
      [](const poi_motion_ros::TableSimRos& sim) { return sim.failed() ? 1 : 0; });
}
