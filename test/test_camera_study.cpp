// The faithful camera's study (issue 14): the innovation checks against
// SciPy's chi-square quantiles and against sequences whose colour is known,
// the oracle against the RTS smoother where both models coincide, and the
// study's findings over 200 seeds of Scenario 1 at 1 ms (README, "A faithful
// camera": the tables these assertions guard).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <sstream>
#include <string>
#include <vector>

#include "poi_motion/estimation/rts_smoother.hpp"
#include "poi_motion/experiment/camera_study.hpp"
#include "poi_motion/statistics.hpp"
#include "poi_motion/validation.hpp"

using namespace poi_motion;

namespace {

std::string config(const char* name) { return std::string(POI_MOTION_SOURCE_DIR) + "/config/" + name; }

std::vector<double> normals(int n, std::uint64_t seed, double scale = 1.0) {
  Rng rng(seed);
  std::vector<double> v(static_cast<std::size_t>(n));
  for (double& x : v) x = scale * rng.normal();
  return v;
}

}  // namespace

TEST(CameraStudy, TheNisBandIsScipysChiSquareQuantiles) {
  // scipy.stats.chi2.ppf(0.025 / 0.975, K) / K.
  const struct {
    int K;
    double lo, hi;
  } cases[] = {{6, 0.20622404096520044, 2.4082292225746533},
               {31, 0.5657657606927581, 1.5558674062726443},
               {250, 0.8323911925800018, 1.1827545127151446},
               {2000, 0.9389730184076952, 1.0629211512248877}};
  for (const auto& c : cases) {
    const InnovationConsistency ic = innovation_consistency(normals(c.K, 7));
    EXPECT_NEAR(ic.nis_low, c.lo, 1e-6 * c.lo) << c.K;
    EXPECT_NEAR(ic.nis_high, c.hi, 1e-6 * c.hi) << c.K;
    EXPECT_NEAR(ic.rho_bound, 1.96 / std::sqrt(c.K), 1e-15);
  }
}

TEST(CameraStudy, TheChecksPassWhiteInnovationsAndCatchColourAndScale) {
  // Unit white noise passes both checks in about 95 % of sequences; twice
  // too large or an AR(1) colour fails them.
  int nis_ok = 0, white_ok = 0;
  const int runs = 400;
  for (int r = 0; r < runs; ++r) {
    const InnovationConsistency ic = innovation_consistency(normals(250, 100 + r));
    nis_ok += ic.nis_inside() ? 1 : 0;
    white_ok += ic.white() ? 1 : 0;
  }
  EXPECT_NEAR(nis_ok / static_cast<double>(runs), 0.95, 0.03);
  // Five lags at 5 % each, nearly independent: 0.95^5 = 0.77.
  EXPECT_NEAR(white_ok / static_cast<double>(runs), 0.77, 0.06);

  const InnovationConsistency big = innovation_consistency(normals(250, 3, 2.0));
  EXPECT_FALSE(big.nis_inside());
  EXPECT_NEAR(big.nis_mean, 4.0, 0.8);
  std::vector<double> ar = normals(250, 4);
  for (std::size_t k = 1; k < ar.size(); ++k) ar[k] = 0.5 * ar[k - 1] + std::sqrt(0.75) * ar[k];
  const InnovationConsistency col = innovation_consistency(ar);
  EXPECT_FALSE(col.white());
  EXPECT_NEAR(col.rho[0], 0.5, 0.15);
  EXPECT_NEAR(col.rho[1], 0.25, 0.15);
  EXPECT_THROW(innovation_consistency({1.0, NAN}), std::invalid_argument);
}

