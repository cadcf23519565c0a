// The bag recorder as a node: a shell around BagRecorderRos (see its header).
#include <exception>

#include "poi_motion_ros/bag_recorder_ros.hpp"

int main(int argc, char** argv) {
  ros::init(argc, argv, "recorder");
  ros::NodeHandle nh, pnh("~");
  try {
    poi_motion_ros::BagRecorderRos recorder(nh, pnh);
    ros::spin();
  } catch (const std::exception& e) {
    ROS_FATAL("recorder: %s", e.what());
    return 1;
  }
  return 0;
}
