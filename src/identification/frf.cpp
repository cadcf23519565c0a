// Frequency-response identification: multisine, FRF estimate, exact ZOH
// discretisation, two-mass and generic rational fits, loop margins (see
// include/poi_motion/identification/frf.hpp for the equations).
#include "poi_motion/identification/frf.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "poi_motion/model.hpp"
#include "poi_motion/statistics.hpp"
#include "poi_motion/validation.hpp"

namespace poi_motion {
namespace {

using Complex = std::complex<double>;
using CVec = std::vector<Complex>;

constexpr double kPi = 3.14159265358979323846;
const Complex kJ(0.0, 1.0);

//! Horner evaluation of descending coefficients at x.
Complex polyval_desc(const std::vector<double>& c, Complex x) {
  Complex acc(0.0, 0.0);
  for (const double v : c) acc = acc * x + v;
  return acc;
}

//! Ascending-coefficient product of two polynomials.
std::vector<double> conv(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.empty() || b.empty()) return {};
  std::vector<double> out(a.size() + b.size() - 1, 0.0);
  for (std::size_t i = 0; i < a.size(); ++i)
    for (std::size_t j = 0; j < b.size(); ++j) out[i + j] += a[i] * b[j];
  return out;
}

//! Expands prod_i (1 - r_i x) (ascending in x); real part (roots in conjugate pairs).
std::vector<double> expand_reciprocal(const CVec& roots) {
  CVec c{Complex(1.0, 0.0)};
  for (const Complex& r : roots) {
    CVec next(c.size() + 1, Complex(0.0, 0.0));
    for (std::size_t i = 0; i < c.size(); ++i) {
      next[i] += c[i];
      next[i + 1] -= r * c[i];
    }
    c.swap(next);
  }
  std::vector<double> out(c.size());
  for (std::size_t i = 0; i < c.size(); ++i) out[i] = c[i].real();
  return out;
}

void require_same_size(const std::string& field, std::size_t n, std::size_t expected) {
  require(n == expected, field + " (length)", static_cast<double>(n),
          "must equal " + std::to_string(expected));
}

//! Cosine / sine tables of exp(-j 2 pi m / N), m = 0..N-1.
void twiddles(int n, std::vector<double>& c, std::vector<double>& s) {
  c.resize(static_cast<std::size_t>(n));
  s.resize(static_cast<std::size_t>(n));
  for (int m = 0; m < n; ++m) {
    const double th = 2.0 * kPi * static_cast<double>(m) / static_cast<double>(n);
    c[static_cast<std::size_t>(m)] = std::cos(th);
    s[static_cast<std::size_t>(m)] = std::sin(th);
  }
}

}  // namespace

// ---------------------------------------------------------------------------
// Excitation

void MultisineParams::validate(const std::string& prefix) const {
  const std::string p = prefix + ".";
  require_positive(p + "sample_period_s", sample_period_s);
  require_in_range(p + "period_samples", period_samples, 16.0, 1e7);
  const double df = resolution_hz();
  const double nyquist = 0.5 / sample_period_s;
  require(std::isfinite(f_min_hz) && f_min_hz >= df * (1.0 - 1e-12), p + "f_min_hz", f_min_hz,
          "must be >= the resolution 1 / (N h) = " + format_value(df) + " Hz");
  require(std::isfinite(f_max_hz) && f_max_hz >= f_min_hz && f_max_hz < nyquist, p + "f_max_hz", f_max_hz,
          "must lie in [f_min_hz = " + format_value(f_min_hz) + ", 1 / (2 h) = " + format_value(nyquist) + ")");
  require_non_negative(p + "lines_per_decade", lines_per_decade);
  require_positive(p + "rms_n", rms_n);
  require_in_range(p + "transient_periods", transient_periods, 0.0, 1000.0);
  require_in_range(p + "periods", periods, 1.0, 10000.0);
  require(static_cast<double>(total_samples()) <= 1e9, p + "periods", periods,
          "gives more than 1e9 samples ((transient_periods + periods) period_samples)");
  // At least one grid line in [f_min, f_max].
  const double k_lo = std::ceil(f_min_hz / df - 1e-9), k_hi = std::floor(f_max_hz / df + 1e-9);
  require(k_hi >= k_lo, p + "f_max_hz", f_max_hz,
          "the band [f_min_hz, f_max_hz] holds no line of the grid k / (N h), resolution " + format_value(df) + " Hz");
}

double MultisineParams::resolution_hz() const {
  return 1.0 / (static_cast<double>(period_samples) * sample_period_s);
}

std::size_t MultisineParams::total_samples() const {
  return static_cast<std::size_t>(std::max(0, transient_periods) + std::max(0, periods)) *
         static_cast<std::size_t>(std::max(0, period_samples));
}

std::vector<double> Multisine::signal() const {
  const std::size_t reps = static_cast<std::size_t>(params.transient_periods + params.periods);
  std::vector<double> out;
  out.reserve(reps * period.size());
  for (std::size_t r = 0; r < reps; ++r) out.insert(out.end(), period.begin(), period.end());
  return out;
}

