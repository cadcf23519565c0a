// The supervisor in the closed loop (run_closed_loop, the code poi_run and the
// ROS controller run): silent on the scenarios we promise numbers for, and a
// fault instead of a runaway when the estimator is fed garbage.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "poi_motion/control/poi_controller.hpp"
#include "poi_motion/experiment/closed_loop.hpp"
#include "poi_motion/experiment/scenario.hpp"
#include "poi_motion/experiment/simulated_hardware.hpp"
#include "poi_motion/experiment/simulated_machine.hpp"
#include "poi_motion/rt/hardware_interface.hpp"
#include "poi_motion/validation.hpp"

using namespace poi_motion;

namespace {

const std::string kConfig = std::string(POI_MOTION_SOURCE_DIR) + "/config/";

//! 40 dies, the seed's pitch, offsets in [-9, 9] um (streets of 14 and 32 um).
std::string forty_dies() {
  std::ostringstream o;
  o << "dies: {offsets_um: [";
  for (int i = 0; i < 40; ++i) o << (i ? ", " : "") << ((i * 6) % 18) - 9;
  o << "]}\n";
  return o.str();
}

std::string parse_scenario_error(const std::string& yaml) {
  try {
    parse_scenario("dies: {offsets_um: [0]}\n" + yaml);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

RunResult run(const Scenario& sc, std::uint64_t seed, bool series = false) {
  RunOptions o;
  o.seed = seed;
  o.record_series = series;
  return run_closed_loop(sc, o);
}

}  // namespace

TEST(SupervisedLoop, NoFaultAndNothingSkippedOnThePromisedScenarios) {
  // The four scenario files, 10 seeds each: the supervisor never faults and
  // every iteration is learned from (the golden numbers depend on it).
  for (const char* f : {"scenario1_hv1.yaml", "scenario1_hv8.yaml", "scenario2_hv1.yaml", "scenario2_hv8.yaml"}) {
    const Scenario sc = load_scenario(kConfig + f);
    for (std::uint64_t seed = 1; seed <= 10; ++seed) {
      const RunResult r = run(sc, seed);
      EXPECT_EQ(r.first_fault_tick, -1) << f << " seed " << seed << ": " << to_string(r.supervisor_reason);
      EXPECT_NE(r.supervisor_state, SupervisorState::kFault) << f << " seed " << seed;
      EXPECT_EQ(r.learning_skipped, 0u) << f << " seed " << seed;
      EXPECT_EQ(r.updates_refused, 0u) << f << " seed " << seed;
      EXPECT_EQ(r.diagnostics.encoder_gated, 0u) << f << " seed " << seed << ": the encoder gate fired on motion";
    }
  }
}

TEST(SupervisedLoop, GatingOffWithOutliersEndsInAFaultNotARunaway) {
  // Issue 12's case: gating off and 5 % of the frames from the neighbouring
  // die.  Fused outliers drive the estimator's NIS window mean far past its
  // fault level: the supervisor latches, holds the table on the encoder and
  // the job waits; nothing is learned from the corrupted iteration.
  const Scenario sc = parse_scenario(forty_dies() +
                                     "sensors: {outlier_probability: 0.05}\n"
                                     "estimator: {gating: false}\n");
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    const RunResult r = run(sc, seed, /*series=*/true);
    ASSERT_GE(r.first_fault_tick, 0) << "seed " << seed;
    EXPECT_EQ(r.supervisor_reason, SupervisorReason::kEstimatorDiverged) << to_string(r.supervisor_reason);
    EXPECT_EQ(r.supervisor_state, SupervisorState::kStopped) << "the hold completes";
    // The table stays near die 1's move (it would travel 8.6 mm for 40 dies;
    // without the supervisor the learning ran away to 10 cm).
    double worst = 0.0;
    for (const TickRecord& t : r.series) {
      const double table_m = t.z_encoder_die_m + (t.die - 1) * sc.pitch_m;
      worst = std::max(worst, std::fabs(table_m));
    }
    EXPECT_LT(worst, 0.5e-3) << "seed " << seed;
    // No update after the fault (no die begins), and the ones before it are
    // sane: without the supervisor the basis ILC learned k_v = 2e6 N s/m and
    // k_s = 2e7 N/m from such iterations.
    ASSERT_FALSE(r.theta.empty());
    for (const BasisFunctionIlc::Theta& th : r.theta) {
      EXPECT_LT(std::fabs(th(2)), 1e3) << "seed " << seed << ": k_v";
      EXPECT_LT(std::fabs(th(4)), 1e4) << "seed " << seed << ": k_s";
    }
    // r.theta has the feedforward of every iteration of the machine's clock.
    const std::size_t fault_iteration = static_cast<std::size_t>(r.first_fault_tick / sc.ticks_per_iteration());
    for (std::size_t i = fault_iteration; i < r.theta.size(); ++i) {
      EXPECT_EQ(r.theta[i], r.theta[fault_iteration]) << "seed " << seed << ": an update after the fault";
    }
    // The command stays finite and within the force limit throughout.
    for (const TickRecord& t : r.series) {
      ASSERT_TRUE(std::isfinite(t.u_n));
      ASSERT_LE(std::fabs(t.u_n), sc.supervisor.force_max_n);
    }
  }
}

// GIVEN a camera that reports the neighbouring die in every frame (the
// localiser locked onto the wrong die: the failure issue 12 saw with dies of
// 195 um at 220 um, which the street check and the tied die size now rule
// out on our localiser) WHEN the job runs with learning on THEN no runaway:
// the gate rejects the frames, the slip detector does not follow them
// (slip_max), the table stays within a pitch of its moves, the supervisor
// is not ok (vision lost or the estimate against the encoder off), and the
// basis ILC learns nothing wild.
TEST(SupervisedLoop, ACameraOnTheWrongDieEndsWithoutARunaway) {
  const Scenario sc = parse_scenario(forty_dies() + "sensors: {outlier_probability: 1.0}\n");
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    const RunResult r = run(sc, seed, /*series=*/true);
    std::printf("[ measured ] seed %llu: state %s, reason %s, first fault tick %lld, value %.1f um, fused %llu, "
                "gated %llu, learning skipped %llu\n",
                static_cast<unsigned long long>(seed), to_string(r.supervisor_state), to_string(r.supervisor_reason),
                static_cast<long long>(r.first_fault_tick), r.supervisor_value * 1e6,
                static_cast<unsigned long long>(r.diagnostics.frames_fused),
                static_cast<unsigned long long>(r.diagnostics.frames_gated),
                static_cast<unsigned long long>(r.learning_skipped));
    // The camera follows a neighbour: the offset estimate passes 100 um and
    // the supervisor faults (before, the job went on, dies placed a pitch off).
    ASSERT_GE(r.first_fault_tick, 0) << "seed " << seed;
    EXPECT_EQ(r.supervisor_reason, SupervisorReason::kOffsetImplausible) << to_string(r.supervisor_reason);
    EXPECT_GT(std::fabs(r.supervisor_value), sc.supervisor.offset_max_m);
    // The table: no further than the dies begun before the fault took it
    // (a pitch each), and it holds there.
    const double dies_begun = static_cast<double>(r.first_fault_tick / sc.ticks_per_iteration() + 1);
    double worst = 0.0;
    for (const TickRecord& t : r.series) worst = std::max(worst, std::fabs(t.z_encoder_die_m + (t.die - 1) * sc.pitch_m));
    EXPECT_LT(worst, (dies_begun + 0.5) * sc.pitch_m) << "seed " << seed;
    // Nothing learned from such iterations (most frames gated).
    for (const BasisFunctionIlc::Theta& th : r.theta) EXPECT_EQ(th, r.theta.front()) << "seed " << seed;
  }
}

