// A periodic real-time loop: one thread, absolute deadlines.
//
// Tick k is due at t0 + k * period on CLOCK_MONOTONIC; the thread sleeps to
// it with clock_nanosleep(TIMER_ABSTIME), so a late tick never shifts the
// ones after it.  A tick that wakes later than one period after its deadline
// is a miss: counted, and the loop runs it at once and goes on (the schedule
// is the machine's clock: ticks are never skipped).  The wake-up lateness of
// every tick goes into a fixed histogram (1 us bins), as cyclictest measures.
//
// When the process may (CAP_SYS_NICE, RLIMIT_RTPRIO, a real-time kernel),
// the thread runs SCHED_FIFO at `priority`, pinned to `cpu`, with all memory
// locked (mlockall); when it may not, it runs best effort and says why in
// RealtimeGrant (never silently).
//
// Inside the loop: the step callback and a few arithmetic operations; no
// allocation, no lock, no log call.  The callback must keep to that too.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

namespace poi_motion {

struct RealtimeOptions {
  double period_s = 125e-6;      //!< tick period [s], in [10 us, 1 s]
  int priority = 80;             //!< SCHED_FIFO priority [1, 99]; 0: normal scheduling
  int cpu = -1;                  //!< pin the loop thread to this CPU; -1: no pinning
  bool lock_memory = true;       //!< mlockall(MCL_CURRENT | MCL_FUTURE) before the loop
  std::uint64_t periods = 0;     //!< ticks to run; 0: until stop()
  //! The loop thread's name (top -H, ps -L, /proc/<pid>/task/<tid>/comm), at most 15 characters.
  std::string thread_name = "poi_rt_loop";
  //! Throws ConfigError naming the field (prefixed by `prefix`), the value and the range.
  void validate(const std::string& prefix = "realtime") const;
};

//! What the operating system granted (and why not).
struct RealtimeGrant {
  bool fifo = false;           //!< SCHED_FIFO at the asked priority
  bool affinity = false;       //!< pinned to the asked CPU
  bool memory_locked = false;  //!< mlockall succeeded
  std::string notes;           //!< one sentence per refusal (errno text), empty when all granted
};

//! Wake-up lateness in 1 us bins up to 20 ms, then one overflow bin.
class LatencyHistogram {
 public:
  static constexpr int kBins = 20000;
  //! Real-time safe.
  void add(double lateness_s) noexcept;
  std::uint64_t count() const { return count_; }
  double max_s() const { return max_s_; }
  //! Upper edge of the bin holding the p-th percentile [s]; p in [0, 100].
  double percentile_s(double p) const;
  //! Samples later than `s` (bin resolution).
  std::uint64_t count_above(double s) const;
  void clear();

 private:
  std::array<std::uint64_t, kBins + 1> bins_{};
  std::uint64_t count_ = 0;
  double max_s_ = 0.0;
};

//! Not real-time safe.  Puts the calling thread under SCHED_FIFO at
//! `priority` (1..99) and returns whether that is in effect; when it is not,
//! appends one sentence saying why (the errno text) to *notes.  priority 0:
//! the thread keeps its scheduling, false.  For the threads that feed a loop
//! and carry its output (a sensor callback thread, a command publisher).
bool set_current_thread_fifo(int priority, std::string* notes);

class RealtimeLoop {
 public:
  //! Called once per tick on the loop thread: k counts from 0, lateness_s is
  //! how late it woke [s].  Return false to stop.  Must be real-time safe.
  using Step = bool (*)(void* context, std::uint64_t k, double lateness_s);

  //! Not real-time safe.  Validates (throws ConfigError).
  explicit RealtimeLoop(const RealtimeOptions& options);

  //! Not real-time safe.  Starts the loop thread, runs until `periods` ticks,
  //! the step returns false or stop(), joins it and returns what was granted.
  RealtimeGrant run(Step step, void* context);
  //! Any thread: the loop ends after its current tick.
  void stop() { stop_.store(true, std::memory_order_relaxed); }

  //! Any thread: what was granted is known (from just before the first tick).
  bool grant_known() const { return grant_known_.load(std::memory_order_acquire); }
  //! What was granted; read only once grant_known().
  const RealtimeGrant& grant() const { return current_grant_; }

  const LatencyHistogram& lateness() const { return hist_; }
  std::uint64_t ticks() const { return ticks_; }
  //! Ticks that woke more than one period after their deadline.
  std::uint64_t misses() const { return misses_; }
  //! Longest step [s] (from its wake-up to its return).
  double max_step_s() const { return max_step_s_; }
  const RealtimeOptions& options() const { return opt_; }

 private:
  void body(Step step, void* context, RealtimeGrant* grant);

  RealtimeOptions opt_;
  std::atomic<bool> stop_{false};
  std::atomic<bool> grant_known_{false};
  RealtimeGrant current_grant_;
  LatencyHistogram hist_;
  std::uint64_t ticks_ = 0, misses_ = 0;
  double max_step_s_ = 0.0;
};

}  // namespace poi_motion
