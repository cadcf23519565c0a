// The ODE table (src/sim/ode_table.cpp) against the exact ZOH model, its
// Coulomb friction, the flexible variant's frequency response against the
// analytic two-mass model, validation, and the real-time promise of step().
//
// The test calls no ODE function itself: the core library links ODE
// privately, so everything goes through OdeTable.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <complex>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <new>
#include <string>
#include <vector>

#include "poi_motion/model.hpp"
#include "poi_motion/sim/ode_table.hpp"
#include "poi_motion/validation.hpp"

// ---------------------------------------------------------------------------
// Heap instrument.  operator new is replaced (as in test_tick_allocations);
// on glibc malloc, calloc and realloc are interposed as well, forwarding to
// glibc's own allocator (free stays glibc's), so that the C allocations ODE
// makes for its step working memory are seen too.
namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_new_calls{0};
std::atomic<long> g_malloc_calls{0};
inline void count(std::atomic<long>& c) {
  if (g_counting.load(std::memory_order_relaxed)) c.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace

#if defined(__GLIBC__)
#define POI_COUNT_MALLOC 1
extern "C" {
void* __libc_malloc(std::size_t n);
void* __libc_calloc(std::size_t n, std::size_t size);
void* __libc_realloc(void* p, std::size_t n);
void __libc_free(void* p);
void* malloc(std::size_t n) noexcept {
  count(g_malloc_calls);
  return __libc_malloc(n);
}
void* calloc(std::size_t n, std::size_t size) noexcept {
  count(g_malloc_calls);
  return __libc_calloc(n, size);
}
void* realloc(void* p, std::size_t n) noexcept {
  count(g_malloc_calls);
  return __libc_realloc(p, n);
}
}
namespace {
inline void* raw_alloc(std::size_t n) { return __libc_malloc(n); }
inline void raw_free(void* p) { __libc_free(p); }
}  // namespace
#else
#define POI_COUNT_MALLOC 0
namespace {
inline void* raw_alloc(std::size_t n) { return std::malloc(n); }
inline void raw_free(void* p) { std::free(p); }
}  // namespace
#endif

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif
void* operator new(std::size_t n) {
  count(g_new_calls);
  if (void* p = raw_alloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { raw_free(p); }
void operator delete[](void* p) noexcept { raw_free(p); }
void operator delete(void* p, std::size_t) noexcept { raw_free(p); }
void operator delete[](void* p, std::size_t) noexcept { raw_free(p); }
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

using namespace poi_motion;

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kH = 125e-6;  // 8 kHz

MassDamperParams rigid_plant() {
  MassDamperParams m;
  m.mass_kg = 4.0;
  m.damping_n_s_per_m = 40.0;
  return m;
}

// The flexible variant of the brief: table 4 kg, POI 0.5 kg, k = 2e6 N/m, c = 20 N s/m.
TableParams flexible_table() {
  TableParams p;
  p.table = rigid_plant();
  p.flexible = true;
  p.poi_mass_kg = 0.5;
  p.poi_stiffness_n_per_m = 2.0e6;
  p.poi_damping_n_s_per_m = 20.0;
  return p;
}

// ---------------------------------------------------------------------------
// A smooth rest-to-rest move of D in T: the 7th-order polynomial with zero
// velocity, acceleration and jerk at both ends (bounded, continuous jerk: a
// jerk-limited profile in all but name).  Peak velocity 2.1875 D / T.
struct Move {
  double distance_m = 220e-6;
  double duration_s = 0.05;
  double vel(double t) const {
    const double s = t / duration_s;
    if (s <= 0.0 || s >= 1.0) return 0.0;
    return distance_m / duration_s * 140.0 * s * s * s * (1.0 - 3.0 * s + 3.0 * s * s - s * s * s);
  }
  double acc(double t) const {
    const double s = t / duration_s;
    if (s <= 0.0 || s >= 1.0) return 0.0;
    return distance_m / (duration_s * duration_s) * 420.0 * s * s * (1.0 - 4.0 * s + 5.0 * s * s - 2.0 * s * s * s);
  }
};

// Open-loop force of the move, f = m a + c v at mid-period, held over period k.
double move_force(const MassDamperParams& m, const Move& mv, int k) {
  const double t = (k + 0.5) * kH;
  return m.mass_kg * mv.acc(t) + m.damping_n_s_per_m * mv.vel(t);
}

// Max |x_ode - x_exact| over the 50 ms move, the same held force per period
// into the OdeTable and into x_{k+1} = F x_k + G u_k.
double rigid_move_error(int substeps) {
  TableParams p;
  p.table = rigid_plant();
  p.substeps = substeps;
  OdeTable ode(p, kH);
  const DiscreteMassDamper d = discretize(p.table, kH);
  const Move mv;
  Eigen::Vector2d x = Eigen::Vector2d::Zero();
  double err = 0.0;
  const int n = static_cast<int>(std::lround(mv.duration_s / kH));
  for (int k = 0; k < n; ++k) {
    const double f = move_force(p.table, mv, k);
    ode.step(f);
    x = d.F * x + d.G * f;
    err = std::max(err, std::abs(ode.table_position_m() - x(0)));
    err = std::max(err, std::abs(ode.poi_position_m() - x(0)));  // rigid: the POI is the table
  }
  EXPECT_NEAR(x(0), mv.distance_m, 1e-9);  // the open-loop force does make the 220 um move
  EXPECT_NEAR(ode.table_velocity_m_per_s(), x(1), 1e-9);
  EXPECT_NEAR(ode.time_s(), n * kH, 1e-12);
  return err;
}

TEST(OdeTable, RigidFollowsExactZohModel) {
  // Tolerance at the default 8 sub-steps: 10 pm (kTolerance; the goal was
  // 1 nm), measured 1.8e-12 m.  Tight on purpose: a first-order regression
  // (tens of nm) or a lost factor in the force sampling fails it.
  //
  // Why not more sub-steps of the literal scheme: applying the held force and
  // -c v from the body velocity before each dWorldStep, read as end-of-sub-step
  // velocities, is first order (ODE's x += dt v_end leads the exact solution by
  // dt/2 (v - v0), plus a lag of the same order in the damping).  Measured on
  // this move with plain ODE (scratch program, the same world setup):
  //   substeps      1         4         8         32
  //   -c v      6.69e-7   1.67e-7   8.35e-8   2.09e-8  m
  //   exact decay 6.74e-7 1.68e-7   8.42e-8   2.11e-8  m  (damping as the exact
  //                                   per-sub-step velocity decay: no better)
  // 1 nm would need ~700 sub-steps.  ode_table.cpp reads the same ODE update as
  // leapfrog (velocity = mean over the sub-step; the ZOH force sampled with the
  // leapfrog kernel, the damping at the trapezoidal mid-point velocity), which
  // is second order.
  constexpr double kTolerance = 1e-11;
  const int substeps[] = {1, 4, 8, 32};
  double err[4];
  for (int i = 0; i < 4; ++i) {
    err[i] = rigid_move_error(substeps[i]);
    std::printf("[ measured ] rigid table vs exact (F, G), 220 um / 50 ms move, substeps %2d: "
                "max |x_ode - x_FG| = %.3e m\n",
                substeps[i], err[i]);
  }
  std::printf("[ measured ] default substeps 8: %.3e m, tolerance %.0e m\n", err[2], kTolerance);
  EXPECT_LT(err[2], kTolerance);
  // Converges, at second order: 4x more sub-steps, >= 8x smaller error
  // (measured 16x).
  EXPECT_LT(err[1], err[0] / 8.0);
  EXPECT_LT(err[2], err[1]);
  EXPECT_LT(err[3], err[2] / 8.0);
}

// ---------------------------------------------------------------------------
TableParams friction_table() {
  TableParams p;
  p.table = rigid_plant();
  p.coulomb_friction_n = 2.0;
  return p;
}

TEST(OdeTable, CoulombStictionHoldsBelowFc) {
  for (const double f : {1.5, -1.5, 1.999}) {
    OdeTable ode(friction_table(), kH);
    double x_max = 0.0, v_max = 0.0;
    for (int k = 0; k < 800; ++k) {  // 0.1 s
      ode.step(f);
      x_max = std::max(x_max, std::abs(ode.table_position_m()));
      v_max = std::max(v_max, std::abs(ode.table_velocity_m_per_s()));
    }
    std::printf("[ measured ] F_c = 2 N, constant %+.3f N for 0.1 s: max |x| = %.3e m, max |v| = %.3e m/s\n", f,
                x_max, v_max);
    EXPECT_LT(x_max, 1e-12) << f;
    EXPECT_LT(v_max, 1e-9) << f;
  }
}

TEST(OdeTable, CoulombStictionHoldsFlexibleTable) {
  TableParams p = flexible_table();
  p.coulomb_friction_n = 2.0;
  OdeTable ode(p, kH);
  double x_max = 0.0;
  for (int k = 0; k < 800; ++k) {
    ode.step(k % 100 < 50 ? 1.5 : -1.9);
    x_max = std::max({x_max, std::abs(ode.table_position_m()), std::abs(ode.poi_position_m())});
  }
  EXPECT_LT(x_max, 1e-12);
  // Released, it moves.
  for (int k = 0; k < 80; ++k) ode.step(3.0);
  EXPECT_GT(ode.table_position_m(), 1e-7);
  EXPECT_GT(ode.poi_position_m(), 1e-7);
}

TEST(OdeTable, CoulombSlidingAcceleratesAtNetForce) {
  const TableParams p = friction_table();
  const double m = p.table.mass_kg, c = p.table.damping_n_s_per_m, fc = p.coulomb_friction_n;
  for (const double f : {3.0, -3.0}) {
    OdeTable ode(p, kH);
    const double net = f - std::copysign(fc, f);  // +-1 N
    double worst = 0.0, v_before = 0.0;
    const int n = 1600;                           // 0.2 s: v reaches 86 % of net / c
    for (int k = 0; k < n; ++k) {
      ode.step(f);
      const double v_after = ode.table_velocity_m_per_s();
      // Expected mean acceleration over the period: (f - F_c - c v) / m at the
      // mean velocity.
      const double expected = (net - c * 0.5 * (v_before + v_after)) / m;
      worst = std::max(worst, std::abs(ode.poi_acceleration_m_per_s2() / expected - 1.0));
      v_before = v_after;
    }
    // m x'' = net - c x' from rest: x = (net / c) (t - tau (1 - e^{-t/tau})), tau = m / c.
    const double t = n * kH, tau = m / c;
    const double x_exact = net / c * (t - tau * (1.0 - std::exp(-t / tau)));
    const double v_exact = net / c * (1.0 - std::exp(-t / tau));
    std::printf("[ measured ] F_c = 2 N, constant %+.1f N: max relative acceleration error %.2e, "
                "x(0.2 s) = %.6e m (analytic %.6e), v = %.6e m/s (analytic %.6e)\n",
                f, worst, ode.table_position_m(), x_exact, ode.table_velocity_m_per_s(), v_exact);
    EXPECT_LT(worst, 0.01) << f;  // "within a few percent"; measured 1e-5
    EXPECT_NEAR(ode.table_position_m(), x_exact, 1e-5 * std::abs(x_exact)) << f;
    EXPECT_NEAR(ode.table_velocity_m_per_s(), v_exact, 1e-5 * std::abs(v_exact)) << f;
  }
}

// ---------------------------------------------------------------------------
// Flexible variant: frequency response from a simulated experiment.
//
// The rigid-body mode (a pole at 0 and one at -c_t / (m_t + m_p)) would leave a
// slow transient and a drift in an open-loop record, so the experiment runs in
// a collocated PD loop on the table position (it makes every transient decay
// within ~0.2 s) and identifies the plant from the force actually applied:
// in the periodic steady state Y(w) = P_y(w) U(w) and Z(w) = P_z(w) U(w) hold
// exactly at every excited frequency, whatever the loop.  The excitation is a
// Schroeder-phased multisine periodic in N = 2000 samples (0.25 s, a 4 Hz
// grid); after 2 periods of settling one period is taken and the DFT bins of
// u, y (table) and z (POI) are divided.  No model parameter enters the
// estimate.
struct FrequencyPoint {
  double f_hz;
  std::complex<double> py, pz;  // measured force -> table, force -> POI [m/N]
};

std::vector<FrequencyPoint> measure_frequency_response(const TableParams& p, const std::vector<int>& bins) {
  const int n_per = 2000, n_settle = 2;
  const double amp = 0.05;  // N per sine
  std::vector<double> r(n_per, 0.0);
  const int ns = static_cast<int>(bins.size());
  for (int i = 0; i < ns; ++i) {
    const double phase = -kPi * i * (i + 1) / ns;  // Schroeder
    for (int n = 0; n < n_per; ++n) r[n] += amp * std::cos(2.0 * kPi * bins[i] * n / n_per + phase);
  }
  const double kp = 1.0e5, kd = 600.0;  // ~25 Hz collocated PD
  OdeTable ode(p, kH);
  std::vector<double> u(n_per), y(n_per), z(n_per);
  double y_prev = 0.0;
  for (int n = 0; n < (n_settle + 1) * n_per; ++n) {
    const double yn = ode.table_position_m(), zn = ode.poi_position_m();
    const double un = r[n % n_per] - kp * yn - kd * (yn - y_prev) / kH;
    y_prev = yn;
    if (n >= n_settle * n_per) {
      const int i = n - n_settle * n_per;
      u[i] = un;  // held over [n h, (n+1) h)
      y[i] = yn;  // at n h
      z[i] = zn;
    }
    ode.step(un);
  }
  std::vector<FrequencyPoint> out;
  for (const int b : bins) {
    std::complex<double> U, Y, Z;
    for (int n = 0; n < n_per; ++n) {
      const std::complex<double> e = std::polar(1.0, -2.0 * kPi * b * n / n_per);
      U += u[n] * e;
      Y += y[n] * e;
      Z += z[n] * e;
    }
    out.push_back({b / (n_per * kH), Y / U, Z / U});
  }
  return out;
}

// Analytic two-mass model.  m_t x_t'' = f - c_t x_t' - k (x_t - x_p) - c (x_t' - x_p'),
// m_p x_p'' = k (x_t - x_p) + c (x_t' - x_p'):
//   P_y = (m_p s^2 + c s + k) / D,  P_z = (c s + k) / D,
//   D = s [(m_t s + c_t)(m_p s^2 + c s + k) + m_p s (c s + k)].
// Times the zero-order hold seen by samples at n h of a force held from n h:
// sinc(w h / 2) e^{-j w h / 2} (the aliases are negligible here).
void analytic_response(const TableParams& p, double f_hz, std::complex<double>& py, std::complex<double>& pz) {
  const double w = 2.0 * kPi * f_hz;
  const std::complex<double> s(0.0, w);
  const double mt = p.table.mass_kg, ct = p.table.damping_n_s_per_m;
  const double mp = p.poi_mass_kg, k = p.poi_stiffness_n_per_m, c = p.poi_damping_n_s_per_m;
  const std::complex<double> d = s * ((mt * s + ct) * (mp * s * s + c * s + k) + mp * s * (c * s + k));
  const double x = 0.5 * w * kH;
  const std::complex<double> zoh = std::polar(std::sin(x) / x, -x);
  py = zoh * (mp * s * s + c * s + k) / d;
  pz = zoh * (c * s + k) / d;
}

// Frequency of the extremum of |P| at bin i by a parabola through log|P| at
// i-1, i, i+1.
double refine_extremum(const std::vector<FrequencyPoint>& fr, std::size_t i, bool poi) {
  auto mag = [&](std::size_t j) { return std::log(std::abs(poi ? fr[j].pz : fr[j].py)); };
  const double a = mag(i - 1), b = mag(i), c = mag(i + 1);
  const double df = fr[i + 1].f_hz - fr[i].f_hz;
  return fr[i].f_hz + 0.5 * df * (a - c) / (a - 2.0 * b + c);
}

TEST(OdeTable, FlexibleFrequencyResponse) {
  const TableParams p = flexible_table();
  std::vector<int> low, high;  // bins of 4 Hz
  for (int b = 1; b <= 24; ++b) low.push_back(b);     // 4 .. 96 Hz
  for (int b = 50; b <= 125; ++b) high.push_back(b);  // 200 .. 500 Hz
  std::vector<int> bins = low;
  bins.insert(bins.end(), high.begin(), high.end());
  const std::vector<FrequencyPoint> fr = measure_frequency_response(p, bins);
  const double f_res = p.resonance_hz(), f_anti = p.antiresonance_hz();

  // Against the analytic model, every bin, complex relative error.
  double worst_y = 0.0, worst_z = 0.0;
  for (const FrequencyPoint& q : fr) {
    std::complex<double> py, pz;
    analytic_response(p, q.f_hz, py, pz);
    worst_y = std::max(worst_y, std::abs(q.py / py - 1.0));
    worst_z = std::max(worst_z, std::abs(q.pz / pz - 1.0));
  }
  std::printf("[ measured ] flexible, 4-500 Hz: max |P_meas / P_analytic - 1| = %.2e (table), %.2e (POI)\n", worst_y,
              worst_z);
  EXPECT_LT(worst_y, 0.01);  // measured 4e-3
  EXPECT_LT(worst_z, 0.01);

  // (a) Low frequency: POI and table move together.  |P_z / P_y| =
  // |(c s + k) / (m_p s^2 + c s + k)| ~ 1 / (1 - (f / f_a)^2): within 5 % only
  // up to f_a sqrt(0.05 / 1.05) = 69 Hz (at 96 Hz it is 10 %).  Asserted: the
  // 5 % agreement up to 68 Hz, and the measured ratio on the analytic one over
  // all bins below 100 Hz.
  const double f_agree = f_anti * std::sqrt(0.05 / 1.05);
  double worst_agree = 0.0, worst_ratio = 0.0, ratio_96 = 0.0;
  for (const FrequencyPoint& q : fr) {
    if (q.f_hz >= 100.0) continue;
    const double ratio = std::abs(q.pz) / std::abs(q.py);
    std::complex<double> py, pz;
    analytic_response(p, q.f_hz, py, pz);
    worst_ratio = std::max(worst_ratio, std::abs(ratio / (std::abs(pz) / std::abs(py)) - 1.0));
    if (q.f_hz <= f_agree) worst_agree = std::max(worst_agree, std::abs(ratio - 1.0));
    ratio_96 = ratio;
  }
  std::printf("[ measured ] flexible, |P_z| vs |P_y|: max difference %.2f %% up to %.1f Hz, %.2f %% at 96 Hz; "
              "ratio vs analytic ratio below 100 Hz: %.2e\n",
              100.0 * worst_agree, f_agree, 100.0 * (ratio_96 - 1.0), worst_ratio);
  EXPECT_LT(worst_agree, 0.05);
  EXPECT_LT(worst_ratio, 1e-3);

  // (b) POI resonance peak and (c) table anti-resonance dip in 200-500 Hz.
  std::size_t i_peak = 0, i_dip = 0;
  for (std::size_t i = low.size(); i < fr.size(); ++i) {
    if (i_peak == 0 || std::abs(fr[i].pz) > std::abs(fr[i_peak].pz)) i_peak = i;
    if (i_dip == 0 || std::abs(fr[i].py) < std::abs(fr[i_dip].py)) i_dip = i;
  }
  ASSERT_GT(i_peak, low.size());
  ASSERT_LT(i_peak + 1, fr.size());
  ASSERT_GT(i_dip, low.size());
  ASSERT_LT(i_dip + 1, fr.size());
  const double f_peak = refine_extremum(fr, i_peak, true);
  const double f_dip = refine_extremum(fr, i_dip, false);
  // The dip is a dip: well below the table response 40 Hz either side.
  const std::size_t di = 10;
  const double depth_lo = std::abs(fr[i_dip - di].py) / std::abs(fr[i_dip].py);
  const double depth_hi = std::abs(fr[i_dip + di].py) / std::abs(fr[i_dip].py);
  const double peak_gain = std::abs(fr[i_peak].pz) / std::abs(fr[i_peak - di].pz);
  std::printf("[ measured ] flexible, POI resonance peak at %.1f Hz (bin %.0f Hz; resonance_hz() = %.1f Hz), "
              "%.1fx the response 40 Hz below\n",
              f_peak, fr[i_peak].f_hz, f_res, peak_gain);
  std::printf("[ measured ] flexible, table anti-resonance dip at %.1f Hz (bin %.0f Hz; antiresonance_hz() = %.1f Hz), "
              "%.1fx / %.1fx below the response 40 Hz below / above\n",
              f_dip, fr[i_dip].f_hz, f_anti, depth_lo, depth_hi);
  EXPECT_NEAR(f_peak, f_res, 0.05 * f_res);
  EXPECT_NEAR(f_dip, f_anti, 0.05 * f_anti);
  EXPECT_LT(f_dip, f_peak);  // the encoder sees the dip first
  EXPECT_GT(depth_lo, 3.0);  // measured 5.0
  EXPECT_GT(depth_hi, 3.0);  // measured 8.9
  EXPECT_GT(peak_gain, 4.0);  // measured 7.6
}

// The flexible table against the exact ZOH discretisation of the two-mass
// model (state [x_t, v_t, x_p, v_p]) for the 220 um move (force computed for
// the total mass).
TEST(OdeTable, FlexibleFollowsExactZohModel) {
  const TableParams p = flexible_table();
  const double mt = p.table.mass_kg, ct = p.table.damping_n_s_per_m;
  const double mp = p.poi_mass_kg, k = p.poi_stiffness_n_per_m, c = p.poi_damping_n_s_per_m;
  Eigen::MatrixXd A(4, 4), B(4, 1), F, G;
  A << 0, 1, 0, 0,                                 //
      -k / mt, -(ct + c) / mt, k / mt, c / mt,     //
      0, 0, 0, 1,                                  //
      k / mp, c / mp, -k / mp, -c / mp;
  B << 0, 1.0 / mt, 0, 0;
  zoh_discretize(A, B, kH, F, G);
  MassDamperParams total;
  total.mass_kg = mt + mp;
  total.damping_n_s_per_m = ct;
  OdeTable ode(p, kH);
  const Move mv;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(4);
  double err_x = 0.0, err_v = 0.0, err_a = 0.0, a_max = 0.0;
  const int n = 2 * static_cast<int>(std::lround(mv.duration_s / kH));  // the move and as long at rest
  for (int i = 0; i < n; ++i) {
    const double f = move_force(total, mv, i);
    const double vp_before = x(3);
    ode.step(f);
    x = F * x + G * f;
    err_x = std::max({err_x, std::abs(ode.table_position_m() - x(0)), std::abs(ode.poi_position_m() - x(2))});
    err_v = std::max({err_v, std::abs(ode.table_velocity_m_per_s() - x(1)), std::abs(ode.poi_velocity_m_per_s() - x(3))});
    const double a = (x(3) - vp_before) / kH;
    err_a = std::max(err_a, std::abs(ode.poi_acceleration_m_per_s2() - a));
    a_max = std::max(a_max, std::abs(a));
  }
  std::printf("[ measured ] flexible table vs exact two-mass ZOH model, 220 um move: max position error %.3e m, "
              "velocity %.3e m/s, POI acceleration %.3e m/s^2 (peak %.3f m/s^2)\n",
              err_x, err_v, err_a, a_max);
  EXPECT_LT(err_x, 1e-10);         // measured 4e-12 m
  EXPECT_LT(err_v, 1e-7);          // measured 8e-9 m/s
  EXPECT_LT(err_a, 1e-3 * a_max);  // measured 3e-5 of the peak
}

TEST(OdeTable, ResonanceFormulas) {
  const TableParams p = flexible_table();
  EXPECT_NEAR(p.resonance_hz(), std::sqrt(4.5e6) / (2.0 * kPi), 1e-9);  // 337.6 Hz
  EXPECT_NEAR(p.antiresonance_hz(), 2000.0 / (2.0 * kPi), 1e-9);        // 318.3 Hz
}

TEST(OdeTable, RigidPoiAccessorsAreTheTable) {
  TableParams p;
  p.table = rigid_plant();
  OdeTable ode(p, kH);
  for (int k = 0; k < 100; ++k) {
    const double v_before = ode.table_velocity_m_per_s();
    ode.step(2.0);
    EXPECT_EQ(ode.poi_position_m(), ode.table_position_m());
    EXPECT_EQ(ode.poi_velocity_m_per_s(), ode.table_velocity_m_per_s());
    EXPECT_NEAR(ode.poi_acceleration_m_per_s2(), (ode.table_velocity_m_per_s() - v_before) / kH, 1e-9);
  }
  EXPECT_GT(ode.table_position_m(), 0.0);
}

// ---------------------------------------------------------------------------
void expect_rejected(const TableParams& p, const std::string& field) {
  try {
    p.validate();
    ADD_FAILURE() << "accepted a bad " << field;
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
  }
  EXPECT_THROW(OdeTable(p, kH), ConfigError) << field;
}

TEST(OdeTable, ValidateNamesTheField) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  TableParams ok;
  EXPECT_NO_THROW(ok.validate());
  ok.substeps = 1;
  EXPECT_NO_THROW(ok.validate());
  ok.substeps = 1000;
  EXPECT_NO_THROW(ok.validate());

  TableParams p;
  p.table.mass_kg = 0.0;
  expect_rejected(p, "table.table.mass_kg");
  p = TableParams{};
  p.table.damping_n_s_per_m = -1.0;
  expect_rejected(p, "table.table.damping_n_s_per_m");
  p = TableParams{};
  p.coulomb_friction_n = -0.1;
  expect_rejected(p, "table.coulomb_friction_n");
  p = TableParams{};
  p.coulomb_friction_n = nan;
  expect_rejected(p, "table.coulomb_friction_n");
  p = TableParams{};
  p.poi_mass_kg = 0.0;
  expect_rejected(p, "table.poi_mass_kg");
  p = TableParams{};
  p.poi_stiffness_n_per_m = -2.0e6;
  expect_rejected(p, "table.poi_stiffness_n_per_m");
  p = TableParams{};
  p.poi_stiffness_n_per_m = std::numeric_limits<double>::infinity();
  expect_rejected(p, "table.poi_stiffness_n_per_m");
  p = TableParams{};
  p.poi_damping_n_s_per_m = -1.0;
  expect_rejected(p, "table.poi_damping_n_s_per_m");
  p = TableParams{};
  p.substeps = 0;
  expect_rejected(p, "table.substeps");
  p = TableParams{};
  p.substeps = 1001;
  expect_rejected(p, "table.substeps");

  p = TableParams{};
  p.poi_mass_kg = -1.0;
  try {
    p.validate("sim.table");
    ADD_FAILURE() << "accepted poi_mass_kg = -1";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("sim.table.poi_mass_kg"), std::string::npos) << e.what();
  }

  for (const double h : {0.0, -125e-6, nan}) {
    try {
      OdeTable bad(TableParams{}, h);
      ADD_FAILURE() << "accepted h_s = " << h;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find("h_s"), std::string::npos) << e.what();
    }
  }
}

