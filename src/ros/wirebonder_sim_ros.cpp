#include "poi_motion_ros/wirebonder_sim_ros.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include <boost/make_shared.hpp>
#include <poi_motion/LearningSummary.h>
#include <poi_motion/TrialSample.h>
#include <rosgraph_msgs/Clock.h>

#include "poi_motion/validation.hpp"
#include "poi_motion_ros/params.hpp"

namespace poi_motion_ros {

namespace {
constexpr std::size_t kQueue = 1000;
constexpr double kStartPollS = 0.01;
constexpr double kShutdownGraceS = 0.5;
constexpr double kRecorderCloseTimeoutS = 60.0;
}  // namespace

WirebonderSimRos::WirebonderSimRos(ros::NodeHandle nh, ros::NodeHandle pnh) : nh_(nh), pnh_(pnh) {
  setup_ = poi_motion::load_flexible_setup(required_string_param(pnh_, "setup_file", "config/flexible_machine.yaml"));
  const std::string task = optional_param<std::string>(pnh_, "task", "default", "a string");
  ref_ = poi_motion::generate_reference(poi_motion::select_task(setup_, task, pnh_.resolveName("task")),
                                        setup_.machine.h_s);
  const int trials = optional_param(pnh_, "trials", 5, "an integer");
  poi_motion::require(trials >= 1 && trials <= 10000, pnh_.resolveName("trials"), trials,
                      "must be an integer in [1, 10000]");
  trials_ = static_cast<std::uint32_t>(trials);
  const int seed = optional_param(pnh_, "seed", static_cast<int>(setup_.machine.seed), "an integer");
  poi_motion::require(seed >= 0, pnh_.resolveName("seed"), seed, "must be an integer >= 0");
  seed_ = static_cast<std::uint64_t>(seed);
  start_timeout_s_ = optional_param(pnh_, "start_timeout_s", start_timeout_s_, "a number of seconds");
  poi_motion::require_in_range(pnh_.resolveName("start_timeout_s"), start_timeout_s_, 0.0, 1e6);
  shutdown_when_done_ = optional_param(pnh_, "shutdown_when_done", shutdown_when_done_, "a bool");
  wait_for_summary_ = optional_param(pnh_, "wait_for_summary_subscriber", wait_for_summary_, "a bool");
  wait_for_recorder_ = optional_param(pnh_, "wait_for_recorder", wait_for_recorder_, "a bool");
  min_summary_subscribers_ = optional_param(pnh_, "min_summary_subscribers", min_summary_subscribers_, "an integer");
  poi_motion::require(min_summary_subscribers_ >= 1 && min_summary_subscribers_ <= 100,
                      pnh_.resolveName("min_summary_subscribers"), min_summary_subscribers_,
                      "must be an integer in [1, 100]");
  ros::param::param("/use_sim_time", use_sim_time_, false);
  results_.reserve(trials_);
  const ros::TransportHints hints = ros::TransportHints().tcpNoDelay();
  if (use_sim_time_) clock_pub_ = nh_.advertise<rosgraph_msgs::Clock>("/clock", kQueue);
  sample_pub_ = nh_.advertise<poi_motion::TrialSample>("trial/sample", kQueue);
  summary_pub_ = nh_.advertise<poi_motion::LearningSummary>("learning_summary", kQueue, /*latch=*/true);
  command_sub_ = nh_.subscribe("command", kQueue, &WirebonderSimRos::on_command, this, hints);
  ready_sub_ = nh_.subscribe("trial/ready", kQueue, &WirebonderSimRos::on_ready, this, hints);
  if (wait_for_recorder_) {
    recorder_ready_sub_ = nh_.subscribe("recorder/ready", 1, &WirebonderSimRos::on_recorder_ready, this, hints);
    recorder_closed_sub_ = nh_.subscribe("recorder/closed", 1, &WirebonderSimRos::on_recorder_closed, this, hints);
  }
  ROS_INFO("wirebonder_sim: %u trials of %zu samples (h = %g ms), seed %llu; waiting for the controller", trials_,
           ref_.size(), setup_.machine.h_s * 1e3, static_cast<unsigned long long>(seed_));
  start_poll_began_ = last_info_ = ros::WallTime::now();
  start_timer_ = nh_.createWallTimer(ros::WallDuration(kStartPollS), &WirebonderSimRos::on_start_poll, this);
}

WirebonderSimRos::~WirebonderSimRos() {
  command_sub_.shutdown();
  ready_sub_.shutdown();
  recorder_ready_sub_.shutdown();
  recorder_closed_sub_.shutdown();
  start_timer_.stop();
  shutdown_timer_.stop();
}

bool WirebonderSimRos::done() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return done_;
}

std::vector<WirebonderTrialResult> WirebonderSimRos::results() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return results_;
}

void WirebonderSimRos::on_start_poll(const ros::WallTimerEvent&) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (started_) return;
  const bool ok = sample_pub_.getNumSubscribers() > 0 && command_sub_.getNumPublishers() > 0 &&
                  ready_sub_.getNumPublishers() > 0 && (!wait_for_summary_ ||
                   summary_pub_.getNumSubscribers() >= static_cast<std::uint32_t>(min_summary_subscribers_)) &&
                  (!wait_for_recorder_ || recorder_ready_);
  if (ok) {
    started_ = true;
    start_timer_.stop();
    ROS_INFO("wirebonder_sim: controller connected");
    try_start_trial();
    return;
  }
  if ((ros::WallTime::now() - start_poll_began_).toSec() > start_timeout_s_) {
    start_timer_.stop();
    ROS_FATAL("wirebonder_sim: no controller (trial/sample subscriber, command and trial/ready publishers) "
              "after %g s; giving up", start_timeout_s_);
    done_ = true;
    if (shutdown_when_done_) ros::requestShutdown();
  }
}