// GIVEN the fault above WHEN the operator resets it THEN the filter acquires
// the offset afresh (mean 0): the supervisor is ok again and the offset
// estimate is back within its window.
TEST(SupervisedLoop, AResetAfterTheWrongDieAcquiresTheOffsetAfresh) {
  // The encoder here reads 0 whatever the force: a stalled axis, which the
  // encoder gate would fault on first (AStalledAxisFaultsAsAnImplausibleEncoder).
  Scenario sc = parse_scenario("dies: {offsets_um: [0, 0, 0, 0, 0, 0, 0, 0]}\nestimator: {encoder_gate_um: 0}\n");
  PoiController ctl(sc.controller_params());
  ctl.start_job(sc.die_nominals_m());
  double z = 0.0;
  // A neighbour's frames, fed as if the camera saw them, after a few good ones.
  for (int k = 0; k < 4000 && ctl.supervisor().state() != SupervisorState::kFault &&
                  ctl.supervisor().state() != SupervisorState::kStopped;
       ++k) {
    if (k % 8 == 0) ctl.push_measurement(k * sc.h_encoder_s, ctl.roi_request_m() + (k > 400 ? 150e-6 : 0.0));
    ctl.tick(z);
  }
  ASSERT_TRUE(ctl.supervisor().state() == SupervisorState::kFault ||
              ctl.supervisor().state() == SupervisorState::kStopped);
  ASSERT_EQ(ctl.supervisor().reason(), SupervisorReason::kOffsetImplausible);
  for (int k = 0; k < 200; ++k) ctl.tick(z);  // the hold
  ASSERT_TRUE(ctl.reset_fault());
  for (int k = 0; k < 16; ++k) ctl.tick(z);
  EXPECT_LT(std::fabs(ctl.estimator().poi_offset_m()), 1e-6);
  EXPECT_TRUE(ctl.supervisor().state() == SupervisorState::kOk ||
              ctl.supervisor().state() == SupervisorState::kDegraded);
}

