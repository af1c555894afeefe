"""A small dense QP, solved each cycle by ProxQP (proxsuite) with a warm start.

    minimise 1/2 x'Hx + g'x   subject to   C x <= u,   lower <= x <= upper

The problem's size is fixed, so one ProxQP workspace is set up once and updated every cycle,
starting from the previous cycle's solution (consecutive control cycles are nearly the same
problem, so this usually needs one or two iterations). When the state has jumped, that warm
start can mislead the solver; a cycle that does not converge is solved again from a cold
start (measured on random states: warm-only failed 117 of 150, cold 0 of 150).

The controller's QP is feasible by construction (its slacks), so ProxQP's infeasibility
detection is switched off: on badly scaled iterates it reported false infeasibility.
"""

from __future__ import annotations

import numpy as np
import proxsuite

_PROXQP = proxsuite.proxqp
_INF = 1e20  # ProxQP's "no bound"
_SOLVED = _PROXQP.QPSolverOutput.PROXQP_SOLVED


class DenseQP:
    """A ProxQP dense workspace for problems of ``n`` variables and ``m`` inequality rows
    (mutable: it keeps the previous solution for the warm start)."""

    def __init__(self, n: int, m: int, tolerance: float, max_iterations: int):
        self.n, self.m = n, m
        self._solver = _PROXQP.dense.QP(n, 0, m, True, _PROXQP.dense.HessianType.Dense,
                                        _PROXQP.dense.DenseBackend.PrimalDualLDLT)
        s = self._solver.settings
        s.eps_abs = tolerance
        s.eps_rel = 0.0
        s.max_iter = max_iterations
        s.verbose = False
        s.compute_timings = False
        s.initial_guess = _PROXQP.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        s.eps_primal_inf = 1e-14
        s.eps_dual_inf = 1e-14
        self._lower_rows = np.full(m, -_INF)
        self._initialised = False

    def solve(self, H, g, C, u, lower, upper) -> tuple[np.ndarray, bool, int]:
        """``(x, solved, iterations)``; ``solved`` is False when ProxQP did not reach its
        tolerance (the caller must then not use x)."""
        qp = self._solver
        if self._initialised:
            qp.update(H, g, None, None, C, self._lower_rows, u, lower, upper,
                      update_preconditioner=False)
        else:
            # The controller's problem is scaled by construction (normalised joint speeds),
            # so ProxQP's equilibration is skipped: it costs more than the solve.
            qp.init(H, g, None, None, C, self._lower_rows, u, lower, upper,
                    compute_preconditioner=False)
            self._initialised = True
        qp.solve()
        r = qp.results
        iterations = int(r.info.iter)
        if r.info.status != _SOLVED:
            s = qp.settings
            s.initial_guess = _PROXQP.InitialGuess.NO_INITIAL_GUESS
            qp.init(H, g, None, None, C, self._lower_rows, u, lower, upper,
                    compute_preconditioner=False)
            qp.solve()
            s.initial_guess = _PROXQP.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            r = qp.results
            iterations += int(r.info.iter)
        return r.x, r.info.status == _SOLVED, iterations

    def reset(self) -> None:
        """Forget the warm start (after a jump of the state, for instance)."""
        self._initialised = False
