#include "poi_motion_ros/controller_ros.hpp"

#include "poi_motion_ros/callback_guard.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

#include <boost/make_shared.hpp>
#include <ros/callback_queue.h>
#include <diagnostic_msgs/DiagnosticArray.h>
#include <poi_motion/ControllerTask.h>
#include <poi_motion/ForceCommand.h>
#include <poi_motion/StateEstimate.h>
#include <poi_motion/SupervisorStatus.h>
#include <std_msgs/UInt64.h>

#include "poi_motion/statistics.hpp"
#include "poi_motion/validation.hpp"
#include "poi_motion_ros/diagnostics.hpp"
#include "poi_motion_ros/params.hpp"

namespace poi_motion_ros {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kAckPollS = 0.01;  // vision/measurement connection check until vision/ack is advertised
constexpr std::size_t kMaxGoalDies = 100000;  // the most dies a goal may list

}  // namespace

namespace {

// The scenario, with the controller's own overrides of it.
poi_motion::Scenario controller_scenario(const ros::NodeHandle& pnh) {
  poi_motion::Scenario sc = load_scenario_from_params(pnh);
  // ~max_encoder_gap_ticks: the supervisor's encoder window.  Lock-step runs
  // never miss a sample; a wall-clock run over ROS transport on a machine
  // without a real-time kernel sees stalls of a few ms (experiment.launch
  // gives 80 ticks, 10 ms, there).
  sc.supervisor.max_encoder_gap_ticks = optional_param(pnh, "max_encoder_gap_ticks", sc.supervisor.max_encoder_gap_ticks,
                                                       "an integer", 1, 1000000);
  // ~encoder_gate_um: the estimator's encoder plausibility gate.  In the
  // wall-clock mode a command reaches the machine late now and then (after a
  // stall the machine held the previous force, or its watchdog's 0 N), and the
  // model's prediction is then off by tens to hundreds of um: experiment.launch
  // widens the gate to 1 mm there (a glitch of a read head is still caught).
  sc.estimator.encoder_gate_m =
      1e-6 * optional_param(pnh, "encoder_gate_um", sc.estimator.encoder_gate_m * 1e6, "a number of um", 0.0, 1e6);
  sc.validate();
  return sc;
}

}  // namespace

ControllerRos::ControllerRos(ros::NodeHandle nh, ros::NodeHandle pnh)
    : ControllerRos(nh, pnh, controller_scenario(pnh)) {}

ControllerRos::ControllerRos(ros::NodeHandle nh, ros::NodeHandle pnh, const poi_motion::Scenario& sc)
    : nh_(nh), pnh_(pnh), ctl_(sc.controller_params()), h_encoder_s_(sc.h_encoder_s) {
  const std::string encoder_type = optional_param<std::string>(pnh_, "encoder_type", "sample", "a string");
  if (encoder_type != "sample" && encoder_type != "joint_state") {
    throw poi_motion::ConfigError(pnh_.resolveName("encoder_type") + " = '" + encoder_type +
                                  "': must be 'sample' (poi_motion/EncoderSample on encoder) or 'joint_state' "
                                  "(sensor_msgs/JointState on joint_states)");
  }
  joint_name_ = optional_param<std::string>(pnh_, "joint_name", "", "a string");
  const std::string job = optional_param<std::string>(pnh_, "job", "scenario", "a string");
  if (job != "scenario" && job != "goal") {
    throw poi_motion::ConfigError(pnh_.resolveName("job") + " = '" + job + "': must be 'scenario' or 'goal'");
  }
  if (job == "scenario") ctl_.start_job(sc.die_nominals_m());  // the scenario's dies, in order
  wall_clock_ = optional_param(pnh_, "wall_clock", false, "a bool");
  camera_x_m_ = optional_param(pnh_, "camera_x_m", 0.0, "a number of metres", -10.0, 10.0);
  const double diag_period_s = optional_param(pnh_, "diagnostics_period_s", 0.1, "a number of seconds", 0.0, 1e6);
  const long long diag_ticks = diag_period_s > 0.0 ? std::max(1LL, std::llround(diag_period_s / h_encoder_s_)) : 0;
  diagnostics_ticks_ = static_cast<std::uint64_t>(diag_ticks);
  ctl_.reserve_job(kMaxGoalDies);  // a goal's job then starts without allocating (on the loop, in wall-clock mode)

  if (job == "scenario") advertise_command();
  state_pub_ = nh_.advertise<poi_motion::StateEstimate>("state_estimate", 10000);
  task_pub_ = nh_.advertise<poi_motion::ControllerTask>("controller/task", 1000, /*latch=*/true);
  supervisor_pub_ = nh_.advertise<poi_motion::SupervisorStatus>("controller/supervisor", 100, /*latch=*/true);
  reset_srv_ = nh_.advertiseService("controller/reset_fault", &ControllerRos::on_reset_fault, this);
  publish_supervisor(0, supervisor_view(), ros::Time(0.0), /*force=*/true);  // latched: a late subscriber sees the state
  if (diagnostics_ticks_ > 0) diagnostics_pub_ = nh_.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
  // Lock-step: every message is waited for, so Nagle's algorithm would only add delay.
  const ros::TransportHints hints = ros::TransportHints().tcpNoDelay();
  // Wall-clock mode: the sensors on a callback queue and thread of their own,
  // so a sample reaches the loop's queue without waiting behind the other
  // callbacks of the process (a nodelet manager's are all on one queue).
  ros::NodeHandle snh(nh_);
  if (wall_clock_) {
    sensor_queue_ = std::make_unique<ros::CallbackQueue>();
    snh.setCallbackQueue(sensor_queue_.get());
  }
  measurement_sub_ = snh.subscribe("vision/measurement", 1000, &ControllerRos::on_measurement, this, hints);
  if (encoder_type == "sample") {
    encoder_sub_ = snh.subscribe("encoder", 1000, &ControllerRos::on_encoder, this, hints);
  } else {
    encoder_sub_ = snh.subscribe("joint_states", 1000, &ControllerRos::on_joint_state, this, hints);
  }
  // vision/ack waits for a connected vision/measurement publisher: the
  // simulator takes the ack publisher for "the controller is up", and the
  // first measurement must not leave the vision node before this node is
  // connected to it (it would be lost, and the run would no longer be the
  // single-process one; seen in 1 of 5 node-mode runs).
  ack_poll_timer_ = nh_.createWallTimer(ros::WallDuration(kAckPollS), &ControllerRos::on_ack_poll, this);
  action_ = std::make_unique<ActionServer>(nh_, "controller/place_dies", false);
  action_->registerGoalCallback([this] { on_goal(); });
  action_->registerPreemptCallback([this] { on_preempt(); });
  action_->start();
  ROS_INFO("controller: %s, h_encoder %.6g ms, fusion %s, bias %s, %s", sc.name.c_str(), h_encoder_s_ * 1e3,
           poi_motion::to_string(sc.estimator.fusion), poi_motion::to_string(sc.estimator.bias),
           wall_clock_ ? "wall clock (its own real-time loop)" : "lock-step on the encoder");
  if (wall_clock_) start_realtime(pnh_);
}

