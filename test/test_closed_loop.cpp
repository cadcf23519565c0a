// The single-process closed loop: determinism, the encoder-only baseline,
// degraded sensors, outliers, slips, learning, and golden per-die numbers.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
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
// offset's, which no feedforward removes), but it must not lose the dies.
// (200 seeds, poi_run: SSE and MAE means equal to 0.01 um, ST median 2-4 ms
// longer at h_vision = 1 ms.)
TEST(ClosedLoop, IlcFromTheSmoothedDieEstimate) {
  Scenario sc = load_scenario(kConfig + "scenario1_hv1.yaml");
  sc.ilc.initial_from_model = false;
  const RunResult f = run(sc, 1, false);
  sc.ilc.error_source = IlcErrorSource::kSmoothed;
  const RunResult s = run(sc, 1, false);
  ASSERT_EQ(s.theta.size(), 5u);
  // The smoothed error also holds the offset the reference was planned
  // without (it is known only from the whole iteration's frames), which the
  // mass term partly absorbs: m within 15 % (the filter-driven one: 2 %).
  EXPECT_NEAR(s.theta[4](1), sc.plant.mass_kg, 0.15 * sc.plant.mass_kg);
  EXPECT_NE(s.theta[2](1), f.theta[2](1));  // it did use another error
  for (std::size_t d = 0; d < s.dies.size(); ++d) {
    std::printf("[ measured ] die %zu: SSE %.3f um (filter-driven ILC %.3f um), MAE %.3f um (%.3f), theta m %.4f kg "
                "(%.4f)\n",
                d + 1, s.dies[d].sse_m * 1e6, f.dies[d].sse_m * 1e6, s.dies[d].mae_m * 1e6, f.dies[d].mae_m * 1e6,
                s.theta[d](1), f.theta[d](1));
    EXPECT_LT(s.dies[d].sse_m, 2e-6);
    EXPECT_NEAR(s.dies[d].mae_m, f.dies[d].mae_m, 0.5e-6);
  }
  EXPECT_NE(config_error_of("ilc: {error_source: camera}").find("ilc.error_source = 'camera'"), std::string::npos);
}

// GIVEN the full simulated machine (ODE table, rendered frames, sub-pixel
// localiser) WHEN Scenario 1 runs THEN every frame is localised, the dies land
// far inside the synthetic camera's floor, and the run is deterministic.
TEST(ClosedLoop, FullMachineLocalisesEveryFrame) {
  Scenario sc = load_scenario(kConfig + "scenario1_hv1.yaml");
  sc.set_machine(Machine::kFull);
  const RunResult a = run(sc, 3, true), b = run(sc, 3, false);
  EXPECT_EQ(a.vision_status[static_cast<std::size_t>(DieStatus::kFound)], 250u);
  EXPECT_GE(a.diagnostics.frames_fused, 245u);
  for (std::size_t d = 0; d < a.dies.size(); ++d) {
    EXPECT_LT(a.dies[d].sse_m, 0.2e-6) << "die " << d + 1;
    EXPECT_LT(a.dies[d].mae_m, 0.5e-6) << "die " << d + 1;
    EXPECT_EQ(a.dies[d].sse_m, b.dies[d].sse_m) << "same seed, same numbers";
  }
  expect_finite(a);
  EXPECT_GT(a.timing.render_s, 0.0);
  EXPECT_GT(a.timing.localize_s, 0.0);
}

TEST(ClosedLoop, FullMachineWithFrictionAndFlexibleTable) {
  Scenario sc = scenario1(
      "simulation: {machine: full}\nsensors: {h_vision_ms: 8}\n"
      "table: {coulomb_friction_n: 1.0, flexible: true}\n"
      "disturbances: {drift_um_per_s: 20, vibration_amplitude_um: 0.2, vibration_frequency_hz: 150}\n");
  const RunResult r = run(sc, 1, true);
  expect_finite(r);
  for (const DieMetrics& m : r.dies) EXPECT_LT(m.sse_m, 2.0e-6) << "die " << m.die;
}

// Golden per-die numbers: any change in the numbers of the closed loop shows
// here.  Regenerate with POI_MOTION_UPDATE_GOLDEN=1 after a deliberate change.
TEST(ClosedLoop, GoldenPerDieMetrics) {
  const std::string golden = std::string(POI_MOTION_SOURCE_DIR) + "/test/golden/closed_loop_metrics.csv";
  std::ostringstream now;
  now.precision(12);
  now << "config,die,sse_m,mae_m,st_s\n";
  for (const char* cfg : {"scenario1_hv1", "scenario1_hv8", "scenario2_hv1", "scenario2_hv8"}) {
    const RunResult r = run(load_scenario(kConfig + cfg + ".yaml"));
    for (const DieMetrics& m : r.dies) {
      now << cfg << ',' << m.die << ',' << m.sse_m << ',' << m.mae_m << ',' << (std::isnan(m.st_s) ? -1.0 : m.st_s)
          << '\n';
    }
  }
  if (std::getenv("POI_MOTION_UPDATE_GOLDEN")) {
    std::ofstream(golden) << now.str();
    GTEST_SKIP() << "golden file rewritten: " << golden;
  }
  std::ifstream f(golden);
  ASSERT_TRUE(f.good()) << "missing " << golden;
  std::stringstream want;
  want << f.rdbuf();
  std::istringstream a(want.str()), b(now.str());
  std::string la, lb;
  int line = 0;
  while (std::getline(a, la)) {
    ASSERT_TRUE(static_cast<bool>(std::getline(b, lb))) << "fewer rows than the golden file";
    ++line;
    if (line == 1) continue;
    std::istringstream sa(la), sb(lb);
    std::string fa, fb;
    int col = 0;
    while (std::getline(sa, fa, ',') && std::getline(sb, fb, ',')) {
      if (col++ < 2) {
        EXPECT_EQ(fa, fb) << "line " << line;
        continue;
      }
      const double va = std::stod(fa), vb = std::stod(fb);
      EXPECT_NEAR(vb, va, 1e-9 * std::max(1e-6, std::fabs(va))) << "line " << line << " column " << col << ": " << lb;
    }
  }
}
