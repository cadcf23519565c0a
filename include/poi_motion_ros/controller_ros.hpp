// ROS wrapper of the fixed-step controller: estimator (multi-rate Kalman
// filter), PID and ILC feedforward at h_encoder (poi_motion::PoiController).
//
// Subscribes  encoder (poi_motion/EncoderSample), one per tick k (the default:
//             fixed size, allocation-free, and its sequence number shows a lost
//             sample), or with ~encoder_type joint_state: joint_states
//             (sensor_msgs/JointState, position of ~joint_name or the first joint;
//             the tick follows from the stamp on the first sample's clock);
//             vision/measurement (poi_motion/VisionMeasurement).
// Publishes   vision/ack (std_msgs/UInt64): the number of VisionMeasurement messages
//             received so far, at once on every one (after it is stored); advertised
//             only once vision/measurement has a publisher connected to this node,
//             so the simulator, which starts when it sees the ack publisher, does
//             not release a measurement the controller cannot receive yet;
//             command (poi_motion/ForceCommand; the simulator applies it) and state_estimate
//             (poi_motion/StateEstimate), one each per encoder sample;
//             controller/task (poi_motion/ControllerTask) when it begins a die of its job;
// Action      controller/place_dies (poi_motion/PlaceDiesAction): a job as a goal
//             (the dies' nominal offsets); feedback at every die change (die,
//             estimate, sigma, mode); the result per die (estimated end error and
//             its sigma, frames fused, flags); a new goal replaces the running job
//             from the next tick, a cancel ends it (the die being placed is held).
//             /diagnostics (diagnostic_msgs/DiagnosticArray) every
//             ~diagnostics_period_s of simulated time.
// Parameters  the scenario (~scenario_file, ~machine, ~seed: load_scenario_from_params;
//             ~machine must match the simulator's: it selects R_v);
//             ~wall_clock (bool, default false): run the controller on its own
//             real-time loop (below) instead of in the encoder callback;
//             ~rt_priority (int in [0, 99], default 80; 0 = normal scheduling),
//             ~rt_cpu (int in [-1, 1023], default -1 = not pinned),
//             ~max_encoder_gap_ticks (int in [1, 1e6], default: the scenario's
//             supervisor.max_encoder_gap_ticks, 8): the supervisor's window of
//             missing encoder samples (and of sequence gaps filled encoder-less);
//             ~rt_lock_memory (bool, default true): the loop thread's SCHED_FIFO
//             priority, CPU and mlockall, each granted or refused with a warning
//             that says why (poi_motion::RealtimeLoop);
//             ~diagnostics_period_s (double in [0, 1e6], default 0.1; 0 = none);
//             ~job ("scenario" or "goal", default "scenario"): the job at start, the
//             scenario's dies in order, or none until an action goal brings one
//             (then `command` is advertised only once there is a job, so a
//             lock-step simulator does not start before);
//             ~camera_x_m (double in [-10, 10] m, default 0): the camera's pose, the
//             world x of the camera frame's origin (its optical axis); a
//             measurement's world position is camera_x_m + x_m.
//
// The controller owns the job: the scenario's dies (their count, pitch and
// iteration length; never their offsets), placed in order, one per
// iteration counted on its own ticks (PoiController::start_job).  A
// measurement is handed to the core on arrival (push_measurement: its world
// position camera_x_m + x_m, and its capture time k h with k the control
// period its stamp falls in on the encoder's clock) and fused at the next tick from its capture
// time, relative to the die the controller was placing then; so a lock-step
// ROS run equals the single-process run bit for bit.  Lock-step contract with
// the simulator: before it publishes encoder k it waits until vision/ack has
// counted every measurement the simulation released by tick k.
// A gap in the encoder ticks is filled with encoder-less ticks (the estimator
// predicts), so the filter's clock stays on the simulator's; an old or repeated
// tick is ignored.  Both are counted and logged.
//
// Wall-clock mode (~wall_clock true): the controller ticks on a thread of
// its own (poi_motion::RealtimeLoop: absolute deadlines every h_encoder on
// CLOCK_MONOTONIC, SCHED_FIFO when granted), the way a drive's control loop
// runs, and the topics are its hardware interface.  The encoder and
// measurement callbacks check every field and push the sample into a
// lock-free queue (full: dropped and counted).  The loop runs the machine's
// ticks, each once and in order (the encoder is the clock: its tick t is the
// machine's tick t): at each deadline every sample that came is run in order,
// a gap in the ticks without samples first; a period that brings none waits
// for the next sample until it is ~encoder_wait_ticks periods overdue by the
// cadence of the samples before it, then runs that tick without it (counted);
// a sample that comes after its tick ran is late (counted) and answered with
// the command that tick produced.  It hands the measurements to the
// core with their capture stamps (the control period whose encoder sample was
// taken nearest the capture), ticks, and pushes what the tick produced into a
// lock-free queue.  The command goes out first, from a thread of its own
// (SCHED_FIFO ~io_rt_priority, as the sensor callbacks' and roscpp's poll
// thread: realtime_io.hpp); a publisher thread drains the rest: the state
// estimate, the supervisor, the task, the action's feedback and result, and
// /diagnostics with the loop's wake-up lateness (p50 / p99 /
// p99.9 / max), its misses (woken more than one period late) and what the
// operating system granted.  Goals, cancels and controller/reset_fault reach
// the loop through atomics.  Inside the loop: no allocation, no lock, no log
// call, no ROS call.  Stamps are ROS time, the machine's: a tick is stamped
// with its sample's stamp (without one, the latest sample's advanced by the
// ticks since).  The loop starts
// with the first encoder sample; until a later tick comes (the simulator holds
// its first until answered) and once the job is done, no tick runs without
// its sample.
//
// Threading otherwise: the callbacks lock one mutex (uncontended in a
// single-threaded spinner), so a multi-threaded callback queue is safe too;
// the real-time loop never takes it.  The core tick allocates nothing; the
// wrapper allocates the published messages (off the loop in wall-clock mode).
#pragma once

