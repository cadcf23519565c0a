// Tests for the scenario files: every shipped config parses to SI values, and
// malformed or out-of-range files are refused with a ConfigError naming the
// key, the value and the accepted range.
#include "poi_motion/experiment/scenario.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "poi_motion/validation.hpp"

#ifndef POI_MOTION_SOURCE_DIR
#define POI_MOTION_SOURCE_DIR "/work/main"
#endif

namespace poi_motion {
namespace {

namespace fs = std::filesystem;

const std::string kConfigDir = POI_MOTION_SOURCE_DIR "/config";

// a == b to a few ulps (file value times a unit scale vs a literal).
void expect_si(double actual, double expected, const std::string& what) {
  EXPECT_NEAR(actual, expected, 1e-14 * std::fabs(expected)) << what;
}

std::vector<std::string> config_files() {
  std::vector<std::string> out;
  for (const auto& entry : fs::directory_iterator(kConfigDir)) {
    // Scenario files are config/scenario*.yaml (config/ also holds the flexible machine's files).
    const std::string name = entry.path().filename().string();
    if (entry.is_regular_file() && entry.path().extension() == ".yaml" && name.rfind("scenario", 0) == 0) {
      out.push_back(entry.path().string());
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

// Parses `yaml`, expects a ConfigError and returns its message.
std::string config_error(const std::string& yaml) {
  try {
    parse_scenario(yaml, "test.yaml");
  } catch (const ConfigError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "wrong exception type for:\n" << yaml << "\n" << e.what();
    return "";
  }
  ADD_FAILURE() << "accepted:\n" << yaml;
  return "";
}

void expect_contains(const std::string& msg, const std::string& part) {
  EXPECT_NE(msg.find(part), std::string::npos) << "'" << part << "' not in: " << msg;
}

// ---------------------------------------------------------------------------
// The shipped configs.

TEST(ScenarioConfigs, DirectoryHoldsTheFourSeedScenarios) {
  const std::vector<std::string> files = config_files();
  EXPECT_GE(files.size(), 4u);
  for (const char* name : {"scenario1_hv1.yaml", "scenario1_hv8.yaml", "scenario2_hv1.yaml", "scenario2_hv8.yaml"}) {
    EXPECT_TRUE(fs::exists(kConfigDir + "/" + name)) << name;
  }
}

TEST(ScenarioConfigs, EveryFileParsesToSi) {
  const std::vector<std::string> files = config_files();
  ASSERT_FALSE(files.empty()) << kConfigDir;
  for (const std::string& path : files) {
    SCOPED_TRACE(path);
    Scenario sc;
    ASSERT_NO_THROW(sc = load_scenario(path));
    EXPECT_EQ(sc.source, path);
    EXPECT_FALSE(sc.name.empty());
    EXPECT_NO_THROW(sc.validate());

    // Die layout.
    ASSERT_EQ(sc.offsets_m.size(), 5u);
    const std::string base = fs::path(path).filename().string();
    if (base.rfind("scenario1", 0) == 0) {
      const double um[] = {20, 15, 10, 5, 0};
      for (int i = 0; i < 5; ++i) expect_si(sc.offsets_m[static_cast<std::size_t>(i)], um[i] * 1e-6, "offset");
      expect_si(sc.offsets_m[0], 20e-6, "offset 20 um");
    } else if (base.rfind("scenario2", 0) == 0) {
      const double um[] = {0, -5, -10, -15, -20};
      for (int i = 0; i < 5; ++i) expect_si(sc.offsets_m[static_cast<std::size_t>(i)], um[i] * 1e-6, "offset");
    }
    expect_si(sc.pitch_m, 220e-6, "pitch");
    expect_si(sc.target_m, 220e-6, "target");
    expect_si(sc.iteration_s, 0.05, "iteration");
    EXPECT_EQ(sc.ticks_per_iteration(), 400);
    EXPECT_EQ(sc.total_ticks(), 2000);

    // Sensors.
    expect_si(sc.h_encoder_s, 125e-6, "h_encoder");
    if (base.find("_hv8") != std::string::npos) {
      expect_si(sc.h_vision_s, 8e-3, "h_vision 8 ms");
    } else if (base.find("_hv1") != std::string::npos) {
      expect_si(sc.h_vision_s, 1e-3, "h_vision 1 ms");
    }
    expect_si(sc.tau_vision_s, 0.875e-3, "tau 0.875 ms");
    EXPECT_EQ(sc.tau_vision_jitter_s, 0.0);
    expect_si(sc.sigma_encoder_m, 5e-9, "sigma_encoder 5 nm");
    EXPECT_EQ(sc.encoder_resolution_m, 0.0);
    expect_si(sc.sigma_vision_m, 3.5e-6, "sigma_vision 3.5 um");
    EXPECT_EQ(sc.frame_drop_probability, 0.0);
    EXPECT_EQ(sc.outlier_probability, 0.0);
    EXPECT_TRUE(sc.slips.empty());

    // Plant.
    EXPECT_EQ(sc.plant.mass_kg, 4.0);
    EXPECT_EQ(sc.plant.damping_n_s_per_m, 40.0);
    EXPECT_EQ(sc.force_noise_n, 0.02);

    // Estimator, including the sensor fields copied from above.
    const EstimatorParams& ep = sc.estimator;
    EXPECT_EQ(ep.fusion, DelayedFusion::kRepropagate);
    EXPECT_EQ(ep.bias, BiasHandling::kAugmented);
    EXPECT_TRUE(ep.gating);
    EXPECT_EQ(ep.gate_probability, 0.9999);
    expect_si(ep.initial_position_sigma_m, 1e-6, "initial_position_sigma 1 um");
    expect_si(ep.initial_velocity_sigma_m_per_s, 1e-3, "initial_velocity_sigma 1 mm/s");
    expect_si(ep.initial_bias_sigma_m, 25e-6, "initial_bias_sigma 25 um");
    expect_si(ep.die_change_sigma_m, 25e-6, "die_change_sigma 25 um");
    EXPECT_EQ(ep.bias_random_walk_m_per_sqrt_s, 0.0);
    EXPECT_TRUE(ep.slip_detection);
    EXPECT_EQ(ep.cusum_drift, 0.5);
    EXPECT_EQ(ep.cusum_threshold, 9.0);
    EXPECT_EQ(ep.cusum_clip, 3.0);
    expect_si(ep.slip_reopen_sigma_m, 10e-6, "slip_reopen_sigma 10 um");
    expect_si(ep.slip_max_m, 50e-6, "slip_max 50 um");
    EXPECT_LT(ep.threshold_m, 0.0);  // not given: Algorithm 4's default
    EXPECT_EQ(ep.history_s, 0.0);
    EXPECT_EQ(ep.plant.mass_kg, sc.plant.mass_kg);
    EXPECT_EQ(ep.plant.damping_n_s_per_m, sc.plant.damping_n_s_per_m);
    EXPECT_EQ(ep.h_encoder_s, sc.h_encoder_s);
    EXPECT_EQ(ep.h_vision_s, sc.h_vision_s);
    EXPECT_EQ(ep.tau_vision_s, sc.tau_vision_s);
    EXPECT_EQ(ep.sigma_encoder_m, sc.sigma_encoder_m);
    EXPECT_EQ(ep.sigma_vision_m, sc.sigma_vision_m);
    EXPECT_EQ(ep.sigma_force_n, sc.force_noise_n);
    EXPECT_NO_THROW(ep.validate());

    // Controller.
    EXPECT_EQ(sc.pid.kp_n_per_m, 2.16e6);
    EXPECT_EQ(sc.pid.ki_n_per_m_s, 2.7e8);
    EXPECT_EQ(sc.pid.kd_n_s_per_m, 4725.0);
    expect_si(sc.pid.derivative_tau_s, 1.0 / (2.0 * M_PI * 2000.0), "derivative tau of 2 kHz");
    EXPECT_EQ(sc.pid.integral_limit_n, 20.0);
    EXPECT_EQ(sc.pid.output_min_n, -200.0);
    EXPECT_EQ(sc.pid.output_max_n, 200.0);

    // Trajectory.
    expect_si(sc.trajectory.v_max_m_per_s, 0.04, "v_max 40 mm/s");
    EXPECT_EQ(sc.trajectory.a_max_m_per_s2, 8.0);
    EXPECT_EQ(sc.trajectory.j_max_m_per_s3, 8000.0);

    // ILC.
    EXPECT_TRUE(sc.ilc.enabled);
    EXPECT_EQ(sc.ilc.reg_jerk, 1e-3);
    EXPECT_EQ(sc.ilc.reg_acceleration, 1e-6);
    EXPECT_EQ(sc.ilc.reg_velocity, 1e-6);
    EXPECT_EQ(sc.ilc.reg_position, 1.0);
    EXPECT_EQ(sc.ilc.reg_offset, 1.0);
    EXPECT_FALSE(sc.ilc.learn_coulomb);

    // Seed's Table I.
    ASSERT_TRUE(sc.seed_table.present());
    EXPECT_EQ(sc.seed_table.sse_m.size(), 5u);
    EXPECT_EQ(sc.seed_table.mae_m.size(), 5u);
    EXPECT_EQ(sc.seed_table.st_s.size(), 5u);
    for (std::size_t i = 0; i < 5; ++i) {
      EXPECT_GT(sc.seed_table.sse_m[i], 0.0);
      EXPECT_LT(sc.seed_table.sse_m[i], 1e-4);  // micrometres, not metres
      EXPECT_GT(sc.seed_table.st_s[i], 1e-3);
      EXPECT_LT(sc.seed_table.st_s[i], 0.1);    // milliseconds, not seconds
    }
  }
}

TEST(ScenarioConfigs, Scenario1Hv1ExactValues) {
  const Scenario sc = load_scenario(kConfigDir + "/scenario1_hv1.yaml");
  EXPECT_EQ(sc.name, "Scenario 1, h_vision = 1 ms");
  EXPECT_EQ(sc.seed, 1u);
  expect_si(sc.h_vision_s, 1e-3, "h_vision");
  expect_si(sc.seed_table.sse_m[0], 0.177e-6, "sse_um[0]");
  expect_si(sc.seed_table.mae_m[1], 2.439e-6, "mae_um[1]");
  expect_si(sc.seed_table.st_s[0], 17.75e-3, "st_ms[0]");
  expect_si(sc.seed_table.st_s[4], 30.25e-3, "st_ms[4]");
}

TEST(ScenarioConfigs, Scenario1Hv8Vision) {
  const Scenario sc = load_scenario(kConfigDir + "/scenario1_hv8.yaml");
  expect_si(sc.h_vision_s, 8e-3, "h_vision 8 ms");
  expect_si(sc.estimator.h_vision_s, 8e-3, "estimator h_vision 8 ms");
  expect_si(sc.tau_vision_s, 0.875e-3, "tau");
}

TEST(ScenarioLoad, MissingFileThrowsRuntimeError) {
  EXPECT_THROW(load_scenario(kConfigDir + "/does_not_exist.yaml"), std::runtime_error);
  try {
    load_scenario("/nonexistent/dir/x.yaml");
    FAIL() << "no throw";
  } catch (const ConfigError&) {
    FAIL() << "a missing file is not a ConfigError";
  } catch (const std::runtime_error& e) {
    expect_contains(e.what(), "/nonexistent/dir/x.yaml");
  }
}

TEST(ScenarioLoad, BadFileContentNamesThePath) {
  const fs::path p = fs::temp_directory_path() / "poi_motion_test_scenario_bad.yaml";
  {
    std::ofstream f(p);
    f << "plant:\n  mass_kg: 0\n";
  }
  try {
    load_scenario(p.string());
    ADD_FAILURE() << "no throw";
  } catch (const ConfigError& e) {
    expect_contains(e.what(), p.string());
    expect_contains(e.what(), "plant.mass_kg");
  }
  fs::remove(p);
}

// An empty file (or one of comments only) is refused, naming it: a file that
// says nothing is a mistake, not "every default" (parse_scenario("") keeps
// the defaults for code).
TEST(ScenarioLoad, EmptyFileIsRefused) {
  for (const char* text : {"", "# only a comment\n", "\n\n"}) {
    const fs::path p = fs::temp_directory_path() / "poi_motion_test_scenario_empty.yaml";
    {
      std::ofstream f(p);
      f << text;
    }
    try {
      load_scenario(p.string());
      ADD_FAILURE() << "no throw for '" << text << "'";
    } catch (const ConfigError& e) {
      expect_contains(e.what(), p.string());
      expect_contains(e.what(), "empty");
    }
    fs::remove(p);
  }
}

// ---------------------------------------------------------------------------
// Defaults.

TEST(ScenarioDefaults, EmptyDocumentGivesDefaults) {
  for (const char* text : {"{}", "", "# only a comment\n"}) {
    SCOPED_TRACE(text);
    const Scenario sc = parse_scenario(text);
    const Scenario def;
    EXPECT_EQ(sc.source, "<string>");
    EXPECT_EQ(sc.name, def.name);
    EXPECT_EQ(sc.seed, 1u);
    ASSERT_EQ(sc.offsets_m.size(), 5u);
    for (std::size_t i = 0; i < 5; ++i) EXPECT_EQ(sc.offsets_m[i], def.offsets_m[i]);
    EXPECT_EQ(sc.h_vision_s, 1e-3);
    EXPECT_EQ(sc.h_encoder_s, 125e-6);
    EXPECT_EQ(sc.tau_vision_s, 0.875e-3);
    EXPECT_EQ(sc.iteration_s, 0.05);
    EXPECT_EQ(sc.pitch_m, 220e-6);
    EXPECT_EQ(sc.sigma_vision_m, 3.5e-6);
    EXPECT_EQ(sc.sigma_encoder_m, 5e-9);
    EXPECT_EQ(sc.plant.mass_kg, 4.0);
    EXPECT_EQ(sc.plant.damping_n_s_per_m, 40.0);
    EXPECT_EQ(sc.estimator.fusion, DelayedFusion::kRepropagate);
    EXPECT_EQ(sc.estimator.bias, BiasHandling::kAugmented);
    EXPECT_EQ(sc.estimator.h_vision_s, 1e-3);
    EXPECT_EQ(sc.pid.kp_n_per_m, 2.16e6);
    EXPECT_EQ(sc.pid.output_max_n, 200.0);
    EXPECT_TRUE(sc.slips.empty());
    EXPECT_FALSE(sc.seed_table.present());
    EXPECT_EQ(sc.ticks_per_iteration(), 400);
  }
}

TEST(ScenarioDefaults, SourceNamesTheDocument) {
  const Scenario sc = parse_scenario("{}", "my_source.yaml");
  EXPECT_EQ(sc.source, "my_source.yaml");
  expect_contains(config_error("sensors: {h_vison_ms: 8}"), "test.yaml");
}

TEST(ScenarioParse, UnitsAndOptionalKeys) {
  const Scenario sc = parse_scenario(
      "dies: {offsets_um: [1.5, -2], pitch_um: 300, target_um: -40, iteration_ms: 20}\n"
      "sensors: {h_encoder_ms: 0.25, h_vision_ms: 2, tau_vision_ms: 1.5, tau_vision_jitter_ms: 0.5,\n"
      "          sigma_encoder_nm: 2, encoder_resolution_nm: 1, sigma_vision_um: 0.5,\n"
      "          frame_drop_probability: 0.1, outlier_probability: 0.05}\n"
      "disturbances: {slips: [{die: 2, time_ms: 120, amount_um: 5}]}\n"
      "estimator: {threshold_um: 2, history_ms: 30, vision_timeout_ms: 9,\n"
      "            bias_random_walk_um_per_sqrt_s: 0.1}\n"
      "controller: {derivative_cutoff_hz: 0, force_limit_n: 50}\n");
  ASSERT_EQ(sc.offsets_m.size(), 2u);
  expect_si(sc.offsets_m[0], 1.5e-6, "offset 1.5 um");
  expect_si(sc.offsets_m[1], -2e-6, "offset -2 um");
  expect_si(sc.pitch_m, 300e-6, "pitch");
  expect_si(sc.target_m, -40e-6, "target");
  expect_si(sc.iteration_s, 20e-3, "iteration");
  EXPECT_EQ(sc.ticks_per_iteration(), 80);
  EXPECT_EQ(sc.total_ticks(), 160);
  expect_si(sc.h_encoder_s, 0.25e-3, "h_encoder");
  expect_si(sc.h_vision_s, 2e-3, "h_vision");
  expect_si(sc.tau_vision_s, 1.5e-3, "tau");
  expect_si(sc.tau_vision_jitter_s, 0.5e-3, "jitter");
  expect_si(sc.sigma_encoder_m, 2e-9, "sigma_encoder");
  expect_si(sc.encoder_resolution_m, 1e-9, "resolution");
  expect_si(sc.sigma_vision_m, 0.5e-6, "sigma_vision");
  EXPECT_EQ(sc.frame_drop_probability, 0.1);
  EXPECT_EQ(sc.outlier_probability, 0.05);
  ASSERT_EQ(sc.slips.size(), 1u);
  EXPECT_EQ(sc.slips[0].die, 2);
  expect_si(sc.slips[0].time_s, 0.12, "slip time");
  expect_si(sc.slips[0].amount_m, 5e-6, "slip amount");
  expect_si(sc.estimator.threshold_m, 2e-6, "threshold");
  expect_si(sc.estimator.history_s, 30e-3, "history (given, not derived from the jitter)");
  expect_si(sc.estimator.vision_timeout_s, 9e-3, "timeout");
  expect_si(sc.estimator.bias_random_walk_m_per_sqrt_s, 0.1e-6, "random walk");
  EXPECT_EQ(sc.pid.derivative_tau_s, 0.0);
  EXPECT_EQ(sc.pid.output_min_n, -50.0);
  EXPECT_EQ(sc.pid.output_max_n, 50.0);
}

TEST(ScenarioParse, JitterWithoutHistoryDerivesHistory) {
  const Scenario sc = parse_scenario("sensors: {tau_vision_jitter_ms: 0.5}\n");
  // 2 (tau + jitter) + 2 h_vision + 2 ms
  expect_si(sc.estimator.history_s, 2.0 * (0.875e-3 + 0.5e-3) + 2.0 * 1e-3 + 2e-3, "history");
}

// ---------------------------------------------------------------------------
// Errors.

TEST(ScenarioErrors, UnknownKeyIsRefused) {
  const std::string msg = config_error("sensors:\n  h_vison_ms: 8\n");
  expect_contains(msg, "sensors.h_vison_ms");
  expect_contains(msg, "unknown key");
  expect_contains(msg, "h_vision_ms");  // the accepted keys are listed
  expect_contains(config_error("sensor: {h_vision_ms: 8}"), "'sensor'");
  expect_contains(config_error("disturbances: {slips: [{die: 1, time: 3}]}"), "disturbances.slips[0].time");
  expect_contains(config_error("plant: {mass: 4}"), "plant.mass");
  expect_contains(config_error("seed_table1: {sse: [1]}"), "seed_table1.sse");
}

// A key given twice: yaml-cpp reads the first and would drop the second
// silently; it is refused, naming the key's full path, at any depth.
TEST(ScenarioErrors, KeyGivenTwiceIsRefused) {
  expect_contains(config_error("seed: 1\nseed: 2\n"), "seed: given twice");
  expect_contains(config_error("sensors:\n  h_vision_ms: 1\n  h_vision_ms: 8\n"), "sensors.h_vision_ms: given twice");
  expect_contains(config_error("sensors: {h_vision_ms: 1}\nsensors: {h_vision_ms: 8}\n"), "sensors: given twice");
  expect_contains(config_error("disturbances: {slips: [{die: 1, die: 2, time_ms: 3, amount_um: 1}]}"),
                  "disturbances.slips[0].die: given twice");
}

TEST(ScenarioErrors, OutOfRangeNamesKeyValueAndRange) {
  const std::string msg = config_error("sensors: {sigma_vision_um: -1}");
  expect_contains(msg, "sensors.sigma_vision_um");
  expect_contains(msg, "= -1");
  expect_contains(msg, "must lie in [");
  expect_contains(msg, ", 10000]");
  const std::string m2 = config_error("plant: {mass_kg: 0}");
  expect_contains(m2, "plant.mass_kg = 0");
  expect_contains(m2, "[0.001, 10000]");
  expect_contains(config_error("sensors: {frame_drop_probability: 1.5}"), "sensors.frame_drop_probability = 1.5");
  expect_contains(config_error("plant: {mass_kg: .nan}"), "plant.mass_kg");
  expect_contains(config_error("estimator: {gate_probability: 0.2}"), "estimator.gate_probability");
  expect_contains(config_error("seed: -3"), "seed = -3");
}

TEST(ScenarioErrors, WrongTypeIsRefused) {
  const std::string msg = config_error("sensors: {h_vision_ms: fast}");
  expect_contains(msg, "sensors.h_vision_ms");
  expect_contains(msg, "'fast'");
  expect_contains(msg, "must be a number");
  expect_contains(config_error("plant: {mass_kg: [1, 2]}"), "plant.mass_kg");
  expect_contains(config_error("estimator: {gating: maybe}"), "estimator.gating");
  expect_contains(config_error("ilc: {enabled: 1}"), "ilc.enabled");
  expect_contains(config_error("name: [1, 2]"), "name: must be a string");
  expect_contains(config_error("plant: 5"), "plant: must be a mapping");
  expect_contains(config_error("- 1\n- 2\n"), "must be a mapping");
  expect_contains(config_error("dies: {offsets_um: 5}"), "dies.offsets_um: must be a list");
  expect_contains(config_error("disturbances: {slips: 3}"), "disturbances.slips: must be a list");
  expect_contains(config_error("disturbances: {slips: [3]}"), "disturbances.slips[0]");
}

TEST(ScenarioErrors, MalformedYamlIsAConfigError) {
  for (const char* text : {"dies: [1, 2", "a: b: c", "sensors: {h_vision_ms: 1", "\"unterminated"}) {
    expect_contains(config_error(text), "not valid YAML");
  }
}

TEST(ScenarioErrors, ListItemNamesItsIndex) {
  const std::string msg = config_error("dies: {offsets_um: [1, \"x\"]}");
  expect_contains(msg, "dies.offsets_um[1]");
  expect_contains(msg, "'x'");
  const std::string m2 = config_error("dies: {offsets_um: [1, 2, 5000]}");
  expect_contains(m2, "dies.offsets_um[2] = 5000");
  expect_contains(m2, "[-1000, 1000]");
  expect_contains(config_error("dies: {offsets_um: []}"), "dies.offsets_um (length)");
  expect_contains(config_error("seed_table1: {sse_um: [1, -2, 3, 4, 5]}"), "seed_table1.sse_um[1]");
}

TEST(ScenarioErrors, BadEnumListsAcceptedValues) {
  const std::string msg = config_error("estimator: {fusion: kalman}");
  expect_contains(msg, "estimator.fusion");
  expect_contains(msg, "'kalman'");
  expect_contains(msg, "larsen");
  expect_contains(msg, "repropagate");
  const std::string m2 = config_error("estimator: {bias: foo}");
  expect_contains(m2, "estimator.bias");
  for (const char* v : {"none", "threshold", "threshold_literal", "augmented"}) expect_contains(m2, v);
}

TEST(ScenarioErrors, LarsenRefusesDelayNotShorterThanFramePeriod) {
  for (const char* text : {"estimator: {fusion: larsen}\nsensors: {h_vision_ms: 1, tau_vision_ms: 1}\n",
                           "estimator: {fusion: larsen}\nsensors: {h_vision_ms: 1, tau_vision_ms: 12}\n",
                           "estimator: {fusion: larsen}\nsensors: {h_vision_ms: 8, tau_vision_ms: 9}\n"}) {
    const std::string msg = config_error(text);
    expect_contains(msg, "sensors.tau_vision_ms");
    expect_contains(msg, "repropagate");
  }
  // Larsen with tau < h_vision is fine (the seed's setting).
  const Scenario sc = parse_scenario("estimator: {fusion: larsen}\nsensors: {h_vision_ms: 1, tau_vision_ms: 0.875}\n");
  EXPECT_EQ(sc.estimator.fusion, DelayedFusion::kLarsen);
}

TEST(ScenarioErrors, RepropagateAcceptsLongDelay) {
  const Scenario sc =
      parse_scenario("estimator: {fusion: repropagate}\nsensors: {h_vision_ms: 1, tau_vision_ms: 12}\n");
  EXPECT_EQ(sc.estimator.fusion, DelayedFusion::kRepropagate);
  expect_si(sc.tau_vision_s, 12e-3, "tau 12 ms");
  expect_si(sc.estimator.tau_vision_s, 12e-3, "estimator tau 12 ms");
  expect_si(sc.h_vision_s, 1e-3, "h_vision 1 ms");
  // The default history holds a frame of that delay.
  EXPECT_GT(sc.estimator.history_ticks(), static_cast<int>(std::lround(12e-3 / sc.h_encoder_s)));
}

TEST(ScenarioErrors, SlipOnMissingDie) {
  const std::string msg = config_error("disturbances: {slips: [{die: 7, time_ms: 10, amount_um: 5}]}");
  expect_contains(msg, "die");
  expect_contains(msg, "7");
  expect_contains(msg, "[1, 5]");
  // With two dies, die 3 does not exist.
  expect_contains(config_error("dies: {offsets_um: [0, 1]}\ndisturbances: {slips: [{die: 3}]}"), "[1, 2]");
  expect_contains(config_error("disturbances: {slips: [{die: 0}]}"), "disturbances.slips[0].die");
}

TEST(ScenarioErrors, TouchingNeighbourDiesAreRefused) {
  // Die 2 sits at -220 um + 20 um: 0 um from die 1's edge (200 um dies).
  const std::string msg = config_error("dies: {offsets_um: [20, 15, 0, 20]}");
  expect_contains(msg, "dies.offsets_um[3] = 20");
  expect_contains(msg, "dies 3 and 4");
  expect_contains(msg, "street of 0 um");
  // A 5 um step either way leaves 15 or 25 um: fine; 7 um leaves 13 um,
  // narrower than the localiser separates (4 px = 14 um): refused.
  EXPECT_NO_THROW(parse_scenario("dies: {offsets_um: [0, 5, 10, 5, 0]}"));
  expect_contains(config_error("dies: {offsets_um: [0, 7]}"), "street of 13 um");
  // A wider pitch makes room.
  EXPECT_NO_THROW(parse_scenario("dies: {offsets_um: [0, 20], pitch_um: 234}"));
}

TEST(ScenarioErrors, SeedTableWrongLength) {
  const std::string msg = config_error("seed_table1: {sse_um: [1, 2], mae_um: [1, 2], st_ms: [1, 2]}");
  expect_contains(msg, "seed_table1");
  expect_contains(msg, "one entry per die");
  // One list short.
  expect_contains(config_error("seed_table1: {sse_um: [1, 2, 3, 4, 5], mae_um: [1, 2, 3, 4, 5], st_ms: [1]}"),
                  "seed_table1");
  // Right length for two dies.
  const Scenario sc =
      parse_scenario("dies: {offsets_um: [20, 15]}\nseed_table1: {sse_um: [1, 2], mae_um: [3, 4], st_ms: [5, 6]}");
  ASSERT_TRUE(sc.seed_table.present());
  expect_si(sc.seed_table.st_s[1], 6e-3, "st_ms");
}

TEST(ScenarioErrors, IterationNotWholeNumberOfEncoderPeriods) {
  const std::string msg = config_error("dies: {iteration_ms: 50.01}");
  expect_contains(msg, "dies.iteration_ms");
  expect_contains(msg, "whole number of encoder periods");
  expect_contains(config_error("sensors: {h_encoder_ms: 0.3}"), "dies.iteration_ms");
  // 50 ms at 0.2 ms is 250 ticks: fine.
  EXPECT_EQ(parse_scenario("sensors: {h_encoder_ms: 0.2}").ticks_per_iteration(), 250);
}

TEST(ScenarioErrors, VisionFasterThanEncoderIsRefused) {
  const std::string msg = config_error("sensors: {h_encoder_ms: 2, h_vision_ms: 1}");
  expect_contains(msg, "sensors.h_vision_ms");
  expect_contains(msg, "h_encoder_ms");
}

// Whole-number keys are not truncated: die 2.5 must not silently name die 2.
TEST(ScenarioErrors, NonIntegerDieAndSeedAreRefused) {
  expect_contains(config_error("disturbances: {slips: [{die: 2.5, time_ms: 10, amount_um: 5}]}"),
                  "disturbances.slips[0].die");
  expect_contains(config_error("seed: 1.7"), "seed");
}

}  // namespace
}  // namespace poi_motion
