// The realistic plant's per-step work (sheris/plant.hpp): sheris.sim.plant's arithmetic, in its
// order, so that the two agree bit for bit (tests/sim/test_plant_core.py).
//
// A contracted a * b + c (one FMA, one rounding) would differ from Python's two roundings: keep
// the compiler from fusing, whatever the target.
// CMakeLists.txt compiles this file with -ffp-contract=off (not GCC's `#pragma GCC optimize`,
// which also stopped the inlining of every function after it, Eigen's included).
#if defined(__clang__)
#pragma clang fp contract(off)
#endif

#include "sheris/plant.hpp"

#include <cmath>
#include <stdexcept>
#include <utility>

namespace sheris::plant {

Plant::Plant(Config config) : c_(std::move(config)) {
  if (c_.latency_steps < 0 || c_.delay_steps < 0 || c_.hold_steps < 1 || !(c_.timestep > 0.0))
    throw std::invalid_argument("plant: latency_steps, delay_steps >= 0, hold_steps >= 1 and "
                                "timestep > 0 required");
  if (c_.thresholds.size() != c_.weights.size())
    throw std::invalid_argument("plant: one weight per threshold");
  pending_.resize(static_cast<size_t>(c_.latency_steps) + 1);
  plays_.assign(2 * c_.thresholds.size(), 0.0);
  history_.resize(static_cast<size_t>(c_.delay_steps) + 1);
  const double zero[kJoints] = {};
  reset(zero);
}

void Plant::reset(const double* q) {
  head_ = size_ = 0;
  for (int i = 0; i < kJoints; ++i) arrived_[i] = held_[i] = vel_[i] = acc_[i] = 0.0;
  for (bool& s : stuck_) s = true;
  motor[0] = q[5], motor[1] = q[6];
  const size_t n = c_.thresholds.size();
  for (int k = 0; k < 2; ++k) {
    b_[k] = motor[k];
    for (size_t i = 0; i < n; ++i) plays_[k * n + i] = b_[k];
    bend_[k] = motor[k];
    gap[k] = gap_rate[k] = 0.0;
  }
  steps = 0;
  for (Seen& s : history_) {
    for (int i = 0; i < kJoints; ++i) s.q[i] = q[i], s.qd[i] = 0.0;
    s.gap[0] = s.gap[1] = s.gap_rate[0] = s.gap_rate[1] = 0.0;
  }
}

void Plant::command(const double* qd) {
  const std::int64_t arrival = steps + c_.latency_steps;
  const int cap = static_cast<int>(pending_.size());
  Pending* slot;
  if (size_ > 0 && pending_[(head_ + size_ - 1) % cap].arrival == arrival) {
    slot = &pending_[(head_ + size_ - 1) % cap];  // the later of two commands of one step wins
  } else {
    if (size_ == cap) throw std::logic_error("plant: pending commands beyond the latency");
    slot = &pending_[(head_ + size_) % cap];
    ++size_;
  }
  slot->arrival = arrival;
  for (int i = 0; i < kJoints; ++i) slot->qd[i] = qd[i];
}

double Plant::hysteresis(int k, double m) {
  const double c = c_.backlash;
  double b = b_[k];
  if (b < m - c) {
    b = m - c;
  } else if (b > m + c) {
    b = m + c;
  }
  b_[k] = b;
  const size_t n = c_.thresholds.size();
  double* p = plays_.data() + k * n;
  double y = c_.linear_weight * b;
  for (size_t i = 0; i < n; ++i) {
    const double r = c_.thresholds[i];
    double pi = p[i];
    if (pi < b - r) {
      pi = p[i] = b - r;
    } else if (pi > b + r) {
      pi = p[i] = b + r;
    }
    y += c_.weights[i] * pi;
  }
  return y;
}

void Plant::drive() {
  const std::int64_t k = steps;
  if (c_.delay_steps) {
    Seen& s = history_[k % static_cast<std::int64_t>(history_.size())];
    for (int i = 0; i < kJoints; ++i) s.q[i] = v_.q[i], s.qd[i] = v_.qd[i];
    for (int i = 0; i < 2; ++i) s.gap[i] = gap[i], s.gap_rate[i] = gap_rate[i];
  }
  const int cap = static_cast<int>(pending_.size());
  while (size_ > 0 && pending_[head_].arrival <= k) {
    for (int i = 0; i < kJoints; ++i) arrived_[i] = pending_[head_].qd[i];
    head_ = (head_ + 1) % cap;
    --size_;
  }
  if (k % c_.hold_steps == 0)
    for (int i = 0; i < kJoints; ++i) held_[i] = arrived_[i];
  double v[kJoints];
  if (c_.actuators) {
    for (int i = 0; i < kJoints; ++i) {
      const auto& [a00, a01, b0, a10, a11, b1, dv, vmax, amax] = c_.coefficients[i];
      const double vi = vel_[i], ai = acc_[i], ui = held_[i];
      double vn = a00 * vi + a01 * ai + b0 * ui;
      double an = a10 * vi + a11 * ai + b1 * ui;
      if (vn > vi + dv) {
        vn = vi + dv;
      } else if (vn < vi - dv) {
        vn = vi - dv;
      }
      if (vn > vmax) {
        vn = vmax;
      } else if (vn < -vmax) {
        vn = -vmax;
      }
      if (an > amax) {
        an = amax;
      } else if (an < -amax) {
        an = -amax;
      }
      v[i] = vn;
      acc_[i] = an;
    }
  } else {
    for (int i = 0; i < kJoints; ++i) v[i] = held_[i];
  }
  double* out = v_.ctrl;
  for (int i = 0; i < kJoints; ++i) vel_[i] = v[i], out[i] = v[i];
  if (c_.friction) {
    for (int i = 0; i < kStages; ++i) {
      const auto& [breakaway, coulomb, keep] = c_.friction_terms[i];
      const double speed = std::fabs(v[i]);
      stuck_[i] = stuck_[i] ? speed <= breakaway : speed < coulomb;
      if (stuck_[i] || speed <= coulomb) {
        out[i] = 0.0;
      } else {
        const double moving = (speed - coulomb) * keep;
        out[i] = v[i] > 0.0 ? moving : -moving;
      }
    }
  }
  // The snake: the motor turns by v; the joint MuJoCo bends is the real bend.
  const double dt = c_.timestep;
  motor[0] = motor[0] + v[5] * dt;
  motor[1] = motor[1] + v[6] * dt;
  double bend[2] = {motor[0], motor[1]};
  if (c_.snake) {
    bend[0] = hysteresis(0, motor[0]);
    bend[1] = hysteresis(1, motor[1]);
    if (c_.compliance != 0.0 && v_.load != nullptr) {
      bend[0] = bend[0] + c_.compliance * v_.load[0];
      bend[1] = bend[1] + c_.compliance * v_.load[1];
    }
  }
  // MuJoCo's joint follows the bend at most at its speed limit (its ctrlrange).
  for (int i = 0; i < 2; ++i) {
    double rate = (bend[i] - bend_[i]) / dt;
    const double vmax = c_.snake_vmax[i];
    if (rate > vmax) {
      rate = vmax;
    } else if (rate < -vmax) {
      rate = -vmax;
    }
    out[5 + i] = rate;
  }
  for (int i = 0; i < 2; ++i) {
    bend_[i] = bend_[i] + out[5 + i] * dt;
    gap[i] = motor[i] - bend_[i];
    gap_rate[i] = v[5 + i] - out[5 + i];
  }
  steps = k + 1;
}

void Plant::measure(const double* z, double* q_out, double* qd_out) const {
  const double *q = v_.q, *qd = v_.qd, *g = gap, *gr = gap_rate;
  if (c_.delay_steps) {
    const auto n = static_cast<std::int64_t>(history_.size());
    const Seen& s = history_[((steps - c_.delay_steps) % n + n) % n];
    q = s.q, qd = s.qd, g = s.gap, gr = s.gap_rate;
  }
  for (int i = 0; i < kJoints; ++i) q_out[i] = q[i], qd_out[i] = qd[i];
  for (int i = 0; i < 2; ++i) q_out[5 + i] += g[i], qd_out[5 + i] += gr[i];
  if (c_.noise)
    for (int i = 0; i < kJoints; ++i) q_out[i] += c_.noise_std[i] * z[i];
  if (c_.encoders)
    for (int i = 0; i < kJoints; ++i) q_out[i] = std::nearbyint(q_out[i] / c_.count[i]) * c_.count[i];
}

}  // namespace sheris::plant
