// Rational-basis-function ILC for the point of interest (seed 001, section
// 3.2, Definition 3.1, eq. 9-19, Algorithm 1, Appendix A).  Offline, between
// trials: nothing here is real-time safe (it allocates and may throw).
//
// ---------------------------------------------------------------------------
// Feedforward (eq. 19 with Definition 3.1 and a time advance of n_a samples)
//
//   x = T r'',  v = T r'        T = advance by n_a samples, zero fill (lti.hpp)
//   f(p) = Kv v + Ka x + A(theta) B(theta)^-1 x                              (19)
//   A(theta) = xi_0^A + sum_{i=1}^{n_theta} theta_i xi_i^A                    (13a)
//   B(theta) = xi_0^B + sum_{i=1}^{n_theta} theta_i xi_i^B                    (13b)
//
// xi_i^A, xi_i^B are polynomials in z^-1 (coefficient vectors), xi_0^B monic
// (xi_0^B[0] = 1).  r' [m/s] and r'' [m/s^2] are the reference's own
// (continuous-time) derivatives sampled, as in section 4.3; f [N].  The
// advance is applied to the reference derivatives before filtering, so the
// whole feedforward is a causal function of the advanced signals and the
// lifted model below needs no extra operator.  The parameters are
// p = theta (n_theta) or p = (theta, Kv, Ka) when learn_kv_ka is set (Kv, Ka
// are then polynomial-basis parameters with regressors v and x; with
// n_theta = 0 this is the polynomial-basis ILC of Remark 3 / section 5.4).
// Units: Kv [N s/m], Ka [N s^2/m = kg]; theta_i in whatever makes A B^-1 r''
// a force (with the seed's bases: A-parameters in kg, B-parameters none).
//
// ---------------------------------------------------------------------------
// Cost (eq. 9, 15)
//
// G = S^ P^z [m/N] is the model from feedforward to the error that is
// minimised, a stable TransferFunction built by the caller (lti.hpp
// inferential_process_sensitivity()).  e_j [m] is the measured error of
// trial j in the seed's sign, e = r - z (the house PID uses z_hat - r:
// negate), whichever error the caller chooses (encoder, fused POI estimate,
// true POI in simulation), and f_j [N] the feedforward actually applied in
// trial j.  With the same reference in trial j+1 (eq. 9):
//
//   e~(p) = e_j - G (f(p) - f_j)
//   J(p)  = w_e ||e~(p)||^2 + w_f ||f(p)||^2 + w_df ||f(p) - f_j||^2            (15)
//
// (eq. 15 prints f_{j+1}(theta_j) in the last term; it is f_{j+1}(theta_{j+1}).)
// W_e, W_f, W_Delta_f are scalar multiples of the identity: w_e I [1/m^2],
// w_f I and w_df I [1/N^2] (J is then dimensionless); no frequency weights.
// With M = w_e G^T G + w I, w = w_f + w_df, and c = w_e G^T (e_j + G f_j) + w_df f_j:
//
//   J(p) = f^T M f - 2 c^T f + const = ||f(p) - f*||_M^2 + const,   f* = M^-1 c,
//
// f* being the norm-optimal ILC update (norm_optimal_ilc.hpp): RBF ILC fits
// its rational feedforward to the norm-optimal feedforward in the M-norm.
// Gradient (17):  dJ/dp = 2 Jac^T (M f(p) - c), with Jac = df/dp (A.4):
//
//   df/dtheta_i = B^-1 xi_i^A x - A B^-2 xi_i^B x = B^-1 (xi_i^A x - xi_i^B y),
//                 y = A B^-1 x;      df/dKv = v,   df/dKa = x.
//
// ---------------------------------------------------------------------------
// Inner iteration (Algorithm 1, lines 8-13).  p° = p^<k-1>, B° = B(theta°),
// Jac° = Jac(p°), f° = f(p°); p^<0> = p_j; after k_max steps p_{j+1} = p^<k_max>.
//
// (a) kAppendixA (default; the seed's Appendix A, A.1-A.4).  The seed makes
// the gradient's bracket M f - c affine in theta by multiplying it with
// B(theta), and puts the B^-1 back, frozen at theta°, in the instrument
// zeta = Jac°^T B°^-1 (A.3).  With d(kappa) = c - M (Kv v + Ka x), the part of
// c the rational term has to supply, d° = d(kappa°), this reads
//
//   Jac°^T h°(p) = 0,
//   h°(p) = M B°^-1 A(theta) x - B°^-1 B(theta) d° + M ((Kv - Kv°) v + (Ka - Ka°) x).
//
// h°(p°) = M f° - c, so every fixed point solves the exact gradient
// equation (17).  h° is affine in p, h°(p) = Gamma p - gamma:
//
//   U_i = B°^-1 xi_i^A x,   V_i = B°^-1 xi_i^B d°                  (i = 0..n_theta)
//   Gamma[:, theta_i] = M U_i - V_i          Gamma[:, Kv] = M v,  Gamma[:, Ka] = M x
//   gamma = V_0 - M U_0 (+ M (Kv° v + Ka° x) when learn_kv_ka)
//
// and p^<k> solves the n_p x n_p (unsymmetric) normal equations
//
//   (Jac°^T Gamma) p = Jac°^T gamma.                                        (N1)
//
// This is (18), theta = L e_j + Q f_j - R r_j, and (A.1) with (zeta Gamma)^-1
// zeta [...] written out: with Kv, Ka fixed, using c = G^T W_e e_j +
// (G^T W_e G + W_Df) f_j, the seed's (A.1)-(A.3) are
//
//   seed: Jac^T B°^-1 [M Psi^A_x - Psi^B_c] theta = Jac^T B°^-1 [xi_0^B c - M xi_0^A x]
//   here: Jac^T [M B°^-1 Psi^A_x - B°^-1 Psi^B_d] theta = Jac^T [B°^-1 xi_0^B d - M B°^-1 xi_0^A x]
//
// (Psi^B_c = G^T W_e Psi^B_e + (G^T W_e G + W_Df) Psi^B_f if transfer functions
// commute).  For transfer functions on infinite time the two are the same;
// for the N x N lifted operators B^-1 (lower triangular) does not commute with
// M (which holds the upper-triangular G^T), and only the placement here has
// fixed points that are exact stationary points of (15) on the finite
// trial.  As printed, (A.2)'s third term has a misplaced parenthesis; it is
//
//   Gamma = (G^T W_e G + W_f + W_Df) Psi^A_r - G^T W_e Psi^B_e - (G^T W_e G + W_Df) Psi^B_f
//
// whose last regressor is Psi^B of f_j, not of r_j (it is the theta-part of
// B(theta) f_j that A.1b's xi_0^B f_j completes).  With eq. 19, r_j in (A.1c)
// and Psi^A is r''_j, and W_f penalises the whole f (eq. 15), rigid part included.
//
// (b) kGaussNewton.  f(p) ~ f° + Jac° (p - p°) in (15):
//
//   (Jac°^T M Jac°) Delta = Jac°^T (c - M f°),     p^<k> = p° + Delta.       (N2)
//
// The same fixed points; symmetric positive semi-definite; Delta is a descent
// direction of J.  Both (a) and (b) give the exact least-squares solution in
// one step for polynomial bases (B = 1).
//
// Convergence (measured on the two-mass loop of test_rbf_ilc with the seed's
// n_theta = 9 basis).  Like Steiglitz-McBride, (a) converges superlinearly
// when the residual at the optimum vanishes (feedforward in the class,
// accurate model, W_f = W_Df = 0, no noise): from 10 % off it reached
// J = 1e-11 in two steps where (b) needed four.  It is not a descent method:
// when the optimum keeps a residual M f - c it can drift or diverge - with
// W_f ||f||^2 comparable to the error term J rose 60 -> 240 starting from the
// optimum, and with a 1.2 kHz broadband excitation and 5 nm noise J rose
// 280 -> 2e4 in 20 steps - where (b) descends monotonically to the noise
// floor.  Every inner iteration reports J, so the caller can see it;
// return_lowest_cost makes the update return the lowest-cost iterate
// instead of p^<k_max> (Algorithm 1 returns p^<k_max>).
//
// ---------------------------------------------------------------------------
// Filters, not N x N matrices.  M w = w_e G^T (G w) + w w, so each entry of
// Jac^T M w is w_e <G Jac_i, G w> + w <Jac_i, w>: inside the iteration only the
// causal G is needed; G^T appears once per update, in c and in M v, M x.
// Lower-triangular Toeplitz operators commute (lti.hpp), so with
//
//   q = B°^-1 x,  U_i = xi_i^A q,  y = A° q,  z = B°^-1 y,  Jac_i = U_i - xi_i^B z,
//   s = B°^-1 d°, V_i = xi_i^B s,
//   G q = B°^-1 (G x),  G U_i = xi_i^A (G q),  G z = B°^-1 (A° G q),  G Jac_i = G U_i - xi_i^B (G z)
//
// with G x, G v computed once per update: an inner iteration runs only the
// recursive all-pole filter B°^-1 (on x, G x, d°, y, G y) and short FIR
// filters by the xi, streamed in blocks of samples together with the
// n_p x (n_p + 1) inner products over the nonzero columns: one update costs
// O(k_max N n_p^2) time and O(N) memory.  G and G^T run in long double (the
// 8 kHz loop models have poles clustered near z = 1, lti.hpp LtiFilter); B°^-1
// in double when that is accurate to ~1e-13 and in long double otherwise
// (filter_precision).  The normal equations are
// solved for the step Delta = p^<k> - p° (for (N1): (Jac°^T Gamma) Delta =
// Jac°^T gamma - Jac°^T Gamma p°), equilibrated with D_ii = (Jac_i^T M
// Jac_i)^-1/2 (solve D A D y = D b, Delta = D y), by column-pivoting
// Householder QR; a numerical rank below the number of solved parameters
// (relative threshold rank_tolerance) stops the inner loop
// (kStoppedRankDeficient, e.g. a trial without motion).  A parameter whose
// regressor Jac_i is identically zero at p° is frozen for that step (counted
// in the diagnostics): with the seed's bases xi_0^A = 0, so A(0) = 0 and at
// theta = 0 the feedforward does not depend on the B-parameters; the first
// step learns the A-parameters, the following ones all of them.
//
// ---------------------------------------------------------------------------
// Unstable B(theta).  B^-1 must be causal and stable: B(theta)[0] != 0 and
// every root of B strictly inside |z| < max_pole_modulus (default 1).
//   - B(theta_j) itself not stable: the update does nothing and returns
//     theta_j with status kInitialUnstable.
//   - A step Delta whose B(theta° + Delta) is not stable is halved until it
//     is, at most max_step_halvings times; the diagnostics count the halvings
//     (status stays kOk, halved_steps > 0).
//   - No stable halving: the inner loop stops at the last stable iterate,
//     status kStoppedUnstable.
// Every returned theta therefore has a stable B.  feedforward() refuses an
// unstable theta (ConfigError).  The seed's alternative, stable inversion of
// an unstable B (a non-causal filter), is not implemented.
#pragma once

