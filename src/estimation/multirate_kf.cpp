#include "poi_motion/estimation/multirate_kf.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "poi_motion/statistics.hpp"
#include "poi_motion/validation.hpp"

namespace poi_motion {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The kernels work on the leading N states: without the camera's mode its
// two states stay exactly zero (no input, no noise, no row), so the 3-state
// arithmetic is the same filter at half the cost of the 5-state one.
template <int N, typename XV, typename XM>
void predict_leading(const XM& F, const XV& G, const XM& Q, XV& x, XM& P, double u) {
  const Eigen::Matrix<double, N, N> Fn = F.template topLeftCorner<N, N>();
  const Eigen::Matrix<double, N, 1> xn = Fn * x.template head<N>() + G.template head<N>() * u;
  x.template head<N>() = xn;
  const Eigen::Matrix<double, N, N> Pn =
      Fn * P.template topLeftCorner<N, N>() * Fn.transpose() + Q.template topLeftCorner<N, N>();
  P.template topLeftCorner<N, N>() = 0.5 * (Pn + Pn.transpose());
}

template <int N, typename XV, typename XM>
XV scalar_update_leading(XV& x, XM& P, const XV& c, double z, double R) {
  const auto cn = c.template head<N>();
  const Eigen::Matrix<double, N, 1> PCt = P.template topLeftCorner<N, N>() * cn;
  const double S = cn.dot(PCt) + R;
  XV K = XV::Zero();
  K.template head<N>() = PCt / S;
  x.template head<N>() += K.template head<N>() * (z - cn.dot(x.template head<N>()));
  P.template topLeftCorner<N, N>() -= PCt * PCt.transpose() / S;
  return K;
}
}  // namespace

const char* to_string(DelayedFusion f) {
  switch (f) {
    case DelayedFusion::kLarsen: return "larsen";
    case DelayedFusion::kRepropagate: return "repropagate";
  }
  return "?";
}

const char* to_string(BiasHandling b) {
  switch (b) {
    case BiasHandling::kNone: return "none";
    case BiasHandling::kThreshold: return "threshold";
    case BiasHandling::kThresholdLiteral: return "threshold_literal";
    case BiasHandling::kAugmented: return "augmented";
  }
  return "?";
}

const char* to_string(VisionVerdict v) {
  switch (v) {
    case VisionVerdict::kFused: return "fused";
    case VisionVerdict::kGated: return "gated";
    case VisionVerdict::kStaleDie: return "stale_die";
    case VisionVerdict::kTooOld: return "too_old";
    case VisionVerdict::kFromFuture: return "from_future";
    case VisionVerdict::kNonFinite: return "non_finite";
    case VisionVerdict::kOutOfOrder: return "out_of_order";
    case VisionVerdict::kDuplicate: return "duplicate";
    case VisionVerdict::kQueueFull: return "queue_full";
  }
  return "?";
}

DelayedFusion parse_delayed_fusion(const std::string& s, const std::string& field) {
  if (s == "larsen") return DelayedFusion::kLarsen;
  if (s == "repropagate") return DelayedFusion::kRepropagate;
  throw ConfigError(field + " = '" + s + "': must be one of 'larsen', 'repropagate'");
}

BiasHandling parse_bias_handling(const std::string& s, const std::string& field) {
  if (s == "none") return BiasHandling::kNone;
  if (s == "threshold") return BiasHandling::kThreshold;
  if (s == "threshold_literal") return BiasHandling::kThresholdLiteral;
  if (s == "augmented") return BiasHandling::kAugmented;
  throw ConfigError(field + " = '" + s +
                    "': must be one of 'none', 'threshold', 'threshold_literal', 'augmented'");
}

