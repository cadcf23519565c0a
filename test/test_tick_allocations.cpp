// The control tick (estimator + PID + feedforward) must not touch the heap:
// every operator new between the markers is counted.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <string>
#include <cstdlib>
#include <new>

#include "poi_motion/experiment/closed_loop.hpp"
#include "poi_motion/experiment/scenario.hpp"
#include "poi_motion/experiment/simulated_hardware.hpp"
#include "poi_motion/rt/hardware_interface.hpp"
#include "poi_motion/validation.hpp"

#include "allocation_counter.hpp"

using namespace poi_motion;

namespace {
long count_tick_allocations(const std::string& fusion, const std::string& bias) {
  const Scenario sc = parse_scenario("estimator: {fusion: " + fusion + ", bias: " + bias + "}\n");
  PoiController ctl(sc.controller_params());
  ctl.begin_die(0.0);
  double z = 0.0;
  for (int k = 0; k < 50; ++k) ctl.tick(z);  // warm up outside the count
  ctl.begin_die(-220e-6);                    // learning happens here, between iterations
  g_allocations = 0;
  g_counting = true;
  for (int k = 50; k < 450; ++k) {
    if (k % 8 == 7) ctl.push_vision({(k - 7) * sc.h_encoder_s, z + 20e-6});
    if (k % 97 == 0) ctl.push_vision({std::nan(""), 0.0});  // rejected samples too
    z += 1e-8;
    ctl.tick(z);
  }
  g_counting = false;
  return g_allocations.load();
}
}  // namespace

TEST(TickAllocations, ControlTickAllocatesNothing) {
  EXPECT_EQ(count_tick_allocations("repropagate", "augmented"), 0);
  EXPECT_EQ(count_tick_allocations("larsen", "augmented"), 0);
  EXPECT_EQ(count_tick_allocations("larsen", "threshold"), 0);
  EXPECT_EQ(count_tick_allocations("repropagate", "none"), 0);
}

TEST(TickAllocations, CounterSeesAllocations) {
  // The instrument itself works: a vector that grows is counted.
  g_allocations = 0;
  g_counting = true;
  std::vector<int>* v = new std::vector<int>(100);
  g_counting = false;
  delete v;
  EXPECT_GE(g_allocations.load(), 2);
}

// GIVEN a controller with room for jobs of 1000 dies WHEN a valid job of 60
// dies starts (as the ROS controller's real-time loop starts a goal's job)
// THEN nothing is allocated; a bad job is still refused with its field named.
TEST(TickAllocations, StartingAReservedJobAllocatesNothing) {
  const Scenario sc = parse_scenario("");
  PoiController ctl(sc.controller_params());
  ctl.reserve_job(1000);
  const std::vector<double> job(60, -220e-6);
  g_allocations = 0;
  g_counting = true;
  ctl.start_job(job);
  g_counting = false;
  EXPECT_EQ(g_allocations.load(), 0);
  EXPECT_EQ(ctl.job_size(), 60u);
  try {
    ctl.start_job({0.0, std::nan("")});
    FAIL() << "a non-finite die was taken";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("job.dies[1].nominal_m"), std::string::npos) << e.what();
  }
}

// GIVEN scenario 1's controller closing the loop on the synthetic machine
// (through the hardware interface) WHEN it moves on to the next die, which is
// when the basis-function ILC learns from the iteration just run (the
// filter's errors, the default) THEN that period allocates nothing either,
// and the learning did change theta.
TEST(TickAllocations, LearningBetweenDiesAllocatesNothing) {
  const Scenario sc = parse_scenario("dies: {offsets_um: [20, 15, 10]}\n");
  PoiController ctl(sc.controller_params());
  ctl.start_job(sc.die_nominals_m());
  SimulatedHardware hw(sc, 1, ctl.roi_request_m());
  SensorReadings r;
  const std::uint64_t n = static_cast<std::uint64_t>(sc.ticks_per_iteration());
  std::uint64_t k = 0;
  for (; k < n; ++k) control_period(hw, ctl, k, r);  // die 1
  const BasisFunctionIlc::Theta before = ctl.ilc().theta();
  g_allocations = 0;
  g_counting = true;
  control_period(hw, ctl, k, r);  // die 2 begins: the learning step
  g_counting = false;
  EXPECT_EQ(g_allocations.load(), 0);
  EXPECT_EQ(ctl.current_die(), 1);
  EXPECT_EQ(ctl.learning_skipped(), 0u);
  EXPECT_NE(ctl.ilc().theta(), before) << "no learning happened at the die change";
}
