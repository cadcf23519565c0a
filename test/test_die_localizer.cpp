// Tests for the die localiser: hand-made synthetic frames with dies at known
// sub-pixel positions (area-exact edges, Gaussian optics blur, read and shot
// noise, optional motion blur and illumination gradient), the statuses, the
// parameter validation, and a seeded fuzz test over arbitrary images.
#include "poi_motion/vision/die_localizer.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "poi_motion/experiment/scenario.hpp"
#include "poi_motion/statistics.hpp"
#include "poi_motion/validation.hpp"

namespace poi_motion {
namespace {

constexpr double kPixel = 3.5e-6;
constexpr double kDie = 200e-6;
constexpr double kPitch = 220e-6;

// One die in the synthetic scene [m, ROI frame]: centre x at the start and end
// of the exposure, centre y.
struct Die {
  double x0_m;
  double x1_m;
  double y_m;
};
Die at(double x_m, double y_m = 0.0) { return {x_m, x_m, y_m}; }

struct Synth {
  int width = 256;
  int height = 256;
  double bg = 50.0;
  double die = 200.0;
  double blur_sigma_px = 1.0;
  // 0.5 grey dithers the rounding to 8 bit, so that means over rows are
  // unbiased; without it every row rounds alike and the quantisation alone
  // moves an edge by up to ~0.01 px.
  double read_noise = 0.5;
  double electrons_per_grey = 0.0;  // 0: no shot noise
  double gradient = 0.0;            // relative left-to-right gain change
};

// Length of [a0, a1) inside [b0, b1).
double overlap(double a0, double a1, double b0, double b1) {
  return std::max(0.0, std::min(a1, b1) - std::max(a0, b0));
}

// Area-exact coverage, motion blur as the mean of 32 positions over the
// exposure, Gaussian blur, gain gradient, noise, rounding to 8 bit.
cv::Mat render(const Synth& s, const std::vector<Die>& dies, std::uint64_t seed = 1) {
  cv::Mat cov(s.height, s.width, CV_64F, cv::Scalar(0.0));
  const double half = 0.5 * kDie / kPixel;
  for (const Die& d : dies) {
    const int steps = d.x0_m == d.x1_m ? 1 : 32;
    for (int k = 0; k < steps; ++k) {
      const double xm = steps == 1 ? d.x0_m : d.x0_m + (d.x1_m - d.x0_m) * (k + 0.5) / steps;
      const double uc = xm / kPixel + 0.5 * s.width;
      const double vc = d.y_m / kPixel + 0.5 * s.height;
      for (int r = 0; r < s.height; ++r) {
        const double oy = overlap(r, r + 1.0, vc - half, vc + half);
        if (oy <= 0.0) continue;
        double* row = cov.ptr<double>(r);
        for (int c = 0; c < s.width; ++c) {
          row[c] += oy * overlap(c, c + 1.0, uc - half, uc + half) / steps;
        }
      }
    }
  }
  cv::Mat img = s.bg + (s.die - s.bg) * cov;
  if (s.blur_sigma_px > 0.0) {
    cv::GaussianBlur(img, img, cv::Size(0, 0), s.blur_sigma_px, s.blur_sigma_px,
                     cv::BORDER_REPLICATE);
  }
  Rng rng(seed);
  cv::Mat out(s.height, s.width, CV_8UC1);
  for (int r = 0; r < s.height; ++r) {
    for (int c = 0; c < s.width; ++c) {
      double v = img.at<double>(r, c) * (1.0 + s.gradient * ((c + 0.5) / s.width - 0.5));
      double var = s.read_noise * s.read_noise;
      if (s.electrons_per_grey > 0.0) var += std::max(v, 0.0) / s.electrons_per_grey;
      if (var > 0.0) v += std::sqrt(var) * rng.normal();
      out.at<std::uint8_t>(r, c) = static_cast<std::uint8_t>(std::clamp(std::round(v), 0.0, 255.0));
    }
  }
  return out;
}

Synth fair_camera() {
  Synth s;
  s.read_noise = 4.0;
  s.electrons_per_grey = 4.0;
  return s;
}

LocalizerParams params(bool subpixel) {
  LocalizerParams p;
  p.subpixel = subpixel;
  return p;
}

bool valid_status(DieStatus s) {
  switch (s) {
    case DieStatus::kFound:
    case DieStatus::kNoDie:
    case DieStatus::kPartialDie:
    case DieStatus::kSeveralCandidates:
    case DieStatus::kBadImage:
      return true;
  }
  return false;
}

// ---------------------------------------------------------------------------
// Exact cases: the pixel bookkeeping and sub-pixel positions.

TEST(DieLocalizer, HalfPixelBookkeepingWithEdgesAtPixelCentres) {
  // GIVEN an unblurred, noise-free die whose edges sit at pixel centres:
  // u_left = 100.5, u_right = 157.5 (57 px = 199.5 um), so its centre is at
  // u = 129, i.e. x = (129 - 256/2) p = +3.5 um.  Canny marks columns 100 and
  // 157, which stand for u = c + 0.5 exactly.
  const double x_true = 1.0 * kPixel;
  // A 199.5 um die is within the 15 % tolerance of the nominal 200 um.
  cv::Mat img(256, 256, CV_8UC1, cv::Scalar(50));
  for (int r = 100; r < 157; ++r) {
    for (int c = 101; c < 157; ++c) img.at<std::uint8_t>(r, c) = 200;
    img.at<std::uint8_t>(r, 100) = 125;
    img.at<std::uint8_t>(r, 157) = 125;
  }
  for (bool sub : {false, true}) {
    DieLocalizer loc(params(sub));
    const DieMeasurement m = loc.locate(img);
    ASSERT_EQ(m.status, DieStatus::kFound) << to_string(m.status);
    // THEN both modes give the centre exactly (sub-pixel: the area method is
    // exact on an unblurred step too).
    EXPECT_NEAR(m.x_m, x_true, 1e-12) << "subpixel=" << sub;
    EXPECT_NEAR(m.width_m, 57.0 * kPixel, 1e-12) << "subpixel=" << sub;
    EXPECT_EQ(m.candidates, 1);
  }
}

TEST(DieLocalizer, OddWidthImageCentreIsHalfColumn) {
  // GIVEN a 255 px wide image: its centre x = 0 lies at u = 127.5, the middle
  // of column 127.  A die with edges at the centres of columns 99 and 156
  // (u = 99.5 and 156.5) has its centre at u = 128, x = +0.5 p.
  cv::Mat img(200, 255, CV_8UC1, cv::Scalar(50));
  for (int r = 60; r < 117; ++r) {
    for (int c = 100; c < 156; ++c) img.at<std::uint8_t>(r, c) = 200;
    img.at<std::uint8_t>(r, 99) = 125;
    img.at<std::uint8_t>(r, 156) = 125;
  }
  for (bool sub : {false, true}) {
    DieLocalizer loc(params(sub));
    const DieMeasurement m = loc.locate(img);
    ASSERT_EQ(m.status, DieStatus::kFound);
    EXPECT_NEAR(m.x_m, 0.5 * kPixel, 1e-12) << "subpixel=" << sub;
  }
}

TEST(DieLocalizer, SubPixelPositionsQuietCamera) {
  // GIVEN blurred (sigma 1 px), nearly noise-free (0.5 grey) dies at
  // sub-pixel positions
  // THEN sub-pixel mode is within 0.1 um (in fact 0.02 um), pixel mode
  // within one pixel (3.5 um), and the width within 2 um.
  Synth s;
  const double xs_um[] = {0.0, 0.3, -0.77, 1.1, 1.75, -2.6, 5.2, -17.3, 29.9, -30.0, 12.34};
  DieLocalizer sub(params(true));
  DieLocalizer pix(params(false));
  for (double x_um : xs_um) {
    const cv::Mat img = render(s, {at(x_um * 1e-6, 3e-6)});
    const DieMeasurement ms = sub.locate(img);
    const DieMeasurement mp = pix.locate(img);
    ASSERT_EQ(ms.status, DieStatus::kFound) << "x = " << x_um << " um";
    ASSERT_EQ(mp.status, DieStatus::kFound) << "x = " << x_um << " um";
    EXPECT_NEAR(ms.x_m, x_um * 1e-6, 0.1e-6) << "x = " << x_um << " um";
    EXPECT_NEAR(ms.x_m, x_um * 1e-6, 0.02e-6) << "x = " << x_um << " um (quiet)";
    EXPECT_NEAR(mp.x_m, x_um * 1e-6, 3.5e-6) << "x = " << x_um << " um";
    EXPECT_NEAR(ms.width_m, kDie, 2e-6);
    EXPECT_NEAR(mp.width_m, kDie, 3.5e-6);
    EXPECT_GT(ms.confidence, 0.8);
    EXPECT_LT(ms.residual_px, 0.05);
  }
}

TEST(DieLocalizer, SubPixelOnFairCameraSweep) {
  // GIVEN the fair camera (read noise 4 grey + shot noise) and 150 frames at
  // positions swept over +-30 um, alone and with its neighbours
  // THEN every frame is found, each sub-pixel error is below 0.2 um (the
  // noise is ~0.045 um RMS), their mean below 0.02 um and RMS below 0.1 um.
  const Synth s = fair_camera();
  DieLocalizer loc(params(true));
  for (bool row : {false, true}) {
    double sum = 0.0, sum2 = 0.0;
    const int n = 150;
    for (int i = 0; i < n; ++i) {
      const double x = (-30.0 + 60.0 * (i + 0.37) / n) * 1e-6;
      std::vector<Die> dies = {at(x)};
      if (row) {
        dies.push_back(at(x - kPitch));
        dies.push_back(at(x + kPitch));
      }
      const DieMeasurement m = loc.locate(render(s, dies, 100 + i));
      ASSERT_EQ(m.status, DieStatus::kFound) << i << " " << to_string(m.status);
      const double e = m.x_m - x;
      EXPECT_LT(std::abs(e), 0.2e-6) << "x = " << x;
      EXPECT_NEAR(m.width_m, kDie, 1e-6);
      sum += e;
      sum2 += e * e;
    }
    EXPECT_LT(std::abs(sum / n), 0.02e-6) << "row " << row;
    EXPECT_LT(std::sqrt(sum2 / n), 0.1e-6) << "row " << row;
  }
}

TEST(DieLocalizer, EdgeMissedByHoughIsRecoveredFromTheProfile) {
  // GIVEN a fair-camera frame (found by search) whose left edge sits at a
  // pixel boundary (u = 95.003): its Canny pixels alternate between two
  // columns with the noise, the probabilistic Hough transform clears them in
  // walks that yield no line, and only the right edge comes out as a segment
  const double x = (-30.0 + 60.0 * 48.37 / 200.0) * 1e-6;
  DieLocalizer loc(params(true));
  const DieMeasurement m = loc.locate(render(fair_camera(), {at(x)}, 148));
  // THEN the left edge is found in the mean profile over the right edge's
  // rows, with half the support (so a lower confidence), and refined as usual.
  ASSERT_EQ(m.status, DieStatus::kFound) << to_string(m.status);
  EXPECT_NEAR(m.x_m, x, 0.2e-6);
  EXPECT_NEAR(m.width_m, kDie, 1e-6);
  EXPECT_EQ(m.candidates, 1);
  EXPECT_LT(m.confidence, 0.75);
  EXPECT_GT(m.confidence, 0.3);
}

TEST(DieLocalizer, MotionBlurIsMeasuredAtMidExposure) {
  // GIVEN a die moving 2 um during the exposure (0.04 m/s over 50 us)
  // THEN the centre found is the mean position over the exposure.
  Synth s;
  DieLocalizer loc(params(true));
  for (double x_um : {0.0, 0.6, -7.3}) {
    const double x = x_um * 1e-6;
    const DieMeasurement m = loc.locate(render(s, {{x - 1e-6, x + 1e-6, 0.0}}));
    ASSERT_EQ(m.status, DieStatus::kFound);
    EXPECT_NEAR(m.x_m, x, 0.02e-6);
    EXPECT_NEAR(m.width_m, kDie, 0.05e-6);
  }
}

TEST(DieLocalizer, IlluminationGradientKeepsCentre) {
  // GIVEN a 10 % left-to-right brightness change across the ROI
  // THEN the linear die-level model keeps the centre within 0.02 um.
  Synth s;
  s.gradient = 0.10;
  DieLocalizer loc(params(true));
  for (double x_um : {0.0, 4.4, -21.0}) {
    const DieMeasurement m = loc.locate(render(s, {at(x_um * 1e-6)}));
    ASSERT_EQ(m.status, DieStatus::kFound);
    EXPECT_NEAR(m.x_m, x_um * 1e-6, 0.02e-6) << x_um;
  }
}

TEST(DieLocalizer, ImageViewAndRepeatedCallsGiveTheSameResult) {
  // GIVEN the same frame as a copy and as a non-continuous view into a larger
  // image, located twice each (the scratch buffers are reused)
  const Synth s = fair_camera();
  const cv::Mat img = render(s, {at(3.3e-6)}, 7);
  cv::Mat big(300, 320, CV_8UC1, cv::Scalar(0));
  img.copyTo(big(cv::Rect(30, 20, 256, 256)));
  const cv::Mat view = big(cv::Rect(30, 20, 256, 256));
  ASSERT_FALSE(view.isContinuous());
  DieLocalizer loc(params(true));
  const DieMeasurement a = loc.locate(img);
  const DieMeasurement b = loc.locate(view);
  const DieMeasurement c = loc.locate(img);
  ASSERT_EQ(a.status, DieStatus::kFound);
  EXPECT_EQ(a.x_m, b.x_m);
  EXPECT_EQ(a.x_m, c.x_m);
  EXPECT_EQ(a.width_m, c.width_m);
  EXPECT_EQ(a.residual_px, c.residual_px);
}

// ---------------------------------------------------------------------------
// Statuses.

TEST(DieLocalizer, FlatImageIsNoDie) {
  DieLocalizer loc(params(true));
  for (int grey : {0, 50, 255}) {
    const DieMeasurement m = loc.locate(cv::Mat(256, 256, CV_8UC1, cv::Scalar(grey)));
    EXPECT_EQ(m.status, DieStatus::kNoDie) << grey;
    EXPECT_EQ(m.candidates, 0);
  }
  // Noise alone on a flat background: still no die.
  Synth s = fair_camera();
  EXPECT_EQ(loc.locate(render(s, {}, 3)).status, DieStatus::kNoDie);
}

TEST(DieLocalizer, WrongSizeOrDieIsNoDie) {
  // A 100 um square (half the expected width) is not a die.
  DieLocalizer loc(params(true));
  cv::Mat img(256, 256, CV_8UC1, cv::Scalar(50));
  cv::rectangle(img, cv::Rect(114, 114, 29, 29), cv::Scalar(200), cv::FILLED);
  EXPECT_EQ(loc.locate(img).status, DieStatus::kNoDie);
}

TEST(DieLocalizer, DieCutByTheLeftOrRightBorderIsPartial) {
  // GIVEN only a die cut by the border: its centre at -430 um puts its right
  // edge at -330 um (inside, the ROI half width is 448 um) and its left edge
  // outside; likewise on the right.
  const Synth s = fair_camera();
  DieLocalizer loc(params(true));
  for (double x : {-430e-6, -400e-6, 430e-6, 400e-6, 480e-6}) {
    const DieMeasurement m = loc.locate(render(s, {at(x)}, 11));
    EXPECT_EQ(m.status, DieStatus::kPartialDie) << "x = " << x << " " << to_string(m.status);
  }
  // A die that just fits, 3.5 um clear of the border on each side of its
  // blur, is complete.
  const double x_fit = 448e-6 - 100e-6 - 6 * kPixel;
  EXPECT_EQ(loc.locate(render(s, {at(x_fit)}, 12)).status, DieStatus::kFound);
  EXPECT_EQ(loc.locate(render(s, {at(-x_fit)}, 13)).status, DieStatus::kFound);
}

TEST(DieLocalizer, WholeDieBesideACutOneIsFound) {
  // GIVEN a complete die at -240 um and a die cut by the right border at
  // +420 um (its left edge at 320 um, the ROI ends at 448 um).  Dies have one
  // size, so a complete die is always nearer the centre than a cut one: the
  // cut die matters only when it is the only one.
  const Synth s = fair_camera();
  DieLocalizer loc(params(true));
  const DieMeasurement m = loc.locate(render(s, {at(-240e-6), at(420e-6)}, 21));
  ASSERT_EQ(m.status, DieStatus::kFound) << to_string(m.status);
  EXPECT_NEAR(m.x_m, -240e-6, 0.25e-6);
  EXPECT_EQ(m.candidates, 1);
}

TEST(DieLocalizer, TwoDiesEquallyFarFromTheCentreAreSeveralCandidates) {
  // GIVEN the camera centred on the 20 um street between two dies (+-110 um)
  const Synth s = fair_camera();
  DieLocalizer loc(params(true));
  for (double shift : {0.0, 1e-6, -2e-6}) {
    const DieMeasurement m =
        loc.locate(render(s, {at(-110e-6 + shift), at(110e-6 + shift)}, 31));
    EXPECT_EQ(m.status, DieStatus::kSeveralCandidates) << shift << " " << to_string(m.status);
    EXPECT_EQ(m.candidates, 2);
  }
  // 10 um off the street the centres' distances differ by 20 um = 5.7 px >
  // ambiguity_px = 4: the nearer die is found.
  const DieMeasurement m = loc.locate(render(s, {at(-100e-6), at(120e-6)}, 32));
  EXPECT_EQ(m.status, DieStatus::kFound);
  EXPECT_NEAR(m.x_m, -100e-6, 0.2e-6);
}

TEST(DieLocalizer, DieBetweenItsNeighboursIsFound) {
  // GIVEN a die with both neighbours at +-220 um (63 px) in view, on the
  // quiet and on the fair camera
  DieLocalizer sub(params(true));
  DieLocalizer pix(params(false));
  for (double x_um : {0.0, 0.4, -3.1, 17.7, -25.0}) {
    const double x = x_um * 1e-6;
    const std::vector<Die> row = {at(x - kPitch), at(x), at(x + kPitch)};
    const DieMeasurement m = sub.locate(render(Synth(), row));
    ASSERT_EQ(m.status, DieStatus::kFound) << x_um;
    EXPECT_EQ(m.candidates, 3);
    // THEN the centre one, within 0.03 um on the quiet camera (the street is
    // only 5.7 px: see the file comment of die_localizer.cpp) ...
    EXPECT_NEAR(m.x_m, x, 0.03e-6) << x_um;
    EXPECT_NEAR(m.width_m, kDie, 1e-6);
    EXPECT_NEAR(pix.locate(render(Synth(), row)).x_m, x, 3.5e-6);
    // ... and within 0.25 um on the fair camera.
    const DieMeasurement mn = sub.locate(render(fair_camera(), row, 40));
    ASSERT_EQ(mn.status, DieStatus::kFound) << x_um;
    EXPECT_NEAR(mn.x_m, x, 0.25e-6) << x_um;
  }
}

TEST(DieLocalizer, UnequalStreetsAndWaferGrid) {
  // GIVEN neighbours with unequal streets (offsets of +-5 um) and a full 3x3
  // grid (dies above and below share the edge columns)
  DieLocalizer loc(params(true));
  const double x = 2.2e-6;
  DieMeasurement m =
      loc.locate(render(Synth(), {at(x - kPitch - 5e-6), at(x), at(x + kPitch - 3e-6)}));
  ASSERT_EQ(m.status, DieStatus::kFound);
  EXPECT_NEAR(m.x_m, x, 0.05e-6);
  std::vector<Die> grid;
  for (int i = -1; i <= 1; ++i) {
    for (int j = -1; j <= 1; ++j) grid.push_back(at(x + i * kPitch, 1e-6 + j * kPitch));
  }
  m = loc.locate(render(fair_camera(), grid, 5));
  ASSERT_EQ(m.status, DieStatus::kFound) << to_string(m.status);
  EXPECT_NEAR(m.x_m, x, 0.25e-6);
  EXPECT_NEAR(m.width_m, kDie, 1e-6);
}

TEST(DieLocalizer, BadImages) {
  DieLocalizer loc(params(true));
  EXPECT_EQ(loc.locate(cv::Mat()).status, DieStatus::kBadImage);
  EXPECT_EQ(loc.locate(cv::Mat(15, 15, CV_8UC1, cv::Scalar(0))).status, DieStatus::kBadImage);
  EXPECT_EQ(loc.locate(cv::Mat(16, 15, CV_8UC1, cv::Scalar(0))).status, DieStatus::kBadImage);
  EXPECT_EQ(loc.locate(cv::Mat(3, 4000, CV_8UC1, cv::Scalar(0))).status, DieStatus::kBadImage);
  EXPECT_EQ(loc.locate(cv::Mat(256, 256, CV_8UC3, cv::Scalar(0))).status, DieStatus::kBadImage);
  EXPECT_EQ(loc.locate(cv::Mat(256, 256, CV_16U, cv::Scalar(0))).status, DieStatus::kBadImage);
  EXPECT_EQ(loc.locate(cv::Mat(256, 256, CV_32F, cv::Scalar(0))).status, DieStatus::kBadImage);
  const int sz[3] = {20, 20, 20};
  EXPECT_EQ(loc.locate(cv::Mat(3, sz, CV_8UC1, cv::Scalar(0))).status, DieStatus::kBadImage);
  // 16 x 16 is the smallest accepted image.
  EXPECT_EQ(loc.locate(cv::Mat(16, 16, CV_8UC1, cv::Scalar(0))).status, DieStatus::kNoDie);
}

// ---------------------------------------------------------------------------
// Parameters.

TEST(DieLocalizer, ValidateNamesTheField) {
  struct Case {
    const char* field;
    void (*set)(LocalizerParams&);
  };
  const Case cases[] = {
      {"localizer.pixel_m", [](LocalizerParams& p) { p.pixel_m = 0.0; }},
      {"localizer.pixel_m", [](LocalizerParams& p) { p.pixel_m = std::nan(""); }},
      {"localizer.die_size_m", [](LocalizerParams& p) { p.die_size_m = -1e-6; }},
      {"localizer.die_size_m", [](LocalizerParams& p) { p.die_size_m = 10e-6; }},  // < 4 px
      {"localizer.size_tolerance", [](LocalizerParams& p) { p.size_tolerance = 0.0; }},
      {"localizer.size_tolerance", [](LocalizerParams& p) { p.size_tolerance = 1.0; }},
      {"localizer.canny_low", [](LocalizerParams& p) { p.canny_low = -1.0; }},
      {"localizer.canny_high", [](LocalizerParams& p) { p.canny_high = 0.0; }},
      {"localizer.canny_high", [](LocalizerParams& p) { p.canny_high = 20.0; }},  // < low
      {"localizer.hough_threshold", [](LocalizerParams& p) { p.hough_threshold = 0; }},
      {"localizer.hough_min_length_px", [](LocalizerParams& p) { p.hough_min_length_px = -1; }},
      {"localizer.hough_max_gap_px", [](LocalizerParams& p) { p.hough_max_gap_px = INFINITY; }},
      {"localizer.vertical_tolerance_deg",
       [](LocalizerParams& p) { p.vertical_tolerance_deg = 60.0; }},
      {"localizer.ambiguity_px", [](LocalizerParams& p) { p.ambiguity_px = -0.5; }},
  };
  EXPECT_NO_THROW(LocalizerParams().validate());
  for (const Case& c : cases) {
    LocalizerParams p;
    c.set(p);
    try {
      DieLocalizer loc(p);
      ADD_FAILURE() << c.field << ": no ConfigError";
    } catch (const ConfigError& e) {
      EXPECT_EQ(std::string(e.what()).rfind(std::string(c.field) + " = ", 0), 0u)
          << c.field << " vs " << e.what();
    }
  }
  LocalizerParams p;
  p.canny_low = -2.0;
  try {
    p.validate("vision.loc");
    ADD_FAILURE();
  } catch (const ConfigError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("vision.loc.canny_low = -2: ", 0), 0u) << e.what();
  }
}

TEST(DieLocalizer, StatusNames) {
  EXPECT_STREQ(to_string(DieStatus::kFound), "found");
  EXPECT_STREQ(to_string(DieStatus::kNoDie), "no_die");
  EXPECT_STREQ(to_string(DieStatus::kPartialDie), "partial_die");
  EXPECT_STREQ(to_string(DieStatus::kSeveralCandidates), "several_candidates");
  EXPECT_STREQ(to_string(DieStatus::kBadImage), "bad_image");
}

// ---------------------------------------------------------------------------
// Seeded fuzz: arbitrary images never throw and always give a status.

TEST(DieLocalizer, FuzzArbitraryImagesNeverThrow) {
  Rng rng(20240611);
  auto uni = [&rng](int lo, int hi) {  // integer in [lo, hi]
    return lo + static_cast<int>(rng.uniform() * (hi - lo + 1));
  };
  DieLocalizer sub(params(true));
  DieLocalizer pix(params(false));
  int found = 0;
  int statuses[5] = {0, 0, 0, 0, 0};
  for (int i = 0; i < 2000; ++i) {
    int rows, cols;
    const int size_kind = uni(0, 9);
    if (size_kind == 0) {
      const int fixed[5][2] = {{0, 0}, {1, 1}, {15, 15}, {3, 4000}, {16, 16}};
      const int k = uni(0, 4);
      rows = fixed[k][0];
      cols = fixed[k][1];
    } else {
      rows = uni(1, 300);
      cols = uni(1, 300);
    }
    int type = CV_8UC1;
    const int type_kind = uni(0, 9);
    if (type_kind == 0) type = CV_8UC3;
    if (type_kind == 1) type = CV_16U;
    if (type_kind == 2) type = CV_32F;
    cv::Mat img(rows, cols, type, cv::Scalar::all(0));
    const double top = type == CV_16U ? 65535.0 : (type == CV_32F ? 1.0 : 255.0);
    const int content = uni(0, 5);
    if (content == 1) {
      img.setTo(cv::Scalar::all(top));  // all white (255)
    } else if (content == 2 && !img.empty()) {
      cv::randu(img, cv::Scalar::all(0), cv::Scalar::all(top));  // uniform noise
    } else if (content >= 3 && !img.empty()) {
      // Random rectangles (half of them die-sized, 40-70 px) and lines on a
      // random level, then maybe noise and blur.
      img.setTo(cv::Scalar::all(top * rng.uniform()));
      const int n = uni(1, 8);
      for (int k = 0; k < n; ++k) {
        const cv::Point a(uni(-20, cols + 20), uni(-20, rows + 20));
        const cv::Point b = rng.uniform() < 0.5
                                ? a + cv::Point(uni(40, 70), uni(40, 70))
                                : cv::Point(uni(-20, cols + 20), uni(-20, rows + 20));
        const cv::Scalar g = cv::Scalar::all(top * rng.uniform());
        if (uni(0, 1) == 0) {
          cv::rectangle(img, a, b, g, cv::FILLED);
        } else {
          cv::line(img, a, b, g, uni(1, 6));
        }
      }
      if (uni(0, 1) == 0) {
        cv::Mat noise(img.size(), img.type());
        cv::randn(noise, cv::Scalar::all(0), cv::Scalar::all(top * 0.03));
        img += noise;
      }
      if (uni(0, 1) == 0) cv::GaussianBlur(img, img, cv::Size(0, 0), 1.0);
    }  // content 0: all black
    DieLocalizer& loc = (i % 2 == 0) ? sub : pix;
    DieMeasurement m;
    ASSERT_NO_THROW(m = loc.locate(img)) << "image " << i;
    ASSERT_TRUE(valid_status(m.status)) << "image " << i;
    ++statuses[static_cast<int>(m.status)];
    if (type != CV_8UC1 || rows < 16 || cols < 16) {
      EXPECT_EQ(m.status, DieStatus::kBadImage) << "image " << i;
    }
    if (m.status == DieStatus::kFound) {
      ++found;
      EXPECT_TRUE(std::isfinite(m.x_m)) << "image " << i;
      EXPECT_TRUE(std::isfinite(m.width_m)) << "image " << i;
      EXPECT_TRUE(std::isfinite(m.residual_px)) << "image " << i;
      EXPECT_GE(m.confidence, 0.0);
      EXPECT_LE(m.confidence, 1.0);
      EXPECT_LE(std::abs(m.x_m), 0.5 * cols * kPixel) << "image " << i;
    }
    EXPECT_GE(m.candidates, 0);
  }
  // The seeded generator reaches every status (2000 images: ~90 found, ~800
  // no die, ~260 partial, 5 several, ~830 bad).
  for (int k = 0; k < 5; ++k) EXPECT_GT(statuses[k], 0) << to_string(static_cast<DieStatus>(k));
  EXPECT_EQ(found, statuses[static_cast<int>(DieStatus::kFound)]);
}

}  // namespace
}  // namespace poi_motion

