// Tests for the plant model: the exact ZOH discretisation of the mass-damper
// (eq. 7) against its closed form, the matrix exponential against exact
// cases, the generic ZOH pair against numerical integration, eq. 17's process
// noise and the parameter validation.
#include "poi_motion/model.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "poi_motion/validation.hpp"

namespace poi_motion {
namespace {

using LMat = Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic>;
using LVec = Eigen::Matrix<long double, Eigen::Dynamic, 1>;

// |actual - expected| <= rel * |expected|, with an absolute floor for entries
// that are exactly (or nearly) zero: floor is relative to the matrix scale.
void expect_matrix_near(const Eigen::MatrixXd& actual, const Eigen::MatrixXd& expected, double rel,
                        double abs_floor, const std::string& what) {
  ASSERT_EQ(actual.rows(), expected.rows()) << what;
  ASSERT_EQ(actual.cols(), expected.cols()) << what;
  for (Eigen::Index i = 0; i < expected.rows(); ++i) {
    for (Eigen::Index j = 0; j < expected.cols(); ++j) {
      const double tol = std::max(rel * std::fabs(expected(i, j)), abs_floor);
      EXPECT_NEAR(actual(i, j), expected(i, j), tol) << what << " (" << i << "," << j << ")";
      EXPECT_TRUE(std::isfinite(actual(i, j))) << what << " (" << i << "," << j << ")";
    }
  }
}

// Frobenius-norm relative error.
double rel_error(const Eigen::MatrixXd& actual, const Eigen::MatrixXd& expected) {
  return (actual - expected).norm() / expected.norm();
}

// ---------------------------------------------------------------------------
// Closed form of eq. 7 for the mass-damper, written out here:
//   a = c/m,  F = [[1, (1 - e^{-ah})/a], [0, e^{-ah}]],
//   G = [(h - (1 - e^{-ah})/a)/(a m), (1 - e^{-ah})/(a m)]
// evaluated in long double with expm1 so that h - (1 - e^{-ah})/a keeps its
// digits when a h is small.
struct ClosedForm {
  Eigen::Matrix2d F;
  Eigen::Vector2d G;
};

ClosedForm closed_form(double m, double c, double h) {
  ClosedForm r;
  if (c == 0.0) {
    r.F << 1.0, h, 0.0, 1.0;
    r.G << h * h / (2.0 * m), h / m;
    return r;
  }
  const long double ml = m, hl = h, a = static_cast<long double>(c) / ml;
  const long double one_minus_e = -std::expm1(-a * hl);  // 1 - e^{-ah}
  const long double e = std::exp(-a * hl);
  r.F << 1.0, static_cast<double>(one_minus_e / a), 0.0, static_cast<double>(e);
  r.G << static_cast<double>((hl - one_minus_e / a) / (a * ml)), static_cast<double>(one_minus_e / (a * ml));
  return r;
}

struct PlantCase {
  double m, c, h;
};

const std::vector<PlantCase> kPlantCases = {
    {4.0, 40.0, 125e-6},     // the configured axis, a h = 1.25e-3
    {4.0, 40.0, 1e-3},       //
    {4.0, 40.0, 8e-3},       //
    {1.0, 0.5, 1e-2},        // lightly damped
    {10.0, 1000.0, 1e-2},    // a h = 1
    {2.0, 400.0, 0.5},       // a h = 100: very heavy damping, e^{-ah} ~ 4e-44
    {1e-3, 1e-6, 1e-4},      // tiny mass, tiny damping
    {1e4, 1e6, 2e-2},        // heavy mass, heavy damping, a h = 2
};

TEST(MassDamperZoh, MatchesClosedForm) {
  for (const PlantCase& pc : kPlantCases) {
    MassDamperParams p;
    p.mass_kg = pc.m;
    p.damping_n_s_per_m = pc.c;
    const DiscreteMassDamper d = discretize(p, pc.h);
    const ClosedForm cf = closed_form(pc.m, pc.c, pc.h);
    const std::string what = "m=" + format_value(pc.m) + " c=" + format_value(pc.c) + " h=" + format_value(pc.h);
    EXPECT_EQ(d.h_s, pc.h) << what;
    // Entries that are exactly zero in the closed form (F(1,0)) must come out
    // at rounding level; e^{-ah} may underflow to ~0 for heavy damping.
    const double ffloor = 1e-15;
    expect_matrix_near(d.F, cf.F, 1e-12, ffloor, what + " F");
    EXPECT_EQ(d.F(1, 0), 0.0) << what;
    expect_matrix_near(d.G, cf.G, 1e-12, 0.0, what + " G");
  }
}

// A very stiff damper (a h = 2e6, accepted by the scenario ranges): the
// generic Pade route over-scales here (error ~ a h * 3e-17), the closed form
// of discretize() does not.
TEST(MassDamperZoh, ExtremeDampingMatchesClosedForm) {
  MassDamperParams p;
  p.mass_kg = 1e-3;
  p.damping_n_s_per_m = 1e6;
  const double h = 2e-3;  // a h = 2e6
  const DiscreteMassDamper d = discretize(p, h);
  const ClosedForm cf = closed_form(p.mass_kg, p.damping_n_s_per_m, h);
  expect_matrix_near(d.F, cf.F, 1e-12, 1e-15, "F");
  expect_matrix_near(d.G, cf.G, 1e-12, 0.0, "G");
}

TEST(MassDamperZoh, ZeroDampingIsDoubleIntegrator) {
  for (double h : {125e-6, 1e-3, 0.1, 2.0}) {
    for (double m : {0.5, 4.0, 100.0}) {
      MassDamperParams p;
      p.mass_kg = m;
      p.damping_n_s_per_m = 0.0;
      const DiscreteMassDamper d = discretize(p, h);
      Eigen::Matrix2d F;
      F << 1.0, h, 0.0, 1.0;
      const Eigen::Vector2d G(h * h / (2.0 * m), h / m);
      const std::string what = "m=" + format_value(m) + " h=" + format_value(h);
      expect_matrix_near(d.F, F, 1e-12, 1e-15, what + " F");
      EXPECT_EQ(d.F(1, 0), 0.0) << what;
      expect_matrix_near(d.G, G, 1e-12, 0.0, what + " G");
    }
  }
}

TEST(MassDamperZoh, ContinuousMatrices) {
  MassDamperParams p;
  p.mass_kg = 4.0;
  p.damping_n_s_per_m = 40.0;
  const Eigen::Matrix2d A = mass_damper_A(p);
  EXPECT_EQ(A(0, 0), 0.0);
  EXPECT_EQ(A(0, 1), 1.0);
  EXPECT_EQ(A(1, 0), 0.0);
  EXPECT_EQ(A(1, 1), -10.0);
  const Eigen::Vector2d B = mass_damper_B(p);
  EXPECT_EQ(B(0), 0.0);
  EXPECT_EQ(B(1), 0.25);
}

TEST(MassDamperZoh, SmallDampingContinuousWithZeroDamping) {
  // As c -> 0 the pair tends to the double integrator's: no 0/0 in the
  // Van Loan construction.
  MassDamperParams p0, p1;
  p0.damping_n_s_per_m = 0.0;
  p1.damping_n_s_per_m = 1e-12;
  const DiscreteMassDamper d0 = discretize(p0, 1e-3), d1 = discretize(p1, 1e-3);
  EXPECT_LT(rel_error(d1.F, d0.F), 1e-14);
  EXPECT_LT(rel_error(d1.G, d0.G), 1e-14);
}

// ---------------------------------------------------------------------------
// expm against exact cases.

TEST(Expm, ZeroIsIdentity) {
  for (int n : {1, 2, 5}) {
    // Exact up to the rounding of the Pade solve (V^-1 V).
    const Eigen::MatrixXd E = expm(Eigen::MatrixXd::Zero(n, n));
    EXPECT_LE((E - Eigen::MatrixXd::Identity(n, n)).cwiseAbs().maxCoeff(), 4e-16) << n;
  }
}

TEST(Expm, SkewSymmetricIsRotation) {
  for (double t : {1e-8, 0.3, 1.0, 2.5, 7.0, 30.0, -4.0}) {
    Eigen::MatrixXd M(2, 2);
    M << 0.0, t, -t, 0.0;
    Eigen::MatrixXd R(2, 2);
    R << std::cos(t), std::sin(t), -std::sin(t), std::cos(t);
    const Eigen::MatrixXd E = expm(M);
    // Scaling and squaring with s squarings loses about 2^s * eps absolute.
    expect_matrix_near(E, R, 0.0, 1e-13 * std::max(1.0, std::fabs(t)), "t=" + format_value(t));
    // Orthogonal with determinant 1.
    EXPECT_NEAR((E.transpose() * E - Eigen::MatrixXd::Identity(2, 2)).norm(), 0.0,
                1e-13 * std::max(1.0, std::fabs(t)));
    EXPECT_NEAR(E.determinant(), 1.0, 1e-13 * std::max(1.0, std::fabs(t)));
  }
}

TEST(Expm, Diagonal) {
  const std::vector<double> diag = {0.0, 1.0, -2.0, 3.5, -20.0, 12.0};
  const Eigen::Index n = static_cast<Eigen::Index>(diag.size());
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(n, n);
  Eigen::MatrixXd X = Eigen::MatrixXd::Zero(n, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    M(i, i) = diag[static_cast<std::size_t>(i)];
    X(i, i) = std::exp(diag[static_cast<std::size_t>(i)]);
  }
  const Eigen::MatrixXd E = expm(M);
  for (Eigen::Index i = 0; i < n; ++i) {
    EXPECT_NEAR(E(i, i), X(i, i), 1e-13 * X(i, i)) << i;
    for (Eigen::Index j = 0; j < n; ++j) {
      if (i != j) {
        EXPECT_EQ(E(i, j), 0.0) << i << "," << j;
      }
    }
  }
}

TEST(Expm, NilpotentIsFinitePolynomial) {
  // Strictly upper triangular N (N^4 = 0): e^N = I + N + N^2/2 + N^3/6 exactly.
  // Entries large enough that the scaling step is used.
  Eigen::MatrixXd N(4, 4);
  N << 0.0, 3.0, -7.0, 2.0,
       0.0, 0.0, 11.0, 5.0,
       0.0, 0.0, 0.0, -4.0,
       0.0, 0.0, 0.0, 0.0;
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(4, 4);
  const Eigen::MatrixXd N2 = N * N, N3 = N2 * N;
  ASSERT_EQ((N3 * N).norm(), 0.0);
  const Eigen::MatrixXd X = I + N + N2 / 2.0 + N3 / 6.0;
  const Eigen::MatrixXd E = expm(N);
  expect_matrix_near(E, X, 1e-13, 1e-13, "nilpotent");
  // The lower triangle stays exactly zero.
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < i; ++j) EXPECT_EQ(E(i, j), 0.0) << i << "," << j;
  }

