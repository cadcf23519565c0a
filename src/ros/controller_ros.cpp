#include "poi_motion_ros/controller_ros.hpp"

#include "poi_motion_ros/callback_guard.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

#include <boost/make_shared.hpp>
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

}  // namespace

ControllerRos::ControllerRos(ros::NodeHandle nh, ros::NodeHandle pnh)
    : ControllerRos(nh, pnh, load_scenario_from_params(pnh)) {}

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
  if (wall_clock_) {
    periods_s_.assign(kPeriodRing, 0.0);
    periods_scratch_s_.reserve(kPeriodRing);
  }

  if (job == "scenario") advertise_command();
  state_pub_ = nh_.advertise<poi_motion::StateEstimate>("state_estimate", 10000);
  task_pub_ = nh_.advertise<poi_motion::ControllerTask>("controller/task", 1000, /*latch=*/true);
  supervisor_pub_ = nh_.advertise<poi_motion::SupervisorStatus>("controller/supervisor", 100, /*latch=*/true);
  reset_srv_ = nh_.advertiseService("controller/reset_fault", &ControllerRos::on_reset_fault, this);
  publish_supervisor(0, /*force=*/true);  // latched: a late subscriber sees the state
  if (diagnostics_ticks_ > 0) diagnostics_pub_ = nh_.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
  // Lock-step: every message is waited for, so Nagle's algorithm would only add delay.
  const ros::TransportHints hints = ros::TransportHints().tcpNoDelay();
  measurement_sub_ = nh_.subscribe("vision/measurement", 1000, &ControllerRos::on_measurement, this, hints);
  if (encoder_type == "sample") {
    encoder_sub_ = nh_.subscribe("encoder", 1000, &ControllerRos::on_encoder, this, hints);
  } else {
    encoder_sub_ = nh_.subscribe("joint_states", 1000, &ControllerRos::on_joint_state, this, hints);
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
  ROS_INFO("controller: %s, h_encoder %.6g ms, fusion %s, bias %s, %s clock", sc.name.c_str(), h_encoder_s_ * 1e3,
           poi_motion::to_string(sc.estimator.fusion), poi_motion::to_string(sc.estimator.bias),
           wall_clock_ ? "wall" : "simulated");
}

void ControllerRos::advertise_command() {
  if (!force_pub_) force_pub_ = nh_.advertise<poi_motion::ForceCommand>("command", 100);
}

void ControllerRos::on_goal() {
  guard_callback("controller", "goal", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto goal = action_->acceptNewGoal();
    try {
      if (goal->die_nominal_m.size() > 100000) {
        throw poi_motion::ConfigError("goal.die_nominal_m (length) = " + std::to_string(goal->die_nominal_m.size()) +
                                      ": must list at most 100000 dies");
      }
      ctl_.start_job(goal->die_nominal_m);  // validates: at least one die, every offset finite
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
  ctl_.stop_job();
  if (goal_job_) {
    goal_job_ = false;
    action_->setPreempted(result_, "cancelled after " + std::to_string(result_.dies_done) + " dies");
  }
}

void ControllerRos::track_job(std::uint64_t) {
  const poi_motion::MultiRateKalmanFilter& kf = ctl_.estimator();
  const int die = ctl_.current_die();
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
      f.z_hat_m = ctl_.z_hat_m();
      f.sigma_m = last_sigma_m_;
      f.mode = kf.diagnostics().mode;
      action_->publishFeedback(f);
    }
  }
  const poi_motion::MultiRateKalmanFilter::Mat& P = kf.covariance();
  last_error_m_ = ctl_.z_hat_m() - ctl_.params().target_m;
  last_sigma_m_ = std::sqrt(std::max(0.0, P(0, 0) + 2.0 * P(0, 2) + P(2, 2)));  // of x + b
  last_fused_ = kf.diagnostics().frames_fused;
  last_slips_ = kf.diagnostics().slip_alarms;
  last_vision_lost_ = kf.diagnostics().vision_lost;
  if (ctl_.job_done()) {
    end_entry();  // the last die ended with this tick (or the job was stopped)
    if (goal_job_) {
      goal_job_ = false;
      action_->setSucceeded(result_, "placed " + std::to_string(result_.dies_done) + " dies");
    }
  }
}

