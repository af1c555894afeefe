// Internals shared by the IK solvers (ik.cpp: 5-DoF, ik_position.cpp: position only).
//
// Unknowns x = q_eye. Steps are taken in scaled coordinates (dist / L, angles in rad, L the
// length scale of IKOptions), so that with position residuals divided by L every Jacobian
// column and damping term is of order one. The feasible set: roll, tilt and the snake in their
// box; dist within 0..shaft_length and such that the three stages, affine in dist for given
// angles, stay within their limits. Every iterate is projected into it.
// Everything is fixed-size or bounded-size Eigen: no heap allocation.
#pragma once

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>

#include "sheris/ik.hpp"

namespace sheris {
namespace ik_detail {

using Eigen::Matrix3d;
using Eigen::Vector3d;
using Matrix5d = Eigen::Matrix<double, 5, 5>;
using Matrix3x5d = Eigen::Matrix<double, 3, 5>;
using Row5d = Eigen::Matrix<double, 1, 5>;
template <int Rows>
using MatrixRxN = Eigen::Matrix<double, Rows, Eigen::Dynamic, 0, Rows, 5>;
using MatrixN = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 5, 5>;
using VectorN = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 5, 1>;

constexpr double kStageMargin = 1e-13;  // m kept from each stage limit against rounding
constexpr double kBoundTol = 1e-12;     // scaled: a variable this close to a bound is on it

// The shaft for given roll and tilt, with the stages at zero; the stages then follow as
// q_stage = stage_a + dist * stage_b (affine in dist).
struct Shaft {
  double roll = 0, tilt = 0;
  Matrix3d R;               // snake base orientation; column 2 = shaft direction u
  Vector3d p0;              // snake base position at zero stages
  Vector3d a_roll, a_tilt;  // joint axes (base frame)
  Vector3d o_roll, o_tilt;  // points on them (zero stages)
  Vector3d stage_a, stage_b;
};
Shaft shaft_at(const Model& m, double roll, double tilt);

// The feasible dist interval at given angles; src = -1 for the shaft's own bounds (0 and
// shaft_length), else the stage that sets the end. False if empty.
struct DistBounds {
  double lo = 0, hi = 0;
  int lo_src = -1, hi_src = -1;
};
bool dist_bounds(const Model& m, const Shaft& sh, DistBounds& b);

// The tip at eye coordinates x (base frame) and its twist Jacobian d[v; w]/dx (x unscaled).
struct Eval {
  Vector5d x;
  Shaft sh;
  Matrix3d R_tip;
  Vector3d p_tip;
  Matrix6x5d J;
};
void evaluate(const Model& m, const Vector5d& x, const Shaft& sh, Eval& ev);
inline void evaluate(const Model& m, const Vector5d& x, Eval& ev) {
  evaluate(m, x, shaft_at(m, x[1], x[2]), ev);
}

// Box bounds of eye coordinates 1..4 (entry 0 unused: dist has its interval).
struct Box {
  Vector5d lo, hi;
};
Box box_of(const Model& m);

inline Vector5d unscaled(Vector5d dx, double L) {
  dx[0] *= L;
  return dx;
}

// Clamps x into the feasible set (sh_valid: sh already is the shaft at x's in-box angles). If
// the stages cannot follow the angles at any dist, the angles move toward the middle of their
// box until they can; false if they never do.
bool project(const Model& m, const Box& box, Vector5d& x, Shaft& sh, bool sh_valid);

// The projected trial point x + dx (dx scaled), halving dx while the angles admit no dist.
bool trial_point(const Model& m, const Box& box, const Vector5d& x, Vector5d dx, double L,
                 Vector5d& x_new, Shaft& sh);

// Initial guess (see ik.cpp) and the eye coordinates of a robot configuration.
Vector5d guess(const Model& m, const Box& box, const Vector3d& p_base, const Vector3d& d_base,
               double snake_scale, Shaft& sh);
Vector5d eye_of_seed(const Model& m, const Vector7d& q);

// The limits that bound dist, linearised at a point: c = 0 dist itself (0 .. shaft_length),
// c = 1..3 the stages. value[c] + row(c) * dx (dx unscaled) must stay within [lo[c], hi[c]].
struct DistLimits {
  Eigen::Matrix<double, 4, 5> row;
  Eigen::Vector4d value, lo, hi;
};
DistLimits dist_limits(const Model& m, const Eval& ev);

// Constraints held during a step: angles j fixed on target[j]; dist limits c held, their value
// changing by change[c] over the step (to land on the limit).
struct ActiveSet {
  bool fixed[5] = {false, false, false, false, false};
  Vector5d target = Vector5d::Zero();
  bool held[4] = {false, false, false, false};
  Eigen::Vector4d change = Eigen::Vector4d::Zero();
  bool any() const {
    for (int j = 1; j < 5; ++j)
      if (fixed[j]) return true;
    return held[0] || held[1] || held[2] || held[3];
  }
};

// The held constraints as rows C dx = rhs (dx scaled), from the limits linearised at ev.
struct ActiveRows {
  int m = 0;
  Eigen::Matrix<double, Eigen::Dynamic, 5, 0, 8, 5> C;
  Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 8, 1> rhs;
};
ActiveRows active_rows(const Eval& ev, const DistLimits& lim, const ActiveSet& act, double L);

// The step's parametrisation dx = T d + offset (scaled) that keeps the active set: T an
// orthonormal basis of the null space of the rows, offset their minimum-norm solution.
struct Reduction {
  int n = 0;
  MatrixRxN<5> T;
  Vector5d offset = Vector5d::Zero();
};
Reduction reduce(const Eval& ev, const DistLimits& lim, const ActiveSet& act, double L);

// The outcome of one solver run from one start.
struct RunOutcome {
  Eval ev;
  double cost = std::numeric_limits<double>::infinity();
  double position_error = 0, direction_error = 0;
  IKStatus status = IKStatus::MaxIterations;
  int evaluations = 0;
};

// Residual r of R components and M = -dr/dx (x scaled), so r(x + dx) ~ r - M dx.
template <int R>
struct Residual {
  Eigen::Matrix<double, R, 1> r;
  Eigen::Matrix<double, R, 5> M;
  double cost = 0, position_error = 0, direction_error = 0;
};

// Gradient projection's active set: the constraints on which the point sits and that the
// descent direction g (scaled) pushes outward.
ActiveSet descent_active_set(const Model& m, const Box& box, const Eval& ev, const Vector5d& g,
                             double L);

// Projected Levenberg-Marquardt on residual(ev, res) until done(res), a stall or the budget.
// lambda_min > 0 keeps the normal matrix regular with fewer residuals than unknowns.
template <int R, class ResidualFn, class DoneFn>
void run_lm(const Model& m, const Box& box, const Vector5d& x_start, const Shaft& sh_start,
            double L, int max_evaluations, double lambda_min, ResidualFn&& residual, DoneFn&& done,
            RunOutcome& out) {
  Eval ev, ev_try;
  Residual<R> res, res_try;
  evaluate(m, x_start, sh_start, ev);
  residual(ev, res);
  int evals = 1;
  double lambda = lambda_min;
  IKStatus status = IKStatus::MaxIterations;
  while (true) {
    if (done(res)) { status = IKStatus::Converged; break; }
    if (evals >= max_evaluations) break;
    const Vector5d g = res.M.transpose() * res.r;  // steepest descent direction of the cost
    const ActiveSet act = descent_active_set(m, box, ev, g, L);
    const bool active = act.any();
    Matrix5d N5;
    MatrixN N;
    VectorN b;
    Reduction red;
    if (!active) {
      N5.noalias() = res.M.transpose() * res.M;
    } else {
      red = reduce(ev, dist_limits(m, ev), act, L);
      if (red.n == 0) { status = IKStatus::Unreachable; break; }
      const Eigen::Matrix<double, R, Eigen::Dynamic, 0, R, 5> MT = res.M * red.T;
      N.noalias() = MT.transpose() * MT;
      b.noalias() = MT.transpose() * (res.r - res.M * red.offset);
    }
    const double scale = (active ? N.trace() / red.n : N5.trace() / 5) + 1e-300;
    // Damp until the projected step lowers the cost.
    bool accepted = false, stalled = false;
    while (evals < max_evaluations) {
      Vector5d dx;
      if (!active) {
        Eigen::LLT<Matrix5d> llt(N5 + lambda * scale * Matrix5d::Identity());
        if (llt.info() != Eigen::Success) { lambda = std::max(1e-6, lambda * 10); continue; }
        dx = llt.solve(g);
      } else {
        Eigen::LLT<MatrixN> llt(N + lambda * scale * MatrixN::Identity(red.n, red.n));
        if (llt.info() != Eigen::Success) { lambda = std::max(1e-6, lambda * 10); continue; }
        dx.noalias() = red.T * llt.solve(b);
        dx += red.offset;
      }
      Vector5d x_new;
      Shaft sh_new;
      if (trial_point(m, box, ev.x, dx, L, x_new, sh_new)) {
        evaluate(m, x_new, sh_new, ev_try);
        residual(ev_try, res_try);
        ++evals;
        if (res_try.cost < res.cost) {
          const double decrease = res.cost - res_try.cost;
          std::swap(ev, ev_try);
          std::swap(res, res_try);
          lambda = lambda < 1e-7 ? lambda_min : std::max(lambda_min, lambda / 8);
          accepted = true;
          // A stall: the cost no longer moves although the target is not met.
          if (decrease <= 1e-10 * res.cost && !done(res)) stalled = true;
          break;
        }
      }
      lambda = std::max(1e-4, lambda * 8);
      if (lambda > 1e10) { stalled = true; break; }
    }
    if (stalled) {
      status = done(res) ? IKStatus::Converged : IKStatus::Unreachable;
      break;
    }
    if (!accepted) break;  // out of evaluations
  }
  out.ev = ev;
  out.cost = res.cost;
  out.position_error = res.position_error;
  out.direction_error = res.direction_error;
  out.status = status;
  out.evaluations = evals;
}

// Runs a solver from the starts in turn until one converges; keeps the best run otherwise.
// start(k, x, sh) makes start k and says whether sh already is the shaft at x's angles;
// run(x, sh, outcome) solves from a feasible x; score(x, outcome) fills the errors of an
// infeasible start (a model whose limits admit no configuration near the target).
IKResult finish(const RunOutcome& best, const Model& m, const Vector3d& position_in_eye,
                int evaluations);

template <class Start, class Run, class Score>
IKResult solve_from_starts(const Model& m, const Box& box, const Vector3d& position_in_eye,
                           int n_starts, Start&& start, Run&& run, Score&& score) {
  RunOutcome best, outcome;
  int evaluations = 0;
  bool have = false;
  for (int k = 0; k < n_starts; ++k) {
    Vector5d x;
    Shaft sh;
    const bool sh_valid = start(k, x, sh);
    if (!project(m, box, x, sh, sh_valid)) continue;
    run(x, sh, outcome);
    evaluations += outcome.evaluations;
    if (!have || outcome.status == IKStatus::Converged || outcome.cost < best.cost) {
      best = outcome;
      have = true;
    }
    if (outcome.status == IKStatus::Converged) break;
  }
  if (!have) {
    Vector5d x;
    Shaft sh;
    start(0, x, sh);
    score(x, best);
    best.status = IKStatus::Unreachable;
  }
  return finish(best, m, position_in_eye, evaluations);
}

}  // namespace ik_detail
}  // namespace sheris
