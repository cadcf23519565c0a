// PID feedback on the fused point-of-interest estimate (seed 000, eq. 20-21).
//
//   e_k  = z_hat_k - r_k                                           (eq. 21)
//   fb_k = -( kp e_k + ki h sum_{i<=k} e_i + D_k )                  (eq. 20)
//   D_k  = tau/(tau+h) D_{k-1} + kd/(tau+h) (e_k - e_{k-1})
//
// Eq. 20 applied literally to e = z_hat - r needs negative gains; we keep the
// gains positive and return the restoring force, hence the leading minus.
// The derivative term is a backward-Euler first-order low-pass with time
// constant tau (tau = 0 gives eq. 20's plain difference).  Anti-windup: the
// integral contribution is clamped to +-integral_limit_n, and integration is
// suspended while the output is saturated in the direction the error pushes.
#pragma once

#include <string>

#include "poi_motion/transfer_function.hpp"

namespace poi_motion {

struct PidGains {
  double kp_n_per_m = 0.0;              //!< proportional gain [N/m]
  double ki_n_per_m_s = 0.0;            //!< integral gain [N/(m s)]
  double kd_n_s_per_m = 0.0;            //!< derivative gain [N s/m]
  double derivative_tau_s = 0.0;        //!< derivative low-pass time constant [s], >= 0
  double integral_limit_n = 1e9;        //!< |ki * integral| clamp [N], > 0
  double output_min_n = -1e9;           //!< lower output limit [N]
  double output_max_n = 1e9;            //!< upper output limit [N], > output_min_n

  //! Throws ConfigError naming the field (prefixed by `prefix`) on a bad value:
  //! gains finite and >= 0, tau >= 0, integral_limit_n > 0, min < max.
  void validate(const std::string& prefix = "pid") const;
  std::string to_string() const;
};

//! Exact transfer function of Pid::update (e = z_hat - r [m] -> force [N],
//! minus sign included), ignoring the limits:
//! -(kp + ki h / (1 - z^-1) + kd (1 - z^-1) / (tau + h - tau z^-1)); with
//! ki = 0 the integrator's pole is left out, not cancelled.  The one
//! definition of the PID's law as a filter (identification's loop margins and
//! learning's models use it).  Throws ConfigError on bad gains (prefix
//! "pid") or h_s <= 0.
TransferFunction pid_transfer_function(const PidGains& gains, double h_s);
//! The same controller in the seed's convention u = C (r - y): -pid_transfer_function().
TransferFunction pid_controller(const PidGains& gains, double h_s);

class Pid {
 public:
  //! Not real-time safe (validates). Throws ConfigError on bad gains or h_s <= 0.
  Pid(const PidGains& gains, double h_s);

  //! Real-time safe. Returns the feedback force [N] for error e = z_hat - r [m].
  double update(double error_m);

  //! Real-time safe. Clears integrator, derivative state and previous error.
  void reset();

  //! Not real-time safe (validates). Swaps gains; state is kept.
  void set_gains(const PidGains& gains);

  const PidGains& gains() const { return gains_; }
  double h_s() const { return h_s_; }
  double integral_term_n() const { return integral_n_; }   //!< current ki*integral [N]
  double derivative_term_n() const { return derivative_n_; } //!< current D_k [N]

 private:
  PidGains gains_;
  double h_s_;
  double integral_n_ = 0.0;    //!< ki * h * sum e [N]
  double derivative_n_ = 0.0;  //!< filtered derivative term D_k [N]
  double prev_error_m_ = 0.0;
  bool has_prev_ = false;
};

}  // namespace poi_motion
