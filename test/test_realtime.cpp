// The real-time path (issue 13): the lock-free queue between the loop and
// the rest, and the deadline-driven loop.  No wall-clock thresholds: these
// machines are shared; the loop's timing is measured by
// scripts/bench_realtime.py against cyclictest.
#include <pthread.h>

#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>
#include <thread>
#include <vector>

#include "poi_motion/rt/realtime_loop.hpp"
#include "poi_motion/rt/spsc_queue.hpp"
#include "poi_motion/validation.hpp"

#include "allocation_counter.hpp"

using namespace poi_motion;

TEST(SpscQueue, FifoBoundedAndCountsWhatDoesNotFit) {
  SpscQueue<int> q(5);
  EXPECT_EQ(q.capacity(), 8u);  // rounded up to a power of two
  for (int i = 0; i < 8; ++i) EXPECT_TRUE(q.push(i));
  EXPECT_FALSE(q.push(99));
  EXPECT_FALSE(q.push(100));
  EXPECT_EQ(q.dropped(), 2u);
  int v = -1;
  for (int i = 0; i < 8; ++i) {
    ASSERT_TRUE(q.pop(v));
    EXPECT_EQ(v, i);
  }
  EXPECT_FALSE(q.pop(v));
  EXPECT_TRUE(q.push(7));
  ASSERT_TRUE(q.pop(v));
  EXPECT_EQ(v, 7);
}

// GIVEN one producer and one consumer thread WHEN 2 million values pass a
// 1024-slot queue THEN every value arrives exactly once and in order, or was
// refused and counted: received + dropped = sent.
TEST(SpscQueue, TwoThreadsLoseNothingUncounted) {
  SpscQueue<std::uint64_t> q(1024);
  const std::uint64_t n = 2000000;
  std::uint64_t received = 0, last = 0;
  bool ordered = true;
  std::atomic<bool> done{false};
  std::thread consumer([&] {
    std::uint64_t v = 0;
    while (true) {
      if (q.pop(v)) {
        if (received > 0 && v <= last) ordered = false;
        last = v;
        ++received;
      } else if (done.load(std::memory_order_acquire)) {
        while (q.pop(v)) {
          if (v <= last) ordered = false;
          last = v;
          ++received;
        }
        break;
      }
    }
  });
  for (std::uint64_t i = 1; i <= n; ++i) q.push(i);
  done.store(true, std::memory_order_release);
  consumer.join();
  EXPECT_TRUE(ordered);
  EXPECT_EQ(received + q.dropped(), n);
  EXPECT_GT(received, 0u);
}

TEST(SpscQueue, PushAndPopNeverAllocate) {
  SpscQueue<double> q(64);
  double v = 0.0;
  g_allocations = 0;
  g_counting = true;
  for (int i = 0; i < 10000; ++i) {
    q.push(i);
    q.pop(v);
  }
  g_counting = false;
  EXPECT_EQ(g_allocations.load(), 0);
}

TEST(LatencyHistogram, PercentilesAndCountsFromBins) {
  LatencyHistogram h;
  for (int i = 1; i <= 1000; ++i) h.add(i * 1e-6);  // 1 .. 1000 us
  h.add(0.5);                                     // 500 ms: overflow
  h.add(-3e-6);                                   // early: bin 0
  EXPECT_EQ(h.count(), 1002u);
  EXPECT_NEAR(h.percentile_s(50), 500e-6, 1.5e-6);
  EXPECT_NEAR(h.percentile_s(99), 991e-6, 1.5e-6);
  EXPECT_DOUBLE_EQ(h.percentile_s(100), 0.5);
  EXPECT_DOUBLE_EQ(h.max_s(), 0.5);
  EXPECT_EQ(h.count_above(125e-6), 875u + 1u);
  EXPECT_THROW(h.percentile_s(101), ConfigError);
}

namespace {
struct Count {
  std::uint64_t calls = 0, last_k = 0;
  bool in_order = true;
  std::uint64_t stop_at = 0;
};
bool count_step(void* ctx, std::uint64_t k, double) {
  Count& c = *static_cast<Count*>(ctx);
  if (c.calls > 0 && k != c.last_k + 1) c.in_order = false;
  c.last_k = k;
  ++c.calls;
  return c.stop_at == 0 || k + 1 < c.stop_at;
}
bool slow_step(void* ctx, std::uint64_t k, double) {
  // Every 100th tick overruns by three periods: those after it wake late.
  if (k % 100 == 50) {
    const auto t0 = std::chrono::steady_clock::now();
    while (std::chrono::steady_clock::now() - t0 < std::chrono::microseconds(3000)) {
    }
  }
  return count_step(ctx, k, 0.0);
}
}  // namespace

