// Scenario files (YAML) of the single-process closed loop.  Every key names
// its unit (um, nm, ms, ...); the struct holds SI values.  A malformed or
// out-of-range file is refused with a ConfigError naming the key path, the
// value and the accepted range; unknown keys are refused too (typos).
// Not real-time safe.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "poi_motion/control/basis_ilc.hpp"
#include "poi_motion/control/supervisor.hpp"
#include "poi_motion/control/poi_controller.hpp"
#include "poi_motion/control/pid.hpp"
#include "poi_motion/control/trajectory.hpp"
#include "poi_motion/estimation/multirate_kf.hpp"
#include "poi_motion/model.hpp"
#include "poi_motion/sim/camera.hpp"
#include "poi_motion/sim/camera_errors.hpp"
#include "poi_motion/sim/ode_table.hpp"
#include "poi_motion/vision/die_localizer.hpp"

namespace poi_motion {

//! A die that slips on the table: its offset changes by amount_m at time_s.
struct SlipEvent {
  int die = 1;            //!< 1-based die index
  double time_s = 0.0;    //!< from the start of the run [s]
  double amount_m = 0.0;  //!< change of the die's offset [m]
};

//! How the filter takes the camera's error (estimator.camera_model).
enum class CameraModel {
  kAuto,      //!< kModelled when the camera has error sources and the file sets none of the camera keys, else kWhite
  kWhite,     //!< frames as white noise of R_v, with the file's estimator keys (the seed's filter)
  kModelled,  //!< the camera's model from camera_errors: R_v and the stamp, mode, floor, jitter, drift and field keys
};
const char* to_string(CameraModel m);

//! Which machine the closed loop runs on.
enum class Machine {
  kSynthetic,  //!< exact ZOH plant, vision = true die position + N(0, sigma_vision^2)
  kFull,       //!< ODE table, rendered camera frames, the die localiser
};
const char* to_string(Machine m);
Machine parse_machine(const std::string& s, const std::string& field);

//! The seed's Table I row for this setting, printed beside our figures.
struct SeedTable {
  std::vector<double> sse_m, mae_m, st_s;
  bool present() const { return !sse_m.empty(); }
};

struct Scenario {
  std::string name = "unnamed";
  std::string source = "<memory>";       //!< file it came from
  std::uint64_t seed = 1;

  // Die layout: die i sits at -(i-1) pitch + offset_i in the table frame.
  std::vector<double> offsets_m = {20e-6, 15e-6, 10e-6, 5e-6, 0.0};
  double pitch_m = 220e-6;
  double target_m = 220e-6;
  double iteration_s = 0.05;

  // Sensors (the true machine).
  double h_encoder_s = 125e-6;
  double h_vision_s = 1e-3;
  double tau_vision_s = 0.875e-3;
  double tau_vision_jitter_s = 0.0;      //!< extra delay, uniform in [0, jitter] per frame
  double sigma_encoder_m = 5e-9;
  double encoder_resolution_m = 0.0;     //!< quantisation step, 0 = none
  //! The synthetic machine's vision noise, independent per frame.  The full
  //! machine's frames carry their own (the rendered image, camera_errors):
  //! there it is added (the scene shifted by it) only when the file gives
  //! sensors.sigma_vision_um (sigma_vision_given).
  double sigma_vision_m = 3.5e-6;
  bool sigma_vision_given = false;       //!< sensors.sigma_vision_um is in the file
  double frame_drop_probability = 0.0;
  //! The localiser reports a neighbouring die (+-pitch): the synthetic
  //! measurement is off by a pitch; the full machine's scene is shifted by
  //! one, so the localiser really sees the neighbour where the die should be.
  double outlier_probability = 0.0;
  std::vector<SlipEvent> slips;
  double drift_m_per_s = 0.0;            //!< every die's offset drifts at this rate (full and synthetic)
  double vibration_amplitude_m = 0.0;    //!< vibration of the point of interest, amplitude [m]
  double vibration_frequency_hz = 0.0;   //!< and frequency [Hz]
  double accelerometer_noise_density = 0.0;  //!< at the POI [m/s^2/sqrt(Hz)] (recorded only)

