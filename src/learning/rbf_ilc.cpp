// Rational-basis-function ILC (see rbf_ilc.hpp for the equations).
//
// One inner iteration = one streamed pass over the trial in blocks of
// kBlock samples.  Per block, in this order (all filters carry their state
// from block to block, so the result is the filtering of the whole trial):
//   [x, Gx, d°] --B°^-1--> [q, Gq, s]        (Gx = G x is computed once per update)
//   q, Gq --xi^A--> U, GU  (one column per nonzero xi_i^A, i = 0 first if present)
//   y = sum_i w_i U_i = A° q,  Gy = sum_i w_i GU_i   (w = 1 for xi_0^A, theta_i otherwise)
//   [y, Gy] --B°^-1--> [z, Gz];  z, Gz --xi^B--> Z, GZ;  s --xi^B--> V
//   Jac_i = U_i - Z_i,  G Jac_i = GU_i - GZ_i;  Jac_Kv = v, Jac_Ka = x
//   f° = y + Kv° v + Ka° x,  G f° = Gy + Kv° Gv + Ka° Gx
// (G q = G B°^-1 x = B°^-1 G x and G z = B°^-1 A° G q because lower-triangular
// Toeplitz operators commute), and the inner products of (N1) or (N2) are
// accumulated with small GEMMs over the nonzero columns only.  The only
// recursive filter inside the pass is the all-pole B°^-1, in double when B°
// is well conditioned (eps ||h||_1 ||a||_1 / |a0| <= 1e-13, h its impulse
// response) and in long double otherwise (RbfFilterPrecision).
#include "poi_motion/learning/rbf_ilc.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "poi_motion/validation.hpp"

namespace poi_motion {
namespace {

constexpr std::size_t kBlock = 256;
constexpr double kFlushBelow = LtiFilter::kFlushBelow;

using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMap = Eigen::Map<RowMat>;

std::string poly_string(const Polynomial& p) {
  std::string s = "[";
  for (std::size_t i = 0; i < p.size(); ++i) s += (i ? ", " : "") + format_value(p[i]);
  return s + "]";
}

// 1 / a on NC channels, direct form I in T (double or long double):
//   y[k] = x[k] / a0 - sum_{m>=1} (a_m / a0) y[k-m].
// Channel-major blocks: channel c of a block is in[c * stride + k].  Each
// channel keeps its output history in a buffer of n + kBlock samples whose
// first n are carried from block to block; the NC recursions run side by
// side with one accumulator each (independent dependency chains).
template <typename T, int NC>
class AllPoleBank {
 public:
  explicit AllPoleBank(const Polynomial& a) : n_(a.size() - 1) {
    const T a0 = static_cast<T>(a[0]);
    inv_a0_ = T(1) / a0;
    an_.assign(n_ + 1, T(0));
    for (std::size_t m = 1; m <= n_; ++m) an_[m] = static_cast<T>(a[m]) / a0;
    y_.assign((n_ + kBlock) * NC, T(0));
  }

  void process(const double* in, double* out, std::size_t len, std::size_t stride) {
    const std::size_t n = n_, cap = n_ + kBlock;
    T* y = y_.data();
    const T* an = an_.data();
    for (std::size_t k = 0; k < len; ++k) {
      T acc[NC];
      for (int c = 0; c < NC; ++c) acc[c] = inv_a0_ * static_cast<T>(in[c * stride + k]);
      for (std::size_t m = n; m >= 1; --m) {  // y[k-1] last: the short dependency chain
        const T am = an[m];
        for (int c = 0; c < NC; ++c) acc[c] -= am * y[c * cap + n + k - m];
      }
      for (int c = 0; c < NC; ++c) {
        // A decaying output (e.g. during a hold phase) would reach the denormal
        // range, where arithmetic is ~100x slower: flush it (see lti.hpp).
        if (acc[c] < T(kFlushBelow) && acc[c] > -T(kFlushBelow)) acc[c] = T(0);
        y[c * cap + n + k] = acc[c];
        out[c * stride + k] = static_cast<double>(acc[c]);
      }
    }
    for (int c = 0; c < NC; ++c) std::copy(y + c * cap + len, y + c * cap + len + n, y + c * cap);
  }

 private:
  std::size_t n_;
  T inv_a0_ = T(1);
  std::vector<T> an_, y_;
};

// The all-pole bank of NC channels in the precision chosen for this pass.
template <int NC>
class DenominatorBank {
 public:
  DenominatorBank(const Polynomial& a, bool extended)
      : extended_(extended), d_(extended ? Polynomial{1.0} : a), ld_(extended ? a : Polynomial{1.0}) {}
  void process(const double* in, double* out, std::size_t len, std::size_t stride) {
    if (extended_) {
      ld_.process(in, out, len, stride);
    } else {
      d_.process(in, out, len, stride);
    }
  }