// ---------------------------------------------------------------------------
void EstimatorParams::validate(const std::string& prefix) const {
  const std::string p = prefix + ".";
  plant.validate(p + "plant");
  require_positive(p + "h_encoder_s", h_encoder_s);
  require_positive(p + "h_vision_s", h_vision_s);
  require(h_vision_s >= h_encoder_s, p + "h_vision_s", h_vision_s,
          "must be >= h_encoder_s = " + format_value(h_encoder_s));
  require_non_negative(p + "tau_vision_s", tau_vision_s);
  require_positive(p + "sigma_encoder_m", sigma_encoder_m);
  require_positive(p + "sigma_vision_m", sigma_vision_m);
  require_non_negative(p + "sigma_force_n", sigma_force_n);
  require_positive(p + "initial_position_sigma_m", initial_position_sigma_m);
  require_positive(p + "initial_velocity_sigma_m_per_s", initial_velocity_sigma_m_per_s);
  require_non_negative(p + "initial_bias_sigma_m", initial_bias_sigma_m);
  require_non_negative(p + "die_change_sigma_m", die_change_sigma_m);
  require_non_negative(p + "bias_random_walk_m_per_sqrt_s", bias_random_walk_m_per_sqrt_s);
  require(std::isfinite(gate_probability) && gate_probability > 0.5 && gate_probability < 1.0,
          p + "gate_probability", gate_probability, "must lie in (0.5, 1)");
  require_in_range(p + "encoder_gate_m", encoder_gate_m, 0.0, 1.0);
  require_positive(p + "cusum_drift", cusum_drift);
  require_positive(p + "cusum_threshold", cusum_threshold);
  require_positive(p + "cusum_clip", cusum_clip);
  require_non_negative(p + "slip_reopen_sigma_m", slip_reopen_sigma_m);
  require_positive(p + "slip_max_m", slip_max_m);
  require(std::isfinite(threshold_m), p + "threshold_m", threshold_m,
          "must be finite (< 0 selects Algorithm 4's (sigma_encoder + sigma_vision)/2)");
  require_non_negative(p + "history_s", history_s);
  require_non_negative(p + "vision_timeout_s", vision_timeout_s);
  require_in_range(p + "vision_stamp_offset_s", vision_stamp_offset_s, -1.0, 1.0);
  require(std::isfinite(camera_mode_hz) && camera_mode_hz > 0.0 && camera_mode_hz <= 1e4, p + "camera_mode_hz",
          camera_mode_hz, "must lie in (0, 1e4] Hz");
  require(std::isfinite(camera_mode_damping) && camera_mode_damping > 0.0 && camera_mode_damping < 1.0,
          p + "camera_mode_damping", camera_mode_damping, "must lie in (0, 1)");
  require_in_range(p + "camera_mode_m_per_n", camera_mode_m_per_n, 0.0, 1e-3);
  require_in_range(p + "camera_mode_floor_m", camera_mode_floor_m, 0.0, 1e-3);
  require_in_range(p + "field_random_walk_m_per_sqrt_m", field_random_walk_m_per_sqrt_m, 0.0, 1.0);
  require_in_range(p + "vision_jitter_s", vision_jitter_s, 0.0, 1e-2);
  require(!vision_measures_offset || bias == BiasHandling::kAugmented, p + "vision_measures_offset", 1.0,
          "needs bias 'augmented' (frames against a fiducial measure the die's offset, a state of the filter)");
  if (history_s > 0.0) {
    require(history_s >= tau_vision_s + h_encoder_s, p + "history_s", history_s,
            "must be >= tau_vision_s + h_encoder_s = " + format_value(tau_vision_s + h_encoder_s) +
                " so that a frame of nominal delay fits in the history");
  }
  require(history_ticks() <= 1000000, p + "history_s", history_s,
          "gives more than 1e6 ticks of history");
  if (fusion == DelayedFusion::kLarsen) {
    require(tau_vision_s < h_vision_s, p + "tau_vision_s", tau_vision_s,
            "must be < h_vision_s = " + format_value(h_vision_s) +
                " with fusion 'larsen' (it supports one frame in flight); use fusion 'repropagate'");
  }
}

int EstimatorParams::history_ticks() const {
  const double hs = history_s > 0.0 ? history_s : 2.0 * tau_vision_s + 2.0 * h_vision_s + 2e-3;
  return static_cast<int>(std::ceil(hs / h_encoder_s - 1e-9)) + 1;
}

double EstimatorParams::threshold_used_m() const {
  return threshold_m >= 0.0 ? threshold_m : 0.5 * (sigma_encoder_m + sigma_vision_m);
}

