#include "poi_motion_ros/wirebonder_sim_ros.hpp"

#include "poi_motion_ros/callback_guard.hpp"

#include <cmath>

#include <boost/make_shared.hpp>
#include <diagnostic_msgs/DiagnosticArray.h>
#include <poi_motion/AccelerometerSample.h>
#include <poi_motion/EncoderSample.h>
#include <poi_motion/SimTrialTruth.h>
#include <rosgraph_msgs/Clock.h>

#include "poi_motion/validation.hpp"
#include "poi_motion_ros/diagnostics.hpp"
#include "poi_motion_ros/params.hpp"

namespace poi_motion_ros {

namespace {
constexpr std::size_t kQueue = 1000;
constexpr double kStartPollS = 0.01;
constexpr double kShutdownGraceS = 0.5;
// How far after the machine's next tick an announced trial may begin (ticks).
constexpr std::uint64_t kMaxTrialLead = 100000;
// The longest trial the simulator takes (ticks): 10^7 at 8 kHz is 21 min.
constexpr std::uint64_t kMaxSamples = 10000000;

double wall_now_s() { return ros::WallTime::now().toSec(); }
}  // namespace

WirebonderSimRos::WirebonderSimRos(ros::NodeHandle nh, ros::NodeHandle pnh) : nh_(nh), pnh_(pnh) {
  setup_ = poi_motion::load_flexible_setup(required_string_param(pnh_, "setup_file", "config/flexible_machine.yaml"));
  const int seed = optional_param(pnh_, "seed", static_cast<int>(setup_.machine.seed), "an integer");
  poi_motion::require(seed >= 0, pnh_.resolveName("seed"), seed, "must be an integer >= 0");
  seed_ = static_cast<std::uint64_t>(seed);
  start_timeout_s_ = optional_param(pnh_, "start_timeout_s", start_timeout_s_, "a number of seconds");
  poi_motion::require_in_range(pnh_.resolveName("start_timeout_s"), start_timeout_s_, 0.0, 1e6);
  close_timeout_s_ = optional_param(pnh_, "close_timeout_s", close_timeout_s_, "a number of seconds");
  poi_motion::require_in_range(pnh_.resolveName("close_timeout_s"), close_timeout_s_, 0.0, 1e6);
  shutdown_when_done_ = optional_param(pnh_, "shutdown_when_done", shutdown_when_done_, "a bool");
  wait_for_evaluator_ = optional_param(pnh_, "wait_for_evaluator", wait_for_evaluator_, "a bool");
  wait_for_recorder_ = optional_param(pnh_, "wait_for_recorder", wait_for_recorder_, "a bool");
  ros::param::param("/use_sim_time", use_sim_time_, false);

  lifecycle_ = std::make_unique<poi_motion::RunLifecycle>(start_timeout_s_, close_timeout_s_, kShutdownGraceS);
  lifecycle_->add_peer("a subscriber of encoder (the controller)", true);
  lifecycle_->add_peer("a publisher of command (the controller)", true);
  lifecycle_->add_peer("a publisher of controller/trial (the controller)", true);
  if (wait_for_evaluator_) {
    lifecycle_->add_peer("the evaluator (sim/evaluator_ready and a sim/trial_truth subscriber)", false);
    evaluator_closer_ = lifecycle_->add_closer("the evaluator (sim/evaluation_done)");
  }
  if (wait_for_recorder_) {
    lifecycle_->add_peer("the bag recorder (recorder/ready)", false);
    recorder_closer_ = lifecycle_->add_closer("the recorder (recorder/closed: its bag is closed)");
  }

  const ros::TransportHints hints = ros::TransportHints().tcpNoDelay();
  if (use_sim_time_) clock_pub_ = nh_.advertise<rosgraph_msgs::Clock>("/clock", kQueue);
  encoder_pub_ = nh_.advertise<poi_motion::EncoderSample>("encoder", kQueue);
  accel_pub_ = nh_.advertise<poi_motion::AccelerometerSample>("accelerometer", kQueue);
  truth_pub_ = nh_.advertise<poi_motion::SimTrialTruth>("sim/trial_truth", 100);
  diagnostics_pub_ = nh_.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
  command_sub_ = nh_.subscribe("command", kQueue, &WirebonderSimRos::on_command, this, hints);
  task_sub_ = nh_.subscribe("controller/trial", 10, &WirebonderSimRos::on_task, this, hints);
  if (wait_for_evaluator_) {
    evaluator_ready_sub_ = nh_.subscribe<std_msgs::Bool>(
        "sim/evaluator_ready", 1, [this](const std_msgs::Bool::ConstPtr& m) {
          std::lock_guard<std::mutex> lock(mutex_);
          evaluator_ready_ = evaluator_ready_ || m->data;
        }, ros::VoidConstPtr(), hints);
    evaluation_done_sub_ = nh_.subscribe<std_msgs::UInt64>(
        "sim/evaluation_done", 1, [this](const std_msgs::UInt64::ConstPtr&) {
          std::lock_guard<std::mutex> lock(mutex_);
          lifecycle_->closed(evaluator_closer_);
        }, ros::VoidConstPtr(), hints);
  }
  if (wait_for_recorder_) {
    recorder_ready_sub_ = nh_.subscribe<std_msgs::Bool>(
        "recorder/ready", 1, [this](const std_msgs::Bool::ConstPtr& m) {
          std::lock_guard<std::mutex> lock(mutex_);
          recorder_ready_ = recorder_ready_ || m->data;
        }, ros::VoidConstPtr(), hints);
    recorder_closed_sub_ = nh_.subscribe<std_msgs::UInt64>(
        "recorder/closed", 1, [this](const std_msgs::UInt64::ConstPtr&) {
          std::lock_guard<std::mutex> lock(mutex_);
          lifecycle_->closed(recorder_closer_);
        }, ros::VoidConstPtr(), hints);
  }
  ROS_INFO("wirebonder_sim: flexible machine (h = %g ms), seed %llu; waiting up to %g s for the trial controller",
           setup_.machine.h_s * 1e3, static_cast<unsigned long long>(seed_), start_timeout_s_);
  last_info_ = ros::WallTime::now();
  lifecycle_->begin(wall_now_s());
  start_timer_ = nh_.createWallTimer(ros::WallDuration(kStartPollS), &WirebonderSimRos::on_start_poll, this);
}

WirebonderSimRos::~WirebonderSimRos() {
  command_sub_.shutdown();
  task_sub_.shutdown();
  evaluator_ready_sub_.shutdown();
  evaluation_done_sub_.shutdown();
  recorder_ready_sub_.shutdown();
  recorder_closed_sub_.shutdown();
  start_timer_.stop();
  shutdown_timer_.stop();
}

bool WirebonderSimRos::done() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return lifecycle_->phase() == poi_motion::RunLifecycle::Phase::kFinishing ||
         lifecycle_->phase() == poi_motion::RunLifecycle::Phase::kDone;
}

