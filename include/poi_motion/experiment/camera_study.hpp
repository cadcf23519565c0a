// The estimators under the faithful camera (issue 14), side by side over
// Monte Carlo seeds, with the floor an offline oracle sets.
//
// The rows (each a closed-loop run per seed of the same scenario, the same
// camera-error draws):
//   paper              the seed's estimator: Larsen + Algorithm 4
//                      (persistent), no gate, R_v = 3.5 um;
//   white              today's augmented filter (repropagate, offset state),
//                      the frames' error taken for white, R_v = 3.5 um;
//   modelled           the same filter with what can be modelled: the
//                      exposure's velocity term, the camera's bridge driven
//                      by the known force, the drift's random walk on the
//                      offset, the trigger jitter's term in R_v, the field
//                      calibration as a walk of the offset over the distance
//                      travelled, and R_v = what stays white per frame (the
//                      bridge's floor, the per-frame edge, the image noise);
//   white + fiducial   frames of the die against a mark on the table
//   modelled + fiducial  (camera_errors.fiducial), R_v 3.5 um / the
//                      per-frame edge, the mark's noise and the image's;
//   oracle, oracle + fiducial   the floor: a fixed-interval smoother over
//                      each run of the modelled rows that knows every
//                      source's parameters (not its draws).
//
// The oracle's model (state [p, v, b, c, c']):
//   p, v     the table (the plant's exact ZOH, force noise Q as the machine's);
//   b        the die's offset plus what is constant over a die (the die's edge
//            error, the drift's offset):
//            re-opened at each die by die_change_sigma, the drift's random
//            walk as its process noise.  No camera data tells these apart;
//   c, c'    the camera's bridge, exactly discretised, input g u + q with the
//            floor q's variance and started in its stationary state;
//   frame    y = p + b + c + d (v + c')  at its capture tick, d the stamp
//            offset; R = edge_frame^2 + sigma_vision^2 + (jitter (v + c'))^2
//            (the velocity from the forward pass).  With a fiducial y = b,
//            R = edge_frame^2 + fiducial^2 + sigma_vision^2.
// Its figures are what a controller that held the smoothed estimate on the
// target would get: SSE = |z - z_hat| at the iteration's end, MAE the mean
// |z - z_hat| over it.  The calibration residual is a fixed map of the
// machine (what a finer calibration would measure): the oracle knows it and
// takes it off each frame at the measured place; the filters do not.
//
// Consistency of each row's innovations (Bar-Shalom, Li and Kirubarajan,
// Estimation with Applications to Tracking, 2001, sec. 5.4), per run over
// its K processed frames: the time-average NIS against its chi-square 95 %
// band chi2(K)/K, and the time-average autocorrelation of the normalised
// innovations at lags 1-5 against +-1.96/sqrt(K).
//
// Not real-time: whole runs, in parallel threads (the synthetic machine; the
// result does not depend on the number of threads).
#pragma once

#include <array>
#include <ostream>
#include <cstdint>
#include <string>
#include <vector>

#include "poi_motion/experiment/closed_loop.hpp"
#include "poi_motion/experiment/metrics.hpp"
#include "poi_motion/experiment/scenario.hpp"

namespace poi_motion {

//! One run's innovation consistency.
struct InnovationConsistency {
  static constexpr int kLags = 5;
  int frames = 0;                      //!< K
  double nis_mean = 0.0;               //!< time-average NIS
  double nis_low = 0.0, nis_high = 0.0;  //!< its 95 % band, chi2_{0.025, 0.975}(K) / K
  std::array<double, kLags> rho{};     //!< autocorrelation of nu / sqrt(S) at lags 1..5
  double rho_bound = 0.0;              //!< 1.96 / sqrt(K)
  double max_abs_rho = 0.0;
  bool nis_inside() const { return frames > 0 && nis_mean >= nis_low && nis_mean <= nis_high; }
  bool white() const { return frames > kLags && max_abs_rho <= rho_bound; }
};

//! From a run's normalised innovations nu_k / sqrt(S_k), in frame order.
//! Throws std::invalid_argument on a non-finite value.
InnovationConsistency innovation_consistency(const std::vector<double>& normalised);

//! The oracle's answer over one run.
struct OracleRun {
  std::vector<double> sse_m, mae_m;      //!< per die
  std::vector<double> normalised;        //!< its forward pass's innovations nu / sqrt(S), frame order
  std::vector<double> z_hat_m;           //!< the smoothed die position per tick (world) [m]
};

//! The oracle over the run of `sc` with seed `seed`, recorded with
//! RunOptions::record_series on the synthetic machine.  Throws ConfigError
//! (the full machine, no series).
OracleRun camera_oracle(const Scenario& sc, const RunResult& run, std::uint64_t seed);

//! The camera's error in each frame of a run of `sc` with seed `seed` (its
//! series recorded), source by source, as CSV: t_s, die, vibration_m,
//! edge_m, drift_m, calibration_m, exposure_m, total_m.  The draws are the
//! run's (the same stream, replayed on the run's forces); the exposure term
//! takes the velocity from the true positions' central difference.
//! Throws ConfigError as camera_oracle does.
void write_camera_sources_csv(std::ostream& out, const Scenario& sc, const RunResult& run, std::uint64_t seed);

//! The rows' scenarios from a base (the faithful profile when its camera is
//! ideal; the synthetic machine, its white noise the full machine's image
//! noise, localizer.sigma_um, unless sensors.sigma_vision_um is given).
struct CameraStudyVariant {
  std::string label;
  Scenario sc;
  bool oracle = false;  //!< also run the oracle on these runs
};
std::vector<CameraStudyVariant> camera_study_variants(const Scenario& base);

//! R_v of the modelled rows [m]: what stays white per frame (the per-frame edge,
//! the mark's own noise with the fiducial, and the machine's white part).
double modelled_sigma_vision_m(const Scenario& sc, bool fiducial);

struct CameraStudyRow {
  std::string label;
  std::vector<Summary> sse, mae, st;  //!< per die [m], [m], [s]
  Summary nis_mean, max_abs_rho;      //!< over the runs
  double nis_inside_share = 0.0;      //!< runs whose NIS lies in its band
  double white_share = 0.0;           //!< runs whose innovations are white
  double nis_band_low = 0.0, nis_band_high = 0.0, rho_bound = 0.0;  //!< for the median run's K
};

struct CameraStudyResult {
  int seeds = 0;
  std::vector<CameraStudyRow> rows;  //!< the variants, then the oracles
  const CameraStudyRow& row(const std::string& label) const;  //!< throws std::out_of_range
};

//! Seeds first_seed .. first_seed + seeds - 1.  Throws ConfigError.
CameraStudyResult run_camera_study(const Scenario& base, int seeds, std::uint64_t first_seed, int threads = 2);

}  // namespace poi_motion
