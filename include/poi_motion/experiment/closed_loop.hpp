// The single-process closed loop of the first seed: the controller
// (control/poi_controller.hpp) on the simulated machine.
//
// run_closed_loop simulates the machine of the first seed, either synthetic
// (the exact ZOH plant with a force noise; a camera that measures the die
// under it with N(0, sigma_vision^2)) or full (the ODE table; frames rendered
// with a ROI placed on the predicted die position and measured by the die
// localiser).  Both: an encoder (5 nm), frames every h_vision released
// tau_vision later (plus jitter), frame drops, slips, drift, vibration; the
// synthetic camera also reports outliers (a neighbouring die).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "poi_motion/control/poi_controller.hpp"
#include "poi_motion/experiment/metrics.hpp"
#include "poi_motion/experiment/scenario.hpp"

namespace poi_motion {

//! One sample of the recorded time series.
struct TickRecord {
  double t_s, z_true_m, z_hat_m, z_encoder_die_m, vision_m, vision_capture_s, r_m, u_n, ff_n,
      offset_hat_m, offset_sigma_m, acc_poi_m_per_s2;
  double innovation_m, innovation_sigma_m, nis;  //!< of a frame processed in this tick; NaN otherwise
  int die, mode;
};

//! Where the wall-clock time of a run went [s].
struct RunTiming {
  double total_s = 0.0, simulated_s = 0.0;
  double plant_s = 0.0, render_s = 0.0, localize_s = 0.0, controller_s = 0.0;
  double real_time_factor() const { return total_s > 0.0 ? simulated_s / total_s : 0.0; }
};

struct RunResult {
  std::vector<DieMetrics> dies;
  std::vector<TickRecord> series;            //!< empty unless asked for
  EstimatorDiagnostics diagnostics;
  std::vector<BasisFunctionIlc::Theta> theta;  //!< feedforward parameters used in each iteration
  std::array<std::uint64_t, 5> vision_status{};  //!< full machine: localiser results by DieStatus
  RunTiming timing;
  //! The supervisor at the end of the run, and what it saw.
  SupervisorState supervisor_state = SupervisorState::kOk;
  SupervisorReason supervisor_reason = SupervisorReason::kNone;
  double supervisor_value = 0.0, supervisor_limit = 0.0;
  std::uint64_t supervisor_transitions = 0;
  std::int64_t first_fault_tick = -1;     //!< tick of the first fault (-1: none)
  std::uint64_t learning_skipped = 0;     //!< iterations not learned from
  std::uint64_t updates_refused = 0;      //!< basis-ILC updates taken back (cost growth, bounds)
  std::vector<std::int64_t> slip_alarm_ticks;  //!< ticks in which the slip detector fired
};

struct RunOptions {
  std::uint64_t seed = 1;
  bool record_series = false;
};

//! Not real-time safe.  Runs the scenario once.
RunResult run_closed_loop(const Scenario& sc, const RunOptions& opt);

}  // namespace poi_motion
