// One control cycle in the core (sheris.control.Controller.step's fast path): the same steps,
// in the same order, as the Python path, which stays the oracle of the tests
// (tests/control/test_cycle_core.py) and the path of the other solvers.
#include <time.h>

#include "sheris/control.hpp"

namespace sheris {

namespace {
long long now_ns(clockid_t clock) {
  timespec ts;
  clock_gettime(clock, &ts);
  return static_cast<long long>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}
}  // namespace

int saturated_mask(const ControlModel& m, const Vector7d& q, const Vector7d& qd) {
  Vector7d lo, hi;
  velocity_bounds(m, q, lo, hi);
  int saturated = 0;
  for (int j = 0; j < kJoints; ++j) {
    const double tol = 1e-6 * m.speed[j];
    if (qd[j] >= hi[j] - tol || qd[j] <= lo[j] + tol) saturated |= 1 << j;
  }
  return saturated;
}

CycleResult control_cycle(const ControlModel& m, const Vector7d& q, const ControlTarget& target,
                          ControlWorkspace& ws, const CycleSolver& solver, bool warm,
                          const CycleBudget& budget) {
  // As Controller.step: both clocks at the start; the budget is spent when the wall clock
  // (cheap, and never behind the thread's) and then the cycle's clock both show it.
  const clockid_t clock = budget.thread_clock ? CLOCK_THREAD_CPUTIME_ID : CLOCK_MONOTONIC;
  const long long start = now_ns(clock), wall = now_ns(CLOCK_MONOTONIC);
  auto spent = [&] {
    return now_ns(CLOCK_MONOTONIC) - wall > budget.budget_ns &&
           now_ns(clock) - start > budget.budget_ns;
  };
  CycleResult r;
  r.warm = warm;
  r.qp_status = control_qp(m, q, target, ws);
  if (r.qp_status == QPStatus::QNotFinite || r.qp_status == QPStatus::TargetNotFinite) return r;
  if (r.qp_status != QPStatus::Ok) {
    r.warm = false;
    r.outcome = CycleOutcome::DataNotFinite;
    return r;
  }
  if (spent()) {
    r.outcome = CycleOutcome::DeadlineBeforeSolve;
    return r;
  }
  int iterations = 0;
  bool solved = solver.solve(solver.self, warm, &iterations);
  r.iterations = iterations;
  r.warm = solved;
  if (!solved && warm) {
    // The previous cycle's solution misled the solver (the state jumped): once more from a
    // cold start, if the budget allows.
    if (spent()) {
      r.outcome = CycleOutcome::DeadlineAfterWarm;
      return r;
    }
    solved = solver.solve(solver.self, false, &iterations);
    r.iterations += iterations;
    r.warm = solved;
  }
  if (solved) {
    r.command = control_command(m, q, solver.x, kQPVars);
    const CommandStatus code = r.command.status;
    if (code == CommandStatus::Ok || code == CommandStatus::Relaxed) {
      r.outcome = CycleOutcome::Command;
      r.saturated = saturated_mask(m, q, r.command.qd);
      return r;
    }
    if (code == CommandStatus::SpeedFault || code == CommandStatus::PositionFault) {
      r.outcome = CycleOutcome::Fault;
      return r;
    }
  }
  r.warm = false;  // not solved, or a solution that is not finite
  r.outcome = CycleOutcome::NotSolved;
  return r;
}

}  // namespace sheris