  // A 2x2 Jordan block with a scale of 1e3: e^{[[0, t],[0, 0]]} = [[1, t],[0, 1]].
  Eigen::MatrixXd J(2, 2);
  J << 0.0, 1e3, 0.0, 0.0;
  Eigen::MatrixXd JX(2, 2);
  JX << 1.0, 1e3, 0.0, 1.0;
  expect_matrix_near(expm(J), JX, 1e-13, 1e-13, "jordan");
}

// Reference: Taylor series of M / 2^k (k chosen so that the norm is <= 1/64)
// to 30 terms, then k squarings, all in long double.
Eigen::MatrixXd expm_taylor_squaring(const Eigen::MatrixXd& M) {
  const long double norm1 = M.cwiseAbs().colwise().sum().maxCoeff();
  int k = 0;
  while (norm1 / std::ldexp(1.0L, k) > 1.0L / 64.0L) ++k;
  const LMat A = M.cast<long double>() / std::ldexp(1.0L, k);
  const Eigen::Index n = M.rows();
  LMat term = LMat::Identity(n, n);
  LMat sum = LMat::Identity(n, n);
  for (int i = 1; i <= 30; ++i) {
    term = (term * A) / static_cast<long double>(i);
    sum += term;
  }
  for (int i = 0; i < k; ++i) sum = sum * sum;
  return sum.cast<double>();
}

