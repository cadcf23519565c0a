#include "poi_motion/estimation/rts_smoother.hpp"

#include <algorithm>
#include <cmath>

#include "poi_motion/validation.hpp"

namespace poi_motion {

namespace {
using Vec = Eigen::Vector3d;
using Mat = Eigen::Matrix3d;

void update(Vec& x, Mat& P, const Vec& c, double z, double R) {
  const Vec PCt = P * c;
  const double S = c.dot(PCt) + R;
  x += PCt * ((z - c.dot(x)) / S);
  P -= PCt * PCt.transpose() / S;
}
}  // namespace

SmoothedTrial rts_smooth(const EstimatorParams& params, const TrialRecord& trial, const Vec& x0) {
  params.validate();
  const std::size_t N = trial.u_n.size();
  require(N > 0, "trial.u_n (length)", 0.0, "must hold at least one tick");
  require(trial.z_encoder_m.size() == N, "trial.z_encoder_m (length)", static_cast<double>(trial.z_encoder_m.size()),
          "must equal the length of trial.u_n = " + std::to_string(N));

  const bool bias = params.bias == BiasHandling::kAugmented;
  const DiscreteMassDamper d = discretize(params.plant, params.h_encoder_s);
  Mat F = Mat::Identity();
  F.topLeftCorner<2, 2>() = d.F;
  const Vec G(d.G(0), d.G(1), 0.0);
  Mat Q = Mat::Zero();
  Q.topLeftCorner<2, 2>() = process_noise(d, params.sigma_force_n);
  if (bias) Q(2, 2) = std::pow(params.bias_random_walk_m_per_sqrt_s, 2) * params.h_encoder_s;
  const Vec ce(1.0, 0.0, 0.0), cv(1.0, 0.0, 1.0);
  const double Re = params.sigma_encoder_m * params.sigma_encoder_m;
  const double Rv = params.sigma_vision_m * params.sigma_vision_m;

  // Frames by capture tick; frames outside the trial or non-finite are skipped.
  std::vector<std::vector<double>> frames(N);
  SmoothedTrial out;
  for (const VisionSample& s : trial.vision) {
    if (!std::isfinite(s.capture_time_s) || !std::isfinite(s.position_m)) continue;
    const long long k = std::llround(s.capture_time_s / params.h_encoder_s);
    if (k < 0 || k >= static_cast<long long>(N)) continue;
    frames[static_cast<std::size_t>(k)].push_back(s.position_m);
    ++out.frames_used;
  }
  std::vector<double> reopen(N, 0.0);
  for (std::int64_t k : trial.die_change_ticks) {
    if (bias && k >= 0 && k < static_cast<std::int64_t>(N)) {
      reopen[static_cast<std::size_t>(k)] += params.die_change_sigma_m * params.die_change_sigma_m;
    }
  }

  out.x_filtered.resize(N);
  out.P_filtered.resize(N);
  std::vector<Vec> x_pred(N);
  std::vector<Mat> P_pred(N);
  Vec x = x0;
  if (!bias) x(2) = 0.0;
  Mat P = Mat::Zero();
  P(0, 0) = params.initial_position_sigma_m * params.initial_position_sigma_m;
  P(1, 1) = params.initial_velocity_sigma_m_per_s * params.initial_velocity_sigma_m_per_s;
  P(2, 2) = bias ? params.initial_bias_sigma_m * params.initial_bias_sigma_m : 0.0;
  for (std::size_t k = 0; k < N; ++k) {
    if (k > 0) {
      x = F * x + G * trial.u_n[k - 1];
      P = F * P * F.transpose() + Q;
      P = 0.5 * (P + P.transpose()).eval();
    }
    P(2, 2) += reopen[k];
    x_pred[k] = x;
    P_pred[k] = P;
    if (std::isfinite(trial.z_encoder_m[k])) update(x, P, ce, trial.z_encoder_m[k], Re);
    for (double z : frames[k]) update(x, P, cv, z, Rv);
    out.x_filtered[k] = x;
    out.P_filtered[k] = P;
  }

  out.x_smoothed = out.x_filtered;
  out.P_smoothed = out.P_filtered;
  for (std::size_t k = N - 1; k-- > 0;) {
    const Mat Pp = P_pred[k + 1];
    // C = P F^T Pp^-1 = (Pp^-1 F P)^T; a pinned bias leaves Pp singular.
    const Mat FP = F * out.P_filtered[k];
    Mat C = Mat::Zero();
    if (bias) {
      C = Pp.ldlt().solve(FP).transpose();
    } else {
      C.topLeftCorner<2, 2>() =
          Eigen::Matrix2d(Pp.topLeftCorner<2, 2>()).ldlt().solve(Eigen::Matrix2d(FP.topLeftCorner<2, 2>())).transpose();
    }
    out.x_smoothed[k] = out.x_filtered[k] + C * (out.x_smoothed[k + 1] - x_pred[k + 1]);
    Mat Ps = out.P_filtered[k] + C * (out.P_smoothed[k + 1] - Pp) * C.transpose();
    out.P_smoothed[k] = 0.5 * (Ps + Ps.transpose());
  }
  return out;
}

}  // namespace poi_motion
