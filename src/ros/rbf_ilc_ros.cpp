#include "poi_motion_ros/rbf_ilc_ros.hpp"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>

#include <algorithm>
#include <limits>

#include <boost/make_shared.hpp>
#include <diagnostic_msgs/DiagnosticArray.h>
#include <poi_motion/FeedforwardParams.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <poi_motion/SimTrialTruth.h>

#include "poi_motion/io/mat_file.hpp"
#include "poi_motion/validation.hpp"
#include "poi_motion_ros/callback_guard.hpp"
#include "poi_motion_ros/diagnostics.hpp"
#include "poi_motion_ros/params.hpp"

namespace poi_motion_ros {

namespace {
constexpr double kNaN() { return std::numeric_limits<double>::quiet_NaN(); }
constexpr std::size_t kMaxSamples = 10000000;  // 21 min at 8 kHz: the simulator's longest trial
constexpr std::uint32_t kMaxTrial = 10000;      // ~trials' range
constexpr std::size_t kMaxPending = 16;

//! "" or "<name>[k] = <value> (accepted: ...)" for the first entry off [-limit, limit] or not finite.
std::string check_array(const std::vector<double>& v, const char* name, double limit, const char* unit) {
  for (std::size_t k = 0; k < v.size(); ++k) {
    if (!(std::fabs(v[k]) <= limit)) {
      return std::string(name) + "[" + std::to_string(k) + "] = " + poi_motion::format_value(v[k]) +
             " (accepted: finite, |x| <= " + poi_motion::format_value(limit) + " " + unit + ")";
    }
  }
  return "";
}
}  // namespace

std::string check_trial_data(const poi_motion::TrialData& d, std::size_t n_theta, double h_s) {
  if (d.trial >= kMaxTrial) {
    return "trial = " + std::to_string(d.trial) + " (accepted: [0, " + std::to_string(kMaxTrial) + "))";
  }
  const std::size_t n = d.r_m.size();
  if (n < 1 || n > kMaxSamples) {
    return "r_m has " + std::to_string(n) + " samples (accepted: [1, " + std::to_string(kMaxSamples) + "])";
  }
  if (d.first_tick > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()) - n) {
    return "first_tick = " + std::to_string(d.first_tick) + " (accepted: first_tick + N < 2^63)";
  }
  if (!(std::fabs(d.h_s - h_s) <= 1e-9 * h_s)) {
    return "h_s = " + poi_motion::format_value(d.h_s) + " s (accepted: the machine's " + poi_motion::format_value(h_s) +
           " s)";
  }
  const std::pair<const std::vector<double>*, const char*> arrays[] = {
      {&d.v_ref_m_per_s, "v_ref_m_per_s"}, {&d.a_ref_m_per_s2, "a_ref_m_per_s2"}, {&d.f_n, "f_n"},
      {&d.y_m, "y_m"}, {&d.acc_m_per_s2, "acc_m_per_s2"}};
  for (const auto& [v, name] : arrays) {
    if (v->size() != n) {
      return std::string(name) + " has " + std::to_string(v->size()) + " samples (accepted: " + std::to_string(n) +
             ", the length of r_m)";
    }
  }
  for (const std::string& why : {check_array(d.r_m, "r_m", 1e3, "m"), check_array(d.v_ref_m_per_s, "v_ref_m_per_s", 1e3, "m/s"),
                                 check_array(d.a_ref_m_per_s2, "a_ref_m_per_s2", 1e4, "m/s^2"),
                                 check_array(d.f_n, "f_n", 1e9, "N"),
                                 check_array(d.y_m, "y_m", 1e3, "m (NaN: a sample the controller refused)"),
                                 check_array(d.acc_m_per_s2, "acc_m_per_s2", 1e4,
                                             "m/s^2 (NaN: a sample the controller refused)")}) {
    if (!why.empty()) return why;
  }
  if (d.theta.size() != n_theta) {
    return "theta has " + std::to_string(d.theta.size()) + " entries (accepted: n_theta = " + std::to_string(n_theta) +
           ")";
  }
  if (std::string why = check_array(d.theta, "theta", std::numeric_limits<double>::max(), ""); !why.empty()) return why;
  if (!std::isfinite(d.kv_n_s_per_m)) return "kv_n_s_per_m = " + poi_motion::format_value(d.kv_n_s_per_m) + " (accepted: finite)";
  if (!std::isfinite(d.ka_kg)) return "ka_kg = " + poi_motion::format_value(d.ka_kg) + " (accepted: finite)";
  return "";
}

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
  h_s_ = setup.machine.h_s;
  n_theta_ = static_cast<std::size_t>(learner_->initial().theta.size());
  max_feedforward_n_ = optional_param(pnh_, "max_feedforward_n", 0.0, "a number of newtons", 0.0, 1e9);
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
      if (const std::string why = check_trial_data(*d, n_theta_, h_s_); !why.empty()) {
        ++trials_refused_;
        ROS_WARN("rbf_ilc: %s: trial %u not learned from: %s", bag_.c_str(), d->trial, why.c_str());
        continue;
      }
      const auto t = truths_.find(d->trial);
      try {
        process(*d, t == truths_.end() ? std::vector<double>{} : t->second);
      } catch (const std::exception& e) {
        ++update_errors_;
        ROS_ERROR("rbf_ilc: %s: trial %u: %s", bag_.c_str(), d->trial, e.what());
      }
    }
    ROS_INFO("rbf_ilc: %zu trials from %s", records_.size(), bag_.c_str());
    write_report();
    return;
  }
  ff_pub_ = nh_.advertise<poi_motion::FeedforwardParams>("feedforward", 10, /*latch=*/true);
  diagnostics_pub_ = nh_.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
  diagnostics_timer_ = nh_.createWallTimer(ros::WallDuration(0.1), &RbfIlcRos::on_diagnostics_timer, this);
  if (needs_truth_ || !report_.empty()) truth_sub_ = nh_.subscribe("sim/trial_truth", 10, &RbfIlcRos::on_truth, this);
  data_sub_ = nh_.subscribe("trial/data", 10, &RbfIlcRos::on_trial, this);
  ROS_INFO("rbf_ilc: %s, minimising the %s error, k_max %d%s%s", poi_motion::to_string(learner_->config().method),
           poi_motion::to_string(learner_->config().signal), learner_->config().k_max,
           report_.empty() ? "" : "; report in ", report_.c_str());
}

