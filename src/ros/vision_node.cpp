// Vision node: the die localiser on camera frames (see vision_ros.hpp).
#include <exception>

#include "poi_motion_ros/vision_ros.hpp"

int main(int argc, char** argv) {
  ros::init(argc, argv, "vision");
  ros::NodeHandle nh, pnh("~");
  try {
    poi_motion_ros::VisionRos vision(nh, pnh);
    ros::spin();
  } catch (const std::exception& e) {
    ROS_FATAL("%s", e.what());
    return 1;
  }
  return 0;
}
