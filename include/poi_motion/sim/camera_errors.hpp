// The camera's error from its physical causes (issue 14): what moves a
// measured die position away from the true one on a real machine, outside
// the image.  The rendered frame's own noise (camera.hpp) gives 0.02-0.05 um,
// the seed's machine is specified at 3.5 um: the difference is these sources
// (../shared/research/vision-error-budget.md), most of them correlated in
// time, none white.
//
//   vibration   the camera's bridge against the table: one lightly damped
//               mode  c'' + 2 zeta w c' + w^2 c = w^2 (g u(t) + q(t)),  driven
//               by the reaction of the drive force u (g: static deflection per
//               newton) and by a floor excitation q (white per period, scaled
//               so that the mode's standard deviation at rest is floor_m);
//               exact zero-order-hold discretisation at the control period;
//   edge        chipping and kerf: each die's apparent centre is off by a fixed
//               amount (N(0, edge_die^2), drawn once per die), and a little
//               per frame as the ROI moves (N(0, edge_frame^2));
//   drift       thermal: camera against table, an offset drawn per run
//               (N(0, drift_offset^2)) plus a random walk;
//   calibration the residual of the field calibration, a function of where
//               the die is in the field of view (x from the optical axis):
//               scale x + a sin(2 pi x / period + phase), a = sqrt(2) sigma
//               (its RMS over the field is sigma), the phase drawn per machine;
//   exposure    the frame is stamped at the trigger while the motion-blurred
//               centroid is at mid-exposure (stamp_offset_s = exposure / 2:
//               an error of (v + c') * exposure / 2: the table's and the
//               camera's own motion), and the trigger itself jitters against
//               its stamp (N(0, trigger_jitter^2) seconds, times v + c').
// All zero: the ideal camera (no draw changes any other random stream: the
// errors draw from their own).  Real-time safe after construction.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "poi_motion/statistics.hpp"

namespace poi_motion {

struct CameraErrorParams {
  double vibration_hz = 120.0;             //!< the camera mode's natural frequency [Hz], (0, 1e4]
  double vibration_damping = 0.03;         //!< its damping ratio, (0, 1)
  double vibration_m_per_n = 0.0;          //!< static deflection of the camera per newton of drive force [m/N], >= 0
  double vibration_floor_m = 0.0;          //!< the mode's standard deviation at rest (floor excitation) [m], >= 0
  double edge_die_sigma_m = 0.0;           //!< per die, fixed: apparent centre shift [m], >= 0
  double edge_frame_sigma_m = 0.0;         //!< per frame [m], >= 0
  double drift_offset_sigma_m = 0.0;       //!< thermal offset, drawn per run [m], >= 0
  double drift_random_walk_m_per_sqrt_s = 0.0;  //!< thermal random walk [m/sqrt(s)], >= 0
  double calibration_scale = 0.0;          //!< relative scale residual [-], |.| <= 0.01
  double calibration_sigma_m = 0.0;        //!< RMS of the periodic residual over the field [m], >= 0
  double calibration_period_m = 300e-6;    //!< its period in the field [m], > 0
  double stamp_offset_s = 0.0;             //!< mid-exposure minus the stamp [s] (exposure / 2: stamped at the trigger)
  double trigger_jitter_s = 0.0;           //!< the capture instant against its stamp, 1 sigma [s], >= 0
  //! A reference mark (fiducial) on the table beside each die, in the camera's
  //! view: the camera measures it in the same frame, and the die's position is
  //! reported relative to it, so the camera's own motion, its drift, the
  //! exposure's motion and the jitter cancel; the edge errors and the
  //! calibration's difference between the two field positions do not.  The
  //! synthetic machine only (the full machine does not render one: refused).
  bool fiducial = false;
  double fiducial_offset_m = 110e-6;       //!< its place from the die's nominal centre (field position too) [m]
  double fiducial_sigma_m = 0.3e-6;        //!< its own per-frame localisation noise [m], >= 0

  //! The faithful profile: about 3.5 um (1 sigma) over Scenario 1 (README,
  //! "A faithful camera"): vibration 120 Hz / 5 %, 45 nm/N, floor 0.3 um;
  //! edges 2.0 um per die, 0.3 um per frame; drift 1.8 um offset, 0.5 um/sqrt(s);
  //! calibration 0.8 um over a 300 um period, scale 2e-4; stamped at the
  //! trigger of an `exposure_s` exposure, jitter 10 us.
  static CameraErrorParams faithful(double exposure_s);
  //! True when every source is off (the ideal camera; a fiducial is not a source).
  bool ideal() const;
  //! Throws ConfigError naming the field (prefixed), the value and the range.
  void validate(const std::string& prefix = "camera_errors") const;
};

class CameraErrors {
 public:
  //! Not real-time safe: draws the per-die edges and the per-run and
  //! per-machine values from `seed`'s own stream.  Throws ConfigError.
  CameraErrors(const CameraErrorParams& params, double h_s, std::size_t dies, std::uint64_t seed);

  //! Real-time safe.  One control period with the drive force u [N] held.
  void step(double force_n);

  //! Real-time safe.  A frame is captured now of a scene moving at
  //! `velocity_m_per_s`: draws its per-frame terms (edge, trigger jitter).
  void begin_frame(double velocity_m_per_s);
  //! Real-time safe.  The error in that frame [m], added to the true position
  //! of die `die` (0-based), which sits `x_field_m` from the optical axis.
  double die_error_m(int die, double x_field_m) const;
  //! Real-time safe.  The error in that frame of the fiducial measurement [m],
  //! the mark sitting `x_field_m` from the optical axis (0 without a fiducial).
  double fiducial_error_m(double x_field_m) const;
  //! begin_frame then die_error_m.
  double frame_error_m(int die, double x_field_m, double velocity_m_per_s) {
    begin_frame(velocity_m_per_s);
    return die_error_m(die, x_field_m);
  }

  // The sources, one by one (the tests measure each).
  double vibration_m() const { return c_(0); }  //!< the camera's displacement now
  double drift_m() const { return drift_m_; }
  double edge_m(int die) const;                  //!< the die's fixed edge error
  double calibration_m(double x_field_m) const;
  const CameraErrorParams& params() const { return p_; }
  bool ideal() const { return ideal_; }
  //! This frame's per-frame edge term and its exposure and jitter term [m].
  double frame_edge_m() const { return frame_edge_m_; }
  double frame_motion_m() const { return frame_motion_m_; }
  //! The floor's input per period [m of static deflection, 1 sigma].
  double floor_input_sigma_m() const { return floor_input_sigma_m_; }

 private:
  CameraErrorParams p_;
  bool ideal_ = true;
  double h_s_ = 0.0;
  Eigen::Matrix2d F_ = Eigen::Matrix2d::Identity();
  Eigen::Vector2d G_ = Eigen::Vector2d::Zero();  //!< per unit of the mode's input (metres of static deflection)
  Eigen::Vector2d c_ = Eigen::Vector2d::Zero();  //!< displacement [m], velocity [m/s]
  double floor_input_sigma_m_ = 0.0;             //!< the per-period floor input giving vibration_floor_m at rest
  double drift_m_ = 0.0;
  double calibration_phase_ = 0.0;
  double frame_edge_m_ = 0.0;    //!< this frame's per-frame edge term (the die's)
  double frame_motion_m_ = 0.0;  //!< this frame's exposure and jitter terms (the scene's, common)
  double frame_fiducial_m_ = 0.0;  //!< this frame's fiducial noise
  std::vector<double> edge_;
  Rng rng_;
};

}  // namespace poi_motion
