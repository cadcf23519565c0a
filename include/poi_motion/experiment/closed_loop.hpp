// The controller of the point of interest and the single-process closed loop.
//
// PoiController wires the multi-rate Kalman filter, the PID (eq. 20-21) and
// the basis-function ILC feedforward (eq. 22-28).  Per die it plans a
// jerk-limited move of the die to the target and adjusts it to the estimated
// die position while it runs:
//   r(t) = target - (1 - s(t)) L(t),  s = p(t)/L0 in [0, 1],
//   L(t) = target - (x_start + d_nom + b_hat(t))
// so a camera correction of the offset b_hat moves the start of the
// reference with the die (no error step early in the move) and its end stays
// on the target.  e = z_hat - r (eq. 21), u = PID(e) + psi theta.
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

#include "poi_motion/control/basis_ilc.hpp"
#include "poi_motion/control/pid.hpp"
#include "poi_motion/control/trajectory.hpp"
#include "poi_motion/estimation/multirate_kf.hpp"
#include "poi_motion/estimation/rts_smoother.hpp"
#include "poi_motion/experiment/metrics.hpp"
#include "poi_motion/experiment/scenario.hpp"

namespace poi_motion {

class PoiController {
 public:
  //! Not real-time safe: validates, allocates every buffer once.
  explicit PoiController(const Scenario& sc);

  //! Not real-time safe (learns).  The camera moves to the die whose nominal
  //! table-frame offset is d_nom_m: the ILC learns from the iteration just
  //! finished, the estimator re-opens its bias, and the next tick() plans the move.
  void begin_die(double d_nom_m);

  //! Real-time safe.  A frame released by the vision pipeline (die coordinates
  //! already converted to table coordinates by the caller).  With
  //! ilc.error_source = smoothed it is also kept for the iteration's smoother.
  void push_vision(const VisionSample& s);

  //! Real-time safe.  One control tick: estimator, reference, PID, feedforward.
  //! Returns the force command [N] to hold over the next period.
  double tick(double z_encoder_m);

  const MultiRateKalmanFilter& estimator() const { return kf_; }
  const BasisFunctionIlc& ilc() const { return ilc_; }
  double z_hat_m() const { return z_hat_; }    //!< estimated die position [m]
  double r_m() const { return r_; }            //!< die reference [m]
  double error_m() const { return e_; }        //!< z_hat - r [m]
  double feedforward_n() const { return ff_; }
  double u_n() const { return u_; }
  int iteration_tick() const { return iter_k_; }

 private:
  Scenario sc_;
  MultiRateKalmanFilter kf_;
  Pid pid_;
  BasisFunctionIlc ilc_;
  JerkLimitedTrajectory traj_;
  double d_nom_ = 0.0, x_start_ = 0.0, L0_ = 0.0;
  bool plan_pending_ = true;
  int iter_k_ = 0;
  double u_ = 0.0, z_hat_ = 0.0, r_ = 0.0, e_ = 0.0, ff_ = 0.0;
  std::vector<BasisFunctionIlc::Psi> psi_;
  std::vector<double> err_;
  int recorded_ = 0;
  // ilc.error_source = smoothed: the iteration's record for the RTS smoother.
  TrialRecord record_;             //!< u, encoder, frames of the iteration (preallocated)
  std::vector<double> r_rec_;      //!< reference per tick
  std::int64_t ticks_ = 0;         //!< ticks since construction
  std::int64_t die_start_tick_ = 0;
  double v_start_ = 0.0;           //!< filter velocity at the iteration's first tick
  //! e = (smoothed die position) - r over the recorded ticks.
  std::vector<double> smoothed_error() const;
};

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
};

struct RunOptions {
  std::uint64_t seed = 1;
  bool record_series = false;
};

//! Not real-time safe.  Runs the scenario once.
RunResult run_closed_loop(const Scenario& sc, const RunOptions& opt);

}  // namespace poi_motion
