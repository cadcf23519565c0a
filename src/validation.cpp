#include "poi_motion/validation.hpp"

#include <cmath>
#include <cstdio>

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

}  // namespace poi_motion
