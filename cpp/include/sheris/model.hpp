// The immutable kinematic model of SHER + I²RIS in the eye (SI units throughout).
//
// Built once from the parameter file (through Python) and never modified; every algorithm is a
// pure function of a Model and its inputs, in the spirit of Pinocchio's Model/Data split.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>

namespace sheris {

using Vector5d = Eigen::Matrix<double, 5, 1>;
using Vector6d = Eigen::Matrix<double, 6, 1>;
using Vector7d = Eigen::Matrix<double, 7, 1>;
using Matrix6x7d = Eigen::Matrix<double, 6, 7>;
using Matrix5x7d = Eigen::Matrix<double, 5, 7>;
using Matrix3x7d = Eigen::Matrix<double, 3, 7>;
using Matrix7x5d = Eigen::Matrix<double, 7, 5>;
using Matrix6x5d = Eigen::Matrix<double, 6, 5>;

constexpr int kSherJoints = 5;  // x, y, z stages, roll, tilt
constexpr int kJoints = 7;      // + snake yaw, snake pitch

enum class JointType { Prismatic, Revolute };

struct Model {
  // SHER joint i: frame = previous frame * origin[i] * motion(axis[i], q_i).
  std::array<Eigen::Isometry3d, kSherJoints> origin;
  std::array<Eigen::Vector3d, kSherJoints> axis;
  std::array<JointType, kSherJoints> type;
  Eigen::Isometry3d mount;  // tool frame S0 in the tilt frame
  double shaft_length = 0;  // S0 -> snake base S along z of S0

  int snake_joints = 12;      // rolling joints; 2 virtual revolute joints each
  double rolling_radius = 0;  // virtual joints of one rolling joint are 2r apart
  double link_length = 0;
  double tip_length = 0;

  Vector7d lower, upper, velocity;

  Eigen::Vector3d trocar;      // instrument trocar (the RCM) in the base frame
  Eigen::Vector3d eye_centre;  // eye centre in the base frame (E has B's orientation)
  double eye_radius = 0;

  // Derived in finalize(): columns = the stage axes in the base frame (constant, since the
  // stages come first), and its inverse for the closed-form eye -> joint map.
  Eigen::Matrix3d stage_axes = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d stage_axes_inv = Eigen::Matrix3d::Identity();
  // The roll joint's frame before its rotation with the stages at zero (the constant start of
  // the chain for the eye-coordinate maps).
  Eigen::Isometry3d roll_base = Eigen::Isometry3d::Identity();

  int virtual_joints() const { return 2 * snake_joints; }
  // Angle of each virtual joint per unit of its snake DoF: q/(n/2) per rolling joint, halved.
  double virtual_ratio() const { return 1.0 / snake_joints; }
  // Number of frames forward_frames() returns: 5 joints, tool, snake base, virtual joints, tip.
  int frame_count() const { return kSherJoints + 2 + virtual_joints() + 1; }

  // Computes the derived members; throws std::invalid_argument on an inconsistent model.
  void finalize();
};

}  // namespace sheris
