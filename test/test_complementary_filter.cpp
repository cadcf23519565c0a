// Tests for the zero-phase complementary filter of seed 001 (section 3.1,
// Appendix B) and its Butterworth / zero-phase building blocks: SciPy
// reference values, the pair summing to one (in time and in frequency), zero
// phase, the reconstruction of a point of interest from an encoder that misses
// a vibration and a biased accelerometer, and the refusal of bad parameters
// and non-finite input.  The full SciPy cross-check is
// test/test_complementary_scipy.py.
#include "poi_motion/estimation/complementary_filter.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "poi_motion/validation.hpp"

namespace poi_motion {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::vector<double> random_signal(std::size_t n, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<double> x(n);
  double walk = 0.0;
  for (double& v : x) {
    walk += 0.05 * g(rng);
    v = g(rng) + walk;
  }
  return x;
}

double max_abs(const std::vector<double>& x) {
  double m = 0.0;
  for (double v : x) m = std::max(m, std::fabs(v));
  return m;
}

double rms(const std::vector<double>& a, const std::vector<double>& b, std::size_t from = 0,
           std::size_t to = std::numeric_limits<std::size_t>::max()) {
  to = std::min(to, a.size());
  double s = 0.0;
  for (std::size_t i = from; i < to; ++i) s += (a[i] - b[i]) * (a[i] - b[i]);
  return std::sqrt(s / static_cast<double>(to - from));
}

double max_err(const std::vector<double>& a, const std::vector<double>& b) {
  double m = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) m = std::max(m, std::fabs(a[i] - b[i]));
  return m;
}

template <typename F>
std::string config_error_message(F&& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "<no ConfigError>";
}

// ---------------------------------------------------------------------------
// SciPy 1.10 reference values (scipy.signal.butter / sosfiltfilt, printed %.17g).

TEST(Butterworth, SosMatchesScipyLowPass) {
  // butter(3, 137, 'low', output='sos', fs=8000)
  const Sos ref = {{0.00014023187594629225, 0.00028046375189258449, 0.00014023187594629225, 1,
                    -0.89780015805926117, 0},
                   {1, 1, 0, 1, -1.88710354996577, 0.89808062181115356}};
  const Sos got = butter_sos(3, 137.0, 8000.0, FilterBand::kLowPass);
  ASSERT_EQ(got.size(), ref.size());
  for (std::size_t s = 0; s < ref.size(); ++s) {
    for (std::size_t i = 0; i < 6; ++i) {
      EXPECT_NEAR(got[s][i], ref[s][i], 1e-12 * std::max(1e-3, std::fabs(ref[s][i])))
          << "section " << s << " coefficient " << i;
    }
  }
}

TEST(Butterworth, SosMatchesScipyHighPass) {
  // butter(4, 1000, 'high', output='sos', fs=8000)
  const Sos ref = {{0.34682180784693828, -0.69364361569387656, 0.34682180784693828, 1,
                    -0.8553979327751704, 0.20971535775655478},
                   {1, -2, 1, 1, -1.1130298541633479, 0.57406191508395454}};
  const Sos got = butter_sos(4, 1000.0, 8000.0, FilterBand::kHighPass);
  ASSERT_EQ(got.size(), ref.size());
  for (std::size_t s = 0; s < ref.size(); ++s) {
    for (std::size_t i = 0; i < 6; ++i) {
      EXPECT_NEAR(got[s][i], ref[s][i], 1e-12 * std::max(1.0, std::fabs(ref[s][i])));
    }
  }
}

TEST(Butterworth, BaMatchesScipy) {
  // butter(2, 20, 'low', fs=8000)
  const TransferFunction got = butter_ba(2, 20.0, 8000.0, FilterBand::kLowPass);
  const std::vector<double> b = {6.1006178758064257e-05, 0.00012201235751612851,
                                 6.1006178758064257e-05};
  const std::vector<double> a = {1, -1.9777864837767636, 0.97803050849179585};
  ASSERT_EQ(got.b.size(), 3u);
  ASSERT_EQ(got.a.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_NEAR(got.b[i], b[i], 1e-12 * b[i]);
    EXPECT_NEAR(got.a[i], a[i], 1e-12);
  }
}