#include <semaphore.h>

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include <ros/ros.h>
#include <ros/callback_queue.h>
#include <ros/spinner.h>

#include <poi_motion/VisionMeasurement.h>

#include <actionlib/server/simple_action_server.h>
#include <poi_motion/EncoderSample.h>
#include <poi_motion/ForceCommand.h>
#include <sensor_msgs/JointState.h>
#include <poi_motion/PlaceDiesAction.h>
#include <std_srvs/Trigger.h>

#include "poi_motion/experiment/closed_loop.hpp"
#include "poi_motion/rt/realtime_loop.hpp"
#include "poi_motion/rt/spsc_queue.hpp"
#include "poi_motion_ros/realtime_io.hpp"

namespace poi_motion_ros {

class ControllerRos {
 public:
  //! Not real-time safe.  Loads and validates the parameters, builds the
  //! controller, advertises and subscribes.  Throws (ConfigError,
  //! std::runtime_error) with a message naming the parameter on bad input.
  ControllerRos(ros::NodeHandle nh, ros::NodeHandle pnh);
  //! Stops the real-time loop and the publisher thread (wall-clock mode).
  ~ControllerRos();
  ControllerRos(const ControllerRos&) = delete;
  ControllerRos& operator=(const ControllerRos&) = delete;

  //! The core controller (read it only while no callback runs).
  const poi_motion::PoiController& controller() const { return ctl_; }
  //! VisionMeasurement messages received so far.
  std::uint64_t measurements_received() const;
  //! Encoder samples processed so far.
  std::uint64_t ticks() const;

