// Tests of the learning core of seed 001: transfer-function algebra and
// lifted operators (lti.hpp), rational-basis ILC (rbf_ilc.hpp) against a
// dense N x N oracle built straight from Appendix A, convergence on a plant
// that lies in the model class, unstable-denominator handling, norm-optimal
// ILC by CG against a dense Cholesky solve, and the configuration errors.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "poi_motion/control/pid.hpp"
#include "poi_motion/control/trajectory.hpp"
#include "poi_motion/learning/lti.hpp"
#include "poi_motion/learning/norm_optimal_ilc.hpp"
#include "poi_motion/learning/rbf_ilc.hpp"
#include "poi_motion/model.hpp"
#include "poi_motion/validation.hpp"

namespace poi_motion {
namespace {

using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;

constexpr double kH = 1.25e-4;  // 8 kHz

// ---------------------------------------------------------------------------
// Independent helpers (no lti.hpp inside).

// Impulse response of b / a by long division in long double (the 8 kHz loop
// models have poles clustered near z = 1; in double the recursion itself
// loses ~1e-8): g[k] = (b[k] - sum_{m>=1} a[m] g[k-m]) / a[0].
std::vector<double> impulse_by_division(const Polynomial& b, const Polynomial& a, int n) {
  std::vector<long double> g(static_cast<std::size_t>(n), 0.0L);
  for (int k = 0; k < n; ++k) {
    long double acc = k < static_cast<int>(b.size()) ? b[static_cast<std::size_t>(k)] : 0.0L;
    for (int m = 1; m < static_cast<int>(a.size()) && m <= k; ++m)
      acc -= static_cast<long double>(a[static_cast<std::size_t>(m)]) * g[static_cast<std::size_t>(k - m)];
    g[static_cast<std::size_t>(k)] = acc / a[0];
  }
  return std::vector<double>(g.begin(), g.end());
}

// Lower-triangular Toeplitz matrix of g (the lifted causal operator).
Mat toeplitz(const std::vector<double>& g, int n) {
  Mat t = Mat::Zero(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j <= i; ++j) t(i, j) = j < i + 1 && i - j < static_cast<int>(g.size()) ? g[static_cast<std::size_t>(i - j)] : 0.0;
  return t;
}

Mat toeplitz_tf(const Polynomial& b, const Polynomial& a, int n) { return toeplitz(impulse_by_division(b, a, n), n); }

Vec to_vec(const std::vector<double>& v) { return Eigen::Map<const Vec>(v.data(), static_cast<Eigen::Index>(v.size())); }
std::vector<double> to_std(const Vec& v) { return std::vector<double>(v.data(), v.data() + v.size()); }

double rel_err(const Vec& a, const Vec& b) { return (a - b).norm() / std::max(b.norm(), 1e-300); }
double rel_err(const std::vector<double>& a, const std::vector<double>& b) { return rel_err(to_vec(a), to_vec(b)); }

std::vector<double> white(std::size_t n, std::mt19937_64& gen, double sigma = 1.0) {
  std::normal_distribution<double> nd(0.0, sigma);
  std::vector<double> v(n);
  for (double& x : v) x = nd(gen);
  return v;
}

// Random stable TF of the given order (real poles and one complex pair).
TransferFunction random_stable_tf(std::mt19937_64& gen, int order) {
  std::uniform_real_distribution<double> ud(-0.9, 0.9);
  Polynomial a{1.0};
  int k = 0;
  if (order >= 2) {
    const double r = 0.5 + 0.4 * std::fabs(ud(gen)), phi = 0.3 + std::fabs(ud(gen));
    a = poly_multiply(a, {1.0, -2.0 * r * std::cos(phi), r * r});
    k = 2;
  }
  for (; k < order; ++k) a = poly_multiply(a, {1.0, -ud(gen)});
  Polynomial b(static_cast<std::size_t>(order) + 1);
  for (double& c : b) c = ud(gen);
  return TransferFunction{b, a};
}

// ---------------------------------------------------------------------------
// The flexible two-mass system used for the "exact model" and oracle cases.
//
// Motor mass m1, load mass m2, spring k, damper c between them; the force acts
// on the motor, the point of interest is the load.  Continuous time,
//   f = (m1 + m2) s^2 z + m1 m2 s^4 z / (c s + k)   (ideal feedforward of the load).
// With the backward difference s -> D / h, D = 1 - z^-1, and one sample of
// delay, we *define* the sampled plant as
//   P = h^2 z^-1 B* / (D^2 [(m1 + m2) B* + A*]),  A* = (m1 m2 / (h^2 k)) D^2,  B* = 1 + (c / (h k)) D,
// so that with x = D^2 r / h^2 the feedforward f = (Ka + A*/B*) T_1 x gives
// P f = r exactly: the ideal feedforward lies in the seed's n_theta = 5 class
// (theta = (dKa, dKa theta4, theta3, theta4, 0) when Ka is fixed at Ka0 = m1 + m2 - dKa).
struct TwoMass {
  double m1 = 2.0, m2 = 0.5;
  double f_mode_hz = 300.0, zeta = 0.03;
  double k() const {
    const double w = 2.0 * M_PI * f_mode_hz;
    return w * w * m1 * m2 / (m1 + m2);
  }
  double c() const { return 2.0 * zeta * 2.0 * M_PI * f_mode_hz * m1 * m2 / (m1 + m2); }
  double theta3() const { return m1 * m2 / (kH * kH * k()); }
  double theta4() const { return c() / (kH * k()); }
  TransferFunction plant() const {
    const Polynomial d = backward_difference(1), d2 = backward_difference(2);
    const Polynomial bstar = poly_add({1.0}, poly_scale(d, theta4()));
    const Polynomial bracket = poly_add(poly_scale(bstar, m1 + m2), poly_scale(d2, theta3()));
    return TransferFunction{poly_scale(poly_multiply({0.0, 1.0}, bstar), kH * kH), poly_multiply(d2, bracket)};
  }
  Vec theta_star(double dka) const {
    Vec t(5);
    t << dka, dka * theta4(), theta3(), theta4(), 0.0;
    return t;
  }
};

PidGains loop_gains(double mass) {
  const double wc = 2.0 * M_PI * 30.0;
  PidGains g;
  g.kp_n_per_m = mass * wc * wc / std::sqrt(3.0);
  g.kd_n_s_per_m = g.kp_n_per_m * std::sqrt(3.0) / wc;
  g.ki_n_per_m_s = g.kp_n_per_m * wc / 10.0;
  g.derivative_tau_s = 1.0 / (2.0 * M_PI * 300.0);
  g.integral_limit_n = 1e12;
  g.output_min_n = -1e12;
  g.output_max_n = 1e12;
  return g;
}

// Sampled reference of a jerk-limited move 0 -> dist and back, and its
// discrete derivatives v = D r / h, x = D^2 r / h^2.
struct Reference {
  std::vector<double> r, v, x;
};
Reference make_reference(int n, double dist, double t_back, double j_max = 2e4) {
  JerkLimits lim;
  lim.v_max_m_per_s = 0.1;
  lim.a_max_m_per_s2 = 20.0;
  lim.j_max_m_per_s3 = j_max;
  const JerkLimitedTrajectory go = JerkLimitedTrajectory::plan(0.0, dist, lim);
  const JerkLimitedTrajectory back = JerkLimitedTrajectory::plan(dist, 0.0, lim);
  const double t0 = 50 * kH;
  Reference ref;
  ref.r.resize(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) {
    const double t = k * kH;
    ref.r[static_cast<std::size_t>(k)] = t < t_back ? go.at(t - t0).p_m : back.at(t - t_back).p_m;
  }
  ref.v.assign(ref.r.size(), 0.0);
  ref.x.assign(ref.r.size(), 0.0);
  for (std::size_t k = 1; k < ref.r.size(); ++k) ref.v[k] = (ref.r[k] - ref.r[k - 1]) / kH;
  for (std::size_t k = 1; k < ref.r.size(); ++k) ref.x[k] = (ref.v[k] - ref.v[k - 1]) / kH;
  return ref;
}

// ---------------------------------------------------------------------------
// lti.hpp

TEST(Lti, PolynomialAlgebraAndRoots) {
  EXPECT_EQ(poly_multiply({1.0, 2.0}, {3.0, 0.0, -1.0}), (Polynomial{3.0, 6.0, -1.0, -2.0}));
  EXPECT_EQ(poly_add({1.0, 2.0}, {0.5}), (Polynomial{1.5, 2.0}));
  EXPECT_EQ(backward_difference(2), (Polynomial{1.0, -2.0, 1.0}));
  EXPECT_EQ(poly_trim({1.0, 0.0, 0.0}), (Polynomial{1.0}));
  EXPECT_TRUE(poly_is_zero({0.0, 0.0}));

  // (1 - 0.5 z^-1)(1 + 0.25 z^-1)(1 - 1.6 cos(1) z^-1 + 0.64 z^-2): roots 0.5, -0.25, 0.8 e^{+-j}.
  const Polynomial p = poly_multiply(poly_multiply({1.0, -0.5}, {1.0, 0.25}),
                                     {1.0, -1.6 * std::cos(1.0), 0.64});
  std::vector<std::complex<double>> r = poly_roots(p);
  ASSERT_EQ(r.size(), 4u);
  std::sort(r.begin(), r.end(), [](auto a, auto b) { return a.real() < b.real(); });
  EXPECT_NEAR(r[0].real(), -0.25, 1e-13);
  EXPECT_NEAR(std::abs(r[1]), 0.8, 1e-13);
  EXPECT_NEAR(std::abs(r[2]), 0.8, 1e-13);
  EXPECT_NEAR(r[3].real(), 0.5, 1e-13);
  EXPECT_NEAR(max_root_modulus(p), 0.8, 1e-13);
  EXPECT_TRUE(is_stable(p));
  EXPECT_FALSE(is_stable(p, 0.7));
  // A root at the origin (trailing zero) and one at infinity (leading zero).
  EXPECT_EQ(poly_roots({1.0, 0.0}).size(), 1u);
  EXPECT_DOUBLE_EQ(max_root_modulus({1.0, 0.0}), 0.0);
  EXPECT_TRUE(std::isinf(max_root_modulus({0.0, 1.0})));
  EXPECT_FALSE(is_stable({0.0, 1.0}));
  EXPECT_FALSE(is_stable({1.0, -1.0}));   // integrator: on the circle
  EXPECT_FALSE(is_stable({1.0, -2.5}));   // root at 2.5
  EXPECT_TRUE(is_stable({3.0}));
}

TEST(Lti, ApplyAndTransposeMatchDenseToeplitz) {
  std::mt19937_64 gen(11);
  const int n = 400;
  for (int order : {0, 1, 3, 6}) {
    const TransferFunction g = random_stable_tf(gen, order);
    const Mat t = toeplitz_tf(g.b, g.a, n);
    const std::vector<double> x = white(n, gen), y = white(n, gen);
    const double e1 = rel_err(apply_tf(g, x), to_std(t * to_vec(x)));
    const double e2 = rel_err(apply_tf_transpose(g, y), to_std(t.transpose() * to_vec(y)));
    const double e3 = rel_err(impulse_response(g, n), impulse_by_division(g.b, g.a, n));
    std::printf("[ measured ] order %d, N %d: filter vs dense Toeplitz %.2e, transpose %.2e, impulse %.2e\n", order,
                n, e1, e2, e3);
    EXPECT_LE(e1, 1e-12);
    EXPECT_LE(e2, 1e-12);
    EXPECT_LE(e3, 1e-12);
  }
  // advance / time_advance_transpose are the shift matrices.
  const std::vector<double> x{1, 2, 3, 4, 5};
  EXPECT_EQ(time_advance(x, 2), (std::vector<double>{3, 4, 5, 0, 0}));
  EXPECT_EQ(time_advance_transpose(x, 2), (std::vector<double>{0, 0, 1, 2, 3}));
}

TEST(Lti, AdjointIdentity) {
  std::mt19937_64 gen(12);
  const std::size_t n = 20000;
  const TransferFunction g = random_stable_tf(gen, 5);
  const std::vector<double> x = white(n, gen), y = white(n, gen);
  const std::vector<double> gx = apply_tf(g, x), gty = apply_tf_transpose(g, y);
  double lhs = 0.0, rhs = 0.0, scale = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    lhs += gx[k] * y[k];
    rhs += x[k] * gty[k];
    scale += std::fabs(gx[k] * y[k]);
  }
  std::printf("[ measured ] <G x, y> - <x, G^T y> = %.2e (relative to sum |.| %.2e)\n", lhs - rhs,
              std::fabs(lhs - rhs) / scale);
  EXPECT_LE(std::fabs(lhs - rhs), 1e-12 * scale);
  const std::vector<double> ax = time_advance(x, 7), aty = time_advance_transpose(y, 7);
  double l2 = 0.0, r2 = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    l2 += ax[k] * y[k];
    r2 += x[k] * aty[k];
  }
  EXPECT_NEAR(l2, r2, 1e-12 * scale);
}