 private:
  bool extended_;
  AllPoleBank<double, NC> d_;
  AllPoleBank<long double, NC> ld_;
};

// eps ||h||_1 ||a||_1 / |a0| for 1 / a (h: impulse response over len
// samples, the trial length up to 4000): a bound on the relative error
// amplification of the recursion in double.
double double_recursion_error_bound(const Polynomial& a, std::size_t len) {
  const std::size_t n = a.size() - 1;
  std::vector<double> h(len, 0.0);
  double l1 = 0.0;
  for (std::size_t k = 0; k < len; ++k) {
    double acc = k == 0 ? 1.0 : 0.0;
    for (std::size_t m = 1; m <= n && m <= k; ++m) acc -= a[m] * h[k - m];
    h[k] = acc / a[0];
    l1 += std::fabs(h[k]);
  }
  double asum = 0.0;
  for (double c : a) asum += std::fabs(c);
  return std::numeric_limits<double>::epsilon() * l1 * asum / std::fabs(a[0]);
}

// One input stream through nc FIR filters (one polynomial each, trailing
// zeros dropped); output channel-major, channel c at out[c * kBlock + k].
// The last L input samples are kept as history.
class FirBank {
 public:
  explicit FirBank(const std::vector<Polynomial>& polys) : nc_(polys.size()) {
    std::size_t len = 1;
    for (const Polynomial& p : polys) {
      const Polynomial t = poly_trim(p);
      coef_.push_back(t.empty() ? Polynomial{0.0} : t);
      len = std::max(len, coef_.back().size());
    }
    l_ = len - 1;
    buf_.assign(l_ + kBlock, 0.0);
  }

  void process(const double* in, std::size_t len, double* out) {
    if (nc_ == 0) return;
    std::copy(in, in + len, buf_.begin() + static_cast<std::ptrdiff_t>(l_));
    const double* base = buf_.data() + l_;
    for (std::size_t c = 0; c < nc_; ++c) {
      const Polynomial& h = coef_[c];
      double* o = out + c * kBlock;
      const double h0 = h[0];
      for (std::size_t k = 0; k < len; ++k) o[k] = h0 * base[k];
      for (std::size_t m = 1; m < h.size(); ++m) {
        const double hm = h[m];
        const double* xm = base - m;
        for (std::size_t k = 0; k < len; ++k) o[k] += hm * xm[k];
      }
    }
    std::copy(buf_.begin() + static_cast<std::ptrdiff_t>(len),
              buf_.begin() + static_cast<std::ptrdiff_t>(len + l_), buf_.begin());
  }

