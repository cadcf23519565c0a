#include "poi_motion/validation.hpp"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace poi_motion {

std::string format_value(double value) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.17g", value);
  return buf;
}

void require(bool ok, const std::string& field, double value, const std::string& rule) {
  if (!ok) throw ConfigError(field + " = " + format_value(value) + ": " + rule);
}

void require_finite(const std::string& field, double value) {
  require(std::isfinite(value), field, value, "must be a finite number");
}

void require_positive(const std::string& field, double value) {
  require(std::isfinite(value) && value > 0.0, field, value, "must be finite and > 0");
}

void require_non_negative(const std::string& field, double value) {
  require(std::isfinite(value) && value >= 0.0, field, value, "must be finite and >= 0");
}

void require_in_range(const std::string& field, double value, double lo, double hi) {
  require(std::isfinite(value) && value >= lo && value <= hi, field, value,
          "must lie in [" + format_value(lo) + ", " + format_value(hi) + "]");
}

long long parse_whole_arg(const std::string& option, const std::string& text, long long lo, long long hi) {
  char* end = nullptr;
  errno = 0;
  const long long v = std::strtoll(text.c_str(), &end, 10);
  if (text.empty() || end == text.c_str() || *end != '\0' || errno != 0 || v < lo || v > hi) {
    throw ConfigError(option + " = '" + text + "': must be a whole number in [" + std::to_string(lo) + ", " +
                      std::to_string(hi) + "]");
  }
  return v;
}

double parse_number_arg(const std::string& option, const std::string& text, double lo, double hi) {
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || end == text.c_str() || *end != '\0' || errno != 0 || !std::isfinite(v) || v < lo || v > hi) {
    throw ConfigError(option + " = '" + text + "': must be a number in [" + format_value(lo) + ", " +
                      format_value(hi) + "]");
  }
  return v;
}

}  // namespace poi_motion