TEST(Lti, PidTransferFunctionEqualsPidUpdate) {
  std::mt19937_64 gen(13);
  std::vector<PidGains> cases;
  PidGains full = loop_gains(4.0);
  cases.push_back(full);
  PidGains no_tau = full;
  no_tau.derivative_tau_s = 0.0;
  cases.push_back(no_tau);
  PidGains no_i = full;
  no_i.ki_n_per_m_s = 0.0;
  cases.push_back(no_i);
  PidGains p_only;
  p_only.kp_n_per_m = 7.0;
  cases.push_back(p_only);
  const int n = 3000;
  for (const PidGains& g : cases) {
    const TransferFunction tf = pid_transfer_function(g, kH);
    const std::vector<double> h = impulse_response(tf, n);
    const std::vector<double> in = white(n, gen);
    const std::vector<double> tf_out = apply_tf(tf, in);
    Pid pid(g, kH), pid2(g, kH);
    pid.update(0.0);  // the first update skips the derivative kick (see lti.hpp)
    pid2.update(0.0);
    double worst = 0.0, worst2 = 0.0, hmax = 0.0, omax = 0.0;
    for (int k = 0; k < n; ++k) {
      const double u = pid.update(k == 0 ? 1.0 : 0.0);
      const double u2 = pid2.update(in[static_cast<std::size_t>(k)]);
      worst = std::max(worst, std::fabs(u - h[static_cast<std::size_t>(k)]));
      worst2 = std::max(worst2, std::fabs(u2 - tf_out[static_cast<std::size_t>(k)]));
      hmax = std::max(hmax, std::fabs(h[static_cast<std::size_t>(k)]));
      omax = std::max(omax, std::fabs(tf_out[static_cast<std::size_t>(k)]));
    }
    std::printf("[ measured ] PID TF (kp %.3g, ki %.3g, kd %.3g, tau %.3g): impulse response gap %.2e, "
                "random input gap %.2e (relative)\n",
                g.kp_n_per_m, g.ki_n_per_m_s, g.kd_n_s_per_m, g.derivative_tau_s, worst / hmax, worst2 / omax);
    EXPECT_LE(worst, 1e-12 * hmax);
    EXPECT_LE(worst2, 1e-12 * omax);
  }
  // Sign: a positive error (z_hat > r) gives a negative force.
  EXPECT_LT(impulse_response(pid_transfer_function(full, kH), 1)[0], 0.0);
  EXPECT_GT(impulse_response(pid_controller(full, kH), 1)[0], 0.0);
}

