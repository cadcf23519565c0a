// Per-die metrics of the first seed (section VII), exactly as MISSION.md defines them:
//   SSE = |true die position - target| at the end of its iteration;
//   MAE = mean |true - estimated die position| over the iteration;
//   ST  = time from the iteration start after which |true - target| stays
//         within +-band (1 um); NaN when the last sample is still outside.
// Not real-time safe.
#pragma once

#include <vector>

namespace poi_motion {

struct DieMetrics {
  int die = 0;                       //!< 1-based
  double offset_m = 0.0;             //!< Delta_i [m]
  double sse_m = 0.0;                //!< [m]
  double mae_m = 0.0;                //!< [m]
  double st_s = 0.0;                 //!< [s], NaN = never settled
  double offset_error_end_m = 0.0;   //!< estimated - true offset at the end [m]
  double offset_sigma_end_m = 0.0;   //!< predicted standard deviation of the offset [m]
  int frames_fused = 0;              //!< vision frames fused during the iteration
};

//! SSE, MAE and ST from one iteration's samples (h_s apart, the first at the
//! iteration start) and the true position at its end.
DieMetrics compute_die_metrics(const std::vector<double>& z_true_m, const std::vector<double>& z_hat_m,
                               double z_true_end_m, double target_m, double h_s, double band_m = 1e-6);

//! Summary over Monte Carlo runs.
struct Summary {
  double mean = 0.0, median = 0.0, p95 = 0.0, stddev = 0.0;
  double never_share = 0.0;  //!< share of NaN (never settled) samples, ST only
  int n = 0;
};
//! NaN entries count as never (+inf) in median/p95 and are left out of the mean.
Summary summarize(const std::vector<double>& v);

}  // namespace poi_motion
