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
//             ~wall_clock (bool, default false): measure the tick period jitter
//             and the deadline misses (callback time > h_encoder) on the wall clock;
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
// Threading: the callbacks lock one mutex (uncontended in a single-threaded
// spinner), so a multi-threaded callback queue is safe too.  The core tick
// allocates nothing; the wrapper allocates the published messages.
#pragma once

#include <atomic>

#include <chrono>
#include <cstdint>
#include <mutex>
#include <vector>

#include <ros/ros.h>

#include <poi_motion/VisionMeasurement.h>

#include <actionlib/server/simple_action_server.h>
#include <poi_motion/EncoderSample.h>
#include <poi_motion/ForceCommand.h>
#include <sensor_msgs/JointState.h>
#include <poi_motion/PlaceDiesAction.h>
#include <std_srvs/Trigger.h>

#include "poi_motion/experiment/closed_loop.hpp"

namespace poi_motion_ros {

class ControllerRos {
 public:
  //! Not real-time safe.  Loads and validates the parameters, builds the
  //! controller, advertises and subscribes.  Throws (ConfigError,
  //! std::runtime_error) with a message naming the parameter on bad input.
  ControllerRos(ros::NodeHandle nh, ros::NodeHandle pnh);

  //! The core controller (read it only while no callback runs).
  const poi_motion::PoiController& controller() const { return ctl_; }
  //! VisionMeasurement messages received so far.
  std::uint64_t measurements_received() const;
  //! Encoder samples processed so far.
  std::uint64_t ticks() const;

 private:
  using Clock = std::chrono::steady_clock;

  static constexpr std::size_t kPeriodRing = 8192;      //!< wall-clock tick periods kept (~1 s at 8 kHz)

  ControllerRos(ros::NodeHandle nh, ros::NodeHandle pnh, const poi_motion::Scenario& sc);

  void on_encoder(const poi_motion::EncoderSampleConstPtr& msg);
  void on_joint_state(const sensor_msgs::JointStateConstPtr& msg);
  void on_measurement(const poi_motion::VisionMeasurementConstPtr& msg);
  //! Hands a FOUND, finite measurement to the core; returns the received count to acknowledge.
  std::uint64_t handle_measurement(const poi_motion::VisionMeasurement& m);
  //! One encoder sample: gap filling, step, outputs.
  void handle_encoder(const poi_motion::EncoderSample& e, Clock::time_point arrival);
  //! Runs the core tick k (the measurements received so far are fused); returns the force [N].
  double step(std::uint64_t k, double z_encoder_m);
  void publish_outputs(const poi_motion::EncoderSample& e, double u_n);
  void record_period(Clock::time_point arrival);
  void publish_diagnostics(std::uint64_t k);
  //! controller/supervisor when the supervisor's state or reason changed (at tick k).
  void publish_supervisor(std::uint64_t k, bool force = false);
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
  void track_job(std::uint64_t k);
  std::unique_ptr<ActionServer> action_;
  bool goal_job_ = false;              //!< the job came from a goal (the result goes to it)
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

  mutable std::mutex mutex_;           //!< guards everything below
  std::uint64_t received_ = 0;         //!< VisionMeasurement messages received
  std::uint64_t next_tick_ = 0;        //!< tick the next encoder sample should carry
  std::uint64_t encoder_gaps_ = 0;     //!< ticks run without their encoder sample
  std::uint64_t encoder_stale_ = 0;    //!< old or repeated encoder samples ignored
  std::uint64_t measurements_rejected_ = 0;  //!< FOUND measurements with an implausible field
  std::uint64_t encoder_repeats_ = 0;  //!< the latest sample again: its command re-sent
  poi_motion::ForceCommand::Ptr last_command_;  //!< the answer to the latest sample
  std::uint64_t encoder_jumps_ = 0;    //!< sequence jumps beyond the supervisor's window (not filled)
  std::uint64_t encoder_rejected_ = 0; //!< samples with a non-finite or implausible position (run as missing)
  std::uint64_t bad_stamps_ = 0;       //!< measurements whose stamp gives no control period
  std::uint64_t measurements_no_die_ = 0;  //!< a defined status other than FOUND (no position to fuse)
  std::uint64_t joint_states_refused_ = 0;  //!< joint_states without the axis, or with a stamp before the first
  std::string joint_name_;             //!< ~joint_name
  double camera_x_m_ = 0.0;            //!< ~camera_x_m: world x of the camera frame's origin (calibration)
  bool have_clock_ = false;            //!< the first encoder sample has come
  std::uint64_t clock_tick_ = 0;       //!< its tick
  ros::Time clock_stamp_;              //!< and its stamp

  std::uint64_t window_start_tick_ = 0;   //!< first tick of the diagnostics window
  std::uint64_t window_fused_start_ = 0;  //!< frames_fused at its start

  std::vector<double> periods_s_;         //!< wall-clock ring of tick periods [s], kPeriodRing
  std::vector<double> periods_scratch_s_; //!< for percentiles, preallocated
  std::size_t period_next_ = 0;           //!< next slot of the ring
  std::size_t period_count_ = 0;          //!< filled slots
  Clock::time_point last_arrival_{};      //!< previous encoder callback (wall clock)
  bool have_last_arrival_ = false;        //!< a period can be measured
  std::uint64_t deadline_misses_ = 0;     //!< callbacks that took longer than h_encoder
  double max_callback_s_ = 0.0;           //!< longest callback [s] since start

  ros::WallTimer ack_poll_timer_;         //!< until vision/ack is advertised (last: stopped first)
  std::atomic<std::uint64_t> callback_errors_{0};  //!< exceptions caught in callbacks (guard_callback)
};

}  // namespace poi_motion_ros
