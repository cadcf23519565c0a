#include "poi_motion/learning/poi_learning.hpp"

#include <cmath>
#include <stdexcept>

#include "poi_motion/validation.hpp"
#include "../yaml_section.hpp"

namespace poi_motion {

using detail::Section;

namespace {
constexpr int kNormOptimalIterations = 2000;
}  // namespace

const char* to_string(LearningSignal s) {
  switch (s) {
    case LearningSignal::kEncoder: return "encoder";
    case LearningSignal::kFused: return "fused";
    case LearningSignal::kTrue: return "true";
  }
  return "?";
}

LearningSignal parse_learning_signal(const std::string& text, const std::string& key) {
  if (text == "encoder") return LearningSignal::kEncoder;
  if (text == "fused") return LearningSignal::kFused;
  if (text == "true") return LearningSignal::kTrue;
  throw ConfigError(key + " = '" + text + "': must be 'encoder', 'fused' or 'true'");
}

const char* to_string(LearningMethod m) {
  switch (m) {
    case LearningMethod::kRbf: return "rbf";
    case LearningMethod::kPolynomial: return "polynomial";
    case LearningMethod::kNormOptimal: return "norm_optimal";
  }
  return "?";
}

LearningMethod parse_learning_method(const std::string& text, const std::string& key) {
  if (text == "rbf") return LearningMethod::kRbf;
  if (text == "polynomial") return LearningMethod::kPolynomial;
  if (text == "norm_optimal") return LearningMethod::kNormOptimal;
  throw ConfigError(key + " = '" + text + "': must be 'rbf', 'polynomial' or 'norm_optimal'");
}

void LearningConfig::validate() const {
  require(trials >= 1 && trials <= 10000, "learning.trials", trials, "must be an integer in [1, 10000]");
  RbfIlcParams p;
  p.basis = method == LearningMethod::kRbf ? basis : RationalBasis::none();
  // (norm_optimal has no basis; its weights are checked the same way.)
  p.learn_kv_ka = method != LearningMethod::kRbf || learn_kv_ka;
  p.model = TransferFunction{{1.0}, {1.0}};
  p.k_max = k_max;
  p.w_e = w_e;
  p.w_f = w_f;
  p.w_df = w_df;
  p.advance_samples = advance_samples;
  p.validate("learning");
  fusion.validate("fusion");
}

namespace {

std::vector<Polynomial> read_polys(Section& s, const std::string& key) {
  const YAML::Node v = s.get(key);
  if (!Section::present(v) || !v.IsSequence() || v.size() == 0)
    throw ConfigError(s.key_path(key) + ": missing (a list of coefficient lists in z^-1, one per xi_i, i = 0..n)");
  std::vector<Polynomial> out;
  for (std::size_t i = 0; i < v.size(); ++i) {
    const std::string kp = s.key_path(key) + "[" + std::to_string(i) + "]";
    if (!v[i].IsSequence()) throw ConfigError(kp + ": must be a list of numbers (coefficients of z^0, z^-1, ...)");
    Polynomial p;
    for (std::size_t c = 0; c < v[i].size(); ++c) {
      double x = 0.0;
      try {
        x = v[i][c].as<double>();
      } catch (const YAML::Exception&) {
        throw ConfigError(kp + "[" + std::to_string(c) + "]: must be a number");
      }
      require(std::isfinite(x), kp + "[" + std::to_string(c) + "]", x, "must be finite");
      p.push_back(x);
    }
    out.push_back(p);
  }
  return out;
}

DriftRemoval parse_drift(const std::string& t, const std::string& key) {
  if (t == "none") return DriftRemoval::kNone;
  if (t == "remove_mean") return DriftRemoval::kRemoveMean;
  if (t == "fit_to_encoder") return DriftRemoval::kFitToEncoder;
  throw ConfigError(key + " = '" + t + "': must be 'none', 'remove_mean' or 'fit_to_encoder'");
}

}  // namespace

LearningConfig parse_learning_config(const std::string& yaml_text, const std::string& source, double h_s) {
  const YAML::Node root = detail::load_yaml(yaml_text, source);
  LearningConfig c;
  c.source = source;
  c.fusion.sample_period_s = h_s;
  c.fusion.drift_removal = DriftRemoval::kFitToEncoder;
  try {
    Section top(root, "");
    {
      Section l(top.get("learning"), "learning");
      c.method = parse_learning_method(l.text("method", "rbf"), l.key_path("method"));
      c.signal = parse_learning_signal(l.text("error", "fused"), l.key_path("error"));
      if (l.has("basis")) {
        Section b(l.get("basis"), "learning.basis");
        c.basis.xi_a = read_polys(b, "xi_a");
        c.basis.xi_b = read_polys(b, "xi_b");
        b.finish();
        require(c.basis.xi_a.size() == c.basis.xi_b.size(), "learning.basis.xi_b (length)",
                static_cast<double>(c.basis.xi_b.size()),
                "must equal the length of learning.basis.xi_a (" + std::to_string(c.basis.xi_a.size()) + ")");
      }
      c.trials = static_cast<int>(l.integer("trials", c.trials, 1, 10000));
      c.k_max = static_cast<int>(l.integer("k_max", c.k_max, 1, 100000));
      c.w_e = l.number("w_e_per_m2", c.w_e, 1.0, 0.0, 1e300);
      c.w_f = l.number("w_f_per_n2", c.w_f, 1.0, 0.0, 1e300);
      c.w_df = l.number("w_df_per_n2", c.w_df, 1.0, 0.0, 1e300);
      c.advance_samples = static_cast<int>(l.integer("advance_samples", c.advance_samples, 0, 100000));
      c.learn_kv_ka = l.boolean("learn_kv_ka", c.learn_kv_ka);
      const std::string it = l.text("iteration", "appendix_a");
      if (it == "appendix_a") {
        c.iteration = RbfInnerIteration::kAppendixA;
      } else if (it == "gauss_newton") {
        c.iteration = RbfInnerIteration::kGaussNewton;
      } else {
        throw ConfigError("learning.iteration = '" + it + "': must be 'appendix_a' or 'gauss_newton'");
      }
      l.finish();
    }
    {
      Section f(top.get("fusion"), "fusion");
      c.fusion.order = static_cast<int>(f.integer("order", c.fusion.order, 1, 10));
      c.fusion.crossover_hz = f.number("crossover_hz", c.fusion.crossover_hz, 1.0, 1e-9, 1e9);
      c.fusion.noise_order = static_cast<int>(f.integer("noise_order", c.fusion.noise_order, 0, 10));
      c.fusion.noise_cutoff_hz = f.number("noise_cutoff_hz", c.fusion.noise_cutoff_hz, 1.0, 1e-9, 1e9);
      c.fusion.drift_removal = parse_drift(f.text("drift_removal", "fit_to_encoder"), "fusion.drift_removal");
      c.deflection_correction = f.boolean("deflection_correction", c.deflection_correction);
      f.finish();
    }
    top.finish();
  } catch (const ConfigError& e) {
    throw ConfigError(source + ": " + e.what());
  }
  c.validate();
  return c;
}

LearningConfig load_learning_config(const std::string& path, double h_s) {
  return parse_learning_config(detail::read_file(path), path, h_s);
}

namespace {

RbfIlcParams rbf_params(const LearningConfig& c, const TransferFunction& g) {
  RbfIlcParams p;
  p.basis = c.method == LearningMethod::kRbf ? c.basis : RationalBasis::none();
  p.learn_kv_ka = c.method != LearningMethod::kRbf || c.learn_kv_ka;
  p.model = g;
  p.w_e = c.w_e;
  p.w_f = c.w_f;
  p.w_df = c.w_df;
  p.k_max = c.method == LearningMethod::kPolynomial ? 1 : c.k_max;  // exact in one step for B = 1
  p.advance_samples = c.advance_samples;
  p.iteration = c.iteration;
  return p;
}

TransferFunction learning_model(const LearningLoop& loop, const FlexibleModels& models, LearningSignal s) {
  require_positive("machine.h_s", loop.h_s);
  require(std::fabs(models.h_s - loop.h_s) <= 1e-12 * loop.h_s, "models.h_s", models.h_s,
          "must equal machine.h_s = " + format_value(loop.h_s));
  const TransferFunction c = pid_controller(loop.pid, loop.h_s);
  return s == LearningSignal::kEncoder ? process_sensitivity(models.encoder, c)
                                       : inferential_process_sensitivity(models.encoder, models.poi, c);
}

void require_length(const std::vector<double>* v, std::size_t n, const char* name) {
  if (!v) throw ConfigError(std::string("trial.") + name + ": missing");
  require(v->size() == n, std::string("trial.") + name + " (length)", static_cast<double>(v->size()),
          "must equal the reference length " + std::to_string(n));
}

}  // namespace

PoiLearner::PoiLearner(const LearningLoop& loop, const FlexibleModels& models, const LearningConfig& config)
    : cfg_((config.validate(), config)),
      g_(learning_model(loop, models, config.signal)),
      rbf_(rbf_params(config, g_)),
      fusion_(config.fusion),
      fitted_(models.continuous) {}

FeedforwardParameters PoiLearner::initial() const {
  return rbf_.initial(fitted_.table_damping_n_s_per_m, fitted_.total_mass_kg());
}

std::vector<double> PoiLearner::feedforward(const FeedforwardParameters& p, const Reference& ref) const {
  return rbf_.feedforward(p, ref.v_m_per_s, ref.a_m_per_s2);
}

std::vector<double> PoiLearner::fused_poi(const std::vector<double>& y_m, const std::vector<double>& acc) const {
  // The accelerometer reports the mean acceleration over the period ending at
  // k h, i.e. the value at (k - 1/2) h; the filter's trapezoidal double
  // integral wants values at k h: the mean of two neighbours (second order).
  // Integrating the half-sample-late samples instead shifts z^ by h/2, which
  // at 0.2 m/s is 12 um -- more than the error learning leaves.
  std::vector<double> a(acc.size());
  for (std::size_t k = 0; k + 1 < acc.size(); ++k) a[k] = 0.5 * (acc[k] + acc[k + 1]);
  if (!acc.empty()) a.back() = acc.back();
  if (!cfg_.deflection_correction) return fusion_.estimate(y_m, a).z_hat_m;
  const double compliance = fitted_.poi_mass_kg / fitted_.poi_stiffness_n_per_m;  // [m / (m/s^2)]
  std::vector<double> y(y_m.size());
  for (std::size_t k = 0; k < y.size(); ++k) y[k] = y_m[k] - compliance * a[k];
  return fusion_.estimate(y, a).z_hat_m;
}

std::vector<double> PoiLearner::error_signal(const TrialSignals& t, const std::vector<double>& z_hat_m) const {
  const std::vector<double>& r = *t.r_m;
  std::vector<double> e(r.size());
  const std::vector<double>* z = nullptr;
  switch (cfg_.signal) {
    case LearningSignal::kEncoder: z = t.y_m; break;
    case LearningSignal::kFused: z = &z_hat_m; break;
    case LearningSignal::kTrue:
      if (!t.z_true_m || t.z_true_m->empty())
        throw ConfigError("learning.error = 'true': the trial has no true POI position (simulation only)");
      z = t.z_true_m;
      break;
  }
  require_length(z, r.size(), to_string(cfg_.signal));
  for (std::size_t k = 0; k < r.size(); ++k) e[k] = r[k] - (*z)[k];
  return e;
}

LearningUpdate PoiLearner::update(const TrialSignals& t, const FeedforwardParameters& current) const {
  if (!t.r_m) throw ConfigError("trial.r_m: missing");
  const std::size_t n = t.r_m->size();
  require_length(t.v_ref_m_per_s, n, "v_ref_m_per_s");
  require_length(t.a_ref_m_per_s2, n, "a_ref_m_per_s2");
  require_length(t.f_n, n, "f_n");
  require_length(t.y_m, n, "y_m");
  require_length(t.acc_m_per_s2, n, "acc_m_per_s2");
  LearningUpdate u;
  u.z_hat_m = fused_poi(*t.y_m, *t.acc_m_per_s2);
  u.error_m = error_signal(t, u.z_hat_m);
  if (cfg_.method == LearningMethod::kNormOptimal) {
    NormOptimalIlcParams p;
    p.model = g_;
    p.w_e = cfg_.w_e;
    p.w_f = cfg_.w_f;
    p.w_df = cfg_.w_df;
    // With w_f = 0 the N-dimensional problem is ill-posed (G has almost no
    // gain near Nyquist): conjugate gradients from f_j, stopped after
    // kNormOptimalIterations, regularise it (about 0.3 s per update here).
    p.max_iterations = kNormOptimalIterations;
    p.tolerance = 1e-8;
    const NormOptimalIlcResult r = NormOptimalIlc(p).update(*t.f_n, u.error_m);
    u.f_next_n = r.f_next;
    u.next = current;
    u.status = r.converged ? "converged" : "cg stopped at " + std::to_string(r.iterations);
    u.cost_final = r.cost;
    u.iterations = r.iterations;
    return u;
  }
  const RbfIlcResult r = rbf_.update(*t.v_ref_m_per_s, *t.a_ref_m_per_s2, *t.f_n, u.error_m, current);
  u.next = r.next;
  u.status = to_string(r.status);
  u.cost_initial = r.cost_initial;
  u.cost_final = r.cost_final;
  u.iterations = static_cast<int>(r.iterations.size());
  return u;
}

std::string refuse_feedforward_update(double cost_initial, double cost_final, const std::vector<double>& f_next_n,
                                      double max_abs_n) {
  if (!(std::isfinite(cost_initial) && std::isfinite(cost_final))) {
    return "its cost is not finite (" + format_value(cost_initial) + " -> " + format_value(cost_final) + ")";
  }
  // A tolerance for rounding: the update may leave the cost where it was.
  if (cost_final > cost_initial * (1.0 + 1e-9) + 1e-300) {
    return "it raised the cost (" + format_value(cost_initial) + " -> " + format_value(cost_final) + ")";
  }
  for (std::size_t k = 0; k < f_next_n.size(); ++k) {
    if (!(std::fabs(f_next_n[k]) <= max_abs_n)) {
      return "its feedforward is " + format_value(f_next_n[k]) + " N at sample " + std::to_string(k) +
             " (accepted: |f| <= " + format_value(max_abs_n) + " N)";
    }
  }
  return "";
}

}  // namespace poi_motion
