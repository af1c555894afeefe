// Internal building blocks of the kinematic chain, shared by the kinematics and IK sources.
#pragma once

#include <cmath>

#include "sheris/model.hpp"

namespace sheris {
namespace detail {

// Right-multiply a rotation by Rot_x(a) or Rot_y(a), given cos/sin: only two columns change.
inline void rotate_local_x(Eigen::Matrix3d& R, double c, double s) {
  const Eigen::Vector3d y = R.col(1), z = R.col(2);
  R.col(1) = c * y + s * z;
  R.col(2) = c * z - s * y;
}
inline void rotate_local_y(Eigen::Matrix3d& R, double c, double s) {
  const Eigen::Vector3d x = R.col(0), z = R.col(2);
  R.col(0) = c * x - s * z;
  R.col(2) = s * x + c * z;
}

// Pose of the tilt frame after the 5 SHER joints, with each joint's axis (base frame) and a
// point on it. The stages are prismatic and come first, so their motion is a translation.
struct SherChain {
  Eigen::Isometry3d frame[kSherJoints];
  Eigen::Vector3d axis[kSherJoints];
};

inline void sher_chain(const Model& m, const Vector7d& q, SherChain& out) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int i = 0; i < kSherJoints; ++i) {
    T = T * m.origin[i];
    out.axis[i] = T.linear() * m.axis[i];
    if (m.type[i] == JointType::Prismatic) {
      T.translation() += out.axis[i] * q[i];
    } else {
      T.linear() = T.linear() * Eigen::AngleAxisd(q[i], m.axis[i]).toRotationMatrix();
    }
    out.frame[i] = T;
  }
}

inline Eigen::Isometry3d snake_base_from_tilt(const Model& m, const Eigen::Isometry3d& tilt) {
  Eigen::Isometry3d S = tilt * m.mount;
  S.translation() += m.shaft_length * S.linear().col(2);
  return S;
}

// Walks the snake from its base frame (R, p) to the tip. Visitor(kind, R, p) is called at each
// virtual joint after its rotation (kind 0 = yaw, 1 = pitch); the rotation point is p.
template <class Visitor>
inline void walk_snake(const Model& m, double yaw, double pitch, Eigen::Matrix3d& R,
                       Eigen::Vector3d& p, Visitor&& visit) {
  const double r = m.virtual_ratio();
  const double cy = std::cos(yaw * r), sy = std::sin(yaw * r);
  const double cp = std::cos(pitch * r), sp = std::sin(pitch * r);
  const double gap = 2.0 * m.rolling_radius;
  for (int k = 1; k <= m.snake_joints; ++k) {
    const bool is_yaw = (k % 2) == 1;  // odd k: yaw about local y; even k: pitch about local x
    for (int half = 0; half < 2; ++half) {
      if (is_yaw) rotate_local_y(R, cy, sy); else rotate_local_x(R, cp, sp);
      visit(is_yaw ? 0 : 1, R, p);
      p += (half == 0 ? gap : m.link_length) * R.col(2);
    }
  }
  p += m.tip_length * R.col(2);
}

struct NoVisit {
  void operator()(int, const Eigen::Matrix3d&, const Eigen::Vector3d&) const {}
};

// rcm_error_vector_at from the chain's parts (kinematics.cpp): the joints' axes and a point on
// each, the snake base point and the shaft's direction (base frame), as sher_chain and
// snake_base_from_tilt give them; the same numbers bit for bit, without the chain again.
Eigen::Vector3d rcm_error_from_shaft(const Model& m, const Eigen::Vector3d* axis,
                                     const Eigen::Vector3d* axis_point,
                                     const Eigen::Vector3d& snake_base,
                                     const Eigen::Vector3d& shaft_axis,
                                     const Eigen::Vector3d& pivot, Matrix3x7d* jac);

}  // namespace detail
}  // namespace sheris
