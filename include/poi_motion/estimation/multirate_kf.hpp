// Multi-rate delayed-measurement Kalman filter (seed 000, Algorithms 1-4).
//
// State x = [p, v, b]: table position p [m], velocity v [m/s] and the offset b
// [m] of the point of interest (the die under the camera) from its nominal
// place on the table.  Encoder: z_e = C_e x + v_e, C_e = [1 0 0], R_e = s_e^2
// (eq. 15).  Vision, converted by the caller to table coordinates (die
// position minus its nominal offset): z_v = C_v x + v_v, C_v = [1 0 1],
// R_v = s_v^2 (eq. 16).  Dynamics: the ZOH mass-damper of eq. 7 with
// Q = s_f^2 G G^T (eq. 17), extended by b_{k+1} = b_k + w_b.
//
// Optionally (camera_mode_*) the camera's bridge (c, c') is two more states,
// x = [p, v, b, c, c']: a lightly damped mode driven by the known drive force
// and, with camera_mode_floor_m, by the floor's white excitation; a frame then
// measures p + b + c.  Off, those states stay pinned at zero with zero
// covariance and the filter is the seed's three-state filter.
//
// Every tick k (Algorithms 1-3): predict x_k^- = F x_{k-1} + G u_{k-1}, then
// the encoder update, then the fusion of every vision sample that arrived.
// A vision sample carries its capture time; its capture tick s = round(t/h)
// fixes the delay k - s, which may differ from sample to sample.
//
// Delayed fusion (selectable):
//  - Larsen et al. 1998, as the seed writes it (with MISSION.md's
//    corrections):  at the capture tick keep x_s, P_s (the estimate at s
//    without the vision sample, i.e. after that tick's encoder update);
//    M_k = prod_{j=s+1..k} (I - K_j C_e) F;  K* = M_k P_s C_v^T S^-1 with
//    S = C_v P_s C_v^T + R_v;  x_k(+) = x_e + K* (z_v - C_v x_s);
//    P_k(+) = P_e - K* C_v P_s M_k^T.  (The seed's z* - C x_e reduces to
//    z_v - C_v x_s; with this reading a zero delay gives the exact update.)
//    One frame in flight at a time: tau_vision >= h_vision is refused.
//  - Exact re-propagation: restore the stored estimate at s, apply the
//    sample there and re-run the stored encoder samples and inputs up to k.
//    Equals a filter that had the sample at its capture instant; several
//    frames may be in flight and may arrive out of order.
//
// Bias handling (selectable):
//  - none: b is pinned at 0 (zero covariance): the two-state filter.
//  - threshold (Algorithm 4, persistent): b is pinned; when the corrected
//    encoder at s disagrees with the frame by more than E, the encoder offset
//    is reset to z_e,s - z_v,s and kept for all later ticks.  We keep it
//    because the seed's figures (the estimate follows the die for the rest
//    of the iteration) only make sense that way.
//  - threshold_literal: Algorithm 4 read literally: only the Mode-3 encoder
//    sample is corrected, so the next encoder updates undo it.
//  - augmented: b is a filter state; its covariance is re-opened when the
//    camera moves to the next die.  A die that slips is followed by change
//    detection (two-sided CUSUM on the normalised, clipped vision innovations,
//    gated ones included) that re-opens the bias covariance on an alarm: a
//    random walk on b would cost precision on every die that does not slip,
//    whereas the detector is silent there (false-alarm run length ~1e4 frames
//    at the defaults).  A random walk remains available.
//
// Gating: a frame whose NIS exceeds the chi-square(1) quantile at
// gate_probability is rejected and counted (e.g. the localiser reporting the
// neighbouring die).
//
// Real-time: init() allocates the history once; push_vision() and tick() are
// real-time safe (fixed-size arithmetic, no allocation, no locks, no logging).
#pragma once

#include <Eigen/Dense>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "poi_motion/model.hpp"