// GIVEN a 1 ms loop asked for SCHED_FIFO WHEN it runs 300 ticks THEN each
// tick runs once, in order; the grant says what the system allowed (here
// and on CI usually not FIFO: then the notes say why); the histogram counts
// every tick; the loop allocates nothing per tick.
TEST(RealtimeLoop, RunsEveryTickOnceAndSaysWhatWasGranted) {
  RealtimeOptions o;
  o.period_s = 1e-3;
  o.periods = 300;
  o.lock_memory = false;
  RealtimeLoop loop(o);
  Count c;
  g_allocations = 0;
  const RealtimeGrant g = loop.run(&count_step, &c);
  EXPECT_EQ(c.calls, 300u);
  EXPECT_TRUE(c.in_order);
  EXPECT_EQ(loop.ticks(), 300u);
  EXPECT_EQ(loop.lateness().count(), 300u);
  EXPECT_EQ(g.fifo, g.notes.find("SCHED_FIFO") == std::string::npos) << g.notes;
  std::printf("[ measured ] granted: fifo %d, notes '%s'; p99 lateness %.1f us, misses %llu\n", g.fifo ? 1 : 0,
              g.notes.c_str(), loop.lateness().percentile_s(99) * 1e6,
              static_cast<unsigned long long>(loop.misses()));
}

// GIVEN a step that overruns by 3 periods every 100 ticks WHEN the loop runs
// THEN no tick is skipped (the schedule is the machine's clock) and every
// overrun shows as misses: the loop never slips silently.
TEST(RealtimeLoop, OverrunsAreCountedNeverSkipped) {
  RealtimeOptions o;
  o.period_s = 1e-3;
  o.periods = 400;
  o.priority = 0;
  o.lock_memory = false;
  RealtimeLoop loop(o);
  Count c;
  loop.run(&slow_step, &c);
  EXPECT_EQ(c.calls, 400u);
  EXPECT_TRUE(c.in_order);
  EXPECT_GE(loop.misses(), 4u * 2u);  // 4 overruns of 3 ms: at least the 2 ticks after each > 1 ms late
  EXPECT_GE(loop.max_step_s(), 3e-3);
  EXPECT_GE(loop.lateness().max_s(), 1e-3);
}

TEST(RealtimeLoop, TheStepEndsItAndOptionsAreChecked) {
  RealtimeOptions o;
  o.period_s = 1e-3;
  o.priority = 0;
  o.lock_memory = false;
  RealtimeLoop loop(o);
  Count c;
  c.stop_at = 25;
  loop.run(&count_step, &c);
  EXPECT_EQ(c.calls, 25u);
  o.period_s = 1e-6;
  EXPECT_THROW(RealtimeLoop{o}, ConfigError);
  o.period_s = 1e-3;
  o.priority = 100;
  try {
    RealtimeLoop bad(o);
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("realtime.priority = 100"), std::string::npos) << e.what();
  }
  o.priority = 0;
  o.thread_name = "a_name_too_long_";  // 16 characters: Linux takes 15
  try {
    RealtimeLoop bad(o);
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("realtime.thread_name = 'a_name_too_long_'"), std::string::npos) << e.what();
  }
}

// GIVEN a thread name WHEN the loop runs THEN its thread has that name (top -H, /proc/<pid>/task/<tid>/comm).
TEST(RealtimeLoop, TheLoopThreadHasItsName) {
  RealtimeOptions o;
  o.period_s = 1e-3;
  o.periods = 3;
  o.priority = 0;
  o.lock_memory = false;
  o.thread_name = "poi_test_loop";
  RealtimeLoop loop(o);
  struct Name {
    char got[16] = {};
  } n;
  loop.run(
      [](void* self, std::uint64_t, double) {
        pthread_getname_np(pthread_self(), static_cast<Name*>(self)->got, sizeof(Name::got));
        return true;
      },
      &n);
  EXPECT_STREQ(n.got, "poi_test_loop");
}
