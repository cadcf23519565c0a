// The hardware interface (issue 13): the controller reads the simulated
// machine's sensors and writes its command through HardwareInterface, as it
// would a real encoder, camera and amplifier.  Oracle: run_closed_loop, the
// single-process runner, which drives the same machine directly.
#include <gtest/gtest.h>

#include <cmath>
#include <thread>
#include <vector>

#include "poi_motion/control/poi_controller.hpp"
#include "poi_motion/experiment/closed_loop.hpp"
#include "poi_motion/experiment/metrics.hpp"
#include "poi_motion/experiment/scenario.hpp"
#include "poi_motion/experiment/simulated_hardware.hpp"
#include "poi_motion/rt/hardware_interface.hpp"
#include "poi_motion/rt/realtime_loop.hpp"

#include "allocation_counter.hpp"

using namespace poi_motion;

namespace {

const std::string kConfig = std::string(POI_MOTION_SOURCE_DIR) + "/config/";

Scenario full_machine() {
  return parse_scenario("simulation: {machine: full}\ndies: {offsets_um: [20, 15, 10]}\nsensors: {h_vision_ms: 1.0}\n");
}

//! A decorator: what the loop read in each period, and the truth then
//! (the machine's die position before the command moves it).
class Tap final : public HardwareInterface {
 public:
  explicit Tap(SimulatedHardware& hw) : hw_(hw) {}
  void read(std::uint64_t k, SensorReadings& out) noexcept override {
    hw_.read(k, out);
    z_true_m = hw_.die_position_at_read_m();
    for (int i = 0; i < out.frames; ++i) frames.push_back({k, out.frame[static_cast<std::size_t>(i)]});
  }
  void write(const ActuatorCommand& cmd) noexcept override { hw_.write(cmd); }

  struct Seen {
    std::uint64_t k;
    VisionFrame f;
  };
  double z_true_m = 0.0;
  std::vector<Seen> frames;  // reserved by the caller where allocation matters

 private:
  SimulatedHardware& hw_;
};

struct ViaInterface {
  std::vector<DieMetrics> dies;
  EstimatorDiagnostics diagnostics;
  std::array<std::uint64_t, 5> vision_status{};
  std::uint64_t captured = 0, delivered = 0, late = 0, dropped = 0;
};

//! The scenario through the interface: control_period every tick, the dies
//! scored as run_closed_loop scores them.
ViaInterface run_via_interface(const Scenario& sc, std::uint64_t seed, const SimulatedHardwareOptions& opt) {
  PoiController ctl(sc.controller_params());
  ctl.start_job(sc.die_nominals_m());
  SimulatedHardware hw(sc, seed, ctl.roi_request_m(), opt);
  Tap tap(hw);
  const int n = sc.ticks_per_iteration();
  std::vector<double> zt(static_cast<std::size_t>(n)), zh(static_cast<std::size_t>(n));
  ViaInterface out;
  SensorReadings r;
  for (std::int64_t k = 0; k < sc.total_ticks(); ++k) {
    control_period(tap, ctl, static_cast<std::uint64_t>(k), r);
    const std::size_t kk = static_cast<std::size_t>(k % n);
    zt[kk] = tap.z_true_m;
    zh[kk] = ctl.z_hat_m();
    if (kk + 1 == static_cast<std::size_t>(n)) {
      const int die = hw.machine().die();
      const double t_end = static_cast<double>(k + 1) * sc.h_encoder_s;
      out.dies.push_back(compute_die_metrics(zt, zh, hw.machine().die_position_m(die, t_end), sc.target_m,
                                             sc.h_encoder_s));
    }
  }
  out.diagnostics = ctl.estimator().diagnostics();
  out.vision_status = hw.vision_status();
  out.captured = hw.frames_captured();
  out.delivered = hw.frames_delivered();
  out.late = hw.frames_late();
  out.dropped = hw.frames_dropped();
  return out;
}

void expect_same_run(const ViaInterface& v, const RunResult& ref) {
  ASSERT_EQ(v.dies.size(), ref.dies.size());
  for (std::size_t i = 0; i < ref.dies.size(); ++i) {
    EXPECT_EQ(v.dies[i].sse_m, ref.dies[i].sse_m) << "die " << i + 1;
    EXPECT_EQ(v.dies[i].mae_m, ref.dies[i].mae_m) << "die " << i + 1;
    if (std::isnan(ref.dies[i].st_s)) {
      EXPECT_TRUE(std::isnan(v.dies[i].st_s)) << "die " << i + 1;
    } else {
      EXPECT_EQ(v.dies[i].st_s, ref.dies[i].st_s) << "die " << i + 1;
    }
  }
  EXPECT_EQ(v.diagnostics.frames_fused, ref.diagnostics.frames_fused);
  EXPECT_EQ(v.diagnostics.frames_gated, ref.diagnostics.frames_gated);
  EXPECT_GT(v.diagnostics.frames_fused, 0u);
  EXPECT_EQ(v.diagnostics.encoder_gated, 0u) << "the encoder gate fired on the machine's own motion";
}

}  // namespace

