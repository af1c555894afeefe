// Position-only inverse kinematics with a secondary objective (sheris/ik.hpp).
//
// Phase 1 puts the tip on the target: projected Levenberg-Marquardt on the 3 position
// residuals (ik_internal.hpp). Phase 2 lowers the objective f over the configurations that keep
// it there: null-space SQP. Each iteration takes the Newton step of f along the null space Z of
// the position Jacobian (restricted to the variables not held on a bound), with the reduced
// Hessian of the Lagrangian Z^T W Z from forward differences of its gradient, so that the
// curvature of the position constraint counts; then restores the position with the same free
// variables, and keeps the point if f went down. It stops at a KKT point: |Z^T grad f| small.
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

#include "ik_internal.hpp"

namespace sheris {
using namespace ik_detail;

namespace {

// Optimality: the reduced gradient of the objective (objective units per rad, or per
// length_scale of dist) below kTolStationary, or below kTolStationaryRounding when no step
// lowers the objective any more in floating point.
constexpr double kTolStationary = 1e-10;
constexpr double kTolStationaryRounding = 1e-6;
constexpr double kMaxTangentStep = 0.5;  // scaled: the longest objective step
constexpr double kActiveTol = 1e-7;  // scaled: a variable this close to a bound may be held on it

using PointResidual = Residual<3>;

void point_residual(const Eval& ev, const Vector3d& p_target, double L, PointResidual& out) {
  const Vector3d dp = p_target - ev.p_tip;
  out.position_error = dp.norm();
  out.direction_error = 0;
  out.r = dp / L;
  out.M = ev.J.topRows<3>() / L;
  out.M.col(0) *= L;
  out.cost = 0.5 * out.r.squaredNorm();
}

struct PositionState {
  double theta = 0;  // |p* - p| / L
  double f = 0;      // objective
  Vector3d r;        // (p* - p) / L
  Matrix3x5d A;      // d p / d x_scaled / L: r(x + dx) ~ r - A dx
  Vector5d g;        // objective gradient (scaled x)
  Matrix5d H;        // its Gauss-Newton Hessian
};

void position_state(const Eval& ev, const Vector3d& p_target, const PositionObjective& obj, double L,
                    PositionState& s) {
  s.r = (p_target - ev.p_tip) / L;
  s.theta = s.r.norm();
  s.A = ev.J.topRows<3>() / L;
  s.A.col(0) *= L;
  Vector5d w = obj.weights, dxr = ev.x - obj.reference;
  w[0] *= L * L;
  dxr[0] /= L;
  s.f = 0.5 * dxr.dot(w.cwiseProduct(dxr));
  s.g = w.cwiseProduct(dxr);
  s.H = w.asDiagonal();
  if (obj.direction_weight > 0) {
    const Vector3d d = ev.R_tip.col(2);
    const Vector3d e = d - obj.preferred_direction;
    Matrix3x5d Jd;  // d d / d x_scaled = w x d per column
    for (int k = 0; k < 5; ++k) Jd.col(k) = ev.J.block<3, 1>(3, k).cross(d);
    Jd.col(0) *= L;
    s.f += 0.5 * obj.direction_weight * e.squaredNorm();
    s.g.noalias() += obj.direction_weight * Jd.transpose() * e;
    s.H.noalias() += obj.direction_weight * Jd.transpose() * Jd;
  }
}

// The position Jacobian restricted to the free variables, split by its SVD into the row space
// (position corrections) and the null space Z (motions that keep the tip in place).
struct NullSpace {
  int n = 0, rank = 0;
  MatrixN V;                // right singular vectors: rank row-space columns, then Z
  VectorN dY;               // least-squares position correction (reduced coordinates)
  VectorN g;                // reduced objective gradient (Gauss-Newton, after the offset)
  Vector3d lambda;          // least-squares multiplier of the position constraint
  double stationarity = 0;  // |Z^T g|_inf, or the offset: the KKT residual of the objective
};

NullSpace null_space(const PositionState& s, const Reduction& red) {
  NullSpace ns;
  ns.n = red.n;
  const MatrixRxN<3> A = s.A * red.T;
  const Vector3d r = s.r - s.A * red.offset;
  ns.g = red.T.transpose() * (s.g + s.H * red.offset);
  Eigen::JacobiSVD<MatrixRxN<3>> svd(A, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const auto& sig = svd.singularValues();
  const double smax = sig.size() ? sig[0] : 0.0;
  for (int i = 0; i < sig.size(); ++i)
    if (sig[i] > 1e-9 * std::max(1.0, smax)) ++ns.rank;
  ns.V = svd.matrixV();
  ns.dY = VectorN::Zero(red.n);
  ns.lambda.setZero();
  for (int i = 0; i < ns.rank; ++i) {
    ns.dY += ns.V.col(i) * (svd.matrixU().col(i).dot(r) / sig[i]);
    ns.lambda -= svd.matrixU().col(i) * (ns.V.col(i).dot(ns.g) / sig[i]);
  }
  ns.stationarity = red.offset.cwiseAbs().maxCoeff();
  for (int j = ns.rank; j < ns.n; ++j)
    ns.stationarity = std::max(ns.stationarity, std::abs(ns.V.col(j).dot(ns.g)));
  return ns;
}

MatrixN reduced_gn_hessian(const PositionState& s, const Reduction& red) {
  return red.T.transpose() * s.H * red.T + 1e-10 * MatrixN::Identity(red.n, red.n);
}

// The Gauss-Newton step of the objective in the null space, plus the position correction.
Vector5d gauss_newton_step(const PositionState& s, const Reduction& red, const NullSpace& ns) {
  VectorN d = ns.dY;
  const int k = ns.n - ns.rank;
  if (k > 0) {
    const MatrixN H = reduced_gn_hessian(s, red);
    const MatrixN Z = ns.V.rightCols(k);
    const VectorN z = -(Z.transpose() * H * Z).llt().solve(Z.transpose() * (ns.g + H * ns.dY));
    d += Z * z;
  }
  return red.T * d + red.offset;
}

// Active bounds of the step, rebuilt every iteration (an epsilon-active set): a variable near a
// bound that the Gauss-Newton step carries across it is put on the bound and held there, and the
// step is solved again for the others. "Near": within kActiveTol, or within a tenth of the
// step that crosses it (at most 0.01 scaled units; reach = false: kActiveTol only), so a bound
// is reached in one step instead of geometrically. The limits on dist (its own and the
// stages') are linearised.
Reduction position_reduction(const Model& m, const Box& box, const Eval& ev, const PositionState& s,
                             double L, bool reach, NullSpace& ns, ActiveSet& act) {
  act = ActiveSet();
  const DistLimits lim = dist_limits(m, ev);
  auto near = [reach](double step) {
    return reach ? std::max(kActiveTol, std::min(0.1 * std::abs(step), 1e-2)) : kActiveTol;
  };
  Reduction red;
  for (int pass = 0; pass < 6; ++pass) {
    red = reduce(ev, lim, act, L);
    ns = null_space(s, red);
    if (red.n == 0) return red;
    const Vector5d dx = gauss_newton_step(s, red, ns);
    bool changed = false;
    for (int j = 1; j < 5; ++j) {
      if (act.fixed[j]) continue;
      const bool low = ev.x[j] + dx[j] < box.lo[j] && ev.x[j] - box.lo[j] <= near(dx[j]);
      const bool high = ev.x[j] + dx[j] > box.hi[j] && box.hi[j] - ev.x[j] <= near(dx[j]);
      if (low || high) {
        act.fixed[j] = true;
        act.target[j] = low ? box.lo[j] : box.hi[j];
        changed = true;
      }
    }
    const Vector5d move = unscaled(dx, L);
    for (int c = 0; c < 4; ++c) {
      if (act.held[c]) continue;
      const double change = lim.row.row(c) * move, next = lim.value[c] + change;
      const double slack_lo = lim.value[c] - lim.lo[c], slack_hi = lim.hi[c] - lim.value[c];
      const bool low = next < lim.lo[c] && slack_lo <= L * near(change / L);
      const bool high = next > lim.hi[c] && slack_hi <= L * near(change / L);
      if (low || high) {
        act.held[c] = true;
        act.change[c] = low ? -slack_lo : slack_hi;
        changed = true;
      }
    }
    if (!changed) break;
  }
  return red;
}

// The largest fraction of the step dx (scaled) within the box and the linearised dist limits.
double max_step(const Model& m, const Box& box, const Eval& ev, const Vector5d& dx, double L) {
  double alpha = 1.0;
  for (int j = 1; j < 5; ++j) {
    if (ev.x[j] + dx[j] > box.hi[j]) alpha = std::min(alpha, (box.hi[j] - ev.x[j]) / dx[j]);
    if (ev.x[j] + dx[j] < box.lo[j]) alpha = std::min(alpha, (box.lo[j] - ev.x[j]) / dx[j]);
  }
  const DistLimits lim = dist_limits(m, ev);
  const Vector5d move = unscaled(dx, L);
  for (int c = 0; c < 4; ++c) {
    const double change = lim.row.row(c) * move;
    if (lim.value[c] + change > lim.hi[c]) alpha = std::min(alpha, (lim.hi[c] - lim.value[c]) / change);
    if (lim.value[c] + change < lim.lo[c]) alpha = std::min(alpha, (lim.lo[c] - lim.value[c]) / change);
  }
  return std::max(alpha, 0.0);
}

// Brings the tip back onto the target after a tangent step, moving only variables that the step
// left free and off their bounds (so active bounds stay active): Gauss-Newton with minimum-norm
// steps. On success ev and s hold the restored point.
bool restore(const Model& m, const Box& box, const ActiveSet& step_set, const Vector3d& p_target,
             const PositionObjective& obj, double L, double zone, Eval& ev, PositionState& s,
             int& evals, int max_evals) {
  for (int it = 0; it < 8; ++it) {
    if (s.theta * L <= zone) return true;
    if (evals >= max_evals) return false;
    ActiveSet act = step_set;
    for (int j = 1; j < 5; ++j) {
      if (act.fixed[j]) { act.target[j] = ev.x[j]; continue; }
      if (ev.x[j] <= box.lo[j] + kActiveTol || ev.x[j] >= box.hi[j] - kActiveTol) {
        act.fixed[j] = true;
        act.target[j] = ev.x[j];
      }
    }
    const DistLimits lim = dist_limits(m, ev);
    for (int c = 0; c < 4; ++c) {
      act.change[c] = 0;
      act.held[c] |= lim.value[c] <= lim.lo[c] + kActiveTol * L || lim.value[c] >= lim.hi[c] - kActiveTol * L;
    }
    const Reduction red = reduce(ev, lim, act, L);
    if (red.n < 3) return false;
    const MatrixRxN<3> A = s.A * red.T;
    const Eigen::Matrix3d AAt = A * A.transpose();
    Eigen::LDLT<Eigen::Matrix3d> ldlt(AAt);
    if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 1e-14 * AAt.trace())) return false;
    const VectorN d = A.transpose() * ldlt.solve(Vector3d(s.r - s.A * red.offset));
    // Damped: halve the step until the position error drops (the Jacobian may be poor here).
    bool better = false;
    Eval ev_try;
    PositionState s_try;
    for (double alpha = 1.0; alpha > 1e-3 && evals < max_evals && !better; alpha *= 0.5) {
      Vector5d x_new;
      Shaft sh_new;
      if (!trial_point(m, box, ev.x, alpha * (red.T * d + red.offset), L, x_new, sh_new)) continue;
      evaluate(m, x_new, sh_new, ev_try);
      position_state(ev_try, p_target, obj, L, s_try);
      ++evals;
      better = s_try.theta < s.theta;
    }
    if (!better) return false;
    std::swap(ev, ev_try);
    std::swap(s, s_try);
  }
  return s.theta * L <= zone;
}

// Newton step of the objective along the null space, with the reduced Hessian of the
// Lagrangian Z^T W Z from forward differences of grad f + A^T lambda + C^T mu along Z (k extra
// evaluations): lambda and mu the least-squares multipliers of the position and of the held
// constraints C, so that the curvature of both counts (a held stage limit is curved in the
// shaft angles).
Vector5d newton_step(const Model& m, const Eval& ev, const PositionState& s, const Reduction& red,
                     const NullSpace& ns, const ActiveSet& act, const Vector3d& p_target,
                     const PositionObjective& obj, double L, int& evals) {
  const int k = ns.n - ns.rank;
  if (k == 0) return red.T * ns.dY + red.offset;
  constexpr double h = 1e-6;  // scaled units
  const MatrixN Z = ns.V.rightCols(k);
  const ActiveRows rows = active_rows(ev, dist_limits(m, ev), act, L);
  Eigen::Matrix<double, 5, Eigen::Dynamic, 0, 5, 11> Kt(5, 3 + rows.m);
  Kt << s.A.transpose(), rows.C.transpose();
  Eigen::JacobiSVD<decltype(Kt)> svd(Kt, Eigen::ComputeThinU | Eigen::ComputeThinV);
  svd.setThreshold(1e-9);
  const Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 11, 1> nu = svd.solve(Vector5d(-s.g));
  const Vector3d lambda = nu.head<3>();
  auto gradient = [&](const Eval& e, const PositionState& st) {
    Vector5d G = st.g + st.A.transpose() * lambda;
    if (rows.m) G += active_rows(e, dist_limits(m, e), act, L).C.transpose() * nu.tail(rows.m);
    return G;
  };
  const Vector5d G0 = gradient(ev, s);
  MatrixN WZ(red.n, k);
  Eval ev_h;
  PositionState s_h;
  for (int j = 0; j < k; ++j) {
    evaluate(m, ev.x + unscaled(h * (red.T * Z.col(j)), L), ev_h);
    position_state(ev_h, p_target, obj, L, s_h);
    ++evals;
    WZ.col(j) = red.T.transpose() * ((gradient(ev_h, s_h) - G0) / h);
  }
  MatrixN ZWZ = Z.transpose() * WZ;
  ZWZ = 0.5 * (ZWZ + ZWZ.transpose()).eval();
  Eigen::SelfAdjointEigenSolver<MatrixN> eig(ZWZ);
  const VectorN zg = Z.transpose() * ns.g;
  VectorN z;
  if (eig.info() == Eigen::Success) {
    // Modified Newton: curvatures by magnitude, floored, so that a saddle is left downhill
    // with a long step (the line search and max_step trim it); the step is capped.
    const VectorN& ev_w = eig.eigenvalues();
    const double floor = 1e-3 * (1.0 + ev_w.cwiseAbs().maxCoeff());
    const VectorN curv = ev_w.cwiseAbs().cwiseMax(floor);
    z = -eig.eigenvectors() * (eig.eigenvectors().transpose() * zg).cwiseQuotient(curv);
    const double norm = z.norm();
    if (norm > kMaxTangentStep) z *= kMaxTangentStep / norm;
  } else {
    z = -(Z.transpose() * reduced_gn_hessian(s, red) * Z).llt().solve(zg);
  }
  return red.T * (ns.dY + Z * z) + red.offset;
}

void run_position(const Model& m, const Box& box, const Vector3d& p_target, const Vector5d& x_start,
                  const Shaft& sh_start, const PositionObjective& obj, const IKOptions& o,
                  RunOutcome& out) {
  const double L = o.length_scale;
  // Phase 2 keeps the position this close (m): far inside the tolerance, so that the slack
  // does not blur the objective's decrease (Newton gets there in a step or two).
  const double zone = 1e-5 * o.tol_position;
  run_lm<3>(m, box, x_start, sh_start, L, o.max_iterations, 1e-9,
            [&](const Eval& ev, PointResidual& res) { point_residual(ev, p_target, L, res); },
            [&](const PointResidual& res) { return res.position_error <= zone; }, out);
  if (out.status != IKStatus::Converged) return;
  int evals = out.evaluations;
  Eval ev = out.ev, ev_try;
  PositionState s, s_try;
  position_state(ev, p_target, obj, L, s);
  IKStatus status = IKStatus::MaxIterations;
  bool reach = true;  // reach for bounds near the step; off for one retry when that fails
  while (true) {
    NullSpace ns;
    ActiveSet act;
    const Reduction red = position_reduction(m, box, ev, s, L, reach, ns, act);
    if (ns.stationarity <= kTolStationary) { status = IKStatus::Converged; break; }
    if (evals >= o.max_iterations) break;
    const Vector5d dx = newton_step(m, ev, s, red, ns, act, p_target, obj, L, evals);
    bool accepted = false;
    double alpha = max_step(m, box, ev, dx, L);
    if (!(alpha > 1e-6)) alpha = 1.0;  // a bound just ahead: let the projection take it
    for (int attempt = 0; attempt < 20 && evals < o.max_iterations; ++attempt, alpha *= 0.5) {
      Vector5d x_new;
      Shaft sh_new;
      if (!trial_point(m, box, ev.x, alpha * dx, L, x_new, sh_new)) continue;
      evaluate(m, x_new, sh_new, ev_try);
      position_state(ev_try, p_target, obj, L, s_try);
      ++evals;
      if (!restore(m, box, act, p_target, obj, L, zone, ev_try, s_try, evals, o.max_iterations)) continue;
      // Compare Lagrangians f + lambda^T c: to first order blind to the position slack left by
      // the restoration, which would otherwise blur the last decreases.
      if (s_try.f - ns.lambda.dot(s_try.r) < s.f - ns.lambda.dot(s.r)) {
        std::swap(ev, ev_try);
        std::swap(s, s_try);
        accepted = true;
        break;
      }
    }
    if (accepted) {
      reach = true;
      continue;
    }
    // A bound reached for may not bind after all: retry once holding only those already on.
    if (reach && red.offset.cwiseAbs().maxCoeff() > 0) {
      reach = false;
      continue;
    }
    if (ns.stationarity <= kTolStationaryRounding) status = IKStatus::Converged;
    break;
  }
  out.ev = ev;
  out.cost = s.theta;
  out.position_error = s.theta * L;
  out.direction_error = 0;
  out.status = status;
  out.evaluations = evals;
}

}  // namespace

