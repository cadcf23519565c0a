// Jerk-limited rest-to-rest point-to-point setpoint (third-order, up to seven
// constant-jerk segments), time-optimal under symmetric limits on velocity,
// acceleration and jerk.  Gives r and its first three derivatives at any time.
//
// Segment structure (accelerating half, mirrored for the braking half):
//   [0, Tj)      jerk +j     [Tj, Ta-Tj)  jerk 0 (a = a_peak)   [Ta-Tj, Ta) jerk -j
//   then a cruise of length Tv at v_peak, then the mirror image with signs flipped.
// Cases: (a) v_max reached; (b) a_max reached but not v_max; (c) neither.
#pragma once

#include <string>

namespace poi_motion {

struct JerkLimits {
  double v_max_m_per_s = 0.05;     //!< velocity limit [m/s], > 0
  double a_max_m_per_s2 = 10.0;    //!< acceleration limit [m/s^2], > 0
  double j_max_m_per_s3 = 1.0e4;   //!< jerk limit [m/s^3], > 0

  //! Throws ConfigError naming the field (prefixed by `prefix`).
  void validate(const std::string& prefix = "trajectory") const;
};

//! Reference and derivatives at one instant.
struct Setpoint {
  double p_m = 0.0;           //!< position [m]
  double v_m_per_s = 0.0;     //!< velocity [m/s]
  double a_m_per_s2 = 0.0;    //!< acceleration [m/s^2]
  double j_m_per_s3 = 0.0;    //!< jerk [m/s^3]
};

class JerkLimitedTrajectory {
 public:
  JerkLimitedTrajectory() = default;  //!< a zero-length move at 0

  //! Plans p0 -> p1.  Real-time safe for valid inputs (closed form, no
  //! allocation); throws ConfigError naming the field otherwise.
  static JerkLimitedTrajectory plan(double p0_m, double p1_m, const JerkLimits& limits);

  //! Real-time safe. t < 0 gives the start at rest, t > duration the end at rest.
  Setpoint at(double t_s) const;

  double duration_s() const { return 2.0 * ta_s_ + tv_s_; }
  double jerk_time_s() const { return tj_s_; }     //!< Tj: one constant-jerk segment [s]
  double accel_time_s() const { return ta_s_; }    //!< Ta: whole accelerating phase [s]
  double cruise_time_s() const { return tv_s_; }   //!< Tv: constant-velocity phase [s]
  double peak_velocity_m_per_s() const { return v_peak_; }
  double peak_acceleration_m_per_s2() const { return a_peak_; }
  double start_m() const { return p0_; }
  double end_m() const { return p1_; }

 private:
  double p0_ = 0.0, p1_ = 0.0;
  double dir_ = 1.0;     //!< sign of the move
  double j_ = 0.0;       //!< jerk magnitude used [m/s^3]
  double tj_s_ = 0.0, ta_s_ = 0.0, tv_s_ = 0.0;
  double a_peak_ = 0.0, v_peak_ = 0.0;
};

}  // namespace poi_motion
