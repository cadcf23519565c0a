// PID on e = z_hat - r with filtered derivative and conditional-integration
// anti-windup (see pid.hpp).
//
// One update, with I = integral_n_, D = derivative_n_ and limits [lo, hi]:
//   D_k   = 0 on the first update after construction/reset (no derivative
//           kick), else tau/(tau+h) D_{k-1} + kd/(tau+h) (e_k - e_{k-1})
//   u_0   = -(kp e_k + I_{k-1} + D_k)        output before this step's integration
//   hold  = (u_0 > hi && e_k < 0) || (u_0 < lo && e_k > 0)
//           (the increment ki h e_k changes the output by -ki h e_k, so e < 0
//           pushes it up, e > 0 down: hold while it would push deeper into
//           saturation)
//   I_k   = clamp(hold ? I_{k-1} : I_{k-1} + ki h e_k, -integral_limit, +integral_limit)
//   u_k   = clamp(-(kp e_k + I_k + D_k), lo, hi)
#include "poi_motion/control/pid.hpp"

#include <algorithm>
#include <cmath>

#include "poi_motion/validation.hpp"

namespace poi_motion {

void PidGains::validate(const std::string& prefix) const {
  require_non_negative(prefix + ".kp_n_per_m", kp_n_per_m);
  require_non_negative(prefix + ".ki_n_per_m_s", ki_n_per_m_s);
  require_non_negative(prefix + ".kd_n_s_per_m", kd_n_s_per_m);
  require_non_negative(prefix + ".derivative_tau_s", derivative_tau_s);
  require_positive(prefix + ".integral_limit_n", integral_limit_n);
  require_finite(prefix + ".output_min_n", output_min_n);
  require_finite(prefix + ".output_max_n", output_max_n);
  require(output_min_n < output_max_n, prefix + ".output_max_n", output_max_n,
          "must be > " + prefix + ".output_min_n = " + format_value(output_min_n));
}

std::string PidGains::to_string() const {
  return "kp_n_per_m=" + format_value(kp_n_per_m) +
         " ki_n_per_m_s=" + format_value(ki_n_per_m_s) +
         " kd_n_s_per_m=" + format_value(kd_n_s_per_m) +
         " derivative_tau_s=" + format_value(derivative_tau_s) +
         " integral_limit_n=" + format_value(integral_limit_n) +
         " output_min_n=" + format_value(output_min_n) +
         " output_max_n=" + format_value(output_max_n);
}

Pid::Pid(const PidGains& gains, double h_s) : gains_(gains), h_s_(h_s) {
  gains_.validate("pid");
  require_positive("pid.h_s", h_s_);
}

double Pid::update(double error_m) {
  const PidGains& g = gains_;
  const double h = h_s_;

  if (has_prev_) {
    const double denom = g.derivative_tau_s + h;
    derivative_n_ = (g.derivative_tau_s / denom) * derivative_n_ +
                    (g.kd_n_s_per_m / denom) * (error_m - prev_error_m_);
  } else {
    derivative_n_ = 0.0;
  }
  prev_error_m_ = error_m;
  has_prev_ = true;

  const double p_n = g.kp_n_per_m * error_m;
  const double u_before = -(p_n + integral_n_ + derivative_n_);
  const bool hold = (u_before > g.output_max_n && error_m < 0.0) ||
                    (u_before < g.output_min_n && error_m > 0.0);
  const double integral = hold ? integral_n_ : integral_n_ + g.ki_n_per_m_s * h * error_m;
  integral_n_ = std::clamp(integral, -g.integral_limit_n, g.integral_limit_n);

  const double u = -(p_n + integral_n_ + derivative_n_);
  return std::clamp(u, g.output_min_n, g.output_max_n);
}

void Pid::reset() {
  integral_n_ = 0.0;
  derivative_n_ = 0.0;
  prev_error_m_ = 0.0;
  has_prev_ = false;
}

void Pid::set_gains(const PidGains& gains) {
  gains.validate("pid");
  gains_ = gains;
}

namespace {
// Coefficient lists in increasing powers of z^-1.
using Poly = std::vector<double>;
Poly poly_multiply(const Poly& p, const Poly& q) {
  Poly r(p.size() + q.size() - 1, 0.0);
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::size_t j = 0; j < q.size(); ++j) r[i + j] += p[i] * q[j];
  return r;
}
Poly poly_add(const Poly& p, const Poly& q) {
  Poly r(std::max(p.size(), q.size()), 0.0);
  for (std::size_t i = 0; i < p.size(); ++i) r[i] += p[i];
  for (std::size_t i = 0; i < q.size(); ++i) r[i] += q[i];
  return r;
}
Poly poly_scale(const Poly& p, double s) {
  Poly r(p);
  for (double& v : r) v *= s;
  return r;
}
}  // namespace


TransferFunction pid_transfer_function(const PidGains& gains, double h_s) {
  gains.validate("pid");
  require_positive("pid.h_s", h_s);
  const double tau = gains.derivative_tau_s;
  const double a = tau / (tau + h_s);
  const double bd = gains.kd_n_s_per_m / (tau + h_s);
  const Poly one_minus_az{1.0, -a};
  const Poly diff{1.0, -1.0};
  if (gains.ki_n_per_m_s == 0.0) {
    // -(kp (1 - a z^-1) + bd (1 - z^-1)) / (1 - a z^-1)
    const Poly num = poly_add(poly_scale(one_minus_az, gains.kp_n_per_m), poly_scale(diff, bd));
    return TransferFunction{poly_scale(num, -1.0), one_minus_az};
  }
  const Poly den = poly_multiply(diff, one_minus_az);
  Poly num = poly_scale(den, gains.kp_n_per_m);
  num = poly_add(num, poly_scale(one_minus_az, gains.ki_n_per_m_s * h_s));
  num = poly_add(num, poly_scale(poly_multiply(diff, diff), bd));
  return TransferFunction{poly_scale(num, -1.0), den};
}

TransferFunction pid_controller(const PidGains& gains, double h_s) {
  TransferFunction c = pid_transfer_function(gains, h_s);
  for (double& v : c.b) v = -v;
  return c;
}

}  // namespace poi_motion
