// The camera's error sources (issue 14, sim/camera_errors.hpp): each one
// alone against what it must be (closed-form responses of the mode, standard
// deviations, periods, the spectrum's peak), the faithful profile's total over
// Scenario 1, and the machine adding them to what it measures.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <string>
#include <vector>

#include "poi_motion/experiment/closed_loop.hpp"
#include "poi_motion/experiment/scenario.hpp"
#include "poi_motion/experiment/simulated_machine.hpp"
#include "poi_motion/sim/camera_errors.hpp"
#include "poi_motion/validation.hpp"
#include "poi_motion/vision/die_localizer.hpp"

using namespace poi_motion;

namespace {

const std::string kConfig = std::string(POI_MOTION_SOURCE_DIR) + "/config/";
constexpr double kH = 125e-6;

double sample_std(const std::vector<double>& x) {
  const double m = std::accumulate(x.begin(), x.end(), 0.0) / static_cast<double>(x.size());
  double s = 0.0;
  for (double v : x) s += (v - m) * (v - m);
  return std::sqrt(s / static_cast<double>(x.size() - 1));
}

double rms(const std::vector<double>& x) {
  double s = 0.0;
  for (double v : x) s += v * v;
  return std::sqrt(s / static_cast<double>(x.size()));
}

//! Runs the machine through the scenario with a 20 N, 30 Hz force, the
//! camera at the origin, and hands every captured frame to on_frame; returns
//! how many there were.
template <class OnFrame>
int drive_and_capture(SimulatedMachine& m, const Scenario& sc, OnFrame on_frame) {
  cv::Mat frame;
  int frames = 0;
  for (std::int64_t k = 0; k < sc.total_ticks(); ++k) {
    m.begin_tick(k);
    const Capture c = m.capture(0.0, frame);
    if (c.captured) {
      on_frame(c);
      ++frames;
    }
    m.encoder();
    m.apply_force(20.0 * std::sin(2.0 * M_PI * 30.0 * m.time_s()));
  }
  return frames;
}

//! Only the given source on.
CameraErrorParams none() {
  CameraErrorParams p;  // the defaults are the ideal camera
  return p;
}

}  // namespace

TEST(CameraErrors, TheIdealCameraAddsNothing) {
  const CameraErrorParams p = none();
  ASSERT_TRUE(p.ideal());
  CameraErrors e(p, kH, 10, 1);
  for (int k = 0; k < 1000; ++k) {
    e.step(100.0 * std::sin(k * 0.01));
    EXPECT_EQ(e.frame_error_m(k % 10, 1e-3 * k, 0.1), 0.0);
  }
  EXPECT_FALSE(CameraErrorParams::faithful(50e-6).ideal());
}

// GIVEN the mode alone (120 Hz, 3 %, 25 nm/N) WHEN a 10 N step of drive force
// is held THEN the camera settles at the static deflection 250 nm and rings at
// the damped frequency w sqrt(1 - z^2) with the logarithmic decrement
// 2 pi z / sqrt(1 - z^2) (the closed-form step response of a second-order mode).
TEST(CameraErrors, TheVibrationIsTheSecondOrderModeDrivenByTheForce) {
  CameraErrorParams p = none();
  p.vibration_m_per_n = 25e-9;
  CameraErrors e(p, kH, 1, 1);
  std::vector<double> c;
  for (int k = 0; k < 8000 * 3; ++k) {
    e.step(10.0);
    c.push_back(e.vibration_m());
  }
  EXPECT_NEAR(c.back(), 250e-9, 1e-12);
  // Peaks of the ringing about the static value.
  std::vector<int> peaks;
  for (std::size_t k = 1; k + 1 < c.size() && peaks.size() < 6; ++k) {
    if (c[k] > c[k - 1] && c[k] >= c[k + 1] && c[k] > 250e-9) peaks.push_back(static_cast<int>(k));
  }
  ASSERT_GE(peaks.size(), 3u);
  const double z = 0.03, w = 2.0 * M_PI * 120.0, wd = w * std::sqrt(1.0 - z * z);
  const double period_s = (peaks[2] - peaks[0]) * kH / 2.0;
  EXPECT_NEAR(period_s, 2.0 * M_PI / wd, 2.0 * kH);
  const double a0 = c[static_cast<std::size_t>(peaks[0])] - 250e-9, a1 = c[static_cast<std::size_t>(peaks[1])] - 250e-9;
  EXPECT_NEAR(std::log(a0 / a1), 2.0 * M_PI * z / std::sqrt(1.0 - z * z), 0.01);
  // The first overshoot of a step: exp(-pi z / sqrt(1 - z^2)) of the final value.
  EXPECT_NEAR(a0 / 250e-9, std::exp(-M_PI * z / std::sqrt(1.0 - z * z)), 0.02);
}

