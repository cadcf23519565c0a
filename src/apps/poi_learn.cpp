// poi_learn: seed 001's learning experiments on the flexible simulated
// machine, in one process (the ROS learning loop gives the same numbers).
//
//   poi_learn [--setup FILE] [--models FILE] [--learning FILE] [--trials J]
//             [--signals encoder,fused,true] [--seed S] [--out DIR] [--quiet]
//             [--sections 123]
//
// 1. RBF ILC minimising each error signal (the seed's Fig. 7): per trial the
//    true point-of-interest error ||r - z||_2 and max |r - z|, the encoder
//    error, and the fused estimate's own error ||z^ - z||_2.
// 2. Task flexibility: the theta learned (fused) on the default task run on
//    the second task without learning, beside relearning on it.
// 3. Baselines on the default task (fused): polynomial basis (Kv, Ka only)
//    and norm-optimal ILC.
// With --out: learning_trials.csv, theta.csv and learning.mat (every trial's
// series and every theta_j) in DIR.
#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "poi_motion/experiment/flexible_trial.hpp"
#include "poi_motion/experiment/scenario.hpp"
#include "poi_motion/io/mat_file.hpp"
#include "poi_motion/learning/poi_learning.hpp"
#include "poi_motion/validation.hpp"

using namespace poi_motion;

