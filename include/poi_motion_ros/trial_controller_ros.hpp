// ROS wrapper of the flexible machine's trial controller (seed 001, Fig. 2):
// the machine's PID on the encoder plus the feedforward of eq. 19,
// f_j = Kv r' + Ka r'' + A(theta_j) B(theta_j)^-1 r'', computed once per trial
// (poi_motion::PoiLearner::feedforward, the code poi_learn uses).
//
// Subscribes  trial/sample (poi_motion/TrialSample), one per sample k of trial j;
//             feedforward (poi_motion/FeedforwardParams) theta_{j+1} from the RBF-ILC node.
// Publishes   command (poi_motion/ForceCommand, tick = j N + k): u = C (r_k - y_k) + f_k;
//             trial/data (poi_motion/TrialData) after the last sample of a trial;
//             trial/ready (std_msgs/UInt32, latched): the trial whose feedforward is
//             in place; the simulator starts trial j only after ready >= j.
// Feedforward switches only at a trial boundary: theta_{j+1} is applied from
// sample 0 of trial j+1 (with ~learn false the controller reuses theta_j
// and announces the next trial at once).  The PID starts from rest each trial.
// Parameters  ~setup_file, ~models_file, ~learning_file (required), ~task
//             ("default" | "second"), ~learn (bool, default true),
//             ~initial_theta (list of numbers; default: 0, the rigid-body start).
//
// Threading: callbacks lock one mutex.  Not real-time safe per trial (the
// feedforward is filtered at the trial boundary); a sample allocates only the
// published message.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <vector>

#include <poi_motion/FeedforwardParams.h>
#include <poi_motion/TrialSample.h>
#include <ros/ros.h>

#include "poi_motion/control/pid.hpp"
#include "poi_motion/experiment/flexible_trial.hpp"
#include "poi_motion/learning/poi_learning.hpp"

namespace poi_motion_ros {

class TrialControllerRos {
 public:
  //! Not real-time safe.  Throws poi_motion::ConfigError naming the parameter.
  TrialControllerRos(ros::NodeHandle nh, ros::NodeHandle pnh);
  ~TrialControllerRos();
  TrialControllerRos(const TrialControllerRos&) = delete;
  TrialControllerRos& operator=(const TrialControllerRos&) = delete;

 private:
  void on_sample(const poi_motion::TrialSample::ConstPtr& msg);
  void on_feedforward(const poi_motion::FeedforwardParams::ConstPtr& msg);
  void prepare_trial(std::uint32_t j, const poi_motion::FeedforwardParameters& p);  //!< with mutex_ held
  void publish_trial_data();

  ros::NodeHandle nh_, pnh_;
  poi_motion::FlexibleSetup setup_;
  poi_motion::Reference ref_;
  std::string task_name_;
  std::unique_ptr<poi_motion::PoiLearner> learner_;
  bool learn_ = true;

  std::mutex mutex_;
  poi_motion::Pid pid_;
  std::uint32_t trial_ = 0;            //!< trial whose feedforward is in place
  poi_motion::FeedforwardParameters p_;
  std::vector<double> f_;              //!< f_j
  std::vector<double> y_, acc_, z_true_;
  std::size_t next_k_ = 0;             //!< next expected sample

  ros::Publisher command_pub_, data_pub_, ready_pub_;
  ros::Subscriber sample_sub_, ff_sub_;
};

}  // namespace poi_motion_ros
