// The fitted models file (include/poi_motion/identification/plant_models.hpp).
#include "poi_motion/identification/plant_models.hpp"

#include "../yaml_section.hpp"

#include <yaml-cpp/yaml.h>

#include <sstream>

#include "poi_motion/validation.hpp"

namespace poi_motion {

namespace {

using detail::Section;
using detail::load_yaml;
using detail::read_file;

std::vector<DecadeError> parse_decades(const YAML::Node& node, const std::string& path) {
  std::vector<DecadeError> out;
  if (!Section::present(node)) return out;
  if (!node.IsSequence()) throw ConfigError(path + ": must be a list of {f_lo_hz, f_hi_hz, lines, rms_rel, max_rel}");
  for (std::size_t i = 0; i < node.size(); ++i) {
    Section s(node[i], path + "[" + std::to_string(i) + "]");
    DecadeError e;
    e.f_lo_hz = s.required_number("f_lo_hz", 1.0, 0.0, 1e9);
    e.f_hi_hz = s.required_number("f_hi_hz", 1.0, 0.0, 1e9);
    e.lines = static_cast<std::size_t>(s.integer("lines", 0.0, 0.0, 1e9));
    e.rms_rel = s.required_number("rms_rel", 1.0, 0.0, 1e12);
    e.max_rel = s.required_number("max_rel", 1.0, 0.0, 1e12);
    s.finish();
    out.push_back(e);
  }
  return out;
}

std::string num(double x) { return format_value(x); }

std::string list(const std::vector<double>& v) {
  std::string s = "[";
  for (std::size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + num(v[i]);
  return s + "]";
}

}  // namespace

std::string flexible_models_yaml(const FlexibleModels& m, const std::vector<std::string>& header_comment) {
  std::ostringstream o;
  for (const std::string& line : header_comment) o << (line.empty() ? "#" : "# " + line) << "\n";
  const TwoMassParams& p = m.continuous;
  const ContinuousTf gy = p.encoder_tf(), gz = p.poi_tf();
  o << "models:\n";
  o << "  h_s: " << num(m.h_s) << "\n";
  o << "  # P^y: force [N] -> encoder position [m]; b(z^-1) / a(z^-1), ascending powers of z^-1\n";
  o << "  encoder:\n";
  o << "    num: " << list(m.encoder.b) << "\n";
  o << "    den: " << list(m.encoder.a) << "\n";
  o << "  # P^z: force [N] -> point-of-interest position [m]; b(z^-1) / a(z^-1)\n";
  o << "  poi:\n";
  o << "    num: " << list(m.poi.b) << "\n";
  o << "    den: " << list(m.poi.a) << "\n";
  o << "  # Fitted two-mass model; the discrete models are its exact ZOH discretisation at h_s\n";
  o << "  continuous:\n";
  o << "    table_mass_kg: " << num(p.table_mass_kg) << "\n";
  o << "    table_damping_n_s_per_m: " << num(p.table_damping_n_s_per_m) << "\n";
  o << "    poi_mass_kg: " << num(p.poi_mass_kg) << "\n";
  o << "    poi_stiffness_n_per_m: " << num(p.poi_stiffness_n_per_m) << "\n";
  o << "    poi_damping_n_s_per_m: " << num(p.poi_damping_n_s_per_m) << "\n";
  o << "    total_mass_kg: " << num(p.total_mass_kg()) << "  # informational\n";
  o << "    resonance_hz: " << num(p.resonance_hz()) << "  # informational\n";
  o << "    antiresonance_hz: " << num(p.antiresonance_hz()) << "  # informational\n";
  o << "    damping_ratio: " << num(p.damping_ratio()) << "  # informational\n";
  o << "    # num(s) / den(s), descending powers of s (informational)\n";
  o << "    encoder: {num_s: " << list(gy.num) << ", den_s: " << list(gy.den) << "}\n";
  o << "    poi: {num_s: " << list(gz.num) << ", den_s: " << list(gz.den) << "}\n";
  auto decades = [&o](const char* key, const std::vector<DecadeError>& v) {
    o << "  " << key << ":\n";
    if (v.empty()) o << "    []\n";
    for (const DecadeError& e : v)
      o << "    - {f_lo_hz: " << num(e.f_lo_hz) << ", f_hi_hz: " << num(e.f_hi_hz) << ", lines: " << e.lines
        << ", rms_rel: " << num(e.rms_rel) << ", max_rel: " << num(e.max_rel) << "}\n";
  };
  o << "# Relative fit error |model / measured - 1| per decade: encoder vs Y/U, poi vs the accelerometer's A/U\n";
  o << "fit:\n";
  decades("encoder", m.encoder_fit_error);
  decades("poi_accelerometer", m.poi_fit_error);
  return o.str();
}

FlexibleModels parse_flexible_models(const std::string& yaml_text, const std::string& source) {
  const YAML::Node root = load_yaml(yaml_text, source);
  FlexibleModels m;
  m.source = source;
  Section top(root, "");
  const YAML::Node models = top.get("models");
  if (!Section::present(models)) throw ConfigError("models: missing (h_s, encoder, poi, continuous)");
  Section ms(models, "models");
  m.h_s = ms.required_number("h_s", 1.0, 1e-9, 10.0);
  auto tf = [&ms](const std::string& key) {
    const YAML::Node n = ms.get(key);
    if (!Section::present(n)) throw ConfigError(ms.key_path(key) + ": missing ({num: [...], den: [...]})");
    Section s(n, ms.key_path(key));
    TransferFunction t;
    t.b = s.required_numbers("num", -1e300, 1e300, 1, 100);
    t.a = s.required_numbers("den", -1e300, 1e300, 1, 100);
    s.finish();
    require(t.a[0] != 0.0, s.key_path("den[0]"), t.a[0], "must be != 0");
    return t;
  };
  m.encoder = tf("encoder");
  m.poi = tf("poi");
  const YAML::Node cont = ms.get("continuous");
  if (!Section::present(cont)) throw ConfigError("models.continuous: missing (the fitted physical parameters)");
  Section cs(cont, "models.continuous");
  TwoMassParams& p = m.continuous;
  p.table_mass_kg = cs.required_number("table_mass_kg", 1.0, 1e-9, 1e9);
  p.table_damping_n_s_per_m = cs.required_number("table_damping_n_s_per_m", 1.0, 0.0, 1e12);
  p.poi_mass_kg = cs.required_number("poi_mass_kg", 1.0, 1e-9, 1e9);
  p.poi_stiffness_n_per_m = cs.required_number("poi_stiffness_n_per_m", 1.0, 1e-9, 1e15);
  p.poi_damping_n_s_per_m = cs.required_number("poi_damping_n_s_per_m", 1.0, 0.0, 1e12);
  // Informational keys: accepted, recomputed from the parameters when needed.
  for (const char* key : {"total_mass_kg", "resonance_hz", "antiresonance_hz", "damping_ratio", "encoder", "poi"})
    cs.get(key);
  cs.finish();
  ms.finish();
  const YAML::Node fit = top.get("fit");
  if (Section::present(fit)) {
    Section fs(fit, "fit");
    m.encoder_fit_error = parse_decades(fs.get("encoder"), "fit.encoder");
    m.poi_fit_error = parse_decades(fs.get("poi_accelerometer"), "fit.poi_accelerometer");
    fs.finish();
  }
  top.finish();
  p.validate("models.continuous");
  return m;
}

FlexibleModels load_flexible_models(const std::string& path) {
  return parse_flexible_models(read_file(path), path);
}

}  // namespace poi_motion
