// The offline RBF-ILC node (see rbf_ilc_ros.hpp).  With ~bag it processes the
// recorded trials and exits.
#include "poi_motion_ros/node_main.hpp"
#include "poi_motion_ros/rbf_ilc_ros.hpp"

int main(int argc, char** argv) {
  return poi_motion_ros::run_node<poi_motion_ros::RbfIlcRos>(
      argc, argv, "rbf_ilc", [](const poi_motion_ros::RbfIlcRos& w) { return w.from_bag(); });
}