Multisine design_multisine(const MultisineParams& params) {
  params.validate("multisine");
  Multisine ms;
  ms.params = params;
  const int n = params.period_samples;
  const double df = params.resolution_hz();
  const long k_lo = std::max(1L, static_cast<long>(std::ceil(params.f_min_hz / df - 1e-9)));
  const long k_hi = static_cast<long>(std::floor(params.f_max_hz / df + 1e-9));
  if (params.lines_per_decade <= 0.0) {
    for (long k = k_lo; k <= k_hi; ++k) ms.bins.push_back(static_cast<int>(k));
  } else {
    const double ratio = std::pow(10.0, 1.0 / params.lines_per_decade);
    for (long k = k_lo; k <= k_hi;) {
      ms.bins.push_back(static_cast<int>(k));
      k = std::max(k + 1, static_cast<long>(std::llround(static_cast<double>(k) * ratio)));
    }
  }
  Rng rng(params.seed);
  for (const int k : ms.bins) {
    ms.f_hz.push_back(k * df);
    ms.phase_rad.push_back(2.0 * kPi * rng.uniform());
  }
  // Flat spectrum: the lines are orthogonal over a period, so the RMS is A sqrt(L / 2).
  ms.amplitude_n = params.rms_n / std::sqrt(0.5 * static_cast<double>(ms.bins.size()));
  std::vector<double> c, s;
  twiddles(n, c, s);
  ms.period.assign(static_cast<std::size_t>(n), 0.0);
  for (std::size_t i = 0; i < ms.bins.size(); ++i) {
    const double cp = std::cos(ms.phase_rad[i]), sp = std::sin(ms.phase_rad[i]);
    const long long k = ms.bins[i];
    for (int t = 0; t < n; ++t) {
      const std::size_t m = static_cast<std::size_t>((k * t) % n);
      // cos(theta_m + phi) with theta_m = 2 pi k t / N.
      ms.period[static_cast<std::size_t>(t)] += ms.amplitude_n * (c[m] * cp - s[m] * sp);
    }
  }
  double peak = 0.0, sq = 0.0;
  for (const double v : ms.period) {
    peak = std::max(peak, std::fabs(v));
    sq += v * v;
  }
  ms.crest_factor = peak / std::sqrt(sq / static_cast<double>(n));
  return ms;
}

// ---------------------------------------------------------------------------
// Nonparametric estimate

Frf estimate_frf(const Multisine& ms, const std::vector<double>& input, const std::vector<double>& output,
                 const std::string& name) {
  const MultisineParams& p = ms.params;
  const std::size_t need = p.total_samples();
  require(input.size() >= need, "input (length)", static_cast<double>(input.size()),
          "must be >= (transient_periods + periods) period_samples = " + std::to_string(need));
  require(output.size() >= need, name + " (length)", static_cast<double>(output.size()),
          "must be >= (transient_periods + periods) period_samples = " + std::to_string(need));
  require_finite_signal("input", input);
  require_finite_signal(name, output);

  const int n = p.period_samples;
  const int np = p.periods;
  std::vector<double> c, s;
  twiddles(n, c, s);
  Frf out;
  for (std::size_t i = 0; i < ms.bins.size(); ++i) {
    const long long k = ms.bins[i];
    CVec u(static_cast<std::size_t>(np)), y(static_cast<std::size_t>(np));
    for (int q = 0; q < np; ++q) {
      const std::size_t off = static_cast<std::size_t>(p.transient_periods + q) * static_cast<std::size_t>(n);
      double ur = 0.0, ui = 0.0, yr = 0.0, yi = 0.0;
      for (int t = 0; t < n; ++t) {
        const std::size_t m = static_cast<std::size_t>((k * t) % n);
        const double xu = input[off + static_cast<std::size_t>(t)], xy = output[off + static_cast<std::size_t>(t)];
        ur += xu * c[m];
        ui -= xu * s[m];
        yr += xy * c[m];
        yi -= xy * s[m];
      }
      u[static_cast<std::size_t>(q)] = Complex(ur, ui);
      y[static_cast<std::size_t>(q)] = Complex(yr, yi);
    }
    Complex um(0.0, 0.0), ym(0.0, 0.0);
    for (int q = 0; q < np; ++q) {
      um += u[static_cast<std::size_t>(q)];
      ym += y[static_cast<std::size_t>(q)];
    }
    um /= static_cast<double>(np);
    ym /= static_cast<double>(np);
    require(std::abs(um) > 0.0, "input at " + format_value(ms.f_hz[i]) + " Hz (|U|)", 0.0,
            "the excited line must reach the input");
    const Complex hh = ym / um;
    double coh = 1.0, std_rel = 0.0;
    if (np >= 2) {
      double vu = 0.0, vy = 0.0, suu = 0.0, syy = 0.0;
      Complex cyu(0.0, 0.0), syu(0.0, 0.0);
      for (int q = 0; q < np; ++q) {
        const Complex du = u[static_cast<std::size_t>(q)] - um, dy = y[static_cast<std::size_t>(q)] - ym;
        vu += std::norm(du);
        vy += std::norm(dy);
        cyu += dy * std::conj(du);
        suu += std::norm(u[static_cast<std::size_t>(q)]);
        syy += std::norm(y[static_cast<std::size_t>(q)]);
        syu += y[static_cast<std::size_t>(q)] * std::conj(u[static_cast<std::size_t>(q)]);
      }
      const double dof = static_cast<double>(np - 1);
      vu /= dof;
      vy /= dof;
      cyu /= dof;
      const double var_rel = (vy / std::norm(ym) + vu / std::norm(um) -
                              2.0 * (cyu / (ym * std::conj(um))).real()) /
                             static_cast<double>(np);
      std_rel = std::sqrt(std::max(0.0, var_rel));
      coh = (suu > 0.0 && syy > 0.0) ? std::norm(syu) / (suu * syy) : 0.0;
    }
    out.f_hz.push_back(ms.f_hz[i]);
    out.h.push_back(hh);
    out.coherence.push_back(std::min(1.0, coh));
    out.std_rel.push_back(std_rel);
  }
  return out;
}

std::complex<double> zoh_kernel(double f_hz, double h_s) {
  const double x = 2.0 * kPi * f_hz * h_s;
  if (x == 0.0) return Complex(1.0, 0.0);
  // (1 - e^{-jx}) / (jx) = e^{-jx/2} sin(x/2) / (x/2).
  return std::polar(std::sin(0.5 * x) / (0.5 * x), -0.5 * x);
}

