// Tests for the camera renderer (sim/camera.hpp): area-exact sub-pixel
// coverage, motion blur as the exact time average, optics blur, centroid
// fidelity, noise statistics and reproducibility, illumination, ROI borders,
// parameter validation and the allocation-free render loop.
//
// The renderer only outputs 8-bit frames.  Where a test needs the intensity
// before quantisation it uses `unquantised()`: the same scene is rendered n
// times with background and die grey both shifted by k/n - 1/2 (k = 0..n-1,
// the contrast is unchanged).  Rounding half up gives q_k = floor(I + k/n),
// and Hermite's identity sum_k floor(I + k/n) = floor(n I) recovers I from
// the mean of the q_k to within 1/n (exactly for integer I).  This needs no
// noise and a flat illumination, so that the shift passes unchanged through
// I = background + contrast * coverage.
#include "poi_motion/sim/camera.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <limits>
#include <new>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "poi_motion/statistics.hpp"
#include "poi_motion/validation.hpp"

// ---------------------------------------------------------------------------
// Heap instrument: every operator new while counting is on.

namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_allocations{0};
}  // namespace

// Not inlined: GCC 12 would otherwise see malloc/free through the inlined
// replacements and warn (-Wmismatched-new-delete) about its own pairing.
#if defined(__GNUC__)
#define POI_TEST_NOINLINE __attribute__((noinline))
#else
#define POI_TEST_NOINLINE
#endif
POI_TEST_NOINLINE void* operator new(std::size_t n) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
POI_TEST_NOINLINE void* operator new[](std::size_t n) { return operator new(n); }
POI_TEST_NOINLINE void operator delete(void* p) noexcept { std::free(p); }
POI_TEST_NOINLINE void operator delete[](void* p) noexcept { std::free(p); }
POI_TEST_NOINLINE void operator delete(void* p, std::size_t) noexcept { std::free(p); }
POI_TEST_NOINLINE void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

