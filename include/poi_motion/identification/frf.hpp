// Frequency-response identification of a sampled-data motion system (seed
// 001, section 5.1: FRF measurements of the encoder and the point of interest,
// low-order parametric fits for the ILC models).  Offline, not real-time:
// everything here allocates.
//
// Excitation.  A periodic multisine with random phases and a flat amplitude
// spectrum on a set of DFT lines of one period of N samples (resolution
// 1 / (N h)), every line of the band or a quasi-logarithmic selection of them.
// It is applied for transient_periods + periods periods; the transient periods
// are discarded, so in the periodic steady state every excited line holds
// Y(w) = P(w) U(w) exactly, whatever the feedback loop around the plant.
//
// Estimate (per excited line, from the P kept periods).  X_p is the DFT line
// of period p; the estimate is the ratio of the period means,
//   H = mean_p Y_p / mean_p U_p,
// its relative standard deviation (Pintelon and Schoukens, first order)
//   std_rel^2 = (var Y / |Y|^2 + var U / |U|^2 - 2 Re(cov(Y, U) / (Y conj U))) / P
// with sample (co)variances over the periods, and the magnitude-squared
// coherence over the periods, |sum Y_p conj U_p|^2 / (sum |U_p|^2 sum |Y_p|^2).
//
// Sampled-data conventions (h the sample period; sample k at t = k h):
//  - the force u_k is held over [k h, (k+1) h) (zero-order hold);
//  - a position sensor samples y_k = y(k h): Y/U is exactly the ZOH
//    discretisation P(e^{jwh}) of the continuous P(s) (no alias error);
//  - the accelerometer reports the mean acceleration over the last period,
//    a_k = (v(k h) - v((k-1) h)) / h: exactly
//      A/U = ((1 - e^{-jwh}) / h)^2 sum_m P(j(w + m 2 pi / h)),
//    the sum of the continuous response over the aliases (no ZOH kernel).
//  - continuous equivalents (first order: aliases dropped):
//      P(jw) ~ (Y/U) / K(w),           K(w) = (1 - e^{-jwh}) / (jwh)   (ZOH kernel)
//      P(jw) ~ (A/U) h^2 / (1 - e^{-jwh})^2
//    and the position FRF seen by a position sampler, from the accelerometer:
//      P_d(e^{jwh}) ~ (A/U) h / (jw (1 - e^{-jwh}))   (accelerometer_to_position).
//    The dropped aliases are of relative size ~ 2 (f h)^2 for a 1/s^2 plant:
//    0.8 % at 500 Hz, 3 % at 1 kHz with h = 125 us.  fit_two_mass removes them
//    with the model (alias_passes).
//
// Parametric models.  ContinuousTf holds num(s) / den(s) in descending powers
// of s; zoh_c2d gives its exact zero-order-hold discretisation as b(z^-1) /
// a(z^-1) (the house TransferFunction, ascending powers of z^-1, a[0] = 1):
//   time is normalised by h (s' = s h, so the companion matrix is of order
//   one), (F, G) = expm([A B; 0 0]) of the controllable canonical form,
//   a(z^-1) = prod_i (1 - e^{p_i h} z^-1) from the continuous poles p_i (exact
//   integrators give exactly 1), b = a * (Markov parameters D, C G, C F G, ...)
//   truncated, which avoids the cancellation of ss2tf's poly(F - G C) - poly(F)
//   (the numerator of a mass at 8 kHz is ~1e-9 of the denominator).
//   For the default two-mass model the coefficients agree with a 50-digit
//   reference to 7e-15 (numerator, relative to its largest) and 4e-16
//   (denominator); scipy.signal.cont2discrete(method='zoh'), which uses that
//   ss2tf step, is off the exact response by up to 7e-4 near Nyquist
//   (test_flexible_trial).
//
// Two-mass model (table m_t with damping c_t to the world, POI m_p on a
// spring-damper k, c; the force on the table):
//   P^y(s) = (m_p s^2 + c s + k) / D(s),   P^z(s) = (c s + k) / D(s),
//   D(s) = s (a4 s^3 + a3 s^2 + a2 s + a1),  a4 = m_t m_p,
//   a3 = (m_t + m_p) c + c_t m_p,  a2 = (m_t + m_p) k + c_t c,  a1 = c_t k.
// fit_two_mass fits it to an encoder FRF Y/U and an accelerometer FRF A/U,
// without any knowledge of the true parameters:
//   1. Sanathanan-Koerner iterations of the joint linear problem (common
//      denominator, the numerator of P^z the lower part of that of P^y, D
//      normalised to a4 = 1, frequency scaled by the band's geometric mean),
//      weighted by the relative uncertainty of each line;
//   2. the five physical parameters read off the coefficients:
//      m_t = 1/B2, c_t = A1/B0, m_p = (A2 - c_t B1)/B0 - m_t, k = B0 m_t m_p,
//      c = B1 m_t m_p   (A_i = a_i/a4, B_i the numerator coefficients / a4);
//   3. Levenberg-Marquardt on the log-parameters, minimising the weighted
//      relative complex error of both FRFs;
//   4. alias passes: the fitted model's exact sampled responses replace the
//      first-order continuous equivalents' alias error, then 3 again.
// fit_rational is the generic alternative: one FRF, user orders, a fixed
// number of integrators, Sanathanan-Koerner iterations on the relative error.
#pragma once