#include <Eigen/Dense>
#include <cstddef>
#include <string>
#include <vector>

#include "poi_motion/estimation/complementary_filter.hpp"
#include "poi_motion/learning/lti.hpp"

namespace poi_motion {

//! The basis polynomials of Definition 3.1 (eq. 13), i = 0..n_theta.
struct RationalBasis {
  std::vector<Polynomial> xi_a;  //!< xi_0^A .. xi_n^A; an empty or all-zero entry is the zero polynomial
  std::vector<Polynomial> xi_b;  //!< xi_0^B .. xi_n^B, the same size; xi_0^B monic (xi_0^B[0] = 1)

  //! n_theta = xi_a.size() - 1 (0 for an empty basis).
  std::size_t n_theta() const { return xi_a.empty() ? 0 : xi_a.size() - 1; }

  //! Section 4.3, n_theta = 5: xi^A = {0, 1, D, D^2, 0, 0}, xi^B = {1, 0, 0, 0, D, D^2}, D = 1 - z^-1.
  static RationalBasis seed_section_4_3();
  //! Section 5.2, n_theta = 9: xi^A = {0, 1, D, .., D^4, 0 x4}, xi^B = {1, 0 x5, D, .., D^4}.
  static RationalBasis seed_section_5_2();
  //! n_theta = 0: A = 0, B = 1 (only Kv, Ka: polynomial-basis ILC, Remark 3).
  static RationalBasis none();
};

//! Which fixed-point iteration solves dJ/dp = 0 (see the header comment).
enum class RbfInnerIteration {
  kAppendixA,    //!< the seed's Appendix A (N1), lifted-exact placement of B^-1
  kGaussNewton,  //!< Gauss-Newton (N2)
};

//! Arithmetic of the recursive B(theta)^-1 filters inside the inner iteration
//! (the model G is always applied in long double, lti.hpp LtiFilter).
enum class RbfFilterPrecision {
  kAuto,        //!< double when eps ||h||_1 ||B||_1 / |B[0]| <= 1e-13 (h: impulse response of 1/B), else long double
  kDouble,      //!< always double (fastest; B with poles near z = 1 loses accuracy)
  kLongDouble,  //!< always long double (x87 80-bit on x86-64; ~3x slower per filter)
};

struct RbfIlcParams {
  RationalBasis basis = RationalBasis::seed_section_4_3();  //!< xi_i^A, xi_i^B
  TransferFunction model{{0.0}, {1.0}};  //!< G = S^ P^z [m/N], stable, not zero: must be set
  bool learn_kv_ka = false;              //!< also learn Kv, Ka (regressors v = T r', x = T r'')
  double w_e = 1.0;                      //!< W_e = w_e I [1/m^2], > 0
  double w_f = 0.0;                      //!< W_f = w_f I [1/N^2], >= 0
  double w_df = 0.0;                     //!< W_Delta_f = w_df I [1/N^2], >= 0
  int k_max = 45;                        //!< inner iterations per update, in [1, 100000]
  int advance_samples = 0;               //!< feedforward time advance n_a [samples], >= 0
  RbfInnerIteration iteration = RbfInnerIteration::kAppendixA;  //!< fixed-point iteration
  double step_tolerance = 0.0;           //!< stop when the equilibrated relative step <= this; 0 = run k_max
  int max_step_halvings = 30;            //!< halvings of a step that makes B unstable, in [0, 60]
  double max_pole_modulus = 1.0;         //!< B's roots must satisfy |z| < this, in (0, 1]
  double rank_tolerance = 1e-12;         //!< relative QR pivot threshold of the normal equations, in (0, 1)
  RbfFilterPrecision filter_precision = RbfFilterPrecision::kAuto;  //!< arithmetic of B^-1 in the passes
  bool return_lowest_cost = false;       //!< return the iterate p^<0..k_max> with the lowest J, not p^<k_max>

