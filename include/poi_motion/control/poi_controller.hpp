// The controller of the point of interest: the multi-rate Kalman filter, the
// PID (eq. 20-21 of the first seed) and the basis-function ILC feedforward
// (eq. 22-28), with a parameter struct of its own (no scenario, no
// simulator).  Per die it plans a jerk-limited move of the die to the target
// and adjusts it to the estimated die position while it runs:
//   r(t) = target - (1 - s(t)) L(t),  s = p(t)/L0 in [0, 1],
//   L(t) = target - (x_start + d_nom + b_hat(t))
// so a camera correction of the offset b_hat moves the start of the
// reference with the die (no error step early in the move) and its end stays
// on the target.  e = z_hat - r (eq. 21), u = PID(e) + psi theta.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "poi_motion/control/basis_ilc.hpp"
#include "poi_motion/control/pid.hpp"
#include "poi_motion/control/supervisor.hpp"
#include "poi_motion/control/trajectory.hpp"
#include "poi_motion/estimation/multirate_kf.hpp"
#include "poi_motion/estimation/rts_smoother.hpp"
#include "poi_motion/model.hpp"

namespace poi_motion {

//! Everything the controller needs, in SI units.
struct PoiControllerParams {
  double h_s = 125e-6;          //!< control (encoder) period [s], > 0
  double iteration_s = 0.05;    //!< one die's iteration [s], a whole number of periods
  double target_m = 220e-6;     //!< where the die under the camera must end [m]
  MassDamperParams plant;       //!< model of the axis: the ILC's lifted model and initial feedforward
  EstimatorParams estimator;    //!< the multi-rate Kalman filter (its h_encoder_s must equal h_s)
  PidGains pid;                 //!< feedback on e = z_hat - r, with the output limits of u
  JerkLimits trajectory;        //!< limits of the planned move
  BasisIlcParams ilc;           //!< the feedforward learned between dies
  SupervisorParams supervisor;  //!< limits, watchdogs and the safe stop (control/supervisor.hpp)

  //! Ticks in one iteration (iteration_s / h_s, rounded).
  int ticks_per_iteration() const;
  //! Throws ConfigError "<prefix>.<field> = <value>: <rule>".
  void validate(const std::string& prefix = "controller") const;
};

class PoiController {
 public:
  //! Not real-time safe: validates, allocates every buffer once.
  explicit PoiController(const PoiControllerParams& params);

  //! Not real-time safe.  The controller owns the job: the dies to place, in
  //! order, each given by its nominal table-frame offset d_nom [m] (die i of
  //! the first seed: -(i-1) pitch).  The next tick() begins the first die and
  //! every iteration_s later the controller moves on to the next one by
  //! itself (learning between them); after the last die it holds that die on
  //! the target and job_done() turns true.  A new job replaces the current one
  //! from the next tick.  Throws ConfigError for an empty list or a
  //! non-finite entry.  Real-time safe for a valid job of at most
  //! reserve_job()'s dies (it allocates nothing then).
  void start_job(const std::vector<double>& die_nominal_m);
  //! What start_job checks (throws ConfigError), without a controller.
  static void validate_job(const std::vector<double>& die_nominal_m);
  //! Not real-time safe: room for jobs of up to `max_dies` dies.
  void reserve_job(std::size_t max_dies) { job_.reserve(max_dies); }

  //! Real-time safe.  Ends the job early: no further die begins; the die
  //! being placed stays under control on its target.  job_done() turns true.
  void stop_job();

  //! Not real-time safe (learns).  Begins a die by hand (no job): the ILC
  //! learns from the iteration just finished, the estimator re-opens its
  //! bias, and the next tick() plans the move.
  void begin_die(double d_nom_m);

  //! Real-time safe.  A die position measured by the vision pipeline in the
  //! world (table-frame) x [m] with its capture time [s]: fused at the next
  //! tick, after that tick's die change if any, relative to the die the
  //! controller was placing at the capture time.  At most kInbox per tick
  //! (more are counted in inbox_dropped()).
  void push_measurement(double capture_time_s, double die_position_m);

  //! Real-time safe.  The same for a sample already relative to the die's
  //! nominal place (VisionSample.position_m = measured - d_nom).  With
  //! ilc.error_source = smoothed the frame is also kept for the smoother.
  void push_vision(const VisionSample& s);

