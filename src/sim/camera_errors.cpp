#include "poi_motion/sim/camera_errors.hpp"

#include <cmath>

#include "poi_motion/model.hpp"
#include "poi_motion/validation.hpp"

namespace poi_motion {

CameraErrorParams CameraErrorParams::faithful(double exposure_s) {
  CameraErrorParams p;
  p.vibration_hz = 120.0;
  p.vibration_damping = 0.05;
  p.vibration_m_per_n = 45e-9;  // 45 nm/N: about 2.5 um during Scenario 1's moves (test_camera_errors)
  p.vibration_floor_m = 0.3e-6;
  p.edge_die_sigma_m = 2.0e-6;    // chipping and kerf, with the per-die defocus of a warped wafer
  p.edge_frame_sigma_m = 0.3e-6;  // illumination, pixel phase and the edges' look as the ROI moves
  p.drift_offset_sigma_m = 1.8e-6;
  p.drift_random_walk_m_per_sqrt_s = 0.5e-6;
  p.calibration_scale = 2e-4;
  p.calibration_sigma_m = 0.8e-6;
  p.calibration_period_m = 300e-6;
  p.stamp_offset_s = 0.5 * exposure_s;
  p.trigger_jitter_s = 10e-6;
  return p;
}

bool CameraErrorParams::ideal() const {
  return vibration_m_per_n == 0.0 && vibration_floor_m == 0.0 && edge_die_sigma_m == 0.0 &&
         edge_frame_sigma_m == 0.0 && drift_offset_sigma_m == 0.0 && drift_random_walk_m_per_sqrt_s == 0.0 &&
         calibration_scale == 0.0 && calibration_sigma_m == 0.0 && stamp_offset_s == 0.0 && trigger_jitter_s == 0.0;
}

void CameraErrorParams::validate(const std::string& prefix) const {
  const std::string p = prefix + ".";
  require(std::isfinite(vibration_hz) && vibration_hz > 0.0 && vibration_hz <= 1e4, p + "vibration_hz", vibration_hz,
          "must lie in (0, 1e4] Hz");
  require(std::isfinite(vibration_damping) && vibration_damping > 0.0 && vibration_damping < 1.0,
          p + "vibration_damping", vibration_damping, "must lie in (0, 1)");
  require_in_range(p + "vibration_m_per_n", vibration_m_per_n, 0.0, 1e-3);
  require_in_range(p + "vibration_floor_m", vibration_floor_m, 0.0, 1e-3);
  require_in_range(p + "edge_die_sigma_m", edge_die_sigma_m, 0.0, 1e-3);
  require_in_range(p + "edge_frame_sigma_m", edge_frame_sigma_m, 0.0, 1e-3);
  require_in_range(p + "drift_offset_sigma_m", drift_offset_sigma_m, 0.0, 1e-3);
  require_in_range(p + "drift_random_walk_m_per_sqrt_s", drift_random_walk_m_per_sqrt_s, 0.0, 1e-3);
  require_in_range(p + "calibration_scale", calibration_scale, -0.01, 0.01);
  require_in_range(p + "calibration_sigma_m", calibration_sigma_m, 0.0, 1e-3);
  require(std::isfinite(calibration_period_m) && calibration_period_m > 0.0 && calibration_period_m <= 1.0,
          p + "calibration_period_m", calibration_period_m, "must lie in (0, 1] m");
  require_in_range(p + "stamp_offset_s", stamp_offset_s, -1e-2, 1e-2);
  require_in_range(p + "trigger_jitter_s", trigger_jitter_s, 0.0, 1e-2);
  require_in_range(p + "fiducial_offset_m", fiducial_offset_m, -1e-2, 1e-2);
  require_in_range(p + "fiducial_sigma_m", fiducial_sigma_m, 0.0, 1e-3);
}

CameraErrors::CameraErrors(const CameraErrorParams& params, double h_s, std::size_t dies, std::uint64_t seed)
    : p_(params), ideal_(params.ideal() && !params.fiducial), h_s_(h_s), rng_(derive_seed(seed, 6)) {
  p_.validate();
  require_positive("h_s", h_s);
  // The mode, exactly discretised: x = (c, c'), input in metres of static
  // deflection (g u + q), held over the period.
  const DiscreteMode mode = discretize_mode(p_.vibration_hz, p_.vibration_damping, h_s);
  F_ = mode.F;
  G_ = mode.G;
  // The floor: white per period, scaled so that the stationary standard
  // deviation of c is vibration_floor_m (the discrete Lyapunov equation
  // P = F P F' + G G', by doubling).
  if (p_.vibration_floor_m > 0.0) {
    const Eigen::Matrix2d P = mode_stationary_covariance(F_, G_);
    floor_input_sigma_m_ = p_.vibration_floor_m / std::sqrt(P(0, 0));
    // Start in the stationary state, not at rest.
    const Eigen::LLT<Eigen::Matrix2d> llt(P * floor_input_sigma_m_ * floor_input_sigma_m_);
    const Eigen::Vector2d n(rng_.normal(), rng_.normal());
    c_ = llt.matrixL() * n;
  }
  edge_.assign(dies, 0.0);
  for (double& e : edge_) e = p_.edge_die_sigma_m > 0.0 ? p_.edge_die_sigma_m * rng_.normal() : 0.0;
  drift_m_ = p_.drift_offset_sigma_m > 0.0 ? p_.drift_offset_sigma_m * rng_.normal() : 0.0;
  calibration_phase_ = 2.0 * M_PI * rng_.uniform();
}

void CameraErrors::step(double force_n) {
  if (ideal_) return;
  if (!std::isfinite(force_n)) force_n = 0.0;
  const double q = floor_input_sigma_m_ > 0.0 ? floor_input_sigma_m_ * rng_.normal() : 0.0;
  c_ = F_ * c_ + G_ * (p_.vibration_m_per_n * force_n + q);
  if (p_.drift_random_walk_m_per_sqrt_s > 0.0) {
    drift_m_ += p_.drift_random_walk_m_per_sqrt_s * std::sqrt(h_s_) * rng_.normal();
  }
}

double CameraErrors::edge_m(int die) const {
  return die >= 0 && static_cast<std::size_t>(die) < edge_.size() ? edge_[static_cast<std::size_t>(die)] : 0.0;
}

double CameraErrors::calibration_m(double x_field_m) const {
  if (p_.calibration_scale == 0.0 && p_.calibration_sigma_m == 0.0) return 0.0;
  return p_.calibration_scale * x_field_m +
         std::sqrt(2.0) * p_.calibration_sigma_m *
             std::sin(2.0 * M_PI * x_field_m / p_.calibration_period_m + calibration_phase_);
}

void CameraErrors::begin_frame(double velocity_m_per_s) {
  if (ideal_) return;
  const double frame = p_.edge_frame_sigma_m > 0.0 ? p_.edge_frame_sigma_m * rng_.normal() : 0.0;
  const double jitter = p_.trigger_jitter_s > 0.0 ? p_.trigger_jitter_s * rng_.normal() : 0.0;
  const double v = std::isfinite(velocity_m_per_s) ? velocity_m_per_s : 0.0;
  // The scene at mid-exposure: the table's motion and the camera's own over
  // the offset (and the trigger's jitter) from the stamp.
  frame_edge_m_ = frame;
  frame_motion_m_ = (v + c_(1)) * (p_.stamp_offset_s + jitter);
  // (Drawn last, and only with a fiducial: the other draws stay as they were.)
  frame_fiducial_m_ = p_.fiducial && p_.fiducial_sigma_m > 0.0 ? p_.fiducial_sigma_m * rng_.normal() : 0.0;
}

double CameraErrors::die_error_m(int die, double x_field_m) const {
  if (ideal_) return 0.0;
  return c_(0) + drift_m_ + edge_m(die) + calibration_m(x_field_m) + frame_edge_m_ + frame_motion_m_;
}

double CameraErrors::fiducial_error_m(double x_field_m) const {
  if (ideal_ || !p_.fiducial) return 0.0;
  return c_(0) + drift_m_ + calibration_m(x_field_m) + frame_motion_m_ + frame_fiducial_m_;
}

}  // namespace poi_motion
