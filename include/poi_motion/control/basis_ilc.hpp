// Basis-function iterative learning control of the feedforward
// (seed 000, eq. 22-28; van de Wijdeven & Bosgra 2010).
//
//   ff_j = psi_j theta_j,   psi = [r''', r'', r', sign(r'), r, 1]      (eq. 22-25)
//   theta = [k_j, k_a, k_v, k_C, k_s, k_so]^T;  k_C = 0 as in the seed.
//
// The seed's eq. 26-28 carry typos (its Q_filter is the identity).  With the
// measured error e_j = z_hat - r (eq. 21), Phi = J psi_j and a lifted
// process sensitivity J = P (1 + C P)^-1, the norm-optimal update minimises
// ||e_j + Phi dtheta||^2_We + ||dtheta||^2_Wdtheta:
//
//   theta_{j+1} = theta_j - (Phi^T We Phi + Wdtheta)^-1 Phi^T We e_j.
//
// Phi is built by simulating the sampled closed loop (ZOH plant and the PID,
// the estimator taken as exact, which it is to the encoder's nanometres) on
// each basis column: O(N) per column, never an N x N matrix.  The model is
// linear: the PID's output and integral limits are left out of it.  We = I and
// Wdtheta = diag(lambda_i (Phi^T Phi)_ii): the regularisation is relative, so
// it has no units and does not depend on the size of a basis signal (a scalar
// weight on We would cancel against it, so there is none).
#pragma once

#include <Eigen/Dense>
#include <string>
#include <vector>

#include "poi_motion/control/pid.hpp"
#include "poi_motion/model.hpp"

namespace poi_motion {

//! Which estimate of the die position the error e = z - r of a finished
//! iteration comes from.
enum class IlcErrorSource {
  kFilter,    //!< the real-time filter's z_hat at each tick (the first seed)
  kSmoothed,  //!< the fixed-interval (RTS) smoother over the whole iteration (offline, seed 001's idea)
};

struct BasisIlcParams {
  bool enabled = true;                  //!< learn between iterations
  IlcErrorSource error_source = IlcErrorSource::kFilter;  //!< ilc.error_source: filter | smoothed
  double reg_jerk = 1e-3;               //!< relative Wdtheta of k_j, >= 0
  double reg_acceleration = 1e-6;       //!< relative Wdtheta of k_a, >= 0
  double reg_velocity = 1e-6;           //!< relative Wdtheta of k_v, >= 0
  double reg_position = 1.0;            //!< relative Wdtheta of k_s, >= 0
  double reg_offset = 1.0;              //!< relative Wdtheta of k_so, >= 0
  bool learn_coulomb = false;           //!< learn k_C (the seed fixes k_C = 0)
  bool initial_from_model = true;       //!< start from theta_0 = [0, m, c_v, 0, 0, 0] of the model, not 0

  void validate(const std::string& prefix = "ilc") const;
};

class BasisFunctionIlc {
 public:
  static constexpr int kBasis = 6;
  using Theta = Eigen::Matrix<double, kBasis, 1>;
  using Psi = Eigen::Matrix<double, kBasis, 1>;

  //! Not real-time safe.  Throws ConfigError on bad parameters.
  BasisFunctionIlc(const BasisIlcParams& params, const DiscreteMassDamper& plant, const PidGains& gains);

  //! Real-time safe.  The basis row psi_k of eq. 24 from r and its derivatives.
  static Psi basis(double r_m, double v_m_per_s, double a_m_per_s2, double j_m_per_s3);
  //! Real-time safe.  ff = psi theta [N].
  double feedforward(const Psi& psi) const { return psi.dot(theta_); }

  //! Not real-time safe.  One learning step from a finished iteration: the
  //! basis rows and the error e = z_hat - r at every tick of it.
  void learn(const std::vector<Psi>& psi, const std::vector<double>& error_m);

  //! Not real-time safe: room for iterations of up to `ticks` ticks, so that
  //! learn_in_place() allocates nothing.
  void reserve(int ticks);
  //! learn() on the first n basis rows and errors, allocation-free for n up
  //! to reserve()'s ticks (the control loop learns between its dies with
  //! it).  Returns false, and learns nothing, for n = 0 or beyond the reserve.
  bool learn_in_place(const Psi* psi, const double* error_m, std::size_t n) noexcept;

  //! Not real-time safe.  Phi = J psi by closed-loop simulation (N x 6).
  Eigen::MatrixXd lifted_response(const std::vector<Psi>& psi) const;

  const Theta& theta() const { return theta_; }
  void set_theta(const Theta& t) { theta_ = t; }
  const BasisIlcParams& params() const { return p_; }

 private:
  void lifted_response_into(const Psi* psi, Eigen::Index n, Eigen::MatrixXd& phi) const;

  BasisIlcParams p_;
  DiscreteMassDamper plant_;
  Eigen::MatrixXd phi_, a_;  //!< learn_in_place's workspace (reserve(): ticks x 6 each)
  PidGains gains_;
  Theta theta_ = Theta::Zero();
  mutable Pid sim_pid_;  //!< the lifted model's feedback (constructed once, as it validates; reset per column)
};

}  // namespace poi_motion
