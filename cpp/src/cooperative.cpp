// The cooperative mode's per-cycle arithmetic (sheris/cooperative.hpp). Each step mirrors the
// Python reference (sheris.control.cooperative, ReferenceCore) operation by operation, so the
// two agree to rounding (tests/control/test_cooperative_core.py pins them at 1e-12).
#include "sheris/cooperative.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "chain.hpp"
#include "sheris/kinematics.hpp"

namespace sheris {

namespace {

using V3 = Eigen::Vector3d;

double norm3(const V3& a) { return std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }
double dot3(const V3& a, const V3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
V3 cross3(const V3& a, const V3& b) {
  return V3(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]);
}

// v shortened by band (zero inside it): continuous, so no step at its edge. A NaN norm is not
// above the band (the caller refuses a reading that is not finite before it gets here).
V3 shrink(const V3& v, double band) {
  const double n = norm3(v);
  return n > band ? V3(v * (1.0 - band / n)) : V3::Zero();
}

V3 cap(const V3& v, double limit) {
  const double n = norm3(v);
  return n > limit ? V3(v * (limit / n)) : v;
}

V3 leash(const V3& p, const V3& anchor, double radius) {
  const V3 d = p - anchor;
  const double n = norm3(d);
  return n > radius ? V3(anchor + d * (radius / n)) : p;
}

// d turned by the rotation vector (Rodrigues), unit length.
V3 rotate(const V3& d, const V3& rotation) {
  const double angle = norm3(rotation);
  if (angle == 0.0) return d;
  const V3 k = rotation * (1.0 / angle);
  const double ca = std::cos(angle), sa = std::sin(angle);
  const V3 out = (d * ca + cross3(k, d) * sa) + k * (dot3(k, d) * (1 - ca));
  return out * (1.0 / norm3(out));
}

V3 leash_direction(const V3& d, const V3& anchor, double limit) {
  const double angle = std::acos(std::max(-1.0, std::min(1.0, dot3(d, anchor))));
  if (angle <= limit) return d;
  const V3 axis = cross3(anchor, d);
  const double n = norm3(axis);
  return n == 0.0 ? d : rotate(anchor, axis * (limit / n));
}

bool finite(const double* x, int n) {
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(x[i])) return false;
  return true;
}

}  // namespace

CooperativeCore::CooperativeCore(const Model& model, const CooperativeParams& params)
    : model_(&model), params_(params) {
  reset();
}

void CooperativeCore::reset() {
  s1_.fill(0.0);
  s2_.fill(0.0);
  fbg_sum_.fill(0.0);
  fbg_count = 0;
  pivot_offset.setZero();
  sclera_force.setConstant(std::numeric_limits<double>::quiet_NaN());
  reference_position.setZero();
  reference_direction.setZero();
  has_reference = false;
  q_valid = false;
  lateral = 0.0;
}

int CooperativeCore::observe(ControlWorkspace& ws, const double* q, const double* fbg) {
  q_valid = q != nullptr && finite(q, kJoints);
  if (q_valid) q_ = Eigen::Map<const Vector7d>(q);
  if (fbg != nullptr) {
    for (int i = 0; i < 9; ++i) fbg_sum_[i] = fbg_count ? fbg_sum_[i] + fbg[i] : fbg[i];
    ++fbg_count;
  }
  ws.rcm_offset = pivot_offset;
  return fbg_count;
}

void CooperativeCore::fbg_mean(double* out) {
  for (int i = 0; i < 9; ++i) out[i] = fbg_sum_[i] / fbg_count;
  fbg_sum_.fill(0.0);
  fbg_count = 0;
}

int CooperativeCore::sclera(const double* force_in_base) {
  const CooperativeParams& c = params_;
  const V3 f = Eigen::Map<const V3>(force_in_base);
  if (sclera_force.allFinite())
    sclera_force += c.sclera_alpha * (f - sclera_force);
  else
    sclera_force = f;
  const double magnitude = norm3(sclera_force);
  const double excess = magnitude - c.caution;
  if (excess <= 0.0) return kScleraIdle;
  const double speed = std::min(c.sclera_gain * excess, c.max_pivot_speed);
  V3 offset = pivot_offset + (speed * c.estimate_period) * sclera_force / magnitude;
  const double n = norm3(offset);
  int code = kScleraYield;
  if (n > c.max_pivot_offset) {
    offset *= c.max_pivot_offset / n;
    code = kScleraAtLimit;
  }
  pivot_offset = offset;
  return code;
}

void CooperativeCore::hold(const double* pose) {
  s1_.fill(0.0);
  s2_.fill(0.0);
  lateral = 0.0;
  reference_position = V3(pose[3], pose[7], pose[11]) - params_.eye_centre;
  reference_direction = V3(pose[2], pose[6], pose[10]);
  has_reference = true;
}

