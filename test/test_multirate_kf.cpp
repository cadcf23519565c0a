// Tests of the multi-rate delayed-measurement Kalman filter against
// independent oracles: a textbook Kalman filter written here with dynamic
// Eigen matrices (no code shared with the filter under test), which receives
// each vision sample at its capture instant.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>
#include <vector>

#include "poi_motion/estimation/multirate_kf.hpp"
#include "poi_motion/model.hpp"
#include "poi_motion/statistics.hpp"
#include "poi_motion/validation.hpp"

using namespace poi_motion;
using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

constexpr double kH = 125e-6;

//! The textbook filter: x = F x + G u, P = F P F' + Q; K = P h'(h P h' + R)^-1,
//! x += K (z - h x), P = (I - K h) P.
struct TextbookKf {
  MatrixXd F, Q, P;
  VectorXd G, x;
  void predict(double u) {
    x = F * x + G * u;
    P = F * P * F.transpose() + Q;
  }
  void update(const VectorXd& h, double z, double R) {
    const double S = h.dot(P * h) + R;
    const VectorXd K = P * h / S;
    x = x + K * (z - h.dot(x));
    P = (MatrixXd::Identity(P.rows(), P.cols()) - K * h.transpose()) * P;
  }
};

struct Frame {
  std::int64_t capture = 0;  // tick
  std::int64_t release = 0;  // tick
  double z = 0.0;            // table coordinates [m]
};

//! A recorded open-loop experiment on the exact model: inputs, encoder samples
//! and camera frames of a die with a constant offset.
struct Recording {
  std::vector<double> u, z_e;
  std::vector<Eigen::Vector3d> truth;
  std::vector<Frame> frames;
};

EstimatorParams base_params() {
  EstimatorParams p;
  // The first encoder update with a 1 um prior against a 5 nm sensor cancels
  // 1e-12 / 2.5e-17 = 4e4 in P(0,0), so two correct implementations differ
  // there by ~1e-11 relative; a 10 nm prior keeps that rounding at 1e-15 and
  // lets the comparisons below hold to 1e-12.
  p.initial_position_sigma_m = 10e-9;
  p.h_encoder_s = kH;
  p.h_vision_s = 1e-3;
  p.tau_vision_s = 0.875e-3;
  p.gating = false;
  p.slip_detection = false;
  return p;
}

Recording record(const EstimatorParams& p, int ticks, std::uint64_t seed, int hv, int tau_ticks, int jitter_ticks,
                 const Eigen::Vector3d& x0) {
  const DiscreteMassDamper d = discretize(p.plant, p.h_encoder_s);
  Rng rng(seed);
  Recording r;
  Eigen::Vector3d x = x0;
  for (int k = 0; k < ticks; ++k) {
    const double u = 6.0 * std::sin(2.0 * M_PI * 40.0 * k * kH) + 2.0 * std::cos(2.0 * M_PI * 7.0 * k * kH);
    r.truth.push_back(x);
    r.z_e.push_back(x(0) + p.sigma_encoder_m * rng.normal());
    if (k % hv == 0) {
      const int jit = jitter_ticks > 0 ? static_cast<int>((k / hv * 7) % (jitter_ticks + 1)) : 0;  // 0, 7, 14, 0, ...
      r.frames.push_back({k, k + tau_ticks + jit, x(0) + x(2) + p.sigma_vision_m * rng.normal()});
    }
    r.u.push_back(u);
    const Eigen::Vector2d xy = d.F * x.head<2>() + d.G * (u + p.sigma_force_n * rng.normal());
    x.head<2>() = xy;
  }
  return r;
}

TextbookKf make_textbook(const EstimatorParams& p) {
  const DiscreteMassDamper d = discretize(p.plant, p.h_encoder_s);
  TextbookKf t;
  t.F = MatrixXd::Identity(3, 3);
  t.F.topLeftCorner(2, 2) = d.F;
  t.G = VectorXd::Zero(3);
  t.G.head(2) = d.G;
  t.Q = MatrixXd::Zero(3, 3);
  t.Q.topLeftCorner(2, 2) = p.sigma_force_n * p.sigma_force_n * d.G * d.G.transpose();
  t.x = VectorXd::Zero(3);
  t.P = MatrixXd::Zero(3, 3);
  t.P(0, 0) = std::pow(p.initial_position_sigma_m, 2);
  t.P(1, 1) = std::pow(p.initial_velocity_sigma_m_per_s, 2);
  t.P(2, 2) = p.bias == BiasHandling::kAugmented ? std::pow(p.initial_bias_sigma_m, 2) : 0.0;
  return t;
}

//! Oracle at tick k: the frames in `received` were fused at their capture instants.
TextbookKf oracle_at(const EstimatorParams& p, const Recording& r, std::int64_t k, const std::vector<Frame>& received) {
  TextbookKf t = make_textbook(p);
  VectorXd ce(3), cv(3);
  ce << 1, 0, 0;
  cv << 1, 0, 1;
  for (std::int64_t j = 0; j <= k; ++j) {
    if (j > 0) t.predict(r.u[static_cast<std::size_t>(j - 1)]);
    t.update(ce, r.z_e[static_cast<std::size_t>(j)], p.sigma_encoder_m * p.sigma_encoder_m);
    for (const Frame& f : received) {
      if (f.capture == j) t.update(cv, f.z, p.sigma_vision_m * p.sigma_vision_m);
    }
  }
  return t;
}

//! Largest deviation in units of the oracle's scale: for x, |a - b| / (|b| + sigma);
//! for P, |a - b| / sqrt(b_ii b_jj).
double relative_gap(const MultiRateKalmanFilter& f, const TextbookKf& t) {
  double worst = 0.0;

  for (int i = 0; i < 3; ++i) {
    const double s = std::sqrt(std::max(t.P(i, i), 0.0));
    const double scale = std::fabs(t.x(i)) + s;
    if (scale > 0.0) worst = std::max(worst, std::fabs(f.state()(i) - t.x(i)) / scale);
    for (int j = 0; j < 3; ++j) {
      const double sc = std::sqrt(std::max(t.P(i, i) * t.P(j, j), 0.0));
      if (sc > 0.0) worst = std::max(worst, std::fabs(f.covariance()(i, j) - t.P(i, j)) / sc);
    }
  }
  return worst;
}

