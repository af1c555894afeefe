"""The one tip-target type of the API: validated and normalised by its constructor, shared by
planning and control; readable reprs of targets and plans."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import sheris.control
import sheris.planning
from sheris.kinematics.target import TipTarget

finite = st.floats(-1e3, 1e3, allow_nan=False)
vec = st.lists(finite, min_size=3, max_size=3)


def test_one_type_for_planning_and_control():
    assert sheris.planning.TipTarget is sheris.control.TipTarget is TipTarget


@settings(max_examples=200, deadline=None)
@given(vec, vec)
def test_constructor_normalises_lists(p, d):
    if np.linalg.norm(d) < 1e-9:
        with pytest.raises(ValueError, match="direction_in_eye: must not be zero"):
            TipTarget(p, d)
        return
    t = TipTarget(p, d)  # plain lists, plain constructor
    assert isinstance(t.position_in_eye, np.ndarray) and t.position_in_eye.shape == (3,)
    assert np.array_equal(t.position_in_eye, np.asarray(p, dtype=float))
    # independent oracle: the direction is d scaled to unit length, same sense
    assert abs(np.linalg.norm(t.direction_in_eye) - 1.0) < 1e-12
    assert np.allclose(t.direction_in_eye * np.linalg.norm(d), d, rtol=1e-9, atol=1e-9)
    assert not t.velocity_in_eye.any() and not t.angular_velocity_in_eye.any()


@pytest.mark.parametrize("field, args, match", [
    ("position", ([0, np.nan, 0],), "position_in_eye: must be finite"),
    ("position", ([0, 0],), r"position_in_eye: expected shape \(3,\)"),
    ("position", ("abc",), "position_in_eye"),
    ("direction", ([0, 0, 0], [0, 0, 0]), "direction_in_eye: must not be zero"),
    ("direction", ([0, 0, 0], [0, np.inf, 1]), "direction_in_eye: must be finite"),
    ("velocity", ([0, 0, 0], None, [1, 2]), "velocity_in_eye"),
    ("angular", ([0, 0, 0], None, None, [np.nan] * 3), "angular_velocity_in_eye"),
])
def test_bad_fields_are_named(field, args, match):
    with pytest.raises(ValueError, match=match):
        TipTarget(*args)
    with pytest.raises(ValueError, match=match):
        TipTarget.make(*args)


def test_the_callers_arrays_are_neither_aliased_nor_frozen():
    p = np.array([0.001, 0.0, -0.01])
    t = TipTarget(p, [0, 0, -1])
    p[0] = 1.0
    assert p.flags.writeable and t.position_in_eye[0] == 0.001
    with pytest.raises(ValueError):
        t.position_in_eye[0] = 2.0  # read-only: a frozen target stays what it was checked as


def test_reprs_are_short():
    t = TipTarget([0.0, 0.0, -0.01], [0.2, 0.0, -1.0], velocity_in_eye=[1e-3, 0, 0])
    assert repr(t) == ("TipTarget(position_in_eye=[0, 0, -0.01], direction_in_eye=[0.196116, 0, "
                       "-0.980581], velocity_in_eye=[0.001, 0, 0])")
    assert repr(TipTarget([0, 0, 0])) == "TipTarget(position_in_eye=[0, 0, 0], direction_in_eye=None)"


def test_plan_result_repr_summarises_arrays(robot, planner):
    from .conftest import LENS_BEHIND, LENS_FRONT

    res = planner.plan_eye(LENS_FRONT, LENS_BEHIND)
    text = repr(res)
    assert res.ok and "status='ok'" in text and "planner='PRM'" in text
    assert "array(" not in text and len(text.splitlines()) <= 12 and "tried linear" in text