TEST(Expm, LargeNormMatchesTaylorWithSquaring) {
  // A fixed non-normal 4x4 with 1-norm ~ 60 (several squarings in expm).
  Eigen::MatrixXd M(4, 4);
  M << -12.0, 7.5, 3.25, -1.0,
       4.0, -20.0, 9.0, 2.5,
       -6.5, 1.0, -8.0, 14.0,
       2.0, -3.0, 5.5, -16.0;
  const Eigen::MatrixXd ref = expm_taylor_squaring(M);
  const Eigen::MatrixXd E = expm(M);
  EXPECT_LT(rel_error(E, ref), 1e-12);

  // Scaled up so that expm must square many times (1-norm ~ 600).
  const Eigen::MatrixXd M10 = 10.0 * M;
  const Eigen::MatrixXd ref10 = expm_taylor_squaring(M10);
  EXPECT_LT(rel_error(expm(M10), ref10), 1e-10);
}

TEST(Expm, HalfSquaredConsistency) {
  // exp(A) = exp(A/2)^2 for several matrices with large norm.
  const double scales[] = {1.0, 8.0, 50.0};
  Eigen::MatrixXd B(3, 3);
  B << 0.3, -1.2, 0.7,
       2.1, -0.4, 1.5,
       -0.9, 0.6, -1.1;
  for (double s : scales) {
    const Eigen::MatrixXd A = s * B;
    const Eigen::MatrixXd E = expm(A);
    const Eigen::MatrixXd H = expm(A / 2.0);
    EXPECT_LT(rel_error(E, H * H), 1e-12 * std::max(1.0, s)) << "scale " << s;
  }
}

