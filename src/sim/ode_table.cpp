// ODE world of the wafer table: see include/poi_motion/sim/ode_table.hpp.
//
// Integrator.  dWorldStep (the direct Dantzig LCP solver) rather than
// dWorldQuickStep: QuickStep solves the constraint rows by a fixed number of
// SOR iterations, so the slider constraints and the friction motor are only
// approximately satisfied; dWorldStep solves them exactly (to rounding), which
// is what keeps the motion 1-D and the stiction exact.  World CFM and the motor
// CFM are 0 (hard constraints; with the default 1e-10 of the double build a
// table held by stiction against 1.5 N creeps at 1.5e-10 m/s; with 0 it stays
// at exactly 0).
//
// Time stepping.  dWorldStep is semi-implicit (symplectic) Euler:
//   v <- v + dt F / m,   x <- x + dt v.
// Read as "velocity at the end of the sub-step" it is first order in position:
// for a force held over the sub-steps the position leads the exact solution by
// dt/2 (v - v0), plus a damping lag of the same order: 84 nm at the default 8
// sub-steps of a 220 um / 50 ms move, 21 nm at 32, also with the damping as the
// exact per-sub-step velocity decay (see test/test_ode_table.cpp).  The same
// update is the second-order leapfrog (Stoermer-Verlet) when the body velocity
// is read as the mean velocity over the last sub-step,
// v_{k+1/2} = (x_{k+1} - x_k) / dt, and the force of sub-step k is the force
// "at t_k", i.e. the integral of the force against the hat kernel centred at
// t_k.  For a force held over each period
// (ZOH) that is the held force, except on the first sub-step of a period,
// where it is the mean (f_prev + f) / 2 of the two held values; at t = 0 the
// body starts at rest with no force before, which is leapfrog's half kick.
// Position-dependent forces (the coupling spring) are evaluated at x_k; the
// velocity-dependent ones (table damping c_v, coupling damper c) at the
// trapezoidal mid-point velocity (v_{k-1/2} + v_{k+1/2}) / 2 of the free bodies,
// solved in closed form (implicit, unconditionally stable in c).  Coulomb
// friction stays ODE's motor; only where the table was held over the last
// sub-step does the kick change: the first half of its kernel saw no net force
// (the friction balanced it), so the kick is half the forces at t_k against
// half of F_c (otherwise a break-away is delayed by dt/2).  Every force
// still enters ODE through dBodyAddForce and ODE integrates the motion; with
// this sampling the rigid table follows the exact ZOH model (F, G) to ~1e-12 m
// instead of ~1e-7 m.
//
// The reported velocities are at the period boundary: the body velocity (the
// mean over the last sub-step) plus dt/2 times the acceleration over that
// sub-step (the held force, the damping at the mean velocity, the spring at
// the mean of its end extensions and the friction of the last ODE step, read
// from the slider's joint feedback).
#include "poi_motion/sim/ode_table.hpp"

#include <ode/ode.h>

#include <cmath>
#include <mutex>
#include <stdexcept>

#include "poi_motion/validation.hpp"

namespace poi_motion {

namespace {

constexpr double kPi = 3.14159265358979323846;
// Below this slider velocity the table counts as held by stiction [m/s]
// (Dantzig with CFM 0 holds it at exactly 0; this only absorbs rounding).
constexpr double kStuckVelocity = 1e-12;

void init_ode_once() {
  static std::once_flag flag;
  std::call_once(flag, [] {
    if (dInitODE2(0) == 0) throw std::runtime_error("OdeTable: dInitODE2 failed");
  });
}

}  // namespace

// ---------------------------------------------------------------------------
void TableParams::validate(const std::string& prefix) const {
  const std::string p = prefix + ".";
  table.validate(p + "table");
  require_non_negative(p + "coulomb_friction_n", coulomb_friction_n);
  require_positive(p + "poi_mass_kg", poi_mass_kg);
  require_positive(p + "poi_stiffness_n_per_m", poi_stiffness_n_per_m);
  require_non_negative(p + "poi_damping_n_s_per_m", poi_damping_n_s_per_m);
  require_in_range(p + "substeps", static_cast<double>(substeps), 1.0, 1000.0);
}

double TableParams::resonance_hz() const {
  return std::sqrt(poi_stiffness_n_per_m * (1.0 / table.mass_kg + 1.0 / poi_mass_kg)) / (2.0 * kPi);
}

double TableParams::antiresonance_hz() const { return std::sqrt(poi_stiffness_n_per_m / poi_mass_kg) / (2.0 * kPi); }

// ---------------------------------------------------------------------------
struct OdeTable::World {
  dWorldID world = nullptr;
  // The world's own (self-threaded) stepping implementation: ODE's default
  // is one shared by every world, and two worlds stepped on two threads at
  // once (a real-time loop stepping one while the next is built beside it)
  // corrupt its job list.
  dThreadingImplementationID threading = nullptr;
  dBodyID table = nullptr;
  dBodyID poi = nullptr;  // flexible only
  dJointID table_slider = nullptr;
  dJointID poi_slider = nullptr;  // flexible only
  dJointFeedback table_feedback{};
  double dt = 0.0;
  double f_prev = 0.0;      // control force held over the previous period [N]
  double v_table = 0.0;     // reported velocities at the last period boundary [m/s]
  double v_poi = 0.0;
  bool friction = false;
  double friction_n = 0.0;      // friction on the table over the last ODE step [N]
  double friction_scale = 1.0;  // motor FMax currently set, as a fraction of F_c

