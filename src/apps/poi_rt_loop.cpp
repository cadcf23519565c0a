// poi_rt_loop: the whole loop in one process, in wall-clock real time, on
// the simulated machine: how a user checks the controller on a target
// computer before connecting hardware (issue 13).
//
//   poi_rt_loop [scenario.yaml] [--periods N | --seconds S] [--priority P]
//               [--cpu C] [--no-mlock] [--seed S] [--json]
//
// Every 125 us tick on the real-time loop (rt/realtime_loop.hpp: absolute
// deadlines, SCHED_FIFO when granted): the machine's sensors are read, the
// controller ticks, the command is written -- through the hardware interface
// (rt/hardware_interface.hpp) a real machine would implement.  On the full
// machine the camera's frames are rendered and located on a vision thread
// of their own (experiment/simulated_hardware.hpp) and reach the controller
// with their capture stamps; frames that come after the camera's release
// tick are counted.  The scenario repeats until N
// ticks have run (default: the scenario once), each run with a fresh machine
// and controller (seeds S, S+1, ...) built off the loop while the one before
// runs; the loop only swaps a pointer at the run boundary.  Prints what the operating
// system granted, the wake-up lateness (p50 / p99 / p99.9 / max), the misses
// (ticks woken more than one period late) and the dies' SSE / MAE / ST,
// scored by a non-real-time thread from the telemetry each tick pushes into
// a lock-free queue (a full queue drops and counts, never blocks), and the
// process's memory (VmRSS) over the run.
#include <climits>
#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <thread>
#include <string>
#include <vector>

#include "poi_motion/control/poi_controller.hpp"
#include "poi_motion/experiment/metrics.hpp"
#include "poi_motion/experiment/scenario.hpp"
#include "poi_motion/experiment/simulated_hardware.hpp"
#include "poi_motion/rt/hardware_interface.hpp"
#include "poi_motion/rt/realtime_loop.hpp"
#include "poi_motion/rt/spsc_queue.hpp"
#include "poi_motion/validation.hpp"

using namespace poi_motion;

namespace {

//! What leaves the loop every tick, through a lock-free queue.
struct Telemetry {
  std::uint64_t k;
  double z_true_m, z_hat_m;
};

double start(PoiController& ctl, const Scenario& s) {
  ctl.start_job(s.die_nominals_m());
  return ctl.roi_request_m();  // where the camera looks at the first capture
}

//! One run of the scenario: a fresh machine (behind the hardware interface;
//! the full machine's vision on a thread of its own) and controller.  Built
//! and freed by the non-real-time thread; the loop only swaps pointers.
struct Run {
  PoiController ctl;
  SimulatedHardware hw;
  SensorReadings readings;
  Run(const Scenario& s, std::uint64_t seed, const SimulatedHardwareOptions& o)
      : ctl(s.controller_params()), hw(s, seed, start(ctl, s), o) {}
};

//! The loop's side.
struct Loop {
  std::int64_t run_ticks;
  Run* current;                          //!< the run the loop ticks (owned)
  std::atomic<Run*> next{nullptr};       //!< the next run, built off the loop; taken at a run boundary
  SpscQueue<Run*> retired{8};            //!< finished runs, freed off the loop
  SpscQueue<Telemetry> telemetry{1 << 16};
  std::int64_t k_run = 0;                //!< tick within the current run
  std::atomic<std::uint64_t> runs_not_ready{0};

  Loop(std::int64_t ticks, Run* first) : run_ticks(ticks), current(first) {}

  // One tick of the machine and the controller (run_closed_loop's, in real time).
  bool tick(std::uint64_t k_total) {
    if (k_run == run_ticks) {
      Run* n = next.exchange(nullptr, std::memory_order_acq_rel);
      if (n == nullptr) {  // never seen: the builder has a whole run's time
        runs_not_ready.fetch_add(1, std::memory_order_relaxed);
        return false;
      }
      if (!retired.push(current)) return false;
      current = n;
      k_run = 0;
    }
    Run& r = *current;
    control_period(r.hw, r.ctl, static_cast<std::uint64_t>(k_run), r.readings);  // read, tick, write
    telemetry.push({k_total, r.hw.die_position_at_read_m(), r.ctl.z_hat_m()});  // full: counted
    ++k_run;
    return true;
  }
};

//! Resident set size [kB] (VmRSS), 0 if unknown.
long rss_kb() {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::atol(line.c_str() + 6);
  }
  return 0;
}