namespace poi_motion {
namespace {

constexpr double kContrast = 150.0;  // die 200 - background 50

//! Noise-free, unblurred, flat illumination, contrast 150.
CameraParams clean_params(int width = 128, int height = 128) {
  CameraParams p;
  p.width_px = width;
  p.height_px = height;
  p.background_grey = 50.0;
  p.die_grey = 200.0;
  p.optics_blur_sigma_px = 0.0;
  p.illumination_falloff = 0.0;
  p.illumination_gradient = 0.0;
  p.read_noise_grey = 0.0;
  p.electrons_per_grey = 0.0;
  return p;
}

// Pixel units: column c covers u in [c, c + 1), u = x / pixel + width / 2.
double x_of_u(const CameraParams& p, double u) { return (u - 0.5 * p.width_px) * p.pixel_m; }
double y_of_v(const CameraParams& p, double v) { return (v - 0.5 * p.height_px) * p.pixel_m; }
double half_px(const CameraParams& p) { return 0.5 * p.die_size_m / p.pixel_m; }

SceneDie die_at_px(const CameraParams& p, double u0, double u1, double v) {
  return SceneDie{x_of_u(p, u0), x_of_u(p, u1), y_of_v(p, v)};
}

cv::Mat render(const CameraParams& p, const std::vector<SceneDie>& dies, std::uint64_t seed = 1) {
  CameraRenderer cam(p);
  Rng rng(seed);
  cv::Mat out;
  cam.render(dies, rng, out);
  return out;
}

//! Mean of the n shifted renders (see the file comment), CV_64F.
cv::Mat unquantised(const CameraParams& p, const std::vector<SceneDie>& dies, int n = 2048) {
  cv::Mat sum = cv::Mat::zeros(p.height_px, p.width_px, CV_64F);
  cv::Mat frame;
  Rng rng(1);
  for (int k = 0; k < n; ++k) {
    CameraParams q = p;
    const double shift = static_cast<double>(k) / n - 0.5;
    q.background_grey += shift;
    q.die_grey += shift;
    CameraRenderer cam(q);
    cam.render(dies, rng, frame);
    for (int r = 0; r < p.height_px; ++r) {
      const unsigned char* f = frame.ptr<unsigned char>(r);
      double* s = sum.ptr<double>(r);
      for (int c = 0; c < p.width_px; ++c) s[c] += f[c];
    }
  }
  return sum / n;
}

// ---------------------------------------------------------------------------
// References, written independently of the renderer.
//
// Unblurred: the static overlap, and its time average by the antiderivative
// F of the static overlap as a function of the die centre,
// colcov = (F(u1) - F(u0)) / (u1 - u0).
// Blurred: the pixel integral of the Gaussian-blurred die, averaged over the
// exposure, by Gauss-Legendre quadrature in x (over the pixel) and in t.

double overlap(double a, double b, double lo, double hi) { return std::max(0.0, std::min(b, hi) - std::max(a, lo)); }
double half_square(double z) { return z > 0.0 ? 0.5 * z * z : 0.0; }
double antiderivative(double u, double h, int c) {
  return half_square(u + h - c) - half_square(u + h - c - 1) - half_square(u - h - c) + half_square(u - h - c - 1);
}
double ref_colcov(int c, double u0, double u1, double h) {
  if (u0 == u1) return overlap(c, c + 1.0, u0 - h, u0 + h);
  return (antiderivative(u1, h, c) - antiderivative(u0, h, c)) / (u1 - u0);
}

//! 20-point Gauss-Legendre rule on [0, 1] (Newton on P_20).
struct GaussLegendre {
  static constexpr int kN = 20;
  double x[kN], w[kN];
  GaussLegendre() {
    for (int i = 0; i < kN; ++i) {
      double z = std::cos(M_PI * (i + 0.75) / (kN + 0.5)), dp = 1.0;
      for (int it = 0; it < 100; ++it) {
        double p0 = 1.0, p1 = z;
        for (int k = 2; k <= kN; ++k) {
          const double p2 = ((2.0 * k - 1.0) * z * p1 - (k - 1.0) * p0) / k;
          p0 = p1;
          p1 = p2;
        }
        dp = kN * (z * p1 - p0) / (z * z - 1.0);
        const double dz = p1 / dp;
        z -= dz;
        if (std::fabs(dz) < 1e-16) break;
      }
      x[i] = 0.5 * (1.0 - z);
      w[i] = 1.0 / ((1.0 - z * z) * dp * dp);  // = 2 / ((1 - z^2) P'^2) / 2
    }
  }
};
const GaussLegendre kGL;

//! Pixel [i, i+1) coverage by [m - h, m + h] blurred by sigma, m moving
//! linearly from m0 to m1; composite quadrature (pieces of <= 0.25 sigma).
double ref_profile(int i, double m0, double m1, double h, double sigma) {
  if (sigma == 0.0) return ref_colcov(i, m0, m1, h);
  const int nx = std::max(1, static_cast<int>(std::ceil(4.0 / sigma)));
  const int nt = m1 == m0 ? 1 : std::max(1, static_cast<int>(std::ceil(4.0 * std::fabs(m1 - m0) / sigma)));
  double sum = 0.0;
  for (int px = 0; px < nx; ++px) {
    for (int pt = 0; pt < nt; ++pt) {
      for (int a = 0; a < GaussLegendre::kN; ++a) {
        const double x = i + (px + kGL.x[a]) / nx;
        for (int b = 0; b < GaussLegendre::kN; ++b) {
          const double m = m0 + (m1 - m0) * (pt + kGL.x[b]) / nt;
          sum += kGL.w[a] * kGL.w[b] * (normal_cdf((x - (m - h)) / sigma) - normal_cdf((x - (m + h)) / sigma));
        }
      }
    }
  }
  return sum / (nx * nt);
}

struct PxDie {
  double u0, u1, v;
};

//! Reference coverage image (sum of the dies, clamped to [0, 1]), CV_64F.
cv::Mat ref_coverage(const CameraParams& p, const std::vector<PxDie>& dies) {
  cv::Mat cov = cv::Mat::zeros(p.height_px, p.width_px, CV_64F);
  const double h = half_px(p), s = p.optics_blur_sigma_px;
  for (const PxDie& d : dies) {
    std::vector<double> col(p.width_px), row(p.height_px);
    for (int c = 0; c < p.width_px; ++c) col[c] = ref_profile(c, d.u0, d.u1, h, s);
    for (int r = 0; r < p.height_px; ++r) row[r] = ref_profile(r, d.v, d.v, h, s);
    for (int r = 0; r < p.height_px; ++r) {
      for (int c = 0; c < p.width_px; ++c) cov.at<double>(r, c) += row[r] * col[c];
    }
  }
  cv::min(cov, 1.0, cov);
  cv::max(cov, 0.0, cov);
  return cov;
}

cv::Mat ref_intensity(const CameraParams& p, const std::vector<PxDie>& dies) {
  return p.background_grey + (p.die_grey - p.background_grey) * ref_coverage(p, dies);
}

std::vector<SceneDie> to_scene(const CameraParams& p, const std::vector<PxDie>& dies) {
  std::vector<SceneDie> s;
  for (const PxDie& d : dies) s.push_back(die_at_px(p, d.u0, d.u1, d.v));
  return s;
}

double max_abs_diff(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat a64, b64;
  a.convertTo(a64, CV_64F);
  b.convertTo(b64, CV_64F);
  return cv::norm(a64, b64, cv::NORM_INF);
}

//! Centroid (column, row) of (I - background) in pixel units (pixel centres at c + 1/2).
cv::Point2d centroid(const cv::Mat& img, double background) {
  cv::Mat f;
  img.convertTo(f, CV_64F);
  double s = 0.0, sx = 0.0, sy = 0.0;
  for (int r = 0; r < f.rows; ++r) {
    for (int c = 0; c < f.cols; ++c) {
      const double w = f.at<double>(r, c) - background;
      s += w;
      sx += w * (c + 0.5);
      sy += w * (r + 0.5);
    }
  }
  return {sx / s, sy / s};
}

// ---------------------------------------------------------------------------
// Frame conventions.

// GIVEN a die centred at (0, 0) WHEN rendered THEN the frame is mirror
// symmetric about the ROI centre (column c and width - 1 - c agree).
TEST(CameraFrame, CentredDieIsSymmetric) {
  CameraParams p = clean_params(128, 96);
  p.optics_blur_sigma_px = 1.0;
  const cv::Mat img = render(p, {SceneDie{0.0, 0.0, 0.0}});
  cv::Mat flipped;
  cv::flip(img, flipped, -1);
  EXPECT_EQ(cv::countNonZero(img != flipped), 0);
  EXPECT_EQ(img.at<unsigned char>(48, 64), 200);
  EXPECT_EQ(img.at<unsigned char>(0, 0), 50);
}

// +x is to the right (columns grow), +y downwards (rows grow).
TEST(CameraFrame, AxesPointRightAndDown) {
  const CameraParams p = clean_params();
  const cv::Point2d c = centroid(render(p, {SceneDie{20 * p.pixel_m, 20 * p.pixel_m, 10 * p.pixel_m}}), 50.0);
  EXPECT_NEAR(c.x, 64.0 + 20.0, 1e-2);
  EXPECT_NEAR(c.y, 64.0 + 10.0, 1e-2);
}

// ---------------------------------------------------------------------------
// Area-exact coverage.

// GIVEN a static die with sub-pixel edges (left edge 0.3 px into column 40,
// top edge 0.6 px into row 30), no blur, noise or illumination WHEN rendered
// THEN every pixel is background + 150 * covered fraction to rounding.
TEST(CameraCoverage, StaticEdgePixelsAreAreaFractions) {
  const CameraParams p = clean_params();
  const double h = half_px(p);  // 28.571... px
  const double u = 40.3 + h, v = 30.6 + h;
  const cv::Mat img = render(p, {die_at_px(p, u, u, v)});
  const cv::Mat cov = ref_coverage(p, {{u, u, v}});
  int partial = 0;
  for (int r = 0; r < p.height_px; ++r) {
    for (int c = 0; c < p.width_px; ++c) {
      const double expected = 50.0 + kContrast * cov.at<double>(r, c);
      ASSERT_LE(std::fabs(img.at<unsigned char>(r, c) - expected), 0.5 + 1e-9) << r << "," << c;
      const double f = cov.at<double>(r, c);
      partial += f > 0.0 && f < 1.0;
    }
  }
  EXPECT_GT(partial, 200);  // the perimeter
  // Named pixels: left edge column 40 is 0.7 covered, top row 30 is 0.4.
  EXPECT_EQ(img.at<unsigned char>(50, 40), 155);  // 50 + 150 * 0.7
  EXPECT_EQ(img.at<unsigned char>(30, 50), 110);  // 50 + 150 * 0.4
  EXPECT_EQ(img.at<unsigned char>(30, 40), 92);   // 50 + 150 * 0.7 * 0.4
  EXPECT_EQ(img.at<unsigned char>(50, 39), 50);
  EXPECT_EQ(img.at<unsigned char>(50, 41), 200);
}

// The sum of (I - background) / 150 is the die area: from the 8-bit frame
// within the rounding bound of its partial pixels, and from the unquantised
// intensity to < 1e-6 relative.
TEST(CameraCoverage, SumIsDieAreaExactly) {
  const CameraParams p = clean_params();
  const double h = half_px(p), area = 4.0 * h * h;
  Rng pos(7);
  for (int trial = 0; trial < 3; ++trial) {
    const double u = 64.0 + 4.0 * (pos.uniform() - 0.5), v = 64.0 + 4.0 * (pos.uniform() - 0.5);
    const std::vector<SceneDie> dies{die_at_px(p, u, u, v)};
    const cv::Mat img = render(p, dies);
    const cv::Mat cov = ref_coverage(p, {{u, u, v}});
    double sum8 = 0.0;
    int partial = 0;
    for (int r = 0; r < p.height_px; ++r) {
      for (int c = 0; c < p.width_px; ++c) {
        sum8 += (img.at<unsigned char>(r, c) - 50.0) / kContrast;
        const double f = cov.at<double>(r, c);
        partial += f > 0.0 && f < 1.0;
      }
    }
    EXPECT_LE(std::fabs(sum8 - area), 0.5 * partial / kContrast) << "8-bit, trial " << trial;

    const cv::Mat exact = unquantised(p, dies);
    const double sum = cv::sum(exact - 50.0)[0] / kContrast;
    EXPECT_LT(std::fabs(sum - area) / area, 1e-6) << "unquantised, trial " << trial << ": " << sum << " vs " << area;
    // ... and pixel by pixel (the recovery is good to 1/2048 grey).
    EXPECT_LT(max_abs_diff(exact, 50.0 + kContrast * cov), 1.0 / 2048 + 1e-9);
  }
}

// The blur moves intensity about but keeps the sum (away from the border).
TEST(CameraCoverage, BlurKeepsTheSum) {
  CameraParams p = clean_params();
  p.optics_blur_sigma_px = 1.0;
  const double h = half_px(p), area = 4.0 * h * h;
  const cv::Mat exact = unquantised(p, {die_at_px(p, 63.37, 64.91, 64.18)}, 1024);
  const double sum = cv::sum(exact - 50.0)[0] / kContrast;
  EXPECT_LT(std::fabs(sum - area) / area, 2e-5) << sum << " vs " << area;
}

// ---------------------------------------------------------------------------
// Motion blur.

// GIVEN a die moving 2 px during the exposure WHEN rendered THEN the profile
// along x is the analytic time-averaged coverage: a ramp 2 px wide at each
// edge (2-3 partial columns instead of 1) centred on the mean edge position.
TEST(CameraMotionBlur, TwoPixelMoveGivesTwoPixelRamp) {
  const CameraParams p = clean_params();
  const double h = half_px(p);
  const double u0 = 62.3, u1 = 64.3, v = 64.0;
  const std::vector<SceneDie> dies{die_at_px(p, u0, u1, v)};
  const cv::Mat img = render(p, dies);
  const cv::Mat exact = unquantised(p, dies);
  const int row = 64;  // fully inside the die in y
  int partial_left = 0, partial_right = 0;
  double left_mass = 0.0;
  for (int c = 0; c < p.width_px; ++c) {
    const double f = ref_colcov(c, u0, u1, h);
    EXPECT_LE(std::fabs(img.at<unsigned char>(row, c) - (50.0 + kContrast * f)), 0.5 + 1e-9) << c;
    EXPECT_NEAR(exact.at<double>(row, c), 50.0 + kContrast * f, 1.0 / 2048 + 1e-9) << c;
    const double m = (img.at<unsigned char>(row, c) - 50.0) / kContrast;
    if (m > 0.0 && m < 1.0) (c < 64 ? partial_left : partial_right) += 1;
    if (c < 64) left_mass += (exact.at<double>(row, c) - 50.0) / kContrast;
  }
  EXPECT_GE(partial_left, 2);
  EXPECT_LE(partial_left, 3);
  EXPECT_GE(partial_right, 2);
  EXPECT_LE(partial_right, 3);
  // The ramp rises linearly over 2 px: the column fully inside it (34, for a
  // left edge moving from 33.73 to 35.73) is covered for the fraction of the
  // exposure its centre is, (34.5 - 33.73) / 2.
  const double e0 = u0 - h;
  const int inside = static_cast<int>(std::ceil(e0));
  EXPECT_NEAR(exact.at<double>(row, inside), 50.0 + kContrast * (inside + 0.5 - e0) / 2.0, 1e-3);
  // Mass left of column 64 = 64 - (mean left edge) = 64 - (e0 + 1).
  EXPECT_NEAR(left_mass, 64.0 - (e0 + 1.0), 1e-3);

  // The static die at the start has one partial column per edge.
  const cv::Mat still = render(p, {die_at_px(p, u0, u0, v)});
  int partial_static = 0;
  for (int c = 0; c < p.width_px; ++c) {
    const int g = still.at<unsigned char>(row, c);
    partial_static += g > 50 && g < 200;
  }
  EXPECT_EQ(partial_static, 2);
}

// Motion by 0 is the static render, bit for bit (noise included, same seed);
// the direction of the motion does not matter for a time average.
TEST(CameraMotionBlur, NoMotionEqualsStaticAndDirectionDoesNotMatter) {
  const CameraParams p;  // defaults: blur, illumination and noise
  const SceneDie still{12.3e-6, 12.3e-6, -4.1e-6};
  // x_start == x_end is the static die; a vanishing motion (1e-15 m) is
  // continuous with it (x_start == x_end is handled without a division).
  const cv::Mat a = render(p, {still}, 42);
  const cv::Mat b = render(p, {SceneDie{12.3e-6, 12.3e-6 + 1e-15, -4.1e-6}}, 42);
  EXPECT_EQ(cv::countNonZero(a != b), 0);
  CameraParams q = clean_params();
  q.optics_blur_sigma_px = 1.0;
  const std::vector<SceneDie> moving{SceneDie{12.3e-6, 12.3e-6 + 1e-15, -4.1e-6}};
  EXPECT_LT(max_abs_diff(unquantised(q, {still}, 256), unquantised(q, moving, 256)), 1.0 / 256 + 1e-9);
  EXPECT_EQ(cv::countNonZero(render(q, {still}) != render(q, moving)), 0);
  // Static means the profile of a static die.
  const double h = half_px(q);
  const double u = 12.3e-6 / q.pixel_m + 64.0, v = -4.1e-6 / q.pixel_m + 64.0;
  q.optics_blur_sigma_px = 0.0;
  const cv::Mat s = render(q, {still});
  const int row = static_cast<int>(v);  // fully inside the die in y
  for (int c = 0; c < q.width_px; ++c) {
    const double expected = 50.0 + kContrast * overlap(c, c + 1.0, u - h, u + h);
    EXPECT_LE(std::fabs(s.at<unsigned char>(row, c) - expected), 0.5 + 1e-9) << c;
  }
  // The direction of the motion does not matter.
  EXPECT_EQ(cv::countNonZero(render(p, {SceneDie{0.0, 7e-6, 0.0}}, 3) != render(p, {SceneDie{7e-6, 0.0, 0.0}}, 3)), 0);
}

// ---------------------------------------------------------------------------
// Optics blur.

// GIVEN an edge at any sub-pixel phase and sigma = 1 px WHEN rendered THEN
// the profile across it is the erf of the optics: within 1 grey of the erf
// at the pixel centres (with the pixel's own 1 px aperture, variance 1/12
// px^2, added: sigma sqrt(1 + 1/12)), and to the dither resolution equal to
// the erf of sigma 1 px integrated over each pixel.  A discrete blur
// (cv::GaussianBlur of the pixel coverage, the kernel sampled on the grid)
// misses by more than 1 grey at some phases: the reason the renderer blurs
// analytically.
TEST(CameraOpticsBlur, EdgeProfileIsErfAtEveryPhase) {
  CameraParams p = clean_params();
  p.optics_blur_sigma_px = 1.0;
  p.die_size_m = 60.0 * p.pixel_m;
  const double s_eff = std::sqrt(1.0 + 1.0 / 12.0);
  double worst_discrete = 0.0;
  for (const double edge : {40.0, 40.25, 40.5, 40.7}) {
    const double u = edge + 30.0;
    const std::vector<SceneDie> dies{die_at_px(p, u, u, 64.0)};
    const cv::Mat img = render(p, dies);
    const cv::Mat exact = unquantised(p, dies, 1024);
    CameraParams unblurred = p;
    unblurred.optics_blur_sigma_px = 0.0;
    cv::Mat discrete;
    cv::GaussianBlur(ref_intensity(unblurred, {{u, u, 64.0}}), discrete, cv::Size(9, 9), 1.0, 1.0,
                     cv::BORDER_REPLICATE);
    double worst8 = 0.0, worst = 0.0;
    for (int c = 30; c < 52; ++c) {
      const double point = 50.0 + kContrast * normal_cdf((c + 0.5 - edge) / s_eff);
      const double integrated = 50.0 + kContrast * ref_profile(c, edge + 1e6, edge + 1e6, 1e6, 1.0);  // x >= edge
      worst8 = std::max(worst8, std::fabs(img.at<unsigned char>(64, c) - point));
      worst = std::max(worst, std::fabs(exact.at<double>(64, c) - integrated));
      worst_discrete = std::max(worst_discrete, std::fabs(discrete.at<double>(64, c) - integrated));
    }
    EXPECT_LT(worst8, 1.0) << "edge at " << edge;
    EXPECT_LT(worst, 1.0 / 1024 + 1e-6) << "edge at " << edge;
  }
  EXPECT_GT(worst_discrete, 1.0);
  std::printf("[   info   ] discrete cv::GaussianBlur edge error (sigma 1 px, 4 phases): max %.2f grey\n",
              worst_discrete);
}

// The renderer equals the quadrature of the continuous model (PSF * moving
// die, integrated over each pixel and the exposure) for several sigma and
// motions, with a die cut by the border (its light outside the ROI is lost,
// and a die just outside blurs light in), with a row of dies as on a wafer
// and with overlapping dies (the sum is clamped to 1).
TEST(CameraOpticsBlur, MatchesContinuousModel) {
  for (double sigma : {1.0, 0.3, 2.5}) {
    CameraParams p = clean_params(96, 80);
    p.optics_blur_sigma_px = sigma;
    p.die_size_m = 20.0 * p.pixel_m;
    const std::vector<PxDie> disjoint{
        {30.2, 31.9, 40.4}, {60.7, 60.7, 20.1}, {92.5, 94.0, 70.3},
        {-10.5, -10.2, 40.0},      // just outside
        {10.0, 10.0001, 61.0},     // a motion above the static threshold (3e-5 sigma^(4/3) px) ...
        {76.0, 76.000001, 42.0}};  // ... and below it
    const std::vector<PxDie> overlapping{{40.2, 41.1, 40.4}, {52.3, 52.3, 47.9}};
    const std::vector<PxDie> row{{-12.9, -12.1, 40.3}, {10.3, 11.1, 40.3}, {33.5, 34.3, 40.3},
                                 {56.7, 57.5, 40.3},   {79.9, 80.7, 40.3}, {103.1, 103.9, 40.3}};  // pitch 23.2 px
    for (const auto* dies : {&disjoint, &overlapping, &row}) {
      const cv::Mat ref = ref_intensity(p, *dies);
      EXPECT_LT(max_abs_diff(unquantised(p, to_scene(p, *dies), 512), ref), 1.0 / 512 + 1e-6)
          << "sigma " << sigma << (dies == &disjoint ? " disjoint" : dies == &row ? " row" : " overlapping");
      EXPECT_LE(max_abs_diff(render(p, to_scene(p, *dies)), ref), 0.5 + 1e-6);
    }
  }
  // The clamp: two dies over the same area do not add above full coverage
  // (an edge pixel is min(2 f, 1) covered).
  const CameraParams p = clean_params();
  const double h = half_px(p), u = 64.3;
  const cv::Mat twice = render(p, {die_at_px(p, u, u, 64.0), die_at_px(p, u, u, 64.0)});
  EXPECT_EQ(twice.at<unsigned char>(64, 64), 200);
  const int edge = static_cast<int>(std::floor(u - h));
  const double f = overlap(edge, edge + 1.0, u - h, u + h);
  EXPECT_LE(std::fabs(twice.at<unsigned char>(64, edge) - (50.0 + kContrast * std::min(2.0 * f, 1.0))), 0.5 + 1e-9);
}

// A tiny blur converges to no blur; the sigma = 0 frame has no blur at all.
TEST(CameraOpticsBlur, SmallSigmaTendsToNoBlur) {
  CameraParams p = clean_params();
  const std::vector<SceneDie> dies{die_at_px(p, 61.3, 63.1, 64.6)};
  const cv::Mat sharp = render(p, dies);
  p.optics_blur_sigma_px = 1e-4;
  EXPECT_EQ(max_abs_diff(render(p, dies), sharp), 0.0);
  p.optics_blur_sigma_px = 1e-9;
  EXPECT_EQ(max_abs_diff(render(p, dies), sharp), 0.0);
}

// ---------------------------------------------------------------------------
// Centroid fidelity.

// GIVEN random sub-pixel positions, blur 1 px, no noise WHEN the centroid of
// (I - background) is measured THEN it is the true centre (the mid-point of
// the motion for a moving die) to < 0.01 px, on the 8-bit frame.
TEST(CameraCentroid, MatchesTrueCentre) {
  CameraParams p = clean_params();
  p.optics_blur_sigma_px = 1.0;
  Rng pos(2024);
  double worst = 0.0;
  for (int trial = 0; trial < 40; ++trial) {
    const double u0 = 64.0 + 10.0 * (pos.uniform() - 0.5);
    const double move = trial % 2 == 0 ? 0.0 : 4.0 * (pos.uniform() - 0.5);
    const double v = 64.0 + 10.0 * (pos.uniform() - 0.5);
    const cv::Point2d c = centroid(render(p, {die_at_px(p, u0, u0 + move, v)}), 50.0);
    EXPECT_LT(std::fabs(c.x - (u0 + 0.5 * move)), 0.01) << "trial " << trial << " move " << move;
    EXPECT_LT(std::fabs(c.y - v), 0.01) << "trial " << trial;
    worst = std::max({worst, std::fabs(c.x - (u0 + 0.5 * move)), std::fabs(c.y - v)});
  }
  std::printf("[   info   ] centroid error on 8-bit frames: max %.4f px over 40 positions\n", worst);
}

// ... and on the unquantised intensity the centroid is exact to the recovery.
TEST(CameraCentroid, UnquantisedCentroidIsExact) {
  CameraParams p = clean_params();
  p.optics_blur_sigma_px = 1.0;
  const double u0 = 61.137, u1 = 63.862, v = 66.41;
  const cv::Point2d c = centroid(unquantised(p, {die_at_px(p, u0, u1, v)}, 512), 50.0);
  EXPECT_NEAR(c.x, 0.5 * (u0 + u1), 1e-4);
  EXPECT_NEAR(c.y, v, 1e-4);
}

// ---------------------------------------------------------------------------
// Noise.

struct Moments {
  double mean, var;
};

Moments moments(const cv::Mat& img, const cv::Rect& roi) {
  double s = 0.0, s2 = 0.0;
  int n = 0;
  for (int r = roi.y; r < roi.y + roi.height; ++r) {
    for (int c = roi.x; c < roi.x + roi.width; ++c) {
      const double g = img.at<unsigned char>(r, c);
      s += g;
      s2 += g * g;
      ++n;
    }
  }
  const double m = s / n;
  return {m, (s2 - n * m * m) / (n - 1)};
}

// GIVEN a flat region WHEN rendered with read and shot noise THEN the sample
// variance is read^2 + I / gain (+ 1/12 of the rounding) within 10 %, on the
// background and on a die, and for each noise alone.
TEST(CameraNoise, VarianceIsReadPlusShot) {
  struct Case {
    double read, gain;
  };
  for (const Case k : {Case{4.0, 4.0}, Case{4.0, 0.0}, Case{0.0, 2.0}, Case{1.5, 10.0}}) {
    CameraParams p = clean_params(256, 256);
    p.read_noise_grey = k.read;
    p.electrons_per_grey = k.gain;
    p.die_size_m = 100.0 * p.pixel_m;
    const cv::Mat img = render(p, {SceneDie{0.0, 0.0, 0.0}}, 11);
    for (const double grey : {50.0, 200.0}) {
      const cv::Rect roi = grey == 50.0 ? cv::Rect(0, 0, 256, 60) : cv::Rect(88, 88, 80, 80);
      const Moments m = moments(img, roi);
      const double expected = k.read * k.read + (k.gain > 0.0 ? grey / k.gain : 0.0) + 1.0 / 12.0;
      EXPECT_NEAR(m.var, expected, 0.10 * expected) << "read " << k.read << " gain " << k.gain << " grey " << grey;
      EXPECT_NEAR(m.mean, grey, 4.0 * std::sqrt(expected / roi.area())) << "read " << k.read << " gain " << k.gain;
    }
  }
}

// The noise is Gaussian: the histogram of 20 flat frames (1.3 M pixels,
// sigma 20 grey) against the rounded normal, tails beyond 3.7 sigma (drawn
// by the ziggurat's tail algorithm) pooled, by a chi-square test; and
// neighbouring pixels are uncorrelated.
TEST(CameraNoise, IsGaussianAndWhite) {
  CameraParams p = clean_params(256, 256);
  p.background_grey = 128.0;
  p.die_grey = 128.0;
  p.read_noise_grey = 20.0;
  CameraRenderer cam(p);
  Rng rng(5);
  cv::Mat img;
  std::vector<double> hist(256, 0.0);
  double n = 0.0, lag = 0.0, var = 0.0;
  for (int f = 0; f < 20; ++f) {
    cam.render({}, rng, img);
    for (int r = 0; r < 256; ++r) {
      const unsigned char* row = img.ptr<unsigned char>(r);
      for (int c = 0; c < 256; ++c) {
        hist[row[c]] += 1.0;
        n += 1.0;
        var += (row[c] - 128.0) * (row[c] - 128.0);
        if (c > 0) lag += (row[c] - 128.0) * (row[c - 1] - 128.0);
      }
    }
  }
  const double sigma = 20.0, cut = 74.0;  // 3.7 sigma, beyond the ziggurat's R = 3.654
  double chi2 = 0.0, low = 0.0, high = 0.0;
  int bins = 0;
  for (int g = 0; g < 256; ++g) {
    if (g - 128 <= -cut) {
      low += hist[g];
    } else if (g - 128 >= cut) {
      high += hist[g];
    } else {
      const double pr = normal_cdf((g + 0.5 - 128.0) / sigma) - normal_cdf((g - 0.5 - 128.0) / sigma);
      chi2 += (hist[g] - n * pr) * (hist[g] - n * pr) / (n * pr);
      ++bins;
    }
  }
  const double p_tail = normal_cdf((-cut + 0.5) / sigma);
  chi2 += (low - n * p_tail) * (low - n * p_tail) / (n * p_tail);
  chi2 += (high - n * p_tail) * (high - n * p_tail) / (n * p_tail);
  bins += 2;
  EXPECT_LT(chi2, chi_square_quantile(1.0 - 1e-6, bins - 1)) << "chi2 " << chi2 << " with " << bins << " bins";
  EXPECT_GT(low, 0.5 * n * p_tail);
  EXPECT_GT(high, 0.5 * n * p_tail);
  EXPECT_LT(std::fabs(lag / var), 5.0 / std::sqrt(n));  // lag-1 correlation
}

// The same seed gives the identical frame, a different seed a different one;
// a noisy frame advances the Rng by exactly four draws, a noise-free frame
// leaves it alone.
TEST(CameraNoise, SeedReproducesTheFrame) {
  const CameraParams p;
  const std::vector<SceneDie> dies{SceneDie{3e-6, 10e-6, 1e-6}};
  const cv::Mat a = render(p, dies, 99), b = render(p, dies, 99), c = render(p, dies, 100);
  EXPECT_EQ(max_abs_diff(a, b), 0.0);
  EXPECT_GT(cv::countNonZero(a != c), 256 * 256 / 2);

  CameraRenderer cam(p);
  Rng used(123), fresh(123);
  cv::Mat out;
  cam.render(dies, used, out);
  for (int i = 0; i < 4; ++i) fresh.next_u64();
  EXPECT_EQ(used.next_u64(), fresh.next_u64());

  CameraRenderer quiet(clean_params());
  Rng untouched(8), reference(8);
  quiet.render(dies, untouched, out);
  EXPECT_EQ(untouched.next_u64(), reference.next_u64());
}

// ---------------------------------------------------------------------------
// Illumination.

// GIVEN a flat scene and falloff 0.1 WHEN rendered THEN the corners are
// darker by the falloff (at the corner pixel centres, rn^2 = 0.992) and the
// centre is not; a gradient brightens left to right.
TEST(CameraIllumination, CornersDarkerByFalloffAndGradient) {
  CameraParams p = clean_params(256, 256);
  p.background_grey = 200.0;
  p.die_grey = 200.0;
  p.illumination_falloff = 0.10;
  const cv::Mat img = render(p, {});
  const double rn2 = 2.0 * 127.5 * 127.5 / (2.0 * 128.0 * 128.0);
  for (const cv::Point corner : {cv::Point(0, 0), cv::Point(255, 0), cv::Point(0, 255), cv::Point(255, 255)}) {
    const int g = img.at<unsigned char>(corner);
    EXPECT_LE(std::fabs(g - 200.0 * (1.0 - 0.10 * rn2)), 0.5);
    EXPECT_NEAR(g / 200.0, 1.0 - 0.10, 0.01);
  }
  EXPECT_EQ(img.at<unsigned char>(128, 128), 200);
  EXPECT_EQ(img.at<unsigned char>(127, 127), 200);
  // Radial: the middle of an edge loses half as much (rn^2 = 1/2).
  EXPECT_NEAR(img.at<unsigned char>(128, 0), 200.0 * (1.0 - 0.10 * 0.5), 0.6);

  p.illumination_falloff = 0.0;
  p.illumination_gradient = 0.05;
  const cv::Mat grad = render(p, {});
  EXPECT_NEAR(grad.at<unsigned char>(100, 0), 200.0 * (1.0 - 0.05 * 255.0 / 256.0), 0.5);
  EXPECT_NEAR(grad.at<unsigned char>(100, 255), 200.0 * (1.0 + 0.05 * 255.0 / 256.0), 0.5);
  EXPECT_EQ(grad.at<unsigned char>(0, 40), grad.at<unsigned char>(255, 40));
}

// ---------------------------------------------------------------------------
// ROI borders and sizes.

TEST(CameraRoi, DieOutsideRendersFlatBackground) {
  CameraParams p = clean_params();
  const double edge = 64.0 * p.pixel_m, h = 0.5 * p.die_size_m;
  const std::vector<SceneDie> outside{SceneDie{1e-3, 1e-3, 0.0}, SceneDie{edge + h + 1e-9, edge + h + 1e-9, 0.0},
                                      SceneDie{0.0, 0.0, -edge - h - 0.5 * p.pixel_m}, SceneDie{2e-3, 1e-3, 3e-4},
                                      SceneDie{std::nan(""), 0.0, 0.0}, SceneDie{0.0, 0.0, 1e300},
                                      SceneDie{-std::numeric_limits<double>::infinity(), 0.0, 0.0}};
  for (const SceneDie& d : outside) {
    EXPECT_EQ(cv::countNonZero(render(p, {d}) != 50), 0) << d.x_start_m << " " << d.x_end_m << " " << d.y_m;
  }
  EXPECT_EQ(cv::countNonZero(render(p, {}) != 50), 0);
  // With blur, a die well outside (its edge 6 sigma away) is invisible; one
  // just outside blurs light into the border pixels, as through real optics.
  p.optics_blur_sigma_px = 1.0;
  const double gap = 6.0 * p.pixel_m;
  EXPECT_EQ(cv::countNonZero(render(p, {SceneDie{edge + h + gap, edge + h + gap, 0.0}}) != 50), 0);
  EXPECT_EQ(cv::countNonZero(render(p, {SceneDie{1.0, 1.0, 0.0}, SceneDie{std::nan(""), 0.0, 0.0}}) != 50), 0);
  const cv::Mat glow = render(p, {SceneDie{edge + h + 0.3 * p.pixel_m, edge + h + 0.3 * p.pixel_m, 0.0}});
  EXPECT_GT(glow.at<unsigned char>(64, 127), 60);
  EXPECT_EQ(glow.at<unsigned char>(64, 118), 50);
}

// A die cut by the border renders its visible part: half of it at the left
// edge, a quarter at a corner (area exact before quantisation), and a die
// moving out of the ROI keeps its time-averaged visible area.
TEST(CameraRoi, DieCutByBorderRendersPartially) {
  const CameraParams p = clean_params();
  const double h = half_px(p), side = 2.0 * h;
  const double edge_x = -64.0 * p.pixel_m, edge_y = -64.0 * p.pixel_m;
  {
    const cv::Mat exact = unquantised(p, {SceneDie{edge_x, edge_x, 0.0}}, 1024);
    EXPECT_NEAR(cv::sum(exact - 50.0)[0] / kContrast, 0.5 * side * side, 1e-6 * side * side);
  }
  {
    const cv::Mat exact = unquantised(p, {SceneDie{edge_x, edge_x, edge_y}}, 1024);
    EXPECT_NEAR(cv::sum(exact - 50.0)[0] / kContrast, 0.25 * side * side, 1e-6 * side * side);
  }
  {
    // Centre from the border (u = 0) to 4 px outside: visible width h - 2 on average.
    const cv::Mat exact = unquantised(p, {SceneDie{edge_x, edge_x - 4.0 * p.pixel_m, 0.0}}, 1024);
    EXPECT_NEAR(cv::sum(exact - 50.0)[0] / kContrast, (h - 2.0) * side, 1e-6 * side * side);
  }
  // With the defaults (blur, noise, illumination): no crash, sane values.
  const CameraParams d;
  const cv::Mat img = render(d, {SceneDie{-128.0 * d.pixel_m, -126.0 * d.pixel_m, 128.0 * d.pixel_m}});
  EXPECT_GT(img.at<unsigned char>(250, 2), 150);
  EXPECT_LT(img.at<unsigned char>(10, 128), 80);
}

TEST(CameraRoi, SizesWork) {
  struct Size {
    int w, h;
  };
  for (const Size s : {Size{128, 128}, Size{256, 256}, Size{512, 512}, Size{200, 100}, Size{17, 33}}) {
    CameraParams p = clean_params(s.w, s.h);
    p.optics_blur_sigma_px = 1.0;
    p.die_size_m = std::min(s.w, s.h) / 3.0 * p.pixel_m;
    const double u0 = 0.5 * s.w + 0.3, v = 0.5 * s.h - 0.2;
    cv::Mat out(3, 5, CV_16U);  // wrong size and type: reallocated
    CameraRenderer cam(p);
    Rng rng(1);
    cam.render({die_at_px(p, u0, u0 + 1.0, v)}, rng, out);
    ASSERT_EQ(out.rows, s.h);
    ASSERT_EQ(out.cols, s.w);
    ASSERT_EQ(out.type(), CV_8UC1);
    const cv::Point2d c = centroid(out, 50.0);
    EXPECT_NEAR(c.x, u0 + 0.5, 0.02) << s.w << "x" << s.h;
    EXPECT_NEAR(c.y, v, 0.02) << s.w << "x" << s.h;
    // Defaults at that size run too.
    CameraParams q;
    q.width_px = s.w;
    q.height_px = s.h;
    EXPECT_EQ(render(q, {SceneDie{}}).size(), cv::Size(s.w, s.h));
  }
}

// ---------------------------------------------------------------------------
// Validation.

TEST(CameraParams, DefaultsAndBoundariesAreValid) {
  EXPECT_NO_THROW(CameraParams().validate());
  CameraParams p;
  p.width_px = 16;
  p.height_px = 4096;
  p.background_grey = 0.0;
  p.die_grey = 255.0;
  p.optics_blur_sigma_px = 0.0;
  p.exposure_s = 0.0;
  p.illumination_falloff = 0.9;
  p.illumination_gradient = -0.5;
  p.read_noise_grey = 0.0;
  p.electrons_per_grey = 0.0;
  EXPECT_NO_THROW(p.validate());
  p.illumination_falloff = 0.0;
  p.illumination_gradient = 0.5;
  EXPECT_NO_THROW(p.validate());
}

TEST(CameraParams, ValidateRejectsBadFieldsNamingThem) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  struct Bad {
    std::string field;
    std::function<void(CameraParams&)> set;
  };
  const std::vector<Bad> bad{
      {"width_px", [](CameraParams& p) { p.width_px = 15; }},
      {"width_px", [](CameraParams& p) { p.width_px = 4097; }},
      {"height_px", [](CameraParams& p) { p.height_px = 0; }},
      {"height_px", [](CameraParams& p) { p.height_px = 5000; }},
      {"pixel_m", [](CameraParams& p) { p.pixel_m = 0.0; }},
      {"pixel_m", [&](CameraParams& p) { p.pixel_m = nan; }},
      {"pixel_m", [&](CameraParams& p) { p.pixel_m = inf; }},
      {"die_size_m", [](CameraParams& p) { p.die_size_m = -1e-6; }},
      {"die_size_m", [&](CameraParams& p) { p.die_size_m = nan; }},
      {"die_size_m", [](CameraParams& p) { p.die_size_m = 1e300, p.pixel_m = 1e-300; }},
      {"background_grey", [](CameraParams& p) { p.background_grey = -0.5; }},
      {"background_grey", [](CameraParams& p) { p.background_grey = 255.5; }},
      {"background_grey", [&](CameraParams& p) { p.background_grey = nan; }},
      {"die_grey", [](CameraParams& p) { p.die_grey = 256.0; }},
      {"die_grey", [&](CameraParams& p) { p.die_grey = nan; }},
      {"optics_blur_sigma_px", [](CameraParams& p) { p.optics_blur_sigma_px = -0.1; }},
      {"optics_blur_sigma_px", [&](CameraParams& p) { p.optics_blur_sigma_px = nan; }},
      {"optics_blur_sigma_px", [&](CameraParams& p) { p.optics_blur_sigma_px = inf; }},
      {"optics_blur_sigma_px", [](CameraParams& p) { p.optics_blur_sigma_px = 1e4; }},
      {"exposure_s", [](CameraParams& p) { p.exposure_s = -1e-6; }},
      {"exposure_s", [&](CameraParams& p) { p.exposure_s = nan; }},
      {"illumination_falloff", [](CameraParams& p) { p.illumination_falloff = -0.01; }},
      {"illumination_falloff", [](CameraParams& p) { p.illumination_falloff = 0.91; }},
      {"illumination_gradient", [](CameraParams& p) { p.illumination_gradient = 0.51; }},
      {"illumination_gradient", [&](CameraParams& p) { p.illumination_gradient = nan; }},
      {"read_noise_grey", [](CameraParams& p) { p.read_noise_grey = -1.0; }},
      {"read_noise_grey", [&](CameraParams& p) { p.read_noise_grey = inf; }},
      {"electrons_per_grey", [](CameraParams& p) { p.electrons_per_grey = -4.0; }},
      {"electrons_per_grey", [&](CameraParams& p) { p.electrons_per_grey = nan; }},
  };
  for (const Bad& b : bad) {
    CameraParams p;
    b.set(p);
    try {
      p.validate();
      ADD_FAILURE() << b.field << ": accepted";
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find("camera." + b.field), std::string::npos) << e.what();
    }
    try {
      p.validate("sim.cam");
      ADD_FAILURE() << b.field << ": accepted";
    } catch (const ConfigError& e) {
      EXPECT_EQ(std::string(e.what()).rfind("sim.cam." + b.field, 0), 0u) << e.what();
    }
    EXPECT_THROW(CameraRenderer{p}, ConfigError) << b.field;
  }
}

