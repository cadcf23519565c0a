// Tests for the PID with filtered derivative and conditional-integration
// anti-windup.
#include "poi_motion/control/pid.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "poi_motion/validation.hpp"

namespace poi_motion {
namespace {

PidGains gains(double kp, double ki, double kd, double tau = 0.0) {
  PidGains g;
  g.kp_n_per_m = kp;
  g.ki_n_per_m_s = ki;
  g.kd_n_s_per_m = kd;
  g.derivative_tau_s = tau;
  return g;
}

// ---------------------------------------------------------------------------
// Hand-computed exact cases.

TEST(Pid, ProportionalOnly) {
  Pid pid(gains(100.0, 0.0, 0.0), 1e-3);
  // u = -kp e
  EXPECT_NEAR(pid.update(0.01), -1.0, 1e-15);
  EXPECT_NEAR(pid.update(-0.025), 2.5, 1e-15);
  EXPECT_NEAR(pid.update(0.0), 0.0, 1e-15);
  EXPECT_EQ(pid.integral_term_n(), 0.0);
  EXPECT_EQ(pid.derivative_term_n(), 0.0);
}

TEST(Pid, IntegralOnlyAccumulatesKiHe) {
  // ki h = 1000 * 1e-3 = 1 N/m per step: I = 0.001, 0.004, 0.002, 0.002.
  Pid pid(gains(0.0, 1000.0, 0.0), 1e-3);
  EXPECT_NEAR(pid.update(0.001), -0.001, 1e-15);
  EXPECT_NEAR(pid.integral_term_n(), 0.001, 1e-15);
  EXPECT_NEAR(pid.update(0.003), -0.004, 1e-15);
  EXPECT_NEAR(pid.update(-0.002), -0.002, 1e-15);
  EXPECT_NEAR(pid.update(0.0), -0.002, 1e-15);
  EXPECT_NEAR(pid.integral_term_n(), 0.002, 1e-15);
}

TEST(Pid, DerivativeTauZeroIsPlainDifference) {
  // kd = 2, h = 1e-3: D_1 = 0 (first update, no kick),
  // D_2 = 2 (0.004 - 0.001) / 1e-3 = 6, D_3 = 2 (0.002 - 0.004) / 1e-3 = -4,
  // D_4 = 0 (error unchanged).
  Pid pid(gains(0.0, 0.0, 2.0), 1e-3);
  EXPECT_EQ(pid.update(0.001), 0.0);
  EXPECT_EQ(pid.derivative_term_n(), 0.0);
  EXPECT_NEAR(pid.update(0.004), -6.0, 1e-12);
  EXPECT_NEAR(pid.derivative_term_n(), 6.0, 1e-12);
  EXPECT_NEAR(pid.update(0.002), 4.0, 1e-12);
  EXPECT_NEAR(pid.update(0.002), 0.0, 1e-12);
}

TEST(Pid, DerivativeLowPassRecursionByHand) {
  // kd = 2, h = 1e-3, tau = 3e-3: tau/(tau+h) = 0.75, kd/(tau+h) = 500.
  // e = 0.001, 0.004, 0.002, 0.002:
  //   D_1 = 0
  //   D_2 = 0.75 * 0     + 500 * 0.003    = 1.5
  //   D_3 = 0.75 * 1.5   + 500 * (-0.002) = 1.125 - 1 = 0.125
  //   D_4 = 0.75 * 0.125 + 0              = 0.09375
  Pid pid(gains(0.0, 0.0, 2.0, 3e-3), 1e-3);
  EXPECT_EQ(pid.update(0.001), 0.0);
  EXPECT_NEAR(pid.update(0.004), -1.5, 1e-12);
  EXPECT_NEAR(pid.derivative_term_n(), 1.5, 1e-12);
  EXPECT_NEAR(pid.update(0.002), -0.125, 1e-12);
  EXPECT_NEAR(pid.update(0.002), -0.09375, 1e-12);
  EXPECT_NEAR(pid.derivative_term_n(), 0.09375, 1e-12);
}

TEST(Pid, AllTermsTogetherByHand) {
  // kp = 100, ki = 1000, kd = 2, tau = 3e-3, h = 1e-3, same errors as above:
  // (ki h = 1, so I_k is the running sum of e: 0.001, 0.005, 0.007)
  //   u_1 = -(0.1 + 0.001 + 0)        = -0.101
  //   u_2 = -(0.4 + 0.005 + 1.5)      = -1.905
  //   u_3 = -(0.2 + 0.007 + 0.125)    = -0.332
  Pid pid(gains(100.0, 1000.0, 2.0, 3e-3), 1e-3);
  EXPECT_NEAR(pid.update(0.001), -0.101, 1e-12);
  EXPECT_NEAR(pid.update(0.004), -1.905, 1e-12);
  EXPECT_NEAR(pid.update(0.002), -0.332, 1e-12);
}

TEST(Pid, PositiveErrorGivesNegativeForce) {
  Pid pid(gains(10.0, 10.0, 1.0, 1e-3), 1e-3);
  for (int k = 0; k < 10; ++k) {
    const double u = pid.update(1e-3);
    EXPECT_LT(u, 0.0) << "step " << k << " u = " << u;
  }
  Pid neg(gains(10.0, 10.0, 1.0, 1e-3), 1e-3);
  for (int k = 0; k < 10; ++k) EXPECT_GT(neg.update(-1e-3), 0.0) << "step " << k;
}

// ---------------------------------------------------------------------------
// Limits and anti-windup.

TEST(Pid, OutputLimitsClamp) {
  PidGains g = gains(1000.0, 0.0, 0.0);
  g.output_min_n = -3.0;
  g.output_max_n = 5.0;
  Pid pid(g, 1e-3);
  EXPECT_EQ(pid.update(-0.01), 5.0);    // unsaturated +10
  EXPECT_EQ(pid.update(0.01), -3.0);    // unsaturated -10
  EXPECT_NEAR(pid.update(0.002), -2.0, 1e-15);  // inside the limits
}

TEST(Pid, IntegratorHeldWhileSaturatedInPushDirection) {
  // kp = 0, ki h = 1 N/m per step, output_max = 1, e = -0.5 pushes u up:
  //   step 1: u_before = 0   -> integrate, I = -0.5, u = 0.5
  //   step 2: u_before = 0.5 -> integrate, I = -1.0, u = 1.0
  //   step 3: u_before = 1.0 (not beyond) -> integrate, I = -1.5, u = 1 (clamped)
  //   step 4..: u_before = 1.5 > 1 and e < 0 -> held at I = -1.5
  // then e = +0.1 pulls the output back: integrate again, I = -1.4.
  PidGains g = gains(0.0, 1000.0, 0.0);
  g.output_min_n = -1.0;
  g.output_max_n = 1.0;
  Pid pid(g, 1e-3);
  EXPECT_NEAR(pid.update(-0.5), 0.5, 1e-15);
  EXPECT_NEAR(pid.update(-0.5), 1.0, 1e-15);
  EXPECT_EQ(pid.update(-0.5), 1.0);
  EXPECT_NEAR(pid.integral_term_n(), -1.5, 1e-15);
  for (int k = 0; k < 1000; ++k) {
    EXPECT_EQ(pid.update(-0.5), 1.0);
    ASSERT_NEAR(pid.integral_term_n(), -1.5, 1e-15) << "integrator grew at step " << k;
  }
  EXPECT_EQ(pid.update(0.1), 1.0);  // u_before = 1.5: still saturated, but unwinding
  EXPECT_NEAR(pid.integral_term_n(), -1.4, 1e-15);

  // Same on the lower limit.
  pid.reset();
  for (int k = 0; k < 1000; ++k) EXPECT_GE(pid.update(0.5), -1.0);
  EXPECT_NEAR(pid.integral_term_n(), 1.5, 1e-15);
}

TEST(Pid, AntiWindupRecoversFasterThanPlainIntegrator) {
  // Saturating error for 100 steps, then the error reverses.  The plain PID
  // (no output limits, so no anti-windup; the actuator clips at +-1 N) winds
  // its integral up to ki h e * 100 = -100 N; the limited one holds it at 0.
  PidGains limited = gains(100.0, 1e4, 0.0);
  limited.output_min_n = -1.0;
  limited.output_max_n = 1.0;
  const PidGains plain = gains(100.0, 1e4, 0.0);
  Pid a(limited, 1e-3), b(plain, 1e-3);
  auto actuator = [](double u) { return std::clamp(u, -1.0, 1.0); };
  for (int k = 0; k < 100; ++k) {
    EXPECT_EQ(actuator(a.update(-0.1)), 1.0);
    EXPECT_EQ(actuator(b.update(-0.1)), 1.0);
  }
  EXPECT_EQ(a.integral_term_n(), 0.0);
  EXPECT_NEAR(b.integral_term_n(), -100.0, 1e-9);

  // Error reverses to +0.005: the correct output is negative.
  int steps_a = -1, steps_b = -1;
  for (int k = 0; k < 10000 && (steps_a < 0 || steps_b < 0); ++k) {
    if (steps_a < 0 && actuator(a.update(0.005)) < 0.0) steps_a = k + 1;
    if (steps_b < 0 && actuator(b.update(0.005)) < 0.0) steps_b = k + 1;
  }
  // Limited: u = -(0.5 + 0.05) at once.  Plain: I must climb from -100 to
  // -0.5 at 0.05 N per step, about 1990 steps.
  EXPECT_EQ(steps_a, 1);
  EXPECT_GT(steps_b, 1900) << "plain PID recovered after " << steps_b << " steps";
  EXPECT_LT(steps_a * 100, steps_b);
}

TEST(Pid, IntegralLimitClamps) {
  // ki h e = 1e4 * 1e-3 * 0.1 = 1 N per step, clamp at 2.5 N.
  PidGains g = gains(0.0, 1e4, 0.0);
  g.integral_limit_n = 2.5;
  Pid pid(g, 1e-3);
  EXPECT_NEAR(pid.update(0.1), -1.0, 1e-15);
  EXPECT_NEAR(pid.update(0.1), -2.0, 1e-15);
  EXPECT_NEAR(pid.update(0.1), -2.5, 1e-15);
  for (int k = 0; k < 100; ++k) EXPECT_NEAR(pid.update(0.1), -2.5, 1e-15);
  EXPECT_NEAR(pid.integral_term_n(), 2.5, 1e-15);
  // Unwinds immediately from the clamp, and clamps on the other side.
  EXPECT_NEAR(pid.update(-0.1), -1.5, 1e-15);
  for (int k = 0; k < 100; ++k) pid.update(-0.1);
  EXPECT_NEAR(pid.integral_term_n(), -2.5, 1e-15);
}

// ---------------------------------------------------------------------------
// State handling.

TEST(Pid, ResetClearsStateAndBehavesLikeNew) {
  const PidGains g = gains(50.0, 2000.0, 0.5, 2e-3);
  Pid used(g, 1e-3);
  for (int k = 0; k < 20; ++k) used.update(1e-3 * (k % 7) - 2e-3);
  ASSERT_NE(used.integral_term_n(), 0.0);
  ASSERT_NE(used.derivative_term_n(), 0.0);
  used.reset();
  EXPECT_EQ(used.integral_term_n(), 0.0);
  EXPECT_EQ(used.derivative_term_n(), 0.0);
  Pid fresh(g, 1e-3);
  const double errors[] = {3e-3, -1e-3, 4e-4, 4e-4, 0.0, -2e-3};
  for (double e : errors) {
    EXPECT_EQ(used.update(e), fresh.update(e)) << "e = " << e;  // no kick from old e
    EXPECT_EQ(used.integral_term_n(), fresh.integral_term_n());
    EXPECT_EQ(used.derivative_term_n(), fresh.derivative_term_n());
  }
}

TEST(Pid, SetGainsValidatesAndKeepsState) {
  Pid pid(gains(0.0, 1000.0, 0.0), 1e-3);
  pid.update(0.002);
  pid.update(0.002);
  EXPECT_NEAR(pid.integral_term_n(), 0.004, 1e-15);

  // New gains: state kept, the derivative uses the stored previous error.
  pid.set_gains(gains(100.0, 1000.0, 2.0));
  EXPECT_EQ(pid.gains().kp_n_per_m, 100.0);
  EXPECT_NEAR(pid.integral_term_n(), 0.004, 1e-15);
  // u = -(100 * 0.003 + (0.004 + 0.003) + 2 * (0.003 - 0.002) / 1e-3)
  //   = -(0.3 + 0.007 + 2) = -2.307
  EXPECT_NEAR(pid.update(0.003), -2.307, 1e-12);

  // Bad gains throw and leave the old ones in place.
  PidGains bad = gains(-1.0, 0.0, 0.0);
  EXPECT_THROW(pid.set_gains(bad), ConfigError);
  EXPECT_EQ(pid.gains().kp_n_per_m, 100.0);
  EXPECT_NEAR(pid.integral_term_n(), 0.007, 1e-15);
}

// ---------------------------------------------------------------------------
// Validation.

void expect_bad(const PidGains& g, const std::string& field, const std::string& value) {
  try {
    g.validate();
    ADD_FAILURE() << "no ConfigError for " << field;
  } catch (const ConfigError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("pid." + field), std::string::npos) << what;
    EXPECT_NE(what.find(value), std::string::npos) << what;
  }
  EXPECT_THROW(Pid(g, 1e-3), ConfigError) << field;
}

TEST(Pid, BadGainsThrowNamingField) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  PidGains g;
  EXPECT_NO_THROW(g.validate());