TEST(Expm, SymmetricMatchesEigenDecomposition) {
  // exp(Q D Q^T) = Q exp(D) Q^T for an orthogonal Q (a product of two
  // Householder reflections), eigenvalues spread widely.
  auto reflection = [](const Eigen::Vector4d& v) -> Eigen::Matrix4d {
    return Eigen::Matrix4d::Identity() - 2.0 * v * v.transpose() / v.squaredNorm();
  };
  const Eigen::MatrixXd Q = reflection(Eigen::Vector4d(1.0, 2.0, -1.0, 0.5)) *
                            reflection(Eigen::Vector4d(0.0, 1.0, 3.0, -2.0));
  ASSERT_LT((Q.transpose() * Q - Eigen::MatrixXd::Identity(4, 4)).norm(), 1e-14);
  const Eigen::Vector4d lam(-40.0, -5.0, 0.5, 6.0);
  const Eigen::MatrixXd M = Q * lam.asDiagonal() * Q.transpose();
  const Eigen::MatrixXd X = Q * lam.array().exp().matrix().asDiagonal() * Q.transpose();
  EXPECT_LT(rel_error(expm(M), X), 1e-12);
}

// ---------------------------------------------------------------------------
// zoh_discretize against numerical integration.

void generic_system(Eigen::MatrixXd& A, Eigen::MatrixXd& B) {
  A.resize(3, 3);
  A << -1.5, 2.0, 0.3,
       -0.7, -0.2, 1.1,
       0.4, -2.5, -0.9;
  B.resize(3, 2);
  B << 1.0, -0.5,
       0.2, 2.0,
       -1.3, 0.7;
}

TEST(ZohDiscretize, GenericMatchesSimpsonIntegral) {
  Eigen::MatrixXd A, B;
  generic_system(A, B);
  for (double h : {1e-3, 0.1, 0.7}) {
    Eigen::MatrixXd F, G;
    zoh_discretize(A, B, h, F, G);
    ASSERT_EQ(F.rows(), 3);
    ASSERT_EQ(F.cols(), 3);
    ASSERT_EQ(G.rows(), 3);
    ASSERT_EQ(G.cols(), 2);
    EXPECT_LT(rel_error(F, expm(A * h)), 1e-14) << h;

    // Composite Simpson on e^{A t} B over [0, h] with 2000 panels.
    const int panels = 2000;
    const double dt = h / panels;
    Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(3, 2);
    for (int i = 0; i <= panels; ++i) {
      const double w = (i == 0 || i == panels) ? 1.0 : (i % 2 == 1 ? 4.0 : 2.0);
      sum += w * expm(A * (dt * i)) * B;
    }
    const Eigen::MatrixXd Gs = sum * (dt / 3.0);
    EXPECT_LT(rel_error(G, Gs), 1e-12) << h;
    expect_matrix_near(G, Gs, 1e-10, 1e-12 * Gs.norm(), "G h=" + format_value(h));
  }
}