#include <complex>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "poi_motion/control/pid.hpp"
#include "poi_motion/estimation/complementary_filter.hpp"

namespace poi_motion {

// ---------------------------------------------------------------------------
// Excitation

//! Periodic random-phase multisine with a flat amplitude spectrum.
struct MultisineParams {
  double sample_period_s = 125e-6;  //!< h [s], > 0 (8 kHz)
  int period_samples = 4000;        //!< N, samples per period, in [16, 1e7]; resolution 1 / (N h)
  double f_min_hz = 2.0;            //!< lowest excited line [Hz], >= 1 / (N h)
  double f_max_hz = 1000.0;         //!< highest excited line [Hz], in [f_min, 1 / (2 h))
  double lines_per_decade = 60.0;   //!< quasi-log line selection, >= 0; 0 = every grid line in the band
  double rms_n = 5.0;               //!< RMS of the excitation [N], > 0
  std::uint64_t seed = 1;           //!< random phases (std::mt19937_64)
  int transient_periods = 2;        //!< periods discarded before the estimate, in [0, 1000]
  int periods = 16;                 //!< periods kept for the estimate, in [1, 10000]

  //! Throws ConfigError "<prefix>.<field> = <value>: <rule>".
  void validate(const std::string& prefix = "multisine") const;
  //! Frequency resolution 1 / (N h) [Hz].
  double resolution_hz() const;
  //! Samples of the whole experiment: (transient_periods + periods) N.
  std::size_t total_samples() const;
};

//! A designed multisine.
struct Multisine {
  MultisineParams params;         //!< what it was designed from
  std::vector<int> bins;          //!< excited DFT lines k, increasing (f = k / (N h))
  std::vector<double> f_hz;       //!< their frequencies [Hz]
  std::vector<double> phase_rad;  //!< their phases [rad], uniform in [0, 2 pi)
  double amplitude_n = 0.0;       //!< amplitude of every line [N] (flat spectrum)
  double crest_factor = 0.0;      //!< max |period| / RMS
  std::vector<double> period;     //!< one period, N samples [N]: sum_i A cos(2 pi k_i n / N + phi_i)

  //! The whole excitation: the period repeated transient_periods + periods times [N].
  std::vector<double> signal() const;
};

//! Designs the multisine (at least one line in the band).  Throws ConfigError.
Multisine design_multisine(const MultisineParams& params);

// ---------------------------------------------------------------------------
// Nonparametric estimate

//! A frequency response function on the excited lines.
struct Frf {
  std::vector<double> f_hz;                 //!< line frequencies [Hz]
  std::vector<std::complex<double>> h;      //!< estimate, output unit per input unit
  std::vector<double> coherence;            //!< magnitude-squared coherence over the periods, [0, 1]
  std::vector<double> std_rel;              //!< standard deviation of h / |h| (noise figure)

  //! Number of lines.
  std::size_t size() const { return f_hz.size(); }
};

//! Output / input at the excited lines from records sampled at h, one value
//! per sample, at least ms.params.total_samples() long (the first
//! transient_periods periods are skipped, the next `periods` used).  Throws
//! ConfigError naming `name` on short or non-finite records.
Frf estimate_frf(const Multisine& ms, const std::vector<double>& input, const std::vector<double>& output,
                 const std::string& name = "output");

//! ZOH kernel K(w) = (1 - e^{-jwh}) / (jwh) (1 at f = 0).
std::complex<double> zoh_kernel(double f_hz, double h_s);

//! Position FRF [m/N] seen by a position sampler, from the FRF A/U
//! [(m/s^2)/N] of a mean-over-the-period accelerometer:
//! (A/U) h / (jw (1 - e^{-jwh})).  Coherence and std_rel carry over.
Frf accelerometer_to_position(const Frf& accelerometer, double h_s);

// ---------------------------------------------------------------------------
// Continuous models and their exact discretisation

//! num(s) / den(s), coefficients in descending powers of s (MATLAB / SciPy order).
struct ContinuousTf {
  std::vector<double> num;  //!< numerator, num.size() <= den.size()
  std::vector<double> den;  //!< denominator, den[0] != 0