TEST(ZeroPhase, SosfiltfiltMatchesScipy) {
  // x = sin(0.3 k) + 0.01 k^1.5, k = 0..39; sosfiltfilt(butter(3, 137, fs=8000), x)
  std::vector<double> x(40);
  for (std::size_t k = 0; k < x.size(); ++k) {
    const double kd = static_cast<double>(k);
    x[k] = std::sin(0.3 * kd) + 0.01 * std::pow(kd, 1.5);
  }
  const Sos sos = butter_sos(3, 137.0, 8000.0, FilterBand::kLowPass);
  EXPECT_EQ(sosfiltfilt_padlen(sos), 12u);
  const std::vector<double> y = sosfiltfilt(sos, x);
  const std::size_t idx[] = {0, 1, 17, 38, 39};
  const double ref[] = {-0.035111639009469661, -0.00016663059983740649, 0.80131369377657902,
                        1.5872276993832772, 1.5972566212171848};
  for (int i = 0; i < 5; ++i) EXPECT_NEAR(y[idx[i]], ref[i], 1e-10 * 1.6) << "sample " << idx[i];
}

TEST(ZeroPhase, SosfiltEqualsLfilterOfTheSameTransferFunction) {
  const Zpk zpk = butter_zpk(4, 300.0, 8000.0, FilterBand::kLowPass);
  const std::vector<double> x = random_signal(3000, 5);
  const std::vector<double> y_sos = sosfilt(zpk_to_sos(zpk), x);
  const std::vector<double> y_tf = lfilter(zpk_to_tf(zpk), x);
  EXPECT_LE(max_err(y_sos, y_tf), 1e-10 * max_abs(y_tf));
  // filtfilt and sosfiltfilt differ only by the padding length.
  const std::vector<double> z_sos = sosfiltfilt(zpk_to_sos(zpk), x);
  const std::vector<double> z_tf = filtfilt(zpk_to_tf(zpk), x);
  double interior = 0.0;
  for (std::size_t k = 500; k + 500 < x.size(); ++k) interior = std::max(interior, std::fabs(z_sos[k] - z_tf[k]));
  EXPECT_LE(interior, 1e-9 * max_abs(z_tf));
}

// ---------------------------------------------------------------------------
// The complementary pair.

ComplementaryFilterParams default_params() {
  ComplementaryFilterParams p;
  p.sample_period_s = 1.25e-4;  // 8 kHz
  p.order = 3;
  p.crossover_hz = 20.0;
  p.noise_order = 2;
  p.noise_cutoff_hz = 1000.0;
  return p;
}

// The closed-form digital Butterworth magnitudes (seed eq. B.1 with the
// bilinear prewarping), written here from the formula and not from the
// library's design: |L|^2 = 1 / (1 + w'^2n), |H|^2 = 1 / (1 + w'^-2n),
// w' = tan(pi f h) / tan(pi f_c h).
double closed_form_lp_power(double f_hz, double fc_hz, int order, double h) {
  const double w = std::tan(kPi * f_hz * h) / std::tan(kPi * fc_hz * h);
  return 1.0 / (1.0 + std::pow(w, 2.0 * order));
}
double closed_form_hp_power(double f_hz, double fc_hz, int order, double h) {
  if (f_hz == 0.0) return 0.0;
  const double w = std::tan(kPi * f_hz * h) / std::tan(kPi * fc_hz * h);
  return 1.0 / (1.0 + std::pow(w, -2.0 * order));
}

