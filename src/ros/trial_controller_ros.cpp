#include "poi_motion_ros/trial_controller_ros.hpp"

#include "poi_motion_ros/callback_guard.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <boost/make_shared.hpp>
#include <poi_motion/ForceCommand.h>
#include <poi_motion/LearningTask.h>
#include <poi_motion/TrialData.h>

#include "poi_motion/validation.hpp"
#include "poi_motion_ros/params.hpp"

namespace poi_motion_ros {

namespace {
constexpr std::size_t kQueue = 1000;
}  // namespace

TrialControllerRos::TrialControllerRos(ros::NodeHandle nh, ros::NodeHandle pnh)
    : nh_(nh), pnh_(pnh), pid_(poi_motion::PidGains{}, 1.0) {
  setup_ = poi_motion::load_flexible_setup(required_string_param(pnh_, "setup_file", "config/flexible_machine.yaml"));
  const poi_motion::FlexibleModels models =
      poi_motion::load_flexible_models(required_string_param(pnh_, "models_file", "config/flexible_models.yaml"));
  const poi_motion::LearningConfig cfg = poi_motion::load_learning_config(
      required_string_param(pnh_, "learning_file", "config/flexible_learning.yaml"), setup_.machine.h_s);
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
  ff_sub_ = nh_.subscribe("feedforward", 10, &TrialControllerRos::on_feedforward, this, hints);
  accel_sub_ = nh_.subscribe("accelerometer", kQueue, &TrialControllerRos::on_accelerometer, this, hints);
  encoder_sub_ = nh_.subscribe("encoder", kQueue, &TrialControllerRos::on_encoder, this, hints);
  ROS_INFO("trial_controller: %u trials of task '%s' (%zu samples), %s, n_theta %lld", trials_, task_name_.c_str(),
           ref_.size(), learn_ ? "learning between trials" : "fixed feedforward",
           static_cast<long long>(p_.theta.size()));
}

TrialControllerRos::~TrialControllerRos() {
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
  acc_.assign(ref_.size(), std::numeric_limits<double>::quiet_NaN());
  acc_received_ = 0;
  next_k_ = 0;
  first_tick_ = next_tick_;
  running_ = true;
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
    if (!running_) {
      // Between trials (the update is running) or after the job: hold the last
      // reference on the PID alone; the next trial begins at the next sample.
      publish_command(msg->header, msg->tick, pid_.update(msg->position_m - ref_.r_m.back()));
      next_tick_ = msg->tick + 1;
      return;
    }
    if (msg->tick != first_tick_ + next_k_) {
      ++ignored_samples_;
      ROS_WARN_THROTTLE(1.0, "trial_controller: ignored encoder tick %llu (expecting %llu, sample %zu of trial %u; "
                        "%llu ignored so far)", static_cast<unsigned long long>(msg->tick),
                        static_cast<unsigned long long>(first_tick_ + next_k_), next_k_, trial_,
                        static_cast<unsigned long long>(ignored_samples_));
      return;
    }
    const std::size_t k = next_k_++;
    y_.push_back(msg->position_m);
    publish_command(msg->header, msg->tick, pid_.update(msg->position_m - ref_.r_m[k]) + f_[k]);
    next_tick_ = msg->tick + 1;
    if (next_k_ == ref_.size() && acc_received_ == ref_.size()) publish_trial_data();
  });
}

void TrialControllerRos::on_accelerometer(const poi_motion::AccelerometerSample::ConstPtr& msg) {
  guard_callback("trial_controller", "accelerometer", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!running_ || msg->tick < first_tick_ || msg->tick >= first_tick_ + ref_.size()) return;
    double& a = acc_[static_cast<std::size_t>(msg->tick - first_tick_)];
    if (std::isnan(a)) ++acc_received_;
    a = msg->acceleration_m_per_s2;
    if (next_k_ == ref_.size() && acc_received_ == ref_.size()) publish_trial_data();
  });
}

void TrialControllerRos::publish_trial_data() {
  running_ = false;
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
  data_pub_.publish(d);
  if (trial_ + 1 >= trials_) {
    ROS_INFO("trial_controller: the job's %u trials are done", trials_);
    return;
  }
  if (!learn_) begin_trial(trial_ + 1, p_);
}

void TrialControllerRos::on_feedforward(const poi_motion::FeedforwardParams::ConstPtr& msg) {
  guard_callback("trial_controller", "feedforward", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    if (learn_ && !running_ && msg->trial == trials_ && trial_ + 1 == trials_) {
      ROS_INFO("trial_controller: theta for a trial %u after the job (not applied; the RBF-ILC node's report has it)",
               msg->trial);
      return;
    }
    if (!learn_ || running_ || msg->trial != trial_ + 1 || msg->trial >= trials_) {
      ROS_WARN("trial_controller: ignored feedforward for trial %u (trial %u %s)", msg->trial, trial_,
               running_ ? "running" : "done");
      return;
    }
    poi_motion::FeedforwardParameters p;
    p.theta = Eigen::Map<const Eigen::VectorXd>(msg->theta.data(), static_cast<Eigen::Index>(msg->theta.size()));
    p.kv_n_s_per_m = msg->kv_n_s_per_m;
    p.ka_kg = msg->ka_kg;
    try {
      // Refused, theta_j kept, when the update raised its cost or leaves the bounds.
      const std::string why = poi_motion::refuse_feedforward_update(msg->cost_initial, msg->cost_final,
                                                                    learner_->feedforward(p, ref_), max_feedforward_n_);
      if (!why.empty()) throw poi_motion::ConfigError(why);
      begin_trial(msg->trial, p);
    } catch (const std::exception& e) {
      ++updates_refused_;
      // Never applied silently: keep theta_j and say why.
      ROS_ERROR("trial_controller: feedforward for trial %u refused (%s); keeping theta of trial %u", msg->trial,
                e.what(), trial_);
      begin_trial(msg->trial, p_);
    }
  });
}

}  // namespace poi_motion_ros
