// The FBG instrument's one-sample path: shaft geometry, forward model (forces -> 9 wavelength
// shifts) and the estimator's closed form (9 shifts -> forces, depth, their std, status).
//
// The same arithmetic as sheris.force (geometry.py, sensor.py, closed_form.py), operation for
// operation in the same order, so a sample gives the numbers numpy gives it in a batch, bit for
// bit: plain IEEE double arithmetic (no FMA contraction, see fbg.cpp), libm's hypot and sqrt.
// Units: m, rad, N, K; shifts in m, interrogator order (grating k of segment j is 3k + j).
#pragma once

#include <cstdint>

#include "sheris/model.hpp"

namespace sheris {
namespace fbg {

constexpr int kGratings = 9;

// Where the forces act relative to the sensing segments (geometry.py's Columns, one row): the
// tip in S, T's orientation in S, S's orientation and origin in B, dist (trocar to S along the
// shaft, m).
struct ShaftColumns {
  double p[3];
  double R_st[3][3];
  double R_bs[3][3];
  double s[3];
  double dist;
};

// The constants of ShaftKinematics: the snake base at q = 0 (its rotation transposed, its
// origin) and the instrument trocar, all in B; snake_base_zero: the same pose as
// snake_base_at_zero computes it (the start of the tip's pose with SHER's joints at zero).
struct Shaft {
  double R0_t[3][3];
  double p0[3];
  double trocar[3];
  Eigen::Isometry3d snake_base_zero;
};

// The snake base with every joint at zero, as forward() computes it on the way to the tip.
Eigen::Isometry3d snake_base_at_zero(const Model& model);

// The geometry at joints q: two forward-kinematics passes (q, and q with SHER's joints at 0).
ShaftColumns shaft_columns(const Model& model, const Shaft& shaft, const Vector7d& q);

// The forward model's numbers (sensor.py): segment positions a (m proximal of S), segment I's
// nominal lever arm, the three 3x2 matrices (fibre rows), bias (9), temperature coefficient
// (m/K), the band edge (m).
struct SensorModel {
  Shaft shaft;
  double a[3];
  double lever_I;
  double K[3][3][2];
  double bias[kGratings];
  double c_T;
  double saturation;
};

// The 9 noise-free shifts before the band edge, for the tip force in T (N), the sclera force in
// B (N) and the temperature change per segment (K).
void wavelength_shifts(const SensorModel& s, const ShaftColumns& c, const double f_tip[3],
                       const double f_sclera[3], const double dT[3], double out[kGratings]);
// The band edge, in place: min(max(x, -saturation), saturation) as numpy (NaN stays NaN).
void clamp_to_band(double saturation, double x[kGratings]);

// The estimator's numbers (closed_form.py's ReadoutModel and EstimatorSettings), and the joint
// limits widened by LIMIT_TOLERANCE.
struct EstimatorModel {
  Shaft shaft;
  double W[3][3][2];       // segment j's gratings (fibre order) x 2: the readings y_j
  double cov[3][3];        // per segment (C00, C01, C11) of the unit noise covariance
  double bias[kGratings];
  double a[3];
  double saturation;
  bool zero_is_dead;
  double lever_constants[9];
  double axial_std_limit, depth_force_threshold, axial_force_bound, drift_limit, mismatch_sigma;
  double lower[kJoints], upper[kJoints];
};

// One estimate in the order of pack_one's buffer: tip (3), tip std (3), lever (3), sclera (3),
// sclera std (3), contact (3), axial std, depth, depth std, locating force, kinematic dist.
constexpr int kEstimateValues = 23;
struct Estimate {
  double values[kEstimateValues];
  bool observable;
  bool bad[kGratings];
  std::int64_t status;
};

// The closed form for one sample: shifts x (9, NaN/inf allowed, flagged), the geometry, the
// grating noise variance (sigma^2, m^2) and the known-dead gratings; unknown outputs are NaN.
void solve(const EstimatorModel& m, const double x[kGratings], const ShaftColumns& g,
           double variance, const bool dead[kGratings], Estimate& out);

// Whether q lies inside the (widened) joint limits.
bool within_limits(const EstimatorModel& m, const Vector7d& q);
// An estimate outside the joint limits: OUT_OF_LIMITS and the flags it implies, every
// estimated field NaN (estimator.py's mark_out_of_limits).
void mark_out_of_limits(Estimate& e);

// Status bits (sheris.force.status.Status).
enum StatusBit : std::int64_t {
  kNonfinite = 1, kSaturated = 2, kDeadGrating = 4, kDrift = 8, kAxialUnobservable = 16,
  kDepthUnknown = 32, kSegmentIOutside = 64, kSegmentIIInside = 128, kContactMismatch = 256,
  kTipUnknown = 512, kScleraUnknown = 1024, kInconsistent = 2048, kGratingFault = 4096,
  kOutOfLimits = 8192,
};

}  // namespace fbg
}  // namespace sheris