  //! Throws ConfigError on empty, non-finite or improper coefficients.
  void validate(const std::string& prefix = "tf") const;
  //! num(jw) / den(jw) at f_hz [Hz].
  std::complex<double> response(double f_hz) const;
};

//! Exact zero-order-hold discretisation at h_s [s]: b(z^-1) / a(z^-1) with
//! a[0] = 1 and b, a of equal length (b[0] = 0 when strictly proper).  Common
//! exact factors s of num and den are cancelled first.  Throws ConfigError.
TransferFunction zoh_c2d(const ContinuousTf& g, double h_s);

//! A/U of a mean-over-the-period accelerometer on the output of the
//! strictly proper position model g (force -> position [m/N]), exact for a
//! ZOH force: (1 - z^-1) / h times the ZOH discretisation of s g(s).
TransferFunction zoh_c2d_mean_acceleration(const ContinuousTf& g, double h_s);

//! Response of b(z^-1) / a(z^-1) at f_hz for the sample period h_s.
std::complex<double> discrete_response(const TransferFunction& tf, double f_hz, double h_s);

// ---------------------------------------------------------------------------
// Two-mass model

//! Physical parameters of the two-mass model (see the file comment).
struct TwoMassParams {
  double table_mass_kg = 4.0;               //!< m_t [kg], > 0
  double table_damping_n_s_per_m = 40.0;    //!< c_t, table to world [N s/m], >= 0
  double poi_mass_kg = 0.5;                 //!< m_p [kg], > 0
  double poi_stiffness_n_per_m = 5.0e5;     //!< k [N/m], > 0
  double poi_damping_n_s_per_m = 20.0;      //!< c [N s/m], >= 0

  //! Throws ConfigError "<prefix>.<field> = <value>: <rule>".
  void validate(const std::string& prefix = "two_mass") const;
  //! Rigid-body mass m_t + m_p [kg] (the acceleration feedforward gain).
  double total_mass_kg() const { return table_mass_kg + poi_mass_kg; }
  //! First resonance sqrt(k (1/m_t + 1/m_p)) / (2 pi) [Hz].
  double resonance_hz() const;
  //! Anti-resonance of P^y, sqrt(k / m_p) / (2 pi) [Hz].
  double antiresonance_hz() const;
  //! Modal damping ratio c / (2 sqrt(k mu)), mu = m_t m_p / (m_t + m_p).
  double damping_ratio() const;
  //! P^y(s): force [N] -> table (encoder) position [m].
  ContinuousTf encoder_tf() const;
  //! P^z(s): force [N] -> point-of-interest position [m].
  ContinuousTf poi_tf() const;
};

// ---------------------------------------------------------------------------
// Fits

//! Generic rational fit N(s) / (s^q D(s)), D monic.
struct RationalFitOptions {
  int num_order = 2;      //!< order of N, in [0, 20]
  int den_order = 3;      //!< order of D (without the integrators), in [0, 20]
  int integrators = 1;    //!< q, fixed poles at s = 0, in [0, 4]
  int iterations = 30;    //!< Sanathanan-Koerner iterations, in [1, 1000]

  void validate(const std::string& prefix = "rational_fit") const;
};

//! Sanathanan-Koerner fit to h(f) minimising sum w_i |(N/(s^q D) - h_i) / h_i|^2
//! (Levy's linearisation reweighted by the previous denominator).  weight may
//! be empty (all 1).  Needs at least num_order + den_order + 1 lines.
ContinuousTf fit_rational(const std::vector<double>& f_hz, const std::vector<std::complex<double>>& h,
                          const std::vector<double>& weight, const RationalFitOptions& options);

//! Options of fit_two_mass.
struct TwoMassFitOptions {
  int sk_iterations = 30;       //!< Sanathanan-Koerner iterations, in [1, 1000]
  int lm_iterations = 200;      //!< Levenberg-Marquardt iterations per pass, in [0, 10000]
  int alias_passes = 2;         //!< model-based alias corrections, in [0, 10]
  double std_floor = 0.01;      //!< floor of std_rel in the weights 1 / (std_rel^2 + floor^2), > 0
  bool use_lm = true;           //!< refine the linear estimate (steps 3, 4)

