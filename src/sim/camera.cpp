// Camera renderer (camera.hpp).
//
// Model.  In pixel units (column c covers u in [c, c + 1), u = x / pixel +
// width / 2; rows likewise in v) a die of half size h is the indicator of
// [u - h, u + h] x [v - h, v + h], its centre moving linearly from u0 to u1
// during the exposure.  The optics blur it with a Gaussian PSF of sigma s,
// and pixel (c, r) records the blurred scene integrated over its area and
// averaged over the exposure.  Die, PSF and motion are separable, so this is
// exactly colprof(c) * rowprof(r) with
//
//   colprof(c) = mean over t of  int_c^{c+1} [G_s * 1_[u(t)-h, u(t)+h]](x) dx,
//   rowprof(r) = int_r^{r+1} [G_s * 1_[v-h, v+h]](y) dy,
//
// and both have closed forms, evaluated here (profile() below):
//
//  * without blur, the pixel/die overlap is clamp01(u+h-c) - clamp01(u-h-c);
//    its time average is the mean of a clamp of a linear function of time,
//    computed exactly (avg_clamp01), with no sampling and no cancellation;
//  * the blur adds, per die edge a, a correction built from the first and
//    second antiderivatives of the normal CDF, Psi1(z) = z Phi(z) + phi(z) and
//    Psi2(z) = ((z^2 + 1) Phi(z) + z phi(z)) / 2: the blurred step {x >= a}
//    covers pixel [i, i+1) by s [Psi1((i+1-a)/s) - Psi1((i-a)/s)], and its
//    time average for a moving linearly from a0 to a1 is
//    s^2 / (a1 - a0) [Psi2((i+1-a0)/s) - Psi2((i+1-a1)/s) - Psi2((i-a0)/s)
//    + Psi2((i-a1)/s)].  Splitting Psi1 = z H(z) + r1(z) and
//    Psi2 = z^2 H(z) / 2 + r2(z) (H the unit step) leaves the unblurred
//    result plus bounded, fast-decaying remainders r1, r2, so the sums never
//    cancel large numbers.  For a motion below 3e-5 s^(4/3) px the static
//    form at the mid-point is used: its error (about 2e-11 s^(2/3), i.e.
//    ~1e-11 of full coverage for s = 1 px) is then no larger than the
//    rounding error of the moving form, which divides by the motion.
//
// Why not a discrete blur (cv::GaussianBlur of the pixel coverage): sampling
// the PSF on the pixel grid makes the edge profile depend on the edge's
// sub-pixel phase; with sigma = 1 px and contrast 150 the profile across an
// edge is then off the exact (pixel-integrated) erf by 0.7 to 2.4 grey
// levels depending on the phase, which a sub-pixel edge localiser reads as a
// position bias.  The analytic profiles have no such error, keep the
// centroid and the sum exactly, and blur light from dies just outside the ROI
// into its border as a real camera does (no border extension is needed).
// They are also cheap: a few dozen erfc/exp per die edge near the edge.
//
// Several dies add up; their total coverage is clamped to [0, 1] (it can
// exceed 1 only where dies overlap, which a wafer never has).
//
// Then, per pixel: I = (background + (die - background) * coverage) * g
// with the illumination map g (precomputed), noise, rounding half up and
// saturation to 8 bit.
//
// Noise: shot noise N(0, I / electrons_per_grey) and read noise
// N(0, read^2) are independent Gaussians, so their sum is one Gaussian of
// variance read^2 + I / electrons_per_grey: one standard normal per pixel, in
// row-major order.  The normals come from a 256-layer ziggurat (Marsaglia &
// Tsang 2000) on 32-bit words of a per-frame xoshiro256++ stream whose state
// is four Rng::next_u64() draws of the caller's Rng.  A seed therefore gives
// the same frame bit for bit, and a noisy frame advances the caller's Rng by
// exactly four draws whatever its size or content (a noise-free one by none).
// Why not Rng::normal() per pixel: on the development machine one mt19937_64
// draw costs 5.4 ns and the polar method 15 ns per normal, i.e. 1 ms for a
// 256 x 256 frame, against 1.7 ns per normal here (0.11 ms per frame).
//
// Scratch (the header's members): col_cov_ / row_cov_ hold one column / row
// profile per visible die, or per run of dies in one row (reserved for
// kReservedDies at construction);
// coverage_ (1 x width) is the row being built, blurred_ (1 x width) its
// normal deviates; gain_ is the illumination map.  Nothing is allocated per
// frame unless more dies are visible than ever before.
#include "poi_motion/sim/camera.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "poi_motion/validation.hpp"