Frf accelerometer_to_position(const Frf& accelerometer, double h_s) {
  require_positive("h_s", h_s);
  Frf out = accelerometer;
  for (std::size_t i = 0; i < out.size(); ++i) {
    const double w = 2.0 * kPi * out.f_hz[i];
    require(w > 0.0, "accelerometer.f_hz[" + std::to_string(i) + "]", out.f_hz[i], "must be > 0");
    const Complex one_minus = 1.0 - std::polar(1.0, -w * h_s);
    out.h[i] = accelerometer.h[i] * h_s / (kJ * w * one_minus);
  }
  return out;
}

// ---------------------------------------------------------------------------
// Continuous models

void ContinuousTf::validate(const std::string& prefix) const {
  if (num.empty()) throw ConfigError(prefix + ".num: must have at least one coefficient");
  if (den.empty()) throw ConfigError(prefix + ".den: must have at least one coefficient");
  for (std::size_t i = 0; i < num.size(); ++i) require_finite(prefix + ".num[" + std::to_string(i) + "]", num[i]);
  for (std::size_t i = 0; i < den.size(); ++i) require_finite(prefix + ".den[" + std::to_string(i) + "]", den[i]);
  require(den[0] != 0.0, prefix + ".den[0]", den[0], "must be != 0 (leading coefficient)");
  require(num.size() <= den.size(), prefix + ".num (length)", static_cast<double>(num.size()),
          "must be <= den length " + std::to_string(den.size()) + " (proper)");
}

std::complex<double> ContinuousTf::response(double f_hz) const {
  const Complex s(0.0, 2.0 * kPi * f_hz);
  return polyval_desc(num, s) / polyval_desc(den, s);
}

std::complex<double> discrete_response(const TransferFunction& tf, double f_hz, double h_s) {
  return tf_response(tf, f_hz, 1.0 / h_s);
}

std::vector<std::complex<double>> polynomial_roots(const std::vector<double>& ascending) {
  std::vector<double> c = ascending;
  while (!c.empty() && c.back() == 0.0) c.pop_back();
  std::vector<std::complex<double>> roots;
  std::size_t zeros = 0;
  while (zeros < c.size() && c[zeros] == 0.0) ++zeros;
  for (std::size_t i = 0; i < zeros; ++i) roots.emplace_back(0.0, 0.0);
  c.erase(c.begin(), c.begin() + static_cast<std::ptrdiff_t>(zeros));
  if (c.size() <= 1) return roots;
  const Eigen::Index n = static_cast<Eigen::Index>(c.size() - 1);
  Eigen::MatrixXd comp = Eigen::MatrixXd::Zero(n, n);
  for (Eigen::Index j = 0; j < n; ++j) comp(0, j) = -c[static_cast<std::size_t>(n - 1 - j)] / c.back();
  for (Eigen::Index i = 1; i < n; ++i) comp(i, i - 1) = 1.0;
  Eigen::EigenSolver<Eigen::MatrixXd> es(comp, false);
  if (es.info() != Eigen::Success) throw std::runtime_error("polynomial_roots: eigenvalue solver failed");
  for (Eigen::Index i = 0; i < n; ++i) roots.push_back(es.eigenvalues()(i));
  return roots;
}

TransferFunction zoh_c2d(const ContinuousTf& g_in, double h_s) {
  g_in.validate("tf");
  require_positive("h_s", h_s);
  std::vector<double> num = g_in.num, den = g_in.den;
  // Cancel exact common factors s.
  while (num.size() > 1 && den.size() > 1 && num.back() == 0.0 && den.back() == 0.0) {
    num.pop_back();
    den.pop_back();
  }
  const std::size_t n = den.size() - 1;  // order
  // Normalise den to monic and pad num to n + 1 (descending).
  const double d0 = den[0];
  std::vector<double> d(n + 1), b(n + 1, 0.0);
  for (std::size_t i = 0; i <= n; ++i) d[i] = den[i] / d0;
  for (std::size_t i = 0; i < num.size(); ++i) b[n + 1 - num.size() + i] = num[i] / d0;
  if (n == 0) return TransferFunction{{b[0]}, {1.0}};
  // Time normalised by h: s' = s h, coefficient i (of s'^{n-i}) times h^i.
  std::vector<double> dh(n + 1), bh(n + 1);
  double hp = 1.0;
  for (std::size_t i = 0; i <= n; ++i) {
    dh[i] = d[i] * hp;
    bh[i] = b[i] * hp;
    hp *= h_s;
  }
  // Controllable canonical form (scipy.signal.tf2ss) of the normalised system.
  const Eigen::Index ni = static_cast<Eigen::Index>(n);
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(ni, ni), B = Eigen::MatrixXd::Zero(ni, 1);
  Eigen::RowVectorXd C(ni);
  for (Eigen::Index j = 0; j < ni; ++j) {
    A(0, j) = -dh[static_cast<std::size_t>(j) + 1];
    C(j) = bh[static_cast<std::size_t>(j) + 1] - bh[0] * dh[static_cast<std::size_t>(j) + 1];
  }
  for (Eigen::Index i = 1; i < ni; ++i) A(i, i - 1) = 1.0;
  B(0, 0) = 1.0;
  Eigen::MatrixXd F, G;
  zoh_discretize(A, B, 1.0, F, G);

  // Poles: exact integrators (trailing zeros of d) and the roots of the rest,
  // already in units of 1/h; discrete poles e^{p h}.
  std::size_t q = 0;
  while (q < n && d[n - q] == 0.0) ++q;
  std::vector<double> asc;  // ascending coefficients of dh without the s'^q factor
  for (std::size_t i = n - q + 1; i-- > 0;) asc.push_back(dh[i]);
  CVec zpoles;
  for (std::size_t i = 0; i < q; ++i) zpoles.emplace_back(1.0, 0.0);
  for (const Complex& p : polynomial_roots(asc)) zpoles.push_back(std::exp(p));
  std::vector<double> a = expand_reciprocal(zpoles);

  // Markov parameters h_0 = D, h_k = C F^{k-1} G; b = a * h truncated.
  std::vector<double> markov(n + 1);
  markov[0] = bh[0];
  Eigen::VectorXd x = G.col(0);
  for (std::size_t k = 1; k <= n; ++k) {
    markov[k] = C.dot(x);
    x = F * x;
  }
  std::vector<double> bz(n + 1, 0.0);
  for (std::size_t k = 0; k <= n; ++k)
    for (std::size_t i = 0; i <= k; ++i) bz[k] += a[i] * markov[k - i];
  return TransferFunction{bz, a};
}

