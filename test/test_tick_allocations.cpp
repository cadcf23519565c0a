// The control tick (estimator + PID + feedforward) must not touch the heap:
// every operator new between the markers is counted.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "poi_motion/experiment/closed_loop.hpp"
#include "poi_motion/experiment/scenario.hpp"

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