// Mass-damper (model.hpp, exact ZOH) as a TF: C (zI - F)^-1 G.
TransferFunction mass_damper_tf(const DiscreteMassDamper& d) {
  const double tr = d.F.trace(), det = d.F.determinant();
  return TransferFunction{{0.0, d.G(0), d.F(0, 1) * d.G(1) - d.F(1, 1) * d.G(0)}, {1.0, -tr, det}};
}

TEST(Lti, ProcessSensitivityMatchesSimulatedLoop) {
  MassDamperParams mp;
  mp.mass_kg = 4.0;
  mp.damping_n_s_per_m = 40.0;
  const DiscreteMassDamper d = discretize(mp, kH);
  const PidGains gains = loop_gains(mp.mass_kg);
  const TransferFunction p = mass_damper_tf(d);
  const TransferFunction c = pid_controller(gains, kH);
  const TransferFunction sp = process_sensitivity(p, c), s = sensitivity(p, c);
  ASSERT_TRUE(is_stable(sp.a)) << max_root_modulus(sp.a);

  const int n = 4000;
  std::mt19937_64 gen(14);
  const std::vector<double> f = white(n, gen, 1.0);
  const Reference ref = make_reference(n, 1e-3, 0.3);
  // Simulate the sampled loop: y_k = C x_k, u_k = pid(y_k - r_k) + f_k, x_{k+1} = F x_k + G u_k.
  auto simulate = [&](const std::vector<double>& r, const std::vector<double>& ff) {
    Pid pid(gains, kH);
    Eigen::Vector2d x = Eigen::Vector2d::Zero();
    std::vector<double> e(static_cast<std::size_t>(n));
    for (int k = 0; k < n; ++k) {
      const double y = x(0);
      e[static_cast<std::size_t>(k)] = r[static_cast<std::size_t>(k)] - y;
      const double u = pid.update(y - r[static_cast<std::size_t>(k)]) + ff[static_cast<std::size_t>(k)];
      x = d.F * x + d.G * u;
    }
    return e;
  };
  const std::vector<double> zero(static_cast<std::size_t>(n), 0.0);
  const std::vector<double> e_f = simulate(zero, f);       // e = -S P f
  const std::vector<double> e_r = simulate(ref.r, zero);   // e = S r
  std::vector<double> sp_f = apply_tf(sp, f);
  for (double& v : sp_f) v = -v;
  const double g1 = rel_err(e_f, sp_f), g2 = rel_err(e_r, apply_tf(s, ref.r));
  std::printf("[ measured ] simulated loop vs built TF: S P %.2e, S %.2e (relative 2-norm)\n", g1, g2);
  // The simulation (state space and Pid in double, e = r - y a small
  // difference of large numbers for the S case) is the less accurate side;
  // the TF side is checked against a long-double Toeplitz oracle below.
  EXPECT_LE(g1, 1e-8);
  EXPECT_LE(g2, 1e-7);
  const int nd = 1500;
  const std::vector<double> fd(f.begin(), f.begin() + nd);
  const double g0 = rel_err(apply_tf(sp, fd), to_std(toeplitz_tf(sp.b, sp.a, nd) * to_vec(fd)));
  std::printf("[ measured ] S P filter vs long-double Toeplitz oracle: %.2e\n", g0);
  EXPECT_LE(g0, 1e-11);

  // Inferential S P^z against the series connection of S and P^z.
  const TwoMass tm;
  const TransferFunction pz = tm.plant();
  const TransferFunction gi = inferential_process_sensitivity(p, pz, c);
  const double g3 = rel_err(impulse_response(gi, 3000), impulse_response(series(sensitivity(p, c), pz), 3000));
  const TransferFunction same = inferential_process_sensitivity(pz, pz, c);
  const double g4 = rel_err(impulse_response(same, 3000), impulse_response(process_sensitivity(pz, c), 3000));
  std::printf("[ measured ] inferential S P^z vs series: %.2e; shared-denominator form: %.2e\n", g3, g4);
  EXPECT_LE(g3, 1e-9);
  EXPECT_LE(g4, 1e-12);
}

// ---------------------------------------------------------------------------
// Dense oracle of the RBF-ILC update: lifted N x N matrices built from
// impulse responses, the formulas of Appendix A (kAppendixA, with the
// lifted-exact placement of B^-1 documented in rbf_ilc.hpp) and of (N2)
// (kGaussNewton) evaluated literally, with the same stability halving.

struct DenseOracle {
  int n = 0;
  RbfIlcParams prm;
  Mat g;                       // lifted model
  std::vector<Mat> xa, xb;     // lifted xi_i^A, xi_i^B
  Vec x, v, e, fj;

  DenseOracle(const RbfIlcParams& p, const std::vector<double>& r_dot, const std::vector<double>& r_ddot,
              const std::vector<double>& f_applied, const std::vector<double>& err)
      : n(static_cast<int>(r_ddot.size())), prm(p) {
    g = toeplitz_tf(p.model.b, p.model.a, n);
    for (std::size_t i = 0; i < p.basis.xi_a.size(); ++i) {
      xa.push_back(toeplitz(p.basis.xi_a[i], n));
      xb.push_back(toeplitz(p.basis.xi_b[i], n));
    }
    // T: advance by n_a samples (upper shift).
    const int na = p.advance_samples;
    Mat t = Mat::Zero(n, n);
    for (int k = 0; k + na < n; ++k) t(k, k + na) = 1.0;
    x = t * to_vec(r_ddot);
    v = t * to_vec(r_dot);
    e = to_vec(err);
    fj = to_vec(f_applied);
  }

  Vec m(const Vec& w) const { return prm.w_e * (g.transpose() * (g * w)) + (prm.w_f + prm.w_df) * w; }

  Polynomial bpoly(const Vec& th) const {
    Polynomial b = prm.basis.xi_b[0];
    for (int i = 1; i < static_cast<int>(prm.basis.xi_b.size()); ++i)
      b = poly_add(b, poly_scale(prm.basis.xi_b[static_cast<std::size_t>(i)], th(i - 1)));
    return b;
  }

