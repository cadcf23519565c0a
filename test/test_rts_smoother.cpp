// The fixed-interval RTS smoother against an exact oracle: a fixed-point
// smoother (the state augmented with a frozen copy of x_k, filtered to the end
// of the trial) written here with dynamic matrices.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstdio>
#include <vector>

#include "poi_motion/estimation/rts_smoother.hpp"
#include "poi_motion/statistics.hpp"
#include "poi_motion/validation.hpp"

using namespace poi_motion;
using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

constexpr double kH = 125e-6;

EstimatorParams params() {
  EstimatorParams p;
  p.initial_position_sigma_m = 10e-9;  // see test_multirate_kf: keeps the first update well conditioned
  p.gating = false;
  p.slip_detection = false;
  return p;
}

struct Sim {
  TrialRecord trial;
  std::vector<Eigen::Vector3d> truth;
};

Sim simulate(const EstimatorParams& p, int ticks, std::uint64_t seed, double bias) {
  const DiscreteMassDamper d = discretize(p.plant, p.h_encoder_s);
  Rng rng(seed);
  Sim s;
  Eigen::Vector3d x(p.initial_position_sigma_m * rng.normal(), p.initial_velocity_sigma_m_per_s * rng.normal(), bias);
  for (int k = 0; k < ticks; ++k) {
    const double u = 5.0 * std::sin(2.0 * M_PI * 30.0 * k * kH);
    s.truth.push_back(x);
    s.trial.u_n.push_back(u);
    s.trial.z_encoder_m.push_back(x(0) + p.sigma_encoder_m * rng.normal());
    if (k % 8 == 0) s.trial.vision.push_back({k * kH, x(0) + x(2) + p.sigma_vision_m * rng.normal()});
    x.head<2>() = (d.F * x.head<2>() + d.G * (u + p.sigma_force_n * rng.normal())).eval();
  }
  return s;
}

//! x_{k|N} by filtering [x; x_k frozen] to the end.
VectorXd fixed_point(const EstimatorParams& p, const TrialRecord& t, std::size_t k_fix) {
  const DiscreteMassDamper d = discretize(p.plant, p.h_encoder_s);
  MatrixXd F = MatrixXd::Identity(3, 3), Q = MatrixXd::Zero(3, 3);
  F.topLeftCorner(2, 2) = d.F;
  Q.topLeftCorner(2, 2) = p.sigma_force_n * p.sigma_force_n * d.G * d.G.transpose();
  VectorXd G = VectorXd::Zero(3);
  G.head(2) = d.G;
  VectorXd x = VectorXd::Zero(3);
  MatrixXd P = MatrixXd::Zero(3, 3);
  P.diagonal() << std::pow(p.initial_position_sigma_m, 2), std::pow(p.initial_velocity_sigma_m_per_s, 2),
      std::pow(p.initial_bias_sigma_m, 2);
  int n = 3;
  auto upd = [&](const VectorXd& c, double z, double R) {
    const double S = c.dot(P * c) + R;
    const VectorXd K = P * c / S;
    x += K * (z - c.dot(x));
    P = (MatrixXd::Identity(n, n) - K * c.transpose()) * P;
  };
  for (std::size_t k = 0; k < t.u_n.size(); ++k) {
    if (k > 0) {
      MatrixXd Fa = MatrixXd::Identity(n, n), Qa = MatrixXd::Zero(n, n);
      Fa.topLeftCorner(3, 3) = F;
      Qa.topLeftCorner(3, 3) = Q;
      VectorXd Ga = VectorXd::Zero(n);
      Ga.head(3) = G;
      x = Fa * x + Ga * t.u_n[k - 1];
      P = Fa * P * Fa.transpose() + Qa;
    }
    VectorXd ce = VectorXd::Zero(n), cv = VectorXd::Zero(n);
    ce(0) = 1.0;
    cv(0) = 1.0;
    cv(2) = 1.0;
    upd(ce, t.z_encoder_m[k], p.sigma_encoder_m * p.sigma_encoder_m);
    for (const VisionSample& s : t.vision) {
      if (std::llround(s.capture_time_s / kH) == static_cast<long long>(k)) {
        upd(cv, s.position_m, p.sigma_vision_m * p.sigma_vision_m);
      }
    }
    if (k == k_fix) {  // freeze a copy of x_k
      VectorXd xa(6);
      xa << x, x;
      MatrixXd Pa(6, 6);
      Pa << P, P, P, P;
      x = xa;
      P = Pa;
      n = 6;
    }
  }
  return x.tail(3);
}

}  // namespace

