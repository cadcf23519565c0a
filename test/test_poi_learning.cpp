// Learning the point-of-interest feedforward on the flexible machine (seed
// 001): the config files, the fused estimate, and the seed's Fig. 7
// comparison with the targets of issue 5.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "poi_motion/experiment/flexible_trial.hpp"
#include "poi_motion/learning/poi_learning.hpp"
#include "poi_motion/validation.hpp"

namespace poi_motion {
namespace {

const std::string kConfig = std::string(POI_MOTION_SOURCE_DIR) + "/config/";

double norm2(const std::vector<double>& x) {
  double s = 0.0;
  for (double v : x) s += v * v;
  return std::sqrt(s);
}

std::vector<double> minus(const std::vector<double>& a, const std::vector<double>& b) {
  std::vector<double> d(a.size());
  for (std::size_t k = 0; k < a.size(); ++k) d[k] = a[k] - b[k];
  return d;
}

std::string config_error(const std::string& yaml) {
  try {
    parse_learning_config(yaml, "test.yaml");
  } catch (const ConfigError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no ConfigError for:\n" << yaml;
  return "";
}

struct Fixture {
  FlexibleSetup setup = load_flexible_setup(kConfig + "flexible_machine.yaml");
  FlexibleModels models = load_flexible_models(kConfig + "flexible_models.yaml");
  LearningConfig cfg = load_learning_config(kConfig + "flexible_learning.yaml", setup.machine.h_s);
  Reference ref = generate_reference(setup.task, setup.machine.h_s);
};

//! J trials of learning; returns the true POI error 2-norm of each trial.
std::vector<double> learn(const Fixture& fx, const PoiLearner& learner, const Reference& ref, int trials,
                          FeedforwardParameters* p) {
  std::vector<double> out;
  for (int j = 0; j < trials; ++j) {
    const FlexibleTrial tr = run_flexible_trial(fx.setup.machine, ref, learner.feedforward(*p, ref),
                                                flexible_trial_seed(fx.setup.machine.seed, static_cast<std::size_t>(j)));
    out.push_back(norm2(tr.ez_true_m));
    if (j + 1 < trials) *p = learner.update(signals_of(tr), *p).next;
  }
  return out;
}

TEST(LearningConfig, ShippedFilesParse) {
  const LearningConfig n5 = load_learning_config(kConfig + "flexible_learning.yaml");
  EXPECT_EQ(n5.basis.n_theta(), 5u);
  EXPECT_EQ(n5.basis.xi_a, RationalBasis::seed_section_4_3().xi_a);
  EXPECT_EQ(n5.basis.xi_b, RationalBasis::seed_section_4_3().xi_b);
  EXPECT_EQ(n5.signal, LearningSignal::kFused);
  const LearningConfig n9 = load_learning_config(kConfig + "flexible_learning_n9.yaml");
  EXPECT_EQ(n9.basis.n_theta(), 9u);
  EXPECT_EQ(n9.basis.xi_a, RationalBasis::seed_section_5_2().xi_a);
  EXPECT_EQ(n9.basis.xi_b, RationalBasis::seed_section_5_2().xi_b);
  EXPECT_EQ(n9.k_max, 45);
}

TEST(LearningConfig, BadEntriesNameTheKey) {
  EXPECT_NE(config_error("learning: {error: camera}").find("learning.error = 'camera'"), std::string::npos);
  EXPECT_NE(config_error("learning: {method: dense}").find("learning.method = 'dense'"), std::string::npos);
  EXPECT_NE(config_error("learning: {trials: 0}").find("learning.trials"), std::string::npos);
  EXPECT_NE(config_error("learning: {k_max: -1}").find("learning.k_max"), std::string::npos);
  EXPECT_NE(config_error("learning: {w_e_per_m2: -1}").find("learning.w_e_per_m2"), std::string::npos);
  EXPECT_NE(config_error("learning: {basis: {xi_a: [[0], [1]], xi_b: [[1]]}}").find("learning.basis.xi_b (length)"),
            std::string::npos);
  EXPECT_NE(config_error("learning: {basis: {xi_a: [[0], [x]], xi_b: [[1], [0]]}}").find("learning.basis.xi_a[1][0]"),
            std::string::npos);
  EXPECT_NE(config_error("fusion: {crossover_hz: 5000}").find("fusion"), std::string::npos);
  EXPECT_NE(config_error("fusion: {drift_removal: magic}").find("fusion.drift_removal = 'magic'"), std::string::npos);
  EXPECT_NE(config_error("fusion: {deflection_correction: maybe}").find("fusion.deflection_correction"),
            std::string::npos);
  EXPECT_NE(config_error("learning: {speed: 1}").find("unknown key 'learning.speed'"), std::string::npos);
  EXPECT_NE(config_error("learning: {basis: {xi_a: [[0]], xi_b: [[2]]}}").find("learning"), std::string::npos);
}

TEST(PoiLearning, FusedEstimateSeesThePointOfInterest) {
  Fixture fx;
  const PoiLearner learner(learning_loop(fx.setup), fx.models, fx.cfg);
  const FlexibleTrial tr =
      run_flexible_trial(fx.setup.machine, fx.ref, learner.feedforward(learner.initial(), fx.ref), 1);
  const std::vector<double> z_hat = learner.fused_poi(tr.y_m, tr.acc_m_per_s2);
  const double fused = norm2(minus(z_hat, tr.z_true_m));
  const double encoder = norm2(minus(tr.y_m, tr.z_true_m));
  // Without the half-sample alignment of the period-mean accelerometer.
  const double unaligned = norm2(minus(ComplementaryFilter(fx.cfg.fusion).estimate(tr.y_m, tr.acc_m_per_s2).z_hat_m,
                                       tr.z_true_m));
  std::printf("[ measured ] ||z^ - z||_2 %.1f um (RMS %.3f um); encoder ||y - z||_2 %.1f um; without the "
              "accelerometer alignment %.1f um\n",
              fused * 1e6, fused / std::sqrt(static_cast<double>(tr.size())) * 1e6, encoder * 1e6, unaligned * 1e6);
  EXPECT_LT(fused, encoder / 5.0);
  EXPECT_LT(fused, unaligned / 1.5);
}

TEST(PoiLearning, ErrorSignalIsTheChosenOne) {
  Fixture fx;
  const FlexibleTrial tr = run_flexible_trial(fx.setup.machine, fx.ref, std::vector<double>(fx.ref.size(), 0.0), 3);
  for (LearningSignal s : {LearningSignal::kEncoder, LearningSignal::kFused, LearningSignal::kTrue}) {
    LearningConfig c = fx.cfg;
    c.signal = s;
    const PoiLearner learner(learning_loop(fx.setup), fx.models, c);
    const std::vector<double> z_hat = learner.fused_poi(tr.y_m, tr.acc_m_per_s2);
    const std::vector<double> e = learner.error_signal(signals_of(tr), z_hat);
    const std::vector<double>& z = s == LearningSignal::kEncoder ? tr.y_m : s == LearningSignal::kFused ? z_hat : tr.z_true_m;
    for (std::size_t k = 0; k < e.size(); k += 97) EXPECT_EQ(e[k], tr.r_m[k] - z[k]) << to_string(s) << " k " << k;
  }
  // On a real machine there is no z: asking for it is an error, not a zero.
  LearningConfig c = fx.cfg;
  c.signal = LearningSignal::kTrue;
  const PoiLearner learner(learning_loop(fx.setup), fx.models, c);
  TrialSignals t = signals_of(tr);
  t.z_true_m = nullptr;
  EXPECT_THROW(learner.error_signal(t, tr.y_m), ConfigError);
}

// The seed's Fig. 7 and issue 5's targets: minimising the fused estimate
// lowers the true POI error 2-norm >= 2.7x against minimising the encoder
// error, and ends within 10 % of minimising the true error.
TEST(PoiLearning, Fig7FusedBeatsEncoderAndNearsTheTrueOptimum) {
  for (std::uint64_t seed : {1u, 3u, 5u}) {
    Fixture fx;
    fx.setup.machine.seed = seed;
    const int trials = 4;
    double last[3] = {0, 0, 0};
    int i = 0;
    for (LearningSignal s : {LearningSignal::kEncoder, LearningSignal::kFused, LearningSignal::kTrue}) {
      LearningConfig c = fx.cfg;
      c.signal = s;
      const PoiLearner learner(learning_loop(fx.setup), fx.models, c);
      FeedforwardParameters p = learner.initial();
      const std::vector<double> e = learn(fx, learner, fx.ref, trials, &p);
      std::printf("[ measured ] seed %llu, minimising %-7s: ||r - z||_2 per trial",
                  static_cast<unsigned long long>(seed), to_string(s));
      for (double v : e) std::printf(" %.1f", v * 1e6);
      std::printf(" um\n");
      last[i++] = e.back();
    }
    std::printf("[ measured ] seed %llu: encoder / fused = %.2f x (target >= 2.7); fused / true = %.3f (target "
                "<= 1.10)\n",
                static_cast<unsigned long long>(seed), last[0] / last[1], last[1] / last[2]);
    EXPECT_GE(last[0] / last[1], 2.7) << "seed " << seed;
    EXPECT_LE(last[1] / last[2], 1.10) << "seed " << seed;
    EXPECT_GE(last[1] / last[2], 1.0 - 0.05) << "seed " << seed;  // the truth is the optimum, up to noise
  }
}

// The extension: taking the tip's quasi-static deflection (fitted m_p / k
// times the accelerometer) out of the encoder before the low-pass.
TEST(PoiLearning, DeflectionCorrectionReachesTheTrueOptimum) {
  Fixture fx;
  LearningConfig corrected = load_learning_config(kConfig + "flexible_learning_corrected.yaml", fx.setup.machine.h_s);
  ASSERT_TRUE(corrected.deflection_correction);
  corrected.basis = fx.cfg.basis;  // the same n_theta = 5 problem as Fig7 above
  corrected.k_max = fx.cfg.k_max;
  const FlexibleTrial tr =
      run_flexible_trial(fx.setup.machine, fx.ref, std::vector<double>(fx.ref.size(), 0.0), 1);
  const double plain = norm2(minus(PoiLearner(learning_loop(fx.setup), fx.models, fx.cfg).fused_poi(tr.y_m, tr.acc_m_per_s2), tr.z_true_m));
  const double with = norm2(minus(PoiLearner(learning_loop(fx.setup), fx.models, corrected).fused_poi(tr.y_m, tr.acc_m_per_s2), tr.z_true_m));
  double last[2] = {0, 0};
  int i = 0;
  for (LearningSignal s : {LearningSignal::kFused, LearningSignal::kTrue}) {
    LearningConfig c = corrected;
    c.signal = s;
    const PoiLearner learner(learning_loop(fx.setup), fx.models, c);
    FeedforwardParameters p = learner.initial();
    last[i++] = learn(fx, learner, fx.ref, 3, &p).back();
  }
  std::printf("[ measured ] ||z^ - z||_2: %.1f um with the deflection correction, %.1f um without; minimising the "
              "corrected estimate: %.2f um against %.2f um for the true error (%+.2f %%)\n",
              with * 1e6, plain * 1e6, last[0] * 1e6, last[1] * 1e6, 100.0 * (last[0] / last[1] - 1.0));
  EXPECT_LT(with, plain / 4.0);
  EXPECT_LT(last[0] / last[1], 1.02);
}

// Monotone learning in every shipped configuration, not only the one the
// ROS test runs (n_theta = 5, fused).  For each learning file, method and
// error signal, six trials: the error the learning is judged by (the true
// POI error when the fused or the true error is minimised; the encoder error
// when the encoder's is) never rises more than 1 % above the previous trial's
// and ends below a limit set from the measured final / first ratio.
// Measured (seeded, so fixed numbers): after the first update each case sits
// at its noise floor, where consecutive trials differ by at most 0.4 % (n5
// fused); the 1 % is the ROS test's rule, 2.5x that.  The final ratios,
// each limit about 1.2x its measured value: encoder 0.528, n5 fused 0.146,
// n5 true 0.138, n9 fused 0.094, n9 true 0.081, corrected 0.081, polynomial
// 0.984 (B = 1 cannot cancel the resonance), norm-optimal 0.094.
struct MonotoneCase {
  const char* file;
  LearningMethod method;
  LearningSignal signal;
  double final_ratio_max;
};

TEST(PoiLearning, EveryShippedConfigurationLearnsMonotonically) {
  const MonotoneCase cases[] = {
      {"flexible_learning.yaml", LearningMethod::kRbf, LearningSignal::kEncoder, 0.63},
      {"flexible_learning.yaml", LearningMethod::kRbf, LearningSignal::kFused, 0.18},
      {"flexible_learning.yaml", LearningMethod::kRbf, LearningSignal::kTrue, 0.17},
      {"flexible_learning_n9.yaml", LearningMethod::kRbf, LearningSignal::kFused, 0.115},
      {"flexible_learning_n9.yaml", LearningMethod::kRbf, LearningSignal::kTrue, 0.10},
      {"flexible_learning_corrected.yaml", LearningMethod::kRbf, LearningSignal::kFused, 0.10},
      {"flexible_learning.yaml", LearningMethod::kPolynomial, LearningSignal::kFused, 0.99},
      {"flexible_learning.yaml", LearningMethod::kNormOptimal, LearningSignal::kFused, 0.115},
  };
  const int trials = 6;
  for (const MonotoneCase& mc : cases) {
    Fixture fx;
    LearningConfig c = load_learning_config(kConfig + mc.file, fx.setup.machine.h_s);
    c.method = mc.method;
    c.signal = mc.signal;
    const PoiLearner learner(learning_loop(fx.setup), fx.models, c);
    FeedforwardParameters p = learner.initial();
    std::vector<double> f = learner.feedforward(p, fx.ref);
    std::vector<double> e_min, e_true;
    for (int j = 0; j < trials; ++j) {
      const FlexibleTrial tr = run_flexible_trial(fx.setup.machine, fx.ref, f,
                                                  flexible_trial_seed(fx.setup.machine.seed, static_cast<std::size_t>(j)));
      const LearningUpdate u = learner.update(signals_of(tr), p);
      e_min.push_back(norm2(u.error_m));
      e_true.push_back(norm2(tr.ez_true_m));
      if (mc.method == LearningMethod::kNormOptimal) {
        f = u.f_next_n;
      } else {
        p = u.next;
        f = learner.feedforward(p, fx.ref);
      }
    }
    const char* method = mc.method == LearningMethod::kRbf          ? "rbf"
                         : mc.method == LearningMethod::kPolynomial ? "polynomial"
                                                                    : "norm_optimal";
    std::printf("[ measured ] %-33s %-12s %-7s minimised error per trial [um]:", mc.file, method, to_string(mc.signal));
    for (double v : e_min) std::printf(" %.2f", v * 1e6);
    std::printf("; true:");
    for (double v : e_true) std::printf(" %.2f", v * 1e6);
    std::printf("\n");
    const std::vector<double>& judged = mc.signal == LearningSignal::kEncoder ? e_min : e_true;
    const std::string where = std::string(mc.file) + " " + method + " " + to_string(mc.signal);
    for (int j = 1; j < trials; ++j) EXPECT_LE(judged[j], judged[j - 1] * 1.01) << where << " trial " << j;
    EXPECT_LT(judged.back(), mc.final_ratio_max * judged.front()) << where;
  }
}

TEST(PoiLearning, LearnedThetaCarriesToAnotherTask) {
  Fixture fx;
  const PoiLearner learner(learning_loop(fx.setup), fx.models, fx.cfg);
  FeedforwardParameters p = learner.initial();
  learn(fx, learner, fx.ref, 3, &p);
  const Reference second = generate_reference(fx.setup.second_task, fx.setup.machine.h_s);
  FeedforwardParameters rigid = learner.initial();
  const double e_rigid = learn(fx, learner, second, 1, &rigid).back();
  const double e_carried = learn(fx, learner, second, 1, &p).back();
  std::printf("[ measured ] second task, no learning on it: rigid body %.1f um, theta from the default task %.1f um\n",
              e_rigid * 1e6, e_carried * 1e6);
  EXPECT_LT(e_carried, e_rigid / 3.0);
}

}  // namespace
}  // namespace poi_motion

TEST(RefuseFeedforwardUpdate, NamesWhyAnUpdateMustNotRun) {
  using poi_motion::refuse_feedforward_update;
  const std::vector<double> f = {0.0, 1.5, -2.0, 0.5};
  EXPECT_EQ(refuse_feedforward_update(1e-6, 5e-7, f, 10.0), "");
  EXPECT_EQ(refuse_feedforward_update(1e-6, 1e-6, f, 10.0), "") << "an unchanged cost is no rise";
  EXPECT_NE(refuse_feedforward_update(1e-6, 2e-6, f, 10.0).find("raised the cost"), std::string::npos);
  EXPECT_NE(refuse_feedforward_update(1e-6, std::nan(""), f, 10.0).find("not finite"), std::string::npos);
  const std::string big = refuse_feedforward_update(1e-6, 5e-7, f, 1.5);
  EXPECT_NE(big.find("-2 N at sample 2"), std::string::npos) << big;
  EXPECT_NE(big.find("|f| <= 1.5 N"), std::string::npos) << big;
  std::vector<double> g = f;
  g[1] = std::nan("");
  EXPECT_NE(refuse_feedforward_update(1e-6, 5e-7, g, 10.0).find("sample 1"), std::string::npos);
}
