// One control tick of poi_motion (estimator + PID + feedforward), per
// estimator setting, and the estimator alone in its worst tick (a frame
// arrives every tick and is re-propagated over tau_v = 7 samples).  The
// modelled_camera rows carry the camera's bridge as two more states (the
// 5-state filter of the faithful camera: mode on the force, its floor, the
// jitter); the others run the 3-state arithmetic.
//   install/poi_motion/lib/poi_motion/bench_tick --benchmark_repetitions=5
#include <benchmark/benchmark.h>

#include "poi_motion/experiment/closed_loop.hpp"
#include "poi_motion/experiment/scenario.hpp"

using namespace poi_motion;

namespace {

Scenario scenario(const char* fusion, const char* bias, const char* extra = "") {
  return parse_scenario(std::string("estimator: {fusion: ") + fusion + ", bias: " + bias + extra + "}\n");
}

constexpr const char* kModelledCamera =
    ", camera_mode_nm_per_n: 45, camera_mode_floor_um: 0.3, vision_jitter_us: 10";

// A camera frame every 8 ticks with 7 ticks of delay, as in the seed.
void controller_tick(benchmark::State& state, const char* fusion, const char* bias, const char* extra = "") {
  const Scenario sc = scenario(fusion, bias, extra);
  PoiController ctl(sc.controller_params());
  ctl.begin_die(0.0);
  double z = 0.0;
  std::int64_t k = 0;
  for (auto _ : state) {
    if (k % 8 == 7) ctl.push_vision({static_cast<double>(k - 7) * sc.h_encoder_s, z + 20e-6});
    z += 1e-9;
    benchmark::DoNotOptimize(ctl.tick(z));
    ++k;
  }
  state.SetItemsProcessed(state.iterations());
}

void estimator_tick(benchmark::State& state, const char* fusion, bool every_tick_arrival) {
  const Scenario sc = scenario(fusion, "augmented");
  MultiRateKalmanFilter kf(sc.estimator);
  std::int64_t k = 0;
  double z = 0.0;
  for (auto _ : state) {
    if (k >= 7 && (every_tick_arrival ? (fusion[0] == 'r' || k % 8 == 7) : k % 8 == 7)) {
      kf.push_vision({static_cast<double>(k - 7) * sc.h_encoder_s, z + 20e-6});
    }
    z += 1e-9;
    kf.tick(1.0, z);
    benchmark::DoNotOptimize(kf.state());
    ++k;
  }
  state.SetItemsProcessed(state.iterations());
}

}  // namespace

BENCHMARK_CAPTURE(controller_tick, repropagate_augmented, "repropagate", "augmented");
BENCHMARK_CAPTURE(controller_tick, larsen_augmented, "larsen", "augmented");
BENCHMARK_CAPTURE(controller_tick, larsen_threshold_paper, "larsen", "threshold");
BENCHMARK_CAPTURE(controller_tick, encoder_only, "repropagate", "none");
BENCHMARK_CAPTURE(controller_tick, repropagate_modelled_camera, "repropagate", "augmented", kModelledCamera);
BENCHMARK_CAPTURE(controller_tick, larsen_modelled_camera, "larsen", "augmented", kModelledCamera);
BENCHMARK_CAPTURE(estimator_tick, repropagate_frame_every_8, "repropagate", false);
BENCHMARK_CAPTURE(estimator_tick, repropagate_frame_every_tick_worst, "repropagate", true);
BENCHMARK_CAPTURE(estimator_tick, larsen_frame_every_8, "larsen", false);

BENCHMARK_MAIN();
