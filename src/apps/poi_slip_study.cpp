// poi_slip_study: the slip detector over many seeds (issue 12's targets).
//
//   poi_slip_study [scenario.yaml] [--seeds N] [--first-seed S] [--die D]
//                  [--time-in-die-ms T] [--slip-um A] [--outliers P]
//                  [--window-frames W] [--threads J] [--sigma-vision-um S]
//                  [--cusum-threshold H] [--cusum-drift K] [--machine M] [--check]
//
// Prints one row per figure: the detection rate of an A um slip within W
// frames (and within the die), the false-alarm rate with P outlier frames and
// without, the spread of the slipped die's offset error against the filter's
// predicted sigma, and the bound no detector can beat at that false-alarm
// rate.  --check exits 1 when a target of issue 12 is missed:
// detection >= 99 % within W frames, false alarms <= 1 % with outliers,
// spread within 15 % of the predicted sigma.
#include <climits>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "poi_motion/experiment/slip_study.hpp"
#include "poi_motion/statistics.hpp"
#include "poi_motion/validation.hpp"

using namespace poi_motion;

namespace {

void usage() {
  std::fprintf(stderr,
               "usage: poi_slip_study [scenario.yaml] [--seeds N] [--first-seed S] [--die D] [--time-in-die-ms T]\n"
               "                      [--slip-um A] [--outliers P] [--window-frames W] [--threads J]\n"
               "                      [--sigma-vision-um S] [--cusum-threshold H] [--cusum-drift K] [--machine synthetic|full] [--check]\n");
}

double share(int n, int of) { return of > 0 ? 100.0 * n / of : 0.0; }

}  // namespace

