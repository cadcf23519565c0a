#include "poi_motion/experiment/simulated_machine.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

namespace poi_motion {

namespace {
int ceil_ticks(double t_s, double h_s) { return static_cast<int>(std::ceil(t_s / h_s - 1e-9)); }
using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }
}  // namespace

SimulatedMachine::SimulatedMachine(const Scenario& sc, std::uint64_t seed)
    : sc_(sc),
      ticks_per_iteration_(sc.ticks_per_iteration()),
      hv_(ceil_ticks(sc.h_vision_s, sc.h_encoder_s)),
      tau_ticks_(ceil_ticks(sc.tau_vision_s, sc.h_encoder_s)),
      model_(discretize(sc.plant, sc.h_encoder_s)),
      camera_errors_(sc.camera_errors, sc.h_encoder_s, sc.offsets_m.size(), seed),
      rng_enc_(derive_seed(seed, 1)),
      rng_vis_(derive_seed(seed, 2)),
      rng_force_(derive_seed(seed, 3)),
      rng_event_(derive_seed(seed, 4)),
      rng_acc_(derive_seed(seed, 5)) {
  sc_.validate();
  if (sc_.machine == Machine::kFull) {
    ode_ = std::make_unique<OdeTable>(sc_.table, sc_.h_encoder_s);
    camera_ = std::make_unique<CameraRenderer>(sc_.camera);
    scene_.reserve(8);
  }
}

SimulatedMachine::~SimulatedMachine() = default;

void SimulatedMachine::begin_tick(std::int64_t k) {
  k_ = k;
  die_ = static_cast<int>(k / ticks_per_iteration_);
}

double SimulatedMachine::true_offset_m(int die, double t) const {
  double o = sc_.offsets_m[static_cast<std::size_t>(die)] + sc_.drift_m_per_s * t;
  for (const SlipEvent& s : sc_.slips) {
    if (s.die == die + 1 && t >= s.time_s) o += s.amount_m;
  }
  return o + sc_.vibration_amplitude_m * std::sin(2.0 * M_PI * sc_.vibration_frequency_hz * t);
}

double SimulatedMachine::die_position_m(int die, double t) const {
  return poi_position_m() - die * sc_.pitch_m + true_offset_m(die, t);
}

int SimulatedMachine::die_nearest_m(double x_m, double t) const {
  if (!std::isfinite(x_m)) return die_;
  const int n = static_cast<int>(sc_.offsets_m.size());
  // Die j sits near poi - j pitch: start from the rounded index, then its neighbours.
  const double j0 = std::round((poi_position_m() - x_m) / sc_.pitch_m);
  int best = static_cast<int>(std::clamp(j0, 0.0, static_cast<double>(n - 1)));
  double best_d = std::fabs(die_position_m(best, t) - x_m);
  for (int j = std::max(0, best - 1); j <= std::min(n - 1, best + 1); ++j) {
    const double d = std::fabs(die_position_m(j, t) - x_m);
    if (d < best_d) {
      best = j;
      best_d = d;
    }
  }
  return best;
}

double SimulatedMachine::table_position_m() const { return ode_ ? ode_->table_position_m() : x_(0); }
double SimulatedMachine::poi_position_m() const { return ode_ ? ode_->poi_position_m() : x_(0); }
double SimulatedMachine::poi_velocity_m_per_s() const { return ode_ ? ode_->poi_velocity_m_per_s() : x_(1); }
double SimulatedMachine::poi_acceleration_m_per_s2() const { return ode_ ? ode_->poi_acceleration_m_per_s2() : acc_; }

double SimulatedMachine::accelerometer() {
  const double sigma = sc_.accelerometer_noise_density * std::sqrt(0.5 / sc_.h_encoder_s);
  return poi_acceleration_m_per_s2() + (sigma > 0.0 ? sigma * rng_acc_.normal() : 0.0);
}

Capture SimulatedMachine::capture(double roi_request_m, cv::Mat& frame) {
  const Capture c = capture_scene(roi_request_m);
  if (c.captured && camera_) {
    const auto t0 = Clock::now();
    camera_->render(scene_, c.frame_seed, frame);
    render_s_ += seconds_since(t0);
  }
  return c;
}

