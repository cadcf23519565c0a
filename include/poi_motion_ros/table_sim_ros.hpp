// ROS 1 table simulator: the simulated machine of the first seed
// (poi_motion::SimulatedMachine, the same code the single-process runner
// drives) behind topics, run in lock-step with the controller so a ROS run
// reproduces run_closed_loop bit for bit.
//
// Topics (relative to nh unless absolute):
//   publishes   /clock               rosgraph_msgs/Clock     tick time k h (when /use_sim_time is true;
//                                                            lock-step requires it)
//               encoder              poi_motion/EncoderSample one per tick
//               accelerometer        poi_motion/AccelerometerSample one per tick (~publish_accelerometer)
//               camera/image         sensor_msgs/Image       full machine: mono8 ROI, frame_id "camera",
//               camera/camera_info   sensor_msgs/CameraInfo  through an image_transport CameraPublisher; its
//                                                            roi is the ROI's window of the 4096 px sensor
//               /tf_static           world->camera           the camera's pose (the sensor's centre)
//               vision/measurement   poi_motion/VisionMeasurement synthetic machine (the vision node's
//                                    topic), published at the frame's release tick
//               sim/vision_release   std_msgs/Time           full machine: the capture stamp of a frame the
//                                    vision node may now report (the modelled processing delay,
//                                    tau_vision plus jitter, is the simulation's; lock-step only)
//               sim/truth            poi_motion/SimTruth     ground truth at the start of every tick and the
//                                                            end state after the last (only when subscribed);
//                                                            the evaluator scores the run from it
//               applied_force        poi_motion/AppliedForce the force applied per tick and the command
//                                                            it came from (only when subscribed)
//               /diagnostics         diagnostic_msgs/DiagnosticArray "poi_motion table_sim" at the end
//                                    of every die and of the run: ticks, commands missed / stale /
//                                    non-finite / refused, watchdog ticks, amplifier clamps, bad ROIs,
//                                    measurements published / late (WARN when any is > 0)
//               /tf                  world->table every ~tf_every_n_ticks (1), at the encoder's reading
//   subscribes  command              poi_motion/ForceCommand the controller's answer to encoder k
//               vision/ack           std_msgs/UInt64         the controller's count of measurements received
//               recorder/ready       std_msgs/Bool           ~wait_for_recorder: the bag recorder listens
//               recorder/closed      std_msgs/UInt64         ~wait_for_recorder: the bag is closed
//               vision/measurement   (full machine) only to see whether a vision node is up: while
//                                    none is, frames are not published nor waited for (the controller
//                                    runs on the encoder); a restarted vision node is picked up again
//
// Lock-step protocol, per tick k (the order of run_closed_loop):
//   1. begin_tick(k); z_true(k) = die position; capture(roi, frame) with
//      `roi` = ForceCommand(k-1).camera_roi_m (where the controller wants the
//      camera; 0 at k = 0); a frame (Image + CameraInfo) is published, or the
//      synthetic measurement is held, numbered n = 1, 2, ... in capture order.
//      Every frame whose release tick (capture + tau_v + jitter) is k is
//      released: the synthetic measurement is published, the vision node is
//      told with sim/vision_release.
//   2. The encoder of tick k is held until the controller has received every
//      measurement numbered up to the highest n released by tick k:
//      vision/ack (the controller's count of measurements received) >= that n.
//      Measurements travel FIFO, so this is exact with jitter too.  A wall
//      timer (ack_timeout_s) ends a wait that does not complete: the missing
//      measurements are counted late and written off.
//   3. /clock = k h (every ~clock_every_n_ticks), then EncoderSample k.
//   4. ForceCommand k: apply_force(force_n); then tick k+1 starts.  Scoring
//      (SSE, MAE, settling time) is not the simulator's: the evaluator
//      (evaluator_ros.hpp) does it from sim/truth, the controller's task and
//      its estimates.
// Everything runs from callbacks (no thread, no blocking wait), so the class
// works under a single-threaded ros::spin and inside a nodelet manager; the
// state is locked, so callbacks may also come from several threads.  Lock-step
// speed is set by the hand-offs between threads: a manager whose nodelets'
// NodeHandles all use ros::getGlobalCallbackQueue() runs the loop in one
// thread (about 20x real time here) instead of through nodelet's worker queues.
//
// The drive: the amplifier clamps the force to its own limit
// (table.amplifier_limit_n; SimulatedMachine::apply_force) whatever the
// controller sends, and a command's camera_roi_m off [-10, 10] m is not used.
//
// Wall-clock mode (~lockstep false): the machine ticks on a real-time loop of
// its own (poi_motion::RealtimeLoop: absolute deadlines every h_encoder on
// CLOCK_MONOTONIC, SCHED_FIFO at ~rt_priority when granted, ~rt_cpu,
// ~rt_lock_memory), tick 0 held (its encoder sample sent again every 5 ms)
// until the controller answers it, then one tick per period with the latest
// command received (a
// command that has not arrived for the tick is counted missed and the
// previous force is held, for at most ~command_timeout_ticks: then the
// watchdog applies 0 N; a command for a tick not yet published is refused).
// A tick that woke more than one period late is counted (late ticks) and
// run at once: the machine's clock never slips.  Message stamps are ROS time,
// the wall clock: tick k is stamped t0 + k h, t0 the ROS time of tick 0.
//
// Not real-time safe (ROS messaging allocates, the loop shares the machine
// with the callbacks under a mutex); this is the simulated machine, not the
// controller, whose loop is (controller_ros.hpp).
#pragma once

