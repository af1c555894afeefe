"""A simulated surgeon for the cooperative mode: the hand on the handle, its tremor, its
sideways push, and a load on the eye.

**The hand.** The surgeon watches the tip and pulls the handle so that the tip follows the
intended path p*(t) (a standard trajectory's reference). A tool that pivots about the port moves
its tip across the shaft opposite to its handle, by the lever ratio r / L (r: pivot to tip, L:
pivot to handle, both along the shaft), and along the shaft with it. So the hand's spring-damper
acts on the handle displacement that would put the tip where the surgeon wants it:

    dh = -(L / r) P_perp e + P_par e,    e = p* + tremor - p_tip      (P: across / along u)
    F_hand = stiffness * dh + damping * d(dh)/dt

The tip's direction the surgeon steers with the handle joystick: deflections proportional to
the snake rates (through the tip Jacobian's snake columns) that turn the tip toward the intended
direction at ``direction_gain``, clipped to [-1, 1].

**Tremor.** Physiological tremor in the 8-12 Hz band: band-limited Gaussian noise (flat
spectrum in the band, zero outside) of ``tremor_rms`` per axis at the tip, added to the target
the hand aims at, i.e. the tremor the tip would have if the hand held the tool freely (the hand's
own tremor is that times the lever, L / r, across the shaft). The default 50 um RMS per axis is
an assumption inside the range the literature reports for surgeons' tool-tip tremor
(docs/control.md, "The simulated surgeon").

**A badly pivoting hand.** From ``side_push_start`` the hand also pushes the handle sideways by
``side_push`` N across the shaft with the moment that makes it a translation of the tool rather
than a pivot (its moment about the port is zero): it would push the shaft sideways through the
sclera. The RCM holds the tool; the cooperative status names ``rcm``.

**A load on the eye.** From ``eye_push_start`` a sideways force on the eye wall at the port,
raised over ``eye_push_ramp`` s (a cosine ramp) to ``eye_push`` N and held: the load on the
sclera of the surgeon's other instrument turning the eye, or of a hand pressing on it. With the
eye free to turn (``SimOptions.eye_rotation``) the port moves; a tool held at a fixed pivot then
strains the sclera.

Units SI: m, s, N, N·m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..control.bodies import TOOL_FRAME
from ..control.cooperative import cross
from ..model.fields import ParameterError, check_number

#: The physiological tremor band (Hz).
TREMOR_BAND = (8.0, 12.0)


@dataclass(frozen=True)
class SurgeonParams:
    """The simulated surgeon's numbers (SI; see the module doc)."""

    stiffness: float = 5000.0
    damping: float = 20.0
    tremor_rms: float = 50e-6
    direction_gain: float = 3.0
    side_push: float = 0.3
    side_push_start: float = 1.0
    side_push_direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    eye_push: float = 0.15
    eye_push_start: float = 1.0
    eye_push_ramp: float = 3.0
    eye_push_direction: tuple[float, float, float] = (0.0, 1.0, 0.0)

    def __post_init__(self):
        for name in ("stiffness", "direction_gain", "eye_push_ramp"):
            check_number(name, getattr(self, name), positive=True)
        for name in ("damping", "tremor_rms", "side_push", "side_push_start", "eye_push",
                     "eye_push_start"):
            check_number(name, getattr(self, name), nonnegative=True)
        for name in ("side_push_direction", "eye_push_direction"):
            v = getattr(self, name)
            if len(v) != 3 or not all(math.isfinite(x) for x in v) or \
                    math.hypot(*v) < 1e-9:
                raise ParameterError(name, "expected a non-zero finite 3-vector", v)


def tremor(duration: float, dt: float, rms: float, rng: np.random.Generator,
           band=TREMOR_BAND) -> tuple[np.ndarray, np.ndarray]:
    """Band-limited tremor ``(x, xdot)`` (N, 3) over ``duration`` s at ``dt``: Gaussian, flat
    spectrum in ``band`` (Hz), zero outside, ``rms`` (m) per axis; its exact derivative."""
    n = int(round(duration / dt)) + 2
    freqs = np.fft.rfftfreq(n, dt)
    inside = (freqs >= band[0]) & (freqs <= band[1])
    spectrum = (rng.standard_normal((3, len(freqs))) + 1j * rng.standard_normal((3, len(freqs))))
    spectrum[:, ~inside] = 0.0
    x = np.fft.irfft(spectrum, n, axis=1)
    scale = rms / np.sqrt(np.mean(x ** 2, axis=1, keepdims=True))
    x *= scale
    xdot = np.fft.irfft(spectrum * (2j * np.pi * freqs) * scale, n, axis=1)
    return x.T, xdot.T