// GIVEN the floor excitation alone (0.3 um) WHEN the camera stands still for
// 60 s THEN the mode's standard deviation is 0.3 um, its autocorrelation
// rings at the mode, and the spectrum peaks at 120 Hz.
TEST(CameraErrors, TheFloorExcitesTheModeToItsStandardDeviationAndPeaksAtItsFrequency) {
  CameraErrorParams p = none();
  p.vibration_floor_m = 0.3e-6;
  CameraErrors e(p, kH, 1, 7);
  const int n = 8000 * 60;
  std::vector<double> c(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) {
    e.step(0.0);
    c[static_cast<std::size_t>(k)] = e.vibration_m();
  }
  const double s = sample_std(c);
  std::printf("[ measured ] floor: std %.4f um (0.3)\n", s * 1e6);
  EXPECT_NEAR(s, 0.3e-6, 0.02e-6);
  // Periodogram at 1 Hz steps from 20 to 400 Hz (segments of 1 s, averaged).
  double best_f = 0.0, best_p = 0.0;
  for (int f = 20; f <= 400; ++f) {
    double pw = 0.0;
    for (int seg = 0; seg < 60; ++seg) {
      double re = 0.0, im = 0.0;
      for (int k = 0; k < 8000; ++k) {
        const double x = c[static_cast<std::size_t>(seg * 8000 + k)], ph = 2.0 * M_PI * f * k * kH;
        re += x * std::cos(ph);
        im += x * std::sin(ph);
      }
      pw += re * re + im * im;
    }
    if (pw > best_p) {
      best_p = pw;
      best_f = f;
    }
  }
  std::printf("[ measured ] floor: spectrum peak at %.0f Hz\n", best_f);
  EXPECT_NEAR(best_f, 120.0, 3.0);
  // Correlated, not white: the autocorrelation half a mode period later is strongly negative.
  const std::size_t lag = static_cast<std::size_t>(std::round(0.5 / 120.0 / kH));
  double r0 = 0.0, rl = 0.0;
  for (std::size_t k = 0; k + lag < c.size(); ++k) {
    r0 += c[k] * c[k];
    rl += c[k] * c[k + lag];
  }
  EXPECT_LT(rl / r0, -0.5);
}

TEST(CameraErrors, EdgesAreFixedPerDieAndALittleNewPerFrame) {
  CameraErrorParams p = none();
  p.edge_die_sigma_m = 1.8e-6;
  CameraErrors e(p, kH, 20000, 3);
  std::vector<double> edges;
  for (int d = 0; d < 20000; ++d) edges.push_back(e.edge_m(d));
  EXPECT_NEAR(sample_std(edges), 1.8e-6, 0.05e-6);
  for (int k = 0; k < 100; ++k) {
    e.step(50.0);
    EXPECT_EQ(e.frame_error_m(17, 0.0, 0.1), edges[17]) << "the edge of a die does not change";
  }
  p.edge_die_sigma_m = 0.0;
  p.edge_frame_sigma_m = 0.1e-6;
  CameraErrors f(p, kH, 1, 3);
  std::vector<double> frames;
  for (int k = 0; k < 20000; ++k) frames.push_back(f.frame_error_m(0, 0.0, 0.0));
  EXPECT_NEAR(sample_std(frames), 0.1e-6, 0.003e-6);
}

TEST(CameraErrors, TheDriftIsAnOffsetPerRunAndARandomWalk) {
  CameraErrorParams p = none();
  p.drift_offset_sigma_m = 1.5e-6;
  std::vector<double> offsets;
  for (std::uint64_t seed = 1; seed <= 4000; ++seed) offsets.push_back(CameraErrors(p, kH, 1, seed).drift_m());
  EXPECT_NEAR(sample_std(offsets), 1.5e-6, 0.06e-6);
  p.drift_offset_sigma_m = 0.0;
  p.drift_random_walk_m_per_sqrt_s = 0.5e-6;
  std::vector<double> after_1s;
  for (std::uint64_t seed = 1; seed <= 1000; ++seed) {
    CameraErrors e(p, kH, 1, seed);
    for (int k = 0; k < 8000; ++k) e.step(0.0);
    after_1s.push_back(e.drift_m());
  }
  EXPECT_NEAR(sample_std(after_1s), 0.5e-6, 0.035e-6) << "sigma sqrt(t) after 1 s";
}

