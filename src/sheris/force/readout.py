"""The FBG sensor and the force estimate of one sample in one call: :class:`OneSampleReadout`.

For a loop that senses and estimates one sample per cycle (a 1 kHz simulation or bench): the
forward model's 9 shifts and their estimate are one call into the C++ core, the shaft's
geometry computed once for both, into buffers made once. The fields are views of those
buffers, rewritten by every call: copy what you keep. The numbers are those of
``FbgSensor.wavelength_shifts`` and ``ForceEstimator.estimate`` of the same sample, bit for
bit (tests/force/test_readout.py), and so those of the numpy batch path.
"""

from __future__ import annotations

import numpy as np

from .. import _core
from ..kinematics import checks
from .estimator import ForceEstimate, ForceEstimator, OneSampleEstimate
from .sensor import FbgSensor, _one_per_segment

_read = _core.fbg_read


class OneSampleReadout:
    """The sensor and the estimator of one sample, per call.

    Args:
        sensor: the :class:`~sheris.force.sensor.FbgSensor`.
        estimator: the :class:`~sheris.force.estimator.ForceEstimator` (the same robot).
        n_averaged: each sample is the mean of that many interrogator samples (the
            estimator's noise model).

    Attributes (views, rewritten by each call):
        shifts: (9,) m, the sample's shifts after the noise and the band edge.
        tip_force_in_tip, tip_force_std_in_tip, lever_direction_in_tip, sclera_force_in_base,
            sclera_force_std_in_base, contact_point_in_base: (3,) N, N, unit, N, N, m.
        axial_std, insertion_depth, insertion_depth_std, locating_force,
            kinematic_insertion_depth: (1,) N, m, m, N, m.
        axial_observable: (1,) bool; bad_gratings: (9,) bool.
        status: the last call's status bits (int; see :class:`~sheris.force.status.Status`).
    """

    def __init__(self, sensor: FbgSensor, estimator: ForceEstimator, *, n_averaged: int = 1):
        if not isinstance(sensor, FbgSensor):
            raise ValueError(f"sensor: expected an FbgSensor (got {type(sensor)!r})")
        if not isinstance(estimator, ForceEstimator):
            raise ValueError(f"estimator: expected a ForceEstimator (got {type(estimator)!r})")
        self.sensor, self.estimator = sensor, estimator
        sigma = estimator._sigma(n_averaged)  # checks n_averaged
        self._variance = estimator._variance(n_averaged, sigma)
        self._core = core = _core.FbgReadout(sensor._core, estimator._core)
        core.variance = self._variance
        self.shifts = core.shifts
        v, f = self._values, self._flags = core.values, core.flags
        self.tip_force_in_tip, self.tip_force_std_in_tip = v[0:3], v[3:6]
        self.lever_direction_in_tip, self.sclera_force_in_base = v[6:9], v[9:12]
        self.sclera_force_std_in_base, self.contact_point_in_base = v[12:15], v[15:18]
        self.axial_std, self.insertion_depth, self.insertion_depth_std = v[18:19], v[19:20], \
            v[20:21]
        self.locating_force, self.kinematic_insertion_depth = v[21:22], v[22:23]
        self.axial_observable, self.bad_gratings = f[0:1], f[1:]
        self.status = 0

    def __call__(self, q, tip_force_in_tip, sclera_force_in_base, *,
                 temperature_change=0.0, noise=None) -> int:
        """Sense and estimate one sample: joints q (7,) m, rad; the tip force (3,) N in T; the
        sclera force (3,) N in B; ``temperature_change`` (K) a number or one per segment (3,);
        ``noise`` (9,) m added to the shifts before the band edge (None: noise-free). Returns
        the status; ``ValueError`` names a bad field (nothing is written then)."""
        t = temperature_change
        if noise is None:  # float64 arrays and a float temperature change: one lean core call
            try:
                status = _read(self._core, q, tip_force_in_tip, sclera_force_in_base, t)
            except TypeError:  # None for an argument: the checks name it
                status = -2
        elif type(t) is float and t - t == 0.0:
            # 9 finite numbers (the core would read a bool array as numbers, and NaN as noise)
            noise = checks.vector("noise", noise, 9)
            try:  # arrays of 7, 3, 3 and 9 finite numbers straight to the core
                status = _core.fbg_readout(self._core, q, tip_force_in_tip,
                                           sclera_force_in_base, self._variance, 0, t, t, t,
                                           noise)
            except TypeError:
                status = -1
        else:
            status = -1
        if status >= 0:
            self.status = status
            return status
        # the checks (the sensor's, in its order) name the bad field
        q = checks.vector("q", q, 7)
        f_tip = checks.vector("tip_force_in_tip", tip_force_in_tip, 3)
        f_sclera = checks.vector("sclera_force_in_base", sclera_force_in_base, 3)
        dT = _one_per_segment("temperature_change", temperature_change)
        if noise is not None:
            noise = np.ascontiguousarray(checks.vector("noise", noise, 9))
        self.status = _core.fbg_readout(self._core, q, f_tip, f_sclera, self._variance, 0, *dT,
                                        noise)
        return self.status

    def estimate(self) -> ForceEstimate:
        """The last sample's estimate as a :class:`~sheris.force.estimator.ForceEstimate`
        (N = 1) of its own arrays (a copy of the buffers)."""
        e = object.__new__(OneSampleEstimate)
        e.__dict__.update(_values=self._values.copy(), _flags=self._flags.copy(),
                          _status=self.status)
        return e
