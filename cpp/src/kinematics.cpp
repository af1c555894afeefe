#include "sheris/kinematics.hpp"

#include <cmath>
#include <stdexcept>

#include "chain.hpp"

namespace sheris {
using detail::NoVisit;
using detail::SherChain;
using detail::sher_chain;
using detail::snake_base_from_tilt;
using detail::walk_snake;

void Model::finalize() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int i = 0; i < 3; ++i) {
    if (type[i] != JointType::Prismatic)
      throw std::invalid_argument("joints 1-3 of SHER must be prismatic");
    T = T * origin[i];
    stage_axes.col(i) = T.linear() * axis[i];
  }
  roll_base = T * origin[3];
  for (int i = 3; i < kSherJoints; ++i)
    if (type[i] != JointType::Revolute)
      throw std::invalid_argument("joints 4-5 of SHER must be revolute");
  const double det = stage_axes.determinant();
  if (!(std::abs(det) > 1e-9))
    throw std::invalid_argument("the three stage axes must not be coplanar");
  stage_axes_inv = stage_axes.inverse();
  if (snake_joints < 2 || snake_joints % 2)
    throw std::invalid_argument("snake joint count must be even and >= 2");
}

ShaftAndTip forward_shaft_tip(const Model& m, const Vector7d& q) {
  SherChain chain;
  sher_chain(m, q, chain);
  ShaftAndTip out;
  out.snake_base = snake_base_from_tilt(m, chain.frame[kSherJoints - 1]);
  Eigen::Matrix3d R = out.snake_base.linear();
  Eigen::Vector3d p = out.snake_base.translation();
  walk_snake(m, q[5], q[6], R, p, NoVisit{});
  out.tip.linear() = R;
  out.tip.translation() = p;
  return out;
}

Eigen::Isometry3d forward(const Model& m, const Vector7d& q) { return forward_shaft_tip(m, q).tip; }

void forward_frames(const Model& m, const Vector7d& q, std::vector<Eigen::Isometry3d>& frames) {
  frames.clear();
  frames.reserve(m.frame_count());
  SherChain chain;
  sher_chain(m, q, chain);
  for (int i = 0; i < kSherJoints; ++i) frames.push_back(chain.frame[i]);
  frames.push_back(chain.frame[kSherJoints - 1] * m.mount);
  const Eigen::Isometry3d S = snake_base_from_tilt(m, chain.frame[kSherJoints - 1]);
  frames.push_back(S);
  Eigen::Matrix3d R = S.linear();
  Eigen::Vector3d p = S.translation();
  walk_snake(m, q[5], q[6], R, p, [&](int, const Eigen::Matrix3d& Rj, const Eigen::Vector3d& pj) {
    Eigen::Isometry3d F = Eigen::Isometry3d::Identity();
    F.linear() = Rj;
    F.translation() = pj;
    frames.push_back(F);
  });
  Eigen::Isometry3d tip = Eigen::Isometry3d::Identity();
  tip.linear() = R;
  tip.translation() = p;
  frames.push_back(tip);
}

Matrix6x7d jacobian(const Model& m, const Vector7d& q, Eigen::Isometry3d* tip_out) {
  SherChain chain;
  sher_chain(m, q, chain);
  const Eigen::Isometry3d S = snake_base_from_tilt(m, chain.frame[kSherJoints - 1]);
  Eigen::Matrix3d R = S.linear();
  Eigen::Vector3d p = S.translation();
  // Column of a snake DoF: ratio * sum_j [w_j x (p_tip - o_j); w_j]
  //                      = ratio * [W x p_tip - sum_j w_j x o_j; W], with W = sum_j w_j.
  Eigen::Vector3d W[2] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  Eigen::Vector3d M[2] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  walk_snake(m, q[5], q[6], R, p, [&](int kind, const Eigen::Matrix3d& Rj, const Eigen::Vector3d& pj) {
    const Eigen::Vector3d w = Rj.col(kind == 0 ? 1 : 0);
    W[kind] += w;
    M[kind] += w.cross(pj);
  });
  Matrix6x7d J;
  for (int i = 0; i < kSherJoints; ++i) {
    const Eigen::Vector3d& a = chain.axis[i];
    if (m.type[i] == JointType::Prismatic) {
      J.col(i) << a, Eigen::Vector3d::Zero();
    } else {
      J.col(i) << a.cross(p - chain.frame[i].translation()), a;
    }
  }
  const double r = m.virtual_ratio();
  for (int kind = 0; kind < 2; ++kind)
    J.col(5 + kind) << r * (W[kind].cross(p) - M[kind]), r * W[kind];
  if (tip_out) {
    tip_out->linear() = R;
    tip_out->translation() = p;
  }
  return J;
}

Vector5d to_eye(const Model& m, const Vector7d& q, double* rcm_error) {
  SherChain chain;
  sher_chain(m, q, chain);
  const Eigen::Isometry3d S = snake_base_from_tilt(m, chain.frame[kSherJoints - 1]);
  const Eigen::Vector3d u = S.linear().col(2);
  const Eigen::Vector3d w = S.translation() - m.trocar;
  const double dist = u.dot(w);
  if (rcm_error) *rcm_error = (w - dist * u).norm();
  Vector5d q_eye;
  q_eye << dist, q[3], q[4], q[6], q[5];
  return q_eye;
}