namespace poi_motion {

enum class DelayedFusion { kLarsen, kRepropagate };
enum class BiasHandling { kNone, kThreshold, kThresholdLiteral, kAugmented };

const char* to_string(DelayedFusion f);
const char* to_string(BiasHandling b);
//! Parse "larsen" / "repropagate"; throws ConfigError naming `field`.
DelayedFusion parse_delayed_fusion(const std::string& s, const std::string& field);
//! Parse "none" / "threshold" / "threshold_literal" / "augmented".
BiasHandling parse_bias_handling(const std::string& s, const std::string& field);

struct EstimatorParams {
  MassDamperParams plant;                        //!< model the filter uses
  double h_encoder_s = 125e-6;                   //!< base period [s] (eq. 10-11)
  double h_vision_s = 1e-3;                      //!< nominal camera period [s]
  double tau_vision_s = 0.875e-3;                //!< nominal processing delay [s]
  double sigma_encoder_m = 5e-9;                 //!< eq. 15 [m]
  double sigma_vision_m = 3.5e-6;                //!< eq. 16 [m]
  double sigma_force_n = 0.02;                   //!< eq. 17 force noise [N]
  double initial_position_sigma_m = 1e-6;        //!< eq. 14 [m]
  double initial_velocity_sigma_m_per_s = 1e-3;  //!< eq. 14 [m/s]
  double initial_bias_sigma_m = 25e-6;           //!< prior spread of a die offset [m]
  double die_change_sigma_m = 25e-6;             //!< re-open on the next die [m]
  DelayedFusion fusion = DelayedFusion::kRepropagate;
  BiasHandling bias = BiasHandling::kAugmented;
  double bias_random_walk_m_per_sqrt_s = 0.0;    //!< random walk on b [m/sqrt(s)], >= 0
  bool gating = true;                            //!< chi-square innovation gate on
  double gate_probability = 0.9999;              //!< gate quantile, in (0.5, 1)
  //! Encoder plausibility gate [m], 0 = off: a sample whose innovation exceeds
  //! max(encoder_gate_m, kEncoderGateSigmas sqrt(S), kEncoderGateSlipPeriods
  //! |v| h) is an outlier (a
  //! glitch of the read head or of the link, not motion the table can make in
  //! one period); it is run as missing and counted (encoder_gated).  With
  //! bias augmented or none only: the threshold modes move the encoder's
  //! frame by design.
  double encoder_gate_m = 20e-6;
  //! The exposure's velocity term [s]: a frame's mid-exposure (where the
  //! motion-blurred centroid is) lies this long after its stamp (a camera
  //! stamped at the trigger: exposure / 2).  The frame is applied at the tick
  //! nearest its mid-exposure t_m, with the row C_v = [1, t_m - s h, 1] (the
  //! table's motion over the rest of the interval), so a stamp between ticks
  //! costs nothing either.  0: the stamp is the mid-exposure (the seed's model).
  double vision_stamp_offset_s = 0.0;
  //! The camera's vibration against the table, modelled: its bridge is a
  //! mode (camera_mode_hz, camera_mode_damping) deflected camera_mode_m_per_n
  //! per newton of the drive's force (its reaction).  The mode is two states
  //! of the filter (c, c'), driven by the forces it knows (exactly
  //! discretised), and a frame measures p + b + c at its mid-exposure.  What
  //! excites the mode otherwise (the floor) stays in R_v unless
  //! camera_mode_floor_m says how much it is.  0 N/m: off (the seed's model).
  double camera_mode_hz = 120.0;       //!< (0, 1e4]
  double camera_mode_damping = 0.05;   //!< (0, 1)
  double camera_mode_m_per_n = 0.0;    //!< [m/N], >= 0; 0: no camera model
  //! The bridge's floor excitation as filter states: the mode's standard
  //! deviation at rest [m] (the floor and the building shaking it, white per
  //! period like camera_errors.vibration_floor_um).  > 0: the mode (c, c') is
  //! two states of the filter, x = [p, v, b, c, c'], driven by the known force
  //! and by this noise, started in its stationary covariance, and each frame
  //! measures p + b + c (row [1, dt, 1, 1, dt]); its innovations are then
  //! white where a floor kept in R_v colours them.  0: off.
  double camera_mode_floor_m = 0.0;    //!< [m], [0, 1e-3]
  //! A camera's field calibration residual, not known to the filter: what a
  //! frame reads off as the die's offset changes as the die crosses the
  //! field.  Modelled as a random walk of the offset in the distance the
  //! table travels: variance field_random_walk^2 |v| h per tick (v the
  //! estimated velocity).  At rest it adds nothing, so what the filter then
  //! averages is the offset plus the residual where the die stops.  0: off.
  double field_random_walk_m_per_sqrt_m = 0.0;  //!< [m/sqrt(m)], [0, 1]
  //! The trigger's jitter against the stamp, 1 sigma [s]: a frame's error
  //! grows by (v + c') times it (the table's and the modelled camera's
  //! velocity at the frame), so the frame's R_v is R_v + (jitter (v + c'))^2.
  double vision_jitter_s = 0.0;                 //!< [s], [0, 1e-2]
  //! The frames measure the die against a fiducial on the table beside it
  //! (camera_errors.fiducial): z_v = b + noise, the row [0, 0, 1]; the
  //! camera's motion, drift and the exposure's motion cancel in the frame, so
  //! no velocity term and no camera mode apply.  Needs bias augmented.
  bool vision_measures_offset = false;
  bool slip_detection = true;                    //!< CUSUM change detection on b
  double cusum_drift = 0.5;                      //!< CUSUM allowance kappa [innovation sigmas]
  double cusum_threshold = 9.0;                  //!< CUSUM alarm level h [innovation sigmas]
  double cusum_clip = 3.0;                       //!< clip of each normalised innovation
  double slip_reopen_sigma_m = 10e-6;            //!< re-open added on a slip alarm [m]
  double slip_max_m = 50e-6;                     //!< larger innovations are not a slip (another die) [m]
  double threshold_m = -1.0;                     //!< Algorithm 4's E [m]; < 0: (s_e + s_v)/2
  double history_s = 0.0;                        //!< delay history [s]; 0: 2 tau + 2 h_vision + 2 ms
  double vision_timeout_s = 0.0;                 //!< declare vision lost after [s]; 0: 3 h_vision + tau

