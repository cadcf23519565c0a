#include "poi_motion_ros/rbf_ilc_ros.hpp"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>

#include <boost/make_shared.hpp>
#include <poi_motion/FeedforwardParams.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <poi_motion/SimTrialTruth.h>

#include "poi_motion/io/mat_file.hpp"
#include "poi_motion/validation.hpp"
#include "poi_motion_ros/params.hpp"

namespace poi_motion_ros {

poi_motion::TrialSignals trial_signals(const poi_motion::TrialData& d, const std::vector<double>* z_true_m) {
  poi_motion::TrialSignals s;
  s.r_m = &d.r_m;
  s.v_ref_m_per_s = &d.v_ref_m_per_s;
  s.a_ref_m_per_s2 = &d.a_ref_m_per_s2;
  s.f_n = &d.f_n;
  s.y_m = &d.y_m;
  s.acc_m_per_s2 = &d.acc_m_per_s2;
  s.z_true_m = z_true_m && !z_true_m->empty() ? z_true_m : nullptr;
  return s;
}

poi_motion::FeedforwardParameters trial_parameters(const poi_motion::TrialData& d) {
  poi_motion::FeedforwardParameters p;
  p.theta = Eigen::Map<const Eigen::VectorXd>(d.theta.data(), static_cast<Eigen::Index>(d.theta.size()));
  p.kv_n_s_per_m = d.kv_n_s_per_m;
  p.ka_kg = d.ka_kg;
  return p;
}

RbfIlcRos::RbfIlcRos(ros::NodeHandle nh, ros::NodeHandle pnh) : nh_(nh), pnh_(pnh) {
  const poi_motion::FlexibleSetup setup =
      poi_motion::load_flexible_setup(required_string_param(pnh_, "setup_file", "config/flexible_machine.yaml"));
  const poi_motion::FlexibleModels models =
      poi_motion::load_flexible_models(required_string_param(pnh_, "models_file", "config/flexible_models.yaml"));
  poi_motion::LearningConfig cfg = poi_motion::load_learning_config(
      required_string_param(pnh_, "learning_file", "config/flexible_learning.yaml"), setup.machine.h_s);
  const std::string error = optional_param<std::string>(pnh_, "error", "", "a string");
  if (!error.empty()) cfg.signal = poi_motion::parse_learning_signal(error, pnh_.resolveName("error"));
  if (cfg.method == poi_motion::LearningMethod::kNormOptimal) {
    throw poi_motion::ConfigError(cfg.source + ": learning.method = 'norm_optimal': the node hands theta to the "
                                  "controller; norm-optimal ILC has no theta (use poi_learn)");
  }
  learner_ = std::make_unique<poi_motion::PoiLearner>(poi_motion::learning_loop(setup), models, cfg);
  report_ = optional_param<std::string>(pnh_, "report", "", "a folder path");
  bag_ = optional_param<std::string>(pnh_, "bag", "", "a .bag path");
  if (!report_.empty()) std::filesystem::create_directories(report_);
  needs_truth_ = cfg.signal == poi_motion::LearningSignal::kTrue;
  if (!bag_.empty()) {
    rosbag::Bag bag(bag_, rosbag::bagmode::Read);  // throws rosbag::BagException naming the file
    const std::string data_topic = nh_.resolveName("trial/data"), truth_topic = nh_.resolveName("sim/trial_truth");
    std::vector<poi_motion::TrialData::ConstPtr> trials;
    rosbag::View view(bag, rosbag::TopicQuery(std::vector<std::string>{data_topic, truth_topic}));
    for (const rosbag::MessageInstance& m : view) {
      if (const poi_motion::TrialData::ConstPtr d = m.instantiate<poi_motion::TrialData>()) trials.push_back(d);
      if (const poi_motion::SimTrialTruth::ConstPtr t = m.instantiate<poi_motion::SimTrialTruth>())
        truths_[t->trial] = t->z_true_m;
    }
    std::lock_guard<std::mutex> lock(mutex_);
    for (const poi_motion::TrialData::ConstPtr& d : trials) {
      const auto t = truths_.find(d->trial);
      process(*d, t == truths_.end() ? std::vector<double>{} : t->second);
    }
    ROS_INFO("rbf_ilc: %zu trials from %s", records_.size(), bag_.c_str());
    write_report();
    return;
  }
  ff_pub_ = nh_.advertise<poi_motion::FeedforwardParams>("feedforward", 10, /*latch=*/true);
  if (needs_truth_ || !report_.empty()) truth_sub_ = nh_.subscribe("sim/trial_truth", 10, &RbfIlcRos::on_truth, this);
  data_sub_ = nh_.subscribe("trial/data", 10, &RbfIlcRos::on_trial, this);
  ROS_INFO("rbf_ilc: %s, minimising the %s error, k_max %d%s%s", poi_motion::to_string(learner_->config().method),
           poi_motion::to_string(learner_->config().signal), learner_->config().k_max,
           report_.empty() ? "" : "; report in ", report_.c_str());
}

RbfIlcRos::~RbfIlcRos() {
  data_sub_.shutdown();
  truth_sub_.shutdown();
}

std::size_t RbfIlcRos::trials() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return records_.size();
}

