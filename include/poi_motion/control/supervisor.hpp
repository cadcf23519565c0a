// The supervisor beside the controller: the state machine an industrial drive
// has (ok -> degraded -> fault -> stopped, back to ok only by a reset), run
// every control tick on what the controller knows.
//
//   ok        every check passes; the command goes out as computed (clamped
//             to the force limit).
//   degraded  the loop runs, but something needs attention: the camera is
//             stale (encoder-only), the estimator's NIS or offset sigma is
//             high, the following error is above its warning level, or the
//             command was clipped at the force limit.  Clears by itself.
//   fault     a limit is broken (travel, velocity, following error on the
//             estimate or the encoder, encoder lost or a sequence jump,
//             estimator diverged, command non-finite): latched with its
//             reason, and the safe stop runs.
//   stopped   the safe stop is complete (velocity below stop_velocity, or
//             the force ramp at zero).  reset() returns to ok when no fault
//             condition holds any more.
//
// The safe stop (SafeStopMode):
//   hold   hold the table where it last was inside the travel window, on the
//          encoder alone (the machine's PID gains, reference frozen, force
//          within the limit; a missing or out-of-window sample keeps the
//          previous force).  The default, for every fault with an encoder
//          left to hold on (a sequence jump and the travel limit included):
//          a die bonder's table is an air-bearing stage that coasts on zero
//          force (4 mm from 40 mm/s with this plant), so holding is what
//          stops it.
//   ramp   ramp the force linearly to zero over ramp_time_s.  Used when the
//          encoder is lost (no finite sample for max_encoder_gap_ticks), or
//          when configured: there is nothing to hold on.
//
// Real-time safe: step() does no allocation, lock or I/O; events are
// recorded in a fixed ring.
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "poi_motion/control/pid.hpp"