  //! Throws ConfigError naming the field (prefixed by `prefix`), the value and
  //! the rule.  Larsen refuses tau_vision >= h_vision.
  void validate(const std::string& prefix = "estimator") const;
  //! History length in ticks (> longest delay accepted).
  int history_ticks() const;
  //! Algorithm 4's threshold E actually used [m].
  double threshold_used_m() const;
  std::string to_string() const;
};

//! One camera measurement of the point of interest, in table coordinates.
struct VisionSample {
  double capture_time_s = 0.0;  //!< middle of the exposure, on the estimator's clock [s]
  double position_m = 0.0;      //!< measured die position minus its nominal offset [m]
};

enum class VisionVerdict : std::uint8_t {
  kFused,        //!< applied
  kGated,        //!< rejected by the chi-square gate (outlier)
  kStaleDie,     //!< captured before the camera moved to the current die
  kTooOld,       //!< older than the history: never applied at the wrong time
  kFromFuture,   //!< capture time after the current tick
  kNonFinite,    //!< NaN or Inf in time or position
  kOutOfOrder,   //!< Larsen only: another frame was fused while this one was in flight
  kDuplicate,    //!< a frame with the same capture tick was already fused
  kQueueFull,    //!< more frames arrived in one tick than the queue holds
};
const char* to_string(VisionVerdict v);

//! What happened to the last vision sample processed.
struct VisionOutcome {
  VisionVerdict verdict = VisionVerdict::kFused;
  std::int64_t capture_tick = 0;   //!< s
  int delay_ticks = 0;             //!< k - s
  double innovation_m = 0.0;       //!< z_v - C_v x_s
  double innovation_var_m2 = 0.0;  //!< S
  double nis = 0.0;                //!< innovation^2 / S
  double gain = 0.0;               //!< weight of the frame on the POI estimate, C_v K (0: ignored, 1: trusted)
  bool threshold_correction = false;  //!< Algorithm 4 fired
  bool slip_alarm = false;            //!< change detector fired
};

struct EstimatorDiagnostics {
  std::uint64_t ticks = 0;
  std::uint64_t frames_received = 0;
  std::uint64_t frames_fused = 0;
  std::uint64_t frames_gated = 0;
  std::uint64_t frames_stale_die = 0;
  std::uint64_t frames_too_old = 0;
  std::uint64_t frames_from_future = 0;
  std::uint64_t frames_non_finite = 0;
  std::uint64_t frames_out_of_order = 0;
  std::uint64_t frames_duplicate = 0;
  std::uint64_t frames_queue_full = 0;
  std::uint64_t encoder_missing = 0;     //!< ticks without a finite encoder sample
  std::uint64_t encoder_gated = 0;       //!< finite samples refused by the plausibility gate
  std::uint64_t encoder_reanchors = 0;   //!< reanchor_encoder() calls taken
  std::uint64_t threshold_corrections = 0;
  std::uint64_t slip_alarms = 0;
  std::uint64_t die_changes = 0;
  double nis_sum = 0.0;                  //!< sum of NIS over fused frames
  double gain_sum = 0.0;                 //!< sum of C_v K over fused frames
  double last_nis = 0.0;
  std::int64_t last_fused_capture_tick = -1;
  bool vision_lost = true;               //!< no fused frame within vision_timeout_s
  int mode = 1;                          //!< seed's mode of the last tick: 1, 2 or 3
};

class MultiRateKalmanFilter {
 public:
  //! The seed's state [p, v, b] and its covariance (what state() gives).
  using Vec = Eigen::Vector3d;
  using Mat = Eigen::Matrix3d;
  //! The filter's own state [p, v, b, c, c']: the camera's bridge (c, c')
  //! is pinned at zero, with zero covariance, unless the mode is modelled.
  static constexpr int kStates = 5;
  using XVec = Eigen::Matrix<double, kStates, 1>;
  using XMat = Eigen::Matrix<double, kStates, kStates>;
  static constexpr int kQueueCapacity = 16;