class Surgeon:
    """The simulated surgeon following ``trajectory`` on ``robot`` (mutable: its tremor
    draw). ``hand(state)`` -> ``(force_in_base, torque_in_base, joystick)`` at the handle
    sensor's origin (the tool frame S0's); ``eye_force(t)`` the load on the eye (N, base)."""

    def __init__(self, robot, trajectory, params: SurgeonParams | None = None, *,
                 duration: float | None = None, dt: float = 1e-3, seed: int = 0,
                 joystick_rate: float = 0.3):
        self.robot = robot
        self.trajectory = trajectory
        self.params = SurgeonParams() if params is None else params
        self.dt = dt
        self.joystick_rate = joystick_rate
        duration = trajectory.duration + 1.0 if duration is None else duration
        rng = np.random.default_rng((seed, 0x7E33))
        self.tremor, self.tremor_rate = tremor(duration, dt, self.params.tremor_rms, rng)
        self._centre = np.array(robot.eye.centre_in_base)
        self._trocar = np.array(robot.eye.instrument_trocar_in_base)
        p = self.params
        self._side = np.array(p.side_push_direction) / np.linalg.norm(p.side_push_direction)
        self._eye = np.array(p.eye_push_direction) / np.linalg.norm(p.eye_push_direction)

    def intended(self, t: float):
        """The intended tip target at t (a :class:`TipTarget`, in E)."""
        return self.trajectory.target(min(t, self.trajectory.duration))

    def tremor_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        k = min(int(round(t / self.dt)), len(self.tremor) - 1)
        return self.tremor[k], self.tremor_rate[k]

    def hand(self, state) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = self.params
        q = np.asarray(state.q, dtype=float)
        frames = self.robot.link_frames(q)
        tool = frames[TOOL_FRAME]
        handle, u = tool[:3, 3], tool[:3, 2]
        tip, direction = frames[-1][:3, 3], frames[-1][:3, 2]
        J = self.robot.jacobian(q)
        v_tip = J[:3] @ np.asarray(state.qd, dtype=float)
        target = self.intended(state.t)
        shake, shake_rate = self.tremor_at(state.t)
        want = target.position_in_eye + self._centre + shake
        e = want - tip
        e_dot = target.velocity_in_eye + shake_rate - v_tip
        foot = handle + float((self._trocar - handle) @ u) * u
        lever = float(np.linalg.norm(foot - handle)) / max(float((tip - foot) @ u), 1e-3)

        def handle_move(x):
            along = float(x @ u) * u
            return along - lever * (x - along)

        force = p.stiffness * handle_move(e) + p.damping * handle_move(e_dot)
        torque = np.zeros(3)
        if state.t >= p.side_push_start and p.side_push > 0.0:
            side = self._side - float(self._side @ u) * u
            n = float(np.linalg.norm(side))
            if n > 1e-9:
                push = p.side_push * side / n
                force = force + push
                torque = cross(foot - handle, push)  # no moment about the port: a translation
        joystick = np.zeros(2)
        if target.direction_in_eye is not None:
            turn = p.direction_gain * cross(direction, target.direction_in_eye)
            rates = np.linalg.lstsq(J[3:, 5:7], turn, rcond=None)[0]
            joystick = np.clip(rates / self.joystick_rate, -1.0, 1.0)
        return force, torque, joystick

    def eye_force(self, t: float) -> np.ndarray:
        """The load on the eye wall at the port (N, base frame) at t."""
        p = self.params
        s = (t - p.eye_push_start) / p.eye_push_ramp
        if s <= 0.0 or p.eye_push == 0.0:
            return np.zeros(3)
        scale = 1.0 if s >= 1.0 else 0.5 - 0.5 * math.cos(math.pi * s)
        return p.eye_push * scale * self._eye
