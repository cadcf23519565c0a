// The simulated machine of the first seed, one tick at a time: the true
// plant (exact ZOH model or the ODE table), the die layout with its offsets,
// slips, drift and vibration, the encoder, and the camera (a synthetic
// N(0, sigma_vision^2) measurement, or a rendered frame of the ROI).  The
// single-process runner and the ROS table simulator both drive this class,
// so a ROS run draws the same random numbers in the same order as the runner.
//
// Per tick k, in this order: begin_tick(k) -> capture(...) (every tick; a
// frame only on the h_vision grid) -> encoder() -> apply_force(u).
// Not real-time safe to construct; the per-tick calls allocate nothing
// (rendering reuses its buffers).
#pragma once

#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "poi_motion/experiment/scenario.hpp"
#include "poi_motion/model.hpp"
#include "poi_motion/sim/camera.hpp"
#include "poi_motion/sim/camera_errors.hpp"
#include "poi_motion/sim/ode_table.hpp"
#include "poi_motion/statistics.hpp"

namespace poi_motion {

//! What the camera produced at a capture tick.
struct Capture {
  bool captured = false;        //!< a frame exists (on the grid and not dropped)
  std::int64_t capture_tick = 0;
  std::int64_t release_tick = 0;  //!< capture + tau_v (+ jitter)
  int die = 0;                  //!< 0-based die under the camera
  double d_nom_m = 0.0;         //!< its nominal table-frame offset [m]
  double synthetic_m = 0.0;     //!< synthetic machine: the measured die position [m] (world; with
                                //!< camera_errors.fiducial its place on the table, d_nom + offset,
                                //!< measured against the mark beside it)
  double roi_center_m = 0.0;    //!< full machine: world x of the ROI centre [m]
  CameraRenderer::FrameSeed frame_seed{};  //!< full machine: the frame's noise (CameraRenderer::render)
};

class SimulatedMachine {
 public:
  //! Throws ConfigError.
  SimulatedMachine(const Scenario& sc, std::uint64_t seed);
  ~SimulatedMachine();

  //! Starts tick k (0, 1, ... in order).
  void begin_tick(std::int64_t k);
  std::int64_t tick() const { return k_; }
  int die() const { return die_; }                //!< 0-based die of this tick's iteration
  bool first_tick_of_die() const { return k_ % ticks_per_iteration_ == 0; }
  double d_nom_m() const { return -die_ * sc_.pitch_m; }
  double time_s() const { return static_cast<double>(k_) * sc_.h_encoder_s; }

  //! Camera at this tick.  `roi_request_m` is where the controller asked the
  //! camera to look (world x, PoiController::roi_request_m): the full machine
  //! places the ROI on it (whole pixels).  On the full machine the frame is
  //! rendered into `frame`.
  Capture capture(double roi_request_m, cv::Mat& frame);
  //! capture() without the rendering: the same draws, and on the full
  //! machine the scene (scene()) and the frame's seed, for a renderer on
  //! another thread (CameraRenderer::render(scene, frame_seed, out) gives
  //! the frame capture() renders, bit for bit).  Real-time safe.
  Capture capture_scene(double roi_request_m);
  //! The dies in the ROI at the last capture (ROI frame), full machine.
  const std::vector<SceneDie>& scene() const { return scene_; }

  //! Encoder sample of this tick [m] (noise, quantisation).
  double encoder();
  //! Holds the force over the period and advances the plant (plus the force
  //! noise).  The amplifier, not the controller, enforces its own limit: the
  //! force is clamped to +-table.amplifier_limit_n, and a non-finite one is 0 N.
  void apply_force(double u_n);
  //! Periods whose force the amplifier clamped (or zeroed: not finite).
  std::uint64_t amplifier_clamps() const { return amplifier_clamps_; }
  //! Ticks a limit switch cut an outward force (|table| > table.limit_switch_mm).
  std::uint64_t limit_switch_ticks() const { return limit_switch_ticks_; }

  //! Truth.
  double die_position_m(int die, double t_s) const;  //!< world x of die (0-based) at t
  int die_nearest_m(double x_m, double t_s) const;   //!< 0-based die nearest world x (NaN: die())
  double true_offset_m(int die, double t_s) const;   //!< its offset from nominal, vibration included
  double table_position_m() const;
  double poi_position_m() const;
  double poi_velocity_m_per_s() const;
  double poi_acceleration_m_per_s2() const;
  //! Accelerometer at the point of interest (noise density from the scenario).
  double accelerometer();
  //! The camera's error sources (scenario camera_errors; ideal: all zero).
  const CameraErrors& camera_errors() const { return camera_errors_; }

  const Scenario& scenario() const { return sc_; }
  double plant_time_s() const { return plant_s_; }    //!< wall time spent in apply_force
  double render_time_s() const { return render_s_; }  //!< wall time spent rendering

 private:
  Scenario sc_;
  int ticks_per_iteration_, hv_, tau_ticks_;
  DiscreteMassDamper model_;
  Eigen::Vector2d x_ = Eigen::Vector2d::Zero();
  double acc_ = 0.0;
  std::unique_ptr<OdeTable> ode_;
  std::unique_ptr<CameraRenderer> camera_;
  CameraErrors camera_errors_;  //!< the camera's error sources (their own random stream)
  std::vector<SceneDie> scene_;
  Rng rng_enc_, rng_vis_, rng_force_, rng_event_, rng_acc_;
  std::int64_t k_ = -1;
  int die_ = 0;
  double plant_s_ = 0.0, render_s_ = 0.0;
  std::uint64_t amplifier_clamps_ = 0;
  std::uint64_t limit_switch_ticks_ = 0;
};

}  // namespace poi_motion
