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
    : p_(params), plant_(plant), gains_(gains), sim_pid_(PidGains{}, plant.h_s > 0.0 ? plant.h_s : 1.0) {  // its gains once checked, below
  p_.validate();
  gains_.validate("ilc.pid");
  // The lifted model is the linear closed loop: no saturation in it.
  const double big = std::numeric_limits<double>::max();
  gains_.integral_limit_n = big;
  gains_.output_min_n = -big;
  gains_.output_max_n = big;
  require_positive("ilc.plant.h_s", plant_.h_s);
  sim_pid_.set_gains(gains_);  // validated here once; reset for every column
}

BasisFunctionIlc::Psi BasisFunctionIlc::basis(double r_m, double v_m_per_s, double a_m_per_s2,
                                              double j_m_per_s3) {
  Psi psi;
  const double sgn = v_m_per_s > 0.0 ? 1.0 : (v_m_per_s < 0.0 ? -1.0 : 0.0);
  psi << j_m_per_s3, a_m_per_s2, v_m_per_s, sgn, r_m, 1.0;
  return psi;
}

Eigen::MatrixXd BasisFunctionIlc::lifted_response(const std::vector<Psi>& psi) const {
  Eigen::MatrixXd Phi(static_cast<Eigen::Index>(psi.size()), kBasis);
  lifted_response_into(psi.data(), static_cast<Eigen::Index>(psi.size()), Phi);
  return Phi;
}

void BasisFunctionIlc::lifted_response_into(const Psi* psi, Eigen::Index N, Eigen::MatrixXd& Phi) const {
  Pid& pid = sim_pid_;
  for (int c = 0; c < kBasis; ++c) {
    pid.reset();  // from rest, as a fresh controller
    Eigen::Vector2d x = Eigen::Vector2d::Zero();
    for (Eigen::Index k = 0; k < N; ++k) {
      Phi(k, c) = x(0);
      // Same timing as the loop: measure, command, hold over the period.
      const double u = pid.update(x(0)) + psi[k](c);
      x = plant_.F * x + plant_.G * u;
    }
  }
}

void BasisFunctionIlc::reserve(int ticks) {
  if (ticks <= 0 || phi_.rows() >= ticks) return;
  phi_.resize(ticks, kBasis);
  a_.resize(ticks, kBasis);
}

void BasisFunctionIlc::learn(const std::vector<Psi>& psi, const std::vector<double>& error_m) {
  if (psi.size() != error_m.size() || psi.empty()) {
    throw std::invalid_argument("BasisFunctionIlc::learn: psi and error must have the same, non-zero length");
  }
  reserve(static_cast<int>(psi.size()));
  learn_in_place(psi.data(), error_m.data(), psi.size());
}

bool BasisFunctionIlc::learn_in_place(const Psi* psi, const double* error_m, std::size_t count) noexcept {
  const auto N = static_cast<Eigen::Index>(count);
  if (N == 0 || N > phi_.rows()) return false;
  // Small matrices of at most kBasis x kBasis: storage on the stack.
  using Small = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kBasis, kBasis>;
  using SmallVec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kBasis, 1>;
  lifted_response_into(psi, N, phi_);
  const auto Phi = phi_.topRows(N);
  const Eigen::Map<const Eigen::VectorXd> e(error_m, N);
  const double reg[kBasis] = {p_.reg_jerk, p_.reg_acceleration, p_.reg_velocity, 0.0,
                              p_.reg_position, p_.reg_offset};
  // Active columns: k_C only when asked for; columns that are identically zero
  // (e.g. jerk of a zero-length move) carry no information.
  int active[kBasis];
  Eigen::Index n = 0;
  for (int c = 0; c < kBasis; ++c) {
    if (c == 3 && !p_.learn_coulomb) continue;
    if (Phi.col(c).squaredNorm() == 0.0) continue;
    active[n++] = c;
  }
  if (n == 0) return true;
  auto A = a_.topLeftCorner(N, n);
  for (Eigen::Index i = 0; i < n; ++i) A.col(i) = Phi.col(active[i]);
  Small H(n, n);
  H.noalias() = A.transpose() * A;
  for (Eigen::Index i = 0; i < n; ++i) H(i, i) *= 1.0 + reg[active[i]];
  SmallVec g(n);
  g.noalias() = A.transpose() * e;
  // Columns differ by many orders of magnitude: solve in the scaled basis.
  const SmallVec d = H.diagonal().cwiseSqrt().cwiseInverse();
  const Small Hs = d.asDiagonal() * H * d.asDiagonal();
  const Eigen::LDLT<Small> ldlt(Hs);
  const SmallVec rhs = d.asDiagonal() * g;
  const SmallVec step = d.asDiagonal() * ldlt.solve(rhs);
  for (Eigen::Index i = 0; i < n; ++i) theta_(active[i]) -= step(i);
  return true;
}

}  // namespace poi_motion
