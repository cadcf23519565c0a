// Die localiser (see die_localizer.hpp).
//
// Coordinates.  Inside this file positions are continuous pixel coordinates
// u = x / p + W / 2, so pixel column c covers u in [c, c + 1) and
// x = (u - W / 2) p (an odd W puts x = 0 in the middle of column (W - 1) / 2).
// Canny marks a blurred step in the column whose centre is nearest to it (its
// non-maximum suppression keeps the larger Sobel response), so an edge pixel
// in column c stands for an edge at u = c + 0.5: a Hough segment from column
// x1 to x2 gives u = (x1 + x2) / 2 + 0.5.
//
// Pixel-level pipeline (the seed's, plus two safeguards):
//  1. Canny (canny_low, canny_high) on the grey image.
//  2. Safeguard: Canny pixels whose gradient direction cannot belong to a
//     near-vertical edge are cleared (keep_vertical_edge_pixels), and
//     HoughLinesP runs on the bounding box of what is left.
//  3. HoughLinesP (rho 1, theta pi/180, hough_threshold, hough_min_length_px,
//     hough_max_gap_px); segments within vertical_tolerance_deg of vertical
//     with a clear grey step across them (I(x+2) - I(x-2)) are kept, its sign
//     the polarity: dark-to-bright = rising (left edge of a bright die).
//  4. Segments of one polarity closer than kClusterGapPx in x form an edge
//     (length-weighted mean x).
//  5. Each rising edge is paired with the next falling edge to its right whose
//     distance is die_size_m / pixel_m within size_tolerance (and whose rows
//     fit within one die's height); an edge belongs to one die, the best
//     supported pairs first.
//  6. Safeguard: an unpaired edge whose partner would lie inside the ROI gets
//     it from the mean intensity profile if a step of the other polarity, at
//     least half as strong, is there (find_partner: HoughLinesP misses about
//     one edge in a hundred frames on the fair camera).
//  7. An edge whose partner would lie beyond the border, or a pair with an
//     edge within kBorderMarginPx of it, is a die cut by the border.
//  8. Candidates sorted by |centre - ROI centre|: the nearest cut -> kPartialDie;
//     the next one less than ambiguity_px farther -> kSeveralCandidates; none
//     -> kNoDie; else kFound (x_m of the other statuses: the nearest
//     candidate's pixel-level centre, for diagnostics only).
//
// Sub-pixel refinement: the AREA (integral) method on the mean profile P_k
// across each edge, over the die's rows.  For a step from background B to die
// level L blurred by any symmetric kernel, a window [a, b) that holds the blur
// gives, because the pixels tile the window exactly,
//   rising edge:  u_edge = b - sum_{k in [a,b)} (P_k - B) / (L - B)
//   falling edge: u_edge = a + sum_{k in [a,b)} (P_k - B) / (L - B).
// The first pass uses +-kHalfWindowPx around the pixel-level edge; the later
// passes a window of +-kSumHalfWindowPx centred on the current estimate (with
// fractional ends): the blur tails outside it are equal and opposite, so the
// fixed point is still the edge exactly, while the pixels far from the edge,
// which carry noise and no signal, are left out.  (With 2 kSumHalfWindowPx an
// integer the two ends fall at the same place within their pixels, so the
// errors of weighting a partial pixel by its overlap cancel too.)
// Measured on the renderer (bench_vision, default camera, subpixel, at rest,
// 1000 frames): area +-5 px: std 0.065 um; 50 % crossing with linear
// interpolation (same levels and rows): std 0.053 um, bias +0.004 um; area
// +-2.5 px (this): std 0.042 um, bias < 0.001 um.  Hence the area method.
//  - Streets: when another edge is nearer on the background side (the 20 um
//    street to the neighbouring die is 5.7 px), the window stops at the
//    midpoint between the two edges: there the neighbour's blur tail entering
//    the window exactly compensates this edge's tail left outside it (mirror
//    symmetry), so the sum stays exact if B is right.  The neighbour is the
//    nearer of the edge list's and the profile's (profile_neighbour).
//  - B: the mean of up to kLevelPx clean background columns beyond the level
//    window (clear of any other edge's blur).  An edge without such columns
//    (narrow street, border) borrows B from the die's other edge; when
//    neither has one, both use the mean of the two streets' darkest columns,
//    which the edges' blur tails raise by about the same amount: a shared
//    error moves the two edges by equal amounts in opposite directions, so
//    the centre keeps its accuracy and only the width suffers (-0.2 um in a
//    wafer row).  Levels are carried across the illumination (which scales
//    background and die alike) with the die level's line.
//  - L: a straight line fitted to the die interior's profile, evaluated at
//    the centre of each window's die part: a constant L would shift both
//    edges the same way under an illumination gradient and bias the centre.
//  - Rows: the union of the two edges' Hough y ranges, grown by up to
//    kRowGrowPx while both edges still show at least half their mean contrast,
//    split into runs of such rows (dies above and below in the same column are
//    separate runs), the run nearest the ROI centre row, trimmed by
//    kCornerTrimPx at both ends (the corners).
//  - A refinement that fails (too few rows, no contrast, a shift beyond
//    kMaxShiftPx) leaves the pixel-level edges, at half the confidence.
// Preallocation: the header is fixed, so the small scratch vectors live in a
// thread_local Scratch here (they keep their capacity between calls); OpenCV's
// Canny and HoughLinesP allocate internally.
#include "poi_motion/vision/die_localizer.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <opencv2/imgproc.hpp>

