#include "poi_motion_ros/trial_controller_ros.hpp"

#include "poi_motion_ros/callback_guard.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <boost/make_shared.hpp>
#include <diagnostic_msgs/DiagnosticArray.h>
#include <poi_motion/ForceCommand.h>
#include <poi_motion/LearningTask.h>
#include <poi_motion/TrialData.h>

#include "poi_motion/validation.hpp"
#include "poi_motion_ros/diagnostics.hpp"
#include "poi_motion_ros/params.hpp"

namespace poi_motion_ros {

namespace {
constexpr std::size_t kQueue = 1000;
constexpr double kMaxPositionM = 1e3;         // any machine's travel
constexpr double kMaxAccelerationMPerS2 = 1e4;  // ~1000 g: no accelerometer of a motion stage reads more
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
using ull = unsigned long long;
}  // namespace

TrialControllerRos::TrialControllerRos(ros::NodeHandle nh, ros::NodeHandle pnh)
    : nh_(nh), pnh_(pnh), pid_(poi_motion::PidGains{}, 1.0) {
  setup_ = poi_motion::load_flexible_setup(required_string_param(pnh_, "setup_file", "config/flexible_machine.yaml"));
  const poi_motion::FlexibleModels models =
      poi_motion::load_flexible_models(required_string_param(pnh_, "models_file", "config/flexible_models.yaml"));
  poi_motion::LearningConfig cfg = poi_motion::load_learning_config(
      required_string_param(pnh_, "learning_file", "config/flexible_learning.yaml"), setup_.machine.h_s);
  // The error the RBF-ILC node minimises (its ~error): the controller checks an
  // update's cost on its own trial data with it (not for "true": it has no truth).
  const std::string error = optional_param<std::string>(pnh_, "error", "", "a string");
  if (!error.empty()) cfg.signal = poi_motion::parse_learning_signal(error, pnh_.resolveName("error"));
  task_name_ = optional_param<std::string>(pnh_, "task", "default", "a string");
  ref_ = poi_motion::generate_reference(poi_motion::select_task(setup_, task_name_, pnh_.resolveName("task")),
                                        setup_.machine.h_s);
  const int trials = optional_param(pnh_, "trials", 5, "an integer");
  poi_motion::require(trials >= 1 && trials <= 10000, pnh_.resolveName("trials"), trials,
                      "must be an integer in [1, 10000]");
  trials_ = static_cast<std::uint32_t>(trials);
  learner_ = std::make_unique<poi_motion::PoiLearner>(poi_motion::learning_loop(setup_), models, cfg);
  learn_ = optional_param(pnh_, "learn", learn_, "a bool");
  poi_motion::FeedforwardParameters p0 = learner_->initial();
  const std::vector<double> theta0 = optional_param(pnh_, "initial_theta", std::vector<double>{}, "a list of numbers");
  if (!theta0.empty()) {
    poi_motion::require(theta0.size() == static_cast<std::size_t>(p0.theta.size()),
                        pnh_.resolveName("initial_theta") + " (length)", static_cast<double>(theta0.size()),
                        "must have n_theta = " + std::to_string(p0.theta.size()) + " entries");
    for (std::size_t i = 0; i < theta0.size(); ++i) p0.theta[static_cast<Eigen::Index>(i)] = theta0[i];
  }
  y_.reserve(ref_.size());
  acc_.reserve(ref_.size());
  acc_seen_.reserve(ref_.size());
  const ros::TransportHints hints = ros::TransportHints().tcpNoDelay();
  command_pub_ = nh_.advertise<poi_motion::ForceCommand>("command", kQueue);
  data_pub_ = nh_.advertise<poi_motion::TrialData>("trial/data", 10, /*latch=*/true);
  task_pub_ = nh_.advertise<poi_motion::LearningTask>("controller/trial", 10, /*latch=*/true);
  std::lock_guard<std::mutex> lock(mutex_);
  begin_trial(0, p0);  // throws for a theta whose B is unstable
  // The learned feedforward may not exceed ~max_feedforward_n anywhere
  // (default: 20 x the peak of trial 0's: the learned one reaches ~5.6 x on the flexible machine).
  double peak0 = 0.0;
  for (double f : f_) peak0 = std::max(peak0, std::fabs(f));
  max_feedforward_n_ = optional_param(pnh_, "max_feedforward_n", 20.0 * peak0, "a number of newtons", 1e-9, 1e9);
  update_timeout_s_ = optional_param(pnh_, "update_timeout_s", update_timeout_s_, "a number of seconds", 0.01, 1e6);
  max_gap_ticks_ = static_cast<std::uint64_t>(
      optional_param(pnh_, "max_encoder_gap_ticks", static_cast<int>(max_gap_ticks_), "an integer", 0, 1000));
  last_y_m_ = ref_.r_m.front();
  diagnostics_pub_ = nh_.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
  diagnostics_timer_ = nh_.createWallTimer(ros::WallDuration(0.1), &TrialControllerRos::on_diagnostics_timer, this);
  // kQueue: a flood of up to 1000 is counted; beyond it roscpp drops the oldest, uncounted.
  ff_sub_ = nh_.subscribe("feedforward", kQueue, &TrialControllerRos::on_feedforward, this, hints);
  accel_sub_ = nh_.subscribe("accelerometer", kQueue, &TrialControllerRos::on_accelerometer, this, hints);
  encoder_sub_ = nh_.subscribe("encoder", kQueue, &TrialControllerRos::on_encoder, this, hints);
  ROS_INFO("trial_controller: %u trials of task '%s' (%zu samples), %s, n_theta %lld", trials_, task_name_.c_str(),
           ref_.size(), learn_ ? "learning between trials" : "fixed feedforward",
           static_cast<long long>(p_.theta.size()));
}

TrialControllerRos::~TrialControllerRos() {
  diagnostics_timer_.stop();
  update_timer_.stop();
  encoder_sub_.shutdown();
  accel_sub_.shutdown();
  ff_sub_.shutdown();
}

void TrialControllerRos::begin_trial(std::uint32_t j, const poi_motion::FeedforwardParameters& p) {
  f_ = learner_->feedforward(p, ref_);  // throws for a theta whose B is unstable
  p_ = p;
  trial_ = j;
  pid_ = poi_motion::Pid(setup_.machine.pid, setup_.machine.h_s);  // from rest, as run_flexible_trial
  y_.clear();
  acc_.assign(ref_.size(), kNaN);
  acc_seen_.assign(ref_.size(), 0);
  acc_received_ = 0;
  next_k_ = 0;
  first_tick_ = next_tick_;
  running_ = true;
  trial_clean_ = true;
  waiting_update_ = false;
  update_timer_.stop();
  auto t = boost::make_shared<poi_motion::LearningTask>();
  t->header.stamp = ros::Time(static_cast<double>(first_tick_) * setup_.machine.h_s);
  t->tick = first_tick_;
  t->trial = j;
  t->trials = trials_;
  t->samples = ref_.size();
  t->task = task_name_;
  task_pub_.publish(t);
}

void TrialControllerRos::publish_command(const std_msgs::Header& sample, std::uint64_t tick, double u) {
  auto c = boost::make_shared<poi_motion::ForceCommand>();
  c->header.stamp = sample.stamp;
  c->header.frame_id = sample.frame_id;
  c->tick = tick;
  c->force_n = u;
  command_pub_.publish(c);
}

void TrialControllerRos::on_encoder(const poi_motion::EncoderSample::ConstPtr& msg) {
  guard_callback("trial_controller", "encoder", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    // The tick first: in a trial only the expected one is taken; between
    // trials one up to ~max_encoder_gap_ticks ahead (a running machine's
    // next sample).  Nothing is looped over.
    const std::uint64_t expected = running_ ? first_tick_ + next_k_ : next_tick_;
    const std::uint64_t window = running_ ? 0 : max_gap_ticks_;
    if (msg->tick < expected) {
      ++encoder_stale_;
      ROS_WARN_THROTTLE(1.0, "trial_controller: encoder tick = %llu refused (accepted: %llu%s; old or repeated; "
                        "%llu so far)", static_cast<ull>(msg->tick), static_cast<ull>(expected),
                        running_ ? ", the trial's next sample" : " or later", static_cast<ull>(encoder_stale_));
      return;
    }
    if (msg->tick - expected > window) {
      ++encoder_jumps_;
      ROS_WARN_THROTTLE(1.0, "trial_controller: encoder tick = %llu refused (accepted: %llu..%llu; a sequence jump "
                        "of %llu ticks; %llu so far)", static_cast<ull>(msg->tick), static_cast<ull>(expected),
                        static_cast<ull>(expected + window), static_cast<ull>(msg->tick - expected),
                        static_cast<ull>(encoder_jumps_));
      return;
    }
    // The position: finite and within +-1 km, else a missing sample (the PID
    // holds the last accepted position; NaN in the trial's data).
    double y = msg->position_m;
    if (!(std::fabs(y) <= kMaxPositionM)) {
      ++encoder_rejected_;
      ROS_WARN_THROTTLE(1.0, "trial_controller: encoder tick %llu: position_m = %g refused (accepted: finite, "
                        "[-1000, 1000] m): run as a missing sample (%llu so far)", static_cast<ull>(msg->tick), y,
                        static_cast<ull>(encoder_rejected_));
      y = kNaN;
    } else {
      last_y_m_ = y;
    }
    if (!running_) {
      // Between trials (the update is running) or after the job: hold the last
      // reference on the PID alone; the next trial begins at the next sample.
      publish_command(msg->header, msg->tick, pid_.update(last_y_m_ - ref_.r_m.back()));
      next_tick_ = msg->tick + 1;
      return;
    }
    const std::size_t k = next_k_++;
    if (std::isnan(y)) trial_clean_ = false;
    y_.push_back(y);
    publish_command(msg->header, msg->tick, pid_.update(last_y_m_ - ref_.r_m[k]) + f_[k]);
    next_tick_ = msg->tick + 1;
    if (next_k_ == ref_.size() && acc_received_ == ref_.size()) publish_trial_data();
  });
}