  Machine machine = Machine::kSynthetic;
  TableParams table;                     //!< full machine: the ODE table (plant fields from `plant`)
  CameraParams camera;                   //!< full machine: the renderer
  //! The camera's error from its physical causes, in effect (both machines).  With
  //! camera_errors.profile absent from the file it is the machine's camera, chosen by
  //! set_machine: ideal on the synthetic machine (its frames are the seed's white
  //! sensors.sigma_vision_um), faithful on the full machine (the camera of a real bonder).
  CameraErrorParams camera_errors;
  bool camera_errors_by_machine = false;     //!< camera_errors.profile is not in the file
  CameraErrorParams camera_errors_ideal;     //!< the file's camera_errors keys on the ideal profile
  CameraErrorParams camera_errors_faithful;  //!< and on the faithful one
  //! estimator.camera_model (resolved by set_machine for the camera in effect).
  CameraModel camera_model = CameraModel::kAuto;
  bool camera_keys_given = false;  //!< the file sets one of the estimator's camera keys by hand
  LocalizerParams localizer;             //!< full machine: the die localiser
  double localizer_sigma_m = 0.05e-6;    //!< full machine: the localiser's accuracy (bench_vision: 0.043 um), the filter's R_v
                                         //!< (with sensors.sigma_vision_um given: sqrt(localizer^2 + sigma_vision^2))
  //! estimator.sigma_vision_um [m]: the filter's R_v on either machine; < 0: the machine's
  //! (sigma_vision_m, or on the full machine localizer and the added noise in quadrature).
  double estimator_sigma_vision_m = -1.0;
  //! The full machine's added white vision noise [m]: sigma_vision_m when given, else 0.
  double full_machine_vision_noise_m() const { return sigma_vision_given ? sigma_vision_m : 0.0; }

  MassDamperParams plant;                //!< the true plant (and the filter's model)
  double force_noise_n = 0.02;           //!< process force noise on the true plant [N]
  double amplifier_limit_n = 300.0;      //!< the simulated amplifier's own force limit [N] (table.amplifier_limit_n)
  double limit_switch_m = 0.25;          //!< the simulated drive's limit switches at +-this [m] (table.limit_switch_mm)

  EstimatorParams estimator;             //!< sensor fields are filled from the above
  PidGains pid;
  JerkLimits trajectory;
  BasisIlcParams ilc;
  SupervisorParams supervisor;  //!< the `supervisor:` section (limits, watchdogs, safe stop)
  SeedTable seed_table;

 private:
  //! The estimator's camera keys as the file gave them, while set_machine has derived them.
  EstimatorParams camera_keys_file_;
  bool camera_keys_derived_ = false;
 public:

  //! Selects the machine, and with it the machine's camera when the file names
  //! no profile; the filter's R_v follows (sigma_vision on the synthetic machine,
  //! the localiser's accuracy on the full one), and with the camera modelled
  //! (camera_modelled()) the filter's camera keys are set from camera_errors.
  void set_machine(Machine m);
  //! Sets the camera explicitly (no longer the machine's default) and re-applies set_machine.
  void set_camera_errors(const CameraErrorParams& ce);
  //! The file's camera_errors keys on the named profile ("ideal" or "faithful"); throws ConfigError.
  void select_camera_profile(const std::string& profile);
  //! The filter models the camera: camera_model, resolved for the camera in effect.
  bool camera_modelled() const;
  //! The white part of the frames' error on this machine [m]: sensors.sigma_vision_um on the synthetic
  //! machine, the localiser's accuracy and the added noise in quadrature on the full one.
  double white_vision_sigma_m() const;
  int ticks_per_iteration() const;
  //! The controller's parameters (the estimator's sensor fields filled from the above).
  PoiControllerParams controller_params() const;
  //! The controller's job: the nominal offset -(i-1) pitch of every die, in
  //! order (the layout, not the offsets: the controller does not know them).
  std::vector<double> die_nominals_m() const;
  int total_ticks() const { return ticks_per_iteration() * static_cast<int>(offsets_m.size()); }
  //! Throws ConfigError naming the key.
  void validate() const;
};

//! A shipped config file by name: config/<file> from the working directory
//! (the repository) when it is there, else the installed copy
//! (<install>/share/poi_motion/config/<file>): the apps' defaults, so that they
//! run from anywhere.
std::string shipped_config_path(const std::string& file);
//! The apps' default scenario: shipped_config_path("scenario1_hv1.yaml").
std::string default_scenario_path();

//! Parses YAML text; `source` names it in error messages.
Scenario parse_scenario(const std::string& yaml_text, const std::string& source = "<string>");
//! Reads and parses a file.  Throws ConfigError (bad content) or std::runtime_error (unreadable).
Scenario load_scenario(const std::string& path);

}  // namespace poi_motion