namespace {

//! The machine's encoder with a fault: from tick `from` for `ticks` ticks
//! (< 0: for good) the reading is off by `offset_m` (a burst on the link, a
//! read-head glitch, a re-referenced scale); `nan_instead` reads NaN there.
class FaultyEncoder final : public HardwareInterface {
 public:
  FaultyEncoder(SimulatedHardware& hw, std::uint64_t from, std::int64_t ticks, double offset_m, bool nan_instead)
      : hw_(hw), from_(from), ticks_(ticks), offset_m_(offset_m), nan_(nan_instead) {}
  void read(std::uint64_t k, SensorReadings& out) noexcept override {
    hw_.read(k, out);
    table_m = out.encoder_m;
    if (k >= from_ && (ticks_ < 0 || k < from_ + static_cast<std::uint64_t>(ticks_))) {
      out.encoder_m = nan_ ? std::numeric_limits<double>::quiet_NaN() : out.encoder_m + offset_m_;
    }
  }
  void write(const ActuatorCommand& cmd) noexcept override { hw_.write(cmd); }
  double table_m = 0.0;  //!< the true encoder reading of the last period

 private:
  SimulatedHardware& hw_;
  std::uint64_t from_;
  std::int64_t ticks_;
  double offset_m_;
  bool nan_;
};

struct FaultRun {
  std::vector<double> z_hat;  //!< every tick's estimate
  std::uint64_t gated = 0, reanchors = 0, faults = 0;
  double worst_table_m = 0.0;  //!< max |true encoder reading|
};

FaultRun run_with_encoder_fault(const Scenario& sc, std::uint64_t from, std::int64_t ticks, double offset_m,
                                bool nan_instead, std::int64_t reset_after_ticks = -1) {
  PoiController ctl(sc.controller_params());
  ctl.start_job(sc.die_nominals_m());
  SimulatedHardware hw(sc, 5, ctl.roi_request_m(), {});
  FaultyEncoder enc(hw, from, ticks, offset_m, nan_instead);
  FaultRun out;
  SensorReadings r;
  std::int64_t in_fault = 0;
  for (std::int64_t k = 0; k < sc.total_ticks(); ++k) {
    control_period(enc, ctl, static_cast<std::uint64_t>(k), r);
    out.z_hat.push_back(ctl.z_hat_m());
    out.worst_table_m = std::max(out.worst_table_m, std::fabs(enc.table_m));
    const SupervisorState st = ctl.supervisor().state();
    const bool halted = st == SupervisorState::kFault || st == SupervisorState::kStopped;
    in_fault = halted ? in_fault + 1 : 0;
    if (in_fault == 1) ++out.faults;
    if (reset_after_ticks >= 0 && in_fault > reset_after_ticks) ctl.reset_fault();  // the operator
  }
  out.gated = ctl.estimator().diagnostics().encoder_gated;
  out.reanchors = ctl.estimator().diagnostics().encoder_reanchors;
  return out;
}

}  // namespace

