#include "poi_motion/model.hpp"

#include <cmath>

#include "poi_motion/validation.hpp"

namespace poi_motion {

void MassDamperParams::validate(const std::string& prefix) const {
  require_positive(prefix + ".mass_kg", mass_kg);
  require_non_negative(prefix + ".damping_n_s_per_m", damping_n_s_per_m);
}

Eigen::Matrix2d mass_damper_A(const MassDamperParams& p) {
  Eigen::Matrix2d A;
  A << 0.0, 1.0, 0.0, -p.damping_n_s_per_m / p.mass_kg;
  return A;
}

Eigen::Vector2d mass_damper_B(const MassDamperParams& p) { return Eigen::Vector2d(0.0, 1.0 / p.mass_kg); }

Eigen::MatrixXd expm(const Eigen::MatrixXd& M) {
  // Higham (2005), "The scaling and squaring method for the matrix exponential
  // revisited", Algorithm 2.3 with the [13/13] approximant only.
  static const double b[] = {64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                             1187353796428800.0,  129060195264000.0,   10559470521600.0,
                             670442572800.0,      33522128640.0,       1323241920.0,
                             40840800.0,          960960.0,            16380.0,
                             182.0,               1.0};
  const double theta13 = 5.371920351148152;
  const Eigen::Index n = M.rows();
  const double norm1 = M.cwiseAbs().colwise().sum().maxCoeff();
  int s = 0;
  if (norm1 > theta13) s = static_cast<int>(std::ceil(std::log2(norm1 / theta13)));
  const Eigen::MatrixXd A = M / std::ldexp(1.0, s);
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(n, n);
  const Eigen::MatrixXd A2 = A * A, A4 = A2 * A2, A6 = A4 * A2;
  const Eigen::MatrixXd U =
      A * (A6 * (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * I);
  const Eigen::MatrixXd V =
      A6 * (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 + b[0] * I;
  Eigen::MatrixXd R = (V - U).partialPivLu().solve(V + U);
  for (int i = 0; i < s; ++i) R = R * R;
  return R;
}

DiscreteMode discretize_mode(double hz, double damping, double h_s) {
  require(std::isfinite(hz) && hz > 0.0, "mode frequency [Hz]", hz, "must be positive");
  require(std::isfinite(damping) && damping > 0.0 && damping < 1.0, "mode damping", damping, "must lie in (0, 1)");
  const double w = 2.0 * M_PI * hz;
  Eigen::MatrixXd A(2, 2), B(2, 1), F, G;
  A << 0.0, 1.0, -w * w, -2.0 * damping * w;
  B << 0.0, w * w;
  zoh_discretize(A, B, h_s, F, G);
  DiscreteMode d;
  d.F = F;
  d.G = G.col(0);
  return d;
}

Eigen::Matrix2d mode_stationary_covariance(const Eigen::Matrix2d& F, const Eigen::Vector2d& G) {
  Eigen::Matrix2d P = G * G.transpose(), Fk = F;
  for (int i = 0; i < 60; ++i) {
    P += Fk * P * Fk.transpose();
    Fk = Fk * Fk;
  }
  return P;
}

void zoh_discretize(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, double h_s, Eigen::MatrixXd& F,
                    Eigen::MatrixXd& G) {
  require_positive("h_s", h_s);
  const Eigen::Index n = A.rows(), m = B.cols();
  Eigen::MatrixXd aug = Eigen::MatrixXd::Zero(n + m, n + m);
  aug.topLeftCorner(n, n) = A * h_s;
  aug.topRightCorner(n, m) = B * h_s;
  const Eigen::MatrixXd E = expm(aug);
  F = E.topLeftCorner(n, n);
  G = E.topRightCorner(n, m);
}

DiscreteMassDamper discretize(const MassDamperParams& p, double h_s) {
  p.validate();
  require_positive("h_encoder_s", h_s);
  // Closed form of e^{A h} and its integral for A = [0 1; 0 -a], a = c_v/m,
  // written with expm1 and a series so that it stays exact for any a h
  // (the generic Pade route over-scales a very stiff damper).
  const double a = p.damping_n_s_per_m / p.mass_kg, x = a * h_s;
  double phi1, phi2;  // phi1 = (1 - e^-x)/x, phi2 = (x - 1 + e^-x)/x^2
  if (x < 1e-3) {
    phi1 = 1.0 - x / 2.0 + x * x / 6.0 - x * x * x / 24.0 + x * x * x * x / 120.0;
    phi2 = 0.5 - x / 6.0 + x * x / 24.0 - x * x * x / 120.0 + x * x * x * x / 720.0;
  } else {
    phi1 = -std::expm1(-x) / x;
    phi2 = (1.0 - phi1) / x;
  }
  DiscreteMassDamper d;
  d.h_s = h_s;
  d.F << 1.0, h_s * phi1, 0.0, std::exp(-x);
  d.G << h_s * h_s * phi2 / p.mass_kg, h_s * phi1 / p.mass_kg;
  return d;
}

Eigen::Matrix2d process_noise(const DiscreteMassDamper& d, double sigma_force_n) {
  require_non_negative("sigma_force_n", sigma_force_n);
  Eigen::Matrix2d Q = d.G * d.G.transpose();  // exactly symmetric: G0 G1 == G1 G0
  return Q * (sigma_force_n * sigma_force_n);
}

}  // namespace poi_motion
