// The single-process closed loop: determinism, the encoder-only baseline,
// degraded sensors, outliers, slips, learning, and golden per-die numbers.
#include <gtest/gtest.h>

#include <cmath>
#include <algorithm>
#include <cstdlib>
#include <random>
#include <fstream>
#include <sstream>
#include <string>

#include "poi_motion/experiment/closed_loop.hpp"
#include "poi_motion/experiment/scenario.hpp"
#include "poi_motion/validation.hpp"
#include "poi_motion/vision/die_localizer.hpp"

#ifndef POI_MOTION_SOURCE_DIR
#define POI_MOTION_SOURCE_DIR "."
#endif

using namespace poi_motion;

namespace {

const std::string kConfig = std::string(POI_MOTION_SOURCE_DIR) + "/config/";

RunResult run(const Scenario& sc, std::uint64_t seed = 1, bool series = false) {
  RunOptions o;
  o.seed = seed;
  o.record_series = series;
  return run_closed_loop(sc, o);
}

Scenario scenario1(const std::string& extra = "") {
  return parse_scenario("dies: {offsets_um: [20, 15, 10, 5, 0]}\n" + extra);
}

void expect_finite(const RunResult& r) {
  for (const TickRecord& t : r.series) {
    ASSERT_TRUE(std::isfinite(t.z_hat_m) && std::isfinite(t.u_n) && std::isfinite(t.r_m)) << "t=" << t.t_s;
    ASSERT_TRUE(t.mode >= 1 && t.mode <= 3);
  }
}

}  // namespace