TransferFunction zoh_c2d_mean_acceleration(const ContinuousTf& g, double h_s) {
  g.validate("tf");
  require_positive("h_s", h_s);
  std::size_t lead = 0;
  while (lead + 1 < g.num.size() && g.num[lead] == 0.0) ++lead;
  const std::size_t num_order = g.num.size() - 1 - lead, den_order = g.den.size() - 1;
  require(num_order < den_order, "tf.num (order)", static_cast<double>(num_order),
          "must be < the den order " + std::to_string(den_order) + " (strictly proper position model)");
  ContinuousTf gv{std::vector<double>(g.num.begin() + static_cast<std::ptrdiff_t>(lead), g.num.end()), g.den};
  gv.num.push_back(0.0);  // times s: velocity
  const TransferFunction v = zoh_c2d(gv, h_s);
  TransferFunction acc;
  acc.b = conv(v.b, {1.0 / h_s, -1.0 / h_s});
  acc.a = v.a;
  acc.a.resize(acc.b.size(), 0.0);
  return acc;
}

// ---------------------------------------------------------------------------
// Two-mass model

void TwoMassParams::validate(const std::string& prefix) const {
  const std::string p = prefix + ".";
  require_positive(p + "table_mass_kg", table_mass_kg);
  require_non_negative(p + "table_damping_n_s_per_m", table_damping_n_s_per_m);
  require_positive(p + "poi_mass_kg", poi_mass_kg);
  require_positive(p + "poi_stiffness_n_per_m", poi_stiffness_n_per_m);
  require_non_negative(p + "poi_damping_n_s_per_m", poi_damping_n_s_per_m);
}

double TwoMassParams::resonance_hz() const {
  return std::sqrt(poi_stiffness_n_per_m * (1.0 / table_mass_kg + 1.0 / poi_mass_kg)) / (2.0 * kPi);
}

double TwoMassParams::antiresonance_hz() const { return std::sqrt(poi_stiffness_n_per_m / poi_mass_kg) / (2.0 * kPi); }

double TwoMassParams::damping_ratio() const {
  const double mu = table_mass_kg * poi_mass_kg / (table_mass_kg + poi_mass_kg);
  return poi_damping_n_s_per_m / (2.0 * std::sqrt(poi_stiffness_n_per_m * mu));
}

namespace {

std::vector<double> two_mass_den(const TwoMassParams& p) {
  const double mt = p.table_mass_kg, ct = p.table_damping_n_s_per_m, mp = p.poi_mass_kg;
  const double k = p.poi_stiffness_n_per_m, c = p.poi_damping_n_s_per_m;
  return {mt * mp, (mt + mp) * c + ct * mp, (mt + mp) * k + ct * c, ct * k, 0.0};
}

}  // namespace

ContinuousTf TwoMassParams::encoder_tf() const {
  return ContinuousTf{{poi_mass_kg, poi_damping_n_s_per_m, poi_stiffness_n_per_m}, two_mass_den(*this)};
}

ContinuousTf TwoMassParams::poi_tf() const {
  return ContinuousTf{{poi_damping_n_s_per_m, poi_stiffness_n_per_m}, two_mass_den(*this)};
}

// ---------------------------------------------------------------------------
// Fits

void RationalFitOptions::validate(const std::string& prefix) const {
  const std::string p = prefix + ".";
  require_in_range(p + "num_order", num_order, 0.0, 20.0);
  require_in_range(p + "den_order", den_order, 0.0, 20.0);
  require_in_range(p + "integrators", integrators, 0.0, 4.0);
  require_in_range(p + "iterations", iterations, 1.0, 1000.0);
  require(num_order <= den_order + integrators, p + "num_order", num_order,
          "must be <= den_order + integrators = " + std::to_string(den_order + integrators) + " (proper)");
}

namespace {

//! Solves the weighted linear least-squares problem min |M x - r| with
//! column scaling (M stacks the real and imaginary parts).
Eigen::VectorXd solve_scaled(const Eigen::MatrixXd& M, const Eigen::VectorXd& r) {
  Eigen::VectorXd scale(M.cols());
  for (Eigen::Index j = 0; j < M.cols(); ++j) {
    const double nrm = M.col(j).norm();
    scale(j) = nrm > 0.0 ? 1.0 / nrm : 1.0;
  }
  const Eigen::MatrixXd Ms = M * scale.asDiagonal();
  const Eigen::VectorXd xs = Ms.colPivHouseholderQr().solve(r);
  return scale.asDiagonal() * xs;
}

double band_scale(const std::vector<double>& f_hz) {
  const auto [lo, hi] = std::minmax_element(f_hz.begin(), f_hz.end());
  return 2.0 * kPi * std::sqrt(*lo * *hi);
}

void check_lines(const std::vector<double>& f_hz, const std::string& name) {
  for (std::size_t i = 0; i < f_hz.size(); ++i)
    require(std::isfinite(f_hz[i]) && f_hz[i] > 0.0, name + ".f_hz[" + std::to_string(i) + "]", f_hz[i],
            "must be finite and > 0");
}

}  // namespace

