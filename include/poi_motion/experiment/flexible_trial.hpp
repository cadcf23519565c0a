// One trial on the flexible simulated machine of seed 001 (Fig. 2), its
// reference tasks (Fig. 5), its FRF experiment (section 5.1) and its config
// files.  Not real-time: a trial allocates its records up front and then runs
// the loop; everything else allocates freely.
//
// The loop (per sample k, t = k h, h = 125 us by default):
//   y_k   = table (encoder body) position + N(0, sigma_enc^2), quantised to
//           the encoder resolution when it is > 0
//   a_k   = POI acceleration, mean over [(k-1) h, k h]
//           (OdeTable::poi_acceleration_m_per_s2) + N(0, sigma_acc^2)
//   u_k   = C(r_k - y_k) + f_k      (Pid::update(y_k - r_k), feedforward in parallel)
//   the ODE table (flexible: table body + POI body, spring-damper) advances
//   one period with u_k held (zero-order hold).
// The records hold the values at t = k h (y_true, z_true before the step that
// starts at k h; acc over the period ending at k h).  Random numbers:
// std::mt19937_64 (the house Rng), one stream per sensor derived from the
// seed, so a seed gives the same trial bit for bit.
//
// Machine defaults (FlexibleMachineConfig): table 4 kg with 40 N s/m to the
// world, POI 0.5 kg on k = 5e5 N/m, c = 20 N s/m: first resonance 168.8 Hz,
// encoder anti-resonance 159.2 Hz, modal damping 2.1 %.  PID: a lead around a
// 40 Hz crossover (zero at 13.5 Hz, derivative pole at 122 Hz, integral
// zero at 5 Hz), measured by loop_margins on the exact discrete P^y: crossover
// 38.5 Hz, phase margin 52.2 deg, gain margin 34.1 dB at 510 Hz, gain
// reduction margin 20.1 dB at 7.4 Hz (the integrators), max |S| 1.32 at 66 Hz,
// closed-loop spectral radius 0.99647.  With the rigid-body feedforward
// f = c_t r' + (m_t + m_p) r'' the default task gives max |e^y| 13 um but
// max |e^z| 78 um at the POI (test_flexible_trial prints the figures).
//
// Reference tasks: concatenations of jerk-limited rest-to-rest moves
// (JerkLimitedTrajectory), each followed by a dwell, sampled exactly at k h.
// default_task(): four moves with different distances and accelerations
// (+2 mm at 10 m/s^2, -0.5 mm at 25, +5 mm at 5, -1 mm at 40); second_task():
// another three-move task for task-flexibility tests.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "poi_motion/control/pid.hpp"
#include "poi_motion/control/reference_task.hpp"
#include "poi_motion/control/trajectory.hpp"
#include "poi_motion/estimation/complementary_filter.hpp"
#include "poi_motion/identification/frf.hpp"
#include "poi_motion/identification/plant_models.hpp"
#include "poi_motion/learning/poi_learning.hpp"
#include "poi_motion/sim/ode_table.hpp"
#include "poi_motion/statistics.hpp"

namespace poi_motion {

// ---------------------------------------------------------------------------
// The machine

//! Sensors of the flexible machine.
struct FlexibleSensorParams {
  double sigma_encoder_m = 5e-9;               //!< encoder white noise [m], >= 0
  double encoder_resolution_m = 0.0;           //!< encoder quantisation step [m], >= 0, 0 = none
  double sigma_accelerometer_m_per_s2 = 0.01;  //!< accelerometer white noise at the POI [m/s^2], >= 0

  //! Throws ConfigError "<prefix>.<field> = <value>: <rule>".
  void validate(const std::string& prefix = "sensors") const;
};

//! The flexible ODE machine of seed 001 with its encoder PID.
struct FlexibleMachineConfig {
  double h_s = 125e-6;                 //!< sample period [s], > 0
  TableParams table = default_flexible_table();  //!< flexible must be true
  PidGains pid = default_flexible_pid();         //!< closes the loop on the encoder
  FlexibleSensorParams sensors;        //!< noise and quantisation
  std::uint64_t seed = 1;              //!< sensor noise seed

  //! The default table: 4 kg, 40 N s/m; POI 0.5 kg, 5e5 N/m, 20 N s/m; 8 substeps.
  static TableParams default_flexible_table();
  //! kp 9.5e4 N/m, ki 3.0e6 N/(m s), kd 1000 N s/m, tau 1.3 ms.
  static PidGains default_flexible_pid();
  //! Throws ConfigError "<prefix>.<field> = <value>: <rule>".
  void validate(const std::string& prefix = "machine") const;
};

//! Physical parameters of the configured table as a two-mass model.
TwoMassParams two_mass_params(const TableParams& table);

//! The time series of one trial, all of length N, sample k at t = k h.
struct FlexibleTrial {
  double h_s = 0.0;                        //!< sample period [s]
  std::vector<double> t_s;                 //!< k h [s]
  std::vector<double> r_m;                 //!< reference r [m]
  std::vector<double> v_ref_m_per_s;       //!< r' [m/s]
  std::vector<double> a_ref_m_per_s2;      //!< r'' [m/s^2]
  std::vector<double> f_n;                 //!< feedforward f [N]
  std::vector<double> u_n;                 //!< total force u = C e^y + f, held over [k h, (k+1) h) [N]
  std::vector<double> y_m;                 //!< measured encoder position y [m]
  std::vector<double> y_true_m;            //!< true table position [m]
  std::vector<double> z_true_m;            //!< true point-of-interest position z [m]
  std::vector<double> acc_m_per_s2;        //!< measured POI acceleration [m/s^2]
  std::vector<double> acc_true_m_per_s2;   //!< true POI acceleration, mean over the last period [m/s^2]
  std::vector<double> ey_m;                //!< e^y = r - y (measured) [m]
  std::vector<double> ez_true_m;           //!< e^z = r - z_true [m] (simulation only)