std::string EstimatorParams::to_string() const {
  char buf[1024];
  std::snprintf(buf, sizeof(buf),
                "fusion=%s bias=%s h_encoder_s=%.17g h_vision_s=%.17g tau_vision_s=%.17g "
                "sigma_encoder_m=%.17g sigma_vision_m=%.17g sigma_force_n=%.17g "
                "initial_bias_sigma_m=%.17g die_change_sigma_m=%.17g gating=%d gate_probability=%.17g "
                "slip_detection=%d bias_random_walk_m_per_sqrt_s=%.17g threshold_m=%.17g history_ticks=%d "
                "encoder_gate_m=%.17g vision_stamp_offset_s=%.17g camera_mode_m_per_n=%.17g vision_measures_offset=%d "
                "field_random_walk_m_per_sqrt_m=%.17g vision_jitter_s=%.17g camera_mode_floor_m=%.17g",
                poi_motion::to_string(fusion), poi_motion::to_string(bias), h_encoder_s, h_vision_s,
                tau_vision_s, sigma_encoder_m, sigma_vision_m, sigma_force_n, initial_bias_sigma_m,
                die_change_sigma_m, gating ? 1 : 0, gate_probability, slip_detection ? 1 : 0,
                bias_random_walk_m_per_sqrt_s, threshold_used_m(), history_ticks(), encoder_gate_m,
                vision_stamp_offset_s, camera_mode_m_per_n, vision_measures_offset ? 1 : 0,
                field_random_walk_m_per_sqrt_m, vision_jitter_s, camera_mode_floor_m);
  return buf;
}

// ---------------------------------------------------------------------------
MultiRateKalmanFilter::MultiRateKalmanFilter(const EstimatorParams& params) { init(params); }

void MultiRateKalmanFilter::init(const EstimatorParams& params, const Vec& x0) {
  params.validate();
  p_ = params;
  const DiscreteMassDamper d = discretize(p_.plant, p_.h_encoder_s);
  F_ = XMat::Identity();
  F_.topLeftCorner<2, 2>() = d.F;
  G_ = XVec::Zero();
  G_.head<2>() = d.G;
  Q_ = XMat::Zero();
  Q_.topLeftCorner<2, 2>() = process_noise(d, p_.sigma_force_n);
  if (bias_modelled()) {
    Q_(2, 2) = p_.bias_random_walk_m_per_sqrt_s * p_.bias_random_walk_m_per_sqrt_s * p_.h_encoder_s;
  }
  // The camera's bridge: driven by the force (camera_mode_m_per_n of static
  // deflection per newton) and by the floor, white per period with the
  // variance that gives camera_mode_floor_m at rest (the machine's model,
  // sim/camera_errors.hpp).  Frames against a fiducial do not see it.
  mode_on_ = !p_.vision_measures_offset && (p_.camera_mode_m_per_n > 0.0 || p_.camera_mode_floor_m > 0.0);
  Eigen::Matrix2d P_mode = Eigen::Matrix2d::Zero();
  if (mode_on_) {
    const DiscreteMode mode = discretize_mode(p_.camera_mode_hz, p_.camera_mode_damping, p_.h_encoder_s);
    F_.bottomRightCorner<2, 2>() = mode.F;
    G_.tail<2>() = mode.G * p_.camera_mode_m_per_n;
    if (p_.camera_mode_floor_m > 0.0) {
      const Eigen::Matrix2d unit = mode_stationary_covariance(mode.F, mode.G);
      const double q2 = p_.camera_mode_floor_m * p_.camera_mode_floor_m / unit(0, 0);
      Q_.bottomRightCorner<2, 2>() = q2 * mode.G * mode.G.transpose();
      P_mode = q2 * unit;
    }
  }
  F3_ = F_.topLeftCorner<3, 3>();
  G3_ = G_.head<3>();
  Q3_ = Q_.topLeftCorner<3, 3>();
  R_e_ = p_.sigma_encoder_m * p_.sigma_encoder_m;
  R_v_ = p_.sigma_vision_m * p_.sigma_vision_m;
  gate_nis_ = chi_square_quantile(p_.gate_probability, 1.0);
  threshold_m_ = p_.threshold_used_m();
  const double timeout = p_.vision_timeout_s > 0.0 ? p_.vision_timeout_s : 3.0 * p_.h_vision_s + p_.tau_vision_s;
  vision_timeout_ticks_ = static_cast<int>(std::ceil(timeout / p_.h_encoder_s - 1e-9));
  hv_ticks_ = static_cast<std::int64_t>(std::ceil(p_.h_vision_s / p_.h_encoder_s - 1e-9));  // eq. 10
  tau_ticks_ = static_cast<std::int64_t>(std::ceil(p_.tau_vision_s / p_.h_encoder_s - 1e-9));  // eq. 11

  x_ = XVec::Zero();
  x_.head<3>() = x0;
  if (!bias_modelled()) x_(2) = 0.0;
  P_ = XMat::Zero();
  P_(0, 0) = p_.initial_position_sigma_m * p_.initial_position_sigma_m;
  P_(1, 1) = p_.initial_velocity_sigma_m_per_s * p_.initial_velocity_sigma_m_per_s;
  P_(2, 2) = bias_modelled() ? p_.initial_bias_sigma_m * p_.initial_bias_sigma_m : 0.0;
  P_.bottomRightCorner<2, 2>() = P_mode;  // the bridge from its stationary state
  k_ = -1;
  die_epoch_tick_ = 0;
  last_fusion_arrival_tick_ = -1;
  pending_reopen_m2_ = 0.0;
  pending_new_die_ = false;
  pending_reacquire_ = false;
  pending_reanchor_ = false;
  have_encoder_ = false;
  last_gated_ = false;
  gate_run_ = 0;
  encoder_offset_m_ = 0.0;
  literal_correction_m_ = 0.0;
  reset_change_detector();
  history_len_ = p_.history_ticks();
  history_.assign(static_cast<std::size_t>(history_len_), Entry{});
  queue_size_ = 0;
  diag_ = EstimatorDiagnostics{};
  last_outcome_ = VisionOutcome{};
  publish();
}

