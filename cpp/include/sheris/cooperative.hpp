// The cooperative mode's per-cycle arithmetic (docs/control.md, "Cooperative mode"; the Python
// side and its reference implementation: sheris.control.cooperative).
//
// The admittance at the pivot (handle wrench -> tip twist -> the QP's tip target), the wrench's
// low-pass and dead band, the speed caps and leashes, the handle joystick through the snake's
// Jacobian columns, the sclera-force term's pivot offset, the FBG samples' running mean and
// which constraint groups hold the tool. SI units (m, rad, s, N, N·m). The configuration is
// validated in Python (CooperativeConfig); nothing allocates per cycle.
#pragma once

#include <array>

#include "sheris/control.hpp"
#include "sheris/model.hpp"

namespace sheris {

struct CooperativeParams {
  Eigen::Vector3d eye_centre = Eigen::Vector3d::Zero();  // base frame
  Eigen::Vector3d trocar = Eigen::Vector3d::Zero();      // base frame
  double force_gain = 0, torque_gain = 0, force_dead_band = 0, torque_dead_band = 0;
  double filter_alpha = 0;  // 1 - exp(-2 pi cutoff dt), per stage
  double max_tip_speed = 0, max_angular_speed = 0, joystick_rate = 0;
  double reference_leash = 0, direction_leash = 0, rcm_push_speed = 0, timestep = 0;
  // the sclera-force term
  double caution = 0;           // caution_fraction * sclera_bound (N)
  double sclera_gain = 0, max_pivot_speed = 0, max_pivot_offset = 0;
  double sclera_alpha = 0;      // 1 - exp(-dt_estimate / force_filter)
  double estimate_period = 0;   // timestep * force_every (s)
};

// Codes of CooperativeCore::target (bits).
constexpr int kCoopWrenchNotFinite = 1;  // the handle reading is not finite: nothing changed
constexpr int kCoopRcmPush = 2;          // the hand pushes sideways at the pivot (> rcm_push_speed)
constexpr int kCoopNoJoints = 4;         // no valid joint state observed: nothing changed
constexpr int kCoopPoseNotFinite = 8;    // the tip pose is not finite: nothing changed

// Codes of CooperativeCore::sclera.
constexpr int kScleraIdle = 0, kScleraYield = 1, kScleraAtLimit = 2;

class CooperativeCore {
 public:
  CooperativeCore(const Model& model, const CooperativeParams& params);
  void reset();

  // Before the controller's step: the joints (kept for target()), one FBG sample (9 numbers,
  // or nullptr when the sclera term is off) into the running sum, the pivot offset into the
  // workspace. Returns the number of samples summed.
  int observe(ControlWorkspace& ws, const double* q, const double* fbg);
  // The mean of the samples summed (9 numbers into out), and a new sum.
  void fbg_mean(double* out);
  // The sclera term on one usable estimate (force on the shaft, base frame, finite, N): the
  // filtered force and the pivot offset; kScleraIdle, kScleraYield or kScleraAtLimit.
  int sclera(const double* force_in_base);

  // The hold: the reference at the tip's pose (4x4 row-major, base), the filter at rest.
  void hold(const double* tip_pose);
  // The admittance: the tip target (out: position and direction in E, velocity, angular
  // velocity; 12 numbers) from the tip pose (4x4 row-major, base), the handle reading (force N,
  // torque N·m about the sensor origin, in H), the joystick (yaw, pitch in [-1, 1]). Returns the
  // kCoop* bits.
  int target(const double* tip_pose, const double* force_in_handle,
             const double* torque_in_handle, const double* joystick, double* out);
  // Bit k set when a row of constraint group k is within tolerance of its bound at qd.
  static int active_groups(const ControlWorkspace& ws, const double* qd, double tolerance);

  const CooperativeParams& params() const { return params_; }
  const Model& model() const { return *model_; }
  Eigen::Vector3d pivot_offset = Eigen::Vector3d::Zero();  // from the trocar, base frame (m)
  Eigen::Vector3d sclera_force;                            // filtered (N; NaN before any)
  Eigen::Vector3d reference_position, reference_direction;  // in E
  bool has_reference = false;
  bool q_valid = false;
  double lateral = 0;  // the sideways speed at the pivot the hand asks for (m/s)
  int fbg_count = 0;

 private:
  const Model* model_;
  CooperativeParams params_;
  Vector7d q_ = Vector7d::Zero();
  std::array<double, 6> s1_{}, s2_{};
  std::array<double, 9> fbg_sum_{};
};

}  // namespace sheris