#if defined(__GNUC__)
#define POI_NOINLINE __attribute__((noinline))
#else
#define POI_NOINLINE
#endif

namespace poi_motion {

namespace {

//! Room for this many visible dies is reserved at construction.
constexpr int kReservedDies = 16;

//! Largest accepted optics blur sigma [px] (far wider than any ROI; keeps
//! s^2 / motion finite).
constexpr double kMaxBlurSigmaPx = 1000.0;

// ---------------------------------------------------------------------------
// Unblurred coverage: exact time averages of piecewise-linear functions of a
// linearly moving argument z, from a to b (a <= b; a == b is static).

//! Mean of max(z, 0) over z uniform in [a, b].
inline double avg_ramp(double a, double b) {
  if (b <= 0.0) return 0.0;
  if (a >= 0.0) return 0.5 * (a + b);
  return b * (b / (2.0 * (b - a)));  // a < 0 < b; b / (b - a) <= 1
}

//! Mean of clamp(z, 0, 1) over z uniform in [a, b].
inline double avg_clamp01(double a, double b) {
  if (a >= 1.0) return 1.0;
  if (b <= 0.0) return 0.0;
  if (a >= 0.0 && b <= 1.0) return 0.5 * (a + b);
  return avg_ramp(a, b) - avg_ramp(a - 1.0, b - 1.0);
}

// ---------------------------------------------------------------------------
// Blur remainders (see the file comment).  Beyond |z| = 10 they are constant
// to 1e-24.

constexpr double kZCut = 10.0;
constexpr double kInvSqrt2 = 0.70710678118654752440;
constexpr double kInvSqrt2Pi = 0.39894228040143267794;

inline double pdf(double z) { return kInvSqrt2Pi * std::exp(-0.5 * z * z); }
inline double lower_tail(double a) { return 0.5 * std::erfc(a * kInvSqrt2); }  // Phi(-a)

//! r1(z) = Psi1(z) - z H(z) = Psi1(-|z|).
inline double r1(double z) {
  const double a = std::fabs(z);
  if (a >= kZCut) return 0.0;
  return pdf(a) - a * lower_tail(a);
}

//! Psi2(-a), a >= 0.
inline double psi2_neg(double a) { return 0.5 * ((a * a + 1.0) * lower_tail(a) - a * pdf(a)); }

//! r2(z) = Psi2(z) - z^2 H(z) / 2: Psi2(z) for z < 0, 1/2 - Psi2(-z) for z >= 0.
inline double r2(double z) {
  if (z <= -kZCut) return 0.0;
  if (z >= kZCut) return 0.5;
  return z < 0.0 ? psi2_neg(-z) : 0.5 - psi2_neg(z);
}

//! Clamps a floor/ceil'd index to [lo, hi] before converting (any double).
inline int clamp_index(double x, int lo, int hi) {
  if (!(x > lo)) return lo;  // NaN too
  if (x >= hi) return hi;
  return static_cast<int>(x);
}

//! Adds sign * (blur correction of the step {x >= a(t)}) to out[0, n): the
//! edge moves linearly from a0 to a1 (a0 <= a1).
void add_edge_blur(double* out, int n, double a0, double a1, double sigma, double static_below, double sign) {
  const double reach = kZCut * sigma;
  const bool moving = a1 - a0 >= static_below;
  const double am = 0.5 * (a0 + a1), inv_s = 1.0 / sigma;
  const double k = sign * (moving ? sigma * sigma / (a1 - a0) : sigma);
  // D(j) at the pixel boundaries j; zero outside [jlo, jhi].
  const double jlo = std::floor(a0 - reach), jhi = std::ceil(a1 + reach);
  auto boundary = [&](int j) {
    if (j < jlo || j > jhi) return 0.0;
    const double x = static_cast<double>(j);
    return moving ? r2((x - a0) * inv_s) - r2((x - a1) * inv_s) : r1((x - am) * inv_s);
  };
  const int i0 = clamp_index(jlo - 1.0, 0, n), i1 = clamp_index(jhi + 1.0, 0, n);
  double d = boundary(i0);
  for (int i = i0; i < i1; ++i) {
    const double next = boundary(i + 1);
    out[i] += k * (next - d);
    d = next;
  }
}

//! Pixel coverage over [0, n), averaged over the exposure, of the indicator
//! of [m - h, m + h] blurred by a Gaussian of sigma (0: no blur), m uniform
//! in [m0, m1] (m0 <= m1).  Returns false (and leaves out untouched) when the
//! die cannot reach the range.
bool profile(double m0, double m1, double h, double sigma, double static_below, int n, double* out) {
  const double reach = sigma > 0.0 ? kZCut * sigma + 1.0 : 0.0;
  const int i0 = clamp_index(std::floor(m0 - h - reach), 0, n);
  const int i1 = clamp_index(std::ceil(m1 + h + reach), 0, n);
  if (i0 >= i1) return false;
  std::fill(out, out + n, 0.0);
  const int b0 = clamp_index(std::floor(m0 - h), 0, n), b1 = clamp_index(std::ceil(m1 + h), 0, n);
  for (int i = b0; i < b1; ++i) {
    const double x = static_cast<double>(i);
    out[i] = avg_clamp01(m0 + h - x, m1 + h - x) - avg_clamp01(m0 - h - x, m1 - h - x);
  }
  if (sigma > 0.0) {
    add_edge_blur(out, n, m0 - h, m1 - h, sigma, static_below, +1.0);
    add_edge_blur(out, n, m0 + h, m1 + h, sigma, static_below, -1.0);
  }
  return true;
}

// ---------------------------------------------------------------------------
// Standard normal deviates: 256-layer ziggurat on 32-bit random words.

struct ZigguratTables {
  static constexpr int kLayers = 256;
  static constexpr double kR = 3.6541528853610088;  // start of the tail
  static constexpr double kV = 4.92867323399e-3;    // area of each layer (f unnormalised)
  double x[kLayers + 1];  //!< layer edges: x[0] = V / f(R) (base), x[1] = R, ..., x[256] = 0
  double f[kLayers + 1];  //!< exp(-x^2 / 2) at the edges (f[0] unused)
  double ratio[kLayers];  //!< x[i + 1] / x[i]: inside this, no test is needed
};

const ZigguratTables& ziggurat_tables() {
  static const ZigguratTables t = [] {
    constexpr int n = ZigguratTables::kLayers;
    ZigguratTables z{};
    double f = std::exp(-0.5 * ZigguratTables::kR * ZigguratTables::kR);
    z.x[0] = ZigguratTables::kV / f;
    z.x[1] = ZigguratTables::kR;
    z.f[1] = f;
    for (int i = 2; i < n; ++i) {
      z.x[i] = std::sqrt(-2.0 * std::log(ZigguratTables::kV / z.x[i - 1] + f));
      f = std::exp(-0.5 * z.x[i] * z.x[i]);
      z.f[i] = f;
    }
    z.x[n] = 0.0;
    z.f[n] = 1.0;
    z.f[0] = z.f[1];
    for (int i = 0; i < n; ++i) z.ratio[i] = z.x[i + 1] / z.x[i];
    return z;
  }();
  return t;
}

class Xoshiro256pp {
 public:
  //! The state is the frame's seed (four draws of the caller's Rng; zeros
  //! for a noise-free frame, whose stream is unused).
  explicit Xoshiro256pp(const CameraRenderer::FrameSeed& seed) {
    for (std::size_t i = 0; i < 4; ++i) s_[i] = seed[i];
    if ((s_[0] | s_[1] | s_[2] | s_[3]) == 0) s_[0] = 0x9E3779B97F4A7C15ULL;  // the one forbidden state
  }
  std::uint64_t operator()() {
    const std::uint64_t result = rotl(s_[0] + s_[3], 23) + s_[0];
    const std::uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }

 private:
  static std::uint64_t rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  std::uint64_t s_[4];
};

//! Fills buffers with standard normal deviates: one 64-bit word gives two
//! candidates (its high, then its low 32 bits); the rare rejections and the
//! tail draw further 32-bit words.
class NormalSource {
 public:
  explicit NormalSource(const CameraRenderer::FrameSeed& seed) : bits_(seed), t_(ziggurat_tables()) {}

  void fill(double* z, int n) {
    int c = 0;
    for (; c + 1 < n; c += 2) {
      const std::uint64_t v = bits_();
      z[c] = from_word(static_cast<std::uint32_t>(v >> 32));
      z[c + 1] = from_word(static_cast<std::uint32_t>(v));
    }
    if (c < n) z[c] = from_word(next32());
  }

 private:
  //! Layer i from the low 8 bits, a uniform u on a symmetric 24-bit grid in
  //! (-1, 1) (never 0 or +-1) from the high 24 bits.
  static double signed_uniform(std::uint32_t w) {
    return static_cast<double>(w >> 8) * 0x1.0p-23 + (0x1.0p-24 - 1.0);  // (m + 1/2) 2^-23 - 1, exact
  }

  double from_word(std::uint32_t w) {
    const unsigned i = w & 0xFFu;
    const double u = signed_uniform(w);
    if (std::fabs(u) < t_.ratio[i]) return u * t_.x[i];  // ~99.3 %
    return slow(i, u);
  }