double MultiRateKalmanFilter::poi_offset_m() const {
  switch (p_.bias) {
    case BiasHandling::kAugmented: return x_(2);
    case BiasHandling::kThreshold: return -encoder_offset_m_;
    default: return 0.0;
  }
}

double MultiRateKalmanFilter::poi_sigma_m() const { return std::sqrt(c_v_.dot(P_ * c_v_)); }

void MultiRateKalmanFilter::push_vision(const VisionSample& sample) {
  if (queue_size_ >= kQueueCapacity) {
    ++diag_.frames_received;
    ++diag_.frames_queue_full;
    last_outcome_ = VisionOutcome{};
    last_outcome_.verdict = VisionVerdict::kQueueFull;
    return;
  }
  queue_[static_cast<std::size_t>(queue_size_++)] = sample;
}

void MultiRateKalmanFilter::start_new_die() { pending_new_die_ = true; }

void MultiRateKalmanFilter::reacquire_offset() { pending_reacquire_ = true; }

void MultiRateKalmanFilter::reanchor_encoder() { pending_reanchor_ = true; }

void MultiRateKalmanFilter::predict(XVec& x, XMat& P, double u, double reopen_m2) const {
  if (mode_on_) {
    predict_leading<kStates>(F_, G_, Q_, x, P, u);
  } else {
    predict_leading<3>(F_, G_, Q_, x, P, u);
  }
  P(2, 2) += reopen_m2;
}

MultiRateKalmanFilter::XVec MultiRateKalmanFilter::scalar_update(XVec& x, XMat& P, const XVec& c, double z,
                                                                double R) const {
  return mode_on_ ? scalar_update_leading<kStates>(x, P, c, z, R) : scalar_update_leading<3>(x, P, c, z, R);
}

void MultiRateKalmanFilter::encoder_update(Entry& e) {
  last_gated_ = false;
  if (std::isfinite(e.z_e) && pending_reanchor_) {
    // The table is where the encoder says, from scratch; the offset too.
    pending_reanchor_ = false;
    ++diag_.encoder_reanchors;
    x_(0) = e.z_e;
    P_.row(0).setZero();
    P_.col(0).setZero();
    P_(0, 0) = p_.initial_position_sigma_m * p_.initial_position_sigma_m;
    pending_reacquire_ = true;  // taken at the next tick (frames captured before are stale)
    gate_run_ = 0;
  } else if (std::isfinite(e.z_e) && encoder_gate_on() && have_encoder_) {
    const double nu = e.z_e - c_e_.dot(x_);
    const double sigma = std::sqrt(c_e_.dot(P_ * c_e_) + R_e_);
    // A sample a period or two off its period (a loose transport: the ROS
    // wall-clock loop after a stall) is motion, not a glitch.
    const double slip_m = kEncoderGateSlipPeriods * std::fabs(x_(1)) * p_.h_encoder_s;
    if (!(std::fabs(nu) <= std::max({p_.encoder_gate_m, kEncoderGateSigmas * sigma, slip_m}))) {
      // Not motion: run as missing, and never re-applied by a re-propagation.
      ++diag_.encoder_gated;
      ++gate_run_;
      last_gated_ = true;
      e.z_e = kNaN;
      e.z_raw = kNaN;
    }
  }
  if (std::isfinite(e.z_e)) {
    if (!last_gated_) gate_run_ = 0;
    have_encoder_ = true;
    e.K_e = scalar_update(x_, P_, c_e_, e.z_e, R_e_);
  } else if (last_gated_) {
    e.K_e.setZero();
  } else {
    e.K_e.setZero();
    ++diag_.encoder_missing;
  }
  e.x_enc = x_;
  e.P_enc = P_;
}

