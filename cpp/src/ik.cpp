// 5-DoF inverse kinematics in eye coordinates (problem statement: sheris/ik.hpp).
//
// Projected Levenberg-Marquardt (ik_internal.hpp) on 5 residuals: the position error / L and
// the direction error (rad) along the tip's x and y axes, from the analytic tip Jacobian in eye
// coordinates. From the analytic guess it is Gauss-Newton (undamped) in practice: 3 model
// evaluations for a typical target. Deterministic restarts cover the rest.
#include "ik_internal.hpp"

namespace sheris {
using namespace ik_detail;

namespace {

struct PoseTarget {
  Vector3d p, d;  // base frame; d unit
};

using PoseResidual = Residual<5>;

void pose_residual(const Eval& ev, const PoseTarget& t, double L, PoseResidual& out) {
  const Vector3d dp = t.p - ev.p_tip;
  out.position_error = dp.norm();
  const Vector3d d = ev.R_tip.col(2);
  const Vector3d c = d.cross(t.d);
  const double sn = c.norm(), cs = d.dot(t.d);
  const double theta = std::atan2(sn, cs);
  out.direction_error = theta;
  Vector3d e;  // rotation vector that takes d onto the target direction
  if (sn > 1e-300) e = c * (theta / sn);
  else e = cs > 0 ? Vector3d::Zero() : Vector3d(theta * ev.R_tip.col(0));
  out.r.head<3>() = dp / L;
  out.r[3] = ev.R_tip.col(0).dot(e);
  out.r[4] = ev.R_tip.col(1).dot(e);
  // A tip rotation w turns d by w x d: its component across d is what moves the error.
  out.M.topRows<3>() = ev.J.topRows<3>() / L;
  out.M.row(3) = ev.R_tip.col(0).transpose() * ev.J.bottomRows<3>();
  out.M.row(4) = ev.R_tip.col(1).transpose() * ev.J.bottomRows<3>();
  out.M.col(0) *= L;
  out.cost = 0.5 * out.r.squaredNorm();
}

}  // namespace

bool dist_interval(const Model& model, double roll, double tilt, double* lo, double* hi) {
  DistBounds db;
  const bool ok = dist_bounds(model, shaft_at(model, roll, tilt), db);
  *lo = db.lo;
  *hi = db.hi;
  return ok;
}

Vector5d ik_initial_guess(const Model& model, const Vector3d& position_in_eye,
                          const Vector3d& direction_in_eye) {
  const Box box = box_of(model);
  Shaft sh;
  Vector5d x = guess(model, box, position_in_eye + model.eye_centre, direction_in_eye.normalized(),
                     1.0, sh);
  project(model, box, x, sh, true);
  return x;
}

IKResult solve_ik(const Model& m, const Vector3d& position_in_eye, const Vector3d& direction_in_eye,
                  const Vector7d* seed, const IKOptions& o) {
  const Box box = box_of(m);
  const PoseTarget t{position_in_eye + m.eye_centre, direction_in_eye.normalized()};
  const double L = o.length_scale;
  // Deterministic starts, made on demand: the seed (if any), the analytic guess, then the
  // guess with a gentler, no, a reversed and a stronger snake bend.
  constexpr double kSnakeScales[5] = {1.0, 0.5, 0.0, -1.0, 1.5};
  const int n = std::min((seed ? 1 : 0) + 5, 1 + std::max(o.restarts, 0));
  auto start = [&](int k, Vector5d& x, Shaft& sh) {
    if (seed && k == 0) {
      x = eye_of_seed(m, *seed);
      return false;
    }
    x = guess(m, box, t.p, t.d, kSnakeScales[seed ? k - 1 : k], sh);
    return true;
  };
  auto run = [&](const Vector5d& x, const Shaft& sh, RunOutcome& out) {
    run_lm<5>(m, box, x, sh, L, o.max_iterations, 0.0,
              [&](const Eval& ev, PoseResidual& res) { pose_residual(ev, t, L, res); },
              [&](const PoseResidual& res) {
                return res.position_error <= o.tol_position && res.direction_error <= o.tol_direction;
              },
              out);
  };
  auto score = [&](const Vector5d& x, RunOutcome& out) {
    evaluate(m, x, out.ev);
    PoseResidual res;
    pose_residual(out.ev, t, L, res);
    out.position_error = res.position_error;
    out.direction_error = res.direction_error;
  };
  return solve_from_starts(m, box, position_in_eye, n, start, run, score);
}

}  // namespace sheris
