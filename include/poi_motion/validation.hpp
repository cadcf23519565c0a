// Parameter validation shared by every parameter struct of the core.
//
// A bad value is reported once, with the field's full name, the offending
// value at full precision and the rule it broke, so the message can be pasted
// back into a config file or a test.  Not real-time safe (builds strings);
// call only while configuring.
#pragma once

#include <stdexcept>
#include <string>

namespace poi_motion {

//! Thrown for a parameter or input that breaks its documented range.
class ConfigError : public std::invalid_argument {
 public:
  explicit ConfigError(const std::string& what) : std::invalid_argument(what) {}
};

//! Formats a double with 17 significant digits (round-trip exact).
std::string format_value(double value);

//! Throws ConfigError "<field> = <value>: <rule>" unless ok.
void require(bool ok, const std::string& field, double value, const std::string& rule);

//! Throws ConfigError for a finite value strictly inside (lo, hi] etc.; helpers
//! for the common rules, each naming the rule in its message.
void require_finite(const std::string& field, double value);
void require_positive(const std::string& field, double value);
void require_non_negative(const std::string& field, double value);
void require_in_range(const std::string& field, double value, double lo, double hi);  // lo <= v <= hi

//! A command-line value read whole: "5abc", "2.9" or "1e308" for a count or a
//! seed is refused, not read as 5, 2 or 1.  Throws ConfigError
//! "<option> = '<text>': must be a whole number in [lo, hi]".
long long parse_whole_arg(const std::string& option, const std::string& text, long long lo, long long hi);
//! The same for a number: finite, the whole text, lo <= v <= hi.
double parse_number_arg(const std::string& option, const std::string& text, double lo, double hi);

}  // namespace poi_motion
