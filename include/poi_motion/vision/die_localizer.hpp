// Die localiser: the seed's pipeline (grey image -> Canny edges -> Hough line
// segments -> the vertical edges of the die nearest the ROI centre -> its
// centre x) plus a sub-pixel mode that refines each edge from the intensity
// profile across it.  Any image (wrong size, empty, all black, saturated,
// noise) gives a status, never an exception or a crash.
//
// Frame: as the camera's (camera.hpp): x in metres from the ROI centre, +x
// to the right; pixel column c covers x in [(c - width/2) p, (c + 1 - width/2) p).
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace poi_motion {

enum class DieStatus : std::uint8_t {
  kFound,              //!< one die with both vertical edges, nearest the centre
  kNoDie,              //!< no die-like pair of edges
  kPartialDie,         //!< the nearest die is cut by the ROI border
  kSeveralCandidates,  //!< two dies about equally near the centre: ambiguous
  kBadImage,           //!< empty, wrong type or too small
};
const char* to_string(DieStatus s);

struct LocalizerParams {
  double pixel_m = 3.5e-6;          //!< [m/px], > 0
  double die_size_m = 200e-6;       //!< expected die width [m], > 0
  double size_tolerance = 0.15;     //!< accepted relative width error, in (0, 1)
  bool subpixel = true;             //!< refine edges from the intensity profile
  // 80/200 keeps the die's shot noise (~8 grey) out of the edge map: 30/90
  // measure as well but turn half the die into edge pixels (1 ms per frame).
  double canny_low = 80.0;          //!< Canny hysteresis thresholds [grey gradient]
  double canny_high = 200.0;
  int hough_threshold = 20;         //!< HoughLinesP accumulator threshold [votes]
  double hough_min_length_px = 20;  //!< shortest accepted segment [px]
  double hough_max_gap_px = 5;      //!< largest gap inside a segment [px]
  double vertical_tolerance_deg = 10.0;  //!< a segment within this of vertical is an edge
  double ambiguity_px = 4.0;        //!< two candidates whose centre distances differ less are ambiguous

  void validate(const std::string& prefix = "localizer") const;
};

struct DieMeasurement {
  DieStatus status = DieStatus::kNoDie;
  double x_m = 0.0;           //!< die centre x in the ROI frame [m]; for kPartialDie / kSeveralCandidates the nearest candidate's pixel-level centre (diagnostics only)
  double width_m = 0.0;       //!< measured die width [m]
  double confidence = 0.0;    //!< in [0, 1]: edge support and width agreement
  double residual_px = 0.0;   //!< RMS scatter of the edge points about the fitted edges [px]
  int candidates = 0;         //!< dies (edge pairs) found in the ROI
};

class DieLocalizer {
 public:
  //! The narrowest street (gap between neighbouring dies) it separates [px]:
  //! every die found within 0.3 um at 4 px and more, for optics blur 1 to
  //! 2 px on the fair camera; at 3.7 px and less, 1 in 8 frames put the
  //! centre off by up to 1.5 um, at 0.9 px it reports the neighbour
  //! (test_die_localizer StreetSweep).  Scenarios with narrower streets are
  //! refused.
  static constexpr double kMinStreetPx = 4.0;
  //! Not real-time safe.  Throws ConfigError on bad parameters.
  explicit DieLocalizer(const LocalizerParams& params);

  //! Never throws.  `image` must be CV_8UC1; anything else is kBadImage.
  DieMeasurement locate(const cv::Mat& image) noexcept;

  const LocalizerParams& params() const { return p_; }

 private:
  LocalizerParams p_;
  cv::Mat edges_;                 //!< scratch, reused between calls
  std::vector<cv::Vec4i> lines_;  //!< scratch
};

}  // namespace poi_motion
