#include "poi_motion/sim/lockstep.hpp"

#include <algorithm>

#include "poi_motion/validation.hpp"

namespace poi_motion {

// ---------------------------------------------------------------------------
// RunLifecycle

RunLifecycle::RunLifecycle(double start_timeout_s, double close_timeout_s, double grace_s)
    : start_timeout_s_(start_timeout_s), close_timeout_s_(close_timeout_s), grace_s_(grace_s) {
  require_in_range("start_timeout_s", start_timeout_s, 0.0, 1e6);
  require_in_range("close_timeout_s", close_timeout_s, 0.0, 1e6);
  require_in_range("grace_s", grace_s, 0.0, 1e6);
}

std::size_t RunLifecycle::add_peer(std::string what, bool essential) {
  peers_.emplace_back(std::move(what), essential);
  return peers_.size() - 1;
}

std::size_t RunLifecycle::add_closer(std::string what) {
  closers_.emplace_back(std::move(what), false);
  return closers_.size() - 1;
}

void RunLifecycle::begin(double now_s) {
  begin_s_ = now_s;
  phase_ = Phase::kWaitingForPeers;
}

RunLifecycle::Start RunLifecycle::poll_start(const std::vector<bool>& present, double now_s) {
  if (phase_ != Phase::kWaitingForPeers) return Start::kWait;
  require(present.size() == peers_.size(), "RunLifecycle::poll_start: present (size)",
          static_cast<double>(present.size()), "must have one entry per peer (" + std::to_string(peers_.size()) + ")");
  missing_.clear();
  bool all = true, essential = true;
  for (std::size_t i = 0; i < peers_.size(); ++i) {
    if (present[i]) continue;
    all = false;
    if (peers_[i].second) essential = false;
    missing_ += (missing_.empty() ? "" : ", ") + peers_[i].first;
  }
  if (all) {
    phase_ = Phase::kRunning;
    started_s_ = now_s;
    return Start::kStart;
  }
  if (now_s - begin_s_ < start_timeout_s_) return Start::kWait;
  if (essential) {
    phase_ = Phase::kRunning;
    started_s_ = now_s;
    return Start::kStartWithout;
  }
  phase_ = Phase::kDone;
  return Start::kGiveUp;
}

void RunLifecycle::finish(double now_s) {
  if (phase_ == Phase::kDone) return;
  phase_ = Phase::kFinishing;
  finished_s_ = now_s;
}

void RunLifecycle::closed(std::size_t closer) {
  if (closer < closers_.size()) closers_[closer].second = true;
}

RunLifecycle::End RunLifecycle::poll_end(double now_s) {
  if (phase_ != Phase::kFinishing) return phase_ == Phase::kDone ? End::kShutdown : End::kWait;
  const double elapsed = now_s - finished_s_;
  if (elapsed < grace_s_) return End::kWait;
  missing_.clear();
  for (const auto& c : closers_) {
    if (!c.second) missing_ += (missing_.empty() ? "" : ", ") + c.first;
  }
  if (missing_.empty()) {
    phase_ = Phase::kDone;
    return End::kShutdown;
  }
  if (elapsed < close_timeout_s_) return End::kWait;
  phase_ = Phase::kDone;
  return End::kTimedOut;
}

// ---------------------------------------------------------------------------
// LockstepScheduler

LockstepScheduler::LockstepScheduler(std::int64_t total_ticks, double ack_timeout_s, double h_s,
                                     double max_real_time_factor)
    : total_(total_ticks), ack_timeout_s_(ack_timeout_s), h_s_(h_s), max_rtf_(max_real_time_factor) {
  require(total_ticks >= 1, "total_ticks", static_cast<double>(total_ticks), "must be >= 1");
  require_in_range("ack_timeout_s", ack_timeout_s, 1e-6, 1e6);
  require_in_range("h_s", h_s, 1e-9, 1e3);
  require_in_range("max_real_time_factor", max_real_time_factor, 0.0, 1e6);
}

void LockstepScheduler::start(double now_s) { start_s_ = now_s; }

void LockstepScheduler::begin_tick(std::int64_t k) {
  k_ = k;
  phase_ = Phase::kWaitingForAcks;
}

void LockstepScheduler::require_acks(std::uint64_t count) { required_ = std::max(required_, count); }

void LockstepScheduler::acked(std::uint64_t count) { stats_.acked = std::max(stats_.acked, count); }

std::uint64_t LockstepScheduler::outstanding() const {
  // The peer acknowledges a count of measurements received (FIFO).  A
  // measurement written off is taken as lost (a killed vision node took it):
  // the peer's count lags by it for good, so it is added.  One that arrives
  // after all counts twice; the run has left lock-step by then (and says so).
  const std::uint64_t have = stats_.acked + written_off_;
  return required_ > have ? required_ - have : 0;
}

LockstepScheduler::Advance LockstepScheduler::advance(double now_s) {
  if (phase_ != Phase::kWaitingForAcks) return Advance::kWait;
  if (outstanding() > 0) {
    if (ack_armed_) return Advance::kWait;
    ack_armed_ = true;
    ++stats_.ack_waits;
    wait_started_s_ = now_s;
    return Advance::kArmAckTimer;
  }
  ack_armed_ = false;
  if (max_rtf_ > 0.0) {
    // Paced: tick k not before k h / factor of wall time after tick 0.
    const double ahead_s = static_cast<double>(k_) * h_s_ / max_rtf_ - (now_s - start_s_);
    if (ahead_s > 0.0) {
      if (pace_armed_) return Advance::kWait;
      pace_armed_ = true;
      pace_delay_s_ = ahead_s;
      return Advance::kArmPaceTimer;
    }
  }
  phase_ = Phase::kWaitingForCommand;
  return Advance::kPublishEncoder;
}

std::uint64_t LockstepScheduler::ack_timeout(double now_s) {
  // A stale expiry of an earlier wait (the timer is re-armed per wait) is ignored.
  if (phase_ != Phase::kWaitingForAcks || !ack_armed_ || now_s - wait_started_s_ < 0.999 * ack_timeout_s_) return 0;
  ack_armed_ = false;
  const std::uint64_t late = outstanding();
  written_off_ += late;
  stats_.late_measurements += late;
  return late;
}

LockstepScheduler::Command LockstepScheduler::command(std::uint64_t tick) {
  if (phase_ != Phase::kWaitingForCommand || tick != static_cast<std::uint64_t>(k_) || k_ < 0) {
    ++stats_.stale_commands;
    return Command::kStale;
  }
  ++stats_.ticks_done;
  if (k_ + 1 >= total_) {
    phase_ = Phase::kDone;
    return Command::kLastTick;
  }
  phase_ = Phase::kIdle;
  return Command::kApply;
}

}  // namespace poi_motion