poi_motion::FeedforwardParameters RbfIlcRos::process(const poi_motion::TrialData& d,
                                                     const std::vector<double>& z_true_m) {
  IlcTrialRecord rec;
  rec.data = d;
  rec.z_true_m = z_true_m;
  const auto t0 = std::chrono::steady_clock::now();
  rec.update = learner_->update(trial_signals(d, &rec.z_true_m), trial_parameters(d));
  rec.update_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  records_.push_back(std::move(rec));
  const IlcTrialRecord& r = records_.back();
  ROS_INFO("rbf_ilc: trial %u: %s in %.3f s, J %.4g -> %.4g", d.trial, r.update.status.c_str(), r.update_s,
           r.update.cost_initial, r.update.cost_final);
  return r.update.next;
}

void RbfIlcRos::on_truth(const poi_motion::SimTrialTruth::ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  // A trial already processed (the report only wants it) gets it now.
  for (IlcTrialRecord& r : records_) {
    if (r.data.trial == msg->trial && r.z_true_m.empty()) {
      r.z_true_m = msg->z_true_m;
      write_report();
      return;
    }
  }
  truths_[msg->trial] = msg->z_true_m;
  // Bounded: truths of trials whose data never came are dropped, oldest first.
  while (truths_.size() > 16) truths_.erase(truths_.begin());
  try_update();
}

void RbfIlcRos::on_trial(const poi_motion::TrialData::ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (pending_) ROS_WARN("rbf_ilc: trial %u replaced trial %u, still waiting for its truth", msg->trial, pending_->trial);
  pending_ = msg;
  try_update();
}

void RbfIlcRos::try_update() {
  if (!pending_) return;
  const auto t = truths_.find(pending_->trial);
  if (needs_truth_ && t == truths_.end()) return;  // sim/trial_truth of this trial not in yet
  const poi_motion::TrialData::ConstPtr msg = pending_;
  pending_.reset();
  std::vector<double> z_true;
  if (t != truths_.end()) {
    z_true = std::move(t->second);
    truths_.erase(t);
  }
  poi_motion::FeedforwardParameters next;
  try {
    next = process(*msg, z_true);
  } catch (const std::exception& e) {
    // Bad trial data: say so and hand back theta_j (the controller keeps going).
    ROS_ERROR("rbf_ilc: trial %u: %s; theta unchanged", msg->trial, e.what());
    next = trial_parameters(*msg);
  }
  auto ff = boost::make_shared<poi_motion::FeedforwardParams>();
  ff->header.stamp = ros::Time::now();
  ff->trial = msg->trial + 1;
  ff->theta.assign(next.theta.data(), next.theta.data() + next.theta.size());
  ff->kv_n_s_per_m = next.kv_n_s_per_m;
  ff->ka_kg = next.ka_kg;
  if (!records_.empty() && records_.back().data.trial == msg->trial) {
    ff->status = records_.back().update.status;
    ff->cost_initial = records_.back().update.cost_initial;
    ff->cost_final = records_.back().update.cost_final;
    ff->update_s = records_.back().update_s;
  } else {
    ff->status = "refused";
  }
  ff_pub_.publish(ff);
  write_report();
}

