// Forward kinematics, Jacobians and eye coordinates of SHER + I²RIS.
//
// Conventions (docs/kinematics.md): base frame B, z up; q = (x, y, z, roll, tilt, yaw, pitch);
// the tip Jacobian is geometric, in B, [v; w] with v the tip point's velocity.
// Eye coordinates q_eye = (dist, roll_rod, pitch_rod, pitch_snake, yaw_snake).
#pragma once

#include <vector>

#include "sheris/model.hpp"

namespace sheris {

// Tip pose in the base frame.
Eigen::Isometry3d forward(const Model& model, const Vector7d& q);

// Every frame of the chain in order: the 5 SHER joint frames, the tool frame S0, the snake
// base S, the virtual snake joints (after their rotation), the tip. frames.size() ==
// model.frame_count() on return.
void forward_frames(const Model& model, const Vector7d& q, std::vector<Eigen::Isometry3d>& frames);

// Snake base pose and tip pose in one pass (the snake base carries the shaft line).
struct ShaftAndTip {
  Eigen::Isometry3d snake_base;
  Eigen::Isometry3d tip;
};
ShaftAndTip forward_shaft_tip(const Model& model, const Vector7d& q);

// Tip geometric Jacobian (6x7, base frame, [v; w]); the tip pose comes with it.
Matrix6x7d jacobian(const Model& model, const Vector7d& q, Eigen::Isometry3d* tip = nullptr);

// Robot joints -> eye coordinates; rcm_error = distance from the trocar to the shaft line (m).
Vector5d to_eye(const Model& model, const Vector7d& q, double* rcm_error);

// Eye coordinates -> robot joints (closed form): the shaft line through the trocar with the
// snake base at trocar + dist * u.
Vector7d from_eye(const Model& model, const Vector5d& q_eye);

// d q / d q_eye (7x5) at q_eye.
Matrix7x5d from_eye_jacobian(const Model& model, const Vector5d& q_eye);

// d q_eye / d q (5x7) at q.
Matrix5x7d eye_jacobian(const Model& model, const Vector7d& q);

// RCM error vector e = (I - u u^T)(p_S - trocar) (m, base frame) and its Jacobian d e / d q.
Eigen::Vector3d rcm_error_vector(const Model& model, const Vector7d& q, Matrix3x7d* jac = nullptr);
// The same about another pivot point (m, base frame) than the model's trocar.
Eigen::Vector3d rcm_error_vector_at(const Model& model, const Vector7d& q,
                                    const Eigen::Vector3d& pivot, Matrix3x7d* jac = nullptr);

}  // namespace sheris
