// Discrete-time SISO transfer-function algebra and lifted (finite-time)
// operators for the learning part of seed 001.
//
// A transfer function is poi_motion::TransferFunction {b, a} from
// estimation/complementary_filter.hpp: G(z) = b(z^-1) / a(z^-1), both
// polynomials in increasing powers of z^-1, a[0] != 0.  A Polynomial is the
// same kind of coefficient vector on its own.
//
// Lifted operators.  On a trial of N samples a causal G acts as the N x N
// lower-triangular Toeplitz matrix of its impulse response g[0..N-1]:
//   (G x)[k] = sum_{m=0}^{k} g[m] x[k - m]      (zero initial state)
// apply_tf() evaluates it by the recursion of the difference equation (direct
// form I in long double, see LtiFilter), O(N * order), never forming the matrix.  Its
// transpose, the adjoint with respect to <x, y> = sum_k x[k] y[k], is the
// upper-triangular Toeplitz matrix of the same g:
//   (G^T y)[m] = sum_{k=m}^{N-1} g[k - m] y[k]
// which is the same recursion run backwards in time: reverse y, filter,
// reverse (apply_tf_transpose(), also O(N * order)).  <G x, y> = <x, G^T y> holds
// to rounding for every x, y.
//
// Lower-triangular Toeplitz matrices are polynomials in the nilpotent shift
// matrix, so any two of them (and their inverses) commute exactly: G B^-1 A x
// = A B^-1 G x holds for the finite-time operators too, not only for
// transfer functions.  Upper-triangular ones (G^T) do not commute with
// lower-triangular ones; rbf_ilc.hpp relies on both facts.
//
// Time advance.  time_advance(x, n)[k] = x[k + n] for k + n < N and 0 after: the
// non-causal z^n truncated to the trial (the upper shift matrix, an FIR with
// the single tap z^n); time_advance_transpose() is its adjoint, a delay by n with
// zero fill at the start.
//
// PID.  pid_transfer_function() is the exact transfer function of
// Pid::update in control/pid.hpp, error e = z_hat - r [m] -> force [N],
// with its leading minus sign:
//   C_pid(z) = -( kp + ki h / (1 - z^-1) + (kd / (tau + h)) (1 - z^-1) / (1 - a z^-1) ),
//   a = tau / (tau + h),
// over the common denominator (1 - z^-1)(1 - a z^-1) (just (1 - a z^-1) when
// ki = 0).  It equals the impulse response of Pid::update while the output
// and integral limits are inactive and after one update(0.0): the first
// update after construction or reset() skips the derivative kick (D_0 = 0),
// which no LTI system does.  The seed's loop (u = C (r - y) + f) uses
// C = -C_pid: pid_controller().
//
// Real-time safety: everything here allocates except LtiFilter::step(),
// filter(), filter_transpose() and reset(); use the rest offline (between trials).
#pragma once

#include <complex>
#include <cstddef>
#include <string>
#include <vector>

#include "poi_motion/control/pid.hpp"
#include "poi_motion/estimation/complementary_filter.hpp"