std::uint64_t ControllerRos::measurements_received() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return received_;
}

std::uint64_t ControllerRos::ticks() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return next_tick_;
}

void ControllerRos::on_measurement(const poi_motion::VisionMeasurementConstPtr& msg) {
  guard_callback("controller", "measurement", &callback_errors_, [&] {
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
    const Clock::time_point arrival = wall_clock_ ? Clock::now() : Clock::time_point{};
    std::lock_guard<std::mutex> lock(mutex_);
    handle_encoder(*msg, arrival);
    if (wall_clock_) {
      const double callback_s = std::chrono::duration<double>(Clock::now() - arrival).count();
      max_callback_s_ = std::max(max_callback_s_, callback_s);
      if (callback_s > h_encoder_s_) ++deadline_misses_;
    }
  });
}

void ControllerRos::on_joint_state(const sensor_msgs::JointStateConstPtr& msg) {
  guard_callback("controller", "joint_state", &callback_errors_, [&] {
    const Clock::time_point arrival = wall_clock_ ? Clock::now() : Clock::time_point{};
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
                        static_cast<unsigned long long>(joint_states_refused_));
      return;
    }
    // JointState has no sequence number: the sample's period follows from its
    // stamp on the first sample's clock.
    poi_motion::EncoderSample e;
    e.header = msg->header;
    if (!have_clock_) {
      e.tick = 0;
    } else {
      const double ticks = std::round((msg->header.stamp.toSec() - clock_stamp_.toSec()) / h_encoder_s_);
      if (!(ticks >= 0.0 && ticks < 1e15)) {
        ++joint_states_refused_;
        return;
      }
      e.tick = clock_tick_ + static_cast<std::uint64_t>(ticks);
    }
    e.position_m = msg->position[i];
    handle_encoder(e, arrival);
  });
}

std::uint64_t ControllerRos::handle_measurement(const poi_motion::VisionMeasurement& m) {
  ++received_;
  if (m.status > poi_motion::VisionMeasurement::STATUS_BAD_IMAGE) {
    ++measurements_rejected_;
    ROS_WARN_THROTTLE(1.0, "controller: vision measurement refused: status = %u (accepted: 0 FOUND .. 4 BAD_IMAGE) "
                      "(%llu refused so far)", static_cast<unsigned>(m.status),
                      static_cast<unsigned long long>(measurements_rejected_));
    return received_;
  }
  if (m.status != poi_motion::VisionMeasurement::STATUS_FOUND) {
    ++measurements_no_die_;
    return received_;
  }
  // Every field plausible: a camera's field of view is millimetres (|x_m| <= 1 m
  // is generous), sigma and confidence as the message defines them.
  if (!(std::fabs(m.x_m) <= 1.0) || !(m.sigma_m >= 0.0 && m.sigma_m <= 1.0) ||
      !(m.confidence >= 0.0 && m.confidence <= 1.0)) {
    ++measurements_rejected_;
    ROS_WARN_THROTTLE(1.0, "controller: vision measurement refused: x_m = %g (accepted: [-1, 1] m), sigma_m = %g "
                      "([0, 1] m), confidence = %g ([0, 1]) (%llu refused so far)", m.x_m, m.sigma_m, m.confidence,
                      static_cast<unsigned long long>(measurements_rejected_));
    return received_;
  }
  // The control period the capture falls in, from the stamps: the encoder's
  // clock (its first sample's tick and stamp) and h.
  // In doubles: ros::Time's difference throws beyond its 32-bit range.
  const double since_s = have_clock_ ? m.header.stamp.toSec() - clock_stamp_.toSec() : m.header.stamp.toSec();
  const double ticks = std::round(since_s / h_encoder_s_);
  if (!std::isfinite(ticks) || std::fabs(ticks) > 1e15) {
    ++bad_stamps_;
    return received_;
  }
  const std::int64_t k = static_cast<std::int64_t>(have_clock_ ? clock_tick_ : 0) + static_cast<std::int64_t>(ticks);
  // Exactly run_closed_loop's capture time t = k * h and world position; the
  // core takes the die the controller was placing at that tick.
  ctl_.push_measurement(static_cast<double>(k) * h_encoder_s_, camera_x_m_ + m.x_m);
  return received_;
}

