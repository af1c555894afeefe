// The simulation's per-step work (sheris/sim.hpp): the same arithmetic, in the same order, as
// sheris.sim.contact and the Python step it replaces (kept in tests/sim as the oracle). With an
// elastic shaft (Options::flexural_rigidity > 0) the bending is sheris/beam.hpp's, tested
// against sheris.force.beam (tests/sim/test_shaft_beam.py).
#include "sheris/sim.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <utility>

#include "sheris/beam.hpp"
#include "sheris/kinematics.hpp"

namespace sheris::sim {

using Eigen::Vector3d;

namespace {

Vector3d vec3(const double* p) { return Vector3d(p[0], p[1], p[2]); }

// mju_quat2Vel(res, quat, 1): the rotation of a unit quaternion as axis * angle (rad).
void quat_to_rotation(const double* quat, double* out) {
  double ax = quat[1], ay = quat[2], az = quat[3];
  const double sin_half = std::sqrt(ax * ax + ay * ay + az * az);
  if (sin_half < 1e-15) {  // mjMINVAL
    ax = 1.0, ay = 0.0, az = 0.0;
  } else {
    const double inv = 1.0 / sin_half;
    ax *= inv, ay *= inv, az *= inv;
  }
  double angle = 2.0 * std::atan2(sin_half, quat[0]);
  if (angle > M_PI) angle -= 2.0 * M_PI;
  out[0] = ax * angle, out[1] = ay * angle, out[2] = az * angle;
}

// The retina's force on a tip beyond the sphere (pushes it in), or the outer wall's on a tip
// inside it (pushes it out): one-sided springs-dampers on the depth along the normal.
Vector3d tip_wall_force(const Vector3d& tip, const Vector3d& tip_v, const Vector3d& centre,
                        double radius, double k, double c, bool retina) {
  const double rx = tip[0] - centre[0], ry = tip[1] - centre[1], rz = tip[2] - centre[2];
  const double dist = std::sqrt(rx * rx + ry * ry + rz * rz);
  const double depth = retina ? dist - radius : radius - dist;
  if (depth <= 0.0 || dist == 0.0) return Vector3d::Zero();
  const double nx = rx / dist, ny = ry / dist, nz = rz / dist;
  double rate = nx * tip_v[0] + ny * tip_v[1] + nz * tip_v[2];
  if (!retina) rate = -rate;
  const double magnitude = std::max(0.0, k * depth + c * rate);
  if (retina) return Vector3d(-magnitude * nx, -magnitude * ny, -magnitude * nz);
  return Vector3d(magnitude * nx, magnitude * ny, magnitude * nz);
}

}  // namespace

bool shaft_in_port(const Vector3d& origin, const Vector3d& axis, const Vector3d& trocar,
                   double shaft_length, double port_radius) {
  const double dx = trocar[0] - origin[0], dy = trocar[1] - origin[1], dz = trocar[2] - origin[2];
  const double s = axis[0] * dx + axis[1] * dy + axis[2] * dz;
  if (!(0.0 <= s && s <= shaft_length)) return false;
  const double ex = dx - s * axis[0], ey = dy - s * axis[1], ez = dz - s * axis[2];
  return ex * ex + ey * ey + ez * ez <= port_radius * port_radius;
}

bool sphere_entry(const Vector3d* points, int n, const Vector3d& centre, double radius,
                  Vector3d* entry) {
  const double r2 = radius * radius;
  double ax = points[0][0], ay = points[0][1], az = points[0][2];
  double fx = ax - centre[0], fy = ay - centre[1], fz = az - centre[2];
  if (fx * fx + fy * fy + fz * fz <= r2) return false;
  for (int i = 1; i < n; ++i) {
    const double bx = points[i][0], by = points[i][1], bz = points[i][2];
    const double dx = bx - ax, dy = by - ay, dz = bz - az;
    const double dd = dx * dx + dy * dy + dz * dz;
    const double fd = fx * dx + fy * dy + fz * dz;
    const double disc = fd * fd - dd * (fx * fx + fy * fy + fz * fz - r2);
    if (dd > 0.0 && disc >= 0.0 && fd < 0.0) {
      const double t = (-fd - std::sqrt(disc)) / dd;  // the nearer root: where it enters
      if (t <= 1.0) {
        *entry = Vector3d(ax + t * dx, ay + t * dy, az + t * dz);
        return true;
      }
    }
    ax = bx, ay = by, az = bz;
    fx = ax - centre[0], fy = ay - centre[1], fz = az - centre[2];
  }
  return false;
}

Stepper::Stepper(const Model& model, const Options& options, const Views& views,
                 Indices indices)
    : model_(model), opt_(options), v_(views), idx_(std::move(indices)) {
  if (opt_.sensor_steps < 1) throw std::invalid_argument("sensor_steps: must be >= 1");
  if (opt_.eye_rotation && idx_.eye_qadr < 0)
    throw std::invalid_argument("eye_qadr: the eye's joint is needed with eye rotation");
  line_.reserve(3 + idx_.snake_bodies.size() + model_.virtual_joints());
}

void Stepper::set_block(double* block, int capacity, int rows) {
  if (capacity < 1 || rows < 0 || rows > capacity)
    throw std::invalid_argument("block: rows must lie in [0, capacity]");
  block_ = block, capacity_ = capacity, rows_ = rows;
}

Vector3d Stepper::point_velocity(int body, int root, const Vector3d& point) const {
  const double* cv = v_.cvel + 6 * body;
  const double* ref = v_.subtree_com + 3 * root;
  const double rx = point[0] - ref[0], ry = point[1] - ref[1], rz = point[2] - ref[2];
  return Vector3d(cv[3] + cv[1] * rz - cv[2] * ry, cv[4] + cv[2] * rx - cv[0] * rz,
                  cv[5] + cv[0] * ry - cv[1] * rx);
}

void Stepper::apply(const std::vector<int>& dofs, int body, const Vector3d& force,
                    const Vector3d& point) {
  if (force[0] == 0.0 && force[1] == 0.0 && force[2] == 0.0) return;  // as mj_applyFT
  const double* com = v_.subtree_com + 3 * [&] {
    return body == idx_.eye_body ? idx_.eye_root : idx_.robot_root;
  }();
  const double ox = point[0] - com[0], oy = point[1] - com[1], oz = point[2] - com[2];
  for (int j : dofs) {
    const double* c = v_.cdof + 6 * j;
    const double jx = c[3] + (c[1] * oz - c[2] * oy);
    const double jy = c[4] + (c[2] * ox - c[0] * oz);
    const double jz = c[5] + (c[0] * oy - c[1] * ox);
    v_.qfrc_applied[j] += jx * force[0] + jy * force[1] + jz * force[2];
  }
}

bool Stepper::in_eye(const Vector3d& origin, const Vector3d& axis, const Vector3d& tip,
                     const Vector3d& trocar, const Vector7d& q) {
  const double L = model_.shaft_length;
  line_.clear();
  line_.push_back(origin);
  line_.emplace_back(origin[0] + L * axis[0], origin[1] + L * axis[1], origin[2] + L * axis[2]);
  if (opt_.coupled) {
    for (int b : idx_.snake_bodies) line_.push_back(vec3(v_.xpos + 3 * b));
  } else {
    forward_frames(model_, q, frames_);
    const int first = kSherJoints + 2, last = model_.frame_count() - 1;
    for (int i = first; i < last; ++i) line_.push_back(frames_[i].translation());
  }
  line_.push_back(tip);
  Vector3d entry;
  if (!sphere_entry(line_.data(), static_cast<int>(line_.size()), model_.eye_centre,
                    model_.eye_radius, &entry))
    return false;
  const double dx = entry[0] - trocar[0], dy = entry[1] - trocar[1], dz = entry[2] - trocar[2];
  return dx * dx + dy * dy + dz * dz <= opt_.trocar_radius * opt_.trocar_radius;
}

void Stepper::update() {
  double* qfrc = v_.qfrc_applied;
  std::fill(qfrc, qfrc + v_.nv, 0.0);
  const Vector3d origin = vec3(v_.xpos + 3 * idx_.tool);
  const double* R = v_.xmat + 9 * idx_.tool;
  const Vector3d axis(R[2], R[5], R[8]);
  Vector3d trocar, trocar_v = Vector3d::Zero();
  if (opt_.eye_rotation) {
    trocar = vec3(v_.site_xpos + 3 * idx_.trocar_site);
    trocar_v = point_velocity(idx_.eye_body, idx_.eye_root, trocar);
  } else {
    trocar = model_.trocar;
  }
  Eigen::Map<const Vector7d> q(v_.qpos + idx_.qadr);
  Eigen::Map<const Vector7d> qd(v_.qvel + idx_.dadr);
  Vector3d tip;
  if (opt_.coupled) {
    const double* Rt = v_.site_xmat + 9 * idx_.tip_site;
    const double* pt = v_.site_xpos + 3 * idx_.tip_site;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) tip_pose[4 * i + j] = Rt[3 * i + j];
      tip_pose[4 * i + 3] = pt[i];
    }
    tip_pose[12] = tip_pose[13] = tip_pose[14] = 0.0, tip_pose[15] = 1.0;
  } else {
    const Eigen::Matrix4d T = forward(model_, q).matrix();
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) tip_pose[4 * i + j] = T(i, j);
  }
  tip = Vector3d(tip_pose[3], tip_pose[7], tip_pose[11]);

  // Sclera (sheris.sim.contact.sclera_force).
  const double tx = trocar[0], ty = trocar[1], tz = trocar[2];
  const double ox = origin[0], oy = origin[1], oz = origin[2];
  const double ux = axis[0], uy = axis[1], uz = axis[2];
  const double s = ux * (tx - ox) + uy * (ty - oy) + uz * (tz - oz);
  const Vector3d point(ox + s * ux, oy + s * uy, oz + s * uz);
  double ex = point[0] - tx, ey = point[1] - ty, ez = point[2] - tz;
  const bool bending = opt_.flexural_rigidity > 0.0;
  const Vector3d tip_force_before(tip_force[0], tip_force[1], tip_force[2]);
  double compliance = 0.0;  // the shaft at the trocar under a lateral force there (m/N)
  if (bending) {  // the shaft at the trocar bent by the last step's tip force (quasi-static)
    const double EI = opt_.flexural_rigidity;
    const beam::Deflection d =
        beam::deflection(s, EI, origin, axis, tip, tip_force_before, s, Vector3d::Zero());
    ex += d.u[0], ey += d.u[1], ez += d.u[2];
    compliance = s > 0.0 ? s * s * s / (3.0 * EI) : 0.0;
  }
  const bool held = shaft_in_port(origin, axis, trocar, model_.shaft_length, opt_.trocar_radius);
  Vector3d sclera = Vector3d::Zero();
  if (held) {
    Vector3d a = point_velocity(idx_.tool, idx_.robot_root, point);
    const double ax = a[0] - trocar_v[0], ay = a[1] - trocar_v[1], az = a[2] - trocar_v[2];
    const double along = ux * ax + uy * ay + uz * az;
    const double lx = ax - along * ux, ly = ay - along * uy, lz = az - along * uz;
    const double k = opt_.sclera_stiffness, c = opt_.sclera_damping;
    sclera = Vector3d(-k * ex - c * lx, -k * ey - c * ly, -k * ez - c * lz);
    if (bending) {  // the shaft yields too: the sclera spring in series with the beam
      sclera /= 1.0 + k * compliance;
      ex += compliance * sclera[0], ey += compliance * sclera[1], ez += compliance * sclera[2];
    }
    apply(idx_.tool_dofs, idx_.tool, sclera, point);
    if (opt_.eye_rotation) apply(idx_.eye_dofs, idx_.eye_body, -sclera, trocar);
  }
  rcm_error = std::sqrt(ex * ex + ey * ey + ez * ez);
  if (bending) {  // the tip moves with the shaft's bending (and the snake turns with its end)
    const double L = model_.shaft_length;
    const beam::Deflection d = beam::deflection(L, opt_.flexural_rigidity, origin, axis, tip,
                                                tip_force_before, s, sclera);
    const Vector3d rotation = axis.cross(d.slope);
    const Vector3d moved = d.u + rotation.cross(tip - (origin + L * axis));
    const double angle = rotation.norm();
    Eigen::Matrix3d turn = Eigen::Matrix3d::Identity();
    if (angle > 0.0) turn = Eigen::AngleAxisd(angle, rotation / angle).toRotationMatrix();
    Eigen::Matrix3d Rt;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) Rt(i, j) = tip_pose[4 * i + j];
    Rt = turn * Rt;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) tip_pose[4 * i + j] = Rt(i, j);
      tip_pose[4 * i + 3] += moved[i];
    }
    tip += moved;
  }

  // Retina (tool in the eye, tip beyond the sphere) or outer wall (tip in, tool not).
  const Vector3d& centre = model_.eye_centre;
  const double rx = tip[0] - centre[0], ry = tip[1] - centre[1], rz = tip[2] - centre[2];
  const double r2 = rx * rx + ry * ry + rz * rz, radius2 = model_.eye_radius * model_.eye_radius;
  Vector3d tip_f = Vector3d::Zero();
  if (r2 != radius2) {
    const bool inside = held || in_eye(origin, axis, tip, trocar, q);
    const bool retina = r2 > radius2 && inside;
    if (retina || (r2 < radius2 && !inside)) {
      Matrix6x7d J;
      Vector3d tip_v = Vector3d::Zero();
      if (opt_.coupled) {
        tip_v = point_velocity(idx_.tip_body, idx_.robot_root, tip);
      } else {
        J = jacobian(model_, q);
        if (opt_.retina_damping != 0.0) tip_v = J.topRows<3>() * qd;
      }
      tip_f = tip_wall_force(tip, tip_v, centre, model_.eye_radius, opt_.retina_stiffness,
                             opt_.retina_damping, retina);
      if (opt_.coupled) {
        apply(idx_.tip_dofs, idx_.tip_body, tip_f, tip);
      } else {
        Eigen::Map<Vector7d> qfrc_robot(qfrc + idx_.dadr);
        qfrc_robot += J.topRows<3>().transpose() * tip_f;
      }
      if (opt_.eye_rotation) apply(idx_.eye_dofs, idx_.eye_body, -tip_f, tip);
    }
  }
  for (int i = 0; i < 3; ++i) sclera_force[i] = sclera[i], tip_force[i] = tip_f[i];
}

void Stepper::sample() {
  if (block_ == nullptr || rows_ >= capacity_)
    throw std::runtime_error("sample: the block of rows is full (set_block first)");
  double* row = block_ + static_cast<std::ptrdiff_t>(rows_) * kRowWidth;
  row[0] = static_cast<double>(steps) * opt_.timestep;
  for (int i = 0; i < kJoints; ++i) {
    row[1 + i] = v_.qpos[idx_.qadr + i];
    row[8 + i] = v_.qvel[idx_.dadr + i];
    row[15 + i] = v_.ctrl[i];
  }
  std::copy(tip_pose, tip_pose + 16, row + 22);
  row[38] = rcm_error;
  std::copy(tip_force, tip_force + 3, row + 39);
  std::copy(sclera_force, sclera_force + 3, row + 42);
  if (opt_.eye_rotation) {
    quat_to_rotation(v_.qpos + idx_.eye_qadr, row + 54);
  } else {
    row[54] = row[55] = row[56] = 0.0;
  }
  ++rows_;
}

bool Stepper::advance() {
  ++steps;
  update();
  if (steps % opt_.sensor_steps != 0) return false;
  sample();
  return rows_ == capacity_;
}

}  // namespace sheris::sim
