// One trial on the flexible simulated machine, its reference tasks, its FRF
// experiment and its config files (see
// include/poi_motion/experiment/flexible_trial.hpp).
#include "poi_motion/experiment/flexible_trial.hpp"

#include "../yaml_section.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <set>
#include <sstream>
#include <stdexcept>

#include "poi_motion/statistics.hpp"
#include "poi_motion/validation.hpp"

namespace poi_motion {

// ---------------------------------------------------------------------------
// The machine

void FlexibleSensorParams::validate(const std::string& prefix) const {
  const std::string p = prefix + ".";
  require_non_negative(p + "sigma_encoder_m", sigma_encoder_m);
  require_non_negative(p + "encoder_resolution_m", encoder_resolution_m);
  require_non_negative(p + "sigma_accelerometer_m_per_s2", sigma_accelerometer_m_per_s2);
}

TableParams FlexibleMachineConfig::default_flexible_table() {
  TableParams t;
  t.table.mass_kg = 4.0;
  t.table.damping_n_s_per_m = 40.0;
  t.coulomb_friction_n = 0.0;
  t.flexible = true;
  t.poi_mass_kg = 0.5;
  t.poi_stiffness_n_per_m = 5.0e5;
  t.poi_damping_n_s_per_m = 20.0;
  t.substeps = 8;
  return t;
}

PidGains FlexibleMachineConfig::default_flexible_pid() {
  // Lead around w_c = 2 pi 40 Hz on the rigid body (4.5 kg): zero at w_c / 3,
  // derivative pole near 3 w_c, |C(j w_c)| = M w_c^2, integral zero at w_c / 8
  // (rounded: PD zero 13.5 Hz, derivative pole 122 Hz, integral zero 5.0 Hz).
  PidGains g;
  g.kp_n_per_m = 9.5e4;
  g.ki_n_per_m_s = 3.0e6;
  g.kd_n_s_per_m = 1000.0;
  g.derivative_tau_s = 1.3e-3;
  return g;
}

void FlexibleMachineConfig::validate(const std::string& prefix) const {
  const std::string p = prefix + ".";
  require_positive(p + "h_s", h_s);
  table.validate(p + "table");
  require(table.flexible, p + "table.flexible", table.flexible ? 1.0 : 0.0, "must be true (the flexible machine)");
  pid.validate(p + "pid");
  sensors.validate(p + "sensors");
}

TwoMassParams two_mass_params(const TableParams& t) {
  TwoMassParams p;
  p.table_mass_kg = t.table.mass_kg;
  p.table_damping_n_s_per_m = t.table.damping_n_s_per_m;
  p.poi_mass_kg = t.poi_mass_kg;
  p.poi_stiffness_n_per_m = t.poi_stiffness_n_per_m;
  p.poi_damping_n_s_per_m = t.poi_damping_n_s_per_m;
  return p;
}

FlexibleTrial run_flexible_trial(const FlexibleMachineConfig& cfg, const Reference& ref,
                                 const std::vector<double>& f_n) {
  return run_flexible_trial(cfg, ref, f_n, cfg.seed);
}

std::uint64_t flexible_trial_seed(std::uint64_t seed, std::size_t trial) {
  return derive_seed(seed, 1000 + static_cast<std::uint64_t>(trial));
}

const ReferenceTask& select_task(const FlexibleSetup& setup, const std::string& name, const std::string& key) {
  if (name == "default") return setup.task;
  if (name == "second") return setup.second_task;
  throw ConfigError(key + " = '" + name + "': must be 'default' or 'second'");
}

FlexibleMachine::FlexibleMachine(const FlexibleMachineConfig& cfg, std::uint64_t seed)
    : sensors_((cfg.validate("machine"), cfg.sensors)),
      ode_(cfg.table, cfg.h_s),
      rng_enc_(derive_seed(seed, 1)),
      rng_acc_(derive_seed(seed, 2)) {}

FlexibleSample FlexibleMachine::measure() {
  FlexibleSample m;
  m.y_true_m = ode_.table_position_m();
  m.z_true_m = ode_.poi_position_m();
  m.acc_true_m_per_s2 = k_ == 0 ? 0.0 : ode_.poi_acceleration_m_per_s2();
  // Both streams are drawn every sample, so a zero sigma does not shift the other's numbers.
  m.y_m = m.y_true_m + sensors_.sigma_encoder_m * rng_enc_.normal();
  if (sensors_.encoder_resolution_m > 0.0)
    m.y_m = sensors_.encoder_resolution_m * std::round(m.y_m / sensors_.encoder_resolution_m);
  m.acc_m_per_s2 = m.acc_true_m_per_s2 + sensors_.sigma_accelerometer_m_per_s2 * rng_acc_.normal();
  return m;
}

void FlexibleMachine::apply(double u_n) {
  ode_.step(u_n);
  ++k_;
}

FlexibleTrial run_flexible_trial(const FlexibleMachineConfig& cfg, const Reference& ref,
                                 const std::vector<double>& f_n, std::uint64_t seed) {
  cfg.validate("machine");
  const std::size_t n = ref.size();
  require(n > 0, "reference (length)", 0.0, "must hold at least one sample");
  require(ref.t_s.size() == n && ref.v_m_per_s.size() == n && ref.a_m_per_s2.size() == n, "reference (length)",
          static_cast<double>(n), "t_s, r_m, v_m_per_s and a_m_per_s2 must have equal lengths");
  require(std::fabs(ref.h_s - cfg.h_s) <= 1e-12 * cfg.h_s, "reference.h_s", ref.h_s,
          "must equal machine.h_s = " + format_value(cfg.h_s));
  require(f_n.size() == n, "f (length)", static_cast<double>(f_n.size()),
          "must equal the reference length " + std::to_string(n));
  require_finite_signal("f", f_n);
  require_finite_signal("reference.r_m", ref.r_m);

  FlexibleTrial tr;
  tr.h_s = cfg.h_s;
  tr.t_s = ref.t_s;
  tr.r_m = ref.r_m;
  tr.v_ref_m_per_s = ref.v_m_per_s;
  tr.a_ref_m_per_s2 = ref.a_m_per_s2;
  tr.f_n = f_n;
  for (std::vector<double>* v : {&tr.u_n, &tr.y_m, &tr.y_true_m, &tr.z_true_m, &tr.acc_m_per_s2,
                                 &tr.acc_true_m_per_s2, &tr.ey_m, &tr.ez_true_m})
    v->resize(n);

  FlexibleMachine machine(cfg, seed);
  Pid pid(cfg.pid, cfg.h_s);
  for (std::size_t k = 0; k < n; ++k) {
    const FlexibleSample m = machine.measure();
    const double u = pid.update(m.y_m - ref.r_m[k]) + f_n[k];
    tr.u_n[k] = u;
    tr.y_m[k] = m.y_m;
    tr.y_true_m[k] = m.y_true_m;
    tr.z_true_m[k] = m.z_true_m;
    tr.acc_m_per_s2[k] = m.acc_m_per_s2;
    tr.acc_true_m_per_s2[k] = m.acc_true_m_per_s2;
    tr.ey_m[k] = ref.r_m[k] - m.y_m;
    tr.ez_true_m[k] = ref.r_m[k] - m.z_true_m;
    machine.apply(u);
  }
  return tr;
}

// ---------------------------------------------------------------------------
// FRF experiment

FlexibleFrfMeasurement measure_flexible_frf(const FlexibleMachineConfig& cfg, const MultisineParams& msp) {
  cfg.validate("machine");
  msp.validate("identification");
  require(std::fabs(msp.sample_period_s - cfg.h_s) <= 1e-12 * cfg.h_s, "identification.sample_period_s",
          msp.sample_period_s, "must equal machine.h_s = " + format_value(cfg.h_s));
  FlexibleFrfMeasurement m;
  m.h_s = cfg.h_s;
  m.excitation = design_multisine(msp);
  const std::vector<double> d = m.excitation.signal();
  Reference ref;
  ref.h_s = cfg.h_s;
  ref.t_s.resize(d.size());
  for (std::size_t k = 0; k < d.size(); ++k) ref.t_s[k] = static_cast<double>(k) * cfg.h_s;
  ref.r_m.assign(d.size(), 0.0);
  ref.v_m_per_s.assign(d.size(), 0.0);
  ref.a_m_per_s2.assign(d.size(), 0.0);
  ref.j_m_per_s3.assign(d.size(), 0.0);
  const FlexibleTrial tr = run_flexible_trial(cfg, ref, d);
  m.encoder = estimate_frf(m.excitation, tr.u_n, tr.y_m, "encoder");
  m.accelerometer = estimate_frf(m.excitation, tr.u_n, tr.acc_m_per_s2, "accelerometer");
  m.poi = accelerometer_to_position(m.accelerometer, cfg.h_s);
  m.poi_true = estimate_frf(m.excitation, tr.u_n, tr.z_true_m, "poi_true");
  return m;
}

// ---------------------------------------------------------------------------
// Config files

namespace {

using detail::Section;
using detail::load_yaml;
using detail::read_file;


ReferenceTask parse_task(const YAML::Node& node, const std::string& path, const ReferenceTask& def) {
  Section s(node, path);
  if (!Section::present(node)) return def;
  ReferenceTask t;
  t.name = s.text("name", def.name);
  t.start_m = s.number("start_mm", def.start_m, 1e-3, -1e4, 1e4);
  t.lead_in_s = s.number("lead_in_ms", def.lead_in_s, 1e-3, 0.0, 1e7);
  const YAML::Node moves = s.get("moves");
  if (!Section::present(moves) || !moves.IsSequence() || moves.size() == 0)
    throw ConfigError(s.key_path("moves") +
                      ": must be a non-empty list of {distance_mm, v_max_m_per_s, a_max_m_per_s2, j_max_m_per_s3, "
                      "dwell_ms}");
  for (std::size_t i = 0; i < moves.size(); ++i) {
    Section m(moves[i], s.key_path("moves") + "[" + std::to_string(i) + "]");
    MoveSegment mv;
    mv.distance_m = m.required_number("distance_mm", 1e-3, -1e4, 1e4);
    mv.v_max_m_per_s = m.number("v_max_m_per_s", mv.v_max_m_per_s, 1.0, 1e-9, 1e3);
    mv.a_max_m_per_s2 = m.number("a_max_m_per_s2", mv.a_max_m_per_s2, 1.0, 1e-9, 1e5);
    mv.j_max_m_per_s3 = m.number("j_max_m_per_s3", mv.j_max_m_per_s3, 1.0, 1e-9, 1e9);
    mv.dwell_s = m.number("dwell_ms", mv.dwell_s, 1e-3, 0.0, 1e7);
    m.finish();
    t.moves.push_back(mv);
  }
  s.finish();
  return t;
}

}  // namespace

void FlexibleSetup::validate() const {
  machine.validate("machine");
  task.validate("tasks.default");
  second_task.validate("tasks.second");
  identification.validate("identification");
  require(std::fabs(identification.sample_period_s - machine.h_s) <= 1e-12 * machine.h_s,
          "identification.sample_period_s", identification.sample_period_s,
          "must equal machine.h_s = " + format_value(machine.h_s));
}

FlexibleSetup parse_flexible_setup(const std::string& yaml_text, const std::string& source) {
  const YAML::Node root = load_yaml(yaml_text, source);
  FlexibleSetup st;
  st.source = source;
  FlexibleMachineConfig& mc = st.machine;
  Section top(root, "");
  mc.seed = static_cast<std::uint64_t>(top.integer("seed", 1.0, 0.0, 9.007199254740992e15));
  mc.h_s = top.number("h_ms", mc.h_s, 1e-3, 1e-4, 100.0);

  Section tb(top.get("table"), "table");
  TableParams& t = mc.table;
  t.table.mass_kg = tb.number("mass_kg", t.table.mass_kg, 1.0, 1e-3, 1e4);
  t.table.damping_n_s_per_m = tb.number("damping_n_s_per_m", t.table.damping_n_s_per_m, 1.0, 0.0, 1e6);
  t.coulomb_friction_n = tb.number("coulomb_friction_n", t.coulomb_friction_n, 1.0, 0.0, 1e4);
  t.poi_mass_kg = tb.number("poi_mass_kg", t.poi_mass_kg, 1.0, 1e-4, 1e4);
  t.poi_stiffness_n_per_m = tb.number("poi_stiffness_n_per_m", t.poi_stiffness_n_per_m, 1.0, 1e-3, 1e12);
  t.poi_damping_n_s_per_m = tb.number("poi_damping_n_s_per_m", t.poi_damping_n_s_per_m, 1.0, 0.0, 1e9);
  t.substeps = static_cast<int>(tb.integer("substeps", t.substeps, 1.0, 1000.0));
  tb.finish();

  Section ct(top.get("controller"), "controller");
  PidGains& g = mc.pid;
  g.kp_n_per_m = ct.number("kp_n_per_m", g.kp_n_per_m, 1.0, 0.0, 1e12);
  g.ki_n_per_m_s = ct.number("ki_n_per_m_s", g.ki_n_per_m_s, 1.0, 0.0, 1e15);
  g.kd_n_s_per_m = ct.number("kd_n_s_per_m", g.kd_n_s_per_m, 1.0, 0.0, 1e9);
  g.derivative_tau_s = ct.number("derivative_tau_ms", g.derivative_tau_s, 1e-3, 0.0, 1e6);
  g.integral_limit_n = ct.number("integral_limit_n", g.integral_limit_n, 1.0, 1e-9, 1e12);
  g.output_min_n = ct.number("output_min_n", g.output_min_n, 1.0, -1e12, 1e12);
  g.output_max_n = ct.number("output_max_n", g.output_max_n, 1.0, -1e12, 1e12);
  ct.finish();
  require(g.output_min_n < g.output_max_n, "controller.output_max_n", g.output_max_n,
          "must be > controller.output_min_n = " + format_value(g.output_min_n));

  Section sn(top.get("sensors"), "sensors");
  FlexibleSensorParams& s = mc.sensors;
  s.sigma_encoder_m = sn.number("sigma_encoder_nm", s.sigma_encoder_m, 1e-9, 0.0, 1e6);
  s.encoder_resolution_m = sn.number("encoder_resolution_nm", s.encoder_resolution_m, 1e-9, 0.0, 1e6);
  s.sigma_accelerometer_m_per_s2 =
      sn.number("sigma_accelerometer_m_per_s2", s.sigma_accelerometer_m_per_s2, 1.0, 0.0, 1e4);
  sn.finish();

  Section tk(top.get("tasks"), "tasks");
  st.task = parse_task(tk.get("default"), "tasks.default", st.task);
  st.second_task = parse_task(tk.get("second"), "tasks.second", st.second_task);
  tk.finish();

  Section id(top.get("identification"), "identification");
  MultisineParams& m = st.identification;
  m.sample_period_s = mc.h_s;
  m.period_samples = static_cast<int>(id.integer("period_samples", m.period_samples, 16.0, 1e7));
  m.f_min_hz = id.number("f_min_hz", m.f_min_hz, 1.0, 1e-6, 1e6);
  m.f_max_hz = id.number("f_max_hz", m.f_max_hz, 1.0, 1e-6, 1e6);
  m.lines_per_decade = id.number("lines_per_decade", m.lines_per_decade, 1.0, 0.0, 1e6);
  m.rms_n = id.number("rms_n", m.rms_n, 1.0, 1e-9, 1e6);
  m.seed = static_cast<std::uint64_t>(id.integer("seed", static_cast<double>(m.seed), 0.0, 9.007199254740992e15));
  m.transient_periods = static_cast<int>(id.integer("transient_periods", m.transient_periods, 0.0, 1000.0));
  m.periods = static_cast<int>(id.integer("periods", m.periods, 1.0, 10000.0));
  id.finish();

  top.finish();
  // Cross-key rules with the file's key names.
  require(m.f_max_hz < 0.5 / mc.h_s, "identification.f_max_hz", m.f_max_hz,
          "must be < the Nyquist frequency 1 / (2 h) = " + format_value(0.5 / mc.h_s) + " Hz");
  require(m.f_min_hz >= m.resolution_hz() * (1.0 - 1e-12), "identification.f_min_hz", m.f_min_hz,
          "must be >= the resolution 1 / (period_samples h) = " + format_value(m.resolution_hz()) + " Hz");
  require(m.f_max_hz >= m.f_min_hz, "identification.f_max_hz", m.f_max_hz,
          "must be >= identification.f_min_hz = " + format_value(m.f_min_hz));
  st.validate();
  return st;
}

FlexibleSetup load_flexible_setup(const std::string& path) {
  return parse_flexible_setup(read_file(path), path);
}

TrialSignals signals_of(const FlexibleTrial& t) {
  TrialSignals s;
  s.r_m = &t.r_m;
  s.v_ref_m_per_s = &t.v_ref_m_per_s;
  s.a_ref_m_per_s2 = &t.a_ref_m_per_s2;
  s.f_n = &t.f_n;
  s.y_m = &t.y_m;
  s.acc_m_per_s2 = &t.acc_m_per_s2;
  s.z_true_m = &t.z_true_m;
  return s;
}

LearningLoop learning_loop(const FlexibleSetup& setup) {
  LearningLoop l;
  l.h_s = setup.machine.h_s;
  l.pid = setup.machine.pid;
  return l;
}

}  // namespace poi_motion