  //! Throws ConfigError "<prefix>.<field> = <value>: <rule>" for the first bad field.
  void validate(const std::string& prefix = "rbf_ilc") const;
};

//! The feedforward parameters of eq. 19.
struct FeedforwardParameters {
  Eigen::VectorXd theta;       //!< rational-basis parameters theta_1..theta_n (size n_theta)
  double kv_n_s_per_m = 0.0;   //!< Kv [N s/m]
  double ka_kg = 0.0;          //!< Ka [N s^2/m]
};

//! How an update ended.
enum class RbfIlcStatus {
  kOk,                     //!< k_max inner iterations (some steps may have been halved: halved_steps)
  kConverged,              //!< stopped early: relative step <= step_tolerance
  kStoppedRankDeficient,   //!< normal equations rank deficient: stopped at the last iterate
  kStoppedUnstable,        //!< no halving of a step kept B stable: stopped at the last stable iterate
  kInitialUnstable,        //!< B(theta_j) not stable: nothing learned, theta_j returned
};
//! "ok", "converged", "stopped_rank_deficient", "stopped_unstable", "initial_unstable".
const char* to_string(RbfIlcStatus s);

//! One inner iteration k (Algorithm 1, lines 10-12).
struct RbfInnerDiagnostics {
  int k = 0;                    //!< 1..k_max
  double cost = 0.0;            //!< J(p^<k-1>), the cost before the step (dimensionless)
  double step_norm = 0.0;       //!< ||p^<k> - p^<k-1>||_2 of the accepted step, raw units (0 if none)
  double relative_step = 0.0;   //!< ||D^-1 Delta|| / ||D^-1 p^<k>||, equilibrated coordinates
  int halvings = 0;             //!< times the step was halved to keep B stable
  double pole_modulus = 0.0;    //!< max |root| of B(theta^<k>) (of the rejected candidate if none accepted)
  int rank = 0;                 //!< numerical rank of the equilibrated (reduced) normal equations
  int frozen = 0;               //!< parameters with an identically zero regressor, kept for this step
  double rcond = 0.0;           //!< min/max |R_ii| of the pivoted QR of the equilibrated system (1 = ideal)
  bool extended_precision = false;  //!< B(theta^<k-1>)^-1 was applied in long double
  bool accepted = false;        //!< the step was applied
};

struct RbfIlcResult {
  FeedforwardParameters next;                 //!< p_{j+1}
  RbfIlcStatus status = RbfIlcStatus::kOk;
  std::vector<RbfInnerDiagnostics> iterations;
  double cost_initial = 0.0;                  //!< J(p_j) (NaN with kInitialUnstable)
  double cost_final = 0.0;                    //!< J(p_{j+1}) (NaN with kInitialUnstable)
  int halved_steps = 0;                       //!< inner iterations whose step was halved
  int selected_iterate = 0;                   //!< k of the returned p^<k> (k_max or fewer; see return_lowest_cost)
};

//! Rational-basis-function ILC (see the header comment).
class RbfIlc {
 public:
  //! Validates params (ConfigError, prefix "rbf_ilc").
  explicit RbfIlc(const RbfIlcParams& params);

