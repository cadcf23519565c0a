// Discrete SISO transfer-function algebra and lifted operators (see lti.hpp).
#include "poi_motion/learning/lti.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

#include "poi_motion/validation.hpp"

namespace poi_motion {

// --- polynomials -------------------------------------------------------------

Polynomial poly_multiply(const Polynomial& p, const Polynomial& q) {
  if (p.empty() || q.empty()) return {};
  Polynomial r(p.size() + q.size() - 1, 0.0);
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p[i] == 0.0) continue;
    for (std::size_t j = 0; j < q.size(); ++j) r[i + j] += p[i] * q[j];
  }
  return r;
}

Polynomial poly_add(const Polynomial& p, const Polynomial& q) {
  Polynomial r(std::max(p.size(), q.size()), 0.0);
  for (std::size_t i = 0; i < p.size(); ++i) r[i] += p[i];
  for (std::size_t i = 0; i < q.size(); ++i) r[i] += q[i];
  return r;
}

Polynomial poly_scale(const Polynomial& p, double s) {
  Polynomial r = p;
  for (double& v : r) v *= s;
  return r;
}

Polynomial poly_power(const Polynomial& p, int n) {
  require(n >= 0, "poly_power.n", n, "must be >= 0");
  Polynomial r{1.0};
  for (int i = 0; i < n; ++i) r = poly_multiply(r, p);
  return r;
}

Polynomial poly_trim(const Polynomial& p) {
  std::size_t n = p.size();
  while (n > 0 && p[n - 1] == 0.0) --n;
  return Polynomial(p.begin(), p.begin() + static_cast<std::ptrdiff_t>(n));
}

bool poly_is_zero(const Polynomial& p) {
  return std::all_of(p.begin(), p.end(), [](double v) { return v == 0.0; });
}

Polynomial backward_difference(int n) { return poly_power(Polynomial{1.0, -1.0}, n); }

std::vector<std::complex<double>> poly_roots(const Polynomial& p_in) {
  // Drop leading zeros (roots at infinity) and trailing zeros (roots at 0).
  std::size_t lead = 0;
  while (lead < p_in.size() && p_in[lead] == 0.0) ++lead;
  if (lead == p_in.size()) return {};
  std::size_t end = p_in.size();
  while (end > lead && p_in[end - 1] == 0.0) --end;
  const std::size_t zeros_at_origin = p_in.size() - end;
  const Polynomial p(p_in.begin() + static_cast<std::ptrdiff_t>(lead),
                     p_in.begin() + static_cast<std::ptrdiff_t>(end));
  std::vector<std::complex<double>> roots;
  const Eigen::Index n = static_cast<Eigen::Index>(p.size()) - 1;
  if (n > 0) {
    // Companion matrix of z^n + (p1/p0) z^(n-1) + ... + pn/p0: first row -p_i/p0,
    // ones on the subdiagonal.
    Eigen::MatrixXd comp = Eigen::MatrixXd::Zero(n, n);
    for (Eigen::Index i = 0; i < n; ++i) comp(0, i) = -p[static_cast<std::size_t>(i) + 1] / p[0];
    for (Eigen::Index i = 1; i < n; ++i) comp(i, i - 1) = 1.0;
    Eigen::EigenSolver<Eigen::MatrixXd> es(comp, false);
    const Eigen::VectorXcd ev = es.eigenvalues();
    for (Eigen::Index i = 0; i < ev.size(); ++i) roots.push_back(ev(i));
  }
  for (std::size_t i = 0; i < zeros_at_origin; ++i) roots.emplace_back(0.0, 0.0);
  return roots;
}

double max_root_modulus(const Polynomial& p) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  if (p.empty() || p[0] == 0.0) return kInf;
  for (double v : p) {
    if (!std::isfinite(v)) return kInf;
  }
  double m = 0.0;
  for (const std::complex<double>& r : poly_roots(p)) m = std::max(m, std::abs(r));
  return m;
}

bool is_stable(const Polynomial& den, double max_modulus) { return max_root_modulus(den) < max_modulus; }

// --- transfer functions ------------------------------------------------------

void validate_transfer_function(const TransferFunction& g, const std::string& name) {
  if (g.b.empty()) throw ConfigError(name + ".b: must have at least one coefficient");
  if (g.a.empty()) throw ConfigError(name + ".a: must have at least one coefficient");
  for (std::size_t i = 0; i < g.b.size(); ++i) require_finite(name + ".b[" + std::to_string(i) + "]", g.b[i]);
  for (std::size_t i = 0; i < g.a.size(); ++i) require_finite(name + ".a[" + std::to_string(i) + "]", g.a[i]);
  require(g.a[0] != 0.0, name + ".a[0]", g.a[0], "must be != 0 (causal transfer function)");
}

TransferFunction tf_normalized(const TransferFunction& g, const std::string& name) {
  validate_transfer_function(g, name);
  TransferFunction r = g;
  const double a0 = g.a[0];
  if (a0 != 1.0) {
    for (double& v : r.b) v /= a0;
    for (double& v : r.a) v /= a0;
    r.a[0] = 1.0;
  }
  return r;
}

TransferFunction tf_gain(double k) { return TransferFunction{{k}, {1.0}}; }

TransferFunction tf_delay(std::size_t n) {
  TransferFunction t{std::vector<double>(n + 1, 0.0), {1.0}};
  t.b[n] = 1.0;
  return t;
}