void TrialControllerRos::on_accelerometer(const poi_motion::AccelerometerSample::ConstPtr& msg) {
  guard_callback("trial_controller", "accelerometer", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!running_ || msg->tick < first_tick_ || msg->tick - first_tick_ >= ref_.size()) {
      ++accel_outside_;
      ROS_WARN_THROTTLE(1.0, "trial_controller: accelerometer tick = %llu ignored (accepted: %s%llu..%llu; "
                        "%llu so far)", static_cast<ull>(msg->tick), running_ ? "" : "between trials: none; ",
                        static_cast<ull>(first_tick_), static_cast<ull>(first_tick_ + ref_.size() - 1),
                        static_cast<ull>(accel_outside_));
      return;
    }
    const std::size_t i = static_cast<std::size_t>(msg->tick - first_tick_);
    if (acc_seen_[i]) {
      ++accel_duplicates_;
      ROS_WARN_THROTTLE(1.0, "trial_controller: accelerometer tick %llu: a second sample, ignored (%llu so far)",
                        static_cast<ull>(msg->tick), static_cast<ull>(accel_duplicates_));
      return;
    }
    acc_seen_[i] = 1;
    ++acc_received_;
    const double a = msg->acceleration_m_per_s2;
    if (!(std::fabs(a) <= kMaxAccelerationMPerS2)) {
      ++accel_rejected_;
      trial_clean_ = false;
      ROS_WARN_THROTTLE(1.0, "trial_controller: accelerometer tick %llu: acceleration_m_per_s2 = %g refused "
                        "(accepted: finite, [-1e4, 1e4] m/s^2): NaN in the trial, which is not learned from "
                        "(%llu so far)", static_cast<ull>(msg->tick), a, static_cast<ull>(accel_rejected_));
    } else {
      acc_[i] = a;
    }
    if (next_k_ == ref_.size() && acc_received_ == ref_.size()) publish_trial_data();
  });
}