TEST(CameraErrors, TheCalibrationResidualDependsOnThePlaceInTheField) {
  CameraErrorParams p = none();
  p.calibration_sigma_m = 0.8e-6;
  p.calibration_period_m = 300e-6;
  CameraErrors e(p, kH, 1, 11);
  std::vector<double> over_field;
  for (int i = 0; i < 30000; ++i) over_field.push_back(e.calibration_m(-1.5e-3 + i * 1e-7));  // 3 mm: 10 periods
  EXPECT_NEAR(rms(over_field), 0.8e-6, 0.01e-6);
  for (double x : {-1e-3, 0.0, 0.37e-3}) EXPECT_NEAR(e.calibration_m(x + 300e-6), e.calibration_m(x), 1e-15);
  EXPECT_EQ(e.frame_error_m(0, 0.1e-3, 0.0), e.calibration_m(0.1e-3)) << "the same place, the same error";
  p.calibration_sigma_m = 0.0;
  p.calibration_scale = 2e-4;
  CameraErrors s(p, kH, 1, 11);
  EXPECT_DOUBLE_EQ(s.calibration_m(1e-3), 2e-7);
}

TEST(CameraErrors, TheExposureStampAndTheTriggerJitterFollowTheVelocity) {
  CameraErrorParams p = none();
  p.stamp_offset_s = 25e-6;  // stamped at the trigger of a 50 us exposure
  CameraErrors e(p, kH, 1, 5);
  EXPECT_DOUBLE_EQ(e.frame_error_m(0, 0.0, 0.02), 0.02 * 25e-6);
  EXPECT_EQ(e.frame_error_m(0, 0.0, 0.0), 0.0);
  p.stamp_offset_s = 0.0;
  p.trigger_jitter_s = 10e-6;
  CameraErrors j(p, kH, 1, 5);
  std::vector<double> err;
  for (int k = 0; k < 20000; ++k) err.push_back(j.frame_error_m(0, 0.0, 0.01));
  EXPECT_NEAR(sample_std(err), 0.01 * 10e-6, 0.004 * 0.01 * 10e-6);
}

// GIVEN Scenario 1 (its forces and its motion from the closed loop, 200
// seeds) WHEN the faithful camera measures a frame every millisecond THEN the
// error of the measured die position totals about 3.5 um (1 sigma), and the
// vibration is about 2.4 um during the moves, well below that at the
// end of a die.
TEST(CameraErrors, TheFaithfulProfileTotalsAbout3p5UmOverScenario1) {
  const Scenario sc = load_scenario(kConfig + "scenario1_hv1.yaml");
  const CameraErrorParams p = CameraErrorParams::faithful(sc.camera.exposure_s);
  std::vector<double> total, vib_moving, vib_rest;
  RunOptions o;
  o.record_series = true;
  for (std::uint64_t seed = 1; seed <= 200; ++seed) {
    o.seed = seed;
    const RunResult r = run_closed_loop(sc, o);
    CameraErrors e(p, sc.h_encoder_s, sc.offsets_m.size(), seed);
    const int n = sc.ticks_per_iteration();
    for (std::size_t k = 0; k + 1 < r.series.size(); ++k) {
      const TickRecord& t = r.series[k];
      const int in_die = static_cast<int>(k) % n;
      if (k % 8 == 0) {
        const double v = (r.series[k + 1].z_true_m - t.z_true_m) / sc.h_encoder_s;
        total.push_back(e.frame_error_m(t.die - 1, t.z_true_m, v));
        if (in_die < 200) vib_moving.push_back(e.vibration_m());  // the move and its settling: 25 ms
        if (in_die >= 280) vib_rest.push_back(e.vibration_m());   // the die's last 15 ms
      }
      e.step(t.u_n);
    }
  }
  const double s_total = sample_std(total), s_moving = rms(vib_moving), s_rest = rms(vib_rest);
  std::printf("[ measured ] faithful, Scenario 1, 200 seeds: total %.2f um (1 sigma); vibration %.2f um in the "
              "first 25 ms of a die, %.2f um in its last 15 ms\n",
              s_total * 1e6, s_moving * 1e6, s_rest * 1e6);
  EXPECT_NEAR(s_total, 3.5e-6, 0.5e-6);
  EXPECT_NEAR(s_moving, 2.4e-6, 0.5e-6);
  EXPECT_LT(s_rest, 0.6 * s_moving) << "largest during and just after the moves";
}