// Both halves of the pair, each measured on its own output, against the
// closed-form magnitudes; their sum is then one because the two formulas sum
// to one, not because high_pass is defined as x - low_pass.  A sum of three
// sines (below, at and above the cross-over) goes through each filter and the
// amplitude of each sine is fitted by least squares over the middle 2 s
// (the sines are orthogonal over a whole number of periods there).  The edge
// transients of the odd padding decay as exp(-2 pi f_c sin(pi / 2n) t), the
// slowest pole of order n = 10 in 0.1 s, so 3 s at each end leaves them below
// 1e-12 (with 0.5 s they were 1e-7 at n = 10).  What remains is rounding in
// 64000 samples of a 10-section cascade and in the fit: measured worst 6e-13
// over the orders (printed below); the limit 1e-11 is about 16x that.
TEST(ComplementaryPair, EachHalfHasTheClosedFormButterworthMagnitude) {
  const double h = 1.25e-4, fc = 20.0;
  const std::size_t n = 64000;  // 8 s
  const double freqs[] = {5.0, 20.0, 60.0};
  double worst = 0.0;
  for (int order : {1, 2, 3, 5, 8, 10}) {
    ComplementaryFilterParams p = default_params();
    p.order = order;
    const ComplementaryFilter cf(p);
    std::vector<double> x(n, 0.0);
    for (std::size_t k = 0; k < n; ++k) {
      for (double f : freqs) x[k] += std::sin(2.0 * kPi * f * h * static_cast<double>(k));
    }
    const std::vector<double> lp = cf.low_pass(x);
    const std::vector<double> hp = cf.high_pass(x);
    for (double f : freqs) {
      double amp[2];
      for (int which = 0; which < 2; ++which) {
        const std::vector<double>& y = which == 0 ? lp : hp;
        double c_sin = 0.0, c_cos = 0.0;
        for (std::size_t k = 24000; k < 40000; ++k) {
          const double ph = 2.0 * kPi * f * h * static_cast<double>(k);
          c_sin += y[k] * std::sin(ph);
          c_cos += y[k] * std::cos(ph);
        }
        amp[which] = std::hypot(c_sin, c_cos) * 2.0 / 16000.0;
      }
      const double want_lp = closed_form_lp_power(f, fc, order, h);
      const double want_hp = closed_form_hp_power(f, fc, order, h);
      EXPECT_NEAR(amp[0], want_lp, 1e-11) << "LP order " << order << " at " << f << " Hz";
      EXPECT_NEAR(amp[1], want_hp, 1e-11) << "HP order " << order << " at " << f << " Hz";
      EXPECT_NEAR(amp[0] + amp[1], 1.0, 2e-11) << "order " << order << " at " << f << " Hz";
      worst = std::max({worst, std::fabs(amp[0] - want_lp), std::fabs(amp[1] - want_hp)});
    }
  }
  std::printf("[ measured ] pair magnitudes against the closed form: worst %.2g\n", worst);
}

TEST(ComplementaryPair, ZeroPhaseButterworthPairIsPowerComplementary) {
  // Seed eq. B.2 for the digital pair: |L|^2 + |H|^2 = 1 at every frequency,
  // so HP_zp = 1 - |L|^2 is the zero-phase Butterworth high-pass.
  // Evaluated from rounded sos coefficients, the DC gain of a section with
  // poles at distance ~2 pi f_c / fs from z = 1 carries a rounding error of
  // ~eps (fs / (2 pi f_c))^2: 1e-12 holds for f_c / fs >= ~0.005, the
  // tolerance below grows as 1e-16 (fs / f_c)^2 under that (measured worst:
  // 2.9e-12 at 20 Hz / 8 kHz, 2.4e-9 at 0.5 Hz / 8 kHz, both at f = 0).
  const double fs = 8000.0;
  for (double fc : {0.5, 7.5, 20.0, 300.0, 3000.0}) {
    const double tol = std::max(1e-12, 1e-16 * (fs / fc) * (fs / fc));
    double worst = 0.0;
    for (int order = 1; order <= 10; ++order) {
      const Sos lo = butter_sos(order, fc, fs, FilterBand::kLowPass);
      const Sos hi = butter_sos(order, fc, fs, FilterBand::kHighPass);
      for (int i = 0; i <= 400; ++i) {
        const double f = 0.5 * fs * i / 400.0;
        const double sum = std::norm(sos_response(lo, f, fs)) + std::norm(sos_response(hi, f, fs));
        worst = std::max(worst, std::fabs(sum - 1.0));
      }
      // Half power at the cross-over.
      EXPECT_NEAR(std::norm(sos_response(lo, fc, fs)), 0.5, tol) << order << " " << fc;
    }
    EXPECT_LE(worst, tol) << "f_c = " << fc << " Hz";
    if (fc >= 300.0) {
      EXPECT_LE(worst, 1e-12) << "f_c = " << fc << " Hz";
    }
  }
  const ComplementaryFilter cf(default_params());
  for (double f : {0.0, 1.0, 20.0, 150.0, 3999.0}) {
    // Each gain on its own: against the closed-form magnitudes, and the
    // high-pass one against the response of the Butterworth high-pass design.
    EXPECT_NEAR(cf.low_pass_gain(f), closed_form_lp_power(f, 20.0, 3, 1.25e-4), 1e-12) << f;
    EXPECT_NEAR(cf.high_pass_gain(f), closed_form_hp_power(f, 20.0, 3, 1.25e-4), 1e-12) << f;
    const double hp = std::norm(sos_response(cf.high_pass_sos(), f, 8000.0));
    EXPECT_NEAR(cf.high_pass_gain(f), hp, 1e-12) << f;
  }
}