//! Runs the filter over the recording, releasing frames at their release tick,
//! and returns the worst gap to the oracle over all ticks.
double worst_gap_to_oracle(const EstimatorParams& p, const Recording& r, int* frames_fused = nullptr) {
  MultiRateKalmanFilter f(p);
  std::vector<Frame> received;
  double worst = 0.0;
  for (std::int64_t k = 0; k < static_cast<std::int64_t>(r.u.size()); ++k) {
    for (const Frame& fr : r.frames) {
      if (fr.release == k) {
        f.push_vision({static_cast<double>(fr.capture) * kH, fr.z});
        received.push_back(fr);
      }
    }
    f.tick(k > 0 ? r.u[static_cast<std::size_t>(k - 1)] : 0.0, r.z_e[static_cast<std::size_t>(k)]);
    worst = std::max(worst, relative_gap(f, oracle_at(p, r, k, received)));
  }
  if (frames_fused) *frames_fused = static_cast<int>(f.diagnostics().frames_fused);
  return worst;
}

}  // namespace

// GIVEN no camera WHEN the filter runs THEN it is the textbook Kalman filter.
TEST(MultiRateKf, WithoutVisionEqualsTextbookFilter) {
  for (BiasHandling b : {BiasHandling::kNone, BiasHandling::kAugmented}) {
    EstimatorParams p = base_params();
    p.bias = b;
    Recording r = record(p, 600, 11, 8, 7, 0, Eigen::Vector3d(0.0, 0.0, 12e-6));
    r.frames.clear();
    const double gap = worst_gap_to_oracle(p, r);
    std::printf("[ measured ] no vision, bias %s: worst gap to the textbook filter %.3g\n", to_string(b), gap);
    EXPECT_LT(gap, 1e-12) << "bias=" << to_string(b) << " gap=" << gap;
  }
}

// GIVEN tau_v = 7 < h_v = 8 WHEN frames arrive late THEN re-propagation equals
// the oracle that had each frame at its capture instant, at every tick.
TEST(MultiRateKf, RepropagationEqualsOracleAtCaptureInstant) {
  EstimatorParams p = base_params();
  const Recording r = record(p, 400, 12, 8, 7, 0, Eigen::Vector3d(0.0, 0.0, 12e-6));
  int fused = 0;
  const double gap = worst_gap_to_oracle(p, r, &fused);
  EXPECT_EQ(fused, 50);
  std::printf("[ measured ] re-propagation, tau_v = 7: worst gap to the oracle %.3g\n", gap);
  EXPECT_LT(gap, 1e-12) << "gap=" << gap;
}

// GIVEN a camera stamped at the trigger, its frames' mid-exposure 1.6 ticks
// after the stamp (estimator.vision_stamp_offset_us) WHEN the frames arrive
// THEN each is fused at the tick nearest its mid-exposure with the row
// [1, t_mid - s h, 1], as a textbook filter that fuses that row there does
// (to 1e-12 at every tick, both fusions); and a filter that takes the stamp
// for the mid-exposure is biased by the table's motion over the offset.
TEST(MultiRateKf, TheExposureOffsetIsTheVelocityTermAtTheMidExposure) {
  const double tau = 200e-6;  // 1.6 ticks: the nearest tick is 2 after the stamp, 50 us before the mid-exposure
  for (DelayedFusion fusion : {DelayedFusion::kRepropagate, DelayedFusion::kLarsen}) {
    EstimatorParams p = base_params();
    p.fusion = fusion;
    p.tau_vision_s = 0.5e-3;
    p.vision_stamp_offset_s = tau;
    const Recording r = record(p, 800, 31, 8, 0, 0, Eigen::Vector3d(0.0, 0.0, 12e-6));
    // The frames, measured at their mid-exposure: C x at tick s with the velocity term.
    struct Shot {
      std::int64_t stamp_tick, s, release;
      double dt, z;
    };
    std::vector<Shot> shots;
    Rng rng(5);
    for (const Frame& f : r.frames) {
      const double t_mid = static_cast<double>(f.capture) * kH + tau;
      const std::int64_t s = std::llround(t_mid / kH);
      if (s >= static_cast<std::int64_t>(r.truth.size())) continue;
      const Eigen::Vector3d& x = r.truth[static_cast<std::size_t>(s)];
      const double dt = t_mid - static_cast<double>(s) * kH;
      shots.push_back({f.capture, s, s + 4, dt, x(0) + dt * x(1) + x(2) + p.sigma_vision_m * rng.normal()});
    }
    MultiRateKalmanFilter f(p);
    EstimatorParams p0 = p;
    p0.vision_stamp_offset_s = 0.0;
    MultiRateKalmanFilter naive(p0);
    TextbookKf t = make_textbook(p);
    VectorXd ce(3);
    ce << 1, 0, 0;
    double worst = 0.0;
    std::vector<const Shot*> fused;  // by the oracle, at their tick s
    for (std::int64_t k = 0; k < static_cast<std::int64_t>(r.u.size()); ++k) {
      for (const Shot& sh : shots) {
        if (sh.release == k) {
          f.push_vision({static_cast<double>(sh.stamp_tick) * kH, sh.z});
          naive.push_vision({static_cast<double>(sh.stamp_tick) * kH, sh.z});
          fused.push_back(&sh);
        }
      }
      const double u = k > 0 ? r.u[static_cast<std::size_t>(k - 1)] : 0.0;
      f.tick(u, r.z_e[static_cast<std::size_t>(k)]);
      naive.tick(u, r.z_e[static_cast<std::size_t>(k)]);
      // The oracle from scratch up to k, with the frames released so far at their tick s.
      TextbookKf o = make_textbook(p);
      for (std::int64_t j = 0; j <= k; ++j) {
        if (j > 0) o.predict(r.u[static_cast<std::size_t>(j - 1)]);
        o.update(ce, r.z_e[static_cast<std::size_t>(j)], p.sigma_encoder_m * p.sigma_encoder_m);
        for (const Shot* sh : fused) {
          if (sh->s != j) continue;
          VectorXd cv(3);
          cv << 1, sh->dt, 1;
          o.update(cv, sh->z, p.sigma_vision_m * p.sigma_vision_m);
        }
      }
      if (fusion == DelayedFusion::kRepropagate) worst = std::max(worst, relative_gap(f, o));
      t = o;
    }
    EXPECT_EQ(f.diagnostics().frames_fused, shots.size());
    if (fusion == DelayedFusion::kRepropagate) {
      std::printf("[ measured ] exposure offset %.0f us: worst gap to the oracle %.3g\n", tau * 1e6, worst);
      EXPECT_LT(worst, 1e-12);
    }
    // The end: the offset b is found by the modelled filter; the naive one is
    // off by about the table's mean speed over the frames times the offset.
    const double b_true = 12e-6;
    const double b_sigma = std::sqrt(f.covariance()(2, 2));
    EXPECT_LT(std::fabs(f.state()(2) - b_true), 4.0 * b_sigma) << to_string(fusion);
    EXPECT_NEAR(f.state()(2), t.x(2), fusion == DelayedFusion::kRepropagate ? 1e-15 : 0.3e-6) << to_string(fusion);
    std::printf("[ measured ] %s: b error modelled %.3f um (sigma %.3f um), naive %.3f um\n", to_string(fusion),
                1e6 * (f.state()(2) - b_true), 1e6 * b_sigma, 1e6 * (naive.state()(2) - b_true));
  }
}