namespace sheris {
namespace fbg {

// ForceMonitor's evidence of one sample (sheris/force/monitor.py, _evidence): the model H (9 x 8)
// of the shifts from the tip force in S, the lateral sclera force and the three common modes,
// whitened; its parity (left null space) and common-mode estimate over the good gratings.
struct MonitorModel {
  double K[3][3][2];
  double a[3];
  double lever_I;
  double bias[kGratings];
};

// Inputs: shifts x (9), the tip in S p and dist d of the sample, the noise std sigma, the bad
// gratings, per segment whether its baseline is warm (seen >= warmup), its prediction
// (level + trend, m) and its n_eff. Outputs: per grating the increments of the likelihood
// ratio's sums (dA: signature . evidence, dC: |signature|^2; 0 for bad gratings), the common
// modes c (m) and which segments are usable. False if the common modes' covariance is not
// positive definite (nothing else is meaningful then).
// The part of the evidence that depends only on the geometry (p, d), sigma and the bad
// gratings: the parity's basis N (good x redundancy), the common modes' pseudo-inverse rows G
// (3 x good) and covariance. A sample with the same inputs (a held configuration) reuses it.
struct EvidenceBasis {
  bool valid = false;
  double p[3] = {}, d = 0.0, sigma = 0.0;
  bool bad[kGratings] = {};
  int n = 0, good[kGratings] = {};
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kGratings, kGratings> N;
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 3, kGratings> G;
  Eigen::Matrix3d cov;
};

// cache: the previous sample's basis, reused when its inputs are the same bit for bit, else
// recomputed into it (nullptr: computed afresh): the same numbers either way.
bool monitor_evidence(const MonitorModel& m, const double x[kGratings], const double p[3],
                      double d, double sigma, const bool bad[kGratings], const bool warm[3],
                      const double pred[3], const double n_eff[3], double dA[kGratings],
                      double dC[kGratings], double c[3], bool usable[3],
                      EvidenceBasis* cache = nullptr);

// ForceMonitor's whole step (monitor.py's step, _time_checks, _update, _follow, _declare, _mark)
// on its state: the same arithmetic in the same order as the Python, so the same numbers.
struct MonitorSettings {
  double forgetting;   // of the window's memory, 1 - 1/window
  double threshold, isolation;
  double level_gain, trend_gain;  // 1 - ω², (1 - ω)² (as Python computes them)
  double baseline;     // n_eff's cap
  double max_trend;    // m per step
  double saturation;   // the band edge (m): a reading at or past it is flagged per sample
  int stuck_samples, warmup;
  bool declared_dead[kGratings];
};

// The kinds of GratingFault.kind, in this order: "dead", "stuck", "inconsistent".
enum FaultKind : int { kFaultDead = 0, kFaultStuck = 1, kFaultInconsistent = 2 };

// The monitor's state (ForceMonitor's arrays are views of it), and the faults it declared,
// in order, with the sample and statistic of each (at most one per grating between resets).
struct MonitorState {
  double A[2][kGratings], C[2][kGratings];  // the likelihood ratios' sums: window, this sample
  double level[3], trend[3];                // common-mode baseline (m), trend (m per step)
  std::int64_t seen[3];                     // steps the baseline has followed
  double sums[3][5];                        // warm-up line: count, Σt, Σt², Σc, Σtc
  std::int64_t repeats[kGratings];
  bool faulty[kGratings];
  double previous[kGratings];
  bool has_previous;
  std::int64_t samples;
  int faults;
  int fault_grating[kGratings], fault_kind[kGratings];
  std::int64_t fault_sample[kGratings];
  double fault_statistic[kGratings];
  EvidenceBasis basis;  // the last sample's (monitor_evidence's cache)
};

void monitor_reset(const MonitorSettings& s, MonitorState& state);

enum class MonitorStep {
  Done,             // out holds the step's estimate; the state moved on
  QNotFinite,       // nothing done
  EvidenceRefused,  // monitor_evidence refused the sample after the time checks and the first
                    // estimate (in out): the caller finishes the step (numpy's evidence)
};
// One step: shifts x (9, NaN/inf allowed), joints q (finite), the noise std sigma and its
// variance (m, m²).
MonitorStep monitor_step(const Model& model, const EstimatorModel& e, const MonitorModel& m,
                         const MonitorSettings& s, MonitorState& state, const double x[kGratings],
                         const Vector7d& q, double sigma, double variance, Estimate& out);

}  // namespace fbg
}  // namespace sheris