Vector7d from_eye(const Model& m, const Vector5d& q_eye) {
  Vector7d q;
  q << 0, 0, 0, q_eye[1], q_eye[2], q_eye[4], q_eye[3];
  SherChain chain;
  sher_chain(m, q, chain);  // stages at zero: the snake base moves by stage_axes * q_stage
  const Eigen::Isometry3d S0 = snake_base_from_tilt(m, chain.frame[kSherJoints - 1]);
  const Eigen::Vector3d goal = m.trocar + q_eye[0] * S0.linear().col(2);
  q.head<3>() = m.stage_axes_inv * (goal - S0.translation());
  return q;
}

Matrix7x5d from_eye_jacobian(const Model& m, const Vector5d& q_eye) {
  const Vector7d q = from_eye(m, q_eye);
  SherChain chain;
  sher_chain(m, q, chain);
  const Eigen::Isometry3d S = snake_base_from_tilt(m, chain.frame[kSherJoints - 1]);
  const Eigen::Vector3d u = S.linear().col(2);
  Matrix7x5d E = Matrix7x5d::Zero();
  // q_stage = A^-1 (trocar + dist u(q4, q5) - p_S(0, q4, q5)).
  E.block<3, 1>(0, 0) = m.stage_axes_inv * u;
  for (int i = 3; i < kSherJoints; ++i) {
    const Eigen::Vector3d& a = chain.axis[i];
    const Eigen::Vector3d du = a.cross(u);
    const Eigen::Vector3d dp = a.cross(S.translation() - chain.frame[i].translation());
    E.block<3, 1>(0, i - 2) = m.stage_axes_inv * (q_eye[0] * du - dp);
  }
  E(3, 1) = 1.0;  // roll_rod
  E(4, 2) = 1.0;  // pitch_rod
  E(6, 3) = 1.0;  // pitch_snake -> snake_pitch (q7)
  E(5, 4) = 1.0;  // yaw_snake -> snake_yaw (q6)
  return E;
}

namespace {
// Derivatives of the snake base point p_S and shaft direction u with respect to SHER's joints.
struct ShaftDerivatives {
  Eigen::Vector3d p, u;
  Eigen::Matrix<double, 3, kSherJoints> dp, du;
};
// From the joints' axes and a point on each (base frame), p_S and u.
ShaftDerivatives shaft_derivatives_from(const Model& m, const Eigen::Vector3d* axis,
                                        const Eigen::Vector3d* axis_point,
                                        const Eigen::Vector3d& p, const Eigen::Vector3d& u) {
  ShaftDerivatives d;
  d.p = p;
  d.u = u;
  for (int i = 0; i < kSherJoints; ++i) {
    const Eigen::Vector3d& a = axis[i];
    if (m.type[i] == JointType::Prismatic) {
      d.dp.col(i) = a;
      d.du.col(i).setZero();
    } else {
      d.dp.col(i) = a.cross(d.p - axis_point[i]);
      d.du.col(i) = a.cross(d.u);
    }
  }
  return d;
}
ShaftDerivatives shaft_derivatives(const Model& m, const Vector7d& q) {
  SherChain chain;
  sher_chain(m, q, chain);
  const Eigen::Isometry3d S = snake_base_from_tilt(m, chain.frame[kSherJoints - 1]);
  Eigen::Vector3d points[kSherJoints];
  for (int i = 0; i < kSherJoints; ++i) points[i] = chain.frame[i].translation();
  return shaft_derivatives_from(m, chain.axis, points, S.translation(), S.linear().col(2));
}
Eigen::Vector3d rcm_error_of(const ShaftDerivatives& d, const Eigen::Vector3d& pivot,
                             Matrix3x7d* jac) {
  const Eigen::Vector3d w = d.p - pivot;
  const double uw = d.u.dot(w);
  if (jac) {
    jac->setZero();
    // e = w - u (u.w): de = dw - du (u.w) - u (du.w + u.dw)
    for (int i = 0; i < kSherJoints; ++i)
      jac->col(i) = d.dp.col(i) - d.du.col(i) * uw -
                    d.u * (d.du.col(i).dot(w) + d.u.dot(d.dp.col(i)));
  }
  return w - d.u * uw;
}
}  // namespace

Matrix5x7d eye_jacobian(const Model& m, const Vector7d& q) {
  const ShaftDerivatives d = shaft_derivatives(m, q);
  const Eigen::Vector3d w = d.p - m.trocar;
  Matrix5x7d G = Matrix5x7d::Zero();
  for (int i = 0; i < kSherJoints; ++i) G(0, i) = d.du.col(i).dot(w) + d.u.dot(d.dp.col(i));
  G(1, 3) = 1.0;
  G(2, 4) = 1.0;
  G(3, 6) = 1.0;
  G(4, 5) = 1.0;
  return G;
}

Eigen::Vector3d rcm_error_vector(const Model& m, const Vector7d& q, Matrix3x7d* jac) {
  return rcm_error_vector_at(m, q, m.trocar, jac);
}

Eigen::Vector3d rcm_error_vector_at(const Model& m, const Vector7d& q, const Eigen::Vector3d& pivot,
                                    Matrix3x7d* jac) {
  return rcm_error_of(shaft_derivatives(m, q), pivot, jac);
}

namespace detail {
Eigen::Vector3d rcm_error_from_shaft(const Model& m, const Eigen::Vector3d* axis,
                                     const Eigen::Vector3d* axis_point,
                                     const Eigen::Vector3d& snake_base,
                                     const Eigen::Vector3d& shaft_axis,
                                     const Eigen::Vector3d& pivot, Matrix3x7d* jac) {
  return rcm_error_of(shaft_derivatives_from(m, axis, axis_point, snake_base, shaft_axis), pivot,
                      jac);
}
}  // namespace detail

}  // namespace sheris