// ---------------------------------------------------------------------------
void count_step_allocations(const TableParams& p, long& news, long& mallocs) {
  OdeTable ode(p, kH);  // constructing may allocate; the count starts at the first step
  g_new_calls = 0;
  g_malloc_calls = 0;
  g_counting = true;
  double sink = 0.0;
  for (int k = 0; k < 1000; ++k) {
    ode.step(k % 200 < 100 ? 3.0 : -3.0);
    sink += ode.table_position_m() + ode.poi_position_m() + ode.table_velocity_m_per_s() +
            ode.poi_velocity_m_per_s() + ode.poi_acceleration_m_per_s2();
  }
  g_counting = false;
  news = g_new_calls.load();
  mallocs = g_malloc_calls.load();
  EXPECT_TRUE(std::isfinite(sink));
}

TEST(OdeTable, StepAllocatesNothing) {
  TableParams rigid;
  TableParams friction = friction_table();
  TableParams flex = flexible_table();
  flex.coulomb_friction_n = 1.0;
  for (const TableParams* p : {&rigid, &friction, &flex}) {
    long news = -1, mallocs = -1;
    count_step_allocations(*p, news, mallocs);
    std::printf("[ measured ] 1000 steps (%s): %ld operator new, %ld malloc/calloc/realloc%s\n",
                p->flexible ? "flexible, friction" : (p->coulomb_friction_n > 0.0 ? "rigid, friction" : "rigid"), news,
                mallocs, POI_COUNT_MALLOC ? "" : " (not counted: no glibc)");
    EXPECT_EQ(news, 0);
    EXPECT_EQ(mallocs, 0);
  }
}

TEST(OdeTable, AllocationCounterWorks) {
  // The instrument itself: a growing vector is counted, and so is malloc.
  g_new_calls = 0;
  g_malloc_calls = 0;
  g_counting = true;
  {
    std::vector<double> v;
    for (int i = 0; i < 10; ++i) v.push_back(i);
  }
  void* volatile p = std::malloc(64);
  g_counting = false;
  std::free(p);
  EXPECT_GT(g_new_calls.load(), 0);
  if (POI_COUNT_MALLOC) {
    EXPECT_GT(g_malloc_calls.load(), 0);
  }
}

}  // namespace