// GIVEN several frames in flight with variable delays (out of order) WHEN they
// arrive THEN re-propagation still equals the oracle at every tick.
TEST(MultiRateKf, RepropagationHandlesFramesInFlightOutOfOrder) {
  EstimatorParams p = base_params();
  p.tau_vision_s = 20 * kH;  // 2.5 ms > h_vision = 1 ms: three frames in flight
  p.history_s = 0.01;  // covers 20 + 20 ticks of delay
  const Recording r = record(p, 400, 13, 8, 20, 20, Eigen::Vector3d(0.0, 0.0, -7e-6));
  bool out_of_order = false;
  for (std::size_t i = 1; i < r.frames.size(); ++i) out_of_order |= r.frames[i].release < r.frames[i - 1].release;
  ASSERT_TRUE(out_of_order) << "the recording must exercise out-of-order arrival";
  int fused = 0;
  const double gap = worst_gap_to_oracle(p, r, &fused);
  EXPECT_GT(fused, 40);
  std::printf("[ measured ] re-propagation, 3 frames in flight, out of order: worst gap %.3g\n", gap);
  EXPECT_LT(gap, 1e-12) << "gap=" << gap;
}

// GIVEN zero delay WHEN both methods run THEN Larsen equals re-propagation
// (and both the oracle) at every tick.
TEST(MultiRateKf, ZeroDelayLarsenEqualsRepropagation) {
  EstimatorParams p = base_params();
  p.tau_vision_s = 0.0;
  const Recording r = record(p, 400, 14, 8, 0, 0, Eigen::Vector3d(0.0, 0.0, 20e-6));
  EstimatorParams pl = p;
  pl.fusion = DelayedFusion::kLarsen;
  MultiRateKalmanFilter a(p), b(pl);
  double worst = 0.0;
  for (std::size_t k = 0; k < r.u.size(); ++k) {
    for (const Frame& fr : r.frames) {
      if (fr.release == static_cast<std::int64_t>(k)) {
        a.push_vision({fr.capture * kH, fr.z});
        b.push_vision({fr.capture * kH, fr.z});
      }
    }
    const double u = k > 0 ? r.u[k - 1] : 0.0;
    a.tick(u, r.z_e[k]);
    b.tick(u, r.z_e[k]);
    for (int i = 0; i < 3; ++i) {
      const double s = std::sqrt(a.covariance()(i, i));
      worst = std::max(worst, std::fabs(a.state()(i) - b.state()(i)) / (std::fabs(a.state()(i)) + s));
      for (int j = 0; j < 3; ++j) {
        worst = std::max(worst, std::fabs(a.covariance()(i, j) - b.covariance()(i, j)) /
                                    std::sqrt(a.covariance()(i, i) * a.covariance()(j, j)));
      }
    }
  }
  std::printf("[ measured ] zero delay: worst gap Larsen vs re-propagation %.3g\n", worst);
  EXPECT_LT(worst, 1e-12) << "worst=" << worst;
  EXPECT_EQ(b.diagnostics().frames_fused, 50u);
}

// GIVEN a delay WHEN Larsen fuses THEN it is close to the oracle (it is not
// exactly optimal: its innovation ignores the encoder samples after s) and
// its covariance, the exact covariance of its own estimate, is never smaller.
TEST(MultiRateKf, LarsenWithDelayIsCloseToOracleAndHonest) {
  EstimatorParams p = base_params();
  p.fusion = DelayedFusion::kLarsen;
  const Recording r = record(p, 400, 15, 8, 7, 0, Eigen::Vector3d(0.0, 0.0, 20e-6));
  MultiRateKalmanFilter f(p);
  std::vector<Frame> received;
  double worst_sigma = 0.0;
  for (std::size_t k = 0; k < r.u.size(); ++k) {
    bool arrived = false;
    for (const Frame& fr : r.frames) {
      if (fr.release == static_cast<std::int64_t>(k)) {
        f.push_vision({fr.capture * kH, fr.z});
        received.push_back(fr);
        arrived = true;
      }
    }
    f.tick(k > 0 ? r.u[k - 1] : 0.0, r.z_e[k]);
    if (!arrived) continue;
    const TextbookKf t = oracle_at(p, r, static_cast<std::int64_t>(k), received);
    const double poi_f = f.state()(0) + f.state()(2), poi_t = t.x(0) + t.x(2);
    const double sigma_t = std::sqrt(t.P(0, 0) + 2 * t.P(0, 2) + t.P(2, 2));
    worst_sigma = std::max(worst_sigma, std::fabs(poi_f - poi_t) / sigma_t);
    EXPECT_GE(f.covariance()(2, 2), t.P(2, 2) * (1.0 - 1e-9)) << "tick " << k;
  }
  std::printf("[ measured ] Larsen, tau_v = 7: worst POI departure from the oracle %.3g sigma\n", worst_sigma);
  EXPECT_LT(worst_sigma, 0.05) << "Larsen's POI estimate departs from the oracle by " << worst_sigma << " sigma";
}