ContinuousTf fit_rational(const std::vector<double>& f_hz, const std::vector<std::complex<double>>& h,
                          const std::vector<double>& weight, const RationalFitOptions& o) {
  o.validate("rational_fit");
  require_same_size("frf.h", h.size(), f_hz.size());
  if (!weight.empty()) require_same_size("weight", weight.size(), f_hz.size());
  check_lines(f_hz, "frf");
  const std::size_t L = f_hz.size();
  const int n = o.den_order, m = o.num_order, q = o.integrators;
  const std::size_t unknowns = static_cast<std::size_t>(n + m + 1);
  require(2 * L >= unknowns, "frf.f_hz (length)", static_cast<double>(L),
          "must give at least as many equations as unknowns (num_order + den_order + 1)");
  for (std::size_t i = 0; i < L; ++i) {
    require(std::isfinite(h[i].real()) && std::isfinite(h[i].imag()) && std::abs(h[i]) > 0.0,
            "frf.h[" + std::to_string(i) + "] (magnitude)", std::abs(h[i]), "must be finite and > 0");
    if (!weight.empty())
      require(std::isfinite(weight[i]) && weight[i] >= 0.0, "weight[" + std::to_string(i) + "]", weight[i],
              "must be finite and >= 0");
  }
  const double w0 = band_scale(f_hz);
  CVec sh(L);
  for (std::size_t i = 0; i < L; ++i) sh[i] = Complex(0.0, 2.0 * kPi * f_hz[i] / w0);

  std::vector<double> dcoef(static_cast<std::size_t>(n) + 1, 0.0);  // descending, monic
  dcoef[0] = 1.0;
  std::vector<double> ncoef(static_cast<std::size_t>(m) + 1, 0.0);
  std::vector<double> dprev;  // empty: first (Levy) iteration
  for (int it = 0; it < o.iterations; ++it) {
    Eigen::MatrixXd M(static_cast<Eigen::Index>(2 * L), static_cast<Eigen::Index>(unknowns));
    Eigen::VectorXd r(static_cast<Eigen::Index>(2 * L));
    for (std::size_t i = 0; i < L; ++i) {
      const Complex s = sh[i], sq = std::pow(s, q);
      const Complex dp = dprev.empty() ? Complex(1.0, 0.0) : polyval_desc(dprev, s);
      const double wt = (weight.empty() ? 1.0 : std::sqrt(weight[i])) / (std::abs(h[i]) * std::abs(sq * dp));
      std::vector<Complex> row(unknowns);
      for (int j = 1; j <= n; ++j) row[static_cast<std::size_t>(j - 1)] = wt * h[i] * sq * std::pow(s, n - j);
      for (int l = 0; l <= m; ++l) row[static_cast<std::size_t>(n + l)] = -wt * std::pow(s, m - l);
      const Complex rhs = -wt * h[i] * sq * std::pow(s, n);
      for (std::size_t j = 0; j < unknowns; ++j) {
        M(static_cast<Eigen::Index>(2 * i), static_cast<Eigen::Index>(j)) = row[j].real();
        M(static_cast<Eigen::Index>(2 * i + 1), static_cast<Eigen::Index>(j)) = row[j].imag();
      }
      r(static_cast<Eigen::Index>(2 * i)) = rhs.real();
      r(static_cast<Eigen::Index>(2 * i + 1)) = rhs.imag();
    }
    const Eigen::VectorXd x = solve_scaled(M, r);
    double change = 0.0;
    for (int j = 1; j <= n; ++j) {
      const double v = x(j - 1);
      change = std::max(change, std::fabs(v - dcoef[static_cast<std::size_t>(j)]) / std::max(1.0, std::fabs(v)));
      dcoef[static_cast<std::size_t>(j)] = v;
    }
    for (int l = 0; l <= m; ++l) ncoef[static_cast<std::size_t>(l)] = x(n + l);
    dprev = dcoef;
    if (it > 0 && change < 1e-13) break;
  }
  // Back to s: den = s^q sum d_j w0^j s^{n-j}, num_l times w0^{q+n-(m-l)}.
  ContinuousTf out;
  for (int j = 0; j <= n; ++j) out.den.push_back(dcoef[static_cast<std::size_t>(j)] * std::pow(w0, j));
  for (int i = 0; i < q; ++i) out.den.push_back(0.0);
  for (int l = 0; l <= m; ++l) out.num.push_back(ncoef[static_cast<std::size_t>(l)] * std::pow(w0, q + n - (m - l)));
  return out;
}

void TwoMassFitOptions::validate(const std::string& prefix) const {
  const std::string p = prefix + ".";
  require_in_range(p + "sk_iterations", sk_iterations, 1.0, 1000.0);
  require_in_range(p + "lm_iterations", lm_iterations, 0.0, 10000.0);
  require_in_range(p + "alias_passes", alias_passes, 0.0, 10.0);
  require_positive(p + "std_floor", std_floor);
}

