// poi_run: the single-process closed loop of poi_motion.
//
//   poi_run [scenario.yaml] [--seed S] [--seeds N] [--compare] [--json]
//           [--csv FILE] [--mat FILE] [--print-model] [--print-series-schema]
//
// Runs the scenario once (seed S) and prints the per-die table beside the
// seed's Table I; with --seeds N also N Monte Carlo noise seeds (S, S+1, ...)
// with mean, median and 95th percentile.  --compare adds the paper-faithful
// estimator (Larsen + Algorithm 4, persistent) and the encoder-only one.
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "poi_motion/experiment/closed_loop.hpp"
#include "poi_motion/experiment/series.hpp"
#include "poi_motion/experiment/scenario.hpp"
#include "poi_motion/io/mat_file.hpp"
#include "poi_motion/statistics.hpp"
#include "poi_motion/validation.hpp"

using namespace poi_motion;

namespace {

struct Variant {
  std::string label;
  Scenario sc;
};

struct DieStats {
  Summary sse, mae, st;
  double offset_err_mean = 0.0, offset_err_std = 0.0, offset_sigma_pred = 0.0;
};

struct VariantResult {
  Variant v;
  RunResult single;
  std::vector<DieStats> mc;  // empty without --seeds
  int seeds = 0;
};

std::string fmt(double x, int prec = 3) {
  if (std::isnan(x)) return "never";
  if (std::isinf(x)) return "never";
  char b[64];
  std::snprintf(b, sizeof(b), "%.*f", prec, x);
  return b;
}

//! 17 significant digits: the double itself (a ROS run's per-die figures are
//! compared with these for equality, test/pipeline_checker.py).
std::string json_num(double x) {
  if (!std::isfinite(x)) return "null";
  char b[64];
  std::snprintf(b, sizeof(b), "%.17g", x);
  return b;
}

void usage() {
  std::fprintf(stderr,
               "usage: poi_run [scenario.yaml] [--machine synthetic|full|both] [--camera ideal|faithful] [--seed S] [--seeds N] "
               "[--compare] [--json] [--csv FILE] [--mat FILE] [--print-model] [--print-series-schema]\n"
               "  --camera: the camera's error profile with the file's camera_errors keys on it (default: the file's\n"
               "            camera_errors.profile, else the machine's: ideal on the synthetic, faithful on the full)\n");
}

std::vector<DieStats> monte_carlo(const Scenario& sc, std::uint64_t seed0, int n) {
  const std::size_t nd = sc.offsets_m.size();
  std::vector<std::vector<double>> sse(nd), mae(nd), st(nd), oe(nd), os(nd);
  for (int i = 0; i < n; ++i) {
    RunOptions o;
    o.seed = seed0 + static_cast<std::uint64_t>(i);
    const RunResult r = run_closed_loop(sc, o);
    for (std::size_t d = 0; d < nd; ++d) {
      sse[d].push_back(r.dies[d].sse_m * 1e6);
      mae[d].push_back(r.dies[d].mae_m * 1e6);
      st[d].push_back(r.dies[d].st_s * 1e3);
      oe[d].push_back(r.dies[d].offset_error_end_m * 1e6);
      os[d].push_back(r.dies[d].offset_sigma_end_m * 1e6);
    }
  }
  std::vector<DieStats> out(nd);
  for (std::size_t d = 0; d < nd; ++d) {
    out[d].sse = summarize(sse[d]);
    out[d].mae = summarize(mae[d]);
    out[d].st = summarize(st[d]);
    out[d].offset_err_mean = mean(oe[d]);
    out[d].offset_err_std = stddev(oe[d]);
    out[d].offset_sigma_pred = mean(os[d]);
  }
  return out;
}

void print_single(const VariantResult& vr, std::uint64_t seed) {
  const Scenario& sc = vr.v.sc;
  const bool st = sc.seed_table.present();
  std::printf("\n[%s] single run, seed %llu\n  settings: %s\n", vr.v.label.c_str(),
              static_cast<unsigned long long>(seed), sc.estimator.to_string().c_str());
  std::printf("  die  offset_um |  SSE_um %s|  MAE_um %s|   ST_ms %s| frames\n", st ? " seed_T1 " : "",
              st ? " seed_T1 " : "", st ? " seed_T1 " : "");
  for (std::size_t d = 0; d < vr.single.dies.size(); ++d) {
    const DieMetrics& m = vr.single.dies[d];
    std::printf("  %3d  %9.3f | %7s %s| %7s %s| %7s %s| %6d\n", m.die, m.offset_m * 1e6, fmt(m.sse_m * 1e6).c_str(),
                st ? (fmt(sc.seed_table.sse_m[d] * 1e6) + "   ").c_str() : "", fmt(m.mae_m * 1e6).c_str(),
                st ? (fmt(sc.seed_table.mae_m[d] * 1e6) + "   ").c_str() : "", fmt(m.st_s * 1e3, 2).c_str(),
                st ? (fmt(sc.seed_table.st_s[d] * 1e3, 2) + "    ").c_str() : "", m.frames_fused);
  }
  const EstimatorDiagnostics& g = vr.single.diagnostics;
  const RunTiming& tm = vr.single.timing;
  if (sc.machine == Machine::kFull) {
    const auto& vs = vr.single.vision_status;
    std::printf("  localiser: %llu found, %llu no die, %llu partial, %llu several candidates, %llu bad image\n",
                static_cast<unsigned long long>(vs[0]), static_cast<unsigned long long>(vs[1]),
                static_cast<unsigned long long>(vs[2]), static_cast<unsigned long long>(vs[3]),
                static_cast<unsigned long long>(vs[4]));
  }
  std::printf("  speed: %.1f x real time (%.1f ms for %.0f ms simulated: plant %.1f ms, render %.1f ms, localise %.1f ms, "
              "controller %.1f ms, rest %.1f ms)\n",
              tm.real_time_factor(), tm.total_s * 1e3, tm.simulated_s * 1e3, tm.plant_s * 1e3, tm.render_s * 1e3,
              tm.localize_s * 1e3, tm.controller_s * 1e3,
              (tm.total_s - tm.plant_s - tm.render_s - tm.localize_s - tm.controller_s) * 1e3);
  std::printf("  frames: %llu received, %llu fused, %llu gated, %llu stale, %llu too old; slip alarms %llu; "
              "Algorithm-4 corrections %llu; mean NIS %.3f; mean frame weight C_v K %.3g\n",
              static_cast<unsigned long long>(g.frames_received), static_cast<unsigned long long>(g.frames_fused),
              static_cast<unsigned long long>(g.frames_gated), static_cast<unsigned long long>(g.frames_stale_die),
              static_cast<unsigned long long>(g.frames_too_old), static_cast<unsigned long long>(g.slip_alarms),
              static_cast<unsigned long long>(g.threshold_corrections),
              g.frames_fused ? g.nis_sum / static_cast<double>(g.frames_fused) : 0.0,
              g.frames_fused ? g.gain_sum / static_cast<double>(g.frames_fused) : 0.0);
}

void print_mc(const VariantResult& vr, std::uint64_t seed0) {
  const SeedTable& t1 = vr.v.sc.seed_table;
  std::printf("\n[%s] Monte Carlo, %d seeds (%llu..%llu)%s\n", vr.v.label.c_str(), vr.seeds,
              static_cast<unsigned long long>(seed0), static_cast<unsigned long long>(seed0 + vr.seeds - 1),
              t1.present() ? "; T1 = the seed's Table I cell" : "");
  std::printf("  die | SSE_um  mean  median   p95%s | MAE_um  mean  median   p95%s |  ST_ms median    p95  never%%%s |"
              " offset_err_um  std  pred_sigma\n",
              t1.present() ? "     T1" : "", t1.present() ? "     T1" : "", t1.present() ? "     T1" : "");
  for (std::size_t d = 0; d < vr.mc.size(); ++d) {
    const DieStats& s = vr.mc[d];
    auto cell = [&](const std::vector<double>& v, double scale, int prec) {
      return t1.present() ? " " + std::string(6 - std::min<std::size_t>(6, fmt(v[d] * scale, prec).size()), ' ') +
                                fmt(v[d] * scale, prec)
                          : std::string();
    };
    std::printf("  %3zu |       %6s %6s %6s%s |       %6s %6s %6s%s |       %6s %6s %6.1f%s |  %6s  %6s %6s\n", d + 1,
                fmt(s.sse.mean).c_str(), fmt(s.sse.median).c_str(), fmt(s.sse.p95).c_str(),
                cell(t1.sse_m, 1e6, 3).c_str(), fmt(s.mae.mean).c_str(), fmt(s.mae.median).c_str(),
                fmt(s.mae.p95).c_str(), cell(t1.mae_m, 1e6, 3).c_str(), fmt(s.st.median, 2).c_str(),
                fmt(s.st.p95, 2).c_str(), 100.0 * s.st.never_share, cell(t1.st_s, 1e3, 2).c_str(),
                fmt(s.offset_err_mean).c_str(), fmt(s.offset_err_std).c_str(), fmt(s.offset_sigma_pred).c_str());
  }
}

std::string summary_json(const Summary& s) {
  std::ostringstream o;
  o << "{\"mean\":" << json_num(s.mean) << ",\"median\":" << json_num(s.median) << ",\"p95\":" << json_num(s.p95)
    << ",\"std\":" << json_num(s.stddev) << ",\"never_share\":" << json_num(s.never_share) << ",\"n\":" << s.n << "}";
  return o.str();
}

void print_json(const std::vector<VariantResult>& all, const Scenario& base, std::uint64_t seed) {
  std::ostringstream o;
  o << "{\"scenario\":\"" << base.name << "\",\"source\":\"" << base.source << "\",\"seed\":" << seed
    << ",\"machine\":\"" << to_string(base.machine) << "\",\"h_vision_ms\":" << json_num(base.h_vision_s * 1e3) << ",\"tau_vision_ms\":" << json_num(base.tau_vision_s * 1e3)
    << ",\"variants\":[";
  for (std::size_t i = 0; i < all.size(); ++i) {
    const VariantResult& vr = all[i];
    o << (i ? "," : "") << "{\"label\":\"" << vr.v.label << "\",\"fusion\":\"" << to_string(vr.v.sc.estimator.fusion)
      << "\",\"bias\":\"" << to_string(vr.v.sc.estimator.bias) << "\",\"single\":[";
    for (std::size_t d = 0; d < vr.single.dies.size(); ++d) {
      const DieMetrics& m = vr.single.dies[d];
      o << (d ? "," : "") << "{\"die\":" << m.die << ",\"offset_um\":" << json_num(m.offset_m * 1e6)
        << ",\"sse_um\":" << json_num(m.sse_m * 1e6) << ",\"mae_um\":" << json_num(m.mae_m * 1e6)
        << ",\"st_ms\":" << json_num(m.st_s * 1e3) << ",\"frames_fused\":" << m.frames_fused << "}";
    }
    o << "],\"diagnostics\":{\"frames_received\":" << vr.single.diagnostics.frames_received
      << ",\"frames_fused\":" << vr.single.diagnostics.frames_fused
      << ",\"frames_gated\":" << vr.single.diagnostics.frames_gated
      << ",\"frames_stale_die\":" << vr.single.diagnostics.frames_stale_die
      << ",\"frames_too_old\":" << vr.single.diagnostics.frames_too_old
      << ",\"slip_alarms\":" << vr.single.diagnostics.slip_alarms << "}";
    o << ",\"supervisor\":{\"state\":\"" << to_string(vr.single.supervisor_state) << "\",\"reason\":\""
      << to_string(vr.single.supervisor_reason) << "\",\"value\":" << json_num(vr.single.supervisor_value)
      << ",\"limit\":" << json_num(vr.single.supervisor_limit)
      << ",\"transitions\":" << vr.single.supervisor_transitions
      << ",\"first_fault_tick\":" << vr.single.first_fault_tick
      << ",\"learning_skipped\":" << vr.single.learning_skipped
      << ",\"updates_refused\":" << vr.single.updates_refused << "}";
    // The first seed's basis-ILC parameters used in each iteration (eq. 22).
    o << ",\"ilc_theta_names\":[\"k_j_kg_m_per_s\",\"k_a_kg\",\"k_v_n_s_per_m\",\"k_c_n\",\"k_s_n_per_m\",\"k_so_n\"]"
      << ",\"ilc_theta\":[";
    for (std::size_t j = 0; j < vr.single.theta.size(); ++j) {
      o << (j ? "," : "") << "[";
      for (int i = 0; i < BasisFunctionIlc::kBasis; ++i) o << (i ? "," : "") << json_num(vr.single.theta[j](i));
      o << "]";
    }
    o << "]";
    const RunTiming& tm = vr.single.timing;
    o << ",\"timing_s\":{\"total\":" << json_num(tm.total_s) << ",\"simulated\":" << json_num(tm.simulated_s)
      << ",\"plant\":" << json_num(tm.plant_s) << ",\"render\":" << json_num(tm.render_s)
      << ",\"localize\":" << json_num(tm.localize_s) << ",\"controller\":" << json_num(tm.controller_s) << "}";
    o << ",\"vision_status\":{";
    for (std::size_t i = 0; i < vr.single.vision_status.size(); ++i) {
      o << (i ? "," : "") << "\"" << to_string(static_cast<DieStatus>(i)) << "\":" << vr.single.vision_status[i];
    }
    o << "}";
    o << ",\"machine\":\"" << to_string(vr.v.sc.machine) << "\"";
    o << ",\"mc_seeds\":" << vr.seeds << ",\"mc\":[";
    for (std::size_t d = 0; d < vr.mc.size(); ++d) {
      const DieStats& s = vr.mc[d];
      o << (d ? "," : "") << "{\"die\":" << d + 1 << ",\"sse_um\":" << summary_json(s.sse)
        << ",\"mae_um\":" << summary_json(s.mae) << ",\"st_ms\":" << summary_json(s.st)
        << ",\"offset_error_mean_um\":" << json_num(s.offset_err_mean)
        << ",\"offset_error_std_um\":" << json_num(s.offset_err_std)
        << ",\"offset_sigma_predicted_um\":" << json_num(s.offset_sigma_pred) << "}";
    }
    o << "]}";
  }
  o << "]}";
  std::cout << o.str() << std::endl;
}

void write_csv(const std::string& path, const RunResult& r) {
  std::ofstream f(path);
  if (!f) throw std::runtime_error("cannot write CSV '" + path + "'");
  write_series_csv(f, r.series);
}

void write_mat(const std::string& path, const RunResult& r) { write_series_mat(path, r.series); }

void print_model(const Scenario& sc) {
  const DiscreteMassDamper d = discretize(sc.plant, sc.h_encoder_s);
  const Eigen::Matrix2d Q = process_noise(d, sc.force_noise_n);
  std::printf("{\"mass_kg\":%.17g,\"damping_n_s_per_m\":%.17g,\"h_s\":%.17g,\"sigma_force_n\":%.17g,", sc.plant.mass_kg,
              sc.plant.damping_n_s_per_m, d.h_s, sc.force_noise_n);
  std::printf("\"F\":[[%.17g,%.17g],[%.17g,%.17g]],\"G\":[%.17g,%.17g],", d.F(0, 0), d.F(0, 1), d.F(1, 0), d.F(1, 1),
              d.G(0), d.G(1));
  std::printf("\"Q\":[[%.17g,%.17g],[%.17g,%.17g]]}\n", Q(0, 0), Q(0, 1), Q(1, 0), Q(1, 1));
}

}  // namespace

