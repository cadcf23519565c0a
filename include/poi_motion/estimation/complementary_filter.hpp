// Zero-phase complementary filter for the point of interest (seed 001,
// section 3.1 and Appendix B), with the digital Butterworth design and the
// zero-phase filtering it needs.  Offline (whole-trial signals), not
// real-time: everything here allocates.
//
// Butterworth design, exactly as scipy.signal.butter(n, f_c, btype, fs=fs):
//   analog prototype poles  p_m = -exp(j pi m / (2 n)),  m = -n+1, -n+3, ..., n-1
//   prewarping              W = 4 tan(pi f_c / fs)     (bilinear with fs' = 2)
//   low-pass                s -> s / W:  p = W p_m, k = W^n, n zeros at infinity
//   high-pass               s -> W / s:  p = W / p_m, n zeros at s = 0
//   bilinear transform      z = (4 + s) / (4 - s), zeros at infinity -> z = -1
//   second-order sections   SciPy's zpk2sos(pairing='nearest') step by step
//                           (worst pole last, nearest zero, gain in section 0).
//
// Filtering (SciPy's conventions):
//   sosfilt      direct form II transposed per section, zero initial state;
//   sosfiltfilt  odd extension by padlen = 3 (2 S + 1 - min(#b2==0, #a2==0))
//                samples at both ends (S sections), forward pass from
//                sosfilt_zi * x_ext[0], backward pass from sosfilt_zi * y[last],
//                padding cut off: frequency response |H(e^{jw})|^2, zero phase;
//   filtfilt     the same for one (b, a) with padlen = 3 max(len a, len b) and
//                lfilter_zi.
//
// Complementary pair.  L is the Butterworth low-pass of order n at the
// cross-over f_c, H the Butterworth high-pass of the same order and f_c.  L + H
// is not 1, but with w' = tan(w h / 2) / tan(pi f_c h) (the prewarped
// frequency) the digital pair is power complementary (seed eq. B.1, B.2):
//   |L(e^{jw})|^2 = 1 / (1 + w'^{2n}),  |H(e^{jw})|^2 = 1 / (1 + w'^{-2n}),
//   |L|^2 + |H|^2 = 1  at every frequency,
// so zero-phase filtering with L and with H gives a pair that sums to one.  We
// apply it as
//   LP_zp(x) = sosfiltfilt(L, x)          response |L|^2,      zero phase
//   HP_zp(x) = x - LP_zp(x)               response 1 - |L|^2 = |H|^2, zero phase
// which is the seed's pair in the frequency domain and, unlike
// sosfiltfilt(H, x), sums to x exactly in the time domain too (the two differ
// only by edge transients of the padding).
//
// Point of interest (seed eq. 3, 4):
//   a_f   = NLP_zp(a)                        extra zero-phase Butterworth
//                                            low-pass against accelerometer
//                                            noise (order 0 disables it)
//   z_acc = G_int^2 a_f                      trapezoidal rule, zero initial
//                                            position and velocity
//   z_acc += drift correction                (DriftRemoval, below)
//   z_hat = LP_zp(y) + HP_zp(z_acc)  =  z_acc + LP_zp(y - z_acc)
// Drift correction.  An accelerometer bias b makes z_acc drift as b t^2 / 2;
// unknown initial velocity and position add a ramp and a step.  HP_zp removes
// such a polynomial in the interior (|H|^2 has a zero of order 2n at DC) and a
// constant everywhere, but not a slope or curvature near the ends: the odd
// padding is short (3 (2 S + 1) samples) compared with the memory of L, and the
// forward pass lags a ramp.  So the drift must be small *and flat* at both ends.
//  - kRemoveMean (default): subtract from a_f its trapezoidal mean
//    (1/T) int a_f dt, T = (N - 1) h, so the integrated velocity ends at exactly
//    0, then subtract the mean of z_acc.  Exact for a constant bias when the
//    trial starts and ends at rest (v(0) = v(T) = 0, the ILC trial of the
//    seed); what remains is the double-integrated noise, flat at both ends.
//  - kFitToEncoder: add to z_acc the least-squares quadratic c0 + c1 t + c2 t^2
//    fit of y - z_acc (no rest assumption; what the fit takes from z_acc's own
//    low frequencies is restored by LP_zp(y - z_acc)).  Its residual keeps a
//    slope at the ends, so it is worse there (see the test's figures).
//  - kNone: the raw double integral, zero initial position and velocity.
//
// Inputs must be finite: a NaN or infinity is refused with ConfigError naming
// the signal and the sample index.  Signals must be longer than the padding
// (as in SciPy).
#pragma once

