// Tests for the time-optimal jerk-limited rest-to-rest trajectory.
#include "poi_motion/control/trajectory.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "poi_motion/validation.hpp"

namespace poi_motion {
namespace {

constexpr double kLimitTol = 1e-9;  // relative slack on the limits

JerkLimits make_limits(double v, double a, double j) {
  JerkLimits l;
  l.v_max_m_per_s = v;
  l.a_max_m_per_s2 = a;
  l.j_max_m_per_s3 = j;
  return l;
}

bool finite(const Setpoint& s) {
  return std::isfinite(s.p_m) && std::isfinite(s.v_m_per_s) && std::isfinite(s.a_m_per_s2) &&
         std::isfinite(s.j_m_per_s3);
}

// All segment boundaries of the seven-segment profile (some may coincide).
std::vector<double> boundaries(const JerkLimitedTrajectory& tr) {
  const double tj = tr.jerk_time_s(), ta = tr.accel_time_s(), tv = tr.cruise_time_s();
  const double t = tr.duration_s();
  return {0.0, tj, ta - tj, ta, ta + tv, t - ta + tj, t - tj, t};
}

// Dense sampling: limits never exceeded, no NaN, motion monotone in dir.
void check_limits_dense(const JerkLimitedTrajectory& tr, const JerkLimits& l, int n) {
  const double t_end = tr.duration_s();
  const double dir = tr.end_m() >= tr.start_m() ? 1.0 : -1.0;
  double max_v = 0.0, max_a = 0.0, max_j = 0.0;
  for (int i = 0; i <= n; ++i) {
    const double t = t_end * static_cast<double>(i) / n;
    const Setpoint s = tr.at(t);
    ASSERT_TRUE(finite(s)) << "t = " << t;
    max_v = std::max(max_v, std::fabs(s.v_m_per_s));
    max_a = std::max(max_a, std::fabs(s.a_m_per_s2));
    max_j = std::max(max_j, std::fabs(s.j_m_per_s3));
    ASSERT_GE(dir * s.v_m_per_s, -kLimitTol * l.v_max_m_per_s) << "t = " << t;
  }
  EXPECT_LE(max_v, l.v_max_m_per_s * (1.0 + kLimitTol)) << "max |v| = " << max_v;
  EXPECT_LE(max_a, l.a_max_m_per_s2 * (1.0 + kLimitTol)) << "max |a| = " << max_a;
  EXPECT_LE(max_j, l.j_max_m_per_s3 * (1.0 + kLimitTol)) << "max |j| = " << max_j;
}

void check_end_states(const JerkLimitedTrajectory& tr, double p0, double p1) {
  const double scale = std::max({std::fabs(p0), std::fabs(p1), 1e-300});
  for (double t : {-1.0, 0.0}) {
    const Setpoint s = tr.at(t);
    EXPECT_NEAR(s.p_m, p0, 1e-15 * scale) << "t = " << t;
    EXPECT_EQ(s.v_m_per_s, 0.0);
    EXPECT_EQ(s.a_m_per_s2, 0.0);
  }
  for (double t : {tr.duration_s(), tr.duration_s() + 1.0}) {
    const Setpoint s = tr.at(t);
    EXPECT_NEAR(s.p_m, p1, 1e-15 * scale) << "t = " << t;
    EXPECT_EQ(s.v_m_per_s, 0.0);
    EXPECT_EQ(s.a_m_per_s2, 0.0);
  }
  // Just inside the move the state is already (almost) at rest too.
  const double eps = 1e-9 * tr.duration_s();
  const Setpoint s0 = tr.at(eps);
  const Setpoint s1 = tr.at(tr.duration_s() - eps);
  const double d = std::fabs(p1 - p0);
  EXPECT_NEAR(s0.p_m, p0, 1e-12 * d + 1e-15 * scale);
  EXPECT_NEAR(s1.p_m, p1, 1e-12 * d + 1e-15 * scale);
  EXPECT_NEAR(s0.v_m_per_s, 0.0, 1e-12 * tr.peak_velocity_m_per_s());
  EXPECT_NEAR(s1.v_m_per_s, 0.0, 1e-12 * tr.peak_velocity_m_per_s());
  // a grows at the jerk limit from zero: |a(eps)| = j eps.
  EXPECT_NEAR(s0.a_m_per_s2, 0.0, 1.000001 * std::fabs(s0.j_m_per_s3) * eps);
  EXPECT_NEAR(s1.a_m_per_s2, 0.0, 1.000001 * std::fabs(s1.j_m_per_s3) * eps);
  EXPECT_GT(std::fabs(s0.j_m_per_s3), 0.0);
}

// ---------------------------------------------------------------------------
// Closed-form durations, D = 220e-6 m, numbers computed by hand.

TEST(Trajectory, CaseA_VelocityAndAccelerationReached) {
  // v = 0.005, a = 10, j = 1e5: a^2/j = 1e-3 <= v, so a_max is reached.
  // Tj = a/j = 1e-4 s, Ta = v/a + a/j = 5e-4 + 1e-4 = 6e-4 s,
  // distance of acceleration + braking v Ta = 3e-6 m < D -> cruise
  // Tv = D/v - Ta = 0.044 - 0.0006 = 0.0434 s, T = 2 Ta + Tv = 0.0446 s.
  const JerkLimits l = make_limits(0.005, 10.0, 1e5);
  const auto tr = JerkLimitedTrajectory::plan(0.0, 220e-6, l);
  EXPECT_NEAR(tr.jerk_time_s(), 1e-4, 1e-16);
  EXPECT_NEAR(tr.accel_time_s(), 6e-4, 1e-16);
  EXPECT_NEAR(tr.cruise_time_s(), 0.0434, 1e-15);
  EXPECT_NEAR(tr.duration_s(), 0.0446, 1e-15);
  EXPECT_DOUBLE_EQ(tr.peak_velocity_m_per_s(), 0.005);
  EXPECT_DOUBLE_EQ(tr.peak_acceleration_m_per_s2(), 10.0);
}

TEST(Trajectory, CaseA_VelocityReachedAccelerationNot) {
  // v = 0.01, a = 20, j = 1e4: a^2/j = 0.04 > v, triangular acceleration.
  // Tj = sqrt(v/j) = sqrt(1e-6) = 1e-3 s, Ta = 2 Tj = 2e-3 s, a_peak = j Tj = 10,
  // v Ta = 2e-5 m < D -> Tv = D/v - Ta = 0.022 - 0.002 = 0.020 s, T = 0.024 s.
  const JerkLimits l = make_limits(0.01, 20.0, 1e4);
  const auto tr = JerkLimitedTrajectory::plan(0.0, 220e-6, l);
  EXPECT_NEAR(tr.jerk_time_s(), 1e-3, 1e-16);
  EXPECT_NEAR(tr.accel_time_s(), 2e-3, 1e-16);
  EXPECT_NEAR(tr.cruise_time_s(), 0.020, 1e-15);
  EXPECT_NEAR(tr.duration_s(), 0.024, 1e-15);
  EXPECT_DOUBLE_EQ(tr.peak_velocity_m_per_s(), 0.01);
  EXPECT_NEAR(tr.peak_acceleration_m_per_s2(), 10.0, 1e-12);
}

TEST(Trajectory, CaseB_AccelerationReachedVelocityNot) {
  // v = 0.05, a = 2, j = 2000: v Ta(v) = 0.05 (0.025 + 0.001) = 1.3e-3 m > D,
  // 2 a^3/j^2 = 16/4e6 = 4e-6 m <= D -> case (b).
  // v_peak^2/a + v_peak a/j = D: 0.02^2/2 + 0.02 * 1e-3 = 2e-4 + 2e-5 = 2.2e-4,
  // so v_peak = 0.02 (>= a^2/j = 2e-3), Tj = a/j = 1e-3 s,
  // Ta = v_peak/a + a/j = 0.01 + 0.001 = 0.011 s, Tv = 0, T = 0.022 s.
  const JerkLimits l = make_limits(0.05, 2.0, 2000.0);
  const auto tr = JerkLimitedTrajectory::plan(0.0, 220e-6, l);
  EXPECT_NEAR(tr.peak_velocity_m_per_s(), 0.02, 1e-15);
  EXPECT_NEAR(tr.jerk_time_s(), 1e-3, 1e-16);
  EXPECT_NEAR(tr.accel_time_s(), 0.011, 1e-15);
  EXPECT_EQ(tr.cruise_time_s(), 0.0);
  EXPECT_NEAR(tr.duration_s(), 0.022, 1e-15);
  EXPECT_DOUBLE_EQ(tr.peak_acceleration_m_per_s2(), 2.0);
}

TEST(Trajectory, CaseC_NeitherReached) {
  // v = 0.1, a = 50, j = 13750: D = 2 j Tj^3 -> Tj^3 = 220e-6 / 27500 = 8e-9,
  // Tj = 2e-3 s, v_peak = j Tj^2 = 0.055 (< v and < a^2/j = 0.1818),
  // a_peak = j Tj = 27.5 (< a), Ta = 4e-3 s, Tv = 0, T = 8e-3 s.
  // Also v_peak = (D sqrt(j)/2)^(2/3) = (220e-6 * 117.26 / 2)^(2/3) = 0.055.
  const JerkLimits l = make_limits(0.1, 50.0, 13750.0);
  const auto tr = JerkLimitedTrajectory::plan(0.0, 220e-6, l);
  EXPECT_NEAR(tr.jerk_time_s(), 2e-3, 1e-15);
  EXPECT_NEAR(tr.accel_time_s(), 4e-3, 1e-15);
  EXPECT_EQ(tr.cruise_time_s(), 0.0);
  EXPECT_NEAR(tr.duration_s(), 8e-3, 1e-15);
  EXPECT_NEAR(tr.peak_velocity_m_per_s(), 0.055, 1e-15);
  EXPECT_NEAR(tr.peak_acceleration_m_per_s2(), 27.5, 1e-11);
  EXPECT_NEAR(tr.peak_velocity_m_per_s(),
              std::pow(220e-6 * std::sqrt(13750.0) / 2.0, 2.0 / 3.0), 1e-15);
}

// Limits, with the four hand cases above and an offset start.
struct Case {
  double v, a, j;
};
const Case kCases[] = {
    {0.005, 10.0, 1e5}, {0.01, 20.0, 1e4}, {0.05, 2.0, 2000.0}, {0.1, 50.0, 13750.0}};

TEST(Trajectory, LimitsNeverExceededDense) {
  for (const Case& c : kCases) {
    const JerkLimits l = make_limits(c.v, c.a, c.j);
    const auto tr = JerkLimitedTrajectory::plan(0.0123, 0.0123 + 220e-6, l);
    check_limits_dense(tr, l, 100000);
    // Each case touches the limits it claims to (time-optimality needs that).
    EXPECT_NEAR(std::fabs(tr.at(0.5 * tr.jerk_time_s()).j_m_per_s3), c.j, 1e-9 * c.j);
  }
}

TEST(Trajectory, EndStates) {
  for (const Case& c : kCases) {
    const JerkLimits l = make_limits(c.v, c.a, c.j);
    const double p0 = -0.0371, p1 = p0 + 220e-6;
    const auto tr = JerkLimitedTrajectory::plan(p0, p1, l);
    EXPECT_EQ(tr.start_m(), p0);
    EXPECT_EQ(tr.end_m(), p1);
    check_end_states(tr, p0, p1);
  }
}

TEST(Trajectory, ContinuityAcrossSegmentBoundaries) {
  for (const Case& c : kCases) {
    const JerkLimits l = make_limits(c.v, c.a, c.j);
    const double d = 220e-6;
    const auto tr = JerkLimitedTrajectory::plan(0.5, 0.5 + d, l);
    const double eps = 1e-10 * tr.duration_s();
    auto bs = boundaries(tr);
    bs.push_back(0.5 * tr.duration_s());  // the mirror point
    for (double b : bs) {
      const Setpoint lo = tr.at(b - eps);
      const Setpoint hi = tr.at(b + eps);
      EXPECT_NEAR(lo.p_m, hi.p_m, 2.0 * eps * c.v + 1e-15) << "boundary t = " << b;
      EXPECT_NEAR(lo.v_m_per_s, hi.v_m_per_s, 2.0 * eps * c.a + 1e-13 * c.v) << "t = " << b;
      EXPECT_NEAR(lo.a_m_per_s2, hi.a_m_per_s2, 2.0 * eps * c.j + 1e-12 * c.a) << "t = " << b;
    }
  }
}

TEST(Trajectory, DerivativesMatchCentralDifferences) {
  for (const Case& c : kCases) {
    const JerkLimits l = make_limits(c.v, c.a, c.j);
    const auto tr = JerkLimitedTrajectory::plan(0.0, 220e-6, l);
    const double t_end = tr.duration_s();
    const double h = 1e-6 * t_end;
    const auto bs = boundaries(tr);
    const int n = 5000;
    int checked_j = 0;
    for (int i = 1; i < n; ++i) {
      const double t = t_end * (i + 0.37) / n;
      const Setpoint s = tr.at(t);
      const Setpoint m = tr.at(t - h);
      const Setpoint p = tr.at(t + h);
      // p is C^2 with piecewise-constant p''': the central difference error is
      // at most h^2 j_max / 6 (plus rounding), even across a boundary.
      const double dp = (p.p_m - m.p_m) / (2.0 * h);
      EXPECT_NEAR(s.v_m_per_s, dp, 1e-7 * c.v) << "t = " << t;
      const double dv = (p.v_m_per_s - m.v_m_per_s) / (2.0 * h);
      EXPECT_NEAR(s.a_m_per_s2, dv, 1e-6 * c.a + h * c.j) << "t = " << t;
      // Jerk is discontinuous at boundaries: compare only well inside segments.
      bool near_boundary = false;
      for (double b : bs) near_boundary = near_boundary || std::fabs(t - b) <= 2.0 * h;
      if (near_boundary) continue;
      const double da = (p.a_m_per_s2 - m.a_m_per_s2) / (2.0 * h);
      EXPECT_NEAR(s.j_m_per_s3, da, 1e-6 * c.j) << "t = " << t;
      ++checked_j;
    }
    EXPECT_GT(checked_j, n / 2);
  }
}

// Minimum time: search over every symmetric bang-bang profile of the
// documented seven-segment shape, jerk at +-j_max, parameterised by the
// jerk-segment length tj in (0, a_max/j_max] and the constant-acceleration
// length tc >= 0.  Peak velocity j tj (tj + tc), Ta = 2 tj + tc, distance of
// accelerating + braking v_peak Ta; the remainder is cruised at v_peak.
// No feasible candidate may be faster than the plan, and the best candidate
// must come close to it (brute force, independent of the closed form).
double brute_force_min_time(double d, const JerkLimits& l, int n) {
  const double v = l.v_max_m_per_s, a = l.a_max_m_per_s2, j = l.j_max_m_per_s3;
  double best = std::numeric_limits<double>::infinity();
  for (int i = 1; i <= n; ++i) {
    const double tj = (a / j) * i / n;
    if (j * tj * tj > v) break;  // even tc = 0 exceeds v_max (and so do longer tj)
    // Largest tc keeping v_peak <= v_max and v_peak Ta <= d.
    double tc_hi = std::max(0.0, v / (j * tj) - tj);
    // v_peak Ta is increasing in tc: bisect v_peak Ta <= d.
    auto covered = [&](double tc) { return j * tj * (tj + tc) * (2.0 * tj + tc); };
    if (covered(0.0) > d) continue;  // even tc = 0 overshoots: infeasible tj
    if (covered(tc_hi) > d) {
      double lo = 0.0, hi = tc_hi;
      for (int k = 0; k < 200; ++k) {
        const double mid = 0.5 * (lo + hi);
        (covered(mid) > d ? hi : lo) = mid;
      }
      tc_hi = lo;
    }
    for (int k = 0; k <= n; ++k) {
      const double tc = tc_hi * k / n;
      const double vp = j * tj * (tj + tc);
      const double ta = 2.0 * tj + tc;
      const double tv = d / vp - ta;
      if (tv < 0.0) continue;
      best = std::min(best, 2.0 * ta + tv);
    }
  }
  return best;
}

TEST(Trajectory, MinimumTimeAgainstBruteForce) {
  for (const Case& c : kCases) {
    const JerkLimits l = make_limits(c.v, c.a, c.j);
    const double d = 220e-6;
    const auto tr = JerkLimitedTrajectory::plan(0.0, d, l);
    const double t_brute = brute_force_min_time(d, l, 1500);
    // Brute force can only approach the optimum from above.
    EXPECT_GE(t_brute, tr.duration_s() * (1.0 - 1e-12))
        << "brute force " << t_brute << " beats plan " << tr.duration_s();
    EXPECT_LE(t_brute, tr.duration_s() * (1.0 + 1e-5))
        << "brute force " << t_brute << " vs plan " << tr.duration_s();
  }
}

// Uniform time compression by (1 - 1e-6) would violate a limit: the plan
// runs at (at least) one of its limits.  Compression by s scales v by 1/s,
// a by 1/s^2 and j by 1/s^3, so it suffices that a peak equals its limit.
TEST(Trajectory, ShorterByOnePpmViolatesALimit) {
  for (const Case& c : kCases) {
    const JerkLimits l = make_limits(c.v, c.a, c.j);
    const auto tr = JerkLimitedTrajectory::plan(0.0, 220e-6, l);
    const double s = 1.0 - 1e-6;
    double worst = 0.0;
    for (int i = 0; i <= 100000; ++i) {
      const Setpoint p = tr.at(tr.duration_s() * i / 100000.0);
      worst = std::max({worst, std::fabs(p.v_m_per_s) / s / c.v,
                        std::fabs(p.a_m_per_s2) / (s * s) / c.a,
                        std::fabs(p.j_m_per_s3) / (s * s * s) / c.j});
    }
    EXPECT_GT(worst, 1.0) << "compressed profile stays within the limits: " << worst;
  }
}

// Independent reference for the duration: bisection on the peak velocity.
// The least time to go from rest to speed vp and back to zero acceleration is
//   2 sqrt(vp/j)    if the triangle j tau^2 = vp fits under a (vp <= a^2/j),
//   vp/a + a/j      otherwise (trapezoid),
// and a rest-to-rest move with peak vp covers vp (Ta + Tv).
double reference_duration(double d, const JerkLimits& l) {
  const double v = l.v_max_m_per_s, a = l.a_max_m_per_s2, j = l.j_max_m_per_s3;
  auto accel_time = [&](double vp) {
    return vp <= a * a / j ? 2.0 * std::sqrt(vp / j) : vp / a + a / j;
  };
  if (v * accel_time(v) <= d) return accel_time(v) + d / v;
  double lo = 0.0, hi = v;
  for (int k = 0; k < 300; ++k) {
    const double mid = 0.5 * (lo + hi);
    (mid * accel_time(mid) > d ? hi : lo) = mid;
  }
  const double vp = 0.5 * (lo + hi);
  return 2.0 * accel_time(vp);
}

TEST(Trajectory, DurationMatchesBisectionReference) {
  for (const Case& c : kCases) {
    const JerkLimits l = make_limits(c.v, c.a, c.j);
    for (double d : {1e-9, 1e-6, 220e-6, 1e-3, 0.3}) {
      const auto tr = JerkLimitedTrajectory::plan(0.0, d, l);
      EXPECT_NEAR(tr.duration_s(), reference_duration(d, l), 1e-12 * tr.duration_s())
          << "d = " << d << " v = " << c.v << " a = " << c.a << " j = " << c.j;
    }
  }
}

TEST(Trajectory, NegativeMoveMirrorsPositive) {
  for (const Case& c : kCases) {
    const JerkLimits l = make_limits(c.v, c.a, c.j);
    const double p0 = 0.02, d = 220e-6;
    const auto up = JerkLimitedTrajectory::plan(p0, p0 + d, l);
    const auto down = JerkLimitedTrajectory::plan(p0, p0 - d, l);
    EXPECT_DOUBLE_EQ(down.duration_s(), up.duration_s());
    EXPECT_DOUBLE_EQ(down.peak_velocity_m_per_s(), up.peak_velocity_m_per_s());
    check_end_states(down, p0, p0 - d);
    check_limits_dense(down, l, 10000);
    for (int i = 0; i <= 1000; ++i) {
      const double t = up.duration_s() * i / 1000.0;
      const Setpoint u = up.at(t), w = down.at(t);
      EXPECT_NEAR(w.p_m - p0, -(u.p_m - p0), 1e-15) << "t = " << t;
      EXPECT_NEAR(w.v_m_per_s, -u.v_m_per_s, 1e-15 * c.v) << "t = " << t;
      EXPECT_NEAR(w.a_m_per_s2, -u.a_m_per_s2, 1e-15 * c.a) << "t = " << t;
      EXPECT_NEAR(w.j_m_per_s3, -u.j_m_per_s3, 1e-15 * c.j) << "t = " << t;
    }
  }
}

TEST(Trajectory, SymmetryAboutMidpoint) {
  const JerkLimits l = make_limits(0.005, 10.0, 1e5);
  const auto tr = JerkLimitedTrajectory::plan(0.0, 220e-6, l);
  const double t_end = tr.duration_s();
  for (int i = 0; i <= 1000; ++i) {
    const double t = 0.5 * t_end * i / 1000.0;
    const Setpoint s = tr.at(t), m = tr.at(t_end - t);
    EXPECT_NEAR(m.p_m, 220e-6 - s.p_m, 1e-18) << "t = " << t;
    EXPECT_NEAR(m.v_m_per_s, s.v_m_per_s, 1e-15) << "t = " << t;
    EXPECT_NEAR(m.a_m_per_s2, -s.a_m_per_s2, 1e-12) << "t = " << t;
  }
}

TEST(Trajectory, ZeroLengthMove) {
  const auto tr = JerkLimitedTrajectory::plan(0.25, 0.25, JerkLimits{});
  EXPECT_EQ(tr.duration_s(), 0.0);
  EXPECT_EQ(tr.cruise_time_s(), 0.0);
  EXPECT_EQ(tr.peak_velocity_m_per_s(), 0.0);
  for (double t : {-1.0, 0.0, 1e-3, 10.0}) {
    const Setpoint s = tr.at(t);
    EXPECT_EQ(s.p_m, 0.25);
    EXPECT_EQ(s.v_m_per_s, 0.0);
    EXPECT_EQ(s.a_m_per_s2, 0.0);
    EXPECT_EQ(s.j_m_per_s3, 0.0);
  }
  const JerkLimitedTrajectory def;
  EXPECT_EQ(def.duration_s(), 0.0);
  EXPECT_EQ(def.at(1.0).p_m, 0.0);
}

TEST(Trajectory, NanTimeGivesStartAtRest) {
  const auto tr = JerkLimitedTrajectory::plan(1.0, 1.001, JerkLimits{});
  const Setpoint s = tr.at(std::numeric_limits<double>::quiet_NaN());
  EXPECT_EQ(s.p_m, 1.0);
  EXPECT_EQ(s.v_m_per_s, 0.0);
}

void expect_config_error(const JerkLimits& l, double p0, double p1, const std::string& field) {
  try {
    JerkLimitedTrajectory::plan(p0, p1, l);
    ADD_FAILURE() << "no ConfigError for " << field;
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos)
        << "message '" << e.what() << "' does not name " << field;
  }
}

TEST(Trajectory, BadLimitsThrowNamingField) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (double bad : {0.0, -1.0, nan, inf}) {
    JerkLimits l;
    l.v_max_m_per_s = bad;
    expect_config_error(l, 0.0, 1e-3, "trajectory.v_max_m_per_s");
    l = JerkLimits{};
    l.a_max_m_per_s2 = bad;
    expect_config_error(l, 0.0, 1e-3, "trajectory.a_max_m_per_s2");
    l = JerkLimits{};
    l.j_max_m_per_s3 = bad;
    expect_config_error(l, 0.0, 1e-3, "trajectory.j_max_m_per_s3");
  }
  expect_config_error(JerkLimits{}, nan, 1e-3, "trajectory.p0_m");
  expect_config_error(JerkLimits{}, 0.0, inf, "trajectory.p1_m");
  expect_config_error(JerkLimits{}, -1.7e308, 1.7e308, "p0_m");