  MultiRateKalmanFilter() = default;
  //! Not real-time safe: validates (throws ConfigError) and allocates the history.
  explicit MultiRateKalmanFilter(const EstimatorParams& params);
  //! Not real-time safe.  Resets to eq. 14/18 with the given initial mean.
  void init(const EstimatorParams& params, const Vec& x0 = Vec::Zero());

  //! Real-time safe.  Queues a sample released by the vision pipeline; it is
  //! processed by the next tick().
  void push_vision(const VisionSample& sample);

  //! Real-time safe.  The camera moves to the next die: from the next tick on,
  //! the bias covariance is re-opened by die_change_sigma_m and frames captured
  //! earlier are rejected as stale.
  void start_new_die();

  //! Real-time safe.  Forget the die's offset: from the next tick on it is
  //! acquired afresh (mean 0, initial_bias_sigma_m), and earlier frames are
  //! stale.  After the camera followed another die (an operator's reset).
  void reacquire_offset();

  //! Real-time safe.  Take the next finite encoder sample as the table's
  //! position (the plausibility gate passes it), and acquire the offset
  //! afresh (reacquire_offset): after the encoder's reading jumped for good
  //! (a re-referenced or slipped scale), while a supervisor fault holds the
  //! table.  Without it the gate would refuse every later sample.
  void reanchor_encoder();
  //! Consecutive encoder samples the gate refused up to the last tick.
  int encoder_gate_run() const { return gate_run_; }
  //! The last tick's encoder sample was refused by the gate.
  bool last_encoder_gated() const { return last_gated_; }
  //! Multiple of the innovation's sigma below which the encoder gate never fires.
  static constexpr double kEncoderGateSigmas = 10.0;
  //! Periods of motion at the estimated speed the encoder gate allows too.
  static constexpr double kEncoderGateSlipPeriods = 2.0;