#include <atomic>

#include <ros/ros.h>
#include <ros/callback_queue.h>
#include <ros/spinner.h>

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <geometry_msgs/TransformStamped.h>
#include <image_transport/image_transport.h>
#include <opencv2/core.hpp>
#include <std_msgs/Bool.h>
#include <std_msgs/UInt64.h>
#include <tf2_ros/static_transform_broadcaster.h>
#include <tf2_ros/transform_broadcaster.h>

#include "poi_motion/ForceCommand.h"
#include "poi_motion/VisionMeasurement.h"
#include "poi_motion/experiment/metrics.hpp"
#include "poi_motion/experiment/scenario.hpp"
#include "poi_motion/experiment/simulated_machine.hpp"
#include "poi_motion/rt/realtime_loop.hpp"
#include "poi_motion/rt/spsc_queue.hpp"
#include "poi_motion/sim/lockstep.hpp"
#include "poi_motion_ros/realtime_io.hpp"

namespace poi_motion_ros {

//! The simulator's own parameters (besides ~scenario_file, ~machine, ~seed).
struct TableSimOptions {
  bool lockstep = true;                //!< ~lockstep: simulated time, one tick per command
  double ack_timeout_s = 5.0;          //!< ~ack_timeout_s: wall time to wait for a measurement [s]
  double start_timeout_s = 10.0;       //!< ~start_timeout_s: wall time to wait for the peers [s]
  bool publish_accelerometer = false;  //!< ~publish_accelerometer: draw the accelerometer and publish it
                                       //!< (poi_run draws it only when it records a series)
  bool shutdown_when_done = true;      //!< ~shutdown_when_done: ros::requestShutdown() after the last die
  int tf_every_n_ticks = 1;            //!< ~tf_every_n_ticks: world->table broadcast decimation
  int clock_every_n_ticks = 1;         //!< ~clock_every_n_ticks: /clock decimation (every node with
                                       //!< use_sim_time receives each /clock; message stamps unaffected)
  bool wait_for_evaluator = false;     //!< ~wait_for_evaluator: tick 0 waits for sim/evaluator_ready,
                                       //!< the shutdown after the last die for sim/evaluation_done
  bool wait_for_recorder = false;      //!< ~wait_for_recorder: tick 0 waits for recorder/ready, and the
                                       //!< shutdown after the last die for recorder/closed
  double max_real_time_factor = 0.0;   //!< ~max_real_time_factor: lock-step paced to at most this
                                       //!< multiple of real time (0 = as fast as it goes)
  double recorder_close_timeout_s = 60.0;  //!< ~recorder_close_timeout_s: longest wait for recorder/closed [s]
  double command_wait_s = 5.0;         //!< ~command_wait_s: lock-step, wall time a tick waits for its command
                                       //!< before its encoder sample goes out again, and as long again before
                                       //!< 0 N is applied and the run goes on (no hang on a lost command)
  int command_timeout_ticks = 8;       //!< ~command_timeout_ticks: wall clock, the drive's watchdog: a
                                       //!< command older than this many ticks is not applied (0 N instead)
  int rt_priority = 80;                //!< ~rt_priority: wall clock, SCHED_FIFO priority of the loop [0, 99] (0: none)
  int rt_cpu = -1;                     //!< ~rt_cpu: wall clock, the CPU to pin the loop to (-1: none)
  int io_rt_priority = -1;             //!< ~io_rt_priority: wall clock, SCHED_FIFO priority of the command
                                       //!< callback's thread and roscpp's poll thread (0: none; -1: five
                                       //!< below rt_priority)
  bool rt_poll_thread = false;         //!< ~rt_poll_thread: wall clock, roscpp's poll thread at io_rt_priority too
  bool rt_lock_memory = false;         //!< ~rt_lock_memory: wall clock, mlockall for the loop
  std::string controller_node;         //!< ~controller_node: the only node whose commands are applied
                                       //!< (e.g. /controller); empty: the first node whose command is
                                       //!< taken; every other publisher's are counted and ignored
  //! Throws poi_motion::ConfigError naming the parameter (`ns`: the private namespace, e.g. "/table_sim/").
  void validate(const std::string& ns = "~") const;
};

//! Counters of a run.
struct TableSimStats {
  std::int64_t ticks_done = 0;              //!< ticks whose force has been applied
  std::uint64_t measurements_published = 0;  //!< frames (full) or synthetic measurements sent
  std::uint64_t measurements_acked = 0;      //!< the controller's count (vision/ack)
  std::uint64_t late_measurements = 0;       //!< written off after ack_timeout_s (lock-step)
  std::uint64_t frames_without_vision = 0;   //!< full machine: frames not published: no vision node was up
  std::uint64_t probe_frames = 0;            //!< frames published to a silent vision node, not waited for
  std::uint64_t frames_off_sensor = 0;       //!< full machine: ROI requested outside the sensor (not taken)
  std::uint64_t ack_waits = 0;               //!< ticks whose encoder had to wait for an ack
  std::uint64_t stale_commands = 0;          //!< commands for another tick than the one in flight
  std::uint64_t missed_commands = 0;         //!< wall-clock mode: ticks without a fresh command
  std::uint64_t bad_commands = 0;            //!< non-finite forces (0 N applied instead)
  std::uint64_t rejected_commands = 0;       //!< wall clock: for a tick not yet published (refused)
  std::uint64_t bad_rois = 0;                //!< camera_roi_m not finite or off [-10, 10] m (previous kept)
  std::uint64_t watchdog_ticks = 0;          //!< wall clock: ticks at 0 N, the last command too old
  std::uint64_t amplifier_clamps = 0;        //!< forces the amplifier clamped to its limit
  std::uint64_t command_timeouts = 0;        //!< lock-step: ~command_wait_s passed without the command
  std::uint64_t foreign_commands = 0;        //!< from another node than the controller (ignored)
  std::uint64_t limit_switch_ticks = 0;      //!< ticks a limit switch cut an outward force
  std::uint64_t acks_beyond = 0;             //!< acks counting more measurements than were sent (clamped)
  double max_timer_lateness_s = 0.0;         //!< wall-clock mode: worst tick-timer lateness [s]
  std::uint64_t late_ticks = 0;              //!< wall-clock mode: ticks woken more than one period late
  std::uint64_t commands_dropped = 0;        //!< wall-clock mode: the command queue was full
  double wall_time_s = 0.0;                  //!< from tick 0 to the last force [s]
};

class TableSimRos {
 public:
  //! Not real-time safe.  Reads the parameters (ROS_FATAL and throws
  //! poi_motion::ConfigError on a bad one), builds the machine, advertises,
  //! subscribes and starts waiting for the peers (controller; vision node on
  //! the full machine) for at most ~start_timeout_s.
  TableSimRos(ros::NodeHandle nh, ros::NodeHandle pnh);
  ~TableSimRos();
  TableSimRos(const TableSimRos&) = delete;
  TableSimRos& operator=(const TableSimRos&) = delete;

