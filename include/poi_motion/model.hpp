// Plant model of the wafer table (seed 000, eq. 1-9).
//
//   m x'' = -c_v x' + f                       (eq. 3)
//   x' = A x + B u,  A = [0 1; 0 -c_v/m],  B = [0; 1/m],  z = C x, C = [1 0]   (eq. 4-6)
//   F = e^{A h},  G = int_0^h e^{A t} dt B    (eq. 7, zero-order hold)
//   Q = sigma_f^2 G G^T                       (eq. 17; sigma_f is a force noise [N])
//
// discretize() evaluates the ZOH pair in closed form (exact for any c_v h/m,
// including 0); zoh_discretize() does any (A, B) by one matrix exponential of
// [A B; 0 0] h (Van Loan).
#pragma once

#include <Eigen/Dense>
#include <string>

namespace poi_motion {

struct MassDamperParams {
  double mass_kg = 4.0;                 //!< moving mass m [kg], > 0
  double damping_n_s_per_m = 40.0;      //!< viscous damping c_v [N s/m], >= 0

  void validate(const std::string& prefix = "plant") const;
};

//! Exact ZOH discretisation of the mass-damper at one sample period.
struct DiscreteMassDamper {
  Eigen::Matrix2d F = Eigen::Matrix2d::Identity();  //!< state transition over h
  Eigen::Vector2d G = Eigen::Vector2d::Zero();      //!< input matrix over h [m/N; m/(N s)]
  double h_s = 0.0;                                 //!< sample period [s]
};

//! Continuous (A, B) of eq. 6.
Eigen::Matrix2d mass_damper_A(const MassDamperParams& p);
Eigen::Vector2d mass_damper_B(const MassDamperParams& p);

//! Generic exact ZOH discretisation (F, G) of x' = A x + B u by the matrix
//! exponential of [A B; 0 0] h.  Not real-time safe (allocates).
void zoh_discretize(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, double h_s,
                    Eigen::MatrixXd& F, Eigen::MatrixXd& G);

//! A lightly damped mode c'' + 2 zeta w c' + w^2 c = w^2 f, w = 2 pi hz (f:
//! its static deflection, held over the period), exactly discretised:
//! (c, c')_{k+1} = F (c, c')_k + G f_k.  The camera's bridge on the simulated
//! machine and the estimator's model of it.  Not real-time safe.
struct DiscreteMode {
  Eigen::Matrix2d F = Eigen::Matrix2d::Identity();
  Eigen::Vector2d G = Eigen::Vector2d::Zero();
};
DiscreteMode discretize_mode(double hz, double damping, double h_s);
//! The stationary covariance of a discretised mode x' = F x + G w driven by
//! unit-variance white w per period (the discrete Lyapunov equation
//! P = F P F' + G G', by doubling).  The mode must be stable.
Eigen::Matrix2d mode_stationary_covariance(const Eigen::Matrix2d& F, const Eigen::Vector2d& G);

//! Eq. 7 for the mass-damper, in closed form.  Throws ConfigError on bad
//! parameters or h_s <= 0.
DiscreteMassDamper discretize(const MassDamperParams& p, double h_s);

//! Eq. 17: Q = sigma_f^2 G G^T [m^2, m^2/s, m^2/s^2].
Eigen::Matrix2d process_noise(const DiscreteMassDamper& d, double sigma_force_n);

//! Matrix exponential by scaling and squaring with a [13/13] Pade approximant
//! (Higham 2005).  Not real-time safe.
Eigen::MatrixXd expm(const Eigen::MatrixXd& M);

}  // namespace poi_motion
