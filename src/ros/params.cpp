#include "poi_motion_ros/params.hpp"

#include <yaml-cpp/yaml.h>

#include <fstream>
#include <sstream>
#include <stdexcept>

#include "poi_motion/validation.hpp"

namespace poi_motion_ros {

namespace {
//! A string parameter that may be absent or empty (= keep the file's value).
bool override_text(const ros::NodeHandle& pnh, const std::string& name, std::string& value) {
  if (!pnh.hasParam(name)) return false;
  XmlRpc::XmlRpcValue v;
  pnh.getParam(name, v);
  if (v.getType() == XmlRpc::XmlRpcValue::TypeString) {
    value = static_cast<std::string>(v);
  } else if (v.getType() == XmlRpc::XmlRpcValue::TypeDouble) {
    value = std::to_string(static_cast<double>(v));
  } else if (v.getType() == XmlRpc::XmlRpcValue::TypeInt) {
    value = std::to_string(static_cast<int>(v));
  } else {
    throw poi_motion::ConfigError(pnh.resolveName(name) + ": must be a string or a number");
  }
  return !value.empty();
}
}  // namespace

poi_motion::Scenario load_scenario_from_params(const ros::NodeHandle& pnh, std::uint64_t* seed_out) {
  std::string file;
  if (!pnh.getParam("scenario_file", file) || file.empty()) {
    throw poi_motion::ConfigError(pnh.resolveName("scenario_file") +
                                  ": missing; must name a scenario YAML file (see README, 'Scenario files')");
  }
  std::ifstream f(file);
  if (!f) throw std::runtime_error(pnh.resolveName("scenario_file") + " = '" + file + "': cannot read the file");
  std::stringstream text;
  text << f.rdbuf();

  // Overrides of single keys go through the file's own parser and checks.
  std::string h_vision, fusion, bias;
  const bool oh = override_text(pnh, "h_vision_ms", h_vision);
  const bool of = override_text(pnh, "fusion", fusion);
  const bool ob = override_text(pnh, "bias", bias);
  std::string yaml = text.str();
  if (oh || of || ob) {
    YAML::Node root;
    try {
      root = YAML::Load(yaml);
    } catch (const YAML::Exception& e) {
      throw poi_motion::ConfigError(file + ": not valid YAML: " + e.what());
    }
    if (oh) root["sensors"]["h_vision_ms"] = YAML::Load(h_vision);
    if (of) root["estimator"]["fusion"] = fusion;
    if (ob) root["estimator"]["bias"] = bias;
    YAML::Emitter out;
    out << root;
    yaml = out.c_str();
  }
  poi_motion::Scenario sc = poi_motion::parse_scenario(yaml, file);

  std::string machine;
  if (override_text(pnh, "machine", machine)) {
    sc.set_machine(poi_motion::parse_machine(machine, pnh.resolveName("machine")));
  }
  int seed = static_cast<int>(sc.seed);
  if (pnh.hasParam("seed")) {
    if (!pnh.getParam("seed", seed)) {
      throw poi_motion::ConfigError(pnh.resolveName("seed") + ": must be an integer >= 0");
    }
    poi_motion::require(seed >= 0, pnh.resolveName("seed"), seed, "must be an integer >= 0");
  }
  if (seed_out) *seed_out = static_cast<std::uint64_t>(seed);
  return sc;
}

}  // namespace poi_motion_ros

namespace poi_motion_ros {

std::string required_string_param(const ros::NodeHandle& pnh, const std::string& name, const char* what) {
  std::string v;
  if (!pnh.getParam(name, v) || v.empty()) {
    throw poi_motion::ConfigError(pnh.resolveName(name) + ": missing (" + what + ")");
  }
  return v;
}

}  // namespace poi_motion_ros
