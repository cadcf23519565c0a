// The flexible machine of seed 001 and its identification: a trial against an
// exact linear simulation of the two-mass model, determinism, the reference
// tasks, the multisine FRF estimator on a known discrete system, the exact ZOH
// discretisation against 50-digit and SciPy references, the FRFs measured on
// the ODE machine against the analytic two-mass responses, the two-mass fit
// (against the measured FRFs, and its parameters against the simulator's as a
// check only), the loop margins, the encoder vs point-of-interest errors of
// the default task, and the config files (shipped, round trip, bad keys).
#include "poi_motion/experiment/flexible_trial.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "poi_motion/control/pid.hpp"
#include "poi_motion/identification/frf.hpp"
#include "poi_motion/model.hpp"
#include "poi_motion/statistics.hpp"
#include "poi_motion/validation.hpp"

#ifndef POI_MOTION_SOURCE_DIR
#define POI_MOTION_SOURCE_DIR "/work/main"
#endif

namespace poi_motion {
namespace {

using Complex = std::complex<double>;
constexpr double kPi = 3.14159265358979323846;
const std::string kConfigDir = POI_MOTION_SOURCE_DIR "/config";

double max_abs(const std::vector<double>& x) {
  double m = 0.0;
  for (const double v : x) m = std::max(m, std::fabs(v));
  return m;
}

// Product of two polynomials (ascending coefficients).
std::vector<double> poly_mul(const std::vector<double>& a, const std::vector<double>& b) {
  std::vector<double> out(a.size() + b.size() - 1, 0.0);
  for (std::size_t i = 0; i < a.size(); ++i)
    for (std::size_t j = 0; j < b.size(); ++j) out[i + j] += a[i] * b[j];
  return out;
}

double rms(const std::vector<double>& x) {
  double s = 0.0;
  for (const double v : x) s += v * v;
  return x.empty() ? 0.0 : std::sqrt(s / static_cast<double>(x.size()));
}

FlexibleMachineConfig noise_free() {
  FlexibleMachineConfig c;
  c.sensors.sigma_encoder_m = 0.0;
  c.sensors.sigma_accelerometer_m_per_s2 = 0.0;
  return c;
}

MultisineParams default_multisine(const FlexibleMachineConfig& c) {
  MultisineParams m;
  m.sample_period_s = c.h_s;
  return m;
}

// The FRF experiments are shared by several tests (0.4 s each).
const FlexibleFrfMeasurement& noisy_measurement() {
  static const FlexibleFrfMeasurement m = [] {
    const FlexibleMachineConfig c;
    return measure_flexible_frf(c, default_multisine(c));
  }();
  return m;
}

const FlexibleFrfMeasurement& clean_measurement() {
  static const FlexibleFrfMeasurement m = [] {
    const FlexibleMachineConfig c = noise_free();
    return measure_flexible_frf(c, default_multisine(c));
  }();
  return m;
}

const TwoMassFit& noisy_fit() {
  static const TwoMassFit f = fit_two_mass(noisy_measurement().encoder, noisy_measurement().accelerometer, 125e-6);
  return f;
}

// Parses `yaml` as a flexible setup, expects a ConfigError and returns its message.
std::string setup_error(const std::string& yaml) {
  try {
    parse_flexible_setup(yaml, "test.yaml");
  } catch (const ConfigError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "wrong exception type for:\n" << yaml << "\n" << e.what();
    return "";
  }
  ADD_FAILURE() << "accepted:\n" << yaml;
  return "";
}

void expect_contains(const std::string& msg, const std::string& part) {
  EXPECT_NE(msg.find(part), std::string::npos) << "'" << part << "' not in: " << msg;
}

// ---------------------------------------------------------------------------
// The trial

// The ODE machine against the exact ZOH discretisation of the continuous
// two-mass model, x = [x_t v_t x_p v_p], in the same PID loop, f = 0 and no
// noise.  The ODE's leapfrog sub-stepping (8 per period) is second order; the
// bound 2e-4 of the largest deflection covers its phase error over the trial.
TEST(FlexibleTrial, ReproducesTheExactLinearTwoMassLoop) {
  const FlexibleMachineConfig cfg = noise_free();
  const TableParams& t = cfg.table;
  const double mt = t.table.mass_kg, ct = t.table.damping_n_s_per_m, mp = t.poi_mass_kg;
  const double k = t.poi_stiffness_n_per_m, c = t.poi_damping_n_s_per_m;
  Eigen::MatrixXd A(4, 4), B(4, 1);
  A << 0, 1, 0, 0, -k / mt, -(ct + c) / mt, k / mt, c / mt, 0, 0, 0, 1, k / mp, c / mp, -k / mp, -c / mp;
  B << 0, 1 / mt, 0, 0;
  Eigen::MatrixXd F, G;
  zoh_discretize(A, B, cfg.h_s, F, G);

  for (const bool with_ff : {false, true}) {
    const Reference ref = generate_reference(default_task(), cfg.h_s);
    const std::vector<double> f =
        with_ff ? rigid_body_feedforward(ref, ct, mt + mp) : std::vector<double>(ref.size(), 0.0);
    const FlexibleTrial tr = run_flexible_trial(cfg, ref, f);
    Pid pid(cfg.pid, cfg.h_s);
    Eigen::Vector4d x = Eigen::Vector4d::Zero();
    double err_y = 0.0, err_z = 0.0, err_u = 0.0, defl = 0.0;
    for (std::size_t i = 0; i < ref.size(); ++i) {
      const double u = pid.update(x(0) - ref.r_m[i]) + f[i];
      err_y = std::max(err_y, std::fabs(tr.y_true_m[i] - x(0)));
      err_z = std::max(err_z, std::fabs(tr.z_true_m[i] - x(2)));
      err_u = std::max(err_u, std::fabs(tr.u_n[i] - u));
      defl = std::max(defl, std::fabs(x(0) - x(2)));
      x = F * x + G * u;
    }
    std::printf("[ measured ] ODE vs exact ZOH two-mass loop, default task, %s: max |dy| %.3e m, max |dz| %.3e m, "
                "max |du| %.3e N; max deflection %.3e m\n",
                with_ff ? "f = c_t r' + M r''" : "f = 0", err_y, err_z, err_u, defl);
    EXPECT_LT(err_y, 2e-4 * defl);
    EXPECT_LT(err_z, 2e-4 * defl);
    // No noise: the measured encoder is the true table.
    EXPECT_EQ(tr.y_m, tr.y_true_m);
  }
}

TEST(FlexibleTrial, DeterministicForASeedAndNoiseAsConfigured) {
  FlexibleMachineConfig cfg;
  cfg.seed = 7;
  const Reference ref = generate_reference(second_task(), cfg.h_s);
  const std::vector<double> f(ref.size(), 0.0);
  const FlexibleTrial a = run_flexible_trial(cfg, ref, f);
  const FlexibleTrial b = run_flexible_trial(cfg, ref, f);
  EXPECT_EQ(a.y_m, b.y_m);
  EXPECT_EQ(a.acc_m_per_s2, b.acc_m_per_s2);
  EXPECT_EQ(a.u_n, b.u_n);
  EXPECT_EQ(a.z_true_m, b.z_true_m);
  const FlexibleTrial c = run_flexible_trial(cfg, ref, f, 8);
  EXPECT_NE(a.y_m, c.y_m);

  std::vector<double> ny, na;
  for (std::size_t i = 1; i < a.size(); ++i) {
    ny.push_back(a.y_m[i] - a.y_true_m[i]);
    na.push_back(a.acc_m_per_s2[i] - a.acc_true_m_per_s2[i]);
  }
  const double sy = stddev(ny), sa = stddev(na);
  std::printf("[ measured ] sensor noise over %zu samples: encoder %.3f nm (5), accelerometer %.4f m/s^2 (0.01)\n",
              ny.size(), sy * 1e9, sa);
  EXPECT_NEAR(sy, 5e-9, 0.05 * 5e-9);
  EXPECT_NEAR(sa, 0.01, 0.05 * 0.01);

  cfg.sensors.encoder_resolution_m = 1e-9;
  const FlexibleTrial q = run_flexible_trial(cfg, ref, f);
  double off_grid = 0.0;
  for (const double y : q.y_m) off_grid = std::max(off_grid, std::fabs(y / 1e-9 - std::round(y / 1e-9)));
  EXPECT_LT(off_grid, 1e-6);
}

// ---------------------------------------------------------------------------
// Reference tasks

TEST(Reference, DerivativesConsistentAndEndsAtRest) {
  const double h = 125e-6;
  for (const ReferenceTask& task : {default_task(), second_task()}) {
    SCOPED_TRACE(task.name);
    const Reference ref = generate_reference(task, h);
    double j_max = 0.0, a_max = 0.0, total = task.start_m;
    for (const MoveSegment& m : task.moves) {
      j_max = std::max(j_max, m.j_max_m_per_s3);
      a_max = std::max(a_max, m.a_max_m_per_s2);
      total += m.distance_m;
    }
    ASSERT_EQ(ref.move_start_s.size(), task.moves.size());
    double e_v = 0.0, e_a = 0.0, e_aa = 0.0, e_j = 0.0, a_seen = 0.0;
    for (std::size_t k = 1; k + 1 < ref.size(); ++k) {
      EXPECT_DOUBLE_EQ(ref.t_s[k], static_cast<double>(k) * h);
      const double v_num = (ref.r_m[k + 1] - ref.r_m[k - 1]) / (2.0 * h);
      const double a_num = (ref.v_m_per_s[k + 1] - ref.v_m_per_s[k - 1]) / (2.0 * h);
      const double a_num2 = (ref.r_m[k + 1] - 2.0 * ref.r_m[k] + ref.r_m[k - 1]) / (h * h);
      const double j_num = (ref.a_m_per_s2[k + 1] - ref.a_m_per_s2[k - 1]) / (2.0 * h);
      e_v = std::max(e_v, std::fabs(v_num - ref.v_m_per_s[k]));
      e_a = std::max(e_a, std::fabs(a_num - ref.a_m_per_s2[k]));
      e_aa = std::max(e_aa, std::fabs(a_num2 - ref.a_m_per_s2[k]));
      e_j = std::max(e_j, std::fabs(j_num - ref.j_m_per_s3[k]));
      a_seen = std::max(a_seen, std::fabs(ref.a_m_per_s2[k]));
    }
    // Cubic pieces: central differences are exact up to h^2 j / 6 (velocity)
    // and to a jerk step over one sample (acceleration).
    std::printf("[ measured ] %s: N = %zu (%.4f s), max |dr/dt - r'| %.2e m/s, max |dr'/dt - r''| %.2e m/s^2, "
                "max |d2r/dt2 - r''| %.2e m/s^2, peak |r''| %.1f m/s^2\n",
                task.name.c_str(), ref.size(), ref.t_s.back(), e_v, e_a, e_aa, a_seen);
    EXPECT_LT(e_v, h * h * j_max / 6.0 + 1e-12);
    EXPECT_LT(e_a, j_max * h + 1e-9);
    EXPECT_LT(e_aa, j_max * h + 1e-6);
    EXPECT_LT(e_j, 2.0 * j_max / h);  // jerk steps: one sample
    EXPECT_LE(a_seen, a_max * (1.0 + 1e-12));
    // Starts and ends at rest.
    EXPECT_EQ(ref.r_m.front(), task.start_m);
    EXPECT_EQ(ref.v_m_per_s.front(), 0.0);
    EXPECT_NEAR(ref.r_m.back(), total, 1e-15);
    EXPECT_EQ(ref.v_m_per_s.back(), 0.0);
    EXPECT_EQ(ref.a_m_per_s2.back(), 0.0);
    EXPECT_GE(ref.t_s.back(), ref.move_end_s.back() + task.moves.back().dwell_s - 1e-12);
    // At rest at the end of every move.
    for (std::size_t i = 0; i < task.moves.size(); ++i) {
      const std::size_t k = static_cast<std::size_t>(std::ceil(ref.move_end_s[i] / h));
      EXPECT_EQ(ref.v_m_per_s[k], 0.0) << i;
      EXPECT_EQ(ref.a_m_per_s2[k], 0.0) << i;
    }
  }
}

// ---------------------------------------------------------------------------
// Multisine and estimator

TEST(Frf, MultisineIsFlatPeriodicAndSeeded) {
  MultisineParams p;
  const Multisine ms = design_multisine(p);
  ASSERT_FALSE(ms.bins.empty());
  EXPECT_GE(ms.f_hz.front(), p.f_min_hz - 1e-9);
  EXPECT_LE(ms.f_hz.back(), p.f_max_hz + 1e-9);
  for (std::size_t i = 1; i < ms.bins.size(); ++i) EXPECT_GT(ms.bins[i], ms.bins[i - 1]);
  EXPECT_NEAR(rms(ms.period), p.rms_n, 1e-9 * p.rms_n);
  // Flat: the DFT magnitude of every excited line is A N / 2; nothing elsewhere.
  const int n = p.period_samples;
  double worst = 0.0, leak = 0.0;
  std::size_t next = 0;
  for (int k = 1; k < n / 2; ++k) {
    Complex X(0.0, 0.0);
    for (int t = 0; t < n; ++t) X += ms.period[static_cast<std::size_t>(t)] * std::polar(1.0, -2.0 * kPi * k * t / n);
    if (next < ms.bins.size() && ms.bins[next] == k) {
      worst = std::max(worst, std::fabs(std::abs(X) / (0.5 * n * ms.amplitude_n) - 1.0));
      ++next;
    } else {
      leak = std::max(leak, std::abs(X) / (0.5 * n * ms.amplitude_n));
    }
  }
  std::printf("[ measured ] multisine: %zu lines %.0f-%.0f Hz, amplitude %.4f N, crest factor %.2f, flatness %.1e, "
              "leak %.1e\n",
              ms.bins.size(), ms.f_hz.front(), ms.f_hz.back(), ms.amplitude_n, ms.crest_factor, worst, leak);
  EXPECT_LT(worst, 1e-10);
  EXPECT_LT(leak, 1e-10);
  EXPECT_EQ(design_multisine(p).period, ms.period);
  p.seed = 2;
  EXPECT_NE(design_multisine(p).period, ms.period);
  const std::vector<double> sig = ms.signal();
  ASSERT_EQ(sig.size(), p.total_samples());
  EXPECT_EQ(sig[static_cast<std::size_t>(3 * n + 17)], ms.period[17]);
}

// A known discrete system (no ODE): b/a with a lightly damped pair and a
// real pole, driven by the periodic multisine; after the transient periods
// Y/U is its frequency response to rounding.
TEST(Frf, RecoversAKnownDiscreteSystem) {
  const double h = 125e-6;
  const double r = 0.995, th = 2.0 * kPi * 170.0 * h;  // pole pair at 170 Hz, |p| = 0.995
  TransferFunction tf;
  tf.b = {0.0, 1e-3, 2e-3, -5e-4};
  tf.a = poly_mul({1.0, -2.0 * r * std::cos(th), r * r}, {1.0, -0.9});
  MultisineParams p;
  p.sample_period_s = h;
  p.transient_periods = 2;
  p.periods = 4;
  const Multisine ms = design_multisine(p);
  const std::vector<double> u = ms.signal();
  const std::vector<double> y = lfilter(tf, u);
  const Frf frf = estimate_frf(ms, u, y);
  double worst = 0.0, worst_std = 0.0, worst_coh = 0.0;
  for (std::size_t i = 0; i < frf.size(); ++i) {
    const Complex exact = discrete_response(tf, frf.f_hz[i], h);
    worst = std::max(worst, std::abs(frf.h[i] / exact - 1.0));
    worst_std = std::max(worst_std, frf.std_rel[i]);
    worst_coh = std::max(worst_coh, 1.0 - frf.coherence[i]);
  }
  std::printf("[ measured ] multisine FRF of a known discrete system, %zu lines: max |H / H_exact - 1| = %.2e, "
              "max std_rel %.1e, max 1 - coherence %.1e\n",
              frf.size(), worst, worst_std, worst_coh);
  EXPECT_LT(worst, 1e-6);
  EXPECT_LT(worst_std, 1e-6);
  EXPECT_LT(worst_coh, 1e-9);
}

// ---------------------------------------------------------------------------
// Exact ZOH discretisation

// References for the default two-mass model at h = 125 us:
//  - exact: 50-digit mpmath, expm of the physical [A B; 0 0] h, characteristic
//    polynomial from the eigenvalues, numerator from the Markov parameters;
//  - SciPy 1.10 scipy.signal.cont2discrete((num, den), h, method='zoh')
//    (tf2ss -> expm -> ss2tf, whose poly(A - B C) - poly(A) loses ~4 digits
//    of the 1e-9-scaled numerator: up to 6.7e-4 off the exact response near
//    Nyquist, 3.7e-6 below 100 Hz).
TEST(Zoh, MatchesTheExactDiscretisationAndScipy) {
  const double h = 125e-6;
  const TwoMassParams p;
  struct Case {
    const char* name;
    ContinuousTf g;
    std::vector<double> exact_b, exact_a, scipy_b, scipy_a;
  };
  const std::vector<double> exact_a = {1.0, -3.9756404468112089262, 5.9444489081287571398, -3.9619570400644766934,
                                       0.99314857874692847981};
  const std::vector<double> scipy_a = {1.0, -3.9756404468112083, 5.944448908128756, -3.9619570400644757,
                                       0.9931485787469283};
  const std::vector<Case> cases = {
      {"P^y", p.encoder_tf(),
       {0.0, 1.9515885436841877532e-9, -1.9126977967366040638e-9, -1.9187943331931480699e-9,
        1.9406403344043379068e-9},
       exact_a,
       {0.0, 1.9515877802689374e-09, -1.9126957795378985e-09, -1.918796233013609e-09, 1.940640870223831e-09},
       scipy_a},
      {"P^z", p.poi_tf(),
       {0.0, 5.7849175202735653085e-12, 3.7561200319129993082e-11, 1.8098551187126380115e-11,
        -7.0792086775641213247e-13},
       exact_a,
       {0.0, 5.7833737798773655e-12, 3.7564618082797097e-11, 1.809574712297035e-11, -7.072120666862247e-13},
       scipy_a},
  };
  for (const Case& c : cases) {
    const TransferFunction d = zoh_c2d(c.g, h);
    ASSERT_EQ(d.b.size(), c.exact_b.size());
    ASSERT_EQ(d.a.size(), c.exact_a.size());
    double eb = 0.0, ea = 0.0;
    const double sb = max_abs(c.exact_b);
    for (std::size_t i = 0; i < d.b.size(); ++i) {
      eb = std::max(eb, std::fabs(d.b[i] - c.exact_b[i]) / sb);
      ea = std::max(ea, std::fabs(d.a[i] - c.exact_a[i]));
    }
    const TransferFunction sc{c.scipy_b, c.scipy_a}, ex{c.exact_b, c.exact_a};
    double r_exact = 0.0, r_scipy = 0.0;
    for (int i = 0; i <= 200; ++i) {
      const double f = std::pow(10.0, 3.6 * i / 200.0);  // 1 Hz .. 3981 Hz
      const Complex ours = discrete_response(d, f, h);
      r_exact = std::max(r_exact, std::abs(ours / discrete_response(ex, f, h) - 1.0));
      r_scipy = std::max(r_scipy, std::abs(ours / discrete_response(sc, f, h) - 1.0));
    }
    std::printf("[ measured ] zoh_c2d %s: coefficients vs 50-digit exact: num %.1e (of max), den %.1e; response "
                "1 Hz-4 kHz vs exact %.1e, vs scipy cont2discrete %.1e (scipy's own error)\n",
                c.name, eb, ea, r_exact, r_scipy);
    EXPECT_LT(eb, 1e-12);
    EXPECT_LT(ea, 1e-13);
    // The z^-1 form is ill-conditioned near z = 1 (at 1 Hz the denominator is
    // ~1e-10 of its coefficients): rounding the exact coefficients to double
    // alone moves the response by ~1e-8 there.
    EXPECT_LT(r_exact, 1e-6);
    EXPECT_LT(r_scipy, 1e-3);
  }
  // A static gain, a pure double integrator (exact: h^2/2 (1 + z^-1) / (1 - z^-1)^2), a proper lead.
  const TransferFunction k = zoh_c2d(ContinuousTf{{3.0}, {2.0}}, h);
  EXPECT_EQ(k.b, std::vector<double>{1.5});
  const TransferFunction di = zoh_c2d(ContinuousTf{{1.0}, {1.0, 0.0, 0.0}}, h);
  ASSERT_EQ(di.b.size(), 3u);
  EXPECT_NEAR(di.b[1], 0.5 * h * h, 1e-15 * h * h);
  EXPECT_NEAR(di.b[2], 0.5 * h * h, 1e-15 * h * h);
  EXPECT_EQ(di.a, (std::vector<double>{1.0, -2.0, 1.0}));
  const TransferFunction lead = zoh_c2d(ContinuousTf{{2.0, 10.0}, {1.0, 100.0}}, h);
  const double e = std::exp(-100.0 * h);
  // (2 s + 10) / (s + 100) = 2 - 190 / (s + 100): b0 = 2, pole e^{-100 h}, gain 0.1 at DC.
  EXPECT_NEAR(lead.a[1], -e, 1e-15);
  EXPECT_NEAR(lead.b[0], 2.0, 1e-14);
  EXPECT_NEAR((lead.b[0] + lead.b[1]) / (1.0 + lead.a[1]), 0.1, 1e-12);
}

// ---------------------------------------------------------------------------
// FRFs measured on the ODE machine

// The noise-free ODE machine's own FRF error (see the noise-free figures).
constexpr double kOdeFloor = 3e-3;

struct Comparison {
  double worst = 0.0;       // max |measured / analytic - 1|
  double worst_bound = 0.0; // max |measured / analytic - 1| / (4 std_rel + kOdeFloor)
  double f_worst = 0.0;
};

Comparison compare(const Frf& m, const TransferFunction& analytic, double h) {
  Comparison c;
  for (std::size_t i = 0; i < m.size(); ++i) {
    const double e = std::abs(m.h[i] / discrete_response(analytic, m.f_hz[i], h) - 1.0);
    if (e > c.worst) {
      c.worst = e;
      c.f_worst = m.f_hz[i];
    }
    c.worst_bound = std::max(c.worst_bound, e / (4.0 * m.std_rel[i] + kOdeFloor));
  }
  return c;
}

TEST(FlexibleFrf, MeasuredFrfsMatchTheAnalyticTwoMassResponses) {
  const double h = 125e-6;
  const TwoMassParams truth = two_mass_params(FlexibleMachineConfig().table);
  const TransferFunction py = zoh_c2d(truth.encoder_tf(), h);
  const TransferFunction pz = zoh_c2d(truth.poi_tf(), h);
  const TransferFunction az = zoh_c2d_mean_acceleration(truth.poi_tf(), h);
  for (const bool noisy : {false, true}) {
    const FlexibleFrfMeasurement& m = noisy ? noisy_measurement() : clean_measurement();
    const Comparison cy = compare(m.encoder, py, h), ca = compare(m.accelerometer, az, h);
    const Comparison cz = compare(m.poi, pz, h), ct = compare(m.poi_true, pz, h);
    double cz500 = 0.0;
    for (std::size_t i = 0; i < m.poi.size(); ++i)
      if (m.poi.f_hz[i] <= 500.0)
        cz500 = std::max(cz500, std::abs(m.poi.h[i] / discrete_response(pz, m.poi.f_hz[i], h) - 1.0));
    std::printf("[ measured ] FRF vs analytic two-mass, %s, %zu lines %.0f-%.0f Hz: P^y (encoder) %.2e at %.0f Hz; "
                "A/U (accelerometer) %.2e at %.0f Hz; P^z from the accelerometer %.2e at %.0f Hz (%.2e up to 500 Hz); "
                "P^z from the true POI %.2e\n",
                noisy ? "default noise (5 nm, 0.01 m/s^2)" : "noise-free", m.encoder.size(), m.encoder.f_hz.front(),
                m.encoder.f_hz.back(), cy.worst, cy.f_worst, ca.worst, ca.f_worst, cz.worst, cz.f_worst, cz500,
                ct.worst);
    if (!noisy) {
      // What is left is the ODE's own accuracy and, for P^z from the
      // accelerometer, the first-order alias approximation (~2 (f h)^2).
      EXPECT_LT(cy.worst, 2e-3);
      EXPECT_LT(ca.worst, 2e-3);
      EXPECT_LT(ct.worst, 2e-3);
      EXPECT_LT(cz500, 0.01);
      EXPECT_LT(cz.worst, 0.04);
    } else {
      std::printf("[ measured ] noisy FRF error / (4 std_rel + %.0e), max over lines: P^y %.2f, A/U %.2f\n",
                  kOdeFloor, cy.worst_bound, ca.worst_bound);
      // Every line within 4 of its own standard deviations (std_rel) plus the
      // ODE's floor; P^y within 3 % everywhere, P^z from the accelerometer
      // within 4 % wherever its noise figure is below 1 %.
      EXPECT_LT(cy.worst, 0.03);
      EXPECT_LT(cy.worst_bound, 1.0);
      EXPECT_LT(ca.worst_bound, 1.0);
      for (std::size_t i = 0; i < m.poi.size(); ++i) {
        if (m.accelerometer.std_rel[i] > 0.01 || m.poi.f_hz[i] > 500.0) continue;
        EXPECT_LT(std::abs(m.poi.h[i] / discrete_response(pz, m.poi.f_hz[i], h) - 1.0), 0.04) << m.poi.f_hz[i];
      }
    }
  }
}

// ---------------------------------------------------------------------------
// Fits

void print_decades(const char* what, const std::vector<DecadeError>& v) {
  for (const DecadeError& e : v)
    std::printf("[ measured ]   %-40s %5.0f-%-5.0f Hz %3zu lines: rms %.2e max %.2e\n", what, e.f_lo_hz, e.f_hi_hz,
                e.lines, e.rms_rel, e.max_rel);
}

TEST(FlexibleFit, TwoMassFitMatchesTheMeasuredFrfsAndRecoversTheParameters) {
  const double h = 125e-6;
  const FlexibleFrfMeasurement& m = noisy_measurement();
  const TwoMassFit& fit = noisy_fit();
  const std::size_t L = m.encoder.size();
  std::vector<Complex> py(L), az(L), pz(L), py_true(L), pz_true(L);
  const TwoMassParams truth = two_mass_params(FlexibleMachineConfig().table);
  const TransferFunction ty = zoh_c2d(truth.encoder_tf(), h), tz = zoh_c2d(truth.poi_tf(), h);
  for (std::size_t i = 0; i < L; ++i) {
    const double f = m.encoder.f_hz[i];
    py[i] = discrete_response(fit.encoder_z, f, h);
    az[i] = discrete_response(fit.accelerometer_z, f, h);
    pz[i] = discrete_response(fit.poi_z, f, h);
    py_true[i] = discrete_response(ty, f, h);
    pz_true[i] = discrete_response(tz, f, h);
  }
  const std::vector<DecadeError> ey = fit_errors(m.encoder.f_hz, m.encoder.h, py);
  const std::vector<DecadeError> ea = fit_errors(m.accelerometer.f_hz, m.accelerometer.h, az);
  const std::vector<DecadeError> my = fit_errors(m.encoder.f_hz, py_true, py);
  const std::vector<DecadeError> mz = fit_errors(m.encoder.f_hz, pz_true, pz);
  std::printf("[ measured ] two-mass fit, default noise: cost %.3g after %d LM iterations; relative errors per "
              "decade:\n",
              fit.cost, fit.lm_iterations);
  print_decades("fitted P^y vs measured Y/U", ey);
  print_decades("fitted A/U vs measured A/U", ea);
  print_decades("fitted P^y vs true P^y (check only)", my);
  print_decades("fitted P^z vs true P^z (check only)", mz);
  for (const DecadeError& e : ey) EXPECT_LT(e.max_rel, 0.02) << e.f_lo_hz;
  for (const DecadeError& e : ea) EXPECT_LT(e.rms_rel, e.f_lo_hz < 10.0 ? 0.08 : 0.02) << e.f_lo_hz;
  for (const DecadeError& e : my) EXPECT_LT(e.max_rel, 0.01) << e.f_lo_hz;
  for (const DecadeError& e : mz) EXPECT_LT(e.max_rel, 0.01) << e.f_lo_hz;

  // Parameters against the simulator's, as a check only (the fit reads the FRFs alone).
  const TwoMassParams& p = fit.params;
  const TwoMassParams& lin = fit.linear_params;
  // The README's claim: masses and stiffness within 0.004 %, the dampings
  // (which the FRF shows only near the resonance and at low frequency, where
  // the multisine's lines are few) within 0.25 %.  The measurement is seeded,
  // so these are fixed numbers, not draws; each limit is about 2.5x its
  // measured error (measured: m_t +0.003 %, c_t +0.247 %, m_p +0.001 %,
  // k +0.004 %, c -0.014 %, f_r +0.001 %), tight enough that a fit that lost
  // a digit fails.
  struct Row {
    const char* name;
    double fitted, linear, truth, limit;
  };
  const Row rows[] = {{"table_mass_kg", p.table_mass_kg, lin.table_mass_kg, truth.table_mass_kg, 1e-4},
                      {"table_damping_n_s_per_m", p.table_damping_n_s_per_m, lin.table_damping_n_s_per_m,
                       truth.table_damping_n_s_per_m, 6e-3},
                      {"poi_mass_kg", p.poi_mass_kg, lin.poi_mass_kg, truth.poi_mass_kg, 1e-4},
                      {"poi_stiffness_n_per_m", p.poi_stiffness_n_per_m, lin.poi_stiffness_n_per_m,
                       truth.poi_stiffness_n_per_m, 1e-4},
                      {"poi_damping_n_s_per_m", p.poi_damping_n_s_per_m, lin.poi_damping_n_s_per_m,
                       truth.poi_damping_n_s_per_m, 4e-4},
                      {"resonance_hz", p.resonance_hz(), lin.resonance_hz(), truth.resonance_hz(), 3e-5}};
  for (const Row& r : rows) {
    std::printf("[ measured ]   %-24s fitted %.6g (%+.4f %%), linear step %.6g (%+.2f %%), true %.6g\n", r.name,
                r.fitted, 100.0 * (r.fitted / r.truth - 1.0), r.linear, 100.0 * (r.linear / r.truth - 1.0), r.truth);
    EXPECT_NEAR(r.fitted / r.truth, 1.0, r.limit) << r.name;
  }

  // Noise-free: the fit is limited by the ODE only.
  const FlexibleFrfMeasurement& c = clean_measurement();
  const TwoMassFit cf = fit_two_mass(c.encoder, c.accelerometer, h);
  double worst = 0.0;
  for (const Row& r : {Row{"m_t", cf.params.table_mass_kg, 0, truth.table_mass_kg, 0},
                       Row{"c_t", cf.params.table_damping_n_s_per_m, 0, truth.table_damping_n_s_per_m, 0},
                       Row{"m_p", cf.params.poi_mass_kg, 0, truth.poi_mass_kg, 0},
                       Row{"k", cf.params.poi_stiffness_n_per_m, 0, truth.poi_stiffness_n_per_m, 0},
                       Row{"c", cf.params.poi_damping_n_s_per_m, 0, truth.poi_damping_n_s_per_m, 0}})
    worst = std::max(worst, std::fabs(r.fitted / r.truth - 1.0));
  std::printf("[ measured ] two-mass fit, noise-free: worst parameter error %.2e\n", worst);
  EXPECT_LT(worst, 4e-4);  // measured 1.35e-4 (the ODE's discretisation), about 3x
}

TEST(FlexibleFit, GenericRationalFitOfTheMeasuredEncoderFrf) {
  const double h = 125e-6;
  const FlexibleFrfMeasurement& m = noisy_measurement();
  std::vector<Complex> cont(m.encoder.size());
  std::vector<double> w(m.encoder.size());
  for (std::size_t i = 0; i < cont.size(); ++i) {
    cont[i] = m.encoder.h[i] / zoh_kernel(m.encoder.f_hz[i], h);
    w[i] = 1.0 / (m.encoder.std_rel[i] * m.encoder.std_rel[i] + 1e-4);
  }
  RationalFitOptions o;  // N order 2, D order 3, one integrator: the two-mass structure
  const ContinuousTf g = fit_rational(m.encoder.f_hz, cont, w, o);
  const TransferFunction gz = zoh_c2d(g, h);
  std::vector<Complex> fitted(cont.size());
  for (std::size_t i = 0; i < cont.size(); ++i) fitted[i] = discrete_response(gz, m.encoder.f_hz[i], h);
  const std::vector<DecadeError> e = fit_errors(m.encoder.f_hz, m.encoder.h, fitted);
  std::printf("[ measured ] generic Sanathanan-Koerner fit of P^y (orders 2/3 + integrator): high-frequency mass "
              "den[0]/num[0] = %.5g kg (4)\n",
              g.den[0] / g.num[0]);
  print_decades("rational P^y vs measured Y/U", e);
  for (const DecadeError& d : e) EXPECT_LT(d.max_rel, 0.02) << d.f_lo_hz;
  EXPECT_NEAR(g.den[0] / g.num[0], 4.0, 0.08);

  // On an exact rational FRF the fit is exact.
  const TwoMassParams truth;
  const ContinuousTf t = truth.poi_tf();
  std::vector<Complex> hz(m.encoder.size());
  for (std::size_t i = 0; i < hz.size(); ++i) hz[i] = t.response(m.encoder.f_hz[i]);
  RationalFitOptions oz;
  oz.num_order = 1;
  const ContinuousTf gzf = fit_rational(m.encoder.f_hz, hz, {}, oz);
  double worst = 0.0;
  for (std::size_t i = 0; i < hz.size(); ++i) worst = std::max(worst, std::abs(gzf.response(m.encoder.f_hz[i]) / hz[i] - 1.0));
  std::printf("[ measured ] generic fit of the exact P^z(jw): max relative error %.1e\n", worst);
  EXPECT_LT(worst, 1e-8);
}

// ---------------------------------------------------------------------------
// The loop and the point of the seed

TEST(FlexibleLoop, MarginsOnTheTrueAndTheFittedPlant) {
  const FlexibleMachineConfig cfg;
  const TransferFunction py = zoh_c2d(two_mass_params(cfg.table).encoder_tf(), cfg.h_s);
  for (const bool fitted : {false, true}) {
    const LoopMargins m = loop_margins(fitted ? noisy_fit().encoder_z : py, cfg.pid, cfg.h_s);
    std::printf("[ measured ] loop on the %s P^y: crossover %.1f Hz, phase margin %.1f deg, gain margin %.1f dB at "
                "%.0f Hz, gain reduction margin %.1f dB at %.1f Hz, max |S| %.3f at %.1f Hz, closed-loop spectral "
                "radius %.6f\n",
                fitted ? "fitted" : "true", m.crossover_hz, m.phase_margin_deg, m.gain_margin_db,
                m.phase_crossover_hz, m.lower_gain_margin_db, m.lower_phase_crossover_hz, m.max_sensitivity,
                m.max_sensitivity_hz, m.closed_loop_spectral_radius);
    EXPECT_TRUE(m.stable);
    EXPECT_GT(m.phase_margin_deg, 45.0);
    EXPECT_GT(m.gain_margin_db, 20.0);
    EXPECT_GT(m.lower_gain_margin_db, 10.0);
    EXPECT_LT(m.max_sensitivity, 1.5);
    EXPECT_GT(m.crossover_hz, 30.0);
    EXPECT_LT(m.crossover_hz, 0.5 * cfg.table.resonance_hz());
  }
  // The Pid's discrete law is pid_controller: responses agree.
  Pid pid(cfg.pid, cfg.h_s);
  const TransferFunction c = pid_controller(cfg.pid, cfg.h_s);
  std::vector<double> e(200);
  for (std::size_t i = 0; i < e.size(); ++i) e[i] = std::sin(0.05 * static_cast<double>(i)) * 1e-6;
  const std::vector<double> uc = lfilter(c, e);
  double worst = 0.0;
  for (std::size_t i = 0; i < e.size(); ++i) worst = std::max(worst, std::fabs(pid.update(-e[i]) - uc[i]));
  EXPECT_LT(worst, 1e-9 * max_abs(uc));
}

TEST(FlexibleTrial, PoiErrorIsClearlyLargerThanTheEncoderError) {
  const FlexibleMachineConfig cfg;
  const TwoMassParams& fp = noisy_fit().params;
  for (const ReferenceTask& task : {default_task(), second_task()}) {
    const Reference ref = generate_reference(task, cfg.h_s);
    const std::vector<double> ff =
        rigid_body_feedforward(ref, fp.table_damping_n_s_per_m, fp.total_mass_kg());
    for (const bool with_ff : {false, true}) {
      const FlexibleTrial tr = run_flexible_trial(cfg, ref, with_ff ? ff : std::vector<double>(ref.size(), 0.0));
      std::vector<double> ey_true(tr.size());
      for (std::size_t i = 0; i < tr.size(); ++i) ey_true[i] = tr.r_m[i] - tr.y_true_m[i];
      const double ey_max = max_abs(ey_true), ez_max = max_abs(tr.ez_true_m);
      std::printf("[ measured ] %s, %s: e^y max %.3f um rms %.3f um; e^z max %.3f um rms %.3f um (ratio %.1f); "
                  "measured e^y rms %.3f um; peak |u| %.1f N\n",
                  task.name.c_str(), with_ff ? "f = c_t r' + (m_t + m_p) r'' (fitted)" : "f = 0", ey_max * 1e6,
                  rms(ey_true) * 1e6, ez_max * 1e6, rms(tr.ez_true_m) * 1e6, ez_max / ey_max, rms(tr.ey_m) * 1e6,
                  max_abs(tr.u_n));
      // Over the last 10 ms of the final dwell: the POI still rings (2.1 %
      // damping: a 45 ms decay time) while the encoder is nearly at rest.
      const std::size_t tail = static_cast<std::size_t>(0.01 / cfg.h_s);
      const std::vector<double> ey_end(ey_true.end() - static_cast<std::ptrdiff_t>(tail), ey_true.end());
      const std::vector<double> ez_end(tr.ez_true_m.end() - static_cast<std::ptrdiff_t>(tail), tr.ez_true_m.end());
      std::printf("[ measured ]   last 10 ms: max |e^y| %.3f um, max |e^z| %.3f um\n", max_abs(ey_end) * 1e6,
                  max_abs(ez_end) * 1e6);
      if (with_ff) {
        EXPECT_GT(ez_max, 5.0 * ey_max);
        EXPECT_GT(rms(tr.ez_true_m), 3.0 * rms(ey_true));
        EXPECT_GT(max_abs(ez_end), 3.0 * max_abs(ey_end));
      }
    }
  }
}

// ---------------------------------------------------------------------------
// Config files

TEST(FlexibleConfig, ShippedMachineFileHoldsTheDefaults) {
  const FlexibleSetup s = load_flexible_setup(kConfigDir + "/flexible_machine.yaml");
  const FlexibleMachineConfig d;
  EXPECT_EQ(s.machine.h_s, d.h_s);
  EXPECT_EQ(s.machine.seed, d.seed);
  EXPECT_EQ(s.machine.table.table.mass_kg, d.table.table.mass_kg);
  EXPECT_EQ(s.machine.table.table.damping_n_s_per_m, d.table.table.damping_n_s_per_m);
  EXPECT_EQ(s.machine.table.poi_mass_kg, d.table.poi_mass_kg);
  EXPECT_EQ(s.machine.table.poi_stiffness_n_per_m, d.table.poi_stiffness_n_per_m);
  EXPECT_EQ(s.machine.table.poi_damping_n_s_per_m, d.table.poi_damping_n_s_per_m);
  EXPECT_EQ(s.machine.table.substeps, d.table.substeps);
  EXPECT_TRUE(s.machine.table.flexible);
  EXPECT_EQ(s.machine.pid.kp_n_per_m, d.pid.kp_n_per_m);
  EXPECT_EQ(s.machine.pid.ki_n_per_m_s, d.pid.ki_n_per_m_s);
  EXPECT_EQ(s.machine.pid.kd_n_s_per_m, d.pid.kd_n_s_per_m);
  EXPECT_NEAR(s.machine.pid.derivative_tau_s, d.pid.derivative_tau_s, 1e-18);
  EXPECT_NEAR(s.machine.sensors.sigma_encoder_m, d.sensors.sigma_encoder_m, 1e-22);
  EXPECT_EQ(s.machine.sensors.sigma_accelerometer_m_per_s2, d.sensors.sigma_accelerometer_m_per_s2);
  for (const auto& pair : {std::make_pair(s.task, default_task()), std::make_pair(s.second_task, second_task())}) {
    const ReferenceTask &a = pair.first, &b = pair.second;
    EXPECT_EQ(a.name, b.name);
    ASSERT_EQ(a.moves.size(), b.moves.size());
    EXPECT_NEAR(a.lead_in_s, b.lead_in_s, 1e-15);
    for (std::size_t i = 0; i < a.moves.size(); ++i) {
      EXPECT_NEAR(a.moves[i].distance_m, b.moves[i].distance_m, 1e-15);
      EXPECT_EQ(a.moves[i].a_max_m_per_s2, b.moves[i].a_max_m_per_s2);
      EXPECT_EQ(a.moves[i].j_max_m_per_s3, b.moves[i].j_max_m_per_s3);
      EXPECT_EQ(a.moves[i].v_max_m_per_s, b.moves[i].v_max_m_per_s);
      EXPECT_NEAR(a.moves[i].dwell_s, b.moves[i].dwell_s, 1e-15);
    }
  }
  const MultisineParams m = default_multisine(d);
  EXPECT_EQ(s.identification.period_samples, m.period_samples);
  EXPECT_EQ(s.identification.f_min_hz, m.f_min_hz);
  EXPECT_EQ(s.identification.f_max_hz, m.f_max_hz);
  EXPECT_EQ(s.identification.lines_per_decade, m.lines_per_decade);
  EXPECT_EQ(s.identification.rms_n, m.rms_n);
  EXPECT_EQ(s.identification.periods, m.periods);
  EXPECT_EQ(s.identification.transient_periods, m.transient_periods);
  EXPECT_EQ(s.identification.sample_period_s, d.h_s);
}

// config/flexible_models.yaml is what poi_identify writes for the shipped
// machine file: the same experiment and fit reproduce its models.
TEST(FlexibleConfig, ShippedModelsFileIsUpToDate) {
  const FlexibleModels f = load_flexible_models(kConfigDir + "/flexible_models.yaml");
  const TwoMassFit& fit = noisy_fit();
  EXPECT_EQ(f.h_s, 125e-6);
  ASSERT_EQ(f.encoder.b.size(), fit.encoder_z.b.size());
  ASSERT_EQ(f.poi.a.size(), fit.poi_z.a.size());
  // Tolerances well above rounding (another libm may move the last digits of
  // the experiment and so the optimiser's stopping point) and far below any
  // change of the machine, the sensors or the experiment (>= 1e-4).
  const double sb = max_abs(fit.encoder_z.b), sz = max_abs(fit.poi_z.b);
  for (std::size_t i = 0; i < f.encoder.b.size(); ++i) {
    EXPECT_NEAR(f.encoder.b[i], fit.encoder_z.b[i], 1e-6 * sb) << i;
    EXPECT_NEAR(f.encoder.a[i], fit.encoder_z.a[i], 1e-9) << i;
    EXPECT_NEAR(f.poi.b[i], fit.poi_z.b[i], 1e-6 * sz) << i;
    EXPECT_NEAR(f.poi.a[i], fit.poi_z.a[i], 1e-9) << i;
  }
  const TwoMassParams &a = f.continuous, &b = fit.params;
  for (const auto& pr : {std::make_pair(a.table_mass_kg, b.table_mass_kg),
                         std::make_pair(a.table_damping_n_s_per_m, b.table_damping_n_s_per_m),
                         std::make_pair(a.poi_mass_kg, b.poi_mass_kg),
                         std::make_pair(a.poi_stiffness_n_per_m, b.poi_stiffness_n_per_m),
                         std::make_pair(a.poi_damping_n_s_per_m, b.poi_damping_n_s_per_m)})
    EXPECT_NEAR(pr.first / pr.second, 1.0, 1e-6);
  EXPECT_FALSE(f.encoder_fit_error.empty());
  EXPECT_FALSE(f.poi_fit_error.empty());
}

TEST(FlexibleConfig, ModelsFileRoundTripsExactly) {
  const TwoMassFit& fit = noisy_fit();
  FlexibleModels m;
  m.h_s = fit.h_s;
  m.encoder = fit.encoder_z;
  m.poi = fit.poi_z;
  m.continuous = fit.params;
  m.encoder_fit_error = {DecadeError{1.0, 10.0, 4, 1.25e-3, 2.5e-3}};
  const std::string text = flexible_models_yaml(m, {"header line", ""});
  EXPECT_EQ(text.rfind("# header line\n#\nmodels:\n", 0), 0u) << text.substr(0, 60);
  const FlexibleModels r = parse_flexible_models(text, "roundtrip.yaml");
  EXPECT_EQ(r.h_s, m.h_s);
  EXPECT_EQ(r.encoder.b, m.encoder.b);
  EXPECT_EQ(r.encoder.a, m.encoder.a);
  EXPECT_EQ(r.poi.b, m.poi.b);
  EXPECT_EQ(r.poi.a, m.poi.a);
  EXPECT_EQ(r.continuous.table_mass_kg, m.continuous.table_mass_kg);
  EXPECT_EQ(r.continuous.poi_damping_n_s_per_m, m.continuous.poi_damping_n_s_per_m);
  ASSERT_EQ(r.encoder_fit_error.size(), 1u);
  EXPECT_EQ(r.encoder_fit_error[0].lines, 4u);
  EXPECT_EQ(r.encoder_fit_error[0].max_rel, 2.5e-3);
  EXPECT_TRUE(r.poi_fit_error.empty());

  // Bad models files name the key.
  auto models_error = [](const std::string& yaml) -> std::string {
    try {
      parse_flexible_models(yaml, "m.yaml");
    } catch (const ConfigError& e) {
      return e.what();
    }
    ADD_FAILURE() << "accepted:\n" << yaml;
    return "";
  };
  expect_contains(models_error("models:\n  h_s: 0.000125\n  encoder: {num: [0, 1]}\n"), "models.encoder.den");
  expect_contains(models_error("models:\n  h_s: -1\n"), "models.h_s = -1");
  expect_contains(models_error("other: 1\n"), "models");
}

TEST(FlexibleConfig, BadValuesNameTheKey) {
  expect_contains(setup_error("table:\n  poi_stiffness_n_per_m: -5\n"), "table.poi_stiffness_n_per_m = -5: must lie in");
  expect_contains(setup_error("table:\n  masss_kg: 4\n"), "unknown key 'table.masss_kg'");
  expect_contains(setup_error("sensors:\n  sigma_encoder_nm: five\n"), "sensors.sigma_encoder_nm = 'five'");
  expect_contains(setup_error("controller:\n  output_min_n: 5\n  output_max_n: 1\n"),
                  "controller.output_max_n = 1: must be > controller.output_min_n");
  expect_contains(setup_error("identification:\n  f_max_hz: 5000\n"), "identification.f_max_hz = 5000");
  expect_contains(setup_error("identification:\n  periods: 2.5\n"), "identification.periods = 2.5: must be a whole");
  expect_contains(setup_error("h_ms: 0\n"), "h_ms = 0");
  expect_contains(setup_error("tasks:\n  default:\n    moves:\n      - {distance_mm: 1}\n"
                              "      - {distance_mm: 1, a_max_m_per_s2: 0}\n"),
                  "tasks.default.moves[1].a_max_m_per_s2 = 0");
  expect_contains(setup_error("tasks:\n  second:\n    moves: []\n"), "tasks.second.moves");
  expect_contains(setup_error("tasks:\n  default:\n    moves:\n      - {v_max_m_per_s: 1}\n"),
                  "tasks.default.moves[0].distance_mm: missing");
  expect_contains(setup_error("tasks:\n  third: {}\n"), "unknown key 'tasks.third'");
  expect_contains(setup_error("table: [1, 2]\n"), "table: must be a mapping");
  expect_contains(setup_error("table: {\n"), "test.yaml: not valid YAML");
  EXPECT_THROW(load_flexible_setup(kConfigDir + "/does_not_exist.yaml"), std::runtime_error);

  // The structs' own validate() names the field too.
  FlexibleMachineConfig c;
  c.table.flexible = false;
  try {
    c.validate();
    ADD_FAILURE() << "rigid table accepted";
  } catch (const ConfigError& e) {
    expect_contains(e.what(), "machine.table.flexible");
  }
  MultisineParams p;
  p.f_max_hz = 4000.0;
  try {
    p.validate();
    ADD_FAILURE() << "f_max at Nyquist accepted";
  } catch (const ConfigError& e) {
    expect_contains(e.what(), "multisine.f_max_hz = 4000");
  }
  const FlexibleMachineConfig ok;
  const Reference ref = generate_reference(default_task(), ok.h_s);
  try {
    run_flexible_trial(ok, ref, std::vector<double>(3, 0.0));
    ADD_FAILURE() << "short feedforward accepted";
  } catch (const ConfigError& e) {
    expect_contains(e.what(), "f (length) = 3");
  }
  ReferenceTask t = default_task();
  t.moves[2].dwell_s = -1.0;
  try {
    generate_reference(t, ok.h_s);
    ADD_FAILURE() << "negative dwell accepted";
  } catch (const ConfigError& e) {
    expect_contains(e.what(), "task.moves[2].dwell_s = -1");
  }
}

}  // namespace
}  // namespace poi_motion
