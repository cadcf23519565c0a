#include "poi_motion/experiment/closed_loop.hpp"

#include <algorithm>
#include <chrono>
#include <memory>
#include <cmath>
#include <limits>

#include "poi_motion/statistics.hpp"

namespace poi_motion {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

int ceil_ticks(double t_s, double h_s) { return static_cast<int>(std::ceil(t_s / h_s - 1e-9)); }
}  // namespace

PoiController::PoiController(const Scenario& sc)
    : sc_(sc),
      kf_(sc.estimator),
      pid_(sc.pid, sc.h_encoder_s),
      ilc_(sc.ilc, discretize(sc.plant, sc.h_encoder_s), sc.pid),
      psi_(static_cast<std::size_t>(sc.ticks_per_iteration())),
      err_(static_cast<std::size_t>(sc.ticks_per_iteration())) {
  sc_.validate();
  if (sc_.ilc.initial_from_model) {
    // The model the estimator uses already knows the mass and the damping:
    // the first die need not be moved by feedback alone.
    BasisFunctionIlc::Theta t0 = BasisFunctionIlc::Theta::Zero();
    t0(1) = sc_.plant.mass_kg;
    t0(2) = sc_.plant.damping_n_s_per_m;
    ilc_.set_theta(t0);
  }
}

void PoiController::begin_die(double d_nom_m) {
  if (recorded_ > 0) {
    if (sc_.ilc.enabled) {
      if (recorded_ == static_cast<int>(psi_.size())) {
        ilc_.learn(psi_, err_);
      } else {
        ilc_.learn(std::vector<BasisFunctionIlc::Psi>(psi_.begin(), psi_.begin() + recorded_),
                   std::vector<double>(err_.begin(), err_.begin() + recorded_));
      }
    }
    kf_.start_new_die();
  }
  d_nom_ = d_nom_m;
  plan_pending_ = true;
  recorded_ = 0;
}

double PoiController::tick(double z_encoder_m) {
  kf_.tick(u_, z_encoder_m);
  const double b = kf_.poi_offset_m();
  z_hat_ = kf_.poi_position_m() + d_nom_;
  if (plan_pending_) {
    // Closed form and allocation-free; the limits were validated at construction.
    x_start_ = kf_.table_position_m();
    L0_ = sc_.target_m - (x_start_ + d_nom_ + b);
    traj_ = JerkLimitedTrajectory::plan(0.0, L0_, sc_.trajectory);
    plan_pending_ = false;
    iter_k_ = 0;
  }
  const Setpoint sp = traj_.at(iter_k_ * sc_.h_encoder_s);
  const double L = sc_.target_m - (x_start_ + d_nom_ + b);
  const double s = L0_ != 0.0 ? sp.p_m / L0_ : 1.0;
  const double scale = L0_ != 0.0 ? L / L0_ : 0.0;
  r_ = sc_.target_m - (1.0 - s) * L;
  e_ = z_hat_ - r_;
  const double fb = pid_.update(e_);
  const BasisFunctionIlc::Psi psi =
      BasisFunctionIlc::basis(r_, sp.v_m_per_s * scale, sp.a_m_per_s2 * scale, sp.j_m_per_s3 * scale);
  ff_ = ilc_.feedforward(psi);
  u_ = std::clamp(fb + ff_, sc_.pid.output_min_n, sc_.pid.output_max_n);
  if (recorded_ < static_cast<int>(psi_.size())) {
    psi_[static_cast<std::size_t>(recorded_)] = psi;
    err_[static_cast<std::size_t>(recorded_)] = e_;
    ++recorded_;
  }
  ++iter_k_;
  return u_;
}

namespace {

//! The true machine: the exact ZOH plant, or the ODE table.
class TruePlant {
 public:
  explicit TruePlant(const Scenario& sc) : model_(discretize(sc.plant, sc.h_encoder_s)) {
    if (sc.machine == Machine::kFull) ode_ = std::make_unique<OdeTable>(sc.table, sc.h_encoder_s);
  }
  double table_m() const { return ode_ ? ode_->table_position_m() : x_(0); }
  double poi_m() const { return ode_ ? ode_->poi_position_m() : x_(0); }
  double poi_velocity() const { return ode_ ? ode_->poi_velocity_m_per_s() : x_(1); }
  double poi_acceleration() const { return ode_ ? ode_->poi_acceleration_m_per_s2() : acc_; }
  void step(double force_n) {
    if (ode_) {
      ode_->step(force_n);
      return;
    }
    const Eigen::Vector2d next = model_.F * x_ + model_.G * force_n;
    acc_ = (next(1) - x_(1)) / model_.h_s;
    x_ = next;
  }