// ---------------------------------------------------------------------------
// Allocation and speed.

long count_render_allocations(const CameraParams& p, const std::vector<SceneDie>& dies) {
  CameraRenderer cam(p);
  Rng rng(4);
  cv::Mat out;
  cam.render(dies, rng, out);  // the first call allocates out
  g_allocations = 0;
  g_counting = true;
  for (int k = 0; k < 20; ++k) cam.render(dies, rng, out);
  g_counting = false;
  return g_allocations.load();
}

TEST(CameraAllocations, RepeatedRenderAllocatesNothing) {
  const CameraParams d;
  const std::vector<SceneDie> three{SceneDie{1e-6, 8e-6, 0.0}, SceneDie{-230e-6, -223e-6, 0.0},
                                    SceneDie{230e-6, 237e-6, 5e-6}};
  EXPECT_EQ(count_render_allocations(d, three), 0);
  EXPECT_EQ(count_render_allocations(d, {}), 0);
  EXPECT_EQ(count_render_allocations(d, {SceneDie{0.0, 0.0, 0.0}, SceneDie{20e-6, 30e-6, 0.0}}), 0);  // overlap
  std::vector<SceneDie> many;
  for (int i = 0; i < 40; ++i) many.push_back(SceneDie{(i % 8 - 4) * 60e-6, (i % 8 - 4) * 60e-6, (i / 8 - 2) * 60e-6});
  EXPECT_EQ(count_render_allocations(d, many), 0);
  CameraParams q = clean_params(512, 512);
  EXPECT_EQ(count_render_allocations(q, three), 0);
}

