// The table simulator as a node: a shell around TableSimRos (see its header).
#include <ros/ros.h>

#include "poi_motion/validation.hpp"
#include "poi_motion_ros/table_sim_ros.hpp"

int main(int argc, char** argv) {
  ros::init(argc, argv, "table_sim");
  ros::NodeHandle nh, pnh("~");
  try {
    poi_motion_ros::TableSimRos sim(nh, pnh);
    ros::spin();
    return sim.failed() ? 1 : 0;
  } catch (const poi_motion::ConfigError&) {
    return 1;  // already reported with ROS_FATAL by the constructor
  } catch (const std::exception& e) {
    ROS_FATAL("table_sim: %s", e.what());
    return 1;
  }
}