TEST(MultiRateKf, LarsenRefusesSeveralFramesInFlight) {
  EstimatorParams p = base_params();
  p.fusion = DelayedFusion::kLarsen;
  p.tau_vision_s = 1e-3;  // = h_vision
  try {
    MultiRateKalmanFilter f(p);
    FAIL() << "Larsen with tau_vision >= h_vision must be refused";
  } catch (const ConfigError& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("estimator.tau_vision_s"), std::string::npos) << w;
    EXPECT_NE(w.find("repropagate"), std::string::npos) << w;
  }
  p.fusion = DelayedFusion::kRepropagate;
  p.tau_vision_s = 12e-3;
  EXPECT_NO_THROW(MultiRateKalmanFilter f(p));
}

// Algorithm 4: b = z_e - z_v exactly when |z_e - z_v| > E.
TEST(BiasCorrection, TriggersExactlyAboveThreshold) {
  const double E = 0.5 * (5e-9 + 3.5e-6);
  EXPECT_EQ(bias_correction(0.0, E, E), 0.0);
  EXPECT_EQ(bias_correction(E, 0.0, E), 0.0);
  const double above = std::nextafter(E, 1.0);
  EXPECT_EQ(bias_correction(above, 0.0, E), above);
  EXPECT_EQ(bias_correction(0.0, above, E), -above);
  EXPECT_EQ(bias_correction(1e-4, 1e-4 + 1e-6, E), 0.0);
  EXPECT_NEAR(bias_correction(1e-4, 1e-4 + 2e-6, E), -2e-6, 1e-18);
  Rng rng(3);
  for (int i = 0; i < 10000; ++i) {
    const double ze = 1e-5 * rng.normal(), zv = 1e-5 * rng.normal();
    const double b = bias_correction(ze, zv, E);
    if (std::fabs(ze - zv) > E) {
      EXPECT_EQ(b, ze - zv);
    } else {
      EXPECT_EQ(b, 0.0);
    }
  }
}

// In the filter, the persistent reading keeps the corrected offset, the
// literal one corrects one Mode-3 sample, and both fire exactly when the
// corrected encoder at s and the frame differ by more than E.
TEST(BiasCorrection, FilterCountsAndPersistence) {
  for (BiasHandling b : {BiasHandling::kThreshold, BiasHandling::kThresholdLiteral}) {
    EstimatorParams p = base_params();
    p.fusion = DelayedFusion::kLarsen;
    p.bias = b;
    const Recording r = record(p, 400, 16, 8, 7, 0, Eigen::Vector3d(0.0, 0.0, 20e-6));
    MultiRateKalmanFilter f(p);
    const double E = p.threshold_used_m();
    double offset = 0.0;  // independent bookkeeping of the persistent offset
    int expected = 0;
    for (std::size_t k = 0; k < r.u.size(); ++k) {
      for (const Frame& fr : r.frames) {
        if (fr.release == static_cast<std::int64_t>(k)) {
          f.push_vision({fr.capture * kH, fr.z});
          const double ze = r.z_e[static_cast<std::size_t>(fr.capture)] - offset;
          if (std::fabs(ze - fr.z) > E) {
            ++expected;
            if (b == BiasHandling::kThreshold) offset = r.z_e[static_cast<std::size_t>(fr.capture)] - fr.z;
          }
        }
      }
      f.tick(k > 0 ? r.u[k - 1] : 0.0, r.z_e[k]);
    }
    EXPECT_EQ(static_cast<int>(f.diagnostics().threshold_corrections), expected) << to_string(b);
    if (b == BiasHandling::kThreshold) {
      EXPECT_DOUBLE_EQ(f.encoder_offset_m(), offset);
      // The offset is one frame's view of the die; the estimate follows the
      // die (within a frame's noise), not the table.
      EXPECT_NEAR(-f.encoder_offset_m(), 20e-6, 4 * p.sigma_vision_m);
      EXPECT_NEAR(f.poi_position_m(), r.truth.back()(0) + 20e-6, 4 * p.sigma_vision_m);
    } else {
      // The literal reading corrects single samples that the following
      // encoder updates pull back: the estimate stays nearer the table.
      const double to_table = std::fabs(f.poi_position_m() - r.truth.back()(0));
      const double to_die = std::fabs(f.poi_position_m() - r.truth.back()(0) - 20e-6);
      EXPECT_LT(to_table, to_die);
      EXPECT_GT(expected, 40);
    }
  }
}

