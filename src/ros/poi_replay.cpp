// poi_replay: rosbag replay for tuning, without the simulator.
//
//   poi_replay --bag RUN.bag --scenario FILE [--machine synthetic|full]
//              [--set KEY=VALUE ...] [--grid KEY=V1,V2,... ...]
//              [--objective truth|innovations] [--write-best FILE] [--csv FILE]
//   poi_replay --bag LEARNING.bag --learning FILE [--setup FILE] [--models FILE]
//              [--error encoder|fused|true] --write-theta FILE
//
// Die bonder (a bag of launch/experiment.launch with record:=true): the
// recorded encoder samples, camera measurements and force commands are run
// through the estimator (poi_motion::MultiRateKalmanFilter) in exactly the
// order the controller ran them (ControllerRos: a new die re-opens the bias
// at its first tick, measurements are fused at their release tick in capture
// order, the filter predicts with the force of the tick before), with the
// scenario's estimator settings and any KEY=VALUE overrides of the scenario
// file (e.g. estimator.fusion=larsen, estimator.gate_probability=0.999,
// sensors.sigma_vision_um=4, estimator.sigma_force_n=0.05).  The recorded
// force is used as is: a replay answers "what would this estimator have
// estimated from these data", not what the loop would then have done.
// It reports, per setting: the estimation error against the recorded ground
// truth where the bag has it (topic truth: MAE of |z - z^| per die, offset
// error at the die's end), and what needs no ground truth, as on a real
// machine: the innovations' NIS (mean, share outside the chi-square(1) 95 %
// bounds) and their whiteness (autocorrelation of the normalised
// innovations at lags 1..5 against +-1.96/sqrt(n)).  With the recorded
// settings the replayed estimates equal the recorded state_estimate topic
// (the pipeline rostest checks that: 0 m difference).
// --grid searches every combination; --objective picks the best (truth: the
// mean MAE; innovations: |mean NIS - 1| + the largest |autocorrelation|) and
// --write-best writes the scenario file with the best setting, loadable as is.
//
// Learning (a bag of launch/learning.launch with record:=true): the last
// recorded trial/data goes through the RBF-ILC update (PoiLearner, the code
// the rbf_ilc node runs) and theta_{j+1} is written as a YAML parameter file
// (initial_theta, kv_n_s_per_m, ka_kg) for the trial controller.
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <yaml-cpp/yaml.h>

#include <poi_motion/EncoderSample.h>
#include <poi_motion/ForceCommand.h>
#include <poi_motion/SimTruth.h>
#include <poi_motion/SimTrialTruth.h>
#include <poi_motion/StateEstimate.h>
#include <poi_motion/TrialData.h>
#include <poi_motion/VisionMeasurement.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "poi_motion/estimation/multirate_kf.hpp"
#include "poi_motion/experiment/scenario.hpp"
#include "poi_motion/experiment/flexible_trial.hpp"
#include "poi_motion/learning/poi_learning.hpp"
#include "poi_motion/validation.hpp"
#include "poi_motion_ros/rbf_ilc_ros.hpp"

using namespace poi_motion;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

//! max(a, b) in which a NaN is the worst value and stays (std::max drops a NaN
//! in its second argument: std::max(0.0, NaN) is 0, and a NaN gap read "0 m").
double worst_of(double a, double b) {
  if (std::isnan(a) || std::isnan(b)) return kNaN;
  return std::max(a, b);
}

constexpr const char* kUsage =
    "usage: poi_replay --bag RUN.bag --scenario FILE [--machine synthetic|full] [--set KEY=VALUE]..."
    "\n                  [--grid KEY=V1,V2,...]... [--objective truth|innovations] [--write-best FILE] "
    "[--csv FILE]\n       poi_replay --bag LEARNING.bag --learning FILE [--setup FILE] [--models FILE] "
    "[--error E] --write-theta FILE\n";

[[noreturn]] void usage(const std::string& why) {
  std::fprintf(stderr, "poi_replay: %s\n%s", why.c_str(), kUsage);
  std::exit(2);
}