TEST(ZohDiscretize, RejectsNonPositivePeriod) {
  Eigen::MatrixXd A, B, F, G;
  generic_system(A, B);
  for (double h : {0.0, -1e-3, std::numeric_limits<double>::quiet_NaN(),
                   std::numeric_limits<double>::infinity()}) {
    try {
      zoh_discretize(A, B, h, F, G);
      ADD_FAILURE() << "no throw for h = " << h;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find("h_s"), std::string::npos) << e.what();
    }
  }
}

// ---------------------------------------------------------------------------
// The exact discrete model reproduces the continuous response.

// x' = A x + B u with constant u over [0, h], classical RK4 with `steps`
// substeps in long double.
LVec rk4(const LMat& A, const LMat& B, const LVec& x0, const LVec& u, long double h, int steps) {
  const long double dt = h / steps;
  LVec x = x0;
  const LVec bu = B * u;
  for (int i = 0; i < steps; ++i) {
    const LVec k1 = A * x + bu;
    const LVec k2 = A * (x + 0.5L * dt * k1) + bu;
    const LVec k3 = A * (x + 0.5L * dt * k2) + bu;
    const LVec k4 = A * (x + dt * k3) + bu;
    x += dt / 6.0L * (k1 + 2.0L * k2 + 2.0L * k3 + k4);
  }
  return x;
}

TEST(ZohDiscretize, ReproducesContinuousResponseMassDamper) {
  struct Case {
    double m, c, h, p0, v0, u;
  };
  const Case cases[] = {
      {4.0, 40.0, 125e-6, 1e-4, 2e-3, 5.0},
      {4.0, 40.0, 0.05, -3e-4, 1e-2, 30.0},
      {1.0, 0.0, 0.01, 0.0, 0.0, 1.0},
      {10.0, 1000.0, 0.02, 1e-3, -0.5, -200.0},
  };
  for (const Case& cs : cases) {
    MassDamperParams p;
    p.mass_kg = cs.m;
    p.damping_n_s_per_m = cs.c;
    const DiscreteMassDamper d = discretize(p, cs.h);
    const Eigen::Vector2d x0(cs.p0, cs.v0);
    const Eigen::Vector2d xd = d.F * x0 + d.G * cs.u;
    LMat A = mass_damper_A(p).cast<long double>();
    LMat B = mass_damper_B(p).cast<long double>();
    LVec u(1);
    u << cs.u;
    const Eigen::Vector2d xc = rk4(A, B, x0.cast<long double>(), u, cs.h, 10000).cast<double>();
    const std::string what = "m=" + format_value(cs.m) + " c=" + format_value(cs.c) + " h=" + format_value(cs.h);
    expect_matrix_near(xd, xc, 1e-12, 1e-13 * xc.norm(), what);
    // The increment over the period, which is what the dynamics contribute.
    const Eigen::Vector2d dd = xd - x0, dc = xc - x0;
    EXPECT_LT((dd - dc).norm(), 1e-9 * dc.norm()) << what;
  }
}

TEST(ZohDiscretize, ReproducesContinuousResponseGeneric) {
  Eigen::MatrixXd A, B;
  generic_system(A, B);
  const double h = 0.4;
  Eigen::MatrixXd F, G;
  zoh_discretize(A, B, h, F, G);
  const Eigen::Vector3d x0(0.5, -1.0, 2.0);
  const Eigen::Vector2d u(1.5, -0.75);
  const Eigen::VectorXd xd = F * x0 + G * u;
  const Eigen::VectorXd xc =
      rk4(A.cast<long double>(), B.cast<long double>(), x0.cast<long double>(), u.cast<long double>(), h, 10000)
          .cast<double>();
  EXPECT_LT((xd - xc).norm(), 1e-12 * xc.norm());
}

// ---------------------------------------------------------------------------
// Eq. 17.