void WirebonderSimRos::on_recorder_ready(const std_msgs::Bool::ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  recorder_ready_ = recorder_ready_ || msg->data;
}

void WirebonderSimRos::on_recorder_closed(const std_msgs::UInt64::ConstPtr&) {
  std::lock_guard<std::mutex> lock(mutex_);
  recorder_closed_ = true;
}

void WirebonderSimRos::on_ready(const std_msgs::UInt32::ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  ready_for_ = std::max<std::int64_t>(ready_for_, msg->data);
  try_start_trial();
}

void WirebonderSimRos::try_start_trial() {
  if (!started_ || running_ || done_ || ready_for_ < static_cast<std::int64_t>(j_)) return;
  machine_ = std::make_unique<poi_motion::FlexibleMachine>(setup_.machine, poi_motion::flexible_trial_seed(seed_, j_));
  running_ = true;
  k_ = 0;
  sum_ez2_ = peak_ez_ = sum_ey2_ = peak_ey_ = 0.0;
  publish_sample();
}

void WirebonderSimRos::publish_sample() {
  sample_ = machine_->measure();
  const std::uint64_t global = static_cast<std::uint64_t>(j_) * ref_.size() + k_;
  const ros::Time stamp(static_cast<double>(global) * setup_.machine.h_s);
  const double ez = ref_.r_m[k_] - sample_.z_true_m, ey = ref_.r_m[k_] - sample_.y_m;
  sum_ez2_ += ez * ez;
  sum_ey2_ += ey * ey;
  peak_ez_ = std::max(peak_ez_, std::fabs(ez));
  peak_ey_ = std::max(peak_ey_, std::fabs(ey));
  if (use_sim_time_) {
    auto c = boost::make_shared<rosgraph_msgs::Clock>();
    c->clock = stamp;
    clock_pub_.publish(c);
  }
  auto s = boost::make_shared<poi_motion::TrialSample>();
  s->header.stamp = stamp;
  s->header.frame_id = "table";
  s->trial = j_;
  s->tick = k_;
  s->samples = ref_.size();
  s->position_m = sample_.y_m;
  s->accel_poi_m_per_s2 = sample_.acc_m_per_s2;
  s->z_true_m = sample_.z_true_m;
  sample_pub_.publish(s);
}

void WirebonderSimRos::on_command(const poi_motion::ForceCommand::ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  const std::uint64_t global = static_cast<std::uint64_t>(j_) * ref_.size() + k_;
  if (!running_ || msg->tick != global) return;  // stale or early: the tick in flight is waited for
  machine_->apply(std::isfinite(msg->force_n) ? msg->force_n : 0.0);
  if (++k_ < ref_.size()) {
    publish_sample();
    return;
  }
  end_trial();
}

void WirebonderSimRos::end_trial() {
  running_ = false;
  WirebonderTrialResult r;
  r.trial = j_;
  r.ez_true_2norm_m = std::sqrt(sum_ez2_);
  r.ez_true_peak_m = peak_ez_;
  r.ey_2norm_m = std::sqrt(sum_ey2_);
  r.ey_peak_m = peak_ey_;
  results_.push_back(r);
  const bool last = j_ + 1 >= trials_;
  auto m = boost::make_shared<poi_motion::LearningSummary>();
  m->header.stamp = ros::Time(static_cast<double>(j_ + 1) * ref_.size() * setup_.machine.h_s);
  m->trial = j_;
  m->samples = ref_.size();
  m->ez_true_2norm_m = r.ez_true_2norm_m;
  m->ez_true_peak_m = r.ez_true_peak_m;
  m->ey_2norm_m = r.ey_2norm_m;
  m->ey_peak_m = r.ey_peak_m;
  m->last = last;
  summary_pub_.publish(m);
  ROS_INFO("wirebonder_sim: trial %u: ||e^z||_2 %.3f um, max |e^z| %.3f um (true POI); ||e^y||_2 %.3f um, "
           "max |e^y| %.3f um", j_, r.ez_true_2norm_m * 1e6, r.ez_true_peak_m * 1e6, r.ey_2norm_m * 1e6,
           r.ey_peak_m * 1e6);
  if (last) {
    done_ = true;
    if (shutdown_when_done_) {
      // Repeats: with a recorder it waits (at most kRecorderCloseTimeoutS) for recorder/closed.
      finish_wall_ = ros::WallTime::now();
      shutdown_timer_ =
          nh_.createWallTimer(ros::WallDuration(kShutdownGraceS), &WirebonderSimRos::on_shutdown_timer, this);
    }
    return;
  }
  ++j_;
  try_start_trial();
}

void WirebonderSimRos::on_shutdown_timer(const ros::WallTimerEvent&) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (wait_for_recorder_ && !recorder_closed_ && (ros::WallTime::now() - finish_wall_).toSec() < kRecorderCloseTimeoutS)
    return;
  ros::requestShutdown();  // idempotent
}

}  // namespace poi_motion_ros