  // Returns p after k_max inner iterations from p0 (theta, [Kv, Ka]).
  Vec run(Vec p, double kv, double ka, int* halvings_total) const {
    const int nth = static_cast<int>(prm.basis.xi_a.size()) - 1;
    const bool learn = prm.learn_kv_ka;
    const int np = nth + (learn ? 2 : 0);
    const Vec c = prm.w_e * (g.transpose() * (e + g * fj)) + prm.w_df * fj;
    *halvings_total = 0;
    for (int k = 1; k <= prm.k_max; ++k) {
      const Vec th = p.head(nth);
      Mat am = xa[0];
      Mat bm = xb[0];
      for (int i = 1; i <= nth; ++i) {
        am += th(i - 1) * xa[static_cast<std::size_t>(i)];
        bm += th(i - 1) * xb[static_cast<std::size_t>(i)];
      }
      const Mat binv = toeplitz_tf({1.0}, bpoly(th), n);  // B(theta°)^-1 lifted
      // (A.4): Jac_i = B^-1 Psi^A_i x - A B^-2 Psi^B_i x;  Jac_Kv = v, Jac_Ka = x.
      Mat jac(n, np);
      for (int i = 1; i <= nth; ++i)
        jac.col(i - 1) = binv * (xa[static_cast<std::size_t>(i)] * x) -
                         am * (binv * (binv * (xb[static_cast<std::size_t>(i)] * x)));
      if (learn) {
        jac.col(nth) = v;
        jac.col(nth + 1) = x;
      }
      Mat mjac(n, np);
      for (int i = 0; i < np; ++i) mjac.col(i) = m(jac.col(i));
      Mat lhs(np, np);
      Vec rhs(np);
      const bool appendix_a = prm.iteration == RbfInnerIteration::kAppendixA;
      if (appendix_a) {
        // (A.1)-(A.3), lifted-exact placement: (Jac^T Gamma) p = Jac^T gamma.
        const Vec d = c - m(kv * v + ka * x);
        Mat gamma(n, np);
        for (int i = 1; i <= nth; ++i)
          gamma.col(i - 1) = m(binv * (xa[static_cast<std::size_t>(i)] * x)) - binv * (xb[static_cast<std::size_t>(i)] * d);
        if (learn) {
          gamma.col(nth) = m(v);
          gamma.col(nth + 1) = m(x);
        }
        Vec gam = binv * (xb[0] * d) - m(binv * (xa[0] * x));
        if (learn) gam += m(kv * v + ka * x);
        lhs = jac.transpose() * gamma;
        rhs = jac.transpose() * gam - lhs * p;  // step form
      } else {
        // (N2): (Jac^T M Jac) Delta = Jac^T (c - M f°).
        const Vec f0 = kv * v + ka * x + am * (binv * x);
        lhs = jac.transpose() * mjac;
        rhs = jac.transpose() * (c - m(f0));
      }
      // Frozen parameters (identically zero regressor), equilibration, solve.
      std::vector<int> act;
      for (int i = 0; i < np; ++i)
        if (jac.col(i).dot(mjac.col(i)) > 0.0) act.push_back(i);
      const int na = static_cast<int>(act.size());
      Mat ls(na, na);
      Vec bs(na), sc(na);
      for (int r = 0; r < na; ++r) sc(r) = 1.0 / std::sqrt(jac.col(act[r]).dot(mjac.col(act[r])));
      for (int r = 0; r < na; ++r) {
        bs(r) = sc(r) * rhs(act[r]);
        for (int q = 0; q < na; ++q) ls(r, q) = sc(r) * lhs(act[r], act[q]) * sc(q);
      }
      const Vec y = ls.fullPivLu().solve(bs);
      Vec delta = Vec::Zero(np);
      for (int r = 0; r < na; ++r) delta(act[r]) = sc(r) * y(r);
      int h = 0;
      while (!is_stable(bpoly((p + delta).head(nth)), prm.max_pole_modulus) && h < prm.max_step_halvings) {
        delta *= 0.5;
        ++h;
      }
      if (!is_stable(bpoly((p + delta).head(nth)), prm.max_pole_modulus)) break;
      *halvings_total += h;
      p += delta;
      if (learn) {
        kv = p(nth);
        ka = p(nth + 1);
      }
    }
    return p;
  }
};

struct OracleCase {
  RbfIlcParams prm;
  std::vector<double> r_dot, r_ddot, f, e;
  FeedforwardParameters p0;
};

void check_against_oracle(const char* name, const OracleCase& oc, double tol) {
  for (RbfInnerIteration it : {RbfInnerIteration::kAppendixA, RbfInnerIteration::kGaussNewton}) {
    RbfIlcParams prm = oc.prm;
    prm.iteration = it;
    const RbfIlc ilc(prm);
    const auto t0 = std::chrono::steady_clock::now();
    const RbfIlcResult res = ilc.update(oc.r_dot, oc.r_ddot, oc.f, oc.e, oc.p0);
    const auto t1 = std::chrono::steady_clock::now();
    const DenseOracle dense(prm, oc.r_dot, oc.r_ddot, oc.f, oc.e);
    const int nth = static_cast<int>(ilc.n_theta());
    Vec p0(static_cast<Eigen::Index>(ilc.n_parameters()));
    p0.head(nth) = oc.p0.theta;
    if (prm.learn_kv_ka) {
      p0(nth) = oc.p0.kv_n_s_per_m;
      p0(nth + 1) = oc.p0.ka_kg;
    }
    int halvings = 0;
    const Vec pd = dense.run(p0, oc.p0.kv_n_s_per_m, oc.p0.ka_kg, &halvings);
    const auto t2 = std::chrono::steady_clock::now();
    Vec pf(p0.size());
    pf.head(nth) = res.next.theta;
    if (prm.learn_kv_ka) {
      pf(nth) = res.next.kv_n_s_per_m;
      pf(nth + 1) = res.next.ka_kg;
    }
    // Worst component among those that are not negligible (a parameter whose
    // optimum is 0, like theta_5 of the two-mass case, has no relative error).
    double worst_comp = 0.0;
    const double pmax = pd.cwiseAbs().maxCoeff();
    for (Eigen::Index i = 0; i < pd.size(); ++i)
      if (std::fabs(pd(i)) > 1e-3 * pmax)
        worst_comp = std::max(worst_comp, std::fabs(pf(i) - pd(i)) / std::fabs(pd(i)));
    const double rel = rel_err(pf, pd);
    const double step0 = rel_err(p0, pd);
    double rcond = 1.0;
    for (const RbfInnerDiagnostics& d : res.iterations) rcond = std::min(rcond, d.rcond);
    std::printf("[ measured ] oracle %s, %s, N %d, n_p %d, k_max %d: |theta_filter - theta_dense| / |theta_dense| = "
                "%.2e (worst component %.2e; |theta_0 - theta_dense| / |theta_dense| = %.2e), status %s, "
                "min rcond %.1e, halvings %d/%d, J %.4g -> %.4g, filter %.3f s, dense %.3f s\n",
                name, it == RbfInnerIteration::kAppendixA ? "AppendixA" : "GaussNewton", dense.n,
                static_cast<int>(p0.size()), prm.k_max, rel, worst_comp, step0, to_string(res.status), rcond,
                res.halved_steps, halvings, res.cost_initial, res.cost_final,
                std::chrono::duration<double>(t1 - t0).count(), std::chrono::duration<double>(t2 - t1).count());
    EXPECT_EQ(res.status, RbfIlcStatus::kOk) << name;
    EXPECT_EQ(res.halved_steps > 0, halvings > 0) << name;
    EXPECT_EQ(static_cast<int>(res.iterations.size()), prm.k_max);
    EXPECT_GT(step0, 1e-3) << "the update should move theta";
    EXPECT_LE(rel, tol) << name;
    EXPECT_LE(worst_comp, 100 * tol) << name;
    EXPECT_TRUE(ilc.is_stable(res.next.theta));
  }
}

TEST(RbfIlcOracle, RandomRationalProblem) {
  std::mt19937_64 gen(21);
  std::uniform_real_distribution<double> ud(-1.0, 1.0);
  OracleCase oc;
  oc.prm.model = random_stable_tf(gen, 4);
  // n_theta = 4: two A-only, one B-only, one in both; random short polynomials.
  RationalBasis b;
  b.xi_a = {{0.3, -0.1}, {1.0, 0.2 * ud(gen)}, {0.0, 1.0, ud(gen)}, {0.0}, {0.5, 0.5}};
  b.xi_b = {{1.0, 0.1}, {0.0}, {0.0}, {0.0, 0.3 * ud(gen), 0.2}, {0.0, 0.2}};
  oc.prm.basis = b;
  oc.prm.learn_kv_ka = true;
  oc.prm.w_e = 2.0;
  oc.prm.w_f = 0.05;
  oc.prm.w_df = 0.1;
  oc.prm.k_max = 6;
  oc.prm.advance_samples = 2;
  const std::size_t n = 600;
  // Smooth excitation (low-pass filtered noise) so that the regressors differ.
  const TransferFunction lp{{0.05}, {1.0, -0.95}};
  oc.r_ddot = apply_tf(lp, white(n, gen));
  oc.r_dot = apply_tf(lp, white(n, gen));
  // Data of a "true" feedforward in the class plus noise: e_j = G (f* - f_j) + noise.
  const RbfIlc ilc(oc.prm);
  FeedforwardParameters truth;
  truth.theta = Vec(4);
  truth.theta << 0.8, -0.5, 0.3, 0.4;
  truth.kv_n_s_per_m = 0.5;
  truth.ka_kg = 0.7;
  oc.p0.theta = Vec(4);
  oc.p0.theta << 0.6, -0.4, 0.2, 0.3;
  oc.p0.kv_n_s_per_m = 0.4;
  oc.p0.ka_kg = 0.5;
  const std::vector<double> fstar = ilc.feedforward(truth, oc.r_dot, oc.r_ddot);
  oc.f = ilc.feedforward(oc.p0, oc.r_dot, oc.r_ddot);
  std::vector<double> df(n);
  for (std::size_t k = 0; k < n; ++k) df[k] = fstar[k] - oc.f[k];
  oc.e = apply_tf(oc.prm.model, df);
  const std::vector<double> noise = white(n, gen, 1e-3);
  for (std::size_t k = 0; k < n; ++k) oc.e[k] += noise[k];
  check_against_oracle("random n_theta=4 + Kv,Ka", oc, 1e-8);
}