int CooperativeCore::target(const double* pose, const double* force_h, const double* torque_h,
                            const double* joystick, double* out) {
  const CooperativeParams& c = params_;
  if (!finite(pose, 16)) return kCoopPoseNotFinite;
  if (!q_valid) return kCoopNoJoints;
  if (!finite(force_h, 3) || !finite(torque_h, 3)) return kCoopWrenchNotFinite;
  const V3 tip(pose[3], pose[7], pose[11]), direction(pose[2], pose[6], pose[10]);
  const V3 tip_in_eye = tip - c.eye_centre;
  if (!has_reference) {
    reference_position = tip_in_eye;
    reference_direction = direction;
    has_reference = true;
  }
  detail::SherChain chain;
  detail::sher_chain(*model_, q_, chain);
  const Eigen::Isometry3d tool = chain.frame[kSherJoints - 1] * model_->mount;
  const Eigen::Matrix3d R = tool.linear();
  const V3 handle = tool.translation();
  const V3 u = R.col(2);
  const V3 pivot = c.trocar + pivot_offset;
  const auto rotate_by = [&R](const double* x) {
    return V3(R(0, 0) * x[0] + R(0, 1) * x[1] + R(0, 2) * x[2],
              R(1, 0) * x[0] + R(1, 1) * x[1] + R(1, 2) * x[2],
              R(2, 0) * x[0] + R(2, 1) * x[1] + R(2, 2) * x[2]);
  };
  V3 force = rotate_by(force_h);
  const V3 r = handle - pivot;
  V3 torque = rotate_by(torque_h) + cross3(r, force);
  // the low-pass: two first-order stages
  const double a = c.filter_alpha;
  double w[6] = {force[0], force[1], force[2], torque[0], torque[1], torque[2]};
  for (int i = 0; i < 6; ++i) {
    s1_[i] += a * (w[i] - s1_[i]);
    s2_[i] += a * (s1_[i] - s2_[i]);
  }
  force = shrink(V3(s2_[0], s2_[1], s2_[2]), c.force_dead_band);
  torque = shrink(V3(s2_[3], s2_[4], s2_[5]), c.torque_dead_band);
  // the admittance at the pivot
  const double axial = dot3(force, u);
  const V3 v_pivot = u * (c.force_gain * axial);
  const double tu = dot3(torque, u);
  V3 omega = (torque - u * tu) * c.torque_gain;
  const double rr = dot3(r, r);
  V3 explained = rr > 0.0 ? V3(cross3(torque, r) * (1.0 / rr)) : V3::Zero();
  explained = explained - u * dot3(explained, u);
  const V3 sideways = (force - u * axial) - explained;
  lateral = c.force_gain * norm3(sideways);
  // the pivot's foot on the shaft: where the tool turns about
  const double along = dot3(pivot - handle, u);
  const V3 foot = handle + u * along;
  V3 v = v_pivot + cross3(omega, tip - foot);
  if (joystick[0] != 0.0 || joystick[1] != 0.0) {
    const Matrix6x7d J = jacobian(*model_, q_);
    const double a5 = c.joystick_rate * joystick[0], a6 = c.joystick_rate * joystick[1];
    double twist[6];
    for (int i = 0; i < 6; ++i) twist[i] = J(i, 5) * a5 + J(i, 6) * a6;
    v += V3(twist[0], twist[1], twist[2]);
    omega += V3(twist[3], twist[4], twist[5]);
  }
  v = cap(v, c.max_tip_speed);
  omega = cap(omega, c.max_angular_speed);
  reference_position = leash(reference_position + v * c.timestep, tip_in_eye, c.reference_leash);
  reference_direction =
      leash_direction(rotate(reference_direction, omega * c.timestep), direction, c.direction_leash);
  const V3 d = reference_direction / std::sqrt(dot3(reference_direction, reference_direction));
  for (int i = 0; i < 3; ++i) {
    out[i] = reference_position[i];
    out[3 + i] = d[i];
    out[6 + i] = v[i];
    out[9 + i] = omega[i];
  }
  return lateral > c.rcm_push_speed ? kCoopRcmPush : 0;
}

int CooperativeCore::active_groups(const ControlWorkspace& ws, const double* qd, double tolerance) {
  int mask = 0, row = 0;
  for (int g = 0; g < kGroups; ++g) {
    for (int k = 0; k < kGroupRows[g]; ++k, ++row) {
      double rate = 0.0;
      for (int j = 0; j < kJoints; ++j) rate += ws.A(row, j) * qd[j];
      if (rate >= ws.b[row] - tolerance) mask |= 1 << g;
    }
  }
  return mask;
}

}  // namespace sheris