// GIVEN the faithful profile WHEN the synthetic machine measures THEN what it
// reports is the die's true position plus its white noise plus the camera's
// error (bit for bit), and the ideal profile leaves its numbers as they were.
TEST(CameraErrors, TheMachineAddsThemToWhatItMeasures) {
  Scenario sc = parse_scenario("dies: {offsets_um: [20, 15, 10]}\ncamera_errors: {profile: faithful}\n"
                               "sensors: {sigma_vision_um: 0.000001}\n");
  SimulatedMachine m(sc, 4);
  const int frames = drive_and_capture(m, sc, [&](const Capture& c) {
    const double truth = m.die_position_m(c.die, m.time_s());
    EXPECT_NEAR(c.synthetic_m - truth, m.camera_errors().die_error_m(c.die, truth), 1e-11);
  });
  EXPECT_GT(frames, 100);
  // Ideal: the golden runs are unchanged (run_closed_loop with and without the section).
  const Scenario a = load_scenario(kConfig + "scenario1_hv1.yaml");
  Scenario b = a;
  b.camera_errors = CameraErrorParams{};
  RunOptions o;
  o.seed = 2;
  const RunResult ra = run_closed_loop(a, o), rb = run_closed_loop(b, o);
  ASSERT_EQ(ra.dies.size(), rb.dies.size());
  for (std::size_t i = 0; i < ra.dies.size(); ++i) EXPECT_EQ(ra.dies[i].sse_m, rb.dies[i].sse_m);
}

namespace {

//! The full machine at rest with the ideal camera, die 4 (of 8) under the
//! camera: every frame rendered and localised; the errors against the true
//! die position [m].
std::vector<double> full_machine_errors(const std::string& sensors) {
  Scenario sc = parse_scenario("simulation: {machine: full}\ndies: {offsets_um: [20, 15, 10, 5, 0, 5, 10, 15]}\n"
                               "camera_errors: {profile: ideal}\n" + sensors);
  SimulatedMachine m(sc, 7);
  DieLocalizer loc(sc.localizer);
  cv::Mat frame;
  std::vector<double> err;
  for (std::int64_t k = 0; k < sc.total_ticks(); ++k) {
    m.begin_tick(k);
    const Capture c = m.capture(-3.0 * sc.pitch_m, frame);
    if (c.captured) {
      EXPECT_EQ(c.die, 3);
      const DieMeasurement dm = loc.locate(frame);
      const double truth = m.die_position_m(c.die, m.time_s());
      err.push_back(dm.status == DieStatus::kFound ? c.roi_center_m + dm.x_m - truth : std::nan(""));
    }
    m.encoder();
    m.apply_force(0.0);
  }
  return err;
}

}  // namespace