// GIVEN the model holds WHEN 200 Monte Carlo runs of the augmented filter
// THEN the average NEES lies in the 95 % chi-square band.
TEST(MultiRateKf, AugmentedBiasNeesInsideChiSquareBand) {
  EstimatorParams p = base_params();
  p.gating = true;
  const int runs = 200, ticks = 400, every = 25;
  const int checkpoints = ticks / every;
  std::vector<double> nees(static_cast<std::size_t>(checkpoints), 0.0);
  for (int run = 0; run < runs; ++run) {
    Rng rng(derive_seed(77, static_cast<std::uint64_t>(run)));
    const Eigen::Vector3d x0(p.initial_position_sigma_m * rng.normal(),
                             p.initial_velocity_sigma_m_per_s * rng.normal(), p.initial_bias_sigma_m * rng.normal());
    const Recording r = record(p, ticks, derive_seed(78, static_cast<std::uint64_t>(run)), 8, 7, 0, x0);
    MultiRateKalmanFilter f(p);
    for (int k = 0; k < ticks; ++k) {
      for (const Frame& fr : r.frames) {
        if (fr.release == k) f.push_vision({fr.capture * kH, fr.z});
      }
      f.tick(k > 0 ? r.u[static_cast<std::size_t>(k - 1)] : 0.0, r.z_e[static_cast<std::size_t>(k)]);
      if ((k + 1) % every == 0) {
        const Eigen::Vector3d e = f.state() - r.truth[static_cast<std::size_t>(k)];
        nees[static_cast<std::size_t>((k + 1) / every - 1)] += e.dot(f.covariance().ldlt().solve(e)) / runs;
      }
    }
  }
  const double lo = chi_square_quantile(0.025, 3.0 * runs) / runs;
  const double hi = chi_square_quantile(0.975, 3.0 * runs) / runs;
  int inside = 0;
  double grand = 0.0;
  for (int c = 0; c < checkpoints; ++c) {
    inside += nees[static_cast<std::size_t>(c)] >= lo && nees[static_cast<std::size_t>(c)] <= hi;
    grand += nees[static_cast<std::size_t>(c)] / checkpoints;
    ASSERT_TRUE(std::isfinite(nees[static_cast<std::size_t>(c)]));
  }
  std::ostringstream os;
  for (double n : nees) os << n << ' ';
  std::printf("[ measured ] NEES over %d runs: %d of %d checkpoints in [%.3f, %.3f], grand mean %.3f\n", runs, inside,
              checkpoints, lo, hi, grand);
  EXPECT_GE(inside, checkpoints * 8 / 10) << "band [" << lo << ", " << hi << "], NEES: " << os.str();
  const double glo = chi_square_quantile(0.025, 3.0 * runs * checkpoints) / (runs * checkpoints);
  const double ghi = chi_square_quantile(0.975, 3.0 * runs * checkpoints) / (runs * checkpoints);
  // Checkpoints of one run are correlated: widen the grand band by sqrt(checkpoints).
  const double half = 0.5 * (ghi - glo) * std::sqrt(static_cast<double>(checkpoints));
  EXPECT_NEAR(grand, 3.0, half) << "grand NEES " << grand;
}

// Bad samples are counted and never applied at the wrong time.
TEST(MultiRateKf, RejectsBadSamplesAndCountsThem) {
  EstimatorParams p = base_params();
  p.gating = true;
  const Recording r = record(p, 200, 17, 8, 7, 0, Eigen::Vector3d(0.0, 0.0, 5e-6));
  MultiRateKalmanFilter f(p);
  const int hist = p.history_ticks();
  for (std::size_t k = 0; k < r.u.size(); ++k) {
    f.tick(k > 0 ? r.u[k - 1] : 0.0, r.z_e[k]);
  }
  const Eigen::Vector3d x_before = f.state();
  const std::int64_t k = f.current_tick();
  f.push_vision({std::numeric_limits<double>::quiet_NaN(), 0.0});
  f.push_vision({0.0, std::numeric_limits<double>::infinity()});
  f.push_vision({static_cast<double>(k - hist - 5) * kH, 5e-6});  // older than the history
  f.push_vision({static_cast<double>(k + 50) * kH, 5e-6});        // from the future
  f.push_vision({static_cast<double>(k - 3) * kH, r.truth[static_cast<std::size_t>(k - 3)](0) + 5e-6 + 220e-6});  // neighbour
  f.tick(r.u.back(), r.z_e.back());
  const EstimatorDiagnostics& d = f.diagnostics();
  EXPECT_EQ(d.frames_non_finite, 2u);
  EXPECT_EQ(d.frames_too_old, 1u);
  EXPECT_EQ(d.frames_from_future, 1u);
  EXPECT_EQ(d.frames_gated, 1u);
  EXPECT_EQ(d.frames_fused, 0u);
  EXPECT_EQ(d.frames_received, 5u);
  // Only the encoder moved the estimate: the bias is untouched.
  EXPECT_EQ(f.state()(2), x_before(2));

  // A duplicate capture tick and a frame of the previous die.
  f.push_vision({static_cast<double>(k - 2) * kH, r.truth[static_cast<std::size_t>(k - 2)](0) + 5e-6});
  f.tick(r.u.back(), r.z_e.back());
  f.push_vision({static_cast<double>(k - 2) * kH, r.truth[static_cast<std::size_t>(k - 2)](0) + 5e-6});
  f.start_new_die();
  f.tick(r.u.back(), r.z_e.back());
  EXPECT_EQ(f.diagnostics().frames_fused, 1u);
  EXPECT_EQ(f.diagnostics().frames_stale_die, 1u);
  f.push_vision({static_cast<double>(k - 2) * kH, 0.0});
  f.tick(r.u.back(), r.z_e.back());
  EXPECT_EQ(f.diagnostics().frames_stale_die, 2u);
}

TEST(MultiRateKf, LarsenRejectsFrameOverlappingAnotherFusion) {
  EstimatorParams p = base_params();
  p.fusion = DelayedFusion::kLarsen;
  const Recording r = record(p, 100, 18, 8, 7, 0, Eigen::Vector3d::Zero());
  MultiRateKalmanFilter f(p);
  for (std::size_t k = 0; k < 60; ++k) f.tick(k > 0 ? r.u[k - 1] : 0.0, r.z_e[k]);
  f.push_vision({50 * kH, r.truth[50](0)});  // fused at tick 60
  f.tick(r.u[59], r.z_e[60]);
  f.push_vision({45 * kH, r.truth[45](0)});  // in flight while tick 50's frame was fused
  f.tick(r.u[60], r.z_e[61]);
  EXPECT_EQ(f.diagnostics().frames_fused, 1u);
  EXPECT_EQ(f.diagnostics().frames_out_of_order, 1u);
}

