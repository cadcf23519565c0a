// The slip detector over 1000 seeds on the closed loop (issue 12's targets),
// with the bound no detector can beat at the seed's frame noise.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "poi_motion/experiment/scenario.hpp"
#include "poi_motion/experiment/slip_study.hpp"
#include "poi_motion/statistics.hpp"
#include "poi_motion/validation.hpp"

using namespace poi_motion;

namespace {
const std::string kConfig = std::string(POI_MOTION_SOURCE_DIR) + "/config/";

Scenario scenario(double sigma_vision_m) {
  Scenario sc = load_scenario(kConfig + "scenario1_hv1.yaml");
  sc.sigma_vision_m = sigma_vision_m;
  sc.set_machine(Machine::kSynthetic);
  return sc;
}
}  // namespace

// The bound: a test that knows the slip's time, size and sign and the offset
// before it exactly, at 1 % false alarms, on 10 white frames: a z-test of the
// mean, power Phi(5 sqrt(10) / 3.5 - z_0.99).  At the seed's 3.5 um frames
// that is 98.6 % (worked by hand: 4.518 - 2.326 = 2.191, Phi = 0.9858), so
// no detector reaches 99 % within 10 frames there; at 1.5 um it is 100 %.
TEST(SlipStudy, NoDetectorReaches99PercentWithinTenFramesAtTheSeedsFrameNoise) {
  EXPECT_NEAR(known_time_detection_bound(5e-6, 3.5e-6, 10, 0.01), 0.9858, 2e-4);
  EXPECT_LT(known_time_detection_bound(5e-6, 3.5e-6, 10, 0.01), 0.99);
  EXPECT_GT(known_time_detection_bound(5e-6, 1.5e-6, 10, 0.01), 0.9999);
  EXPECT_NEAR(known_time_detection_bound(5e-6, 3.5e-6, 1, 0.5), normal_cdf(5.0 / 3.5), 1e-12);
}

// GIVEN the seed's scenario 1 at 1 ms frames with 3.5 um frame noise and
// 1000 seeds WHEN a die slips by 5 um, or 5 % of the frames report the
// neighbouring die, or nothing happens THEN: false alarms with outliers
// <= 1 % of runs (18.5 % before outliers were excluded from the detector;
// measured 0.3 %), no more than without outliers plus 0.5 %; where a slip
// is detected the offset's spread at the die's end matches the predicted
// sigma within 15 % (1.21 over all runs before; measured 1.03); and the
// detector sits near what the information allows: detected before the die's
// end in >= 80 % of runs (86 %), within 10 frames in >= 20 % (25 %).
TEST(SlipStudy, SeedFrameNoiseFalseAlarmsAndConsistencyTargetsHold) {
  SlipStudyOptions o;
  o.seeds = 1000;
  const SlipStudyResult r = run_slip_study(scenario(3.5e-6), o);
  std::printf("[ measured ] 3.5 um: detected %d in 10 frames, %d in the die; false alarms %d with outliers, %d "
              "clean; spread/predicted %.3f (detected), %.3f (all)\n",
              r.detected_in_window, r.detected_in_die, r.outlier_runs_with_alarm, r.clean_runs_with_alarm,
              r.detected_spread_ratio(), r.spread_ratio());
  EXPECT_LE(r.outlier_false_alarm_rate(), 0.01);
  EXPECT_LE(r.outlier_false_alarm_rate(), r.clean_false_alarm_rate() + 0.005);
  EXPECT_GT(r.outlier_frames_gated, 10000u);  // ~5 % of 250 000 frames were there to be ignored
  EXPECT_NEAR(r.detected_spread_ratio(), 1.0, 0.15);
  EXPECT_GE(r.detected_in_die, 800);
  EXPECT_GE(r.detected_in_window, 200);
}

// GIVEN frames of 1.5 um (a camera whose 5 um slip is 3.3 sigma) THEN all
// three targets hold over 1000 seeds: >= 99 % within 10 frames, <= 1 %
// false alarms with 5 % outliers, spread within 15 % of the prediction.
TEST(SlipStudy, AllTargetsHoldWhereTheInformationAllowsThem) {
  SlipStudyOptions o;
  o.seeds = 1000;
  const SlipStudyResult r = run_slip_study(scenario(1.5e-6), o);
  std::printf("[ measured ] 1.5 um: detected %d in 10 frames; false alarms %d with outliers; spread/predicted "
              "%.3f\n",
              r.detected_in_window, r.outlier_runs_with_alarm, r.detected_spread_ratio());
  EXPECT_GE(r.detection_rate(), 0.99);
  EXPECT_LE(r.outlier_false_alarm_rate(), 0.01);
  EXPECT_NEAR(r.detected_spread_ratio(), 1.0, 0.15);
}

// The same seeds give the same numbers, with one thread or two.
TEST(SlipStudy, DeterministicWhateverTheThreads) {
  SlipStudyOptions o;
  o.seeds = 40;
  o.threads = 1;
  const SlipStudyResult a = run_slip_study(scenario(3.5e-6), o);
  o.threads = 2;
  const SlipStudyResult b = run_slip_study(scenario(3.5e-6), o);
  EXPECT_EQ(a.detected_in_window, b.detected_in_window);
  EXPECT_EQ(a.delay_frames, b.delay_frames);
  EXPECT_EQ(a.offset_error_std_m, b.offset_error_std_m);
  EXPECT_EQ(a.outlier_alarms, b.outlier_alarms);
}

TEST(SlipStudy, BadOptionsAndScenariosAreRefusedByName) {
  SlipStudyOptions o;
  o.slip_die = 9;
  try {
    run_slip_study(scenario(3.5e-6), o);
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("slip_die = 9"), std::string::npos) << e.what();
  }
  try {
    parse_scenario("estimator: {slip_max_um: 120}\n");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("estimator.slip_max_um = 120"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("half the pitch = 110"), std::string::npos) << e.what();
  }
}
