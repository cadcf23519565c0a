// Cost of one RBF-ILC update (rbf_ilc.hpp) against the trial length N.
//
//   bench_rbf_ilc [--max-n N] [--repeats R]
//
// Problem: the seed's n_theta = 9 basis (section 5.2), k_max = 45 inner
// iterations, time advance 1 sample, W_e = 1e12 I [1/m^2], W_f = 1e-9 I
// [1/N^2] (a light robustness weight, as the seed's W_f = 1e-12 W_e-scale).  The trial
// repeats a jerk-limited 1 mm move out and back every 0.25 s at 8 kHz until
// it is N samples long; the loop is a flexible two-mass axis (motor 2 kg,
// load 0.5 kg, 300 Hz mode) under a 30 Hz PID with the model G = S P.  The
// error is that of a generic feedforward of the 9-parameter class (stable B,
// all nine parameters active), e_j = G (f* - f_j) + 5 nm white noise, so
// every inner iteration solves a full, non-degenerate 9 x 9 system and both
// iterations run all k_max steps.  Each row is the best of R runs of
// RbfIlc::update() (prepare + 45 passes + the final cost pass), for both
// inner iterations.  Rows: N, n_theta, k_max, iterations run, update time
// [s], time / N [s], status.  The update is linear in N when time / N stays
// flat.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <random>
#include <vector>

#include "poi_motion/control/pid.hpp"
#include "poi_motion/control/trajectory.hpp"
#include "poi_motion/learning/lti.hpp"
#include "poi_motion/learning/rbf_ilc.hpp"

using namespace poi_motion;