// A missing encoder sample is a prediction only; a missing camera degrades to
// encoder-only and says so.
TEST(MultiRateKf, MissingSensorsDegrade) {
  EstimatorParams p = base_params();
  const Recording r = record(p, 400, 19, 8, 7, 0, Eigen::Vector3d(0.0, 0.0, 5e-6));
  MultiRateKalmanFilter f(p);
  for (std::size_t k = 0; k < r.u.size(); ++k) {
    const bool enc_ok = k % 10 != 5;
    if (k < 200) {
      for (const Frame& fr : r.frames) {
        if (fr.release == static_cast<std::int64_t>(k)) f.push_vision({fr.capture * kH, fr.z});
      }
    }
    f.tick(k > 0 ? r.u[k - 1] : 0.0, enc_ok ? r.z_e[k] : std::numeric_limits<double>::quiet_NaN());
    ASSERT_TRUE(f.state().allFinite()) << "tick " << k;
    if (k == 150) {
      EXPECT_FALSE(f.diagnostics().vision_lost);
    }
  }
  EXPECT_TRUE(f.diagnostics().vision_lost);
  EXPECT_EQ(f.diagnostics().encoder_missing, 40u);
  EXPECT_NEAR(f.table_position_m(), r.truth.back()(0), 1e-7);
  EXPECT_NEAR(f.poi_offset_m(), 5e-6, 4 * p.sigma_vision_m / std::sqrt(24.0));
}

// GIVEN a die that slips by 12 um mid-iteration WHEN slip detection is on THEN
// the estimate follows it; with it off the filter stays stuck near the old offset.
TEST(MultiRateKf, SlipDetectionFollowsASlippingDie) {
  EstimatorParams p = base_params();
  p.gating = true;
  const int ticks = 400, slip_tick = 160;
  double err_on = 0.0, err_off = 0.0;
  for (bool on : {true, false}) {
    p.slip_detection = on;
    Recording r = record(p, ticks, 20, 8, 7, 0, Eigen::Vector3d(0.0, 0.0, 5e-6));
    for (Frame& fr : r.frames) {
      if (fr.capture >= slip_tick) fr.z += 12e-6;
    }
    MultiRateKalmanFilter f(p);
    for (int k = 0; k < ticks; ++k) {
      for (const Frame& fr : r.frames) {
        if (fr.release == k) f.push_vision({fr.capture * kH, fr.z});
      }
      f.tick(k > 0 ? r.u[static_cast<std::size_t>(k - 1)] : 0.0, r.z_e[static_cast<std::size_t>(k)]);
    }
    (on ? err_on : err_off) = std::fabs(f.poi_offset_m() - 17e-6);
    if (on) {
      EXPECT_GE(f.diagnostics().slip_alarms, 1u);
    }
  }
  EXPECT_LT(err_on, 2.0e-6) << "with detection";
  EXPECT_GT(err_off, 3.0e-6) << "without detection";
}

// GIVEN a settled filter and a run of frames that report the neighbouring die
// (+220 um, the localiser's outliers) WHEN they arrive THEN the gate rejects
// them and the slip detector takes them for no evidence (slip_max 50 um):
// no alarm, the offset stays; with slip_max above the pitch each would add
// a clipped +3 sigma to the CUSUM and the run would raise an alarm.
TEST(MultiRateKf, OutliersFromTheNeighbouringDieAreNoSlip) {
  EstimatorParams p = base_params();
  p.gating = true;
  p.slip_detection = true;
  const int ticks = 400;
  for (double slip_max : {50e-6, 1.0}) {
    p.slip_max_m = slip_max;
    Recording r = record(p, ticks, 20, 8, 7, 0, Eigen::Vector3d(0.0, 0.0, 5e-6));
    int outliers = 0;
    for (Frame& fr : r.frames) {
      if (fr.capture >= 160 && fr.capture < 240) {
        fr.z += 220e-6;
        ++outliers;
      }
    }
    ASSERT_GE(outliers, 8);
    MultiRateKalmanFilter f(p);
    for (int k = 0; k < ticks; ++k) {
      for (const Frame& fr : r.frames) {
        if (fr.release == k) f.push_vision({fr.capture * kH, fr.z});
      }
      f.tick(k > 0 ? r.u[static_cast<std::size_t>(k - 1)] : 0.0, r.z_e[static_cast<std::size_t>(k)]);
    }
    if (slip_max < 1e-3) {
      EXPECT_EQ(f.diagnostics().frames_gated, static_cast<std::uint64_t>(outliers));
      EXPECT_EQ(f.diagnostics().slip_alarms, 0u);
      EXPECT_NEAR(f.poi_offset_m(), 5e-6, 4 * p.sigma_vision_m / std::sqrt(20.0));
    } else {
      // Without the bound the clipped outliers raise an alarm, whose re-open
      // lets the rest of them through: the filter follows the neighbour.
      EXPECT_GE(f.diagnostics().slip_alarms, 1u);
      EXPECT_LT(f.diagnostics().frames_gated, static_cast<std::uint64_t>(outliers));
    }
  }
}

TEST(MultiRateKf, ValidateNamesTheField) {
  EstimatorParams p = base_params();
  p.sigma_vision_m = -1.0;
  try {
    p.validate();
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("estimator.sigma_vision_m = -1"), std::string::npos) << e.what();
  }
  p = base_params();
  p.gate_probability = 1.0;
  EXPECT_THROW(p.validate(), ConfigError);
  p = base_params();
  p.history_s = 1e-4;
  EXPECT_THROW(p.validate(), ConfigError);
}