TEST(ProcessNoise, IsSigmaSquaredGGt) {
  MassDamperParams p;
  const DiscreteMassDamper d = discretize(p, 125e-6);
  for (double sigma : {0.0, 0.02, 1.0, 37.5}) {
    const Eigen::Matrix2d Q = process_noise(d, sigma);
    const Eigen::Matrix2d X = sigma * sigma * d.G * d.G.transpose();
    for (int i = 0; i < 2; ++i) {
      for (int j = 0; j < 2; ++j) {
        EXPECT_NEAR(Q(i, j), X(i, j), 1e-15 * std::fabs(X(i, j))) << sigma << " " << i << j;
      }
    }
    EXPECT_EQ(Q(0, 1), Q(1, 0));
    // Rank one: determinant zero relative to the diagonal product.
    EXPECT_LE(std::fabs(Q.determinant()), 1e-12 * std::fabs(Q(0, 0) * Q(1, 1)));
    EXPECT_GE(Q(0, 0), 0.0);
    EXPECT_GE(Q(1, 1), 0.0);
  }
  // Explicit numbers for the configured axis: Q(1,1) = sigma^2 G(1)^2.
  const Eigen::Matrix2d Q = process_noise(d, 0.02);
  EXPECT_NEAR(Q(1, 1), 4e-4 * d.G(1) * d.G(1), 1e-15 * Q(1, 1));
  EXPECT_NEAR(Q(0, 1), 4e-4 * d.G(0) * d.G(1), 1e-15 * Q(0, 1));
}

TEST(ProcessNoise, RejectsBadSigma) {
  const DiscreteMassDamper d = discretize(MassDamperParams{}, 1e-3);
  for (double s : {-0.1, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    try {
      process_noise(d, s);
      ADD_FAILURE() << "no throw for sigma = " << s;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find("sigma_force_n"), std::string::npos) << e.what();
    }
  }
}

// ---------------------------------------------------------------------------
// Validation.

void expect_config_error(const MassDamperParams& p, double h, const std::string& field) {
  try {
    discretize(p, h);
    ADD_FAILURE() << "no throw; expected one naming " << field;
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << "message: " << e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "wrong exception type: " << e.what();
  }
}

TEST(MassDamperValidation, BadParametersThrowNamingTheField) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  MassDamperParams p;

  p = MassDamperParams{};
  p.mass_kg = 0.0;
  expect_config_error(p, 1e-3, "plant.mass_kg");
  p.mass_kg = -1.0;
  expect_config_error(p, 1e-3, "plant.mass_kg");
  p.mass_kg = nan;
  expect_config_error(p, 1e-3, "plant.mass_kg");
  p.mass_kg = inf;
  expect_config_error(p, 1e-3, "plant.mass_kg");

  p = MassDamperParams{};
  p.damping_n_s_per_m = -1e-9;
  expect_config_error(p, 1e-3, "plant.damping_n_s_per_m");
  p.damping_n_s_per_m = nan;
  expect_config_error(p, 1e-3, "plant.damping_n_s_per_m");
  p.damping_n_s_per_m = inf;
  expect_config_error(p, 1e-3, "plant.damping_n_s_per_m");

  p = MassDamperParams{};
  expect_config_error(p, 0.0, "h_encoder_s");
  expect_config_error(p, -125e-6, "h_encoder_s");
  expect_config_error(p, nan, "h_encoder_s");
  expect_config_error(p, inf, "h_encoder_s");
}

TEST(MassDamperValidation, MessageCarriesValueAndPrefix) {
  MassDamperParams p;
  p.mass_kg = -2.5;
  try {
    p.validate("estimator.plant");
    FAIL() << "no throw";
  } catch (const ConfigError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("estimator.plant.mass_kg"), std::string::npos) << msg;
    EXPECT_NE(msg.find("-2.5"), std::string::npos) << msg;
  }
  // A ConfigError is a std::invalid_argument.
  EXPECT_THROW(p.validate(), std::invalid_argument);
  // Good parameters pass, including zero damping.
  MassDamperParams ok;
  ok.damping_n_s_per_m = 0.0;
  EXPECT_NO_THROW(ok.validate());
}

}  // namespace
}  // namespace poi_motion