TEST(CameraStudy, TheOracleIsTheRtsSmootherWhenTheCameraIsWhite) {
  // An ideal camera with white noise: the oracle's five states reduce to the
  // RTS smoother's three (the mode has no input and no floor, every other
  // source is off), so the two, written apart, must agree.
  Scenario sc = load_scenario(config("scenario1_hv1.yaml"));
  sc.sigma_vision_m = 0.5e-6;
  sc.estimator_sigma_vision_m = -1.0;
  sc.set_machine(Machine::kSynthetic);
  RunOptions o;
  o.seed = 11;
  o.record_series = true;
  const RunResult run = run_closed_loop(sc, o);
  const OracleRun orc = camera_oracle(sc, run, o.seed);

  EstimatorParams ep = sc.controller_params().estimator;
  ep.sigma_force_n = sc.force_noise_n;
  ep.sigma_vision_m = sc.sigma_vision_m;
  ep.bias_random_walk_m_per_sqrt_s = 0.0;
  const int N = sc.ticks_per_iteration();
  TrialRecord tr;
  for (std::size_t k = 0; k < run.series.size(); ++k) {
    const TickRecord& r = run.series[k];
    const double d_nom = -(r.die - 1) * sc.pitch_m;
    tr.u_n.push_back(r.u_n);
    tr.z_encoder_m.push_back(r.z_encoder_die_m - d_nom);
    if (std::isfinite(r.vision_capture_s)) {
      const long long s = std::llround(r.vision_capture_s / sc.h_encoder_s);
      tr.vision.push_back({r.vision_capture_s, r.vision_m + static_cast<double>(s / N) * sc.pitch_m});
    }
    if (k > 0 && k % static_cast<std::size_t>(N) == 0) tr.die_change_ticks.push_back(static_cast<std::int64_t>(k));
  }
  const SmoothedTrial rts = rts_smooth(ep, tr);
  ASSERT_EQ(rts.x_smoothed.size(), orc.z_hat_m.size());
  double worst = 0.0;
  for (std::size_t k = 0; k < orc.z_hat_m.size(); ++k) {
    const double d_nom = -(run.series[k].die - 1) * sc.pitch_m;
    worst = std::max(worst, std::fabs(orc.z_hat_m[k] - (rts.x_smoothed[k](0) + rts.x_smoothed[k](2) + d_nom)));
  }
  std::printf("oracle against rts_smooth, white camera: worst %.3g m over %zu ticks\n", worst, orc.z_hat_m.size());
  EXPECT_LT(worst, 1e-12);
  // A smoother knows more than the filter that ran the loop.
  double mae_filter = 0.0, mae_oracle = 0.0;
  for (std::size_t k = 0; k < orc.z_hat_m.size(); ++k) {
    mae_filter += std::fabs(run.series[k].z_true_m - run.series[k].z_hat_m);
    mae_oracle += std::fabs(run.series[k].z_true_m - orc.z_hat_m[k]);
  }
  EXPECT_LT(mae_oracle, 0.8 * mae_filter);
  // And its innovations are those of the true model: consistent.
  const InnovationConsistency ic = innovation_consistency(orc.normalised);
  EXPECT_TRUE(ic.nis_inside()) << ic.nis_mean;
}

TEST(CameraStudy, TheOracleRefusesWhatItDoesNotModel) {
  Scenario sc = load_scenario(config("scenario1_hv1.yaml"));
  RunResult none;
  EXPECT_THROW(camera_oracle(sc, none, 1), ConfigError);  // no series
  sc.set_machine(Machine::kFull);
  EXPECT_THROW(camera_oracle(sc, none, 1), ConfigError);
  Scenario fid = load_scenario(config("scenario1_hv1.yaml"));
  fid.camera_errors.fiducial = true;
  EXPECT_THROW(camera_study_variants(fid), ConfigError);
}

