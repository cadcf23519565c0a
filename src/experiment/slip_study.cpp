#include "poi_motion/experiment/slip_study.hpp"

#include <cmath>
#include <thread>

#include "poi_motion/experiment/closed_loop.hpp"
#include "poi_motion/statistics.hpp"
#include "poi_motion/validation.hpp"

namespace poi_motion {

void SlipStudyOptions::validate(const Scenario& sc) const {
  require(seeds >= 1 && seeds <= 1000000, "seeds", seeds, "must lie in [1, 1000000]");
  const int dies = static_cast<int>(sc.offsets_m.size());
  require(slip_die >= 1 && slip_die <= dies, "slip_die", slip_die, "must name a die of the scenario: [1, " +
                                                                       std::to_string(dies) + "]");
  require_in_range("slip_time_in_die_s", slip_time_in_die_s, 0.0, sc.iteration_s);
  require_in_range("slip_amount_m", slip_amount_m, 1e-9, 1e-3);
  require_in_range("outlier_probability", outlier_probability, 0.0, 0.5);
  require(window_frames >= 1 && window_frames <= 10000, "window_frames", window_frames, "must lie in [1, 10000]");
  require(threads >= 1 && threads <= 64, "threads", threads, "must lie in [1, 64]");
}

namespace {

struct SeedOutcome {
  bool in_window = false, in_die = false, early = false;
  int delay = 0;
  double err = 0.0, sigma = 0.0;
  bool outlier_alarm = false, clean_alarm = false;
  std::uint64_t outlier_alarms = 0, outlier_gated = 0, clean_alarms = 0;
};

SeedOutcome run_seed(const Scenario& base, const SlipStudyOptions& o, std::uint64_t seed, int index) {
  SeedOutcome out;
  const double h = base.h_encoder_s;
  const double t_die = static_cast<double>(o.slip_die - 1) * base.iteration_s;
  const double t_slip = t_die + o.slip_time_in_die_s;
  const double t_die_end = t_die + base.iteration_s;

  Scenario slip = base;
  slip.outlier_probability = 0.0;
  slip.slips = {SlipEvent{o.slip_die, t_slip, (index % 2 == 0 ? 1.0 : -1.0) * o.slip_amount_m}};
  const RunResult r = run_closed_loop(slip, RunOptions{seed, false});
  for (std::int64_t k : r.slip_alarm_ticks) {
    const double t_alarm = static_cast<double>(k) * h;
    if (t_alarm < t_slip) {
      out.early = true;
      continue;
    }
    // The frame that raised it was captured tau_vision (plus jitter) before
    // it arrived; frames are captured every h_vision from the die's start.
    const double t_capture = t_alarm - base.tau_vision_s;
    const int frames = static_cast<int>(std::floor((t_capture - t_slip) / base.h_vision_s + 1e-9)) + 1;
    if (t_alarm < t_die_end && !out.in_die) {
      out.in_die = true;
      out.delay = frames < 1 ? 1 : frames;
      out.in_window = out.delay <= o.window_frames;
    }
  }
  const DieMetrics& m = r.dies[static_cast<std::size_t>(o.slip_die - 1)];
  out.err = m.offset_error_end_m;
  out.sigma = m.offset_sigma_end_m;

  Scenario outliers = base;
  outliers.slips.clear();
  outliers.outlier_probability = o.outlier_probability;
  const RunResult ro = run_closed_loop(outliers, RunOptions{seed, false});
  out.outlier_alarms = ro.slip_alarm_ticks.size();
  out.outlier_alarm = out.outlier_alarms > 0;
  out.outlier_gated = ro.diagnostics.frames_gated;

  Scenario clean = base;
  clean.slips.clear();
  clean.outlier_probability = 0.0;
  const RunResult rc = run_closed_loop(clean, RunOptions{seed, false});
  out.clean_alarms = rc.slip_alarm_ticks.size();
  out.clean_alarm = out.clean_alarms > 0;
  return out;
}

}  // namespace

SlipStudyResult run_slip_study(const Scenario& base, const SlipStudyOptions& opt) {
  opt.validate(base);
  std::vector<SeedOutcome> outcomes(static_cast<std::size_t>(opt.seeds));
  std::vector<std::thread> workers;
  // ODE's world state is not thread-safe: the full machine runs in one.
  const int threads = base.machine == Machine::kFull ? 1 : opt.threads;
  std::vector<std::string> errors(static_cast<std::size_t>(threads));
  for (int w = 0; w < threads; ++w) {
    workers.emplace_back([&, w] {
      try {
        for (int i = w; i < opt.seeds; i += threads) {
          outcomes[static_cast<std::size_t>(i)] =
              run_seed(base, opt, opt.first_seed + static_cast<std::uint64_t>(i), i);
        }
      } catch (const std::exception& e) {
        errors[static_cast<std::size_t>(w)] = e.what();
      }
    });
  }
  for (auto& t : workers) t.join();
  for (const auto& e : errors) {
    if (!e.empty()) throw std::runtime_error("slip study: " + e);
  }

  SlipStudyResult res;
  res.runs = opt.seeds;
  std::vector<double> err, err_detected;
  double sigma2 = 0.0, sigma2_detected = 0.0;
  for (const SeedOutcome& o : outcomes) {
    res.detected_in_window += o.in_window ? 1 : 0;
    res.detected_in_die += o.in_die ? 1 : 0;
    res.early_alarms += o.early ? 1 : 0;
    if (o.in_die) res.delay_frames.push_back(o.delay);
    err.push_back(o.err);
    sigma2 += o.sigma * o.sigma;
    if (o.in_die) {
      err_detected.push_back(o.err);
      sigma2_detected += o.sigma * o.sigma;
    }
    res.outlier_runs_with_alarm += o.outlier_alarm ? 1 : 0;
    res.outlier_alarms += o.outlier_alarms;
    res.outlier_frames_gated += o.outlier_gated;
    res.clean_runs_with_alarm += o.clean_alarm ? 1 : 0;
    res.clean_alarms += o.clean_alarms;
  }
  res.offset_error_mean_m = mean(err);
  res.offset_error_std_m = err.size() > 1 ? stddev(err) : 0.0;
  res.offset_sigma_rms_m = std::sqrt(sigma2 / static_cast<double>(opt.seeds));
  if (err_detected.size() > 1) {
    res.detected_error_std_m = stddev(err_detected);
    res.detected_sigma_rms_m = std::sqrt(sigma2_detected / static_cast<double>(err_detected.size()));
  }
  return res;
}

double known_time_detection_bound(double amount_m, double sigma_m, int frames, double alpha) {
  require_positive("sigma_m", sigma_m);
  require(frames >= 1, "frames", frames, "must be >= 1");
  require(alpha > 0.0 && alpha < 1.0, "alpha", alpha, "must lie in (0, 1)");
  const double z = std::fabs(amount_m) * std::sqrt(static_cast<double>(frames)) / sigma_m;
  return normal_cdf(z - normal_quantile(1.0 - alpha));
}

}  // namespace poi_motion