 private:
  //! The supervisor as one tick left it.
  struct SupervisorView {
    poi_motion::SupervisorState state = poi_motion::SupervisorState::kOk;
    poi_motion::SupervisorReason reason = poi_motion::SupervisorReason::kNone;
    double value = 0.0, limit = 0.0;
    std::uint64_t transitions = 0, learning_skipped = 0;
  };
  //! Everything a tick leaves for the publishing side: every output (the
  //! command, the state estimate, the supervisor, the task, the job's
  //! feedback and result, the diagnostics) is made from this, in the tick's
  //! callback (lock-step) or on the publisher thread (wall-clock mode).
  struct TickSnapshot {
    std::uint64_t k = 0;             //!< the tick, on the machine's clock (wall clock: the loop's + the first sample's)
    std::uint64_t encoder_tick = 0;  //!< the encoder sample it answers (the machine's tick)
    ros::Time stamp;                 //!< of the command and the state estimate (the sample's, or the loop's tick)
    ros::Time tick_stamp;            //!< of the task and the supervisor (k h in lock-step; the loop's tick)
    double previous_tick_s = 0.0;    //!< wall-clock mode: how long the loop's previous tick took [s]
    double encoder_age_s = -1.0;     //!< wall-clock mode: the new sample's age when the tick took it [s]
                                     //!< (ROS time now less its stamp); < 0: no new sample
    bool outputs = true;             //!< command and state estimate (false: a gap filled encoder-less)
    bool command = true;             //!< the command too (wall clock: a new encoder sample came)
    double force_n = 0.0, roi_m = 0.0;
    double table_m = 0.0, velocity_m_per_s = 0.0, bias_m = 0.0, z_hat_m = 0.0, r_m = 0.0, ff_n = 0.0;
    std::array<double, 9> covariance{};
    double innovation_m = 0.0, nis = 0.0;
    poi_motion::EstimatorDiagnostics est;
    SupervisorView sup;
    std::uint64_t updates_refused = 0, inbox_dropped = 0;
    std::uint64_t job_generation = 0;  //!< which job (wall-clock mode: goals reach the loop later)
    int die = -1;                      //!< current job die (0-based; -1: none)
    std::uint32_t job_size = 0;
    double die_nominal_m = 0.0;
    bool job_done = false;
  };
  //! An encoder sample on its way into the loop.
  struct EncoderIn {
    std::uint64_t tick;
    double position_m;  //!< NaN: refused (run as a missing sample)
    double stamp_s;
  };
  //! A measurement on its way into the loop: its capture stamp (ROS time) and world x.
  struct MeasurementIn {
    double stamp_s;
    double position_m;
  };

  static constexpr std::size_t kStampRing = 512;  //!< loop ticks whose encoder stamp is kept (64 ms at 8 kHz)

  ControllerRos(ros::NodeHandle nh, ros::NodeHandle pnh, const poi_motion::Scenario& sc);

  TickSnapshot snapshot(std::uint64_t k, double u_n, const ros::Time& stamp, const ros::Time& tick_stamp) const;
  SupervisorView supervisor_view() const;
  //! What tick s produced, published (any thread but the loop).
  void publish_tick(const TickSnapshot& s);
  //! Wall-clock mode: the loop thread's body and the publisher thread's.
  static bool loop_step(void* self, std::uint64_t n, double lateness_s);
  bool loop_tick(std::uint64_t period, double lateness_s);
  //! Runs the machine's tick loop_next_tick_ (with its sample `in`, or without: have false).
  void loop_run_tick(bool have, const EncoderIn& in);
  void publisher_main();
  void start_realtime(const ros::NodeHandle& pnh);
  //! Plausibility of a measurement (lock-step and wall-clock); false: counted and refused.
  bool measurement_fields_ok(const poi_motion::VisionMeasurement& m);
  //! Plausibility of an encoder position: the position, or NaN (counted).
  double checked_position(std::uint64_t tick, double position_m);

  void on_encoder(const poi_motion::EncoderSampleConstPtr& msg);
  void on_joint_state(const sensor_msgs::JointStateConstPtr& msg);
  void on_measurement(const poi_motion::VisionMeasurementConstPtr& msg);
  //! Hands a FOUND, finite measurement to the core; returns the received count to acknowledge.
  std::uint64_t handle_measurement(const poi_motion::VisionMeasurement& m);
  //! One encoder sample: gap filling, step, outputs.
  void handle_encoder(const poi_motion::EncoderSample& e);
  //! Runs the core tick k (the measurements received so far are fused); returns the force [N].
  double step(std::uint64_t k, double z_encoder_m);
  void publish_outputs(const TickSnapshot& s);
  void publish_diagnostics(const TickSnapshot& s);
  //! controller/supervisor when the supervisor's state or reason changed (at tick k).
  void publish_supervisor(std::uint64_t k, const SupervisorView& v, const ros::Time& stamp, bool force = false);
  void publish_task(const TickSnapshot& s);
  bool on_reset_fault(std_srvs::Trigger::Request& req, std_srvs::Trigger::Response& res);
  //! Advertises vision/ack once measurement_sub_ has a publisher (then stops).
  void on_ack_poll(const ros::WallTimerEvent&);

  ros::NodeHandle nh_;                 //!< topics
  ros::NodeHandle pnh_;                //!< parameters
  poi_motion::PoiController ctl_;      //!< estimator, PID, ILC
  double h_encoder_s_ = 0.0;           //!< base period [s]
  bool wall_clock_ = false;            //!< ~wall_clock
  std::uint64_t diagnostics_ticks_ = 0;  //!< ticks between diagnostics; 0 = none

