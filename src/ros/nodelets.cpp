// The components as nodelets: each a shell that builds its wrapper
// from (nh, pnh), so one manager runs the whole loop without serialisation.
#include <nodelet/nodelet.h>
#include <pluginlib/class_list_macros.hpp>
#include <ros/callback_queue.h>

#include <memory>

#include "poi_motion_ros/bag_recorder_ros.hpp"
#include "poi_motion_ros/controller_ros.hpp"
#include "poi_motion_ros/evaluator_ros.hpp"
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
      // A bad parameter fails the load with the message, as the node exits.
      // Rethrown, nodelet's Loader::load catches it and answers the load
      // service with failure: the `nodelet load` client exits non-zero (a
      // required one ends the launch) and the manager goes on with its other
      // nodelets.  (ros::requestShutdown() here used to stop the whole manager,
      // exit status 0, while the load client, told "loaded", waited forever.)
      NODELET_FATAL("%s", e.what());
      // Standalone (the process is this nodelet alone): nodelet 1.10 exits 255
      // on the failed load; older versions ignore load's result and spin, so
      // ask for the shutdown too.
      if (getName() == ros::this_node::getName()) ros::requestShutdown();
      throw;
    }
  }

 private:
  std::unique_ptr<Wrapper> wrapper_;
};

class TableSimNodelet : public WrapperNodelet<TableSimRos> {};
class VisionNodelet : public WrapperNodelet<VisionRos> {};
class ControllerNodelet : public WrapperNodelet<ControllerRos> {};
class BagRecorderNodelet : public WrapperNodelet<BagRecorderRos> {};
class EvaluatorNodelet : public WrapperNodelet<EvaluatorRos> {};
class WirebonderSimNodelet : public WrapperNodelet<WirebonderSimRos> {};
class TrialControllerNodelet : public WrapperNodelet<TrialControllerRos> {};
class RbfIlcNodelet : public WrapperNodelet<RbfIlcRos> {};

}  // namespace poi_motion_ros

PLUGINLIB_EXPORT_CLASS(poi_motion_ros::TableSimNodelet, nodelet::Nodelet)
PLUGINLIB_EXPORT_CLASS(poi_motion_ros::VisionNodelet, nodelet::Nodelet)
PLUGINLIB_EXPORT_CLASS(poi_motion_ros::ControllerNodelet, nodelet::Nodelet)
PLUGINLIB_EXPORT_CLASS(poi_motion_ros::BagRecorderNodelet, nodelet::Nodelet)
PLUGINLIB_EXPORT_CLASS(poi_motion_ros::EvaluatorNodelet, nodelet::Nodelet)
PLUGINLIB_EXPORT_CLASS(poi_motion_ros::WirebonderSimNodelet, nodelet::Nodelet)
PLUGINLIB_EXPORT_CLASS(poi_motion_ros::TrialControllerNodelet, nodelet::Nodelet)
PLUGINLIB_EXPORT_CLASS(poi_motion_ros::RbfIlcNodelet, nodelet::Nodelet)