#include "poi_motion/validation.hpp"

namespace poi_motion {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kMinImagePx = 16;           // smaller images are kBadImage
constexpr double kBorderMarginPx = 3.0;   // an edge nearer the border than this: the die touches it
constexpr double kClusterGapPx = 2.0;     // same-polarity segments closer in x: one edge
constexpr int kPolarityOffsetPx = 2;      // grey levels compared at +-this beside a segment
// A segment is kept only if the mean grey step across it, I(x+2) - I(x-2),
// is at least canny_high / kStepDivisor.  A blurred step of height h gives a
// Canny gradient |gx| ~ 2.6 h and a mean step ~ 0.95 h, so every real edge
// that passes the high threshold passes this too; segments that Canny and
// Hough find in the noise (the die's shot noise is ~8 grey) have |step| < 5.
constexpr double kStepDivisor = 6.0;
constexpr int kHalfWindowPx = 5;          // first-pass window half width, level windows
constexpr double kSumHalfWindowPx = 2.5;  // later passes: window half width about the estimate
constexpr int kPasses = 4;                // the first with kHalfWindowPx, then kSumHalfWindowPx
constexpr int kLevelPx = 8;               // columns averaged for a level
constexpr int kMinLevelPx = 3;            // fewer clean background columns: borrow B
constexpr int kRowGrowPx = 12;            // rows tried beyond the Hough y range
constexpr int kCornerTrimPx = 3;          // rows dropped at each end of the die's row run
constexpr int kMinRows = 6;               // fewer rows: no refinement (pixel estimate)
constexpr double kMinContrastGrey = 10.0; // weaker die-to-background step: no refinement
constexpr double kMaxShiftPx = 3.0;       // larger refinement shift: refinement rejected

struct Segment {
  double x;       // mean column index of the segment
  double length;  // [px]
  int y_lo, y_hi; // row range, inclusive
  int polarity;   // +1 dark-to-bright (rising), -1 bright-to-dark (falling)
};

struct Edge {
  double u;        // position [px, continuous]
  double support;  // summed segment length [px]
  double scatter;  // RMS of the segments' x about u [px]
  int y_lo, y_hi;  // union of the segments' row ranges, inclusive
  int polarity;
  bool used;
};

struct Structure {
  double centre_u;
  int rising;   // edge index or -1
  int falling;  // edge index or -1
  bool partial;
  double score;  // pairing order: support, then width match
};

struct Scratch {
  std::vector<Segment> segments;
  std::vector<Edge> edges;
  std::vector<Structure> pairs;
  std::vector<Structure> structures;
  std::vector<double> profile;
  std::vector<unsigned char> row_ok;
};

Scratch& scratch() {
  static thread_local Scratch s;
  return s;
}

int clampi(int v, int lo, int hi) { return std::min(std::max(v, lo), hi); }

// Sum of (P_k - level) over the pixels overlapping [a, b), each weighted by its
// overlap; P holds columns [c0, c0 + n).
double interval_sum(const double* P, int c0, int n, double a, double b, double level) {
  double s = 0.0;
  const int k_lo = std::max(static_cast<int>(std::floor(a)), c0);
  const int k_hi = std::min(static_cast<int>(std::ceil(b)), c0 + n);
  for (int k = k_lo; k < k_hi; ++k) {
    const double w = std::min(b, k + 1.0) - std::max(a, static_cast<double>(k));
    if (w > 0.0) s += w * (P[k - c0] - level);
  }
  return s;
}

// The same on one image row.
double row_interval_sum(const std::uint8_t* row, int width, double a, double b, double level) {
  double s = 0.0;
  const int k_lo = std::max(static_cast<int>(std::floor(a)), 0);
  const int k_hi = std::min(static_cast<int>(std::ceil(b)), width);
  for (int k = k_lo; k < k_hi; ++k) {
    const double w = std::min(b, k + 1.0) - std::max(a, static_cast<double>(k));
    if (w > 0.0) s += w * (row[k] - level);
  }
  return s;
}

double mean_range(const double* P, int c0, int n, int lo, int hi) {
  lo = std::max(lo, c0);
  hi = std::min(hi, c0 + n);
  if (hi <= lo) return std::numeric_limits<double>::quiet_NaN();
  double s = 0.0;
  for (int k = lo; k < hi; ++k) s += P[k - c0];
  return s / (hi - lo);
}

// Minimum of P over columns [lo, hi) and the centre of its column (NaN, NaN
// if the range is empty).
struct Extremum {
  double value;
  double pos;
};
Extremum min_range(const double* P, int c0, int n, int lo, int hi) {
  lo = std::max(lo, c0);
  hi = std::min(hi, c0 + n);
  Extremum m{std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN()};
  for (int k = lo; k < hi; ++k) {
    if (k == lo || P[k - c0] < m.value) m = {P[k - c0], k + 0.5};
  }
  return m;
}

// Mean grey step across a segment: I(x + d) - I(x - d) along its rows.
double segment_step(const cv::Mat& img, const cv::Vec4i& l) {
  const int W = img.cols;
  const int y_lo = std::min(l[1], l[3]);
  const int y_hi = std::max(l[1], l[3]);
  const double dy = static_cast<double>(l[3] - l[1]);
  double s = 0.0;
  int n = 0;
  for (int y = y_lo; y <= y_hi; ++y) {
    const double t = dy != 0.0 ? (y - l[1]) / dy : 0.0;
    const int x = static_cast<int>(std::lround(l[0] + t * (l[2] - l[0])));
    const std::uint8_t* row = img.ptr<std::uint8_t>(y);
    s += static_cast<double>(row[clampi(x + kPolarityOffsetPx, 0, W - 1)]) -
         static_cast<double>(row[clampi(x - kPolarityOffsetPx, 0, W - 1)]);
    ++n;
  }
  return n > 0 ? s / n : 0.0;
}

// Clears the Canny pixels whose gradient direction is more than
// vertical_tolerance + kDirectionSlackDeg away from the horizontal (they
// cannot lie on a near-vertical edge), and the one-pixel frame; returns the
// bounding box of the pixels kept (empty if none).  Why: at the header's
// Canny thresholds the die's shot noise (~8 grey) marks about half of the
// die's interior, and HoughLinesP then finds lines zig-zagging through that
// noise whose walks clear the die's own edge pixels before its vertical line
// is drawn.  Noise pixels have random gradient directions, so the test
// removes about 70 % of them and the horizontal die edges, and none of a real
// vertical edge's pixels (their direction wanders by a few degrees with the
// noise).  HoughLinesP then runs on the bounding box only: its accumulator,
// zeroed on every call, has 2 (w + h) + 1 rho bins for each of 180 angles,
// and a wafer row fills a band of rows only.
constexpr double kDirectionSlackDeg = 15.0;
cv::Rect keep_vertical_edge_pixels(const cv::Mat& img, cv::Mat& edges, double tol_deg) {
  const int W = img.cols;
  const int H = img.rows;
  const double t = std::tan(std::min(tol_deg + kDirectionSlackDeg, 80.0) * kPi / 180.0);
  std::fill(edges.ptr<std::uint8_t>(0), edges.ptr<std::uint8_t>(0) + W, 0);
  std::fill(edges.ptr<std::uint8_t>(H - 1), edges.ptr<std::uint8_t>(H - 1) + W, 0);
  int x_lo = W, x_hi = -1, y_lo = H, y_hi = -1;
  for (int y = 1; y < H - 1; ++y) {
    std::uint8_t* e = edges.ptr<std::uint8_t>(y);
    const std::uint8_t* a = img.ptr<std::uint8_t>(y - 1);
    const std::uint8_t* b = img.ptr<std::uint8_t>(y);
    const std::uint8_t* c = img.ptr<std::uint8_t>(y + 1);
    e[0] = 0;
    e[W - 1] = 0;
    for (int x = 1; x < W - 1; ++x) {
      if (x + 8 <= W - 1) {  // skip empty runs of 8 pixels at once
        std::uint64_t word;
        std::memcpy(&word, e + x, sizeof(word));
        if (word == 0) {
          x += 7;
          continue;
        }
      }
      if (!e[x]) continue;
      const int gx = (a[x + 1] - a[x - 1]) + 2 * (b[x + 1] - b[x - 1]) + (c[x + 1] - c[x - 1]);
      const int gy = (c[x - 1] + 2 * c[x] + c[x + 1]) - (a[x - 1] + 2 * a[x] + a[x + 1]);
      if (std::abs(gy) > t * std::abs(gx)) {
        e[x] = 0;
      } else {
        x_lo = std::min(x_lo, x);
        x_hi = std::max(x_hi, x);
        y_lo = std::min(y_lo, y);
        y_hi = std::max(y_hi, y);
      }
    }
  }
  if (x_hi < 0) return cv::Rect();
  return cv::Rect(x_lo, y_lo, x_hi - x_lo + 1, y_hi - y_lo + 1);
}

// Nearest edge of the opposite polarity at least 2 px beyond u on one side
// (side -1: left of a rising edge, +1: right of a falling edge); NaN if none.
double neighbour_edge(const std::vector<Edge>& edges, int self, double u, int side) {
  double best = std::numeric_limits<double>::quiet_NaN();
  for (int i = 0; i < static_cast<int>(edges.size()); ++i) {
    if (i == self || edges[i].polarity != side) continue;
    const double d = (edges[i].u - u) * side;
    if (d < 2.0) continue;
    if (std::isnan(best) || d < (best - u) * side) best = edges[i].u;
  }
  return best;
}

// The missing partner of edge e, of the opposite polarity, between lo and hi
// [px], from the mean profile over e's rows: the column of the steepest
// opposite step d_k = P_{k+1} - P_{k-1} (an edge at u = k + 0.5), accepted
// if that step is at least half of e's own and at least min_step.  Why: the
// probabilistic Hough transform clears the pixels it walks along even when
// the walk yields no line; an edge at a pixel boundary, whose Canny pixels
// alternate between two columns with the noise, is then sometimes eaten by
// such walks (about 1 frame in 100 on the fair camera).  NaN if none.
double find_partner(const cv::Mat& img, const Edge& e, double lo, double hi, double min_step,
                    Scratch& s) {
  const int W = img.cols;
  const int y0 = std::max(0, e.y_lo);
  const int y1 = std::min(img.rows - 1, e.y_hi);
  if (y1 < y0) return std::numeric_limits<double>::quiet_NaN();
  const int ce = static_cast<int>(std::floor(e.u));
  const int k_lo = std::max(1, static_cast<int>(std::ceil(lo - 0.5)));
  const int k_hi = std::min(W - 2, static_cast<int>(std::floor(hi - 0.5)));
  if (k_hi < k_lo || ce < 2 || ce > W - 3) return std::numeric_limits<double>::quiet_NaN();
  // Profile columns: [ce - 2, ce + 3) for e itself, then [k_lo - 1, k_hi + 2).
  const int n_own = 5;
  const int n_search = k_hi - k_lo + 3;
  s.profile.assign(static_cast<std::size_t>(n_own + n_search), 0.0);
  double* own = s.profile.data();
  double* P = own + n_own;
  for (int y = y0; y <= y1; ++y) {
    const std::uint8_t* row = img.ptr<std::uint8_t>(y);
    for (int k = 0; k < n_own; ++k) own[k] += row[ce - 2 + k];
    for (int k = 0; k < n_search; ++k) P[k] += row[k_lo - 1 + k];
  }
  double own_step = 0.0;
  for (int k = 1; k <= 3; ++k) {
    own_step = std::max(own_step, e.polarity * (own[k + 1] - own[k - 1]));
  }
  double best = 0.0;
  int best_k = -1;
  for (int k = k_lo; k <= k_hi; ++k) {
    const double d = -e.polarity * (P[k - k_lo + 2] - P[k - k_lo]);
    if (d > best) {
      best = d;
      best_k = k;
    }
  }
  const double n_rows = y1 - y0 + 1;
  if (best_k < 0 || best < 0.5 * own_step || best / n_rows < min_step) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  return best_k + 0.5;
}

// Of two positions (NaN = none), the one nearer to u.
double nearer(double a, double b, double u) {
  if (std::isnan(a)) return b;
  if (std::isnan(b)) return a;
  return std::abs(a - u) <= std::abs(b - u) ? a : b;
}

// The nearest opposite step beyond the edge at u on its background side
// (side -1: left of a rising edge, +1: right of a falling edge) in the mean
// profile P (columns [c0, c0 + n)): the peak of the first run of columns
// whose step d_k = P_{k+1} - P_{k-1}, signed as the neighbour's, exceeds half
// of the edge's own peak step.  NaN if none within the profile.
double profile_neighbour(const double* P, int c0, int n, double u, int side) {
  const int ce = static_cast<int>(std::floor(u));
  auto step = [&](int k) {  // signed as the edge itself: > 0 for its own step
    return -side * (P[k + 1 - c0] - P[k - 1 - c0]);
  };
  double own = 0.0;
  for (int k = ce - 1; k <= ce + 1; ++k) {
    if (k - 1 >= c0 && k + 1 < c0 + n) own = std::max(own, step(k));
  }
  if (!(own > 0.0)) return std::numeric_limits<double>::quiet_NaN();
  const int k_first = ce + 3 * side;
  for (int k = k_first; k - 1 >= c0 && k + 1 < c0 + n; k += side) {
    if (-step(k) < 0.5 * own) continue;
    int best = k;
    for (int j = k + side; j - 1 >= c0 && j + 1 < c0 + n && -step(j) > -step(best); j += side) {
      best = j;
    }
    return best + 0.5;
  }
  return std::numeric_limits<double>::quiet_NaN();
}

struct Refined {
  bool ok = false;
  double u_r = 0.0, u_f = 0.0;
  double residual_px = 0.0;
};

// Sub-pixel refinement of the pair (rising r, falling f); see the file comment.
Refined refine_pair(const cv::Mat& img, const std::vector<Edge>& edges, int r, int f,
                    Scratch& s) {
  Refined out;
  const int W = img.cols;
  const int H = img.rows;
  const double ur0 = edges[r].u;
  const double uf0 = edges[f].u;
  const int cr = clampi(static_cast<int>(std::floor(ur0)), 0, W - 1);
  const int cf = clampi(static_cast<int>(std::floor(uf0)), 0, W - 1);

  // --- rows --------------------------------------------------------------
  const int y_lo0 = std::max(0, std::min(edges[r].y_lo, edges[f].y_lo));
  const int y_hi0 = std::min(H - 1, std::max(edges[r].y_hi, edges[f].y_hi));
  if (y_hi0 < y_lo0) return out;
  const int y_lo = std::max(0, y_lo0 - kRowGrowPx);
  const int y_hi = std::min(H - 1, y_hi0 + kRowGrowPx);
  const int n_try = y_hi - y_lo + 1;
  s.row_ok.assign(static_cast<std::size_t>(n_try), 0);
  const int d = 3;
  auto contrast_r = [&](const std::uint8_t* row) {
    return static_cast<double>(row[clampi(cr + d, 0, W - 1)]) - row[clampi(cr - d, 0, W - 1)];
  };
  auto contrast_f = [&](const std::uint8_t* row) {
    return static_cast<double>(row[clampi(cf - d, 0, W - 1)]) - row[clampi(cf + d, 0, W - 1)];
  };
  double mean_r = 0.0, mean_f = 0.0;
  for (int y = y_lo0; y <= y_hi0; ++y) {
    const std::uint8_t* row = img.ptr<std::uint8_t>(y);
    mean_r += contrast_r(row);
    mean_f += contrast_f(row);
  }
  mean_r /= (y_hi0 - y_lo0 + 1);
  mean_f /= (y_hi0 - y_lo0 + 1);
  if (mean_r < kMinContrastGrey || mean_f < kMinContrastGrey) return out;
  for (int y = y_lo; y <= y_hi; ++y) {
    const std::uint8_t* row = img.ptr<std::uint8_t>(y);
    s.row_ok[y - y_lo] = contrast_r(row) >= 0.5 * mean_r && contrast_f(row) >= 0.5 * mean_f;
  }
  // The run of good rows nearest the centre row (ties: the longer).
  const double y_c = 0.5 * H;
  int best_lo = -1, best_hi = -1;
  double best_dist = 0.0;
  for (int i = 0; i < n_try;) {
    if (!s.row_ok[i]) {
      ++i;
      continue;
    }
    int j = i;
    while (j + 1 < n_try && s.row_ok[j + 1]) ++j;
    const double lo = y_lo + i, hi = y_lo + j + 1.0;
    const double dist = y_c < lo ? lo - y_c : (y_c > hi ? y_c - hi : 0.0);
    if (best_lo < 0 || dist < best_dist ||
        (dist == best_dist && j - i > best_hi - best_lo)) {
      best_lo = y_lo + i;
      best_hi = y_lo + j;
      best_dist = dist;
    }
    i = j + 1;
  }
  if (best_lo < 0) return out;
  if (best_hi - best_lo + 1 >= 2 * kCornerTrimPx + kMinRows) {
    best_lo += kCornerTrimPx;
    best_hi -= kCornerTrimPx;
  }
  const int n_rows = best_hi - best_lo + 1;
  if (n_rows < kMinRows) return out;

  // --- mean profile ------------------------------------------------------
  const int reach = kHalfWindowPx + kLevelPx + 4;
  const int c0 = std::max(0, cr - reach);
  const int c1 = std::min(W, cf + reach + 1);
  const int n = c1 - c0;
  if (n <= 0) return out;
  s.profile.assign(static_cast<std::size_t>(n), 0.0);
  double* P = s.profile.data();
  for (int y = best_lo; y <= best_hi; ++y) {
    const std::uint8_t* row = img.ptr<std::uint8_t>(y) + c0;
    for (int k = 0; k < n; ++k) P[k] += row[k];
  }
  for (int k = 0; k < n; ++k) P[k] /= n_rows;

  // Neighbouring edges on the background sides: the nearer of the edge list's
  // and the profile's (Hough may have missed the neighbour's edge).
  const double un_r = nearer(neighbour_edge(edges, r, ur0, -1),
                             profile_neighbour(P, c0, n, ur0, -1), ur0);
  const double un_f = nearer(neighbour_edge(edges, f, uf0, +1),
                             profile_neighbour(P, c0, n, uf0, +1), uf0);
  const double w = kHalfWindowPx;

  double ur = ur0, uf = uf0;
  double ar = 0, br = 0, af = 0, bf = 0, Br = 0, Bf = 0, Dr = 0, Df = 0;
  const double ws = kSumHalfWindowPx;
  for (int pass = 0; pass < kPasses; ++pass) {
    const double mid = 0.5 * (ur + uf);
    const double street_r = std::isnan(un_r) ? 0.0 : std::max(0.0, 0.5 * (ur + un_r));
    const double street_f = std::isnan(un_f) ? W : std::min<double>(W, 0.5 * (uf + un_f));
    // Level windows: +-w around the edges' pixels, cut by the streets'
    // midpoints, the border and the die's middle.
    const double ar_nom = std::round(ur) - w;
    const double bf_nom = std::round(uf) + w;
    const double ar_lvl = std::max(ar_nom, street_r);
    const double bf_lvl = std::min(bf_nom, street_f);
    const double br_lvl = std::min(std::round(ur) + w, mid);
    const double af_lvl = std::max(std::round(uf) - w, mid);
    // Sum windows: the level windows on the first pass, then +-ws centred
    // on the estimate (fractional ends; symmetric, so the blur tails cut
    // off on both sides cancel), cut likewise.
    if (pass == 0) {
      ar = ar_lvl;
      br = br_lvl;
      af = af_lvl;
      bf = bf_lvl;
    } else {
      ar = std::max(ur - ws, street_r);
      br = std::min(ur + ws, mid);
      af = std::max(uf - ws, mid);
      bf = std::min(uf + ws, street_f);
    }

    // Own background levels from clean columns beyond the level windows.
    double own_r = std::numeric_limits<double>::quiet_NaN();
    double own_f = std::numeric_limits<double>::quiet_NaN();
    double pos_r = 0.0, pos_f = 0.0;  // centres of the columns they come from
    if (ar_lvl == ar_nom) {
      int hi = static_cast<int>(ar_nom);
      int lo = hi - kLevelPx;
      if (!std::isnan(un_r)) lo = std::max(lo, static_cast<int>(std::ceil(un_r + w)));
      lo = std::max(lo, 0);
      if (hi - lo >= kMinLevelPx) {
        own_r = mean_range(P, c0, n, lo, hi);
        pos_r = 0.5 * (lo + hi);
      }
    }
    if (bf_lvl == bf_nom) {
      int lo = static_cast<int>(bf_nom);
      int hi = lo + kLevelPx;
      if (!std::isnan(un_f)) hi = std::min(hi, static_cast<int>(std::floor(un_f - w)));
      hi = std::min(hi, W);
      if (hi - lo >= kMinLevelPx) {
        own_f = mean_range(P, c0, n, lo, hi);
        pos_f = 0.5 * (lo + hi);
      }
    }
    // Die level: a line fitted to the interior between the level windows.
    const int i_lo = std::max(static_cast<int>(std::ceil(br_lvl)), c0);
    const int i_hi = std::min(static_cast<int>(std::floor(af_lvl)), c1);
    if (i_hi - i_lo < 2) return out;
    double sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (int k = i_lo; k < i_hi; ++k) {
      const double x = k + 0.5 - mid;
      sx += x;
      sy += P[k - c0];
      sxx += x * x;
      sxy += x * P[k - c0];
    }
    const double m = i_hi - i_lo;
    const double den = m * sxx - sx * sx;
    const double slope = den > 0.0 ? (m * sxy - sx * sy) / den : 0.0;
    const double icpt = (sy - slope * sx) / m;
    const double Lr = icpt + slope * (0.5 * (ur + br) - mid);  // at the die part's centre
    const double Lf = icpt + slope * (0.5 * (af + uf) - mid);
    // The illumination scales background and die alike: carry a background
    // level from where it was measured to the centre of the window's
    // background part with the die level's line.
    auto carry = [&](double level, double from, double to) {
      const double g_from = icpt + slope * (from - mid);
      const double g_to = icpt + slope * (to - mid);
      return g_from > 0.0 && g_to > 0.0 ? level * g_to / g_from : level;
    };
    const double bg_r = 0.5 * (ar + ur);  // centre of the rising window's background part
    const double bg_f = 0.5 * (uf + bf);
    if (!std::isnan(own_r) && !std::isnan(own_f)) {
      Br = carry(own_r, pos_r, bg_r);
      Bf = carry(own_f, pos_f, bg_f);
    } else if (!std::isnan(own_r)) {
      Br = carry(own_r, pos_r, bg_r);
      Bf = carry(own_r, pos_r, bg_f);
    } else if (!std::isnan(own_f)) {
      Br = carry(own_f, pos_f, bg_r);
      Bf = carry(own_f, pos_f, bg_f);
    } else {
      // Darkest columns of the two streets (or of the cut windows): each
      // is raised by the blur tails of the street's two edges by about the
      // same amount; averaged (after carrying them across the illumination)
      // both edges get the same error, which cancels in the centre.
      const Extremum mr = min_range(P, c0, n, static_cast<int>(std::floor(ar_lvl)),
                                    static_cast<int>(std::round(ur)) - 1);
      const Extremum mf = min_range(P, c0, n, static_cast<int>(std::round(uf)) + 1,
                                    static_cast<int>(std::ceil(bf_lvl)));
      if (std::isnan(mr.value) || std::isnan(mf.value)) return out;
      Br = 0.5 * (carry(mr.value, mr.pos, bg_r) + carry(mf.value, mf.pos, bg_r));
      Bf = 0.5 * (carry(mr.value, mr.pos, bg_f) + carry(mf.value, mf.pos, bg_f));
    }
    Dr = Lr - Br;
    Df = Lf - Bf;
    if (!(Dr >= kMinContrastGrey) || !(Df >= kMinContrastGrey)) return out;

    ur = br - interval_sum(P, c0, n, ar, br, Br) / Dr;
    uf = af + interval_sum(P, c0, n, af, bf, Bf) / Df;
    if (!std::isfinite(ur) || !std::isfinite(uf) || std::abs(ur - ur0) > kMaxShiftPx ||
        std::abs(uf - uf0) > kMaxShiftPx) {
      return out;
    }
  }

  // Per-row edges about the refined ones.
  double ss = 0.0;
  for (int y = best_lo; y <= best_hi; ++y) {
    const std::uint8_t* row = img.ptr<std::uint8_t>(y);
    const double er = br - row_interval_sum(row, W, ar, br, Br) / Dr - ur;
    const double ef = af + row_interval_sum(row, W, af, bf, Bf) / Df - uf;
    ss += er * er + ef * ef;
  }
  out.ok = true;
  out.u_r = ur;
  out.u_f = uf;
  out.residual_px = std::sqrt(ss / (2.0 * n_rows));
  return out;
}

DieMeasurement locate_impl(const cv::Mat& img, const LocalizerParams& p, cv::Mat& edges_img,
                           std::vector<cv::Vec4i>& lines) {
  DieMeasurement out;
  if (img.empty() || img.dims != 2 || img.type() != CV_8UC1 || img.rows < kMinImagePx ||
      img.cols < kMinImagePx) {
    out.status = DieStatus::kBadImage;
    return out;
  }
  const int W = img.cols;
  const double die_px = p.die_size_m / p.pixel_m;
  const double tol_px = p.size_tolerance * die_px;
  Scratch& s = scratch();

  cv::Canny(img, edges_img, p.canny_low, p.canny_high);
  const cv::Rect box = keep_vertical_edge_pixels(img, edges_img, p.vertical_tolerance_deg);
  lines.clear();
  if (!box.empty()) {
    cv::HoughLinesP(edges_img(box), lines, 1.0, kPi / 180.0, p.hough_threshold,
                    p.hough_min_length_px, p.hough_max_gap_px);
    for (cv::Vec4i& l : lines) l += cv::Vec4i(box.x, box.y, box.x, box.y);
  }

  // Near-vertical segments with a polarity.
  const double tan_tol = std::tan(p.vertical_tolerance_deg * kPi / 180.0);
  const double min_step = std::max(p.canny_high / kStepDivisor, 1.0);
  s.segments.clear();
  for (const cv::Vec4i& l : lines) {
    const double dx = std::abs(l[2] - l[0]);
    const double dy = std::abs(l[3] - l[1]);
    if (dy <= 0.0 || dx > tan_tol * dy) continue;
    const double step = segment_step(img, l);
    if (!(std::abs(step) >= min_step)) continue;
    Segment seg;
    seg.x = 0.5 * (l[0] + l[2]);
    seg.length = std::hypot(dx, dy);
    seg.y_lo = std::min(l[1], l[3]);
    seg.y_hi = std::max(l[1], l[3]);
    seg.polarity = step > 0.0 ? +1 : -1;
    s.segments.push_back(seg);
  }

  // Edges: segments of one polarity clustered by x.
  std::sort(s.segments.begin(), s.segments.end(), [](const Segment& a, const Segment& b) {
    return a.polarity != b.polarity ? a.polarity < b.polarity : a.x < b.x;
  });
  s.edges.clear();
  for (std::size_t i = 0; i < s.segments.size();) {
    std::size_t j = i;
    double sw = 0.0, swx = 0.0, swxx = 0.0;
    Edge e;
    e.polarity = s.segments[i].polarity;
    e.y_lo = s.segments[i].y_lo;
    e.y_hi = s.segments[i].y_hi;
    e.used = false;
    while (j < s.segments.size() && s.segments[j].polarity == e.polarity &&
           (j == i || s.segments[j].x - s.segments[j - 1].x <= kClusterGapPx)) {
      const Segment& g = s.segments[j];
      sw += g.length;
      swx += g.length * g.x;
      swxx += g.length * g.x * g.x;
      e.y_lo = std::min(e.y_lo, g.y_lo);
      e.y_hi = std::max(e.y_hi, g.y_hi);
      ++j;
    }
    const double mx = swx / sw;
    e.u = mx + 0.5;
    e.support = sw;
    e.scatter = std::sqrt(std::max(0.0, swxx / sw - mx * mx));
    s.edges.push_back(e);
    i = j;
  }
  std::sort(s.edges.begin(), s.edges.end(),
            [](const Edge& a, const Edge& b) { return a.u < b.u; });
  const int n_edges = static_cast<int>(s.edges.size());

  // Pairs: each rising edge with the next falling edge at the die's width.
  s.pairs.clear();
  for (int i = 0; i < n_edges; ++i) {
    if (s.edges[i].polarity != +1) continue;
    for (int j = i + 1; j < n_edges; ++j) {
      const Edge& a = s.edges[i];
      const Edge& b = s.edges[j];
      if (b.polarity != -1) continue;
      const double dist = b.u - a.u;
      if (dist > die_px + tol_px) break;
      if (std::abs(dist - die_px) > tol_px) continue;
      // Rows: the two edges may each be seen along part of the die only, but
      // they must fit within one die's height.
      if (std::max(a.y_lo, b.y_lo) - std::min(a.y_hi, b.y_hi) > 0.5 * die_px) continue;
      Structure st;
      st.centre_u = 0.5 * (a.u + b.u);
      st.rising = i;
      st.falling = j;
      st.partial = a.u < kBorderMarginPx || b.u > W - kBorderMarginPx;
      st.score = std::min(a.support, b.support) - std::abs(dist - die_px) / (tol_px + 1.0);
      s.pairs.push_back(st);
      break;
    }
  }
  // Best-supported pairs first; an edge belongs to one die.
  std::sort(s.pairs.begin(), s.pairs.end(),
            [](const Structure& a, const Structure& b) { return a.score > b.score; });
  s.structures.clear();
  int candidates = 0;
  for (const Structure& st : s.pairs) {
    if (s.edges[st.rising].used || s.edges[st.falling].used) continue;
    s.edges[st.rising].used = s.edges[st.falling].used = true;
    s.structures.push_back(st);
    ++candidates;
  }
  // Unpaired edges: look for the missing partner in the intensity profile
  // (HoughLinesP misses an edge now and then, see find_partner); failing
  // that, an edge whose partner would lie beyond the border is a cut die.
  for (int i = 0; i < n_edges; ++i) {
    if (s.edges[i].used) continue;
    const Edge e = s.edges[i];  // copy: push_back below may reallocate
    const double lo = e.u + e.polarity * die_px - tol_px;
    const double hi = e.u + e.polarity * die_px + tol_px;
    const double in_lo = std::max(lo, kBorderMarginPx);
    const double in_hi = std::min(hi, W - kBorderMarginPx);
    bool taken = false;  // an edge of the partner's polarity is already there
    for (const Edge& o : s.edges) {
      taken = taken || (o.polarity == -e.polarity && o.u >= lo && o.u <= hi);
    }
    if (in_hi - in_lo >= 1.0 && !taken) {
      const double u = find_partner(img, e, in_lo, in_hi, min_step, s);
      if (!std::isnan(u)) {
        Edge q = e;
        q.u = u;
        q.polarity = -e.polarity;
        q.support = 0.5 * e.support;  // seen in the profile only: half the confidence
        q.scatter = e.scatter;
        q.used = true;
        s.edges[i].used = true;
        s.edges.push_back(q);
        const int j = static_cast<int>(s.edges.size()) - 1;
        Structure st;
        st.rising = e.polarity > 0 ? i : j;
        st.falling = e.polarity > 0 ? j : i;
        st.centre_u = 0.5 * (e.u + u);
        st.partial = false;
        st.score = q.support;
        s.structures.push_back(st);
        ++candidates;
        continue;
      }
    }
    if (hi > W - kBorderMarginPx || lo < kBorderMarginPx) {
      Structure st;
      st.partial = true;
      st.score = e.support;
      st.centre_u = e.u + 0.5 * e.polarity * die_px;
      st.rising = e.polarity > 0 ? i : -1;
      st.falling = e.polarity > 0 ? -1 : i;
      s.structures.push_back(st);
    }
  }
  out.candidates = candidates;
  if (s.structures.empty()) {
    out.status = DieStatus::kNoDie;
    return out;
  }
  const double uc = 0.5 * W;
  std::sort(s.structures.begin(), s.structures.end(),
            [uc](const Structure& a, const Structure& b) {
              return std::abs(a.centre_u - uc) < std::abs(b.centre_u - uc);
            });
  const Structure& best = s.structures[0];
  // x_m of a status other than kFound is the nearest structure's pixel-level
  // estimate, for diagnostics only.
  out.x_m = (best.centre_u - uc) * p.pixel_m;
  if (best.partial) {
    out.status = DieStatus::kPartialDie;
    return out;
  }
  if (s.structures.size() >= 2 &&
      std::abs(s.structures[1].centre_u - uc) - std::abs(best.centre_u - uc) < p.ambiguity_px) {
    out.status = DieStatus::kSeveralCandidates;
    return out;
  }

  const Edge& er = s.edges[best.rising];
  const Edge& ef = s.edges[best.falling];
  double ur = er.u, uf = ef.u;
  double residual = std::sqrt(0.5 * (er.scatter * er.scatter + ef.scatter * ef.scatter));
  double trust = 1.0;
  if (p.subpixel) {
    const Refined ref = refine_pair(img, s.edges, best.rising, best.falling, s);
    if (ref.ok) {
      ur = ref.u_r;
      uf = ref.u_f;
      residual = ref.residual_px;
    } else {
      trust = 0.5;  // pixel-level edges where sub-pixel ones were asked for
    }
  }
  const double width_px = uf - ur;
  const double support = std::min(1.0, std::min(er.support, ef.support) / (0.8 * die_px));
  const double agreement = std::max(0.0, 1.0 - std::abs(width_px - die_px) / tol_px);
  out.status = DieStatus::kFound;
  out.x_m = (0.5 * (ur + uf) - uc) * p.pixel_m;
  out.width_m = width_px * p.pixel_m;
  out.confidence = std::min(1.0, std::max(0.0, trust * support * agreement));
  out.residual_px = residual;
  if (!std::isfinite(out.x_m) || !std::isfinite(out.width_m) || !std::isfinite(out.residual_px)) {
    out = DieMeasurement();
    out.status = DieStatus::kNoDie;
  }
  return out;
}

}  // namespace

