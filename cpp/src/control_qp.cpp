// The controller's QP, assembled per cycle (docs/control.md, "The QP"), and the command check.
//
// Objective rows M x ~ t (x = qd / speed), in units of the reference speed: tip velocity (3),
// direction rate across the tip axis (2, pose task with a target direction), RCM error rate (3);
// H = M'M + damping I (+ snake posture, position task), g = -M't. The slacks enter with a
// linear penalty (exact) and a unit quadratic (strict convexity).
#include <cmath>
#include <stdexcept>
#include <string>

#include "sheris/kinematics.hpp"
#include "chain.hpp"
#include "control_internal.hpp"

namespace sheris {

using control_detail::Vector3d;

namespace {
void check(bool ok, const char* name, const char* expected) {
  if (!ok)
    throw std::invalid_argument(std::string("control parameter ") + name + ": expected " + expected);
}

Vector3d saturate(const Vector3d& v, double limit) {
  const double n = v.norm();
  return n <= limit ? v : Vector3d(v * (limit / n));
}
}  // namespace

ControlModel::ControlModel(const Model& kinematics, const ControlParams& params)
    : kin(kinematics), p(params) {
  const ControlParams& c = p;
  struct Named { const char* name; double value; };
  const Named positive[] = {
      {"eye_radius", c.eye_radius}, {"pipe_radius", c.pipe_radius},
      {"shaft_radius", c.shaft_radius}, {"snake_radius", c.snake_radius},
      {"timestep", c.timestep}, {"position_gain", c.position_gain},
      {"direction_gain", c.direction_gain}, {"max_tip_speed", c.max_tip_speed},
      {"max_tip_angular_speed", c.max_tip_angular_speed},
      {"direction_length", c.direction_length}, {"damping", c.damping},
      {"rcm_weight", c.rcm_weight}, {"rcm_gain", c.rcm_gain}, {"rcm_tolerance", c.rcm_tolerance},
      {"rcm_eta", c.rcm_eta}, {"retina_eta", c.retina_eta}, {"lens_eta", c.lens_eta},
      {"light_pipe_eta", c.light_pipe_eta}, {"joint_eta", c.joint_eta},
      {"speed_fraction", c.speed_fraction}, {"slack_weight", c.slack_weight},
      {"reference_speed", c.reference_speed}, {"relaxed_slack", c.relaxed_slack}};
  for (const Named& v : positive) check(v.value > 0 && std::isfinite(v.value), v.name, "> 0");
  const Named nonnegative[] = {
      {"retina_margin", c.retina_margin}, {"posture_weight", c.posture_weight},
      {"posture_gain", c.posture_gain}, {"lens_clearance", c.lens_clearance},
      {"light_pipe_clearance", c.light_pipe_clearance}, {"joint_margin", c.joint_margin},
      {"keepout_tightening", c.keepout_tightening}};
  for (const Named& v : nonnegative) check(v.value >= 0 && std::isfinite(v.value), v.name, ">= 0");
  check(c.speed_fraction <= 1.0, "speed_fraction", "<= 1");
  check(c.joint_margin < 0.25, "joint_margin", "< 0.25");
  check(c.eye_centre.allFinite() && c.lens_centre.allFinite() && c.pipe_trocar.allFinite() &&
            c.pipe_tip.allFinite(), "eye_centre, lens_centre, pipe_trocar, pipe_tip", "finite");
  check(c.lens_semi_axes.allFinite() && (c.lens_semi_axes.array() > 0).all(), "lens_semi_axes",
        "finite and > 0");
  check((c.pipe_tip - c.pipe_trocar).squaredNorm() > 0, "pipe_tip", "away from pipe_trocar");
  // A gain k with k * dt >= 1 lets one cycle overshoot the boundary it guards.
  const Named gains[] = {{"rcm_eta", c.rcm_eta}, {"retina_eta", c.retina_eta},
                         {"lens_eta", c.lens_eta}, {"light_pipe_eta", c.light_pipe_eta},
                         {"joint_eta", c.joint_eta}, {"rcm_gain", c.rcm_gain},
                         {"position_gain", c.position_gain}, {"direction_gain", c.direction_gain}};
  for (const Named& v : gains) check(v.value * c.timestep < 1.0, v.name, "times timestep < 1");
  check((kin.velocity.array() > 0).all() && (kin.upper.array() > kin.lower.array()).all(),
        "joint limits", "velocity > 0, upper > lower");

  snake_points = kin.virtual_joints() + 2;
  speed = c.speed_fraction * kin.velocity;
  inv_speed = speed.cwiseInverse();
  const Vector7d span = kin.upper - kin.lower;
  lower_soft = kin.lower + c.joint_margin * span;
  upper_soft = kin.upper - c.joint_margin * span;
  column_scale = speed / c.reference_speed;
  rcm_delta = c.rcm_tolerance * std::cos(control_detail::kPi / 8.0);
  const double group_eta[kGroups] = {c.rcm_eta, c.retina_eta, c.lens_eta, c.light_pipe_eta};
  for (int gi = 0, r = 0; gi < kGroups; ++gi)
    for (int k = 0; k < kGroupRows[gi]; ++k) eta[r++] = group_eta[gi];
  const double pipe = c.pipe_radius + c.light_pipe_clearance + c.keepout_tightening;
  const double lens = c.lens_clearance + c.keepout_tightening;
  const double lens_body = c.snake_radius + lens, pipe_body = c.snake_radius + pipe;
  safe = {c.retina_margin, c.retina_margin, c.shaft_radius + lens,
          lens_body, lens_body, lens_body, c.shaft_radius + pipe, pipe_body, pipe_body, pipe_body};
  lens_a2_min = c.lens_semi_axes.minCoeff() * c.lens_semi_axes.minCoeff();
  lens_shift = c.lens_semi_axes.cwiseAbs2().array() - lens_a2_min;
  for (int i = 0; i < 3; ++i)  // exactly 0 for the smallest axes (the root's pole)
    if (c.lens_semi_axes[i] == c.lens_semi_axes.minCoeff()) lens_shift[i] = 0.0;
  pipe_d = c.pipe_tip - c.pipe_trocar;
  pipe_d_over_len2 = pipe_d / pipe_d.squaredNorm();
  rcm_root = std::sqrt(c.rcm_weight);
  rcm_target = -c.rcm_gain * rcm_root;
}

ControlWorkspace::ControlWorkspace(const ControlModel& m) : model(&m) {
  if (m.snake_points > control_detail::kMaxSnakePoints)
    throw std::invalid_argument("ControlWorkspace: the snake has more than " +
                                std::to_string(control_detail::kMaxSnakePoints - 2) +
                                " virtual joints");
  H.setZero();
  H.bottomRightCorner<kGroups, kGroups>().setIdentity();  // strictly convex in the slacks
  g.setZero();
  g.tail<kGroups>().setConstant(m.p.slack_weight);
  C.setZero();
  for (int gi = 0, r = 0; gi < kGroups; ++gi)
    for (int k = 0; k < kGroupRows[gi]; ++k) C(r++, kJoints + gi) = -1.0;
  bounds_upper.setZero();
  bounds_lower.setZero();  // slacks >= 0
  upper().tail<kGroups>().setConstant(1e6);
  bounds_lower.tail<kRows>().setConstant(-1e20);  // the rows have no lower bound
  A.setZero();
  b.setZero();
  points.snake.resize(m.snake_points);
  points.W.resize(m.snake_points);
  points.M.resize(m.snake_points);
  dist.resize(m.snake_points);
  lens_normal.resize(m.snake_points);
  pieces.resize(m.snake_points - 1);
}

void velocity_bounds(const ControlModel& m, const Vector7d& q, Vector7d& lo, Vector7d& hi) {
  const double k = m.p.joint_eta;
  lo = (-m.speed).cwiseMax(k * (m.lower_soft - q)).cwiseMin(m.speed);
  hi = m.speed.cwiseMin(k * (m.upper_soft - q)).cwiseMax(-m.speed);
}

QPStatus control_qp(const ControlModel& m, const Vector7d& q, const ControlTarget& target,
                    ControlWorkspace& ws) {
  if (!q.allFinite()) return QPStatus::QNotFinite;
  if (!target.position_in_eye.allFinite() || !target.velocity_in_eye.allFinite() ||
      !target.angular_velocity_in_eye.allFinite() ||
      (target.has_direction && !target.direction_in_eye.allFinite()))
    return QPStatus::TargetNotFinite;
  const ControlParams& c = m.p;
  control_detail::tool_points(m, q, ws.points);
  Matrix3x7d J_e;
  // rcm_error_vector_at(m.kin, q, pivot, &J_e) from the chain tool_points computed
  const Vector3d e = detail::rcm_error_from_shaft(
      m.kin, ws.points.axis.data(), ws.points.axis_point.data(), ws.points.snake[0],
      ws.points.shaft_axis, m.kin.trocar + ws.rcm_offset, &J_e);
  control_detail::constraint_rows(m, e, J_e, ws);

  // objective rows
  const ToolPoints& tp = ws.points;
  const Matrix6x7d J = control_detail::tip_jacobian(m, tp);
  const Eigen::Matrix3d& R = tp.R_base_tip;
  Eigen::Matrix<double, 8, kJoints> M;
  Eigen::Matrix<double, 8, 1> t;
  const Vector3d err_p = target.position_in_eye + c.eye_centre - tp.snake[m.snake_points - 1];
  ws.position_error = err_p.norm();
  M.topRows<3>() = J.topRows<3>();
  t.head<3>() = saturate(target.velocity_in_eye + c.position_gain * err_p, c.max_tip_speed);
  ws.direction_error = 0.0;
  M.middleRows<2>(3).setZero();
  t.segment<2>(3).setZero();
  if (target.has_direction) {
    const Vector3d d = R.col(2), &d_star = target.direction_in_eye;
    const Vector3d axis = d.cross(d_star);
    ws.direction_error = std::atan2(axis.norm(), d.dot(d_star));
    if (!c.position_task) {
      const Vector3d w_star = saturate(target.angular_velocity_in_eye + c.direction_gain * axis,
                                       c.max_tip_angular_speed);
      // Only the two rotations across the tip's axis move its direction.
      const Eigen::Matrix<double, 2, 3> across = R.leftCols<2>().transpose();
      M.middleRows<2>(3) = (across * J.bottomRows<3>()) * c.direction_length;
      t.segment<2>(3) = (across * w_star) * c.direction_length;
    }
  }
  M.bottomRows<3>() = J_e * m.rcm_root;
  t.tail<3>() = e * m.rcm_target;
  M = M * m.column_scale.asDiagonal();  // speed / reference speed, per joint
  Eigen::Matrix<double, kJoints, kJoints> H7 = M.transpose() * M;
  Vector7d g7 = -(M.transpose() * (t / c.reference_speed));
  H7.diagonal().array() += c.damping;
  if (c.position_task && c.posture_weight > 0.0) {
    // weight |qd_snake + k q_snake|^2, qd = x * speed
    for (int j = 5; j < kJoints; ++j) {
      const double s = m.speed[j];
      H7(j, j) += c.posture_weight * s * s;
      g7[j] += c.posture_weight * s * c.posture_gain * q[j];
    }
  }
  ws.H.topLeftCorner<kJoints, kJoints>() = H7;
  ws.g.head<kJoints>() = g7;
  ws.C.leftCols<kJoints>() = ws.A * m.column_scale.asDiagonal();
  ws.u() = ws.b / c.reference_speed;
  Vector7d lo, hi;
  velocity_bounds(m, q, lo, hi);
  ws.lower().head<kJoints>() = lo.cwiseProduct(m.inv_speed);
  ws.upper().head<kJoints>() = hi.cwiseProduct(m.inv_speed);
  const bool finite = H7.allFinite() && g7.allFinite() && ws.C.allFinite() && ws.u().allFinite() &&
                      lo.allFinite() && hi.allFinite();
  return finite ? QPStatus::Ok : QPStatus::DataNotFinite;
}

Command control_command(const ControlModel& m, const Vector7d& q, const double* x, int n) {
  Command out;
  if (n != kQPVars) return out;
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(x[i])) return out;
  const Eigen::Map<const Eigen::Matrix<double, kQPVars, 1>> xv(x);
  const Vector7d qd = xv.head<kJoints>().cwiseProduct(m.speed);
  const Vector7d next = q + qd * m.p.timestep;
  for (int j = 0; j < kJoints; ++j) {
    const double lo = m.kin.lower[j], hi = m.kin.upper[j];
    const bool speed_bad = std::abs(qd[j]) > m.kin.velocity[j];
    const bool inside = q[j] >= lo && q[j] <= hi;
    const bool leaves = inside ? (next[j] < lo || next[j] > hi)
                               : ((q[j] < lo && qd[j] < 0.0) || (q[j] > hi && qd[j] > 0.0));
    if (speed_bad || leaves) {
      out.status = speed_bad ? CommandStatus::SpeedFault : CommandStatus::PositionFault;
      out.joint = j;
      out.qd = qd;  // the offending command, for the report; never sent
      return out;
    }
  }
  out.qd = qd;
  out.slack = xv.tail<kGroups>() * m.p.reference_speed;
  for (int k = 0; k < kGroups; ++k)
    if (xv[kJoints + k] > m.p.relaxed_slack) out.relaxed_mask |= 1 << k;
  out.status = out.relaxed_mask ? CommandStatus::Relaxed : CommandStatus::Ok;
  return out;
}

}  // namespace sheris