int main(int argc, char** argv) {
  std::string path = default_scenario_path();
  std::string csv, mat;
  int seeds = 0;
  long long seed_arg = -1;
  bool compare = false, json = false, model = false;
  std::string machine, camera;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto need = [&](const char* what) -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "poi_run: %s needs a value\n", what);
        std::exit(2);
      }
      return argv[++i];
    };
    try {
      if (a == "--seeds") {
        seeds = static_cast<int>(parse_whole_arg(a, need("--seeds"), 0, 1000000));
      } else if (a == "--seed") {
        seed_arg = parse_whole_arg(a, need("--seed"), 0, LLONG_MAX);
      } else if (a == "--print-series-schema") {
        std::printf("%s\n", series_schema_json().c_str());
        return 0;
      } else if (a == "--csv") {
        csv = need("--csv");
      } else if (a == "--mat") {
        mat = need("--mat");
      } else if (a == "--machine") {
        machine = need("--machine");
      } else if (a == "--camera") {
        camera = need("--camera");
        if (camera != "ideal" && camera != "faithful") {
          std::fprintf(stderr, "poi_run: --camera = '%s': must be 'ideal' or 'faithful'\n", camera.c_str());
          return 2;
        }
      } else if (a == "--compare") {
        compare = true;
      } else if (a == "--json") {
        json = true;
      } else if (a == "--print-model") {
        model = true;
      } else if (a == "-h" || a == "--help") {
        usage();
        return 0;
      } else if (!a.empty() && a[0] == '-') {
        std::fprintf(stderr, "poi_run: unknown option '%s'\n", a.c_str());
        usage();
        return 2;
      } else {
        path = a;
      }
    } catch (const std::logic_error& e) {
      std::fprintf(stderr, "poi_run: bad value for %s: %s\n", a.c_str(), e.what());
      return 2;
    }
  }

  try {
    Scenario base = load_scenario(path);
    const bool both = machine == "both";
    if (!machine.empty() && !both) base.set_machine(parse_machine(machine, "--machine"));
    if (!camera.empty()) base.select_camera_profile(camera);
    if (model) {
      print_model(base);
      return 0;
    }
    const std::uint64_t seed = seed_arg >= 0 ? static_cast<std::uint64_t>(seed_arg) : base.seed;
    const std::string configured =
        std::string(to_string(base.estimator.fusion)) + " + " + to_string(base.estimator.bias);
    std::vector<Variant> variants{{std::string(to_string(base.machine)) + " machine: " + configured, base}};
    if (both) {
      // The same scenario on both machines, side by side.
      variants.clear();
      for (Machine m : {Machine::kSynthetic, Machine::kFull}) {
        Variant v{std::string(to_string(m)) + " machine: " + configured, base};
        v.sc.set_machine(m);
        variants.push_back(v);
      }
    }
    if (compare) {
      // The seed's filters take the frames as white; on a camera with errors
      // with the seed's R_v (3.5 um, its specification) unless the file says.
      Scenario seed_filter = base;
      seed_filter.camera_model = CameraModel::kWhite;
      if (!seed_filter.camera_errors.ideal() && seed_filter.estimator_sigma_vision_m < 0.0) {
        seed_filter.estimator_sigma_vision_m = 3.5e-6;
      }
      seed_filter.set_machine(seed_filter.machine);
      Variant paper{"paper-faithful: larsen + threshold (Algorithm 4, persistent)", seed_filter};
      paper.sc.estimator.fusion = DelayedFusion::kLarsen;
      paper.sc.estimator.bias = BiasHandling::kThreshold;
      paper.sc.estimator.gating = false;
      Variant literal{"paper-literal: larsen + threshold_literal (one Mode-3 sample)", seed_filter};
      literal.sc.estimator.fusion = DelayedFusion::kLarsen;
      literal.sc.estimator.bias = BiasHandling::kThresholdLiteral;
      literal.sc.estimator.gating = false;
      // Encoder-only: no offset state, and the frames given no weight (R_v
      // 1 cm).  With the machine's R_v its frames, which disagree with it by
      // the die's offset, read as a diverged estimator on the full machine
      // (NIS window 3900 against 50): a supervisor fault at tick 159 that
      // held the table for every later die.
      Variant enc{"encoder-only: bias none", seed_filter};
      enc.sc.estimator.bias = BiasHandling::kNone;
      enc.sc.estimator.gating = false;
      enc.sc.estimator_sigma_vision_m = 1e-2;
      enc.sc.set_machine(enc.sc.machine);
      variants.push_back(paper);
      variants.push_back(literal);
      variants.push_back(enc);
    }
    std::vector<VariantResult> all;
    for (const Variant& v : variants) {
      VariantResult vr{v, {}, {}, seeds};
      try {
        v.sc.validate();
      } catch (const ConfigError& e) {
        std::fprintf(stderr, "poi_run: variant '%s' skipped: %s\n", v.label.c_str(), e.what());
        continue;
      }
      RunOptions o;
      o.seed = seed;
      // --machine both records the full machine; otherwise the configured estimator.
      o.record_series = (!csv.empty() || !mat.empty()) && all.size() == (both ? variants.size() - 1 : 0);
      vr.single = run_closed_loop(v.sc, o);
      if (seeds > 0) vr.mc = monte_carlo(v.sc, seed, seeds);
      all.push_back(std::move(vr));
    }
    const VariantResult* recorded = nullptr;
    for (const VariantResult& vr : all) {
      if (!vr.single.series.empty()) recorded = &vr;
    }
    if (!csv.empty() && recorded) write_csv(csv, recorded->single);
    if (!mat.empty() && recorded) write_mat(mat, recorded->single);
    if (json) {
      print_json(all, base, seed);
      return 0;
    }
    std::printf("%s  (%s, %s machine, %s camera, the filter takes it as %s, R_v %.3g um)\n", base.name.c_str(),
                base.source.c_str(), to_string(base.machine), base.camera_errors.ideal() ? "ideal" : "error-prone",
                base.camera_modelled() ? "modelled" : "white", base.estimator.sigma_vision_m * 1e6);
    std::printf("h_encoder = %.3f ms, h_vision = %.3f ms, tau_vision = %.3f ms, sigma_vision = %.2f um, %zu dies, "
                "%.0f ms per iteration\n",
                base.h_encoder_s * 1e3, base.h_vision_s * 1e3, base.tau_vision_s * 1e3, base.sigma_vision_m * 1e6,
                base.offsets_m.size(), base.iteration_s * 1e3);
    for (const VariantResult& vr : all) {
      print_single(vr, seed);
      if (seeds > 0) print_mc(vr, seed);
    }
    for (const VariantResult& vr : all) {
      const EstimatorDiagnostics& g = vr.single.diagnostics;
      if (vr.v.sc.estimator.bias != BiasHandling::kThreshold || g.frames_fused == 0) continue;
      std::printf(
          "\nNote on the paper-faithful rows: with sigma_encoder = %.0f nm the two-state filter weighs each frame\n"
          "with C_v K = %.2g (Larsen gain), i.e. it ignores the camera; the camera enters only through\n"
          "Algorithm 4, which resets the encoder offset to one frame whenever the two disagree by more than\n"
          "E = %.3f um (%llu of %llu frames here).  The estimate so carries the noise of a single frame\n"
          "(sigma_vision = %.2f um, mean |error| ~ 0.8 sigma) instead of averaging n frames (sigma/sqrt(n)) as\n"
          "the augmented offset state does.  The seed's Table I cells below that floor are single, essentially\n"
          "deterministic runs (they step in multiples of ~0.119 um), not statistics.\n",
          vr.v.sc.sigma_encoder_m * 1e9, g.gain_sum / static_cast<double>(g.frames_fused),
          vr.v.sc.estimator.threshold_used_m() * 1e6, static_cast<unsigned long long>(g.threshold_corrections),
          static_cast<unsigned long long>(g.frames_fused), vr.v.sc.sigma_vision_m * 1e6);
    }
    if (recorded) std::printf("\ntime series of '%s' written to %s\n", recorded->v.label.c_str(), csv.c_str());
    return 0;
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "poi_run: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "poi_run: %s\n", e.what());
    return 1;
  }
}