TEST(RtsSmoother, EqualsFixedPointSmoother) {
  const EstimatorParams p = params();
  const Sim s = simulate(p, 240, 5, 12e-6);
  const SmoothedTrial r = rts_smooth(p, s.trial);
  double worst = 0.0;
  for (std::size_t k : {0u, 3u, 57u, 120u, 200u, 238u}) {
    const VectorXd o = fixed_point(p, s.trial, k);
    for (int i = 0; i < 3; ++i) {
      const double scale = std::sqrt(r.P_smoothed[k](i, i));
      worst = std::max(worst, std::fabs(r.x_smoothed[k](i) - o(i)) / scale);
    }
  }
  std::printf("[ measured ] RTS vs fixed-point smoother: worst gap %.3g sigma\n", worst);
  EXPECT_LT(worst, 1e-9);
}

TEST(RtsSmoother, ConstantBiasIsSmoothedToItsFinalEstimate) {
  const EstimatorParams p = params();
  const Sim s = simulate(p, 400, 6, -8e-6);
  const SmoothedTrial r = rts_smooth(p, s.trial);
  EXPECT_EQ(r.frames_used, 50);
  const double b_end = r.x_filtered.back()(2);
  for (std::size_t k = 0; k < r.x_smoothed.size(); k += 37) {
    EXPECT_NEAR(r.x_smoothed[k](2), b_end, 1e-3 * std::sqrt(r.P_smoothed.back()(2, 2))) << k;
    for (int i = 0; i < 3; ++i) EXPECT_LE(r.P_smoothed[k](i, i), r.P_filtered[k](i, i) * (1 + 1e-9)) << k;
  }
  // Early ticks gain the most: the filter had not yet seen the frames.
  EXPECT_LT(std::fabs(r.x_smoothed[10](2) - s.truth[10](2)), 4 * p.sigma_vision_m / std::sqrt(50.0));
  EXPECT_GT(r.P_filtered[10](2, 2), 20 * r.P_smoothed[10](2, 2));
}

TEST(RtsSmoother, MonteCarloConsistentAndBetterThanFilter) {
  const EstimatorParams p = params();
  double nees = 0.0, se_f = 0.0, se_s = 0.0;
  const int runs = 100;
  for (int run = 0; run < runs; ++run) {
    Rng rng(derive_seed(9, static_cast<std::uint64_t>(run)));
    const Sim s = simulate(p, 200, derive_seed(10, static_cast<std::uint64_t>(run)),
                           p.initial_bias_sigma_m * rng.normal());
    const SmoothedTrial r = rts_smooth(p, s.trial);
    const std::size_t k = 40;
    const Eigen::Vector3d e = r.x_smoothed[k] - s.truth[k];
    nees += e.dot(r.P_smoothed[k].ldlt().solve(e)) / runs;
    se_f += std::pow(r.x_filtered[k](2) - s.truth[k](2), 2) / runs;
    se_s += std::pow(r.x_smoothed[k](2) - s.truth[k](2), 2) / runs;
  }
  const double lo = chi_square_quantile(0.005, 3.0 * runs) / runs, hi = chi_square_quantile(0.995, 3.0 * runs) / runs;
  std::printf("[ measured ] smoothed NEES %.3f (99 %% band [%.3f, %.3f]); bias RMS filtered %.3f um, smoothed %.3f um\n",
              nees, lo, hi, std::sqrt(se_f) * 1e6, std::sqrt(se_s) * 1e6);
  EXPECT_GT(nees, lo);
  EXPECT_LT(nees, hi);
  EXPECT_LT(se_s, 0.5 * se_f);
}

TEST(RtsSmoother, RefusesInconsistentTrial) {
  TrialRecord t;
  t.u_n = {0.0, 0.0};
  t.z_encoder_m = {0.0};
  EXPECT_THROW(rts_smooth(params(), t), ConfigError);
  t.u_n.clear();
  t.z_encoder_m.clear();
  EXPECT_THROW(rts_smooth(params(), t), ConfigError);
}