  //! Real-time safe.  One base-rate step: predict with the input applied over
  //! the previous period (ignored on the first tick), encoder update
  //! (z_encoder_m NaN = missing sample), then every queued vision sample.
  void tick(double u_prev_n, double z_encoder_m);

  //! The modelled camera displacement now [m] (0 without camera_mode_m_per_n).
  double camera_displacement_m() const { return x_(3); }
  //! [p, v, b] and its covariance.
  const Vec& state() const { return x3_; }
  const Mat& covariance() const { return P3_; }
  //! The whole state [p, v, b, c, c'] and its covariance.
  const XVec& full_state() const { return x_; }
  const XMat& full_covariance() const { return P_; }
  //! The mode is in the state (camera_mode_m_per_n or camera_mode_floor_m > 0, frames not against a fiducial).
  bool camera_mode_modelled() const { return mode_on_; }
  std::int64_t current_tick() const { return k_; }
  double time_s() const { return static_cast<double>(k_) * p_.h_encoder_s; }
  //! Estimated point-of-interest position in table coordinates [m] (C_v x).
  double poi_position_m() const { return x_(0) + x_(2); }
  //! Estimated offset of the point of interest from its nominal place [m].
  double poi_offset_m() const;
  //! Standard deviation of the point-of-interest position estimate [m].
  double poi_sigma_m() const;
  //! Estimated table (encoder) position [m].
  double table_position_m() const { return poi_position_m() - poi_offset_m(); }
  //! Encoder offset currently applied by the threshold correction [m].
  double encoder_offset_m() const { return encoder_offset_m_; }
  const EstimatorDiagnostics& diagnostics() const { return diag_; }
  const VisionOutcome& last_vision_outcome() const { return last_outcome_; }
  const EstimatorParams& params() const { return p_; }
  //! The [p, v, b] blocks of the model.
  const Mat& F() const { return F3_; }
  const Vec& G() const { return G3_; }
  const Mat& Q() const { return Q3_; }

 private:
  struct Entry {
    std::int64_t tick = -1;
    double u_in = 0.0;          //!< input applied over (k-1, k] [N]
    double reopen_m2 = 0.0;     //!< added to P_bb in the prediction into k
    double z_raw = 0.0;         //!< encoder sample as received [m], NaN if missing
    double z_e = 0.0;           //!< encoder sample used (after threshold correction), NaN if missing
    XVec K_e = XVec::Zero();    //!< encoder gain at k
    XVec x_enc = XVec::Zero();  //!< estimate at k after the encoder update only
    XMat P_enc = XMat::Zero();
    double z_v = 0.0;           //!< vision sample captured at k and fused (NaN if none)
    double dt_v = 0.0;          //!< its mid-exposure minus k h [s] (the row's velocity term)
    double r_v = 0.0;           //!< its R_v [m^2] (with the jitter's term)
  };