TransferFunction tf_scale(const TransferFunction& g, double k) { return TransferFunction{poly_scale(g.b, k), g.a}; }

TransferFunction series(const TransferFunction& g1, const TransferFunction& g2) {
  return TransferFunction{poly_multiply(g1.b, g2.b), poly_multiply(g1.a, g2.a)};
}

TransferFunction parallel(const TransferFunction& g1, const TransferFunction& g2) {
  return TransferFunction{poly_add(poly_multiply(g1.b, g2.a), poly_multiply(g2.b, g1.a)),
                          poly_multiply(g1.a, g2.a)};
}

TransferFunction feedback(const TransferFunction& g, const TransferFunction& h) {
  return TransferFunction{poly_multiply(g.b, h.a),
                          poly_add(poly_multiply(g.a, h.a), poly_multiply(g.b, h.b))};
}

TransferFunction sensitivity(const TransferFunction& p, const TransferFunction& c) {
  const Polynomial apac = poly_multiply(p.a, c.a);
  return TransferFunction{apac, poly_add(apac, poly_multiply(p.b, c.b))};
}

TransferFunction process_sensitivity(const TransferFunction& p, const TransferFunction& c) {
  return TransferFunction{poly_multiply(p.b, c.a),
                          poly_add(poly_multiply(p.a, c.a), poly_multiply(p.b, c.b))};
}

TransferFunction inferential_process_sensitivity(const TransferFunction& py, const TransferFunction& pz,
                                                 const TransferFunction& c) {
  const Polynomial char_poly = poly_add(poly_multiply(py.a, c.a), poly_multiply(py.b, c.b));
  const TransferFunction ny = tf_normalized(py, "py"), nz = tf_normalized(pz, "pz");
  if (poly_trim(ny.a) == poly_trim(nz.a)) {
    // S P^z = (ay ac) / (ay ac + by bc) * bz / az with az = ay (up to the scale a0).
    return TransferFunction{poly_scale(poly_multiply(pz.b, c.a), py.a[0] / pz.a[0]), char_poly};
  }
  return TransferFunction{poly_multiply(poly_multiply(py.a, c.a), pz.b), poly_multiply(char_poly, pz.a)};
}

std::vector<double> impulse_response(const TransferFunction& g, std::size_t n) {
  std::vector<double> x(n, 0.0);
  if (n > 0) x[0] = 1.0;
  return apply_tf(g, x);
}

std::complex<double> frequency_response(const TransferFunction& g, double f_hz, double fs_hz) {
  return tf_response(g, f_hz, fs_hz);
}

// --- LtiFilter ---------------------------------------------------------------

LtiFilter::LtiFilter(const TransferFunction& g) {
  validate_transfer_function(g, "tf");
  const std::size_t len = std::max(g.a.size(), g.b.size());
  n_ = len - 1;
  const long double a0 = g.a[0];
  b_.assign(len, 0.0L);
  a_.assign(len, 0.0L);
  for (std::size_t i = 0; i < g.b.size(); ++i) b_[i] = static_cast<long double>(g.b[i]) / a0;
  for (std::size_t i = 0; i < g.a.size(); ++i) a_[i] = static_cast<long double>(g.a[i]) / a0;
  a_[0] = 1.0L;
  cap_ = n_ + kChunk;
  xh_.assign(cap_, 0.0L);
  yh_.assign(cap_, 0.0L);
  pos_ = n_;
}

void LtiFilter::compact() {
  std::copy(xh_.begin() + static_cast<std::ptrdiff_t>(pos_ - n_), xh_.begin() + static_cast<std::ptrdiff_t>(pos_),
            xh_.begin());
  std::copy(yh_.begin() + static_cast<std::ptrdiff_t>(pos_ - n_), yh_.begin() + static_cast<std::ptrdiff_t>(pos_),
            yh_.begin());
  pos_ = n_;
}

void LtiFilter::filter(const double* in, double* out, std::size_t n) {
  for (std::size_t k = 0; k < n; ++k) out[k] = step(in[k]);
}

void LtiFilter::filter_transpose(const double* in, double* out, std::size_t n) {
  reset();
  for (std::size_t k = n; k-- > 0;) out[k] = step(in[k]);
  reset();
}

void LtiFilter::reset() {
  std::fill(xh_.begin(), xh_.end(), 0.0L);
  std::fill(yh_.begin(), yh_.end(), 0.0L);
  pos_ = n_;
}

// --- lifted operators --------------------------------------------------------

std::vector<double> apply_tf(const TransferFunction& g, const std::vector<double>& x) {
  LtiFilter f(g);
  std::vector<double> y(x.size());
  f.filter(x.data(), y.data(), x.size());
  return y;
}

std::vector<double> apply_tf_transpose(const TransferFunction& g, const std::vector<double>& y) {
  LtiFilter f(g);
  std::vector<double> x(y.size());
  f.filter_transpose(y.data(), x.data(), y.size());
  return x;
}

std::vector<double> time_advance(const std::vector<double>& x, std::size_t n) {
  std::vector<double> y(x.size(), 0.0);
  for (std::size_t k = 0; k + n < x.size(); ++k) y[k] = x[k + n];
  return y;
}

std::vector<double> time_advance_transpose(const std::vector<double>& y, std::size_t n) {
  std::vector<double> x(y.size(), 0.0);
  for (std::size_t k = n; k < y.size(); ++k) x[k] = y[k - n];
  return x;
}

}  // namespace poi_motion