// GIVEN scenario 1 on the synthetic machine WHEN the controller runs it
// through the hardware interface THEN every die's SSE, MAE and settling time
// and the frames fused are run_closed_loop's, bit for bit.
TEST(SimulatedHardware, SyntheticMachineIsTheSingleProcessRunBitForBit) {
  const Scenario sc = load_scenario(kConfig + "scenario1_hv1.yaml");
  RunOptions o;
  o.seed = 3;
  const RunResult ref = run_closed_loop(sc, o);
  const ViaInterface v = run_via_interface(sc, 3, {});
  expect_same_run(v, ref);
  EXPECT_EQ(v.dropped, 0u);
  EXPECT_EQ(v.late, 0u);
}

// GIVEN the full machine (ODE table, rendered frames, the die localiser)
// WHEN the frames are rendered and located on the vision thread and the loop
// waits for each by its release tick THEN the run is run_closed_loop's bit
// for bit (the rendering takes the same draws, on another thread), and so it
// is with the frames rendered on the loop thread.
TEST(SimulatedHardware, FullMachineWithItsVisionThreadIsTheSingleProcessRunBitForBit) {
  const Scenario sc = full_machine();
  RunOptions o;
  o.seed = 2;
  const RunResult ref = run_closed_loop(sc, o);
  SimulatedHardwareOptions threaded;
  threaded.wait_for_vision = true;
  const ViaInterface v = run_via_interface(sc, 2, threaded);
  expect_same_run(v, ref);
  EXPECT_EQ(v.vision_status, ref.vision_status);
  EXPECT_EQ(v.late, 0u);
  EXPECT_EQ(v.dropped, 0u);
  EXPECT_EQ(v.delivered, ref.vision_status[0]);  // every located frame reached the controller

  SimulatedHardwareOptions inline_vision;
  inline_vision.vision_thread = false;
  const ViaInterface w = run_via_interface(sc, 2, inline_vision);
  expect_same_run(w, ref);
  EXPECT_EQ(w.vision_status, ref.vision_status);
}

// GIVEN the full machine with its vision thread (which allocates as it
// likes) WHEN the loop thread runs the second die's periods (read, tick,
// write) THEN the loop thread allocates nothing; the learning at the die
// change is outside the count.
TEST(SimulatedHardware, LoopThreadAllocatesNothing) {
  const Scenario sc = full_machine();
  PoiController ctl(sc.controller_params());
  ctl.start_job(sc.die_nominals_m());
  SimulatedHardwareOptions opt;
  opt.wait_for_vision = true;  // yields while it waits: no allocation either
  SimulatedHardware hw(sc, 1, ctl.roi_request_m(), opt);
  const int n = sc.ticks_per_iteration();
  SensorReadings r;
  std::uint64_t k = 0;
  for (; k < static_cast<std::uint64_t>(n) + 1; ++k) control_period(hw, ctl, k, r);
  g_allocations = 0;
  g_counted_thread = std::this_thread::get_id();
  g_counting = true;
  for (; k < 2 * static_cast<std::uint64_t>(n); ++k) control_period(hw, ctl, k, r);
  g_counting = false;
  g_counted_thread = std::thread::id{};
  EXPECT_EQ(g_allocations.load(), 0);
  EXPECT_GT(hw.frames_delivered(), 40u);  // the frames of the die did arrive
}

