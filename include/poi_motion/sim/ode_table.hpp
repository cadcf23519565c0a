// ODE world of the wafer table (replaces the seed's CoppeliaSim model).
//
// Rigid: one body on a slider joint along x, driven by the control force f,
// with the seed's viscous damping -c_v x' (eq. 3) applied as a force, and
// optional Coulomb friction (an ODE slider motor with target velocity 0 and
// maximum force F_c, which also gives stiction).
//
// Flexible (seed 001): a second body, the point of interest (bond head / die
// holder), on its own slider, coupled to the table body by a spring-damper
// (k, c).  At low frequency P^y (force -> encoder) and P^z (force -> POI)
// agree; they part towards the encoder's anti-resonance sqrt(k/m_p)/(2 pi)
// (P^z / P^y = 1/(1 - (f/f_a)^2): 5 % at 69 Hz for the defaults) and differ
// completely above the first resonance f_1 = sqrt(k (1/m_t + 1/m_p)) / (2 pi).
//
// The force is held over each period h (zero-order hold) and ODE integrates
// with `substeps` equal sub-steps (dWorldStep; forces fed at mid-step so the
// update is second order: 1.8 pm from the exact ZOH model over a 220 um move
// at 8 sub-steps).  ODE is set up for the constructing thread; step() from
// another thread is fine without collision detection, which we do not use.  Not real-time safe to construct; step()
// allocates nothing.
#pragma once

#include <memory>
#include <string>

#include "poi_motion/model.hpp"

namespace poi_motion {

struct TableParams {
  MassDamperParams table;                 //!< moving mass and viscous damping of the table body
  double coulomb_friction_n = 0.0;        //!< Coulomb friction on the table slider [N], >= 0
  bool flexible = false;                  //!< add the point-of-interest body
  double poi_mass_kg = 0.5;               //!< point-of-interest body [kg], > 0
  double poi_stiffness_n_per_m = 2.0e6;   //!< coupling spring [N/m], > 0
  double poi_damping_n_s_per_m = 20.0;    //!< coupling damper [N s/m], >= 0
  int substeps = 8;                       //!< ODE steps per period, in [1, 1000]

  void validate(const std::string& prefix = "table") const;
  //! First resonance of the flexible variant [Hz]: sqrt(k (1/m_t + 1/m_p)) / (2 pi).
  double resonance_hz() const;
  //! Anti-resonance seen by the encoder [Hz]: sqrt(k / m_p) / (2 pi).
  double antiresonance_hz() const;
};

class OdeTable {
 public:
  //! Not real-time safe: creates the ODE world.  Throws ConfigError.
  OdeTable(const TableParams& params, double h_s);
  ~OdeTable();
  OdeTable(const OdeTable&) = delete;
  OdeTable& operator=(const OdeTable&) = delete;

  //! Advances one period h with the force held [N].  Real-time safe.
  void step(double force_n);

  double time_s() const { return time_s_; }
  double table_position_m() const;           //!< encoder body x [m]
  double table_velocity_m_per_s() const;
  double poi_position_m() const;             //!< POI body x (rigid: the table) [m]
  double poi_velocity_m_per_s() const;
  double poi_acceleration_m_per_s2() const;  //!< mean over the last period [m/s^2]
  const TableParams& params() const { return p_; }

 private:
  struct World;
  std::unique_ptr<World> w_;
  TableParams p_;
  double h_s_;
  double time_s_ = 0.0;
  double poi_acc_ = 0.0;
};

}  // namespace poi_motion
