// Norm-optimal ILC by conjugate gradients on the normal equations, with G and
// G^T applied as filters (see norm_optimal_ilc.hpp).
#include "poi_motion/learning/norm_optimal_ilc.hpp"

#include <Eigen/Dense>
#include <cmath>

#include "poi_motion/validation.hpp"

namespace poi_motion {
namespace {

using Vec = Eigen::VectorXd;

void check_signal(const std::string& name, const std::vector<double>& s, std::size_t n) {
  require(s.size() == n, "norm_optimal_ilc." + name + ".size()", static_cast<double>(s.size()),
          "must equal the trial length N = " + std::to_string(n));
  require_finite_signal("norm_optimal_ilc." + name, s);
}

}  // namespace

void NormOptimalIlcParams::validate(const std::string& prefix) const {
  validate_transfer_function(model, prefix + ".model");
  if (poly_is_zero(model.b))
    throw ConfigError(prefix + ".model.b = [0]: must not be all zero (set the model G = S^ P^z)");
  const double mg = max_root_modulus(model.a);
  require(mg < 1.0, prefix + ".model.a", mg, "max pole modulus of the model G must be < 1 (G must be stable)");
  require_positive(prefix + ".w_e", w_e);
  require_non_negative(prefix + ".w_f", w_f);
  require_non_negative(prefix + ".w_df", w_df);
  require(std::isfinite(tolerance) && tolerance > 0.0 && tolerance < 1.0, prefix + ".tolerance", tolerance,
          "must lie in (0, 1)");
  require(max_iterations >= 1, prefix + ".max_iterations", max_iterations, "must be >= 1");
}

NormOptimalIlc::NormOptimalIlc(const NormOptimalIlcParams& params) : p_(params) {
  p_.validate("norm_optimal_ilc");
}

std::vector<double> NormOptimalIlc::apply_normal_matrix(const std::vector<double>& w) const {
  LtiFilter g(p_.model);
  std::vector<double> gw(w.size()), out(w.size());
  g.filter(w.data(), gw.data(), w.size());
  g.filter_transpose(gw.data(), out.data(), w.size());
  const double wr = p_.w_f + p_.w_df;
  for (std::size_t k = 0; k < w.size(); ++k) out[k] = p_.w_e * out[k] + wr * w[k];
  return out;
}

NormOptimalIlcResult NormOptimalIlc::update(const std::vector<double>& f_applied,
                                            const std::vector<double>& error_m) const {
  const std::size_t n = f_applied.size();
  require(n >= 1, "norm_optimal_ilc.f_applied.size()", 0.0, "must be >= 1");
  check_signal("f_applied", f_applied, n);
  check_signal("error_m", error_m, n);
  const Eigen::Index in = static_cast<Eigen::Index>(n);
  const double we = p_.w_e, wr = p_.w_f + p_.w_df;

  LtiFilter g(p_.model);
  Vec tmp(in), tmp2(in);
  // M w into out (tmp is scratch).
  auto apply_m = [&](const Vec& w, Vec& out) {
    g.reset();
    g.filter(w.data(), tmp.data(), n);
    g.reset();
    g.filter_transpose(tmp.data(), out.data(), n);
    out = we * out + wr * w;
  };

  const Eigen::Map<const Vec> fj(f_applied.data(), in), ej(error_m.data(), in);
  // c = w_e G^T (e_j + G f_j) + w_df f_j
  Vec gf(in), c(in);
  g.filter(fj.data(), gf.data(), n);
  tmp2 = ej + gf;
  g.reset();
  g.filter_transpose(tmp2.data(), c.data(), n);
  c = we * c + p_.w_df * fj;

  Vec f = fj;
  Vec mf(in), r(in), d(in), md(in);
  const double cnorm = c.norm();
  const double stop = p_.tolerance * cnorm;
  NormOptimalIlcResult res;
  int it = 0;
  double true_res = 0.0;
  // CG, restarted from the true residual c - M f whenever the recursive
  // residual claims convergence that the true one does not confirm, and
  // every 200 iterations (residual replacement against rounding drift).
  for (;;) {
    apply_m(f, mf);
    r = c - mf;
    true_res = r.norm();
    if (true_res <= stop || it >= p_.max_iterations) break;
    double rr = r.squaredNorm();
    d = r;
    bool stalled = false;
    for (int inner = 0; inner < 200 && std::sqrt(rr) > stop && it < p_.max_iterations; ++inner) {
      apply_m(d, md);
      const double dmd = d.dot(md);
      if (!(dmd > 0.0)) {  // d in the null space of M: nothing left to gain in range(M)
        stalled = true;
        break;
      }
      const double alpha = rr / dmd;
      f += alpha * d;
      r -= alpha * md;
      const double rr_new = r.squaredNorm();
      d = r + (rr_new / rr) * d;
      rr = rr_new;
      ++it;
    }
    if (stalled) {
      apply_m(f, mf);
      true_res = (c - mf).norm();
      break;
    }
  }
  res.iterations = it;
  res.relative_residual = cnorm > 0.0 ? true_res / cnorm : 0.0;
  res.converged = true_res <= stop;

  // Predicted error and cost.
  Vec df = f - fj, gdf(in);
  g.reset();
  g.filter(df.data(), gdf.data(), n);
  const Vec e_next = ej - gdf;
  res.cost = we * e_next.squaredNorm() + p_.w_f * f.squaredNorm() + p_.w_df * df.squaredNorm();
  res.f_next.assign(f.data(), f.data() + n);
  res.predicted_error_m.assign(e_next.data(), e_next.data() + n);
  return res;
}

}  // namespace poi_motion