  World() = default;
  World(const World&) = delete;
  World& operator=(const World&) = delete;
  ~World() {
    if (poi_slider) dJointDestroy(poi_slider);
    if (table_slider) dJointDestroy(table_slider);
    if (poi) dBodyDestroy(poi);
    if (table) dBodyDestroy(table);
    if (world) dWorldDestroy(world);
    if (threading) dThreadingFreeImplementation(threading);
  }

  // A body of total mass m_kg on a slider to the static world along x.
  void add_body(double m_kg, dBodyID& body, dJointID& slider) {
    body = dBodyCreate(world);
    dMass mass;
    dMassSetSphereTotal(&mass, m_kg, 0.05);  // the inertia is irrelevant: the slider locks rotation
    dBodySetMass(body, &mass);
    dBodySetPosition(body, 0.0, 0.0, 0.0);
    dBodySetLinearVel(body, 0.0, 0.0, 0.0);
    dBodySetAngularVel(body, 0.0, 0.0, 0.0);
    slider = dJointCreateSlider(world, nullptr);
    dJointAttach(slider, body, nullptr);
    dJointSetSliderAxis(slider, 1.0, 0.0, 0.0);
    dJointSetSliderParam(slider, dParamCFM, 0.0);
    dJointSetSliderParam(slider, dParamFMax, 0.0);  // motor off unless friction is configured
  }
};

OdeTable::OdeTable(const TableParams& params, double h_s) : p_(params), h_s_(h_s) {
  p_.validate();
  require_positive("h_s", h_s);
  init_ode_once();
  if (dAllocateODEDataForThread(dAllocateFlagBasicData) == 0)
    throw std::runtime_error("OdeTable: dAllocateODEDataForThread failed");

  w_ = std::make_unique<World>();
  World& w = *w_;
  w.dt = h_s / p_.substeps;
  w.world = dWorldCreate();
  if (!w.world) throw std::runtime_error("OdeTable: dWorldCreate failed");
  w.threading = dThreadingAllocateSelfThreadedImplementation();
  if (!w.threading) throw std::runtime_error("OdeTable: dThreadingAllocateSelfThreadedImplementation failed");
  dWorldSetStepThreadingImplementation(w.world, dThreadingImplementationGetFunctions(w.threading), w.threading);
  dWorldSetGravity(w.world, 0.0, 0.0, 0.0);
  dWorldSetCFM(w.world, 0.0);  // hard constraints: exactly 1-D, exact stiction
  dWorldSetERP(w.world, 0.2);  // only rounding-level drift of the locked axes to correct
  dWorldSetLinearDamping(w.world, 0.0);
  dWorldSetAngularDamping(w.world, 0.0);
  dWorldSetAutoDisableFlag(w.world, 0);

  w.add_body(p_.table.mass_kg, w.table, w.table_slider);
  dJointSetFeedback(w.table_slider, &w.table_feedback);
  w.friction = p_.coulomb_friction_n > 0.0;
  if (w.friction) {
    // ODE's friction model: a motor driving the slider velocity to 0 with at
    // most F_c; it holds the body (stiction) while |net force| <= F_c.
    dJointSetSliderParam(w.table_slider, dParamVel, 0.0);
    dJointSetSliderParam(w.table_slider, dParamFMax, p_.coulomb_friction_n);
  }
  if (p_.flexible) w.add_body(p_.poi_mass_kg, w.poi, w.poi_slider);

  // One step at rest with no force (a physical no-op) so that ODE reserves its
  // step working memory here and step() never allocates.
  dWorldStep(w.world, w.dt);
  w.table_feedback = dJointFeedback{};
  w.friction_n = 0.0;
}

OdeTable::~OdeTable() = default;

void OdeTable::step(double force_n) {
  World& w = *w_;
  const double dt = w.dt;
  const double mt = p_.table.mass_kg, ct = p_.table.damping_n_s_per_m;
  const double mp = p_.poi_mass_kg, k = p_.poi_stiffness_n_per_m, c = p_.poi_damping_n_s_per_m;
  const int n = p_.substeps;
  double ext_before_last = 0.0;  // spring extension x_t - x_p at the start of the last sub-step

  for (int s = 0; s < n; ++s) {
    const double vt = dBodyGetLinearVel(w.table)[0];
    // Held by stiction over the last sub-step: the first half of this kick's
    // kernel saw a net force of zero on the table (friction balanced it), so
    // the kick is half the forces now, against half of F_c.
    const bool stuck = w.friction && std::abs(vt) <= kStuckVelocity;
    const double scale = stuck ? 0.5 : 1.0;
    // Held force at t_k (hat-kernel mean): (f_prev + f) / 2 at a period
    // boundary unless stuck.
    const double f = (s == 0 && !stuck) ? 0.5 * (w.f_prev + force_n) : force_n;
    const double fric = w.friction_n;  // last step's friction as predictor (0 when off)
    double table_force, poi_force = 0.0;
    if (!p_.flexible) {
      // Trapezoidal mid-point velocity u = (v- + v+)/2 of
      // m (v+ - v-) = dt (f + fric - c_v u).
      // A table held by stiction is predicted to stay held (u = 0).
      const double u = stuck ? 0.0 : (vt + 0.5 * dt * (f + fric) / mt) / (1.0 + 0.5 * dt * ct / mt);
      table_force = f - ct * u;
    } else {
      const double vp = dBodyGetLinearVel(w.poi)[0];
      const double ext = dBodyGetPosition(w.table)[0] - dBodyGetPosition(w.poi)[0];
      if (s == n - 1) ext_before_last = ext;
      const double spring = k * ext;
      // Mid-point velocities (u_t, u_p) of the two free bodies:
      //   2 m_t (u_t - v_t) = dt (f + fric - spring - c_v u_t - c (u_t - u_p))
      //   2 m_p (u_p - v_p) = dt (spring + c (u_t - u_p))
      const double a11 = 2.0 * mt + dt * (ct + c), a12 = -dt * c;
      const double a21 = -dt * c, a22 = 2.0 * mp + dt * c;
      const double b1 = 2.0 * mt * vt + dt * (f + fric - spring);
      const double b2 = 2.0 * mp * vp + dt * spring;
      // A table held by stiction is predicted to stay held (u_t = 0).
      const double det = a11 * a22 - a12 * a21;
      const double ut = stuck ? 0.0 : (b1 * a22 - a12 * b2) / det;
      const double up = stuck ? b2 / a22 : (a11 * b2 - a21 * b1) / det;
      const double coupling = spring + c * (ut - up);  // force of the table on the POI
      table_force = f - ct * ut - coupling;
      poi_force = coupling;
    }
    if (w.friction && scale != w.friction_scale) {
      dJointSetSliderParam(w.table_slider, dParamFMax, scale * p_.coulomb_friction_n);
      w.friction_scale = scale;
    }
    dBodyAddForce(w.table, scale * table_force, 0.0, 0.0);
    if (p_.flexible) dBodyAddForce(w.poi, poi_force, 0.0, 0.0);
    dWorldStep(w.world, dt);
    if (w.friction) w.friction_n = w.table_feedback.f1[0] / scale;
  }

  // Velocities at the period boundary: mean over the last sub-step plus dt/2
  // times the acceleration over it.
  const double fric = w.friction_n;
  const double vt = dBodyGetLinearVel(w.table)[0];
  const double v_poi_before = w.v_poi;
  if (!p_.flexible) {
    w.v_table = vt + 0.5 * dt * (force_n + fric - ct * vt) / mt;
    w.v_poi = w.v_table;
  } else {
    const double vp = dBodyGetLinearVel(w.poi)[0];
    const double ext = dBodyGetPosition(w.table)[0] - dBodyGetPosition(w.poi)[0];
    const double coupling = 0.5 * k * (ext + ext_before_last) + c * (vt - vp);
    w.v_table = vt + 0.5 * dt * (force_n + fric - ct * vt - coupling) / mt;
    w.v_poi = vp + 0.5 * dt * coupling / mp;
  }
  poi_acc_ = (w.v_poi - v_poi_before) / h_s_;
  w.f_prev = force_n;
  time_s_ += h_s_;
}

double OdeTable::table_position_m() const { return dBodyGetPosition(w_->table)[0]; }

double OdeTable::table_velocity_m_per_s() const { return w_->v_table; }

double OdeTable::poi_position_m() const {
  return p_.flexible ? dBodyGetPosition(w_->poi)[0] : dBodyGetPosition(w_->table)[0];
}

double OdeTable::poi_velocity_m_per_s() const { return w_->v_poi; }

double OdeTable::poi_acceleration_m_per_s2() const { return poi_acc_; }

}  // namespace poi_motion