  g = PidGains{}; g.kp_n_per_m = -1.0;        expect_bad(g, "kp_n_per_m", "-1");
  g = PidGains{}; g.kp_n_per_m = nan;         expect_bad(g, "kp_n_per_m", "nan");
  g = PidGains{}; g.ki_n_per_m_s = -0.5;      expect_bad(g, "ki_n_per_m_s", "-0.5");
  g = PidGains{}; g.ki_n_per_m_s = inf;       expect_bad(g, "ki_n_per_m_s", "inf");
  g = PidGains{}; g.kd_n_s_per_m = -2.0;      expect_bad(g, "kd_n_s_per_m", "-2");
  g = PidGains{}; g.derivative_tau_s = -1e-3; expect_bad(g, "derivative_tau_s", "-0.001");
  g = PidGains{}; g.integral_limit_n = 0.0;   expect_bad(g, "integral_limit_n", "0");
  g = PidGains{}; g.integral_limit_n = -3.0;  expect_bad(g, "integral_limit_n", "-3");
  g = PidGains{}; g.output_min_n = nan;       expect_bad(g, "output_min_n", "nan");
  g = PidGains{}; g.output_max_n = inf;       expect_bad(g, "output_max_n", "inf");
  g = PidGains{}; g.output_min_n = 2.0; g.output_max_n = 2.0;
  expect_bad(g, "output_max_n", "2");
  g = PidGains{}; g.output_min_n = 1.0; g.output_max_n = -1.0;
  expect_bad(g, "output_max_n", "-1");