namespace {

constexpr double kH = 1.25e-4;

// The sampled two-mass plant of test_rbf_ilc.cpp (backward-difference flexible
// mode, one sample of delay): motor m1, load m2, mode f_mode, damping zeta.
TransferFunction two_mass(double m1, double m2, double f_mode_hz, double zeta) {
  const double w = 2.0 * M_PI * f_mode_hz;
  const double k = w * w * m1 * m2 / (m1 + m2);
  const double c = 2.0 * zeta * w * m1 * m2 / (m1 + m2);
  const double th3 = m1 * m2 / (kH * kH * k), th4 = c / (kH * k);
  const Polynomial d = backward_difference(1), d2 = backward_difference(2);
  const Polynomial bstar = poly_add({1.0}, poly_scale(d, th4));
  const Polynomial bracket = poly_add(poly_scale(bstar, m1 + m2), poly_scale(d2, th3));
  return TransferFunction{poly_scale(poly_multiply({0.0, 1.0}, bstar), kH * kH), poly_multiply(d2, bracket)};
}

PidGains gains(double mass) {
  const double wc = 2.0 * M_PI * 30.0;
  PidGains g;
  g.kp_n_per_m = mass * wc * wc / std::sqrt(3.0);
  g.kd_n_s_per_m = g.kp_n_per_m * std::sqrt(3.0) / wc;
  g.ki_n_per_m_s = g.kp_n_per_m * wc / 10.0;
  g.derivative_tau_s = 1.0 / (2.0 * M_PI * 300.0);
  return g;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::size_t max_n = 1000000;
    int repeats = 3;
    for (int i = 1; i < argc; ++i) {
      if (!std::strcmp(argv[i], "--max-n") && i + 1 < argc) {
        max_n = static_cast<std::size_t>(std::atof(argv[++i]));
      } else if (!std::strcmp(argv[i], "--repeats") && i + 1 < argc) {
        repeats = std::max(1, std::atoi(argv[++i]));
      } else {
        std::fprintf(stderr, "usage: bench_rbf_ilc [--max-n N] [--repeats R]\n");
        return 2;
      }
    }

    const TransferFunction c = pid_controller(gains(2.5), kH);
    const TransferFunction plant = two_mass(2.0, 0.5, 300.0, 0.03);

    RbfIlcParams prm;
    prm.basis = RationalBasis::seed_section_5_2();
    prm.model = process_sensitivity(plant, c);
    prm.w_e = 1e12;
    prm.w_f = 1e-9;
    prm.k_max = 45;
    prm.advance_samples = 1;

    JerkLimits lim;
    lim.v_max_m_per_s = 0.1;
    lim.a_max_m_per_s2 = 20.0;
    lim.j_max_m_per_s3 = 2e4;
    const JerkLimitedTrajectory go = JerkLimitedTrajectory::plan(0.0, 1e-3, lim);
    const JerkLimitedTrajectory back = JerkLimitedTrajectory::plan(1e-3, 0.0, lim);
    const std::size_t period = 2000;  // 0.25 s

    std::printf("# RBF-ILC update cost (rbf_ilc.hpp), seed basis n_theta = 9, k_max = 45, best of %d\n", repeats);
    std::printf("# %-10s %-8s %-6s %-6s %-12s %-12s %-14s %s\n", "iteration", "N", "n_theta", "k_max", "update_s",
                "time_per_N_s", "inner_iters", "status");
    for (RbfInnerIteration it : {RbfInnerIteration::kAppendixA, RbfInnerIteration::kGaussNewton}) {
      prm.iteration = it;
      const RbfIlc ilc(prm);
      for (std::size_t n : {std::size_t{1000}, std::size_t{10000}, std::size_t{100000}, std::size_t{1000000}}) {
        if (n > max_n) break;
        std::vector<double> r(n), v(n, 0.0), x(n, 0.0);
        for (std::size_t k = 0; k < n; ++k) {
          const double t = static_cast<double>(k % period) * kH;
          r[k] = t < 0.125 ? go.at(t - 50 * kH).p_m : back.at(t - 0.125).p_m;
        }
        for (std::size_t k = 1; k < n; ++k) v[k] = (r[k] - r[k - 1]) / kH;
        for (std::size_t k = 1; k < n; ++k) x[k] = (v[k] - v[k - 1]) / kH;
        // f* = 2.25 r'' + A* B*^-1 r'', B* = (1 + 0.3 D)(1 + 0.1 D)(1 + 0.2 D + 0.15 D^2).
        FeedforwardParameters truth = ilc.initial(0.0, 2.25);
        truth.theta << 0.25, 3.0, 40.0, 150.0, 400.0, 0.6, 0.26, 0.063, 0.0045;
        FeedforwardParameters p0 = truth;
        p0.theta << 0.22, 2.7, 36.0, 130.0, 360.0, 0.55, 0.24, 0.055, 0.004;
        const std::vector<double> fstar = ilc.feedforward(truth, v, x), f = ilc.feedforward(p0, v, x);
        std::vector<double> df(n);
        for (std::size_t k = 0; k < n; ++k) df[k] = fstar[k] - f[k];
        std::vector<double> e = apply_tf(prm.model, df);
        std::mt19937_64 gen(7);
        std::normal_distribution<double> noise(0.0, 5e-9);
        for (std::size_t k = 0; k < n; ++k) e[k] += noise(gen);

        double best = 1e300;
        RbfIlcResult res;
        for (int rep = 0; rep < repeats; ++rep) {
          const auto t0 = std::chrono::steady_clock::now();
          res = ilc.update(v, x, f, e, p0);
          const auto t1 = std::chrono::steady_clock::now();
          best = std::min(best, std::chrono::duration<double>(t1 - t0).count());
        }
        int ext = 0;
        double pm = 0.0;
        for (const RbfInnerDiagnostics& d : res.iterations) {
          ext += d.extended_precision ? 1 : 0;
          pm = std::max(pm, d.pole_modulus);
        }
        std::printf("  %-10s %-8zu %-6zu %-6d %-12.4g %-12.3e %-14zu %s (J %.3g -> %.3g, long double in %d passes, max |pole| %.4f)\n",
                    it == RbfInnerIteration::kAppendixA ? "appendix_a" : "gauss_newton", n, ilc.n_theta(), prm.k_max,
                    best, best / static_cast<double>(n), res.iterations.size(), to_string(res.status),
                    res.cost_initial, res.cost_final, ext, pm);
        std::fflush(stdout);
      }
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_rbf_ilc: %s\n", e.what());
    return 1;
  }
}