const char* to_string(DieStatus s) {
  switch (s) {
    case DieStatus::kFound: return "found";
    case DieStatus::kNoDie: return "no_die";
    case DieStatus::kPartialDie: return "partial_die";
    case DieStatus::kSeveralCandidates: return "several_candidates";
    case DieStatus::kBadImage: return "bad_image";
  }
  return "unknown";
}

void LocalizerParams::validate(const std::string& prefix) const {
  require_positive(prefix + ".pixel_m", pixel_m);
  require_positive(prefix + ".die_size_m", die_size_m);
  require(die_size_m / pixel_m >= 4.0, prefix + ".die_size_m", die_size_m,
          "must span at least 4 pixels of " + prefix + ".pixel_m = " + format_value(pixel_m));
  require(std::isfinite(size_tolerance) && size_tolerance > 0.0 && size_tolerance < 1.0,
          prefix + ".size_tolerance", size_tolerance, "must lie in (0, 1)");
  require_non_negative(prefix + ".canny_low", canny_low);
  require_positive(prefix + ".canny_high", canny_high);
  require(canny_high >= canny_low, prefix + ".canny_high", canny_high,
          "must be >= " + prefix + ".canny_low = " + format_value(canny_low));
  require(hough_threshold >= 1, prefix + ".hough_threshold", hough_threshold, "must be >= 1");
  require_non_negative(prefix + ".hough_min_length_px", hough_min_length_px);
  require_non_negative(prefix + ".hough_max_gap_px", hough_max_gap_px);
  require_in_range(prefix + ".vertical_tolerance_deg", vertical_tolerance_deg, 0.0, 45.0);
  require_non_negative(prefix + ".ambiguity_px", ambiguity_px);
}

DieLocalizer::DieLocalizer(const LocalizerParams& params) : p_(params) {
  p_.validate("localizer");
  lines_.reserve(256);
}

DieMeasurement DieLocalizer::locate(const cv::Mat& image) noexcept {
  try {
    return locate_impl(image, p_, edges_, lines_);
  } catch (const cv::Exception&) {
  } catch (const std::exception&) {
  } catch (...) {
  }
  DieMeasurement bad;
  bad.status = DieStatus::kBadImage;
  return bad;
}

}  // namespace poi_motion