TEST(ComplementaryPair, ComplementEqualsButterworthHighPassAwayFromTheEnds) {
  const ComplementaryFilter cf(default_params());
  const std::vector<double> x = random_signal(16000, 9);
  const std::vector<double> hp = cf.high_pass(x);
  const std::vector<double> hp_seed = sosfiltfilt(cf.high_pass_sos(), x);
  double interior = 0.0;
  for (std::size_t k = 4000; k + 4000 < x.size(); ++k) interior = std::max(interior, std::fabs(hp[k] - hp_seed[k]));
  EXPECT_LE(interior, 1e-8 * max_abs(x));
}

TEST(ComplementaryPair, ZeroPhaseKeepsTheSinePhase) {
  const ComplementaryFilter cf(default_params());
  const double h = cf.params().sample_period_s;
  const std::size_t n = 16000;  // 2 s
  for (double f : {5.0, 20.0, 60.0}) {
    std::vector<double> x(n);
    for (std::size_t k = 0; k < n; ++k) x[k] = std::sin(2.0 * kPi * f * h * static_cast<double>(k));
    const std::vector<double> lp = cf.low_pass(x);
    const std::vector<double> hp = cf.high_pass(x);
    for (int which = 0; which < 2; ++which) {
      const std::vector<double>& y = which == 0 ? lp : hp;
      // Least squares y ~ c sin + d cos on the middle second.
      double ss = 0, cc = 0, sc = 0, ys = 0, yc = 0;
      for (std::size_t k = n / 4; k < 3 * n / 4; ++k) {
        const double w = 2.0 * kPi * f * h * static_cast<double>(k);
        const double s = std::sin(w), c = std::cos(w);
        ss += s * s;
        cc += c * c;
        sc += s * c;
        ys += y[k] * s;
        yc += y[k] * c;
      }
      const double det = ss * cc - sc * sc;
      const double c_sin = (ys * cc - yc * sc) / det;
      const double d_cos = (yc * ss - ys * sc) / det;
      const double gain = which == 0 ? cf.low_pass_gain(f) : cf.high_pass_gain(f);
      EXPECT_NEAR(std::atan2(d_cos, c_sin), 0.0, 1e-8) << (which ? "HP " : "LP ") << f << " Hz";
      EXPECT_NEAR(std::hypot(c_sin, d_cos), gain, 1e-8) << (which ? "HP " : "LP ") << f << " Hz";
    }
  }
}

// ---------------------------------------------------------------------------
// Point-of-interest reconstruction.

struct Synthetic {
  std::vector<double> z_true, encoder, accelerometer, acc_true;
};

// A 5 mm cycloidal move of 0.3 s starting at 0.2 s; the point of interest
// additionally vibrates at 150 Hz (20 um, sin^2 envelope over 0.2..0.9 s) which
// the encoder does not see.  The accelerometer sees z'' with a bias of
// 0.02 m/s^2 and white noise of 0.05 m/s^2; the encoder has 10 nm noise.
Synthetic make_synthetic(double h, std::size_t n, unsigned seed) {
  const double d = 5e-3, t0 = 0.2, tm = 0.3;
  const double amp = 20e-6, fv = 150.0, tv0 = 0.2, tv = 0.7;
  const double bias = 0.02, sigma_a = 0.05, sigma_y = 10e-9;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  Synthetic s;
  for (std::size_t k = 0; k < n; ++k) {
    const double t = h * static_cast<double>(k);
    double r = 0.0, r_dd = 0.0;
    const double tau = (t - t0) / tm;
    if (tau >= 1.0) {
      r = d;
    } else if (tau > 0.0) {
      r = d * (tau - std::sin(2.0 * kPi * tau) / (2.0 * kPi));
      r_dd = d * 2.0 * kPi / (tm * tm) * std::sin(2.0 * kPi * tau);
    }
    double v = 0.0, v_dd = 0.0;
    const double th = kPi * (t - tv0) / tv;
    if (t > tv0 && t < tv0 + tv) {
      const double w = std::sin(th) * std::sin(th);
      const double w_d = kPi / tv * std::sin(2.0 * th);
      const double w_dd = 2.0 * (kPi / tv) * (kPi / tv) * std::cos(2.0 * th);
      const double om = 2.0 * kPi * fv;
      v = amp * w * std::sin(om * t);
      v_dd = amp * (w_dd * std::sin(om * t) + 2.0 * w_d * om * std::cos(om * t) -
                    w * om * om * std::sin(om * t));
    }
    s.z_true.push_back(r + v);
    s.acc_true.push_back(r_dd + v_dd);
    s.encoder.push_back(r + sigma_y * g(rng));
    s.accelerometer.push_back(r_dd + v_dd + bias + sigma_a * g(rng));
  }
  return s;
}

