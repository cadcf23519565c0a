// Tests for the statistics helpers: normal and chi-square quantiles and CDFs
// against SciPy, sample summaries against NumPy and hand cases, and the
// seeded random source.
#include "poi_motion/statistics.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <set>
#include <stdexcept>
#include <vector>

namespace poi_motion {
namespace {

constexpr double kRel = 1e-9;
const double kInf = std::numeric_limits<double>::infinity();
const double kNaN = std::numeric_limits<double>::quiet_NaN();

void expect_rel(double actual, double expected, double rel, const char* what) {
  EXPECT_TRUE(std::isfinite(actual)) << what;
  EXPECT_NEAR(actual, expected, rel * std::fabs(expected)) << what;
}

// ---------------------------------------------------------------------------
// Values from SciPy (scipy.stats.norm / chi2).

TEST(NormalQuantile, MatchesScipy) {
  expect_rel(normal_quantile(0.975), 1.959963984540054, kRel, "norm.ppf(0.975)");
  expect_rel(normal_quantile(0.999), 3.090232306167813, kRel, "norm.ppf(0.999)");
  expect_rel(normal_quantile(1e-10), -6.361340902404056, kRel, "norm.ppf(1e-10)");
  expect_rel(normal_quantile(0.9999999), 5.199337582290661, kRel, "norm.ppf(0.9999999)");
}

TEST(NormalQuantile, SymmetryAndCentre) {
  EXPECT_NEAR(normal_quantile(0.5), 0.0, 1e-15);
  // Dyadic p, so that 1 - p is exact; 3/128 lies just below the lower region
  // boundary 0.02425 of the rational approximation.
  for (double p : {0x1.0p-12, 1.0 / 1024.0, 3.0 / 128.0, 0.125, 0.3125, 0.4375}) {
    EXPECT_NEAR(normal_quantile(p), -normal_quantile(1.0 - p), 1e-12 * std::fabs(normal_quantile(p))) << p;
  }
}

// The upper tail: normal_cdf(x) near 1 cannot resolve 1 - p, so a refinement
// on p itself would stall at the base approximation's ~1e-9; the quantile
// must be the mirror of the (exactly refined) lower tail.
TEST(NormalQuantile, DeepUpperTailMatchesScipy) {
  // scipy.stats.norm.ppf(1 - 2**-40) = 7.047700256664409
  EXPECT_NEAR(normal_quantile(1.0 - 0x1.0p-40), 7.047700256664409, 1e-13 * 7.047700256664409);
  EXPECT_NEAR(normal_quantile(1.0 - 0x1.0p-40), -normal_quantile(0x1.0p-40), 1e-13 * 7.047700256664409);
}

TEST(NormalQuantile, InvertsCdf) {
  for (double p : {1e-15, 1e-10, 1e-4, 0.02, 0.02425, 0.025, 0.2, 0.5, 0.8, 0.975, 0.97575, 0.999, 1.0 - 1e-9}) {
    const double x = normal_quantile(p);
    EXPECT_NEAR(normal_cdf(x), p, 1e-12 * std::max(p, 1e-3)) << p;
  }
  // Monotone across the region boundaries of the rational approximation.
  double prev = -kInf;
  for (double p = 0.001; p < 1.0; p += 0.001) {
    const double x = normal_quantile(p);
    EXPECT_GT(x, prev) << p;
    prev = x;
  }
}

TEST(NormalCdf, KnownValues) {
  EXPECT_DOUBLE_EQ(normal_cdf(0.0), 0.5);
  expect_rel(normal_cdf(1.959963984540054), 0.975, 1e-12, "cdf(1.96)");
  expect_rel(normal_cdf(-6.361340902404056), 1e-10, 1e-8, "cdf(-6.36)");
  EXPECT_EQ(normal_cdf(kInf), 1.0);
  EXPECT_EQ(normal_cdf(-kInf), 0.0);
}

TEST(ChiSquareQuantile, MatchesScipy) {
  expect_rel(chi_square_quantile(0.9999, 1), 15.136705226623606, kRel, "chi2.ppf(0.9999, 1)");
  expect_rel(chi_square_quantile(0.99, 1), 6.6348966010212145, kRel, "chi2.ppf(0.99, 1)");
  expect_rel(chi_square_quantile(0.025, 600), 534.0185504659327, kRel, "chi2.ppf(0.025, 600)");
  expect_rel(chi_square_quantile(0.975, 600), 669.7691522164112, kRel, "chi2.ppf(0.975, 600)");
  expect_rel(chi_square_quantile(0.5, 3), 2.3659738843753377, kRel, "chi2.ppf(0.5, 3)");
  expect_rel(chi_square_quantile(0.95, 2), 5.991464547107979, kRel, "chi2.ppf(0.95, 2)");
  expect_rel(chi_square_quantile(0.001, 5), 0.2102126026292192, kRel, "chi2.ppf(0.001, 5)");
  expect_rel(chi_square_quantile(0.999, 50), 86.66081519040317, kRel, "chi2.ppf(0.999, 50)");
}

TEST(ChiSquareCdf, MatchesScipy) {
  expect_rel(chi_square_cdf(3.0, 4), 0.4421745996289252, kRel, "chi2.cdf(3, 4)");
  expect_rel(chi_square_cdf(700.0, 600), 0.9971042274681777, kRel, "chi2.cdf(700, 600)");
}

TEST(ChiSquareCdf, ClosedForms) {
  // dof 2: 1 - e^{-x/2}; dof 1: erf(sqrt(x/2)).
  for (double x : {0.01, 0.5, 1.0, 3.0, 10.0, 40.0}) {
    expect_rel(chi_square_cdf(x, 2.0), -std::expm1(-0.5 * x), 1e-12, "dof 2");
    expect_rel(chi_square_cdf(x, 1.0), std::erf(std::sqrt(0.5 * x)), 1e-12, "dof 1");
  }
  EXPECT_EQ(chi_square_cdf(0.0, 3.0), 0.0);
  EXPECT_EQ(chi_square_cdf(-1.0, 3.0), 0.0);
}

TEST(ChiSquareQuantile, InvertsCdf) {
  for (double dof : {1.0, 2.0, 3.0, 5.0, 17.0, 50.0, 600.0}) {
    for (double p : {1e-6, 0.001, 0.025, 0.5, 0.95, 0.975, 0.9999}) {
      const double x = chi_square_quantile(p, dof);
      EXPECT_GT(x, 0.0) << dof << " " << p;
      EXPECT_NEAR(chi_square_cdf(x, dof), p, 1e-10 * std::max(p, 1e-2)) << dof << " " << p;
    }
  }
}

TEST(Quantiles, ThrowDomainErrorOutsideOpenUnitInterval) {
  for (double p : {0.0, 1.0, -0.5, 1.5, -kInf, kInf, kNaN}) {
    EXPECT_THROW(normal_quantile(p), std::domain_error) << p;
    EXPECT_THROW(chi_square_quantile(p, 3.0), std::domain_error) << p;
    EXPECT_THROW(chi_square_quantile(p, 1.0), std::domain_error) << p;
  }
  EXPECT_THROW(chi_square_quantile(0.5, 0.0), std::domain_error);
  EXPECT_THROW(chi_square_quantile(0.5, -2.0), std::domain_error);
  EXPECT_THROW(chi_square_quantile(0.5, kNaN), std::domain_error);
}

// ---------------------------------------------------------------------------
// Sample summaries.

TEST(Percentile, MatchesNumpyLinear) {
  // numpy.percentile([3,1,4,1,5,9,2,6], [0,25,50,95,100]) = [1, 1.75, 3.5, 7.95, 9]
  const std::vector<double> v = {3, 1, 4, 1, 5, 9, 2, 6};
  EXPECT_DOUBLE_EQ(percentile(v, 0.0), 1.0);
  EXPECT_DOUBLE_EQ(percentile(v, 25.0), 1.75);
  EXPECT_DOUBLE_EQ(percentile(v, 50.0), 3.5);
  EXPECT_NEAR(percentile(v, 95.0), 7.95, 1e-12);
  EXPECT_DOUBLE_EQ(percentile(v, 100.0), 9.0);
  EXPECT_DOUBLE_EQ(median(v), 3.5);
  // The argument is taken by value: the caller's vector is not sorted.
  EXPECT_EQ(v[0], 3.0);
  EXPECT_EQ(v[7], 6.0);
}

// The in-place percentile (the one the ROS diagnostics use) against a plain
// sort-and-interpolate written here, on random samples of every size 1..60
// and on ties, at the percentiles the project reports.
TEST(Percentile, InPlaceEqualsSortedInterpolation) {
  Rng rng(7);
  for (std::size_t n = 1; n <= 60; ++n) {
    std::vector<double> v(n);
    for (double& x : v) x = std::floor(10.0 * rng.uniform());  // ties included
    std::vector<double> sorted = v;
    std::sort(sorted.begin(), sorted.end());
    for (double pct : {0.0, 1.0, 25.0, 50.0, 95.0, 99.0, 100.0}) {
      const double pos = pct / 100.0 * static_cast<double>(n - 1);
      const std::size_t i = static_cast<std::size_t>(pos);
      const double want = i + 1 < n ? sorted[i] + (pos - static_cast<double>(i)) * (sorted[i + 1] - sorted[i]) : sorted[i];
      std::vector<double> w = v;
      EXPECT_NEAR(percentile_in_place(w, pct), want, 1e-12) << "n " << n << " pct " << pct;
      EXPECT_NEAR(percentile(v, pct), want, 1e-12) << "n " << n << " pct " << pct;
    }
  }
  std::vector<double> none;
  EXPECT_TRUE(std::isnan(percentile_in_place(none, 99.0)));
}

TEST(Percentile, SmallAndOddSamples) {
  EXPECT_TRUE(std::isnan(percentile({}, 50.0)));
  EXPECT_EQ(percentile({4.0}, 0.0), 4.0);
  EXPECT_EQ(percentile({4.0}, 50.0), 4.0);
  EXPECT_EQ(percentile({4.0}, 100.0), 4.0);
  EXPECT_DOUBLE_EQ(median({5.0, 1.0, 3.0}), 3.0);
  EXPECT_DOUBLE_EQ(percentile({10.0, 20.0}, 30.0), 13.0);
}

TEST(Percentile, InfiniteEntriesGiveInfWithoutNaN) {
  // Never-settled runs are recorded as +inf and sort last.
  const std::vector<double> v = {2.0, kInf, 1.0, 3.0, kInf};  // sorted: 1 2 3 inf inf
  EXPECT_EQ(percentile(v, 0.0), 1.0);
  EXPECT_EQ(percentile(v, 25.0), 2.0);
  EXPECT_DOUBLE_EQ(percentile(v, 40.0), 2.6);  // pos 1.6 between finite entries
  EXPECT_EQ(percentile(v, 50.0), 3.0);
  for (double pct : {51.0, 60.0, 75.0, 95.0, 99.9, 100.0}) {
    const double x = percentile(v, pct);
    EXPECT_FALSE(std::isnan(x)) << pct;
    EXPECT_EQ(x, kInf) << pct;
  }
  // Only infinities.
  EXPECT_EQ(percentile({kInf, kInf, kInf}, 50.0), kInf);
  EXPECT_EQ(percentile({kInf, kInf}, 95.0), kInf);
  EXPECT_EQ(percentile({kInf}, 95.0), kInf);
  // One never-settled run of many: the 95th percentile of 20 runs
  // (pos 18.05) interpolates towards the +inf at the top.
  std::vector<double> st(19, 0.02);
  st.push_back(kInf);
  EXPECT_EQ(percentile(st, 95.0), kInf);
  EXPECT_DOUBLE_EQ(percentile(st, 90.0), 0.02);
  EXPECT_DOUBLE_EQ(median(st), 0.02);
}

TEST(Summaries, MeanAndStddevHandCases) {
  EXPECT_DOUBLE_EQ(mean({1.0, 2.0, 3.0, 4.0}), 2.5);
  EXPECT_DOUBLE_EQ(mean({-2.0}), -2.0);
  EXPECT_TRUE(std::isnan(mean({})));
  // Unbiased: {2,4,4,4,5,5,7,9}: sum of squares 32 over n-1 = 7.
  EXPECT_DOUBLE_EQ(stddev({2, 4, 4, 4, 5, 5, 7, 9}), std::sqrt(32.0 / 7.0));
  EXPECT_DOUBLE_EQ(stddev({1.0, 3.0}), std::sqrt(2.0));
  EXPECT_EQ(stddev({5.0, 5.0, 5.0}), 0.0);
  EXPECT_TRUE(std::isnan(stddev({1.0})));
  EXPECT_TRUE(std::isnan(stddev({})));
  // Large offset: the two-pass formula keeps the digits.
  EXPECT_NEAR(stddev({1e9 + 1.0, 1e9 + 2.0, 1e9 + 3.0}), 1.0, 1e-12);
  EXPECT_EQ(mean({1.0, kInf}), kInf);
}

// ---------------------------------------------------------------------------
// Rng.

TEST(Rng, SameSeedSameSequence) {
  Rng a(12345), b(12345);
  for (int i = 0; i < 1000; ++i) {
    ASSERT_EQ(a.uniform(), b.uniform()) << i;
    ASSERT_EQ(a.normal(), b.normal()) << i;
    ASSERT_EQ(a.next_u64(), b.next_u64()) << i;
  }
}

TEST(Rng, DifferentSeedsDiffer) {
  Rng a(1), b(2);
  int equal = 0;
  for (int i = 0; i < 1000; ++i) equal += (a.uniform() == b.uniform()) ? 1 : 0;
  EXPECT_EQ(equal, 0);
  Rng c(1), d(2);
  int equal_n = 0;
  for (int i = 0; i < 1000; ++i) equal_n += (c.normal() == d.normal()) ? 1 : 0;
  EXPECT_EQ(equal_n, 0);
}

TEST(Rng, MatchesStandardMt19937_64) {
  // The sequence is fixed by the standard: the 10000th output of a
  // default-seeded mt19937_64 is 9981545732273789042 ([rand.predef]).
  std::mt19937_64 ref;
  Rng r(std::mt19937_64::default_seed);
  std::uint64_t last = 0;
  for (int i = 0; i < 10000; ++i) {
    last = r.next_u64();
    ASSERT_EQ(last, ref()) << i;
  }
  EXPECT_EQ(last, 9981545732273789042ULL);
}

TEST(Rng, UniformInHalfOpenUnitInterval) {
  Rng r(7);
  const int n = 200000;
  double sum = 0.0, lo = 1.0, hi = 0.0;
  for (int i = 0; i < n; ++i) {
    const double u = r.uniform();
    ASSERT_GE(u, 0.0);
    ASSERT_LT(u, 1.0);
    sum += u;
    lo = std::min(lo, u);
    hi = std::max(hi, u);
  }
  EXPECT_NEAR(sum / n, 0.5, 0.005);  // sigma of the mean: 6.5e-4
  EXPECT_LT(lo, 1e-3);
  EXPECT_GT(hi, 1.0 - 1e-3);
}

TEST(Rng, NormalMoments) {
  Rng r(20240607);
  const int n = 200000;
  std::vector<double> x(n);
  for (double& v : x) v = r.normal();
  double m = 0.0;
  for (double v : x) m += v;
  m /= n;
  double m2 = 0.0, m4 = 0.0;
  for (double v : x) {
    const double d = v - m;
    m2 += d * d;
    m4 += d * d * d * d;
  }
  m2 /= n;
  m4 /= n;
  EXPECT_NEAR(m, 0.0, 0.01);           // sigma 2.2e-3
  EXPECT_NEAR(m2, 1.0, 0.01);          // sigma 3.2e-3
  EXPECT_NEAR(m4 / (m2 * m2), 3.0, 0.05);  // sigma 1.1e-2
  for (double v : x) ASSERT_TRUE(std::isfinite(v));
}

TEST(DeriveSeed, DistinctStreams) {
  for (std::uint64_t seed : {0ULL, 1ULL, 2ULL, 42ULL, 0xFFFFFFFFFFFFFFFFULL}) {
    std::set<std::uint64_t> seen;
    for (std::uint64_t s = 0; s < 100; ++s) seen.insert(derive_seed(seed, s));
    EXPECT_EQ(seen.size(), 100u) << seed;
  }
  // Deterministic, and the streams of neighbouring seeds do not coincide.
  EXPECT_EQ(derive_seed(5, 3), derive_seed(5, 3));
  std::set<std::uint64_t> all;
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    for (std::uint64_t s = 0; s < 100; ++s) all.insert(derive_seed(seed, s));
  }
  EXPECT_EQ(all.size(), 1000u);
  // Different streams give different random sequences.
  Rng a(derive_seed(1, 0)), b(derive_seed(1, 1));
  EXPECT_NE(a.next_u64(), b.next_u64());
}

}  // namespace
}  // namespace poi_motion