  ros::Subscriber encoder_sub_;        //!< encoder
  ros::Subscriber measurement_sub_;    //!< vision/measurement
  ros::Publisher ack_pub_;             //!< vision/ack
  ros::Publisher force_pub_;           //!< command
  ros::Publisher state_pub_;           //!< state_estimate
  ros::Publisher task_pub_;            //!< controller/task
  int published_die_ = -1;             //!< job die of the last controller/task

  // The job as an action (callbacks on the node's queue: no thread of its own).
  using ActionServer = actionlib::SimpleActionServer<poi_motion::PlaceDiesAction>;
  void on_goal();
  void on_preempt();
  void advertise_command();
  //! After each tick: a die of the job ended -> its result entry, feedback; the job done -> the result.
  void track_job(const TickSnapshot& s);
  std::unique_ptr<ActionServer> action_;
  bool goal_job_ = false;              //!< the job came from a goal (the result goes to it)
  std::uint64_t goal_generation_ = 0;  //!< the goal's job (wall-clock mode: its snapshots only)
  poi_motion::PlaceDiesResult result_; //!< filled die by die
  int tracked_die_ = -1;               //!< job die of the previous tick
  std::uint64_t fused_at_die_start_ = 0, slips_at_die_start_ = 0;
  double last_error_m_ = 0.0, last_sigma_m_ = 0.0; //!< the previous tick's end error and sigma
  std::uint64_t last_fused_ = 0, last_slips_ = 0;  //!< and its counts
  bool last_vision_lost_ = false;
  ros::Publisher diagnostics_pub_;     //!< /diagnostics
  ros::Publisher supervisor_pub_;      //!< controller/supervisor (latched)
  ros::ServiceServer reset_srv_;       //!< controller/reset_fault
  poi_motion::SupervisorState sup_state_ = poi_motion::SupervisorState::kOk;
  poi_motion::SupervisorReason sup_reason_ = poi_motion::SupervisorReason::kNone;

  mutable std::mutex mutex_;           //!< guards the lock-step state and the job tracking (never the loop)
  std::atomic<std::uint64_t> received_{0};         //!< VisionMeasurement messages received
  std::uint64_t next_tick_ = 0;        //!< tick the next encoder sample should carry (lock-step)
  std::atomic<std::uint64_t> encoder_gaps_{0};     //!< ticks run without their encoder sample
  std::atomic<std::uint64_t> encoder_stale_{0};    //!< old or repeated encoder samples ignored
  std::atomic<std::uint64_t> measurements_rejected_{0};  //!< FOUND measurements with an implausible field
  std::atomic<std::uint64_t> encoder_repeats_{0};  //!< the latest sample again: its command re-sent
  poi_motion::ForceCommand::Ptr last_command_;  //!< the answer to the latest sample
  std::atomic<std::uint64_t> encoder_jumps_{0};    //!< sequence jumps beyond the supervisor's window (not filled)
  std::atomic<std::uint64_t> encoder_rejected_{0}; //!< samples with a non-finite or implausible position (run as missing)
  std::atomic<std::uint64_t> bad_stamps_{0};       //!< measurements whose stamp gives no control period
  std::atomic<std::uint64_t> measurements_no_die_{0};  //!< a defined status other than FOUND (no position to fuse)
  std::atomic<std::uint64_t> joint_states_refused_{0};  //!< joint_states without the axis, or with a stamp before the first
  std::string joint_name_;             //!< ~joint_name
  double camera_x_m_ = 0.0;            //!< ~camera_x_m: world x of the camera frame's origin (calibration)
  bool have_clock_ = false;            //!< the first encoder sample has come
  std::uint64_t clock_tick_ = 0;       //!< its tick
  ros::Time clock_stamp_;              //!< and its stamp

  std::uint64_t window_start_tick_ = 0;   //!< first tick of the diagnostics window
  std::uint64_t window_fused_start_ = 0;  //!< frames_fused at its start