TEST(PointOfInterest, FusionBeatsEitherSensorAlone) {
  const ComplementaryFilterParams p = default_params();
  const std::size_t n = 8000;  // 1 s at 8 kHz
  const Synthetic s = make_synthetic(p.sample_period_s, n, 42);

  const ComplementaryFilter cf(p);
  const PoiEstimate est = cf.estimate(s.encoder, s.accelerometer);

  // Accelerometer alone: double integral from the true initial position and velocity.
  std::vector<double> acc_only = cf.double_integrate(s.accelerometer);
  for (double& v : acc_only) v += s.z_true[0];

  const double rms_enc = rms(s.encoder, s.z_true);
  const double rms_acc = rms(acc_only, s.z_true);
  const double rms_fused = rms(est.z_hat_m, s.z_true);
  const double max_fused = max_err(est.z_hat_m, s.z_true);
  const double rms_fused_interior = rms(est.z_hat_m, s.z_true, n / 10, n - n / 10);

  // The other drift treatments, and the seed's literal pair sosfiltfilt(L) + sosfiltfilt(H).
  ComplementaryFilterParams pf = p;
  pf.drift_removal = DriftRemoval::kFitToEncoder;
  const PoiEstimate est_fit = ComplementaryFilter(pf).estimate(s.encoder, s.accelerometer);
  const double rms_fit = rms(est_fit.z_hat_m, s.z_true);
  const double max_fit = max_err(est_fit.z_hat_m, s.z_true);
  ComplementaryFilterParams pn = p;
  pn.drift_removal = DriftRemoval::kNone;
  const double rms_none = rms(ComplementaryFilter(pn).estimate(s.encoder, s.accelerometer).z_hat_m, s.z_true);
  std::vector<double> seed_pair = sosfiltfilt(cf.high_pass_sos(), est.z_acc_m);
  for (std::size_t k = 0; k < n; ++k) seed_pair[k] += est.low_part_m[k];
  const double rms_seed_pair = rms(seed_pair, s.z_true);

  std::printf(
      "[ measured ] POI error (1 s at 8 kHz, f_c 20 Hz, n 3): RMS encoder alone %.3g um, "
      "accelerometer alone %.3g um, fused %.3g um (max %.3g um vs encoder max %.3g um, "
      "RMS 10-90%% of the trial %.3g um); drift removal fit_to_encoder RMS %.3g um (max %.3g um), "
      "none %.3g um; seed pair LP_zp + sosfiltfilt(H) %.3g um\n",
      rms_enc * 1e6, rms_acc * 1e6, rms_fused * 1e6, max_fused * 1e6,
      max_err(s.encoder, s.z_true) * 1e6, rms_fused_interior * 1e6, rms_fit * 1e6, max_fit * 1e6,
      rms_none * 1e6, rms_seed_pair * 1e6);

  EXPECT_LT(rms_fused, 0.05 * rms_enc);
  EXPECT_LT(rms_fused, 1e-3 * rms_acc);
  EXPECT_LT(max_fused, 0.1 * max_err(s.encoder, s.z_true));
  EXPECT_LT(rms_fused, 0.5e-6);
  EXPECT_LT(rms_fit, 0.1 * rms_enc);
  EXPECT_LT(rms_fused, 0.01 * rms_none);
  // The parts add up to the estimate and the pair sums to one on z_acc.
  for (std::size_t k = 0; k < n; k += 97) {
    EXPECT_DOUBLE_EQ(est.z_hat_m[k], est.low_part_m[k] + est.high_part_m[k]);
  }
}