ControllerRos::~ControllerRos() {
  sensor_spinner_.reset();  // stopped and joined
  encoder_sub_.shutdown();
  measurement_sub_.shutdown();
  if (rt_) rt_->stop();
  if (rt_thread_.joinable()) rt_thread_.join();
  command_outbox_.reset();  // after the loop, which pushes into it: its last commands go out first
  publisher_quit_.store(true, std::memory_order_release);
  if (publisher_thread_.joinable()) {
    sem_post(&publisher_wake_);
    publisher_thread_.join();
    sem_destroy(&publisher_wake_);
  }
  delete pending_job_.exchange(nullptr);
  std::vector<double>* j = nullptr;
  while (retired_jobs_ && retired_jobs_->pop(j)) delete j;
}

void ControllerRos::advertise_command() {
  if (force_pub_) return;
  force_pub_ = nh_.advertise<poi_motion::ForceCommand>("command", 100);
  command_advertised_.store(true, std::memory_order_release);  // the command thread may use it from now on
}

void ControllerRos::on_goal() {
  guard_callback("controller", "goal", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto goal = action_->acceptNewGoal();
    try {
      if (goal->die_nominal_m.size() > kMaxGoalDies) {
        throw poi_motion::ConfigError("goal.die_nominal_m (length) = " + std::to_string(goal->die_nominal_m.size()) +
                                      ": must list at most " + std::to_string(kMaxGoalDies) + " dies");
      }
      if (wall_clock_) {
        // Checked here; the loop takes it at its next tick (start_job then
        // allocates nothing) and the list is freed off the loop.
        poi_motion::PoiController::validate_job(goal->die_nominal_m);
        goal_generation_ = pending_generation_.fetch_add(1, std::memory_order_acq_rel) + 1;
        delete pending_job_.exchange(new std::vector<double>(goal->die_nominal_m), std::memory_order_acq_rel);
      } else {
        ctl_.start_job(goal->die_nominal_m);  // validates: at least one die, every offset finite
      }
    } catch (const std::exception& e) {
      ROS_ERROR("controller: job refused: %s", e.what());
      action_->setAborted(poi_motion::PlaceDiesResult(), e.what());
      return;
    }
    goal_job_ = true;
    result_ = poi_motion::PlaceDiesResult();
    tracked_die_ = -1;
    published_die_ = -1;
    ROS_INFO("controller: job of %zu dies accepted (controller/place_dies)", goal->die_nominal_m.size());
    advertise_command();
  });
}

void ControllerRos::on_preempt() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (wall_clock_) {
    stop_requested_.store(true, std::memory_order_release);
  } else {
    ctl_.stop_job();
  }
  if (goal_job_) {
    goal_job_ = false;
    action_->setPreempted(result_, "cancelled after " + std::to_string(result_.dies_done) + " dies");
  }
}

// ---------------------------------------------------------------------------
// What a tick produced.

ControllerRos::SupervisorView ControllerRos::supervisor_view() const {
  const poi_motion::Supervisor& s = ctl_.supervisor();
  SupervisorView v;
  v.state = s.state();
  v.reason = s.reason();
  v.value = s.reason_value();
  v.limit = s.reason_limit();
  v.transitions = s.transitions();
  v.learning_skipped = ctl_.learning_skipped();
  return v;
}

ControllerRos::TickSnapshot ControllerRos::snapshot(std::uint64_t k, double u_n, const ros::Time& stamp,
                                                    const ros::Time& tick_stamp) const {
  const poi_motion::MultiRateKalmanFilter& kf = ctl_.estimator();
  TickSnapshot s;
  s.k = k;
  s.encoder_tick = k;
  s.stamp = stamp;
  s.tick_stamp = tick_stamp;
  s.force_n = u_n;
  s.roi_m = ctl_.roi_request_m();
  s.table_m = kf.table_position_m();
  s.velocity_m_per_s = kf.state()(1);
  s.bias_m = kf.poi_offset_m();
  const poi_motion::MultiRateKalmanFilter::Mat& P = kf.covariance();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) s.covariance[static_cast<std::size_t>(3 * r + c)] = P(r, c);
  }
  s.z_hat_m = ctl_.z_hat_m();
  s.r_m = ctl_.r_m();
  s.ff_n = ctl_.feedforward_n();
  s.innovation_m = kf.last_vision_outcome().innovation_m;
  s.nis = kf.last_vision_outcome().nis;
  s.est = kf.diagnostics();
  s.sup = supervisor_view();
  s.updates_refused = ctl_.updates_refused();
  s.inbox_dropped = ctl_.inbox_dropped();
  s.die = ctl_.current_die();
  s.job_size = static_cast<std::uint32_t>(ctl_.job_size());
  s.die_nominal_m = ctl_.die_nominal_m();
  s.job_done = ctl_.job_done();
  return s;
}

void ControllerRos::publish_tick(const TickSnapshot& s) {
  // Wall-clock mode: the command first (the machine waits for it).  Lock-step:
  // the order the single-process run's peers were built on.
  if (wall_clock_ && s.outputs) publish_outputs(s);  // (the command only if a new sample came)
  publish_supervisor(s.k, s.sup, s.tick_stamp);
  publish_task(s);
  track_job(s);
  if (!wall_clock_ && s.outputs) publish_outputs(s);
  if (s.outputs && diagnostics_ticks_ > 0 && s.k + 1 - window_start_tick_ >= diagnostics_ticks_) publish_diagnostics(s);
}

void ControllerRos::publish_task(const TickSnapshot& s) {
  if (s.die == published_die_) return;
  // A die of the job began at this tick: say so (what the controller does,
  // for an evaluator, an operator or a camera that follows the job).
  published_die_ = s.die;
  auto t = boost::make_shared<poi_motion::ControllerTask>();
  t->header.stamp = s.tick_stamp;
  t->header.frame_id = "table";
  t->tick = s.k;
  t->die = static_cast<std::uint32_t>(published_die_ + 1);
  t->dies = s.job_size;
  t->die_nominal_m = s.die_nominal_m;
  t->target_m = ctl_.params().target_m;
  t->iteration_s = ctl_.params().iteration_s;
  task_pub_.publish(t);
}

