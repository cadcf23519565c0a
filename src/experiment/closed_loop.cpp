#include "poi_motion/experiment/closed_loop.hpp"

#include <algorithm>
#include <chrono>
#include <memory>
#include <cmath>
#include <limits>

#include "poi_motion/experiment/simulated_machine.hpp"
#include "poi_motion/statistics.hpp"

namespace poi_motion {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

}  // namespace

PoiController::PoiController(const Scenario& sc)
    : sc_(sc),
      kf_(sc.estimator),
      pid_(sc.pid, sc.h_encoder_s),
      ilc_(sc.ilc, discretize(sc.plant, sc.h_encoder_s), sc.pid),
      psi_(static_cast<std::size_t>(sc.ticks_per_iteration())),
      err_(static_cast<std::size_t>(sc.ticks_per_iteration())) {
  sc_.validate();
  if (sc_.ilc.error_source == IlcErrorSource::kSmoothed) {
    const std::size_t n = psi_.size();
    record_.u_n.reserve(n);
    record_.z_encoder_m.reserve(n);
    record_.vision.reserve(n);
    r_rec_.reserve(n);
  }
  if (sc_.ilc.initial_from_model) {
    // The model the estimator uses already knows the mass and the damping:
    // the first die need not be moved by feedback alone.
    BasisFunctionIlc::Theta t0 = BasisFunctionIlc::Theta::Zero();
    t0(1) = sc_.plant.mass_kg;
    t0(2) = sc_.plant.damping_n_s_per_m;
    ilc_.set_theta(t0);
  }
}

void PoiController::push_vision(const VisionSample& s) {
  kf_.push_vision(s);
  if (sc_.ilc.error_source == IlcErrorSource::kSmoothed && record_.vision.size() < record_.vision.capacity()) {
    // On the iteration's own clock (tick 0 at its first tick).
    record_.vision.push_back({s.capture_time_s - static_cast<double>(die_start_tick_) * sc_.h_encoder_s, s.position_m});
  }
}

std::vector<double> PoiController::smoothed_error() const {
  const SmoothedTrial st =
      rts_smooth(sc_.estimator, record_, Eigen::Vector3d(record_.z_encoder_m.front(), v_start_, 0.0));
  std::vector<double> e(record_.u_n.size());
  for (std::size_t k = 0; k < e.size(); ++k) {
    const Eigen::Vector3d& x = st.x_smoothed[k];
    e[k] = x(0) + x(2) + d_nom_ - r_rec_[k];
  }
  return e;
}

void PoiController::begin_die(double d_nom_m) {
  if (recorded_ > 0) {
    if (sc_.ilc.enabled) {
      const std::vector<BasisFunctionIlc::Psi> psi(psi_.begin(), psi_.begin() + recorded_);
      if (sc_.ilc.error_source == IlcErrorSource::kSmoothed && !record_.u_n.empty()) {
        // Every tick's error from all of the iteration's frames, not only those
        // that had arrived by then.
        ilc_.learn(psi, smoothed_error());
      } else {
        ilc_.learn(psi, std::vector<double>(err_.begin(), err_.begin() + recorded_));
      }
    }
    kf_.start_new_die();
  }
  d_nom_ = d_nom_m;
  plan_pending_ = true;
  recorded_ = 0;
  record_.u_n.clear();
  record_.z_encoder_m.clear();
  record_.vision.clear();
  r_rec_.clear();
  die_start_tick_ = ticks_;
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
    if (sc_.ilc.error_source == IlcErrorSource::kSmoothed) {
      // The smoother's tick k: encoder at k, then u over (k, k+1]; its first
      // state is the filter's velocity and the encoder's position.
      if (record_.u_n.empty()) v_start_ = kf_.state()(1);
      record_.z_encoder_m.push_back(z_encoder_m);
      record_.u_n.push_back(u_);
      r_rec_.push_back(r_);
    }
  }
  ++iter_k_;
  ++ticks_;
  return u_;
}

namespace {
using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }
}  // namespace

