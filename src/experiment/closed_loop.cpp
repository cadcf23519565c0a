#include "poi_motion/experiment/closed_loop.hpp"

#include <algorithm>
#include <chrono>
#include <memory>
#include <cmath>
#include <limits>

#include "poi_motion/experiment/simulated_machine.hpp"
#include "poi_motion/sim/lockstep.hpp"
#include "poi_motion/statistics.hpp"

namespace poi_motion {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

}  // namespace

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
  PoiController ctl(sc.controller_params());
  // The controller owns the job: the dies in order, each by its nominal
  // offset; it moves on to the next die every iteration by itself.
  ctl.start_job(sc.die_nominals_m());
  std::unique_ptr<DieLocalizer> localizer;
  if (sc.machine == Machine::kFull) localizer = std::make_unique<DieLocalizer>(sc.localizer);
  cv::Mat frame;
  struct Pending {
    double capture_time_s;
    double position_die_m;  //!< the die's measured world x
  };
  ReleaseQueue<Pending> pending(256);  // the delay is a few frames: never full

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
    if (kk == 0) fused_at_start = ctl.estimator().diagnostics().frames_fused;
    const double z = machine.die_position_m(die, t);

    double vision_now = kNaN, vision_capture = kNaN;
    const Capture cap = machine.capture(ctl.roi_request_m(), frame);
    if (cap.captured) {
      double meas = cap.synthetic_m;
      if (localizer) {
        const auto t0 = Clock::now();
        const DieMeasurement dm = localizer->locate(frame);
        res.timing.localize_s += seconds_since(t0);
        ++res.vision_status[static_cast<std::size_t>(dm.status)];
        meas = dm.status == DieStatus::kFound ? cap.roi_center_m + dm.x_m : kNaN;
      }
      if (std::isfinite(meas)) pending.push(cap.release_tick, {t, meas});
    }
    pending.release(k, [&](const Pending& p) {
      ctl.push_measurement(p.capture_time_s, p.position_die_m);
      vision_now = p.position_die_m;
      vision_capture = p.capture_time_s;
    });

    const double z_e = machine.encoder();
    const EstimatorDiagnostics& dg = ctl.estimator().diagnostics();
    const std::uint64_t processed_before = dg.frames_fused + dg.frames_gated;
    const std::uint64_t alarms_before = dg.slip_alarms;
    auto t0 = Clock::now();
    const double u = ctl.tick(z_e);
    res.timing.controller_s += seconds_since(t0);
    if (dg.slip_alarms != alarms_before) res.slip_alarm_ticks.push_back(k);
    if (kk == 0) res.theta.push_back(ctl.ilc().theta());  // the feedforward of this die's iteration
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
  const Supervisor& sup = ctl.supervisor();
  res.supervisor_state = sup.state();
  res.supervisor_reason = sup.reason();
  res.supervisor_value = sup.reason_value();
  res.supervisor_limit = sup.reason_limit();
  res.supervisor_transitions = sup.transitions();
  for (std::size_t i = 0; i < sup.events(); ++i) {
    if (sup.event(i).to == SupervisorState::kFault) {
      res.first_fault_tick = static_cast<std::int64_t>(sup.event(i).tick);
      break;
    }
  }
  res.learning_skipped = ctl.learning_skipped();
  res.updates_refused = ctl.updates_refused();
  res.timing.plant_s = machine.plant_time_s();
  res.timing.render_s = machine.render_time_s();
  res.timing.total_s = seconds_since(t_run);
  res.timing.simulated_s = static_cast<double>(N) * n_dies * h;
  return res;
}

}  // namespace poi_motion