  POI_NOINLINE double slow(unsigned i, double u) {
    for (;;) {
      if (i == 0) return tail(u < 0.0);
      // The wedge between x[i + 1] and x[i]: accept under the density.
      const double x = u * t_.x[i];
      if (t_.f[i] + uniform_open() * (t_.f[i + 1] - t_.f[i]) < std::exp(-0.5 * x * x)) return x;
      const std::uint32_t w = next32();
      i = w & 0xFFu;
      u = signed_uniform(w);
      if (std::fabs(u) < t_.ratio[i]) return u * t_.x[i];
    }
  }

  std::uint32_t next32() {
    if (has_low_) {
      has_low_ = false;
      return low_;
    }
    const std::uint64_t v = bits_();
    low_ = static_cast<std::uint32_t>(v);
    has_low_ = true;
    return static_cast<std::uint32_t>(v >> 32);
  }
  double uniform_open() { return (static_cast<double>(next32()) + 0.5) * 0x1.0p-32; }  // (0, 1)
  double tail(bool negative) {  // Marsaglia's tail beyond R
    double x, y;
    do {
      x = std::log(uniform_open()) / ZigguratTables::kR;
      y = std::log(uniform_open());
    } while (-2.0 * y < x * x);
    return negative ? x - ZigguratTables::kR : ZigguratTables::kR - x;
  }