  Entry& entry(std::int64_t k) { return history_[static_cast<std::size_t>(k % history_len_)]; }
  void predict(XVec& x, XMat& P, double u, double reopen_m2) const;
  //! The vision row for a frame taken dt_s after its tick: [1, dt_s, 1, m, m dt_s],
  //! m = 1 when the camera's mode is in the state; against a fiducial [0, 0, 1, 0, 0].
  XVec vision_row(double dt_s) const {
    XVec c = XVec::Zero();
    if (p_.vision_measures_offset) {
      c(2) = 1.0;
    } else {
      c << 1.0, dt_s, 1.0, 0.0, 0.0;
      if (mode_on_) c.tail<2>() << 1.0, dt_s;
    }
    return c;
  }
  //! Scalar update; returns the gain.  c is a row of C_e or C_v.
  XVec scalar_update(XVec& x, XMat& P, const XVec& c, double z, double R) const;
  //! state() and covariance(): the [p, v, b] blocks after a change.
  void publish() {
    x3_ = x_.head<3>();
    P3_ = P_.topLeftCorner<3, 3>();
  }
  void encoder_update(Entry& e);
  void process_vision(const VisionSample& s, bool threshold_fired);
  //! Returns C_v K*, the frame's weight on the POI estimate.
  double fuse_larsen(std::int64_t s, double z, double S, const XVec& PsCt);  // (PsCt: P_s c^T of the frame's row)
  //! M P_s c^T on the leading N states, M = prod_{j=s+1..k} (I - K_e,j C_e) F, applied to the vector.
  template <int N>
  XVec larsen_transport(std::int64_t s, const XVec& PsCt);
  void fuse_repropagate(std::int64_t s, double z, double dt_s, double R);
  //! Returns true on an alarm (and schedules the re-open).
  bool update_change_detector(double nu, double S);
  //! Algorithm 4 on a frame that arrived this tick; true if it fired.
  bool apply_threshold(const VisionSample& s);
  bool bias_modelled() const { return p_.bias == BiasHandling::kAugmented; }
  //! The threshold modes (Algorithm 4) move the encoder's frame and the
  //! velocity with it by design: the gate would take that for a glitch.
  bool encoder_gate_on() const {
    return p_.encoder_gate_m > 0.0 && (p_.bias == BiasHandling::kAugmented || p_.bias == BiasHandling::kNone);
  }

  EstimatorParams p_;
  XMat F_ = XMat::Identity();
  XVec G_ = XVec::Zero();
  XMat Q_ = XMat::Zero();
  Mat F3_ = Mat::Identity();
  Vec G3_ = Vec::Zero();
  Mat Q3_ = Mat::Zero();
  XVec c_e_ = (XVec() << 1.0, 0.0, 0.0, 0.0, 0.0).finished();
  XVec c_v_ = (XVec() << 1.0, 0.0, 1.0, 0.0, 0.0).finished();  //!< the point of interest: p + b
  bool mode_on_ = false;  //!< the camera's mode (c, c') is in the state
  double R_e_ = 0.0, R_v_ = 0.0;
  double gate_nis_ = 0.0;
  double threshold_m_ = 0.0;
  int vision_timeout_ticks_ = 0;
  std::int64_t hv_ticks_ = 1;   //!< h_v of eq. 10
  std::int64_t tau_ticks_ = 0;  //!< tau_v of eq. 11

  XVec x_ = XVec::Zero();
  XMat P_ = XMat::Identity();
  Vec x3_ = Vec::Zero();
  Mat P3_ = Mat::Identity();
  std::int64_t k_ = -1;
  std::int64_t die_epoch_tick_ = 0;
  std::int64_t last_fusion_arrival_tick_ = -1;  //!< Larsen: tick of the last vision fusion
  double pending_reopen_m2_ = 0.0;
  bool pending_new_die_ = false;
  bool pending_reacquire_ = false;
  bool pending_reanchor_ = false;
  bool have_encoder_ = false;  //!< an encoder sample was taken since init (the gate has a prediction)
  bool last_gated_ = false;
  int gate_run_ = 0;
  double encoder_offset_m_ = 0.0;     //!< threshold (persistent) offset o
  double literal_correction_m_ = 0.0; //!< threshold_literal: b_k for this tick only
  double cusum_pos_ = 0.0, cusum_neg_ = 0.0;
  double cusum_pos_sum_ = 0.0, cusum_neg_sum_ = 0.0;  //!< raw innovations over the current run
  int cusum_pos_n_ = 0, cusum_neg_n_ = 0;
  void reset_change_detector();

  std::vector<Entry> history_;
  std::int64_t history_len_ = 1;
  std::array<VisionSample, kQueueCapacity> queue_{};
  int queue_size_ = 0;

  EstimatorDiagnostics diag_;
  VisionOutcome last_outcome_;
};

//! Algorithm 4: b = z_e,s - z_v,s if |z_e,s - z_v,s| > E, else 0.
inline double bias_correction(double z_e_s, double z_v_s, double E) {
  const double d = z_e_s - z_v_s;
  return (d > E || d < -E) ? d : 0.0;
}

}  // namespace poi_motion
