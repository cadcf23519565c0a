// ROS wrapper of the flexible machine's trial controller (seed 001, Fig. 2):
// the machine's PID on the encoder plus the feedforward of eq. 19,
// f_j = Kv r' + Ka r'' + A(theta_j) B(theta_j)^-1 r'', computed once per trial
// (poi_motion::PoiLearner::feedforward, the code poi_learn uses).
//
// The controller owns the job: ~trials trials of the task, each announced on
// controller/trial before its first sample.  The machine only sends sensors
// and takes commands (README, "Topic contract").
//
// Subscribes  encoder (poi_motion/EncoderSample) one per tick;
//             accelerometer (poi_motion/AccelerometerSample) at the point of interest, same ticks;
//             feedforward (poi_motion/FeedforwardParams) theta_{j+1} from the RBF-ILC node.
// Publishes   command (poi_motion/ForceCommand, tick = the encoder's): in a trial
//             u = C (r_k - y_k) + f_k, between trials and after the job the PID holds
//             the last reference (no feedforward);
//             controller/trial (poi_motion/LearningTask, latched): trial j begins at tick k0;
//             trial/data (poi_motion/TrialData, latched) after the last sample of a trial.
// Trial j begins at the tick after the announcement (in lock-step the machine
// waits for it; on a running machine it is the next encoder sample).
// Feedforward switches only at a trial boundary: theta_{j+1} is applied from
// sample 0 of trial j+1 (with ~learn false the controller reuses theta_j and
// announces the next trial at once).  The PID starts from rest each trial.
// Parameters  ~setup_file, ~models_file, ~learning_file (required), ~task
//             ("default" | "second"), ~trials (int in [1, 10000], default 5),
//             ~learn (bool, default true), ~max_feedforward_n (N, default 20 x the
//             peak of trial 0's feedforward: a learned one above it anywhere is refused, as is
//             one whose update raised its cost; theta_j is kept and the refusal logged),
//             ~initial_theta (list of numbers; default: 0, the rigid-body start).
//
// Threading: callbacks lock one mutex.  Not real-time safe per trial (the
// feedforward is filtered at the trial boundary); a sample allocates only the
// published message.
#pragma once

#include <atomic>

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <poi_motion/AccelerometerSample.h>
#include <poi_motion/EncoderSample.h>
#include <poi_motion/FeedforwardParams.h>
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
  void on_encoder(const poi_motion::EncoderSample::ConstPtr& msg);
  void on_accelerometer(const poi_motion::AccelerometerSample::ConstPtr& msg);
  void on_feedforward(const poi_motion::FeedforwardParams::ConstPtr& msg);
  //! With mutex_ held: f_j, the PID from rest, announces trial j at next_tick_.
  void begin_trial(std::uint32_t j, const poi_motion::FeedforwardParameters& p);
  void publish_trial_data();
  void publish_command(const std_msgs::Header& sample, std::uint64_t tick, double u);

  ros::NodeHandle nh_, pnh_;
  poi_motion::FlexibleSetup setup_;
  poi_motion::Reference ref_;
  std::string task_name_;
  std::unique_ptr<poi_motion::PoiLearner> learner_;
  bool learn_ = true;
  std::uint32_t trials_ = 5;

  std::mutex mutex_;
  poi_motion::Pid pid_;
  std::uint32_t trial_ = 0;            //!< trial in progress, or the last one done
  bool running_ = false;               //!< in trial_ (else holding: between trials or after the job)
  std::uint64_t first_tick_ = 0;       //!< tick of sample 0 of trial_
  std::uint64_t next_tick_ = 0;        //!< the tick the machine sends next (where a trial begins)
  poi_motion::FeedforwardParameters p_;
  std::vector<double> f_;              //!< f_j
  std::vector<double> y_, acc_;
  std::size_t next_k_ = 0;             //!< next expected sample of the trial
  std::size_t acc_received_ = 0;
  std::uint64_t ignored_samples_ = 0;
  std::uint64_t updates_refused_ = 0;   //!< feedforward updates not applied (theta_j kept)
  double max_feedforward_n_ = 0.0;      //!< ~max_feedforward_n

  ros::Publisher command_pub_, data_pub_, task_pub_;
  ros::Subscriber encoder_sub_, accel_sub_, ff_sub_;
  std::atomic<std::uint64_t> callback_errors_{0};  //!< exceptions caught in callbacks (guard_callback)
};

}  // namespace poi_motion_ros