IKResult solve_ik_position(const Model& m, const Vector3d& position_in_eye, const Vector7d* seed,
                           const PositionObjective& obj, const IKOptions& o) {
  const Box box = box_of(m);
  const Vector3d p = position_in_eye + m.eye_centre;
  // Starts: the seed, the straight tool toward the target (the default objective's optimum
  // whenever a straight tool reaches it), then the snake bent about 40 degrees four ways
  // around that line (targets a straight tool cannot reach), then bent toward the eye centre.
  const Vector3d inward = (m.eye_centre - m.trocar).normalized();
  const Vector3d toward = (p - m.trocar).norm() > 1e-9 ? Vector3d((p - m.trocar).normalized()) : inward;
  Vector3d side = toward.cross(Vector3d::UnitZ());
  if (side.norm() < 1e-6) side = toward.cross(Vector3d::UnitX());
  side.normalize();
  const Vector3d side2 = toward.cross(side);
  const Vector3d bends[5] = {toward + 0.8 * side, toward - 0.8 * side, toward + 0.8 * side2,
                             toward - 0.8 * side2, inward};
  const int n = std::min((seed ? 1 : 0) + 6, 1 + std::max(o.restarts, 0));
  auto start = [&](int k, Vector5d& x, Shaft& sh) {
    if (seed && k == 0) {
      x = eye_of_seed(m, *seed);
      return false;
    }
    if (seed) --k;
    x = k == 0 ? guess(m, box, p, toward, 0.0, sh) : guess(m, box, p, bends[k - 1].normalized(), 1.0, sh);
    return true;
  };
  auto run = [&](const Vector5d& x, const Shaft& sh, RunOutcome& out) {
    run_position(m, box, p, x, sh, obj, o, out);
  };
  auto score = [&](const Vector5d& x, RunOutcome& out) {
    evaluate(m, x, out.ev);
    out.position_error = (p - out.ev.p_tip).norm();
    out.direction_error = 0;
  };
  return solve_from_starts(m, box, position_in_eye, n, start, run, score);
}

}  // namespace sheris