TEST(CameraStudy, FaithfulScenario1At1ms) {
  const Scenario sc = load_scenario(config("scenario1_hv1.yaml"));
  const CameraStudyResult r = run_camera_study(sc, 200, 1, 2);
  const CameraStudyRow &paper = r.row("paper"), &white = r.row("white"), &mod = r.row("modelled"),
                       &wfid = r.row("white + fiducial"), &mfid = r.row("modelled + fiducial"),
                       &orc = r.row("oracle"), &ofid = r.row("oracle + fiducial");
  for (std::size_t d = 0; d < 5; ++d) {
    std::printf("die %zu SSE mean [um]: paper %.3f white %.3f modelled %.3f oracle %.3f | fiducial: white %.3f "
                "modelled %.3f oracle %.3f\n",
                d + 1, paper.sse[d].mean * 1e6, white.sse[d].mean * 1e6, mod.sse[d].mean * 1e6,
                orc.sse[d].mean * 1e6, wfid.sse[d].mean * 1e6, mfid.sse[d].mean * 1e6, ofid.sse[d].mean * 1e6);
    // The floor is a floor: no filter below it.
    for (const CameraStudyRow* row : {&paper, &white, &mod}) EXPECT_LE(orc.sse[d].mean, row->sse[d].mean) << d;
    for (const CameraStudyRow* row : {&wfid, &mfid}) EXPECT_LE(ofid.sse[d].mean, row->sse[d].mean) << d;
    // Issue 14's target: the modelled filter within 15 % of it.
    EXPECT_LE(mod.sse[d].mean, 1.15 * orc.sse[d].mean) << d;
    // What the fiducial buys, whatever the filter.
    EXPECT_LT(wfid.sse[d].mean, 0.9 * white.sse[d].mean) << d;
    EXPECT_LT(mfid.sse[d].mean, 0.95 * mod.sse[d].mean) << d;
    // And why 2x below the paper's cannot be: the floor itself is not.
    EXPECT_GT(orc.sse[d].mean, 0.5 * paper.sse[d].mean) << d;
  }
  std::printf("NIS median (runs inside): white %.3f (%.0f %%), modelled %.3f (%.0f %%), modelled + fiducial %.3f "
              "(%.0f %%), oracle %.3f (%.0f %%); band %.3f-%.3f\n",
              white.nis_mean.median, 100 * white.nis_inside_share, mod.nis_mean.median, 100 * mod.nis_inside_share,
              mfid.nis_mean.median, 100 * mfid.nis_inside_share, orc.nis_mean.median, 100 * orc.nis_inside_share,
              mod.nis_band_low, mod.nis_band_high);
  std::printf("runs white: white %.0f %%, modelled %.0f %%, modelled + fiducial %.0f %%, oracle %.0f %%\n",
              100 * white.white_share, 100 * mod.white_share, 100 * mfid.white_share, 100 * orc.white_share);
  // Today's filter takes its 3.5 um for white: its NIS is far below the band
  // and its innovations are coloured in every run.
  EXPECT_LT(white.nis_mean.median, white.nis_band_low);
  EXPECT_LT(white.white_share, 0.05);
  EXPECT_LT(paper.nis_inside_share, 0.05);
  // The modelled filters are consistent in NIS.
  EXPECT_GE(mod.nis_mean.median, mod.nis_band_low);
  EXPECT_LE(mod.nis_mean.median, mod.nis_band_high);
  EXPECT_GE(mod.nis_inside_share, 0.6);
  EXPECT_GE(mfid.nis_inside_share, 0.85);
  // The bridge's floor (0.3 um at 120 Hz) is carried as two filter states,
  // so without the fiducial the innovations are white too: the median run's
  // largest autocorrelation at lags 1-5 is inside its bound, and about half
  // the runs pass all five lags (a white sequence passes in 0.95^5 = 77 %;
  // with the floor taken into R_v as white noise none did).
  EXPECT_LE(mod.max_abs_rho.median, mod.rho_bound);
  EXPECT_GT(mod.white_share, 0.45);
  EXPECT_GT(mfid.white_share, 0.3);
  // The oracle's own innovations pass: the checks and its model are right.
  EXPECT_GE(orc.nis_inside_share, 0.85);
  EXPECT_GE(orc.white_share, 0.65);
}

TEST(CameraStudy, TheSourcesAddUpToTheFramesError) {
  // The replayed draws are the run's: source by source, the frame's error
  // adds up to what the camera reported, less its white image noise.
  Scenario sc = camera_study_variants(load_scenario(config("scenario1_hv1.yaml")))[2].sc;
  RunOptions o;
  o.seed = 5;
  o.record_series = true;
  const RunResult run = run_closed_loop(sc, o);
  std::ostringstream csv;
  write_camera_sources_csv(csv, sc, run, o.seed);
  std::istringstream in(csv.str());
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "t_s,die,vibration_m,edge_m,drift_m,calibration_m,exposure_m,total_m");
  std::vector<double> total;
  while (std::getline(in, line)) {
    std::vector<double> v;
    std::stringstream ls(line);
    std::string cell;
    while (std::getline(ls, cell, ',')) v.push_back(std::stod(cell));
    ASSERT_EQ(v.size(), 8u);
    EXPECT_NEAR(v[7], v[2] + v[3] + v[4] + v[5] + v[6], 1e-14);
    total.push_back(v[7]);
  }
  // The frames as the camera reported them, by capture tick.
  std::vector<double> residual;
  std::size_t i = 0;
  for (const TickRecord& r : run.series) {
    if (!std::isfinite(r.vision_capture_s)) continue;
    const std::size_t s = static_cast<std::size_t>(std::llround(r.vision_capture_s / sc.h_encoder_s));
    ASSERT_LT(i, total.size());
    residual.push_back(r.vision_m - run.series[s].z_true_m - total[i++]);
  }
  ASSERT_GT(residual.size(), 200u);
  std::printf("frame error less its sources: mean %.3g um, std %.3g um over %zu frames (image noise %.3g um)\n",
              mean(residual) * 1e6, stddev(residual) * 1e6, residual.size(), sc.sigma_vision_m * 1e6);
  EXPECT_NEAR(stddev(residual), sc.sigma_vision_m, 0.15 * sc.sigma_vision_m);
  EXPECT_NEAR(mean(residual), 0.0, 0.02e-6);
  EXPECT_GT(stddev(total), 2e-6);  // the faithful camera's errors are all there
}