void MultiRateKalmanFilter::tick(double u_prev_n, double z_encoder_m) {
  ++k_;
  double reopen = 0.0;
  if (bias_modelled()) reopen = pending_reopen_m2_;
  pending_reopen_m2_ = 0.0;
  if (pending_new_die_) {
    pending_new_die_ = false;
    die_epoch_tick_ = k_;
    ++diag_.die_changes;
    if (bias_modelled()) reopen += p_.die_change_sigma_m * p_.die_change_sigma_m;
    reset_change_detector();
  }
  if (!std::isfinite(u_prev_n)) u_prev_n = 0.0;  // a bad input must not poison the state
  // The field calibration's walk over the distance travelled in the period.
  if (bias_modelled() && p_.field_random_walk_m_per_sqrt_m > 0.0 && k_ > 0) {
    reopen += p_.field_random_walk_m_per_sqrt_m * p_.field_random_walk_m_per_sqrt_m * std::fabs(x_(1)) *
              p_.h_encoder_s;
  }
  if (k_ == 0) {
    P_(2, 2) += reopen;
  } else {
    predict(x_, P_, u_prev_n, reopen);
  }
  if (pending_reacquire_) {
    // The offset from scratch, here: frames captured before are stale, so no
    // re-propagation ever starts before this tick and undoes it.
    pending_reacquire_ = false;
    die_epoch_tick_ = k_;
    if (bias_modelled()) {
      x_(2) = 0.0;
      P_.row(2).setZero();
      P_.col(2).setZero();
      P_(2, 2) = p_.initial_bias_sigma_m * p_.initial_bias_sigma_m;
    }
    reset_change_detector();
  }

  Entry& e = entry(k_);
  e.tick = k_;
  e.u_in = k_ == 0 ? 0.0 : u_prev_n;
  e.reopen_m2 = reopen;
  e.z_v = kNaN;
  e.dt_v = 0.0;
  e.z_raw = z_encoder_m;

  // Mode 3 of Algorithm 3: the bias correction acts on this tick's encoder sample.
  literal_correction_m_ = 0.0;
  std::array<bool, kQueueCapacity> fired{};
  if (p_.bias == BiasHandling::kThreshold || p_.bias == BiasHandling::kThresholdLiteral) {
    for (int i = 0; i < queue_size_; ++i) {
      fired[static_cast<std::size_t>(i)] = apply_threshold(queue_[static_cast<std::size_t>(i)]);
    }
  }
  e.z_e = z_encoder_m - encoder_offset_m_ - literal_correction_m_;
  encoder_update(e);

  const std::uint64_t fused_before = diag_.frames_fused;
  for (int i = 0; i < queue_size_; ++i) {
    process_vision(queue_[static_cast<std::size_t>(i)], fired[static_cast<std::size_t>(i)]);
  }
  queue_size_ = 0;

  ++diag_.ticks;
  const std::int64_t since = k_ - diag_.last_fused_capture_tick;
  diag_.vision_lost = diag_.last_fused_capture_tick < 0 || since > vision_timeout_ticks_;
  if (diag_.frames_fused > fused_before) {
    diag_.mode = 3;
  } else {
    const std::int64_t phase = diag_.last_fused_capture_tick < 0 ? k_ : (since % hv_ticks_);
    diag_.mode = (phase < tau_ticks_ && !diag_.vision_lost) ? 2 : 1;
  }
  publish();
}