  //! Real-time safe.  One control tick: the job's die change when due, the
  //! frames that arrived, estimator, reference, PID, feedforward.  Returns
  //! the force command [N] to hold over the next period.
  double tick(double z_encoder_m);
  //! The same with the encoder sample's sequence number (the supervisor
  //! faults on a jump; tick(z) numbers the samples itself).
  double tick(double z_encoder_m, std::uint64_t sequence);

  //! Not real-time safe (an operator's action).  Leaves a supervisor fault
  //! for ok when its cause is gone: the die being placed is planned again
  //! from where the table is.  False (and nothing changes) otherwise.
  bool reset_fault();
  const Supervisor& supervisor() const { return sup_; }
  //! Real-time safe.  A fault the caller found (Supervisor::external_fault).
  void report_fault(SupervisorReason r, double value, double limit) { sup_.external_fault(r, value, limit); }
  //! Iterations not learned from: a supervisor fault, an inconsistent
  //! estimator or too many gated frames in them.
  std::uint64_t learning_skipped() const { return learning_skipped_; }
  //! Basis-ILC updates refused after they were computed (cost growth, force
  //! bound, not finite): theta was put back.
  std::uint64_t updates_refused() const { return updates_refused_; }

  //! Where the camera should centre its ROI for a frame at the next tick: the
  //! estimated position of the die the controller will be placing then [m]
  //! (C_v x + d_nom, world x).
  double roi_request_m() const;
  //! 0-based index in the job of the die being placed (-1 before the job).
  int current_die() const { return static_cast<int>(job_next_) - 1; }
  //! Nominal offset d_nom of the die being placed [m].
  double die_nominal_m() const { return d_nom_; }
  //! Dies in the current job (0 without one).
  std::size_t job_size() const { return job_.size(); }
  //! The job's last die has had its whole iteration.
  bool job_done() const { return job_done_; }
  //! Frames refused because more than kInbox arrived within one tick.
  std::uint64_t inbox_dropped() const { return inbox_dropped_; }
  static constexpr int kInbox = 16;

  const PoiControllerParams& params() const { return p_; }
  const MultiRateKalmanFilter& estimator() const { return kf_; }
  const BasisFunctionIlc& ilc() const { return ilc_; }
  double z_hat_m() const { return z_hat_; }    //!< estimated die position [m]
  double r_m() const { return r_; }            //!< die reference [m]
  double error_m() const { return e_; }        //!< z_hat - r [m]
  double feedforward_n() const { return ff_; }
  double u_n() const { return u_; }
  int iteration_tick() const { return iter_k_; }

 private:
  PoiControllerParams p_;
  MultiRateKalmanFilter kf_;
  Pid pid_;
  BasisFunctionIlc ilc_;
  Supervisor sup_;
  JerkLimitedTrajectory traj_;
  std::uint64_t learning_skipped_ = 0, updates_refused_ = 0;
  double best_cost_m2_ = -1.0;                  //!< lowest mean squared error of a learned-from iteration
  BasisFunctionIlc::Theta best_theta_ = BasisFunctionIlc::Theta::Zero();  //!< the theta that ran it
  std::uint64_t fused_at_die_start_ = 0, gated_at_die_start_ = 0;
  bool have_sequence_ = false;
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
  // The job and the frames waiting for the next tick.
  struct Inbox {
    double capture_time_s;
    double position_m;
    bool world;  //!< position is the die's measured world x (else relative to d_nom)
  };
  std::vector<double> job_;
  std::size_t job_next_ = 0;        //!< next die of the job to begin
  bool job_active_ = false, job_begin_pending_ = false, job_done_ = false, job_stopped_ = false;
  std::int64_t job_start_tick_ = 0; //!< tick at which the job's first die began
  std::array<Inbox, kInbox> inbox_{};
  int inbox_size_ = 0;
  std::uint64_t inbox_dropped_ = 0;
  //! d_nom of the die placed at tick k (the job's schedule; the current die without a job).
  double die_nominal_at(std::int64_t k) const;
  //! Moves the inbox into the estimator (after this tick's die change).
  void flush_inbox();
  void record_vision(const VisionSample& s);
  //! e = (smoothed die position) - r over the recorded ticks.
  std::vector<double> smoothed_error() const;
};

}  // namespace poi_motion