// GIVEN a single encoder sample 5 mm off in the middle of a move (inside the
// travel window, so plausible to the range checks: the attack catalogue's
// enc_pos_step_5mm) WHEN the loop runs THEN the filter's plausibility gate
// refuses it: no fault, and the run is the run with that sample missing, bit
// for bit.  Without the gate the same glitch ends in a supervisor fault (it
// had thrown the estimated velocity past its limit and the offset estimate
// 215 um off, and the reset had faulted again).
TEST(SupervisedLoop, AnEncoderGlitchIsGatedAsMissingNotAFault) {
  const Scenario sc = parse_scenario(forty_dies());
  const std::uint64_t k0 = 2 * sc.ticks_per_iteration() + 60;  // die 3, accelerating
  const FaultRun glitch = run_with_encoder_fault(sc, k0, 1, 5e-3, false);
  const FaultRun missing = run_with_encoder_fault(sc, k0, 1, 0.0, true);
  EXPECT_EQ(glitch.gated, 1u);
  EXPECT_EQ(glitch.faults, 0u);
  EXPECT_EQ(missing.gated, 0u);
  ASSERT_EQ(glitch.z_hat.size(), missing.z_hat.size());
  for (std::size_t k = 0; k < glitch.z_hat.size(); ++k) ASSERT_EQ(glitch.z_hat[k], missing.z_hat[k]) << "tick " << k;
  // A burst of 5 glitches (within the 8 ticks the supervisor tolerates missing).
  const FaultRun burst = run_with_encoder_fault(sc, k0, 5, -40e-6, false);
  EXPECT_EQ(burst.gated, 5u);
  EXPECT_EQ(burst.faults, 0u);
  // The same glitch without the gate: a fault (the oracle that the test can fail).
  Scenario off = sc;
  off.estimator.encoder_gate_m = 0.0;
  const FaultRun ungated = run_with_encoder_fault(off, k0, 1, 5e-3, false);
  EXPECT_EQ(ungated.gated, 0u);
  EXPECT_GE(ungated.faults, 1u);
}

// GIVEN an encoder whose reading jumps by 50 um for good (a re-referenced or
// slipped scale: more than the gate, less than the offset window) WHEN the
// loop runs and the operator resets each fault after 100 ticks THEN the gate
// refuses the samples until the supervisor faults (encoder lost, the drive
// ramps down), the filter takes the encoder afresh while the fault holds
// (one re-anchor), the reset is granted and the job goes on: one fault in
// all, and the table never leaves the job's travel.
TEST(SupervisedLoop, AnEncoderThatJumpsForGoodFaultsOnceAndIsReanchoredForTheReset) {
  const Scenario sc = parse_scenario(forty_dies());
  const std::uint64_t k0 = 5 * sc.ticks_per_iteration() + 200;
  const FaultRun r = run_with_encoder_fault(sc, k0, -1, 50e-6, false, 100);
  EXPECT_EQ(r.faults, 1u);
  EXPECT_EQ(r.reanchors, 1u);
  EXPECT_EQ(r.gated, static_cast<std::uint64_t>(sc.supervisor.max_encoder_gap_ticks + 1));
  EXPECT_LT(r.worst_table_m, 41 * sc.pitch_m);
  // Without the operator's reset the fault stays and no die begins; with no
  // encoder to hold on the drive ramped to 0 N and the table coasts to rest
  // (here 0.5 mm past die 6: no brake on the simulated axis).
  const FaultRun held = run_with_encoder_fault(sc, k0, -1, 50e-6, false, -1);
  EXPECT_EQ(held.faults, 1u);
  EXPECT_EQ(held.reanchors, 1u);
  EXPECT_LT(held.worst_table_m, 10 * sc.pitch_m);
}