 private:
  DiscreteMassDamper model_;
  Eigen::Vector2d x_ = Eigen::Vector2d::Zero();
  double acc_ = 0.0;
  std::unique_ptr<OdeTable> ode_;
};

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

}  // namespace

RunResult run_closed_loop(const Scenario& sc, const RunOptions& opt) {
  sc.validate();
  const auto t_run = Clock::now();
  const double h = sc.h_encoder_s;
  const int N = sc.ticks_per_iteration();
  const int n_dies = static_cast<int>(sc.offsets_m.size());
  const int hv = ceil_ticks(sc.h_vision_s, h);
  const int tau_ticks = ceil_ticks(sc.tau_vision_s, h);
  const bool full = sc.machine == Machine::kFull;
  TruePlant plant(sc);

  Rng rng_enc(derive_seed(opt.seed, 1)), rng_vis(derive_seed(opt.seed, 2)), rng_force(derive_seed(opt.seed, 3)),
      rng_event(derive_seed(opt.seed, 4)), rng_acc(derive_seed(opt.seed, 5));

  PoiController ctl(sc);
  std::unique_ptr<CameraRenderer> camera;
  std::unique_ptr<DieLocalizer> localizer;
  std::vector<SceneDie> scene;
  cv::Mat frame;
  if (full) {
    camera = std::make_unique<CameraRenderer>(sc.camera);
    localizer = std::make_unique<DieLocalizer>(sc.localizer);
    scene.reserve(8);
  }
  struct Pending {
    std::int64_t release;
    VisionSample sample;
    double position_die_m;
  };
  std::vector<Pending> pending;
  pending.reserve(64);

  RunResult res;
  if (opt.record_series) res.series.reserve(static_cast<std::size_t>(N) * static_cast<std::size_t>(n_dies));
  std::vector<double> z_true(static_cast<std::size_t>(N)), z_hat(static_cast<std::size_t>(N));
  std::uint64_t fused_at_start = 0;
  const double acc_sigma = sc.accelerometer_noise_density * std::sqrt(0.5 / h);

  // Offset of die j (0-based) from its nominal place at time t: Delta_j,
  // slips, drift; the vibration moves every die with the point of interest.
  auto true_offset = [&](int die, double t) {
    double o = sc.offsets_m[static_cast<std::size_t>(die)] + sc.drift_m_per_s * t;
    for (const SlipEvent& s : sc.slips) {
      if (s.die == die + 1 && t >= s.time_s) o += s.amount_m;
    }
    return o;
  };
  auto vibration = [&](double t) {
    return sc.vibration_amplitude_m * std::sin(2.0 * M_PI * sc.vibration_frequency_hz * t);
  };
  auto die_position = [&](int die, double t) {
    return plant.poi_m() - die * sc.pitch_m + true_offset(die, t) + vibration(t);
  };

  for (std::int64_t k = 0; k < static_cast<std::int64_t>(N) * n_dies; ++k) {
    const int die = static_cast<int>(k / N);
    const int kk = static_cast<int>(k % N);
    const double t = static_cast<double>(k) * h;
    const double d_nom = -die * sc.pitch_m;
    if (kk == 0) {
      ctl.begin_die(d_nom);
      res.theta.push_back(ctl.ilc().theta());
      fused_at_start = ctl.estimator().diagnostics().frames_fused;
    }
    const double z = die_position(die, t);

    // Camera: capture on the global h_vision grid; every random number is
    // drawn whatever happens to the frame, so settings do not shift streams.
    double vision_now = kNaN, vision_capture = kNaN;
    if (k % hv == 0) {
      const double noise = sc.sigma_vision_m * rng_vis.normal();
      const double u_drop = rng_event.uniform(), u_out = rng_event.uniform(), u_sign = rng_event.uniform(),
                   u_jit = rng_event.uniform();
      const int jitter = sc.tau_vision_jitter_s > 0.0 ? ceil_ticks(u_jit * sc.tau_vision_jitter_s, h) : 0;
      if (u_drop >= sc.frame_drop_probability) {
        double meas = kNaN;
        if (!full) {
          meas = z + noise;
          if (u_out < sc.outlier_probability) meas += (u_sign < 0.5 ? -1.0 : 1.0) * sc.pitch_m;
        } else {
          // The ROI (a whole-pixel window of the sensor) is placed on the
          // die's predicted position, so the die nearest its centre is the
          // die under the camera and its neighbours sit 63 px to either side.
          const double p = sc.camera.pixel_m;
          const double roi = p * std::round((ctl.estimator().poi_position_m() + d_nom) / p);
          const double half_blur = 0.5 * sc.camera.exposure_s * plant.poi_velocity();
          scene.clear();
          for (int j = std::max(0, die - 3); j <= std::min(n_dies - 1, die + 3); ++j) {
            const double xj = die_position(j, t) - roi;
            scene.push_back({xj - half_blur, xj + half_blur, 0.0});
          }
          auto t0 = Clock::now();
          camera->render(scene, rng_vis, frame);
          res.timing.render_s += seconds_since(t0);
          t0 = Clock::now();
          const DieMeasurement dm = localizer->locate(frame);
          res.timing.localize_s += seconds_since(t0);
          ++res.vision_status[static_cast<std::size_t>(dm.status)];
          if (dm.status == DieStatus::kFound) meas = roi + dm.x_m;
        }
        if (std::isfinite(meas)) pending.push_back({k + tau_ticks + jitter, VisionSample{t, meas - d_nom}, meas});
      }
    }
    for (auto it = pending.begin(); it != pending.end();) {
      if (it->release <= k) {
        ctl.push_vision(it->sample);
        vision_now = it->position_die_m;
        vision_capture = it->sample.capture_time_s;
        it = pending.erase(it);
      } else {
        ++it;
      }
    }

    double z_e = plant.table_m() + sc.sigma_encoder_m * rng_enc.normal();
    if (sc.encoder_resolution_m > 0.0) z_e = sc.encoder_resolution_m * std::round(z_e / sc.encoder_resolution_m);
    auto t0 = Clock::now();
    const double u = ctl.tick(z_e);
    res.timing.controller_s += seconds_since(t0);
    z_true[static_cast<std::size_t>(kk)] = z;
    z_hat[static_cast<std::size_t>(kk)] = ctl.z_hat_m();

    const MultiRateKalmanFilter& kf = ctl.estimator();
    if (opt.record_series) {
      const double acc = plant.poi_acceleration() + (acc_sigma > 0.0 ? acc_sigma * rng_acc.normal() : 0.0);
      res.series.push_back(TickRecord{t, z, ctl.z_hat_m(), z_e + d_nom, vision_now, vision_capture, ctl.r_m(), u,
                                      ctl.feedforward_n(), kf.poi_offset_m(), std::sqrt(kf.covariance()(2, 2)), acc,
                                      die + 1, kf.diagnostics().mode});
    }

    t0 = Clock::now();
    plant.step(u + sc.force_noise_n * rng_force.normal());
    res.timing.plant_s += seconds_since(t0);

    if (kk == N - 1) {
      const double t_end = static_cast<double>(k + 1) * h;
      const double z_end = die_position(die, t_end);
      DieMetrics m = compute_die_metrics(z_true, z_hat, z_end, sc.target_m, h);
      m.die = die + 1;
      m.offset_m = sc.offsets_m[static_cast<std::size_t>(die)];
      m.offset_error_end_m = kf.poi_offset_m() - (true_offset(die, t) + vibration(t));
      m.offset_sigma_end_m = std::sqrt(std::max(0.0, kf.covariance()(2, 2)));
      m.frames_fused = static_cast<int>(kf.diagnostics().frames_fused - fused_at_start);
      res.dies.push_back(m);
    }
  }
  res.diagnostics = ctl.estimator().diagnostics();
  res.timing.total_s = seconds_since(t_run);
  res.timing.simulated_s = static_cast<double>(N) * n_dies * h;
  return res;
}

}  // namespace poi_motion