RbfIlcRos::~RbfIlcRos() {
  diagnostics_timer_.stop();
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
  // An update that raised its cost or whose feedforward leaves the bound is refused: theta_j kept.
  std::string why;
  try {
    const poi_motion::RbfIlc& rbf = learner_->rbf();
    double bound = max_feedforward_n_;
    if (!(bound > 0.0)) {
      double peak0 = 0.0;
      for (double f : rbf.feedforward(learner_->initial(), d.v_ref_m_per_s, d.a_ref_m_per_s2))
        peak0 = std::max(peak0, std::fabs(f));
      bound = 20.0 * peak0;
    }
    why = poi_motion::refuse_feedforward_update(rec.update.cost_initial, rec.update.cost_final,
                                                rbf.feedforward(rec.update.next, d.v_ref_m_per_s, d.a_ref_m_per_s2),
                                                bound);
  } catch (const std::exception& e) {
    why = e.what();  // B(theta_{j+1}) unstable
  }
  if (!why.empty()) {
    ++updates_refused_;
    last_refusal_ = "trial " + std::to_string(d.trial) + ": " + why;
    ROS_ERROR("rbf_ilc: trial %u: update refused (%s); theta_j kept", d.trial, why.c_str());
    rec.update.status = "refused: " + why;
    rec.update.next = trial_parameters(d);
  } else {
    ++trials_learned_;
  }
  rec.update_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  records_.push_back(std::move(rec));
  const IlcTrialRecord& r = records_.back();
  ROS_INFO("rbf_ilc: trial %u: %s in %.3f s, J %.4g -> %.4g", d.trial, r.update.status.c_str(), r.update_s,
           r.update.cost_initial, r.update.cost_final);
  return r.update.next;
}

void RbfIlcRos::on_truth(const poi_motion::SimTrialTruth::ConstPtr& msg) {
  guard_callback("rbf_ilc", "trial_truth", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    std::string why;
    if (msg->trial >= kMaxTrial) {
      why = "trial = " + std::to_string(msg->trial) + " (accepted: [0, " + std::to_string(kMaxTrial) + "))";
    } else if (msg->z_true_m.size() > kMaxSamples) {
      why = "z_true_m has " + std::to_string(msg->z_true_m.size()) + " samples (accepted: <= 10^7)";
    } else {
      why = check_array(msg->z_true_m, "z_true_m", 1e3, "m");
    }
    if (!why.empty()) {
      ++truths_refused_;
      ROS_WARN_THROTTLE(1.0, "rbf_ilc: sim/trial_truth refused: %s (%llu so far)", why.c_str(),
                        static_cast<unsigned long long>(truths_refused_));
      return;
    }
    // A trial already processed (the report only wants it) gets it now.
    for (IlcTrialRecord& r : records_) {
      if (r.data.trial == msg->trial && r.z_true_m.empty() && r.data.r_m.size() == msg->z_true_m.size()) {
        r.z_true_m = msg->z_true_m;
        write_report();
        return;
      }
    }
    truths_[msg->trial] = msg->z_true_m;
    // Bounded: truths of trials whose data never came are dropped, oldest first.
    while (truths_.size() > kMaxPending) truths_.erase(truths_.begin());
    try_update();
  });
}