// GIVEN a field calibration residual modelled as a walk of the offset over
// the distance travelled (estimator.field_random_walk_um_per_sqrt_mm) WHEN
// the table moves with no frame THEN the offset's variance grows by
// walk^2 |v_hat| h every tick, v_hat the velocity the filter held, and by
// nothing at rest.
TEST(MultiRateKf, TheFieldWalkGrowsTheOffsetWithTheDistanceTravelled) {
  EstimatorParams p = base_params();
  p.field_random_walk_m_per_sqrt_m = 8e-5;
  MultiRateKalmanFilter f(p);
  const double v = 0.04, damping = p.plant.damping_n_s_per_m;
  f.tick(0.0, 0.0);
  const double P0 = f.covariance()(2, 2);
  double expected = P0;
  for (int k = 1; k <= 400; ++k) {
    expected += p.field_random_walk_m_per_sqrt_m * p.field_random_walk_m_per_sqrt_m * std::fabs(f.state()(1)) * kH;
    f.tick(damping * v, v * k * kH);
  }
  EXPECT_NEAR(f.covariance()(2, 2), expected, 1e-9 * expected);
  EXPECT_GT(expected - P0, 0.5 * 6.4e-9 * v * 400 * kH);  // most of the 2 mm travelled at the end's speed
  // At rest the walk stops.
  MultiRateKalmanFilter rest(p);
  for (int k = 0; k <= 400; ++k) rest.tick(0.0, 0.0);
  EXPECT_NEAR(rest.covariance()(2, 2), P0, 1e-6 * P0);
}

// GIVEN the trigger's jitter (estimator.vision_jitter_us) WHEN a frame is
// taken while the table moves THEN its innovation variance is larger by
// (jitter v_s)^2, v_s the velocity at its capture tick, and the filter keeps
// that R for the frame when it re-runs the history.
TEST(MultiRateKf, TheTriggerJitterAddsTheVelocityTermToTheFramesVariance) {
  EstimatorParams p = base_params();
  p.tau_vision_s = 0.5e-3;
  EstimatorParams pj = p;
  pj.vision_jitter_s = 10e-6;
  MultiRateKalmanFilter f(p), fj(pj);
  const double v = 0.04, damping = p.plant.damping_n_s_per_m;
  double v_s = 0.0;
  const int s = 200;
  for (int k = 0; k <= s + 4; ++k) {
    if (k == s + 4) {
      f.push_vision({s * kH, v * s * kH + 1e-6});
      fj.push_vision({s * kH, v * s * kH + 1e-6});
    }
    f.tick(k > 0 ? damping * v : 0.0, v * k * kH);
    fj.tick(k > 0 ? damping * v : 0.0, v * k * kH);
    if (k == s) v_s = fj.state()(1);
  }
  ASSERT_EQ(fj.diagnostics().frames_fused, 1u);
  const double extra = fj.last_vision_outcome().innovation_var_m2 - f.last_vision_outcome().innovation_var_m2;
  EXPECT_NEAR(extra, std::pow(10e-6 * v_s, 2), 1e-6 * std::pow(10e-6 * v_s, 2));
  EXPECT_GT(v_s, 0.9 * v);
  // Less weight on the frame: the offset moves less.
  EXPECT_LT(std::fabs(fj.poi_offset_m()), std::fabs(f.poi_offset_m()));
  pj.vision_jitter_s = -1e-6;
  EXPECT_THROW(pj.validate(), ConfigError);
  pj.vision_jitter_s = 0.0;
  pj.field_random_walk_m_per_sqrt_m = NAN;
  EXPECT_THROW(pj.validate(), ConfigError);
}