// GIVEN the full machine on the real-time loop at 8 kHz in wall-clock time,
// the vision thread free-running beside it WHEN three dies run THEN every
// frame the controller received carries its capture stamp (on the camera's
// 1 ms grid) and reached the loop no earlier than the camera's delay after
// it; every captured frame was delivered, counted as lost, not located, or
// was still in flight at the end (at most the queue), exactly.  No timing threshold: a slow
// vision thread shows as late frames, counted.
TEST(SimulatedHardware, VisionThreadBesideTheRealtimeLoopKeepsCaptureStamps) {
  const Scenario sc = full_machine();
  PoiController ctl(sc.controller_params());
  ctl.start_job(sc.die_nominals_m());
  SimulatedHardware hw(sc, 4, ctl.roi_request_m());
  Tap tap(hw);
  tap.frames.reserve(4096);
  struct Ctx {
    PoiController& ctl;
    Tap& tap;
    SensorReadings r;
  } ctx{ctl, tap, {}};
  RealtimeOptions ro;
  ro.period_s = sc.h_encoder_s;
  ro.periods = static_cast<std::uint64_t>(sc.total_ticks());
  ro.lock_memory = false;
  RealtimeLoop loop(ro);
  loop.run(
      [](void* c, std::uint64_t k, double) {
        Ctx& x = *static_cast<Ctx*>(c);
        control_period(x.tap, x.ctl, k, x.r);
        return true;
      },
      &ctx);
  ASSERT_EQ(loop.ticks(), ro.periods);
  const double h = sc.h_encoder_s;
  const std::int64_t hv = std::llround(sc.h_vision_s / h), tau = std::llround(sc.tau_vision_s / h);
  ASSERT_FALSE(tap.frames.empty());
  for (const Tap::Seen& s : tap.frames) {
    const double capture_tick = s.f.capture_s / h;
    const std::int64_t ct = std::llround(capture_tick);
    EXPECT_NEAR(capture_tick, static_cast<double>(ct), 1e-6);
    EXPECT_EQ(ct % hv, 0) << "capture at tick " << ct;
    EXPECT_GE(static_cast<std::int64_t>(s.k), ct + tau) << "a frame delivered before the camera's delay";
  }
  const std::uint64_t in_flight = hw.finish();  // the loop has stopped: what was still on its way
  const std::array<std::uint64_t, 5> st = hw.vision_status();
  const std::uint64_t located = st[0], not_located = st[1] + st[2] + st[3] + st[4];
  EXPECT_EQ(hw.frames_delivered(), tap.frames.size());
  EXPECT_EQ(hw.frames_captured(), hw.frames_delivered() + hw.frames_dropped() + not_located + in_flight);
  EXPECT_LE(in_flight, 64u);
  EXPECT_LE(hw.frames_delivered() + in_flight, located);
  std::printf("%llu frames captured, %llu delivered (%llu late), %llu dropped, %llu not located; longest render + "
              "locate %.0f us; loop misses %llu\n",
              static_cast<unsigned long long>(hw.frames_captured()),
              static_cast<unsigned long long>(hw.frames_delivered()),
              static_cast<unsigned long long>(hw.frames_late()),
              static_cast<unsigned long long>(hw.frames_dropped()), static_cast<unsigned long long>(not_located),
              hw.vision_max_s() * 1e6, static_cast<unsigned long long>(loop.misses()));
}
