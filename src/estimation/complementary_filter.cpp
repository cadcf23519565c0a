// Butterworth design, SciPy-compatible zero-phase filtering and the
// complementary filter of seed 001, section 3.1 (see the header for the
// equations).  Each step mirrors the SciPy 1.10 function it names, in the
// same order of floating-point operations where that is cheap to do.
#include "poi_motion/estimation/complementary_filter.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "poi_motion/validation.hpp"

namespace poi_motion {
namespace {

using Complex = std::complex<double>;
using CVec = std::vector<Complex>;

constexpr double kPi = 3.14159265358979323846;

void validate_design(int order, double cutoff_hz, double fs_hz, const std::string& prefix) {
  require_in_range(prefix + ".order", order, 1.0, 10.0);
  require_positive(prefix + ".fs_hz", fs_hz);
  require(std::isfinite(cutoff_hz) && cutoff_hz > 0.0 && cutoff_hz < 0.5 * fs_hz,
          prefix + ".cutoff_hz", cutoff_hz,
          "must lie in (0, fs/2) = (0, " + format_value(0.5 * fs_hz) + ")");
}

void validate_sos(const Sos& sos) {
  if (sos.empty()) throw ConfigError("sos: must have at least one section");
  for (std::size_t s = 0; s < sos.size(); ++s) {
    require(sos[s][3] == 1.0, "sos[" + std::to_string(s) + "][3]", sos[s][3], "must be 1 (a0)");
  }
}

void validate_tf(const TransferFunction& tf) {
  if (tf.a.empty() || tf.b.empty()) throw ConfigError("tf: b and a must be non-empty");
  require(tf.a[0] != 0.0 && std::isfinite(tf.a[0]), "tf.a[0]", tf.a[0], "must be finite and != 0");
}

// numpy.poly: a = [1]; for each root r: a = convolve(a, [1, -r]).
CVec poly(const CVec& roots) {
  CVec a{Complex(1.0, 0.0)};
  for (const Complex& r : roots) {
    const Complex m = -r;
    CVec next(a.size() + 1);
    next[0] = a[0];
    for (std::size_t i = 1; i < a.size(); ++i) next[i] = a[i] + a[i - 1] * m;
    next[a.size()] = a.back() * m;
    a.swap(next);
  }
  return a;
}

Complex prod(const CVec& v) {
  Complex r(1.0, 0.0);
  for (const Complex& x : v) r *= x;
  return r;
}

bool is_real(const Complex& c) { return c.imag() == 0.0; }

// scipy.signal._filter_design._cplxreal: one of each conjugate pair (positive
// imaginary part, pairs averaged), sorted by real part then |imag|, followed
// by the real elements sorted by value.
CVec cplxreal(CVec z) {
  if (z.empty()) return z;
  const double tol = 100.0 * std::numeric_limits<double>::epsilon();
  std::stable_sort(z.begin(), z.end(), [](const Complex& a, const Complex& b) {
    if (a.real() != b.real()) return a.real() < b.real();
    return std::fabs(a.imag()) < std::fabs(b.imag());
  });
  CVec zr, zp, zn;
  for (const Complex& c : z) {
    if (std::fabs(c.imag()) <= tol * std::abs(c)) {
      zr.emplace_back(c.real(), 0.0);
    } else if (c.imag() > 0.0) {
      zp.push_back(c);
    } else {
      zn.push_back(c);
    }
  }
  if (zp.size() != zn.size()) {
    throw ConfigError("zpk: a complex value has no matching conjugate");
  }
  // Runs of (approximately) equal real part are sorted by |imag|.
  const auto by_abs_imag = [](const Complex& a, const Complex& b) {
    return std::fabs(a.imag()) < std::fabs(b.imag());
  };
  std::size_t start = 0;
  while (start < zp.size()) {
    std::size_t stop = start + 1;
    while (stop < zp.size() &&
           zp[stop].real() - zp[stop - 1].real() <= tol * std::abs(zp[stop - 1])) {
      ++stop;
    }
    if (stop - start > 1) {
      std::stable_sort(zp.begin() + static_cast<std::ptrdiff_t>(start),
                       zp.begin() + static_cast<std::ptrdiff_t>(stop), by_abs_imag);
      std::stable_sort(zn.begin() + static_cast<std::ptrdiff_t>(start),
                       zn.begin() + static_cast<std::ptrdiff_t>(stop), by_abs_imag);
    }
    start = stop;
  }
  CVec out;
  out.reserve(zp.size() + zr.size());
  for (std::size_t i = 0; i < zp.size(); ++i) {
    if (std::abs(zp[i] - std::conj(zn[i])) > tol * std::abs(zn[i])) {
      throw ConfigError("zpk: a complex value has no matching conjugate");
    }
    out.push_back((zp[i] + std::conj(zn[i])) / 2.0);
  }
  out.insert(out.end(), zr.begin(), zr.end());
  return out;
}

// Index of the pole closest to the unit circle (first on ties, as argmin).
std::size_t idx_worst(const CVec& p) {
  std::size_t best = 0;
  double best_d = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double d = std::fabs(1.0 - std::abs(p[i]));
    if (d < best_d) {
      best_d = d;
      best = i;
    }
  }
  return best;
}

enum class Which { kReal, kComplex, kAny };

// _nearest_real_complex_idx: closest element of fro to `to` of the given kind.
std::size_t nearest_idx(const CVec& fro, const Complex& to, Which which) {
  std::vector<std::size_t> order(fro.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::vector<double> dist(fro.size());
  for (std::size_t i = 0; i < fro.size(); ++i) dist[i] = std::abs(fro[i] - to);
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return dist[a] < dist[b]; });
  for (std::size_t i : order) {
    if (which == Which::kAny) return i;
    if ((which == Which::kReal) == is_real(fro[i])) return i;
  }
  throw ConfigError("zpk2sos: no zero of the required kind left");
}