bool MultiRateKalmanFilter::apply_threshold(const VisionSample& s) {
  if (!std::isfinite(s.capture_time_s) || !std::isfinite(s.position_m)) return false;
  // The tick nearest the frame's mid-exposure, and what is left of it.
  const double t_mid = s.capture_time_s + p_.vision_stamp_offset_s;
  const std::int64_t st = std::llround(t_mid / p_.h_encoder_s);
  double dt_v = t_mid - static_cast<double>(st) * p_.h_encoder_s;
  if (std::fabs(dt_v) < 1e-12) dt_v = 0.0;  // on the tick (rounding of k h only): the seed's row exactly
  if (st > k_ || st <= k_ - history_len_ || st < die_epoch_tick_) return false;
  const Entry& es = entry(st);
  if (es.tick != st || !std::isfinite(es.z_raw)) return false;
  // Compare the encoder as currently corrected with the frame, both at s.
  const double b = bias_correction(es.z_raw - encoder_offset_m_, s.position_m, threshold_m_);
  if (b == 0.0) return false;
  ++diag_.threshold_corrections;
  if (p_.bias == BiasHandling::kThreshold) {
    encoder_offset_m_ += b;
  } else {
    literal_correction_m_ = b;
  }
  return true;
}

void MultiRateKalmanFilter::process_vision(const VisionSample& s, bool threshold_fired) {
  ++diag_.frames_received;
  VisionOutcome out;
  out.threshold_correction = threshold_fired;
  auto reject = [&](VisionVerdict v, std::uint64_t& counter) {
    out.verdict = v;
    ++counter;
    last_outcome_ = out;
  };
  if (!std::isfinite(s.capture_time_s) || !std::isfinite(s.position_m)) {
    return reject(VisionVerdict::kNonFinite, diag_.frames_non_finite);
  }
  // The tick nearest the frame's mid-exposure, and what is left of it.
  const double t_mid = s.capture_time_s + p_.vision_stamp_offset_s;
  const std::int64_t st = std::llround(t_mid / p_.h_encoder_s);
  double dt_v = t_mid - static_cast<double>(st) * p_.h_encoder_s;
  if (std::fabs(dt_v) < 1e-12) dt_v = 0.0;  // on the tick (rounding of k h only): the seed's row exactly
  out.capture_tick = st;
  out.delay_ticks = static_cast<int>(k_ - st);
  if (st > k_) return reject(VisionVerdict::kFromFuture, diag_.frames_from_future);
  if (st <= k_ - history_len_ || entry(st).tick != st) return reject(VisionVerdict::kTooOld, diag_.frames_too_old);
  if (st < die_epoch_tick_) return reject(VisionVerdict::kStaleDie, diag_.frames_stale_die);
  Entry& es = entry(st);
  if (std::isfinite(es.z_v)) return reject(VisionVerdict::kDuplicate, diag_.frames_duplicate);
  if (p_.fusion == DelayedFusion::kLarsen && last_fusion_arrival_tick_ > st) {
    return reject(VisionVerdict::kOutOfOrder, diag_.frames_out_of_order);
  }

  const XVec c = vision_row(dt_v);
  const XVec PsCt = es.P_enc * c;
  double R = R_v_;
  if (p_.vision_jitter_s > 0.0 && !p_.vision_measures_offset) {
    const double v = es.x_enc(1) + es.x_enc(4);  // the table's and the camera's
    R += (p_.vision_jitter_s * v) * (p_.vision_jitter_s * v);
  }
  const double S = c.dot(PsCt) + R;
  const double nu = s.position_m - c.dot(es.x_enc);
  out.innovation_m = nu;
  out.innovation_var_m2 = S;
  out.nis = nu * nu / S;
  if (bias_modelled() && p_.slip_detection) out.slip_alarm = update_change_detector(nu, S);
  if (p_.gating && out.nis > gate_nis_) return reject(VisionVerdict::kGated, diag_.frames_gated);

  if (p_.fusion == DelayedFusion::kLarsen) {
    out.gain = fuse_larsen(st, nu, S, PsCt);
  } else {
    out.gain = c_v_.dot(PsCt) / S;  // the gain at the capture instant (on the POI, C_v)
    fuse_repropagate(st, s.position_m, dt_v, R);
  }
  diag_.gain_sum += out.gain;
  es.z_v = s.position_m;
  es.dt_v = dt_v;
  es.r_v = R;
  last_fusion_arrival_tick_ = k_;
  ++diag_.frames_fused;
  diag_.nis_sum += out.nis;
  diag_.last_nis = out.nis;
  if (st > diag_.last_fused_capture_tick) diag_.last_fused_capture_tick = st;
  out.verdict = VisionVerdict::kFused;
  last_outcome_ = out;
}