// sensors.sigma_vision_um and sensors.outlier_probability on the full machine
// (issue 14: never silently ignored): the scene shifts by the noise, and by a
// pitch for an outlier, so the localiser measures it; without the key the
// frames carry only their own noise, and the filter's R_v follows.
TEST(CameraErrors, SigmaVisionAndOutliersActOnTheFullMachine) {
  const std::vector<double> plain = full_machine_errors("");
  ASSERT_EQ(plain.size(), 400u);
  for (double e : plain) ASSERT_TRUE(std::isfinite(e));
  EXPECT_LT(sample_std(plain), 0.2e-6);  // the rendered frame's own noise (~0.04 um)
  EXPECT_FALSE(parse_scenario("simulation: {machine: full}\ndies: {offsets_um: [0]}\n").sigma_vision_given);
  const std::string ideal_full = "simulation: {machine: full}\ndies: {offsets_um: [0]}\ncamera_errors: {profile: ideal}\n";

  const std::vector<double> noisy = full_machine_errors("sensors: {sigma_vision_um: 2.0, outlier_probability: 0.2}\n");
  ASSERT_EQ(noisy.size(), 400u);
  std::vector<double> inliers;
  int outliers = 0;
  const double pitch = 220e-6;
  for (double e : noisy) {
    ASSERT_TRUE(std::isfinite(e));
    if (std::fabs(e) > pitch / 2.0) {
      ++outliers;
      EXPECT_NEAR(std::fabs(e), pitch, 10e-6);  // the neighbouring die, a pitch away (and 5 um of offsets)
    } else {
      inliers.push_back(e);
    }
  }
  std::printf("full machine at rest: plain sigma %.3f um; sigma_vision 2 um, outliers 0.2: inlier sigma %.3f um, "
              "%d of %zu frames a pitch off\n", 1e6 * sample_std(plain), 1e6 * sample_std(inliers), outliers, noisy.size());
  // 400 frames at p = 0.2: 80 +- 8 expected (4 sigma: 48 to 112).
  EXPECT_GT(outliers, 48);
  EXPECT_LT(outliers, 112);
  // The white noise: sigma 2 um (+-15 %: the standard error on ~320 frames is 4 %).
  EXPECT_NEAR(sample_std(inliers), 2.0e-6, 0.3e-6);
  const Scenario sc = parse_scenario(ideal_full + "sensors: {sigma_vision_um: 2.0}\n");
  EXPECT_NEAR(sc.estimator.sigma_vision_m, std::hypot(sc.localizer_sigma_m, 2.0e-6), 1e-15);
  EXPECT_NEAR(parse_scenario(ideal_full).estimator.sigma_vision_m, 0.05e-6, 1e-15);
  // estimator.sigma_vision_um: the filter's R_v on either machine (poi_run --machine switches keep it).
  Scenario o = parse_scenario("dies: {offsets_um: [0]}\nestimator: {sigma_vision_um: 3.0, vision_stamp_offset_us: 25}\n");
  EXPECT_NEAR(o.estimator.sigma_vision_m, 3e-6, 1e-15);
  EXPECT_NEAR(o.estimator.vision_stamp_offset_s, 25e-6, 1e-15);
  o.set_machine(Machine::kFull);
  EXPECT_NEAR(o.estimator.sigma_vision_m, 3e-6, 1e-15);
  o.set_machine(Machine::kSynthetic);
  EXPECT_NEAR(o.estimator.sigma_vision_m, 3e-6, 1e-15);
}

