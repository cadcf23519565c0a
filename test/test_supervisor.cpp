// The supervisor's state machine, limits, watchdogs and safe stops, on
// hand-made inputs: every fault latches with its reason and value, the
// degradations clear by themselves, the hold holds a simulated mass, the ramp
// ramps, reset needs the fault gone, and nothing of it allocates.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "poi_motion/control/supervisor.hpp"
#include "poi_motion/validation.hpp"

namespace {

using poi_motion::SafeStopMode;
using poi_motion::Supervisor;
using poi_motion::SupervisorInput;
using poi_motion::SupervisorParams;
using poi_motion::SupervisorReason;
using poi_motion::SupervisorState;

constexpr double kH = 125e-6;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

poi_motion::PidGains hold_gains() {
  poi_motion::PidGains g;
  g.kp_n_per_m = 4e5;
  g.ki_n_per_m_s = 0.0;
  g.kd_n_s_per_m = 1.6e3;
  g.output_min_n = -200.0;
  g.output_max_n = 200.0;
  return g;
}

//! A quiet tick at rest on the reference, a frame fused every tick.
SupervisorInput quiet(std::uint64_t tick) {
  SupervisorInput in;
  in.tick = tick;
  in.first = tick == 0;
  in.encoder_m = 1e-3;
  in.die_nominal_m = 0.0;
  in.offset_m = 0.0;
  in.offset_sigma_m = 1e-7;
  in.z_hat_m = 1e-3;
  in.velocity_m_per_s = 0.0;
  in.r_m = 1e-3;
  in.nis = 1.0;
  in.frame_fused = true;
  in.u_n = 3.0;
  return in;
}

Supervisor make(SupervisorParams p = SupervisorParams{}) { return Supervisor(p, hold_gains(), kH); }

TEST(Supervisor, PassesTheCommandThroughWhenAllIsWell) {
  Supervisor s = make();
  for (std::uint64_t k = 0; k < 1000; ++k) EXPECT_EQ(s.step(quiet(k)), 3.0);
  EXPECT_EQ(s.state(), SupervisorState::kOk);
  EXPECT_EQ(s.transitions(), 0u);
  EXPECT_TRUE(s.iteration_clean());
}

struct FaultCase {
  const char* name;
  void (*spoil)(SupervisorInput*);
  SupervisorReason reason;
  bool ramps;  //!< the safe stop ramps (else it holds where the table last was inside the window)
};

class EachFault : public ::testing::TestWithParam<FaultCase> {};

TEST_P(EachFault, LatchesWithItsReasonAndStopsSafely) {
  const FaultCase& c = GetParam();
  Supervisor s = make();
  std::uint64_t k = 0;
  for (; k < 100; ++k) s.step(quiet(k));
  SupervisorInput bad = quiet(k++);
  c.spoil(&bad);
  const double u = s.step(bad);
  EXPECT_EQ(s.state(), SupervisorState::kFault) << c.name;
  EXPECT_EQ(s.reason(), c.reason) << c.name << ": " << poi_motion::to_string(s.reason());
  EXPECT_TRUE(poi_motion::is_fault(s.reason()));
  EXPECT_EQ(s.count(c.reason), 1u);
  EXPECT_FALSE(s.iteration_clean());
  EXPECT_TRUE(std::isfinite(u)) << c.name;
  ASSERT_EQ(s.events(), 1u);
  EXPECT_EQ(s.event(0).to, SupervisorState::kFault);
  EXPECT_EQ(s.event(0).reason, c.reason);
  if (c.ramps) {
    // The ramp starts from the last force sent (3 N) and falls to 0 in ramp_time_s.
    EXPECT_NEAR(u, 3.0 * (1.0 - kH / s.params().ramp_time_s), 1e-9);
    double last = u;
    const int n = static_cast<int>(std::ceil(s.params().ramp_time_s / kH));
    for (int i = 0; i < n + 2; ++i) {
      SupervisorInput in = quiet(k++);
      c.spoil(&in);
      const double v = s.step(in);
      EXPECT_LE(v, last + 1e-12);
      EXPECT_GE(v, 0.0);
      last = v;
    }
    EXPECT_EQ(last, 0.0);
    EXPECT_EQ(s.state(), SupervisorState::kStopped);
  } else {
    // The hold, within the force limit; after a garbage sample it holds where
    // the table last was (1 mm, the quiet samples' place): no force at all.
    for (int i = 0; i < 20; ++i) {
      const double v = s.step(quiet(k++));
      EXPECT_LE(std::fabs(v), s.params().force_max_n) << c.name;
      if (std::string(c.name) == "encoder 1e300" || std::string(c.name) == "travel") {
        EXPECT_LT(std::fabs(v), 1e-6) << c.name << ": holds at the last sample inside the window";
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(
    Supervisor, EachFault,
    ::testing::Values(
        FaultCase{"travel", [](SupervisorInput* in) { in->encoder_m = 0.5; }, SupervisorReason::kTravelLimit, false},
        FaultCase{"encoder 1e300", [](SupervisorInput* in) { in->encoder_m = 1e300; }, SupervisorReason::kTravelLimit,
                  false},
        FaultCase{"tick +1000", [](SupervisorInput* in) { in->tick += 1000; }, SupervisorReason::kEncoderJump, false},
        FaultCase{"tick 2^63", [](SupervisorInput* in) { in->tick = 1ULL << 63; }, SupervisorReason::kEncoderJump,
                  false},
        FaultCase{"tick backwards", [](SupervisorInput* in) { in->tick -= 50; }, SupervisorReason::kEncoderJump, false},
        FaultCase{"velocity", [](SupervisorInput* in) { in->velocity_m_per_s = 2.0; },
                  SupervisorReason::kVelocityLimit, false},
        FaultCase{"following error", [](SupervisorInput* in) { in->r_m += 1e-3; }, SupervisorReason::kFollowingError,
                  false},
        FaultCase{"encoder following error",
                  [](SupervisorInput* in) {
                    in->encoder_m += 2e-3;  // the estimate still agrees with r: only the encoder disagrees
                  },
                  SupervisorReason::kEncoderFollowingError, false},
        FaultCase{"estimate NaN", [](SupervisorInput* in) { in->z_hat_m = kNaN; }, SupervisorReason::kEstimatorDiverged,
                  false},
        FaultCase{"command NaN", [](SupervisorInput* in) { in->u_n = kNaN; }, SupervisorReason::kCommandInvalid,
                  false}),
    [](const ::testing::TestParamInfo<FaultCase>& i) {
      std::string n = i.param.name;
      for (char& ch : n)
        if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
      return n;
    });

TEST(Supervisor, MissingSamplesAreToleratedUpToTheGapThenTheEncoderIsLost) {
  Supervisor s = make();
  std::uint64_t k = 0;
  for (; k < 10; ++k) s.step(quiet(k));
  for (int i = 0; i < 8; ++i, ++k) {
    SupervisorInput in = quiet(k);
    in.encoder_m = kNaN;
    s.step(in);
  }
  EXPECT_NE(s.state(), SupervisorState::kFault) << "8 missing samples: max_encoder_gap_ticks";
  s.step(quiet(k++));  // one good sample restarts the count
  for (int i = 0; i < 9; ++i, ++k) {
    SupervisorInput in = quiet(k);
    in.encoder_m = kNaN;
    s.step(in);
  }
  EXPECT_EQ(s.state(), SupervisorState::kFault);
  EXPECT_EQ(s.reason(), SupervisorReason::kEncoderLost);
  EXPECT_EQ(s.reason_value(), 9.0);
  // The ramp, from the 3 N last sent, ends at 0 N.
  double u = 1.0;
  for (int i = 0; i < 200; ++i, ++k) {
    SupervisorInput in = quiet(k);
    in.encoder_m = kNaN;
    u = s.step(in);
  }
  EXPECT_EQ(u, 0.0);
  EXPECT_EQ(s.state(), SupervisorState::kStopped);
}

TEST(Supervisor, AGapWithinTheWindowIsTolerated) {
  Supervisor s = make();
  s.step(quiet(0));
  s.step(quiet(8));  // 7 lost samples: max_encoder_gap_ticks = 8
  EXPECT_NE(s.state(), SupervisorState::kFault);
  s.step(quiet(17));
  EXPECT_EQ(s.state(), SupervisorState::kFault);
  EXPECT_EQ(s.reason(), SupervisorReason::kEncoderJump);
  EXPECT_EQ(s.reason_value(), 9.0);
}

TEST(Supervisor, DegradationsClearByThemselves) {
  SupervisorParams p;
  p.camera_timeout_s = 0.01;  // 80 ticks
  Supervisor s = make(p);
  std::uint64_t k = 0;
  for (; k < 10; ++k) s.step(quiet(k));
  // No frame for 100 ticks: camera stale.
  for (int i = 0; i < 100; ++i, ++k) {
    SupervisorInput in = quiet(k);
    in.frame_fused = false;
    in.nis = -1.0;
    s.step(in);
  }
  EXPECT_EQ(s.state(), SupervisorState::kDegraded);
  EXPECT_EQ(s.reason(), SupervisorReason::kCameraStale);
  EXPECT_TRUE(s.iteration_clean()) << "an encoder-only stretch is no reason not to learn";
  s.step(quiet(k++));
  EXPECT_EQ(s.state(), SupervisorState::kOk);
  // A command above the force limit is clipped and says so.
  SupervisorInput big = quiet(k++);
  big.u_n = 1e6;
  EXPECT_EQ(s.step(big), 200.0);
  EXPECT_EQ(s.reason(), SupervisorReason::kForceLimited);
  big = quiet(k++);
  big.u_n = -1e6;
  EXPECT_EQ(s.step(big), -200.0);
  EXPECT_EQ(s.step(quiet(k++)), 3.0);
  EXPECT_EQ(s.state(), SupervisorState::kOk);
  // Following error above the warning but below the fault level.
  SupervisorInput fe = quiet(k++);
  fe.r_m += 50e-6;
  s.step(fe);
  EXPECT_EQ(s.reason(), SupervisorReason::kFollowingErrorWarning);
  EXPECT_EQ(s.state(), SupervisorState::kDegraded);
}

TEST(Supervisor, NisWindowMeanDegradesThenFaults) {
  SupervisorParams p;
  p.nis_window = 10;
  p.nis_degraded = 4.0;
  p.nis_fault = 50.0;
  Supervisor s = make(p);
  std::uint64_t k = 0;
  for (; k < 20; ++k) s.step(quiet(k));
  // Ten frames with NIS 9: mean 9 > 4, degraded, and not clean for learning.
  for (int i = 0; i < 10; ++i, ++k) {
    SupervisorInput in = quiet(k);
    in.nis = 9.0;
    s.step(in);
  }
  EXPECT_EQ(s.reason(), SupervisorReason::kNisHigh);
  EXPECT_NEAR(s.reason_value(), 9.0, 1e-12);
  EXPECT_FALSE(s.iteration_clean());
  s.clear_iteration_events();
  // Frames at NIS 100: the fault comes on the fifth, when the mean
  // (5 x 9 + 5 x 100) / 10 = 54.5 passes 50.
  for (int i = 0; i < 10; ++i, ++k) {
    SupervisorInput in = quiet(k);
    in.nis = 100.0;
    s.step(in);
  }
  EXPECT_EQ(s.state(), SupervisorState::kFault);
  EXPECT_EQ(s.reason(), SupervisorReason::kEstimatorDiverged);
  EXPECT_NEAR(s.reason_value(), 54.5, 1e-9);
  EXPECT_EQ(s.reason_limit(), 50.0);
}

TEST(Supervisor, HoldStopsAMovingMassOnTheEncoder) {
  // A 4 kg mass moving at 0.1 m/s when the following error trips: the hold
  // (the machine's PD on the encoder) brings it to rest near where it was.
  Supervisor s = make();
  double x = 1e-3, v = 0.1;
  const double m = 4.0;
  std::uint64_t k = 0;
  for (; k < 10; ++k) s.step(quiet(k));
  double u = 0.0;
  bool faulted = false;
  for (int i = 0; i < 40000 && s.state() != SupervisorState::kStopped; ++i, ++k) {
    SupervisorInput in = quiet(k);
    in.encoder_m = x;
    in.z_hat_m = x;
    in.velocity_m_per_s = v;
    in.r_m = faulted ? x : x + 1e-3;  // trips the following error at once
    u = s.step(in);
    faulted = true;
    ASSERT_LE(std::fabs(u), 200.0 + 1e-9);
    v += u / m * kH;
    x += v * kH;
  }
  EXPECT_EQ(s.state(), SupervisorState::kStopped);
  EXPECT_LT(std::fabs(v), 1e-3);
  // 0.1 m/s against 200 N on 4 kg stops within v^2 / (2 a) = 0.1 mm (plus the PD's overshoot).
  EXPECT_LT(std::fabs(x - 1e-3), 1e-3);
  EXPECT_EQ(s.reason(), SupervisorReason::kFollowingError);
}

TEST(Supervisor, RampModeRampsEvenWithAGoodEncoder) {
  SupervisorParams p;
  p.safe_stop = SafeStopMode::kRamp;
  p.ramp_time_s = 0.001;
  Supervisor s = make(p);
  s.step(quiet(0));
  SupervisorInput in = quiet(1);
  in.velocity_m_per_s = 5.0;
  const double u = s.step(in);
  EXPECT_NEAR(u, 3.0 * (1.0 - kH / 0.001), 1e-9);
  for (std::uint64_t k = 2; k < 12; ++k) s.step(quiet(k));
  EXPECT_EQ(s.state(), SupervisorState::kStopped);
  EXPECT_EQ(s.step(quiet(12)), 0.0);
}

TEST(Supervisor, ResetNeedsTheFaultGone) {
  Supervisor s = make();
  std::uint64_t k = 0;
  for (; k < 10; ++k) s.step(quiet(k));
  SupervisorInput bad = quiet(k++);
  bad.encoder_m = 0.5;  // travel
  s.step(bad);
  ASSERT_EQ(s.state(), SupervisorState::kFault);
  bad = quiet(k++);
  bad.encoder_m = 0.5;
  s.step(bad);
  EXPECT_FALSE(s.reset()) << "still outside the travel window";
  EXPECT_NE(s.state(), SupervisorState::kOk);
  s.step(quiet(k++));
  EXPECT_TRUE(s.reset());
  EXPECT_EQ(s.state(), SupervisorState::kOk);
  EXPECT_EQ(s.step(quiet(k++)), 3.0);
  // fault, (stopped,) ok: each transition recorded, oldest first.
  ASSERT_GE(s.events(), 2u);
  EXPECT_EQ(s.event(0).to, SupervisorState::kFault);
  EXPECT_EQ(s.event(s.events() - 1).to, SupervisorState::kOk);
}

TEST(Supervisor, DisabledPassesEverythingThrough) {
  SupervisorParams p;
  p.enabled = false;
  Supervisor s = make(p);
  SupervisorInput in = quiet(0);
  in.encoder_m = 5.0;
  in.u_n = 1e6;
  EXPECT_EQ(s.step(in), 1e6);
  EXPECT_EQ(s.state(), SupervisorState::kOk);
}

TEST(SupervisorParams, RefusesBadLimitsNamingTheField) {
  const auto message = [](SupervisorParams p) {
    try {
      p.validate();
    } catch (const poi_motion::ConfigError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  SupervisorParams p;
  p.travel_max_m = p.travel_min_m;
  EXPECT_NE(message(p).find("supervisor.travel_max_m"), std::string::npos) << message(p);
  p = SupervisorParams{};
  p.force_max_n = -1.0;
  EXPECT_NE(message(p).find("supervisor.force_max_n = -1"), std::string::npos) << message(p);
  p = SupervisorParams{};
  p.following_error_max_m = p.following_error_warn_m / 2;
  EXPECT_NE(message(p).find("supervisor.following_error_max_m"), std::string::npos) << message(p);
  p = SupervisorParams{};
  p.nis_window = 0;
  EXPECT_NE(message(p).find("supervisor.nis_window = 0"), std::string::npos) << message(p);
  p = SupervisorParams{};
  p.camera_timeout_s = kNaN;
  EXPECT_NE(message(p).find("supervisor.camera_timeout_s"), std::string::npos) << message(p);
  EXPECT_EQ(message(SupervisorParams{}), "");
}

}  // namespace