Complex take(CVec& v, std::size_t i) {
  const Complex c = v[i];
  v.erase(v.begin() + static_cast<std::ptrdiff_t>(i));
  return c;
}

// _single_zpksos(z, p, 1): right-aligned b and a of up to two zeros / poles.
SosSection single_zpksos(const CVec& z, const CVec& p) {
  SosSection s{0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  const CVec b = poly(z);
  const CVec a = poly(p);
  for (std::size_t i = 0; i < b.size(); ++i) s[3 - b.size() + i] = b[i].real();
  for (std::size_t i = 0; i < a.size(); ++i) s[6 - a.size() + i] = a[i].real();
  return s;
}

std::size_t count_real(const CVec& v) {
  return static_cast<std::size_t>(std::count_if(v.begin(), v.end(), is_real));
}

void check_finite_positive_len(const std::string& name, const std::vector<double>& x,
                               std::size_t padlen, const std::string& what) {
  require(x.size() > padlen, name + ".size", static_cast<double>(x.size()),
          "must be greater than the padding length " + std::to_string(padlen) + " of " + what);
  require_finite_signal(name, x);
}

// scipy.signal._arraytools.odd_ext: 2 x[0] - x[edge..1], x, 2 x[N-1] - x[N-2..N-1-edge].
std::vector<double> odd_ext(const std::vector<double>& x, std::size_t edge) {
  const std::size_t n = x.size();
  std::vector<double> ext;
  ext.reserve(n + 2 * edge);
  for (std::size_t i = edge; i >= 1; --i) ext.push_back(2.0 * x[0] - x[i]);
  ext.insert(ext.end(), x.begin(), x.end());
  for (std::size_t i = 1; i <= edge; ++i) ext.push_back(2.0 * x[n - 1] - x[n - 1 - i]);
  return ext;
}

std::vector<double> strip(const std::vector<double>& y_reversed, std::size_t edge) {
  // y_reversed is the backward pass output in reversed time; undo and cut.
  const std::size_t n = y_reversed.size() - 2 * edge;
  std::vector<double> out(n);
  for (std::size_t i = 0; i < n; ++i) out[i] = y_reversed[y_reversed.size() - 1 - edge - i];
  return out;
}

}  // namespace

void require_finite_signal(const std::string& name, const std::vector<double>& x) {
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (!std::isfinite(x[i])) require_finite(name + "[" + std::to_string(i) + "]", x[i]);
  }
}

