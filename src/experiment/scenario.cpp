#include "poi_motion/experiment/scenario.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>

#include "poi_motion/validation.hpp"
#include "../yaml_section.hpp"

namespace poi_motion {

using detail::Section;

const char* to_string(Machine m) { return m == Machine::kFull ? "full" : "synthetic"; }

Machine parse_machine(const std::string& s, const std::string& field) {
  if (s == "synthetic") return Machine::kSynthetic;
  if (s == "full") return Machine::kFull;
  throw ConfigError(field + " = '" + s + "': must be one of 'synthetic', 'full'");
}

const char* to_string(CameraModel m) {
  switch (m) {
    case CameraModel::kAuto: return "auto";
    case CameraModel::kWhite: return "white";
    case CameraModel::kModelled: return "modelled";
  }
  return "?";
}

namespace {

CameraModel parse_camera_model(const std::string& s, const std::string& field) {
  for (CameraModel m : {CameraModel::kAuto, CameraModel::kWhite, CameraModel::kModelled}) {
    if (s == to_string(m)) return m;
  }
  throw ConfigError(field + " = '" + s + "': must be one of 'auto', 'white', 'modelled'");
}

// The estimator's camera keys (what camera_model: modelled sets).
void copy_camera_keys(const EstimatorParams& from, EstimatorParams& to) {
  to.vision_stamp_offset_s = from.vision_stamp_offset_s;
  to.camera_mode_hz = from.camera_mode_hz;
  to.camera_mode_damping = from.camera_mode_damping;
  to.camera_mode_m_per_n = from.camera_mode_m_per_n;
  to.camera_mode_floor_m = from.camera_mode_floor_m;
  to.bias_random_walk_m_per_sqrt_s = from.bias_random_walk_m_per_sqrt_s;
  to.vision_jitter_s = from.vision_jitter_s;
  to.field_random_walk_m_per_sqrt_m = from.field_random_walk_m_per_sqrt_m;
}

// The field calibration residual's change over one move (a pitch) as a walk
// in the distance travelled [m/sqrt(m)]: its structure function D(L) =
// 2 sigma^2 (1 - cos(2 pi L / period)) + (scale L)^2 per metre; against a
// mark `offset` away both places move together and the difference's periodic
// part is |2 sin(pi offset / period)| as large (the scale cancels).
double field_walk_m_per_sqrt_m(const CameraErrorParams& ce, double pitch_m) {
  const double L = pitch_m, k = 2.0 * M_PI / ce.calibration_period_m;
  const double a2 = ce.fiducial ? std::pow(2.0 * std::sin(0.5 * k * ce.fiducial_offset_m), 2) : 1.0;
  const double D = 2.0 * ce.calibration_sigma_m * ce.calibration_sigma_m * a2 * (1.0 - std::cos(k * L)) +
                   (ce.fiducial ? 0.0 : std::pow(ce.calibration_scale * L, 2));
  return std::sqrt(D / L);
}

}  // namespace

double Scenario::white_vision_sigma_m() const {
  return machine == Machine::kFull ? std::hypot(localizer_sigma_m, full_machine_vision_noise_m()) : sigma_vision_m;
}

bool Scenario::camera_modelled() const {
  return camera_model == CameraModel::kModelled ||
         (camera_model == CameraModel::kAuto && !camera_errors.ideal() && !camera_keys_given);
}

void Scenario::set_machine(Machine m) {
  if (camera_errors_by_machine) camera_errors = m == Machine::kFull ? camera_errors_faithful : camera_errors_ideal;
  if (m == Machine::kFull && camera_errors.fiducial) {
    throw ConfigError("camera_errors.fiducial = true: the full machine does not render a fiducial (the synthetic "
                      "machine only)");
  }
  machine = m;
  estimator.vision_measures_offset = camera_errors.fiducial;  // the frames are the die against the mark
  const double white = white_vision_sigma_m();
  if (camera_modelled()) {
    // What can be modelled of the camera, is (README, "the estimators side by
    // side"): the exposure's stamp, the bridge on the force and its floor as
    // two states, the drift's walk on the offset, the jitter in R_v, the field
    // residual as a walk over the travel; R_v is what stays white per frame.
    if (!camera_keys_derived_) copy_camera_keys(estimator, camera_keys_file_);
    camera_keys_derived_ = true;
    const CameraErrorParams& ce = camera_errors;
    EstimatorParams& ep = estimator;
    ep.vision_stamp_offset_s = ce.stamp_offset_s;
    ep.camera_mode_hz = ce.vibration_hz;
    ep.camera_mode_damping = ce.vibration_damping;
    ep.camera_mode_m_per_n = ce.vibration_m_per_n;
    ep.camera_mode_floor_m = ce.vibration_floor_m;
    // The offset state carries the die's offset plus the drift (camera data
    // cannot tell them apart), so the drift's walk is the offset's; against a
    // fiducial the drift cancels.
    ep.bias_random_walk_m_per_sqrt_s = std::hypot(camera_keys_file_.bias_random_walk_m_per_sqrt_s,
                                                  ce.fiducial ? 0.0 : ce.drift_random_walk_m_per_sqrt_s);
    ep.vision_jitter_s = ce.trigger_jitter_s;
    ep.field_random_walk_m_per_sqrt_m = field_walk_m_per_sqrt_m(ce, pitch_m);
    const double mark = ce.fiducial ? ce.fiducial_sigma_m : 0.0;
    ep.sigma_vision_m = estimator_sigma_vision_m > 0.0
                            ? estimator_sigma_vision_m
                            : std::sqrt(ce.edge_frame_sigma_m * ce.edge_frame_sigma_m + mark * mark + white * white);
  } else {
    if (camera_keys_derived_) copy_camera_keys(camera_keys_file_, estimator);
    camera_keys_derived_ = false;
    estimator.sigma_vision_m = estimator_sigma_vision_m > 0.0 ? estimator_sigma_vision_m : white;
  }
}

void Scenario::set_camera_errors(const CameraErrorParams& ce) {
  camera_errors_by_machine = false;
  camera_errors = ce;
  set_machine(machine);
}

void Scenario::select_camera_profile(const std::string& profile) {
  if (profile == "ideal") {
    set_camera_errors(camera_errors_ideal);
  } else if (profile == "faithful") {
    set_camera_errors(camera_errors_faithful);
  } else {
    throw ConfigError("camera profile = '" + profile + "': must be 'ideal' (every source off) or 'faithful'");
  }
}

int Scenario::ticks_per_iteration() const {
  return static_cast<int>(std::llround(iteration_s / h_encoder_s));
}

PoiControllerParams Scenario::controller_params() const {
  PoiControllerParams p;
  p.h_s = h_encoder_s;
  p.iteration_s = iteration_s;
  p.target_m = target_m;
  p.plant = plant;
  p.estimator = estimator;
  p.pid = pid;
  p.trajectory = trajectory;
  p.ilc = ilc;
  p.supervisor = supervisor;
  return p;
}

std::vector<double> Scenario::die_nominals_m() const {
  std::vector<double> d(offsets_m.size());
  for (std::size_t i = 0; i < d.size(); ++i) d[i] = -static_cast<int>(i) * pitch_m;
  return d;
}

void Scenario::validate() const {
  require(!offsets_m.empty(), "dies.offsets_um (length)", 0.0, "must list at least one die");
  require_positive("dies.pitch_um", pitch_m);
  require_positive("dies.iteration_ms", iteration_s);
  require_positive("sensors.h_encoder_ms", h_encoder_s);
  require(iteration_s / h_encoder_s * static_cast<double>(offsets_m.size()) <= 1e9, "dies.iteration_ms",
          iteration_s * 1e3, "gives more than 1e9 ticks in the run (iterations x dies / h_encoder)");
  require(std::fabs(iteration_s / h_encoder_s - ticks_per_iteration()) < 1e-6, "dies.iteration_ms",
          iteration_s * 1e3, "must be a whole number of encoder periods");
  // Die i sits at -(i-1) pitch + Delta_i: the street between neighbours must
  // be one the localiser separates (DieLocalizer::kMinStreetPx), or the
  // camera could report the neighbour as the die.
  const double min_gap_m = DieLocalizer::kMinStreetPx * camera.pixel_m;
  for (std::size_t i = 0; i + 1 < offsets_m.size(); ++i) {
    const double gap_m = pitch_m - camera.die_size_m + offsets_m[i] - offsets_m[i + 1];
    if (!(gap_m >= min_gap_m - 1e-12)) {
      std::ostringstream o;
      o << "dies " << i + 1 << " and " << i + 2 << " (offsets " << offsets_m[i] * 1e6 << " and "
        << offsets_m[i + 1] * 1e6 << " um) leave a street of " << gap_m * 1e6
        << " um: the localiser separates dies " << DieLocalizer::kMinStreetPx << " px = " << min_gap_m * 1e6
        << " um apart and more; consecutive offsets must satisfy Delta_i - Delta_(i+1) >= die size - pitch + "
        << min_gap_m * 1e6 << " um = " << (camera.die_size_m - pitch_m + min_gap_m) * 1e6 << " um";
      throw ConfigError("dies.offsets_um[" + std::to_string(i + 1) + "] = " + std::to_string(offsets_m[i + 1] * 1e6) +
                        ": " + o.str());
    }
  }
  for (const SlipEvent& s : slips) {
    require(s.die >= 1 && s.die <= static_cast<int>(offsets_m.size()), "disturbances.slips[].die", s.die,
            "must name a die in [1, " + std::to_string(offsets_m.size()) + "]");
  }
  plant.validate("plant");
  table.validate("table");
  camera.validate("camera");
  camera_errors.validate("camera_errors");
  if (camera_errors_by_machine) {  // the file's keys on the other machine's profile too
    camera_errors_ideal.validate("camera_errors");
    camera_errors_faithful.validate("camera_errors");
  }
  localizer.validate("localizer");
  require_positive("localizer.sigma_um", localizer_sigma_m);
  estimator.validate("estimator");
  require(supervisor.offset_max_m < 0.5 * pitch_m, "supervisor.offset_max_um",
          std::round(supervisor.offset_max_m * 1e12) / 1e6,
          "must be < half the pitch = " + format_value(0.5 * pitch_m * 1e6) + " um (a die that far off is its neighbour)");
  // A die further off than half a pitch is indistinguishable from its
  // neighbour: the slip detector must not follow the camera onto it.
  require(estimator.slip_max_m < 0.5 * pitch_m, "estimator.slip_max_um", std::round(estimator.slip_max_m * 1e12) / 1e6,
          "must be < half the pitch = " + format_value(0.5 * pitch_m * 1e6) + " um");
  // The machine's own limit switches sit outside the controller's travel
  // window: the supervisor stops the table first, the switches only when it
  // cannot (a forged command, a dead controller).
  require(limit_switch_m > std::max(std::fabs(supervisor.travel_min_m), std::fabs(supervisor.travel_max_m)),
          "table.limit_switch_mm", limit_switch_m * 1e3,
          "must lie outside the supervisor's travel window [" + format_value(supervisor.travel_min_m * 1e3) + ", " +
              format_value(supervisor.travel_max_m * 1e3) + "] mm");
  pid.validate("controller");
  trajectory.validate("trajectory");
  ilc.validate("ilc");
  supervisor.validate("supervisor");
  if (seed_table.present() || !seed_table.mae_m.empty() || !seed_table.st_s.empty()) {
    require(seed_table.sse_m.size() == offsets_m.size() && seed_table.mae_m.size() == offsets_m.size() &&
                seed_table.st_s.size() == offsets_m.size(),
            "seed_table1 (length)", static_cast<double>(seed_table.sse_m.size()),
            "sse_um, mae_um and st_ms must each have one entry per die");
  }
}

namespace {

Scenario scenario_from_node(const YAML::Node& root, const std::string& source) {
  try {
    Scenario sc;
    sc.source = source;
    Section top(root, "");
    sc.name = top.text("name", sc.name);
    sc.seed = static_cast<std::uint64_t>(top.integer("seed", 1.0, 0.0, 9.007199254740992e15));

    Section sim(top.get("simulation"), "simulation");
    sc.machine = parse_machine(sim.text("machine", to_string(sc.machine)), "simulation.machine");
    sim.finish();

    Section dies(top.get("dies"), "dies");
    // As many as a PlaceDies goal may list (a soak of the wall-clock loop is 12 000 dies, 10 minutes).
    sc.offsets_m = dies.numbers("offsets_um", sc.offsets_m, 1e-6, -1000.0, 1000.0, 1, 100000);
    sc.pitch_m = dies.number("pitch_um", 220e-6, 1e-6, 1.0, 1e5);
    sc.target_m = dies.number("target_um", 220e-6, 1e-6, -1e6, 1e6);
    sc.iteration_s = dies.number("iteration_ms", 0.05, 1e-3, 1.0, 1e5);
    dies.finish();

    Section sen(top.get("sensors"), "sensors");
    // Periods are kept in file units too, so that cross-key messages quote the file.
    const double h_encoder_ms = sen.number("h_encoder_ms", 0.125, 1.0, 1e-3, 100.0);
    const double h_vision_ms = sen.number("h_vision_ms", 1.0, 1.0, 1e-3, 1e4);
    const double tau_vision_ms = sen.number("tau_vision_ms", 0.875, 1.0, 0.0, 1e4);
    const double jitter_ms = sen.number("tau_vision_jitter_ms", 0.0, 1.0, 0.0, 1e4);
    sc.h_encoder_s = h_encoder_ms * 1e-3;
    sc.h_vision_s = h_vision_ms * 1e-3;
    sc.tau_vision_s = tau_vision_ms * 1e-3;
    sc.tau_vision_jitter_s = jitter_ms * 1e-3;
    sc.sigma_encoder_m = sen.number("sigma_encoder_nm", 5e-9, 1e-9, 1e-3, 1e6);
    sc.encoder_resolution_m = sen.number("encoder_resolution_nm", 0.0, 1e-9, 0.0, 1e6);
    sc.sigma_vision_given = sen.has("sigma_vision_um");
    sc.sigma_vision_m = sen.number("sigma_vision_um", 3.5e-6, 1e-6, 1e-6, 1e4);
    sc.frame_drop_probability = sen.number("frame_drop_probability", 0.0, 1.0, 0.0, 1.0);
    sc.outlier_probability = sen.number("outlier_probability", 0.0, 1.0, 0.0, 1.0);
    sc.accelerometer_noise_density =
        sen.number("accelerometer_noise_ug_per_sqrt_hz", 0.0, 9.80665e-6, 0.0, 1e9);
    sen.finish();
    require(h_vision_ms >= h_encoder_ms, "sensors.h_vision_ms", h_vision_ms,
            "must be >= sensors.h_encoder_ms = " + format_value(h_encoder_ms));

    Section dist(top.get("disturbances"), "disturbances");
    const YAML::Node slips = dist.get("slips");
    if (Section::present(slips)) {
      if (!slips.IsSequence()) throw ConfigError("disturbances.slips: must be a list of {die, time_ms, amount_um}");
      for (std::size_t i = 0; i < slips.size(); ++i) {
        Section s(slips[i], "disturbances.slips[" + std::to_string(i) + "]");
        SlipEvent ev;
        ev.die = static_cast<int>(s.integer("die", 1.0, 1.0, 100000.0));
        ev.time_s = s.number("time_ms", 0.0, 1e-3, 0.0, 1e9);
        ev.amount_m = s.number("amount_um", 0.0, 1e-6, -1e4, 1e4);
        s.finish();
        sc.slips.push_back(ev);
      }
    }
    sc.drift_m_per_s = dist.number("drift_um_per_s", 0.0, 1e-6, -1e6, 1e6);
    sc.vibration_amplitude_m = dist.number("vibration_amplitude_um", 0.0, 1e-6, 0.0, 1e4);
    sc.vibration_frequency_hz = dist.number("vibration_frequency_hz", 0.0, 1.0, 0.0, 1e5);
    dist.finish();

    Section pl(top.get("plant"), "plant");
    sc.plant.mass_kg = pl.number("mass_kg", sc.plant.mass_kg, 1.0, 1e-3, 1e4);
    sc.plant.damping_n_s_per_m = pl.number("damping_n_s_per_m", sc.plant.damping_n_s_per_m, 1.0, 0.0, 1e6);
    sc.force_noise_n = pl.number("force_noise_n", sc.force_noise_n, 1.0, 0.0, 1e3);
    pl.finish();

    Section tb(top.get("table"), "table");
    sc.table.table = sc.plant;
    sc.table.coulomb_friction_n = tb.number("coulomb_friction_n", sc.table.coulomb_friction_n, 1.0, 0.0, 1e4);
    sc.table.flexible = tb.boolean("flexible", sc.table.flexible);
    sc.table.poi_mass_kg = tb.number("poi_mass_kg", sc.table.poi_mass_kg, 1.0, 1e-4, 1e4);
    sc.table.poi_stiffness_n_per_m = tb.number("poi_stiffness_n_per_m", sc.table.poi_stiffness_n_per_m, 1.0, 1e-3, 1e12);
    sc.table.poi_damping_n_s_per_m = tb.number("poi_damping_n_s_per_m", sc.table.poi_damping_n_s_per_m, 1.0, 0.0, 1e9);
    sc.table.substeps = static_cast<int>(tb.integer("substeps", sc.table.substeps, 1.0, 1000.0));
    sc.amplifier_limit_n = tb.number("amplifier_limit_n", sc.amplifier_limit_n, 1.0, 1e-3, 1e6);
    sc.limit_switch_m = tb.number("limit_switch_mm", sc.limit_switch_m, 1e-3, 1e-3, 1e6);
    tb.finish();

    Section cam(top.get("camera"), "camera");
    CameraParams& cp = sc.camera;
    cp.width_px = static_cast<int>(cam.integer("width_px", cp.width_px, 16.0, 4096.0));
    cp.height_px = static_cast<int>(cam.integer("height_px", cp.height_px, 16.0, 4096.0));
    cp.pixel_m = cam.number("pixel_um", cp.pixel_m, 1e-6, 1e-3, 1e3);
    cp.die_size_m = cam.number("die_size_um", cp.die_size_m, 1e-6, 1.0, 1e5);
    cp.background_grey = cam.number("background_grey", cp.background_grey, 1.0, 0.0, 255.0);
    cp.die_grey = cam.number("die_grey", cp.die_grey, 1.0, 0.0, 255.0);
    cp.optics_blur_sigma_px = cam.number("optics_blur_sigma_px", cp.optics_blur_sigma_px, 1.0, 0.0, 50.0);
    cp.exposure_s = cam.number("exposure_us", cp.exposure_s, 1e-6, 0.0, 1e5);
    cp.illumination_falloff = cam.number("illumination_falloff", cp.illumination_falloff, 1.0, 0.0, 0.9);
    cp.illumination_gradient = cam.number("illumination_gradient", cp.illumination_gradient, 1.0, -0.5, 0.5);
    cp.read_noise_grey = cam.number("read_noise_grey", cp.read_noise_grey, 1.0, 0.0, 255.0);
    cp.electrons_per_grey = cam.number("electrons_per_grey", cp.electrons_per_grey, 1.0, 0.0, 1e6);
    cam.finish();

    // The camera's error from its physical causes: a profile, then any key.
    Section ce(top.get("camera_errors"), "camera_errors");
    sc.camera_errors_by_machine = !ce.has("profile");
    const std::string profile = ce.text("profile", "by machine");
    if (!sc.camera_errors_by_machine && profile != "ideal" && profile != "faithful") {
      throw ConfigError("camera_errors.profile = '" + profile + "': must be 'ideal' (every source off) or 'faithful'");
    }
    // The file's keys on either profile: the machine's default picks one
    // (set_machine), poi_run --camera another.
    for (CameraErrorParams* base : {&sc.camera_errors_ideal, &sc.camera_errors_faithful}) {
      CameraErrorParams& er = *base;
      er = base == &sc.camera_errors_faithful ? CameraErrorParams::faithful(cp.exposure_s) : CameraErrorParams{};
      er.vibration_hz = ce.number("vibration_hz", er.vibration_hz, 1.0, 1e-3, 1e4);
      er.vibration_damping = ce.number("vibration_damping", er.vibration_damping, 1.0, 1e-4, 0.99);
      er.vibration_m_per_n = ce.number("vibration_nm_per_n", er.vibration_m_per_n, 1e-9, 0.0, 1e6);
      er.vibration_floor_m = ce.number("vibration_floor_um", er.vibration_floor_m, 1e-6, 0.0, 1e3);
      er.edge_die_sigma_m = ce.number("edge_die_um", er.edge_die_sigma_m, 1e-6, 0.0, 1e3);
      er.edge_frame_sigma_m = ce.number("edge_frame_um", er.edge_frame_sigma_m, 1e-6, 0.0, 1e3);
      er.drift_offset_sigma_m = ce.number("drift_offset_um", er.drift_offset_sigma_m, 1e-6, 0.0, 1e3);
      er.drift_random_walk_m_per_sqrt_s =
          ce.number("drift_random_walk_um_per_sqrt_s", er.drift_random_walk_m_per_sqrt_s, 1e-6, 0.0, 1e3);
      er.calibration_scale = ce.number("calibration_scale_ppm", er.calibration_scale, 1e-6, -1e4, 1e4);
      er.calibration_sigma_m = ce.number("calibration_um", er.calibration_sigma_m, 1e-6, 0.0, 1e3);
      er.calibration_period_m = ce.number("calibration_period_um", er.calibration_period_m, 1e-6, 1.0, 1e6);
      er.stamp_offset_s = ce.number("stamp_offset_us", er.stamp_offset_s, 1e-6, -1e4, 1e4);
      er.trigger_jitter_s = ce.number("trigger_jitter_us", er.trigger_jitter_s, 1e-6, 0.0, 1e4);
      er.fiducial = ce.boolean("fiducial", er.fiducial);
      er.fiducial_offset_m = ce.number("fiducial_offset_um", er.fiducial_offset_m, 1e-6, -1e4, 1e4);
      er.fiducial_sigma_m = ce.number("fiducial_sigma_um", er.fiducial_sigma_m, 1e-6, 0.0, 1e3);
    }
    ce.finish();
    // (by machine: set_machine below chooses again)
    sc.camera_errors = profile == "faithful" ? sc.camera_errors_faithful : sc.camera_errors_ideal;

    Section loc(top.get("localizer"), "localizer");
    LocalizerParams& lp = sc.localizer;
    lp.pixel_m = cp.pixel_m;
    lp.die_size_m = cp.die_size_m;
    lp.subpixel = loc.boolean("subpixel", lp.subpixel);
    lp.size_tolerance = loc.number("size_tolerance", lp.size_tolerance, 1.0, 1e-3, 0.99);
    lp.canny_low = loc.number("canny_low", lp.canny_low, 1.0, 0.0, 1e4);
    lp.canny_high = loc.number("canny_high", lp.canny_high, 1.0, 0.0, 1e4);
    lp.hough_threshold = static_cast<int>(loc.integer("hough_threshold", lp.hough_threshold, 1.0, 1e5));
    lp.hough_min_length_px = loc.number("hough_min_length_px", lp.hough_min_length_px, 1.0, 1.0, 1e4);
    lp.hough_max_gap_px = loc.number("hough_max_gap_px", lp.hough_max_gap_px, 1.0, 0.0, 1e4);
    lp.vertical_tolerance_deg = loc.number("vertical_tolerance_deg", lp.vertical_tolerance_deg, 1.0, 0.0, 45.0);
    lp.ambiguity_px = loc.number("ambiguity_px", lp.ambiguity_px, 1.0, 0.0, 1e4);
    sc.localizer_sigma_m = loc.number("sigma_um", sc.localizer_sigma_m, 1e-6, 1e-6, 1e4);
    loc.finish();

    EstimatorParams& ep = sc.estimator;
    Section es(top.get("estimator"), "estimator");
    ep.fusion = parse_delayed_fusion(es.text("fusion", to_string(ep.fusion)), "estimator.fusion");
    ep.bias = parse_bias_handling(es.text("bias", to_string(ep.bias)), "estimator.bias");
    ep.gating = es.boolean("gating", ep.gating);
    ep.gate_probability = es.number("gate_probability", ep.gate_probability, 1.0, 0.5, 1.0);
    ep.encoder_gate_m = es.number("encoder_gate_um", ep.encoder_gate_m, 1e-6, 0.0, 1e6);
    ep.vision_stamp_offset_s = es.number("vision_stamp_offset_us", ep.vision_stamp_offset_s, 1e-6, -1e6, 1e6);
    ep.camera_mode_hz = es.number("camera_mode_hz", ep.camera_mode_hz, 1.0, 1e-3, 1e4);
    ep.camera_mode_damping = es.number("camera_mode_damping", ep.camera_mode_damping, 1.0, 1e-4, 0.99);
    ep.camera_mode_m_per_n = es.number("camera_mode_nm_per_n", ep.camera_mode_m_per_n, 1e-9, 0.0, 1e6);
    ep.camera_mode_floor_m = es.number("camera_mode_floor_um", ep.camera_mode_floor_m, 1e-6, 0.0, 1e3);
    // [um/sqrt(mm)] -> [m/sqrt(m)]: 1e-6 / sqrt(1e-3).
    ep.field_random_walk_m_per_sqrt_m = es.number("field_random_walk_um_per_sqrt_mm", ep.field_random_walk_m_per_sqrt_m,
                                                  1e-6 / std::sqrt(1e-3), 0.0, 1e4);
    ep.vision_jitter_s = es.number("vision_jitter_us", ep.vision_jitter_s, 1e-6, 0.0, 1e4);
    sc.camera_model = parse_camera_model(es.text("camera_model", to_string(sc.camera_model)), "estimator.camera_model");
    for (const char* key : {"vision_stamp_offset_us", "camera_mode_hz", "camera_mode_damping", "camera_mode_nm_per_n",
                            "camera_mode_floor_um", "field_random_walk_um_per_sqrt_mm", "vision_jitter_us"}) {
      if (!es.has(key)) continue;
      sc.camera_keys_given = true;
      if (sc.camera_model == CameraModel::kModelled) {
        throw ConfigError(std::string("estimator.") + key + ": set from camera_errors by estimator.camera_model = "
                          "'modelled'; give camera_model 'white' to set the camera keys by hand");
      }
    }
    // The filter's R_v when it should not be the machine's (a camera whose
    // error the machine's key does not say: camera_errors' faithful profile).
    sc.estimator_sigma_vision_m = es.number("sigma_vision_um", -1e-6, 1e-6, 1e-6, 1e4);
    ep.initial_position_sigma_m = es.number("initial_position_sigma_um", ep.initial_position_sigma_m, 1e-6, 1e-6, 1e6);
    ep.initial_velocity_sigma_m_per_s =
        es.number("initial_velocity_sigma_mm_per_s", ep.initial_velocity_sigma_m_per_s, 1e-3, 1e-6, 1e6);
    ep.initial_bias_sigma_m = es.number("initial_bias_sigma_um", ep.initial_bias_sigma_m, 1e-6, 0.0, 1e6);
    ep.die_change_sigma_m = es.number("die_change_sigma_um", ep.die_change_sigma_m, 1e-6, 0.0, 1e6);
    ep.bias_random_walk_m_per_sqrt_s =
        es.number("bias_random_walk_um_per_sqrt_s", ep.bias_random_walk_m_per_sqrt_s, 1e-6, 0.0, 1e6);
    ep.slip_detection = es.boolean("slip_detection", ep.slip_detection);
    ep.cusum_drift = es.number("cusum_drift", ep.cusum_drift, 1.0, 1e-6, 100.0);
    ep.cusum_threshold = es.number("cusum_threshold", ep.cusum_threshold, 1.0, 1e-6, 1e6);
    ep.cusum_clip = es.number("cusum_clip", ep.cusum_clip, 1.0, 1e-6, 1e6);
    ep.slip_reopen_sigma_m = es.number("slip_reopen_sigma_um", ep.slip_reopen_sigma_m, 1e-6, 0.0, 1e6);
    ep.slip_max_m = es.number("slip_max_um", ep.slip_max_m, 1e-6, 1e-3, 1e6);
    ep.threshold_m = es.number("threshold_um", -1e-6, 1e-6, 0.0, 1e6);  // absent or ~: (s_e + s_v)/2
    ep.history_s = es.number("history_ms", 0.0, 1e-3, 0.0, 1e5);
    ep.vision_timeout_s = es.number("vision_timeout_ms", 0.0, 1e-3, 0.0, 1e6);
    es.finish();
    if (ep.fusion == DelayedFusion::kLarsen) {
      require(tau_vision_ms < h_vision_ms, "sensors.tau_vision_ms", tau_vision_ms,
              "must be < sensors.h_vision_ms = " + format_value(h_vision_ms) +
                  " with estimator.fusion 'larsen' (one frame in flight); use estimator.fusion 'repropagate'");
    }
    if (ep.history_s > 0.0) {
      const double need_ms = tau_vision_ms + jitter_ms + h_encoder_ms;
      require(ep.history_s * 1e3 >= need_ms, "estimator.history_ms", ep.history_s * 1e3,
              "must cover the longest delay, sensors.tau_vision_ms + tau_vision_jitter_ms + h_encoder_ms = " +
                  format_value(need_ms));
    }
    ep.plant = sc.plant;
    ep.h_encoder_s = sc.h_encoder_s;
    ep.h_vision_s = sc.h_vision_s;
    ep.tau_vision_s = sc.tau_vision_s;
    ep.sigma_encoder_m = sc.sigma_encoder_m;
    if (sc.camera_errors.fiducial && ep.bias != BiasHandling::kAugmented) {
      throw ConfigError("camera_errors.fiducial = true: needs estimator.bias 'augmented' (the frames then measure the "
                        "die's offset, a state of the filter), not '" + std::string(to_string(ep.bias)) + "'");
    }
    sc.set_machine(sc.machine);  // R_v: the noise of what the filter receives (and the camera's model)
    ep.sigma_force_n = sc.force_noise_n;
    if (sc.tau_vision_jitter_s > 0.0 && ep.history_s == 0.0) {
      ep.history_s = 2.0 * (sc.tau_vision_s + sc.tau_vision_jitter_s) + 2.0 * sc.h_vision_s + 2e-3;
    }

    Section ct(top.get("controller"), "controller");
    sc.pid.kp_n_per_m = ct.number("kp_n_per_m", 2.16e6, 1.0, 0.0, 1e12);
    sc.pid.ki_n_per_m_s = ct.number("ki_n_per_m_s", 2.7e8, 1.0, 0.0, 1e15);
    sc.pid.kd_n_s_per_m = ct.number("kd_n_s_per_m", 4725.0, 1.0, 0.0, 1e9);
    const double fc = ct.number("derivative_cutoff_hz", 2000.0, 1.0, 0.0, 1e6);
    sc.pid.derivative_tau_s = fc > 0.0 ? 1.0 / (2.0 * M_PI * fc) : 0.0;
    sc.pid.integral_limit_n = ct.number("integral_limit_n", 20.0, 1.0, 1e-9, 1e6);
    const double fmax = ct.number("force_limit_n", 200.0, 1.0, 1e-9, 1e6);
    sc.pid.output_min_n = -fmax;
    sc.pid.output_max_n = fmax;
    ct.finish();

    Section tr(top.get("trajectory"), "trajectory");
    sc.trajectory.v_max_m_per_s = tr.number("v_max_mm_per_s", 40e-3, 1e-3, 1e-6, 1e6);
    sc.trajectory.a_max_m_per_s2 = tr.number("a_max_m_per_s2", 8.0, 1.0, 1e-6, 1e6);
    sc.trajectory.j_max_m_per_s3 = tr.number("j_max_m_per_s3", 8000.0, 1.0, 1e-6, 1e9);
    tr.finish();

    Section il(top.get("ilc"), "ilc");
    sc.ilc.enabled = il.boolean("enabled", sc.ilc.enabled);
    sc.ilc.reg_jerk = il.number("reg_jerk", sc.ilc.reg_jerk, 1.0, 0.0, 1e12);
    sc.ilc.reg_acceleration = il.number("reg_acceleration", sc.ilc.reg_acceleration, 1.0, 0.0, 1e12);
    sc.ilc.reg_velocity = il.number("reg_velocity", sc.ilc.reg_velocity, 1.0, 0.0, 1e12);
    sc.ilc.reg_position = il.number("reg_position", sc.ilc.reg_position, 1.0, 0.0, 1e12);
    sc.ilc.reg_offset = il.number("reg_offset", sc.ilc.reg_offset, 1.0, 0.0, 1e12);
    sc.ilc.learn_coulomb = il.boolean("learn_coulomb", sc.ilc.learn_coulomb);
    sc.ilc.initial_from_model = il.boolean("initial_from_model", sc.ilc.initial_from_model);
    {
      const std::string src = il.text("error_source", "filter");
      if (src == "filter") {
        sc.ilc.error_source = IlcErrorSource::kFilter;
      } else if (src == "smoothed") {
        sc.ilc.error_source = IlcErrorSource::kSmoothed;
      } else {
        throw ConfigError("ilc.error_source = '" + src + "': must be 'filter' or 'smoothed'");
      }
    }
    il.finish();

    // The supervisor beside the controller (control/supervisor.hpp): limits
    // in file units named by the key; defaults suit every scenario here.
    Section sv(top.get("supervisor"), "supervisor");
    SupervisorParams& su = sc.supervisor;
    su.enabled = sv.boolean("enabled", su.enabled);
    su.travel_min_m = sv.number("travel_min_mm", su.travel_min_m, 1e-3, -1e4, 1e4);
    su.travel_max_m = sv.number("travel_max_mm", su.travel_max_m, 1e-3, -1e4, 1e4);
    su.force_max_n = sv.number("force_max_n", su.force_max_n, 1.0, 1e-6, 1e6);
    su.velocity_max_m_per_s = sv.number("velocity_max_mm_per_s", su.velocity_max_m_per_s, 1e-3, 1e-6, 1e5);
    su.following_error_warn_m = sv.number("following_error_warn_um", su.following_error_warn_m, 1e-6, 1e-6, 1e6);
    su.following_error_max_m = sv.number("following_error_max_um", su.following_error_max_m, 1e-6, 1e-6, 1e6);
    su.encoder_following_error_max_m =
        sv.number("encoder_following_error_max_um", su.encoder_following_error_max_m, 1e-6, 1e-6, 1e6);
    su.max_encoder_gap_ticks = static_cast<int>(sv.integer("max_encoder_gap_ticks", su.max_encoder_gap_ticks, 1, 1e6));
    su.nis_window = static_cast<int>(sv.integer("nis_window", su.nis_window, 1, 256));
    su.nis_degraded = sv.number("nis_degraded", su.nis_degraded, 1.0, 1e-6, 1e9);
    su.nis_fault = sv.number("nis_fault", su.nis_fault, 1.0, 1e-6, 1e9);
    su.sigma_max_m = sv.number("sigma_max_um", su.sigma_max_m, 1e-6, 1e-6, 1e6);
    su.offset_max_m = sv.number("offset_max_um", su.offset_max_m, 1e-6, 1e-3, 1e6);
    su.camera_timeout_s = sv.number("camera_timeout_ms", su.camera_timeout_s, 1e-3, 1e-3, 1e9);
    {
      const std::string stop = sv.text("safe_stop", to_string(su.safe_stop));
      if (stop == "hold") {
        su.safe_stop = SafeStopMode::kHold;
      } else if (stop == "ramp") {
        su.safe_stop = SafeStopMode::kRamp;
      } else {
        throw ConfigError("supervisor.safe_stop = '" + stop + "': must be 'hold' or 'ramp'");
      }
    }
    su.ramp_time_s = sv.number("ramp_time_ms", su.ramp_time_s, 1e-3, 1e-3, 1e4);
    su.stop_velocity_m_per_s = sv.number("stop_velocity_mm_per_s", su.stop_velocity_m_per_s, 1e-3, 1e-9, 1e4);
    su.learn_max_gated_fraction =
        sv.number("learn_max_gated_fraction", su.learn_max_gated_fraction, 1.0, 0.0, 1.0);
    su.learn_max_cost_growth = sv.number("learn_max_cost_growth", su.learn_max_cost_growth, 1.0, 1.0, 1e12);
    sv.finish();

    if (top.has("seed_table1")) {
      Section st(top.get("seed_table1"), "seed_table1");
      sc.seed_table.sse_m = st.numbers("sse_um", {}, 1e-6, 0.0, 1e6, 1, 10000);
      sc.seed_table.mae_m = st.numbers("mae_um", {}, 1e-6, 0.0, 1e6, 1, 10000);
      sc.seed_table.st_s = st.numbers("st_ms", {}, 1e-3, 0.0, 1e9, 1, 10000);
      st.finish();
    }
    top.finish();
    sc.validate();
    return sc;
  } catch (const ConfigError& e) {
    throw ConfigError(source + ": " + e.what());
  } catch (const YAML::Exception& e) {
    throw ConfigError(source + ": " + e.what());
  }
}

}  // namespace

Scenario parse_scenario(const std::string& yaml_text, const std::string& source) {
  return scenario_from_node(detail::load_yaml(yaml_text, source), source);
}

std::string shipped_config_path(const std::string& file) {
  const std::string local = "config/" + file;
  if (std::ifstream(local).good()) return local;
  return std::string(POI_MOTION_SHARE_DIR) + "/config/" + file;
}

std::string default_scenario_path() { return shipped_config_path("scenario1_hv1.yaml"); }

Scenario load_scenario(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error("cannot read scenario file '" + path + "'");
  std::stringstream ss;
  ss << f.rdbuf();
  // An empty file (or comments only) is a mistake, not "every default".
  const YAML::Node root = detail::load_yaml(ss.str(), path);
  if (!root || root.IsNull()) {
    throw ConfigError(path + ": empty: a scenario file needs its keys (config/scenario1_hv1.yaml lists them all)");
  }
  return scenario_from_node(root, path);
}

}  // namespace poi_motion
