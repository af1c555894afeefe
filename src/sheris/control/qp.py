"""The controller's small dense QP, solved each cycle with a bounded amount of work.

    minimise 1/2 x'Hx + g'x   subject to   C x <= u,   lower <= x <= upper

Three solvers, one interface (``solve(H, g, C, u, lower, upper) -> (x, solved, iterations)``,
``reset()``, ``warm``), chosen by ``ControllerConfig.solver``:

- :class:`DaqpQP` (the default): DAQP, a dual active-set method in C (Arnström, Bemporad and
  Axehill 2022), warm started from the previous cycle's active set. For this problem (11
  variables, 18 rows and 11 bounds) a cycle along a trajectory needs 0-2 active-set changes and
  a cold start from the unconstrained minimum a few more; each is a rank-one update of an
  11x11 factor, so the work per iteration is fixed and the iteration cap bounds the cycle.
- :class:`ProxQP`: proxsuite's dense ProxQP (augmented Lagrangian, interior proximal steps),
  warm started from the previous solution. Its outer and inner iterations (``max_iter``,
  ``max_iter_in``) are both capped; a misleading warm start after a jump of the state can need
  hundreds to thousands of iterations, which the cap turns into an unsolved cycle.
- :class:`QuadprogQP`: quadprog's Goldfarb-Idnani dual active set, cold every cycle (it has
  neither a warm start nor an iteration cap; its iterations are bounded by the number of
  constraints that enter the active set).

``warm`` tells whether the next solve starts from the previous one: after a failure the
controller calls ``reset()`` and, if its budget allows, solves once more from a cold start.
The controller's QP is feasible by construction (its slacks); a solver's infeasibility report
is a failure, never a result.
"""

from __future__ import annotations

import numpy as np

from .. import _core

_INF = 1e20  # "no bound" for ProxQP and DAQP
_ACTIVE_LOWER = 1 | 2  # DAQP's constraint sense: ACTIVE | LOWER
#: The daqp release whose C structures the core's direct calls know (cpp/third_party/daqp)
DIRECT_DAQP_VERSION = "0.11.0"


def direct_daqp_library() -> str | None:
    """The path of the loaded daqp extension when the core can call its C API directly (the
    version it was written for), else None (DaqpQP then goes through daqp's Python
    interface)."""
    from importlib import metadata

    import daqp

    try:
        version = metadata.version("daqp")
    except metadata.PackageNotFoundError:
        return None
    return daqp.__file__ if version == DIRECT_DAQP_VERSION else None