// GIVEN an axis that does not move whatever the force (a drive without power,
// a blocked table: the encoder reads 0) WHEN the job's first move begins THEN
// the encoder disagrees more and more with the model, the gate refuses it and
// the supervisor faults on an implausible encoder within the move's first
// milliseconds, and ramps the command down.
TEST(SupervisedLoop, AStalledAxisFaultsAsAnImplausibleEncoder) {
  const Scenario sc = parse_scenario("dies: {offsets_um: [0, 0, 0, 0]}\n");
  PoiController ctl(sc.controller_params());
  ctl.start_job(sc.die_nominals_m());
  int k = 0;
  const auto running = [&] {
    return ctl.supervisor().state() == SupervisorState::kOk || ctl.supervisor().state() == SupervisorState::kDegraded;
  };
  for (; k < sc.ticks_per_iteration() && running(); ++k) ctl.tick(0.0);
  ASSERT_EQ(ctl.supervisor().state(), SupervisorState::kFault) << "tick " << k;
  EXPECT_EQ(ctl.supervisor().reason(), SupervisorReason::kEncoderImplausible) << to_string(ctl.supervisor().reason());
  std::printf("[ measured ] stalled axis: fault after %d ticks (%.2f ms)\n", k, k * sc.h_encoder_s * 1e3);
  EXPECT_LT(k, 160) << "more than 20 ms of a stalled axis";
  double u = 1.0;
  for (int i = 0; i < 2 * static_cast<int>(sc.supervisor.ramp_time_s / sc.h_encoder_s); ++i) u = ctl.tick(0.0);
  EXPECT_EQ(u, 0.0) << "the drive ramped down";
}

TEST(SupervisedLoop, DisabledLeavesTheLoopAsItWas) {
  // supervisor.enabled false: the same numbers as with it on, on a clean
  // scenario (it only ever acts on what the clean runs never show).
  const Scenario on = load_scenario(kConfig + "scenario1_hv1.yaml");
  Scenario off = on;
  off.supervisor.enabled = false;
  const RunResult a = run(on, 3), b = run(off, 3);
  ASSERT_EQ(a.dies.size(), b.dies.size());
  for (std::size_t i = 0; i < a.dies.size(); ++i) {
    EXPECT_EQ(a.dies[i].sse_m, b.dies[i].sse_m);
    EXPECT_EQ(a.dies[i].mae_m, b.dies[i].mae_m);
  }
}