// GIVEN a file that names no camera profile WHEN the machine is chosen THEN
// the synthetic machine has the ideal camera (its frames the seed's white
// noise, the seed's filter) and the full machine the faithful one with the
// filter modelled on it (R_v what stays white per frame, the camera keys from
// camera_errors); the file's camera_errors keys sit on either profile, a
// profile in the file or --camera holds on both machines, and the camera keys
// set by hand (or estimator.camera_model: white) keep the white filter.
TEST(CameraErrors, TheFullMachinesDefaultCameraIsTheFaithfulOne) {
  Scenario sc = parse_scenario("dies: {offsets_um: [0, 0]}\ncamera_errors: {edge_die_um: 1.5}\n");
  EXPECT_TRUE(sc.camera_errors_by_machine);
  EXPECT_TRUE(sc.camera_errors.ideal() == false);  // the file's edge on the ideal profile
  EXPECT_EQ(sc.camera_errors.vibration_m_per_n, 0.0);
  EXPECT_DOUBLE_EQ(sc.camera_errors.edge_die_sigma_m, 1.5e-6);
  sc = parse_scenario("dies: {offsets_um: [0, 0]}\n");
  EXPECT_TRUE(sc.camera_errors.ideal());
  EXPECT_FALSE(sc.camera_modelled());
  EXPECT_DOUBLE_EQ(sc.estimator.sigma_vision_m, 3.5e-6);
  EXPECT_EQ(sc.estimator.camera_mode_m_per_n, 0.0);
  sc.set_machine(Machine::kFull);
  const CameraErrorParams f = CameraErrorParams::faithful(sc.camera.exposure_s);
  EXPECT_EQ(sc.camera_errors.vibration_m_per_n, f.vibration_m_per_n);
  EXPECT_EQ(sc.camera_errors.edge_die_sigma_m, f.edge_die_sigma_m);
  EXPECT_TRUE(sc.camera_modelled());
  const EstimatorParams& ep = sc.estimator;
  EXPECT_EQ(ep.camera_mode_m_per_n, f.vibration_m_per_n);
  EXPECT_EQ(ep.camera_mode_hz, f.vibration_hz);
  EXPECT_EQ(ep.camera_mode_floor_m, f.vibration_floor_m);
  EXPECT_EQ(ep.vision_stamp_offset_s, f.stamp_offset_s);
  EXPECT_EQ(ep.vision_jitter_s, f.trigger_jitter_s);
  EXPECT_EQ(ep.bias_random_walk_m_per_sqrt_s, f.drift_random_walk_m_per_sqrt_s);
  EXPECT_GT(ep.field_random_walk_m_per_sqrt_m, 0.0);
  // R_v: the per-frame edge and the localiser's own accuracy, in quadrature.
  EXPECT_NEAR(ep.sigma_vision_m, std::hypot(f.edge_frame_sigma_m, sc.localizer_sigma_m), 1e-15);
  // Back on the synthetic machine: the ideal camera and the file's filter again.
  sc.set_machine(Machine::kSynthetic);
  EXPECT_TRUE(sc.camera_errors.ideal());
  EXPECT_EQ(sc.estimator.camera_mode_m_per_n, 0.0);
  EXPECT_EQ(sc.estimator.vision_jitter_s, 0.0);
  EXPECT_EQ(sc.estimator.bias_random_walk_m_per_sqrt_s, 0.0);
  EXPECT_DOUBLE_EQ(sc.estimator.sigma_vision_m, 3.5e-6);
  // A profile named (in the file or by poi_run --camera) holds on both machines.
  sc.select_camera_profile("ideal");
  sc.set_machine(Machine::kFull);
  EXPECT_TRUE(sc.camera_errors.ideal());
  EXPECT_DOUBLE_EQ(sc.estimator.sigma_vision_m, sc.localizer_sigma_m);
  EXPECT_THROW(sc.select_camera_profile("real"), ConfigError);
  Scenario named = parse_scenario("dies: {offsets_um: [0]}\ncamera_errors: {profile: faithful}\n");
  EXPECT_FALSE(named.camera_errors_by_machine);
  EXPECT_TRUE(named.camera_modelled());  // auto: a camera with errors is modelled on either machine
  // The camera keys by hand: the white filter with them, on the full machine too.
  Scenario hand = parse_scenario("simulation: {machine: full}\ndies: {offsets_um: [0]}\n"
                                 "estimator: {vision_jitter_us: 3}\n");
  EXPECT_FALSE(hand.camera_modelled());
  EXPECT_FALSE(hand.camera_errors.ideal());
  EXPECT_DOUBLE_EQ(hand.estimator.vision_jitter_s, 3e-6);
  EXPECT_EQ(hand.estimator.camera_mode_m_per_n, 0.0);
  Scenario white = parse_scenario("simulation: {machine: full}\ndies: {offsets_um: [0]}\n"
                                  "estimator: {camera_model: white}\n");
  EXPECT_FALSE(white.camera_modelled());
  EXPECT_DOUBLE_EQ(white.estimator.sigma_vision_m, white.localizer_sigma_m);
  // Modelled and a camera key by hand: refused, naming both.
  try {
    parse_scenario("dies: {offsets_um: [0]}\nestimator: {camera_model: modelled, camera_mode_hz: 90}\n");
    ADD_FAILURE() << "not refused";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("estimator.camera_mode_hz"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("camera_model"), std::string::npos) << e.what();
  }
  EXPECT_THROW(parse_scenario("dies: {offsets_um: [0]}\nestimator: {camera_model: coloured}\n"), ConfigError);
  // The fiducial: on the synthetic machine the frames measure the offset; the full machine refuses it.
  Scenario fid = parse_scenario("dies: {offsets_um: [0]}\ncamera_errors: {fiducial: true}\n");
  EXPECT_TRUE(fid.estimator.vision_measures_offset);
  EXPECT_THROW(fid.set_machine(Machine::kFull), ConfigError);
}

