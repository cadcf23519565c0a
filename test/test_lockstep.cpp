// The lock-step schedule and the run lifecycle of the simulators, without ROS:
// the start handshake (all peers, a degraded start, giving up), the tick
// schedule (acks before the encoder, the command of the tick in flight only,
// the ack timeout, pacing), the release queue and the end of the run.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "poi_motion/sim/lockstep.hpp"
#include "poi_motion/validation.hpp"

namespace {

using poi_motion::LockstepScheduler;
using poi_motion::ReleaseQueue;
using poi_motion::RunLifecycle;
using Advance = LockstepScheduler::Advance;
using Command = LockstepScheduler::Command;

TEST(RunLifecycle, StartsWhenEveryPeerIsThere) {
  RunLifecycle l(10.0, 60.0, 0.5);
  l.add_peer("the controller", true);
  l.add_peer("the vision node", false);
  l.begin(100.0);
  EXPECT_EQ(l.poll_start({false, true}, 100.1), RunLifecycle::Start::kWait);
  EXPECT_EQ(l.missing(), "the controller");
  EXPECT_EQ(l.poll_start({true, false}, 100.2), RunLifecycle::Start::kWait);
  EXPECT_EQ(l.missing(), "the vision node");
  EXPECT_EQ(l.phase(), RunLifecycle::Phase::kWaitingForPeers);
  EXPECT_EQ(l.poll_start({true, true}, 100.3), RunLifecycle::Start::kStart);
  EXPECT_EQ(l.phase(), RunLifecycle::Phase::kRunning);
  EXPECT_DOUBLE_EQ(l.started_at_s(), 100.3);
  // Once running, more polls change nothing.
  EXPECT_EQ(l.poll_start({false, false}, 200.0), RunLifecycle::Start::kWait);
  EXPECT_EQ(l.phase(), RunLifecycle::Phase::kRunning);
}

TEST(RunLifecycle, AfterTheTimeoutStartsWithoutOptionalPeersOrGivesUp) {
  RunLifecycle a(10.0, 60.0, 0.5);
  a.add_peer("the controller", true);
  a.add_peer("the vision node", false);
  a.begin(0.0);
  EXPECT_EQ(a.poll_start({true, false}, 9.99), RunLifecycle::Start::kWait);
  EXPECT_EQ(a.poll_start({true, false}, 10.0), RunLifecycle::Start::kStartWithout);
  EXPECT_EQ(a.missing(), "the vision node");
  EXPECT_EQ(a.phase(), RunLifecycle::Phase::kRunning);

  RunLifecycle b(10.0, 60.0, 0.5);
  b.add_peer("the controller", true);
  b.add_peer("the evaluator", false);
  b.begin(0.0);
  EXPECT_EQ(b.poll_start({false, false}, 10.5), RunLifecycle::Start::kGiveUp);
  EXPECT_EQ(b.missing(), "the controller, the evaluator");
  EXPECT_EQ(b.phase(), RunLifecycle::Phase::kDone);
}

TEST(RunLifecycle, PollStartRefusesAWrongPeerCount) {
  RunLifecycle l(1.0, 1.0, 0.0);
  l.add_peer("a", true);
  l.begin(0.0);
  EXPECT_THROW(l.poll_start({true, true}, 0.0), poi_motion::ConfigError);
}

TEST(RunLifecycle, EndWaitsForTheGraceAndEveryCloser) {
  RunLifecycle l(1.0, 60.0, 0.5);
  l.add_peer("c", true);
  const std::size_t bag = l.add_closer("the recorder (recorder/closed)");
  const std::size_t eval = l.add_closer("the evaluator (sim/evaluation_done)");
  l.begin(0.0);
  ASSERT_EQ(l.poll_start({true}, 0.0), RunLifecycle::Start::kStart);
  EXPECT_EQ(l.poll_end(1.0), RunLifecycle::End::kWait);  // not finished yet
  l.finish(10.0);
  EXPECT_EQ(l.phase(), RunLifecycle::Phase::kFinishing);
  l.closed(bag);
  l.closed(eval);
  EXPECT_EQ(l.poll_end(10.4), RunLifecycle::End::kWait);  // the grace period
  EXPECT_EQ(l.poll_end(10.5), RunLifecycle::End::kShutdown);
  EXPECT_EQ(l.phase(), RunLifecycle::Phase::kDone);
}

TEST(RunLifecycle, EndGivesUpOnAMissingCloserAfterTheCloseTimeout) {
  RunLifecycle l(1.0, 60.0, 0.5);
  l.add_peer("c", true);
  l.add_closer("the recorder");
  const std::size_t eval = l.add_closer("the evaluator");
  l.begin(0.0);
  l.poll_start({true}, 0.0);
  l.finish(0.0);
  l.closed(eval);
  EXPECT_EQ(l.poll_end(1.0), RunLifecycle::End::kWait);
  EXPECT_EQ(l.missing(), "the recorder");
  EXPECT_EQ(l.poll_end(59.9), RunLifecycle::End::kWait);
  EXPECT_EQ(l.poll_end(60.0), RunLifecycle::End::kTimedOut);
  EXPECT_EQ(l.missing(), "the recorder");
  EXPECT_EQ(l.phase(), RunLifecycle::Phase::kDone);
  EXPECT_EQ(l.poll_end(61.0), RunLifecycle::End::kShutdown);  // repeats are harmless
}

TEST(RunLifecycle, RefusesNegativeTimeouts) {
  EXPECT_THROW(RunLifecycle(-1.0, 1.0, 1.0), poi_motion::ConfigError);
  EXPECT_THROW(RunLifecycle(1.0, -1.0, 1.0), poi_motion::ConfigError);
  EXPECT_THROW(RunLifecycle(1.0, 1.0, -1.0), poi_motion::ConfigError);
}

TEST(LockstepScheduler, EachTickPublishesItsEncoderAndTakesOnlyItsOwnCommand) {
  LockstepScheduler s(3, 0.5, 1.25e-4);
  s.start(0.0);
  EXPECT_EQ(s.command(0), Command::kStale);  // nothing is out yet
  for (std::int64_t k = 0; k < 3; ++k) {
    s.begin_tick(k);
    EXPECT_EQ(s.command(static_cast<std::uint64_t>(k)), Command::kStale) << "before its encoder";
    ASSERT_EQ(s.advance(0.0), Advance::kPublishEncoder);
    EXPECT_EQ(s.phase(), LockstepScheduler::Phase::kWaitingForCommand);
    EXPECT_EQ(s.advance(0.0), Advance::kWait) << "one encoder per tick";
    EXPECT_EQ(s.command(static_cast<std::uint64_t>(k + 1)), Command::kStale);
    if (k > 0) {
      EXPECT_EQ(s.command(static_cast<std::uint64_t>(k - 1)), Command::kStale);
    }
    EXPECT_EQ(s.command(1ULL << 63), Command::kStale);
    EXPECT_EQ(s.command(static_cast<std::uint64_t>(k)), k == 2 ? Command::kLastTick : Command::kApply);
    EXPECT_EQ(s.command(static_cast<std::uint64_t>(k)), Command::kStale) << "a repeat";
  }
  EXPECT_EQ(s.phase(), LockstepScheduler::Phase::kDone);
  EXPECT_EQ(s.stats().ticks_done, 3u);
  EXPECT_EQ(s.stats().stale_commands, 1u + 3u * 4u + 2u);
}

TEST(LockstepScheduler, TheEncoderWaitsForEveryReleasedMeasurementsAck) {
  LockstepScheduler s(10, 0.5, 1e-3);
  s.start(0.0);
  s.begin_tick(0);
  s.require_acks(2);
  EXPECT_EQ(s.outstanding(), 2u);
  EXPECT_EQ(s.advance(0.0), Advance::kArmAckTimer);
  EXPECT_EQ(s.advance(0.01), Advance::kWait) << "armed once per wait";
  s.acked(1);
  EXPECT_EQ(s.advance(0.02), Advance::kWait);
  s.acked(0);  // lower counts are ignored
  EXPECT_EQ(s.outstanding(), 1u);
  s.acked(2);
  EXPECT_EQ(s.advance(0.03), Advance::kPublishEncoder);
  EXPECT_EQ(s.stats().ack_waits, 1u);
  EXPECT_EQ(s.stats().late_measurements, 0u);
  // A stale expiry of that wait writes nothing off.
  EXPECT_EQ(s.ack_timeout(0.6), 0u);
  EXPECT_EQ(s.command(0), Command::kApply);
  // Acks ahead of the requirement (the vision node counts what it reported) let it pass.
  s.begin_tick(1);
  s.acked(5);
  s.require_acks(4);
  EXPECT_EQ(s.advance(1.0), Advance::kPublishEncoder);
}

TEST(LockstepScheduler, AMissingAckIsWrittenOffAfterTheTimeoutAndCounted) {
  LockstepScheduler s(10, 0.5, 1e-3);
  s.start(0.0);
  s.begin_tick(0);
  s.require_acks(3);
  s.acked(1);
  ASSERT_EQ(s.advance(1.0), Advance::kArmAckTimer);
  EXPECT_EQ(s.ack_timeout(1.2), 0u) << "early expiry (of an earlier wait) is ignored";
  EXPECT_EQ(s.advance(1.3), Advance::kWait);
  EXPECT_EQ(s.ack_timeout(1.5), 2u);
  EXPECT_EQ(s.outstanding(), 0u);
  EXPECT_EQ(s.ack_timeout(2.5), 0u) << "disarmed";
  EXPECT_EQ(s.advance(1.5), Advance::kPublishEncoder);
  EXPECT_EQ(s.stats().late_measurements, 2u);
  // Written off = lost (a killed vision node took them): the peer's count
  // lags by 2 from now on, and the next measurement (number 4) is in when the
  // peer has counted 2 of them.
  ASSERT_EQ(s.command(0), Command::kApply);
  s.begin_tick(1);
  s.require_acks(4);
  EXPECT_EQ(s.advance(2.0), Advance::kArmAckTimer);
  EXPECT_EQ(s.outstanding(), 1u);
  s.acked(2);
  EXPECT_EQ(s.outstanding(), 0u);
  EXPECT_EQ(s.advance(2.1), Advance::kPublishEncoder);
}

TEST(LockstepScheduler, AProbeWrittenOffAtOnceHoldsNothing) {
  // A frame published to a silent vision node is counted lost when it goes
  // out: the encoder does not wait for it.
  LockstepScheduler s(10, 0.5, 1e-3);
  s.start(0.0);
  s.begin_tick(0);
  s.write_off(1);
  s.require_acks(1);
  EXPECT_EQ(s.outstanding(), 0u);
  EXPECT_EQ(s.advance(0.0), Advance::kPublishEncoder);
}

TEST(LockstepScheduler, PacedRunsWaitForTheirWallTime) {
  const double h = 1e-3;
  LockstepScheduler s(100, 0.5, h, /*max_real_time_factor=*/2.0);
  s.start(10.0);
  s.begin_tick(0);
  EXPECT_EQ(s.advance(10.0), Advance::kPublishEncoder);
  ASSERT_EQ(s.command(0), Command::kApply);
  s.begin_tick(40);  // due 40 h / 2 = 20 ms after the start
  ASSERT_EQ(s.advance(10.005), Advance::kArmPaceTimer);
  EXPECT_NEAR(s.pace_delay_s(), 0.015, 1e-12);
  EXPECT_EQ(s.advance(10.006), Advance::kWait) << "the pace timer is armed";
  s.pace_fired();
  EXPECT_EQ(s.advance(10.021), Advance::kPublishEncoder);
}

TEST(LockstepScheduler, RefusesBadSettings) {
  EXPECT_THROW(LockstepScheduler(0, 0.5, 1e-3), poi_motion::ConfigError);
  EXPECT_THROW(LockstepScheduler(10, 0.0, 1e-3), poi_motion::ConfigError);
  EXPECT_THROW(LockstepScheduler(10, 0.5, 0.0), poi_motion::ConfigError);
  EXPECT_THROW(LockstepScheduler(10, 0.5, 1e-3, -1.0), poi_motion::ConfigError);
}

TEST(ReleaseQueue, ReleasesInPushOrderAtTheirTickAndIsBounded) {
  ReleaseQueue<int> q(3);
  EXPECT_TRUE(q.push(5, 1));
  EXPECT_TRUE(q.push(3, 2));  // jitter: released earlier than the one before it
  EXPECT_TRUE(q.push(5, 3));
  EXPECT_FALSE(q.push(6, 4));
  EXPECT_EQ(q.dropped(), 1u);
  std::vector<int> out;
  const auto take = [&out](int v) { out.push_back(v); };
  EXPECT_EQ(q.release(2, take), 0u);
  EXPECT_EQ(q.release(3, take), 1u);
  EXPECT_EQ(out, std::vector<int>({2}));
  EXPECT_EQ(q.release(10, take), 2u);
  EXPECT_EQ(out, std::vector<int>({2, 1, 3}));
  EXPECT_EQ(q.size(), 0u);
  EXPECT_TRUE(q.push(11, 4));
}

}  // namespace
