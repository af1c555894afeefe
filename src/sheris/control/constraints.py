"""The controller's inequality constraints on the joint velocities, built in the C++ core.

Each constraint is linear in the joint velocities qd (7,): a row ``a . qd <= b``. Distance-like
constraints are vector-field inequalities: for a clearance h(q) that must stay >= h_safe,

    dh/dt = grad_h . J(q) qd >= -eta (h - h_safe)      i.e.  (-grad_h J) qd <= eta (h - h_safe),

so the approach speed toward a boundary shrinks in proportion to the distance left, and where
h < h_safe already the row demands a recovery at the rate eta (h_safe - h). Groups, in row order:

- ``rcm`` (8 rows): the RCM error vector e (trocar to the shaft line, perpendicular to the
  shaft) stays inside an octagon inscribed in the disc of radius ``rcm_tolerance``:
  ``n_k . de/dt <= rcm_eta (delta - n_k . e)`` for 8 unit vectors n_k across the shaft.
- ``retina`` (2 rows): the tip, and the deepest other point of the snake's axis, stay at least
  the eye's ``retina_margin`` inside the sphere.
- ``lens`` (4 rows): the shaft inside the eye (trocar to snake base) and the snake's three
  nearest rigid pieces keep ``lens_clearance`` between their surface and the lens (the exact
  signed distance to the ellipsoid, negative inside, minimised over each segment, see
  :mod:`.geometry`). A piece is the straight segment between two consecutive snake points
  (joint rotation points; the last one the last link with the tip): the clearance is held along
  the whole piece, not only at its ends. The row's gradient acts at the piece's closest point,
  whose velocity Jacobian is the blend of its ends' (a rigid piece).
- ``light_pipe`` (4 rows): the same parts keep ``light_pipe_clearance`` between their surface
  and the light pipe's (segment against the pipe's axis segment).

The lens and light-pipe rows keep :data:`KEEPOUT_TIGHTENING` more than the clearance: a row
predicts the distance to first order, and the error of that prediction over one cycle, e,
settles into a standing overshoot e / (eta dt) of the vector-field inequality; the tightening
absorbs it (docs/control.md, "How the clearances are measured").

The rows, the objective and the joint box of a cycle are built by one call of the core
(``_core.control_qp``, ``cpp/src/control_*.cpp``) from an immutable ``_core.ControlModel``
made here from the robot and the configuration.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .. import _core

GROUPS = ("rcm", "retina", "lens", "light_pipe")
GROUP_ROWS = (8, 2, 4, 4)
ROWS = int(sum(GROUP_ROWS))

#: Extra distance (m) the lens and light-pipe rows keep beyond their clearances: it covers the
#: standing overshoot e / (eta dt) of the rows' first-order prediction error e per cycle
#: (without it: 7-10 nm inside on a kinematic plant driven into the lens, 0.14 um at the
#: points in simulated held-out runs; docs/control.md).
KEEPOUT_TIGHTENING = 1e-6

#: Speed (m/s) that scales the QP's residuals to order one.
REFERENCE_SPEED = 1e-3
#: Slack (in units of REFERENCE_SPEED) above which a cycle counts as relaxed: well above the
#: solver's tolerance, far below any physical speed (1 nm/s).
RELAXED_SLACK = 1e-6


class Clearances(NamedTuple):
    """The state's distance to each boundary (m): ``rcm_error`` the trocar's distance to the
    shaft line; ``retina`` the smallest depth of the snake's axis inside the sphere; ``lens`` and
    ``light_pipe`` the smallest gap between the tool's surface and the keep-out, over the whole
    shaft inside the eye and every rigid piece of the snake (not only at its points; the lens
    value is the exact signed distance: negative is a penetration)."""

    rcm_error: float
    retina: float
    lens: float
    light_pipe: float


def core_params(robot, config) -> dict:
    """The numbers of ``_core.ControlModel``: the eye's keep-outs, the tool's radii and the
    configuration (SI units)."""
    eye = robot.eye
    params = {name: float(getattr(config, name)) for name in (
        "timestep", "position_gain", "direction_gain", "max_tip_speed", "max_tip_angular_speed",
        "direction_length", "damping", "posture_weight", "posture_gain", "rcm_weight",
        "rcm_gain", "rcm_tolerance", "rcm_eta", "retina_eta", "lens_eta", "light_pipe_eta",
        "lens_clearance", "light_pipe_clearance", "joint_margin", "joint_eta", "speed_fraction",
        "slack_weight")}
    params.update(
        eye_centre=np.array(eye.centre_in_base), eye_radius=float(eye.radius),
        retina_margin=float(eye.retina_margin), lens_centre=np.array(eye.lens_centre_in_base),
        lens_semi_axes=np.array(eye.lens_semi_axes),
        pipe_trocar=np.array(eye.light_pipe_trocar_in_base),
        pipe_tip=np.array(eye.light_pipe_tip_in_base), pipe_radius=float(eye.light_pipe_radius),
        shaft_radius=float(robot.params.tool.shaft_radius),
        snake_radius=float(robot.params.snake.radius),
        position_task=config.task == "position", keepout_tightening=KEEPOUT_TIGHTENING,
        reference_speed=REFERENCE_SPEED,
        relaxed_slack=RELAXED_SLACK)
    return params


class ConstraintModel:
    """The constraints of a robot under a configuration (immutable): ``core`` is the C++
    model the controller builds its QP with."""

    def __init__(self, robot, config):
        self.eye = robot.eye
        self.core = _core.ControlModel(robot.model, core_params(robot, config))

    def clearances(self, frames, e) -> Clearances:
        """The clearances of one configuration, from its link frames (as
        :meth:`~sheris.kinematics.Robot.link_frames`) and its RCM error vector e (m)."""
        frames = np.ascontiguousarray(frames, dtype=float)
        return Clearances(*_core.control_clearances(self.core, frames, np.asarray(e, float)))
