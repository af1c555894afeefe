// The simulation's per-step work in the core: the tissue contacts (sclera at the trocar's port,
// retina, the eye's outer wall) written into MuJoCo's applied forces, and the sensor sample
// written into the recording's block of rows. One call per physics step (Stepper::advance).
//
// MuJoCo is not linked: the stepper reads and writes MjData's arrays through raw pointers that
// Python hands over as numpy views (MjData's buffers never move). The generalised force of a
// force F at a point p of a body is MuJoCo's own mj_applyFT: qfrc[j] += (cdof_lin[j] +
// cdof_ang[j] x (p - subtree_com[root])) . F over the body's dof chain (mj_jac).
//
// Units SI (m, m/s, N); vectors in the base (world) frame. docs/simulation.md: the geometry.
#pragma once

#include <cstdint>
#include <vector>

#include "sheris/model.hpp"

namespace sheris::sim {

// Whether the rigid shaft passes through the trocar's port: the trocar's foot on the shaft
// axis (unit) lies on the shaft (origin S0 to S, shaft_length m on) and the shaft line passes
// within port_radius (m) of the trocar.
bool shaft_in_port(const Eigen::Vector3d& origin, const Eigen::Vector3d& axis,
                   const Eigen::Vector3d& trocar, double shaft_length, double port_radius);

// The first point where the polyline points[0..n) (walked from the first) enters the sphere
// from outside; false when it never does or starts inside.
bool sphere_entry(const Eigen::Vector3d* points, int n, const Eigen::Vector3d& centre,
                  double radius, Eigen::Vector3d* entry);

struct Options {
  double timestep = 1e-3;     // s
  int sensor_steps = 1;       // physics steps per sample
  double sclera_stiffness = 0, sclera_damping = 0;  // N/m, N s/m
  double retina_stiffness = 0, retina_damping = 0;  // N/m, N s/m (also the outer wall's)
  double trocar_radius = 0;   // m, the port
  bool eye_rotation = false;  // the eye turns: the trocar moves, the eye takes the reactions
  bool coupled = false;       // the tip is a simulated body (else placed by the core)
  // The shaft's E I (N m^2, sheris/beam.hpp): the sclera and tip forces bend it, the shaft at
  // the trocar and the tip move with the bending. 0: a rigid shaft.
  double flexural_rigidity = 0;
};

// Pointers into MjData (row-major, MuJoCo's layouts). qfrc_applied is written.
struct Views {
  const double* qpos = nullptr;
  const double* qvel = nullptr;
  const double* ctrl = nullptr;         // the 7 commanded joint velocities
  const double* xpos = nullptr;         // nbody x 3
  const double* xmat = nullptr;         // nbody x 9
  const double* site_xpos = nullptr;    // nsite x 3
  const double* site_xmat = nullptr;    // nsite x 9
  const double* cvel = nullptr;         // nbody x 6 ([w, v], v at the root's subtree com)
  const double* cdof = nullptr;         // nv x 6
  const double* subtree_com = nullptr;  // nbody x 3
  double* qfrc_applied = nullptr;       // nv
  int nv = 0;
};

// Indices into the model (from Python, read off MjModel).
struct Indices {
  int qadr = 0, dadr = 0;  // the 7 actuated joints' first qpos / dof address (contiguous)
  int tool = 0, tip_body = 0, eye_body = 0, tip_site = 0, trocar_site = 0;
  int robot_root = 0, eye_root = 0;  // root bodies of the robot's and the eye's trees
  int eye_qadr = -1;                 // the eye's ball joint quaternion (eye rotation)
  std::vector<int> snake_bodies;     // coupled: the virtual links' bodies, S to the tip
  std::vector<int> tool_dofs, tip_dofs, eye_dofs;  // dof chains of the bodies (mj_jac's)
};

// Columns of a sample row (sheris.sim.sensors): t, q, qd, q_cmd, tip_pose (row-major 4x4),
// rcm_error, tip_force_in_base, sclera_force_in_base, fbg (written later), eye_rotation.
constexpr int kRowWidth = 57;

class Stepper {
 public:
  Stepper(const Model& model, const Options& options, const Views& views, Indices indices);

  // Tissue forces for the current positions and velocities, into qfrc_applied (zeroed first).
  void update();
  // Write the current sample into the next row of the block; the block must have room.
  void sample();
  // After a MuJoCo step: count it, update(), sample at the sensor rate. True when that sample
  // filled the block (the caller hands over a new one with set_block before the next sample).
  bool advance();
  // The block of rows the samples go to (capacity x kRowWidth, row-major), rows already used.
  void set_block(double* block, int capacity, int rows);

  int rows() const { return rows_; }
  std::int64_t steps = 0;
  // The state of the last update(): tip pose (row-major 4x4), RCM error (m), forces (N).
  double tip_pose[16] = {};
  double rcm_error = 0;
  double tip_force[3] = {};
  double sclera_force[3] = {};

 private:
  void apply(const std::vector<int>& dofs, int body, const Eigen::Vector3d& force,
             const Eigen::Vector3d& point);
  Eigen::Vector3d point_velocity(int body, int root, const Eigen::Vector3d& point) const;
  bool in_eye(const Eigen::Vector3d& origin, const Eigen::Vector3d& axis,
              const Eigen::Vector3d& tip, const Eigen::Vector3d& trocar, const Vector7d& q);

  Model model_;
  Options opt_;
  Views v_;
  Indices idx_;
  double* block_ = nullptr;
  int capacity_ = 0, rows_ = 0;
  std::vector<Eigen::Isometry3d> frames_;
  std::vector<Eigen::Vector3d> line_;
};

}  // namespace sheris::sim
