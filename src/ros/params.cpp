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
  const int seed = optional_param(pnh, "seed", static_cast<int>(sc.seed), "an integer >= 0", 0.0, 2147483647.0);
  if (seed_out) *seed_out = static_cast<std::uint64_t>(seed);
  return sc;
}

}  // namespace poi_motion_ros

namespace poi_motion_ros {

std::vector<std::string> topic_list_param(const ros::NodeHandle& pnh, const std::string& key, bool required,
                                    const std::vector<std::string>& fallback) {
  if (!pnh.hasParam(key)) {
    if (required) throw poi_motion::ConfigError(pnh.resolveName(key) + ": missing (a list of topic names)");
    return fallback;
  }
  std::vector<std::string> v;
  if (!pnh.getParam(key, v)) {
    // roslaunch passes a space-separated string more easily than a list.
    std::string s;
    if (!pnh.getParam(key, s)) throw poi_motion::ConfigError(pnh.resolveName(key) + ": must be a list of topic names");
    std::istringstream in(s);
    for (std::string t; in >> t;) v.push_back(t);
  }
  if (required && v.empty()) throw poi_motion::ConfigError(pnh.resolveName(key) + ": must name at least one topic");
  return v;
}

std::string required_string_param(const ros::NodeHandle& pnh, const std::string& name, const char* what) {
  std::string v;
  if (!pnh.getParam(name, v) || v.empty()) {
    throw poi_motion::ConfigError(pnh.resolveName(name) + ": missing (" + what + ")");
  }
  return v;
}

}  // namespace poi_motion_ros
