// ROS 1 simulator of seed 001's flexible machine (a wirebonder axis whose
// bond-head tip, the point of interest, bends away from the encoder) for
// learning trials: poi_motion::FlexibleMachine, the same code the
// single-process learning runner (poi_learn) drives, in lock-step with the
// trial controller, so a ROS learning run reproduces poi_learn bit for bit.
//
// Topics (relative to nh unless absolute):
//   publishes   /clock              rosgraph_msgs/Clock     t = (j N + k) h (when /use_sim_time)
//               trial/sample        poi_motion/TrialSample  sample k of trial j: encoder, accelerometer
//               learning_summary    poi_motion/LearningSummary after each trial: true POI error (latched)
//   subscribes  command             poi_motion/ForceCommand the controller's force for sample k
//                                                           (ForceCommand.tick = j N + k)
//               trial/ready         std_msgs/UInt32         the controller holds the feedforward of trial j
//
// Protocol: trial j starts (sample 0) only when trial/ready >= j has arrived,
// so the controller switches feedforward only at a trial boundary and the
// RBF-ILC update between trials takes whatever wall time it needs.  Each
// trial starts from rest with its own noise seed flexible_trial_seed(seed, j).
//
// Parameters  ~setup_file (config/flexible_machine.yaml, required), ~task
//             ("default" | "second"), ~trials (int in [1, 10000], default 5),
//             ~seed (int >= 0; default: the file's machine.seed),
//             ~start_timeout_s (default 10), ~shutdown_when_done (default true),
//             ~wait_for_summary_subscriber (default false: trial 0 waits for
//             ~min_summary_subscribers, default 1, on learning_summary),
//             ~wait_for_recorder (default false: trial 0 waits for recorder/ready,
//             the shutdown for recorder/closed, as the table simulator does).
//
// Threading: callbacks lock one mutex.  Not real-time safe (the simulator).
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <poi_motion/ForceCommand.h>
#include <ros/ros.h>
#include <std_msgs/Bool.h>
#include <std_msgs/UInt32.h>
#include <std_msgs/UInt64.h>

#include "poi_motion/experiment/flexible_trial.hpp"

namespace poi_motion_ros {

//! Per-trial ground truth kept by the simulator.
struct WirebonderTrialResult {
  std::uint32_t trial = 0;
  double ez_true_2norm_m = 0.0;  //!< ||r - z_true||_2 [m]
  double ez_true_peak_m = 0.0;   //!< max |r - z_true| [m]
  double ey_2norm_m = 0.0;       //!< ||r - y||_2 [m]
  double ey_peak_m = 0.0;        //!< max |r - y| [m]
};

class WirebonderSimRos {
 public:
  //! Not real-time safe.  Reads and validates the parameters (throws
  //! poi_motion::ConfigError naming the parameter or the file key), advertises,
  //! subscribes and waits for the controller.
  WirebonderSimRos(ros::NodeHandle nh, ros::NodeHandle pnh);
  ~WirebonderSimRos();
  WirebonderSimRos(const WirebonderSimRos&) = delete;
  WirebonderSimRos& operator=(const WirebonderSimRos&) = delete;

  bool done() const;
  std::vector<WirebonderTrialResult> results() const;

 private:
  void on_command(const poi_motion::ForceCommand::ConstPtr& msg);
  void on_ready(const std_msgs::UInt32::ConstPtr& msg);
  void on_recorder_ready(const std_msgs::Bool::ConstPtr& msg);
  void on_recorder_closed(const std_msgs::UInt64::ConstPtr& msg);
  void on_start_poll(const ros::WallTimerEvent&);
  void on_shutdown_timer(const ros::WallTimerEvent&);
  void try_start_trial();     //!< with mutex_ held
  void publish_sample();      //!< sample k_ of trial j_
  void end_trial();

  ros::NodeHandle nh_, pnh_;
  poi_motion::FlexibleSetup setup_;
  poi_motion::Reference ref_;
  std::uint64_t seed_ = 1;
  std::uint32_t trials_ = 5;
  double start_timeout_s_ = 10.0;
  bool shutdown_when_done_ = true;
  bool wait_for_summary_ = false;
  int min_summary_subscribers_ = 1;
  bool wait_for_recorder_ = false;
  bool use_sim_time_ = false;

  mutable std::mutex mutex_;
  std::unique_ptr<poi_motion::FlexibleMachine> machine_;
  bool running_ = false;          //!< a trial is in progress
  bool started_ = false;          //!< peers connected
  bool done_ = false;
  bool recorder_ready_ = false;
  bool recorder_closed_ = false;
  ros::WallTime finish_wall_;
  std::uint32_t j_ = 0;           //!< trial in progress or next
  std::int64_t ready_for_ = -1;   //!< highest trial/ready received
  std::size_t k_ = 0;             //!< sample in flight
  poi_motion::FlexibleSample sample_;
  double sum_ez2_ = 0.0, peak_ez_ = 0.0, sum_ey2_ = 0.0, peak_ey_ = 0.0;
  std::vector<WirebonderTrialResult> results_;
  ros::WallTime start_poll_began_, last_info_;

  ros::Publisher clock_pub_, sample_pub_, summary_pub_;
  ros::Subscriber command_sub_, ready_sub_, recorder_ready_sub_, recorder_closed_sub_;
  ros::WallTimer start_timer_, shutdown_timer_;
};

}  // namespace poi_motion_ros