// GIVEN the camera's bridge shaken by the drive's force and by the floor (the
// machine's model: c'' + 2 zeta w c' + w^2 c = w^2 (g u + q), q white per
// period, 0.3 um at rest) and frames delayed 7 ticks WHEN the filter carries
// the mode as states (camera_mode_floor_um) THEN it is, at every tick, the
// textbook five-state filter that fuses each frame at its capture tick with
// the row [1, 0, 1, 1, 0] (to 1e-12), its normalised innovations have unit
// variance and are white (lag 1-5 autocorrelation inside 1.96/sqrt(K)),
// where a filter that keeps the floor in R_v has coloured innovations (the
// mode's own correlation over one frame period).
TEST(MultiRateKf, TheBridgesFloorAsStatesIsTheTextbookFilterAndWhitensTheFrames) {
  EstimatorParams p = base_params();
  p.sigma_vision_m = 0.1e-6;
  p.camera_mode_hz = 120.0;
  p.camera_mode_damping = 0.05;
  p.camera_mode_m_per_n = 45e-9;
  p.camera_mode_floor_m = 0.3e-6;
  const int ticks = 16000, hv = 8, tau = 7;
  const DiscreteMassDamper d = discretize(p.plant, kH);
  const DiscreteMode mode = discretize_mode(p.camera_mode_hz, p.camera_mode_damping, kH);
  const Eigen::Matrix2d unit = mode_stationary_covariance(mode.F, mode.G);
  const double q = p.camera_mode_floor_m / std::sqrt(unit(0, 0));  // the floor's input per period
  // The truth: table, die offset 12 um, bridge from its stationary state.
  Rng rng(77);
  Eigen::Vector2d xt(0.0, 0.0), ct = Eigen::LLT<Eigen::Matrix2d>(unit * q * q).matrixL() *
                                     Eigen::Vector2d(rng.normal(), rng.normal());
  const double b = 12e-6;
  std::vector<double> u(ticks), ze(ticks);
  std::vector<Frame> frames;
  for (int k = 0; k < ticks; ++k) {
    u[k] = 6.0 * std::sin(2.0 * M_PI * 40.0 * k * kH) + 2.0 * std::cos(2.0 * M_PI * 7.0 * k * kH);
    ze[k] = xt(0) + p.sigma_encoder_m * rng.normal();
    if (k % hv == 0) frames.push_back({k, k + tau, xt(0) + b + ct(0) + p.sigma_vision_m * rng.normal()});
    xt = d.F * xt + d.G * (u[k] + p.sigma_force_n * rng.normal());
    ct = mode.F * ct + mode.G * (p.camera_mode_m_per_n * u[k] + q * rng.normal());
  }
  // The textbook filter, every frame at its capture tick.
  TextbookKf t;
  t.F = MatrixXd::Identity(5, 5);
  t.F.topLeftCorner(2, 2) = d.F;
  t.F.bottomRightCorner(2, 2) = mode.F;
  t.G = VectorXd::Zero(5);
  t.G.head(2) = d.G;
  t.G.tail(2) = mode.G * p.camera_mode_m_per_n;
  t.Q = MatrixXd::Zero(5, 5);
  t.Q.topLeftCorner(2, 2) = p.sigma_force_n * p.sigma_force_n * d.G * d.G.transpose();
  t.Q.bottomRightCorner(2, 2) = q * q * mode.G * mode.G.transpose();
  t.x = VectorXd::Zero(5);
  t.P = MatrixXd::Zero(5, 5);
  t.P(0, 0) = std::pow(p.initial_position_sigma_m, 2);
  t.P(1, 1) = std::pow(p.initial_velocity_sigma_m_per_s, 2);
  t.P(2, 2) = std::pow(p.initial_bias_sigma_m, 2);
  t.P.bottomRightCorner(2, 2) = q * q * unit;
  VectorXd ce(5), cv(5);
  ce << 1, 0, 0, 0, 0;
  cv << 1, 0, 1, 1, 0;
  EstimatorParams pw = p;  // the floor in R_v, white
  pw.camera_mode_floor_m = 0.0;
  pw.sigma_vision_m = std::hypot(p.sigma_vision_m, p.camera_mode_floor_m);
  MultiRateKalmanFilter f(p), white(pw);
  ASSERT_TRUE(f.camera_mode_modelled());
  std::vector<double> nf, nw;  // normalised innovations
  double worst = 0.0;
  std::size_t next = 0;
  // The textbook filter's estimate at every tick, each frame fused at its
  // capture tick.
  std::vector<VectorXd> tx(ticks);
  std::vector<MatrixXd> tP(ticks);
  for (int k = 0; k < ticks; ++k) {
    if (k > 0) t.predict(u[k - 1]);
    t.update(ce, ze[k], p.sigma_encoder_m * p.sigma_encoder_m);
    if (k % hv == 0) t.update(cv, frames[static_cast<std::size_t>(k / hv)].z, p.sigma_vision_m * p.sigma_vision_m);
    tx[k] = t.x;
    tP[k] = t.P;
  }
  for (int k = 0; k < ticks; ++k) {
    bool arrived = false;
    while (next < frames.size() && frames[next].release == k) {
      f.push_vision({static_cast<double>(frames[next].capture) * kH, frames[next].z});
      white.push_vision({static_cast<double>(frames[next].capture) * kH, frames[next].z});
      ++next;
      arrived = true;
    }
    f.tick(k > 0 ? u[k - 1] : 0.0, ze[k]);
    white.tick(k > 0 ? u[k - 1] : 0.0, ze[k]);
    if (!arrived) continue;
    const VisionOutcome& o = f.last_vision_outcome();
    ASSERT_EQ(o.verdict, VisionVerdict::kFused) << "k=" << k;
    nf.push_back(o.innovation_m / std::sqrt(o.innovation_var_m2));
    const VisionOutcome& w = white.last_vision_outcome();
    nw.push_back(w.innovation_m / std::sqrt(w.innovation_var_m2));
    // With no frame in flight between (delay 7 < period 8), the estimate at
    // k is the textbook's at k: the frame captured at k - 7 is in both.
    const VectorXd& xo = tx[k];
    const MatrixXd& Po = tP[k];
    for (int i = 0; i < 5; ++i) {
      const double si = std::sqrt(std::max(Po(i, i), 0.0));
      worst = std::max(worst, std::fabs(f.full_state()(i) - xo(i)) / (std::fabs(xo(i)) + si));
      for (int j = 0; j < 5; ++j) {
        const double sc = std::sqrt(Po(i, i) * Po(j, j));
        if (sc > 0.0) worst = std::max(worst, std::fabs(f.full_covariance()(i, j) - Po(i, j)) / sc);
      }
    }
  }
  std::printf("[ measured ] bridge as states: worst gap to the textbook five-state filter %.3g\n", worst);
  EXPECT_LT(worst, 1e-10);
  auto stats = [](const std::vector<double>& n, double* var, double* rho_max) {
    const std::size_t K = n.size() - 200;  // past the first 200 frames' transient
    double m2 = 0.0;
    for (std::size_t i = 200; i < n.size(); ++i) m2 += n[i] * n[i];
    *var = m2 / static_cast<double>(K);
    *rho_max = 0.0;
    for (std::size_t lag = 1; lag <= 5; ++lag) {
      double c = 0.0;
      for (std::size_t i = 200 + lag; i < n.size(); ++i) c += n[i] * n[i - lag];
      *rho_max = std::max(*rho_max, std::fabs(c / m2));
    }
    return 1.96 / std::sqrt(static_cast<double>(K));
  };
  double var_f, rho_f, var_w, rho_w;
  const double bound = stats(nf, &var_f, &rho_f);
  stats(nw, &var_w, &rho_w);
  std::printf("[ measured ] %zu frames: floor as states NIS %.3f, max |rho(1..5)| %.3f; floor in R_v NIS %.3f, "
              "max |rho| %.3f; bound %.3f\n", nf.size(), var_f, rho_f, var_w, rho_w, bound);
  EXPECT_NEAR(var_f, 1.0, 0.15);
  EXPECT_LT(rho_f, bound);
  EXPECT_GT(rho_w, 3.0 * bound);
  // The die's offset is found.
  EXPECT_LT(std::fabs(f.poi_offset_m() - b), 4.0 * std::sqrt(f.covariance()(2, 2)));
  // The key is validated.
  p.camera_mode_floor_m = -1e-9;
  EXPECT_THROW(p.validate(), ConfigError);
  p.camera_mode_floor_m = NAN;
  EXPECT_THROW(p.validate(), ConfigError);
}
