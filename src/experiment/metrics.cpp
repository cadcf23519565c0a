#include "poi_motion/experiment/metrics.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>

#include "poi_motion/statistics.hpp"

namespace poi_motion {

DieMetrics compute_die_metrics(const std::vector<double>& z_true_m, const std::vector<double>& z_hat_m,
                               double z_true_end_m, double target_m, double h_s, double band_m) {
  if (z_true_m.size() != z_hat_m.size() || z_true_m.empty()) {
    throw std::invalid_argument("compute_die_metrics: true and estimated series must have the same, non-zero length");
  }
  DieMetrics m;
  m.sse_m = std::fabs(z_true_end_m - target_m);
  double sum = 0.0;
  for (std::size_t k = 0; k < z_true_m.size(); ++k) sum += std::fabs(z_true_m[k] - z_hat_m[k]);
  m.mae_m = sum / static_cast<double>(z_true_m.size());
  // Last sample outside the band; the end state counts as one more sample.
  if (std::fabs(z_true_end_m - target_m) > band_m) {
    m.st_s = std::numeric_limits<double>::quiet_NaN();
    return m;
  }
  std::size_t settled_from = 0;
  for (std::size_t k = z_true_m.size(); k-- > 0;) {
    if (std::fabs(z_true_m[k] - target_m) > band_m) {
      settled_from = k + 1;
      break;
    }
  }
  m.st_s = static_cast<double>(settled_from) * h_s;
  return m;
}

Summary summarize(const std::vector<double>& v) {
  Summary s;
  s.n = static_cast<int>(v.size());
  if (v.empty()) return s;
  std::vector<double> finite, with_inf;
  int never = 0;
  for (double x : v) {
    if (std::isnan(x)) {
      ++never;
      with_inf.push_back(std::numeric_limits<double>::infinity());
    } else {
      finite.push_back(x);
      with_inf.push_back(x);
    }
  }
  s.never_share = static_cast<double>(never) / static_cast<double>(v.size());
  s.mean = finite.empty() ? std::numeric_limits<double>::quiet_NaN() : mean(finite);
  s.stddev = finite.size() < 2 ? std::numeric_limits<double>::quiet_NaN() : stddev(finite);
  s.median = percentile(with_inf, 50.0);
  s.p95 = percentile(with_inf, 95.0);
  return s;
}

}  // namespace poi_motion
