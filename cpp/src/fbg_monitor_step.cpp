// ForceMonitor's step on its state (sheris/fbg.hpp): sheris/force/monitor.py's step,
// _time_checks, _update, _ratio, _follow, _declare and _mark, operation for operation in the
// Python's order (numpy's elementwise float64 arithmetic and Python's float arithmetic are
// both plain IEEE double), so the state and the estimates equal the Python's bit for bit
// (tests/force/test_monitor_step.py).
// CMakeLists.txt compiles this file with -ffp-contract=off (not GCC's `#pragma GCC optimize`,
// which also stopped the inlining of every function after it, Eigen's included).
#if defined(__clang__)
#pragma clang fp contract(off)
#endif

#include <cmath>

#include "sheris/fbg.hpp"

namespace sheris {
namespace fbg {
namespace {

constexpr int kSegmentOf[kGratings] = {0, 1, 2, 0, 1, 2, 0, 1, 2};
// monitor.py's SIGNATURE_FLOOR
constexpr double kSignatureFloor = 1e-12;

// numpy's max of a few numbers: NaN if any is NaN
double nan_max(double a, double b) {
  if (std::isnan(a) || std::isnan(b)) return std::nan("");
  return a > b ? a : b;
}

// Python's min(max(t, -limit), limit)
double clamp_trend(double t, double limit) {
  const double lo = -limit > t ? -limit : t;
  return limit < lo ? limit : lo;
}

void reset_statistics(MonitorState& st) {
  for (int m = 0; m < 2; ++m)
    for (int k = 0; k < kGratings; ++k) st.A[m][k] = st.C[m][k] = 0.0;
}

void declare(MonitorState& st, const int* gratings, int n, int kind, double statistic) {
  for (int i = 0; i < n; ++i) {
    const int k = gratings[i];
    if (st.faulty[k]) continue;
    st.faulty[k] = true;
    const int f = st.faults++;
    st.fault_grating[f] = k, st.fault_kind[f] = kind;
    st.fault_sample[f] = st.samples, st.fault_statistic[f] = statistic;
    const int j = kSegmentOf[k];
    st.seen[j] = 0;  // its segment's common mode is unknown now
    for (double& v : st.sums[j]) v = 0.0;
  }
  reset_statistics(st);  // the evidence so far was the fault's
}

void time_checks(const MonitorSettings& s, MonitorState& st, const double x[kGratings]) {
  for (int k = 0; k < kGratings; ++k) {
    const double v = x[k];
    if (st.faulty[k] || !(std::abs(v) < s.saturation)) {
      st.repeats[k] = 0;
      continue;
    }
    if (v == 0.0) {
      declare(st, &k, 1, kFaultDead, 0.0);
      continue;
    }
    if (st.has_previous && v == st.previous[k]) {
      st.repeats[k] += 1;
      if (st.repeats[k] + 1 >= s.stuck_samples) declare(st, &k, 1, kFaultStuck, 0.0);
    } else {
      st.repeats[k] = 0;
    }
  }
  for (int k = 0; k < kGratings; ++k) st.previous[k] = x[k];
  st.has_previous = true;
}

// A² / C where C > 0, else 0; 0 for faulty gratings
void ratios_of(const MonitorState& st, double g[2][kGratings]) {
  for (int m = 0; m < 2; ++m)
    for (int k = 0; k < kGratings; ++k) {
      const double C = st.C[m][k];
      g[m][k] = st.faulty[k] ? 0.0 : C > 0.0 ? st.A[m][k] * st.A[m][k] / C : 0.0;
    }
}

void follow(const MonitorSettings& s, MonitorState& st, const double c[3], const bool usable[3],
            const bool suspect[3]) {
  for (int j = 0; j < 3; ++j) {
    if (!usable[j]) continue;
    const std::int64_t n = st.seen[j];
    if (n < s.warmup) {  // the line through the samples so far, at the next sample
      double* sum = st.sums[j];
      const double t = static_cast<double>(n);
      sum[0] += 1.0, sum[1] += t, sum[2] += static_cast<double>(n * n), sum[3] += c[j];
      sum[4] += t * c[j];
      const double m = sum[0], t1 = sum[1], t2 = sum[2], y = sum[3], ty = sum[4];
      const double den = m * t2 - t1 * t1;
      double slope = den > 0.0 ? (m * ty - t1 * y) / den : 0.0;
      slope = clamp_trend(slope, s.max_trend);
      st.level[j] = (y - slope * t1) / m + slope * t;
      st.trend[j] = slope;
    } else {
      const double pred = st.level[j] + st.trend[j];
      const double v = suspect[j] ? 0.0 : c[j] - pred;
      st.level[j] = pred + s.level_gain * v;
      st.trend[j] = clamp_trend(st.trend[j] + s.trend_gain * v, s.max_trend);
    }
    st.seen[j] = n + 1;
  }
}

void update(const MonitorSettings& s, MonitorState& st, const bool bad[kGratings],
            const double dA_in[kGratings], const double dC_in[kGratings], const double c[3],
            const bool usable[3]) {
  const double lam[2] = {s.forgetting, 0.0};
  for (int k = 0; k < kGratings; ++k) st.A[1][k] = st.C[1][k] = 0.0;
  for (int k = 0; k < kGratings; ++k) {
    if (bad[k]) continue;
    // a grating the model cannot test here gains no evidence (monitor.py's _update)
    const bool untestable = dC_in[k] < kSignatureFloor;
    const double dA = untestable ? 0.0 : dA_in[k], dC = untestable ? 0.0 : dC_in[k];
    for (int m = 0; m < 2; ++m) {
      st.A[m][k] = lam[m] * st.A[m][k] + dA;
      st.C[m][k] = lam[m] * lam[m] * st.C[m][k] + dC;
    }
  }
  double g[2][kGratings];
  ratios_of(st, g);
  // a segment whose gratings look suspect in the window's memory holds its baseline
  bool suspect[3];
  for (int j = 0; j < 3; ++j)
    suspect[j] = nan_max(nan_max(g[0][j], g[0][3 + j]), g[0][6 + j]) > s.threshold / 2.0;
  follow(s, st, c, usable, suspect);
  // numpy's argmax over (memory, grating): the first largest, or the first NaN
  int best = 0;
  const double* flat = &g[0][0];
  for (int i = 1; i < 2 * kGratings && !std::isnan(flat[best]); ++i)
    if (std::isnan(flat[i]) || flat[i] > flat[best]) best = i;
  const int memory = best / kGratings;
  const double top = flat[best];
  if (top > s.threshold) {
    const double floor = std::sqrt(top) - s.isolation;
    int candidates[kGratings], n = 0;
    for (int k = 0; k < kGratings; ++k)
      if (std::sqrt(g[memory][k]) >= floor) candidates[n++] = k;
    declare(st, candidates, n, kFaultInconsistent, top);
  }
}

void estimate(const EstimatorModel& e, const double x[kGratings], const ShaftColumns& g,
              double variance, const bool dead[kGratings], bool inside, Estimate& out) {
  solve(e, x, g, variance, dead, out);
  if (!inside) mark_out_of_limits(out);
}

}  // namespace

void monitor_reset(const MonitorSettings& s, MonitorState& st) {
  st = MonitorState{};
  for (int k = 0; k < kGratings; ++k) st.faulty[k] = s.declared_dead[k];
}

MonitorStep monitor_step(const Model& model, const EstimatorModel& e, const MonitorModel& m,
                         const MonitorSettings& s, MonitorState& st, const double x[kGratings],
                         const Vector7d& q, double sigma, double variance, Estimate& out) {
  if (!q.allFinite()) return MonitorStep::QNotFinite;
  time_checks(s, st, x);
  const int known = st.faults;
  const ShaftColumns g = shaft_columns(model, e.shaft, q);
  const bool inside = within_limits(e, q);
  estimate(e, x, g, variance, st.faulty, inside, out);
  if (!(out.status & kOutOfLimits)) {  // outside the model does not hold: no evidence
    bool bad[kGratings], all_bad = true;
    for (int k = 0; k < kGratings; ++k) {
      bad[k] = out.bad[k] || st.faulty[k];
      all_bad = all_bad && bad[k];
    }
    if (!all_bad) {
      bool warm[3];
      double pred[3], n_eff[3];
      for (int j = 0; j < 3; ++j) {
        warm[j] = st.seen[j] >= s.warmup;
        pred[j] = st.level[j] + st.trend[j];
        const double seen = static_cast<double>(st.seen[j]);
        n_eff[j] = seen < s.baseline ? seen : s.baseline;  // numpy.minimum
      }
      double dA[kGratings], dC[kGratings], c[3];
      bool usable[3];
      if (!monitor_evidence(m, x, g.p, g.dist, sigma, bad, warm, pred, n_eff, dA, dC, c,
                            usable, &st.basis))
        return MonitorStep::EvidenceRefused;
      update(s, st, bad, dA, dC, c, usable);
    }
    if (st.faults > known)  // found in this sample: its outputs go too
      estimate(e, x, g, variance, st.faulty, inside, out);
  }
  st.samples += 1;
  // GRATING_FAULT when a fault the monitor found is in the estimate
  bool found = false;
  for (int k = 0; k < kGratings; ++k)
    if (st.faulty[k] && !s.declared_dead[k]) found = true, out.bad[k] = true;
  if (found) out.status |= kGratingFault;
  return MonitorStep::Done;
}

}  // namespace fbg
}  // namespace sheris