// ---------------------------------------------------------------------------
// Design

Zpk butter_zpk(int order, double cutoff_hz, double fs_hz, FilterBand band,
               const std::string& prefix) {
  validate_design(order, cutoff_hz, fs_hz, prefix);
  const int n = order;
  // buttap(N)
  CVec proto;
  for (int m = -n + 1; m < n; m += 2) {
    const double theta = kPi * m / (2.0 * n);
    proto.emplace_back(-std::cos(theta), -std::sin(theta));
  }
  // iirfilter: Wn = 2 f_c / fs; fs' = 2; warped = 2 fs' tan(pi Wn / fs').
  const double wn = 2.0 * cutoff_hz / fs_hz;
  const double fs2 = 2.0;
  const double warped = 2.0 * fs2 * std::tan(kPi * wn / fs2);
  CVec z, p;
  double k = 1.0;
  if (band == FilterBand::kLowPass) {  // lp2lp_zpk
    for (const Complex& c : proto) p.push_back(warped * c);
    k = std::pow(warped, static_cast<double>(n));
  } else {  // lp2hp_zpk
    CVec minus_p;
    for (const Complex& c : proto) {
      p.push_back(Complex(warped, 0.0) / c);
      minus_p.push_back(-c);
    }
    z.assign(static_cast<std::size_t>(n), Complex(0.0, 0.0));
    k = (Complex(1.0, 0.0) / prod(minus_p)).real();
  }
  // bilinear_zpk(z, p, k, fs=2)
  const double f2 = 2.0 * fs2;
  const std::size_t degree = p.size() - z.size();
  Zpk out;
  CVec f2_minus_z, f2_minus_p;
  for (const Complex& c : z) {
    out.z.push_back((f2 + c) / (f2 - c));
    f2_minus_z.push_back(f2 - c);
  }
  for (const Complex& c : p) {
    out.p.push_back((f2 + c) / (f2 - c));
    f2_minus_p.push_back(f2 - c);
  }
  for (std::size_t i = 0; i < degree; ++i) out.z.emplace_back(-1.0, 0.0);
  out.k = k * (prod(f2_minus_z) / prod(f2_minus_p)).real();
  return out;
}

Sos butter_sos(int order, double cutoff_hz, double fs_hz, FilterBand band,
               const std::string& prefix) {
  return zpk_to_sos(butter_zpk(order, cutoff_hz, fs_hz, band, prefix));
}

TransferFunction butter_ba(int order, double cutoff_hz, double fs_hz, FilterBand band,
                           const std::string& prefix) {
  return zpk_to_tf(butter_zpk(order, cutoff_hz, fs_hz, band, prefix));
}

TransferFunction zpk_to_tf(const Zpk& zpk) {
  TransferFunction tf;
  for (const Complex& c : poly(zpk.z)) tf.b.push_back(zpk.k * c.real());
  for (const Complex& c : poly(zpk.p)) tf.a.push_back(c.real());
  return tf;
}

