#include "poi_motion_ros/trial_controller_ros.hpp"

#include <boost/make_shared.hpp>
#include <poi_motion/ForceCommand.h>
#include <poi_motion/TrialData.h>
#include <std_msgs/UInt32.h>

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
  z_true_.reserve(ref_.size());
  prepare_trial(0, p0);  // throws for a theta whose B is unstable
  const ros::TransportHints hints = ros::TransportHints().tcpNoDelay();
  command_pub_ = nh_.advertise<poi_motion::ForceCommand>("command", kQueue);
  data_pub_ = nh_.advertise<poi_motion::TrialData>("trial/data", 10, /*latch=*/true);
  ready_pub_ = nh_.advertise<std_msgs::UInt32>("trial/ready", 10, /*latch=*/true);
  ff_sub_ = nh_.subscribe("feedforward", 10, &TrialControllerRos::on_feedforward, this, hints);
  sample_sub_ = nh_.subscribe("trial/sample", kQueue, &TrialControllerRos::on_sample, this, hints);
  std_msgs::UInt32 r;
  r.data = 0;
  ready_pub_.publish(r);
  ROS_INFO("trial_controller: task '%s' (%zu samples), %s, n_theta %lld", task_name_.c_str(), ref_.size(),
           learn_ ? "learning between trials" : "fixed feedforward", static_cast<long long>(p_.theta.size()));
}

TrialControllerRos::~TrialControllerRos() {
  sample_sub_.shutdown();
  ff_sub_.shutdown();
}

void TrialControllerRos::prepare_trial(std::uint32_t j, const poi_motion::FeedforwardParameters& p) {
  f_ = learner_->feedforward(p, ref_);
  p_ = p;
  trial_ = j;
  pid_ = poi_motion::Pid(setup_.machine.pid, setup_.machine.h_s);  // from rest, as run_flexible_trial
  y_.clear();
  acc_.clear();
  z_true_.clear();
  next_k_ = 0;
}

void TrialControllerRos::on_sample(const poi_motion::TrialSample::ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (msg->trial != trial_ || msg->tick != next_k_ || msg->tick >= ref_.size()) {
    ROS_WARN_THROTTLE(1.0, "trial_controller: ignored sample %llu of trial %u (expecting %zu of trial %u)",
                      static_cast<unsigned long long>(msg->tick), msg->trial, next_k_, trial_);
    return;
  }
  const std::size_t k = next_k_++;
  y_.push_back(msg->position_m);
  acc_.push_back(msg->accel_poi_m_per_s2);
  z_true_.push_back(msg->z_true_m);
  const double u = pid_.update(msg->position_m - ref_.r_m[k]) + f_[k];
  auto c = boost::make_shared<poi_motion::ForceCommand>();
  c->header.stamp = msg->header.stamp;
  c->tick = static_cast<std::uint64_t>(trial_) * ref_.size() + k;
  c->force_n = u;
  command_pub_.publish(c);
  if (next_k_ < ref_.size()) return;
  publish_trial_data();
  if (!learn_) {
    prepare_trial(trial_ + 1, p_);
    std_msgs::UInt32 r;
    r.data = trial_;
    ready_pub_.publish(r);
  }
}

void TrialControllerRos::publish_trial_data() {
  auto d = boost::make_shared<poi_motion::TrialData>();
  d->header.stamp = ros::Time::now();
  d->trial = trial_;
  d->h_s = setup_.machine.h_s;
  d->task = task_name_;
  d->r_m = ref_.r_m;
  d->v_ref_m_per_s = ref_.v_m_per_s;
  d->a_ref_m_per_s2 = ref_.a_m_per_s2;
  d->f_n = f_;
  d->y_m = y_;
  d->acc_m_per_s2 = acc_;
  d->z_true_m = z_true_;
  d->theta.assign(p_.theta.data(), p_.theta.data() + p_.theta.size());
  d->kv_n_s_per_m = p_.kv_n_s_per_m;
  d->ka_kg = p_.ka_kg;
  data_pub_.publish(d);
}

void TrialControllerRos::on_feedforward(const poi_motion::FeedforwardParams::ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!learn_ || msg->trial != trial_ + 1 || next_k_ < ref_.size()) {
    ROS_WARN("trial_controller: ignored feedforward for trial %u (trial %u, sample %zu of %zu)", msg->trial, trial_,
             next_k_, ref_.size());
    return;
  }
  poi_motion::FeedforwardParameters p;
  p.theta = Eigen::Map<const Eigen::VectorXd>(msg->theta.data(), static_cast<Eigen::Index>(msg->theta.size()));
  p.kv_n_s_per_m = msg->kv_n_s_per_m;
  p.ka_kg = msg->ka_kg;
  try {
    prepare_trial(msg->trial, p);
  } catch (const std::exception& e) {
    // Never applied silently: keep theta_j and say why.
    ROS_ERROR("trial_controller: feedforward for trial %u refused (%s); keeping theta of trial %u", msg->trial,
              e.what(), trial_);
    prepare_trial(msg->trial, p_);
  }
  std_msgs::UInt32 r;
  r.data = trial_;
  ready_pub_.publish(r);
}

}  // namespace poi_motion_ros