  //! Number of samples N.
  std::size_t size() const { return t_s.size(); }
};

//! What the machine shows at t = k h, before the force of sample k is applied.
struct FlexibleSample {
  double y_m = 0.0;               //!< measured encoder [m]
  double acc_m_per_s2 = 0.0;      //!< measured POI acceleration [m/s^2]
  double y_true_m = 0.0;          //!< true table position [m]
  double z_true_m = 0.0;          //!< true POI position [m]
  double acc_true_m_per_s2 = 0.0; //!< true POI acceleration, mean over the last period (0 at k = 0)
};

//! The plant side of a trial, one sample at a time: the ODE table and its
//! sensors (the ROS simulator drives it tick by tick; run_flexible_trial
//! wraps it with the PID, so both give the same numbers bit for bit).
class FlexibleMachine {
 public:
  //! Not real-time safe: builds the ODE world.  Throws ConfigError.
  FlexibleMachine(const FlexibleMachineConfig& cfg, std::uint64_t seed);
  //! Samples the sensors at t = k h (draws both noise streams).  Call once
  //! per sample, then apply().
  FlexibleSample measure();
  //! Holds force u [N] over the period and advances to t = (k+1) h.
  void apply(double u_n);
  std::size_t samples_done() const { return k_; }

 private:
  FlexibleSensorParams sensors_;
  OdeTable ode_;
  Rng rng_enc_, rng_acc_;
  std::size_t k_ = 0;
};

//! Noise seed of learning trial j (0-based) of a run with seed `seed`: every
//! trial has its own sensor noise, the same in poi_learn and through ROS.
std::uint64_t flexible_trial_seed(std::uint64_t seed, std::size_t trial);

//! Runs one trial with feedforward f (f.size() == ref.size()) and the noise
//! seed cfg.seed.  Throws ConfigError on a bad config, mismatched lengths or a
//! non-finite feedforward.
FlexibleTrial run_flexible_trial(const FlexibleMachineConfig& cfg, const Reference& ref,
                                 const std::vector<double>& f_n);
//! The same with an explicit noise seed.
FlexibleTrial run_flexible_trial(const FlexibleMachineConfig& cfg, const Reference& ref,
                                 const std::vector<double>& f_n, std::uint64_t seed);

// ---------------------------------------------------------------------------
// FRF experiment on the machine

//! FRFs measured on the flexible machine in closed loop.
struct FlexibleFrfMeasurement {
  Multisine excitation;   //!< the injected multisine (input disturbance, r = 0)
  Frf encoder;            //!< P^y = Y/U from the measured encoder [m/N]
  Frf accelerometer;      //!< A/U from the measured accelerometer [(m/s^2)/N]
  Frf poi;                //!< P^z from the accelerometer: accelerometer_to_position [m/N]
  Frf poi_true;           //!< P^z from the true POI position (simulation only, for checks) [m/N]
  double h_s = 0.0;       //!< sample period [s]
};

//! Injects the multisine as an input disturbance (the feedforward input with
//! r = 0) in the PID loop and estimates the FRFs from the total force u, the
//! encoder and the accelerometer.  The multisine's sample period must equal
//! cfg.h_s.  Throws ConfigError.
FlexibleFrfMeasurement measure_flexible_frf(const FlexibleMachineConfig& cfg, const MultisineParams& ms);

// ---------------------------------------------------------------------------
// Config files

//! config/flexible_machine.yaml: the machine, its PID, the sensors, the two
//! reference tasks and the FRF experiment.
struct FlexibleSetup {
  std::string source = "<memory>";          //!< file it came from
  FlexibleMachineConfig machine;            //!< machine, PID, sensors, seed
  ReferenceTask task = default_task();      //!< tasks.default
  ReferenceTask second_task = poi_motion::second_task();  //!< tasks.second
  MultisineParams identification;           //!< FRF experiment (sample period = machine.h_s)

  //! Throws ConfigError naming the key.
  void validate() const;
};

//! Parses YAML text (`source` names it in messages).  Every key names its
//! unit; unknown keys are refused.  Throws ConfigError naming the key path.
FlexibleSetup parse_flexible_setup(const std::string& yaml_text, const std::string& source = "<string>");
//! Reads and parses a file.  Throws ConfigError (content) or std::runtime_error (unreadable).
FlexibleSetup load_flexible_setup(const std::string& path);
//! The setup's task named "default" or "second"; throws ConfigError naming `key`.
const ReferenceTask& select_task(const FlexibleSetup& setup, const std::string& name,
                                 const std::string& key = "task");

//! The data of a simulated trial as the learning sees it (z_true included:
//! the "true error" baseline is a simulation-only choice).
TrialSignals signals_of(const FlexibleTrial& t);
//! The loop of the setup's machine, for PoiLearner.
LearningLoop learning_loop(const FlexibleSetup& setup);

}  // namespace poi_motion