 private:
  std::size_t nc_, l_ = 0;
  std::vector<Polynomial> coef_;
  std::vector<double> buf_;
};

void check_signal(const std::string& name, const std::vector<double>& s, std::size_t n) {
  require(s.size() == n, "rbf_ilc." + name + ".size()", static_cast<double>(s.size()),
          "must equal the trial length N = " + std::to_string(n));
  require_finite_signal("rbf_ilc." + name, s);
}

}  // namespace

// ---------------------------------------------------------------------------

RationalBasis RationalBasis::seed_section_4_3() {
  const Polynomial d1 = backward_difference(1), d2 = backward_difference(2);
  RationalBasis b;
  b.xi_a = {{0.0}, {1.0}, d1, d2, {0.0}, {0.0}};
  b.xi_b = {{1.0}, {0.0}, {0.0}, {0.0}, d1, d2};
  return b;
}

RationalBasis RationalBasis::seed_section_5_2() {
  RationalBasis b;
  b.xi_a.assign(10, Polynomial{0.0});
  b.xi_b.assign(10, Polynomial{0.0});
  b.xi_b[0] = {1.0};
  for (int m = 0; m <= 4; ++m) b.xi_a[static_cast<std::size_t>(m) + 1] = backward_difference(m);
  for (int m = 1; m <= 4; ++m) b.xi_b[static_cast<std::size_t>(m) + 5] = backward_difference(m);
  return b;
}

RationalBasis RationalBasis::none() {
  RationalBasis b;
  b.xi_a = {{0.0}};
  b.xi_b = {{1.0}};
  return b;
}

const char* to_string(RbfIlcStatus s) {
  switch (s) {
    case RbfIlcStatus::kOk: return "ok";
    case RbfIlcStatus::kConverged: return "converged";
    case RbfIlcStatus::kStoppedRankDeficient: return "stopped_rank_deficient";
    case RbfIlcStatus::kStoppedUnstable: return "stopped_unstable";
    case RbfIlcStatus::kInitialUnstable: return "initial_unstable";
  }
  return "unknown";
}

void RbfIlcParams::validate(const std::string& prefix) const {
  const std::string bp = prefix + ".basis";
  require(!basis.xi_a.empty(), bp + ".xi_a.size()", 0.0, "must be n_theta + 1 >= 1 (xi_0^A .. xi_n^A)");
  require(basis.xi_b.size() == basis.xi_a.size(), bp + ".xi_b.size()", static_cast<double>(basis.xi_b.size()),
          "must equal " + bp + ".xi_a.size() = " + std::to_string(basis.xi_a.size()));
  for (std::size_t i = 0; i < basis.xi_a.size(); ++i) {
    for (std::size_t m = 0; m < basis.xi_a[i].size(); ++m)
      require_finite(bp + ".xi_a[" + std::to_string(i) + "][" + std::to_string(m) + "]", basis.xi_a[i][m]);
    for (std::size_t m = 0; m < basis.xi_b[i].size(); ++m)
      require_finite(bp + ".xi_b[" + std::to_string(i) + "][" + std::to_string(m) + "]", basis.xi_b[i][m]);
  }
  const Polynomial& b0 = basis.xi_b[0];
  require(!b0.empty() && b0[0] == 1.0, bp + ".xi_b[0][0]", b0.empty() ? 0.0 : b0[0],
          "must be 1 (xi_0^B monic, Definition 3.1)");
  for (std::size_t i = 1; i < basis.xi_a.size(); ++i) {
    if (poly_is_zero(basis.xi_a[i]) && poly_is_zero(basis.xi_b[i]))
      throw ConfigError(bp + ".xi_a[" + std::to_string(i) + "] = " + poly_string(basis.xi_a[i]) +
                        ": basis function " + std::to_string(i) +
                        " is zero in both xi_a and xi_b (its parameter would be undetermined)");
  }
  const std::size_t n_p = basis.xi_a.size() - 1 + (learn_kv_ka ? 2 : 0);
  require(n_p >= 1, prefix + ".learn_kv_ka", learn_kv_ka ? 1.0 : 0.0,
          "must be true when the basis has n_theta = 0 (nothing to learn)");

  require(std::isfinite(max_pole_modulus) && max_pole_modulus > 0.0 && max_pole_modulus <= 1.0,
          prefix + ".max_pole_modulus", max_pole_modulus, "must lie in (0, 1]");
  const double m0 = max_root_modulus(b0);
  require(m0 < max_pole_modulus, bp + ".xi_b[0]", m0,
          "max root modulus of xi_0^B = B(theta = 0) must be < max_pole_modulus = " +
              format_value(max_pole_modulus));

  validate_transfer_function(model, prefix + ".model");
  if (poly_is_zero(model.b))
    throw ConfigError(prefix + ".model.b = " + poly_string(model.b) +
                      ": must not be all zero (set the model G = S^ P^z)");
  const double mg = max_root_modulus(model.a);
  require(mg < 1.0, prefix + ".model.a", mg,
          "max pole modulus of the model G must be < 1 (G = S^ P^z must be stable; build it as one "
          "rational TF, lti.hpp inferential_process_sensitivity)");

  require_positive(prefix + ".w_e", w_e);
  require_non_negative(prefix + ".w_f", w_f);
  require_non_negative(prefix + ".w_df", w_df);
  require(k_max >= 1 && k_max <= 100000, prefix + ".k_max", k_max, "must lie in [1, 100000]");
  require(advance_samples >= 0, prefix + ".advance_samples", advance_samples, "must be >= 0");
  require_non_negative(prefix + ".step_tolerance", step_tolerance);
  require(max_step_halvings >= 0 && max_step_halvings <= 60, prefix + ".max_step_halvings", max_step_halvings,
          "must lie in [0, 60]");
  require(std::isfinite(rank_tolerance) && rank_tolerance > 0.0 && rank_tolerance < 1.0,
          prefix + ".rank_tolerance", rank_tolerance, "must lie in (0, 1)");
}

// ---------------------------------------------------------------------------

struct RbfIlc::Trial {
  std::size_t n = 0;
  std::vector<double> x, v;     // advanced r'', r'
  std::vector<double> e0;       // e_j + G f_j
  std::vector<double> c;        // w_e G^T e0 + w_df f_j
  std::vector<double> fj;       // f_j
  std::vector<double> gv, gx;   // G v, G x
  std::vector<double> mv, mx;   // M v, M x (kAppendixA only)
};

struct RbfIlc::PassResult {
  double cost = 0.0;
  bool extended_precision = false;  // B°^-1 ran in long double
  Eigen::MatrixXd a;      // normal matrix (n_p x n_p)
  Eigen::VectorXd rhs;    // right-hand side
  Eigen::VectorXd diag;   // Jac_i^T M Jac_i
};

RbfIlc::RbfIlc(const RbfIlcParams& params) : p_(params) {
  p_.validate("rbf_ilc");
  n_theta_ = p_.basis.n_theta();
  has_a0_ = !poly_is_zero(p_.basis.xi_a[0]);
  for (std::size_t i = 1; i <= n_theta_; ++i) {
    if (!poly_is_zero(p_.basis.xi_a[i])) a_set_.push_back(i);
    if (!poly_is_zero(p_.basis.xi_b[i])) b_set_.push_back(i);
  }
}

FeedforwardParameters RbfIlc::initial(double kv_n_s_per_m, double ka_kg) const {
  FeedforwardParameters f;
  f.theta = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(n_theta_));
  f.kv_n_s_per_m = kv_n_s_per_m;
  f.ka_kg = ka_kg;
  return f;
}

Polynomial RbfIlc::combine(const std::vector<Polynomial>& xi, const Eigen::VectorXd& theta) const {
  require(theta.size() == static_cast<Eigen::Index>(n_theta_), "rbf_ilc.theta.size()",
          static_cast<double>(theta.size()), "must equal n_theta = " + std::to_string(n_theta_));
  Polynomial p = xi[0];
  for (std::size_t i = 1; i <= n_theta_; ++i) p = poly_add(p, poly_scale(xi[i], theta(static_cast<Eigen::Index>(i) - 1)));
  return p;
}

Polynomial RbfIlc::numerator(const Eigen::VectorXd& theta) const {
  const Polynomial a = combine(p_.basis.xi_a, theta);
  return a.empty() ? Polynomial{0.0} : a;
}

