// Time-optimal jerk-limited rest-to-rest profile (see trajectory.hpp).
//
// Notation: D = |p1 - p0|, v = v_max, a = a_max, j = j_max, all > 0.
//
// The accelerating phase raises the speed from 0 to v_peak in the least time
// the acceleration and jerk limits allow:
//   v_peak >= a^2/j : trapezoidal acceleration, a_peak = a, Tj = a/j,
//                     Ta = v_peak/a + a/j;
//   v_peak <  a^2/j : triangular acceleration, a_peak = sqrt(v_peak j),
//                     Tj = sqrt(v_peak/j), Ta = 2 Tj.
// By symmetry of the velocity curve about Ta/2 the phase covers v_peak Ta/2,
// so a rest-to-rest move covers D = v_peak (Ta + Tv).
//
// Cases:
//   (a) v_peak = v: possible iff D >= v Ta(v); Tv = D/v - Ta(v).
//   (b) Tv = 0, a_peak = a: v_peak^2/a + v_peak a/j = D with v_peak >= a^2/j,
//       i.e. D >= 2 a^3/j^2;
//       v_peak = (-a^2/j + sqrt(a^4/j^2 + 4 a D))/2 = 2 a D / (a^2/j + sqrt(...))
//       (the second form has no cancellation).
//   (c) Tv = 0, triangular acceleration: D = 2 j Tj^3, so Tj = cbrt(D/(2j)),
//       v_peak = j Tj^2 = (D sqrt(j)/2)^(2/3), Ta = 2 Tj.
//
// at() evaluates the accelerating half from the segment start states and gets
// the braking half by the symmetry of the rest-to-rest profile about T/2:
//   p(T - s) = p1 - (p(s) - p0), v(T - s) = v(s), a(T - s) = -a(s),
//   j(T - s) = j(s).
#include "poi_motion/control/trajectory.hpp"

#include <algorithm>
#include <cmath>

#include "poi_motion/validation.hpp"