namespace poi_motion {

//! Polynomial in z^-1, coefficients in increasing powers: p[0] + p[1] z^-1 + ...
using Polynomial = std::vector<double>;

// --- polynomials -------------------------------------------------------------

//! p q (convolution of the coefficient vectors).  An empty factor gives {}.
Polynomial poly_multiply(const Polynomial& p, const Polynomial& q);
//! p + q (the shorter one zero-padded).
Polynomial poly_add(const Polynomial& p, const Polynomial& q);
//! s p.
Polynomial poly_scale(const Polynomial& p, double s);
//! p^n for n >= 0 (p^0 = {1}).  Throws ConfigError for n < 0.
Polynomial poly_power(const Polynomial& p, int n);
//! p without its trailing zero coefficients ({} stays {}, {0, 0} becomes {}).
Polynomial poly_trim(const Polynomial& p);
//! True when every coefficient is exactly 0 (or p is empty).
bool poly_is_zero(const Polynomial& p);
//! (1 - z^-1)^n: the n-th backward difference (times h^n, the seed's basis).
Polynomial backward_difference(int n);

//! Roots in z of p(z^-1) = p0 + p1 z^-1 + ... + pn z^-n, i.e. of
//! p0 z^n + p1 z^(n-1) + ... + pn, by the eigenvalues of the companion matrix
//! (Eigen).  Leading zeros (p0 = 0) are roots at infinity and are dropped;
//! trailing zeros give roots at z = 0.  {} for a constant or zero p.
std::vector<std::complex<double>> poly_roots(const Polynomial& p);
//! Largest |root| of p as a denominator in z^-1: +infinity when p is zero,
//! when p[0] = 0 (a root at infinity: 1/p is not causal) or when a
//! coefficient is not finite; 0 for a nonzero constant.
double max_root_modulus(const Polynomial& p);
//! 1/den is a causal, asymptotically stable filter: den[0] != 0 and every
//! root strictly inside the circle of radius max_modulus (default the unit
//! circle).
bool is_stable(const Polynomial& den, double max_modulus = 1.0);

// --- transfer functions ------------------------------------------------------

//! The same G with a[0] = 1.  Throws ConfigError (fields "<name>.a[0]",
//! "<name>.b[i]", ...) when a or b is empty, a[0] = 0 or a coefficient is not finite.
TransferFunction tf_normalized(const TransferFunction& g, const std::string& name = "tf");
//! Validates g as tf_normalized() does, without changing it.
void validate_transfer_function(const TransferFunction& g, const std::string& name = "tf");
//! The constant gain k.
TransferFunction tf_gain(double k);
//! The pure delay z^-n (n >= 0).
TransferFunction tf_delay(std::size_t n);
//! k G.
TransferFunction tf_scale(const TransferFunction& g, double k);
//! g2 g1 (series connection; SISO, so the order does not matter).
TransferFunction series(const TransferFunction& g1, const TransferFunction& g2);
//! g1 + g2 (parallel connection) over the common denominator a1 a2.
TransferFunction parallel(const TransferFunction& g1, const TransferFunction& g2);
//! Negative feedback g / (1 + g h) = (bg ah) / (ag ah + bg bh).
TransferFunction feedback(const TransferFunction& g, const TransferFunction& h);
//! Sensitivity S = 1 / (1 + P C) = (ap ac) / (ap ac + bp bc), C in the seed's
//! convention u = C (r - y).
TransferFunction sensitivity(const TransferFunction& p, const TransferFunction& c);
//! Process sensitivity S P = (bp ac) / (ap ac + bp bc) as one rational TF
//! (no pole-zero cancellation needed, so integrators in P stay exact).
TransferFunction process_sensitivity(const TransferFunction& p, const TransferFunction& c);
//! Inferential process sensitivity S P^z with S = 1 / (1 + P^y C): the model G
//! of the point-of-interest ILC (seed eq. 6, 9).  When py.a == pz.a (the same
//! modes, as in a modal model) it is (bz ac) / (ay ac + by bc); otherwise
//! (ay ac bz) / ((ay ac + by bc) az).
TransferFunction inferential_process_sensitivity(const TransferFunction& py, const TransferFunction& pz,
                                                 const TransferFunction& c);
//! g[0..n-1]: the response to a unit impulse at k = 0 (first column of the lifted G).
std::vector<double> impulse_response(const TransferFunction& g, std::size_t n);
//! G(e^{j 2 pi f h}) with h = 1 / fs_hz (same as tf_response()).
std::complex<double> frequency_response(const TransferFunction& g, double f_hz, double fs_hz);

// --- lifted operators --------------------------------------------------------

//! G x: causal filtering from zero initial state.  O(N * order).
std::vector<double> apply_tf(const TransferFunction& g, const std::vector<double>& x);
//! G^T y: the adjoint (reverse, filter, reverse).  O(N * order).
std::vector<double> apply_tf_transpose(const TransferFunction& g, const std::vector<double>& y);
//! x advanced by n samples: x[k + n], zero beyond the end.
std::vector<double> time_advance(const std::vector<double>& x, std::size_t n);
//! The adjoint of time_advance(): y delayed by n samples, zero for k < n.
std::vector<double> time_advance_transpose(const std::vector<double>& y, std::size_t n);

//! A preallocated causal filter of one TransferFunction: direct form I,
//!   y[k] = sum_m b[m] x[k-m] - sum_{m>=1} a[m] y[k-m]   (a[0] normalised to 1),
//! with the input and output history and the sums in long double (the x87
//! 80-bit format on x86-64).  Why: loop models sampled at 8 kHz have poles
//! clustered near z = 1 (integrators, a 30 Hz bandwidth, lightly damped
//! modes), and a direct-form recursion in double loses ~1e-8 relative on
//! them (S P of the test's two-mass loop: direct form II transposed 1.4e-8,
//! direct form I 6e-9); in long double direct form I keeps ~1e-12, so G and
//! its adjoint G^T stay transposes of each other to ~1e-12, which CG and the
//! normal equations of the ILC need.  (On targets where long double is
//! double, the accuracy is that of double.)
//! Outputs with |y| < kFlushBelow = 1e-150 are flushed to zero: a decaying
//! response (a hold phase) would otherwise reach the denormal range, where
//! arithmetic is ~100x slower (and so would the product of two such signals
//! in an inner product, hence 1e-150 and not 1e-300); 1e-150 is far below any
//! signal in SI units (the error of 5 nm noise is 5e-9 m).
//! Construction validates and allocates; step(), filter(), filter_transpose()
//! and reset() are real-time safe (no allocation, no lock, no exception).
class LtiFilter {
 public:
  static constexpr double kFlushBelow = 1e-150;

