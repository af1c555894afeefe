// Inverse kinematics of SHER + I²RIS for tip targets inside the eye (docs/kinematics.md, "IK").
//
// Both solvers (ik.cpp, ik_position.cpp; shared parts in ik_core.cpp) work in eye coordinates
// x = q_eye = (dist, roll_rod, pitch_rod, pitch_snake, yaw_snake), where the shaft passes through
// the trocar by construction, so the RCM needs no task of its own. The feasible set is the joint box of roll, tilt and the snake, plus an
// interval of dist for the given shaft angles: the trocar lies on the rigid shaft
// (0 <= dist <= shaft_length) and the stages, which are affine in dist, stay within their
// limits. Every iterate stays in this set, so the returned q is always within limits.
// Targets are in the eye frame E (base orientation, origin at the eye centre).
#pragma once

#include "sheris/model.hpp"

namespace sheris {

enum class IKStatus : int {
  Converged = 0,      // within tolerance, joints within limits
  Unreachable = 1,    // the solver stalled: q is the nearest reachable configuration found
  OutsideEye = 2,     // the target position is not inside the eye sphere (q: nearest reachable)
  MaxIterations = 3,  // the iteration budget ran out before convergence or a stall
};

struct IKOptions {
  double tol_position = 1e-7;   // m
  double tol_direction = 1e-6;  // rad
  int max_iterations = 30;      // model evaluations per start
  int restarts = 5;             // further deterministic starts when a start does not converge
  // Position errors are weighed as |dp| / length_scale against direction errors in rad, both in
  // the Newton steps and in the meaning of "nearest" for an unreachable target.
  double length_scale = 0.005;  // m
};

struct IKResult {
  Vector7d q = Vector7d::Zero();
  Vector5d q_eye = Vector5d::Zero();
  IKStatus status = IKStatus::MaxIterations;
  int iterations = 0;            // model evaluations, all starts together
  double position_error = 0;     // m
  double direction_error = 0;    // rad (0 for position-only targets)
  bool converged() const { return status == IKStatus::Converged; }
};

// 5-DoF target: tip position (m) and pointing direction (unit) in E. seed: robot joints (7) to
// start from, or nullptr for the analytic initial guess.
IKResult solve_ik(const Model& model, const Eigen::Vector3d& position_in_eye,
                  const Eigen::Vector3d& direction_in_eye, const Vector7d* seed,
                  const IKOptions& options);

// Secondary objective of the position-only solver, a function of the eye coordinates:
//   f(x) = 1/2 sum_i weights_i (x_i - reference_i)^2 + 1/2 direction_weight |d(x) - d_pref|^2
// (weights in 1/m^2 for dist, 1/rad^2 otherwise; d the tip's pointing direction, d_pref unit).
// Default: the smallest snake bend, 1/2 (pitch_snake^2 + yaw_snake^2).
struct PositionObjective {
  Vector5d weights = (Vector5d() << 0, 0, 0, 1, 1).finished();
  Vector5d reference = Vector5d::Zero();
  Eigen::Vector3d preferred_direction = Eigen::Vector3d::UnitZ();
  double direction_weight = 0;
};

// Position-only target (m, in E): minimises the objective over the configurations that put the
// tip there, within limits (a KKT point: the objective's gradient along the motions that keep
// the tip in place below 1e-10, see ik_position.cpp). tol_direction is unused; the Python API
// gives it a larger budget (200 evaluations per start) than the 5-DoF solver.
IKResult solve_ik_position(const Model& model, const Eigen::Vector3d& position_in_eye,
                           const Vector7d* seed, const PositionObjective& objective,
                           const IKOptions& options);

// The analytic initial guess for a 5-DoF target (eye coordinates, projected onto the feasible
// set): a shaft through the trocar whose snake, bent to the target direction, ends at the target.
Vector5d ik_initial_guess(const Model& model, const Eigen::Vector3d& position_in_eye,
                          const Eigen::Vector3d& direction_in_eye);

// The feasible dist interval [lo, hi] (m) for the shaft angles; false when it is empty.
bool dist_interval(const Model& model, double roll, double tilt, double* lo, double* hi);

}  // namespace sheris
