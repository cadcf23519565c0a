// Tests for the basis-function ILC of the feedforward (eq. 22-28): the lifted
// response against a dense Toeplitz oracle, convergence of the learning on
// the configured axis, and the input checks.
#include "poi_motion/control/basis_ilc.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "poi_motion/control/pid.hpp"
#include "poi_motion/control/trajectory.hpp"
#include "poi_motion/model.hpp"
#include "poi_motion/validation.hpp"

namespace poi_motion {
namespace {

using Psi = BasisFunctionIlc::Psi;

constexpr double kH = 125e-6;

MassDamperParams axis() {
  MassDamperParams p;
  p.mass_kg = 4.0;
  p.damping_n_s_per_m = 40.0;
  return p;
}

PidGains axis_gains() {
  PidGains g;
  g.kp_n_per_m = 2.16e6;
  g.ki_n_per_m_s = 2.7e8;
  g.kd_n_s_per_m = 4725.0;
  g.derivative_tau_s = 1.0 / (2.0 * M_PI * 2000.0);
  g.integral_limit_n = 20.0;
  g.output_min_n = -200.0;
  g.output_max_n = 200.0;
  return g;
}

// The same gains without any clamp: the loop is then exactly linear.
PidGains linear_gains() {
  PidGains g = axis_gains();
  g.integral_limit_n = 1e9;
  g.output_min_n = -1e9;
  g.output_max_n = 1e9;
  return g;
}

// ---------------------------------------------------------------------------
// (a) lifted_response against a dense oracle.

// Impulse response of the sampled closed loop to a unit force at k = 0:
// measure x(0), u = pid.update(x(0)) + input, x = F x + G u.
std::vector<double> closed_loop_impulse_response(const DiscreteMassDamper& d, const PidGains& gains, int n) {
  Pid pid(gains, d.h_s);
  Eigen::Vector2d x = Eigen::Vector2d::Zero();
  std::vector<double> g(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) {
    g[static_cast<std::size_t>(k)] = x(0);
    const double u = pid.update(x(0)) + (k == 0 ? 1.0 : 0.0);
    x = d.F * x + d.G * u;
  }
  return g;
}

TEST(BasisIlcLifted, MatchesDenseToeplitzOracle) {
  const int N = 300;
  const DiscreteMassDamper d = discretize(axis(), kH);
  const PidGains gains = linear_gains();
  const std::vector<double> g = closed_loop_impulse_response(d, gains, N);
  EXPECT_EQ(g[0], 0.0);  // the input of tick k reaches the measurement at k + 1
  EXPECT_GT(std::fabs(g[1]), 0.0);

  // J[i][j] = g[i - j], lower triangular Toeplitz.
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(N, N);
  for (int i = 0; i < N; ++i) {
    for (int j = 0; j <= i; ++j) J(i, j) = g[static_cast<std::size_t>(i - j)];
  }

  // Random basis rows with columns of very different sizes, as in use.
  std::mt19937_64 gen(20240611);
  std::normal_distribution<double> nd(0.0, 1.0);
  const double col_scale[BasisFunctionIlc::kBasis] = {1e3, 10.0, 1e-2, 1.0, 1e-4, 1.0};
  std::vector<Psi> psi(static_cast<std::size_t>(N));
  for (Psi& row : psi) {
    for (int c = 0; c < BasisFunctionIlc::kBasis; ++c) row(c) = col_scale[c] * nd(gen);
  }

  const BasisFunctionIlc ilc(BasisIlcParams{}, d, gains);
  const Eigen::MatrixXd Phi = ilc.lifted_response(psi);
  ASSERT_EQ(Phi.rows(), N);
  ASSERT_EQ(Phi.cols(), BasisFunctionIlc::kBasis);
  for (int c = 0; c < BasisFunctionIlc::kBasis; ++c) {
    Eigen::VectorXd col(N);
    for (int k = 0; k < N; ++k) col(k) = psi[static_cast<std::size_t>(k)](c);
    const Eigen::VectorXd expected = J * col;
    const double scale = expected.norm();
    ASSERT_GT(scale, 0.0);
    EXPECT_LE((Phi.col(c) - expected).norm(), 1e-12 * scale) << "column " << c;
    EXPECT_LE((Phi.col(c) - expected).cwiseAbs().maxCoeff(), 1e-12 * expected.cwiseAbs().maxCoeff())
        << "column " << c;
  }
}

TEST(BasisIlcLifted, IsLinearInTheBasis) {
  // Phi is J psi: scaling a column scales its response, a zero column gives 0.
  const DiscreteMassDamper d = discretize(axis(), kH);
  const BasisFunctionIlc ilc(BasisIlcParams{}, d, linear_gains());
  std::vector<Psi> psi(200, Psi::Zero()), psi2(200, Psi::Zero());
  for (std::size_t k = 0; k < psi.size(); ++k) {
    psi[k](1) = std::sin(0.05 * static_cast<double>(k));
    psi2[k](1) = 3.0 * psi[k](1);
  }
  const Eigen::MatrixXd P1 = ilc.lifted_response(psi), P2 = ilc.lifted_response(psi2);
  EXPECT_LE((P2.col(1) - 3.0 * P1.col(1)).norm(), 1e-13 * P2.col(1).norm());
  for (int c : {0, 2, 3, 4, 5}) EXPECT_EQ(P1.col(c).norm(), 0.0) << c;
}

// The basis rows of the configured move (jerk up to 8000 m/s^3, i.e. a
// unit-coefficient "force" of 8000 N) through an ILC built with the
// configured gains (output limit 200 N, integral limit 20 N).  Phi must
// still be the linear J psi of the header: the clamps belong to the real
// loop, not to the lifted model.
//
// A regression guard: lifted_response once simulated each column with the
// configured output and integral clamps, so the jerk column saturated the
// simulated PID and Phi(:, 0) came out about 6x the linear response (norm
// 7.9e-2 instead of 1.3e-2), which stalled the learning in
// ConvergesToPlantParameters below.  The lifted simulation now runs the PID
// without clamps (integral and output limits at +-DBL_MAX on a copy of the
// gains).
std::vector<Psi> configured_move_basis(int N) {
  const JerkLimitedTrajectory traj = JerkLimitedTrajectory::plan(0.0, 220e-6, JerkLimits{0.04, 8.0, 8000.0});
  std::vector<Psi> psi;
  for (int k = 0; k < N; ++k) {
    const Setpoint sp = traj.at(k * kH);
    psi.push_back(BasisFunctionIlc::basis(sp.p_m, sp.v_m_per_s, sp.a_m_per_s2, sp.j_m_per_s3));
  }
  return psi;
}

TEST(BasisIlcLifted, ConfiguredLimitsDoNotClipTheLiftedModel) {
  const int N = 400;
  const DiscreteMassDamper d = discretize(axis(), kH);
  const std::vector<double> g = closed_loop_impulse_response(d, linear_gains(), N);
  const std::vector<Psi> psi = configured_move_basis(N);
  const BasisFunctionIlc ilc(BasisIlcParams{}, d, axis_gains());
  const Eigen::MatrixXd Phi = ilc.lifted_response(psi);
  for (int c = 0; c < BasisFunctionIlc::kBasis; ++c) {
    Eigen::VectorXd expected = Eigen::VectorXd::Zero(N);
    for (int i = 0; i < N; ++i) {
      for (int j = 0; j <= i; ++j) {
        expected(i) += g[static_cast<std::size_t>(i - j)] * psi[static_cast<std::size_t>(j)](c);
      }
    }
    if (expected.norm() == 0.0) {
      EXPECT_EQ(Phi.col(c).norm(), 0.0) << "column " << c;
      continue;
    }
    EXPECT_LE((Phi.col(c) - expected).norm(), 1e-12 * expected.norm()) << "column " << c;
  }
}

// ---------------------------------------------------------------------------
// (b) Learning converges on the configured axis.

struct Trial {
  std::vector<Psi> psi;
  std::vector<double> e;
  double e_norm = 0.0;
  double max_abs_u = 0.0;
};

Trial run_trial(const DiscreteMassDamper& d, const PidGains& gains, const JerkLimitedTrajectory& traj,
                const BasisFunctionIlc& ilc, int N) {
  Trial t;
  Pid pid(gains, d.h_s);  // reset each trial
  Eigen::Vector2d x = Eigen::Vector2d::Zero();
  for (int k = 0; k < N; ++k) {
    const Setpoint sp = traj.at(k * d.h_s);
    const double y = x(0);
    const double e = y - sp.p_m;
    const Psi psi = BasisFunctionIlc::basis(sp.p_m, sp.v_m_per_s, sp.a_m_per_s2, sp.j_m_per_s3);
    const double u = pid.update(e) + ilc.feedforward(psi);
    t.max_abs_u = std::max(t.max_abs_u, std::fabs(u));
    t.psi.push_back(psi);
    t.e.push_back(e);
    x = d.F * x + d.G * u;
  }
  double s = 0.0;
  for (double v : t.e) s += v * v;
  t.e_norm = std::sqrt(s);
  return t;
}

// Four trials of the configured axis; ilc_gains are the gains the ILC's
// lifted model is built with (the loop always runs the configured ones).
void check_learning_converges(const PidGains& ilc_gains) {
  const int N = 400;
  const MassDamperParams plant = axis();
  const DiscreteMassDamper d = discretize(plant, kH);
  const PidGains gains = axis_gains();
  const JerkLimitedTrajectory traj = JerkLimitedTrajectory::plan(0.0, 220e-6, JerkLimits{0.04, 8.0, 8000.0});
  ASSERT_LT(traj.duration_s(), N * kH);

  BasisIlcParams params;  // defaults; learn_coulomb = false
  ASSERT_FALSE(params.learn_coulomb);
  BasisFunctionIlc ilc(params, d, ilc_gains);
  EXPECT_EQ(ilc.theta(), BasisFunctionIlc::Theta::Zero());

  std::vector<double> norms;
  for (int trial = 1; trial <= 4; ++trial) {
    const Trial t = run_trial(d, gains, traj, ilc, N);
    ASSERT_EQ(t.e.size(), static_cast<std::size_t>(N));
    for (double v : t.e) ASSERT_TRUE(std::isfinite(v)) << "trial " << trial;
    EXPECT_LT(t.max_abs_u, 200.0) << "trial " << trial;  // the real loop never saturates
    norms.push_back(t.e_norm);
    ilc.learn(t.psi, t.e);
    const BasisFunctionIlc::Theta& th = ilc.theta();
    for (int i = 0; i < BasisFunctionIlc::kBasis; ++i) ASSERT_TRUE(std::isfinite(th(i))) << trial << " " << i;
    EXPECT_EQ(th(3), 0.0) << "Coulomb coefficient must stay 0 (trial " << trial << ")";
  }
  const BasisFunctionIlc::Theta& th = ilc.theta();
  // The error of trial 4 is at least 10x below that of trial 1.
  EXPECT_LT(norms[3], norms[0] / 10.0) << "trial norms " << norms[0] << " " << norms[1] << " " << norms[2] << " "
                                       << norms[3];
  EXPECT_LT(norms[1], norms[0]);
  // k_a -> m, k_v -> c_v.
  EXPECT_NEAR(th(1), plant.mass_kg, 0.02 * plant.mass_kg) << "theta " << th.transpose();
  EXPECT_NEAR(th(2), plant.damping_n_s_per_m, 0.10 * plant.damping_n_s_per_m) << "theta " << th.transpose();
  EXPECT_EQ(th(3), 0.0);
}

// As specified: the ILC is built with the loop's own (clamped) gains.  With
// the clamps leaking into lifted_response (see
// ConfiguredLimitsDoNotClipTheLiftedModel) this learned theta = [9.4e-5,
// 3.97, 0.34, 0, -533, 0.48] after 4 trials, k_v 0.34 instead of ~40.
TEST(BasisIlcLearning, ConvergesToPlantParameters) { check_learning_converges(axis_gains()); }

// The same learning with the lifted model built from the unclamped gains
// (what the header's J = P (1 + C P)^-1 is): converges in one trial
// (|e| 1.2e-4 -> 1.7e-7), k_a = 4.00, k_v = 40.5 after 4 trials.  Isolates
// the failure above to lifted_response's clamps, not the update law.
TEST(BasisIlcLearning, ConvergesWithLinearLiftedModel) { check_learning_converges(linear_gains()); }

TEST(BasisIlcLearning, DisabledColumnsAndZeroMove) {
  // A zero-length move: every basis column but the offset is identically 0.
  const DiscreteMassDamper d = discretize(axis(), kH);
  BasisFunctionIlc ilc(BasisIlcParams{}, d, axis_gains());
  std::vector<Psi> psi(100, BasisFunctionIlc::basis(0.0, 0.0, 0.0, 0.0));
  std::vector<double> e(100, 0.0);
  ilc.learn(psi, e);
  EXPECT_EQ(ilc.theta(), BasisFunctionIlc::Theta::Zero());  // zero error: nothing to learn
  // A constant error of 1 um is explained by the offset column only.
  std::vector<double> e1(100, 1e-6);
  ilc.learn(psi, e1);
  const BasisFunctionIlc::Theta& th = ilc.theta();
  for (int i = 0; i < 5; ++i) EXPECT_EQ(th(i), 0.0) << i;
  EXPECT_TRUE(std::isfinite(th(5)));
  EXPECT_NE(th(5), 0.0);
}

TEST(BasisIlcLearning, SetThetaAndFeedforward) {
  const DiscreteMassDamper d = discretize(axis(), kH);
  BasisFunctionIlc ilc(BasisIlcParams{}, d, axis_gains());
  BasisFunctionIlc::Theta t;
  t << 1e-3, 4.0, 40.0, 0.5, 2.0, 0.25;
  ilc.set_theta(t);
  EXPECT_EQ(ilc.theta(), t);
  const Psi psi = BasisFunctionIlc::basis(1e-4, -0.02, 3.0, 500.0);
  const double expected = 1e-3 * 500.0 + 4.0 * 3.0 + 40.0 * -0.02 + 0.5 * -1.0 + 2.0 * 1e-4 + 0.25 * 1.0;
  EXPECT_NEAR(ilc.feedforward(psi), expected, 1e-14 * std::fabs(expected));
}

// ---------------------------------------------------------------------------
// (c) learn() input checks.

TEST(BasisIlcLearning, MismatchedLengthsThrow) {
  const DiscreteMassDamper d = discretize(axis(), kH);
  BasisFunctionIlc ilc(BasisIlcParams{}, d, axis_gains());
  std::vector<Psi> psi(10, BasisFunctionIlc::basis(1e-6, 1e-3, 1.0, 10.0));
  EXPECT_THROW(ilc.learn(psi, std::vector<double>(9, 0.0)), std::invalid_argument);
  EXPECT_THROW(ilc.learn(psi, std::vector<double>(11, 0.0)), std::invalid_argument);
  EXPECT_THROW(ilc.learn({}, {}), std::invalid_argument);
  EXPECT_EQ(ilc.theta(), BasisFunctionIlc::Theta::Zero());  // untouched by a refused call
}

// ---------------------------------------------------------------------------
// (d) basis().

TEST(BasisIlcBasis, RowIsJerkAccVelSignPosOne) {
  const Psi p = BasisFunctionIlc::basis(2.0e-4, 0.03, -5.0, 7000.0);
  EXPECT_EQ(p(0), 7000.0);
  EXPECT_EQ(p(1), -5.0);
  EXPECT_EQ(p(2), 0.03);
  EXPECT_EQ(p(3), 1.0);
  EXPECT_EQ(p(4), 2.0e-4);
  EXPECT_EQ(p(5), 1.0);
  EXPECT_EQ(BasisFunctionIlc::basis(0.0, -1e-9, 0.0, 0.0)(3), -1.0);
  EXPECT_EQ(BasisFunctionIlc::basis(0.0, 0.0, 0.0, 0.0)(3), 0.0);
  EXPECT_EQ(BasisFunctionIlc::basis(0.0, -0.0, 0.0, 0.0)(3), 0.0);
  const Psi z = BasisFunctionIlc::basis(0.0, 0.0, 0.0, 0.0);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(z(i), 0.0) << i;
  EXPECT_EQ(z(5), 1.0);
}

// ---------------------------------------------------------------------------
// (e) validation.

void expect_field(const BasisIlcParams& p, const std::string& field) {
  try {
    p.validate();
    ADD_FAILURE() << "no throw; expected one naming " << field;
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
  }
  // The constructor validates too.
  EXPECT_THROW(BasisFunctionIlc(p, discretize(axis(), kH), axis_gains()), ConfigError) << field;
}

TEST(BasisIlcParams, ValidateNamesTheField) {
  EXPECT_NO_THROW(BasisIlcParams{}.validate());
  BasisIlcParams zero_reg;
  zero_reg.reg_jerk = zero_reg.reg_acceleration = zero_reg.reg_velocity = 0.0;
  zero_reg.reg_position = zero_reg.reg_offset = 0.0;
  EXPECT_NO_THROW(zero_reg.validate());  // no regularisation is allowed

  const double nan = std::numeric_limits<double>::quiet_NaN();
  BasisIlcParams p;
  p = BasisIlcParams{};
  p.reg_jerk = -1e-3;
  expect_field(p, "ilc.reg_jerk");
  p = BasisIlcParams{};
  p.reg_acceleration = -1.0;
  expect_field(p, "ilc.reg_acceleration");
  p = BasisIlcParams{};
  p.reg_velocity = nan;
  expect_field(p, "ilc.reg_velocity");
  p = BasisIlcParams{};
  p.reg_position = -0.5;
  expect_field(p, "ilc.reg_position");
  p = BasisIlcParams{};
  p.reg_offset = std::numeric_limits<double>::infinity();
  expect_field(p, "ilc.reg_offset");

  // A custom prefix.
  p = BasisIlcParams{};
  p.reg_jerk = -1.0;
  try {
    p.validate("controller.ilc");
    ADD_FAILURE() << "no throw";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("controller.ilc.reg_jerk"), std::string::npos) << e.what();
  }
}

TEST(BasisIlcParams, ConstructorRejectsBadPlantAndGains) {
  DiscreteMassDamper bad = discretize(axis(), kH);
  bad.h_s = 0.0;
  try {
    BasisFunctionIlc ilc(BasisIlcParams{}, bad, axis_gains());
    ADD_FAILURE() << "no throw";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("h_s"), std::string::npos) << e.what();
  }
  PidGains g = axis_gains();
  g.kp_n_per_m = -1.0;
  try {
    BasisFunctionIlc ilc(BasisIlcParams{}, discretize(axis(), kH), g);
    ADD_FAILURE() << "no throw";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("kp_n_per_m"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace poi_motion