TEST(CameraAllocations, CounterSeesAllocations) {
  g_allocations = 0;
  g_counting = true;
  {
    cv::Mat m(10, 10, CV_8UC1);
    m.setTo(0);
  }
  g_counting = false;
  EXPECT_GE(g_allocations.load(), 1);  // cv::Mat allocates its UMatData with operator new
}

// GIVEN the default 256 x 256 camera (blur 1 px, exposure 50 us, uneven
// illumination) with the noise off, a row of dies at the 220 um pitch moving
// 0.04 m/s (0.57 px of motion blur) at three sub-pixel positions WHEN a frame
// is rendered THEN every pixel is the independent reference (pixel- and
// exposure-integrated blurred coverage by quadrature, times the illumination
// map written from its documented formula, camera.hpp) rounded: within half a
// grey level.  (The render time this test once printed belongs to a
// benchmark: bench_vision's RENDER rows.)
TEST(CameraDefaults, Frame256WithNeighboursAndLightIsTheReference) {
  CameraParams p;
  p.read_noise_grey = 0.0;
  p.electrons_per_grey = 0.0;
  ASSERT_EQ(p.width_px, 256);
  ASSERT_GT(p.illumination_falloff, 0.0);
  ASSERT_NE(p.illumination_gradient, 0.0);
  const double hw = 0.5 * p.width_px, hh = 0.5 * p.height_px, corner2 = hw * hw + hh * hh;
  cv::Mat g(p.height_px, p.width_px, CV_64F);
  for (int r = 0; r < p.height_px; ++r) {
    for (int c = 0; c < p.width_px; ++c) {
      const double x = c + 0.5 - hw, y = r + 0.5 - hh;
      g.at<double>(r, c) =
          (1.0 + p.illumination_gradient * x / hw) * (1.0 - p.illumination_falloff * (x * x + y * y) / corner2);
    }
  }
  const double pitch_px = 220e-6 / p.pixel_m, blur_px = 0.04 * p.exposure_s / p.pixel_m;
  for (double centre : {128.0, 128.37, 127.81}) {
    std::vector<PxDie> dies;
    for (int j = -2; j <= 2; ++j) {
      dies.push_back({centre + j * pitch_px - 0.5 * blur_px, centre + j * pitch_px + 0.5 * blur_px, 128.2});
    }
    const cv::Mat ref = ref_intensity(p, dies).mul(g);
    EXPECT_LE(max_abs_diff(render(p, to_scene(p, dies)), ref), 0.5 + 1e-6) << "centre " << centre << " px";
  }
}

}  // namespace
}  // namespace poi_motion