void ControllerRos::track_job(const TickSnapshot& s) {
  // Lock-step: the encoder callback holds mutex_ already; wall-clock mode:
  // the publisher thread against the goal callbacks.
  std::unique_lock<std::mutex> lock(mutex_, std::defer_lock);
  if (wall_clock_) lock.lock();
  // A goal's job only (wall-clock mode: the loop takes a goal at its next
  // tick, so snapshots of the job before it may still come).
  if (wall_clock_ && goal_job_ && s.job_generation != goal_generation_) return;
  const int die = s.die;
  // A die's result entry is what the controller believes after its last tick.
  const auto end_entry = [this]() {
    if (tracked_die_ < 0 || result_.end_error_m.size() != static_cast<std::size_t>(tracked_die_)) return;
    result_.end_error_m.push_back(last_error_m_);
    result_.end_sigma_m.push_back(last_sigma_m_);
    result_.frames_fused.push_back(static_cast<std::uint32_t>(last_fused_ - fused_at_die_start_));
    std::string flags;
    if (last_vision_lost_) flags = "vision lost";
    if (last_slips_ > slips_at_die_start_) flags += std::string(flags.empty() ? "" : ", ") + "slip";
    result_.flags.push_back(flags);
    result_.dies_done = static_cast<std::uint32_t>(result_.end_error_m.size());
  };
  if (die != tracked_die_) {
    end_entry();  // the die tracked until the previous tick ended there
    tracked_die_ = die;
    fused_at_die_start_ = last_fused_;
    slips_at_die_start_ = last_slips_;
    if (goal_job_ && die >= 0) {
      poi_motion::PlaceDiesFeedback f;
      f.die = static_cast<std::uint32_t>(die + 1);
      f.z_hat_m = s.z_hat_m;
      f.sigma_m = last_sigma_m_;
      f.mode = s.est.mode;
      action_->publishFeedback(f);
    }
  }
  const std::array<double, 9>& P = s.covariance;
  last_error_m_ = s.z_hat_m - ctl_.params().target_m;
  last_sigma_m_ = std::sqrt(std::max(0.0, P[0] + 2.0 * P[2] + P[8]));  // of x + b
  last_fused_ = s.est.frames_fused;
  last_slips_ = s.est.slip_alarms;
  last_vision_lost_ = s.est.vision_lost;
  if (s.job_done) {
    end_entry();  // the last die ended with this tick (or the job was stopped)
    if (goal_job_) {
      goal_job_ = false;
      action_->setSucceeded(result_, "placed " + std::to_string(result_.dies_done) + " dies");
    }
  }
}

std::uint64_t ControllerRos::measurements_received() const { return received_.load(); }

std::uint64_t ControllerRos::ticks() const {
  if (wall_clock_) return loop_ticks_.load();
  std::lock_guard<std::mutex> lock(mutex_);
  return next_tick_;
}

// ---------------------------------------------------------------------------
// The sensors.

void ControllerRos::on_measurement(const poi_motion::VisionMeasurementConstPtr& msg) {
  guard_callback("controller", "measurement", &callback_errors_, [&] {
    if (wall_clock_) {
      // Checked here, handed to the loop through its queue (full: counted).
      ++received_;
      if (measurement_fields_ok(*msg)) {
        const double stamp_s = msg->header.stamp.toSec();
        measurement_q_->push({stamp_s, camera_x_m_ + msg->x_m});
      }
      auto ack = boost::make_shared<std_msgs::UInt64>();
      ack->data = received_.load();
      if (ack_pub_) ack_pub_.publish(ack);
      return;
    }
    std::lock_guard<std::mutex> lock(mutex_);
    auto ack = boost::make_shared<std_msgs::UInt64>();
    ack->data = handle_measurement(*msg);
    // Not advertised yet: the simulator does not start before it is.
    if (ack_pub_) ack_pub_.publish(ack);
  });
}

void ControllerRos::on_ack_poll(const ros::WallTimerEvent&) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (ack_pub_ || measurement_sub_.getNumPublishers() == 0) return;
  ack_pub_ = nh_.advertise<std_msgs::UInt64>("vision/ack", 100);
  ack_poll_timer_.stop();
  ROS_INFO("controller: connected to a vision/measurement publisher; vision/ack advertised");
}

void ControllerRos::on_encoder(const poi_motion::EncoderSampleConstPtr& msg) {
  guard_callback("controller", "encoder", &callback_errors_, [&] {
    if (wall_clock_) {
      encoder_q_->push({msg->tick, checked_position(msg->tick, msg->position_m), msg->header.stamp.toSec()});
      return;
    }
    std::lock_guard<std::mutex> lock(mutex_);
    handle_encoder(*msg);
  });
}

void ControllerRos::on_joint_state(const sensor_msgs::JointStateConstPtr& msg) {
  guard_callback("controller", "joint_state", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    // The axis: ~joint_name, or the first joint.
    std::size_t i = 0;
    if (!joint_name_.empty()) {
      i = static_cast<std::size_t>(std::find(msg->name.begin(), msg->name.end(), joint_name_) - msg->name.begin());
    }
    if (i >= msg->position.size()) {
      ++joint_states_refused_;
      ROS_WARN_THROTTLE(1.0, "controller: joint_states without a position for joint '%s' (%zu names, %zu positions): "
                        "refused (%llu so far)", joint_name_.c_str(), msg->name.size(), msg->position.size(),
                        static_cast<unsigned long long>(joint_states_refused_.load()));
      return;
    }
    // JointState has no sequence number: the sample's period follows from its
    // stamp on the first sample's clock.
    poi_motion::EncoderSample e;
    e.header = msg->header;
    if (!have_clock_) {
      e.tick = 0;
      if (wall_clock_) {  // the loop keeps its own clock; this one only numbers the samples
        have_clock_ = true;
        clock_tick_ = 0;
        clock_stamp_ = e.header.stamp;
      }
    } else {
      const double ticks = std::round((msg->header.stamp.toSec() - clock_stamp_.toSec()) / h_encoder_s_);
      if (!(ticks >= 0.0 && ticks < 1e15)) {
        ++joint_states_refused_;
        return;
      }
      e.tick = clock_tick_ + static_cast<std::uint64_t>(ticks);
    }
    e.position_m = msg->position[i];
    if (wall_clock_) {
      encoder_q_->push({e.tick, checked_position(e.tick, e.position_m), e.header.stamp.toSec()});
      return;
    }
    handle_encoder(e);
  });
}