void RbfIlcRos::on_trial(const poi_motion::TrialData::ConstPtr& msg) {
  guard_callback("rbf_ilc", "trial_data", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    ++trials_received_;
    if (const std::string why = check_trial_data(*msg, n_theta_, h_s_); !why.empty()) {
      // Not learned from.  Answered with theta_j ("refused") when it has a usable
      // one, so a controller waiting after a trial with refused samples goes on.
      ++trials_refused_;
      last_refusal_ = "trial " + std::to_string(msg->trial) + ": " + why;
      ROS_WARN_THROTTLE(1.0, "rbf_ilc: trial/data of trial %u not learned from: %s (%llu refused so far)", msg->trial,
                        why.c_str(), static_cast<unsigned long long>(trials_refused_));
      bool usable = msg->trial < kMaxTrial && msg->theta.size() == n_theta_ && std::isfinite(msg->kv_n_s_per_m) &&
                    std::isfinite(msg->ka_kg);
      for (double t : msg->theta) usable = usable && std::isfinite(t);
      if (usable) publish_feedforward(*msg, trial_parameters(*msg), "refused: " + why, kNaN(), kNaN(), 0.0);
      return;
    }
    if (needs_truth_) {
      pending_[msg->trial] = msg;  // a later message of the same trial replaces it
      while (pending_.size() > kMaxPending) {
        ++pending_dropped_;
        ROS_WARN("rbf_ilc: trial %u dropped: its truth never came", pending_.begin()->first);
        pending_.erase(pending_.begin());
      }
    } else {
      pending_[msg->trial] = msg;
    }
    try_update();
  });
}

void RbfIlcRos::try_update() {
  for (auto it = pending_.begin(); it != pending_.end();) {
    const auto t = truths_.find(it->first);
    if (needs_truth_ && t == truths_.end()) {  // sim/trial_truth of this trial not in yet
      ++it;
      continue;
    }
    const poi_motion::TrialData::ConstPtr msg = it->second;
    it = pending_.erase(it);
    std::vector<double> z_true;
    if (t != truths_.end()) {
      z_true = std::move(t->second);
      truths_.erase(t);
    }
    try {
      const poi_motion::FeedforwardParameters next = process(*msg, z_true);
      const IlcTrialRecord& r = records_.back();
      publish_feedforward(*msg, next, r.update.status, r.update.cost_initial, r.update.cost_final, r.update_s);
    } catch (const std::exception& e) {
      // Bad trial data: say so and hand back theta_j (the controller keeps going).
      ++update_errors_;
      last_refusal_ = "trial " + std::to_string(msg->trial) + ": " + e.what();
      ROS_ERROR("rbf_ilc: trial %u: %s; theta unchanged", msg->trial, e.what());
      publish_feedforward(*msg, trial_parameters(*msg), std::string("refused: ") + e.what(), kNaN(), kNaN(), 0.0);
    }
    write_report();
  }
}

void RbfIlcRos::publish_feedforward(const poi_motion::TrialData& msg, const poi_motion::FeedforwardParameters& next,
                                    const std::string& status, double cost_initial, double cost_final,
                                    double update_s) {
  auto ff = boost::make_shared<poi_motion::FeedforwardParams>();
  ff->header.stamp = ros::Time::now();
  ff->trial = msg.trial + 1;
  ff->theta.assign(next.theta.data(), next.theta.data() + next.theta.size());
  ff->kv_n_s_per_m = next.kv_n_s_per_m;
  ff->ka_kg = next.ka_kg;
  ff->status = status;
  ff->cost_initial = cost_initial;
  ff->cost_final = cost_final;
  ff->update_s = update_s;
  ff_pub_.publish(ff);
}

void RbfIlcRos::on_diagnostics_timer(const ros::WallTimerEvent&) {
  guard_callback("rbf_ilc", "diagnostics", &callback_errors_, [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    diagnostic_msgs::DiagnosticStatus st;
    st.name = "poi_motion rbf_ilc";
    st.hardware_id = "poi_motion";
    st.values.push_back(diag_kv("trials received", trials_received_));
    st.values.push_back(diag_kv("trials learned from", trials_learned_));
    st.values.push_back(diag_kv("trial data refused", trials_refused_));
    st.values.push_back(diag_kv("updates refused", updates_refused_));
    st.values.push_back(diag_kv("update errors", update_errors_));
    st.values.push_back(diag_kv("truths refused", truths_refused_));
    st.values.push_back(diag_kv("trials dropped without truth", pending_dropped_));
    st.values.push_back(diag_kv("callback errors", callback_errors_.load()));
    st.values.push_back(diag_kv("last refusal", last_refusal_));
    const std::uint64_t bad = trials_refused_ + updates_refused_ + update_errors_ + truths_refused_ + pending_dropped_ +
                              callback_errors_.load();
    st.level = bad ? diagnostic_msgs::DiagnosticStatus::WARN : diagnostic_msgs::DiagnosticStatus::OK;
    st.message = bad ? "trials not learned from or updates refused (see the counters)" : "every trial learned from";
    diagnostic_msgs::DiagnosticArray arr;
    arr.header.stamp = ros::Time::now();
    arr.status.push_back(st);
    diagnostics_pub_.publish(arr);
  });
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
