// Fixed-interval Rauch-Tung-Striebel smoother over one recorded trial, the
// offline counterpart of MultiRateKalmanFilter: the best estimate of the table
// and of the die offset at every tick given every encoder and vision sample of
// the trial (for learning the feedforward from the point-of-interest error).
//
// Forward pass: the filter's model and noises, every vision sample fused at
// its capture tick (offline there is no delay); bias re-opens at the given
// ticks.  Backward pass (k = N-2 .. 0):
//   C_k     = P_{k|k} F^T P_{k+1|k}^-1           (on the [p, v] block when the bias is pinned)
//   x_{k|N} = x_{k|k} + C_k (x_{k+1|N} - x_{k+1|k})
//   P_{k|N} = P_{k|k} + C_k (P_{k+1|N} - P_{k+1|k}) C_k^T
// Not real-time safe (allocates O(N) storage).
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <vector>

#include "poi_motion/estimation/multirate_kf.hpp"

namespace poi_motion {

//! One recorded trial on the estimator's clock (tick k at k h).
struct TrialRecord {
  std::vector<double> u_n;                   //!< input applied over (k, k+1] [N], one per tick
  std::vector<double> z_encoder_m;           //!< encoder sample at tick k [m]; NaN = missing
  std::vector<VisionSample> vision;          //!< frames with their capture times (table coordinates)
  std::vector<std::int64_t> die_change_ticks;  //!< ticks at which the bias re-opens by die_change_sigma_m
};

struct SmoothedTrial {
  std::vector<Eigen::Vector3d> x_filtered, x_smoothed;  //!< [p, v, b] per tick
  std::vector<Eigen::Matrix3d> P_filtered, P_smoothed;
  int frames_used = 0;                                  //!< finite frames inside the trial
};

//! Throws ConfigError on bad parameters or inconsistent lengths.
SmoothedTrial rts_smooth(const EstimatorParams& params, const TrialRecord& trial,
                         const Eigen::Vector3d& x0 = Eigen::Vector3d::Zero());

}  // namespace poi_motion