void TrialControllerRos::publish_trial_data() {
  running_ = false;
  ++trials_done_;
  if (!trial_clean_) {
    ++trials_unclean_;
    ROS_WARN("trial_controller: trial %u had refused samples (NaN in its trial/data): the RBF-ILC node does not "
             "learn from it", trial_);
  }
  auto d = boost::make_shared<poi_motion::TrialData>();
  d->header.stamp = ros::Time(static_cast<double>(first_tick_) * setup_.machine.h_s);
  d->trial = trial_;
  d->first_tick = first_tick_;
  d->h_s = setup_.machine.h_s;
  d->task = task_name_;
  d->r_m = ref_.r_m;
  d->v_ref_m_per_s = ref_.v_m_per_s;
  d->a_ref_m_per_s2 = ref_.a_m_per_s2;
  d->f_n = f_;
  d->y_m = y_;
  d->acc_m_per_s2 = acc_;
  d->theta.assign(p_.theta.data(), p_.theta.data() + p_.theta.size());
  d->kv_n_s_per_m = p_.kv_n_s_per_m;
  d->ka_kg = p_.ka_kg;
  // theta_j's cost on this trial's data, to check theta_{j+1} against (NaN: no check).
  cost_j_ = kNaN;
  if (learn_ && trial_clean_ && learner_->config().signal != poi_motion::LearningSignal::kTrue) {
    try {
      poi_motion::TrialSignals sig;
      sig.r_m = &ref_.r_m;
      sig.v_ref_m_per_s = &ref_.v_m_per_s;
      sig.a_ref_m_per_s2 = &ref_.a_m_per_s2;
      sig.f_n = &f_;
      sig.y_m = &y_;
      sig.acc_m_per_s2 = &acc_;
      error_j_ = learner_->error_signal(sig, learner_->fused_poi(y_, acc_));
      cost_j_ = learner_->rbf().cost(p_, ref_.v_m_per_s, ref_.a_m_per_s2, f_, error_j_);
    } catch (const std::exception& e) {
      ROS_WARN("trial_controller: trial %u: its cost could not be computed (%s)", trial_, e.what());
    }
  }
  data_pub_.publish(d);
  publish_diagnostics();
  if (trial_ + 1 >= trials_) {
    ROS_INFO("trial_controller: the job's %u trials are done", trials_);
    return;
  }
  if (!learn_) {
    begin_trial(trial_ + 1, p_);
    return;
  }
  // Until an acceptable theta_{j+1} comes; at most ~update_timeout_s.
  waiting_update_ = true;
  update_timer_ = nh_.createWallTimer(ros::WallDuration(update_timeout_s_), &TrialControllerRos::on_update_timeout,
                                      this, /*oneshot=*/true);
}