Polynomial RbfIlc::denominator(const Eigen::VectorXd& theta) const { return combine(p_.basis.xi_b, theta); }

double RbfIlc::pole_modulus(const Eigen::VectorXd& theta) const { return max_root_modulus(denominator(theta)); }

bool RbfIlc::is_stable(const Eigen::VectorXd& theta) const { return pole_modulus(theta) < p_.max_pole_modulus; }

void RbfIlc::check_parameters(const FeedforwardParameters& p) const {
  require(p.theta.size() == static_cast<Eigen::Index>(n_theta_), "rbf_ilc.theta.size()",
          static_cast<double>(p.theta.size()), "must equal n_theta = " + std::to_string(n_theta_));
  for (Eigen::Index i = 0; i < p.theta.size(); ++i)
    require_finite("rbf_ilc.theta[" + std::to_string(i) + "]", p.theta(i));
  require_finite("rbf_ilc.kv_n_s_per_m", p.kv_n_s_per_m);
  require_finite("rbf_ilc.ka_kg", p.ka_kg);
}

std::size_t RbfIlc::check_reference(const std::vector<double>& r_dot, const std::vector<double>& r_ddot) const {
  const std::size_t n = r_ddot.size();
  require(n > static_cast<std::size_t>(p_.advance_samples), "rbf_ilc.r_ddot.size()", static_cast<double>(n),
          "must be > advance_samples = " + std::to_string(p_.advance_samples));
  check_signal("r_dot", r_dot, n);
  check_signal("r_ddot", r_ddot, n);
  return n;
}

std::vector<double> RbfIlc::feedforward(const FeedforwardParameters& p, const std::vector<double>& r_dot,
                                        const std::vector<double>& r_ddot) const {
  check_parameters(p);
  const std::size_t n = check_reference(r_dot, r_ddot);
  const std::size_t na = static_cast<std::size_t>(p_.advance_samples);
  const double pm = pole_modulus(p.theta);
  require(pm < p_.max_pole_modulus, "rbf_ilc.theta", pm,
          "max root modulus of B(theta) must be < max_pole_modulus = " + format_value(p_.max_pole_modulus) +
              " (refusing to apply an unstable feedforward filter)");
  const std::vector<double> x = time_advance(r_ddot, na), v = time_advance(r_dot, na);
  std::vector<double> f = apply_tf(TransferFunction{numerator(p.theta), denominator(p.theta)}, x);
  for (std::size_t k = 0; k < n; ++k) f[k] += p.kv_n_s_per_m * v[k] + p.ka_kg * x[k];
  return f;
}

RbfIlc::Trial RbfIlc::prepare(const std::vector<double>& r_dot, const std::vector<double>& r_ddot,
                              const std::vector<double>& f_applied, const std::vector<double>& error_m,
                              bool need_m) const {
  const std::size_t n = check_reference(r_dot, r_ddot);
  const std::size_t na = static_cast<std::size_t>(p_.advance_samples);
  check_signal("f_applied", f_applied, n);
  check_signal("error_m", error_m, n);

  Trial t;
  t.n = n;
  t.x = time_advance(r_ddot, na);
  t.v = time_advance(r_dot, na);
  LtiFilter g(p_.model);
  std::vector<double> gf(n);
  g.filter(f_applied.data(), gf.data(), n);
  t.e0.resize(n);
  for (std::size_t k = 0; k < n; ++k) t.e0[k] = error_m[k] + gf[k];
  t.c.resize(n);
  g.filter_transpose(t.e0.data(), t.c.data(), n);
  for (std::size_t k = 0; k < n; ++k) t.c[k] = p_.w_e * t.c[k] + p_.w_df * f_applied[k];
  t.fj = f_applied;
  t.gv.resize(n);
  t.gx.resize(n);
  g.reset();
  g.filter(t.v.data(), t.gv.data(), n);
  g.reset();
  g.filter(t.x.data(), t.gx.data(), n);
  g.reset();
  if (need_m) {
    const double w = p_.w_f + p_.w_df;
    t.mv.resize(n);
    t.mx.resize(n);
    g.filter_transpose(t.gv.data(), t.mv.data(), n);
    g.filter_transpose(t.gx.data(), t.mx.data(), n);
    for (std::size_t k = 0; k < n; ++k) {
      t.mv[k] = p_.w_e * t.mv[k] + w * t.v[k];
      t.mx[k] = p_.w_e * t.mx[k] + w * t.x[k];
    }
  }
  return t;
}