  void validate(const std::string& prefix = "two_mass_fit") const;
};

//! Result of fit_two_mass.
struct TwoMassFit {
  TwoMassParams params;        //!< fitted physical parameters
  TwoMassParams linear_params; //!< read off the Sanathanan-Koerner coefficients (step 2)
  ContinuousTf encoder;        //!< P^y(s) of params
  ContinuousTf poi;            //!< P^z(s) of params
  TransferFunction encoder_z;  //!< ZOH discretisation of P^y at h [m/N]
  TransferFunction poi_z;      //!< ZOH discretisation of P^z at h [m/N]
  TransferFunction accelerometer_z;  //!< A/U of the fitted model (mean-acceleration sensor)
  double h_s = 0.0;            //!< sample period of the discrete models [s]
  double cost = 0.0;           //!< final weighted relative least-squares cost
  int lm_iterations = 0;       //!< Levenberg-Marquardt iterations, all passes
};

//! Fits the two-mass model to an encoder FRF (Y/U [m/N]) and an accelerometer
//! FRF (A/U [(m/s^2)/N]) measured on the same lines at sample period h_s.
//! Uses only the FRFs (no true parameter).  Throws ConfigError on mismatched
//! FRFs and std::runtime_error when no physical parameter set is found.
TwoMassFit fit_two_mass(const Frf& encoder, const Frf& accelerometer, double h_s,
                        const TwoMassFitOptions& options = TwoMassFitOptions());

//! Relative fit error over one decade of frequency.
struct DecadeError {
  double f_lo_hz = 0.0;    //!< decade [f_lo, f_hi) [Hz]
  double f_hi_hz = 0.0;
  std::size_t lines = 0;   //!< lines in it
  double rms_rel = 0.0;    //!< RMS over the lines of |model / measured - 1|
  double max_rel = 0.0;    //!< max of the same
};

//! |model / measured - 1| per decade [10^n, 10^(n+1)) Hz over the lines.
std::vector<DecadeError> fit_errors(const std::vector<double>& f_hz,
                                    const std::vector<std::complex<double>>& measured,
                                    const std::vector<std::complex<double>>& model);

// ---------------------------------------------------------------------------
// Feedback loop

//! Margins of the loop L = C P (P discrete, C = pid_controller of control/pid.hpp).
struct LoopMargins {
  double crossover_hz = 0.0;          //!< first |L| = 1 crossing [Hz] (0 if none on the grid)
  double phase_margin_deg = 0.0;      //!< smallest phase margin over all |L| = 1 crossings [deg] (inf if none)
  double gain_margin_db = 0.0;        //!< gain increase margin: smallest -20 log10 |L| > 0 where arg L = -180 deg [dB] (inf if none)
  double phase_crossover_hz = 0.0;    //!< where that gain margin is [Hz]
  double lower_gain_margin_db = 0.0;  //!< gain reduction margin: smallest 20 log10 |L| > 0 where arg L = -180 deg
                                      //!< (below the crossover, from the integrators) [dB] (inf if none)
  double lower_phase_crossover_hz = 0.0;  //!< where that one is [Hz]
  double max_sensitivity = 0.0;       //!< max |1 / (1 + L)| on the grid
  double max_sensitivity_hz = 0.0;    //!< where [Hz]
  double modulus_margin = 0.0;        //!< 1 / max_sensitivity
  double closed_loop_spectral_radius = 0.0;  //!< largest |root| of a_P a_C + b_P b_C
  bool stable = false;                //!< closed_loop_spectral_radius < 1
};

//! Margins on a logarithmic grid of `points` frequencies in [f_min, f_max]
//! (f_max < 1 / (2 h)) plus the closed-loop poles.
LoopMargins loop_margins(const TransferFunction& plant, const PidGains& gains, double h_s, double f_min_hz = 0.1,
                         double f_max_hz = 3999.0, int points = 20000);

//! Roots of the polynomial c0 + c1 x + ... + cn x^n (companion eigenvalues);
//! trailing zero coefficients are dropped.
std::vector<std::complex<double>> polynomial_roots(const std::vector<double>& ascending);

}  // namespace poi_motion
