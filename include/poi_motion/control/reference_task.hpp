// Reference tasks: concatenations of jerk-limited rest-to-rest moves
// (JerkLimitedTrajectory), each followed by a dwell, sampled exactly at k h
// (the seed 001 Fig. 5 kind of task), and the rigid-body feedforward on them.
// default_task(): four moves with different distances and accelerations
// (+2 mm at 10 m/s^2, -0.5 mm at 25, +5 mm at 5, -1 mm at 40); second_task():
// another three-move task for task-flexibility tests.  Not real-time:
// generate_reference allocates.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "poi_motion/control/trajectory.hpp"

namespace poi_motion {

//! One jerk-limited point-to-point move, relative to where the previous one ended.
struct MoveSegment {
  double distance_m = 1e-3;          //!< signed move length [m], |.| <= 10
  double v_max_m_per_s = 0.25;       //!< velocity limit [m/s], > 0
  double a_max_m_per_s2 = 10.0;      //!< acceleration limit [m/s^2], > 0
  double j_max_m_per_s3 = 1.0e4;     //!< jerk limit [m/s^3], > 0
  double dwell_s = 0.05;             //!< rest after the move [s], >= 0

  //! The move's limits as JerkLimits.
  JerkLimits limits() const;
  //! Throws ConfigError "<prefix>.<field> = <value>: <rule>".
  void validate(const std::string& prefix = "move") const;
};

//! A concatenation of moves (the seed's Fig. 5 kind of task).
struct ReferenceTask {
  std::string name = "task";          //!< label
  double start_m = 0.0;               //!< position at rest before the first move [m]
  double lead_in_s = 0.02;            //!< rest before the first move [s], >= 0
  std::vector<MoveSegment> moves;     //!< at least one, at most 1000

  //! Throws ConfigError naming the field (moves as <prefix>.moves[i].<field>).
  void validate(const std::string& prefix = "task") const;
};

//! Fig. 5 of seed 001: four moves, different distances and accelerations.
ReferenceTask default_task();
//! A different three-move task (other distances, accelerations, jerks, dwells).
ReferenceTask second_task();

//! The reference sampled at t = k h, k = 0 .. N-1.
struct Reference {
  double h_s = 0.0;                    //!< sample period [s]
  std::vector<double> t_s;             //!< k h [s]
  std::vector<double> r_m;             //!< position r [m]
  std::vector<double> v_m_per_s;       //!< r' [m/s] (continuous-time derivative at k h)
  std::vector<double> a_m_per_s2;      //!< r'' [m/s^2]
  std::vector<double> j_m_per_s3;      //!< r''' [m/s^3]
  std::vector<double> move_start_s;    //!< start time of each move [s]
  std::vector<double> move_end_s;      //!< end time of each move (before its dwell) [s]

  //! Number of samples N.
  std::size_t size() const { return r_m.size(); }
};

//! Samples the task at h_s: N = ceil(T / h) + 1 samples, T = lead_in + sum
//! (move + dwell), so the last sample is at rest at start + sum distances.
//! Throws ConfigError.
Reference generate_reference(const ReferenceTask& task, double h_s);

//! Rigid-body feedforward f = kv r' + ka r'' [N] (seed eq. 19 without F(theta)).
std::vector<double> rigid_body_feedforward(const Reference& ref, double kv_n_s_per_m, double ka_kg);

}  // namespace poi_motion
