// The house discrete transfer function: b(z^-1) / a(z^-1), coefficients in
// increasing powers of z^-1.  Used by the filters (estimation/), the PID's
// law (control/pid.hpp), identification and learning.
#pragma once

#include <vector>

namespace poi_motion {

//! Transfer function b(z^-1) / a(z^-1), coefficients in increasing powers of z^-1.
struct TransferFunction {
  std::vector<double> b;  //!< numerator
  std::vector<double> a;  //!< denominator, a[0] != 0
};

}  // namespace poi_motion
