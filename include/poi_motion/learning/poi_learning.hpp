// Learning the point-of-interest feedforward on the flexible machine (seed
// 001, Algorithm 1): the pieces the single-process runner (poi_learn) and the
// ROS RBF-ILC node share, so both compute the same theta_{j+1} from the same
// trial.
//
// Per trial j (Algorithm 1, lines 4-14):
//   f_j   = Kv r' + Ka r'' + A(theta_j) B(theta_j)^-1 r''      (eq. 19, RbfIlc::feedforward)
//   run the trial: encoder y_j, accelerometer a_j (and, in simulation, z_j)
//   z^_j  = LP_zp(y_j) + HP_zp(double integral of a_j)          (eq. 4, ComplementaryFilter)
//   e_j   = r - y_j (signal "encoder"), r - z^_j ("fused") or r - z_j ("true")
//   theta_{j+1} from RbfIlc::update with G = S^ P^ (eq. 9): S^ = 1/(1 + P^y C)
//         and P^ = P^y for "encoder" (the seed's non-inferential ILC), P^z otherwise.
// P^y, P^z are the fitted models (config/flexible_models.yaml, poi_identify),
// C the machine's PID (pid_controller), never the simulator's parameters.
// The initial feedforward is the rigid-body one from the fitted model:
// Kv = c_t, Ka = m_t + m_p, theta = 0.
//
// Methods: "rbf" (the configured rational basis), "polynomial" (B = 1: only
// Kv, Ka learned, Remark 3) and "norm_optimal" (f itself, not task-flexible;
// NormOptimalIlc).
#pragma once

#include <string>
#include <vector>

#include "poi_motion/estimation/complementary_filter.hpp"
#include "poi_motion/control/pid.hpp"
#include "poi_motion/control/reference_task.hpp"
#include "poi_motion/identification/plant_models.hpp"
#include "poi_motion/learning/norm_optimal_ilc.hpp"
#include "poi_motion/learning/rbf_ilc.hpp"

namespace poi_motion {

//! Which error a learning update minimises.
enum class LearningSignal {
  kEncoder,  //!< e^y = r - y (what a machine without the point of interest would learn)
  kFused,    //!< r - z^, z^ the complementary-filter estimate (encoder + accelerometer)
  kTrue,     //!< r - z, the true POI (simulation only: the optimum to compare with)
};
const char* to_string(LearningSignal s);
//! "encoder" | "fused" | "true"; throws ConfigError naming `key`.
LearningSignal parse_learning_signal(const std::string& text, const std::string& key = "learning.error");

enum class LearningMethod { kRbf, kPolynomial, kNormOptimal };
const char* to_string(LearningMethod m);
//! "rbf" | "polynomial" | "norm_optimal"; throws ConfigError naming `key`.
LearningMethod parse_learning_method(const std::string& text, const std::string& key = "learning.method");

//! config/flexible_learning*.yaml.
struct LearningConfig {
  std::string source = "<memory>";
  LearningMethod method = LearningMethod::kRbf;
  LearningSignal signal = LearningSignal::kFused;
  RationalBasis basis = RationalBasis::seed_section_4_3();  //!< rbf only
  int trials = 10;              //!< trials per run, in [1, 10000]
  int k_max = 25;               //!< inner iterations per update (seed: 25 in simulation, 45 on the machine)
  double w_e = 1.0;             //!< [1/m^2]
  double w_f = 0.0;             //!< [1/N^2]
  double w_df = 0.0;            //!< [1/N^2]
  int advance_samples = 0;      //!< feedforward time advance [samples]
  bool learn_kv_ka = false;     //!< rbf: also learn Kv, Ka
  RbfInnerIteration iteration = RbfInnerIteration::kAppendixA;
  ComplementaryFilterParams fusion;  //!< the zero-phase complementary filter (sample period = machine h)
  //! fusion.deflection_correction: feed the low-pass y - (m_p / k) a instead of
  //! y, i.e. take the point of interest's quasi-static deflection out of the
  //! encoder with the fitted compliance (an extension of the seed's model-free
  //! filter: below the cross-over the encoder otherwise passes the spring's
  //! deflection m_p a / k, ~10 um at 10 m/s^2 here).
  bool deflection_correction = false;