Capture SimulatedMachine::capture_scene(double roi_request_m) {
  Capture c;
  if (k_ % hv_ != 0) return c;
  const double h = sc_.h_encoder_s;
  const double t = time_s();
  c.capture_tick = k_;
  // The camera sees the die nearest the ROI the controller asked for, not
  // the die the schedule has reached: after a supervisor fault held the job
  // for a few iterations, the two differ by as many pitches.
  const int seen = die_nearest_m(roi_request_m, t);
  c.die = seen;
  c.d_nom_m = -seen * sc_.pitch_m;
  // Every random number is drawn whatever happens to the frame, so settings
  // do not shift the streams.
  const double noise = sc_.sigma_vision_m * rng_vis_.normal();
  const double u_drop = rng_event_.uniform(), u_out = rng_event_.uniform(), u_sign = rng_event_.uniform(),
               u_jit = rng_event_.uniform();
  const int jitter = sc_.tau_vision_jitter_s > 0.0 ? ceil_ticks(u_jit * sc_.tau_vision_jitter_s, h) : 0;
  c.release_tick = k_ + tau_ticks_ + jitter;
  // The camera's error sources (their own stream, drawn for every frame).
  camera_errors_.begin_frame(poi_velocity_m_per_s());
  if (u_drop < sc_.frame_drop_probability) return c;
  c.captured = true;
  if (!camera_) {
    const double x_seen = die_position_m(seen, t);
    c.synthetic_m = x_seen + noise + camera_errors_.die_error_m(seen, x_seen);
    if (u_out < sc_.outlier_probability) c.synthetic_m += (u_sign < 0.5 ? -1.0 : 1.0) * sc_.pitch_m;
    if (sc_.camera_errors.fiducial) {
      // The die against the mark beside it, measured in the same frame: the
      // report is the die's place as the mark says (the mark's nominal place
      // on the table, table + d_nom + offset, plus the measured difference),
      // so what moves both in the image cancels.
      const double x_mark = table_position_m() + c.d_nom_m + sc_.camera_errors.fiducial_offset_m;
      const double m_mark = x_mark + camera_errors_.fiducial_error_m(x_mark);
      c.synthetic_m = c.synthetic_m - m_mark + (c.d_nom_m + sc_.camera_errors.fiducial_offset_m);
    }
    return c;
  }
  // The ROI (a whole-pixel window of the sensor) is placed where the
  // controller asked (its estimate of the die it is placing), so the die
  // nearest its centre is the die under the camera and its neighbours sit
  // 63 px to either side.  sensors.outlier_probability on the full machine:
  // the window lands a pitch off, so the localiser reports the neighbouring
  // die (its true place, a pitch from the die's).  sensors.sigma_vision_um,
  // when the file gives it: the whole scene shifts by the noise, and the
  // localiser measures the shifted die.  (The draws above are the synthetic
  // machine's: the same streams on both machines.)
  const double p = sc_.camera.pixel_m;
  const double window_m = u_out < sc_.outlier_probability ? (u_sign < 0.5 ? -1.0 : 1.0) * sc_.pitch_m : 0.0;
  c.roi_center_m = p * std::round((roi_request_m + window_m) / p);
  const double half_blur = 0.5 * sc_.camera.exposure_s * poi_velocity_m_per_s();
  const int n_dies = static_cast<int>(sc_.offsets_m.size());
  const double shift = sc_.sigma_vision_given ? noise : 0.0;
  scene_.clear();
  const int near = window_m != 0.0 ? (window_m < 0.0 ? seen + 1 : seen - 1) : seen;  // the die at the window's centre
  for (int j = std::max(0, near - 3); j <= std::min(n_dies - 1, near + 3); ++j) {
    const double world_j = die_position_m(j, t);
    const double xj = world_j + camera_errors_.die_error_m(j, world_j) + shift - c.roi_center_m;
    scene_.push_back({xj - half_blur, xj + half_blur, 0.0});
  }
  c.frame_seed = camera_->draw_frame_seed(rng_vis_);  // the draws render(scene_, rng_vis_, frame) takes
  return c;
}

double SimulatedMachine::encoder() {
  double z = table_position_m() + sc_.sigma_encoder_m * rng_enc_.normal();
  if (sc_.encoder_resolution_m > 0.0) z = sc_.encoder_resolution_m * std::round(z / sc_.encoder_resolution_m);
  return z;
}

void SimulatedMachine::apply_force(double u_n) {
  const auto t0 = Clock::now();
  const double lim = sc_.amplifier_limit_n;
  if (!std::isfinite(u_n) || std::fabs(u_n) > lim) {
    ++amplifier_clamps_;
    u_n = std::isfinite(u_n) ? std::clamp(u_n, -lim, lim) : 0.0;
  }
  // The limit switches: beyond them the drive refuses any force that pushes
  // further out (whoever sends it); back towards the travel is allowed.
  const double x = table_position_m();
  if ((x > sc_.limit_switch_m && u_n > 0.0) || (x < -sc_.limit_switch_m && u_n < 0.0)) {
    ++limit_switch_ticks_;
    u_n = 0.0;
  }
  camera_errors_.step(u_n);  // the drive's reaction shakes the camera's bridge
  const double f = u_n + sc_.force_noise_n * rng_force_.normal();
  if (ode_) {
    ode_->step(f);
  } else {
    const Eigen::Vector2d next = model_.F * x_ + model_.G * f;
    acc_ = (next(1) - x_(1)) / model_.h_s;
    x_ = next;
  }
  plant_s_ += seconds_since(t0);
}

}  // namespace poi_motion