#include <array>
#include <complex>
#include <cstddef>
#include <string>
#include <vector>

#include "poi_motion/transfer_function.hpp"

namespace poi_motion {

enum class FilterBand { kLowPass, kHighPass };

//! One second-order section [b0 b1 b2 a0 a1 a2] with a0 = 1 (SciPy's sos row).
using SosSection = std::array<double, 6>;
//! Cascade of second-order sections, applied first to last.
using Sos = std::vector<SosSection>;


//! Zeros, poles and gain (digital, z-plane).
struct Zpk {
  std::vector<std::complex<double>> z;  //!< zeros
  std::vector<std::complex<double>> p;  //!< poles
  double k = 1.0;                       //!< gain
};

//! Butterworth of order in [1, 10], cut-off cutoff_hz in (0, fs_hz / 2) [Hz],
//! sample rate fs_hz > 0 [Hz]: scipy.signal.butter(..., output='zpk').
//! Throws ConfigError (field names prefixed by prefix).
Zpk butter_zpk(int order, double cutoff_hz, double fs_hz, FilterBand band,
               const std::string& prefix = "butter");
//! scipy.signal.butter(..., output='sos').
Sos butter_sos(int order, double cutoff_hz, double fs_hz, FilterBand band,
               const std::string& prefix = "butter");
//! scipy.signal.butter(..., output='ba').
TransferFunction butter_ba(int order, double cutoff_hz, double fs_hz, FilterBand band,
                           const std::string& prefix = "butter");

//! scipy.signal.zpk2sos(z, p, k) with the default pairing='nearest'.  Complex
//! zeros and poles must come in conjugate pairs.
Sos zpk_to_sos(const Zpk& zpk);
//! scipy.signal.zpk2tf(z, p, k) (real coefficients).
TransferFunction zpk_to_tf(const Zpk& zpk);

//! Frequency response of the cascade at f_hz [Hz] for sample rate fs_hz [Hz].
std::complex<double> sos_response(const Sos& sos, double f_hz, double fs_hz);
//! Frequency response of b / a at f_hz [Hz] for sample rate fs_hz [Hz].
std::complex<double> tf_response(const TransferFunction& tf, double f_hz, double fs_hz);

//! scipy.signal.sosfilt(sos, x): zero initial state.  O(N S).
std::vector<double> sosfilt(const Sos& sos, const std::vector<double>& x);
//! sosfilt from initial state zi (one [z0, z1] per section); zi is updated to
//! the final state.
std::vector<double> sosfilt(const Sos& sos, const std::vector<double>& x,
                            std::vector<std::array<double, 2>>& zi);
//! scipy.signal.sosfilt_zi(sos): the state of the unit step's steady state.
std::vector<std::array<double, 2>> sosfilt_zi(const Sos& sos);
//! Default padding of scipy.signal.sosfiltfilt: 3 (2 S + 1 - min(#b2==0, #a2==0)).
std::size_t sosfiltfilt_padlen(const Sos& sos);
//! scipy.signal.sosfiltfilt(sos, x) with padtype='odd' and the default padlen.
//! Needs x.size() > sosfiltfilt_padlen(sos).  O(N S).
std::vector<double> sosfiltfilt(const Sos& sos, const std::vector<double>& x,
                                const std::string& name = "x");

//! scipy.signal.lfilter(b, a, x) with zero initial state.  O(N len).
std::vector<double> lfilter(const TransferFunction& tf, const std::vector<double>& x);
//! lfilter from initial state zi (size max(len a, len b) - 1), updated to the final state.
std::vector<double> lfilter(const TransferFunction& tf, const std::vector<double>& x,
                            std::vector<double>& zi);
//! scipy.signal.lfilter_zi(b, a).
std::vector<double> lfilter_zi(const TransferFunction& tf);
//! Default padding of scipy.signal.filtfilt: 3 max(len a, len b).
std::size_t filtfilt_padlen(const TransferFunction& tf);
//! scipy.signal.filtfilt(b, a, x) with its defaults (padtype='odd', method='pad').
std::vector<double> filtfilt(const TransferFunction& tf, const std::vector<double>& x,
                             const std::string& name = "x");

//! How the double integral of the accelerometer is freed from its drift.
enum class DriftRemoval {
  kNone,           //!< raw trapezoidal double integral from zero initial conditions
  kRemoveMean,     //!< trapezoidal mean of the filtered acceleration removed (v(T) = 0), then mean of z_acc
  kFitToEncoder,   //!< least-squares quadratic of (encoder - z_acc) added to z_acc
};

struct ComplementaryFilterParams {
  double sample_period_s = 1.25e-4;  //!< sample period h [s], > 0 (8 kHz)
  int order = 3;                     //!< Butterworth order n of L and H, in [1, 10]
  double crossover_hz = 20.0;        //!< cross-over f_c [Hz], in (0, 1 / (2 h))
  int noise_order = 2;               //!< order of the accelerometer noise low-pass, [0, 10]; 0 = off
  double noise_cutoff_hz = 1000.0;   //!< its cut-off [Hz], in (f_c, 1 / (2 h)) when noise_order > 0
  DriftRemoval drift_removal = DriftRemoval::kRemoveMean;  //!< drift handling of z_acc