TEST(SupervisedLoop, ScenarioKeysNameTheirUnitsAndAreChecked) {
  const Scenario sc = parse_scenario(
      "dies: {offsets_um: [0]}\n"
      "supervisor: {travel_max_mm: 50, following_error_max_um: 300, camera_timeout_ms: 20, safe_stop: ramp}\n");
  EXPECT_DOUBLE_EQ(sc.supervisor.travel_max_m, 0.05);
  EXPECT_DOUBLE_EQ(sc.supervisor.following_error_max_m, 300e-6);
  EXPECT_DOUBLE_EQ(sc.supervisor.camera_timeout_s, 0.02);
  EXPECT_EQ(sc.supervisor.safe_stop, SafeStopMode::kRamp);
  const auto error_of = [](const std::string& yaml) {
    try {
      parse_scenario("dies: {offsets_um: [0]}\n" + yaml);
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error_of("supervisor: {safe_stop: brake}\n").find("supervisor.safe_stop = 'brake'"), std::string::npos);
  EXPECT_NE(error_of("supervisor: {force_max_n: -5}\n").find("supervisor.force_max_n = -5"), std::string::npos);
  EXPECT_NE(error_of("supervisor: {travel_min_mm: 10, travel_max_mm: 5}\n").find("travel_max_m"), std::string::npos);
  EXPECT_NE(error_of("supervisor: {following_errr_um: 5}\n").find("unknown key 'supervisor.following_errr_um'"),
            std::string::npos);
}

TEST(SimulatedAmplifier, EnforcesItsOwnLimitWhateverTheControllerSends) {
  // The drive side: 1e6 N and NaN from a broken controller become +-300 N and
  // 0 N at the amplifier (table.amplifier_limit_n), and each is counted.
  Scenario sc = parse_scenario("dies: {offsets_um: [0]}\nplant: {force_noise_n: 0}\n");
  ASSERT_EQ(sc.amplifier_limit_n, 300.0);
  SimulatedMachine m(sc, 1);
  m.begin_tick(0);
  m.apply_force(1e6);
  EXPECT_EQ(m.amplifier_clamps(), 1u);
  // 300 N on 4 kg for one period from rest (40 N s/m of damping: a hair less).
  const double v = m.poi_velocity_m_per_s();
  EXPECT_GT(v, 0.0);
  EXPECT_LE(v, 300.0 / sc.plant.mass_kg * sc.h_encoder_s * (1.0 + 1e-9));
  EXPECT_GT(v, 0.99 * 300.0 / sc.plant.mass_kg * sc.h_encoder_s);
  m.begin_tick(1);
  m.apply_force(std::nan(""));
  EXPECT_EQ(m.amplifier_clamps(), 2u);
  m.begin_tick(2);
  m.apply_force(-250.0);
  EXPECT_EQ(m.amplifier_clamps(), 2u) << "within the limit: untouched";
  EXPECT_NE(parse_scenario_error("table: {amplifier_limit_n: 0}\n").find("table.amplifier_limit_n = 0"),
            std::string::npos);
}

// GIVEN a table driven outward by a forged or broken command stream WHEN it
// passes the limit switch (table.limit_switch_mm, 250 mm) THEN the drive
// applies no outward force any more (counted), the table stops within the
// switch plus its coasting distance, and inward force is applied again.
TEST(SimulatedAmplifier, LimitSwitchesCutAnOutwardForce) {
  Scenario sc = parse_scenario("dies: {offsets_um: [0]}\nplant: {force_noise_n: 0}\ntable: {limit_switch_mm: 1}\n"
                               "supervisor: {travel_min_mm: -0.5, travel_max_mm: 0.5}\n");
  ASSERT_DOUBLE_EQ(sc.limit_switch_m, 1e-3);
  SimulatedMachine m(sc, 1);
  std::int64_t k = 0;
  double max_x = 0.0;
  for (; k < 4000; ++k) {  // 0.5 s of +300 N
    m.begin_tick(k);
    m.apply_force(300.0);
    max_x = std::max(max_x, m.table_position_m());
  }
  EXPECT_GT(m.limit_switch_ticks(), 3000u);
  // Past the switch at most by what it coasts: 40 N s/m on 4 kg stops it.
  EXPECT_GT(max_x, 1e-3);
  EXPECT_LT(max_x, 1e-3 + 0.2 * 300.0 / sc.plant.damping_n_s_per_m * sc.plant.mass_kg / sc.plant.damping_n_s_per_m);
  EXPECT_NEAR(m.poi_velocity_m_per_s(), 0.0, 1e-2);
  const std::uint64_t cut = m.limit_switch_ticks();
  const double v0 = m.poi_velocity_m_per_s();
  m.begin_tick(k++);
  m.apply_force(-50.0);  // back towards the travel: applied
  EXPECT_EQ(m.limit_switch_ticks(), cut);
  EXPECT_LT(m.poi_velocity_m_per_s(), v0 - 0.9 * 50.0 / sc.plant.mass_kg * sc.h_encoder_s);
  EXPECT_NE(parse_scenario_error("table: {limit_switch_mm: 150}\n").find("table.limit_switch_mm = 150"),
            std::string::npos);
}

// GIVEN the synthetic camera WHEN the controller's ROI points at another die
// than the schedule's (a job held by a fault) THEN it measures the die
// nearest the ROI: the camera sees what is at the ROI, not a plan.
TEST(SimulatedCamera, MeasuresTheDieNearestTheRoi) {
  Scenario sc = parse_scenario("dies: {offsets_um: [0, 0, 0, 0, 0]}\nsensors: {sigma_vision_um: 0.001}\n");
  SimulatedMachine m(sc, 1);
  cv::Mat frame;
  m.begin_tick(0);
  EXPECT_EQ(m.die(), 0);
  for (int die : {0, 1, 2, 4}) {
    m.begin_tick(0);  // a capture tick; the schedule's die is 0
    const Capture c = m.capture(-die * sc.pitch_m + 30e-6, frame);
    ASSERT_TRUE(c.captured);
    EXPECT_EQ(c.die, die);
    EXPECT_NEAR(c.synthetic_m, -die * sc.pitch_m, 1e-8) << "die " << die;
  }
  EXPECT_EQ(m.capture(std::nan(""), frame).die, 0) << "no ROI: the schedule's die";
}