  // Zero gains and zero tau are valid.
  EXPECT_NO_THROW(gains(0.0, 0.0, 0.0, 0.0).validate());

  // Prefix.
  g = PidGains{};
  g.kd_n_s_per_m = -4.0;
  try {
    g.validate("axis_x.pid");
    ADD_FAILURE() << "no ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("axis_x.pid.kd_n_s_per_m = -4"), std::string::npos)
        << e.what();
  }
}

TEST(Pid, BadSamplePeriodThrows) {
  for (double h : {0.0, -1e-3, std::numeric_limits<double>::quiet_NaN(),
                   std::numeric_limits<double>::infinity()}) {
    try {
      Pid pid(PidGains{}, h);
      ADD_FAILURE() << "no ConfigError for h = " << h;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find("pid.h_s = "), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(Pid(PidGains{}, 1.25e-4).h_s(), 1.25e-4);
}

TEST(Pid, ToStringListsAllFieldsAtFullPrecision) {
  PidGains g = gains(0.1, 2.0, 3.0, 4e-3);
  g.integral_limit_n = 5.5;
  g.output_min_n = -6.0;
  g.output_max_n = 7.0;
  const std::string s = g.to_string();
  for (const char* part :
       {"kp_n_per_m=0.10000000000000001", "ki_n_per_m_s=2", "kd_n_s_per_m=3",
        "derivative_tau_s=0.0040000000000000001", "integral_limit_n=5.5", "output_min_n=-6",
        "output_max_n=7"}) {
    EXPECT_NE(s.find(part), std::string::npos) << "'" << part << "' not in '" << s << "'";
  }
}

// ---------------------------------------------------------------------------
// Closed loop on a unit mass double integrator, simulated exactly under a
// zero-order hold: x += v h + u h^2/2, v += u h.

struct StepResult {
  double max_x = 0.0;
  double settle_s = 0.0;  // last time |x - r| exceeded the tolerance
  double err_at_0_3 = 0.0;
  bool finite = true;
};

StepResult simulate_step(const PidGains& g, double r, double h, double t_end, double tol,
                         double actuator_limit) {
  Pid pid(g, h);
  StepResult res;
  double x = 0.0, v = 0.0;
  const int n = static_cast<int>(std::lround(t_end / h));
  for (int k = 0; k < n; ++k) {
    const double u = std::clamp(pid.update(x - r), -actuator_limit, actuator_limit);
    x += v * h + 0.5 * u * h * h;
    v += u * h;
    const double t = (k + 1) * h;
    res.finite = res.finite && std::isfinite(x) && std::isfinite(v) && std::isfinite(u);
    res.max_x = std::max(res.max_x, x);
    if (std::fabs(x - r) > tol) res.settle_s = t;
    if (k + 1 == static_cast<int>(std::lround(0.3 / h))) res.err_at_0_3 = x - r;
  }
  return res;
}

TEST(Pid, ClosedLoopUnitMassSettles) {
  const PidGains g = gains(1e4, 1e5, 200.0);
  const double h = 1.25e-4, r = 1e-4;
  const StepResult res = simulate_step(g, r, h, 1.0, 1e-7, 1e300);
  ASSERT_TRUE(res.finite);
  // Characteristic polynomial s^3 + kd s^2 + kp s + ki = s^3 + 200 s^2 + 1e4 s
  // + 1e5: poles about -13.3, -58.7, -128 rad/s.  With no derivative kick on
  // the step (D = 0 on the first update) the response is that of
  // X/R = (kp s + ki) / den, so the error e = x - r has the slow residue
  //   c = -r (p^2 + kd p) / den'(p),  p ~ -13.3:  c ~ -4.8e-5 m,
  // i.e. |e| = 3.3e-6 m at 0.2 s and 1e-7 m only after ~0.46 s.
  double lo = -20.0, hi = -10.0;  // den(lo) < 0 < den(hi)
  auto den = [](double s) { return ((s + 200.0) * s + 1e4) * s + 1e5; };
  for (int k = 0; k < 200; ++k) {
    const double mid = 0.5 * (lo + hi);
    (den(mid) < 0.0 ? lo : hi) = mid;
  }
  const double p = 0.5 * (lo + hi);
  const double c = -r * (p * p + 200.0 * p) / (3.0 * p * p + 400.0 * p + 1e4);
  const double predicted = c * std::exp(p * 0.3);
  EXPECT_NEAR(res.err_at_0_3, predicted, 0.02 * std::fabs(predicted))
      << "simulated " << res.err_at_0_3 << " vs continuous-time " << predicted;
  EXPECT_LT(res.settle_s, 0.5) << "settled to 1e-7 m at " << res.settle_s << " s";
  EXPECT_GT(res.settle_s, 0.4) << "settled to 1e-7 m at " << res.settle_s << " s";
  EXPECT_LT(res.max_x, 1.2 * r) << "overshoot to " << res.max_x;
}

TEST(Pid, ClosedLoopAntiWindupReducesOvershoot) {
  // 1e-3 m step with the actuator clipped at +-0.5 N: the plain PID winds up
  // during the saturated acceleration and overshoots much more.
  PidGains limited = gains(1e4, 1e5, 200.0);
  limited.output_min_n = -0.5;
  limited.output_max_n = 0.5;
  const PidGains plain = gains(1e4, 1e5, 200.0);
  const double r = 1e-3;
  const StepResult a = simulate_step(limited, r, 1.25e-4, 2.0, 1e-6, 0.5);
  const StepResult b = simulate_step(plain, r, 1.25e-4, 2.0, 1e-6, 0.5);
  ASSERT_TRUE(a.finite && b.finite);
  EXPECT_LT(a.max_x - r, 0.5 * (b.max_x - r))
      << "overshoot with anti-windup " << a.max_x - r << ", without " << b.max_x - r;
  EXPECT_LT(a.settle_s, b.settle_s) << a.settle_s << " vs " << b.settle_s;
  EXPECT_LT(a.settle_s, 1.0);
}

}  // namespace
}  // namespace poi_motion