WirebonderSimStats WirebonderSimRos::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

std::vector<bool> WirebonderSimRos::peers_present() const {
  std::vector<bool> p = {encoder_pub_.getNumSubscribers() > 0, command_sub_.getNumPublishers() > 0,
                         task_sub_.getNumPublishers() > 0};
  if (wait_for_evaluator_) p.push_back(evaluator_ready_ && truth_pub_.getNumSubscribers() > 0);
  if (wait_for_recorder_) p.push_back(recorder_ready_);
  return p;
}

void WirebonderSimRos::on_start_poll(const ros::WallTimerEvent&) {
  using Start = poi_motion::RunLifecycle::Start;
  std::lock_guard<std::mutex> lock(mutex_);
  if (lifecycle_->phase() != poi_motion::RunLifecycle::Phase::kWaitingForPeers) {
    start_timer_.stop();
    return;
  }
  switch (lifecycle_->poll_start(peers_present(), wall_now_s())) {
    case Start::kWait:
      if (due(&last_info_)) ROS_INFO("wirebonder_sim: waiting for %s", lifecycle_->missing().c_str());
      return;
    case Start::kStartWithout:
      ROS_WARN("wirebonder_sim: starting after %g s without %s", start_timeout_s_, lifecycle_->missing().c_str());
      [[fallthrough]];
    case Start::kStart:
      start_timer_.stop();
      ROS_INFO("wirebonder_sim: controller connected");
      try_start_trial();
      return;
    case Start::kGiveUp:
      start_timer_.stop();
      ROS_FATAL("wirebonder_sim: no trial controller after %g s (missing %s); giving up", start_timeout_s_,
                lifecycle_->missing().c_str());
      if (shutdown_when_done_) ros::requestShutdown();
      return;
  }
}