namespace poi_motion {
namespace {
// GIVEN a die between its neighbours with a street of g um (pitch 200 + g)
// on the fair camera with optics blur 1, 1.5 and 2 px, at 40 sub-pixel
// positions WHEN g shrinks THEN the localiser finds the centre die within
// 0.3 um in every frame down to the street it claims (kMinStreetPx, 14 um),
// which the scenario validation enforces.  Below it, it goes wrong (seen:
// 13 um, 5 of 40 frames off by up to 1.25 um; 3 um, the neighbour reported).
TEST(DieLocalizer, SeparatesNeighboursDownToItsMinimumStreet) {
  DieLocalizer loc(params(true));
  const double min_um = DieLocalizer::kMinStreetPx * kPixel * 1e6;
  int wrong_below = 0;
  for (double blur : {1.0, 1.5, 2.0}) {
    for (double g_um : {3.0, 13.0, min_um, min_um + 1.0, 18.0, 25.0}) {
      Synth cam = fair_camera();
      cam.blur_sigma_px = blur;
      const double pitch = kDie + g_um * 1e-6;
      int found = 0, wrong = 0, other = 0;
      double worst = 0.0;
      for (int i = 0; i < 40; ++i) {
        const double x = (-5.0 + 0.25 * i) * 1e-6;
        const DieMeasurement m = loc.locate(render(cam, {at(x - pitch), at(x), at(x + pitch)}, 7 + i));
        if (m.status == DieStatus::kFound) {
          const double e = std::fabs(m.x_m - x);
          worst = std::max(worst, e);
          (e < 0.3e-6 ? found : wrong) += 1;
        } else {
          ++other;
        }
      }
      std::printf("[ sweep ] blur %.1f px, street %5.1f um (%.1f px): found %d, off %d, not found %d, worst %.3f um\n",
                  blur, g_um, g_um * 1e-6 / kPixel, found, wrong, other, worst * 1e6);
      if (g_um >= min_um - 1e-9) {
        EXPECT_EQ(found, 40) << "blur " << blur << " street " << g_um;
      } else if (blur == 1.0) {
        wrong_below += wrong;
      }
    }
  }
  EXPECT_GT(wrong_below, 0) << "the claim is not tight: a narrower street would do";
}

TEST(DieLocalizer, ScenariosWithStreetsItCannotSeparateAreRefused) {
  // 200 um dies at 220 um: 20 um streets; offsets 0 and +7 leave 13 um (< 14).
  try {
    parse_scenario("dies: {offsets_um: [0, 7], pitch_um: 220}\n");
    FAIL();
  } catch (const ConfigError& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("dies.offsets_um[1] = 7"), std::string::npos) << w;
    EXPECT_NE(w.find("street of 13"), std::string::npos) << w;
    EXPECT_NE(w.find("4 px = 14 um"), std::string::npos) << w;
  }
  EXPECT_NO_THROW(parse_scenario("dies: {offsets_um: [0, 6], pitch_um: 220}\n"));
  // 195 um dies at 220 um (the case issue 12 reported): 25 um streets, accepted.
  EXPECT_NO_THROW(parse_scenario("dies: {offsets_um: [0, 5, 0]}\ncamera: {die_size_um: 195}\n"));
}
}  // namespace
}  // namespace poi_motion