namespace {

struct TwoMassData {
  std::vector<double> f_hz;
  CVec ty, tz;                 // continuous-equivalent targets
  std::vector<double> wy, wz;  // weights on the relative errors
};

TwoMassParams from_log(const Eigen::Matrix<double, 5, 1>& q) {
  TwoMassParams p;
  p.table_mass_kg = std::exp(q(0));
  p.table_damping_n_s_per_m = std::exp(q(1));
  p.poi_mass_kg = std::exp(q(2));
  p.poi_stiffness_n_per_m = std::exp(q(3));
  p.poi_damping_n_s_per_m = std::exp(q(4));
  return p;
}

Eigen::VectorXd two_mass_residual(const TwoMassData& d, const TwoMassParams& p) {
  const std::size_t L = d.f_hz.size();
  Eigen::VectorXd r(static_cast<Eigen::Index>(4 * L));
  const double mt = p.table_mass_kg, ct = p.table_damping_n_s_per_m, mp = p.poi_mass_kg;
  const double k = p.poi_stiffness_n_per_m, c = p.poi_damping_n_s_per_m;
  for (std::size_t i = 0; i < L; ++i) {
    const Complex s(0.0, 2.0 * kPi * d.f_hz[i]);
    const Complex den = s * ((mt * s + ct) * (mp * s * s + c * s + k) + mp * s * (c * s + k));
    const Complex ey = ((mp * s * s + c * s + k) / den / d.ty[i] - 1.0) * std::sqrt(d.wy[i]);
    const Complex ez = ((c * s + k) / den / d.tz[i] - 1.0) * std::sqrt(d.wz[i]);
    const Eigen::Index b = static_cast<Eigen::Index>(4 * i);
    r(b) = ey.real();
    r(b + 1) = ey.imag();
    r(b + 2) = ez.real();
    r(b + 3) = ez.imag();
  }
  return r;
}

//! Levenberg-Marquardt on the log-parameters.  Returns the iterations used.
int levenberg_marquardt(const TwoMassData& d, TwoMassParams& p, int max_iterations, double& cost_out) {
  Eigen::Matrix<double, 5, 1> q;
  q << std::log(p.table_mass_kg), std::log(p.table_damping_n_s_per_m), std::log(p.poi_mass_kg),
      std::log(p.poi_stiffness_n_per_m), std::log(p.poi_damping_n_s_per_m);
  Eigen::VectorXd r = two_mass_residual(d, from_log(q));
  double cost = r.squaredNorm();
  double lambda = 1e-3;
  int it = 0;
  bool converged = false;
  for (; it < max_iterations && !converged; ++it) {
    Eigen::MatrixXd J(r.size(), 5);
    for (int j = 0; j < 5; ++j) {
      const double step = 1e-6;
      Eigen::Matrix<double, 5, 1> qp = q, qm = q;
      qp(j) += step;
      qm(j) -= step;
      J.col(j) = (two_mass_residual(d, from_log(qp)) - two_mass_residual(d, from_log(qm))) / (2.0 * step);
    }
    const Eigen::Matrix<double, 5, 5> H = J.transpose() * J;
    const Eigen::Matrix<double, 5, 1> g = J.transpose() * r;
    bool accepted = false;
    while (lambda < 1e16) {
      Eigen::Matrix<double, 5, 5> Hd = H;
      for (int j = 0; j < 5; ++j) Hd(j, j) += lambda * std::max(H(j, j), 1e-30);
      const Eigen::Matrix<double, 5, 1> delta = -Hd.ldlt().solve(g);
      const Eigen::Matrix<double, 5, 1> qn = q + delta;
      const Eigen::VectorXd rn = two_mass_residual(d, from_log(qn));
      const double cn = rn.squaredNorm();
      if (std::isfinite(cn) && cn <= cost) {
        const double gain = cost - cn;
        q = qn;
        r = rn;
        cost = cn;
        lambda = std::max(lambda / 3.0, 1e-12);
        accepted = true;
        if (delta.cwiseAbs().maxCoeff() < 1e-10 || gain <= 1e-10 * cost) converged = true;
        break;
      }
      lambda *= 4.0;
    }
    if (!accepted) break;
  }
  p = from_log(q);
  cost_out = cost;
  return it;
}

}  // namespace

