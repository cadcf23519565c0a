// poi_camera_study: the estimators under the faithful camera, side by side,
// with the oracle's floor (issue 14; experiment/camera_study.hpp).
//
//   poi_camera_study [scenario.yaml] [--seeds N] [--first-seed S] [--threads J] [--json]
//                    [--csv FILE] [--sources-csv FILE]
//
// --csv writes the modelled row's first run as poi_run's series (columns:
// poi_run --print-series-schema); --sources-csv the camera's error in each of
// its frames, source by source (t_s, die, vibration_m, edge_m, drift_m,
// calibration_m, exposure_m, total_m).  poi_report.py plots both.
//
// Prints one table per figure (rows: the estimators, then the oracles;
// columns: the dies), the innovation checks, and each of issue 14's targets
// with met / missed.  The camera is the file's camera_errors, or the
// faithful profile when the file's is ideal; the machine is the synthetic one
// with the full machine's image noise (localizer.sigma_um) as its white noise.
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include <fstream>
#include <stdexcept>

#include "poi_motion/experiment/camera_study.hpp"
#include "poi_motion/experiment/series.hpp"
#include "poi_motion/validation.hpp"

using namespace poi_motion;

namespace {

void usage() {
  std::fprintf(stderr,
               "usage: poi_camera_study [scenario.yaml] [--seeds N] [--first-seed S] [--threads J] [--json]\n"
               "                        [--csv FILE] [--sources-csv FILE]\n");
}

//! The whole text as a whole number in [lo, hi], or exit 2 naming the option.
long long whole(const std::string& option, const std::string& text, long long lo, long long hi) {
  try {
    return parse_whole_arg(option, text, lo, hi);
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "poi_camera_study: %s\n", e.what());
    std::exit(2);
  }
}