// The two-mass trial of the exact-model test, shortened for the oracle.
OracleCase two_mass_case(int n, const RationalBasis& basis, int k_max, double j_max = 2e4) {
  const TwoMass tm;
  const TransferFunction p = tm.plant();
  const TransferFunction c = pid_controller(loop_gains(tm.m1 + tm.m2), kH);
  OracleCase oc;
  oc.prm.basis = basis;
  oc.prm.model = process_sensitivity(p, c);
  oc.prm.w_e = 1e12;  // [1/m^2]: um-scale errors give J ~ 1
  oc.prm.w_f = 1e-6;
  oc.prm.k_max = k_max;
  oc.prm.advance_samples = 1;
  const Reference ref = make_reference(n, 1e-3, 1.0, j_max);
  oc.r_dot = ref.v;
  oc.r_ddot = ref.x;
  const RbfIlc ilc(oc.prm);
  oc.p0 = ilc.initial(0.0, 0.9 * (tm.m1 + tm.m2));
  oc.f = ilc.feedforward(oc.p0, oc.r_dot, oc.r_ddot);
  const std::vector<double> sr = apply_tf(sensitivity(p, c), ref.r), spf = apply_tf(oc.prm.model, oc.f);
  oc.e.resize(sr.size());
  for (std::size_t k = 0; k < sr.size(); ++k) oc.e[k] = sr[k] - spf[k];
  return oc;
}

TEST(RbfIlcOracle, SeedBasisFive) {
  check_against_oracle("seed n_theta=5 (sec. 4.3), two-mass", two_mass_case(1000, RationalBasis::seed_section_4_3(), 8),
                       1e-8);
}

// n_theta = 9 on the two-mass trial would be over-parameterised (the ideal
// F is of order (2, 1): a common factor of A and B is free, the normal
// equations singular at the optimum), and on a smooth jerk-limited r'' (piecewise
// linear: D^3 r'', D^4 r'' are sparse spikes) the 9 regressors are nearly
// collinear, so that any two correct implementations differ by cond x 1e-12.
// For this implementation check the two-mass loop model is kept, r'' and r'
// are band-limited noise (2nd-order Butterworth at 400 Hz), and the
// data come from a generic feedforward of the 9-parameter class:
// B* = (1 + 0.3 D)(1 + 0.1 D)(1 + 0.2 D + 0.15 D^2), A* with all five terms,
// Ka = 2.25 kg fixed, plus 5 nm noise.
OracleCase nine_parameter_case(double excitation_hz, int k_max) {
  OracleCase oc = two_mass_case(800, RationalBasis::seed_section_5_2(), k_max);
  {
    std::mt19937_64 g0(23);
    const TransferFunction lp = butter_ba(2, excitation_hz, 1.0 / kH, FilterBand::kLowPass);
    oc.r_ddot = apply_tf(lp, white(oc.r_ddot.size(), g0, 20.0));
    oc.r_dot = apply_tf(lp, white(oc.r_dot.size(), g0, 0.05));
  }
  oc.prm.w_f = 0.0;  // the optimum is then the truth up to the noise
  const RbfIlc ilc(oc.prm);
  // B* in powers of D: 1 + 0.6 D + 0.26 D^2 + 0.063 D^3 + 0.0045 D^4.
  FeedforwardParameters truth = ilc.initial(0.0, 2.25);
  truth.theta << 0.25, 3.0, 40.0, 150.0, 400.0, 0.6, 0.26, 0.063, 0.0045;
  EXPECT_TRUE(ilc.is_stable(truth.theta));
  oc.p0 = truth;
  oc.p0.theta << 0.22, 2.7, 36.0, 130.0, 360.0, 0.55, 0.24, 0.055, 0.004;
  EXPECT_TRUE(ilc.is_stable(oc.p0.theta));
  const std::vector<double> fstar = ilc.feedforward(truth, oc.r_dot, oc.r_ddot);
  oc.f = ilc.feedforward(oc.p0, oc.r_dot, oc.r_ddot);
  std::vector<double> df(fstar.size());
  for (std::size_t k = 0; k < df.size(); ++k) df[k] = fstar[k] - oc.f[k];
  oc.e = apply_tf(oc.prm.model, df);
  std::mt19937_64 gen(22);
  const std::vector<double> noise = white(oc.e.size(), gen, 5e-9);
  for (std::size_t k = 0; k < oc.e.size(); ++k) oc.e[k] += noise[k];
  return oc;
}

TEST(RbfIlcOracle, SeedBasisNine) {
  const OracleCase oc = nine_parameter_case(400.0, 20);
  check_against_oracle("seed n_theta=9 (sec. 5.2), generic truth in the class", oc, 1e-8);
}

// With a 1200 Hz excitation the seed's fixed-point iteration drifts away on
// the same problem while Gauss-Newton descends to the noise floor; the
// return_lowest_cost safeguard then hands back the best iterate.
TEST(RbfIlc, AppendixAIsNotADescentMethodGaussNewtonIs) {
  const OracleCase oc = nine_parameter_case(1200.0, 20);
  RbfIlcParams prm = oc.prm;
  const RbfIlcResult sm = RbfIlc(prm).update(oc.r_dot, oc.r_ddot, oc.f, oc.e, oc.p0);
  prm.return_lowest_cost = true;
  const RbfIlcResult sm_best = RbfIlc(prm).update(oc.r_dot, oc.r_ddot, oc.f, oc.e, oc.p0);
  prm.return_lowest_cost = false;
  prm.iteration = RbfInnerIteration::kGaussNewton;
  const RbfIlcResult gn = RbfIlc(prm).update(oc.r_dot, oc.r_ddot, oc.f, oc.e, oc.p0);
  std::printf("[ measured ] n_theta=9, 1200 Hz excitation, k_max 20: Appendix A J %.4g -> %.4g; with "
              "return_lowest_cost J -> %.4g (iterate %d); Gauss-Newton J -> %.4g (noise floor ~%.3g)\n",
              sm.cost_initial, sm.cost_final, sm_best.cost_final, sm_best.selected_iterate, gn.cost_final,
              1e12 * 800 * 25e-18);
  EXPECT_GT(sm.cost_final, sm.cost_initial);
  EXPECT_LE(sm_best.cost_final, sm_best.cost_initial);
  EXPECT_LT(sm_best.selected_iterate, prm.k_max);
  EXPECT_LT(gn.cost_final, 1e-3 * gn.cost_initial);
  double prev = gn.iterations.front().cost;
  for (const RbfInnerDiagnostics& d : gn.iterations) {
    EXPECT_LE(d.cost, prev * (1.0 + 1e-9)) << "Gauss-Newton step " << d.k << " increased J";
    prev = d.cost;
  }
}