// The estimator's camera mode (estimator.camera_mode_*): the bridge driven
// by the drive's force is run by the filter on the forces it sends, and each
// frame is taken less the camera's displacement at its mid-exposure.  With
// the machine's own mode and no floor excitation it cancels the vibration
// (every die's SSE and MAE as with the ideal camera, to rounding); the filter
// without it pays for the vibration; with the floor on (not modelled: white in
// R_v) it pays only for the floor.
TEST(CameraErrors, TheEstimatorsCameraModeCancelsTheForcedVibration) {
  const Scenario ideal = load_scenario(kConfig + "scenario1_hv1.yaml");
  Scenario shaken = ideal;
  shaken.camera_errors.vibration_m_per_n = 45e-9;
  shaken.camera_errors.vibration_damping = 0.05;
  Scenario modelled = shaken;
  modelled.estimator.camera_mode_hz = shaken.camera_errors.vibration_hz;
  modelled.estimator.camera_mode_damping = shaken.camera_errors.vibration_damping;
  modelled.estimator.camera_mode_m_per_n = 45e-9;
  Scenario floor = modelled;
  floor.camera_errors.vibration_floor_m = 0.3e-6;
  Scenario floor_unmodelled = floor;
  floor_unmodelled.estimator.camera_mode_m_per_n = 0.0;
  constexpr int kSeeds = 20;
  const auto mean_of = [&](const Scenario& sc, double DieMetrics::*field) {
    std::vector<double> per_die(sc.offsets_m.size(), 0.0);
    for (int seed = 1; seed <= kSeeds; ++seed) {
      RunOptions o;
      o.seed = static_cast<std::uint64_t>(seed);
      const RunResult r = run_closed_loop(sc, o);
      for (std::size_t d = 0; d < r.dies.size(); ++d) per_die[d] += r.dies[d].*field / kSeeds;
    }
    return per_die;
  };
  const std::vector<double> sse_i = mean_of(ideal, &DieMetrics::sse_m), mae_i = mean_of(ideal, &DieMetrics::mae_m);
  const std::vector<double> sse_s = mean_of(shaken, &DieMetrics::sse_m), mae_s = mean_of(shaken, &DieMetrics::mae_m);
  const std::vector<double> sse_m = mean_of(modelled, &DieMetrics::sse_m),
                            mae_m = mean_of(modelled, &DieMetrics::mae_m);
  const std::vector<double> mae_f = mean_of(floor, &DieMetrics::mae_m),
                            mae_fu = mean_of(floor_unmodelled, &DieMetrics::mae_m);
  // Paired seeds: the same noise in every run, so the differences are the camera's.
  double cost = 0.0, floor_with = 0.0, floor_without = 0.0;
  for (std::size_t d = 0; d < sse_i.size(); ++d) {
    std::printf("die %zu, %d seeds: SSE / MAE um: ideal camera %.3f / %.3f; vibration, filter without the mode "
                "%.3f / %.3f, with it %.3f / %.3f; with a 0.3 um floor, MAE with the mode %.3f, without %.3f\n",
                d + 1, kSeeds, 1e6 * sse_i[d], 1e6 * mae_i[d], 1e6 * sse_s[d], 1e6 * mae_s[d], 1e6 * sse_m[d],
                1e6 * mae_m[d], 1e6 * mae_f[d], 1e6 * mae_fu[d]);
    EXPECT_NEAR(sse_m[d], sse_i[d], 1e-12) << "die " << d + 1;
    EXPECT_NEAR(mae_m[d], mae_i[d], 1e-12) << "die " << d + 1;
    cost += mae_s[d] - mae_i[d];
    floor_with += mae_f[d];
    floor_without += mae_fu[d];
  }
  std::printf("MAE summed over the dies: the vibration costs the filter without the mode %.3f um; with the floor "
              "%.3f um with the mode, %.3f um without\n", 1e6 * cost, 1e6 * floor_with, 1e6 * floor_without);
  EXPECT_GT(cost, 0.08e-6);
  EXPECT_LT(floor_with, floor_without);
}

