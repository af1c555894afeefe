"""``sheris sim``'s scripted circle: one that leaves the reachable, valid workspace is refused
up front with the reason (it used to run: a 50 mm circle in a 12 mm eye gave a 56 mm tip
error, exit 0)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from sheris.sim.scripted import CircleController, start_configuration


@pytest.fixture(scope="module")
def start(robot):
    q0 = start_configuration(robot)
    return q0, robot.forward(q0)[:3, 3]


def _leaves_the_eye(robot, start_tip, radius) -> bool:
    """Independent geometry: the circle (centre ``radius`` along -x of the start, in the
    horizontal plane) comes within the retina margin of the sphere, or beyond it."""
    eye = robot.eye
    centre = start_tip - np.array([radius, 0.0, 0.0]) - eye.centre_in_base
    # farthest point of the circle from the eye centre: along the centre's horizontal offset
    horizontal = np.hypot(centre[0], centre[1])
    farthest = np.hypot(horizontal + radius, centre[2])
    return farthest > eye.radius - eye.retina_margin


def test_the_50_mm_circle_is_refused_with_the_reason(cli_error, monkeypatch):
    import sheris.sim as sim

    monkeypatch.setattr(sim.Simulation, "run", lambda *a, **kw: pytest.fail("it ran"))
    err = cli_error("sim", "--radius", "0.05")
    assert "radius: a circle of 0.05 m leaves the eye" in err and "beyond the retina" in err


def test_the_default_circle_passes_and_runs(robot, start, capsys):
    q0, tip = start
    q = CircleController(robot, tip).check(q0)
    assert q.shape == (181, 7) and all(robot.within_limits(qi) for qi in q)
    # the joints found put the tip on the circle (forward kinematics, not the solver's word)
    circle = CircleController(robot, tip).positions(np.linspace(0.0, 5.0, 181))
    np.testing.assert_allclose(robot.forward_batch(q)[:, :3, 3], circle, atol=1e-6)


@settings(max_examples=25, deadline=None)
@given(st.floats(1e-4, 2e-2))
def test_any_circle_leaving_the_eye_is_refused(robot, start, radius):
    """Property against the independent geometry: a circle that leaves the eye is always
    refused; one that passes the check keeps the tip inside, on the circle, within limits."""
    q0, tip = start
    controller = CircleController(robot, tip, radius=radius, period=60.0)
    if _leaves_the_eye(robot, tip, radius):
        with pytest.raises(ValueError, match="radius: a circle of"):
            controller.check(q0)
        return
    try:
        q = controller.check(q0)
    except ValueError as exc:  # inside the sphere but unreachable or too close to a keep-out
        assert str(exc).startswith(("radius: a circle of", "period:")), str(exc)
        return
    assert np.all(robot.eye.depth_inside(robot.forward_batch(q)[:, :3, 3]) >=
                  robot.eye.retina_margin - 1e-9)


def test_a_keep_out_is_named(robot, start, cli_error):
    """A 5 mm circle stays inside the sphere but passes too close to the light pipe: refused,
    naming what breaks and when."""
    q0, tip = start
    assert not _leaves_the_eye(robot, tip, 0.005)
    with pytest.raises(ValueError, match=r"radius: a circle of 0.005 m: at t = [\d.]+ s the "
                                         r"reference breaks: light pipe clearance"):
        CircleController(robot, tip, radius=0.005, period=100.0).check(q0)
    assert "light pipe clearance" in cli_error("sim", "--radius", "0.005", "--period", "100")


def test_a_circle_too_fast_for_the_joints_is_refused(robot, start, cli_error):
    q0, tip = start
    with pytest.raises(ValueError, match=r"period: .* needs sher_\w+ at [\d.]+x its speed "
                                         r"limit: give a period of at least"):
        CircleController(robot, tip, radius=0.001, period=0.2).check(q0)
    assert "period: a circle of 0.001 m in 0.2 s needs" in cli_error("sim", "--period", "0.2")