TEST(PointOfInterest, NoNoiseLowPassIsAccepted) {
  ComplementaryFilterParams p = default_params();
  p.noise_order = 0;
  p.noise_cutoff_hz = std::numeric_limits<double>::quiet_NaN();  // ignored when off
  const ComplementaryFilter cf(p);
  EXPECT_TRUE(cf.noise_sos().empty());
  const Synthetic s = make_synthetic(p.sample_period_s, 8000, 3);
  const PoiEstimate est = cf.estimate(s.encoder, s.accelerometer);
  EXPECT_LT(rms(est.z_hat_m, s.z_true), 0.05 * rms(s.encoder, s.z_true));
}

TEST(PointOfInterest, TrialNotEndingAtRestNeedsFitToEncoder) {
  // Cut at 0.5 s, inside the vibration: the mean acceleration is no longer the
  // bias, so kRemoveMean fails and kFitToEncoder (no rest assumption) holds.
  ComplementaryFilterParams p = default_params();
  const Synthetic s = make_synthetic(p.sample_period_s, 4000, 3);
  const double rms_enc = rms(s.encoder, s.z_true);
  const double rms_mean = rms(ComplementaryFilter(p).estimate(s.encoder, s.accelerometer).z_hat_m, s.z_true);
  p.drift_removal = DriftRemoval::kFitToEncoder;
  const double rms_fit = rms(ComplementaryFilter(p).estimate(s.encoder, s.accelerometer).z_hat_m, s.z_true);
  std::printf("[ measured ] trial cut at 0.5 s: RMS encoder alone %.3g um, remove_mean %.3g um, "
              "fit_to_encoder %.3g um\n", rms_enc * 1e6, rms_mean * 1e6, rms_fit * 1e6);
  EXPECT_LT(rms_fit, 0.1 * rms_enc);
  EXPECT_GT(rms_mean, rms_fit);
}

TEST(PointOfInterest, DoubleIntegralIsExactForAQuadratic) {
  const ComplementaryFilter cf(default_params());
  const std::vector<double> a(1000, 3.0);  // z = 1.5 t^2
  const std::vector<double> z = cf.double_integrate(a);
  const double t = 999 * 1.25e-4;
  EXPECT_NEAR(z.back(), 1.5 * t * t, 1e-14);
}

// ---------------------------------------------------------------------------
// Refusals.

TEST(ComplementaryFilterParams, BadParametersNameTheField) {
  const auto msg = [](void (*edit)(ComplementaryFilterParams&)) {
    ComplementaryFilterParams p = default_params();
    edit(p);
    return config_error_message([&] { ComplementaryFilter cf(p); });
  };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  (void)nan;
  struct Case {
    void (*edit)(ComplementaryFilterParams&);
    const char* needle;
  };
  const Case cases[] = {
      {[](ComplementaryFilterParams& p) { p.order = 0; }, "complementary_filter.order = 0: must lie in [1, 10]"},
      {[](ComplementaryFilterParams& p) { p.order = 11; }, "complementary_filter.order = 11"},
      {[](ComplementaryFilterParams& p) { p.crossover_hz = 0.0; }, "complementary_filter.crossover_hz = 0: must lie in (0, "},
      {[](ComplementaryFilterParams& p) { p.crossover_hz = 4000.0; }, "complementary_filter.crossover_hz = 4000"},
      {[](ComplementaryFilterParams& p) { p.crossover_hz = -1.0; }, "complementary_filter.crossover_hz = -1"},
      {[](ComplementaryFilterParams& p) { p.crossover_hz = std::numeric_limits<double>::quiet_NaN(); },
       "complementary_filter.crossover_hz = nan"},
      {[](ComplementaryFilterParams& p) { p.sample_period_s = 0.0; }, "complementary_filter.sample_period_s = 0: must be finite and > 0"},
      {[](ComplementaryFilterParams& p) { p.sample_period_s = -1e-4; }, "complementary_filter.sample_period_s = -0.0001"},
      {[](ComplementaryFilterParams& p) { p.sample_period_s = std::numeric_limits<double>::infinity(); },
       "complementary_filter.sample_period_s = inf"},
      {[](ComplementaryFilterParams& p) { p.noise_cutoff_hz = 10.0; }, "complementary_filter.noise_cutoff_hz = 10: must lie in (crossover_hz"},
      {[](ComplementaryFilterParams& p) { p.noise_cutoff_hz = 4000.0; }, "complementary_filter.noise_cutoff_hz = 4000"},
      {[](ComplementaryFilterParams& p) { p.noise_order = -1; }, "complementary_filter.noise_order = -1: must lie in [0, 10]"},
      {[](ComplementaryFilterParams& p) { p.noise_order = 11; }, "complementary_filter.noise_order = 11"},
      {[](ComplementaryFilterParams& p) { p.drift_removal = static_cast<DriftRemoval>(7); },
       "complementary_filter.drift_removal = 7"},
  };
  for (const Case& c : cases) {
    const std::string m = msg(c.edit);
    EXPECT_NE(m.find(c.needle), std::string::npos) << "got: " << m << "\nwanted: " << c.needle;
  }
  EXPECT_NO_THROW(default_params().validate());
}