  //! Throws ConfigError "<prefix>.<field> = <value>: <rule>".
  void validate(const std::string& prefix = "complementary_filter") const;
};

//! The parts of one point-of-interest estimate, all of length N [m].
struct PoiEstimate {
  std::vector<double> z_hat_m;      //!< LP_zp(encoder) + HP_zp(z_acc)
  std::vector<double> low_part_m;   //!< LP_zp(encoder)
  std::vector<double> high_part_m;  //!< HP_zp(z_acc)
  std::vector<double> z_acc_m;      //!< drift-corrected double integral of the accelerometer
};

//! The zero-phase complementary pair and the point-of-interest estimator.
class ComplementaryFilter {
 public:
  //! Validates params (ConfigError) and designs L and the noise low-pass.
  explicit ComplementaryFilter(const ComplementaryFilterParams& params);

  const ComplementaryFilterParams& params() const { return params_; }
  //! Second-order sections of L (Butterworth low-pass, order n, f_c).
  const Sos& low_pass_sos() const { return low_sos_; }
  //! Second-order sections of the Butterworth high-pass of order n at f_c
  //! (only for comparison: HP_zp is applied as x - LP_zp(x)).
  const Sos& high_pass_sos() const { return high_sos_; }
  //! Second-order sections of the accelerometer noise low-pass (empty when off).
  const Sos& noise_sos() const { return noise_sos_; }

  //! Zero-phase responses at f_hz [Hz]: |L|^2 and 1 - |L|^2 (real, sum 1).
  double low_pass_gain(double f_hz) const;
  double high_pass_gain(double f_hz) const;

  //! Shortest signal accepted [samples]: one more than the largest padding.
  std::size_t min_samples() const;

  //! LP_zp(x) = sosfiltfilt(L, x).  x finite, x.size() >= min_samples().
  std::vector<double> low_pass(const std::vector<double>& x, const std::string& name = "x") const;
  //! HP_zp(x) = x - LP_zp(x).
  std::vector<double> high_pass(const std::vector<double>& x, const std::string& name = "x") const;
  //! NLP_zp(a) (a copy of a when noise_order = 0).
  std::vector<double> noise_low_pass(const std::vector<double>& a,
                                     const std::string& name = "a") const;
  //! Trapezoidal double integral [m] of a [m/s^2] from zero position and velocity.
  std::vector<double> double_integrate(const std::vector<double>& a_m_per_s2) const;

  //! Point-of-interest estimate from the encoder y [m] and the accelerometer
  //! at the point of interest a [m/s^2], sampled together at h.  Throws
  //! ConfigError on a non-finite sample, unequal lengths or too short signals.
  PoiEstimate estimate(const std::vector<double>& encoder_m,
                       const std::vector<double>& accelerometer_m_per_s2) const;

 private:
  ComplementaryFilterParams params_;
  Sos low_sos_;
  Sos high_sos_;
  Sos noise_sos_;
};

//! Throws ConfigError "<name>[i] = <value>: must be a finite number" for the
//! first non-finite sample.
void require_finite_signal(const std::string& name, const std::vector<double>& x);

}  // namespace poi_motion