bool step(void* ctx, std::uint64_t k, double) { return static_cast<Loop*>(ctx)->tick(k); }

void usage() {
  std::fprintf(stderr,
               "usage: poi_rt_loop [scenario.yaml] [--periods N | --seconds S] [--priority P] [--cpu C] [--no-mlock] [--seed S] "
               "[--vision-priority P] [--json]\n"
               "  --vision-priority P: SCHED_FIFO priority of the full machine's vision thread (default: the loop's "
               "minus 10; 0: normal scheduling)\n");
}

}  // namespace

int main(int argc, char** argv) {
  std::string path = default_scenario_path();
  RealtimeOptions ro;
  long long periods = -1, seed = 1;
  int vision_priority = -1;  // -1: ten below the loop's (0 when the loop has none)
  double seconds = -1.0;
  bool json = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto need = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "poi_rt_loop: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    try {
      if (a == "--periods") {
        periods = parse_whole_arg(a, need(), 1, 100000000);
      } else if (a == "--seconds") {
        seconds = parse_number_arg(a, need(), 1e-3, 86400.0);
      } else if (a == "--priority") {
        ro.priority = static_cast<int>(parse_whole_arg(a, need(), -1000000, 1000000));
      } else if (a == "--vision-priority") {
        vision_priority = static_cast<int>(parse_whole_arg(a + " (0: normal scheduling)", need(), 0, 99));
      } else if (a == "--cpu") {
        ro.cpu = static_cast<int>(parse_whole_arg(a, need(), -1000000, 1000000));
      } else if (a == "--no-mlock") {
        ro.lock_memory = false;
      } else if (a == "--seed") {
        seed = parse_whole_arg(a, need(), 0, LLONG_MAX);
      } else if (a == "--json") {
        json = true;
      } else if (a == "-h" || a == "--help") {
        usage();
        return 0;
      } else if (!a.empty() && a[0] == '-') {
        std::fprintf(stderr, "poi_rt_loop: unknown option '%s'\n", a.c_str());
        usage();
        return 2;
      } else {
        path = a;
      }
      ro.validate("--");
    } catch (const std::exception& e) {
      std::fprintf(stderr, "poi_rt_loop: bad value for %s: %s\n", a.c_str(), e.what());
      return 2;
    }
  }
  try {
    Scenario sc = load_scenario(path);
    ro.period_s = sc.h_encoder_s;
    const std::uint64_t runs_ticks = static_cast<std::uint64_t>(sc.total_ticks());
    if (seconds > 0.0) periods = std::llround(seconds / sc.h_encoder_s);
    ro.periods = periods > 0 ? static_cast<std::uint64_t>(periods) : runs_ticks;
    ro.periods = std::max<std::uint64_t>(1, ro.periods / runs_ticks) * runs_ticks;  // whole runs
    // The scenario repeats, a fresh machine and controller per run (seed,
    // seed + 1, ...): each is built off the loop while the one before runs.
    const std::uint64_t repeats = ro.periods / runs_ticks;
    SimulatedHardwareOptions hw_opt;
    hw_opt.vision_priority = vision_priority >= 0 ? vision_priority : std::max(0, ro.priority - 10);
    Loop looped(static_cast<std::int64_t>(runs_ticks), new Run(sc, static_cast<std::uint64_t>(seed), hw_opt));
    // The non-real-time side: drains the telemetry, scores each die as it
    // ends, samples the memory.
    const int n = sc.ticks_per_iteration();
    std::vector<DieMetrics> dies;
    std::atomic<bool> loop_done{false};
    long rss_start_kb = 0, rss_max_kb = 0;
    std::uint64_t received = 0, gaps = 0;
    // Each run's camera counters, summed as the run is freed.
    std::uint64_t captured = 0, delivered = 0, late = 0, lost = 0, not_located = 0, in_flight = 0;
    double vision_max_s = 0.0;
    std::uint64_t runs_retired = 0, vision_fifo_runs = 0;
    auto retire = [&](Run* r) {
      if (r == nullptr) return;
      ++runs_retired;
      if (r->hw.vision_fifo()) ++vision_fifo_runs;
      in_flight += r->hw.finish();  // the loop is done with it: what was still on its way
      const std::array<std::uint64_t, 5> st = r->hw.vision_status();
      not_located += st[1] + st[2] + st[3] + st[4];
      captured += r->hw.frames_captured();
      delivered += r->hw.frames_delivered();
      late += r->hw.frames_late();
      lost += r->hw.frames_dropped();
      vision_max_s = std::max(vision_max_s, r->hw.vision_max_s());
      delete r;
    };
    std::thread drain([&] {
      std::vector<double> zt(static_cast<std::size_t>(n)), zh(static_cast<std::size_t>(n));
      std::uint64_t expect = 0;
      // The first sample 2 s in: after mlockall has locked what it will
      // (the stacks, the allocator's arenas); growth is measured from there.
      auto next_rss = std::chrono::steady_clock::now() + std::chrono::seconds(2);
      Telemetry t{};
      std::uint64_t built = 1;
      while (true) {
        Run* done = nullptr;
        while (looped.retired.pop(done)) retire(done);
        if (built < repeats && looped.next.load(std::memory_order_acquire) == nullptr) {
          looped.next.store(new Run(sc, static_cast<std::uint64_t>(seed) + built, hw_opt), std::memory_order_release);
          ++built;
        }
        if (!looped.telemetry.pop(t)) {
          if (loop_done.load(std::memory_order_acquire) && looped.telemetry.size() == 0) break;
          std::this_thread::sleep_for(std::chrono::milliseconds(1));
          if (std::chrono::steady_clock::now() >= next_rss) {
            const long r = rss_kb();
            if (rss_start_kb == 0) rss_start_kb = r;
            rss_max_kb = std::max(rss_max_kb, r);
            next_rss += std::chrono::seconds(1);
          }
          continue;
        }
        if (t.k != expect) ++gaps;  // a sample dropped on the way (queue full)
        expect = t.k + 1;
        ++received;
        const std::size_t kk = static_cast<std::size_t>(t.k % static_cast<std::uint64_t>(n));
        zt[kk] = t.z_true_m;
        zh[kk] = t.z_hat_m;
        if (kk + 1 == static_cast<std::size_t>(n)) {
          DieMetrics m = compute_die_metrics(zt, zh, zt.back(), sc.target_m, sc.h_encoder_s);
          m.die = static_cast<int>(dies.size() + 1);
          m.offset_m = sc.offsets_m[dies.size() % sc.offsets_m.size()];
          dies.push_back(m);
        }
      }
    });
    RealtimeLoop rt(ro);
    const RealtimeGrant g = rt.run(&step, &looped);
    loop_done.store(true, std::memory_order_release);
    drain.join();
    retire(looped.current);
    delete looped.next.exchange(nullptr);  // built, never run
    for (Run* done = nullptr; looped.retired.pop(done);) retire(done);
    const long rss_end_kb = rss_kb();
    std::vector<double> sse;
    int never = 0;
    // Never settled, by the die's place in its run (a run is the scenario's dies once).
    std::vector<int> never_by_die(sc.offsets_m.size(), 0);
    for (std::size_t i = 0; i < dies.size(); ++i) {
      const DieMetrics& m = dies[i];
      sse.push_back(m.sse_m);
      if (std::isnan(m.st_s)) {
        ++never;
        ++never_by_die[i % never_by_die.size()];
      }
    }
    std::string never_list;
    for (std::size_t i = 0; i < never_by_die.size(); ++i) never_list += (i ? ", " : "") + std::to_string(never_by_die[i]);
    const LatencyHistogram& h = rt.lateness();
    const double us = 1e6;
    if (json) {
      std::printf("{\"ticks\": %llu, \"period_us\": %.3f, \"fifo\": %s, \"priority\": %d, \"affinity\": %s, "
                  "\"mlock\": %s, \"p50_us\": %.1f, \"p99_us\": %.1f, \"p999_us\": %.1f, \"max_us\": %.1f, "
                  "\"misses\": %llu, \"max_step_us\": %.1f, \"dies\": %zu, \"dies_never_settled\": %d, "
                  "\"never_settled_by_die\": [%s], "
                  "\"sse_max_um\": %.4f, \"telemetry_dropped\": %llu, \"rss_start_kb\": %ld, \"rss_max_kb\": %ld, "
                  "\"rss_end_kb\": %ld, \"runs_not_ready\": %llu, \"frames_captured\": %llu, \"frames_delivered\": %llu, "
                  "\"frames_late\": %llu, \"frames_lost\": %llu, \"frames_not_located\": %llu, \"frames_in_flight_at_end\": %llu, "
                  "\"vision_max_us\": %.1f, \"notes\": \"%s\"}\n",
                  static_cast<unsigned long long>(rt.ticks()), ro.period_s * us, g.fifo ? "true" : "false", ro.priority,
                  g.affinity ? "true" : "false", g.memory_locked ? "true" : "false", h.percentile_s(50) * us,
                  h.percentile_s(99) * us, h.percentile_s(99.9) * us, h.max_s() * us,
                  static_cast<unsigned long long>(rt.misses()), rt.max_step_s() * us, dies.size(), never,
                  never_list.c_str(), sse.empty() ? 0.0 : *std::max_element(sse.begin(), sse.end()) * us,
                  static_cast<unsigned long long>(looped.telemetry.dropped()), rss_start_kb, rss_max_kb, rss_end_kb,
                  static_cast<unsigned long long>(looped.runs_not_ready.load()),
                  static_cast<unsigned long long>(captured), static_cast<unsigned long long>(delivered),
                  static_cast<unsigned long long>(late), static_cast<unsigned long long>(lost),
                  static_cast<unsigned long long>(not_located), static_cast<unsigned long long>(in_flight),
                  vision_max_s * us, g.notes.c_str());
    } else {
      std::printf("poi_rt_loop: %s, %llu ticks of %.0f us (%llu runs of %zu dies)\n", sc.name.c_str(),
                  static_cast<unsigned long long>(rt.ticks()), ro.period_s * us,
                  static_cast<unsigned long long>(repeats), sc.offsets_m.size());
      std::printf("granted: SCHED_FIFO %s (priority %d), CPU pinning %s, mlockall %s%s%s\n", g.fifo ? "yes" : "no",
                  ro.priority, ro.cpu < 0 ? "not asked" : (g.affinity ? "yes" : "no"),
                  g.memory_locked ? "yes" : "no", g.notes.empty() ? "" : "; ", g.notes.c_str());
      if (sc.machine == Machine::kFull) {
        std::printf("vision thread: %s\n", hw_opt.vision_priority == 0
                                               ? "normal scheduling"
                                               : (vision_fifo_runs == runs_retired
                                                      ? ("SCHED_FIFO " + std::to_string(hw_opt.vision_priority)).c_str()
                                                      : "SCHED_FIFO refused (normal scheduling)"));
      }
      std::printf("lateness: p50 %.1f us, p99 %.1f us, p99.9 %.1f us, max %.1f us; misses (> one period late) "
                  "%llu of %llu; longest tick %.1f us\n",
                  h.percentile_s(50) * us, h.percentile_s(99) * us, h.percentile_s(99.9) * us, h.max_s() * us,
                  static_cast<unsigned long long>(rt.misses()), static_cast<unsigned long long>(rt.ticks()),
                  rt.max_step_s() * us);
      std::printf("dies: %zu, never settled %d (by die of the run: %s), SSE max %.3f um\n", dies.size(), never,
                  never_list.c_str(), sse.empty() ? 0.0 : *std::max_element(sse.begin(), sse.end()) * us);
      std::printf("telemetry: %llu samples through the lock-free queue, %llu dropped (queue full, counted), %llu gaps; "
                  "memory (VmRSS) %ld kB at the start, %ld kB at most, %ld kB at the end\n",
                  static_cast<unsigned long long>(received), static_cast<unsigned long long>(looped.telemetry.dropped()),
                  static_cast<unsigned long long>(gaps), rss_start_kb, rss_max_kb, rss_end_kb);
      std::printf("camera: %llu frames captured, %llu reached the controller (%llu after their release tick), "
                  "%llu lost (queues full, counted), %llu not located, %llu still on their way at a run's end; "
                  "longest render + locate on the vision thread %.0f us\n",
                  static_cast<unsigned long long>(captured), static_cast<unsigned long long>(delivered),
                  static_cast<unsigned long long>(late), static_cast<unsigned long long>(lost),
                  static_cast<unsigned long long>(not_located), static_cast<unsigned long long>(in_flight),
                  vision_max_s * us);
      if (looped.runs_not_ready.load() > 0) std::printf("STOPPED: the next run was not built in time\n");
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "poi_rt_loop: %s\n", e.what());
    return 2;
  }
}