namespace {

struct Options {
  std::string setup = shipped_config_path("flexible_machine.yaml");
  std::string models = shipped_config_path("flexible_models.yaml");
  std::string learning = shipped_config_path("flexible_learning.yaml");
  int trials = -1;
  std::vector<LearningSignal> signals = {LearningSignal::kEncoder, LearningSignal::kFused, LearningSignal::kTrue};
  long long seed = -1;
  std::string out;
  bool quiet = false;
  std::string sections = "123";  //!< which of the three parts to run
};

constexpr const char* kUsage =
    "usage: poi_learn [--setup FILE] [--models FILE] [--learning FILE] [--trials J]\n"
    "                 [--signals encoder,fused,true] [--seed S] [--out DIR] [--quiet] [--sections 123]\n";

[[noreturn]] void usage(const std::string& why) {
  std::fprintf(stderr, "poi_learn: %s\n%s", why.c_str(), kUsage);
  std::exit(2);
}

//! The whole text as a whole number in [lo, hi], or the usage naming it.
long long whole_or_usage(const std::string& option, const std::string& text, long long lo, long long hi) {
  try {
    return poi_motion::parse_whole_arg(option, text, lo, hi);
  } catch (const poi_motion::ConfigError& e) {
    usage(e.what());
  }
}

double norm2(const std::vector<double>& x) {
  double s = 0.0;
  for (double v : x) s += v * v;
  return std::sqrt(s);
}
double peak(const std::vector<double>& x) {
  double m = 0.0;
  for (double v : x) m = std::max(m, std::fabs(v));
  return m;
}

//! One trial's figures.
struct TrialRow {
  std::string variant;
  std::string task;
  int trial = 0;
  double ez_2norm = 0, ez_peak = 0, ey_2norm = 0, ey_peak = 0, est_2norm = 0;
  std::string status;
  FeedforwardParameters p;
};

//! A learning run: J trials, each followed by an update.
struct Run {
  std::vector<TrialRow> rows;
  std::vector<FlexibleTrial> trials;
  std::vector<std::vector<double>> z_hat;
  FeedforwardParameters final_p;
};

Run learn(const FlexibleSetup& setup, const PoiLearner& learner, const Reference& ref, const std::string& variant,
          const std::string& task, int trials, std::uint64_t seed, FeedforwardParameters p, bool update_last) {
  Run run;
  std::vector<double> f = learner.feedforward(p, ref);
  for (int j = 0; j < trials; ++j) {
    const FlexibleTrial tr = run_flexible_trial(setup.machine, ref, f, flexible_trial_seed(seed, static_cast<std::size_t>(j)));
    TrialRow row;
    row.variant = variant;
    row.task = task;
    row.trial = j;
    row.p = p;
    row.ez_2norm = norm2(tr.ez_true_m);
    row.ez_peak = peak(tr.ez_true_m);
    row.ey_2norm = norm2(tr.ey_m);
    row.ey_peak = peak(tr.ey_m);
    // The update fuses the trial's estimate itself; only the last trial's is fused here.
    std::vector<double> zh;
    if (j + 1 < trials || update_last) {
      LearningUpdate u = learner.update(signals_of(tr), p);
      row.status = u.status;
      zh = std::move(u.z_hat_m);
      if (learner.config().method == LearningMethod::kNormOptimal) {
        f = std::move(u.f_next_n);
      } else {
        p = u.next;
        f = learner.feedforward(p, ref);
      }
    } else {
      row.status = "-";
      zh = learner.fused_poi(tr.y_m, tr.acc_m_per_s2);
    }
    std::vector<double> d(zh.size());
    for (std::size_t k = 0; k < zh.size(); ++k) d[k] = zh[k] - tr.z_true_m[k];
    row.est_2norm = norm2(d);
    run.rows.push_back(row);
    run.trials.push_back(tr);
    run.z_hat.push_back(std::move(zh));
  }
  run.final_p = p;
  return run;
}

void print_rows(const std::vector<TrialRow>& rows) {
  std::printf("  %-16s %-8s %5s | %12s %11s | %12s %11s | %13s | %s\n", "variant", "task", "trial", "||e^z||_2 um",
              "max|e^z| um", "||e^y||_2 um", "max|e^y| um", "||z^-z||_2 um", "update");
  for (const TrialRow& r : rows) {
    std::printf("  %-16s %-8s %5d | %12.3f %11.3f | %12.3f %11.3f | %13.3f | %s\n", r.variant.c_str(), r.task.c_str(),
                r.trial, r.ez_2norm * 1e6, r.ez_peak * 1e6, r.ey_2norm * 1e6, r.ey_peak * 1e6, r.est_2norm * 1e6,
                r.status.c_str());
  }
}

std::string mat_name(std::string s) {
  for (char& c : s)
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) usage(a + " needs a value");
      return argv[++i];
    };
    if (a == "-h" || a == "--help") {
      std::printf("%s", kUsage);
      return 0;
    } else if (a == "--setup") {
      o.setup = value();
    } else if (a == "--models") {
      o.models = value();
    } else if (a == "--learning") {
      o.learning = value();
    } else if (a == "--trials") {
      o.trials = static_cast<int>(whole_or_usage(a, value(), 1, 10000));
    } else if (a == "--seed") {
      o.seed = whole_or_usage(a, value(), 0, LLONG_MAX);
    } else if (a == "--signals") {
      o.signals.clear();
      std::stringstream ss(value());
      for (std::string t; std::getline(ss, t, ',');) o.signals.push_back(parse_learning_signal(t, "--signals"));
    } else if (a == "--out") {
      o.out = value();
    } else if (a == "--sections") {
      o.sections = value();
      if (o.sections.find_first_not_of("123") != std::string::npos || o.sections.empty())
        usage("--sections takes digits of 1 (Fig. 7), 2 (task flexibility), 3 (baselines)");
    } else if (a == "--quiet") {
      o.quiet = true;
    } else {
      usage("unknown option " + a);
    }
  }
  try {
    const FlexibleSetup setup = load_flexible_setup(o.setup);
    const FlexibleModels models = load_flexible_models(o.models);
    LearningConfig cfg = load_learning_config(o.learning, setup.machine.h_s);
    if (o.trials > 0) cfg.trials = o.trials;
    const std::uint64_t seed = o.seed >= 0 ? static_cast<std::uint64_t>(o.seed) : setup.machine.seed;
    const Reference ref = generate_reference(setup.task, setup.machine.h_s);
    const Reference ref2 = generate_reference(setup.second_task, setup.machine.h_s);
    std::printf("poi_learn: %s, basis n_theta = %zu, k_max %d, %d trials, seed %llu; default task %zu samples, second "
                "task %zu samples (h = %g ms)\n",
                to_string(cfg.method), cfg.method == LearningMethod::kRbf ? cfg.basis.n_theta() : 0, cfg.k_max,
                cfg.trials, static_cast<unsigned long long>(seed), ref.size(), ref2.size(), setup.machine.h_s * 1e3);
    std::printf("  fusion: order %d, cross-over %.3g Hz%s; models %s (fitted), never the simulator's parameters\n",
                cfg.fusion.order, cfg.fusion.crossover_hz,
                cfg.deflection_correction ? ", deflection correction" : "", o.models.c_str());

    std::vector<TrialRow> all;
    std::map<std::string, Run> runs;
    const auto section = [&o](char c) { return o.sections.find(c) != std::string::npos; };
    // 1. Fig. 7: RBF ILC minimising each signal (also needed by section 2).
    if (section('1') || section('2')) std::printf("\n1. RBF ILC minimising each error signal (seed 001, Fig. 7), default task\n");
    for (LearningSignal s : o.signals) {
      if (!section('1') && !(section('2') && s == LearningSignal::kFused)) continue;
      LearningConfig c = cfg;
      c.signal = s;
      const PoiLearner learner(learning_loop(setup), models, c);
      const std::string name = std::string("rbf_") + to_string(s);
      runs[name] = learn(setup, learner, ref, name, "default", cfg.trials, seed, learner.initial(), false);
      if (!o.quiet) print_rows(runs[name].rows);
      all.insert(all.end(), runs[name].rows.begin(), runs[name].rows.end());
    }
    auto last = [&](const std::string& n) { return runs.at(n).rows.back(); };
    std::printf("\n  last trial, true point-of-interest error:\n");
    for (LearningSignal s : o.signals) {
      if (!runs.count(std::string("rbf_") + to_string(s))) continue;
      const TrialRow r = last(std::string("rbf_") + to_string(s));
      std::printf("    minimising %-8s ||e^z||_2 %9.3f um  max|e^z| %8.3f um   (||e^y||_2 %8.3f um)\n", to_string(s),
                  r.ez_2norm * 1e6, r.ez_peak * 1e6, r.ey_2norm * 1e6);
    }
    if (runs.count("rbf_encoder") && runs.count("rbf_fused")) {
      std::printf("    encoder / fused: %.2f x lower true POI 2-norm by minimising the fused estimate (seed: 2.7 x, "
                  "on its estimated error)\n",
                  last("rbf_encoder").ez_2norm / last("rbf_fused").ez_2norm);
    }
    if (runs.count("rbf_true") && runs.count("rbf_fused")) {
      std::printf("    fused vs true-error optimum: %+.1f %% (2-norm), %+.1f %% (peak)\n",
                  100.0 * (last("rbf_fused").ez_2norm / last("rbf_true").ez_2norm - 1.0),
                  100.0 * (last("rbf_fused").ez_peak / last("rbf_true").ez_peak - 1.0));
    }

    // 2. Task flexibility.
    if (section('2') && runs.count("rbf_fused")) {
      std::printf("\n2. Task flexibility (fused): theta learned on the default task, run on the second task\n");
      LearningConfig c = cfg;
      c.signal = LearningSignal::kFused;
      const PoiLearner learner(learning_loop(setup), models, c);
      Run rigid = learn(setup, learner, ref2, "rigid_body", "second", 1, seed + 7, learner.initial(), false);
      Run carried = learn(setup, learner, ref2, "carried_theta", "second", 1, seed + 7, runs["rbf_fused"].final_p, false);
      Run relearned = learn(setup, learner, ref2, "relearned", "second", cfg.trials, seed + 7, learner.initial(), false);
      std::vector<TrialRow> rows = {rigid.rows.back(), carried.rows.back()};
      rows.insert(rows.end(), relearned.rows.begin(), relearned.rows.end());
      print_rows(rows);
      std::printf("    carried theta / relearned: %.2f x (2-norm); rigid body only / carried theta: %.2f x\n",
                  carried.rows.back().ez_2norm / relearned.rows.back().ez_2norm,
                  rigid.rows.back().ez_2norm / carried.rows.back().ez_2norm);
      all.insert(all.end(), rows.begin(), rows.end());
      runs["second_carried"] = carried;
      runs["second_relearned"] = relearned;
    }

    // 3. Baselines.
    if (section('3')) std::printf("\n3. Baselines on the default task, minimising the fused estimate\n");
    for (LearningMethod m : {LearningMethod::kPolynomial, LearningMethod::kNormOptimal}) {
      if (!section('3')) break;
      LearningConfig c = cfg;
      c.method = m;
      c.signal = LearningSignal::kFused;
      const PoiLearner learner(learning_loop(setup), models, c);
      const std::string name = to_string(m) + std::string("_fused");
      runs[name] = learn(setup, learner, ref, name, "default", cfg.trials, seed, learner.initial(), false);
      if (!o.quiet) print_rows(runs[name].rows);
      all.insert(all.end(), runs[name].rows.begin(), runs[name].rows.end());
      const TrialRow r = runs[name].rows.back();
      std::printf("    %-22s last trial ||e^z||_2 %9.3f um  max|e^z| %8.3f um\n", name.c_str(), r.ez_2norm * 1e6,
                  r.ez_peak * 1e6);
    }

    if (!o.out.empty()) {
      std::filesystem::create_directories(o.out);
      std::ofstream t(o.out + "/learning_trials.csv");
      t << "variant,task,trial,ez_true_2norm_m,ez_true_peak_m,ey_2norm_m,ey_peak_m,estimate_error_2norm_m,update\n";
      t.precision(17);
      for (const TrialRow& r : all) {
        t << r.variant << ',' << r.task << ',' << r.trial << ',' << r.ez_2norm << ',' << r.ez_peak << ',' << r.ey_2norm
          << ',' << r.ey_peak << ',' << r.est_2norm << ',' << r.status << '\n';
      }
      std::ofstream th(o.out + "/theta.csv");
      th.precision(17);
      th << "variant,task,trial,kv_n_s_per_m,ka_kg";
      for (std::size_t i = 0; i < cfg.basis.n_theta(); ++i) th << ",theta_" << i + 1;
      th << '\n';
      for (const TrialRow& r : all) {
        th << r.variant << ',' << r.task << ',' << r.trial << ',' << r.p.kv_n_s_per_m << ',' << r.p.ka_kg;
        for (Eigen::Index i = 0; i < r.p.theta.size(); ++i) th << ',' << r.p.theta[i];
        th << '\n';
      }
      MatWriter mat(o.out + "/learning.mat");
      mat.write("t_s", ref.t_s);
      mat.write("r_m", ref.r_m);
      mat.write("r_second_m", ref2.r_m);
      for (const auto& [name, run] : runs) {
        const std::string n = mat_name(name);
        std::vector<std::vector<double>> ez, ey, zh, f, y, z;
        MatMatrix theta{run.rows.size(), static_cast<std::size_t>(run.rows.front().p.theta.size()) + 2, {}};
        theta.data.assign(theta.rows * theta.cols, 0.0);
        for (std::size_t j = 0; j < run.trials.size(); ++j) {
          ez.push_back(run.trials[j].ez_true_m);
          ey.push_back(run.trials[j].ey_m);
          zh.push_back(run.z_hat[j]);
          f.push_back(run.trials[j].f_n);
          y.push_back(run.trials[j].y_m);
          z.push_back(run.trials[j].z_true_m);
          const FeedforwardParameters& p = run.rows[j].p;
          theta.data[0 * theta.rows + j] = p.kv_n_s_per_m;
          theta.data[1 * theta.rows + j] = p.ka_kg;
          for (Eigen::Index i = 0; i < p.theta.size(); ++i)
            theta.data[(static_cast<std::size_t>(i) + 2) * theta.rows + j] = p.theta[i];
        }
        mat.write_columns(n + "_ez_true_m", ez);
        mat.write_columns(n + "_ey_m", ey);
        mat.write_columns(n + "_z_hat_m", zh);
        mat.write_columns(n + "_z_true_m", z);
        mat.write_columns(n + "_y_m", y);
        mat.write_columns(n + "_f_n", f);
        mat.write(n + "_kv_ka_theta", theta);
      }
      std::printf("\nwrote %s/learning_trials.csv, theta.csv, learning.mat\n", o.out.c_str());
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "poi_learn: %s\n", e.what());
    return 1;
  }
  return 0;
}
