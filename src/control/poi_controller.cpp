#include "poi_motion/control/poi_controller.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "poi_motion/validation.hpp"

namespace poi_motion {

namespace {
const PoiControllerParams& validated(const PoiControllerParams& p) {
  p.validate();
  return p;
}
}  // namespace

int PoiControllerParams::ticks_per_iteration() const {
  return static_cast<int>(std::lround(iteration_s / h_s));
}

void PoiControllerParams::validate(const std::string& prefix) const {
  const std::string p = prefix + ".";
  require_positive(p + "h_s", h_s);
  require_positive(p + "iteration_s", iteration_s);
  require(iteration_s / h_s <= 1e9, p + "iteration_s", iteration_s, "gives more than 1e9 ticks per iteration");
  require(std::fabs(iteration_s / h_s - ticks_per_iteration()) < 1e-6, p + "iteration_s", iteration_s,
          "must be a whole number of periods h_s = " + format_value(h_s));
  require_in_range(p + "target_m", target_m, -1.0, 1.0);
  require(std::fabs(estimator.h_encoder_s - h_s) <= 1e-12 * h_s, p + "estimator.h_encoder_s", estimator.h_encoder_s,
          "must equal h_s = " + format_value(h_s));
  plant.validate(p + "plant");
  estimator.validate(p + "estimator");
  pid.validate(p + "pid");
  trajectory.validate(p + "trajectory");
  ilc.validate(p + "ilc");
  supervisor.validate(p + "supervisor");
}

PoiController::PoiController(const PoiControllerParams& params)
    : p_(validated(params)),
      kf_(p_.estimator),
      pid_(p_.pid, p_.h_s),
      ilc_(p_.ilc, discretize(p_.plant, p_.h_s), p_.pid),
      sup_(p_.supervisor, p_.pid, p_.h_s),
      psi_(static_cast<std::size_t>(p_.ticks_per_iteration())),
      err_(static_cast<std::size_t>(p_.ticks_per_iteration())) {
  if (p_.ilc.error_source == IlcErrorSource::kSmoothed) {
    const std::size_t n = psi_.size();
    record_.u_n.reserve(n);
    record_.z_encoder_m.reserve(n);
    record_.vision.reserve(n);
    r_rec_.reserve(n);
  }
  ilc_.reserve(p_.ticks_per_iteration());  // the learning between dies then allocates nothing
  if (p_.ilc.initial_from_model) {
    // The model the estimator uses already knows the mass and the damping:
    // the first die need not be moved by feedback alone.
    BasisFunctionIlc::Theta t0 = BasisFunctionIlc::Theta::Zero();
    t0(1) = p_.plant.mass_kg;
    t0(2) = p_.plant.damping_n_s_per_m;
    ilc_.set_theta(t0);
  }
}

void PoiController::validate_job(const std::vector<double>& die_nominal_m) {
  // (require's strings only for the error: a valid job allocates nothing here)
  if (die_nominal_m.empty()) require(false, "job.dies (length)", 0.0, "must list at least one die");
  for (std::size_t i = 0; i < die_nominal_m.size(); ++i) {
    // The field's name is built only for the error: a valid job allocates
    // nothing here (the copy in start_job stays within reserve_job's capacity).
    if (!std::isfinite(die_nominal_m[i])) require_finite("job.dies[" + std::to_string(i) + "].nominal_m", die_nominal_m[i]);
  }
}

void PoiController::start_job(const std::vector<double>& die_nominal_m) {
  validate_job(die_nominal_m);
  job_ = die_nominal_m;
  job_next_ = 0;
  job_active_ = true;
  job_begin_pending_ = true;
  job_done_ = false;
  job_stopped_ = false;
}

void PoiController::stop_job() {
  if (!job_active_) return;
  if (job_begin_pending_) job_active_ = false;  // nothing began: no job at all
  job_begin_pending_ = false;
  job_stopped_ = true;
  job_done_ = true;
}

void PoiController::push_measurement(double capture_time_s, double die_position_m) {
  if (inbox_size_ >= kInbox) {
    ++inbox_dropped_;
    return;
  }
  inbox_[static_cast<std::size_t>(inbox_size_++)] = Inbox{capture_time_s, die_position_m, true};
}

void PoiController::push_vision(const VisionSample& s) {
  if (inbox_size_ >= kInbox) {
    ++inbox_dropped_;
    return;
  }
  inbox_[static_cast<std::size_t>(inbox_size_++)] = Inbox{s.capture_time_s, s.position_m, false};
}

double PoiController::die_nominal_at(std::int64_t k) const {
  if (!job_active_ || job_next_ == 0) return d_nom_;
  const std::int64_t n = p_.ticks_per_iteration();
  const std::int64_t j = k < job_start_tick_ ? 0 : (k - job_start_tick_) / n;
  return job_[static_cast<std::size_t>(std::min<std::int64_t>(j, static_cast<std::int64_t>(job_next_) - 1))];
}

void PoiController::record_vision(const VisionSample& s) {
  kf_.push_vision(s);
  if (p_.ilc.error_source == IlcErrorSource::kSmoothed && record_.vision.size() < record_.vision.capacity()) {
    // On the iteration's own clock (tick 0 at its first tick).
    record_.vision.push_back({s.capture_time_s - static_cast<double>(die_start_tick_) * p_.h_s, s.position_m});
  }
}

void PoiController::flush_inbox() {
  for (int i = 0; i < inbox_size_; ++i) {
    const Inbox& in = inbox_[static_cast<std::size_t>(i)];
    VisionSample s{in.capture_time_s, in.position_m};
    if (in.world) {
      // Relative to the die placed at the capture time (a NaN time gives a
      // NaN sample, which the estimator refuses and counts).
      const double t = in.capture_time_s / p_.h_s;
      s.position_m = std::isfinite(t) ? in.position_m - die_nominal_at(std::llround(t)) : in.position_m;
    }
    record_vision(s);
  }
  inbox_size_ = 0;
}

double PoiController::roi_request_m() const {
  double d = d_nom_;
  if (job_active_) {
    if (job_begin_pending_) {
      d = job_.front();
    } else if (iter_k_ >= p_.ticks_per_iteration() && job_next_ < job_.size() && !job_stopped_) {
      d = job_[job_next_];
    }
  }
  return kf_.poi_position_m() + d;
}

std::vector<double> PoiController::smoothed_error() const {
  const SmoothedTrial st =
      rts_smooth(p_.estimator, record_, Eigen::Vector3d(record_.z_encoder_m.front(), v_start_, 0.0));
  std::vector<double> e(record_.u_n.size());
  for (std::size_t k = 0; k < e.size(); ++k) {
    const Eigen::Vector3d& x = st.x_smoothed[k];
    e[k] = x(0) + x(2) + d_nom_ - r_rec_[k];
  }
  return e;
}

void PoiController::begin_die(double d_nom_m) {
  if (recorded_ > 0) {
    // Learn only from a clean iteration: no supervisor fault, a consistent
    // estimator, and not too many frames gated.
    const EstimatorDiagnostics& dg = kf_.diagnostics();
    const double fused = static_cast<double>(dg.frames_fused - fused_at_die_start_);
    const double gated = static_cast<double>(dg.frames_gated - gated_at_die_start_);
    const bool guarded = p_.supervisor.enabled;  // supervisor.enabled false: the loop as it was without one
    const bool clean = !guarded || (sup_.iteration_clean() &&
                                    !(gated > p_.supervisor.learn_max_gated_fraction * (fused + gated)));
    if (p_.ilc.enabled && !clean) ++learning_skipped_;
    // The iteration just run judges the update that made its theta: a cost
    // far above the best so far means that update made things worse, and it
    // is taken back instead of learned from again.
    double cost = 0.0;
    for (int k = 0; k < recorded_; ++k) cost += err_[static_cast<std::size_t>(k)] * err_[static_cast<std::size_t>(k)];
    cost /= static_cast<double>(recorded_);
    // Only a cost that matters counts: its RMS above the following-error warning.
    const double floor_m2 = p_.supervisor.following_error_warn_m * p_.supervisor.following_error_warn_m;
    const bool worse = guarded && best_cost_m2_ >= 0.0 &&
                       cost > p_.supervisor.learn_max_cost_growth * best_cost_m2_ && cost > floor_m2;
    if (p_.ilc.enabled && clean && worse) {
      ++updates_refused_;
      ilc_.set_theta(best_theta_);
    } else if (p_.ilc.enabled && clean) {
      if (best_cost_m2_ < 0.0 || cost < best_cost_m2_) {
        best_cost_m2_ = cost;
        best_theta_ = ilc_.theta();
      }
      const BasisFunctionIlc::Theta before = ilc_.theta();
      const std::size_t n = static_cast<std::size_t>(recorded_);
      if (p_.ilc.error_source == IlcErrorSource::kSmoothed && !record_.u_n.empty()) {
        // Every tick's error from all of the iteration's frames, not only those
        // that had arrived by then (the smoother allocates: an offline choice).
        const std::vector<double> e = smoothed_error();
        ilc_.learn_in_place(psi_.data(), e.data(), std::min(n, e.size()));
      } else {
        ilc_.learn_in_place(psi_.data(), err_.data(), n);  // within the reserve: no allocation
      }
      // Bounds: finite, and no more feedforward on this iteration's reference
      // than the supervisor lets the command have.
      bool ok = !guarded || ilc_.theta().allFinite();
      for (std::size_t k = 0; guarded && ok && k < n; ++k) {
        ok = std::fabs(ilc_.feedforward(psi_[k])) <= p_.supervisor.force_max_n;
      }
      if (!ok) {
        ++updates_refused_;
        ilc_.set_theta(before);
      }
    }
    kf_.start_new_die();
  }
  d_nom_ = d_nom_m;
  plan_pending_ = true;
  recorded_ = 0;
  sup_.clear_iteration_events();
  fused_at_die_start_ = kf_.diagnostics().frames_fused;
  gated_at_die_start_ = kf_.diagnostics().frames_gated;
  record_.u_n.clear();
  record_.z_encoder_m.clear();
  record_.vision.clear();
  r_rec_.clear();
  die_start_tick_ = ticks_;
}

double PoiController::tick(double z_encoder_m) { return tick(z_encoder_m, static_cast<std::uint64_t>(ticks_)); }

bool PoiController::reset_fault() {
  const bool wrong_die = sup_.reason() == SupervisorReason::kOffsetImplausible;
  if (!sup_.reset()) return false;
  // The camera followed another die: its offset is acquired afresh.
  if (wrong_die) kf_.reacquire_offset();
  // Plan the die again from where the table is now, the feedback from rest.
  plan_pending_ = true;
  iter_k_ = 0;
  pid_.reset();
  return true;
}

double PoiController::tick(double z_encoder_m, std::uint64_t sequence) {
  // In a supervisor fault the job waits (the safe stop holds the table): no
  // die begins until reset_fault().
  const bool halted = sup_.state() == SupervisorState::kFault || sup_.state() == SupervisorState::kStopped;
  if (job_active_ && !halted) {
    if (job_begin_pending_) {
      job_begin_pending_ = false;
      job_start_tick_ = ticks_;
      begin_die(job_[job_next_++]);
    } else if (iter_k_ >= p_.ticks_per_iteration()) {
      if (job_next_ < job_.size() && !job_stopped_) {
        begin_die(job_[job_next_++]);
      } else {
        job_done_ = true;
      }
    }
  }
  flush_inbox();
  const EstimatorDiagnostics& dg = kf_.diagnostics();
  const std::uint64_t fused_before = dg.frames_fused;
  // The encoder's reading has jumped for good (the gate refused more samples
  // in a row than the supervisor tolerates missing): while the fault holds,
  // the filter takes the encoder afresh, so a reset can be granted.
  if (halted && kf_.encoder_gate_run() > p_.supervisor.max_encoder_gap_ticks) kf_.reanchor_encoder();
  kf_.tick(u_, z_encoder_m);
  // A sample the filter's plausibility gate refused is a glitch, not a
  // position: everything downstream sees it as missing.
  if (kf_.last_encoder_gated()) z_encoder_m = std::numeric_limits<double>::quiet_NaN();
  const double b = kf_.poi_offset_m();
  z_hat_ = kf_.poi_position_m() + d_nom_;
  if (plan_pending_) {
    // Closed form and allocation-free; the limits were validated at construction.
    x_start_ = kf_.table_position_m();
    L0_ = p_.target_m - (x_start_ + d_nom_ + b);
    // A non-finite estimate (the supervisor faults on it this tick) plans no
    // move instead of throwing out of the real-time tick.
    if (!std::isfinite(L0_)) L0_ = 0.0;
    traj_ = JerkLimitedTrajectory::plan(0.0, L0_, p_.trajectory);
    plan_pending_ = false;
    iter_k_ = 0;
  }
  const Setpoint sp = traj_.at(iter_k_ * p_.h_s);
  const double L = p_.target_m - (x_start_ + d_nom_ + b);
  const double s = L0_ != 0.0 ? sp.p_m / L0_ : 1.0;
  const double scale = L0_ != 0.0 ? L / L0_ : 0.0;
  r_ = p_.target_m - (1.0 - s) * L;
  e_ = z_hat_ - r_;
  const double fb = pid_.update(e_);
  const BasisFunctionIlc::Psi psi =
      BasisFunctionIlc::basis(r_, sp.v_m_per_s * scale, sp.a_m_per_s2 * scale, sp.j_m_per_s3 * scale);
  ff_ = ilc_.feedforward(psi);
  u_ = std::clamp(fb + ff_, p_.pid.output_min_n, p_.pid.output_max_n);
  // The supervisor has the last word: the command sent (and the one the
  // filter predicts with at the next tick) is its.
  SupervisorInput si;
  si.tick = sequence;
  si.first = !have_sequence_;
  have_sequence_ = true;
  si.encoder_m = z_encoder_m;
  si.encoder_gated = kf_.last_encoder_gated();
  si.die_nominal_m = d_nom_;
  si.offset_m = b;
  si.offset_sigma_m = kf_.poi_sigma_m();
  si.z_hat_m = z_hat_;
  si.velocity_m_per_s = kf_.state()(1);
  si.r_m = r_;
  si.frame_fused = dg.frames_fused > fused_before;
  si.nis = si.frame_fused ? kf_.last_vision_outcome().nis : -1.0;
  si.u_n = u_;
  u_ = sup_.step(si);
  if (recorded_ < static_cast<int>(psi_.size())) {
    psi_[static_cast<std::size_t>(recorded_)] = psi;
    err_[static_cast<std::size_t>(recorded_)] = e_;
    ++recorded_;
    if (p_.ilc.error_source == IlcErrorSource::kSmoothed) {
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
  // The job's last die has had its whole iteration with this tick.
  if (job_active_ && !job_done_ && job_next_ >= job_.size() && iter_k_ >= p_.ticks_per_iteration()) job_done_ = true;
  return u_;
}

}  // namespace poi_motion
