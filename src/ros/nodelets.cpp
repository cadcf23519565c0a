// The components as nodelets: each a shell that builds its wrapper
// from (nh, pnh), so one manager runs the whole loop without serialisation.
#include <nodelet/nodelet.h>
#include <pluginlib/class_list_macros.hpp>
#include <ros/callback_queue.h>

#include <memory>

#include "poi_motion_ros/bag_recorder_ros.hpp"
#include "poi_motion_ros/controller_ros.hpp"
#include "poi_motion_ros/rbf_ilc_ros.hpp"
#include "poi_motion_ros/trial_controller_ros.hpp"
#include "poi_motion_ros/wirebonder_sim_ros.hpp"
#include "poi_motion_ros/table_sim_ros.hpp"
#include "poi_motion_ros/vision_ros.hpp"

namespace poi_motion_ros {

template <class Wrapper>
class WrapperNodelet : public nodelet::Nodelet {
 protected:
  void onInit() override {
    try {
      // One queue for the whole loop: the lock-step hand-offs between the
      // nodelets then cost no thread switch (measured: 18-24x real time
      // instead of 0.6-1.9x with nodelet's per-nodelet worker queues).
      ros::NodeHandle nh = getNodeHandle(), pnh = getPrivateNodeHandle();
      nh.setCallbackQueue(ros::getGlobalCallbackQueue());
      pnh.setCallbackQueue(ros::getGlobalCallbackQueue());
      wrapper_ = std::make_unique<Wrapper>(nh, pnh);
    } catch (const std::exception& e) {
      // A bad parameter stops the run with the message, as the node does.
      NODELET_FATAL("%s", e.what());
      ros::requestShutdown();
    }
  }

 private:
  std::unique_ptr<Wrapper> wrapper_;
};

class TableSimNodelet : public WrapperNodelet<TableSimRos> {};
class VisionNodelet : public WrapperNodelet<VisionRos> {};
class ControllerNodelet : public WrapperNodelet<ControllerRos> {};
class BagRecorderNodelet : public WrapperNodelet<BagRecorderRos> {};
class WirebonderSimNodelet : public WrapperNodelet<WirebonderSimRos> {};
class TrialControllerNodelet : public WrapperNodelet<TrialControllerRos> {};
class RbfIlcNodelet : public WrapperNodelet<RbfIlcRos> {};

}  // namespace poi_motion_ros

PLUGINLIB_EXPORT_CLASS(poi_motion_ros::TableSimNodelet, nodelet::Nodelet)
PLUGINLIB_EXPORT_CLASS(poi_motion_ros::VisionNodelet, nodelet::Nodelet)
PLUGINLIB_EXPORT_CLASS(poi_motion_ros::ControllerNodelet, nodelet::Nodelet)
PLUGINLIB_EXPORT_CLASS(poi_motion_ros::BagRecorderNodelet, nodelet::Nodelet)
PLUGINLIB_EXPORT_CLASS(poi_motion_ros::WirebonderSimNodelet, nodelet::Nodelet)
PLUGINLIB_EXPORT_CLASS(poi_motion_ros::TrialControllerNodelet, nodelet::Nodelet)
PLUGINLIB_EXPORT_CLASS(poi_motion_ros::RbfIlcNodelet, nodelet::Nodelet)