Sos zpk_to_sos(const Zpk& zpk) {
  if (zpk.z.empty() && zpk.p.empty()) return Sos{SosSection{zpk.k, 0.0, 0.0, 1.0, 0.0, 0.0}};
  CVec p = zpk.p;
  CVec z = zpk.z;
  // pairing = 'nearest': as many zeros as poles, an even count.
  if (z.size() > p.size()) p.resize(z.size(), Complex(0.0, 0.0));
  if (p.size() > z.size()) z.resize(p.size(), Complex(0.0, 0.0));
  const std::size_t n_sections = (p.size() + 1) / 2;
  if (p.size() % 2 == 1) {
    p.emplace_back(0.0, 0.0);
    z.emplace_back(0.0, 0.0);
  }
  z = cplxreal(z);
  p = cplxreal(p);

  Sos sos(n_sections, SosSection{0.0, 0.0, 0.0, 0.0, 0.0, 0.0});
  for (std::size_t si = n_sections; si-- > 0;) {
    const Complex p1 = take(p, idx_worst(p));
    if (is_real(p1) && count_real(p) == 0) {
      // Special case (1): last remaining real pole.
      const Complex z1 = take(z, nearest_idx(z, p1, Which::kReal));
      sos[si] = single_zpksos({z1, Complex(0.0, 0.0)}, {p1, Complex(0.0, 0.0)});
    } else if (p.size() + 1 == z.size() && !is_real(p1) && count_real(p) == 1 &&
               count_real(z) == 1) {
      // Special case (2): one real pole and one real zero left; pair a complex zero.
      const Complex z1 = take(z, nearest_idx(z, p1, Which::kComplex));
      sos[si] = single_zpksos({z1, std::conj(z1)}, {p1, std::conj(p1)});
    } else {
      Complex p2;
      if (is_real(p1)) {
        std::vector<std::size_t> real_idx;
        CVec reals;
        for (std::size_t i = 0; i < p.size(); ++i) {
          if (is_real(p[i])) {
            real_idx.push_back(i);
            reals.push_back(p[i]);
          }
        }
        p2 = take(p, real_idx[idx_worst(reals)]);
      } else {
        p2 = std::conj(p1);
      }
      if (!z.empty()) {
        const Complex z1 = take(z, nearest_idx(z, p1, Which::kAny));
        if (!is_real(z1)) {
          sos[si] = single_zpksos({z1, std::conj(z1)}, {p1, p2});
        } else if (!z.empty()) {
          const Complex z2 = take(z, nearest_idx(z, p1, Which::kReal));
          sos[si] = single_zpksos({z1, z2}, {p1, p2});
        } else {
          sos[si] = single_zpksos({z1}, {p1, p2});
        }
      } else {
        sos[si] = single_zpksos({}, {p1, p2});
      }
    }
  }
  for (int i = 0; i < 3; ++i) sos[0][static_cast<std::size_t>(i)] *= zpk.k;
  return sos;
}

std::complex<double> sos_response(const Sos& sos, double f_hz, double fs_hz) {
  const double w = 2.0 * kPi * f_hz / fs_hz;
  const Complex e1 = std::polar(1.0, -w);
  const Complex e2 = std::polar(1.0, -2.0 * w);
  Complex h(1.0, 0.0);
  for (const SosSection& s : sos) {
    h *= (s[0] + s[1] * e1 + s[2] * e2) / (s[3] + s[4] * e1 + s[5] * e2);
  }
  return h;
}

std::complex<double> tf_response(const TransferFunction& tf, double f_hz, double fs_hz) {
  const double w = 2.0 * kPi * f_hz / fs_hz;
  const auto eval = [w](const std::vector<double>& c) {
    Complex acc(0.0, 0.0);
    for (std::size_t i = 0; i < c.size(); ++i) acc += c[i] * std::polar(1.0, -w * static_cast<double>(i));
    return acc;
  };
  return eval(tf.b) / eval(tf.a);
}

// ---------------------------------------------------------------------------
// Filtering

std::vector<double> sosfilt(const Sos& sos, const std::vector<double>& x,
                            std::vector<std::array<double, 2>>& zi) {
  validate_sos(sos);
  require(zi.size() == sos.size(), "zi.size", static_cast<double>(zi.size()),
          "must equal the number of sections " + std::to_string(sos.size()));
  std::vector<double> y(x);
  for (double& v : y) {
    double x_cur = v;
    for (std::size_t s = 0; s < sos.size(); ++s) {
      const SosSection& c = sos[s];
      const double x_new = c[0] * x_cur + zi[s][0];
      zi[s][0] = c[1] * x_cur - c[4] * x_new + zi[s][1];
      zi[s][1] = c[2] * x_cur - c[5] * x_new;
      x_cur = x_new;
    }
    v = x_cur;
  }
  return y;
}

std::vector<double> sosfilt(const Sos& sos, const std::vector<double>& x) {
  std::vector<std::array<double, 2>> zi(sos.size(), std::array<double, 2>{0.0, 0.0});
  return sosfilt(sos, x, zi);
}