//! The recorded run, indexed by tick.
struct Recording {
  std::vector<poi_motion::EncoderSample> encoder;
  std::vector<double> force_n, z_hat_m, z_true_m, offset_true_m;
  //! Per tick: the measurements the controller had received before it (state_estimate).
  std::vector<std::uint64_t> received;
  std::vector<poi_motion::VisionMeasurement> vision;  //!< in arrival order
  bool has_truth = false, has_estimates = false, has_camera = false;
};

Recording read_run(const std::string& path, std::int64_t ticks_per_die) {
  rosbag::Bag bag(path, rosbag::bagmode::Read);
  Recording r;
  std::map<std::uint64_t, poi_motion::EncoderSample> enc;
  std::map<std::uint64_t, double> force, zh, zt, bt;
  std::map<std::uint64_t, std::uint64_t> recv;
  for (const rosbag::MessageInstance& m : rosbag::View(bag)) {
    const std::string& t = m.getTopic();
    if (t == "/encoder") {
      const auto e = m.instantiate<poi_motion::EncoderSample>();
      if (e) enc[e->tick] = *e;
    } else if (t == "/command") {
      const auto c = m.instantiate<poi_motion::ForceCommand>();
      if (c) force[c->tick] = c->force_n;
    } else if (t == "/state_estimate") {
      const auto s = m.instantiate<poi_motion::StateEstimate>();
      if (s) {
        zh[s->tick] = s->z_hat_m;
        recv[s->tick] = s->measurements_received;
      }
    } else if (t == "/sim/truth") {
      // The die of the job at that tick (die i from tick (i - 1) N) within the
      // truth's window of dies near the camera.
      const auto s = m.instantiate<poi_motion::SimTruth>();
      if (s && ticks_per_die > 0) {
        const std::int64_t die = static_cast<std::int64_t>(s->tick) / ticks_per_die + 1;
        const std::int64_t i = die - s->first_die;
        if (i >= 0 && i < static_cast<std::int64_t>(s->die_position_m.size())) {
          zt[s->tick] = s->die_position_m[static_cast<std::size_t>(i)];
          bt[s->tick] = s->die_offset_m[static_cast<std::size_t>(i)];
        }
      }
    } else if (t == "/vision/measurement") {
      const auto v = m.instantiate<poi_motion::VisionMeasurement>();
      if (v) r.vision.push_back(*v);
    } else if (t == "/camera/image") {
      r.has_camera = true;
    }
  }
  if (enc.empty()) throw std::runtime_error(path + ": no /encoder messages (record the run with record:=true)");
  const std::uint64_t n = enc.rbegin()->first + 1;
  if (enc.size() != n) {
    throw std::runtime_error(path + ": /encoder has " + std::to_string(enc.size()) + " messages for ticks 0.." +
                             std::to_string(n - 1) + ": the recording is incomplete");
  }
  r.encoder.resize(n);
  r.force_n.assign(n, kNaN);
  r.z_hat_m.assign(n, kNaN);
  r.z_true_m.assign(n, kNaN);
  r.offset_true_m.assign(n, kNaN);
  for (const auto& [k, e] : enc) r.encoder[k] = e;
  for (const auto& [k, f] : force) if (k < n) r.force_n[k] = f;
  for (const auto& [k, z] : zh) if (k < n) r.z_hat_m[k] = z;
  if (recv.size() != n) {
    throw std::runtime_error(path + ": /state_estimate has " + std::to_string(recv.size()) + " messages for " +
                             std::to_string(n) + " ticks: the replay needs to know when each measurement arrived");
  }
  r.received.resize(n);
  for (const auto& [k, c] : recv) if (k < n) r.received[k] = c;
  for (const auto& [k, z] : zt) if (k < n) r.z_true_m[k] = z;
  for (const auto& [k, b] : bt) if (k < n) r.offset_true_m[k] = b;
  r.has_truth = static_cast<std::uint64_t>(std::count_if(zt.begin(), zt.end(), [n](const auto& p) { return p.first < n; })) == n;
  r.has_estimates = zh.size() == n;
  if (force.size() != n) {
    throw std::runtime_error(path + ": /command has " + std::to_string(force.size()) + " messages for " +
                             std::to_string(n) + " ticks: the filter needs every applied force");
  }
  return r;
}