  LtiFilter() : LtiFilter(tf_gain(1.0)) {}
  //! Throws ConfigError (prefix "tf") on an invalid g.
  explicit LtiFilter(const TransferFunction& g);

  //! One sample in, one out.
  double step(double x) {
    if (pos_ == cap_) compact();
    long double* xh = xh_.data() + pos_;
    long double* yh = yh_.data() + pos_;
    const long double xl = x;
    *xh = xl;
    long double acc = b_[0] * xl;
    for (std::size_t m = 1; m <= n_; ++m) acc += b_[m] * xh[-static_cast<std::ptrdiff_t>(m)];
    for (std::size_t m = n_; m >= 2; --m) acc -= a_[m] * yh[-static_cast<std::ptrdiff_t>(m)];
    if (n_ >= 1) acc -= a_[1] * yh[-1];
    if (acc < kFlushBelow && acc > -kFlushBelow) acc = 0.0L;
    *yh = acc;
    ++pos_;
    return static_cast<double>(acc);
  }
  //! out[k] = (G in)[k] continuing from the current state; in == out allowed.
  void filter(const double* in, double* out, std::size_t n);
  //! out = G^T in on a block of n samples from zero state (the state is reset
  //! before and after); in == out allowed.
  void filter_transpose(const double* in, double* out, std::size_t n);
  //! Zero state.
  void reset();
  //! Order n = max(len a, len b) - 1 (samples of history kept).
  std::size_t order() const { return n_; }

 private:
  void compact();  //!< move the last n_ history samples to the front

  static constexpr std::size_t kChunk = 1024;
  std::vector<long double> b_;   //!< numerator / a0, padded to n + 1
  std::vector<long double> a_;   //!< denominator / a0, padded to n + 1
  std::vector<long double> xh_;  //!< input history, n_ + kChunk
  std::vector<long double> yh_;  //!< output history, n_ + kChunk
  std::size_t n_ = 0;
  std::size_t pos_ = 0;          //!< next write position, in [n_, cap_]
  std::size_t cap_ = 0;
};


}  // namespace poi_motion
