#include "poi_motion/control/supervisor.hpp"

#include <algorithm>
#include <cmath>

#include "poi_motion/validation.hpp"

namespace poi_motion {

namespace {
// Ticks the hold's velocity must stay below stop_velocity before it counts as stopped.
constexpr std::uint64_t kStillTicks = 8;
}  // namespace

const char* to_string(SupervisorState s) {
  switch (s) {
    case SupervisorState::kOk: return "ok";
    case SupervisorState::kDegraded: return "degraded";
    case SupervisorState::kFault: return "fault";
    case SupervisorState::kStopped: return "stopped";
  }
  return "?";
}

const char* to_string(SupervisorReason r) {
  switch (r) {
    case SupervisorReason::kNone: return "none";
    case SupervisorReason::kTravelLimit: return "travel limit (encoder outside the window)";
    case SupervisorReason::kVelocityLimit: return "velocity limit";
    case SupervisorReason::kFollowingError: return "following error of the estimate";
    case SupervisorReason::kEncoderFollowingError: return "following error of the encoder";
    case SupervisorReason::kEncoderLost: return "encoder lost (no finite sample for too long)";
    case SupervisorReason::kEncoderJump: return "encoder sequence jump";
    case SupervisorReason::kEstimatorDiverged: return "estimator diverged (NIS window mean or non-finite state)";
    case SupervisorReason::kCommandInvalid: return "command not finite";
    case SupervisorReason::kOffsetImplausible: return "die offset implausible (the camera is on another die)";
    case SupervisorReason::kEncoderImplausible:
      return "encoder implausible (it disagrees with the model: a stalled axis, a drive without power, a jumped scale)";
    case SupervisorReason::kCameraStale: return "camera stale (encoder only)";
    case SupervisorReason::kNisHigh: return "NIS window mean high";
    case SupervisorReason::kSigmaHigh: return "offset sigma high";
    case SupervisorReason::kFollowingErrorWarning: return "following error above its warning level";
    case SupervisorReason::kForceLimited: return "command clipped at the force limit";
    case SupervisorReason::kReasonCount: break;
  }
  return "?";
}

const char* to_string(SafeStopMode m) { return m == SafeStopMode::kHold ? "hold" : "ramp"; }

bool is_fault(SupervisorReason r) {
  return r != SupervisorReason::kNone && r < SupervisorReason::kCameraStale;
}

void SupervisorParams::validate(const std::string& prefix) const {
  const std::string p = prefix + ".";
  require_in_range(p + "travel_min_m", travel_min_m, -10.0, 10.0);
  require_in_range(p + "travel_max_m", travel_max_m, -10.0, 10.0);
  require(travel_max_m > travel_min_m, p + "travel_max_m", travel_max_m,
          "must be > travel_min_m = " + format_value(travel_min_m));
  require_in_range(p + "force_max_n", force_max_n, 1e-6, 1e6);
  require_in_range(p + "velocity_max_m_per_s", velocity_max_m_per_s, 1e-9, 100.0);
  require_in_range(p + "following_error_warn_m", following_error_warn_m, 1e-12, 1.0);
  require_in_range(p + "following_error_max_m", following_error_max_m, following_error_warn_m, 1.0);
  require_in_range(p + "encoder_following_error_max_m", encoder_following_error_max_m, 1e-12, 1.0);
  require(max_encoder_gap_ticks >= 1 && max_encoder_gap_ticks <= 1000000, p + "max_encoder_gap_ticks",
          max_encoder_gap_ticks, "must be an integer in [1, 1000000]");
  require(nis_window >= 1 && nis_window <= 256, p + "nis_window", nis_window, "must be an integer in [1, 256]");
  require_in_range(p + "nis_degraded", nis_degraded, 1e-6, 1e9);
  require_in_range(p + "nis_fault", nis_fault, nis_degraded, 1e9);
  require_in_range(p + "sigma_max_m", sigma_max_m, 1e-12, 1.0);
  require_in_range(p + "offset_max_m", offset_max_m, 1e-9, 1.0);
  require_in_range(p + "camera_timeout_s", camera_timeout_s, 1e-6, 1e6);
  require_in_range(p + "ramp_time_s", ramp_time_s, 1e-6, 10.0);
  require_in_range(p + "stop_velocity_m_per_s", stop_velocity_m_per_s, 1e-12, 10.0);
  require_in_range(p + "learn_max_gated_fraction", learn_max_gated_fraction, 0.0, 1.0);
  require_in_range(p + "learn_max_cost_growth", learn_max_cost_growth, 1.0, 1e12);
}

Supervisor::Supervisor(const SupervisorParams& p, const PidGains& hold_gains, double h_s)
    : p_(p), h_s_(h_s), hold_(hold_gains, h_s) {
  p_.validate();
  require_positive("h_s", h_s);
}

const SupervisorEventRecord& Supervisor::event(std::size_t i) const {
  const std::size_t n = events();
  const std::size_t first = events_ - n;
  return ring_[(first + std::min(i, n - 1)) % kEvents];
}

void Supervisor::transition(SupervisorState to, SupervisorReason why, double value, double limit) {
  ring_[events_ % kEvents] = SupervisorEventRecord{last_tick_, state_, to, why, value, limit};
  ++events_;
  ++transitions_;
  state_ = to;
}

double Supervisor::safe_stop(const SupervisorInput& in) {
  ++stop_ticks_;
  if (!ramp_ && missing_run_ > static_cast<std::uint64_t>(p_.max_encoder_gap_ticks)) {
    // Nothing to hold on any more: ramp from the force last sent.
    ramp_ = true;
    ramp_from_n_ = last_u_;
    stop_ticks_ = 1;
  }
  double u = 0.0;
  bool complete = false;
  if (ramp_) {
    const double left = 1.0 - static_cast<double>(stop_ticks_) * h_s_ / p_.ramp_time_s;
    u = left > 0.0 ? ramp_from_n_ * left : 0.0;
    complete = left <= 0.0;
  } else if (!(in.encoder_m >= p_.travel_min_m && in.encoder_m <= p_.travel_max_m)) {
    u = last_u_;  // a missing or garbage sample: the hold keeps its force for the tick
  } else {
    u = std::clamp(hold_.update(in.encoder_m - hold_at_m_), -p_.force_max_n, p_.force_max_n);
    if (!std::isfinite(u)) u = 0.0;
    const double v = (in.encoder_m - prev_encoder_m_) / h_s_;
    still_ticks_ = std::fabs(v) < p_.stop_velocity_m_per_s ? still_ticks_ + 1 : 0;
    complete = still_ticks_ >= kStillTicks;
    prev_encoder_m_ = in.encoder_m;
  }
  if (complete && state_ == SupervisorState::kFault) transition(SupervisorState::kStopped, reason_, value_, limit_);
  return u;
}

double Supervisor::step(const SupervisorInput& in) {
  if (!p_.enabled) {
    last_u_ = in.u_n;
    return in.u_n;
  }
  ++ticks_;
  if (in.encoder_m >= p_.travel_min_m && in.encoder_m <= p_.travel_max_m &&
      (state_ == SupervisorState::kOk || state_ == SupervisorState::kDegraded)) {
    last_good_encoder_m_ = in.encoder_m;  // where a fault holds
    have_good_encoder_ = true;
  }
  SupervisorReason f = SupervisorReason::kNone;
  double fv = 0.0, fl = 0.0;
  const auto fault = [&](SupervisorReason r, double value, double limit) {
    if (f == SupervisorReason::kNone) {
      f = r;
      fv = value;
      fl = limit;
    }
  };
  const bool running = state_ == SupervisorState::kOk || state_ == SupervisorState::kDegraded;

  // The encoder: present, inside the travel window, its sequence plausible.
  // A missing sample (NaN) is tolerated for max_encoder_gap_ticks ticks in a
  // row (the estimator predicts through it).
  if (!std::isfinite(in.encoder_m)) {
    ++missing_run_;
    gated_run_ = in.encoder_gated ? gated_run_ + 1 : 0;
    if (missing_run_ > static_cast<std::uint64_t>(p_.max_encoder_gap_ticks)) {
      // The samples are there but refused: the axis does not move as the model
      // says (value: the refused ones in a row), not a lost encoder.
      if (gated_run_ > 0) {
        fault(SupervisorReason::kEncoderImplausible, static_cast<double>(gated_run_), p_.max_encoder_gap_ticks);
      } else {
        fault(SupervisorReason::kEncoderLost, static_cast<double>(missing_run_), p_.max_encoder_gap_ticks);
      }
    }
  } else if (in.encoder_m < p_.travel_min_m) {
    fault(SupervisorReason::kTravelLimit, in.encoder_m, p_.travel_min_m);
  } else if (in.encoder_m > p_.travel_max_m) {
    fault(SupervisorReason::kTravelLimit, in.encoder_m, p_.travel_max_m);
  }
  if (std::isfinite(in.encoder_m)) missing_run_ = gated_run_ = 0;
  if (have_tick_ && !in.first) {
    if (in.tick <= last_tick_) {
      fault(SupervisorReason::kEncoderJump, static_cast<double>(in.tick), static_cast<double>(last_tick_));
    } else if (in.tick - last_tick_ > static_cast<std::uint64_t>(p_.max_encoder_gap_ticks)) {
      fault(SupervisorReason::kEncoderJump, static_cast<double>(in.tick - last_tick_), p_.max_encoder_gap_ticks);
    }
  }
  // A sample from the past does not move the clock back.
  if (!have_tick_ || in.first || in.tick > last_tick_) last_tick_ = in.tick;
  have_tick_ = true;

  // The estimator: finite, and consistent over the last frames.
  if (!std::isfinite(in.z_hat_m) || !std::isfinite(in.velocity_m_per_s) || !std::isfinite(in.offset_m)) {
    fault(SupervisorReason::kEstimatorDiverged, in.z_hat_m, 0.0);
  }
  const std::size_t window = static_cast<std::size_t>(p_.nis_window);
  if (in.nis >= 0.0 && std::isfinite(in.nis)) {
    if (nis_n_ == window) nis_sum_ -= nis_[(nis_head_ + nis_.size() - window) % nis_.size()];
    nis_[nis_head_] = in.nis;
    nis_head_ = (nis_head_ + 1) % nis_.size();
    nis_sum_ += in.nis;
    nis_n_ = std::min(nis_n_ + 1, window);
  }
  const double nis_mean = nis_n_ == window ? nis_sum_ / static_cast<double>(window) : 0.0;
  if (nis_mean > p_.nis_fault) fault(SupervisorReason::kEstimatorDiverged, nis_mean, p_.nis_fault);
  if (std::fabs(in.velocity_m_per_s) > p_.velocity_max_m_per_s) {
    fault(SupervisorReason::kVelocityLimit, in.velocity_m_per_s, p_.velocity_max_m_per_s);
  }
  if (!std::isfinite(in.u_n)) fault(SupervisorReason::kCommandInvalid, in.u_n, 0.0);
  // A hard fault condition (the following errors are judged while running
  // only: the safe stop leaves the reference behind, and a reset replans;
  // an implausible offset is cured by the reset, which acquires it afresh).
  fault_now_ = f != SupervisorReason::kNone;
  if (running && std::fabs(in.offset_m) > p_.offset_max_m) {
    fault(SupervisorReason::kOffsetImplausible, in.offset_m, p_.offset_max_m);
  }
  const double fe = in.z_hat_m - in.r_m;
  const double efe = in.encoder_m + in.die_nominal_m - in.r_m;
  if (running) {
    if (std::fabs(fe) > p_.following_error_max_m) {
      fault(SupervisorReason::kFollowingError, fe, p_.following_error_max_m);
    }
    if (std::fabs(efe) > p_.encoder_following_error_max_m) {
      fault(SupervisorReason::kEncoderFollowingError, efe, p_.encoder_following_error_max_m);
    }
  }
  if (in.frame_fused) last_frame_s_ = static_cast<double>(ticks_) * h_s_;

  if (running && f != SupervisorReason::kNone) {
    latch(f, fv, fl);
  } else if (running) {
    SupervisorReason d = SupervisorReason::kNone;
    double dv = 0.0, dl = 0.0;
    const auto degrade = [&](SupervisorReason r, double value, double limit) {
      ++counts_[static_cast<std::size_t>(r)];
      if (d == SupervisorReason::kNone) {
        d = r;
        dv = value;
        dl = limit;
      }
    };
    const double since_frame_s = static_cast<double>(ticks_) * h_s_ - last_frame_s_;
    if (in.camera_expected && since_frame_s > p_.camera_timeout_s) {
      degrade(SupervisorReason::kCameraStale, since_frame_s, p_.camera_timeout_s);
    }
    if (nis_mean > p_.nis_degraded) {
      degrade(SupervisorReason::kNisHigh, nis_mean, p_.nis_degraded);
      iteration_clean_ = false;  // an inconsistent estimator is not learned from
    }
    if (in.offset_sigma_m > p_.sigma_max_m) degrade(SupervisorReason::kSigmaHigh, in.offset_sigma_m, p_.sigma_max_m);
    if (std::fabs(fe) > p_.following_error_warn_m) {
      degrade(SupervisorReason::kFollowingErrorWarning, fe, p_.following_error_warn_m);
    }
    if (std::fabs(in.u_n) > p_.force_max_n) degrade(SupervisorReason::kForceLimited, in.u_n, p_.force_max_n);
    const SupervisorState to = d == SupervisorReason::kNone ? SupervisorState::kOk : SupervisorState::kDegraded;
    if (to != state_) transition(to, d, dv, dl);
    reason_ = d;
    value_ = dv;
    limit_ = dl;
  }

  double u = 0.0;
  if (state_ == SupervisorState::kFault || state_ == SupervisorState::kStopped) iteration_clean_ = false;
  if (state_ == SupervisorState::kOk || state_ == SupervisorState::kDegraded) {
    u = std::clamp(in.u_n, -p_.force_max_n, p_.force_max_n);
  } else {
    u = safe_stop(in);
  }
  last_u_ = u;
  return u;
}

void Supervisor::latch(SupervisorReason f, double value, double limit) {
  // Latch the fault and begin the safe stop.
  ++counts_[static_cast<std::size_t>(f)];
  iteration_clean_ = false;
  // Hold where the table last was inside the window (a garbage sample is
  // not a place to hold); ramp only when there is no encoder to hold on.
  ramp_ = f == SupervisorReason::kEncoderLost || f == SupervisorReason::kEncoderImplausible || p_.safe_stop == SafeStopMode::kRamp || !have_good_encoder_;
  hold_at_m_ = last_good_encoder_m_;
  prev_encoder_m_ = last_good_encoder_m_;
  still_ticks_ = 0;
  ramp_from_n_ = std::isfinite(last_u_) ? last_u_ : 0.0;
  stop_ticks_ = 0;
  hold_.reset();
  reason_ = f;
  value_ = value;
  limit_ = limit;
  transition(SupervisorState::kFault, f, value, limit);
}

void Supervisor::external_fault(SupervisorReason r, double value, double limit) {
  if (!p_.enabled || !is_fault(r)) return;
  if (state_ != SupervisorState::kOk && state_ != SupervisorState::kDegraded) return;
  latch(r, value, limit);
}

bool Supervisor::reset() {
  if (state_ == SupervisorState::kOk || state_ == SupervisorState::kDegraded) return true;
  if (fault_now_) return false;
  nis_n_ = 0;
  nis_sum_ = 0.0;
  last_frame_s_ = static_cast<double>(ticks_) * h_s_;
  transition(SupervisorState::kOk, SupervisorReason::kNone, 0.0, 0.0);
  reason_ = SupervisorReason::kNone;
  value_ = limit_ = 0.0;
  return true;
}

}  // namespace poi_motion
