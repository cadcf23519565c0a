// Controller node: estimator, PID and ILC at h_encoder (see controller_ros.hpp).
#include <exception>

#include "poi_motion_ros/controller_ros.hpp"

int main(int argc, char** argv) {
  ros::init(argc, argv, "controller");
  ros::NodeHandle nh, pnh("~");
  try {
    poi_motion_ros::ControllerRos controller(nh, pnh);
    ros::spin();
  } catch (const std::exception& e) {
    ROS_FATAL("%s", e.what());
    return 1;
  }
  return 0;
}