void WirebonderSimRos::on_task(const poi_motion::LearningTask::ConstPtr& msg) {
  guard_callback("wirebonder_sim", "task", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    if (in_trial_ && msg->trial == task_.trial && msg->tick == task_.tick) return;  // a repeat of the one running
    // Refused (and counted) unless it is a trial this machine can begin next.
    std::string why;
    if (msg->samples < 1 || msg->samples > kMaxSamples) {
      why = "samples = " + std::to_string(msg->samples) + " (accepted: [1, " + std::to_string(kMaxSamples) + "])";
    } else if (msg->trials < 1 || msg->trial >= msg->trials) {
      why = "trial = " + std::to_string(msg->trial) + " of trials = " + std::to_string(msg->trials) +
            " (accepted: trial < trials)";
    } else if (!in_trial_ && (msg->tick < next_tick_ || msg->tick - next_tick_ > kMaxTrialLead)) {
      // A trial may begin a little after the machine's next tick (the controller
      // took samples between trials, a forged one among them): the machine idles to it.
      why = "tick = " + std::to_string(msg->tick) + " (accepted: the machine's next tick " + std::to_string(next_tick_) +
            " to " + std::to_string(kMaxTrialLead) + " ticks later)";
    }
    if (in_trial_ && why.empty()) {
      why = "trial " + std::to_string(task_.trial) + " is still running";
    }
    if (!why.empty()) {
      ++stats_.refused_tasks;
      ROS_ERROR("wirebonder_sim: controller/trial refused: %s", why.c_str());
      return;
    }
    task_ = *msg;
    have_task_ = true;
    try_start_trial();
  });
}

void WirebonderSimRos::try_start_trial() {
  if (lifecycle_->phase() != poi_motion::RunLifecycle::Phase::kRunning || in_trial_ || !have_task_) return;
  have_task_ = false;
  // From rest, with the trial's own noise (the seed's protocol; poi_learn's).
  machine_ = std::make_unique<poi_motion::FlexibleMachine>(setup_.machine,
                                                           poi_motion::flexible_trial_seed(seed_, task_.trial));
  const std::int64_t first = static_cast<std::int64_t>(task_.tick);
  schedule_ = std::make_unique<poi_motion::LockstepScheduler>(first + static_cast<std::int64_t>(task_.samples), 1.0,
                                                              setup_.machine.h_s);
  schedule_->start(wall_now_s());
  z_true_.clear();
  z_true_.reserve(task_.samples);
  in_trial_ = true;
  k_ = first;
  schedule_->begin_tick(k_);
  if (schedule_->advance(wall_now_s()) == poi_motion::LockstepScheduler::Advance::kPublishEncoder) publish_sensors();
}

void WirebonderSimRos::publish_sensors() {
  const poi_motion::FlexibleSample s = machine_->measure();
  z_true_.push_back(s.z_true_m);
  const ros::Time stamp(static_cast<double>(k_) * setup_.machine.h_s);
  if (use_sim_time_) {
    auto c = boost::make_shared<rosgraph_msgs::Clock>();
    c->clock = stamp;
    clock_pub_.publish(c);
  }
  auto a = boost::make_shared<poi_motion::AccelerometerSample>();
  a->header.stamp = stamp;
  a->header.frame_id = "poi";
  a->tick = static_cast<std::uint64_t>(k_);
  a->acceleration_m_per_s2 = s.acc_m_per_s2;
  accel_pub_.publish(a);
  auto e = boost::make_shared<poi_motion::EncoderSample>();
  e->header.stamp = stamp;
  e->header.frame_id = "world";
  e->tick = static_cast<std::uint64_t>(k_);
  e->position_m = s.y_m;
  encoder_pub_.publish(e);
}