bool ControllerRos::measurement_fields_ok(const poi_motion::VisionMeasurement& m) {
  if (m.status > poi_motion::VisionMeasurement::STATUS_BAD_IMAGE) {
    ++measurements_rejected_;
    ROS_WARN_THROTTLE(1.0, "controller: vision measurement refused: status = %u (accepted: 0 FOUND .. 4 BAD_IMAGE) "
                      "(%llu refused so far)", static_cast<unsigned>(m.status),
                      static_cast<unsigned long long>(measurements_rejected_.load()));
    return false;
  }
  if (m.status != poi_motion::VisionMeasurement::STATUS_FOUND) {
    ++measurements_no_die_;
    return false;
  }
  // Every field plausible: a camera's field of view is millimetres (|x_m| <= 1 m
  // is generous), sigma and confidence as the message defines them.
  if (!(std::fabs(m.x_m) <= 1.0) || !(m.sigma_m >= 0.0 && m.sigma_m <= 1.0) ||
      !(m.confidence >= 0.0 && m.confidence <= 1.0)) {
    ++measurements_rejected_;
    ROS_WARN_THROTTLE(1.0, "controller: vision measurement refused: x_m = %g (accepted: [-1, 1] m), sigma_m = %g "
                      "([0, 1] m), confidence = %g ([0, 1]) (%llu refused so far)", m.x_m, m.sigma_m, m.confidence,
                      static_cast<unsigned long long>(measurements_rejected_.load()));
    return false;
  }
  if (!std::isfinite(m.header.stamp.toSec())) {
    ++bad_stamps_;
    return false;
  }
  return true;
}

double ControllerRos::checked_position(std::uint64_t tick, double position_m) {
  // Finite and plausible (|x| <= 1 km is any machine's travel), else the
  // sample counts as missing (the estimator predicts; the supervisor faults
  // when too many go missing in a row).
  if (std::fabs(position_m) <= 1e3) return position_m;
  ++encoder_rejected_;
  ROS_WARN_THROTTLE(1.0, "controller: encoder tick %llu: position_m = %g is not finite or outside [-1000, 1000] m: "
                    "run as a missing sample (%llu so far)", static_cast<unsigned long long>(tick), position_m,
                    static_cast<unsigned long long>(encoder_rejected_.load()));
  return kNaN;
}

std::uint64_t ControllerRos::handle_measurement(const poi_motion::VisionMeasurement& m) {
  const std::uint64_t received = ++received_;
  if (!measurement_fields_ok(m)) return received;
  // The control period the capture falls in, from the stamps: the encoder's
  // clock (its first sample's tick and stamp) and h.
  // In doubles: ros::Time's difference throws beyond its 32-bit range.
  const double since_s = have_clock_ ? m.header.stamp.toSec() - clock_stamp_.toSec() : m.header.stamp.toSec();
  const double ticks = std::round(since_s / h_encoder_s_);
  if (!std::isfinite(ticks) || std::fabs(ticks) > 1e15) {
    ++bad_stamps_;
    return received;
  }
  const std::int64_t k = static_cast<std::int64_t>(have_clock_ ? clock_tick_ : 0) + static_cast<std::int64_t>(ticks);
  // Exactly run_closed_loop's capture time t = k * h and world position; the
  // core takes the die the controller was placing at that tick.
  ctl_.push_measurement(static_cast<double>(k) * h_encoder_s_, camera_x_m_ + m.x_m);
  return received;
}

void ControllerRos::handle_encoder(const poi_motion::EncoderSample& e) {
  if (last_command_ && e.tick + 1 == next_tick_ && e.tick == last_command_->tick) {
    // The latest sample again (a machine that did not get our answer sends
    // it once more): the same answer, nothing run twice.
    ++encoder_repeats_;
    if (force_pub_) force_pub_.publish(last_command_);
    return;
  }
  if (e.tick < next_tick_) {
    ++encoder_stale_;
    ROS_WARN_THROTTLE(1.0, "controller: encoder tick %llu after tick %llu: old or repeated, ignored (%llu so far)",
                      static_cast<unsigned long long>(e.tick), static_cast<unsigned long long>(next_tick_ - 1),
                      static_cast<unsigned long long>(encoder_stale_.load()));
    return;
  }
  if (!have_clock_) {
    have_clock_ = true;
    clock_tick_ = e.tick;
    clock_stamp_ = e.header.stamp;
  }
  const double position_m = checked_position(e.tick, e.position_m);
  if (e.tick > next_tick_) {
    // A short gap (lost samples, at most the supervisor's window) is run
    // encoder-less so the filter's clock stays on the machine's; a longer one
    // is a sequence jump: never looped over, the supervisor faults on it.
    const std::uint64_t gap = e.tick - next_tick_;
    const std::uint64_t window = static_cast<std::uint64_t>(ctl_.params().supervisor.max_encoder_gap_ticks);
    if (gap <= window) {
      ROS_WARN_THROTTLE(1.0, "controller: encoder ticks %llu..%llu missing: run encoder-less",
                        static_cast<unsigned long long>(next_tick_), static_cast<unsigned long long>(e.tick - 1));
      while (next_tick_ < e.tick) {
        step(next_tick_, kNaN);
        ++encoder_gaps_;
      }
    } else {
      // Refused, counted, and a supervisor fault; the controller's clock stays
      // where it was, so the genuine samples go on being answered (with the
      // safe stop's force) and a forged sample cannot capture the clock.
      ++encoder_jumps_;
      ROS_ERROR_THROTTLE(1.0, "controller: encoder tick %llu after tick %llu: a jump of %llu ticks (window %llu); "
                         "refused (%llu jumps so far)", static_cast<unsigned long long>(e.tick),
                         static_cast<unsigned long long>(next_tick_ - 1), static_cast<unsigned long long>(gap),
                         static_cast<unsigned long long>(window), static_cast<unsigned long long>(encoder_jumps_.load()));
      ctl_.report_fault(poi_motion::SupervisorReason::kEncoderJump, static_cast<double>(gap),
                        static_cast<double>(window));
      const std::uint64_t at = next_tick_ > 0 ? next_tick_ - 1 : 0;
      publish_supervisor(at, supervisor_view(), ros::Time(static_cast<double>(at) * h_encoder_s_));
      return;
    }
  }
  const double u = ctl_.tick(position_m, e.tick);
  TickSnapshot snap = snapshot(e.tick, u, e.header.stamp, ros::Time(static_cast<double>(e.tick) * h_encoder_s_));
  next_tick_ = e.tick + 1;
  publish_tick(snap);
}

double ControllerRos::step(std::uint64_t k, double z_encoder_m) {
  // A tick without its encoder sample (a gap filled): no command goes out.
  const double u = ctl_.tick(z_encoder_m, k);
  const ros::Time t(static_cast<double>(k) * h_encoder_s_);
  TickSnapshot snap = snapshot(k, u, t, t);
  snap.outputs = false;
  next_tick_ = k + 1;
  publish_tick(snap);
  return u;
}

// ---------------------------------------------------------------------------
// The outputs.

namespace {

//! The command answering encoder tick `tick`.
poi_motion::ForceCommand::Ptr make_command(const ros::Time& stamp, std::uint64_t tick, double force_n, double roi_m) {
  auto cmd = boost::make_shared<poi_motion::ForceCommand>();
  cmd->header.stamp = stamp;
  cmd->header.frame_id = "table";
  cmd->tick = tick;
  cmd->force_n = force_n;
  cmd->camera_roi_m = roi_m;
  return cmd;
}

}  // namespace