int main(int argc, char** argv) {
  std::string path = default_scenario_path();
  SlipStudyOptions o;
  double sigma_vision_um = -1.0, cusum_threshold = -1.0, cusum_drift = -1.0;
  bool check = false;
  std::string machine;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto need = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "poi_slip_study: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    try {
      if (a == "--seeds") o.seeds = static_cast<int>(parse_whole_arg(a, need(), 1, 1000000));
      else if (a == "--first-seed") o.first_seed = static_cast<std::uint64_t>(parse_whole_arg(a, need(), 0, LLONG_MAX));
      else if (a == "--die") o.slip_die = static_cast<int>(parse_whole_arg(a, need(), 1, 100000));
      else if (a == "--time-in-die-ms") o.slip_time_in_die_s = parse_number_arg(a, need(), 0.0, 1e6) * 1e-3;
      else if (a == "--slip-um") o.slip_amount_m = parse_number_arg(a, need(), -1e6, 1e6) * 1e-6;
      else if (a == "--outliers") o.outlier_probability = parse_number_arg(a, need(), 0.0, 1.0);
      else if (a == "--window-frames") o.window_frames = static_cast<int>(parse_whole_arg(a, need(), 1, 1000000));
      else if (a == "--threads") o.threads = static_cast<int>(parse_whole_arg(a, need(), 1, 256));
      else if (a == "--sigma-vision-um") {
        sigma_vision_um = parse_number_arg(a, need(), 0.001, 100.0);
      } else if (a == "--cusum-threshold") cusum_threshold = parse_number_arg(a, need(), 1e-6, 1e6);
      else if (a == "--cusum-drift") cusum_drift = parse_number_arg(a, need(), 1e-6, 100.0);
      else if (a == "--machine") machine = need();
      else if (a == "--check") check = true;
      else if (a == "-h" || a == "--help") {
        usage();
        return 0;
      } else if (!a.empty() && a[0] == '-') {
        std::fprintf(stderr, "poi_slip_study: unknown option '%s'\n", a.c_str());
        usage();
        return 2;
      } else {
        path = a;
      }
    } catch (const std::logic_error& e) {
      std::fprintf(stderr, "poi_slip_study: bad value for %s: %s\n", a.c_str(), e.what());
      return 2;
    }
  }
  try {
    Scenario sc = load_scenario(path);
    if (sigma_vision_um > 0.0) sc.sigma_vision_m = sigma_vision_um * 1e-6;
    sc.set_machine(machine.empty() ? sc.machine : parse_machine(machine, "--machine"));  // R_v follows
    if (cusum_threshold > 0.0) sc.estimator.cusum_threshold = cusum_threshold;
    if (cusum_drift > 0.0) sc.estimator.cusum_drift = cusum_drift;
    sc.validate();
    const SlipStudyResult r = run_slip_study(sc, o);
    const double sigma_v = sc.controller_params().estimator.sigma_vision_m;
    const int n = r.runs;
    std::printf("slip study: %s, %d seeds from %llu, machine %s, sigma_vision %.3g um, h_vision %.3g ms\n",
                sc.name.c_str(), n, static_cast<unsigned long long>(o.first_seed),
                sc.machine == Machine::kFull ? "full" : "synthetic", sigma_v * 1e6, sc.h_vision_s * 1e3);
    std::printf("slip: die %d at %.3g ms into its iteration, +-%.3g um (sign alternating); outliers %.3g\n",
                o.slip_die, o.slip_time_in_die_s * 1e3, o.slip_amount_m * 1e6, o.outlier_probability);
    std::vector<double> d(r.delay_frames.begin(), r.delay_frames.end());
    const double med = d.empty() ? NAN : median(d), p99 = d.empty() ? NAN : percentile(d, 99.0);
    std::printf("| figure | measured | target |\n|---|---|---|\n");
    std::printf("| slip detected within %d frames | %d / %d = %.1f %% | >= 99 %% |\n", o.window_frames,
                r.detected_in_window, n, share(r.detected_in_window, n));
    std::printf("| slip detected before the die's end | %d / %d = %.1f %% | |\n", r.detected_in_die, n,
                share(r.detected_in_die, n));
    std::printf("| detection delay, median / 99th percentile | %.0f / %.0f frames | |\n", med, p99);
    std::printf("| runs with an alarm before the slip | %d / %d = %.1f %% | |\n", r.early_alarms, n,
                share(r.early_alarms, n));
    std::printf("| false alarms, %.3g outlier frames (runs with any) | %d / %d = %.1f %% (%llu alarms, %llu gated) | <= 1 %% |\n",
                o.outlier_probability, r.outlier_runs_with_alarm, n, share(r.outlier_runs_with_alarm, n),
                static_cast<unsigned long long>(r.outlier_alarms),
                static_cast<unsigned long long>(r.outlier_frames_gated));
    std::printf("| false alarms, clean (runs with any) | %d / %d = %.1f %% | |\n", r.clean_runs_with_alarm, n,
                share(r.clean_runs_with_alarm, n));
    std::printf("| offset error after the slip: mean, spread | %.3f um, %.3f um | |\n", r.offset_error_mean_m * 1e6,
                r.offset_error_std_m * 1e6);
    std::printf("| predicted sigma there (RMS) | %.3f um | |\n", r.offset_sigma_rms_m * 1e6);
    std::printf("| spread / predicted, all runs | %.3f | |\n", r.spread_ratio());
    std::printf("| spread / predicted, runs with the slip detected | %.3f (%.3f / %.3f um) | 0.85 .. 1.15 |\n",
                r.detected_spread_ratio(), r.detected_error_std_m * 1e6, r.detected_sigma_rms_m * 1e6);
    std::printf("| bound: a test that knows the slip's time, size and sign and the offset before it, "
                "1 %% false alarms, %d frames | %.1f %% | |\n",
                o.window_frames, 100.0 * known_time_detection_bound(o.slip_amount_m, sigma_v, o.window_frames, 0.01));
    if (check) {
      bool ok = true;
      if (r.detection_rate() < 0.99) ok = false;
      if (r.outlier_false_alarm_rate() > 0.01) ok = false;
      if (std::fabs(r.detected_spread_ratio() - 1.0) > 0.15) ok = false;
      std::printf("targets: %s\n", ok ? "met" : "MISSED");
      return ok ? 0 : 1;
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "poi_slip_study: %s\n", e.what());
    return 2;
  }
}
