// ROS 1 simulator of seed 001's flexible machine (a wirebonder axis whose
// bond-head tip, the point of interest, bends away from the encoder) for
// learning trials: poi_motion::FlexibleMachine, the same code the
// single-process learning runner (poi_learn) drives, in lock-step with the
// trial controller, so a ROS learning run reproduces poi_learn bit for bit.
//
// It is a machine: sensors out, commands in, the same contract as the table
// simulator (README, "Topic contract").  The trials are the controller's.
//
// Topics (relative to nh unless absolute):
//   publishes   /clock              rosgraph_msgs/Clock     tick time k h (when /use_sim_time)
//               encoder             poi_motion/EncoderSample one per tick: stamp k h, tick k, position
//               accelerometer       poi_motion/AccelerometerSample one per tick, before the encoder
//               sim/trial_truth     poi_motion/SimTrialTruth after each trial: the true tip position
//                                   at each of its ticks (simulation only; the evaluator scores from it)
//               /diagnostics        diagnostic_msgs/DiagnosticArray "poi_motion wirebonder_sim" after
//                                   each trial: ticks, stale and non-finite commands
//   subscribes  command             poi_motion/ForceCommand the controller's force for tick k
//               controller/trial    poi_motion/LearningTask the controller begins trial j at tick k0
//                                   (the machine's next tick, or up to 10^5 ticks later: it idles to k0):
//                                   the simulator starts it from rest (the seed's protocol: the
//                                   machine homed between trials) with the noise seed
//                                   flexible_trial_seed(seed, j) and publishes its first encoder
//               sim/evaluator_ready std_msgs/Bool   ~wait_for_evaluator: tick 0 waits for it,
//               sim/evaluation_done std_msgs/UInt64 and the shutdown for the evaluation of the last trial
//               recorder/ready      std_msgs/Bool   ~wait_for_recorder: tick 0 waits for it,
//               recorder/closed     std_msgs/UInt64 and the shutdown for the closed bag
//
// Lock-step (poi_motion::LockstepScheduler): encoder k goes out, then the
// command of tick k is applied, then tick k+1; a trial begins only when the
// controller has announced it, so the RBF-ILC update between trials takes
// whatever wall time it needs.  The run ends after the last trial of the job
// (LearningTask.trials).  The start handshake and the end of the run are
// poi_motion::RunLifecycle's.
//
// Parameters  ~setup_file (config/flexible_machine.yaml, required),
//             ~seed (int >= 0; default: the file's machine.seed),
//             ~start_timeout_s (default 10), ~shutdown_when_done (default true),
//             ~wait_for_evaluator (default false), ~wait_for_recorder (default false),
//             ~close_timeout_s (default 60: longest wait for the evaluator and the recorder at the end).
//
// Threading: callbacks lock one mutex.  Not real-time safe (the simulator).
#pragma once

#include <atomic>

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <poi_motion/ForceCommand.h>
#include <poi_motion/LearningTask.h>
#include <ros/ros.h>
#include <std_msgs/Bool.h>
#include <std_msgs/UInt64.h>

#include "poi_motion/experiment/flexible_trial.hpp"
#include "poi_motion/sim/lockstep.hpp"

namespace poi_motion_ros {

//! Counters of a run.
struct WirebonderSimStats {
  std::uint64_t ticks_done = 0;
  std::uint64_t trials_done = 0;
  std::uint64_t stale_commands = 0;      //!< for another tick than the one in flight
  std::uint64_t bad_commands = 0;        //!< non-finite forces (0 N applied)
  std::uint64_t refused_tasks = 0;       //!< controller/trial that could not be started (named in the log)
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

  bool done() const;  //!< the last trial of the job is over (or the start gave up)
  WirebonderSimStats stats() const;

 private:
  void on_command(const poi_motion::ForceCommand::ConstPtr& msg);
  void on_task(const poi_motion::LearningTask::ConstPtr& msg);
  void on_start_poll(const ros::WallTimerEvent&);
  void on_shutdown_timer(const ros::WallTimerEvent&);
  std::vector<bool> peers_present() const;
  void try_start_trial();  //!< with mutex_ held: the announced trial, if the run is on and no trial is
  void publish_sensors();  //!< tick k_: accelerometer, encoder (and /clock)
  void end_trial();
  void publish_diagnostics();

  ros::NodeHandle nh_, pnh_;
  poi_motion::FlexibleSetup setup_;
  std::uint64_t seed_ = 1;
  double start_timeout_s_ = 10.0, close_timeout_s_ = 60.0;
  bool shutdown_when_done_ = true;
  bool wait_for_evaluator_ = false;
  bool wait_for_recorder_ = false;
  bool use_sim_time_ = false;

  mutable std::mutex mutex_;
  std::unique_ptr<poi_motion::RunLifecycle> lifecycle_;
  std::unique_ptr<poi_motion::LockstepScheduler> schedule_;  //!< of the trial in progress
  std::size_t evaluator_closer_ = 0, recorder_closer_ = 0;
  bool evaluator_ready_ = false, recorder_ready_ = false;
  std::unique_ptr<poi_motion::FlexibleMachine> machine_;
  poi_motion::LearningTask task_;   //!< the latest announced trial
  bool have_task_ = false;
  bool in_trial_ = false;
  std::uint64_t next_tick_ = 0;     //!< the tick the next trial must begin at
  std::int64_t k_ = 0;              //!< tick in flight
  std::vector<double> z_true_;      //!< of the trial in progress
  WirebonderSimStats stats_;
  ros::WallTime last_info_, last_warning_;

  ros::Publisher clock_pub_, encoder_pub_, accel_pub_, truth_pub_, diagnostics_pub_;
  ros::Subscriber command_sub_, task_sub_, evaluator_ready_sub_, evaluation_done_sub_, recorder_ready_sub_,
      recorder_closed_sub_;
  ros::WallTimer start_timer_, shutdown_timer_;
  std::atomic<std::uint64_t> callback_errors_{0};  //!< exceptions caught in callbacks (guard_callback)
};

}  // namespace poi_motion_ros