void ControllerRos::handle_encoder(const poi_motion::EncoderSample& e, Clock::time_point arrival) {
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
                      static_cast<unsigned long long>(encoder_stale_));
    return;
  }
  if (wall_clock_) record_period(arrival);
  if (!have_clock_) {
    have_clock_ = true;
    clock_tick_ = e.tick;
    clock_stamp_ = e.header.stamp;
  }
  // The position: finite and plausible (|x| <= 1 km is any machine's travel),
  // else the sample counts as missing (the estimator predicts; the
  // supervisor faults when too many go missing in a row).
  double position_m = e.position_m;
  if (!(std::fabs(position_m) <= 1e3)) {
    ++encoder_rejected_;
    ROS_WARN_THROTTLE(1.0, "controller: encoder tick %llu: position_m = %g is not finite or outside [-1000, 1000] m: "
                      "run as a missing sample (%llu so far)", static_cast<unsigned long long>(e.tick), position_m,
                      static_cast<unsigned long long>(encoder_rejected_));
    position_m = kNaN;
  }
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
                         static_cast<unsigned long long>(window), static_cast<unsigned long long>(encoder_jumps_));
      ctl_.report_fault(poi_motion::SupervisorReason::kEncoderJump, static_cast<double>(gap),
                        static_cast<double>(window));
      publish_supervisor(next_tick_ > 0 ? next_tick_ - 1 : 0);
      return;
    }
  }
  const double u = step(e.tick, position_m);
  publish_outputs(e, u);
  if (diagnostics_ticks_ > 0 && e.tick + 1 - window_start_tick_ >= diagnostics_ticks_) publish_diagnostics(e.tick);
}

double ControllerRos::step(std::uint64_t k, double z_encoder_m) {
  const double u = ctl_.tick(z_encoder_m, k);
  publish_supervisor(k);
  if (ctl_.current_die() != published_die_) {
    // A die of the job began at this tick: say so (what the controller does,
    // for an evaluator, an operator or a camera that follows the job).
    published_die_ = ctl_.current_die();
    auto t = boost::make_shared<poi_motion::ControllerTask>();
    t->header.stamp.fromSec(static_cast<double>(k) * h_encoder_s_);
    t->header.frame_id = "table";
    t->tick = k;
    t->die = static_cast<std::uint32_t>(published_die_ + 1);
    t->dies = static_cast<std::uint32_t>(ctl_.job_size());
    t->die_nominal_m = ctl_.die_nominal_m();
    t->target_m = ctl_.params().target_m;
    t->iteration_s = ctl_.params().iteration_s;
    task_pub_.publish(t);
  }
  track_job(k);
  next_tick_ = k + 1;
  return u;
}

void ControllerRos::publish_outputs(const poi_motion::EncoderSample& e, double u_n) {
  const poi_motion::MultiRateKalmanFilter& kf = ctl_.estimator();

  auto cmd = boost::make_shared<poi_motion::ForceCommand>();
  cmd->header.stamp = e.header.stamp;
  cmd->header.frame_id = "table";
  cmd->tick = e.tick;
  cmd->force_n = u_n;
  cmd->camera_roi_m = ctl_.roi_request_m();
  if (force_pub_) force_pub_.publish(cmd);  // no job yet (~job goal): nothing to command
  last_command_ = cmd;

  auto st = boost::make_shared<poi_motion::StateEstimate>();
  st->header.stamp = e.header.stamp;
  st->header.frame_id = "table";
  st->tick = e.tick;
  st->position_m = kf.table_position_m();
  st->velocity_m_per_s = kf.state()(1);
  st->bias_m = kf.poi_offset_m();
  const poi_motion::MultiRateKalmanFilter::Mat& P = kf.covariance();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) st->covariance[static_cast<std::size_t>(3 * r + c)] = P(r, c);
  }
  st->z_hat_m = ctl_.z_hat_m();
  st->mode = kf.diagnostics().mode;
  st->innovation_m = kf.last_vision_outcome().innovation_m;
  st->nis = kf.last_vision_outcome().nis;
  st->measurements_received = received_;
  st->reference_m = ctl_.r_m();
  st->feedforward_n = ctl_.feedforward_n();
  st->force_n = u_n;
  state_pub_.publish(st);
}

