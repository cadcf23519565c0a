#pragma once
//! The simulator side of a lock-step run, without ROS: the start handshake,
//! the tick schedule (a tick's encoder goes out only when every measurement
//! released so far is acknowledged, and the next tick only when the command of
//! this one is in), the measurements waiting for their release tick, and the
//! end of the run (the bag closed, the evaluation done, a grace period).
//!
//! The ROS simulators (table_sim, wirebonder_sim) own one and do what it
//! says: they pass in wall time and what they see of their peers, and act on
//! the answers (publish the encoder, arm a timer, shut down).  Everything here
//! is deterministic in its inputs, so it is tested without a ROS master.

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace poi_motion {

//! Items (measurements, release notices) that become due at a tick, kept in
//! the order they were added (capture order); bounded by `capacity`.
template <class T>
class ReleaseQueue {
 public:
  explicit ReleaseQueue(std::size_t capacity = 256) : capacity_(capacity) { items_.reserve(capacity); }

  //! False (and counted in dropped()) when `capacity` items are already waiting.
  bool push(std::int64_t release_tick, T item) {
    if (items_.size() >= capacity_) {
      ++dropped_;
      return false;
    }
    items_.push_back({release_tick, std::move(item)});
    return true;
  }

  //! Calls f(item) for every item due by tick k (release_tick <= k), in the
  //! order they were pushed, and removes them.  Returns how many.
  template <class F>
  std::size_t release(std::int64_t k, F&& f) {
    std::size_t n = 0;
    for (auto it = items_.begin(); it != items_.end();) {
      if (it->first <= k) {
        f(it->second);
        it = items_.erase(it);
        ++n;
      } else {
        ++it;
      }
    }
    return n;
  }

  std::size_t size() const { return items_.size(); }
  std::uint64_t dropped() const { return dropped_; }
  void clear() { items_.clear(); }

 private:
  std::size_t capacity_;
  std::vector<std::pair<std::int64_t, T>> items_;
  std::uint64_t dropped_ = 0;
};

//! The start handshake and the end of a run.
class RunLifecycle {
 public:
  enum class Phase { kWaitingForPeers, kRunning, kFinishing, kDone };
  enum class Start {
    kWait,          //!< keep polling
    kStart,         //!< every peer is there
    kStartWithout,  //!< the start timeout passed: the essential peers are there, others are not
    kGiveUp,        //!< the start timeout passed without an essential peer
  };
  enum class End {
    kWait,      //!< a closer is not done yet, or the grace period is running
    kShutdown,  //!< everything closed (or nothing to wait for) and the grace period is over
    kTimedOut,  //!< gave up waiting for a closer (missing() names it)
  };

  //! start_timeout_s: how long the start waits for its peers; close_timeout_s:
  //! how long the end waits for its closers; grace_s: the minimum time between
  //! the last tick and the shutdown (the last messages leave).
  RunLifecycle(double start_timeout_s, double close_timeout_s, double grace_s);

  //! A peer the start waits for; essential peers (the controller) are needed
  //! to run at all, the others only delay the start up to the timeout.
  std::size_t add_peer(std::string what, bool essential);
  //! A condition the end waits for (the recorder closed its bag, the
  //! evaluator is done).
  std::size_t add_closer(std::string what);

  //! Starts the clock of the start timeout.
  void begin(double now_s);
  //! present[i]: whether peer i (in add_peer order) is there now.  A start
  //! (kStart, kStartWithout) moves to kRunning; kGiveUp to kDone.
  Start poll_start(const std::vector<bool>& present, double now_s);
  //! The last tick is done: kFinishing.
  void finish(double now_s);
  void closed(std::size_t closer);
  //! In kFinishing: kShutdown / kTimedOut move to kDone.
  End poll_end(double now_s);

  Phase phase() const { return phase_; }
  //! The peers (after poll_start) or closers (after poll_end) that were missing, comma-separated.
  const std::string& missing() const { return missing_; }
  double started_at_s() const { return started_s_; }
  double finished_at_s() const { return finished_s_; }

 private:
  double start_timeout_s_, close_timeout_s_, grace_s_;
  std::vector<std::pair<std::string, bool>> peers_;
  std::vector<std::pair<std::string, bool>> closers_;  //!< name, closed
  Phase phase_ = Phase::kWaitingForPeers;
  double begin_s_ = 0.0, started_s_ = 0.0, finished_s_ = 0.0;
  std::string missing_;
};

struct LockstepStats {
  std::uint64_t ticks_done = 0;
  std::uint64_t stale_commands = 0;  //!< for another tick than the one in flight
  std::uint64_t ack_waits = 0;       //!< ticks that had to wait for an acknowledgement
  std::uint64_t late_measurements = 0;  //!< written off after ack_timeout_s
  std::uint64_t acked = 0;           //!< highest acknowledged measurement count
};

//! The tick schedule of a lock-step run.
//!
//! Tick k: begin_tick(k) (the caller captures, publishes, releases and notes
//! the releases with require_acks()), then advance() until it says
//! kPublishEncoder (the caller publishes tick k's encoder), then command(k)
//! applies the force; the run is over when command() returns kLastTick.
class LockstepScheduler {
 public:
  enum class Phase { kIdle, kWaitingForAcks, kWaitingForCommand, kDone };
  enum class Advance {
    kWait,            //!< nothing to do now (a timer armed before will call again)
    kArmAckTimer,     //!< measurements are not acknowledged: arm the one-shot ack timer (ack_timeout_s)
    kArmPaceTimer,    //!< paced and early: arm the one-shot pace timer for pace_delay_s()
    kPublishEncoder,  //!< publish tick k's encoder; now waiting for its command
  };
  enum class Command {
    kStale,     //!< not the tick in flight, or its encoder is not out (counted)
    kApply,     //!< apply it; begin the next tick
    kLastTick,  //!< apply it; it was the last tick
  };

  //! total_ticks: ticks in the run (>= 1); ack_timeout_s > 0; h_s the tick
  //! period; max_real_time_factor > 0 paces the run (0: as fast as it goes).
  LockstepScheduler(std::int64_t total_ticks, double ack_timeout_s, double h_s, double max_real_time_factor = 0.0);

  //! The run begins (wall time of tick 0, for pacing).
  void start(double now_s);
  void begin_tick(std::int64_t k);
  //! Every measurement up to number `count` (1-based, in publication order) is
  //! released by now: the encoder waits for its acknowledgement.
  void require_acks(std::uint64_t count);
  //! The peer has acknowledged `count` measurements (monotone; a lower count is ignored).
  void acked(std::uint64_t count);
  //! What to do next (in kWaitingForAcks; kWait otherwise).
  Advance advance(double now_s);
  //! The pace timer fired: advance() may be called again.
  void pace_fired() { pace_armed_ = false; }
  //! The ack timer of the current wait expired at now_s: writes off what is
  //! missing (returns how many) so that advance() goes on.  Written-off
  //! measurements are taken as lost: from then on the peer's count is
  //! expected to lag by them.  A stale expiry (of
  //! an earlier wait, or before ack_timeout_s) writes off nothing and returns 0.
  std::uint64_t ack_timeout(double now_s);
  Command command(std::uint64_t tick);
  //! Counts n measurements as lost at once (published but not waited for).
  void write_off(std::uint64_t n) { written_off_ += n; }

  Phase phase() const { return phase_; }
  std::int64_t tick() const { return k_; }
  std::int64_t total_ticks() const { return total_; }
  double pace_delay_s() const { return pace_delay_s_; }
  //! Measurements required but neither acknowledged nor written off.
  std::uint64_t outstanding() const;
  const LockstepStats& stats() const { return stats_; }

 private:
  std::int64_t total_;
  double ack_timeout_s_, h_s_, max_rtf_;
  Phase phase_ = Phase::kIdle;
  std::int64_t k_ = 0;
  double start_s_ = 0.0, wait_started_s_ = 0.0, pace_delay_s_ = 0.0;
  bool ack_armed_ = false, pace_armed_ = false;
  std::uint64_t required_ = 0, written_off_ = 0;  //!< measurements given up on (taken as lost)
  LockstepStats stats_;
};

}  // namespace poi_motion