RunResult run_closed_loop(const Scenario& sc, const RunOptions& opt) {
  sc.validate();
  const auto t_run = Clock::now();
  const double h = sc.h_encoder_s;
  const int N = sc.ticks_per_iteration();
  const int n_dies = static_cast<int>(sc.offsets_m.size());
  SimulatedMachine machine(sc, opt.seed);
  PoiController ctl(sc);
  std::unique_ptr<DieLocalizer> localizer;
  if (sc.machine == Machine::kFull) localizer = std::make_unique<DieLocalizer>(sc.localizer);
  cv::Mat frame;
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

  for (std::int64_t k = 0; k < static_cast<std::int64_t>(N) * n_dies; ++k) {
    machine.begin_tick(k);
    const int die = machine.die();
    const int kk = static_cast<int>(k % N);
    const double t = machine.time_s();
    const double d_nom = machine.d_nom_m();
    if (kk == 0) {
      ctl.begin_die(d_nom);
      res.theta.push_back(ctl.ilc().theta());
      fused_at_start = ctl.estimator().diagnostics().frames_fused;
    }
    const double z = machine.die_position_m(die, t);

    double vision_now = kNaN, vision_capture = kNaN;
    const Capture cap = machine.capture(ctl.estimator().poi_position_m(), frame);
    if (cap.captured) {
      double meas = cap.synthetic_m;
      if (localizer) {
        const auto t0 = Clock::now();
        const DieMeasurement dm = localizer->locate(frame);
        res.timing.localize_s += seconds_since(t0);
        ++res.vision_status[static_cast<std::size_t>(dm.status)];
        meas = dm.status == DieStatus::kFound ? cap.roi_center_m + dm.x_m : kNaN;
      }
      if (std::isfinite(meas)) pending.push_back({cap.release_tick, VisionSample{t, meas - d_nom}, meas});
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

    const double z_e = machine.encoder();
    const EstimatorDiagnostics& dg = ctl.estimator().diagnostics();
    const std::uint64_t processed_before = dg.frames_fused + dg.frames_gated;
    auto t0 = Clock::now();
    const double u = ctl.tick(z_e);
    res.timing.controller_s += seconds_since(t0);
    z_true[static_cast<std::size_t>(kk)] = z;
    z_hat[static_cast<std::size_t>(kk)] = ctl.z_hat_m();

    const MultiRateKalmanFilter& kf = ctl.estimator();
    if (opt.record_series) {
      // The innovation of a frame processed (fused or gated) in this tick.
      double innovation = kNaN, innovation_sigma = kNaN, nis = kNaN;
      if (kf.diagnostics().frames_fused + kf.diagnostics().frames_gated != processed_before) {
        const VisionOutcome& o = kf.last_vision_outcome();
        innovation = o.innovation_m;
        innovation_sigma = std::sqrt(o.innovation_var_m2);
        nis = o.nis;
      }
      res.series.push_back(TickRecord{t, z, ctl.z_hat_m(), z_e + d_nom, vision_now, vision_capture, ctl.r_m(), u,
                                      ctl.feedforward_n(), kf.poi_offset_m(), std::sqrt(kf.covariance()(2, 2)),
                                      machine.accelerometer(), innovation, innovation_sigma, nis, die + 1,
                                      kf.diagnostics().mode});
    }

    machine.apply_force(u);

    if (kk == N - 1) {
      const double t_end = static_cast<double>(k + 1) * h;
      DieMetrics m = compute_die_metrics(z_true, z_hat, machine.die_position_m(die, t_end), sc.target_m, h);
      m.die = die + 1;
      m.offset_m = sc.offsets_m[static_cast<std::size_t>(die)];
      m.offset_error_end_m = kf.poi_offset_m() - machine.true_offset_m(die, t);
      m.offset_sigma_end_m = std::sqrt(std::max(0.0, kf.covariance()(2, 2)));
      m.frames_fused = static_cast<int>(kf.diagnostics().frames_fused - fused_at_start);
      res.dies.push_back(m);
    }
  }
  res.diagnostics = ctl.estimator().diagnostics();
  res.timing.plant_s = machine.plant_time_s();
  res.timing.render_s = machine.render_time_s();
  res.timing.total_s = seconds_since(t_run);
  res.timing.simulated_s = static_cast<double>(N) * n_dies * h;
  return res;
}

}  // namespace poi_motion