void RbfIlcRos::write_report() const {
  if (report_.empty() || records_.empty()) return;
  try {
    std::ofstream t(report_ + "/learning_trials.csv");
    t.precision(17);
    const std::size_t n_theta = records_.front().update.next.theta.size();
    t << "trial,update,cost_initial,cost_final,update_s,kv_next_n_s_per_m,ka_next_kg";
    for (std::size_t i = 0; i < n_theta; ++i) t << ",theta_next_" << i + 1;
    t << '\n';
    for (const IlcTrialRecord& r : records_) {
      t << r.data.trial << ',' << r.update.status << ',' << r.update.cost_initial << ',' << r.update.cost_final << ','
        << r.update_s << ',' << r.update.next.kv_n_s_per_m << ',' << r.update.next.ka_kg;
      for (Eigen::Index i = 0; i < r.update.next.theta.size(); ++i) t << ',' << r.update.next.theta[i];
      t << '\n';
    }
    std::ofstream s(report_ + "/trial_series.csv");
    s.precision(17);
    s << "trial,t_s,r_m,v_ref_m_per_s,a_ref_m_per_s2,f_n,y_m,acc_m_per_s2,z_hat_m,e_m,z_true_m\n";
    for (const IlcTrialRecord& r : records_) {
      const poi_motion::TrialData& d = r.data;
      for (std::size_t k = 0; k < d.r_m.size(); ++k) {
        s << d.trial << ',' << static_cast<double>(k) * d.h_s << ',' << d.r_m[k] << ',' << d.v_ref_m_per_s[k] << ','
          << d.a_ref_m_per_s2[k] << ',' << d.f_n[k] << ',' << d.y_m[k] << ',' << d.acc_m_per_s2[k] << ','
          << r.update.z_hat_m[k] << ',' << r.update.error_m[k] << ','
          << (k < r.z_true_m.size() ? r.z_true_m[k] : std::nan("")) << '\n';
      }
    }
    poi_motion::MatWriter mat(report_ + "/learning.mat");
    const poi_motion::TrialData& d0 = records_.front().data;
    std::vector<double> t_s(d0.r_m.size());
    for (std::size_t k = 0; k < t_s.size(); ++k) t_s[k] = static_cast<double>(k) * d0.h_s;
    mat.write("t_s", t_s);
    mat.write("r_m", d0.r_m);
    std::vector<std::vector<double>> f, y, a, zh, e, z;
    poi_motion::MatMatrix p{records_.size() + 1, 2 + n_theta, {}};
    p.data.assign(p.rows * p.cols, 0.0);
    auto put = [&p](std::size_t row, double kv, double ka, const double* th, std::size_t n) {
      p.data[row] = kv;
      p.data[p.rows + row] = ka;
      for (std::size_t i = 0; i < n; ++i) p.data[(2 + i) * p.rows + row] = th[i];
    };
    for (std::size_t j = 0; j < records_.size(); ++j) {
      const IlcTrialRecord& r = records_[j];
      if (r.data.r_m.size() != d0.r_m.size()) continue;  // another task: CSV only
      f.push_back(r.data.f_n);
      y.push_back(r.data.y_m);
      a.push_back(r.data.acc_m_per_s2);
      zh.push_back(r.update.z_hat_m);
      e.push_back(r.update.error_m);
      if (r.z_true_m.size() == r.data.r_m.size()) z.push_back(r.z_true_m);
      put(j, r.data.kv_n_s_per_m, r.data.ka_kg, r.data.theta.data(), std::min(n_theta, r.data.theta.size()));
    }
    const poi_motion::FeedforwardParameters& last = records_.back().update.next;
    put(records_.size(), last.kv_n_s_per_m, last.ka_kg, last.theta.data(), n_theta);
    mat.write_columns("f_n", f);
    mat.write_columns("y_m", y);
    mat.write_columns("acc_m_per_s2", a);
    mat.write_columns("z_hat_m", zh);
    mat.write_columns("e_m", e);
    if (z.size() == f.size()) mat.write_columns("z_true_m", z);
    mat.write("kv_ka_theta", p);
  } catch (const std::exception& e) {
    ROS_ERROR("rbf_ilc: writing the report to %s failed: %s", report_.c_str(), e.what());
  }
}

}  // namespace poi_motion_ros