  //! Accessors lock the state; safe from any thread.
  bool done() const;
  bool failed() const;  //!< gave up before tick 0 (no controller within ~start_timeout_s)
  TableSimStats stats() const;
  const poi_motion::Scenario& scenario() const { return sc_; }
  std::uint64_t seed() const { return seed_; }
  const TableSimOptions& options() const { return opt_; }

 private:
  struct InFlight {
    std::uint64_t seq;          //!< 1-based capture order of the published frames
    std::int64_t capture_tick;  //!< its capture
    poi_motion::VisionMeasurement::Ptr synthetic;  //!< synthetic machine: the measurement to publish then
    bool probe = false;         //!< published to a silent vision node, not waited for
  };
  static constexpr std::uint64_t kMaxConsecutiveLate = 2;  //!< write-offs in a row: the vision node is silent
  static constexpr std::uint64_t kProbeEvery = 10;         //!< frames between probes of a silent one

  static TableSimOptions read_options(const ros::NodeHandle& pnh);

  // Callbacks: each locks the state and calls one member function.
  void on_command(const ros::MessageEvent<poi_motion::ForceCommand const>& ev);
  void on_ack(const std_msgs::UInt64::ConstPtr& msg);
  void on_ack_timeout(const ros::WallTimerEvent& ev);
  void on_start_poll(const ros::WallTimerEvent& ev);
  static bool on_wall_tick(void* self, std::uint64_t n, double lateness_s);
  void on_shutdown_timer(const ros::WallTimerEvent& ev);
  void on_recorder_ready(const std_msgs::Bool::ConstPtr& msg);
  void on_vision_measurement(const poi_motion::VisionMeasurement::ConstPtr& msg);
  void on_pace_timer(const ros::WallTimerEvent& ev);
  void on_command_watch(const ros::WallTimerEvent& ev);  //!< lock-step: a command that never comes
  void on_recorder_closed(const std_msgs::UInt64::ConstPtr& msg);
  void on_evaluator_ready(const std_msgs::Bool::ConstPtr& msg);
  void on_evaluation_done(const std_msgs::UInt64::ConstPtr& msg);

