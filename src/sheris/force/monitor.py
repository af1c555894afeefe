"""A streaming estimator that finds a faulty grating from the redundancy across segments and
over time: :class:`ForceMonitor`.

One sample: the 9 shifts measure 8 unknowns at a known configuration (the tip force, 3; the
lateral sclera force, 2; a common mode per segment, 3: temperature and axial strain), so one
combination of the shifts is redundant (two for a straight snake, whose axial tip force makes
no moment). That *parity* is noise only when the model holds; a faulty grating shows in it in
proportion to how much of its error lies outside what forces and temperatures could make.
Over time: the three common modes are temperatures, which change slowly (at most
``temperature_rate``), so a step or a fast ramp of one segment's common mode is a fault of one
of its gratings; a live grating always shows the interrogator's noise, so one that repeats
its value (stuck) or reads exactly 0 (dead) has none.

Per sample the monitor forms a vector of normalised evidence, z ~ N(0, I) without a fault:
the parity (1 or 2 numbers) and the three common modes' innovations against a baseline that
follows the temperature (a level and a trend limited to ``temperature_rate``; a segment
whose gratings look suspect, a ratio above half the threshold, holds it, so that a fault is
not learnt before it is declared). A bias ``b``
(in noise std) on grating k adds ``b s_k`` with a known signature ``s_k`` (its column of the
parity and of the common-mode estimate). For every grating a generalised likelihood ratio with
exponential forgetting, ``G_k = (Σ λ^i s_kᵀ z)² / Σ λ^{2i} |s_k|²`` (χ²(1) without a fault),
tests a constant bias on it over the last ~W samples, for two memories W side by side: the
last ``window`` samples (a small persistent bias, which needs many samples to stand out of
the noise) and this sample alone (a step: the fault-free past would dilute it, and favour a
grating whose signature was small in the past samples). When one passes ``threshold`` the
gratings whose ``sqrt(G)`` in that memory is within ``isolation`` of the largest are declared
faulty (a leave-one-out isolation: how well each grating's signature alone explains the
evidence; by Cauchy-Schwarz the faulty grating's own signature explains it best). A faulty
grating is latched (until :meth:`ForceMonitor.reset`) and from then on treated as dead: the
outputs that depend on its segment are NaN and the status carries ``GRATING_FAULT``.

See docs/force.md for what one sample can and cannot reveal and the measured fault table.

The step runs in the C++ core, one call per sample (cpp/src/fbg_monitor_step.cpp: the Python
methods below, operation for operation; the monitor's arrays are views of the core's state).
The Python methods stay as the oracle (:class:`PythonStepMonitor`, the same numbers bit for
bit, tests/force/test_monitor_step.py), and run whenever a subclass overrides one of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import _core
from ..kinematics import checks
from .estimator import (SIGMA_FLOOR, VALUES, ForceEstimate, ForceEstimator, OneSampleEstimate,
                        _shifts, dead_bits)
from .params import GRATINGS, SEGMENT_GRATINGS
from .status import Status, dead_mask

_GRATING_FAULT = int(Status.GRATING_FAULT)
_OUT_OF_LIMITS = int(Status.OUT_OF_LIMITS)
#: A grating's signature (in noise std) with a squared norm below this is round-off: a real
#: one is O(0.1-1), and one of 1e-6 would need a bias of 1e6 std to show
SIGNATURE_FLOOR = 1e-12
#: segment of each grating, and its row in the segment's matrix
_SEGMENT = [next(j for j, g in enumerate(SEGMENT_GRATINGS) if k in g) for k in range(GRATINGS)]
_ROW = [SEGMENT_GRATINGS[_SEGMENT[k]].index(k) for k in range(GRATINGS)]
#: GratingFault.kind of the core's fault codes
_KINDS = ("dead", "stuck", "inconsistent")
#: The methods of one step: a subclass that overrides one runs the Python step
_STEP_METHODS = ("_time_checks", "_evidence", "_update", "_follow", "_declare", "_mark",
                 "_ratio", "evidence_numpy", "_model")


@dataclass(frozen=True)
class GratingFault:
    """A grating the monitor declared faulty.

    Attributes:
        grating: index 0..8 (interrogator order).
        kind: ``"dead"`` (read exactly 0), ``"stuck"`` (no noise: repeated its value) or
            ``"inconsistent"`` (a bias the model and the temperature cannot explain: a jump or
            a drift).
        sample: the step (0-based, counted since construction or :meth:`ForceMonitor.reset`)
            at which it was declared.
        statistic: the likelihood ratio that declared it (0 for dead and stuck).
    """

    grating: int
    kind: str
    sample: int
    statistic: float


class ForceMonitor:
    """Stateful estimator of one sample at a time: :meth:`step` returns the estimator's
    :class:`~sheris.force.estimator.ForceEstimate` (N = 1) with the gratings the monitor found
    faulty treated as dead and ``GRATING_FAULT`` set.

    Args:
        estimator: the :class:`~sheris.force.estimator.ForceEstimator` (its calibration and
            noise model, ``noise_std`` > 0, are the monitor's).
        window: samples of memory of the likelihood ratios (forgetting ``1 - 1/window``).
        threshold: a likelihood ratio above this declares a fault (χ²(1): 36 is 6 std).
        isolation: gratings whose evidence (the square root of the ratio, in noise std) is
            within this of the largest are declared with it (gratings of one segment that the
            parity does not tell apart; the segment's outputs are lost either way).
        baseline: samples over which the common-mode baseline follows its measurements.
        temperature_rate: K/s, the fastest temperature change a segment is expected to see;
            a common mode changing faster is a fault.
        sample_period: s between steps (1 ms: a 1 kHz interrogator; 0.2 s for means of 200).
        stuck_samples: a grating repeating its exact value this many steps in a row is stuck.
        warmup: steps before the common-mode baseline is trusted.
        dead_gratings: gratings known dead from the start (indices or a (9,) mask).
    """

    def __init__(self, estimator: ForceEstimator, *, window: float = 30.0,
                 threshold: float = 36.0, isolation: float = 4.0, baseline: float = 50.0,
                 temperature_rate: float = 1.0, sample_period: float = 1e-3,
                 stuck_samples: int = 5, warmup: int = 30, dead_gratings=None):
        if not isinstance(estimator, ForceEstimator):
            raise ValueError(f"estimator: expected a ForceEstimator (got {type(estimator)!r})")
        if not estimator.params.noise_std > 0.0:
            raise ValueError(f"estimator.params.noise_std: the monitor tests readings against "
                             f"the noise model, which must be > 0 (got "
                             f"{estimator.params.noise_std!r})")
        for name, value, low in (("window", window, 1.0), ("threshold", threshold, 0.0),
                                 ("isolation", isolation, 0.0), ("baseline", baseline, 1.0),
                                 ("temperature_rate", temperature_rate, 0.0),
                                 ("sample_period", sample_period, 0.0)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < low \
                    or (value == low and name in ("sample_period", "threshold")):
                raise ValueError(f"{name}: expected a finite number "
                                 f"{'>' if name in ('sample_period', 'threshold') else '>='} "
                                 f"{low} (got {value!r})")
        for name, value in (("stuck_samples", stuck_samples), ("warmup", warmup)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 2:
                raise ValueError(f"{name}: expected an integer >= 2 (got {value!r})")
        self.estimator = estimator
        self.forgetting = 1.0 - 1.0 / window
        #: forgetting of each memory of the likelihood ratios: the window, this sample alone
        self._lam = np.array([self.forgetting, 0.0])[:, None]
        self.threshold = float(threshold)
        self.isolation = float(isolation)
        self.discount = 1.0 - 1.0 / baseline
        self.baseline = float(baseline)
        self.max_trend = estimator.params.temperature_coefficient * temperature_rate \
            * sample_period  # m per step
        self.stuck_samples = int(stuck_samples)
        self.warmup = int(warmup)
        self.declared_dead = dead_mask(dead_gratings)
        m = estimator.model
        self._K = [np.asarray(K, dtype=float) for K in estimator.calibration.matrices]
        self._a = m.a.tolist()
        self._lever_I = m.lever_I
        self._bias = np.asarray(estimator.calibration.bias, dtype=float)
        self._limits = estimator._limits
        self._core = _core.FbgMonitorCore(self._K, np.array(self._a), self._lever_I,
                                          self._bias)
        self._out = np.empty(24)  # the core's evidence of one sample
        w = self.discount
        # the state lives in the core; the arrays below are views of it
        self._state = st = _core.FbgMonitorState(
            self.forgetting, self.threshold, self.isolation, 1.0 - w * w, (1.0 - w) ** 2,
            self.baseline, self.max_trend, float(estimator.params.saturation),
            self.stuck_samples, self.warmup, dead_bits(self.declared_dead))
        self._A, self._C, self._level, self._trend = st.A, st.C, st.level, st.trend
        self._seen, self._sums, self._repeats, self._faulty = st.seen, st.sums, st.repeats, \
            st.faulty
        self._native = self.native_step and all(
            getattr(type(self), name) is getattr(ForceMonitor, name) for name in _STEP_METHODS)
        self._noise: dict[int, tuple[float, float]] = {}  # n_averaged -> (sigma, variance)
        self.reset()

    #: Whether :meth:`step` runs in the C++ core (False: the Python methods, the oracle).
    native_step = True

    def reset(self) -> None:
        """Forget everything learnt: faults, baselines, statistics."""
        # in the core: the faulty gratings (the declared dead), the previous sample, the
        # repeats, the common-mode baseline per segment (level m, trend m per step, steps
        # followed, the warm-up line's sums: count, Σt, Σt², Σc, Σtc), the likelihood ratios'
        # sums (A, C) per memory (the window, this sample), the sample count
        self._state.reset()
        self.faults: dict[int, GratingFault] = {}
        self._synced = 0  # the core's faults already in self.faults

    def _reset_statistics(self) -> None:
        self._A[...] = 0.0
        self._C[...] = 0.0

    @property
    def samples(self) -> int:
        """Steps since construction or :meth:`reset`."""
        return self._state.samples

    @samples.setter
    def samples(self, n: int) -> None:
        self._state.samples = n

    @property
    def _previous(self) -> list | None:
        """The previous sample's 9 shifts (m), None before the first."""
        return self._state.previous.tolist() if self._state.has_previous else None

    @_previous.setter
    def _previous(self, values) -> None:
        self._state.has_previous = values is not None
        if values is not None:
            self._state.previous[:] = values

    @property
    def faulty_gratings(self) -> np.ndarray:
        """(9,) bool: declared dead at construction or found faulty."""
        return self._faulty.copy()

    @property
    def statistics(self) -> np.ndarray:
        """(9,) the current likelihood ratio of a bias on each grating, the larger of the
        two memories (0 where faulty)."""
        return self._ratio().max(axis=0)

    def _ratio(self) -> np.ndarray:
        """(2, 9) the likelihood ratios per memory (the window, this sample) and grating."""
        C = self._C  # A² / C where C > 0, else 0 (no errstate: the division skips C = 0)
        g = np.divide(self._A * self._A, C, out=np.zeros((2, GRATINGS)), where=C > 0.0)
        g[:, self._faulty] = 0.0
        return g

    # ---- one step --------------------------------------------------------------------------
    def step(self, shifts, q, n_averaged: int = 1) -> ForceEstimate:
        """The estimate of one sample: shifts (9,) m (interrogator order; NaN/inf flagged),
        joints q (7,) m, rad; ``n_averaged`` interrogator samples averaged in this one.

        One call into the C++ core (arrays of 9 and 7 floats and an ``n_averaged`` seen
        before go straight to it); other input is checked first, the checks naming the bad
        field."""
        noise = self._noise.get(n_averaged) if type(n_averaged) is int else None
        if noise is not None and self._native:
            e = self._step_core(shifts, q, *noise)
            if e is not None:
                return e
        # the checks (in this order) name the bad field
        x = _shifts(shifts)
        if len(x) != 1:
            raise ValueError(f"shifts: expected one sample, (9,) (got {len(x)} rows)")
        x = x[0]
        q = checks.vector("q", q, 7)
        est = self.estimator
        sigma = max(est.params.averaged_noise_std(n_averaged), SIGMA_FLOOR)
        variance = est._variance(n_averaged, sigma)
        self._noise[int(n_averaged)] = (sigma, variance)
        if self._native:
            return self._step_core(x, q, sigma, variance)  # checked: the core takes them
        self._time_checks(x.tolist())
        return self._step_python(x, q, sigma, variance)

    def _step_core(self, x, q, sigma: float, variance: float) -> ForceEstimate | None:
        """The step in the core; None (nothing done) if x, q are not arrays of 9 and 7
        numbers with q finite."""
        values, flags = np.empty(VALUES), np.empty(1 + GRATINGS, dtype=bool)
        try:
            status = _core.fbg_monitor_step(self._state, self.estimator._core, self._core,
                                            values, flags, x, q, sigma, variance)
        except TypeError:
            return None
        if self._state.faults > self._synced:
            self._sync()
        if status >= 0:
            e = object.__new__(OneSampleEstimate)
            e.__dict__.update(_values=values, _flags=flags, _status=status)
            return e
        if status == -1:  # q not finite
            return None
        # the core's evidence refused the sample after the time checks: numpy's, in Python
        return self._step_python(x, q, sigma, variance)

    def _sync(self) -> None:
        """The faults the core declared, into :attr:`faults` (in their order)."""
        st = self._state
        for i in range(self._synced, st.faults):
            k, kind, sample, statistic = st.fault(i)
            self.faults[k] = GratingFault(k, _KINDS[kind], sample, statistic)
        self._synced = st.faults

    def _step_python(self, x, q, sigma: float, variance: float) -> ForceEstimate:
        """The step after its time checks, in Python (the oracle of the core's)."""
        est = self.estimator
        known = len(self.faults)
        e = est.estimate_one(x, q, variance, dead_bits(self._faulty))
        if not e._status & _OUT_OF_LIMITS:  # outside the model does not hold: no evidence
            bad = e.bad_gratings[0] | self._faulty
            if not bad.all():
                self._evidence(x, q, sigma, bad)
            if len(self.faults) > known:  # found in this sample: its outputs go too
                e = est.estimate_one(x, q, variance, dead_bits(self._faulty))
        self.samples += 1
        self._mark(e)
        return e

    def _time_checks(self, values: list) -> None:
        """Dead (exactly 0.0) and stuck (the same value ``stuck_samples`` steps running)."""
        previous, band = self._previous, self.estimator.params.saturation
        for k, v in enumerate(values):
            if self._faulty[k] or not abs(v) < band:  # NaN and saturation: flagged per sample
                self._repeats[k] = 0
                continue
            if v == 0.0:
                self._declare([k], "dead", 0.0)
                continue
            if previous is not None and v == previous[k]:
                self._repeats[k] += 1
                if self._repeats[k] + 1 >= self.stuck_samples:
                    self._declare([k], "stuck", 0.0)
            else:
                self._repeats[k] = 0
        self._previous = values

    def _model(self, columns) -> np.ndarray:
        """H (9, 8): the shifts (m, bias removed) from θ = (tip force in S (3), lateral sclera
        force in S (2) N, common mode of segments I, II, III (m)) at this configuration."""
        (p0, p1, p2), d = columns.p, columns.dist
        H = np.zeros((GRATINGS, 8))
        for j, a in enumerate(self._a):
            P2 = p2 + a
            # dM/dθ (rows M_x, M_y): the tip force's moment, the sclera's where it loads
            Mx = [0.0, -P2, p1, 0.0, 0.0]
            My = [P2, 0.0, -p0, 0.0, 0.0]
            if a > d:
                Mx[4] = -(a - d)
                My[3] = a - d
            load = ([v / self._lever_I for v in My], [-v / self._lever_I for v in Mx]) \
                if j == 0 else (Mx, My)
            rows = list(SEGMENT_GRATINGS[j])
            H[rows, :5] = self._K[j] @ np.array(load)
            H[rows, 5 + j] = 1.0
        return H

    def _evidence(self, x, q, sigma: float, bad: np.ndarray) -> None:
        """Update the likelihood ratios with this sample and declare a fault if one passes.
        The evidence in the C++ core (~10 µs, numpy's :meth:`evidence_numpy` ~0.4 ms: the
        same numbers to round-off, see tests/force/test_monitor_core.py)."""
        seen = self._seen
        warm = sum(1 << j for j in range(3) if seen[j] >= self.warmup)
        pred = (self._level + self._trend).tolist()
        n_eff = np.minimum(seen, self.baseline).tolist()
        out = self._out
        if _core.fbg_monitor_evidence(self.estimator._core, self._core, out, x, q, sigma,
                                      dead_bits(bad), warm, *pred, *n_eff):
            good = ~bad
            self._update(good, out[:9][good], out[9:18][good], out[18:21],
                         [j for j in range(3) if out[21 + j]])
        else:  # the common modes' covariance not positive definite: numpy says so
            self._update(~bad, *self.evidence_numpy(
                x, self.estimator.kinematics.columns_one(q), sigma, bad))

    def evidence_numpy(self, x, columns, sigma: float, bad: np.ndarray):
        """The evidence of one sample on numpy, given its geometry ``columns``: per good
        grating the increments of the likelihood ratio's sums (its signature's product with
        the evidence, its squared norm), the common modes c (3,) m, the usable segments. The
        oracle of the core's."""
        good = ~bad
        H = self._model(columns)
        H[:, :5] /= sigma             # whitened: readings in noise std, common modes too
        Hg = H[good]
        xg = (x - self._bias)[good] / sigma
        U, S, Vt = np.linalg.svd(Hg, full_matrices=True)
        rank = int(np.sum(S > S[0] * 1e-9))
        # parity: the left null space of H (noise only if the model holds)
        N = U[:, rank:]
        z_parts = [N.T @ xg]
        sig_parts = [N]               # (good, m): row i = grating i's signature
        # common modes: the estimate c = (H⁺ x)[5:], its covariance, against the baseline
        V, Sr = Vt[:rank].T, S[:rank]
        pinv = (V / Sr) @ U[:, :rank].T           # (8, good)
        G = pinv[5:]                              # (3, good): c (σ units) per grating
        cov = (V[5:] / Sr) @ (V[5:] / Sr).T
        c = G @ xg * sigma                        # m
        seg_bad = [bool(bad[list(g)].any()) for g in SEGMENT_GRATINGS]
        usable = [j for j in range(3) if not seg_bad[j] and cov[j, j] > 0.0]
        ready = [j for j in usable if self._seen[j] >= self.warmup]
        if ready:
            pred = self._level[ready] + self._trend[ready]
            # the baseline's own uncertainty: a line through min(seen, baseline) samples
            # predicts the next one with about 4/n of a sample's variance
            n_eff = np.minimum(self._seen[ready], self.baseline)
            C = cov[np.ix_(ready, ready)] * (1.0 + np.diag(4.0 / n_eff))
            L = np.linalg.cholesky(C)
            z_parts.append(np.linalg.solve(L, (c[ready] - pred) / sigma))
            sig_parts.append(np.linalg.solve(L, G[ready]).T)
        z = np.concatenate(z_parts)
        signatures = np.hstack(sig_parts)        # (good, dims)
        return signatures @ z, np.einsum("ij,ij->i", signatures, signatures), c, usable

    def _update(self, good, dA, dC, c, usable: list) -> None:
        """The likelihood ratios' sums forget and take this sample's increments; the
        baselines follow; a ratio past the threshold declares its gratings."""
        # a grating the model cannot test here (no redundancy: its signature is zero but for
        # round-off, e.g. the last two of a segment with a dead one) gains no evidence; else
        # the ratio of two round-off numbers would be its statistic
        untestable = dC < SIGNATURE_FLOOR
        if untestable.any():
            dA, dC = np.where(untestable, 0.0, dA), np.where(untestable, 0.0, dC)
        lam = self._lam
        self._A[1] = self._C[1] = 0.0  # this sample alone: a grating not tested now has none
        self._A[:, good] = lam * self._A[:, good] + dA
        self._C[:, good] = lam * lam * self._C[:, good] + dC
        ratios = self._ratio()
        ratio = ratios[0]
        # a segment whose gratings look suspect in the window's memory holds its baseline
        # (level and trend go on as predicted): learning from a fault would absorb it before
        # it is declared
        # (segment j's gratings are j, 3 + j, 6 + j: column j of the 3 x 3)
        suspect = (ratio.reshape(3, 3).max(axis=0) > self.threshold / 2.0).tolist()
        self._follow(c, usable, suspect)
        memory, k = np.unravel_index(int(np.argmax(ratios)), ratios.shape)
        top = float(ratios[memory, k])
        if top > self.threshold:
            # sqrt(G_k) is the evidence's projection on grating k's signature in noise std:
            # the gratings within ``isolation`` std of the best, in the memory that passed,
            # could all explain it
            candidates = np.flatnonzero(np.sqrt(ratios[memory])
                                        >= math.sqrt(top) - self.isolation)
            self._declare(candidates.tolist(), "inconsistent", top)

    def _follow(self, c: np.ndarray, usable: list, suspect: list) -> None:
        """The common-mode baseline per segment: over the first ``warmup`` samples a
        least-squares line; then double exponential smoothing (Brown's, discount ω: level gain
        1 - ω², trend gain (1 - ω)², over ~``baseline`` samples), its trend limited to
        ``temperature_rate``: ramps up to that rate are followed without lag, a step or a
        faster ramp leaves an innovation."""
        w = self.discount
        for j in usable:
            n = self._seen[j]
            if n < self.warmup:  # the line through the samples so far, at the next sample
                s = self._sums[j]
                s += (1.0, n, n * n, c[j], n * c[j])
                m, t1, t2, y, ty = s
                den = m * t2 - t1 * t1
                slope = (m * ty - t1 * y) / den if den > 0.0 else 0.0
                slope = min(max(slope, -self.max_trend), self.max_trend)
                self._level[j] = (y - slope * t1) / m + slope * n
                self._trend[j] = slope
            else:
                pred = self._level[j] + self._trend[j]
                v = 0.0 if suspect[j] else c[j] - pred
                self._level[j] = pred + (1.0 - w * w) * v
                t = self._trend[j] + (1.0 - w) ** 2 * v
                self._trend[j] = min(max(t, -self.max_trend), self.max_trend)
            self._seen[j] = n + 1

    def _declare(self, gratings: list, kind: str, statistic: float) -> None:
        for k in gratings:
            if not self._faulty[k]:
                self._faulty[k] = True
                self.faults[k] = GratingFault(k, kind, self.samples, statistic)
                j = _SEGMENT[k]
                self._seen[j] = 0  # its segment's common mode is unknown now
                self._sums[j] = 0.0
        self._reset_statistics()  # the evidence so far was the fault's

    def _mark(self, e: ForceEstimate) -> None:
        """GRATING_FAULT on the estimate when a fault found by the monitor is in it."""
        found = self._faulty & ~self.declared_dead
        if found.any():
            e.status[0] |= _GRATING_FAULT
            e.bad_gratings[0] |= found


class PythonStepMonitor(ForceMonitor):
    """:class:`ForceMonitor` with its step in Python (the path before the C++ core's): the
    same numbers; kept as an oracle and as the benchmark's baseline."""

    native_step = False
