// The offline RBF-ILC node of the design card (seed 001, Algorithm 1): at the
// end of each trial it takes the trial's data, estimates the point of
// interest by the zero-phase complementary filter, computes theta_{j+1}
// (poi_motion::PoiLearner::update, the code poi_learn uses) and hands it to
// the controller for the next trial.
//
// Live     subscribes trial/data (poi_motion/TrialData); publishes feedforward
//          (poi_motion/FeedforwardParams, trial = j + 1).  Only when it is
//          asked to minimise the true error (~error true, a simulation-only
//          baseline) or to write a report does it also take the simulator's
//          sim/trial_truth (poi_motion/SimTrialTruth); with ~error true each
//          update waits for the trial's truth.
// From a bag  ~bag: reads every trial/data (and sim/trial_truth) message of a recorded bag instead,
//          computes theta_{j+1} for each, writes the report and stops (the node
//          then exits; as a nodelet it stays idle).
// Report   ~report (folder, optional; created): after every trial
//          learning_trials.csv (trial, update status, costs, wall time, Kv, Ka,
//          theta_{j+1}), trial_series.csv (every sample of every trial, SI
//          units in the column names) and learning.mat (MATLAB: r_m, t_s and
//          per-trial N x J matrices f_n, y_m, acc_m_per_s2, z_hat_m, e_m,
//          z_true_m, and kv_ka_theta, J x (2 + n_theta): the parameters that
//          produced each trial, then the last update's).
// Parameters  ~setup_file, ~models_file, ~learning_file (required); ~error
//             ("encoder" | "fused" | "true"; default: the learning file's);
//             ~max_feedforward_n (N; default 20 x the peak of the rigid-body feedforward
//             on the trial's reference, the trial controller's default bound).
//
// Learning only from clean data (README, "Bad input and faults"): a trial/data
// whose arrays differ in length from r_m, hold a non-finite or implausible
// value (a sample the controller refused is NaN), whose theta has the wrong
// length, whose h_s is not the machine's or whose trial number is off [0, 10000)
// is not learned from; an update that raised its cost or whose feedforward
// leaves the bound is refused.  Either way the answer keeps theta_j (status
// "refused: <why>"), and /diagnostics ("poi_motion rbf_ilc", 10 Hz wall clock)
// counts it.  No exception leaves a callback (guard_callback).
//
// Threading: callbacks lock one mutex.  Not real-time safe (it is offline).
#pragma once

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <poi_motion/SimTrialTruth.h>
#include <poi_motion/TrialData.h>
#include <ros/ros.h>

#include "poi_motion/experiment/flexible_trial.hpp"
#include "poi_motion/learning/poi_learning.hpp"

namespace poi_motion_ros {

//! The learning inputs held by a TrialData message (pointers into it and into
//! z_true_m: both must outlive the result).  z_true_m: the simulation's truth
//! of the trial (sim/trial_truth), or null / empty when there is none.
poi_motion::TrialSignals trial_signals(const poi_motion::TrialData& d, const std::vector<double>* z_true_m = nullptr);
//! The feedforward parameters that produced the trial (theta_j, Kv, Ka).
poi_motion::FeedforwardParameters trial_parameters(const poi_motion::TrialData& d);
//! "" when d can be learned from, else why (the field, its value, the accepted range):
//! every array of r_m's length N in [1, 10^7], finite and plausible (|r|, |y| <= 1 km,
//! |r'| <= 1 km/s, |r''|, |acc| <= 1e4 m/s^2, |f| <= 1e9 N), theta of n_theta finite
//! entries, Kv and Ka finite, h_s the machine's, trial < 10000, first_tick + N < 2^63.
std::string check_trial_data(const poi_motion::TrialData& d, std::size_t n_theta, double h_s);

//! One trial as the node saw it.
struct IlcTrialRecord {
  poi_motion::TrialData data;
  std::vector<double> z_true_m;  //!< from sim/trial_truth, when asked for (else empty)
  poi_motion::LearningUpdate update;
  double update_s = 0.0;  //!< wall time of the update [s]
};

class RbfIlcRos {
 public:
  //! Not real-time safe.  Throws poi_motion::ConfigError naming the parameter,
  //! rosbag::BagException naming the bag.
  RbfIlcRos(ros::NodeHandle nh, ros::NodeHandle pnh);
  ~RbfIlcRos();
  RbfIlcRos(const RbfIlcRos&) = delete;
  RbfIlcRos& operator=(const RbfIlcRos&) = delete;

  //! Trials processed so far.
  std::size_t trials() const;
  //! True when run from a bag (the work is done in the constructor).
  bool from_bag() const { return !bag_.empty(); }

 private:
  void on_trial(const poi_motion::TrialData::ConstPtr& msg);
  void on_truth(const poi_motion::SimTrialTruth::ConstPtr& msg);
  //! With mutex_ held: the update of the pending trial when it has what it
  //! needs (its truth, when learning from the true error); publishes theta_{j+1}.
  void try_update();
  //! The update of one trial; with mutex_ held.  Returns theta_{j+1}.
  poi_motion::FeedforwardParameters process(const poi_motion::TrialData& d, const std::vector<double>& z_true_m);
  void write_report() const;
  //! Publishes theta_{j+1} for trial msg.trial + 1 (with mutex_ held).
  void publish_feedforward(const poi_motion::TrialData& msg, const poi_motion::FeedforwardParameters& next,
                           const std::string& status, double cost_initial, double cost_final, double update_s);
  void on_diagnostics_timer(const ros::WallTimerEvent&);

  ros::NodeHandle nh_, pnh_;
  std::unique_ptr<poi_motion::PoiLearner> learner_;
  std::string report_;
  std::string bag_;

  mutable std::mutex mutex_;
  std::vector<IlcTrialRecord> records_;

  bool needs_truth_ = false;   //!< the true error is minimised: wait for sim/trial_truth
  std::map<std::uint32_t, poi_motion::TrialData::ConstPtr> pending_;  //!< trial data waiting for its truth (bounded)
  std::map<std::uint32_t, std::vector<double>> truths_;  //!< sim/trial_truth by trial, not yet used
  double h_s_ = 0.0;             //!< the machine's sample period
  std::size_t n_theta_ = 0;
  double max_feedforward_n_ = 0.0;  //!< ~max_feedforward_n (0: 20 x the rigid-body peak of each trial's reference)
  // Counters (/diagnostics).
  std::uint64_t trials_received_ = 0, trials_learned_ = 0, trials_refused_ = 0, updates_refused_ = 0,
                update_errors_ = 0, truths_refused_ = 0, pending_dropped_ = 0;
  std::string last_refusal_;
  ros::Publisher ff_pub_, diagnostics_pub_;
  ros::Subscriber data_sub_, truth_sub_;
  ros::WallTimer diagnostics_timer_;
  std::atomic<std::uint64_t> callback_errors_{0};  //!< exceptions caught in callbacks (guard_callback)
};

}  // namespace poi_motion_ros