void ControllerRos::record_period(Clock::time_point arrival) {
  if (have_last_arrival_) {
    periods_s_[period_next_] = std::chrono::duration<double>(arrival - last_arrival_).count();
    period_next_ = (period_next_ + 1) % periods_s_.size();
    period_count_ = std::min(period_count_ + 1, periods_s_.size());
  }
  last_arrival_ = arrival;
  have_last_arrival_ = true;
}

void ControllerRos::publish_supervisor(std::uint64_t k, bool force) {
  const poi_motion::Supervisor& s = ctl_.supervisor();
  if (!force && s.state() == sup_state_ && s.reason() == sup_reason_) return;
  const bool fault_began = s.state() == poi_motion::SupervisorState::kFault && sup_state_ != s.state();
  sup_state_ = s.state();
  sup_reason_ = s.reason();
  auto m = boost::make_shared<poi_motion::SupervisorStatus>();
  m->header.stamp.fromSec(static_cast<double>(k) * h_encoder_s_);
  m->header.frame_id = "table";
  m->state = static_cast<std::uint8_t>(s.state());
  m->reason = poi_motion::to_string(s.reason());
  m->value = s.reason_value();
  m->limit = s.reason_limit();
  m->safe_stop = poi_motion::to_string(s.params().safe_stop);
  m->transitions = s.transitions();
  m->learning_skipped = ctl_.learning_skipped();
  supervisor_pub_.publish(m);
  if (fault_began) {
    ROS_ERROR("controller: supervisor fault at tick %llu: %s (%g, limit %g); safe stop; the job waits for "
              "controller/reset_fault", static_cast<unsigned long long>(k), m->reason.c_str(), m->value, m->limit);
  }
}

bool ControllerRos::on_reset_fault(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  std::lock_guard<std::mutex> lock(mutex_);
  const poi_motion::SupervisorState before = ctl_.supervisor().state();
  res.success = ctl_.reset_fault();
  if (res.success) {
    res.message = before == poi_motion::SupervisorState::kFault || before == poi_motion::SupervisorState::kStopped
                      ? "reset: the die is planned again from where the table is"
                      : "no fault to reset";
    publish_supervisor(next_tick_ > 0 ? next_tick_ - 1 : 0, true);
  } else {
    res.message = std::string("the fault condition persists: ") + poi_motion::to_string(ctl_.supervisor().reason());
  }
  ROS_INFO("controller: controller/reset_fault: %s", res.message.c_str());
  return true;
}