std::vector<double> lfilter_zi(const TransferFunction& tf_in) {
  validate_tf(tf_in);
  std::vector<double> b = tf_in.b;
  std::vector<double> a = tf_in.a;
  if (a[0] != 1.0) {
    const double a0 = a[0];
    for (double& v : b) v /= a0;
    for (double& v : a) v /= a0;
  }
  const std::size_t n = std::max(a.size(), b.size());
  a.resize(n, 0.0);
  b.resize(n, 0.0);
  if (n == 1) return {};
  const Eigen::Index m = static_cast<Eigen::Index>(n - 1);
  // I - companion(a)^T: first column 1 + a1, a2, ...; -1 on the superdiagonal.
  Eigen::MatrixXd iminus_a = Eigen::MatrixXd::Identity(m, m);
  Eigen::VectorXd rhs(m);
  for (Eigen::Index i = 0; i < m; ++i) {
    iminus_a(i, 0) += a[static_cast<std::size_t>(i) + 1];
    if (i + 1 < m) iminus_a(i, i + 1) -= 1.0;
    rhs(i) = b[static_cast<std::size_t>(i) + 1] - a[static_cast<std::size_t>(i) + 1] * b[0];
  }
  const Eigen::VectorXd zi = iminus_a.partialPivLu().solve(rhs);
  return std::vector<double>(zi.data(), zi.data() + zi.size());
}

std::vector<std::array<double, 2>> sosfilt_zi(const Sos& sos) {
  validate_sos(sos);
  std::vector<std::array<double, 2>> zi(sos.size());
  double scale = 1.0;
  for (std::size_t s = 0; s < sos.size(); ++s) {
    const SosSection& c = sos[s];
    const std::vector<double> z =
        lfilter_zi(TransferFunction{{c[0], c[1], c[2]}, {c[3], c[4], c[5]}});
    zi[s] = {scale * z[0], scale * z[1]};
    scale *= (c[0] + c[1] + c[2]) / (c[3] + c[4] + c[5]);
  }
  return zi;
}

std::size_t sosfiltfilt_padlen(const Sos& sos) {
  std::size_t ntaps = 2 * sos.size() + 1;
  std::size_t b2_zero = 0, a2_zero = 0;
  for (const SosSection& s : sos) {
    if (s[2] == 0.0) ++b2_zero;
    if (s[5] == 0.0) ++a2_zero;
  }
  ntaps -= std::min(b2_zero, a2_zero);
  return 3 * ntaps;
}

std::vector<double> sosfiltfilt(const Sos& sos, const std::vector<double>& x,
                                const std::string& name) {
  validate_sos(sos);
  const std::size_t edge = sosfiltfilt_padlen(sos);
  check_finite_positive_len(name, x, edge, "sosfiltfilt");
  const std::vector<double> ext = odd_ext(x, edge);
  const std::vector<std::array<double, 2>> zi = sosfilt_zi(sos);
  std::vector<std::array<double, 2>> state = zi;
  for (auto& s : state) {
    s[0] *= ext.front();
    s[1] *= ext.front();
  }
  std::vector<double> y = sosfilt(sos, ext, state);
  std::reverse(y.begin(), y.end());
  state = zi;
  for (auto& s : state) {
    s[0] *= y.front();
    s[1] *= y.front();
  }
  y = sosfilt(sos, y, state);
  return strip(y, edge);
}

std::vector<double> lfilter(const TransferFunction& tf, const std::vector<double>& x,
                            std::vector<double>& zi) {
  validate_tf(tf);
  const std::size_t n = std::max(tf.a.size(), tf.b.size());
  std::vector<double> b = tf.b, a = tf.a;
  b.resize(n, 0.0);
  a.resize(n, 0.0);
  const double a0 = a[0];
  for (std::size_t i = 0; i < n; ++i) {
    b[i] /= a0;
    a[i] /= a0;
  }
  require(zi.size() == n - 1, "zi.size", static_cast<double>(zi.size()),
          "must equal max(len a, len b) - 1 = " + std::to_string(n - 1));
  std::vector<double> y(x.size());
  for (std::size_t k = 0; k < x.size(); ++k) {
    const double xn = x[k];
    if (n > 1) {
      const double yn = zi[0] + b[0] * xn;
      for (std::size_t i = 0; i + 2 < n; ++i) zi[i] = zi[i + 1] + xn * b[i + 1] - yn * a[i + 1];
      zi[n - 2] = xn * b[n - 1] - yn * a[n - 1];
      y[k] = yn;
    } else {
      y[k] = xn * b[0];
    }
  }
  return y;
}