TEST(Butterworth, BadDesignArgumentsNameTheField) {
  EXPECT_NE(config_error_message([] { butter_sos(3, 4000.0, 8000.0, FilterBand::kLowPass); })
                .find("butter.cutoff_hz = 4000: must lie in (0, fs/2) = (0, 4000)"),
            std::string::npos);
  EXPECT_NE(config_error_message([] { butter_sos(0, 10.0, 8000.0, FilterBand::kLowPass); })
                .find("butter.order = 0"),
            std::string::npos);
  EXPECT_NE(config_error_message([] { butter_ba(2, 10.0, -1.0, FilterBand::kHighPass); })
                .find("butter.fs_hz = -1"),
            std::string::npos);
  Sos bad = butter_sos(2, 10.0, 8000.0, FilterBand::kLowPass);
  bad[0][3] = 2.0;
  EXPECT_NE(config_error_message([&] { sosfilt(bad, std::vector<double>(10, 1.0)); })
                .find("sos[0][3] = 2: must be 1"),
            std::string::npos);
}

TEST(ComplementaryFilterInput, NonFiniteSamplesAreRefusedWithTheirIndex) {
  const ComplementaryFilter cf(default_params());
  const Synthetic s = make_synthetic(1.25e-4, 2000, 1);
  std::vector<double> acc = s.accelerometer;
  acc[17] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(config_error_message([&] { cf.estimate(s.encoder, acc); }),
            "accelerometer_m_per_s2[17] = nan: must be a finite number");
  std::vector<double> enc = s.encoder;
  enc[1999] = -std::numeric_limits<double>::infinity();
  EXPECT_EQ(config_error_message([&] { cf.estimate(enc, s.accelerometer); }),
            "encoder_m[1999] = -inf: must be a finite number");
  std::vector<double> x = random_signal(100, 2);
  x[3] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(config_error_message([&] { cf.low_pass(x); }), "x[3] = nan: must be a finite number");
  EXPECT_EQ(config_error_message([&] { sosfiltfilt(cf.low_pass_sos(), x, "signal"); }),
            "signal[3] = nan: must be a finite number");
}

TEST(ComplementaryFilterInput, LengthsAreChecked) {
  const ComplementaryFilter cf(default_params());
  EXPECT_NE(config_error_message([&] {
              cf.estimate(std::vector<double>(100, 0.0), std::vector<double>(99, 0.0));
            }).find("accelerometer_m_per_s2.size = 99: must equal encoder_m.size = 100"),
            std::string::npos);
  const std::size_t m = cf.min_samples();
  EXPECT_EQ(m, 13u);  // order 3: padlen 12; noise order 2: padlen 9
  EXPECT_NE(config_error_message([&] {
              cf.estimate(std::vector<double>(m - 1, 0.0), std::vector<double>(m - 1, 0.0));
            }).find("encoder_m.size = 12: must be at least 13 samples"),
            std::string::npos);
  EXPECT_NO_THROW(cf.estimate(std::vector<double>(m, 1.0), std::vector<double>(m, 0.0)));
  // SciPy: "The length of the input vector x must be greater than padlen".
  const Sos sos = cf.low_pass_sos();
  EXPECT_NE(config_error_message([&] { sosfiltfilt(sos, std::vector<double>(12, 1.0)); })
                .find("x.size = 12: must be greater than the padding length 12 of sosfiltfilt"),
            std::string::npos);
  EXPECT_EQ(sosfiltfilt(sos, std::vector<double>(13, 1.0)).size(), 13u);
}

}  // namespace
}  // namespace poi_motion