void ControllerRos::publish_outputs(const TickSnapshot& s) {
  auto cmd = make_command(s.stamp, s.encoder_tick, s.force_n, s.roi_m);
  // No job yet (~job goal): nothing to command.  Wall-clock mode: each
  // encoder sample is answered once; a period without a new one sends no
  // command (the drive holds the last).
  // (Wall-clock mode: the loop's command thread publishes it, command_outbox_.)
  if (!wall_clock_ && force_pub_ && s.command) force_pub_.publish(cmd);
  last_command_ = cmd;

  auto st = boost::make_shared<poi_motion::StateEstimate>();
  st->header.stamp = cmd->header.stamp;
  st->header.frame_id = "table";
  st->tick = s.k;
  st->position_m = s.table_m;
  st->velocity_m_per_s = s.velocity_m_per_s;
  st->bias_m = s.bias_m;
  for (std::size_t i = 0; i < 9; ++i) st->covariance[i] = s.covariance[i];
  st->z_hat_m = s.z_hat_m;
  st->mode = s.est.mode;
  st->innovation_m = s.innovation_m;
  st->nis = s.nis;
  st->measurements_received = received_.load();
  st->reference_m = s.r_m;
  st->feedforward_n = s.ff_n;
  st->force_n = s.force_n;
  state_pub_.publish(st);
}

void ControllerRos::publish_supervisor(std::uint64_t k, const SupervisorView& v, const ros::Time& stamp, bool force) {
  if (!force && v.state == sup_state_ && v.reason == sup_reason_) return;
  const bool fault_began = v.state == poi_motion::SupervisorState::kFault && sup_state_ != v.state;
  sup_state_ = v.state;
  sup_reason_ = v.reason;
  auto m = boost::make_shared<poi_motion::SupervisorStatus>();
  m->header.stamp = stamp;
  m->header.frame_id = "table";
  m->state = static_cast<std::uint8_t>(v.state);
  m->reason = poi_motion::to_string(v.reason);
  m->value = v.value;
  m->limit = v.limit;
  m->safe_stop = poi_motion::to_string(ctl_.supervisor().params().safe_stop);
  m->transitions = v.transitions;
  m->learning_skipped = v.learning_skipped;
  supervisor_pub_.publish(m);
  if (fault_began) {
    ROS_ERROR("controller: supervisor fault at tick %llu: %s (%g, limit %g); safe stop; the job waits for "
              "controller/reset_fault", static_cast<unsigned long long>(k), m->reason.c_str(), m->value, m->limit);
  }
}