  Xoshiro256pp bits_;
  const ZigguratTables& t_;
  std::uint32_t low_ = 0;
  bool has_low_ = false;
};

// Row kernels of the per-pixel stage, SSE2 where available (x86-64 always
// has it; GCC does not vectorise these loops at -O2, nor std::sqrt with its
// errno semantics at all) and plain loops otherwise.  Both compute the same
// IEEE operations in the same order, hence the same bits.

//! v = (bg + contrast * clamp(v, 0, 1)) * g, or v = bg * g when the row has no die.
inline void intensity_row(double* v, const double* g, int n, double bg, double contrast, bool has_die) {
  int c = 0;
  if (has_die) {
#if defined(__SSE2__)
    const __m128d vb = _mm_set1_pd(bg), vk = _mm_set1_pd(contrast);
    const __m128d zero = _mm_setzero_pd(), one = _mm_set1_pd(1.0);
    for (; c + 1 < n; c += 2) {
      const __m128d cov = _mm_min_pd(_mm_max_pd(_mm_loadu_pd(v + c), zero), one);
      const __m128d x = _mm_add_pd(vb, _mm_mul_pd(vk, cov));
      _mm_storeu_pd(v + c, _mm_mul_pd(x, _mm_loadu_pd(g + c)));
    }
#endif
    for (; c < n; ++c) v[c] = (bg + contrast * std::min(std::max(0.0, v[c]), 1.0)) * g[c];
  } else {
#if defined(__SSE2__)
    const __m128d vb = _mm_set1_pd(bg);
    for (; c + 1 < n; c += 2) _mm_storeu_pd(v + c, _mm_mul_pd(vb, _mm_loadu_pd(g + c)));
#endif
    for (; c < n; ++c) v[c] = bg * g[c];
  }
}

//! v += sqrt(read2 + max(v, 0) * inv_gain) * z (shot and read noise), or
//! v += read * z (inv_gain == 0: read noise only).
inline void noise_row(double* v, const double* z, int n, double read, double read2, double inv_gain) {
  int c = 0;
  if (inv_gain > 0.0) {
#if defined(__SSE2__)
    const __m128d va = _mm_set1_pd(read2), vm = _mm_set1_pd(inv_gain), zero = _mm_setzero_pd();
    for (; c + 1 < n; c += 2) {
      const __m128d x = _mm_loadu_pd(v + c);
      const __m128d sd = _mm_sqrt_pd(_mm_add_pd(va, _mm_mul_pd(_mm_max_pd(x, zero), vm)));
      _mm_storeu_pd(v + c, _mm_add_pd(x, _mm_mul_pd(sd, _mm_loadu_pd(z + c))));
    }
#endif
    for (; c < n; ++c) v[c] += std::sqrt(read2 + std::max(v[c], 0.0) * inv_gain) * z[c];
  } else {
#if defined(__SSE2__)
    const __m128d vs = _mm_set1_pd(read);
    for (; c + 1 < n; c += 2) {
      _mm_storeu_pd(v + c, _mm_add_pd(_mm_loadu_pd(v + c), _mm_mul_pd(vs, _mm_loadu_pd(z + c))));
    }
#endif
    for (; c < n; ++c) v[c] += read * z[c];
  }
}

//! o = v rounded half up and saturated to [0, 255] (NaN gives 0).
inline unsigned char to_grey(double v) {
  return static_cast<unsigned char>(static_cast<int>(std::min(std::max(0.0, v), 255.0) + 0.5));
}

inline void quantise_row(const double* v, unsigned char* o, int n) {
  int c = 0;
#if defined(__SSE2__)
  const __m128d lo = _mm_setzero_pd(), hi = _mm_set1_pd(255.0), half = _mm_set1_pd(0.5);
  for (; c + 3 < n; c += 4) {
    // maxpd(v, 0) is 0 for a NaN v, as std::max(0.0, v) in to_grey.
    const __m128d a = _mm_add_pd(_mm_min_pd(_mm_max_pd(_mm_loadu_pd(v + c), lo), hi), half);
    const __m128d b = _mm_add_pd(_mm_min_pd(_mm_max_pd(_mm_loadu_pd(v + c + 2), lo), hi), half);
    __m128i i = _mm_unpacklo_epi64(_mm_cvttpd_epi32(a), _mm_cvttpd_epi32(b));  // 4 x int32
    i = _mm_packs_epi32(i, i);
    i = _mm_packus_epi16(i, i);
    const int word = _mm_cvtsi128_si32(i);
    std::memcpy(o + c, &word, 4);
  }
#endif
  for (; c < n; ++c) o[c] = to_grey(v[c]);
}

}  // namespace

// ---------------------------------------------------------------------------

void CameraParams::validate(const std::string& prefix) const {
  require(width_px >= 16 && width_px <= 4096, prefix + ".width_px", width_px, "must lie in [16, 4096]");
  require(height_px >= 16 && height_px <= 4096, prefix + ".height_px", height_px, "must lie in [16, 4096]");
  require_positive(prefix + ".pixel_m", pixel_m);
  require_positive(prefix + ".die_size_m", die_size_m);
  require(std::isfinite(die_size_m / pixel_m), prefix + ".die_size_m", die_size_m,
          "must be a finite number of pixels (" + prefix + ".pixel_m = " + format_value(pixel_m) + ")");
  require_in_range(prefix + ".background_grey", background_grey, 0.0, 255.0);
  require_in_range(prefix + ".die_grey", die_grey, 0.0, 255.0);
  require_non_negative(prefix + ".optics_blur_sigma_px", optics_blur_sigma_px);
  require(optics_blur_sigma_px <= kMaxBlurSigmaPx, prefix + ".optics_blur_sigma_px", optics_blur_sigma_px,
          "must be <= " + format_value(kMaxBlurSigmaPx) + " (a PSF far wider than any ROI)");
  require_non_negative(prefix + ".exposure_s", exposure_s);
  require_in_range(prefix + ".illumination_falloff", illumination_falloff, 0.0, 0.9);
  require_in_range(prefix + ".illumination_gradient", illumination_gradient, -0.5, 0.5);
  require_non_negative(prefix + ".read_noise_grey", read_noise_grey);
  require_non_negative(prefix + ".electrons_per_grey", electrons_per_grey);
}

CameraRenderer::CameraRenderer(const CameraParams& params) : p_(params) {
  p_.validate();
  const int w = p_.width_px, h = p_.height_px;
  coverage_.create(1, w, CV_64F);
  blurred_.create(1, w, CV_64F);
  gain_.create(h, w, CV_64F);

  // Illumination at the pixel centres: xn in [-1, 1] across the width, rn = 1
  // at the ROI corners.
  const double hw = 0.5 * w, hh = 0.5 * h, corner2 = hw * hw + hh * hh;
  for (int r = 0; r < h; ++r) {
    double* g = gain_.ptr<double>(r);
    const double y = r + 0.5 - hh;
    for (int c = 0; c < w; ++c) {
      const double x = c + 0.5 - hw;
      const double rn2 = (x * x + y * y) / corner2;
      g[c] = (1.0 + p_.illumination_gradient * (x / hw)) * (1.0 - p_.illumination_falloff * rn2);
    }
  }
  col_cov_.reserve(static_cast<std::size_t>(w) * kReservedDies);
  row_cov_.reserve(static_cast<std::size_t>(h) * kReservedDies);
  (void)ziggurat_tables();  // built here, not in the first frame
}

CameraRenderer::FrameSeed CameraRenderer::draw_frame_seed(Rng& rng) const {
  FrameSeed seed{};
  if (p_.electrons_per_grey > 0.0 || p_.read_noise_grey > 0.0) {
    for (std::uint64_t& w : seed) w = rng.next_u64();
  }
  return seed;
}

void CameraRenderer::render(const std::vector<SceneDie>& dies, Rng& rng, cv::Mat& out) {
  render(dies, draw_frame_seed(rng), out);
}

void CameraRenderer::render(const std::vector<SceneDie>& dies, const FrameSeed& seed, cv::Mat& out) {
  const int w = p_.width_px, h = p_.height_px;
  const std::size_t W = static_cast<std::size_t>(w), H = static_cast<std::size_t>(h);
  out.create(h, w, CV_8UC1);  // no-op when the size and type match

  const double sigma = p_.optics_blur_sigma_px;
  const double static_below = 3e-5 * sigma * std::cbrt(sigma);
  const double inv_pixel = 1.0 / p_.pixel_m, half = 0.5 * p_.die_size_m * inv_pixel;

  // Profiles of the dies that reach the ROI.  Consecutive dies in the same
  // row (a row of dies on the wafer) share one row profile: their column
  // profiles are summed into one slot, the outer product being bilinear.
  std::size_t n = 0;
  double last_v = 0.0;
  for (const SceneDie& d : dies) {
    const double u0 = d.x_start_m * inv_pixel + 0.5 * w, u1 = d.x_end_m * inv_pixel + 0.5 * w;
    const double v = d.y_m * inv_pixel + 0.5 * h;
    if (!(std::isfinite(u0) && std::isfinite(u1) && std::isfinite(v))) continue;  // ignored
    if (col_cov_.size() < W * (n + 1)) col_cov_.resize(W * (n + 1));  // grows only past the reserve
    if (row_cov_.size() < H * (n + 1)) row_cov_.resize(H * (n + 1));
    double* cp = col_cov_.data() + W * n;
    if (!profile(std::min(u0, u1), std::max(u0, u1), half, sigma, static_below, w, cp)) continue;
    if (n > 0 && v == last_v) {
      double* shared = cp - W;
      for (int c = 0; c < w; ++c) shared[c] += cp[c];
      continue;
    }
    if (!profile(v, v, half, sigma, static_below, h, row_cov_.data() + H * n)) continue;
    last_v = v;
    ++n;
  }

  const double bg = p_.background_grey;
  const double contrast = p_.die_grey - p_.background_grey;
  const double read2 = p_.read_noise_grey * p_.read_noise_grey;
  const bool shot = p_.electrons_per_grey > 0.0;
  const double inv_gain = shot ? 1.0 / p_.electrons_per_grey : 0.0;
  const bool noisy = shot || p_.read_noise_grey > 0.0;
  NormalSource normal(seed);

  double* acc = coverage_.ptr<double>(0);
  double* z = blurred_.ptr<double>(0);
  for (int r = 0; r < h; ++r) {
    // Coverage of row r: the sum of the dies' outer products.
    bool any = false;
    for (std::size_t d = 0; d < n; ++d) {
      const double wr = row_cov_[H * d + static_cast<std::size_t>(r)];
      if (wr == 0.0) continue;
      const double* cp = col_cov_.data() + W * d;
      if (!any) {
        for (int c = 0; c < w; ++c) acc[c] = wr * cp[c];
        any = true;
      } else {
        for (int c = 0; c < w; ++c) acc[c] += wr * cp[c];
      }
    }
    intensity_row(acc, gain_.ptr<double>(r), w, bg, contrast, any);
    // Noise (one draw per pixel, row-major) and quantisation.
    if (noisy) {
      normal.fill(z, w);
      noise_row(acc, z, w, p_.read_noise_grey, read2, inv_gain);
    }
    quantise_row(acc, out.ptr<unsigned char>(r), w);
  }
}

}  // namespace poi_motion