template <int N>
MultiRateKalmanFilter::XVec MultiRateKalmanFilter::larsen_transport(std::int64_t s, const XVec& PsCt) {
  const Eigen::Matrix<double, N, N> Fn = F_.topLeftCorner<N, N>();
  const Eigen::Matrix<double, N, 1> ce = c_e_.head<N>();
  Eigen::Matrix<double, N, 1> v = PsCt.head<N>();
  for (std::int64_t j = s + 1; j <= k_; ++j) {
    const Eigen::Matrix<double, N, 1> fv = Fn * v;
    v = fv - entry(j).K_e.template head<N>() * ce.dot(fv);
  }
  XVec out = XVec::Zero();
  out.head<N>() = v;
  return out;
}

double MultiRateKalmanFilter::fuse_larsen(std::int64_t s, double nu, double S, const XVec& PsCt) {
  const XVec Kstar = (mode_on_ ? larsen_transport<kStates>(s, PsCt) : larsen_transport<3>(s, PsCt)) / S;
  x_ += Kstar * nu;
  P_ -= S * Kstar * Kstar.transpose();  // = K* C_v P_s M^T, symmetric by construction
  return c_v_.dot(Kstar);
}

void MultiRateKalmanFilter::fuse_repropagate(std::int64_t s, double z, double dt_s, double R) {
  Entry& es = entry(s);
  XVec x = es.x_enc;
  XMat P = es.P_enc;
  scalar_update(x, P, vision_row(dt_s), z, R);
  for (std::int64_t j = s + 1; j <= k_; ++j) {
    Entry& ej = entry(j);
    predict(x, P, ej.u_in, ej.reopen_m2);
    if (std::isfinite(ej.z_e)) {
      ej.K_e = scalar_update(x, P, c_e_, ej.z_e, R_e_);
    } else {
      ej.K_e.setZero();
    }
    ej.x_enc = x;
    ej.P_enc = P;
    if (std::isfinite(ej.z_v)) scalar_update(x, P, vision_row(ej.dt_v), ej.z_v, ej.r_v);
  }
  x_ = x;
  P_ = P;
}

void MultiRateKalmanFilter::reset_change_detector() {
  cusum_pos_ = cusum_neg_ = cusum_pos_sum_ = cusum_neg_sum_ = 0.0;
  cusum_pos_n_ = cusum_neg_n_ = 0;
}

// Two-sided CUSUM (Page 1954) on the frames' normalised, clipped
// innovations, gated ones included (a slip beyond the gate is a slip too).
// Frames further off than slip_max_m are another die (the localiser's
// outliers, +-pitch) or no die at all: no evidence of a slip.  Before that
// rule 5 % outlier frames raised a false alarm in 18.5 % of runs (2.1 %
// without outliers; poi_slip_study).
bool MultiRateKalmanFilter::update_change_detector(double nu, double S) {
  if (!(std::fabs(nu) <= p_.slip_max_m)) return false;
  const double n = std::clamp(nu / std::sqrt(S), -p_.cusum_clip, p_.cusum_clip);
  cusum_pos_ += n - p_.cusum_drift;
  cusum_neg_ += -n - p_.cusum_drift;
  if (cusum_pos_ <= 0.0) { cusum_pos_ = 0.0; cusum_pos_sum_ = 0.0; cusum_pos_n_ = 0; }
  else { cusum_pos_sum_ += nu; ++cusum_pos_n_; }
  if (cusum_neg_ <= 0.0) { cusum_neg_ = 0.0; cusum_neg_sum_ = 0.0; cusum_neg_n_ = 0; }
  else { cusum_neg_sum_ += nu; ++cusum_neg_n_; }
  double shift = 0.0;
  if (cusum_pos_ > p_.cusum_threshold) shift = cusum_pos_sum_ / cusum_pos_n_;
  else if (cusum_neg_ > p_.cusum_threshold) shift = cusum_neg_sum_ / cusum_neg_n_;
  else return false;
  pending_reopen_m2_ += p_.slip_reopen_sigma_m * p_.slip_reopen_sigma_m + shift * shift;
  reset_change_detector();
  ++diag_.slip_alarms;
  return true;
}

}  // namespace poi_motion