std::vector<double> lfilter(const TransferFunction& tf, const std::vector<double>& x) {
  std::vector<double> zi(std::max(tf.a.size(), tf.b.size()) - 1, 0.0);
  return lfilter(tf, x, zi);
}

std::size_t filtfilt_padlen(const TransferFunction& tf) {
  return 3 * std::max(tf.a.size(), tf.b.size());
}

std::vector<double> filtfilt(const TransferFunction& tf, const std::vector<double>& x,
                             const std::string& name) {
  validate_tf(tf);
  const std::size_t edge = filtfilt_padlen(tf);
  check_finite_positive_len(name, x, edge, "filtfilt");
  const std::vector<double> ext = odd_ext(x, edge);
  const std::vector<double> zi = lfilter_zi(tf);
  std::vector<double> state = zi;
  for (double& v : state) v *= ext.front();
  std::vector<double> y = lfilter(tf, ext, state);
  std::reverse(y.begin(), y.end());
  state = zi;
  for (double& v : state) v *= y.front();
  y = lfilter(tf, y, state);
  return strip(y, edge);
}

// ---------------------------------------------------------------------------
// Complementary filter

void ComplementaryFilterParams::validate(const std::string& prefix) const {
  require_positive(prefix + ".sample_period_s", sample_period_s);
  const double nyquist = 0.5 / sample_period_s;
  require_in_range(prefix + ".order", order, 1.0, 10.0);
  require(std::isfinite(crossover_hz) && crossover_hz > 0.0 && crossover_hz < nyquist,
          prefix + ".crossover_hz", crossover_hz,
          "must lie in (0, 1/(2 sample_period_s)) = (0, " + format_value(nyquist) + ")");
  require_in_range(prefix + ".noise_order", noise_order, 0.0, 10.0);
  if (noise_order > 0) {
    require(std::isfinite(noise_cutoff_hz) && noise_cutoff_hz > crossover_hz &&
                noise_cutoff_hz < nyquist,
            prefix + ".noise_cutoff_hz", noise_cutoff_hz,
            "must lie in (crossover_hz, 1/(2 sample_period_s)) = (" + format_value(crossover_hz) +
                ", " + format_value(nyquist) + ")");
  }
  const int mode = static_cast<int>(drift_removal);
  require(mode >= 0 && mode <= 2, prefix + ".drift_removal", mode,
          "must be none (0), remove_mean (1) or fit_to_encoder (2)");
}

ComplementaryFilter::ComplementaryFilter(const ComplementaryFilterParams& params)
    : params_(params) {
  params_.validate();
  const double fs = 1.0 / params_.sample_period_s;
  low_sos_ = butter_sos(params_.order, params_.crossover_hz, fs, FilterBand::kLowPass,
                        "complementary_filter");
  high_sos_ = butter_sos(params_.order, params_.crossover_hz, fs, FilterBand::kHighPass,
                         "complementary_filter");
  if (params_.noise_order > 0) {
    noise_sos_ = butter_sos(params_.noise_order, params_.noise_cutoff_hz, fs,
                            FilterBand::kLowPass, "complementary_filter.noise");
  }
}

double ComplementaryFilter::low_pass_gain(double f_hz) const {
  return std::norm(sos_response(low_sos_, f_hz, 1.0 / params_.sample_period_s));
}

double ComplementaryFilter::high_pass_gain(double f_hz) const {
  return 1.0 - low_pass_gain(f_hz);
}

std::size_t ComplementaryFilter::min_samples() const {
  std::size_t pad = sosfiltfilt_padlen(low_sos_);
  if (!noise_sos_.empty()) pad = std::max(pad, sosfiltfilt_padlen(noise_sos_));
  return pad + 1;
}

std::vector<double> ComplementaryFilter::low_pass(const std::vector<double>& x,
                                                  const std::string& name) const {
  return sosfiltfilt(low_sos_, x, name);
}

