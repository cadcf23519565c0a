#include "poi_motion/control/basis_ilc.hpp"

#include <limits>
#include <stdexcept>

#include "poi_motion/validation.hpp"

namespace poi_motion {

void BasisIlcParams::validate(const std::string& prefix) const {
  require_non_negative(prefix + ".reg_jerk", reg_jerk);
  require_non_negative(prefix + ".reg_acceleration", reg_acceleration);
  require_non_negative(prefix + ".reg_velocity", reg_velocity);
  require_non_negative(prefix + ".reg_position", reg_position);
  require_non_negative(prefix + ".reg_offset", reg_offset);
}

BasisFunctionIlc::BasisFunctionIlc(const BasisIlcParams& params, const DiscreteMassDamper& plant,
                                   const PidGains& gains)
    : p_(params), plant_(plant), gains_(gains) {
  p_.validate();
  gains_.validate("ilc.pid");
  // The lifted model is the linear closed loop: no saturation in it.
  const double big = std::numeric_limits<double>::max();
  gains_.integral_limit_n = big;
  gains_.output_min_n = -big;
  gains_.output_max_n = big;
  require_positive("ilc.plant.h_s", plant_.h_s);
}

BasisFunctionIlc::Psi BasisFunctionIlc::basis(double r_m, double v_m_per_s, double a_m_per_s2,
                                              double j_m_per_s3) {
  Psi psi;
  const double sgn = v_m_per_s > 0.0 ? 1.0 : (v_m_per_s < 0.0 ? -1.0 : 0.0);
  psi << j_m_per_s3, a_m_per_s2, v_m_per_s, sgn, r_m, 1.0;
  return psi;
}

Eigen::MatrixXd BasisFunctionIlc::lifted_response(const std::vector<Psi>& psi) const {
  const auto N = static_cast<Eigen::Index>(psi.size());
  Eigen::MatrixXd Phi(N, kBasis);
  for (int c = 0; c < kBasis; ++c) {
    Pid pid(gains_, plant_.h_s);
    Eigen::Vector2d x = Eigen::Vector2d::Zero();
    for (Eigen::Index k = 0; k < N; ++k) {
      Phi(k, c) = x(0);
      // Same timing as the loop: measure, command, hold over the period.
      const double u = pid.update(x(0)) + psi[static_cast<std::size_t>(k)](c);
      x = plant_.F * x + plant_.G * u;
    }
  }
  return Phi;
}

void BasisFunctionIlc::learn(const std::vector<Psi>& psi, const std::vector<double>& error_m) {
  if (psi.size() != error_m.size() || psi.empty()) {
    throw std::invalid_argument("BasisFunctionIlc::learn: psi and error must have the same, non-zero length");
  }
  const Eigen::MatrixXd Phi = lifted_response(psi);
  const Eigen::Map<const Eigen::VectorXd> e(error_m.data(), static_cast<Eigen::Index>(error_m.size()));
  const double reg[kBasis] = {p_.reg_jerk, p_.reg_acceleration, p_.reg_velocity, 0.0,
                              p_.reg_position, p_.reg_offset};
  // Active columns: k_C only when asked for; columns that are identically zero
  // (e.g. jerk of a zero-length move) carry no information.
  std::vector<int> active;
  for (int c = 0; c < kBasis; ++c) {
    if (c == 3 && !p_.learn_coulomb) continue;
    if (Phi.col(c).squaredNorm() == 0.0) continue;
    active.push_back(c);
  }
  if (active.empty()) return;
  const auto n = static_cast<Eigen::Index>(active.size());
  Eigen::MatrixXd A(Phi.rows(), n);
  for (Eigen::Index i = 0; i < n; ++i) A.col(i) = Phi.col(active[static_cast<std::size_t>(i)]);
  Eigen::MatrixXd H = A.transpose() * A;
  for (Eigen::Index i = 0; i < n; ++i) H(i, i) *= 1.0 + reg[active[static_cast<std::size_t>(i)]];
  const Eigen::VectorXd g = A.transpose() * e;
  // Columns differ by many orders of magnitude: solve in the scaled basis.
  const Eigen::VectorXd d = H.diagonal().cwiseSqrt().cwiseInverse();
  const Eigen::MatrixXd Hs = d.asDiagonal() * H * d.asDiagonal();
  const Eigen::VectorXd step = d.asDiagonal() * Hs.ldlt().solve(d.asDiagonal() * g);
  for (Eigen::Index i = 0; i < n; ++i) theta_(active[static_cast<std::size_t>(i)]) -= step(i);
}

}  // namespace poi_motion