void ControllerRos::publish_diagnostics(std::uint64_t k) {
  const poi_motion::EstimatorDiagnostics& d = ctl_.estimator().diagnostics();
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
  st.values.push_back(diag_kv("measurements received", std::to_string(received_)));
  st.values.push_back(diag_kv("frames fused", std::to_string(d.frames_fused)));
  st.values.push_back(diag_kv("frames gated", std::to_string(d.frames_gated)));
  st.values.push_back(diag_kv("frames stale die", std::to_string(d.frames_stale_die)));
  st.values.push_back(diag_kv("frames too old", std::to_string(d.frames_too_old)));
  st.values.push_back(diag_kv("vision_lost", d.vision_lost ? "true" : "false"));
  st.values.push_back(diag_kv("slip alarms", std::to_string(d.slip_alarms)));
  st.values.push_back(diag_kv("mode", std::to_string(d.mode)));
  st.values.push_back(diag_kv("encoder gaps", std::to_string(encoder_gaps_)));
  st.values.push_back(diag_kv("encoder stale", std::to_string(encoder_stale_)));
  st.values.push_back(diag_kv("measurements with a bad stamp", bad_stamps_));
  st.values.push_back(diag_kv("measurements without a die", measurements_no_die_));
  st.values.push_back(diag_kv("frames from the future", d.frames_from_future));
  st.values.push_back(diag_kv("frames not finite", d.frames_non_finite));
  st.values.push_back(diag_kv("frames out of order", d.frames_out_of_order));
  st.values.push_back(diag_kv("frames duplicate", d.frames_duplicate));
  st.values.push_back(diag_kv("frames queue full", d.frames_queue_full));
  st.values.push_back(diag_kv("measurements dropped (inbox full)", ctl_.inbox_dropped()));
  st.values.push_back(diag_kv("joint states refused", joint_states_refused_));
  st.values.push_back(diag_kv("encoder jumps", encoder_jumps_));
  st.values.push_back(diag_kv("measurements refused", measurements_rejected_));
  st.values.push_back(diag_kv("encoder repeats answered", encoder_repeats_));
  st.values.push_back(diag_kv("callback errors", callback_errors_.load()));
  st.values.push_back(diag_kv("encoder samples rejected", encoder_rejected_));
  const poi_motion::Supervisor& sup = ctl_.supervisor();
  st.values.push_back(diag_kv("supervisor state", poi_motion::to_string(sup.state())));
  st.values.push_back(diag_kv("supervisor reason", poi_motion::to_string(sup.reason())));
  st.values.push_back(diag_kv("supervisor transitions", sup.transitions()));
  st.values.push_back(diag_kv("learning skipped", ctl_.learning_skipped()));
  st.values.push_back(diag_kv("ILC updates refused", ctl_.updates_refused()));
  if (sup.state() == poi_motion::SupervisorState::kFault || sup.state() == poi_motion::SupervisorState::kStopped) {
    st.level = diagnostic_msgs::DiagnosticStatus::ERROR;
    st.message = std::string("supervisor ") + poi_motion::to_string(sup.state()) + ": " +
                 poi_motion::to_string(sup.reason()) + " (" + diag_number(sup.reason_value()) + ", limit " +
                 diag_number(sup.reason_limit()) + ")";
  }
  if (wall_clock_) {
    periods_scratch_s_.assign(periods_s_.begin(), periods_s_.begin() + static_cast<std::ptrdiff_t>(period_count_));
    for (double& p : periods_scratch_s_) p = std::abs(p - h_encoder_s_);
    const double p50 = poi_motion::percentile_in_place(periods_scratch_s_, 50.0), p99 = poi_motion::percentile_in_place(periods_scratch_s_, 99.0);
    const double max = periods_scratch_s_.empty()
                           ? kNaN
                           : *std::max_element(periods_scratch_s_.begin(), periods_scratch_s_.end());
    st.values.push_back(diag_kv("deadline misses", std::to_string(deadline_misses_)));
    st.values.push_back(diag_kv("callback max [us]", diag_number(max_callback_s_ * 1e6)));
    st.values.push_back(diag_kv("tick jitter p50 [us]", diag_number(p50 * 1e6)));
    st.values.push_back(diag_kv("tick jitter p99 [us]", diag_number(p99 * 1e6)));
    st.values.push_back(diag_kv("tick jitter max [us]", diag_number(max * 1e6)));
    st.values.push_back(diag_kv("tick jitter samples", std::to_string(period_count_)));
    if (deadline_misses_ > 0 && st.level == diagnostic_msgs::DiagnosticStatus::OK) {
      st.level = diagnostic_msgs::DiagnosticStatus::WARN;
      st.message = std::to_string(deadline_misses_) + " deadline misses";
    }
  }
  diagnostic_msgs::DiagnosticArray arr;
  arr.header.stamp = ros::Time::now();
  arr.status.push_back(st);
  diagnostics_pub_.publish(arr);

  window_start_tick_ = k + 1;
  window_fused_start_ = d.frames_fused;
}

}  // namespace poi_motion_ros