// The B^-1 recursion in double, in long double and automatically chosen
// gives the same update on the seed's n_theta = 5 trial.
TEST(RbfIlc, FilterPrecisionModesAgree) {
  const OracleCase oc = two_mass_case(1000, RationalBasis::seed_section_4_3(), 8);
  std::vector<Vec> th;
  for (RbfFilterPrecision fp : {RbfFilterPrecision::kAuto, RbfFilterPrecision::kDouble, RbfFilterPrecision::kLongDouble}) {
    RbfIlcParams prm = oc.prm;
    prm.filter_precision = fp;
    const RbfIlcResult r = RbfIlc(prm).update(oc.r_dot, oc.r_ddot, oc.f, oc.e, oc.p0);
    EXPECT_EQ(r.status, RbfIlcStatus::kOk);
    EXPECT_EQ(r.iterations.back().extended_precision, fp == RbfFilterPrecision::kLongDouble);
    th.push_back(r.next.theta);
  }
  const double d1 = rel_err(th[1], th[2]), d0 = rel_err(th[0], th[2]);
  std::printf("[ measured ] B^-1 in double vs long double: |theta_d - theta_ld| / |theta_ld| = %.2e (auto: %.2e)\n", d1, d0);
  EXPECT_LE(d1, 1e-10);
  EXPECT_LE(d0, 1e-10);
}

// ---------------------------------------------------------------------------
// Exact model: the plant is in the model class, the model is exact, and the
// error of the next trial is predicted exactly.

TEST(RbfIlc, ExactModelConvergesToTheFloorInFewTrials) {
  const TwoMass tm;
  const TransferFunction p = tm.plant();
  const TransferFunction c = pid_controller(loop_gains(tm.m1 + tm.m2), kH);
  const TransferFunction sp = process_sensitivity(p, c), s = sensitivity(p, c);
  ASSERT_TRUE(is_stable(sp.a)) << max_root_modulus(sp.a);
  const int n = 4000;  // 0.5 s
  const Reference ref = make_reference(n, 2e-3, 0.25);
  const std::vector<double> sr = apply_tf(s, ref.r);
  const double dka = 0.1 * (tm.m1 + tm.m2);
  const Vec theta_star = tm.theta_star(dka);
  // The floor: e(theta*) is not exactly 0 because the plant's denominator
  // D^2 [..] is stored as rounded expanded coefficients, whose double root at
  // z = 1 splits to 1 +- ~1e-8; that plant is no longer exactly inverted by
  // the class.  ||e(theta*)|| is the error floor of this test.
  double floor_norm = 0.0;
  {
    RbfIlcParams prm;
    prm.model = sp;
    prm.advance_samples = 1;
    const RbfIlc ilc(prm);
    FeedforwardParameters star = ilc.initial(0.0, tm.m1 + tm.m2 - dka);
    star.theta = theta_star;
    const std::vector<double> spf = apply_tf(sp, ilc.feedforward(star, ref.v, ref.x));
    for (std::size_t k = 0; k < sr.size(); ++k) floor_norm += (sr[k] - spf[k]) * (sr[k] - spf[k]);
    floor_norm = std::sqrt(floor_norm);
  }

  for (RbfInnerIteration it : {RbfInnerIteration::kAppendixA, RbfInnerIteration::kGaussNewton}) {
    RbfIlcParams prm;
    prm.basis = RationalBasis::seed_section_4_3();
    prm.model = sp;
    prm.w_e = 1e12;
    prm.k_max = 25;  // section 4.3
    prm.advance_samples = 1;
    prm.iteration = it;
    const RbfIlc ilc(prm);
    FeedforwardParameters par = ilc.initial(0.0, tm.m1 + tm.m2 - dka);  // rigid-body Ka 10 % low
    std::vector<double> norms;
    std::string line;
    for (int j = 0; j <= 4; ++j) {
      const std::vector<double> f = ilc.feedforward(par, ref.v, ref.x);
      const std::vector<double> spf = apply_tf(sp, f);
      std::vector<double> e(sr.size());
      for (std::size_t k = 0; k < e.size(); ++k) e[k] = sr[k] - spf[k];
      norms.push_back(to_vec(e).norm());
      char buf[64];
      std::snprintf(buf, sizeof(buf), "%s%.3g", j ? ", " : "", norms.back());
      line += buf;
      if (j == 4) break;
      const RbfIlcResult res = ilc.update(ref.v, ref.x, f, e, par);
      ASSERT_NE(res.status, RbfIlcStatus::kStoppedUnstable);
      ASSERT_NE(res.status, RbfIlcStatus::kInitialUnstable);
      // theta_0 = 0: A(0) = 0, so the two B-parameters have no regressor in
      // the first inner iteration and are frozen for it, not after.
      if (j == 0) {
        EXPECT_EQ(res.iterations[0].frozen, 2);
        EXPECT_EQ(res.iterations[1].frozen, 0);
      }
      par = res.next;
    }
    const double theta_err = rel_err(par.theta, theta_star);
    std::printf("[ measured ] exact model, %s, seed n_theta=5, k_max 25: ||e_j||_2 [m] j=0..4: %s; "
                "floor ||e(theta*)|| = %.3g; reduction %.3g x after 1 trial, %.3g x after 4; "
                "|theta - theta*| / |theta*| = %.2e\n",
                it == RbfInnerIteration::kAppendixA ? "AppendixA" : "GaussNewton", line.c_str(), floor_norm,
                norms[0] / norms[1], norms[0] / norms[4], theta_err);
    EXPECT_GT(norms[0] / norms[4], 100.0);
    EXPECT_GT(norms[0] / norms[2], 100.0) << "few trials";
    EXPECT_LE(norms[2], 1.01 * floor_norm) << "at the floor after two trials";
    EXPECT_LE(theta_err, 1e-5);
  }
}

// A wrong model (plant mass +30 %, mode 20 % lower): convergence with a
// robustness weight, and the error still falls.
TEST(RbfIlc, ModelMismatchStillImproves) {
  const TwoMass truth;
  TwoMass model = truth;
  model.m1 *= 1.3;
  model.f_mode_hz *= 0.8;
  const TransferFunction c = pid_controller(loop_gains(truth.m1 + truth.m2), kH);
  const TransferFunction sp_true = process_sensitivity(truth.plant(), c), s_true = sensitivity(truth.plant(), c);
  const TransferFunction sp_model = process_sensitivity(model.plant(), c);
  ASSERT_TRUE(is_stable(sp_model.a));
  const int n = 4000;
  const Reference ref = make_reference(n, 2e-3, 0.25);
  const std::vector<double> sr = apply_tf(s_true, ref.r);
  RbfIlcParams prm;
  prm.basis = RationalBasis::seed_section_4_3();
  prm.model = sp_model;
  prm.w_e = 1e12;
  prm.k_max = 25;
  prm.advance_samples = 1;
  const RbfIlc ilc(prm);
  FeedforwardParameters par = ilc.initial(0.0, 0.9 * (truth.m1 + truth.m2));
  std::vector<double> norms;
  for (int j = 0; j <= 8; ++j) {
    const std::vector<double> f = ilc.feedforward(par, ref.v, ref.x);
    const std::vector<double> spf = apply_tf(sp_true, f);
    std::vector<double> e(sr.size());
    for (std::size_t k = 0; k < e.size(); ++k) e[k] = sr[k] - spf[k];
    norms.push_back(to_vec(e).norm());
    if (j == 8) break;
    const RbfIlcResult res = ilc.update(ref.v, ref.x, f, e, par);
    ASSERT_TRUE(ilc.is_stable(res.next.theta));
    par = res.next;
  }
  std::printf("[ measured ] model mismatch (m1 +30 %%, mode -20 %%): ||e_j||_2 j=0,1,2,4,8: %.3g %.3g %.3g %.3g %.3g m\n",
              norms[0], norms[1], norms[2], norms[4], norms[8]);
  EXPECT_LT(norms[8], 0.1 * norms[0]);
}