  //! Throws ConfigError "<key> = <value>: <rule>".
  void validate() const;
};

//! Parses YAML text (keys: learning.{method, error, basis: {xi_a, xi_b}, trials,
//! k_max, w_e_per_m2, w_f_per_n2, w_df_per_n2, advance_samples, learn_kv_ka,
//! iteration}, fusion.{order, crossover_hz, noise_order, noise_cutoff_hz,
//! drift_removal}).  Unknown keys are refused.  Throws ConfigError naming the key.
LearningConfig parse_learning_config(const std::string& yaml_text, const std::string& source = "<string>",
                                     double h_s = 125e-6);
LearningConfig load_learning_config(const std::string& path, double h_s = 125e-6);

//! The measured data of one trial that learning may use (a FlexibleTrial, or
//! the arrays of a poi_motion/TrialData message).
struct TrialSignals {
  const std::vector<double>* r_m = nullptr;
  const std::vector<double>* v_ref_m_per_s = nullptr;
  const std::vector<double>* a_ref_m_per_s2 = nullptr;
  const std::vector<double>* f_n = nullptr;
  const std::vector<double>* y_m = nullptr;
  const std::vector<double>* acc_m_per_s2 = nullptr;
  const std::vector<double>* z_true_m = nullptr;  //!< may be null or empty (not in simulation)
};

//! The outcome of one update (any method).
struct LearningUpdate {
  FeedforwardParameters next;       //!< rbf / polynomial: p_{j+1}
  std::vector<double> f_next_n;     //!< norm_optimal: f_{j+1}; else empty
  std::vector<double> error_m;      //!< e_j that was minimised [m]
  std::vector<double> z_hat_m;      //!< the fused estimate of trial j [m] (always computed)
  std::string status;               //!< RbfIlcStatus / CG outcome
  double cost_initial = 0.0;
  double cost_final = 0.0;
  int iterations = 0;
};

//! The loop the feedforward acts through: its sample period and the feedback
//! controller that closes it on the encoder (G = S P of the learning model).
struct LearningLoop {
  double h_s = 125e-6;  //!< sample period [s], > 0
  PidGains pid;         //!< the loop's PID
};

class PoiLearner {
 public:
  //! Builds the model G and the filters.  Throws ConfigError (the models'
  //! sample period must equal the machine's).
  PoiLearner(const LearningLoop& loop, const FlexibleModels& models, const LearningConfig& config);

  const LearningConfig& config() const { return cfg_; }
  //! G = S^ P^z (fused, true) or S^ P^y (encoder).
  const TransferFunction& model() const { return g_; }
  const RbfIlc& rbf() const { return rbf_; }

  //! theta = 0 and the fitted rigid-body Kv = c_t, Ka = m_t + m_p.
  FeedforwardParameters initial() const;
  //! f of eq. 19 for a reference.
  std::vector<double> feedforward(const FeedforwardParameters& p, const Reference& ref) const;
  //! z^ = complementary-filter estimate from the encoder and the accelerometer [m].
  std::vector<double> fused_poi(const std::vector<double>& y_m, const std::vector<double>& acc_m_per_s2) const;
  //! e_j for the configured signal; "true" needs z_true (ConfigError otherwise).
  std::vector<double> error_signal(const TrialSignals& t, const std::vector<double>& z_hat_m) const;
  //! One update from trial j's data and p_j (norm_optimal: from f_j).  Throws ConfigError on bad input.
  LearningUpdate update(const TrialSignals& t, const FeedforwardParameters& current) const;

 private:
  LearningConfig cfg_;
  TransferFunction g_;
  RbfIlc rbf_;
  ComplementaryFilter fusion_;
  TwoMassParams fitted_;
};

//! Why a learned feedforward must not be applied, or "" when it may: its
//! update raised the cost it minimised (cost_final > cost_initial), or the
//! feedforward it gives on the task is not finite or exceeds max_abs_n
//! anywhere.  The caller keeps theta_j instead (trial_controller).
std::string refuse_feedforward_update(double cost_initial, double cost_final, const std::vector<double>& f_next_n,
                                      double max_abs_n);

}  // namespace poi_motion
