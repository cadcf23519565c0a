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
//             ~initial_theta (list of numbers; default: 0, the rigid-body start),
//             ~error ("encoder" | "fused" | "true"; default: the learning file's; the RBF-ILC node's),
//             ~update_timeout_s (wall s, default 30: longest wait for an acceptable
//             feedforward after a trial; then the next trial runs with theta_j),
//             ~max_encoder_gap_ticks (int in [0, 1000], default 8: between trials, a
//             sample further ahead of the expected tick is a sequence jump, refused).
//
// Bad input (README, "Bad input and faults"): every field is checked and every
// refusal counted in /diagnostics ("poi_motion trial_controller", 10 Hz wall
// clock and at every trial end):
//   encoder        a position not finite or off +-1 km runs as a missing sample (the PID
//                  holds the last accepted position; NaN in the trial's y_m, so the trial is
//                  not learned from); in a trial only the expected tick is taken (an older
//                  one is stale, a later one a jump: ignored, never looped over);
//   accelerometer  not finite or |a| > 1e4 m/s^2: NaN in the trial's acc (not learned from);
//                  a tick outside the trial or a second sample of a tick: ignored;
//   feedforward    theta of the wrong length, a non-finite field, or one the
//                  trial cannot use (another trial number, during a trial): refused or ignored;
//                  a well-formed one after a trial with refused samples, one whose cost J on
//                  the controller's own data of trial j exceeds theta_j's (~error: the RBF-ILC
//                  node's signal; not checked for "true"), whose message says its update raised
//                  the cost, or whose f exceeds ~max_feedforward_n: refused (theta_j kept;
//                  the controller goes on waiting);
//                  status "refused..." from the RBF-ILC node: theta_j kept, the next trial begins.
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
#include <std_msgs/Header.h>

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
  //! With mutex_ held: "" when every field of msg is well formed, else why (field, value, accepted range).
  std::string check_feedforward(const poi_motion::FeedforwardParams& msg) const;
  void on_update_timeout(const ros::WallTimerEvent&);
  void on_diagnostics_timer(const ros::WallTimerEvent&);
  void publish_diagnostics();  //!< with mutex_ held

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
  std::vector<std::uint8_t> acc_seen_;  //!< a sample of tick first_tick_ + i came (accepted or refused)
  std::size_t next_k_ = 0;             //!< next expected sample of the trial
  std::size_t acc_received_ = 0;
  double last_y_m_ = 0.0;              //!< the last accepted encoder position (held for a refused one)
  bool trial_clean_ = true;            //!< no sample of trial_ was refused
  bool waiting_update_ = false;        //!< trial_ done, waiting for theta of trial_ + 1
  std::vector<double> error_j_;        //!< the error trial_ minimised (the RBF-ILC node's signal)
  double cost_j_ = 0.0;                //!< J(theta_j) on trial_'s data (NaN: not checked, e.g. error "true")
  double max_feedforward_n_ = 0.0;      //!< ~max_feedforward_n
  double update_timeout_s_ = 30.0;      //!< ~update_timeout_s
  std::uint64_t max_gap_ticks_ = 8;     //!< ~max_encoder_gap_ticks
  // Counters (/diagnostics).
  std::uint64_t encoder_rejected_ = 0;   //!< position not finite or off +-1 km: run as missing
  std::uint64_t encoder_stale_ = 0;      //!< tick before the expected one: ignored
  std::uint64_t encoder_jumps_ = 0;      //!< tick after the expected one (beyond the window between trials): ignored
  std::uint64_t accel_rejected_ = 0;     //!< not finite or |a| > 1e4 m/s^2: NaN in the trial
  std::uint64_t accel_outside_ = 0;      //!< tick outside the trial in progress: ignored
  std::uint64_t accel_duplicates_ = 0;   //!< a second sample for a tick: ignored
  std::uint64_t ff_refused_ = 0;         //!< malformed, or raised the cost / left the bound: theta_j kept
  std::uint64_t ff_ignored_ = 0;         //!< well formed but not for the trial the controller waits for
  std::uint64_t updates_refused_ = 0;    //!< the RBF-ILC node said "refused": theta_j kept, next trial begun
  std::uint64_t update_timeouts_ = 0;    //!< no acceptable theta within ~update_timeout_s: theta_j kept
  std::uint64_t trials_unclean_ = 0;     //!< trials with a refused sample (NaN in trial/data: not learned from)
  std::uint64_t trials_done_ = 0;
  std::string last_refusal_;             //!< why the latest feedforward was refused

  ros::Publisher command_pub_, data_pub_, task_pub_, diagnostics_pub_;
  ros::Subscriber encoder_sub_, accel_sub_, ff_sub_;
  ros::WallTimer update_timer_, diagnostics_timer_;
  std::atomic<std::uint64_t> callback_errors_{0};  //!< exceptions caught in callbacks (guard_callback)
};

}  // namespace poi_motion_ros