  //! Whether each peer of lifecycle_ (in add_peer order) is connected now.
  std::vector<bool> peers_present() const;
  void poll_peers();  //!< start tick 0 when everyone is connected, or give up after ~start_timeout_s
  void start_run();
  //! Steps 1-2: starts tick k, publishes its frame, computes the acks needed.
  void begin_tick(std::int64_t k);
  //! Step 2-3: publishes encoder k when the acks are in (lock-step), else arms the timeout.
  void try_advance();
  void publish_encoder(const ros::Time& clock);
  //! Step 4: applies the force of the tick in flight; true when the run is over.
  bool end_tick(double force_n, bool have_command, std::uint64_t command_tick);
  void publish_diagnostics();
  void handle_command(const poi_motion::ForceCommand& cmd);
  void handle_ack(std::uint64_t count);
  void handle_ack_timeout();  //!< writes the missing measurements off as late and goes on
  void wall_tick(double lateness_s);  //!< wall-clock mode: ends the tick in flight, starts the next
  TableSimStats current_stats() const;  //!< stats_ with the schedule's counters
  static double wall_now_s() { return ros::WallTime::now().toSec(); }
  void finish();
  //! Publishes the frame (full machine) or makes the synthetic measurement
  //! (`held`, published at its release); false when no frame could be taken.
  bool publish_frame(const poi_motion::Capture& cap, const ros::Time& stamp, poi_motion::VisionMeasurement::Ptr* held);
  void publish_tf(double encoder_m, const ros::Time& stamp);
  void take_roi(double roi_m);  //!< the camera's next ROI centre, if plausible (else counted, previous kept)
  void publish_truth(const ros::Time& stamp, bool end_of_run = false);
  void log_table() const;
  ros::Time tick_stamp(std::int64_t k) const;  //!< lock-step: k h (the machine's time_s()); wall clock: t0 + k h

  // Configuration.
  ros::NodeHandle nh_, pnh_;
  std::uint64_t seed_ = 1;
  poi_motion::Scenario sc_;
  TableSimOptions opt_;
  bool full_ = false;
  bool use_sim_time_ = false;  //!< /use_sim_time: this node drives /clock
  int ticks_per_die_ = 0;
  std::int64_t total_ticks_ = 0;