  //! The validated parameters.
  const RbfIlcParams& params() const { return p_; }
  //! Number of rational-basis parameters n_theta.
  std::size_t n_theta() const { return n_theta_; }
  //! n_p = n_theta (+ 2 with learn_kv_ka).
  std::size_t n_parameters() const { return n_theta_ + (p_.learn_kv_ka ? 2 : 0); }

  //! theta = 0 (A = xi_0^A, B = xi_0^B) and the given Kv [N s/m], Ka [kg].
  FeedforwardParameters initial(double kv_n_s_per_m = 0.0, double ka_kg = 0.0) const;
  //! A(theta), B(theta) of eq. 13.  Throws ConfigError on a wrong theta size.
  Polynomial numerator(const Eigen::VectorXd& theta) const;
  Polynomial denominator(const Eigen::VectorXd& theta) const;
  //! max |root| of B(theta) (+infinity when B(theta)[0] = 0).
  double pole_modulus(const Eigen::VectorXd& theta) const;
  //! B(theta)^-1 is causal and every root has |z| < max_pole_modulus.
  bool is_stable(const Eigen::VectorXd& theta) const;

  //! f(p) of eq. 19 [N] from r' [m/s] and r'' [m/s^2] (same length N >
  //! advance_samples, finite).  Throws ConfigError for an unstable B(theta).
  std::vector<double> feedforward(const FeedforwardParameters& p, const std::vector<double>& r_dot,
                                  const std::vector<double>& r_ddot) const;

