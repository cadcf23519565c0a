// Statistics shared by the estimator (gating, NEES/NIS bands) and the
// experiment (Monte Carlo summaries), plus a portable seeded random source.
#pragma once

#include <cstdint>
#include <random>
#include <vector>

namespace poi_motion {

//! Standard normal CDF.
double normal_cdf(double x);
//! Inverse of the standard normal CDF for p in (0, 1) (Acklam + two Halley steps; ~1e-15).
double normal_quantile(double p);
//! Regularised lower incomplete gamma P(a, x).
double regularized_gamma_p(double a, double x);
//! Chi-square CDF with `dof` degrees of freedom.
double chi_square_cdf(double x, double dof);
//! Chi-square quantile: x with chi_square_cdf(x, dof) = p, p in (0, 1).
double chi_square_quantile(double p, double dof);

//! Sample summaries.  Not real-time safe (percentile copies and sorts).
double mean(const std::vector<double>& v);
double stddev(const std::vector<double>& v);  //!< unbiased (n - 1)
//! Percentile with linear interpolation between order statistics (NumPy's default).
double percentile(std::vector<double> v, double pct);
//! The same percentile of v, reordering v instead of copying it: no
//! allocation (nth_element), for diagnostics in a running loop.  The one
//! definition every p50 / p95 / p99 in the project uses.
double percentile_in_place(std::vector<double>& v, double pct);
inline double median(const std::vector<double>& v) { return percentile(v, 50.0); }

//! Seeded random source whose sequence is fixed by the C++ standard
//! (mt19937_64) and by our own transforms, so a seed gives the same numbers
//! with any standard library.  Real-time safe.
class Rng {
 public:
  explicit Rng(std::uint64_t seed) : engine_(seed) {}
  //! Uniform in [0, 1) with 53 random bits.
  double uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
  //! Standard normal (Marsaglia polar method).
  double normal();
  std::uint64_t next_u64() { return engine_(); }

 private:
  std::mt19937_64 engine_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

//! Derives independent stream seeds from one scenario seed (SplitMix64).
std::uint64_t derive_seed(std::uint64_t seed, std::uint64_t stream);

}  // namespace poi_motion