std::vector<double> ComplementaryFilter::high_pass(const std::vector<double>& x,
                                                   const std::string& name) const {
  std::vector<double> y = low_pass(x, name);
  for (std::size_t i = 0; i < y.size(); ++i) y[i] = x[i] - y[i];
  return y;
}

std::vector<double> ComplementaryFilter::noise_low_pass(const std::vector<double>& a,
                                                        const std::string& name) const {
  if (noise_sos_.empty()) {
    require_finite_signal(name, a);
    return a;
  }
  return sosfiltfilt(noise_sos_, a, name);
}

std::vector<double> ComplementaryFilter::double_integrate(const std::vector<double>& a) const {
  const double half_h = 0.5 * params_.sample_period_s;
  std::vector<double> z(a.size(), 0.0);
  double v = 0.0;
  for (std::size_t k = 1; k < a.size(); ++k) {
    const double v_next = v + half_h * (a[k - 1] + a[k]);
    z[k] = z[k - 1] + half_h * (v + v_next);
    v = v_next;
  }
  return z;
}

PoiEstimate ComplementaryFilter::estimate(const std::vector<double>& encoder_m,
                                          const std::vector<double>& accelerometer) const {
  const std::string enc_name = "encoder_m";
  const std::string acc_name = "accelerometer_m_per_s2";
  require(accelerometer.size() == encoder_m.size(), acc_name + ".size",
          static_cast<double>(accelerometer.size()),
          "must equal " + enc_name + ".size = " + std::to_string(encoder_m.size()));
  const std::size_t min_n = min_samples();
  require(encoder_m.size() >= min_n, enc_name + ".size", static_cast<double>(encoder_m.size()),
          "must be at least " + std::to_string(min_n) + " samples (filter padding + 1)");
  require_finite_signal(enc_name, encoder_m);
  require_finite_signal(acc_name, accelerometer);

  std::vector<double> a = noise_low_pass(accelerometer, acc_name);
  const std::size_t n = a.size();
  if (params_.drift_removal == DriftRemoval::kRemoveMean && n > 1) {
    // The trapezoidal mean, so that the integrated velocity ends at exactly 0.
    double trapz = 0.0;
    for (std::size_t k = 1; k < n; ++k) trapz += 0.5 * (a[k - 1] + a[k]);
    const double mean_a = trapz / static_cast<double>(n - 1);
    for (double& v : a) v -= mean_a;
  }
  PoiEstimate out;
  out.z_acc_m = double_integrate(a);
  std::vector<double>& z = out.z_acc_m;
  if (params_.drift_removal == DriftRemoval::kRemoveMean) {
    const double mean_z = std::accumulate(z.begin(), z.end(), 0.0) / static_cast<double>(n);
    for (double& v : z) v -= mean_z;
  } else if (params_.drift_removal == DriftRemoval::kFitToEncoder) {
    // Least squares c0 + c1 u + c2 u^2 ~ y - z on u in [-1, 1] (well conditioned).
    Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
    Eigen::Vector3d atb = Eigen::Vector3d::Zero();
    const double scale = n > 1 ? 2.0 / static_cast<double>(n - 1) : 0.0;
    for (std::size_t k = 0; k < n; ++k) {
      const double u = static_cast<double>(k) * scale - 1.0;
      const Eigen::Vector3d phi(1.0, u, u * u);
      ata += phi * phi.transpose();
      atb += phi * (encoder_m[k] - z[k]);
    }
    const Eigen::Vector3d c = ata.ldlt().solve(atb);
    for (std::size_t k = 0; k < n; ++k) {
      const double u = static_cast<double>(k) * scale - 1.0;
      z[k] += c(0) + u * (c(1) + u * c(2));
    }
  }
  out.low_part_m = low_pass(encoder_m, enc_name);
  out.high_part_m = high_pass(z, "z_acc_m");
  out.z_hat_m.resize(n);
  for (std::size_t k = 0; k < n; ++k) out.z_hat_m[k] = out.low_part_m[k] + out.high_part_m[k];
  return out;
}

}  // namespace poi_motion