RbfIlc::PassResult RbfIlc::pass(const Trial& t, const Eigen::VectorXd& theta, double kv, double ka,
                                bool normal) const {
  const bool sm = normal && p_.iteration == RbfInnerIteration::kAppendixA;  // d°, s, V needed
  const bool learn = p_.learn_kv_ka;
  const double we = p_.w_e, wf = p_.w_f, wdf = p_.w_df, w = wf + wdf;
  const std::size_t n = t.n;
  const std::size_t np = n_parameters();
  const Eigen::Index inp = static_cast<Eigen::Index>(np);
  const std::size_t nth = n_theta_;
  if (sm && (t.mv.size() != n || t.mx.size() != n))
    throw std::logic_error("rbf_ilc: internal error: M v, M x not prepared for the Appendix A pass");

  // FIR channel layout.  A-channels: [xi_0^A if nonzero] then xi_i^A, i in a_set_.
  std::vector<Polynomial> a_polys;
  std::vector<double> a_weight;               // coefficient of each A-channel in A(theta°)
  std::vector<int> a_col(nth + 1, -1);        // A-channel of basis i (-1: none)
  if (has_a0_) {
    a_col[0] = 0;
    a_polys.push_back(p_.basis.xi_a[0]);
    a_weight.push_back(1.0);
  }
  for (std::size_t i : a_set_) {
    a_col[i] = static_cast<int>(a_polys.size());
    a_polys.push_back(p_.basis.xi_a[i]);
    a_weight.push_back(theta(static_cast<Eigen::Index>(i) - 1));
  }
  std::vector<Polynomial> b_polys;            // xi_i^B, i in b_set_
  std::vector<int> b_col(nth + 1, -1);
  for (std::size_t i : b_set_) {
    b_col[i] = static_cast<int>(b_polys.size());
    b_polys.push_back(p_.basis.xi_b[i]);
  }
  std::vector<Polynomial> s_polys{p_.basis.xi_b[0]};  // V channels: xi_0^B, then b_set_
  for (std::size_t i : b_set_) s_polys.push_back(p_.basis.xi_b[i]);
  const std::size_t na = a_polys.size(), nb = b_polys.size(), ns = s_polys.size();

  const Polynomial bden = poly_trim(denominator(theta));
  bool extended = p_.filter_precision == RbfFilterPrecision::kLongDouble;
  if (p_.filter_precision == RbfFilterPrecision::kAuto)
    extended = double_recursion_error_bound(bden, std::min<std::size_t>(n, 4000)) > 1e-13;
  DenominatorBank<3> bank1(bden, extended);  // [x, Gx, d°] -> [q, Gq, s]
  DenominatorBank<2> bank2(bden, extended);  // [y, Gy] -> [z, Gz]
  FirBank fa_q(a_polys), fa_gq(a_polys);
  FirBank fb_z(b_polys), fb_gz(b_polys);
  FirBank fs(s_polys);

  // Nonzero columns of the right-hand factors of (N1):
  //   S = w_e GJ^T RG + J^T R0,  columns 0..np-1 = Jac^T Gamma, column np = -Jac^T gamma.
  // Each entry: the output column of S and where its block column comes from.
  struct Src {
    Eigen::Index col;  // output column of S
    int a;             // A-channel (U / GU), -1 none
    int b;             // V channel (1 + b_col; 0 = V_0), -1 none
    int kappa;         // 0: v / Gv, 1: x / Gx, 2: the last column's kappa° term, -1 none
  };
  std::vector<Src> rg_src, r0_src;
  if (sm) {
    for (std::size_t i = 1; i <= nth; ++i) {
      const Eigen::Index col = static_cast<Eigen::Index>(i) - 1;
      if (a_col[i] >= 0) rg_src.push_back({col, a_col[i], -1, -1});
      if ((w > 0.0 && a_col[i] >= 0) || b_col[i] >= 0)
        r0_src.push_back({col, w > 0.0 ? a_col[i] : -1, b_col[i] >= 0 ? 1 + b_col[i] : -1, -1});
    }
    if (learn) {
      for (int m = 0; m < 2; ++m) {
        rg_src.push_back({static_cast<Eigen::Index>(nth) + m, -1, -1, m});
        if (w > 0.0) r0_src.push_back({static_cast<Eigen::Index>(nth) + m, -1, -1, m});
      }
    }
    if (has_a0_ || learn) rg_src.push_back({inp, has_a0_ ? 0 : -1, -1, learn ? 2 : -1});
    r0_src.push_back({inp, (has_a0_ && w > 0.0) ? 0 : -1, 0, (learn && w > 0.0) ? 2 : -1});
  }
  const Eigen::Index nrg = static_cast<Eigen::Index>(rg_src.size()), nr0 = static_cast<Eigen::Index>(r0_src.size());

  // Channel-major block buffers (kBlock samples per channel).
  const std::size_t B = kBlock;
  std::vector<double> in1(3 * B, 0.0), out1(3 * B), in2(2 * B), out2(2 * B), fv(B), gfv(B), r0v(B);
  std::vector<double> ua(B * std::max<std::size_t>(na, 1)), gua(B * std::max<std::size_t>(na, 1));
  std::vector<double> zb(B * std::max<std::size_t>(nb, 1)), gzb(B * std::max<std::size_t>(nb, 1)), vb(B * ns);
  Eigen::MatrixXd jm(B, inp), gjm(B, inp), rg(sm ? B : 0, nrg), r0(sm ? B : 0, nr0);
  double* const q = out1.data();
  double* const gq = out1.data() + B;
  double* const sv = out1.data() + 2 * B;
  double* const yv = in2.data();
  double* const gyv = in2.data() + B;
  double* const zv = out2.data();
  double* const gzv = out2.data() + B;

  PassResult res;
  Eigen::MatrixXd acc_g, acc_0, h_lower;
  if (normal) {
    res.rhs = Eigen::VectorXd::Zero(inp);
    res.diag = Eigen::VectorXd::Zero(inp);
    if (sm) {
      acc_g = Eigen::MatrixXd::Zero(inp, nrg);
      acc_0 = Eigen::MatrixXd::Zero(inp, nr0);
    } else {
      h_lower = Eigen::MatrixXd::Zero(inp, inp);
    }
  }

  double cost = 0.0;
  for (std::size_t start = 0; start < n; start += B) {
    const std::size_t len = std::min(B, n - start);
    const double* x = t.x.data() + start;
    const double* v = t.v.data() + start;
    const double* gx = t.gx.data() + start;
    const double* gv = t.gv.data() + start;
    const double* cc = t.c.data() + start;
    // [x, Gx, d°] -> B°^-1 -> [q, Gq, s]
    std::copy(x, x + len, in1.begin());
    std::copy(gx, gx + len, in1.begin() + static_cast<std::ptrdiff_t>(B));
    if (sm) {
      const double* mv = t.mv.data() + start;
      const double* mx = t.mx.data() + start;
      double* d = in1.data() + 2 * B;
      for (std::size_t k = 0; k < len; ++k) d[k] = cc[k] - kv * mv[k] - ka * mx[k];
    }
    bank1.process(in1.data(), out1.data(), len, B);
    // U = xi^A q, GU = xi^A Gq, y = A° q, Gy = A° Gq, [z, Gz] = B°^-1 [y, Gy]
    fa_q.process(q, len, ua.data());
    fa_gq.process(gq, len, gua.data());
    std::fill(yv, yv + len, 0.0);
    std::fill(gyv, gyv + len, 0.0);
    for (std::size_t c = 0; c < na; ++c) {
      const double wc = a_weight[c];
      const double* u = ua.data() + c * B;
      const double* gu = gua.data() + c * B;
      for (std::size_t k = 0; k < len; ++k) {
        yv[k] += wc * u[k];
        gyv[k] += wc * gu[k];
      }
    }
    bank2.process(in2.data(), out2.data(), len, B);
    // f°, G f°, cost
    const double* e0 = t.e0.data() + start;
    const double* fj = t.fj.data() + start;
    for (std::size_t k = 0; k < len; ++k) {
      fv[k] = yv[k] + kv * v[k] + ka * x[k];
      gfv[k] = gyv[k] + kv * gv[k] + ka * gx[k];
      const double et = e0[k] - gfv[k];
      const double df = fv[k] - fj[k];
      cost += we * et * et + wf * fv[k] * fv[k] + wdf * df * df;
    }
    if (!normal) continue;

    fb_z.process(zv, len, zb.data());
    fb_gz.process(gzv, len, gzb.data());
    if (sm) fs.process(sv, len, vb.data());

    // Jac and G Jac, one column per parameter.
    for (std::size_t i = 1; i <= nth; ++i) {
      double* jc = jm.col(static_cast<Eigen::Index>(i) - 1).data();
      double* gc = gjm.col(static_cast<Eigen::Index>(i) - 1).data();
      if (a_col[i] >= 0) {
        const double* u = ua.data() + static_cast<std::size_t>(a_col[i]) * B;
        const double* gu = gua.data() + static_cast<std::size_t>(a_col[i]) * B;
        std::copy(u, u + len, jc);
        std::copy(gu, gu + len, gc);
      } else {
        std::fill(jc, jc + len, 0.0);
        std::fill(gc, gc + len, 0.0);
      }
      if (b_col[i] >= 0) {
        const double* zc = zb.data() + static_cast<std::size_t>(b_col[i]) * B;
        const double* gzc = gzb.data() + static_cast<std::size_t>(b_col[i]) * B;
        for (std::size_t k = 0; k < len; ++k) {
          jc[k] -= zc[k];
          gc[k] -= gzc[k];
        }
      }
    }
    if (learn) {
      std::copy(v, v + len, jm.col(static_cast<Eigen::Index>(nth)).data());
      std::copy(x, x + len, jm.col(static_cast<Eigen::Index>(nth) + 1).data());
      std::copy(gv, gv + len, gjm.col(static_cast<Eigen::Index>(nth)).data());
      std::copy(gx, gx + len, gjm.col(static_cast<Eigen::Index>(nth) + 1).data());
    }
    const Eigen::Index il = static_cast<Eigen::Index>(len);
    const auto jb = jm.topRows(il);
    const auto gjb = gjm.topRows(il);
    res.diag += we * gjb.colwise().squaredNorm().transpose();
    if (w > 0.0) res.diag += w * jb.colwise().squaredNorm().transpose();

    if (!sm) {
      // (N2): H += w_e GJ^T GJ + w J^T J;  rhs += J^T (c - w f°) - w_e GJ^T G f°.
      h_lower.selfadjointView<Eigen::Lower>().rankUpdate(gjb.transpose(), we);
      if (w > 0.0) h_lower.selfadjointView<Eigen::Lower>().rankUpdate(jb.transpose(), w);
      for (std::size_t k = 0; k < len; ++k) r0v[k] = cc[k] - w * fv[k];
      const Eigen::Map<const Eigen::VectorXd> r0m(r0v.data(), il), gfm(gfv.data(), il);
      res.rhs.noalias() += jb.transpose() * r0m;
      res.rhs.noalias() -= we * (gjb.transpose() * gfm);
    } else {
      // (N1), nonzero columns only:
      //   theta_i: RG = G U_i, R0 = w U_i - V_i;  Kv, Ka: RG = G v, G x, R0 = w v, w x;
      //   last:    RG = G U_0 - G(Kv° v + Ka° x), R0 = w U_0 - V_0 - w (Kv° v + Ka° x).
      for (Eigen::Index c = 0; c < nrg; ++c) {
        const Src& sr = rg_src[static_cast<std::size_t>(c)];
        double* o = rg.col(c).data();
        if (sr.a >= 0) {
          const double* gu = gua.data() + static_cast<std::size_t>(sr.a) * B;
          std::copy(gu, gu + len, o);
        } else {
          std::fill(o, o + len, 0.0);
        }
        if (sr.kappa == 0) std::copy(gv, gv + len, o);
        if (sr.kappa == 1) std::copy(gx, gx + len, o);
        if (sr.kappa == 2)
          for (std::size_t k = 0; k < len; ++k) o[k] -= kv * gv[k] + ka * gx[k];
      }
      for (Eigen::Index c = 0; c < nr0; ++c) {
        const Src& sr = r0_src[static_cast<std::size_t>(c)];
        double* o = r0.col(c).data();
        std::fill(o, o + len, 0.0);
        if (sr.a >= 0) {
          const double* u = ua.data() + static_cast<std::size_t>(sr.a) * B;
          for (std::size_t k = 0; k < len; ++k) o[k] = w * u[k];
        }
        if (sr.b >= 0) {
          const double* vv = vb.data() + static_cast<std::size_t>(sr.b) * B;
          for (std::size_t k = 0; k < len; ++k) o[k] -= vv[k];
        }
        if (sr.kappa == 0)
          for (std::size_t k = 0; k < len; ++k) o[k] = w * v[k];
        if (sr.kappa == 1)
          for (std::size_t k = 0; k < len; ++k) o[k] = w * x[k];
        if (sr.kappa == 2)
          for (std::size_t k = 0; k < len; ++k) o[k] -= w * (kv * v[k] + ka * x[k]);
      }
      if (nrg > 0) acc_g.noalias() += gjb.transpose() * rg.topRows(il);
      acc_0.noalias() += jb.transpose() * r0.topRows(il);
    }
  }
  res.cost = cost;
  res.extended_precision = extended;
  if (normal) {
    if (sm) {
      Eigen::MatrixXd s_acc = Eigen::MatrixXd::Zero(inp, inp + 1);
      for (Eigen::Index c = 0; c < nrg; ++c) s_acc.col(rg_src[static_cast<std::size_t>(c)].col) += we * acc_g.col(c);
      for (Eigen::Index c = 0; c < nr0; ++c) s_acc.col(r0_src[static_cast<std::size_t>(c)].col) += acc_0.col(c);
      res.a = s_acc.leftCols(inp);
      res.rhs = -s_acc.col(inp);
    } else {
      res.a = h_lower.selfadjointView<Eigen::Lower>();
    }
  }
  return res;
}

