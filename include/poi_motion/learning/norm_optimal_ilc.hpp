// Norm-optimal ILC (Gunnarsson & Norrlöf; Amann, Owens & Rogers), the
// baseline of seed 001 (section 4.2 uses it for "near-perfect tracking").
// Offline, between trials: not real-time safe (allocates, may throw).
//
// With the model G = S^ P^z [m/N] (lti.hpp), the error e_j = r - z [m] of trial
// j (seed sign) and the applied feedforward f_j [N], the next feedforward is
//
//   f_{j+1} = argmin_f  w_e ||e_{j+1}||^2 + w_f ||f||^2 + w_df ||f - f_j||^2,
//   e_{j+1} = e_j - G (f - f_j),
//
// with scalar weights (W = w I): w_e > 0 [1/m^2], w_f, w_df >= 0 [1/N^2].
// Setting the gradient to zero gives the N x N normal equations
//
//   M f = c,   M = w_e G^T G + (w_f + w_df) I,   c = w_e G^T (e_j + G f_j) + w_df f_j,
//
// solved here by conjugate gradients without any N x N matrix: each product
// M p is one causal filtering by G and one by G^T (reverse, filter, reverse,
// lti.hpp), O(N * order).  CG starts from f_j (warm start) and stops when
// ||c - M f|| <= tolerance ||c|| (the stated tolerance) or after
// max_iterations (converged = false; the last iterate is returned).  The
// number of iterations grows like sqrt(cond M); w_f + w_df > 0 bounds it.
// With w_f + w_df = 0 and a G with a delay (g[0] = 0, as for every sampled
// plant) M is singular: the samples of f that cannot reach the error inside
// the trial keep their warm-start values (CG never leaves f_j + range(M)).
#pragma once

#include <string>
#include <vector>

#include "poi_motion/estimation/complementary_filter.hpp"
#include "poi_motion/learning/lti.hpp"

namespace poi_motion {

struct NormOptimalIlcParams {
  TransferFunction model{{0.0}, {1.0}};  //!< G = S^ P^z [m/N], stable, not zero: must be set
  double w_e = 1.0;                      //!< W_e = w_e I [1/m^2], > 0
  double w_f = 0.0;                      //!< W_f = w_f I [1/N^2], >= 0
  double w_df = 0.0;                     //!< W_Delta_f = w_df I [1/N^2], >= 0
  double tolerance = 1e-10;              //!< CG stop: ||c - M f|| <= tolerance ||c||, in (0, 1)
  int max_iterations = 100000;           //!< CG iteration cap, >= 1

  //! Throws ConfigError "<prefix>.<field> = <value>: <rule>" for the first bad field.
  void validate(const std::string& prefix = "norm_optimal_ilc") const;
};

struct NormOptimalIlcResult {
  std::vector<double> f_next;             //!< f_{j+1} [N]
  std::vector<double> predicted_error_m;  //!< e_j - G (f_{j+1} - f_j) [m]
  double cost = 0.0;                      //!< the minimised cost at f_{j+1} (dimensionless)
  int iterations = 0;                     //!< CG iterations used
  double relative_residual = 0.0;         //!< ||c - M f_{j+1}|| / ||c|| (0 when c = 0)
  bool converged = false;                 //!< relative_residual <= tolerance
};

class NormOptimalIlc {
 public:
  //! Validates params (ConfigError, prefix "norm_optimal_ilc").
  explicit NormOptimalIlc(const NormOptimalIlcParams& params);

  //! The validated parameters.
  const NormOptimalIlcParams& params() const { return p_; }

  //! M w = w_e G^T G w + (w_f + w_df) w, by filters.
  std::vector<double> apply_normal_matrix(const std::vector<double>& w) const;

  //! One trial-to-trial update from the applied feedforward f_j [N] and the
  //! error e_j = r - z [m] (same length N >= 1, finite; ConfigError otherwise).
  NormOptimalIlcResult update(const std::vector<double>& f_applied, const std::vector<double>& error_m) const;

 private:
  NormOptimalIlcParams p_;
};

}  // namespace poi_motion