namespace poi_motion {

enum class SupervisorState : std::uint8_t { kOk, kDegraded, kFault, kStopped };

//! Why the state is what it is.  Faults first, then degradations.
enum class SupervisorReason : std::uint8_t {
  kNone,
  // Faults (latched).
  kTravelLimit,            //!< encoder outside [travel_min_m, travel_max_m]
  kVelocityLimit,          //!< |estimated velocity| > velocity_max_m_per_s
  kFollowingError,         //!< |z_hat - r| > following_error_max_m
  kEncoderFollowingError,  //!< |encoder view of the die - r| > encoder_following_error_max_m
  kEncoderLost,            //!< no finite encoder sample for more than max_encoder_gap_ticks ticks
  kEncoderJump,            //!< a sequence gap > max_encoder_gap_ticks (or backwards)
  kEstimatorDiverged,      //!< non-finite estimate, or the NIS window mean > nis_fault
  kCommandInvalid,         //!< the computed command is non-finite
  kOffsetImplausible,      //!< |estimated die offset| > offset_max_m: the camera is on another die
  kEncoderImplausible,     //!< the estimator's gate refused the encoder for more than max_encoder_gap_ticks
                           //!< ticks: it disagrees with the model (a stalled or blocked axis, a drive
                           //!< without power, a scale that jumped)
  // Degradations (clear by themselves).
  kCameraStale,            //!< no frame fused for camera_timeout_s
  kNisHigh,                //!< NIS window mean > nis_degraded
  kSigmaHigh,              //!< offset sigma > sigma_max_m
  kFollowingErrorWarning,  //!< |z_hat - r| > following_error_warn_m
  kForceLimited,           //!< the command was clipped at force_max_n
  kReasonCount
};

enum class SafeStopMode : std::uint8_t { kHold, kRamp };

const char* to_string(SupervisorState s);
const char* to_string(SupervisorReason r);
const char* to_string(SafeStopMode m);
//! True for the latched (fault) reasons.
bool is_fault(SupervisorReason r);

//! Limits, in SI units (the scenario's `supervisor:` section names the units).
struct SupervisorParams {
  bool enabled = true;
  double travel_min_m = -0.2;                    //!< encoder window [m]
  double travel_max_m = 0.2;
  double force_max_n = 200.0;                    //!< |command| limit [N], > 0
  double velocity_max_m_per_s = 0.5;             //!< |estimated velocity| [m/s], > 0
  double following_error_warn_m = 20e-6;         //!< |z_hat - r| for degraded [m], > 0
  double following_error_max_m = 500e-6;         //!< |z_hat - r| for a fault [m], >= warn
  double encoder_following_error_max_m = 1e-3;   //!< |encoder + d_nom + b_hat - r| for a fault [m], > 0
  int max_encoder_gap_ticks = 8;                 //!< a sequence gap or a run of missing samples beyond this is a fault, >= 1
  int nis_window = 20;                           //!< frames in the NIS mean, >= 1
  double nis_degraded = 4.0;                     //!< NIS window mean for degraded (chi2(1) mean is 1), > 0
  double nis_fault = 50.0;                       //!< NIS window mean for a fault, >= nis_degraded
  double sigma_max_m = 20e-6;                    //!< offset sigma for degraded [m], > 0
  //! An estimated die offset beyond this is a fault: no die sits that far
  //! from its place; the camera follows another die (a neighbour) [m], > 0.
  double offset_max_m = 100e-6;
  double camera_timeout_s = 0.05;                //!< no fused frame for this long: degraded [s], > 0
  SafeStopMode safe_stop = SafeStopMode::kHold;  //!< when the encoder is trusted (see above)
  double ramp_time_s = 0.01;                     //!< ramp to zero force [s], > 0
  double stop_velocity_m_per_s = 1e-4;           //!< |v| below which the hold is complete [m/s], > 0
  //! The controller learns from an iteration only when at most this share of
  //! its processed frames was gated (and the supervisor saw no fault), in [0, 1].
  double learn_max_gated_fraction = 0.25;
  //! A basis-ILC update is refused (theta kept) when the iteration it produced
  //! has a mean squared error more than this multiple of the best iteration's
  //! so far and an RMS error above following_error_warn_m (dies differ; only
  //! an error that matters counts), or when it would command more than force_max_n on the last
  //! iteration's reference, or is not finite.  >= 1.
  double learn_max_cost_growth = 4.0;

  //! Throws ConfigError "<prefix>.<field> = <value>: <rule>".
  void validate(const std::string& prefix = "supervisor") const;
};

//! What the controller knows at one tick (SI units).
struct SupervisorInput {
  std::uint64_t tick = 0;             //!< encoder sequence number of this tick
  bool first = false;                 //!< the first tick (no gap check)
  double encoder_m = 0.0;             //!< encoder reading (table); NaN: the sample is missing
  bool encoder_gated = false;         //!< NaN because the estimator's plausibility gate refused the sample
  double die_nominal_m = 0.0;         //!< d_nom of the die being placed
  double offset_m = 0.0;              //!< estimated die offset b_hat
  double offset_sigma_m = 0.0;        //!< its standard deviation
  double z_hat_m = 0.0;               //!< estimated die position
  double velocity_m_per_s = 0.0;      //!< estimated velocity
  double r_m = 0.0;                   //!< die reference
  double nis = -1.0;                  //!< NIS of a frame processed this tick, < 0: none
  bool frame_fused = false;           //!< a frame was fused this tick
  bool camera_expected = true;        //!< frames are expected (false: an encoder-only setup)
  double u_n = 0.0;                   //!< the command the controller computed
};

struct SupervisorEventRecord {
  std::uint64_t tick = 0;
  SupervisorState from = SupervisorState::kOk, to = SupervisorState::kOk;
  SupervisorReason reason = SupervisorReason::kNone;
  double value = 0.0;   //!< the offending value (SI)
  double limit = 0.0;   //!< the limit it broke (SI)
};

class Supervisor {
 public:
  //! Throws ConfigError.  hold_gains: the PID gains of the hold (the machine's).
  Supervisor(const SupervisorParams& p, const PidGains& hold_gains, double h_s);

