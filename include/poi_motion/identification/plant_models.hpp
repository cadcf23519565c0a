// The fitted plant models a learning controller uses (config/flexible_models.yaml,
// written by poi_identify from measured FRFs): the discrete P^y (force to
// encoder) and P^z (force to point of interest) and the two-mass parameters
// they come from.  Reading and writing the file; no simulator.
#pragma once

#include <string>
#include <vector>

#include "poi_motion/identification/frf.hpp"

namespace poi_motion {

//! The fitted models file config/flexible_models.yaml (written by poi_identify).
struct FlexibleModels {
  std::string source = "<memory>";  //!< file it came from
  double h_s = 125e-6;              //!< sample period of the discrete models [s]
  TransferFunction encoder;         //!< P^y: force [N] -> encoder [m], b/a in z^-1
  TransferFunction poi;             //!< P^z: force [N] -> POI [m], b/a in z^-1
  TwoMassParams continuous;         //!< fitted physical parameters
  std::vector<DecadeError> encoder_fit_error;  //!< per decade, model vs measured Y/U
  std::vector<DecadeError> poi_fit_error;      //!< per decade, model vs measured A/U
};

//! The YAML text of the models file; header_comment lines are written first,
//! each prefixed with "# ".  Numbers round-trip exactly (17 digits).
std::string flexible_models_yaml(const FlexibleModels& models, const std::vector<std::string>& header_comment);
//! Parses a models file.  Throws ConfigError naming the key.
FlexibleModels parse_flexible_models(const std::string& yaml_text, const std::string& source = "<string>");
//! Reads and parses a models file.  Throws ConfigError or std::runtime_error (unreadable).
FlexibleModels load_flexible_models(const std::string& path);

}  // namespace poi_motion
