// Reference tasks (include/poi_motion/control/reference_task.hpp).
#include "poi_motion/control/reference_task.hpp"

#include <algorithm>
#include <cmath>

#include "poi_motion/validation.hpp"

namespace poi_motion {

JerkLimits MoveSegment::limits() const {
  JerkLimits l;
  l.v_max_m_per_s = v_max_m_per_s;
  l.a_max_m_per_s2 = a_max_m_per_s2;
  l.j_max_m_per_s3 = j_max_m_per_s3;
  return l;
}

void MoveSegment::validate(const std::string& prefix) const {
  const std::string p = prefix + ".";
  require(std::isfinite(distance_m) && std::fabs(distance_m) <= 10.0, p + "distance_m", distance_m,
          "must be finite with |distance| <= 10 m");
  require_positive(p + "v_max_m_per_s", v_max_m_per_s);
  require_positive(p + "a_max_m_per_s2", a_max_m_per_s2);
  require_positive(p + "j_max_m_per_s3", j_max_m_per_s3);
  require_non_negative(p + "dwell_s", dwell_s);
}

void ReferenceTask::validate(const std::string& prefix) const {
  const std::string p = prefix + ".";
  require(!moves.empty() && moves.size() <= 1000, p + "moves (length)", static_cast<double>(moves.size()),
          "must hold between 1 and 1000 moves");
  require(std::isfinite(start_m) && std::fabs(start_m) <= 10.0, p + "start_m", start_m,
          "must be finite with |start| <= 10 m");
  require_non_negative(p + "lead_in_s", lead_in_s);
  for (std::size_t i = 0; i < moves.size(); ++i) moves[i].validate(p + "moves[" + std::to_string(i) + "]");
}

namespace {

MoveSegment move(double distance_mm, double v, double a, double j, double dwell_ms) {
  MoveSegment m;
  m.distance_m = distance_mm * 1e-3;
  m.v_max_m_per_s = v;
  m.a_max_m_per_s2 = a;
  m.j_max_m_per_s3 = j;
  m.dwell_s = dwell_ms * 1e-3;
  return m;
}

}  // namespace

ReferenceTask default_task() {
  ReferenceTask t;
  t.name = "four_moves";
  t.start_m = 0.0;
  t.lead_in_s = 0.02;
  // Jerk time a / j = 1 ms in every move: the acceleration switches within a
  // sixth of the 5.9 ms resonance period, so each move rings the POI.
  t.moves = {move(2.0, 0.25, 10.0, 1.0e4, 50.0), move(-0.5, 0.25, 25.0, 2.5e4, 50.0),
             move(5.0, 0.25, 5.0, 5.0e3, 50.0), move(-1.0, 0.25, 40.0, 4.0e4, 50.0)};
  return t;
}

ReferenceTask second_task() {
  ReferenceTask t;
  t.name = "three_moves";
  t.start_m = 0.0;
  t.lead_in_s = 0.015;
  t.moves = {move(3.0, 0.3, 20.0, 3.0e4, 40.0), move(-4.5, 0.3, 8.0, 1.6e4, 60.0), move(1.5, 0.3, 30.0, 6.0e4, 45.0)};
  return t;
}

Reference generate_reference(const ReferenceTask& task, double h_s) {
  task.validate("task");
  require_positive("h_s", h_s);
  std::vector<JerkLimitedTrajectory> plans;
  std::vector<double> starts;
  double p = task.start_m, t = task.lead_in_s;
  for (const MoveSegment& m : task.moves) {
    plans.push_back(JerkLimitedTrajectory::plan(p, p + m.distance_m, m.limits()));
    starts.push_back(t);
    t += plans.back().duration_s() + m.dwell_s;
    p += m.distance_m;
  }
  const double total = t;
  require(total / h_s <= 1e8, "task (duration)", total, "gives more than 1e8 samples at h");
  const std::size_t n = static_cast<std::size_t>(std::ceil(total / h_s - 1e-9)) + 1;
  Reference ref;
  ref.h_s = h_s;
  ref.t_s.resize(n);
  ref.r_m.resize(n);
  ref.v_m_per_s.resize(n);
  ref.a_m_per_s2.resize(n);
  ref.j_m_per_s3.resize(n);
  for (std::size_t i = 0; i < plans.size(); ++i) {
    ref.move_start_s.push_back(starts[i]);
    ref.move_end_s.push_back(starts[i] + plans[i].duration_s());
  }
  std::size_t seg = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const double tk = static_cast<double>(k) * h_s;
    while (seg + 1 < plans.size() && tk >= starts[seg + 1]) ++seg;
    Setpoint sp;
    if (tk < starts[0]) {
      sp.p_m = task.start_m;
    } else {
      sp = plans[seg].at(tk - starts[seg]);
    }
    ref.t_s[k] = tk;
    ref.r_m[k] = sp.p_m;
    ref.v_m_per_s[k] = sp.v_m_per_s;
    ref.a_m_per_s2[k] = sp.a_m_per_s2;
    ref.j_m_per_s3[k] = sp.j_m_per_s3;
  }
  return ref;
}

std::vector<double> rigid_body_feedforward(const Reference& ref, double kv_n_s_per_m, double ka_kg) {
  require_finite("kv_n_s_per_m", kv_n_s_per_m);
  require_finite("ka_kg", ka_kg);
  std::vector<double> f(ref.size());
  for (std::size_t k = 0; k < f.size(); ++k) f[k] = kv_n_s_per_m * ref.v_m_per_s[k] + ka_kg * ref.a_m_per_s2[k];
  return f;
}

}  // namespace poi_motion
