// The realistic plant's per-step work (sheris.sim.plant, kept in Python as the tests' oracle):
// the command path (latency, zero-order hold, second-order actuators saturated in speed and
// acceleration, stage friction, the snake's cables with backlash, Prandtl–Ishlinskii hysteresis
// and a tip-load compliance) and the measurement path (delay, noise, encoder counts).
//
// One call per physics step (Plant::drive): reads the true joints and the snake's load torques
// through pointers into MjData (Python hands them over as numpy views; MjData's buffers never
// move) and writes MuJoCo's 7 actuator velocities. Every buffer is allocated on construction.
// The arithmetic is the Python oracle's, term by term in its order, so the two agree bit for bit.
//
// Units SI: s, m, rad, m/s, rad/s, N m.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

namespace sheris::plant {

constexpr int kJoints = 7;
constexpr int kStages = 3;

struct Config {
  double timestep = 1e-3;   // s
  int latency_steps = 0;    // command path delay (steps)
  int delay_steps = 0;      // measurement delay (steps)
  int hold_steps = 1;       // the low-level controller's sample period (steps)
  bool actuators = false;
  // Per joint: A00, A01, B0, A10, A11, B1 (exact ZOH of the second-order loop), the speed
  // change allowed in a step (amax * dt), vmax, amax.
  std::array<std::array<double, 9>, kJoints> coefficients{};
  bool friction = false;
  std::array<std::array<double, 3>, kStages> friction_terms{};  // breakaway, coulomb, 1 - viscous
  bool snake = false;
  double backlash = 0, linear_weight = 1;
  std::vector<double> thresholds, weights;
  double compliance = 0;    // rad per N m of load torque on a snake joint (0: none)
  double snake_vmax[2] = {0, 0};  // rad/s: MuJoCo's bend joints follow at most this fast
  bool encoders = false;
  std::array<double, kJoints> count{};   // one count per joint (m, rad)
  bool noise = false;
  std::array<double, kJoints> noise_std{};
};

// Pointers the plant reads and writes each step.
struct Views {
  const double* q = nullptr;     // 7 true joints (MjData.qpos slice)
  const double* qd = nullptr;    // 7 true velocities (MjData.qvel slice)
  const double* load = nullptr;  // 2 load torques on the snake joints (N m), or null
  double* ctrl = nullptr;        // 7 actuator velocities (MjData.ctrl)
};

class Plant {
 public:
  explicit Plant(Config config);

  void bind(const Views& views) { v_ = views; }
  // At rest at q (7): nothing pending, the plays relaxed.
  void reset(const double* q);
  // A velocity command (7), arriving latency_steps from now.
  void command(const double* qd);
  // One physics step: the actuator velocities into ctrl.
  void drive();
  // The measured joints and velocities now (7 each); z: 7 standard normal draws (used only
  // with noise on).
  void measure(const double* z, double* q_out, double* qd_out) const;

  std::int64_t steps = 0;
  double motor[2] = {};     // the snake's motor angles (rad)
  double gap[2] = {};       // motor - bend after the latest step (rad)
  double gap_rate[2] = {};  // rad/s

 private:
  struct Pending {
    std::int64_t arrival;
    double qd[kJoints];
  };
  struct Seen {
    double q[kJoints], qd[kJoints], gap[2], gap_rate[2];
  };
  double hysteresis(int k, double m);

  Config c_;
  Views v_;
  std::vector<Pending> pending_;  // ring buffer
  int head_ = 0, size_ = 0;
  double arrived_[kJoints] = {}, held_[kJoints] = {}, vel_[kJoints] = {}, acc_[kJoints] = {};
  bool stuck_[kStages] = {};
  double b_[2] = {};
  std::vector<double> plays_;  // 2 x thresholds
  double bend_[2] = {};
  std::vector<Seen> history_;
};

}  // namespace sheris::plant