TwoMassFit fit_two_mass(const Frf& encoder, const Frf& accelerometer, double h_s, const TwoMassFitOptions& o) {
  o.validate("two_mass_fit");
  require_positive("h_s", h_s);
  const std::size_t L = encoder.size();
  require_same_size("accelerometer.f_hz", accelerometer.size(), L);
  require_same_size("encoder.h", encoder.h.size(), L);
  require_same_size("accelerometer.h", accelerometer.h.size(), L);
  require(L >= 4, "encoder.f_hz (length)", static_cast<double>(L), "must hold at least 4 lines");
  check_lines(encoder.f_hz, "encoder");
  for (std::size_t i = 0; i < L; ++i)
    require(std::fabs(encoder.f_hz[i] - accelerometer.f_hz[i]) <= 1e-9 * encoder.f_hz[i],
            "accelerometer.f_hz[" + std::to_string(i) + "]", accelerometer.f_hz[i],
            "must equal encoder.f_hz[" + std::to_string(i) + "] = " + format_value(encoder.f_hz[i]));

  TwoMassData d;
  d.f_hz = encoder.f_hz;
  CVec ty_meas(L), tz_meas(L);
  for (std::size_t i = 0; i < L; ++i) {
    const double f = encoder.f_hz[i];
    const Complex om = 1.0 - std::polar(1.0, -2.0 * kPi * f * h_s);
    ty_meas[i] = encoder.h[i] / zoh_kernel(f, h_s);
    tz_meas[i] = accelerometer.h[i] * (h_s * h_s) / (om * om);
    const double sy = encoder.std_rel.size() == L ? encoder.std_rel[i] : 0.0;
    const double sz = accelerometer.std_rel.size() == L ? accelerometer.std_rel[i] : 0.0;
    d.wy.push_back(1.0 / (sy * sy + o.std_floor * o.std_floor));
    d.wz.push_back(1.0 / (sz * sz + o.std_floor * o.std_floor));
    require(std::abs(ty_meas[i]) > 0.0 && std::isfinite(std::abs(ty_meas[i])), "encoder.h[" + std::to_string(i) + "] (magnitude)",
            std::abs(encoder.h[i]), "must be finite and > 0");
    require(std::abs(tz_meas[i]) > 0.0 && std::isfinite(std::abs(tz_meas[i])),
            "accelerometer.h[" + std::to_string(i) + "] (magnitude)", std::abs(accelerometer.h[i]),
            "must be finite and > 0");
  }
  d.ty = ty_meas;
  d.tz = tz_meas;

  // 1. Sanathanan-Koerner on theta = [alpha3 alpha2 alpha1 beta2 beta1 beta0]
  //    (normalised frequency s' = s / w0, D' = s'(s'^3 + alpha3 s'^2 + alpha2 s' + alpha1)).
  const double w0 = band_scale(d.f_hz);
  CVec sh(L);
  for (std::size_t i = 0; i < L; ++i) sh[i] = Complex(0.0, 2.0 * kPi * d.f_hz[i] / w0);
  Eigen::Matrix<double, 6, 1> th = Eigen::Matrix<double, 6, 1>::Zero();
  bool have_prev = false;
  for (int it = 0; it < o.sk_iterations; ++it) {
    Eigen::MatrixXd M(static_cast<Eigen::Index>(4 * L), 6);
    Eigen::VectorXd r(static_cast<Eigen::Index>(4 * L));
    for (std::size_t i = 0; i < L; ++i) {
      const Complex s = sh[i];
      const Complex dp = have_prev ? s * (s * s * s + th(0) * s * s + th(1) * s + th(2)) : Complex(1.0, 0.0);
      for (int out = 0; out < 2; ++out) {
        const Complex t = out == 0 ? d.ty[i] : d.tz[i];
        const double w = std::sqrt(out == 0 ? d.wy[i] : d.wz[i]) / (std::abs(t) * std::abs(dp));
        Complex row[6];
        row[0] = w * t * s * s * s;
        row[1] = w * t * s * s;
        row[2] = w * t * s;
        row[3] = out == 0 ? -w * s * s : Complex(0.0, 0.0);
        row[4] = -w * s;
        row[5] = -w;
        const Complex rhs = -w * t * s * s * s * s;
        const Eigen::Index b = static_cast<Eigen::Index>(4 * i + 2 * static_cast<std::size_t>(out));
        for (int j = 0; j < 6; ++j) {
          M(b, j) = row[j].real();
          M(b + 1, j) = row[j].imag();
        }
        r(b) = rhs.real();
        r(b + 1) = rhs.imag();
      }
    }
    const Eigen::VectorXd x = solve_scaled(M, r);
    const double change = (x - th).cwiseAbs().maxCoeff() / std::max(1.0, x.cwiseAbs().maxCoeff());
    th = x;
    have_prev = true;
    if (it > 0 && change < 1e-13) break;
  }
  // 2. Physical parameters from the coefficients.
  const double A1 = th(2) * w0 * w0 * w0, A2 = th(1) * w0 * w0;
  const double B2 = th(3) * w0 * w0, B1 = th(4) * w0 * w0 * w0, B0 = th(5) * w0 * w0 * w0 * w0;
  TwoMassParams lin;
  lin.table_mass_kg = 1.0 / B2;
  lin.table_damping_n_s_per_m = A1 / B0;
  lin.poi_mass_kg = (A2 - lin.table_damping_n_s_per_m * B1) / B0 - lin.table_mass_kg;
  lin.poi_stiffness_n_per_m = B0 * lin.table_mass_kg * lin.poi_mass_kg;
  lin.poi_damping_n_s_per_m = B1 * lin.table_mass_kg * lin.poi_mass_kg;
  if (!(std::isfinite(lin.table_mass_kg) && lin.table_mass_kg > 0.0 && std::isfinite(lin.poi_mass_kg) &&
        lin.poi_mass_kg > 0.0 && std::isfinite(lin.poi_stiffness_n_per_m) && lin.poi_stiffness_n_per_m > 0.0)) {
    throw std::runtime_error("fit_two_mass: the linear fit gives no physical two-mass model (m_t = " +
                             format_value(lin.table_mass_kg) + " kg, m_p = " + format_value(lin.poi_mass_kg) +
                             " kg, k = " + format_value(lin.poi_stiffness_n_per_m) + " N/m)");
  }
  TwoMassFit fit;
  fit.linear_params = lin;
  fit.h_s = h_s;
  TwoMassParams p = lin;
  // Dampings must be > 0 for the log-parameters (a tiny floor, refined by LM).
  p.table_damping_n_s_per_m = std::max(p.table_damping_n_s_per_m, 1e-9 * p.total_mass_kg());
  p.poi_damping_n_s_per_m =
      std::max(p.poi_damping_n_s_per_m, 1e-6 * std::sqrt(p.poi_stiffness_n_per_m * p.poi_mass_kg));

  double cost = two_mass_residual(d, p).squaredNorm();
  if (o.use_lm) {
    // 3. Levenberg-Marquardt, 4. alias passes.
    fit.lm_iterations += levenberg_marquardt(d, p, o.lm_iterations, cost);
    for (int pass = 0; pass < o.alias_passes; ++pass) {
      const TransferFunction ez = zoh_c2d(p.encoder_tf(), h_s);
      const TransferFunction az = zoh_c2d_mean_acceleration(p.poi_tf(), h_s);
      const ContinuousTf gy = p.encoder_tf(), gz = p.poi_tf();
      for (std::size_t i = 0; i < L; ++i) {
        const double f = d.f_hz[i];
        const Complex om = 1.0 - std::polar(1.0, -2.0 * kPi * f * h_s);
        const Complex eq_y = discrete_response(ez, f, h_s) / zoh_kernel(f, h_s);
        const Complex eq_z = discrete_response(az, f, h_s) * (h_s * h_s) / (om * om);
        d.ty[i] = ty_meas[i] - (eq_y - gy.response(f));
        d.tz[i] = tz_meas[i] - (eq_z - gz.response(f));
      }
      fit.lm_iterations += levenberg_marquardt(d, p, o.lm_iterations, cost);
    }
  }
  fit.params = p;
  fit.cost = cost;
  fit.encoder = p.encoder_tf();
  fit.poi = p.poi_tf();
  fit.encoder_z = zoh_c2d(fit.encoder, h_s);
  fit.poi_z = zoh_c2d(fit.poi, h_s);
  fit.accelerometer_z = zoh_c2d_mean_acceleration(fit.poi, h_s);
  return fit;
}