void print_table(const CameraStudyResult& r, const char* title, double scale, const char* unit,
                 const std::vector<Summary> CameraStudyRow::*field, bool p95) {
  const std::size_t dies = r.rows.front().sse.size();
  std::printf("\n%s [%s], mean%s over %d seeds\n| estimator |", title, unit, p95 ? " / p95" : "", r.seeds);
  for (std::size_t d = 0; d < dies; ++d) std::printf(" die %zu |", d + 1);
  std::printf("\n|---|");
  for (std::size_t d = 0; d < dies; ++d) std::printf("---|");
  std::printf("\n");
  for (const CameraStudyRow& row : r.rows) {
    const std::vector<Summary>& v = row.*field;
    if (v.empty()) continue;
    std::printf("| %s |", row.label.c_str());
    for (const Summary& s : v) {
      if (p95) {
        std::printf(" %.3f / %.3f |", s.mean * scale, s.p95 * scale);
      } else if (&v == &row.st) {
        std::printf(" %.2f (%.0f %% never) |", s.mean * scale, 100.0 * s.never_share);
      } else {
        std::printf(" %.3f |", s.mean * scale);
      }
    }
    std::printf("\n");
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string path = default_scenario_path();
  int seeds = 200, threads = 2;
  std::uint64_t first = 1;
  bool json = false;
  std::string csv, sources_csv;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto need = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "poi_camera_study: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--seeds") seeds = static_cast<int>(whole(a, need(), 1, 1000000));
    else if (a == "--first-seed") first = static_cast<std::uint64_t>(whole(a, need(), 0, 1000000000000LL));
    else if (a == "--threads") threads = static_cast<int>(whole(a, need(), 1, 64));
    else if (a == "--json") json = true;
    else if (a == "--csv") csv = need();
    else if (a == "--sources-csv") sources_csv = need();
    else if (a == "-h" || a == "--help") {
      usage();
      return 0;
    } else if (!a.empty() && a[0] == '-') {
      std::fprintf(stderr, "poi_camera_study: unknown option '%s'\n", a.c_str());
      usage();
      return 2;
    } else {
      path = a;
    }
  }
  try {
    const Scenario sc = load_scenario(path);
    const CameraStudyResult r = run_camera_study(sc, seeds, first, threads);
    if (!csv.empty() || !sources_csv.empty()) {
      const Scenario ms = camera_study_variants(sc)[2].sc;  // the modelled row
      RunOptions o;
      o.seed = first;
      o.record_series = true;
      const RunResult run = run_closed_loop(ms, o);
      auto open = [](const std::string& file) {
        std::ofstream f(file);
        if (!f) throw std::runtime_error("cannot write '" + file + "'");
        return f;
      };
      if (!csv.empty()) {
        std::ofstream f = open(csv);
        write_series_csv(f, run.series);
        if (!f.flush()) throw std::runtime_error("writing '" + csv + "' failed");
      }
      if (!sources_csv.empty()) {
        std::ofstream f = open(sources_csv);
        write_camera_sources_csv(f, ms, run, o.seed);
        if (!f.flush()) throw std::runtime_error("writing '" + sources_csv + "' failed");
      }
    }
    if (json) {
      std::printf("{\"scenario\":\"%s\",\"seeds\":%d,\"rows\":[", sc.name.c_str(), r.seeds);
      for (std::size_t i = 0; i < r.rows.size(); ++i) {
        const CameraStudyRow& row = r.rows[i];
        std::printf("%s{\"label\":\"%s\",\"sse_mean_um\":[", i ? "," : "", row.label.c_str());
        for (std::size_t d = 0; d < row.sse.size(); ++d) std::printf("%s%.6g", d ? "," : "", row.sse[d].mean * 1e6);
        std::printf("],\"sse_p95_um\":[");
        for (std::size_t d = 0; d < row.sse.size(); ++d) std::printf("%s%.6g", d ? "," : "", row.sse[d].p95 * 1e6);
        std::printf("],\"mae_mean_um\":[");
        for (std::size_t d = 0; d < row.mae.size(); ++d) std::printf("%s%.6g", d ? "," : "", row.mae[d].mean * 1e6);
        std::printf("],\"nis_mean\":%.6g,\"nis_inside_share\":%.6g,\"max_abs_rho_mean\":%.6g,\"white_share\":%.6g}",
                    row.nis_mean.mean, row.nis_inside_share, row.max_abs_rho.mean, row.white_share);
      }
      std::printf("]}\n");
      return 0;
    }
    const Scenario m = camera_study_variants(sc)[2].sc;
    std::printf("camera study: %s, %d seeds from %llu, synthetic machine, white noise %.3g um, camera: %s\n",
                sc.name.c_str(), r.seeds, static_cast<unsigned long long>(first), m.sigma_vision_m * 1e6,
                sc.camera_errors.ideal() ? "the faithful profile" : "the file's camera_errors");
    std::printf("R_v: paper and white 3.5 um, modelled %.3f um, modelled + fiducial %.3f um\n",
                modelled_sigma_vision_m(m, false) * 1e6, modelled_sigma_vision_m(m, true) * 1e6);
    print_table(r, "SSE", 1e6, "um", &CameraStudyRow::sse, true);
    print_table(r, "MAE", 1e6, "um", &CameraStudyRow::mae, false);
    print_table(r, "ST", 1e3, "ms", &CameraStudyRow::st, false);
    std::printf("\ninnovations, per run over its frames (median K: NIS band, 1.96/sqrt(K))\n"
                "| estimator | NIS mean (median) | band | runs inside | max |rho_1..5| mean | bound | runs white |\n"
                "|---|---|---|---|---|---|---|\n");
    for (const CameraStudyRow& row : r.rows) {
      std::printf("| %s | %.3f (%.3f) | %.3f-%.3f | %.1f %% | %.3f | %.3f | %.1f %% |\n", row.label.c_str(),
                  row.nis_mean.mean, row.nis_mean.median, row.nis_band_low, row.nis_band_high,
                  100.0 * row.nis_inside_share, row.max_abs_rho.mean, row.rho_bound, 100.0 * row.white_share);
    }
    // Issue 14's targets, die by die.
    const CameraStudyRow &mod = r.row("modelled"), &orc = r.row("oracle"), &pap = r.row("paper");
    std::printf("\ntargets (the modelled estimator)\n");
    for (std::size_t d = 0; d < mod.sse.size(); ++d) {
      const double ratio_oracle = mod.sse[d].mean / orc.sse[d].mean, ratio_paper = pap.sse[d].mean / mod.sse[d].mean;
      std::printf("die %zu: SSE / oracle %.3f (<= 1.15: %s); paper / SSE %.2f (>= 2: %s)\n", d + 1, ratio_oracle,
                  ratio_oracle <= 1.15 ? "met" : "missed", ratio_paper, ratio_paper >= 2.0 ? "met" : "missed");
    }
    const bool nis_ok = mod.nis_mean.median >= mod.nis_band_low && mod.nis_mean.median <= mod.nis_band_high;
    // Each of the five lags of a white sequence leaves its 95 % bound in 5 % of runs, so about 0.95^5 = 77 % of
    // runs of a truly white sequence pass all five: the per-run share is compared with that and with the oracle's,
    // and the target is the median run's largest autocorrelation inside its bound.
    const bool white_ok = mod.max_abs_rho.median <= mod.rho_bound;
    std::printf("NIS of the median run inside its band: %s; max |rho_1..5| of the median run %.3f (<= %.3f: %s); "
                "runs white %.1f %% (white noise: about 77 %%, the oracle: %.1f %%)\n",
                nis_ok ? "met" : "missed", mod.max_abs_rho.median, mod.rho_bound, white_ok ? "met" : "missed",
                100.0 * mod.white_share, 100.0 * orc.white_share);
    const CameraStudyRow& wh = r.row("white");
    std::printf("today's white-noise filter: NIS median %.3f (band %.3f-%.3f), white in %.1f %% of runs\n",
                wh.nis_mean.median, wh.nis_band_low, wh.nis_band_high, 100.0 * wh.white_share);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "poi_camera_study: %s\n", e.what());
    return 1;
  }
}