// Remark 3: B = 1 and only Kv, Ka learned is linear least squares, solved
// exactly in one inner iteration.
TEST(RbfIlc, PolynomialBasisIsOneStepLeastSquares) {
  std::mt19937_64 gen(31);
  const int n = 3000;
  const Reference ref = make_reference(n, 1e-3, 0.2);
  const TwoMass tm;
  const TransferFunction c = pid_controller(loop_gains(2.5), kH);
  RbfIlcParams prm;
  prm.basis = RationalBasis::none();
  prm.learn_kv_ka = true;
  prm.model = process_sensitivity(tm.plant(), c);
  prm.w_e = 1e12;
  prm.k_max = 1;
  for (RbfInnerIteration it : {RbfInnerIteration::kAppendixA, RbfInnerIteration::kGaussNewton}) {
    prm.iteration = it;
    const RbfIlc ilc(prm);
    // Data generated by a "true" feedforward Kv* v + Ka* x: e_j = G (f* - f_j).
    const FeedforwardParameters truth = ilc.initial(12.0, 2.7), start = ilc.initial(0.0, 2.0);
    const std::vector<double> fstar = ilc.feedforward(truth, ref.v, ref.x), fj = ilc.feedforward(start, ref.v, ref.x);
    std::vector<double> diff(fstar.size());
    for (std::size_t k = 0; k < diff.size(); ++k) diff[k] = fstar[k] - fj[k];
    const std::vector<double> e = apply_tf(prm.model, diff);
    const RbfIlcResult res = ilc.update(ref.v, ref.x, fj, e, start);
    const double ekv = std::fabs(res.next.kv_n_s_per_m - 12.0) / 12.0, eka = std::fabs(res.next.ka_kg - 2.7) / 2.7;
    std::printf("[ measured ] polynomial basis (%s), one inner iteration: Kv rel err %.2e, Ka rel err %.2e, J %.3g -> %.3g\n",
                it == RbfInnerIteration::kAppendixA ? "AppendixA" : "GaussNewton", ekv, eka, res.cost_initial,
                res.cost_final);
    EXPECT_LE(ekv, 1e-8);
    EXPECT_LE(eka, 1e-8);
    EXPECT_LE(res.cost_final, 1e-12 * res.cost_initial);
  }
  (void)gen;
}

// ---------------------------------------------------------------------------
// Unstable B(theta): detected, halved, never applied.

TEST(RbfIlc, UnstableDenominatorIsDetectedAndNeverApplied) {
  std::mt19937_64 gen(41);
  // f(theta) = x / (1 + theta z^-1): stable iff |theta| < 1.  The data ask for
  // f* = (1 - 2 z^-1) x, whose linearisation at theta = 0 is theta = 2.
  RbfIlcParams prm;
  prm.basis.xi_a = {{1.0}, {0.0}};
  prm.basis.xi_b = {{1.0}, {0.0, 1.0}};
  prm.model = tf_gain(1.0);
  prm.k_max = 10;
  prm.iteration = RbfInnerIteration::kGaussNewton;
  const std::size_t n = 2000;
  const std::vector<double> x = white(n, gen), v(n, 0.0);
  const RbfIlc ilc(prm);
  const FeedforwardParameters p0 = ilc.initial();
  const std::vector<double> fj = ilc.feedforward(p0, v, x);
  std::vector<double> e(n);
  for (std::size_t k = 0; k < n; ++k) e[k] = -2.0 * (k ? x[k - 1] : 0.0);  // f* - f_j
  const RbfIlcResult res = ilc.update(v, x, fj, e, p0);
  ASSERT_FALSE(res.iterations.empty());
  const RbfInnerDiagnostics& d1 = res.iterations.front();
  std::printf("[ measured ] unstable step: first step halved %d times to theta = %.6g (|root| %.3g); status %s, "
              "%d of %zu steps halved, final theta %.6g, J %.4g -> %.4g\n",
              d1.halvings, d1.step_norm, d1.pole_modulus, to_string(res.status),
              res.halved_steps, res.iterations.size(), res.next.theta(0), res.cost_initial, res.cost_final);
  EXPECT_EQ(d1.halvings, 2);  // 2 (root at -2) -> 1 (on the circle) -> 0.5
  EXPECT_NEAR(d1.step_norm, 0.5, 1e-9);
  EXPECT_TRUE(d1.accepted);
  EXPECT_GE(res.halved_steps, 1);
  for (const RbfInnerDiagnostics& d : res.iterations) {
    if (d.accepted) {
      EXPECT_LT(d.pole_modulus, 1.0);
    }
  }
  EXPECT_TRUE(ilc.is_stable(res.next.theta));
  EXPECT_LT(res.cost_final, res.cost_initial);

  // No halving allowed: the first step is rejected and theta_j comes back.
  RbfIlcParams strict = prm;
  strict.max_step_halvings = 0;
  const RbfIlcResult r2 = RbfIlc(strict).update(v, x, fj, e, p0);
  EXPECT_EQ(r2.status, RbfIlcStatus::kStoppedUnstable);
  EXPECT_EQ(r2.next.theta(0), 0.0);
  EXPECT_FALSE(r2.iterations.front().accepted);

  // The seed's iteration on the same data is also kept stable.
  RbfIlcParams sm = prm;
  sm.iteration = RbfInnerIteration::kAppendixA;
  const RbfIlcResult r3 = RbfIlc(sm).update(v, x, fj, e, p0);
  EXPECT_GE(r3.iterations.front().halvings, 1);
  EXPECT_TRUE(RbfIlc(sm).is_stable(r3.next.theta));

  // An unstable theta_j: nothing is learned, and feedforward() refuses it.
  FeedforwardParameters bad = p0;
  bad.theta(0) = 1.5;
  const RbfIlcResult r4 = ilc.update(v, x, fj, e, bad);
  EXPECT_EQ(r4.status, RbfIlcStatus::kInitialUnstable);
  EXPECT_EQ(r4.next.theta(0), 1.5);
  EXPECT_TRUE(r4.iterations.empty());
  try {
    ilc.feedforward(bad, v, x);
    FAIL() << "feedforward() applied an unstable B";
  } catch (const ConfigError& err) {
    EXPECT_NE(std::string(err.what()).find("rbf_ilc.theta = 1.5"), std::string::npos) << err.what();
  }
}

// ---------------------------------------------------------------------------
// Norm-optimal ILC: CG with filters against a dense Cholesky solve.

TEST(NormOptimalIlc, ConjugateGradientsMatchDenseCholesky) {
  const TwoMass tm;
  const TransferFunction c = pid_controller(loop_gains(2.5), kH);
  NormOptimalIlcParams prm;
  prm.model = process_sensitivity(tm.plant(), c);
  prm.w_e = 1e12;
  prm.w_f = 1e-4;
  prm.w_df = 1e-3;
  prm.tolerance = 1e-12;
  const int n = 1000;
  const Reference ref = make_reference(n, 1e-3, 1.0);
  std::mt19937_64 gen(51);
  const std::vector<double> fj = white(static_cast<std::size_t>(n), gen, 0.5);
  std::vector<double> e = apply_tf(sensitivity(tm.plant(), c), ref.r);
  const std::vector<double> gf = apply_tf(prm.model, fj);
  for (std::size_t k = 0; k < e.size(); ++k) e[k] -= gf[k];
  const NormOptimalIlc ilc(prm);
  const auto t0 = std::chrono::steady_clock::now();
  const NormOptimalIlcResult res = ilc.update(fj, e);
  const auto t1 = std::chrono::steady_clock::now();

  const Mat g = toeplitz_tf(prm.model.b, prm.model.a, n);
  const Mat m = prm.w_e * g.transpose() * g + (prm.w_f + prm.w_df) * Mat::Identity(n, n);
  const Vec rhs = prm.w_e * g.transpose() * (to_vec(e) + g * to_vec(fj)) + prm.w_df * to_vec(fj);
  const Eigen::LLT<Mat> llt(m);
  ASSERT_EQ(llt.info(), Eigen::Success);
  const Vec f_dense = llt.solve(rhs);
  const Eigen::SelfAdjointEigenSolver<Mat> es(m, Eigen::EigenvaluesOnly);
  const double cond = es.eigenvalues().maxCoeff() / es.eigenvalues().minCoeff();
  const double err = rel_err(to_vec(res.f_next), f_dense);
  const Vec e_next = to_vec(e) - g * (f_dense - to_vec(fj));
  std::printf("[ measured ] norm-optimal ILC, N %d, cond(M) %.2e: CG %d iterations, relative residual %.2e, "
              "|f_cg - f_chol| / |f_chol| = %.2e, ||e_j|| %.3g -> predicted ||e_j+1|| %.3g m, CG %.3f s\n",
              n, cond, res.iterations, res.relative_residual, err, to_vec(e).norm(), e_next.norm(),
              std::chrono::duration<double>(t1 - t0).count());
  EXPECT_TRUE(res.converged);
  EXPECT_LE(res.relative_residual, prm.tolerance);
  EXPECT_LE(err, 1e-7);  // cond(M) ~ 4e5 times the ~1e-12 accuracy of the lifted G
  EXPECT_LE(rel_err(to_vec(res.predicted_error_m), e_next), 1e-4);
  // M applied by filters equals the dense M.
  const std::vector<double> w = white(static_cast<std::size_t>(n), gen);
  const double em = rel_err(ilc.apply_normal_matrix(w), to_std(m * to_vec(w)));
  std::printf("[ measured ] M w by filters vs dense M: %.2e\n", em);
  EXPECT_LE(em, 1e-10);
}