void TrialControllerRos::on_update_timeout(const ros::WallTimerEvent&) {
  guard_callback("trial_controller", "update timeout", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!waiting_update_ || running_) return;
    ++update_timeouts_;
    ROS_ERROR("trial_controller: no acceptable feedforward for trial %u within %g s (%s); keeping theta of trial %u",
              trial_ + 1, update_timeout_s_, last_refusal_.empty() ? "none came" : last_refusal_.c_str(), trial_);
    begin_trial(trial_ + 1, p_);
  });
}

std::string TrialControllerRos::check_feedforward(const poi_motion::FeedforwardParams& msg) const {
  const std::size_t n = static_cast<std::size_t>(p_.theta.size());
  if (msg.theta.size() != n) {
    return "theta has " + std::to_string(msg.theta.size()) + " entries (accepted: n_theta = " + std::to_string(n) + ")";
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(msg.theta[i])) {
      return "theta[" + std::to_string(i) + "] = " + poi_motion::format_value(msg.theta[i]) + " (accepted: finite)";
    }
  }
  if (!std::isfinite(msg.kv_n_s_per_m)) {
    return "kv_n_s_per_m = " + poi_motion::format_value(msg.kv_n_s_per_m) + " (accepted: finite)";
  }
  if (!std::isfinite(msg.ka_kg)) return "ka_kg = " + poi_motion::format_value(msg.ka_kg) + " (accepted: finite)";
  if (msg.trial > trials_) {
    return "trial = " + std::to_string(msg.trial) + " (accepted: 1.." + std::to_string(trials_) + ", the job's trials)";
  }
  return "";
}

void TrialControllerRos::on_feedforward(const poi_motion::FeedforwardParams::ConstPtr& msg) {
  guard_callback("trial_controller", "feedforward", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    // Every field first: a malformed message is refused whenever it comes.
    if (std::string why = check_feedforward(*msg); !why.empty()) {
      ++ff_refused_;
      last_refusal_ = why;
      ROS_WARN_THROTTLE(1.0, "trial_controller: feedforward for trial %u refused: %s; theta of trial %u kept "
                        "(%llu refused so far)", msg->trial, why.c_str(), trial_, static_cast<ull>(ff_refused_));
      return;
    }
    if (learn_ && !running_ && msg->trial == trials_ && trial_ + 1 == trials_) {
      ROS_INFO("trial_controller: theta for a trial %u after the job (not applied; the RBF-ILC node's report has it)",
               msg->trial);
      return;
    }
    if (!learn_ || !waiting_update_ || running_ || msg->trial != trial_ + 1) {
      ++ff_ignored_;
      const std::string accepted = !learn_ ? "none, ~learn is false"
                                   : waiting_update_ ? "trial " + std::to_string(trial_ + 1)
                                                     : "none until the trial in progress is done";
      ROS_WARN_THROTTLE(1.0, "trial_controller: ignored feedforward for trial = %u (accepted: %s; trial %u %s; "
                        "%llu ignored so far)", msg->trial, accepted.c_str(), trial_, running_ ? "running" : "done",
                        static_cast<ull>(ff_ignored_));
      return;
    }
    if (msg->status.rfind("refused", 0) == 0) {
      // The RBF-ILC node did not learn from trial j (bad data, or an update it refused).
      ++updates_refused_;
      ROS_WARN("trial_controller: the RBF-ILC node refused the update after trial %u (%s); keeping its theta",
               trial_, msg->status.c_str());
      begin_trial(msg->trial, p_);
      return;
    }
    poi_motion::FeedforwardParameters p;
    p.theta = Eigen::Map<const Eigen::VectorXd>(msg->theta.data(), static_cast<Eigen::Index>(msg->theta.size()));
    p.kv_n_s_per_m = msg->kv_n_s_per_m;
    p.ka_kg = msg->ka_kg;
    std::string why;
    try {
      // Refused, theta_j kept, when trial j is not clean, when the update raised
      // its cost (on the controller's own data of trial j, not only as the message
      // says) or when it leaves the bounds.
      if (!trial_clean_) {
        why = "trial " + std::to_string(trial_) + " had refused samples: not learned from";
      } else if (std::isfinite(cost_j_)) {
        const double cost = learner_->rbf().cost(p, ref_.v_m_per_s, ref_.a_m_per_s2, f_, error_j_);
        if (!(cost <= cost_j_ * (1.0 + 1e-6))) {
          why = "its cost on trial " + std::to_string(trial_) + "'s data is " + poi_motion::format_value(cost) +
                " (accepted: <= theta_j's " + poi_motion::format_value(cost_j_) + ")";
        }
      }
      if (why.empty()) {
        why = poi_motion::refuse_feedforward_update(msg->cost_initial, msg->cost_final, learner_->feedforward(p, ref_),
                                                    max_feedforward_n_);
      }
    } catch (const std::exception& e) {
      why = e.what();  // B(theta) unstable
    }
    if (!why.empty()) {
      // Never applied silently: theta_j kept; an acceptable one may still come (else ~update_timeout_s).
      ++ff_refused_;
      last_refusal_ = why;
      ROS_ERROR_THROTTLE(1.0, "trial_controller: feedforward for trial %u refused (%s); keeping theta of trial %u "
                         "(%llu refused so far)", msg->trial, why.c_str(), trial_, static_cast<ull>(ff_refused_));
      return;
    }
    begin_trial(msg->trial, p);
  });
}