std::string config_error_of(const std::string& yaml) {
  try {
    parse_scenario(yaml, "test.yaml");
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

TEST(ClosedLoop, SameSeedSameNumbersBitForBit) {
  const Scenario sc = load_scenario(kConfig + "scenario1_hv1.yaml");
  const RunResult a = run(sc, 7, true), b = run(sc, 7, true), c = run(sc, 8, true);
  ASSERT_EQ(a.series.size(), b.series.size());
  for (std::size_t k = 0; k < a.series.size(); ++k) {
    ASSERT_EQ(a.series[k].z_hat_m, b.series[k].z_hat_m) << k;
    ASSERT_EQ(a.series[k].u_n, b.series[k].u_n) << k;
    ASSERT_EQ(a.series[k].z_true_m, b.series[k].z_true_m) << k;
  }
  bool differs = false;
  for (std::size_t k = 0; k < a.series.size(); ++k) differs |= a.series[k].z_hat_m != c.series[k].z_hat_m;
  EXPECT_TRUE(differs) << "another seed must draw other noise";
  expect_finite(a);
}

// GIVEN the encoder only WHEN the loop settles THEN it lands each die |Delta_i| off target.
TEST(ClosedLoop, EncoderOnlyMissesByTheOffset) {
  const RunResult r = run(scenario1("estimator: {bias: none}\n"));
  ASSERT_EQ(r.dies.size(), 5u);
  for (const DieMetrics& m : r.dies) {
    EXPECT_NEAR(m.sse_m, std::fabs(m.offset_m), 0.1e-6) << "die " << m.die;
    EXPECT_NEAR(m.mae_m, std::fabs(m.offset_m), 0.1e-6) << "die " << m.die;
  }
}

// GIVEN the augmented-bias estimator WHEN one run THEN every die ends within a
// few sigma/sqrt(50) of the target and the estimate is consistent with it.
TEST(ClosedLoop, AugmentedBiasLandsEveryDie) {
  const RunResult r = run(load_scenario(kConfig + "scenario1_hv1.yaml"), 1, true);
  for (const DieMetrics& m : r.dies) {
    EXPECT_LT(m.sse_m, 1.6e-6) << "die " << m.die;
    EXPECT_LT(m.mae_m, 1.6e-6) << "die " << m.die;
    EXPECT_EQ(m.frames_fused, 50) << "die " << m.die;
    EXPECT_NEAR(m.offset_sigma_end_m, 3.5e-6 / std::sqrt(50.0), 0.02e-6) << "die " << m.die;
  }
  EXPECT_EQ(r.diagnostics.frames_gated, 0u);
  expect_finite(r);
  // The reference starts on the estimate and ends on the target.
  for (int die = 0; die < 5; ++die) {
    const TickRecord& first = r.series[static_cast<std::size_t>(die * 400)];
    const TickRecord& last = r.series[static_cast<std::size_t>(die * 400 + 399)];
    EXPECT_NEAR(first.r_m, first.z_hat_m, 1e-7) << "die " << die + 1;
    EXPECT_NEAR(last.r_m, 220e-6, 1e-12) << "die " << die + 1;
  }
}

TEST(ClosedLoop, OutliersAreGatedAndCounted) {
  const Scenario sc = scenario1("sensors: {outlier_probability: 0.1}\n");
  const RunResult r = run(sc);
  EXPECT_GT(r.diagnostics.frames_gated, 10u);
  EXPECT_LT(r.diagnostics.frames_gated, 45u);
  for (const DieMetrics& m : r.dies) EXPECT_LT(m.sse_m, 2.0e-6) << "die " << m.die;
  // Without the gate the neighbouring die drags the estimate away.
  const RunResult ungated = run(scenario1("sensors: {outlier_probability: 0.1}\nestimator: {gating: false}\n"));
  double worst = 0.0;
  for (const DieMetrics& m : ungated.dies) worst = std::max(worst, m.sse_m);
  EXPECT_GT(worst, 3e-6);
}

TEST(ClosedLoop, DroppedFramesAndAMissingCameraDegrade) {
  const RunResult some = run(scenario1("sensors: {frame_drop_probability: 0.3}\n"));
  EXPECT_NEAR(static_cast<double>(some.diagnostics.frames_fused), 0.7 * 250, 25.0);
  for (const DieMetrics& m : some.dies) EXPECT_LT(m.sse_m, 2.0e-6) << "die " << m.die;

  const RunResult none = run(scenario1("sensors: {frame_drop_probability: 1.0}\n"), 1, true);
  EXPECT_EQ(none.diagnostics.frames_received, 0u);
  EXPECT_TRUE(none.diagnostics.vision_lost);
  for (const DieMetrics& m : none.dies) EXPECT_NEAR(m.sse_m, std::fabs(m.offset_m), 0.1e-6) << "die " << m.die;
  expect_finite(none);
}

TEST(ClosedLoop, VariableDelayAndFramesInFlight) {
  // tau 3 ms > h_vision 1 ms, plus up to 2 ms jitter: re-propagation only.
  const RunResult r = run(scenario1("sensors: {tau_vision_ms: 3.0, tau_vision_jitter_ms: 2.0}\n"));
  EXPECT_EQ(r.diagnostics.frames_too_old, 0u);
  EXPECT_GT(r.diagnostics.frames_fused, 200u);
  for (const DieMetrics& m : r.dies) EXPECT_LT(m.sse_m, 2.0e-6) << "die " << m.die;
  EXPECT_THROW(scenario1("sensors: {tau_vision_ms: 3.0}\nestimator: {fusion: larsen}\n"), ConfigError);
}

TEST(ClosedLoop, FollowsADieThatSlips) {
  const std::string slip = "disturbances: {slips: [{die: 3, time_ms: 115, amount_um: 6}]}\n";
  const RunResult on = run(scenario1(slip));
  const RunResult off = run(scenario1(slip + "estimator: {slip_detection: false}\n"));
  EXPECT_GE(on.diagnostics.slip_alarms, 1u);
  EXPECT_LT(on.dies[2].sse_m, 2.0e-6);
  EXPECT_GT(off.dies[2].sse_m, on.dies[2].sse_m);
  // The other dies are untouched by the detector.
  for (int d : {0, 1, 3, 4}) EXPECT_LT(on.dies[static_cast<std::size_t>(d)].sse_m, 1.6e-6) << "die " << d + 1;
}

// GIVEN the four shipped scenarios and 200 seeds each, no die slipping WHEN
// the loop runs THEN the CUSUM slip detector raises no more alarms than its
// design allows: an independent oracle runs the same two-sided CUSUM
// (the scenarios' allowance, threshold and clip, restarted at every die) on white
// N(0, 1) innovations, as a consistent filter's normalised innovations are,
// over as many frames per die as the loop fuses; the loop's alarm count must
// stay under the Poisson 99.9 % quantile of the oracle's expectation.  (Seen
// at threshold 9: 2 alarms in 4000 dies, both at h_vision = 1 ms; the oracle
// expects 2.5, 1.3e-3 per 50-frame die and none in 6 frames.)  An over-confident filter (innovation
// sigma too small) alarms far more often.
TEST(ClosedLoop, SlipDetectorIsSilentOnDiesThatDoNotSlip) {
  const EstimatorParams ep = load_scenario(kConfig + "scenario1_hv1.yaml").estimator;
  const double kappa = ep.cusum_drift, h = ep.cusum_threshold, clip = ep.cusum_clip;
  auto oracle_alarms_per_die = [&](int frames, std::uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> g(0.0, 1.0);
    const int dies = 200000;
    int alarms = 0;
    for (int d = 0; d < dies; ++d) {
      double pos = 0.0, neg = 0.0;
      for (int k = 0; k < frames; ++k) {
        const double n = std::clamp(g(rng), -clip, clip);
        pos = std::max(0.0, pos + n - kappa);
        neg = std::max(0.0, neg - n - kappa);
        if (pos > h || neg > h) {
          ++alarms;
          pos = neg = 0.0;
        }
      }
    }
    return static_cast<double>(alarms) / dies;
  };
  double expected = 0.0;
  std::uint64_t alarms = 0, dies = 0;
  for (const char* cfg : {"scenario1_hv1", "scenario1_hv8", "scenario2_hv1", "scenario2_hv8"}) {
    const Scenario sc = load_scenario(kConfig + cfg + ".yaml");
    ASSERT_TRUE(sc.slips.empty()) << cfg;
    ASSERT_EQ(sc.estimator.cusum_threshold, h) << cfg;
    ASSERT_EQ(sc.estimator.cusum_drift, kappa) << cfg;
    std::uint64_t cfg_alarms = 0, frames = 0, cfg_dies = 0;
    for (std::uint64_t seed = 1; seed <= 200; ++seed) {
      const RunResult r = run(sc, seed);
      cfg_alarms += r.diagnostics.slip_alarms;
      frames += r.diagnostics.frames_fused + r.diagnostics.frames_gated;
      cfg_dies += r.dies.size();
    }
    const int per_die = static_cast<int>(std::lround(static_cast<double>(frames) / static_cast<double>(cfg_dies)));
    const double p = oracle_alarms_per_die(per_die, 42);
    std::printf("[ measured ] %s: %llu slip alarms in %llu dies (%d frames each); white-innovation oracle %.2e "
                "per die\n",
                cfg, static_cast<unsigned long long>(cfg_alarms), static_cast<unsigned long long>(cfg_dies), per_die,
                p);
    expected += p * static_cast<double>(cfg_dies);
    alarms += cfg_alarms;
    dies += cfg_dies;
  }
  // Poisson 99.9 % quantile of the expected count.
  double cdf = 0.0, term = std::exp(-expected);
  std::uint64_t q = 0;
  for (; q < 10000; ++q) {
    cdf += term;
    if (cdf >= 0.999) break;
    term *= expected / static_cast<double>(q + 1);
  }
  std::printf("[ measured ] %llu alarms in %llu dies; oracle expects %.2f, 99.9 %% quantile %llu\n",
              static_cast<unsigned long long>(alarms), static_cast<unsigned long long>(dies), expected,
              static_cast<unsigned long long>(q));
  EXPECT_LE(alarms, q);
}

// Started from zero, the ILC learns the mass and damping from die 1 and
// shrinks the tracking error of the following moves.
TEST(ClosedLoop, IlcLearnsBetweenIterations) {
  Scenario sc = load_scenario(kConfig + "scenario1_hv1.yaml");
  sc.ilc.initial_from_model = false;
  const RunResult r = run(sc, 1, true);
  ASSERT_EQ(r.theta.size(), 5u);
  EXPECT_EQ(r.theta[0].norm(), 0.0);
  EXPECT_NEAR(r.theta[1](1), sc.plant.mass_kg, 0.1 * sc.plant.mass_kg);
  EXPECT_NEAR(r.theta[4](1), sc.plant.mass_kg, 0.05 * sc.plant.mass_kg);
  auto rms_move_error = [&](int die) {
    double s = 0.0;
    for (int k = 0; k < 120; ++k) {  // the 15 ms of the move
      const TickRecord& t = r.series[static_cast<std::size_t>(die * 400 + k)];
      s += (t.z_hat_m - t.r_m) * (t.z_hat_m - t.r_m);
    }
    return std::sqrt(s / 120.0);
  };
  EXPECT_LT(rms_move_error(3), rms_move_error(0) / 5.0)
      << "die 1: " << rms_move_error(0) << " m, die 4: " << rms_move_error(3) << " m";
  EXPECT_LT(r.dies[3].st_s, 0.05);

  // Started from the model, die 1 is already moved by feedforward and
  // settles about as fast as the learned ones.
  const RunResult m = run(load_scenario(kConfig + "scenario1_hv1.yaml"));
  EXPECT_EQ(m.theta[0](1), 4.0);
  EXPECT_LT(m.dies[0].st_s, 0.02);
  EXPECT_LT(m.dies[0].st_s, r.dies[0].st_s);
}

// The ILC driven by the RTS-smoothed die position of each finished iteration
// (ilc.error_source = smoothed) learns from a zero start as the filter-driven
// one does; on this rigid table it gains nothing (the error it sees is the
// offset's, which no feedforward removes), but it must not lose the dies:
// over 200 paired seeds the per-die SSE and MAE means equal the filter-driven
// ILC's to 0.01 um (the README's claim).
TEST(ClosedLoop, IlcFromTheSmoothedDieEstimate) {
  Scenario sc = load_scenario(kConfig + "scenario1_hv1.yaml");
  sc.ilc.initial_from_model = false;
  Scenario ss = sc;
  ss.ilc.error_source = IlcErrorSource::kSmoothed;
  const RunResult f = run(sc, 1, false);
  const RunResult s = run(ss, 1, false);
  ASSERT_EQ(s.theta.size(), 5u);
  // The smoothed error also holds the offset the reference was planned
  // without (it is known only from the whole iteration's frames), which the
  // mass term partly absorbs: m within 15 % (the filter-driven one: 2 %).
  EXPECT_NEAR(s.theta[4](1), sc.plant.mass_kg, 0.15 * sc.plant.mass_kg);
  EXPECT_NE(s.theta[2](1), f.theta[2](1));  // it did use another error

  // Paired seeds: the same noise drives both, so the difference of the means
  // is resolved far below the spread of either.
  const int seeds = 200;
  const std::size_t dies = f.dies.size();
  std::vector<double> d_sse(dies, 0.0), d_mae(dies, 0.0), d2_sse(dies, 0.0), d2_mae(dies, 0.0);
  for (int seed = 1; seed <= seeds; ++seed) {
    const RunResult a = run(sc, static_cast<std::uint64_t>(seed)), b = run(ss, static_cast<std::uint64_t>(seed));
    for (std::size_t d = 0; d < dies; ++d) {
      ASSERT_LT(b.dies[d].sse_m, 2e-6) << "seed " << seed << " die " << d + 1;
      const double ds = b.dies[d].sse_m - a.dies[d].sse_m, dm = b.dies[d].mae_m - a.dies[d].mae_m;
      d_sse[d] += ds / seeds;
      d_mae[d] += dm / seeds;
      d2_sse[d] += ds * ds / seeds;
      d2_mae[d] += dm * dm / seeds;
    }
  }
  for (std::size_t d = 0; d < dies; ++d) {
    const double se_sse = std::sqrt((d2_sse[d] - d_sse[d] * d_sse[d]) / (seeds - 1));
    const double se_mae = std::sqrt((d2_mae[d] - d_mae[d] * d_mae[d]) / (seeds - 1));
    std::printf("[ measured ] die %zu, %d seeds: smoothed - filter-driven ILC: SSE mean %+.5f um (paired sd %.5f), "
                "MAE mean %+.5f um (paired sd %.5f)\n",
                d + 1, seeds, d_sse[d] * 1e6, se_sse * 1e6, d_mae[d] * 1e6, se_mae * 1e6);
    // Measured: |SSE mean difference| <= 6e-5 um (paired sd <= 1e-4 um, so a
    // standard error of 7e-6 um), MAE <= 5e-6 um.  The limit 0.001 um is
    // ~15x the worst measured mean and 10x inside the README's 0.01 um.
    EXPECT_LE(std::fabs(d_sse[d]), 0.001e-6) << "die " << d + 1;
    EXPECT_LE(std::fabs(d_mae[d]), 0.001e-6) << "die " << d + 1;
  }
  EXPECT_NE(config_error_of("ilc: {error_source: camera}").find("ilc.error_source = 'camera'"), std::string::npos);
}

// GIVEN the full simulated machine (ODE table, rendered frames, sub-pixel
// localiser) with the ideal camera WHEN Scenario 1 runs THEN every frame is
// localised, the dies land far inside the synthetic camera's floor, and the
// run is deterministic.
TEST(ClosedLoop, FullMachineLocalisesEveryFrame) {
  Scenario sc = load_scenario(kConfig + "scenario1_hv1.yaml");
  sc.set_machine(Machine::kFull);
  sc.select_camera_profile("ideal");
  const RunResult a = run(sc, 3, true), b = run(sc, 3, false);
  EXPECT_EQ(a.vision_status[static_cast<std::size_t>(DieStatus::kFound)], 250u);
  EXPECT_GE(a.diagnostics.frames_fused, 245u);
  // Limits from 30 seeds of this scenario on the full machine (poi_run
  // config/scenario1_hv1.yaml --machine full --seeds 30): SSE p95 0.014-0.019
  // um on every die; MAE p95 0.367 um on die 1 (its offset is unknown until
  // the first frame) and 0.103-0.108 um on the others.  A single run above
  // ~1.6x the worst p95 is far out of the distribution (this one: SSE
  // 0.004-0.011 um, MAE 0.36 and 0.09-0.11 um); the exact numbers of seed 1
  // are the golden file's business.
  for (std::size_t d = 0; d < a.dies.size(); ++d) {
    EXPECT_LT(a.dies[d].sse_m, 0.03e-6) << "die " << d + 1;
    EXPECT_LT(a.dies[d].mae_m, d == 0 ? 0.45e-6 : 0.13e-6) << "die " << d + 1;
    EXPECT_EQ(a.dies[d].sse_m, b.dies[d].sse_m) << "same seed, same numbers";
  }
  expect_finite(a);
  EXPECT_GT(a.timing.render_s, 0.0);
  EXPECT_GT(a.timing.localize_s, 0.0);
}

// GIVEN the full machine's default camera (the faithful profile) WHEN
// Scenario 1 runs THEN every frame is still localised and, the filter being
// modelled on the camera (estimator.camera_model auto), fused: its NIS is
// that of a consistent filter, not the 0.2-0.35 of a filter that takes the
// camera's 3.5 um for white; no supervisor event; the dies end within the
// camera's error (what no filter removes: the per-die edge and the drift's
// offset, 2.7 um 1 sigma), and the run is deterministic.
TEST(ClosedLoop, FullMachineDefaultsToTheFaithfulCamera) {
  Scenario sc = load_scenario(kConfig + "scenario1_hv1.yaml");
  sc.set_machine(Machine::kFull);
  ASSERT_FALSE(sc.camera_errors.ideal());
  ASSERT_TRUE(sc.camera_modelled());
  const RunResult a = run(sc, 3, true), b = run(sc, 3, false);
  EXPECT_EQ(a.vision_status[static_cast<std::size_t>(DieStatus::kFound)], 250u);
  EXPECT_GE(a.diagnostics.frames_fused, 245u);
  const double nis = a.diagnostics.nis_sum / static_cast<double>(a.diagnostics.frames_fused);
  std::printf("full machine, faithful camera, seed 3: %llu frames fused, mean NIS %.3f, SSE um:",
              static_cast<unsigned long long>(a.diagnostics.frames_fused), nis);
  for (const DieMetrics& m : a.dies) std::printf(" %.3f", m.sse_m * 1e6);
  std::printf("\n");
  EXPECT_GT(nis, 0.6);
  EXPECT_LT(nis, 1.6);
  EXPECT_EQ(a.first_fault_tick, -1);
  EXPECT_EQ(a.learning_skipped, 0u);
  EXPECT_EQ(a.updates_refused, 0u);
  for (std::size_t d = 0; d < a.dies.size(); ++d) {
    EXPECT_LT(a.dies[d].sse_m, 12e-6) << "die " << d + 1;  // 3.5 sigma of 3.5 um
    EXPECT_EQ(a.dies[d].sse_m, b.dies[d].sse_m) << "same seed, same numbers";
  }
  expect_finite(a);
}

TEST(ClosedLoop, FullMachineWithFrictionAndFlexibleTable) {
  Scenario sc = scenario1(
      "simulation: {machine: full}\ncamera_errors: {profile: ideal}\nsensors: {h_vision_ms: 8}\n"
      "table: {coulomb_friction_n: 1.0, flexible: true}\n"
      "disturbances: {drift_um_per_s: 20, vibration_amplitude_um: 0.2, vibration_frequency_hz: 150}\n");
  const RunResult r = run(sc, 1, true);
  expect_finite(r);
  for (const DieMetrics& m : r.dies) EXPECT_LT(m.sse_m, 2.0e-6) << "die " << m.die;
}

// Golden per-die numbers: any change in the numbers of the closed loop shows
// here, for one seed of each shipped scenario on each machine.  Per die:
// SSE, MAE, ST (-1 = never settled) and a digest of the die's series, sums
// that no cancellation can hide: sum |z_hat|, sum k |z_hat| (k the tick in
// the die: a shift in time changes it), sum |u|, sum (z_hat - z_true)^2 and
// sum |vision| over the frames.  All are compared to 1e-9 relative (the runs
// are deterministic; the only slack is the 12 printed digits).  Regenerate
// with POI_MOTION_UPDATE_GOLDEN=1 after a deliberate change, and say why in
// the commit.
void check_golden(Machine machine, const std::string& file) {
  const std::string golden = std::string(POI_MOTION_SOURCE_DIR) + "/test/golden/" + file;
  std::ostringstream now;
  now.precision(12);
  now << "config,die,sse_m,mae_m,st_s,sum_abs_z_hat_m,sum_k_abs_z_hat_m,sum_abs_u_n,sum_sq_est_err_m2,"
         "sum_abs_vision_m,frames_fused\n";
  for (const char* cfg : {"scenario1_hv1", "scenario1_hv8", "scenario2_hv1", "scenario2_hv8"}) {
    Scenario sc = load_scenario(kConfig + cfg + ".yaml");
    sc.set_machine(machine);
    const RunResult r = run(sc, 1, true);
    ASSERT_FALSE(r.series.empty());
    for (const DieMetrics& m : r.dies) {
      double s_z = 0.0, s_kz = 0.0, s_u = 0.0, s_e = 0.0, s_v = 0.0;
      int k = 0;
      for (const TickRecord& t : r.series) {
        if (t.die != m.die) continue;
        ASSERT_TRUE(std::isfinite(t.z_hat_m) && std::isfinite(t.u_n)) << cfg << " t=" << t.t_s;
        s_z += std::fabs(t.z_hat_m);
        s_kz += static_cast<double>(k++) * std::fabs(t.z_hat_m);
        s_u += std::fabs(t.u_n);
        s_e += (t.z_hat_m - t.z_true_m) * (t.z_hat_m - t.z_true_m);
        if (std::isfinite(t.vision_m)) s_v += std::fabs(t.vision_m);
      }
      ASSERT_GT(k, 0) << cfg << " die " << m.die << ": no ticks in the series";
      now << cfg << ',' << m.die << ',' << m.sse_m << ',' << m.mae_m << ',' << (std::isnan(m.st_s) ? -1.0 : m.st_s)
          << ',' << s_z << ',' << s_kz << ',' << s_u << ',' << s_e << ',' << s_v << ',' << m.frames_fused << '\n';
    }
  }
  if (std::getenv("POI_MOTION_UPDATE_GOLDEN")) {
    std::ofstream(golden) << now.str();
    GTEST_SKIP() << "golden file rewritten: " << golden;
  }
  std::ifstream f(golden);
  ASSERT_TRUE(f.good()) << "missing " << golden << " (POI_MOTION_UPDATE_GOLDEN=1 writes it)";
  std::stringstream want;
  want << f.rdbuf();
  std::istringstream a(want.str()), b(now.str());
  std::string la, lb;
  int line = 0;
  while (std::getline(a, la)) {
    ASSERT_TRUE(static_cast<bool>(std::getline(b, lb))) << "fewer rows than the golden file " << golden;
    ++line;
    if (line == 1) {
      ASSERT_EQ(la, lb) << "the golden file's columns differ: regenerate it";
      continue;
    }
    std::istringstream sa(la), sb(lb);
    std::string fa, fb;
    int col = 0;
    while (std::getline(sa, fa, ',') && std::getline(sb, fb, ',')) {
      if (col++ < 2) {
        EXPECT_EQ(fa, fb) << file << " line " << line;
        continue;
      }
      const double va = std::stod(fa), vb = std::stod(fb);
      EXPECT_NEAR(vb, va, 1e-9 * std::max(1e-15, std::fabs(va)))
          << file << " line " << line << " column " << col << ": " << lb;
    }
  }
  EXPECT_FALSE(static_cast<bool>(std::getline(b, lb))) << "more rows than the golden file " << golden;
}

TEST(ClosedLoop, GoldenPerDieMetrics) { check_golden(Machine::kSynthetic, "closed_loop_metrics.csv"); }

// The main experiment's machine: ODE table, rendered frames, localiser.
TEST(ClosedLoop, GoldenPerDieMetricsFullMachine) { check_golden(Machine::kFull, "full_machine_metrics.csv"); }
