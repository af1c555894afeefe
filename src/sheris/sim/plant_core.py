"""``CorePlant``: :class:`~sheris.sim.plant.Plant`'s per-step work in the C++ core.

The same plant (the same numbers, bit for bit: ``tests/sim/test_plant_core.py`` runs both on
fuzzed command streams), as one call per physics step: :meth:`drive` reads the true joints and
the snake's load torques from the arrays given to :meth:`bind` (views of MuJoCo's data) and
writes MuJoCo's actuator velocities, with every buffer allocated once. The Python
:class:`~sheris.sim.plant.Plant` stays as the tests' oracle.
"""

from __future__ import annotations

import numpy as np

from .. import _core
from .plant import Plant


class CorePlant(Plant):
    """:class:`Plant` with :meth:`drive` and :meth:`measure` in the core; the parameters are
    read and validated as the Python plant reads them (``ParameterError`` naming the field)."""

    def __init__(self, params, robot, timestep: float):
        super().__init__(params, robot, timestep)
        p = params
        coefficients = (np.array(self._coefficients, dtype=float)
                        if p.actuators is not None else None)
        friction = (np.array(self._friction_terms, dtype=float)
                    if p.friction is not None else None)
        snake = (np.array([p.snake.backlash, p.snake.linear_weight, self._compliance])
                 if p.snake is not None else None)
        thresholds = list(p.snake.thresholds) if p.snake is not None else []
        weights = list(p.snake.weights) if p.snake is not None else []
        self._noise_std = None if self._noise is None else np.array(self._noise, dtype=float)
        self._core = _core.PlantCore(
            float(timestep), self._latency, self._delay, self._hold, *self._vmax_snake,
            coefficients, friction,
            snake, thresholds, weights,
            None if self._count is None else np.array(self._count, dtype=float),
            self._noise_std)
        self._q_seen, self._qd_seen = np.zeros(7), np.zeros(7)
        self._q_in, self._qd_in, self._ctrl = np.zeros(7), np.zeros(7), np.zeros(7)
        self.bind(self._q_in, self._qd_in, np.zeros(2), self._ctrl)  # until bound to MuJoCo

    def bind(self, q: np.ndarray, qd: np.ndarray, load: np.ndarray | None,
             ctrl: np.ndarray) -> None:
        """Point :meth:`step` at the true joints ``q``, ``qd`` (7,) (m, rad; views of MuJoCo's
        data), the bend joints' load torques ``load`` (2,) (N m; None: none) and the actuator
        velocities it writes, ``ctrl`` (7,). The arrays must stay alive and never move."""
        self._core.bind(q, qd, load, ctrl)
        self._bound = (q, qd, load, ctrl)

    def reset(self, q, qd, rng: np.random.Generator) -> None:
        """At rest at ``q`` (7,): no command pending, the plays relaxed, ``rng`` for the noise."""
        self._rng = rng
        if hasattr(self, "_core"):  # (not yet during Plant.__init__: the core starts at rest)
            self._core.reset(np.asarray(q, dtype=float))

    @property
    def motor(self) -> np.ndarray:
        """The snake's motor angles (yaw, pitch) (rad): the side the encoders see."""
        return np.array(self._core.motor)

    @property
    def gap(self) -> list:
        """The cables' gap, motor - bend (2,) (rad), after the latest step."""
        return self._core.gap

    def command(self, qd) -> None:
        """A new velocity command (7,) (m/s, rad/s), arriving ``latency`` from now."""
        self._core.command(np.asarray(qd, dtype=float))

    def step(self) -> None:
        """One physics step on the bound arrays (the actuator velocities into ``ctrl``)."""
        self._core.drive()

    def drive(self, q, qd, load=None) -> list:
        """:meth:`Plant.drive` through the core (copies in and out: for tests; the simulation
        binds MuJoCo's arrays and calls :meth:`step`)."""
        q_b, qd_b, load_b, ctrl = self._bound
        q_b[:] = q
        qd_b[:] = qd
        if load is not None:
            if load_b is None:
                raise ValueError("load: the plant was bound without a load array")
            load_b[:] = load
        self._core.drive()
        return ctrl.tolist()

    def measure(self, q=None, qd=None) -> tuple[np.ndarray, np.ndarray]:
        """The measured joints and velocities (7,) now (the true ones are the bound arrays;
        ``q``, ``qd`` are accepted for :class:`Plant`'s signature and must be those)."""
        q_b, qd_b, _, _ = self._bound
        if q is not None and q is not q_b:
            q_b[:] = q
        if qd is not None and qd is not qd_b:
            qd_b[:] = qd
        z = self._rng.standard_normal(7) if self._noise_std is not None else None
        q_seen, qd_seen = np.empty(7), np.empty(7)
        self._core.measure(z, q_seen, qd_seen)
        return q_seen, qd_seen