//! What a setting gives on the recording.
struct ReplayResult {
  std::vector<double> z_hat_m;
  std::vector<double> die_mae_m, die_offset_error_m;
  double mae_m = kNaN;              //!< mean over the dies (truth)
  bool compared = false;            //!< the bag has recorded estimates to compare with
  double max_recorded_gap_m = kNaN; //!< max |z^ - recorded z^|; NaN if either has a NaN
  std::size_t innovations = 0;
  double nis_mean = kNaN, nis_outside = kNaN, max_autocorr = kNaN, autocorr_bound = kNaN;
  std::uint64_t gated = 0, fused = 0;
};

ReplayResult replay(const Scenario& sc, const Recording& rec) {
  MultiRateKalmanFilter kf(sc.estimator);
  const double h = sc.h_encoder_s;
  // The controller's own job schedule: die i from tick i N, at its nominal
  // offset; a measurement is fused at the first tick whose state estimate
  // counts it as received, relative to the die placed at its capture tick.
  const std::int64_t N = sc.ticks_per_iteration();
  const std::vector<double> nominal = sc.die_nominals_m();
  auto d_nom_at = [&](std::int64_t k) {
    const std::int64_t i = std::min<std::int64_t>(k / N, static_cast<std::int64_t>(nominal.size()) - 1);
    return nominal[static_cast<std::size_t>(std::max<std::int64_t>(i, 0))];
  };
  std::size_t next = 0;
  ReplayResult out;
  const std::size_t n = rec.encoder.size();
  out.z_hat_m.resize(n);
  std::vector<double> nu;  // normalised innovations
  double nis_sum = 0.0;
  std::size_t outside = 0;
  double u_prev = 0.0;
  std::vector<double> abs_err;
  std::uint64_t processed = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const poi_motion::EncoderSample& e = rec.encoder[k];
    const std::int64_t kk = static_cast<std::int64_t>(k);
    if (kk > 0 && kk % N == 0 && kk / N < static_cast<std::int64_t>(nominal.size())) kf.start_new_die();
    for (; next < rec.vision.size() && next < rec.received[k]; ++next) {
      const poi_motion::VisionMeasurement& m = rec.vision[next];
      if (m.status != poi_motion::VisionMeasurement::STATUS_FOUND || !std::isfinite(m.x_m)) continue;
      // As the controller does: the control period of the capture stamp (the
      // simulator's clock starts at 0), the camera at world x 0.
      const std::int64_t c = std::llround(m.header.stamp.toSec() / h);
      kf.push_vision(VisionSample{static_cast<double>(c) * h, (0.0 + m.x_m) - d_nom_at(c)});
    }
    kf.tick(u_prev, e.position_m);
    const EstimatorDiagnostics& d = kf.diagnostics();
    if (d.frames_fused + d.frames_gated != processed) {
      processed = d.frames_fused + d.frames_gated;
      const VisionOutcome& o = kf.last_vision_outcome();
      // A non-finite innovation or variance is kept: it makes the figures NaN
      // (the worst) instead of vanishing from them.
      if (o.innovation_var_m2 > 0.0 || !std::isfinite(o.innovation_var_m2)) {
        nu.push_back(o.innovation_m / std::sqrt(o.innovation_var_m2));
        nis_sum += o.nis;
        // chi-square(1) 2.5 % and 97.5 % quantiles; a NaN NIS counts as outside.
        if (!(o.nis >= 0.000982 && o.nis <= 5.024)) ++outside;
      }
    }
    out.z_hat_m[k] = kf.poi_position_m() + d_nom_at(kk);
    u_prev = rec.force_n[k];
    if (rec.has_truth) abs_err.push_back(std::fabs(rec.z_true_m[k] - out.z_hat_m[k]));
    const bool last_of_die = k + 1 == n || (kk + 1) % N == 0;
    if (last_of_die && rec.has_truth) {
      double s = 0.0;
      for (double a : abs_err) s += a;
      out.die_mae_m.push_back(s / static_cast<double>(abs_err.size()));
      out.die_offset_error_m.push_back(kf.poi_offset_m() - rec.offset_true_m[k]);
      abs_err.clear();
    }
  }
  out.fused = kf.diagnostics().frames_fused;
  out.gated = kf.diagnostics().frames_gated;
  if (!out.die_mae_m.empty()) {
    double s = 0.0;
    for (double v : out.die_mae_m) s += v;
    out.mae_m = s / static_cast<double>(out.die_mae_m.size());
  }
  if (rec.has_estimates) {
    out.compared = true;
    out.max_recorded_gap_m = 0.0;
    for (std::size_t k = 0; k < n; ++k)
      out.max_recorded_gap_m = worst_of(out.max_recorded_gap_m, std::fabs(out.z_hat_m[k] - rec.z_hat_m[k]));
  }
  out.innovations = nu.size();
  if (!nu.empty()) {
    out.nis_mean = nis_sum / static_cast<double>(nu.size());
    out.nis_outside = static_cast<double>(outside) / static_cast<double>(nu.size());
    double mean = 0.0, var = 0.0;
    for (double v : nu) mean += v;
    mean /= static_cast<double>(nu.size());
    for (double v : nu) var += (v - mean) * (v - mean);
    out.max_autocorr = 0.0;
    for (std::size_t lag = 1; lag <= 5 && lag < nu.size(); ++lag) {
      double c = 0.0;
      for (std::size_t i = lag; i < nu.size(); ++i) c += (nu[i] - mean) * (nu[i - lag] - mean);
      // var = 0 (all innovations equal): no correlation to speak of; NaN stays NaN.
      out.max_autocorr = worst_of(out.max_autocorr, var == 0.0 ? 0.0 : std::fabs(c / var));
    }
    out.autocorr_bound = 1.96 / std::sqrt(static_cast<double>(nu.size()));
  }
  return out;
}