namespace poi_motion {

void JerkLimits::validate(const std::string& prefix) const {
  require_positive(prefix + ".v_max_m_per_s", v_max_m_per_s);
  require_positive(prefix + ".a_max_m_per_s2", a_max_m_per_s2);
  require_positive(prefix + ".j_max_m_per_s3", j_max_m_per_s3);
}

JerkLimitedTrajectory JerkLimitedTrajectory::plan(double p0_m, double p1_m,
                                                  const JerkLimits& limits) {
  const double delta = p1_m - p0_m;
  auto positive = [](double x) { return std::isfinite(x) && x > 0.0; };
  // Check cheaply first so that a valid call builds no message strings and
  // allocates nothing (the controller plans inside its real-time tick).
  if (!(positive(limits.v_max_m_per_s) && positive(limits.a_max_m_per_s2) && positive(limits.j_max_m_per_s3) &&
        std::isfinite(p0_m) && std::isfinite(p1_m) && std::isfinite(delta))) {
    limits.validate("trajectory");
    require_finite("trajectory.p0_m", p0_m);
    require_finite("trajectory.p1_m", p1_m);
    require(std::isfinite(delta), "trajectory.p1_m - p0_m", delta, "move length must be a finite number");
  }

  JerkLimitedTrajectory traj;
  traj.p0_ = p0_m;
  traj.p1_ = p1_m;
  traj.dir_ = delta < 0.0 ? -1.0 : 1.0;
  const double dist = std::fabs(delta);
  if (dist == 0.0) return traj;  // zero-length move: all times zero

  const double v = limits.v_max_m_per_s;
  const double a = limits.a_max_m_per_s2;
  const double j = limits.j_max_m_per_s3;
  traj.j_ = j;

  // Shortest accelerating phase reaching v_max, and the distance it implies.
  const bool trapezoid_at_vmax = v * j >= a * a;
  const double tj_v = trapezoid_at_vmax ? a / j : std::sqrt(v / j);
  const double ta_v = trapezoid_at_vmax ? v / a + a / j : 2.0 * tj_v;
  const double dist_v = v * ta_v;

  if (dist >= dist_v) {
    // (a) v_max reached, cruise in between.
    traj.v_peak_ = v;
    traj.tj_s_ = tj_v;
    traj.ta_s_ = ta_v;
    traj.a_peak_ = trapezoid_at_vmax ? a : j * tj_v;
    traj.tv_s_ = std::max(0.0, dist / v - ta_v);
  } else if (trapezoid_at_vmax && dist >= 2.0 * a * a * a / (j * j)) {
    // (b) a_max reached, v_max not.
    const double c = a * a / j;
    const double vp = 2.0 * a * dist / (c + std::sqrt(c * c + 4.0 * a * dist));
    traj.v_peak_ = std::min(vp, v);
    traj.tj_s_ = a / j;
    traj.ta_s_ = traj.v_peak_ / a + a / j;
    traj.a_peak_ = a;
    traj.tv_s_ = 0.0;
  } else {
    // (c) neither limit reached: pure jerk segments.
    const double tj = std::cbrt(dist / (2.0 * j));
    traj.tj_s_ = tj;
    traj.ta_s_ = 2.0 * tj;
    traj.v_peak_ = std::min(j * tj * tj, v);
    traj.a_peak_ = std::min(j * tj, a);
    traj.tv_s_ = 0.0;
  }
  return traj;
}

namespace {

// Magnitudes (move in the positive direction from 0) on the first half of the
// profile, 0 <= s <= T/2: accelerating phase then (half of) the cruise.
Setpoint first_half(double s, double j, double tj, double ta, double a_peak,
                    double v_peak) {
  Setpoint out;
  // Segment 1: [0, Tj), jerk +j from rest.
  if (s < tj) {
    out.j_m_per_s3 = j;
    out.a_m_per_s2 = j * s;
    out.v_m_per_s = 0.5 * j * s * s;
    out.p_m = j * s * s * s / 6.0;
    return out;
  }
  const double a1 = a_peak;  // = j Tj up to rounding
  const double v1 = 0.5 * j * tj * tj;
  const double p1 = j * tj * tj * tj / 6.0;
  // Segment 2: [Tj, Ta - Tj), jerk 0 at a_peak (empty if a_max not reached).
  const double t2 = std::max(0.0, ta - 2.0 * tj);
  if (s < tj + t2) {
    const double u = s - tj;
    out.j_m_per_s3 = 0.0;
    out.a_m_per_s2 = a_peak;
    out.v_m_per_s = v1 + a1 * u;
    out.p_m = p1 + v1 * u + 0.5 * a1 * u * u;
    return out;
  }
  const double v2 = v1 + a1 * t2;
  const double p2 = p1 + v1 * t2 + 0.5 * a1 * t2 * t2;
  // Segment 3: [Ta - Tj, Ta), jerk -j down to a = 0.
  if (s < ta) {
    const double u = s - tj - t2;
    out.j_m_per_s3 = -j;
    out.a_m_per_s2 = a1 - j * u;
    out.v_m_per_s = v2 + a1 * u - 0.5 * j * u * u;
    out.p_m = p2 + v2 * u + 0.5 * a1 * u * u - j * u * u * u / 6.0;
    return out;
  }
  // Cruise at v_peak, starting from the analytic end of the accelerating phase
  // (a = 0, v = v_peak, p = v_peak Ta / 2).
  out.j_m_per_s3 = 0.0;
  out.a_m_per_s2 = 0.0;
  out.v_m_per_s = v_peak;
  out.p_m = 0.5 * v_peak * ta + v_peak * (s - ta);
  return out;
}

}  // namespace

Setpoint JerkLimitedTrajectory::at(double t_s) const {
  Setpoint out;
  const double total = duration_s();
  if (!(t_s > 0.0)) {  // t <= 0 (and NaN): start, at rest
    out.p_m = p0_;
    return out;
  }
  if (t_s >= total) {  // end, at rest (also the zero-length move)
    out.p_m = p1_;
    return out;
  }
  const double dist = dir_ * (p1_ - p0_);
  const bool braking = t_s > 0.5 * total;
  const double s = braking ? total - t_s : t_s;
  const Setpoint h = first_half(s, j_, tj_s_, ta_s_, a_peak_, v_peak_);
  if (braking) {
    out.p_m = p0_ + dir_ * (dist - h.p_m);
    out.v_m_per_s = dir_ * h.v_m_per_s;
    out.a_m_per_s2 = -dir_ * h.a_m_per_s2;
    out.j_m_per_s3 = dir_ * h.j_m_per_s3;
  } else {
    out.p_m = p0_ + dir_ * h.p_m;
    out.v_m_per_s = dir_ * h.v_m_per_s;
    out.a_m_per_s2 = dir_ * h.a_m_per_s2;
    out.j_m_per_s3 = dir_ * h.j_m_per_s3;
  }
  return out;
}

}  // namespace poi_motion
