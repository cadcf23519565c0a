#include <cstdlib>
#include "poi_motion/rt/realtime_loop.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <time.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <thread>

#include "poi_motion/validation.hpp"

namespace poi_motion {

namespace {

constexpr std::int64_t kNsPerS = 1000000000;

std::int64_t now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * kNsPerS + ts.tv_nsec;
}

timespec to_timespec(std::int64_t ns) {
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(ns / kNsPerS);
  ts.tv_nsec = static_cast<long>(ns % kNsPerS);
  return ts;
}

void note(std::string* notes, const std::string& what, int err) {
  if (!notes->empty()) *notes += " ";
  *notes += what + ": " + std::strerror(err) + ".";
}

}  // namespace

void RealtimeOptions::validate(const std::string& prefix) const {
  const std::string p = prefix + ".";
  require_in_range(p + "period_s", period_s, 10e-6, 1.0);
  require(priority >= 0 && priority <= 99, p + "priority", priority, "must be an integer in [0, 99] (0: no SCHED_FIFO)");
  require(cpu >= -1 && cpu < 4096, p + "cpu", cpu, "must be a CPU number, or -1 for no pinning");
  if (thread_name.empty() || thread_name.size() > 15) {
    throw ConfigError(p + "thread_name = '" + thread_name + "': must have 1 to 15 characters (a Linux thread name)");
  }
}

void LatencyHistogram::add(double lateness_s) noexcept {
  const double us = lateness_s * 1e6;
  int bin = us <= 0.0 ? 0 : static_cast<int>(std::ceil(us));
  if (!(bin >= 0 && bin < kBins)) bin = kBins;  // overflow (and NaN)
  ++bins_[static_cast<std::size_t>(bin)];
  ++count_;
  if (lateness_s > max_s_) max_s_ = lateness_s;
}

double LatencyHistogram::percentile_s(double p) const {
  require_in_range("percentile", p, 0.0, 100.0);
  if (count_ == 0) return 0.0;
  const double want = p / 100.0 * static_cast<double>(count_);
  std::uint64_t seen = 0;
  for (int b = 0; b <= kBins; ++b) {
    seen += bins_[static_cast<std::size_t>(b)];
    if (static_cast<double>(seen) >= want && seen > 0) return b == kBins ? max_s_ : b * 1e-6;
  }
  return max_s_;
}

std::uint64_t LatencyHistogram::count_above(double s) const {
  const int first = std::clamp(static_cast<int>(std::floor(s * 1e6)) + 1, 0, kBins);
  std::uint64_t n = 0;
  for (int b = first; b <= kBins; ++b) n += bins_[static_cast<std::size_t>(b)];
  return n;
}

void LatencyHistogram::clear() {
  bins_.fill(0);
  count_ = 0;
  max_s_ = 0.0;
}

namespace {

// Touches 256 kB of stack so its pages are there (and locked, under
// mlockall) before the loop; noinline so the frame is really this deep.
__attribute__((noinline)) void prefault_stack() {
  volatile unsigned char buf[256 * 1024];
  for (std::size_t i = 0; i < sizeof buf; i += 4096) buf[i] = 0;
}

}  // namespace

bool set_current_thread_fifo(int priority, std::string* notes) {
  if (priority <= 0) return false;
  sched_param sp{};
  sp.sched_priority = priority;
  const int err = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
  if (err != 0) {
    note(notes, "SCHED_FIFO " + std::to_string(priority) + " refused (best effort instead)", err);
    return false;
  }
  int policy = 0;
  sched_param got{};
  const bool fifo =
      pthread_getschedparam(pthread_self(), &policy, &got) == 0 && policy == SCHED_FIFO && got.sched_priority == priority;
  if (!fifo) note(notes, "SCHED_FIFO accepted but not in effect", EINVAL);
  return fifo;
}

RealtimeLoop::RealtimeLoop(const RealtimeOptions& options) : opt_(options) { opt_.validate(); }

RealtimeGrant RealtimeLoop::run(Step step, void* context) {
  RealtimeGrant grant;
  hist_.clear();
  ticks_ = misses_ = 0;
  max_step_s_ = 0.0;
  stop_.store(false, std::memory_order_relaxed);
  grant_known_.store(false, std::memory_order_relaxed);
  if (opt_.lock_memory) {
    if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
      grant.memory_locked = true;
    } else {
      note(&grant.notes, "mlockall refused", errno);
    }
  }
  std::thread t([&] { body(step, context, &grant); });
  t.join();
  if (grant.memory_locked) munlockall();
  return grant;
}

void RealtimeLoop::body(Step step, void* context, RealtimeGrant* grant) {
  pthread_setname_np(pthread_self(), opt_.thread_name.c_str());  // validated: at most 15 characters
  // Scheduling first, on this thread, before the first deadline.
  grant->fifo = set_current_thread_fifo(opt_.priority, &grant->notes);
  if (opt_.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(opt_.cpu, &set);
    const int err = pthread_setaffinity_np(pthread_self(), sizeof set, &set);
    if (err == 0) {
      grant->affinity = true;
    } else {
      note(&grant->notes, "pinning to CPU " + std::to_string(opt_.cpu) + " refused", err);
    }
  }

  // Before the first deadline, what would otherwise fault in the loop: the
  // stack the steps will use, and this thread's malloc arena (a step must
  // not allocate, but the arena of a thread's first allocation is made then).
  prefault_stack();
  std::free(std::malloc(64));

  current_grant_ = *grant;
  grant_known_.store(true, std::memory_order_release);

  // The loop: nothing below allocates, locks or logs.
  const std::int64_t period_ns = std::llround(opt_.period_s * 1e9);
  const std::int64_t t0 = now_ns() + period_ns;  // the first deadline, one period from now
  for (std::uint64_t k = 0; opt_.periods == 0 || k < opt_.periods; ++k) {
    if (stop_.load(std::memory_order_relaxed)) break;
    const std::int64_t deadline = t0 + static_cast<std::int64_t>(k) * period_ns;
    const timespec ts = to_timespec(deadline);
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    }
    const std::int64_t woke = now_ns();
    const double late_s = static_cast<double>(woke - deadline) * 1e-9;
    hist_.add(late_s);
    if (woke - deadline > period_ns) ++misses_;
    ++ticks_;
    const bool go_on = step(context, k, late_s);
    const double took_s = static_cast<double>(now_ns() - woke) * 1e-9;
    if (took_s > max_step_s_) max_step_s_ = took_s;
    if (!go_on) break;
  }
}

}  // namespace poi_motion