  //! Real-time safe.  Checks the tick and returns the command to send: the
  //! computed one (clamped) in ok / degraded, the safe stop's in fault / stopped.
  double step(const SupervisorInput& in);

  //! Real-time safe.  A fault found outside step() (the ROS boundary saw an
  //! encoder sequence jump it did not feed in): latched as in step(), the
  //! hold at the last encoder sample.  Ignored unless `r` is a fault reason
  //! and the supervisor is running (ok or degraded).
  void external_fault(SupervisorReason r, double value, double limit);

  //! Not real-time safe (none of it allocates, but it is an operator's
  //! action).  Leaves fault / stopped for ok when the last step saw no fault
  //! condition; returns false (and stays) otherwise.
  bool reset();

  SupervisorState state() const { return state_; }
  //! The latched fault (in fault / stopped) or the first degradation (degraded).
  SupervisorReason reason() const { return reason_; }
  double reason_value() const { return value_; }
  double reason_limit() const { return limit_; }
  //! Faults or degradations seen since the last clear_iteration_events().
  bool iteration_clean() const { return iteration_clean_; }
  void clear_iteration_events() { iteration_clean_ = true; }
  //! Ticks with each reason so far (faults count once, when latched).
  std::uint64_t count(SupervisorReason r) const { return counts_[static_cast<std::size_t>(r)]; }
  std::uint64_t transitions() const { return transitions_; }
  //! The last kEvents transitions, oldest first: event(0) .. event(events() - 1).
  static constexpr std::size_t kEvents = 32;
  std::size_t events() const { return events_ < kEvents ? events_ : kEvents; }
  const SupervisorEventRecord& event(std::size_t i) const;
  //! Whether the last step saw a fault condition (reset() needs it false).
  bool fault_condition() const { return fault_now_; }
  const SupervisorParams& params() const { return p_; }

 private:
  void transition(SupervisorState to, SupervisorReason why, double value, double limit);
  //! Latches fault f and begins the safe stop, held at last_good_encoder_m_.
  void latch(SupervisorReason f, double value, double limit);
  double safe_stop(const SupervisorInput& in);

  SupervisorParams p_;
  double h_s_;
  Pid hold_;
  SupervisorState state_ = SupervisorState::kOk;
  SupervisorReason reason_ = SupervisorReason::kNone;
  double value_ = 0.0, limit_ = 0.0;
  bool ramp_ = false;            //!< the safe stop ramps (else holds)
  double hold_at_m_ = 0.0;       //!< encoder position held
  double ramp_from_n_ = 0.0;     //!< force at the fault
  std::uint64_t stop_ticks_ = 0; //!< ticks since the fault
  double prev_encoder_m_ = 0.0;  //!< the hold's last encoder sample
  double last_good_encoder_m_ = 0.0;  //!< the last sample inside the travel window (running)
  bool have_good_encoder_ = false;
  std::uint64_t still_ticks_ = 0;  //!< consecutive hold ticks below stop_velocity
  std::uint64_t missing_run_ = 0;  //!< consecutive ticks without a finite encoder sample
  std::uint64_t gated_run_ = 0;    //!< of those, refused by the estimator's gate (the latest ones)
  double last_u_ = 0.0;
  std::uint64_t last_tick_ = 0;
  bool have_tick_ = false;
  double last_frame_s_ = 0.0;    //!< ticks * h of the last fused frame
  std::uint64_t ticks_ = 0;
  std::array<double, 256> nis_{};  //!< ring of the last nis_window NIS values
  std::size_t nis_n_ = 0, nis_head_ = 0;
  double nis_sum_ = 0.0;
  bool fault_now_ = false;
  bool iteration_clean_ = true;
  std::array<std::uint64_t, static_cast<std::size_t>(SupervisorReason::kReasonCount)> counts_{};
  std::uint64_t transitions_ = 0;
  std::array<SupervisorEventRecord, kEvents> ring_{};
  std::size_t events_ = 0;
};

}  // namespace poi_motion