// ---------------------------------------------------------------------------
// Configuration and input errors name the field.

template <typename F>
void expect_config_error(F&& f, const std::string& field) {
  try {
    f();
    ADD_FAILURE() << "no ConfigError for " << field;
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << "message: " << e.what();
  }
}

RbfIlcParams good_params() {
  RbfIlcParams p;
  p.model = TransferFunction{{0.0, 1e-6}, {1.0, -0.5}};
  return p;
}

TEST(RbfIlc, BadConfigurationNamesTheField) {
  EXPECT_NO_THROW(RbfIlc{good_params()});
  auto with = [](auto mutate) {
    RbfIlcParams p = good_params();
    mutate(p);
    return [p]() { RbfIlc ilc(p); };
  };
  expect_config_error(with([](RbfIlcParams& p) { p.model = TransferFunction{{0.0}, {1.0}}; }), "rbf_ilc.model.b");
  expect_config_error(with([](RbfIlcParams& p) { p.model.a = {1.0, -1.0}; }), "rbf_ilc.model.a = 1");
  expect_config_error(with([](RbfIlcParams& p) { p.model.a = {0.0, 1.0}; }), "rbf_ilc.model.a[0] = 0");
  expect_config_error(with([](RbfIlcParams& p) { p.model.b = {std::nan("")}; }), "rbf_ilc.model.b[0]");
  expect_config_error(with([](RbfIlcParams& p) { p.basis.xi_b[0] = {2.0}; }), "rbf_ilc.basis.xi_b[0][0] = 2");
  expect_config_error(with([](RbfIlcParams& p) { p.basis.xi_b[0] = {1.0, -1.5}; }), "rbf_ilc.basis.xi_b[0] = 1.5");
  expect_config_error(with([](RbfIlcParams& p) { p.basis.xi_b.pop_back(); }), "rbf_ilc.basis.xi_b.size() = 5");
  expect_config_error(with([](RbfIlcParams& p) { p.basis.xi_a[2] = {0.0}; }), "rbf_ilc.basis.xi_a[2]");
  expect_config_error(with([](RbfIlcParams& p) { p.basis.xi_a[1] = {1.0, INFINITY}; }), "rbf_ilc.basis.xi_a[1][1]");
  expect_config_error(with([](RbfIlcParams& p) { p.basis = RationalBasis::none(); }), "rbf_ilc.learn_kv_ka = 0");
  expect_config_error(with([](RbfIlcParams& p) { p.w_e = 0.0; }), "rbf_ilc.w_e = 0");
  expect_config_error(with([](RbfIlcParams& p) { p.w_f = -1.0; }), "rbf_ilc.w_f = -1");
  expect_config_error(with([](RbfIlcParams& p) { p.w_df = NAN; }), "rbf_ilc.w_df");
  expect_config_error(with([](RbfIlcParams& p) { p.k_max = 0; }), "rbf_ilc.k_max = 0");
  expect_config_error(with([](RbfIlcParams& p) { p.advance_samples = -1; }), "rbf_ilc.advance_samples = -1");
  expect_config_error(with([](RbfIlcParams& p) { p.max_pole_modulus = 1.5; }), "rbf_ilc.max_pole_modulus = 1.5");
  expect_config_error(with([](RbfIlcParams& p) { p.max_step_halvings = 99; }), "rbf_ilc.max_step_halvings = 99");
  expect_config_error(with([](RbfIlcParams& p) { p.rank_tolerance = 0.0; }), "rbf_ilc.rank_tolerance = 0");
  expect_config_error(with([](RbfIlcParams& p) { p.step_tolerance = -1.0; }), "rbf_ilc.step_tolerance = -1");

  // Bad trial data.
  const RbfIlc ilc(good_params());
  const std::vector<double> s(100, 0.1), shorter(99, 0.1);
  std::vector<double> nan_sig = s;
  nan_sig[7] = NAN;
  const FeedforwardParameters p0 = ilc.initial();
  expect_config_error([&] { ilc.update(s, s, s, shorter, p0); }, "rbf_ilc.error_m.size() = 99");
  expect_config_error([&] { ilc.update(s, nan_sig, s, s, p0); }, "rbf_ilc.r_ddot[7]");
  expect_config_error([&] { ilc.update(s, s, nan_sig, s, p0); }, "rbf_ilc.f_applied[7]");
  FeedforwardParameters wrong = p0;
  wrong.theta = Vec::Zero(3);
  expect_config_error([&] { ilc.update(s, s, s, s, wrong); }, "rbf_ilc.theta.size() = 3");
  RbfIlcParams adv = good_params();
  adv.advance_samples = 100;
  expect_config_error([&] { RbfIlc(adv).feedforward(p0, s, s); }, "rbf_ilc.r_ddot.size() = 100");

  // Zero excitation: the normal equations are rank deficient and nothing is learned.
  const std::vector<double> zero(100, 0.0);
  const RbfIlcResult r = ilc.update(zero, zero, zero, s, p0);
  EXPECT_EQ(r.status, RbfIlcStatus::kStoppedRankDeficient);
  EXPECT_EQ(r.next.theta, p0.theta);

  // Norm-optimal ILC.
  auto nwith = [](auto mutate) {
    NormOptimalIlcParams p;
    p.model = TransferFunction{{0.0, 1e-6}, {1.0, -0.5}};
    mutate(p);
    return [p]() { NormOptimalIlc ilc(p); };
  };
  expect_config_error(nwith([](NormOptimalIlcParams& p) { p.model = TransferFunction{{0.0}, {1.0}}; }),
                      "norm_optimal_ilc.model.b");
  expect_config_error(nwith([](NormOptimalIlcParams& p) { p.model.a = {1.0, -2.0}; }), "norm_optimal_ilc.model.a = 2");
  expect_config_error(nwith([](NormOptimalIlcParams& p) { p.w_e = -1.0; }), "norm_optimal_ilc.w_e = -1");
  expect_config_error(nwith([](NormOptimalIlcParams& p) { p.tolerance = 0.0; }), "norm_optimal_ilc.tolerance = 0");
  expect_config_error(nwith([](NormOptimalIlcParams& p) { p.max_iterations = 0; }),
                      "norm_optimal_ilc.max_iterations = 0");
  NormOptimalIlcParams np;
  np.model = TransferFunction{{0.0, 1e-6}, {1.0, -0.5}};
  const NormOptimalIlc no(np);
  expect_config_error([&] { no.update(s, shorter); }, "norm_optimal_ilc.error_m.size() = 99");
  expect_config_error([&] { no.update(nan_sig, s); }, "norm_optimal_ilc.f_applied[7]");
}

}  // namespace
}  // namespace poi_motion