  // Simulation state (guarded by mutex_).
  mutable std::mutex mutex_;
  std::unique_ptr<poi_motion::SimulatedMachine> machine_;
  cv::Mat frame_;
  //! Start handshake and end of the run; the lock-step tick schedule (both ROS-free, sim/lockstep.hpp).
  std::unique_ptr<poi_motion::RunLifecycle> lifecycle_;
  std::unique_ptr<poi_motion::LockstepScheduler> schedule_;
  std::size_t recorder_closer_ = 0, evaluator_closer_ = 0;
  std::int64_t k_ = -1;                  //!< tick in flight
  double camera_roi_m_ = 0.0;            //!< ForceCommand(k-1).camera_roi_m
  std::uint64_t frames_captured_ = 0;    //!< frames the camera took so far
  poi_motion::ReleaseQueue<InFlight> in_flight_{256};  //!< published, release tick not reached
  bool failed_ = false;
  bool recorder_ready_ = false;
  bool vision_was_up_ = true;
  ros::WallTime encoder_out_wall_;      //!< lock-step: when the encoder of the tick in flight went out
  bool encoder_resent_ = false;         //!< and whether it went out again
  std::uint64_t consecutive_late_ = 0;  //!< ack timeouts in a row with a write-off (reset by any measurement)
  bool evaluator_ready_ = false;
  ros::WallTime start_wall_;
  //! Wall-time log throttles.
  ros::WallTime last_late_warning_, last_stale_warning_, last_bad_force_warning_, last_start_info_,
      last_foreign_warning_;
  std::string commander_;  //!< the node whose commands are applied (~controller_node, or the first)
  bool have_command_ = false;
  poi_motion::ForceCommand last_command_;  //!< wall-clock mode: the latest one
  TableSimStats stats_;
  std::vector<geometry_msgs::TransformStamped> tf_;

  // ROS handles, declared last so they go first (no callback outlives the state).
  ros::Publisher clock_pub_, encoder_pub_, measurement_pub_, truth_pub_;
  ros::Publisher applied_pub_, diagnostics_pub_, release_pub_, accel_pub_;
  std::unique_ptr<image_transport::ImageTransport> it_;
  image_transport::CameraPublisher image_pub_;
  std::unique_ptr<tf2_ros::TransformBroadcaster> tf_broadcaster_;
  std::unique_ptr<tf2_ros::StaticTransformBroadcaster> static_tf_;  //!< world -> camera (the camera's pose)
  ros::Subscriber command_sub_, ack_sub_, recorder_ready_sub_, recorder_closed_sub_,
      vision_watch_sub_, evaluator_ready_sub_, evaluation_done_sub_;
  ros::WallTimer ack_timer_, start_timer_, shutdown_timer_, pace_timer_, command_watch_timer_;
  //! Wall-clock mode: a command on its way from its callback to the loop.
  struct CommandIn {
    std::uint64_t tick;
    double force_n;
    double camera_roi_m;
  };
  std::unique_ptr<poi_motion::SpscQueue<CommandIn>> command_q_;
  std::atomic<std::uint64_t> ack_in_{0};       //!< wall clock: the latest vision/ack count
  std::uint64_t last_ack_in_ = 0;              //!< the loop's: the count last handled
  bool controller_answered_ = false;           //!< wall clock: tick 0's command came (the machine ticks)
  std::uint64_t tick0_sent_ = 0;               //!< wall clock: tick 0's encoder sample sent so far
  static constexpr std::uint64_t kTick0ResendTicks = 40;  //!< wall clock: tick 0 again every 5 ms until answered
  std::atomic<bool> vision_answered_{false};   //!< wall clock: a measurement came since the last tick
  std::unique_ptr<ros::CallbackQueue> command_queue_;  //!< wall clock: the commands' own queue
  std::unique_ptr<RealtimeSpinner> command_spinner_;  //!< its thread, SCHED_FIFO io_rt_priority
  // Wall-clock mode: the machine's real-time loop (stopped and joined first).
  std::unique_ptr<poi_motion::RealtimeLoop> rt_;
  std::thread rt_thread_;
  ros::Time start_ros_;  //!< ROS time of tick 0
  std::atomic<std::uint64_t> callback_errors_{0};  //!< exceptions caught in callbacks (guard_callback)
};

}  // namespace poi_motion_ros