void WirebonderSimRos::on_command(const poi_motion::ForceCommand::ConstPtr& msg) {
  guard_callback("wirebonder_sim", "command", &callback_errors_, [&] {
    using Command = poi_motion::LockstepScheduler::Command;
    std::lock_guard<std::mutex> lock(mutex_);
    const Command c = in_trial_ ? schedule_->command(msg->tick) : Command::kStale;
    if (c == Command::kStale) {
      ++stats_.stale_commands;
      if (due(&last_warning_)) {
        ROS_WARN("wirebonder_sim: ignored a command for tick %llu (tick in flight: %lld%s; %llu stale so far)",
                 static_cast<unsigned long long>(msg->tick), static_cast<long long>(k_),
                 in_trial_ ? "" : ", between trials", static_cast<unsigned long long>(stats_.stale_commands));
      }
      return;
    }
    double u = msg->force_n;
    if (!std::isfinite(u)) {
      ++stats_.bad_commands;
      if (due(&last_warning_)) ROS_ERROR("wirebonder_sim: tick %lld: non-finite force; applying 0 N", static_cast<long long>(k_));
      u = 0.0;
    }
    machine_->apply(u);
    ++stats_.ticks_done;
    if (c == Command::kLastTick) {
      end_trial();
      return;
    }
    schedule_->begin_tick(++k_);
    if (schedule_->advance(wall_now_s()) == poi_motion::LockstepScheduler::Advance::kPublishEncoder) publish_sensors();
  });
}

void WirebonderSimRos::end_trial() {
  in_trial_ = false;
  ++stats_.trials_done;
  next_tick_ = task_.tick + task_.samples;
  auto t = boost::make_shared<poi_motion::SimTrialTruth>();
  t->header.stamp = ros::Time(static_cast<double>(task_.tick) * setup_.machine.h_s);
  t->header.frame_id = "world";
  t->trial = task_.trial;
  t->first_tick = task_.tick;
  t->z_true_m = z_true_;
  truth_pub_.publish(t);
  publish_diagnostics();
  ROS_INFO("wirebonder_sim: trial %u of %u done (%llu ticks from tick %llu)", task_.trial + 1, task_.trials,
           static_cast<unsigned long long>(task_.samples), static_cast<unsigned long long>(task_.tick));
  if (task_.trial + 1 < task_.trials) return;  // the controller announces the next one
  lifecycle_->finish(wall_now_s());
  if (shutdown_when_done_) {
    // Repeats until the evaluator and the recorder are done (or close_timeout_s).
    shutdown_timer_ =
        nh_.createWallTimer(ros::WallDuration(kShutdownGraceS), &WirebonderSimRos::on_shutdown_timer, this);
  }
}

void WirebonderSimRos::publish_diagnostics() {
  diagnostic_msgs::DiagnosticStatus st;
  st.name = "poi_motion wirebonder_sim";
  st.hardware_id = "poi_motion";
  st.values.push_back(diag_kv("ticks done", stats_.ticks_done));
  st.values.push_back(diag_kv("trials done", stats_.trials_done));
  st.values.push_back(diag_kv("stale commands", stats_.stale_commands));
  st.values.push_back(diag_kv("non-finite commands", stats_.bad_commands));
  st.values.push_back(diag_kv("refused trial announcements", stats_.refused_tasks));
  const bool bad = stats_.bad_commands > 0 || stats_.refused_tasks > 0;
  st.level = bad ? diagnostic_msgs::DiagnosticStatus::WARN : diagnostic_msgs::DiagnosticStatus::OK;
  st.message = bad ? "non-finite commands or refused trial announcements" : "every command applied";
  diagnostic_msgs::DiagnosticArray arr;
  arr.header.stamp = ros::Time(static_cast<double>(next_tick_) * setup_.machine.h_s);
  arr.status.push_back(st);
  diagnostics_pub_.publish(arr);
}

void WirebonderSimRos::on_shutdown_timer(const ros::WallTimerEvent&) {
  std::lock_guard<std::mutex> lock(mutex_);
  switch (lifecycle_->poll_end(wall_now_s())) {
    case poi_motion::RunLifecycle::End::kWait:
      return;
    case poi_motion::RunLifecycle::End::kTimedOut:
      ROS_ERROR("wirebonder_sim: no word from %s within %g s; shutting down anyway", lifecycle_->missing().c_str(),
                close_timeout_s_);
      break;
    case poi_motion::RunLifecycle::End::kShutdown:
      break;
  }
  ros::requestShutdown();  // idempotent
}

}  // namespace poi_motion_ros