class DaqpQP:
    """A DAQP workspace (``daqp.Model``: allocated once, updated every cycle) for problems of
    ``n`` variables and ``m`` inequality rows (mutable: the active set of the previous solve is
    the next one's warm start). ``time_limit`` (s of wall time, 0 for none) stops a solve that
    runs past it. ``cold_lower``: the variables whose lower bounds a cold start takes as active
    (the controller's slacks); the others start free."""

    name = "daqp"

    def __init__(self, n: int, m: int, tolerance: float, max_iterations: int,
                 time_limit: float = 0.0, cold_lower=()):
        import daqp  # a runtime dependency; imported here so the others work without it

        self._model = daqp.Model()
        self.n, self.m = n, m
        # DAQP's interface takes writable buffers only: the core's views are copied in
        self._H = np.eye(n)
        self._g = np.zeros(n)
        self._C = np.zeros((m, n))
        # bounds first (DAQP's simple bounds on x[:n]), then the rows
        self._upper = np.ones(n + m)
        self._lower = np.full(n + m, -_INF)
        self._lower[:n] = -1.0
        # A cold start's working set: the simple bounds of the variables in cold_lower active
        # at their lower ends (DAQP's sense ACTIVE | LOWER), the controller's slacks at 0,
        # where almost every solution has them (~2 fewer active-set changes of some 18 after a
        # jump, docs/control.md)
        self._cold = np.zeros(n + m, dtype=np.intc)
        for i in cold_lower:
            if not 0 <= i < n:
                raise ValueError(f"cold_lower: expected variable indices in [0, {n}) (got {i})")
            self._cold[i] = _ACTIVE_LOWER
        self._model.setup(self._H, self._g, self._C, self._upper, self._lower, self._cold)
        self._settings = {"primal_tol": float(tolerance), "iter_limit": int(max_iterations),
                          "time_limit": float(time_limit)}
        self._model.settings = self._settings
        self._source = None  # the H of the problem DAQP reads in place (bind)
        self._direct = None  # DAQP called from the core on a bound workspace (bind)
        self.warm = False

    @property
    def bound(self) -> bool:
        """True when DAQP reads a workspace's buffers in place (:meth:`bind`)."""
        return self._source is not None

    @property
    def core_solver(self):
        """The core's DAQP (``_core.DaqpDirect``) when a whole cycle may run in the core: bound
        to a workspace with the direct calls, and :meth:`solve` not replaced (a fault injected
        by a test); else None."""
        if self._direct is None or "solve" in self.__dict__:
            return None
        return self._direct

    def bind(self, problem, buffers, workspace=None) -> None:
        """Read ``problem`` (the core workspace's read-only views H, g, C, u, lower, upper) in
        place: ``buffers`` are writable views of the same memory in DAQP's layout (H, g, C,
        the bounds on x then the rows' upper bounds, the same for the lower bounds; the
        workspace's ``solver_buffers``). A solve of exactly these views then copies nothing;
        any other arrays are still copied in. With the ``workspace`` itself (a
        ``_core.ControlWorkspace``) and the daqp release the core knows, the solve is one call
        into the core, which calls daqp's own C functions as its Python interface would (the
        same iterations and solutions, without ~40 µs of glue)."""
        H, g, C, upper, lower = buffers
        if H.shape != (self.n, self.n) or upper.shape != (self.n + self.m,):
            raise ValueError(f"buffers: expected H ({self.n}, {self.n}) and bounds "
                             f"({self.n + self.m},) (got {H.shape}, {upper.shape})")
        self._H, self._g, self._C, self._upper, self._lower = H, g, C, upper, lower
        # the settings are kept across set-ups, but not a warm start
        self._model.setup(H, g, C, upper, lower, self._cold)
        self._model.settings = self._settings
        self._source = problem[0]
        self.warm = False
        library = direct_daqp_library() if workspace is not None else None
        if library is not None:
            s = self._settings
            try:
                self._direct = _core.DaqpDirect(workspace, library, s["primal_tol"],
                                                s["iter_limit"], s["time_limit"], self._cold)
            except (ValueError, RuntimeError):  # a build without DAQP's C symbols: Python
                self._direct = None
            else:
                self._direct_x = self._direct.x

    def solve(self, H, g, C, u, lower, upper) -> tuple[np.ndarray, bool, int]:
        """``(x, solved, iterations)``; ``solved`` is False when DAQP stopped short of an optimum
        (its iteration cap or time limit, cycling, a singular warm start): the caller must then
        not use x."""
        if self._direct is not None and H is self._source:  # in the core
            exitflag, iterations = _core.daqp_direct_solve(self._direct, self.warm)
            self.warm = solved = exitflag == 1
            return self._direct_x.copy(), solved, iterations
        if H is not self._source:  # not the bound workspace's views: copied in
            n = self.n
            self._H[...] = H
            self._g[...] = g
            self._C[...] = C
            self._upper[:n] = upper
            self._upper[n:] = u
            self._lower[:n] = lower
        model = self._model
        if self.warm:  # the previous solve's active set is kept
            model.update(H=self._H, f=self._g, A=self._C, bupper=self._upper, blower=self._lower)
        else:
            model.update(H=self._H, f=self._g, A=self._C, bupper=self._upper, blower=self._lower,
                         sense=self._cold)
        x, _, exitflag, info = model.solve()
        self.warm = solved = exitflag == 1
        return x, solved, info["iterations"]

    def reset(self) -> None:
        """Forget the warm start (the next solve starts from the cold working set)."""
        self.warm = False