//! Sets a.b.c = value (parsed as YAML) in the document.
void set_key(YAML::Node root, const std::string& assignment) {
  const std::size_t eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) usage("--set/--grid needs KEY=VALUE, got '" + assignment + "'");
  const std::string key = assignment.substr(0, eq), value = assignment.substr(eq + 1);
  std::vector<std::string> parts;
  std::stringstream ss(key);
  for (std::string p; std::getline(ss, p, '.');) parts.push_back(p);
  std::vector<YAML::Node> chain{root};
  for (std::size_t i = 0; i + 1 < parts.size(); ++i) {
    YAML::Node next = chain.back()[parts[i]];
    if (!next.IsDefined() || next.IsNull()) chain.back()[parts[i]] = YAML::Node(YAML::NodeType::Map);
    chain.push_back(chain.back()[parts[i]]);
  }
  chain.back()[parts.back()] = YAML::Load(value);
}

std::string emit(const YAML::Node& n) {
  YAML::Emitter out;
  out << n;
  return std::string(out.c_str()) + "\n";
}

int run_learning(const std::string& bag_path, const std::map<std::string, std::string>& o) {
  const auto get = [&o](const std::string& k, const std::string& def) {
    const auto it = o.find(k);
    return it == o.end() ? def : it->second;
  };
  const FlexibleSetup setup = load_flexible_setup(get("setup", poi_motion::shipped_config_path("flexible_machine.yaml")));
  const FlexibleModels models = load_flexible_models(get("models", poi_motion::shipped_config_path("flexible_models.yaml")));
  LearningConfig cfg = load_learning_config(get("learning", ""), setup.machine.h_s);
  if (o.count("error")) cfg.signal = parse_learning_signal(o.at("error"), "--error");
  const PoiLearner learner(learning_loop(setup), models, cfg);
  rosbag::Bag bag(bag_path, rosbag::bagmode::Read);
  poi_motion::TrialData::ConstPtr last;
  std::size_t trials = 0;
  std::map<std::uint32_t, std::vector<double>> truth;  // sim/trial_truth by trial (simulation only)
  for (const rosbag::MessageInstance& m :
       rosbag::View(bag, rosbag::TopicQuery(std::vector<std::string>{"/trial/data", "/sim/trial_truth"}))) {
    if (auto d = m.instantiate<poi_motion::TrialData>()) {
      last = d;
      ++trials;
    } else if (auto t = m.instantiate<poi_motion::SimTrialTruth>()) {
      truth[t->trial] = t->z_true_m;
    }
  }
  if (!last) throw std::runtime_error(bag_path + ": no /trial/data messages (record a learning run with record:=true)");
  const auto z = truth.find(last->trial);
  const LearningUpdate u = learner.update(
      poi_motion_ros::trial_signals(*last, z == truth.end() ? nullptr : &z->second),
      poi_motion_ros::trial_parameters(*last));
  std::printf("poi_replay: %zu trials in %s; trial %u -> theta for trial %u (%s, J %.4g -> %.4g, minimising %s):\n",
              trials, bag_path.c_str(), last->trial, last->trial + 1, u.status.c_str(), u.cost_initial,
              u.cost_final, to_string(cfg.signal));
  YAML::Node y;
  y["trial"] = last->trial + 1;
  std::vector<double> th(u.next.theta.data(), u.next.theta.data() + u.next.theta.size());
  y["initial_theta"] = th;
  y["kv_n_s_per_m"] = u.next.kv_n_s_per_m;
  y["ka_kg"] = u.next.ka_kg;
  y["status"] = u.status;
  const std::string text = "# theta_{j+1} from " + bag_path + " (poi_replay); load with rosparam into the trial "
                           "controller's namespace\n" + emit(y);
  std::printf("%s", text.c_str());
  const std::string out = get("write-theta", "");
  if (!out.empty()) {
    std::ofstream f(out);
    if (!f) throw std::runtime_error("cannot write '" + out + "'");
    f << text;
    std::printf("wrote %s\n", out.c_str());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::map<std::string, std::string> o;
  std::vector<std::string> sets, grids;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "-h" || a == "--help") {
      std::printf("%s", kUsage);
      return 0;
    }
    if (a.rfind("--", 0) != 0 || i + 1 >= argc) usage("bad argument '" + a + "'");
    const std::string k = a.substr(2), v = argv[++i];
    if (k == "set") {
      sets.push_back(v);
    } else if (k == "grid") {
      grids.push_back(v);
    } else if (k == "bag" || k == "scenario" || k == "machine" || k == "objective" || k == "write-best" ||
               k == "csv" || k == "learning" || k == "setup" || k == "models" || k == "error" || k == "write-theta") {
      o[k] = v;
    } else {
      usage("unknown option " + a);
    }
  }
  try {
    if (!o.count("bag")) usage("--bag is required");
    if (o.count("learning")) return run_learning(o["bag"], o);
    if (!o.count("scenario")) usage("--scenario is required (the file the run used)");
    std::ifstream f(o["scenario"]);
    if (!f) throw std::runtime_error("cannot read '" + o["scenario"] + "'");
    std::stringstream text;
    text << f.rdbuf();
    // The job's schedule (ticks per die) is the scenario's: the bag's truth is indexed by it.
    const Recording rec = read_run(o["bag"], parse_scenario(text.str(), o["scenario"]).ticks_per_iteration());
    YAML::Node base = YAML::Load(text.str());
    const std::string machine = o.count("machine") ? o["machine"] : rec.has_camera ? "full" : "synthetic";
    set_key(base, "simulation.machine=" + machine);
    for (const std::string& s : sets) set_key(base, s);
    const std::string objective = o.count("objective") ? o["objective"] : rec.has_truth ? "truth" : "innovations";
    if (objective != "truth" && objective != "innovations")
      usage("--objective must be 'truth' or 'innovations', got '" + objective + "'");
    if (objective == "truth" && !rec.has_truth) usage("--objective truth: the bag has no /sim/truth topic");

    // Every combination of the grid axes.
    std::vector<std::pair<std::string, std::vector<std::string>>> axes;
    for (const std::string& g : grids) {
      const std::size_t eq = g.find('=');
      if (eq == std::string::npos) usage("--grid needs KEY=V1,V2,..., got '" + g + "'");
      std::vector<std::string> values;
      std::stringstream ss(g.substr(eq + 1));
      for (std::string v; std::getline(ss, v, ',');) values.push_back(v);
      axes.emplace_back(g.substr(0, eq), values);
    }
    std::size_t combos = 1;
    for (const auto& a : axes) combos *= a.second.size();
    std::printf("poi_replay: %s: %zu ticks, %zu measurements%s%s; %s machine; %zu setting(s), objective %s\n",
                o["bag"].c_str(), rec.encoder.size(), rec.vision.size(), rec.has_truth ? ", ground truth" : "",
                rec.has_estimates ? ", recorded estimates" : "", machine.c_str(), combos, objective.c_str());
    std::printf("  %-58s | %9s %9s | %6s %7s %8s %7s | %s\n", "setting", "MAE_um", "off_um", "NIS", "outside",
                "max_rho", "bound", "vs recorded z^");
    std::ofstream csv;
    if (o.count("csv")) {
      csv.open(o["csv"]);
      csv.precision(17);  // the doubles themselves: the pipeline rostest compares them for equality
      csv << "setting,mae_m,offset_error_rms_m,nis_mean,nis_outside,max_autocorr,autocorr_bound,fused,gated,"
             "max_recorded_gap_m\n";
    }
    double best = std::numeric_limits<double>::infinity();
    YAML::Node best_doc;
    std::string best_label;
    const auto t_start = std::chrono::steady_clock::now();
    for (std::size_t c = 0; c < combos; ++c) {
      if (combos > 1 && c > 0) {
        const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
        const double rate = static_cast<double>(c) / el;
        std::fprintf(stderr, "\rpoi_replay: %zu / %zu settings, %.1f per s, %.0f s left   ", c, combos, rate,
                     static_cast<double>(combos - c) / rate);
      }
      YAML::Node doc = YAML::Clone(base);
      std::string label;
      std::size_t idx = c;
      for (const auto& [key, values] : axes) {
        const std::string& v = values[idx % values.size()];
        idx /= values.size();
        set_key(doc, key + "=" + v);
        label += (label.empty() ? "" : " ") + key + "=" + v;
      }
      if (label.empty()) label = "(the scenario's)";
      std::string row_error;
      try {
        const Scenario sc = parse_scenario(emit(doc), o["scenario"]);
        const ReplayResult r = replay(sc, rec);
        double off2 = 0.0;
        for (double e : r.die_offset_error_m) off2 += e * e;
        const double off_rms = r.die_offset_error_m.empty()
                                   ? kNaN
                                   : std::sqrt(off2 / static_cast<double>(r.die_offset_error_m.size()));
        // "-": nothing recorded to compare with; a NaN or inf gap is printed as such.
        char gap[64] = "-";
        if (r.compared) std::snprintf(gap, sizeof gap, "%.3g m", r.max_recorded_gap_m);
        std::printf("  %-58s | %9.4f %9.4f | %6.3f %6.1f%% %8.3f %7.3f | %s\n", label.c_str(), r.mae_m * 1e6,
                    off_rms * 1e6, r.nis_mean, r.nis_outside * 100.0, r.max_autocorr, r.autocorr_bound, gap);
        if (csv) {
          csv << '"' << label << "\"," << r.mae_m << ',' << off_rms << ',' << r.nis_mean << ',' << r.nis_outside << ','
              << r.max_autocorr << ',' << r.autocorr_bound << ',' << r.fused << ',' << r.gated << ',';
          if (r.compared) csv << r.max_recorded_gap_m;  // empty: no recorded estimates
          csv << '\n';
        }
        const double score = objective == "truth" ? r.mae_m : std::fabs(r.nis_mean - 1.0) + r.max_autocorr;
        if (std::isfinite(score) && score < best) {
          best = score;
          best_doc = doc;
          best_label = label;
        }
      } catch (const ConfigError& e) {
        std::printf("  %-58s | refused: %s\n", label.c_str(), e.what());
      }
    }
    if (combos > 1) std::fprintf(stderr, "\rpoi_replay: %zu / %zu settings done%30s\n", combos, combos, "");
    if (!best_label.empty()) std::printf("best (%s): %s\n", objective.c_str(), best_label.c_str());
    if (o.count("write-best")) {
      if (best_label.empty()) throw std::runtime_error("no setting could be evaluated: nothing to write");
      std::ofstream out(o["write-best"]);
      if (!out) throw std::runtime_error("cannot write '" + o["write-best"] + "'");
      out << "# Best estimator setting on " << o["bag"] << " by poi_replay (objective " << objective << "): "
          << best_label << "\n# Based on " << o["scenario"] << "; a scenario file poi_run and the ROS nodes load as is.\n"
          << emit(best_doc);
      std::printf("wrote %s\n", o["write-best"].c_str());
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "poi_replay: %s\n", e.what());
    return 1;
  }
  return 0;
}