  JerkLimits l;
  l.j_max_m_per_s3 = -2.0;
  try {
    l.validate("axis.limits");
    ADD_FAILURE() << "no ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("axis.limits.j_max_m_per_s3"), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("-2"), std::string::npos) << e.what();
  }
  EXPECT_NO_THROW(JerkLimits{}.validate());
}

// ---------------------------------------------------------------------------
// Seeded randomised property test spanning the three cases.
TEST(Trajectory, RandomisedProperties) {
  std::mt19937 rng(20240611u);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  auto log_uniform = [&](double lo, double hi) {
    return lo * std::pow(hi / lo, u01(rng));
  };
  int n_a = 0, n_b = 0, n_c = 0;
  for (int k = 0; k < 2000; ++k) {
    const double d = log_uniform(1e-7, 1e-1);
    const JerkLimits l =
        make_limits(log_uniform(1e-3, 1.0), log_uniform(0.1, 100.0), log_uniform(10.0, 1e6));
    const double p0 = (u01(rng) - 0.5) * 0.2;
    const double p1 = u01(rng) < 0.5 ? p0 + d : p0 - d;
    const auto tr = JerkLimitedTrajectory::plan(p0, p1, l);
    const double t_end = tr.duration_s();
    ASSERT_TRUE(std::isfinite(t_end) && t_end > 0.0) << "k = " << k;

    if (tr.cruise_time_s() > 0.0) {
      ++n_a;
    } else if (tr.peak_acceleration_m_per_s2() >= l.a_max_m_per_s2 * (1.0 - 1e-12)) {
      ++n_b;
    } else {
      ++n_c;
    }

    // Distance identity D = v_peak (Ta + Tv) and the independent duration.
    EXPECT_NEAR(tr.peak_velocity_m_per_s() * (tr.accel_time_s() + tr.cruise_time_s()),
                std::fabs(p1 - p0), 1e-12 * std::fabs(p1 - p0))
        << "k = " << k;
    EXPECT_NEAR(t_end, reference_duration(std::fabs(p1 - p0), l), 1e-10 * t_end)
        << "k = " << k;

    // Limits, monotonicity and no NaN on a sampling (plus the boundaries).
    const double dir = p1 >= p0 ? 1.0 : -1.0;
    std::vector<double> ts = boundaries(tr);
    for (int i = 0; i <= 500; ++i) ts.push_back(t_end * i / 500.0);
    for (double t : ts) {
      const Setpoint s = tr.at(t);
      ASSERT_TRUE(finite(s)) << "k = " << k << " t = " << t;
      EXPECT_LE(std::fabs(s.v_m_per_s), l.v_max_m_per_s * (1.0 + kLimitTol)) << "k = " << k;
      EXPECT_LE(std::fabs(s.a_m_per_s2), l.a_max_m_per_s2 * (1.0 + kLimitTol)) << "k = " << k;
      EXPECT_LE(std::fabs(s.j_m_per_s3), l.j_max_m_per_s3 * (1.0 + kLimitTol)) << "k = " << k;
      EXPECT_GE(dir * s.v_m_per_s, -kLimitTol * l.v_max_m_per_s) << "k = " << k;
      const double lo = std::min(p0, p1), hi = std::max(p0, p1);
      EXPECT_GE(s.p_m, lo - 1e-12 * d - 1e-16) << "k = " << k;
      EXPECT_LE(s.p_m, hi + 1e-12 * d + 1e-16) << "k = " << k;
    }
    const Setpoint e = tr.at(t_end);
    EXPECT_EQ(e.p_m, p1);
    EXPECT_EQ(e.v_m_per_s, 0.0);
    EXPECT_EQ(e.a_m_per_s2, 0.0);
    const Setpoint e1 = tr.at(t_end * (1.0 - 1e-12));
    EXPECT_NEAR(e1.p_m, p1, 1e-9 * d + 1e-16) << "k = " << k;
    EXPECT_NEAR(e1.v_m_per_s, 0.0, 1e-9 * l.v_max_m_per_s) << "k = " << k;
    if (HasFailure()) break;  // one failing draw is enough output
  }
  // All three cases are exercised.
  EXPECT_GT(n_a, 100) << "case a: " << n_a;
  EXPECT_GT(n_b, 100) << "case b: " << n_b;
  EXPECT_GT(n_c, 100) << "case c: " << n_c;
}

}  // namespace
}  // namespace poi_motion