std::vector<DecadeError> fit_errors(const std::vector<double>& f_hz, const std::vector<std::complex<double>>& measured,
                                    const std::vector<std::complex<double>>& model) {
  require_same_size("measured", measured.size(), f_hz.size());
  require_same_size("model", model.size(), f_hz.size());
  check_lines(f_hz, "frf");
  std::vector<DecadeError> out;
  if (f_hz.empty()) return out;
  const auto [lo, hi] = std::minmax_element(f_hz.begin(), f_hz.end());
  const int d_lo = static_cast<int>(std::floor(std::log10(*lo) + 1e-12));
  const int d_hi = static_cast<int>(std::floor(std::log10(*hi) + 1e-12));
  for (int dec = d_lo; dec <= d_hi; ++dec) {
    DecadeError e;
    e.f_lo_hz = std::pow(10.0, dec);
    e.f_hi_hz = std::pow(10.0, dec + 1);
    double sq = 0.0;
    for (std::size_t i = 0; i < f_hz.size(); ++i) {
      if (f_hz[i] < e.f_lo_hz * (1.0 - 1e-12) || f_hz[i] >= e.f_hi_hz * (1.0 - 1e-12)) continue;
      const double rel = std::abs(model[i] / measured[i] - 1.0);
      sq += rel * rel;
      e.max_rel = std::max(e.max_rel, rel);
      ++e.lines;
    }
    if (e.lines == 0) continue;
    e.rms_rel = std::sqrt(sq / static_cast<double>(e.lines));
    out.push_back(e);
  }
  return out;
}

// ---------------------------------------------------------------------------
// Feedback loop

LoopMargins loop_margins(const TransferFunction& plant, const PidGains& gains, double h_s, double f_min_hz,
                         double f_max_hz, int points) {
  require_positive("h_s", h_s);
  require_positive("f_min_hz", f_min_hz);
  require(std::isfinite(f_max_hz) && f_max_hz > f_min_hz && f_max_hz < 0.5 / h_s, "f_max_hz", f_max_hz,
          "must lie in (f_min_hz, 1 / (2 h))");
  require_in_range("points", points, 10.0, 1e7);
  const TransferFunction c = pid_controller(gains, h_s);
  auto loop = [&](double f) { return discrete_response(c, f, h_s) * discrete_response(plant, f, h_s); };
  LoopMargins m;
  m.gain_margin_db = std::numeric_limits<double>::infinity();
  m.lower_gain_margin_db = std::numeric_limits<double>::infinity();
  m.phase_margin_deg = std::numeric_limits<double>::infinity();
  bool first_cross = true;
  double f_prev = f_min_hz;
  Complex l_prev = loop(f_prev);
  const double ratio = std::pow(f_max_hz / f_min_hz, 1.0 / (points - 1));
  for (int i = 0; i < points; ++i) {
    const double f = f_min_hz * std::pow(ratio, i);
    const Complex l = loop(f);
    const double s = 1.0 / std::abs(1.0 + l);
    if (s > m.max_sensitivity) {
      m.max_sensitivity = s;
      m.max_sensitivity_hz = f;
    }
    if (i > 0) {
      const double g0 = std::log(std::abs(l_prev)), g1 = std::log(std::abs(l));
      if ((g0 >= 0.0) != (g1 >= 0.0)) {  // |L| = 1 crossing, interpolated in log f
        const double t = g0 / (g0 - g1);
        const double fc = f_prev * std::pow(f / f_prev, t);
        const Complex lc = loop(fc);
        double pm = std::arg(lc) * 180.0 / kPi + 180.0;  // in (0, 360]
        if (pm > 180.0) pm -= 360.0;
        if (first_cross) {
          m.crossover_hz = fc;
          first_cross = false;
        }
        m.phase_margin_deg = std::min(m.phase_margin_deg, pm);
      }
      if ((l_prev.imag() >= 0.0) != (l.imag() >= 0.0) && l.real() < 0.0 && l_prev.real() < 0.0) {
        const double t = l_prev.imag() / (l_prev.imag() - l.imag());
        const double fp = f_prev * std::pow(f / f_prev, t);
        const double gm = -20.0 * std::log10(std::abs(loop(fp)));
        if (gm >= 0.0 && gm < m.gain_margin_db) {
          m.gain_margin_db = gm;
          m.phase_crossover_hz = fp;
        } else if (gm < 0.0 && -gm < m.lower_gain_margin_db) {
          m.lower_gain_margin_db = -gm;
          m.lower_phase_crossover_hz = fp;
        }
      }
    }
    f_prev = f;
    l_prev = l;
  }
  m.modulus_margin = 1.0 / m.max_sensitivity;
  // Closed-loop poles: a_P a_C + b_P b_C (ascending in z^-1), roots in z.
  const std::vector<double> p1 = conv(plant.a, c.a), p2 = conv(plant.b, c.b);
  std::vector<double> ch(std::max(p1.size(), p2.size()), 0.0);
  for (std::size_t i = 0; i < p1.size(); ++i) ch[i] += p1[i];
  for (std::size_t i = 0; i < p2.size(); ++i) ch[i] += p2[i];
  std::vector<double> asc(ch.rbegin(), ch.rend());  // polynomial in z
  for (const Complex& r : polynomial_roots(asc)) m.closed_loop_spectral_radius = std::max(m.closed_loop_spectral_radius, std::abs(r));
  m.stable = m.closed_loop_spectral_radius < 1.0;
  return m;
}

}  // namespace poi_motion
