// Camera renderer: the region of interest (ROI) as an 8-bit mono image at
// pixel_m per pixel, drawn from the true die positions with area-exact
// sub-pixel edges, optics blur (Gaussian), motion blur over the exposure
// while the table moves, uneven illumination, shot and read noise.
//
// Frame: the ROI centre is (0, 0); +x is to the right (column index grows),
// +y downwards (row index grows); pixel column c covers
// x in [(c - width/2) p, (c + 1 - width/2) p), row r likewise in y.
//
// The blur is evaluated in closed form (pixel-and-exposure integrals of the
// Gaussian-blurred moving square, separable in x and y), so the light of a
// die and its centroid are exact at any sub-pixel position; a discrete
// kernel would bias a sub-pixel localiser by up to ~2 grey at an edge.
//
// The defaults are a fair camera (issue 3): 8 bit, die-to-background contrast
// 150 grey levels, optics blur sigma 1 px, read noise 4 grey levels plus shot
// noise, 50 us exposure.
#pragma once

#include <array>
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "poi_motion/statistics.hpp"

namespace poi_motion {

struct CameraParams {
  int width_px = 256;                   //!< ROI width [px], in [16, 4096]
  int height_px = 256;                  //!< ROI height [px], in [16, 4096]
  double pixel_m = 3.5e-6;              //!< object-side pixel size [m], > 0
  double die_size_m = 200e-6;           //!< square die edge [m], > 0
  double background_grey = 50.0;        //!< wafer between dies [grey], in [0, 255]
  double die_grey = 200.0;              //!< die surface [grey], in [0, 255]
  double optics_blur_sigma_px = 1.0;    //!< Gaussian PSF sigma [px], >= 0
  double exposure_s = 50e-6;            //!< exposure time [s], >= 0
  double illumination_falloff = 0.10;   //!< relative brightness lost at the ROI corners (radial, quadratic), in [0, 0.9]
  double illumination_gradient = 0.05;  //!< relative left-to-right brightness change, in [-0.5, 0.5]
  double read_noise_grey = 4.0;         //!< read noise sigma [grey], >= 0
  double electrons_per_grey = 4.0;      //!< conversion gain for shot noise (var = signal / gain) [e-/grey], >= 0; 0 = no shot noise

  void validate(const std::string& prefix = "camera") const;
};

//! One die in the scene, in the ROI frame [m]: its centre at the start and at
//! the end of the exposure (linear motion in between).
struct SceneDie {
  double x_start_m = 0.0;
  double x_end_m = 0.0;
  double y_m = 0.0;
};

class CameraRenderer {
 public:
  //! Not real-time safe.  Throws ConfigError.
  explicit CameraRenderer(const CameraParams& params);

  //! Renders one frame into `out` (CV_8UC1, height x width); `out` is
  //! reallocated only when its size or type differs, and the renderer keeps
  //! its scratch buffers, so repeated calls allocate nothing.  Never throws;
  //! dies with non-finite positions are ignored.  A noisy frame takes four
  //! draws from `rng` (seeding a fast per-frame generator), so a seed gives
  //! the same frame bit for bit; the exposure time enters through the
  //! caller's x_start/x_end.
  void render(const std::vector<SceneDie>& dies, Rng& rng, cv::Mat& out);

  //! The four draws a noisy frame takes from an Rng (zeros, and `rng` not
  //! touched, for a noise-free camera): drawn where the frame is captured,
  //! the frame can be rendered later on another thread, bit for bit the
  //! same as render(dies, rng, out) at the capture.
  using FrameSeed = std::array<std::uint64_t, 4>;
  FrameSeed draw_frame_seed(Rng& rng) const;
  void render(const std::vector<SceneDie>& dies, const FrameSeed& seed, cv::Mat& out);

  const CameraParams& params() const { return p_; }

 private:
  CameraParams p_;
  cv::Mat coverage_;  //!< CV_64F 1 x width scratch row
  cv::Mat blurred_;   //!< CV_64F 1 x width scratch row
  cv::Mat gain_;      //!< CV_64F illumination map
  std::vector<double> col_cov_, row_cov_;
};

}  // namespace poi_motion
