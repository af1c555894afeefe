// Shared pieces of the IK solvers: the shaft and snake in eye coordinates, the feasible set,
// its projection, the active sets, and the initial guess.
#include <Eigen/SVD>
#include <cmath>

#include "chain.hpp"
#include "ik_internal.hpp"

namespace sheris {
namespace ik_detail {

namespace {
constexpr int kGuessIterations = 1;  // fixed-point steps of the initial guess (measured best)
// Robot joint index of eye coordinates 1..4 (roll_rod, pitch_rod, pitch_snake, yaw_snake).
constexpr int kJointOf[5] = {-1, 3, 4, 6, 5};

// The snake in its base frame S: tip pose and the tip Jacobian columns of yaw (0), pitch (1).
struct Snake {
  Matrix3d R;
  Vector3d p;
  Eigen::Matrix<double, 3, 2> Jv, Jw;
};

Snake snake_at(const Model& m, double yaw, double pitch) {
  Snake sn;
  sn.R.setIdentity();
  sn.p.setZero();
  Vector3d W[2] = {Vector3d::Zero(), Vector3d::Zero()};
  Vector3d M[2] = {Vector3d::Zero(), Vector3d::Zero()};
  detail::walk_snake(m, yaw, pitch, sn.R, sn.p, [&](int kind, const Matrix3d& Rj, const Vector3d& pj) {
    const Vector3d w = Rj.col(kind == 0 ? 1 : 0);
    W[kind] += w;
    M[kind] += w.cross(pj);
  });
  // Column of a snake DoF: ratio * sum_j [w_j x (p - o_j); w_j], as in kinematics.cpp.
  const double r = m.virtual_ratio();
  for (int k = 0; k < 2; ++k) {
    sn.Jv.col(k) = r * (W[k].cross(sn.p) - M[k]);
    sn.Jw.col(k) = r * W[k];
  }
  return sn;
}

// Tip position in the snake base frame (forward kinematics of the snake alone).
Vector3d snake_tip(const Model& m, double yaw, double pitch) {
  Matrix3d R = Matrix3d::Identity();
  Vector3d p = Vector3d::Zero();
  detail::walk_snake(m, yaw, pitch, R, p, detail::NoVisit{});
  return p;
}

// The shaft pointing along u: the nominal closed form for roll and tilt, then Gauss-Newton on
// the actual chain (non-zero joint origins), clamped to the limits.
Shaft shaft_toward(const Model& m, const Box& box, const Vector3d& u) {
  double tilt = std::asin(std::clamp(u.y(), -1.0, 1.0));
  double roll = std::atan2(-u.x(), -u.z());
  Shaft sh = shaft_at(m, roll, tilt);
  for (int it = 0; it < 4; ++it) {
    const Vector3d uc = sh.R.col(2);
    const Vector3d e = u - uc;
    if (e.squaredNorm() < 1e-24) break;
    Eigen::Matrix<double, 3, 2> Ju;
    Ju << sh.a_roll.cross(uc), sh.a_tilt.cross(uc);
    const Eigen::Matrix2d N = Ju.transpose() * Ju + 1e-12 * Eigen::Matrix2d::Identity();
    const Eigen::Vector2d step = N.ldlt().solve(Ju.transpose() * e);
    roll += step[0];
    tilt += step[1];
    sh = shaft_at(m, roll, tilt);
  }
  const double roll_c = std::clamp(roll, box.lo[1], box.hi[1]);
  const double tilt_c = std::clamp(tilt, box.lo[2], box.hi[2]);
  if (roll_c != roll || tilt_c != tilt) sh = shaft_at(m, roll_c, tilt_c);
  return sh;
}

// d q_stage_i / d x (unscaled): the stages follow the shaft angles through the RCM.
Row5d stage_row(const Model& m, const Eval& ev, int i) {
  const Shaft& sh = ev.sh;
  const Vector3d u = sh.R.col(2);
  const double dist = ev.x[0];
  Row5d row = Row5d::Zero();
  row[0] = sh.stage_b[i];
  row[1] = m.stage_axes_inv.row(i) * (dist * sh.a_roll.cross(u) - sh.a_roll.cross(sh.p0 - sh.o_roll));
  row[2] = m.stage_axes_inv.row(i) * (dist * sh.a_tilt.cross(u) - sh.a_tilt.cross(sh.p0 - sh.o_tilt));
  return row;
}
}  // namespace

Shaft shaft_at(const Model& m, double roll, double tilt) {
  // kinematics.cpp's chain with the stages at zero, from its constant start roll_base.
  Shaft sh;
  sh.roll = roll;
  sh.tilt = tilt;
  const Eigen::Isometry3d& B = m.roll_base;
  sh.o_roll = B.translation();
  sh.a_roll = B.linear() * m.axis[3];
  Matrix3d R = B.linear() * Eigen::AngleAxisd(roll, m.axis[3]).toRotationMatrix();
  const Eigen::Isometry3d& O = m.origin[4];
  sh.o_tilt = sh.o_roll + R * O.translation();
  R = R * O.linear();
  sh.a_tilt = R * m.axis[4];
  R = R * Eigen::AngleAxisd(tilt, m.axis[4]).toRotationMatrix();
  sh.R.noalias() = R * m.mount.linear();
  sh.p0 = sh.o_tilt + R * m.mount.translation() + m.shaft_length * sh.R.col(2);
  sh.stage_a = m.stage_axes_inv * (m.trocar - sh.p0);
  sh.stage_b = m.stage_axes_inv * sh.R.col(2);
  return sh;
}

bool dist_bounds(const Model& m, const Shaft& sh, DistBounds& b) {
  b.lo = 0.0;
  b.hi = m.shaft_length;
  b.lo_src = b.hi_src = -1;
  for (int i = 0; i < 3; ++i) {
    const double lo = m.lower[i] + kStageMargin, hi = m.upper[i] - kStageMargin;
    const double a = sh.stage_a[i], s = sh.stage_b[i];
    if (std::abs(s) < 1e-12) {
      if (a < lo || a > hi) return false;
      continue;
    }
    double t_lo = (lo - a) / s, t_hi = (hi - a) / s;
    if (s < 0) std::swap(t_lo, t_hi);
    if (t_lo > b.lo) { b.lo = t_lo; b.lo_src = i; }
    if (t_hi < b.hi) { b.hi = t_hi; b.hi_src = i; }
  }
  return b.lo <= b.hi;
}

// The RCM holds by construction (the snake base is at trocar + dist u), so roll and tilt turn
// the whole tool about the trocar.
void evaluate(const Model& m, const Vector5d& x, const Shaft& sh, Eval& ev) {
  ev.x = x;
  ev.sh = sh;
  const Snake sn = snake_at(m, x[4], x[3]);
  const Vector3d u = sh.R.col(2);
  ev.R_tip.noalias() = sh.R * sn.R;
  ev.p_tip = m.trocar + x[0] * u + sh.R * sn.p;
  const Vector3d arm = ev.p_tip - m.trocar;
  ev.J.col(0) << u, Vector3d::Zero();
  ev.J.col(1) << sh.a_roll.cross(arm), sh.a_roll;
  ev.J.col(2) << sh.a_tilt.cross(arm), sh.a_tilt;
  ev.J.col(3) << sh.R * sn.Jv.col(1), sh.R * sn.Jw.col(1);
  ev.J.col(4) << sh.R * sn.Jv.col(0), sh.R * sn.Jw.col(0);
}

Box box_of(const Model& m) {
  Box b;
  b.lo[0] = b.hi[0] = 0;
  for (int j = 1; j < 5; ++j) {
    b.lo[j] = m.lower[kJointOf[j]];
    b.hi[j] = m.upper[kJointOf[j]];
  }
  return b;
}

bool project(const Model& m, const Box& box, Vector5d& x, Shaft& sh, bool sh_valid) {
  DistBounds db;
  if (sh_valid && dist_bounds(m, sh, db)) {
    x[0] = std::clamp(x[0], db.lo, db.hi);
    return true;
  }
  for (int j = 1; j < 5; ++j) x[j] = std::clamp(x[j], box.lo[j], box.hi[j]);
  const double roll0 = x[1], tilt0 = x[2];
  const double roll_mid = 0.5 * (box.lo[1] + box.hi[1]), tilt_mid = 0.5 * (box.lo[2] + box.hi[2]);
  for (int k = 0; k <= 16; ++k) {
    const double t = k / 16.0;
    x[1] = roll0 + t * (roll_mid - roll0);
    x[2] = tilt0 + t * (tilt_mid - tilt0);
    sh = shaft_at(m, x[1], x[2]);
    if (dist_bounds(m, sh, db)) {
      x[0] = std::clamp(x[0], db.lo, db.hi);
      return true;
    }
  }
  return false;
}

bool trial_point(const Model& m, const Box& box, const Vector5d& x, Vector5d dx, double L,
                 Vector5d& x_new, Shaft& sh) {
  DistBounds db;
  for (int halving = 0; halving < 12; ++halving, dx *= 0.5) {
    x_new = x + unscaled(dx, L);
    for (int j = 1; j < 5; ++j) x_new[j] = std::clamp(x_new[j], box.lo[j], box.hi[j]);
    sh = shaft_at(m, x_new[1], x_new[2]);
    if (dist_bounds(m, sh, db)) {
      x_new[0] = std::clamp(x_new[0], db.lo, db.hi);
      return true;
    }
  }
  return false;
}

// The shaft through the trocar toward the target, the snake bent by snake_scale times the
// angles that point it along d_base in that shaft's frame (d_S ~ (sin yaw cos pitch,
// -sin pitch, cos yaw cos pitch)), then the shaft re-aimed so that the bent snake's tip lands
// on p_base: a fixed-point iteration on the shaft direction, since the snake's offset depends
// on the shaft's orientation. sh is the shaft at the returned angles.
Vector5d guess(const Model& m, const Box& box, const Vector3d& p_base, const Vector3d& d_base,
               double snake_scale, Shaft& sh) {
  const Vector3d& s = m.trocar;
  Vector3d v = p_base - s;
  double dist = v.norm();
  sh = shaft_toward(m, box, dist > 1e-9 ? Vector3d(v / dist) : Vector3d((m.eye_centre - s).normalized()));
  Vector5d x = Vector5d::Zero();
  for (int it = 0; it < kGuessIterations; ++it) {
    const Vector3d d_S = sh.R.transpose() * d_base;
    x[3] = std::clamp(-snake_scale * std::asin(std::clamp(d_S.y(), -1.0, 1.0)), box.lo[3], box.hi[3]);
    x[4] = std::clamp(snake_scale * std::atan2(d_S.x(), d_S.z()), box.lo[4], box.hi[4]);
    v = p_base - s - sh.R * snake_tip(m, x[4], x[3]);
    dist = v.norm();
    if (dist < 1e-9) break;
    sh = shaft_toward(m, box, v / dist);
  }
  x[0] = dist;
  x[1] = sh.roll;
  x[2] = sh.tilt;
  return x;
}

Vector5d eye_of_seed(const Model& m, const Vector7d& q) {
  detail::SherChain c;
  detail::sher_chain(m, q, c);
  const Eigen::Isometry3d S = detail::snake_base_from_tilt(m, c.frame[kSherJoints - 1]);
  Vector5d x;
  x << S.linear().col(2).dot(S.translation() - m.trocar), q[3], q[4], q[6], q[5];
  return x;
}

DistLimits dist_limits(const Model& m, const Eval& ev) {
  DistLimits lim;
  lim.row.row(0) << 1, 0, 0, 0, 0;
  lim.value[0] = ev.x[0];
  lim.lo[0] = 0;
  lim.hi[0] = m.shaft_length;
  for (int i = 0; i < 3; ++i) {
    lim.row.row(i + 1) = stage_row(m, ev, i);
    lim.value[i + 1] = ev.sh.stage_a[i] + ev.x[0] * ev.sh.stage_b[i];
    lim.lo[i + 1] = m.lower[i] + kStageMargin;
    lim.hi[i + 1] = m.upper[i] - kStageMargin;
  }
  return lim;
}

ActiveRows active_rows(const Eval& ev, const DistLimits& lim, const ActiveSet& act, double L) {
  ActiveRows rows;
  rows.C.setZero(8, 5);
  rows.rhs.setZero(8);
  for (int j = 1; j < 5; ++j) {
    if (!act.fixed[j]) continue;
    rows.C(rows.m, j) = 1.0;
    rows.rhs[rows.m++] = act.target[j] - ev.x[j];
  }
  for (int c = 0; c < 4; ++c) {
    if (!act.held[c]) continue;
    rows.C.row(rows.m) = lim.row.row(c);
    rows.C(rows.m, 0) *= L;
    rows.rhs[rows.m++] = act.change[c];
  }
  rows.C.conservativeResize(rows.m, 5);
  rows.rhs.conservativeResize(rows.m);
  return rows;
}

Reduction reduce(const Eval& ev, const DistLimits& lim, const ActiveSet& act, double L) {
  Reduction red;
  const ActiveRows rows = active_rows(ev, lim, act, L);
  if (rows.m == 0) {
    red.n = 5;
    red.T = Matrix5d::Identity();
    return red;
  }
  Eigen::JacobiSVD<Eigen::Matrix<double, Eigen::Dynamic, 5, 0, 8, 5>> svd(
      rows.C, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const auto& sig = svd.singularValues();
  int rank = 0;
  for (int i = 0; i < sig.size(); ++i)
    if (sig[i] > 1e-9 * sig[0]) ++rank;
  const Matrix5d V = svd.matrixV();
  for (int i = 0; i < rank; ++i)
    red.offset += V.col(i) * (svd.matrixU().col(i).dot(rows.rhs) / sig[i]);
  red.n = 5 - rank;
  red.T = V.rightCols(red.n);
  return red;
}

ActiveSet descent_active_set(const Model& m, const Box& box, const Eval& ev, const Vector5d& g,
                             double L) {
  ActiveSet act;
  const Vector5d& x = ev.x;
  Vector5d move = unscaled(g, L);
  for (int j = 1; j < 5; ++j) {
    const bool at_lo = x[j] <= box.lo[j] + kBoundTol && g[j] <= 0;
    const bool at_hi = x[j] >= box.hi[j] - kBoundTol && g[j] >= 0;
    if (at_lo || at_hi) {
      act.fixed[j] = true;
      act.target[j] = at_lo ? box.lo[j] : box.hi[j];
      move[j] = 0;
    }
  }
  DistBounds db;
  dist_bounds(m, ev.sh, db);
  const double tol = kBoundTol * L;
  if (x[0] > db.lo + tol && x[0] < db.hi - tol) return act;  // dist inside: the fast path
  const DistLimits lim = dist_limits(m, ev);
  for (int c = 0; c < 4; ++c) {
    const double change = lim.row.row(c) * move;
    const bool at_lo = lim.value[c] <= lim.lo[c] + tol && change < 0;
    const bool at_hi = lim.value[c] >= lim.hi[c] - tol && change > 0;
    if (at_lo || at_hi) {
      act.held[c] = true;
      act.change[c] = (at_lo ? lim.lo[c] : lim.hi[c]) - lim.value[c];
    }
  }
  return act;
}

IKResult finish(const RunOutcome& best, const Model& m, const Vector3d& position_in_eye,
                int evaluations) {
  IKResult r;
  r.q_eye = best.ev.x;
  r.q.head<3>() = best.ev.sh.stage_a + best.ev.x[0] * best.ev.sh.stage_b;
  r.q[3] = best.ev.x[1];
  r.q[4] = best.ev.x[2];
  r.q[5] = best.ev.x[4];
  r.q[6] = best.ev.x[3];
  r.status = best.status;
  if (!(position_in_eye.norm() < m.eye_radius)) r.status = IKStatus::OutsideEye;
  r.iterations = evaluations;
  r.position_error = best.position_error;
  r.direction_error = best.direction_error;
  return r;
}

}  // namespace ik_detail
}  // namespace sheris