double RbfIlc::cost(const FeedforwardParameters& p, const std::vector<double>& r_dot,
                    const std::vector<double>& r_ddot, const std::vector<double>& f_applied,
                    const std::vector<double>& error_m) const {
  check_parameters(p);
  const double pm = pole_modulus(p.theta);
  require(pm < p_.max_pole_modulus, "rbf_ilc.theta", pm,
          "max root modulus of B(theta) must be < max_pole_modulus = " + format_value(p_.max_pole_modulus));
  const Trial t = prepare(r_dot, r_ddot, f_applied, error_m, false);
  return pass(t, p.theta, p.kv_n_s_per_m, p.ka_kg, false).cost;
}

RbfIlcResult RbfIlc::update(const std::vector<double>& r_dot, const std::vector<double>& r_ddot,
                            const std::vector<double>& f_applied, const std::vector<double>& error_m,
                            const FeedforwardParameters& current) const {
  check_parameters(current);
  RbfIlcResult result;
  result.next = current;
  const bool sm = p_.iteration == RbfInnerIteration::kAppendixA;
  const Trial t = prepare(r_dot, r_ddot, f_applied, error_m, sm);
  if (!is_stable(current.theta)) {
    result.status = RbfIlcStatus::kInitialUnstable;
    result.cost_initial = result.cost_final = std::numeric_limits<double>::quiet_NaN();
    return result;
  }

  const std::size_t np = n_parameters();
  const Eigen::Index inp = static_cast<Eigen::Index>(np);
  const Eigen::Index nth = static_cast<Eigen::Index>(n_theta_);
  Eigen::VectorXd p(inp);
  p.head(nth) = current.theta;
  if (p_.learn_kv_ka) {
    p(nth) = current.kv_n_s_per_m;
    p(nth + 1) = current.ka_kg;
  }
  double kv = current.kv_n_s_per_m, ka = current.ka_kg;
  // The lowest-cost iterate seen so far (return_lowest_cost).
  Eigen::VectorXd best_p = p;
  double best_cost = std::numeric_limits<double>::infinity();
  int best_k = 0, last_k = 0;

  for (int k = 1; k <= p_.k_max; ++k) {
    const Eigen::VectorXd theta = p.head(nth);
    const PassResult pr = pass(t, theta, kv, ka, true);
    if (k == 1) result.cost_initial = pr.cost;
    if (pr.cost < best_cost) {  // J(p^<k-1>)
      best_cost = pr.cost;
      best_p = p;
      best_k = k - 1;
    }
    RbfInnerDiagnostics d;
    d.k = k;
    d.cost = pr.cost;
    d.extended_precision = pr.extended_precision;

    // Parameters whose regressor is identically zero at p° (e.g. the
    // B-parameters at theta = 0 when xi_0^A = 0: A = 0 makes f independent of
    // B) are frozen for this step; the rest are solved in the step form
    //   (N1)  (Jac^T Gamma)_SS Delta_S = (Jac^T gamma - Jac^T Gamma p°)_S
    //   (N2)  (Jac^T M Jac)_SS Delta_S = (Jac^T (c - M f°))_S
    // equilibrated by D_ii = (Jac_i^T M Jac_i)^-1/2.
    std::vector<Eigen::Index> act;
    for (Eigen::Index i = 0; i < inp; ++i) {
      if (pr.diag(i) > 0.0 && std::isfinite(pr.diag(i))) act.push_back(i);
    }
    d.frozen = static_cast<int>(np - act.size());
    const Eigen::Index na = static_cast<Eigen::Index>(act.size());
    Eigen::VectorXd full_rhs = pr.rhs;
    if (sm) full_rhs -= pr.a * p;
    Eigen::MatrixXd as(na, na);
    Eigen::VectorXd bs(na), dsc(na);
    for (Eigen::Index r = 0; r < na; ++r) dsc(r) = 1.0 / std::sqrt(pr.diag(act[static_cast<std::size_t>(r)]));
    for (Eigen::Index r = 0; r < na; ++r) {
      const Eigen::Index ir = act[static_cast<std::size_t>(r)];
      bs(r) = dsc(r) * full_rhs(ir);
      for (Eigen::Index q = 0; q < na; ++q) as(r, q) = dsc(r) * pr.a(ir, act[static_cast<std::size_t>(q)]) * dsc(q);
    }
    d.rank = 0;
    bool ok = na > 0 && as.allFinite() && bs.allFinite();
    Eigen::VectorXd delta = Eigen::VectorXd::Zero(inp);
    if (ok) {
      Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(as);
      qr.setThreshold(p_.rank_tolerance);
      d.rank = static_cast<int>(qr.rank());
      const Eigen::VectorXd rdiag = qr.matrixR().diagonal().cwiseAbs();
      d.rcond = rdiag.maxCoeff() > 0.0 ? rdiag.minCoeff() / rdiag.maxCoeff() : 0.0;
      ok = d.rank == static_cast<int>(na);
      if (ok) {
        const Eigen::VectorXd ys = qr.solve(bs);
        for (Eigen::Index r = 0; r < na; ++r) delta(act[static_cast<std::size_t>(r)]) = dsc(r) * ys(r);
      }
    }
    if (!ok) {
      result.iterations.push_back(d);
      result.status = RbfIlcStatus::kStoppedRankDeficient;
      break;
    }
    // Equilibration of all parameters for the relative step (frozen: 1).
    Eigen::VectorXd dall = Eigen::VectorXd::Ones(inp);
    for (Eigen::Index r = 0; r < na; ++r) dall(act[static_cast<std::size_t>(r)]) = dsc(r);

    // Keep B stable: halve the step until it is.
    Eigen::VectorXd cand = p + delta;
    double pm = pole_modulus(cand.head(nth));
    while (!(pm < p_.max_pole_modulus) && d.halvings < p_.max_step_halvings) {
      delta *= 0.5;
      ++d.halvings;
      cand = p + delta;
      pm = pole_modulus(cand.head(nth));
    }
    d.pole_modulus = pm;
    if (!(pm < p_.max_pole_modulus)) {
      result.iterations.push_back(d);
      result.status = RbfIlcStatus::kStoppedUnstable;
      break;
    }
    if (d.halvings > 0) ++result.halved_steps;
    d.accepted = true;
    d.step_norm = delta.norm();
    const Eigen::VectorXd scaled_step = delta.cwiseQuotient(dall), scaled_p = cand.cwiseQuotient(dall);
    d.relative_step = scaled_step.norm() / std::max(scaled_p.norm(), std::numeric_limits<double>::min());
    p = cand;
    last_k = k;
    if (p_.learn_kv_ka) {
      kv = p(nth);
      ka = p(nth + 1);
    }
    result.iterations.push_back(d);
    if (p_.step_tolerance > 0.0 && d.relative_step <= p_.step_tolerance) {
      result.status = RbfIlcStatus::kConverged;
      break;
    }
  }

  result.cost_final = pass(t, p.head(nth), kv, ka, false).cost;
  result.selected_iterate = last_k;
  if (p_.return_lowest_cost && best_cost < result.cost_final) {
    p = best_p;
    result.cost_final = best_cost;
    result.selected_iterate = best_k;
  }
  result.next.theta = p.head(nth);
  if (p_.learn_kv_ka) {
    result.next.kv_n_s_per_m = p(nth);
    result.next.ka_kg = p(nth + 1);
  }
  return result;
}

}  // namespace poi_motion