class ProxQP:
    """A ProxQP dense workspace for problems of ``n`` variables and ``m`` inequality rows
    (mutable: it keeps the previous solution for the warm start)."""

    name = "proxqp"

    def __init__(self, n: int, m: int, tolerance: float, max_iterations: int):
        import proxsuite

        self._proxqp = proxqp = proxsuite.proxqp
        self._solved_status = proxqp.QPSolverOutput.PROXQP_SOLVED
        self.n, self.m = n, m
        self._solver = proxqp.dense.QP(n, 0, m, True, proxqp.dense.HessianType.Dense,
                                       proxqp.dense.DenseBackend.PrimalDualLDLT)
        s = self._solver.settings
        s.eps_abs = tolerance
        s.eps_rel = 0.0
        s.max_iter = max_iterations
        s.max_iter_in = max_iterations  # the inner loop is not bounded by max_iter
        s.verbose = False
        s.compute_timings = False
        s.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        # feasible by construction: on badly scaled iterates it reported false infeasibility
        s.eps_primal_inf = 1e-14
        s.eps_dual_inf = 1e-14
        self._lower_rows = np.full(m, -_INF)
        self.warm = False

    def solve(self, H, g, C, u, lower, upper) -> tuple[np.ndarray, bool, int]:
        """``(x, solved, iterations)``; ``solved`` is False when ProxQP did not reach its
        tolerance within its caps (the caller must then not use x)."""
        qp = self._solver
        if self.warm:
            qp.update(H, g, None, None, C, self._lower_rows, u, lower, upper,
                      update_preconditioner=False)
        else:
            # The controller's problem is scaled by construction (normalised joint speeds),
            # so ProxQP's equilibration is skipped: it costs more than the solve.
            qp.settings.initial_guess = self._proxqp.InitialGuess.NO_INITIAL_GUESS
            qp.init(H, g, None, None, C, self._lower_rows, u, lower, upper,
                    compute_preconditioner=False)
        qp.solve()
        qp.settings.initial_guess = self._proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        r = qp.results
        solved = r.info.status == self._solved_status
        self.warm = solved
        return r.x, solved, int(r.info.iter)

    def reset(self) -> None:
        """Forget the warm start (after a jump of the state, for instance)."""
        self.warm = False


class QuadprogQP:
    """quadprog (Goldfarb-Idnani), cold every cycle: ``minimise 1/2 x'Gx - a'x`` subject to
    ``C'x >= b``, the rows and both bounds stacked."""

    name = "quadprog"
    warm = False

    def __init__(self, n: int, m: int, tolerance: float, max_iterations: int):
        import quadprog

        self._solve_qp = quadprog.solve_qp
        self.n, self.m = n, m
        self._G = np.zeros((n, n))
        self._a = np.zeros(n)
        self._Ct = np.zeros((n, m + 2 * n))
        self._Ct[:, m:m + n] = np.eye(n)
        self._Ct[:, m + n:] = -np.eye(n)
        self._b = np.zeros(m + 2 * n)

    def solve(self, H, g, C, u, lower, upper) -> tuple[np.ndarray, bool, int]:
        m, n = self.m, self.n
        self._G[...] = H
        np.negative(g, out=self._a)
        np.negative(np.asarray(C).T, out=self._Ct[:, :m])
        np.negative(u, out=self._b[:m])
        self._b[m:m + n] = lower
        np.negative(upper, out=self._b[m + n:])
        try:
            x, _, _, iterations, _, _ = self._solve_qp(self._G, self._a, self._Ct, self._b, 0)
        except ValueError:  # "constraints are inconsistent" or a matrix not positive definite
            return np.full(n, np.nan), False, 0
        return x, True, int(iterations[0])

    def reset(self) -> None:
        """Nothing to forget: every solve is cold."""


SOLVERS = {"daqp": DaqpQP, "proxqp": ProxQP, "quadprog": QuadprogQP}


def make_solver(name: str, n: int, m: int, tolerance: float, max_iterations: int,
                time_limit: float = 0.0, cold_lower=()):
    """The solver named ``name`` (one of :data:`SOLVERS`) for n variables and m rows;
    ``time_limit`` (s of wall time, 0 for none) and ``cold_lower`` (the variables whose lower
    bounds a cold start takes as active) are passed to DAQP, the only one that has them."""
    if name not in SOLVERS:
        raise ValueError(f"solver: expected one of {list(SOLVERS)} (got {name!r})")
    try:
        if name == "daqp":
            return DaqpQP(n, m, tolerance, max_iterations, time_limit, cold_lower)
        return SOLVERS[name](n, m, tolerance, max_iterations)
    except ImportError as exc:
        raise ValueError(f"solver: {name!r} is not installed ({exc}); pip install {name}") from None


#: The former name of the ProxQP workspace.
DenseQP = ProxQP