// A fiducial on the table beside each die (camera_errors.fiducial, the
// synthetic machine): the die is reported against the mark measured in the
// same frame, so what moves the whole image (the camera's bridge, its drift,
// the exposure's motion) cancels, and the filter takes the frames as
// measurements of the die's offset.  The edge errors and the calibration's
// difference between the two places remain.
TEST(CameraErrors, TheFiducialCancelsWhatMovesTheWholeImage) {
  Scenario sc = parse_scenario("dies: {offsets_um: [20, 15, 10]}\ncamera_errors: {profile: faithful, fiducial: true}\n"
                               "sensors: {sigma_vision_um: 0.000001}\n");
  EXPECT_TRUE(sc.estimator.vision_measures_offset);
  SimulatedMachine m(sc, 4);
  const int frames = drive_and_capture(m, sc, [&](const Capture& c) {
    const double truth = m.die_position_m(c.die, m.time_s());
    const double mark = m.table_position_m() + c.d_nom_m + sc.camera_errors.fiducial_offset_m;
    const CameraErrors& e = m.camera_errors();
    // The report is the die's place on the table (d_nom + its offset) as the
    // mark says it, off by the die's errors less the mark's ...
    const double on_table = truth - m.table_position_m();
    EXPECT_NEAR(c.synthetic_m - on_table, e.die_error_m(c.die, truth) - e.fiducial_error_m(mark), 1e-11);
    // ... which hold no vibration nor drift: the edge, its frame noise, the
    // calibration's two places and the mark's own noise only.
    EXPECT_LT(std::fabs(c.synthetic_m - on_table - e.edge_m(c.die)), 4e-6);
  });
  EXPECT_GT(frames, 100);
  // Refused where it is not built, and without a filter state for the offset.
  const auto error_of = [](const std::string& yaml) {
    try {
      Scenario s = parse_scenario("dies: {offsets_um: [0]}\n" + yaml);
      s.set_machine(Machine::kFull);
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error_of("camera_errors: {fiducial: true}\n").find("camera_errors.fiducial = true: the full machine"),
            std::string::npos);
  EXPECT_NE(error_of("camera_errors: {fiducial: true}\nestimator: {bias: none}\n").find("needs estimator.bias"),
            std::string::npos);

  // In the loop, 20 paired seeds of Scenario 1 with the faithful camera (and
  // 0.3 um of white noise in place of the seed's 3.5): the fiducial takes out
  // the drift's offset and the camera's motion.
  Scenario base = load_scenario(kConfig + "scenario1_hv1.yaml");
  base.sigma_vision_m = 0.3e-6;
  base.camera_errors = CameraErrorParams::faithful(base.camera.exposure_s);
  base.estimator.sigma_vision_m = 3.5e-6;
  Scenario fid = base;
  fid.camera_errors.fiducial = true;
  fid.estimator.vision_measures_offset = true;
  fid.estimator.sigma_vision_m = 2.2e-6;  // the edge (2.0) and what is left
  double sse_base = 0.0, sse_fid = 0.0;
  constexpr int kSeeds = 20;
  for (int seed = 1; seed <= kSeeds; ++seed) {
    RunOptions o;
    o.seed = static_cast<std::uint64_t>(seed);
    for (const DieMetrics& d : run_closed_loop(base, o).dies) sse_base += d.sse_m / (5.0 * kSeeds);
    for (const DieMetrics& d : run_closed_loop(fid, o).dies) sse_fid += d.sse_m / (5.0 * kSeeds);
  }
  std::printf("faithful camera, %d seeds x 5 dies: SSE mean %.3f um without the fiducial, %.3f um with it\n", kSeeds,
              1e6 * sse_base, 1e6 * sse_fid);
  EXPECT_LT(sse_fid, 0.85 * sse_base);
}

TEST(CameraErrors, ScenarioKeysNameTheirUnitsAndAreChecked) {
  const Scenario f = parse_scenario("dies: {offsets_um: [0]}\ncamera_errors: {profile: faithful, edge_die_um: 1.0}\n");
  EXPECT_DOUBLE_EQ(f.camera_errors.edge_die_sigma_m, 1e-6);
  EXPECT_DOUBLE_EQ(f.camera_errors.vibration_m_per_n, 45e-9);
  EXPECT_DOUBLE_EQ(f.camera_errors.stamp_offset_s, 0.5 * f.camera.exposure_s);
  EXPECT_TRUE(parse_scenario("dies: {offsets_um: [0]}\n").camera_errors.ideal());
  const auto error_of = [](const std::string& yaml) {
    try {
      parse_scenario("dies: {offsets_um: [0]}\n" + yaml);
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error_of("camera_errors: {profile: real}\n").find("camera_errors.profile = 'real'"), std::string::npos);
  EXPECT_NE(error_of("camera_errors: {vibration_damping: 1.5}\n").find("camera_errors.vibration_damping"),
            std::string::npos);
  EXPECT_NE(error_of("camera_errors: {edge_die_um: -1}\n").find("camera_errors.edge_die_um"), std::string::npos);
  EXPECT_NE(error_of("camera_errors: {vibraton_hz: 100}\n").find("unknown key 'camera_errors.vibraton_hz'"),
            std::string::npos);
}