void TrialControllerRos::on_diagnostics_timer(const ros::WallTimerEvent&) {
  guard_callback("trial_controller", "diagnostics", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    publish_diagnostics();
  });
}

void TrialControllerRos::publish_diagnostics() {
  diagnostic_msgs::DiagnosticStatus st;
  st.name = "poi_motion trial_controller";
  st.hardware_id = "poi_motion";
  st.values.push_back(diag_kv("trial", trial_));
  st.values.push_back(diag_kv("trials", trials_));
  st.values.push_back(diag_kv("state", running_ ? "running" : waiting_update_ ? "waiting for theta" : "holding"));
  st.values.push_back(diag_kv("trials done", trials_done_));
  st.values.push_back(diag_kv("next tick", next_tick_));
  st.values.push_back(diag_kv("encoder samples rejected", encoder_rejected_));
  st.values.push_back(diag_kv("encoder stale", encoder_stale_));
  st.values.push_back(diag_kv("encoder jumps", encoder_jumps_));
  st.values.push_back(diag_kv("accelerometer samples rejected", accel_rejected_));
  st.values.push_back(diag_kv("accelerometer outside the trial", accel_outside_));
  st.values.push_back(diag_kv("accelerometer duplicates", accel_duplicates_));
  st.values.push_back(diag_kv("feedforwards refused", ff_refused_));
  st.values.push_back(diag_kv("feedforwards ignored", ff_ignored_));
  st.values.push_back(diag_kv("updates refused by the RBF-ILC", updates_refused_));
  st.values.push_back(diag_kv("update timeouts", update_timeouts_));
  st.values.push_back(diag_kv("trials not learned from", trials_unclean_));
  st.values.push_back(diag_kv("callback errors", callback_errors_.load()));
  std::string theta;
  for (Eigen::Index i = 0; i < p_.theta.size(); ++i) theta += (i ? " " : "") + diag_number(p_.theta[i]);
  st.values.push_back(diag_kv("theta", theta));
  st.values.push_back(diag_kv("last refusal", last_refusal_));
  const std::uint64_t bad = encoder_rejected_ + encoder_stale_ + encoder_jumps_ + accel_rejected_ + accel_outside_ +
                            accel_duplicates_ + ff_refused_ + ff_ignored_ + updates_refused_ + update_timeouts_ +
                            callback_errors_.load();
  st.level = bad ? diagnostic_msgs::DiagnosticStatus::WARN : diagnostic_msgs::DiagnosticStatus::OK;
  st.message = bad ? "inputs refused or ignored (see the counters)" : "every input taken";
  diagnostic_msgs::DiagnosticArray arr;
  arr.header.stamp = ros::Time::now();
  arr.status.push_back(st);
  diagnostics_pub_.publish(arr);
}

}  // namespace poi_motion_ros