  // Wall-clock mode: the real-time loop and its lock-free paths.
  std::unique_ptr<ros::CallbackQueue> sensor_queue_;  //!< the sensor callbacks' (wall clock)
  std::unique_ptr<RealtimeSpinner> sensor_spinner_;     //!< their thread, SCHED_FIFO ~io_rt_priority
  //! A command on its way from the loop to its publisher thread.
  struct CommandOut {
    ros::Time stamp;
    std::uint64_t tick;
    double force_n, roi_m;
  };
  std::unique_ptr<RealtimeOutbox<CommandOut>> command_outbox_;  //!< SCHED_FIFO ~io_rt_priority
  std::atomic<bool> command_advertised_{false};                //!< force_pub_ is set (once)
  int io_priority_ = 0;                                        //!< ~io_rt_priority
  bool poll_rt_ = false;                                       //!< ~rt_poll_thread
  std::unique_ptr<poi_motion::RealtimeLoop> rt_;
  std::unique_ptr<poi_motion::SpscQueue<EncoderIn>> encoder_q_;
  std::unique_ptr<poi_motion::SpscQueue<MeasurementIn>> measurement_q_;
  std::unique_ptr<poi_motion::SpscQueue<TickSnapshot>> telemetry_q_;
  std::thread rt_thread_, publisher_thread_;
  sem_t publisher_wake_;
  std::atomic<bool> publisher_quit_{false};
  // The loop thread's own state.  The loop runs the machine's ticks, each
  // once and in order: its tick t is the machine's tick t (the encoder is the
  // clock), whatever the transport did to the samples on their way.
  bool loop_started_ = false;           //!< the first encoder sample has come
  bool loop_machine_ticking_ = false;   //!< a later tick has come (the machine no longer holds its first)
  std::uint64_t loop_first_tick_ = 0;   //!< the machine's tick of the first sample
  std::uint64_t loop_next_tick_ = 0;    //!< the machine's tick the loop runs next
  std::uint64_t loop_k_ = 0;            //!< ticks run (loop_next_tick_ - loop_first_tick_)
  std::uint64_t loop_last_encoder_tick_ = 0;  //!< the newest tick run with its sample
  bool loop_have_encoder_ = false;
  std::uint64_t loop_rx_tick_ = 0;      //!< the newest sample received (run or late) ...
  std::uint64_t loop_rx_period_ = 0;    //!< ... and the loop period it came in
  std::uint64_t loop_pushed_tick_ = 0;  //!< the newest tick whose command went out
  bool loop_pushed_ = false;
  std::uint64_t loop_stamp_tick_ = 0;   //!< the newest tick run with its sample ...
  double loop_stamp_s_ = 0.0;           //!< ... and its stamp [s] (ROS time)
  std::uint64_t loop_job_generation_ = 0;
  std::array<double, kStampRing> loop_encoder_stamp_s_{};  //!< stamp of the encoder sample tick k used
  std::array<CommandOut, kStampRing> loop_commands_{};     //!< the command tick t produced, at t % kStampRing
  int encoder_wait_ticks_ = 2;          //!< ~encoder_wait_ticks: periods a sample is waited for past its cadence
  // Requests into the loop (any thread -> the loop).
  std::atomic<std::vector<double>*> pending_job_{nullptr};
  std::atomic<std::uint64_t> pending_generation_{0};
  std::atomic<bool> stop_requested_{false};
  std::atomic<int> reset_request_{0};   //!< 1: asked; the loop answers 2 (reset) or 3 (the fault persists)
  std::unique_ptr<poi_motion::SpscQueue<std::vector<double>*>> retired_jobs_;  //!< freed off the loop
  // Counted by the loop, read by the publisher.
  std::atomic<std::uint64_t> periods_without_encoder_{0}, loop_ticks_{0};
  std::atomic<std::uint64_t> ticks_overdue_{0};  //!< ticks run without their sample (waited for in vain)
  std::atomic<std::uint64_t> encoder_late_{0};   //!< samples that came after their tick ran without them
  std::unique_ptr<poi_motion::SpscQueue<float>> period_lateness_q_;  //!< every period's wake-up lateness [s]
  // The publisher thread's.
  std::unique_ptr<poi_motion::LatencyHistogram> lateness_;
  std::unique_ptr<poi_motion::LatencyHistogram> encoder_age_;  //!< of each sample when the loop took it
  std::uint64_t loop_misses_ = 0;
  double loop_longest_tick_s_ = 0.0;
  double loop_previous_tick_s_ = 0.0;   //!< the loop thread's
  ros::WallTimer ack_poll_timer_;         //!< until vision/ack is advertised (last: stopped first)
  std::atomic<std::uint64_t> callback_errors_{0};  //!< exceptions caught in callbacks (guard_callback)
};

}  // namespace poi_motion_ros
