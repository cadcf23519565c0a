#include "poi_motion/experiment/camera_study.hpp"

#include <algorithm>
#include <cstdio>
#include <cmath>
#include <stdexcept>
#include <thread>

#include <Eigen/Dense>

#include "poi_motion/model.hpp"
#include "poi_motion/sim/camera_errors.hpp"
#include "poi_motion/statistics.hpp"
#include "poi_motion/validation.hpp"

namespace poi_motion {

InnovationConsistency innovation_consistency(const std::vector<double>& nu) {
  InnovationConsistency c;
  c.frames = static_cast<int>(nu.size());
  if (nu.empty()) return c;
  double sum2 = 0.0;
  for (double v : nu) {
    if (!std::isfinite(v)) throw std::invalid_argument("innovation_consistency: a normalised innovation is not finite");
    sum2 += v * v;
  }
  const double K = static_cast<double>(nu.size());
  c.nis_mean = sum2 / K;
  c.nis_low = chi_square_quantile(0.025, K) / K;
  c.nis_high = chi_square_quantile(0.975, K) / K;
  c.rho_bound = 1.96 / std::sqrt(K);
  for (int lag = 1; lag <= InnovationConsistency::kLags; ++lag) {
    double num = 0.0, a = 0.0, b = 0.0;
    for (std::size_t k = 0; k + static_cast<std::size_t>(lag) < nu.size(); ++k) {
      num += nu[k] * nu[k + static_cast<std::size_t>(lag)];
      a += nu[k] * nu[k];
      b += nu[k + static_cast<std::size_t>(lag)] * nu[k + static_cast<std::size_t>(lag)];
    }
    const double r = a > 0.0 && b > 0.0 ? num / std::sqrt(a * b) : 0.0;
    c.rho[static_cast<std::size_t>(lag - 1)] = r;
    c.max_abs_rho = std::max(c.max_abs_rho, std::fabs(r));
  }
  return c;
}

namespace {

using Vec = Eigen::Matrix<double, 5, 1>;
using Mat = Eigen::Matrix<double, 5, 5>;

void scalar_update(Vec& x, Mat& P, const Vec& c, double z, double R, double* normalised) {
  const Vec PCt = P * c;
  const double S = c.dot(PCt) + R;
  const double nu = z - c.dot(x);
  x += PCt * (nu / S);
  P -= PCt * PCt.transpose() / S;
  P = 0.5 * (P + P.transpose()).eval();
  if (normalised) *normalised = nu / std::sqrt(S);
}

}  // namespace

OracleRun camera_oracle(const Scenario& sc, const RunResult& run, std::uint64_t seed) {
  if (sc.machine != Machine::kSynthetic) {
    throw ConfigError("camera_oracle: simulation.machine = full: the oracle knows the synthetic machine's model only");
  }
  const int N = sc.ticks_per_iteration();
  const std::size_t T = static_cast<std::size_t>(sc.total_ticks());
  require(run.series.size() == T, "camera_oracle: run.series (length)", static_cast<double>(run.series.size()),
          "must hold every tick of the run (" + std::to_string(T) + "): record it with RunOptions::record_series");
  const double h = sc.h_encoder_s;
  const CameraErrorParams& ce = sc.camera_errors;
  const bool fiducial = ce.fiducial;
  const EstimatorParams& ep = sc.estimator;

  // The model, x = [p, v, b, c, c'].
  const DiscreteMassDamper plant = discretize(sc.plant, h);
  const DiscreteMode mode = discretize_mode(ce.vibration_hz, ce.vibration_damping, h);
  const Eigen::Matrix2d P_mode_unit = mode_stationary_covariance(mode.F, mode.G);
  const double floor_in = ce.vibration_floor_m > 0.0 ? ce.vibration_floor_m / std::sqrt(P_mode_unit(0, 0)) : 0.0;
  Mat F = Mat::Zero();
  F.block<2, 2>(0, 0) = plant.F;
  F(2, 2) = 1.0;
  F.block<2, 2>(3, 3) = mode.F;
  Vec G = Vec::Zero();
  G.segment<2>(0) = plant.G;
  G.segment<2>(3) = mode.G * ce.vibration_m_per_n;
  Mat Q = Mat::Zero();
  Q.block<2, 2>(0, 0) = process_noise(plant, sc.force_noise_n);
  Q(2, 2) = ce.drift_random_walk_m_per_sqrt_s * ce.drift_random_walk_m_per_sqrt_s * h;
  Q.block<2, 2>(3, 3) = mode.G * mode.G.transpose() * floor_in * floor_in;
  const double Re = sc.sigma_encoder_m * sc.sigma_encoder_m +
                    sc.encoder_resolution_m * sc.encoder_resolution_m / 12.0;
  const double Rv_white = ce.edge_frame_sigma_m * ce.edge_frame_sigma_m + sc.sigma_vision_m * sc.sigma_vision_m +
                          (fiducial ? ce.fiducial_sigma_m * ce.fiducial_sigma_m : 0.0);
  // A mode without floor excitation is known from the forces alone: its
  // states are pinned (no covariance), and the smoother leaves them alone.
  const int active = ce.vibration_floor_m > 0.0 ? 5 : 3;

  // The machine's calibration map (the same draw as the run's camera).
  const CameraErrors machine_camera(ce, h, sc.offsets_m.size(), seed);
  // The frames by capture tick, in table coordinates of the die they saw,
  // less the calibration residual at the measured place (with a fiducial:
  // its difference between the die's place and the mark's).
  std::vector<std::vector<double>> frames(T);
  for (const TickRecord& r : run.series) {
    if (!std::isfinite(r.vision_capture_s) || !std::isfinite(r.vision_m)) continue;
    const long long s = std::llround(r.vision_capture_s / h);
    if (s < 0 || s >= static_cast<long long>(T)) continue;
    const double d_nom = -static_cast<double>(s / N) * sc.pitch_m;
    double y = r.vision_m - d_nom;
    if (fiducial) {
      const double table = run.series[static_cast<std::size_t>(s)].z_encoder_die_m -
                           (-static_cast<double>(run.series[static_cast<std::size_t>(s)].die - 1) * sc.pitch_m);
      const double x_die = table + d_nom + y;
      y -= machine_camera.calibration_m(x_die) - machine_camera.calibration_m(x_die + ce.fiducial_offset_m);
    } else {
      y -= machine_camera.calibration_m(r.vision_m);
    }
    frames[static_cast<std::size_t>(s)].push_back(y);
  }

  OracleRun out;
  std::vector<Vec> xf(T), xp(T);
  std::vector<Mat> Pf(T), Pp(T);
  Vec x = Vec::Zero();
  Mat P = Mat::Zero();
  P(0, 0) = ep.initial_position_sigma_m * ep.initial_position_sigma_m;
  P(1, 1) = ep.initial_velocity_sigma_m_per_s * ep.initial_velocity_sigma_m_per_s;
  P(2, 2) = ep.initial_bias_sigma_m * ep.initial_bias_sigma_m;
  P.block<2, 2>(3, 3) = P_mode_unit * floor_in * floor_in;
  for (std::size_t k = 0; k < T; ++k) {
    const TickRecord& r = run.series[k];
    if (k > 0) {
      x = F * x + G * run.series[k - 1].u_n;
      P = F * P * F.transpose() + Q;
      P = 0.5 * (P + P.transpose()).eval();
      if (k % static_cast<std::size_t>(N) == 0) P(2, 2) += ep.die_change_sigma_m * ep.die_change_sigma_m;
    }
    xp[k] = x;
    Pp[k] = P;
    const double d_nom = -static_cast<double>(r.die - 1) * sc.pitch_m;
    if (std::isfinite(r.z_encoder_die_m)) {
      Vec ce_row = Vec::Zero();
      ce_row(0) = 1.0;
      scalar_update(x, P, ce_row, r.z_encoder_die_m - d_nom, Re, nullptr);
    }
    for (double z : frames[k]) {
      Vec row = Vec::Zero();
      double R = Rv_white;
      if (fiducial) {
        row(2) = 1.0;
      } else {
        const double d = ce.stamp_offset_s;
        row << 1.0, d, 1.0, 1.0, d;
        const double v = x(1) + x(4);
        R += std::pow(ce.trigger_jitter_s * v, 2);
      }
      double nu = 0.0;
      scalar_update(x, P, row, z, R, &nu);
      out.normalised.push_back(nu);
    }
    xf[k] = x;
    Pf[k] = P;
  }

  // Backward pass on the active block.
  std::vector<Vec> xs = xf;
  for (std::size_t k = T - 1; k-- > 0;) {
    const Mat FP = F * Pf[k];
    Mat C = Mat::Zero();
    if (active == 5) {
      C = Pp[k + 1].ldlt().solve(FP).transpose();
    } else {
      const Eigen::Matrix3d Pa = Pp[k + 1].topLeftCorner<3, 3>();
      C.topLeftCorner<3, 3>() = Pa.ldlt().solve(Eigen::Matrix3d(FP.topLeftCorner<3, 3>())).transpose();
    }
    xs[k] = xf[k] + C * (xs[k + 1] - xp[k + 1]);
  }

  const int dies = static_cast<int>(sc.offsets_m.size());
  out.z_hat_m.resize(T);
  for (std::size_t k = 0; k < T; ++k) {
    const double d_nom = -static_cast<double>(run.series[k].die - 1) * sc.pitch_m;
    out.z_hat_m[k] = xs[k](0) + xs[k](2) + d_nom;
  }
  for (int i = 0; i < dies; ++i) {
    double sum = 0.0;
    const std::size_t k0 = static_cast<std::size_t>(i) * static_cast<std::size_t>(N);
    for (std::size_t k = k0; k < k0 + static_cast<std::size_t>(N); ++k) {
      sum += std::fabs(run.series[k].z_true_m - out.z_hat_m[k]);
    }
    const std::size_t last = k0 + static_cast<std::size_t>(N) - 1;
    out.sse_m.push_back(std::fabs(run.series[last].z_true_m - out.z_hat_m[last]));
    out.mae_m.push_back(sum / N);
  }
  return out;
}

void write_camera_sources_csv(std::ostream& out, const Scenario& sc, const RunResult& run, std::uint64_t seed) {
  if (sc.machine != Machine::kSynthetic) {
    throw ConfigError("write_camera_sources_csv: simulation.machine = full: the synthetic machine's camera only");
  }
  const std::size_t T = static_cast<std::size_t>(sc.total_ticks());
  require(run.series.size() == T, "write_camera_sources_csv: run.series (length)",
          static_cast<double>(run.series.size()), "must hold every tick of the run (" + std::to_string(T) + ")");
  const double h = sc.h_encoder_s;
  std::vector<char> captured(T, 0);
  for (const TickRecord& r : run.series) {
    if (!std::isfinite(r.vision_capture_s)) continue;
    const long long s = std::llround(r.vision_capture_s / h);
    if (s >= 0 && s < static_cast<long long>(T)) captured[static_cast<std::size_t>(s)] = 1;
  }
  // The machine's call order: a frame's draws, then the period's step.
  CameraErrors cam(sc.camera_errors, h, sc.offsets_m.size(), seed);
  char line[256];
  out << "t_s,die,vibration_m,edge_m,drift_m,calibration_m,exposure_m,total_m\n";
  for (std::size_t k = 0; k < T; ++k) {
    const TickRecord& r = run.series[k];
    if (captured[k]) {
      // Within the die (z_true jumps to the next die's place between two).
      const std::size_t a = k > 0 && run.series[k - 1].die == r.die ? k - 1 : k;
      const std::size_t b = k + 1 < T && run.series[k + 1].die == r.die ? k + 1 : k;
      const double v = b > a ? (run.series[b].z_true_m - run.series[a].z_true_m) / (static_cast<double>(b - a) * h) : 0.0;
      cam.begin_frame(v);
      const int die = r.die - 1;
      const double vib = cam.vibration_m(), edge = cam.edge_m(die) + cam.frame_edge_m(), drift = cam.drift_m(),
                   cal = cam.calibration_m(r.z_true_m), expo = cam.frame_motion_m();
      std::snprintf(line, sizeof(line), "%.9g,%d,%.9e,%.9e,%.9e,%.9e,%.9e,%.9e\n", r.t_s, r.die, vib, edge, drift, cal,
                    expo, vib + edge + drift + cal + expo);
      out << line;
    }
    cam.step(r.u_n);
  }
}

double modelled_sigma_vision_m(const Scenario& sc, bool fiducial) {
  Scenario m = sc;
  CameraErrorParams ce = sc.camera_errors;
  ce.fiducial = fiducial;
  m.camera_model = CameraModel::kModelled;
  m.estimator_sigma_vision_m = -1.0;
  m.set_camera_errors(ce);
  return m.estimator.sigma_vision_m;
}

std::vector<CameraStudyVariant> camera_study_variants(const Scenario& base_in) {
  Scenario base = base_in;
  if (base.camera_errors.fiducial) {
    throw ConfigError("camera_errors.fiducial = true: the study adds the fiducial rows itself; give the camera without it");
  }
  if (!base.sigma_vision_given) base.sigma_vision_m = base.localizer_sigma_m;  // the full machine's image noise
  base.machine = Machine::kSynthetic;
  base.set_camera_errors(base.camera_errors.ideal() ? CameraErrorParams::faithful(base.camera.exposure_s)
                                                    : base.camera_errors);
  base.estimator.fusion = DelayedFusion::kRepropagate;
  base.estimator.bias = BiasHandling::kAugmented;
  constexpr double kSeedSigma = 3.5e-6;  // the seed's R_v

  // R < 0: the modelled filter (estimator.camera_model 'modelled': its keys
  // and R_v from the camera, Scenario::set_machine); else white with R_v = R.
  auto make = [&](const std::string& label, double R, bool fiducial, bool oracle) {
    CameraStudyVariant v{label, base, oracle};
    CameraErrorParams ce = base.camera_errors;
    ce.fiducial = fiducial;
    v.sc.camera_model = R < 0.0 ? CameraModel::kModelled : CameraModel::kWhite;
    v.sc.estimator_sigma_vision_m = R;
    v.sc.set_camera_errors(ce);
    return v;
  };
  std::vector<CameraStudyVariant> out;
  out.push_back(make("paper", kSeedSigma, false, false));
  out.back().sc.estimator.fusion = DelayedFusion::kLarsen;
  out.back().sc.estimator.bias = BiasHandling::kThreshold;
  out.back().sc.estimator.gating = false;
  out.push_back(make("white", kSeedSigma, false, false));
  out.push_back(make("modelled", -1.0, false, true));
  out.push_back(make("white + fiducial", kSeedSigma, true, false));
  out.push_back(make("modelled + fiducial", -1.0, true, true));
  return out;
}

const CameraStudyRow& CameraStudyResult::row(const std::string& label) const {
  for (const CameraStudyRow& r : rows) {
    if (r.label == label) return r;
  }
  throw std::out_of_range("camera study: no row '" + label + "'");
}

namespace {

struct SeedOutcome {
  std::vector<DieMetrics> dies;
  InnovationConsistency consistency;
  OracleRun oracle;
  InnovationConsistency oracle_consistency;
};

CameraStudyRow summarise(const std::string& label, const std::vector<std::vector<double>>& sse,
                         const std::vector<std::vector<double>>& mae, const std::vector<std::vector<double>>& st,
                         const std::vector<InnovationConsistency>& cons) {
  CameraStudyRow row;
  row.label = label;
  for (const auto& v : sse) row.sse.push_back(summarize(v));
  for (const auto& v : mae) row.mae.push_back(summarize(v));
  for (const auto& v : st) row.st.push_back(summarize(v));
  std::vector<double> nis, rho, frames;
  int inside = 0, white = 0;
  for (const InnovationConsistency& c : cons) {
    if (c.frames == 0) continue;
    nis.push_back(c.nis_mean);
    rho.push_back(c.max_abs_rho);
    frames.push_back(c.frames);
    inside += c.nis_inside() ? 1 : 0;
    white += c.white() ? 1 : 0;
  }
  row.nis_mean = summarize(nis);
  row.max_abs_rho = summarize(rho);
  if (!frames.empty()) {
    row.nis_inside_share = static_cast<double>(inside) / static_cast<double>(frames.size());
    row.white_share = static_cast<double>(white) / static_cast<double>(frames.size());
    const double K = std::max(1.0, median(frames));
    row.nis_band_low = chi_square_quantile(0.025, K) / K;
    row.nis_band_high = chi_square_quantile(0.975, K) / K;
    row.rho_bound = 1.96 / std::sqrt(K);
  }
  return row;
}

}  // namespace

CameraStudyResult run_camera_study(const Scenario& base, int seeds, std::uint64_t first_seed, int threads) {
  require(seeds >= 1 && seeds <= 1000000, "seeds", seeds, "must lie in [1, 1000000]");
  require(threads >= 1 && threads <= 64, "threads", threads, "must lie in [1, 64]");
  const std::vector<CameraStudyVariant> variants = camera_study_variants(base);
  CameraStudyResult res;
  res.seeds = seeds;
  std::vector<CameraStudyRow> oracle_rows;
  for (const CameraStudyVariant& v : variants) {
    std::vector<SeedOutcome> outcome(static_cast<std::size_t>(seeds));
    std::vector<std::string> errors(static_cast<std::size_t>(threads));
    std::vector<std::thread> workers;
    for (int w = 0; w < threads; ++w) {
      workers.emplace_back([&, w]() {
        try {
          for (int i = w; i < seeds; i += threads) {
            RunOptions o;
            o.seed = first_seed + static_cast<std::uint64_t>(i);
            o.record_series = true;
            const RunResult run = run_closed_loop(v.sc, o);
            SeedOutcome& so = outcome[static_cast<std::size_t>(i)];
            so.dies = run.dies;
            std::vector<double> nu;
            for (const TickRecord& r : run.series) {
              if (std::isfinite(r.innovation_m) && std::isfinite(r.innovation_sigma_m) && r.innovation_sigma_m > 0.0) {
                nu.push_back(r.innovation_m / r.innovation_sigma_m);
              }
            }
            so.consistency = innovation_consistency(nu);
            if (v.oracle) {
              so.oracle = camera_oracle(v.sc, run, o.seed);
              so.oracle_consistency = innovation_consistency(so.oracle.normalised);
              so.oracle.normalised.clear();
              so.oracle.z_hat_m.clear();
            }
          }
        } catch (const std::exception& e) {
          errors[static_cast<std::size_t>(w)] = e.what();
        }
      });
    }
    for (std::thread& t : workers) t.join();
    for (const std::string& e : errors) {
      if (!e.empty()) throw std::runtime_error("camera study, row '" + v.label + "': " + e);
    }
    const std::size_t dies = v.sc.offsets_m.size();
    std::vector<std::vector<double>> sse(dies), mae(dies), st(dies), osse(dies), omae(dies);
    std::vector<InnovationConsistency> cons, ocons;
    for (const SeedOutcome& so : outcome) {
      for (std::size_t d = 0; d < dies; ++d) {
        sse[d].push_back(so.dies[d].sse_m);
        mae[d].push_back(so.dies[d].mae_m);
        st[d].push_back(so.dies[d].st_s);
        if (v.oracle) {
          osse[d].push_back(so.oracle.sse_m[d]);
          omae[d].push_back(so.oracle.mae_m[d]);
        }
      }
      cons.push_back(so.consistency);
      if (v.oracle) ocons.push_back(so.oracle_consistency);
    }
    res.rows.push_back(summarise(v.label, sse, mae, st, cons));
    if (v.oracle) {
      const std::string label = v.label == "modelled" ? "oracle" : "oracle" + v.label.substr(std::string("modelled").size());
      oracle_rows.push_back(summarise(label, osse, omae, {}, ocons));
    }
  }
  for (CameraStudyRow& r : oracle_rows) res.rows.push_back(std::move(r));
  return res;
}

}  // namespace poi_motion