  //! J(p) of eq. 15 for one trial's data (see update()), by filters.
  double cost(const FeedforwardParameters& p, const std::vector<double>& r_dot,
              const std::vector<double>& r_ddot, const std::vector<double>& f_applied,
              const std::vector<double>& error_m) const;

  //! One trial-to-trial update (Algorithm 1, lines 8-14): p_j -> p_{j+1}.
  //!   r_dot, r_ddot  reference derivatives [m/s], [m/s^2] of the trial (not advanced)
  //!   f_applied      feedforward f_j applied in the trial [N]
  //!   error_m        error e_j = r - z to minimise [m]
  //!   current        p_j (Kv, Ka are kept unchanged unless learn_kv_ka)
  //! All signals of the same length N > advance_samples, finite.  Throws
  //! ConfigError on bad input; an unstable B is reported in the status.
  RbfIlcResult update(const std::vector<double>& r_dot, const std::vector<double>& r_ddot,
                      const std::vector<double>& f_applied, const std::vector<double>& error_m,
                      const FeedforwardParameters& current) const;

 private:
  struct Trial;
  struct PassResult;
  Trial prepare(const std::vector<double>& r_dot, const std::vector<double>& r_ddot,
                const std::vector<double>& f_applied, const std::vector<double>& error_m, bool need_m) const;
  PassResult pass(const Trial& t, const Eigen::VectorXd& theta, double kv, double ka, bool normal) const;
  void check_parameters(const FeedforwardParameters& p) const;
  //! Checks r', r'' (finite, equal lengths N > advance_samples); returns N.
  std::size_t check_reference(const std::vector<double>& r_dot, const std::vector<double>& r_ddot) const;
  //! xi[0] + sum_i theta_i xi[i] (eq. 13); throws ConfigError on a wrong theta size.
  Polynomial combine(const std::vector<Polynomial>& xi, const Eigen::VectorXd& theta) const;

  RbfIlcParams p_;
  std::size_t n_theta_ = 0;
  std::vector<std::size_t> a_set_;  //!< i = 1..n with xi_i^A != 0
  std::vector<std::size_t> b_set_;  //!< i = 1..n with xi_i^B != 0
  bool has_a0_ = false;             //!< xi_0^A != 0
};

}  // namespace poi_motion