bool ControllerRos::on_reset_fault(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  if (wall_clock_) {
    // The loop owns the controller: it resets at its next tick and answers.
    int expected = 0;
    if (!reset_request_.compare_exchange_strong(expected, 1)) {
      res.success = false;
      res.message = "a reset is already being done";
      return true;
    }
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(1);
    int answer = 1;
    while ((answer = reset_request_.load(std::memory_order_acquire)) == 1 && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
    if (answer == 1) {
      // The loop is not ticking (no encoder): withdraw the request, unless it was just taken.
      if (reset_request_.compare_exchange_strong(answer, 0)) {
        res.success = false;
        res.message = "the real-time loop is not running (no encoder sample yet, or the job is done)";
        return true;
      }
      answer = reset_request_.load();
    }
    reset_request_.store(0, std::memory_order_release);
    res.success = answer == 2;
    res.message = res.success ? "reset: the die is planned again from where the table is"
                              : "the fault condition persists";
    ROS_INFO("controller: controller/reset_fault: %s", res.message.c_str());
    return true;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  const poi_motion::SupervisorState before = ctl_.supervisor().state();
  res.success = ctl_.reset_fault();
  if (res.success) {
    res.message = before == poi_motion::SupervisorState::kFault || before == poi_motion::SupervisorState::kStopped
                      ? "reset: the die is planned again from where the table is"
                      : "no fault to reset";
    const std::uint64_t at = next_tick_ > 0 ? next_tick_ - 1 : 0;
    publish_supervisor(at, supervisor_view(), ros::Time(static_cast<double>(at) * h_encoder_s_), true);
  } else {
    res.message = std::string("the fault condition persists: ") + poi_motion::to_string(ctl_.supervisor().reason());
  }
  ROS_INFO("controller: controller/reset_fault: %s", res.message.c_str());
  return true;
}

void ControllerRos::publish_diagnostics(const TickSnapshot& s) {
  const std::uint64_t k = s.k;
  const poi_motion::EstimatorDiagnostics& d = s.est;
  const double window_s = static_cast<double>(k + 1 - window_start_tick_) * h_encoder_s_;
  const double rate_hz = window_s > 0.0 ? static_cast<double>(d.frames_fused - window_fused_start_) / window_s : 0.0;

  diagnostic_msgs::DiagnosticStatus st;
  st.name = "poi_motion controller";
  st.hardware_id = "poi_motion";
  if (d.vision_lost) {
    const std::int64_t since_ticks = d.last_fused_capture_tick >= 0
                                         ? static_cast<std::int64_t>(k) - d.last_fused_capture_tick
                                         : static_cast<std::int64_t>(k) + 1;
    const double since_s = static_cast<double>(since_ticks) * h_encoder_s_;
    st.level = diagnostic_msgs::DiagnosticStatus::WARN;
    st.message = "encoder-only: no camera frame for " + diag_number(since_s * 1e3) + " ms";
  } else {
    st.level = diagnostic_msgs::DiagnosticStatus::OK;
    st.message = "fusing camera frames";
  }
  st.values.push_back(diag_kv("tick", std::to_string(k)));
  st.values.push_back(diag_kv("vision rate [Hz]", diag_number(rate_hz)));
  st.values.push_back(diag_kv("measurements received", std::to_string(received_.load())));
  st.values.push_back(diag_kv("frames fused", std::to_string(d.frames_fused)));
  st.values.push_back(diag_kv("frames gated", std::to_string(d.frames_gated)));
  st.values.push_back(diag_kv("frames stale die", std::to_string(d.frames_stale_die)));
  st.values.push_back(diag_kv("frames too old", std::to_string(d.frames_too_old)));
  st.values.push_back(diag_kv("vision_lost", d.vision_lost ? "true" : "false"));
  st.values.push_back(diag_kv("slip alarms", std::to_string(d.slip_alarms)));
  st.values.push_back(diag_kv("mode", std::to_string(d.mode)));
  st.values.push_back(diag_kv("encoder gaps", std::to_string(encoder_gaps_.load())));
  st.values.push_back(diag_kv("encoder stale", std::to_string(encoder_stale_.load())));
  st.values.push_back(diag_kv("measurements with a bad stamp", bad_stamps_.load()));
  st.values.push_back(diag_kv("measurements without a die", measurements_no_die_.load()));
  st.values.push_back(diag_kv("frames from the future", d.frames_from_future));
  st.values.push_back(diag_kv("frames not finite", d.frames_non_finite));
  st.values.push_back(diag_kv("frames out of order", d.frames_out_of_order));
  st.values.push_back(diag_kv("frames duplicate", d.frames_duplicate));
  st.values.push_back(diag_kv("frames queue full", d.frames_queue_full));
  st.values.push_back(diag_kv("measurements dropped (inbox full)", s.inbox_dropped));
  st.values.push_back(diag_kv("joint states refused", joint_states_refused_.load()));
  st.values.push_back(diag_kv("encoder jumps", encoder_jumps_.load()));
  st.values.push_back(diag_kv("measurements refused", measurements_rejected_.load()));
  st.values.push_back(diag_kv("encoder repeats answered", encoder_repeats_.load()));
  st.values.push_back(diag_kv("callback errors", callback_errors_.load()));
  st.values.push_back(diag_kv("encoder samples rejected", encoder_rejected_.load()));
  st.values.push_back(diag_kv("encoder samples gated (implausible jump)", d.encoder_gated));
  st.values.push_back(diag_kv("encoder re-anchors", d.encoder_reanchors));
  const SupervisorView& sup = s.sup;
  st.values.push_back(diag_kv("supervisor state", poi_motion::to_string(sup.state)));
  st.values.push_back(diag_kv("supervisor reason", poi_motion::to_string(sup.reason)));
  st.values.push_back(diag_kv("supervisor transitions", sup.transitions));
  st.values.push_back(diag_kv("learning skipped", sup.learning_skipped));
  st.values.push_back(diag_kv("ILC updates refused", s.updates_refused));
  if (sup.state == poi_motion::SupervisorState::kFault || sup.state == poi_motion::SupervisorState::kStopped) {
    st.level = diagnostic_msgs::DiagnosticStatus::ERROR;
    st.message = std::string("supervisor ") + poi_motion::to_string(sup.state) + ": " +
                 poi_motion::to_string(sup.reason) + " (" + diag_number(sup.value) + ", limit " +
                 diag_number(sup.limit) + ")";
  }
  if (wall_clock_) {
    // The real-time loop: how late it woke (every tick since the start), its
    // misses, what the system granted, and what its queues dropped.
    const poi_motion::LatencyHistogram& h = *lateness_;
    const double us = 1e6;
    st.values.push_back(diag_kv("loop ticks", loop_ticks_.load()));
    st.values.push_back(diag_kv("loop lateness p50 [us]", diag_number(h.percentile_s(50.0) * us)));
    st.values.push_back(diag_kv("loop lateness p99 [us]", diag_number(h.percentile_s(99.0) * us)));
    st.values.push_back(diag_kv("loop lateness p99.9 [us]", diag_number(h.percentile_s(99.9) * us)));
    st.values.push_back(diag_kv("loop lateness max [us]", diag_number(h.max_s() * us)));
    st.values.push_back(diag_kv("loop lateness samples", h.count()));
    st.values.push_back(diag_kv("deadline misses", loop_misses_));
    st.values.push_back(diag_kv("loop longest tick [us]", diag_number(loop_longest_tick_s_ * us)));
    // The machine's samples: how old each was when a tick took it (its
    // stamp is the machine's tick time, so this is the sensor path's latency).
    const poi_motion::LatencyHistogram& a = *encoder_age_;
    st.values.push_back(diag_kv("encoder age p50 [us]", diag_number(a.percentile_s(50.0) * us)));
    st.values.push_back(diag_kv("encoder age p99 [us]", diag_number(a.percentile_s(99.0) * us)));
    st.values.push_back(diag_kv("encoder age max [us]", diag_number(a.max_s() * us)));
    st.values.push_back(diag_kv("periods without an encoder sample", periods_without_encoder_.load()));
    st.values.push_back(diag_kv("ticks run without their sample (overdue)", ticks_overdue_.load()));
    st.values.push_back(diag_kv("encoder samples after their tick (late)", encoder_late_.load()));
    st.values.push_back(diag_kv("lateness dropped", period_lateness_q_->dropped()));
    st.values.push_back(diag_kv("encoder queue dropped", encoder_q_->dropped()));
    st.values.push_back(diag_kv("measurement queue dropped", measurement_q_->dropped()));
    st.values.push_back(diag_kv("telemetry dropped", telemetry_q_->dropped()));
    st.values.push_back(diag_kv("commands dropped (outbox full)", command_outbox_->dropped()));
    if (rt_->grant_known()) {
      const poi_motion::RealtimeGrant& g = rt_->grant();
      st.values.push_back(diag_kv("SCHED_FIFO", g.fifo));
      st.values.push_back(diag_kv("CPU pinned", g.affinity));
      st.values.push_back(diag_kv("memory locked", g.memory_locked));
      if (!g.notes.empty()) st.values.push_back(diag_kv("real-time refusals", g.notes));
    }
    const IoGrant pg = poll_thread_grant();
    st.values.push_back(diag_kv("io threads SCHED_FIFO", io_priority_ > 0 && sensor_spinner_->grant().fifo &&
                                                              command_outbox_->grant().fifo && (!poll_rt_ || pg.fifo)));
    if (loop_misses_ > 0 && st.level == diagnostic_msgs::DiagnosticStatus::OK) {
      st.level = diagnostic_msgs::DiagnosticStatus::WARN;
      st.message = std::to_string(loop_misses_) + " deadline misses (ticks woken more than one period late)";
    }
  }
  diagnostic_msgs::DiagnosticArray arr;
  arr.header.stamp = ros::Time::now();
  arr.status.push_back(st);
  diagnostics_pub_.publish(arr);

  window_start_tick_ = k + 1;
  window_fused_start_ = d.frames_fused;
}

// ---------------------------------------------------------------------------
// Wall-clock mode: the real-time loop and the publisher thread.

void ControllerRos::start_realtime(const ros::NodeHandle& pnh) {
  poi_motion::RealtimeOptions ro;
  ro.period_s = h_encoder_s_;
  ro.priority = optional_param(pnh, "rt_priority", 80, "an integer", 0, 99);
  ro.cpu = optional_param(pnh, "rt_cpu", -1, "an integer", -1, 1023);
  ro.lock_memory = optional_param(pnh, "rt_lock_memory", true, "a bool");
  ro.periods = 0;  // until the node ends
  ro.thread_name = "poi_ctl_loop";
  rt_ = std::make_unique<poi_motion::RealtimeLoop>(ro);
  encoder_q_ = std::make_unique<poi_motion::SpscQueue<EncoderIn>>(256);
  measurement_q_ = std::make_unique<poi_motion::SpscQueue<MeasurementIn>>(256);
  telemetry_q_ = std::make_unique<poi_motion::SpscQueue<TickSnapshot>>(8192);  // ~1 s at 8 kHz
  retired_jobs_ = std::make_unique<poi_motion::SpscQueue<std::vector<double>*>>(16);
  lateness_ = std::make_unique<poi_motion::LatencyHistogram>();
  period_lateness_q_ = std::make_unique<poi_motion::SpscQueue<float>>(65536);  // 8 s at 8 kHz
  encoder_wait_ticks_ = optional_param(pnh, "encoder_wait_ticks", 2, "an integer", 0, 1000);
  encoder_age_ = std::make_unique<poi_motion::LatencyHistogram>();
  // The threads that carry the samples in and the command out run
  // SCHED_FIFO below the loop (realtime_io.hpp says why): the sensor
  // callbacks' and the command's, and with ~rt_poll_thread roscpp's poll
  // thread (off by default: it also writes every telemetry message of the
  // process to other processes, at 8 kHz a CPU's worth in node mode).  The
  // telemetry's publisher thread keeps normal scheduling.
  io_priority_ = optional_param(pnh, "io_rt_priority", default_io_priority(ro.priority), "an integer", 0, 99);
  poll_rt_ = optional_param(pnh, "rt_poll_thread", false, "a bool");
  if (poll_rt_) raise_poll_thread_priority(io_priority_);
  command_outbox_ = std::make_unique<RealtimeOutbox<CommandOut>>(
      1024, io_priority_, "poi_ctl_cmd", [this](const CommandOut& c) {
        guard_callback("controller", "command publisher", &callback_errors_, [&] {
          if (!command_advertised_.load(std::memory_order_acquire)) return;  // no job yet (~job goal)
          force_pub_.publish(make_command(c.stamp, c.tick, c.force_n, c.roi_m));
        });
      });
  sem_init(&publisher_wake_, 0, 0);
  publisher_thread_ = std::thread([this] { publisher_main(); });
  sensor_spinner_ = std::make_unique<RealtimeSpinner>(sensor_queue_.get(), io_priority_, "poi_ctl_sensors");
  rt_thread_ = std::thread([this] {
    const poi_motion::RealtimeGrant g = rt_->run(&ControllerRos::loop_step, this);
    (void)g;  // reported in /diagnostics from rt_->grant() while it runs
  });
  // Say once what was granted (the loop thread sets it before its first deadline).
  for (int i = 0; i < 200 && !rt_->grant_known(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  if (rt_->grant_known()) {
    const poi_motion::RealtimeGrant& g = rt_->grant();
    if (g.notes.empty()) {
      ROS_INFO("controller: real-time loop at %.0f us: SCHED_FIFO %d%s, memory locked %s", h_encoder_s_ * 1e6,
               ro.priority, ro.cpu >= 0 ? ", pinned" : "", g.memory_locked ? "yes" : "no");
    } else {
      ROS_WARN("controller: real-time loop at %.0f us, best effort where refused: %s", h_encoder_s_ * 1e6,
               g.notes.c_str());
    }
  }
  const IoGrant sg = sensor_spinner_->grant(), cg = command_outbox_->grant();
  if (io_priority_ > 0 && (!sg.fifo || !cg.fifo)) {
    ROS_WARN("controller: sensor and command threads at normal scheduling (SCHED_FIFO %d refused): %s %s",
             io_priority_, sg.notes.c_str(), cg.notes.c_str());
  } else if (io_priority_ > 0) {
    ROS_INFO("controller: sensor and command threads%s at SCHED_FIFO %d", poll_rt_ ? " and roscpp's poll thread" : "",
             io_priority_);
  }
}

bool ControllerRos::loop_step(void* self, std::uint64_t n, double lateness_s) {
  return static_cast<ControllerRos*>(self)->loop_tick(n, lateness_s);
}

// One deadline of the loop thread.  Real-time safe: queues, atomics and the
// core tick only.
//
// The loop runs the machine's ticks, each once and in order, so its tick t
// is the machine's tick t however the samples travelled: every sample that
// came since the last period is run in order (a gap in the ticks is run
// without samples first); a period that brings none waits for the next
// sample until it is ~encoder_wait_ticks periods overdue by the cadence of
// the samples before it, then runs that tick without it (the estimator
// predicts; one tick per period).  A sample that comes after its tick ran is
// late, counted, and answered with the command that tick produced.  Each
// period sends one command, that of its newest tick.
bool ControllerRos::loop_tick(std::uint64_t period, double lateness_s) {
  const auto t_start = std::chrono::steady_clock::now();
  period_lateness_q_->push(static_cast<float>(lateness_s));  // full: counted
  const std::uint64_t jump_window = static_cast<std::uint64_t>(ctl_.params().supervisor.max_encoder_gap_ticks);
  constexpr int kMaxTicksPerPeriod = 256;  // a catch-up is spread over periods beyond this
  int ran = 0;
  bool answer = false, repeat = false;
  std::uint64_t answer_tick = 0;
  EncoderIn e{};
  while (ran < kMaxTicksPerPeriod && encoder_q_->pop(e)) {
    if (!loop_started_) {
      // The machine's first sample starts the loop: its ticks from here on.
      loop_started_ = true;
      loop_first_tick_ = loop_next_tick_ = loop_rx_tick_ = e.tick;
      loop_rx_period_ = period;
      loop_stamp_tick_ = e.tick;
      loop_stamp_s_ = e.stamp_s;  // ROS time (checked at the callback)
    }
    const bool beyond_window = e.tick > loop_next_tick_ && e.tick - loop_next_tick_ > jump_window;
    if (!beyond_window && e.tick > loop_rx_tick_) {
      loop_rx_tick_ = e.tick;
      loop_rx_period_ = period;
    }
    if (e.tick < loop_next_tick_) {
      if (loop_have_encoder_ && e.tick == loop_last_encoder_tick_ && e.tick + 1 == loop_next_tick_) {
        // The latest sample again (a machine that did not get our answer
        // sends it once more, as the simulator does with its first tick):
        // the same answer again.
        if (e.tick == loop_rx_tick_) loop_rx_period_ = period;  // the machine is still there
        encoder_repeats_.fetch_add(1, std::memory_order_relaxed);
        answer = repeat = true;  // sent again even though it went out before
        answer_tick = e.tick;
      } else if (e.tick + kStampRing > loop_next_tick_ && e.tick > loop_last_encoder_tick_ &&
                 (!loop_pushed_ || e.tick > loop_pushed_tick_)) {
        // Its tick ran without it: answered with what that tick produced.
        encoder_late_.fetch_add(1, std::memory_order_relaxed);
        answer = true;
        answer_tick = std::max(answer_tick, e.tick);
      } else {
        encoder_stale_.fetch_add(1, std::memory_order_relaxed);
      }
      continue;
    }
    if (beyond_window) {
      // A jump past the supervisor's window of missing samples: never looped
      // over (a forged tick of 2^63 must not run the loop for ever); refused
      // and counted.  A machine that really jumped sends no more samples the
      // loop can run: its ticks are then overdue, and the supervisor faults.
      encoder_jumps_.fetch_add(1, std::memory_order_relaxed);
      continue;
    }
    while (loop_next_tick_ < e.tick) {  // a gap: its ticks without samples
      ticks_overdue_.fetch_add(1, std::memory_order_relaxed);
      loop_run_tick(false, e);
      ++ran;
    }
    loop_run_tick(true, e);
    ++ran;
    if (e.tick > loop_first_tick_) loop_machine_ticking_ = true;
    answer = true;
    answer_tick = e.tick;
  }
  if (!loop_started_) return true;  // idle until the machine's first sample
  if (ran == 0) {
    periods_without_encoder_.fetch_add(1, std::memory_order_relaxed);
    // The next sample, overdue by the cadence of those before it: its tick
    // runs without it.  Not before the machine ticks (it holds its first
    // tick until it has our answer), nor once the job is done.
    const std::uint64_t expected = loop_rx_tick_ + (period - loop_rx_period_);
    if (loop_machine_ticking_ && !ctl_.job_done() &&
        expected >= loop_next_tick_ + static_cast<std::uint64_t>(encoder_wait_ticks_)) {
      ticks_overdue_.fetch_add(1, std::memory_order_relaxed);
      loop_run_tick(false, e);
    }
  }
  if (answer && (repeat || !loop_pushed_ || answer_tick > loop_pushed_tick_)) {
    const CommandOut& c = loop_commands_[answer_tick % kStampRing];
    if (c.tick == answer_tick) {
      command_outbox_->push(c);  // full: counted
      loop_pushed_ = true;
      loop_pushed_tick_ = answer_tick;
    }
  }
  loop_previous_tick_s_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  sem_post(&publisher_wake_);
  return true;
}

void ControllerRos::loop_run_tick(bool have, const EncoderIn& in) {
  const std::uint64_t t = loop_next_tick_++;
  const std::uint64_t k = loop_k_++;
  // Requests from the other threads, taken at a tick.
  if (std::vector<double>* job = pending_job_.exchange(nullptr, std::memory_order_acq_rel)) {
    ctl_.start_job(*job);  // checked by the goal callback; within reserve_job: no allocation
    loop_job_generation_ = pending_generation_.load(std::memory_order_acquire);
    if (!retired_jobs_->push(job)) pending_job_.store(job);  // freed next time (never seen: 16 slots)
  }
  if (stop_requested_.exchange(false, std::memory_order_acq_rel)) ctl_.stop_job();
  if (reset_request_.load(std::memory_order_acquire) == 1) {
    reset_request_.store(ctl_.reset_fault() ? 2 : 3, std::memory_order_release);
  }
  // The machine's time of tick t: its sample's stamp, or without one that of
  // the latest sample advanced by the ticks since.
  if (have) {
    loop_stamp_tick_ = t;
    loop_stamp_s_ = in.stamp_s;
  }
  const double stamp_s = loop_stamp_s_ + static_cast<double>(t - loop_stamp_tick_) * h_encoder_s_;
  const ros::Time stamp(std::max(0.0, stamp_s));
  double z = kNaN;
  if (have) {
    z = in.position_m;
    loop_last_encoder_tick_ = t;
    loop_have_encoder_ = true;
    loop_encoder_stamp_s_[k % kStampRing] = in.stamp_s;
  } else {
    loop_encoder_stamp_s_[k % kStampRing] = kNaN;
  }
  // The measurements, each at the tick whose encoder sample was taken
  // nearest its capture (the machine's clock, not the arrival).
  MeasurementIn m{};
  while (measurement_q_->pop(m)) {
    std::int64_t best = -1;
    double best_d = 1.5 * h_encoder_s_;  // within a period and a half
    const std::uint64_t back = std::min<std::uint64_t>(k + 1, kStampRing);
    for (std::uint64_t j = 0; j < back; ++j) {
      const double d = std::fabs(loop_encoder_stamp_s_[(k - j) % kStampRing] - m.stamp_s);
      if (d < best_d) {
        best_d = d;
        best = static_cast<std::int64_t>(k - j);
      }
    }
    // (Else by the latest sample's stamp: the machine's clock runs at h per tick.)
    const double capture_s = best >= 0 ? static_cast<double>(best) * h_encoder_s_
                                       : static_cast<double>(loop_stamp_tick_ - loop_first_tick_) * h_encoder_s_ +
                                             (m.stamp_s - loop_stamp_s_);
    ctl_.push_measurement(capture_s, m.position_m);
  }
  const double u = ctl_.tick(z, t);
  TickSnapshot snap = snapshot(t, u, stamp, stamp);
  snap.encoder_tick = t;
  snap.outputs = loop_have_encoder_;  // the state estimate, every tick once the machine is there
  snap.command = false;               // the command goes out through command_outbox_
  snap.job_generation = loop_job_generation_;
  snap.previous_tick_s = loop_previous_tick_s_;
  if (have) {
    const auto now = std::chrono::system_clock::now().time_since_epoch();  // ROS time here (a vDSO call)
    snap.encoder_age_s = std::chrono::duration<double>(now).count() - in.stamp_s;
  }
  loop_commands_[t % kStampRing] = CommandOut{stamp, t, snap.force_n, snap.roi_m};
  telemetry_q_->push(snap);  // full: counted
  loop_ticks_.fetch_add(1, std::memory_order_relaxed);
}

void ControllerRos::publisher_main() {
  TickSnapshot s;
  while (true) {
    while (sem_wait(&publisher_wake_) != 0 && errno == EINTR) {
    }
    if (publisher_quit_.load(std::memory_order_acquire)) return;
    std::vector<double>* job = nullptr;
    while (retired_jobs_->pop(job)) delete job;
    float late = 0.0f;
    while (period_lateness_q_->pop(late)) {
      lateness_->add(late);
      if (late > h_encoder_s_) ++loop_misses_;
    }
    while (telemetry_q_->pop(s)) {
      guard_callback("controller", "publisher", &callback_errors_, [&] {
        if (s.encoder_age_s >= 0.0) encoder_age_->add(s.encoder_age_s);
        loop_longest_tick_s_ = std::max(loop_longest_tick_s_, s.previous_tick_s);
        publish_tick(s);
      });
    }
  }
}

}  // namespace poi_motion_ros
