// Internal to the core (not installed): typed, unit-scaled, range-checked
// reads of one YAML mapping with key-path errors and a check that no key was
// left unread -- the house way of reading config files.
#pragma once

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <stdexcept>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "poi_motion/validation.hpp"

namespace poi_motion {
namespace detail {

//! One mapping of a file: typed reads by key with unit scale and range, and a
//! check that no key was left unread (a typo is an error, not a default).
class Section {
 public:
  Section(const YAML::Node& node, std::string path) : node_(node), path_(std::move(path)) {
    if (node_ && !node_.IsNull() && !node_.IsMap())
      throw ConfigError((path_.empty() ? std::string("<top level>") : path_) + ": must be a mapping of key: value");
    // yaml-cpp keeps both entries of a key given twice and reads the first: a
    // second value would be silently ignored, so a key given twice is an error.
    if (node_ && node_.IsMap()) {
      std::set<std::string> seen;
      for (const auto& kv : node_) {
        const std::string key = kv.first.IsScalar() ? kv.first.Scalar() : std::string("<non-scalar key>");
        if (!seen.insert(key).second) {
          throw ConfigError(key_path(key) + ": given twice (a key takes one value; remove one of them)");
        }
      }
    }
  }

  std::string key_path(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }
  bool has(const std::string& key) const { return node_ && node_.IsMap() && node_[key]; }
  static bool present(const YAML::Node& v) { return v.IsDefined() && !v.IsNull(); }

  YAML::Node get(const std::string& key) {
    used_.insert(key);
    return has(key) ? node_[key] : YAML::Node();
  }

  //! A number in file units, returned times `scale` (to SI); range in file units.
  double number(const std::string& key, double default_si, double scale, double lo, double hi) {
    const YAML::Node v = get(key);
    if (!present(v)) return default_si;
    return as_number(v, key_path(key), lo, hi, true) * scale;
  }

  //! A required number (no default).
  double required_number(const std::string& key, double scale, double lo, double hi) {
    const YAML::Node v = get(key);
    if (!present(v)) throw ConfigError(key_path(key) + ": missing (a number in [" + format_value(lo) + ", " +
                                       format_value(hi) + "])");
    return as_number(v, key_path(key), lo, hi, true) * scale;
  }

  //! A whole number in [lo, hi].
  double integer(const std::string& key, double def, double lo, double hi) {
    const double x = number(key, def, 1.0, lo, hi);
    require(x == std::floor(x), key_path(key), x, "must be a whole number");
    return x;
  }

  bool boolean(const std::string& key, bool def) {
    const YAML::Node v = get(key);
    if (!present(v)) return def;
    try {
      return v.as<bool>();
    } catch (const YAML::Exception&) {
      throw ConfigError(key_path(key) + " = '" + scalar_text(v) + "': must be true or false");
    }
  }

  std::string text(const std::string& key, const std::string& def) {
    const YAML::Node v = get(key);
    if (!present(v)) return def;
    if (!v.IsScalar()) throw ConfigError(key_path(key) + ": must be a string");
    return v.as<std::string>();
  }

  //! A list of numbers in file units, each returned times `scale`; `def` when absent.
  std::vector<double> numbers(const std::string& key, const std::vector<double>& def, double scale, double lo,
                              double hi, std::size_t min_len, std::size_t max_len) {
    const YAML::Node v = get(key);
    if (!present(v)) return def;
    return as_numbers(v, key, scale, lo, hi, min_len, max_len);
  }

  //! A required list of numbers (no default, no scale).
  std::vector<double> required_numbers(const std::string& key, double lo, double hi, std::size_t min_len,
                                       std::size_t max_len) {
    const YAML::Node v = get(key);
    if (!present(v)) throw ConfigError(key_path(key) + ": missing (a list of numbers)");
    return as_numbers(v, key, 1.0, lo, hi, min_len, max_len);
  }

  void finish() const {
    if (!node_ || !node_.IsMap()) return;
    for (const auto& kv : node_) {
      const std::string k = kv.first.as<std::string>();
      if (!used_.count(k)) {
        std::string accepted;
        for (const auto& u : used_) accepted += (accepted.empty() ? "" : ", ") + u;
        throw ConfigError("unknown key '" + key_path(k) + "' (accepted here: " + accepted + ")");
      }
    }
  }

 private:
  static std::string scalar_text(const YAML::Node& v) {
    if (v.IsScalar()) return v.Scalar();
    std::ostringstream os;
    os << v;
    return os.str();
  }

  //! `with_range`: name the range in the "not a number" message too.
  static double as_number(const YAML::Node& v, const std::string& kp, double lo, double hi, bool with_range) {
    double x;
    try {
      x = v.as<double>();
    } catch (const YAML::Exception&) {
      throw ConfigError(kp + " = '" + scalar_text(v) + "': must be a number" +
                        (with_range ? " in [" + format_value(lo) + ", " + format_value(hi) + "]" : std::string()));
    }
    require(std::isfinite(x) && x >= lo && x <= hi, kp, x,
            "must lie in [" + format_value(lo) + ", " + format_value(hi) + "]");
    return x;
  }

  std::vector<double> as_numbers(const YAML::Node& v, const std::string& key, double scale, double lo, double hi,
                                 std::size_t min_len, std::size_t max_len) const {
    if (!v.IsSequence()) throw ConfigError(key_path(key) + ": must be a list of numbers");
    require(v.size() >= min_len && v.size() <= max_len, key_path(key) + " (length)", static_cast<double>(v.size()),
            "must have between " + std::to_string(min_len) + " and " + std::to_string(max_len) + " entries");
    std::vector<double> out;
    for (std::size_t i = 0; i < v.size(); ++i)
      out.push_back(as_number(v[i], key_path(key) + "[" + std::to_string(i) + "]", lo, hi, false) * scale);
    return out;
  }

  YAML::Node node_;
  std::string path_;
  std::set<std::string> used_;
};

inline YAML::Node load_yaml(const std::string& text, const std::string& source) {
  try {
    return YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw ConfigError(source + ": not valid YAML: " + e.what());
  }
}

inline std::string read_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot read '" + path + "'");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace detail
}  // namespace poi_motion
