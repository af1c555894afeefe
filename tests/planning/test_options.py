"""Options: documented defaults, validation naming the field, round trip through plain data."""

import pytest

from sheris import ParameterError, Robot
from sheris.planning import Planner, PlanningOptions, ValidityChecker, ValidityOptions


def test_defaults_are_si_and_consistent():
    v = ValidityOptions()
    p = PlanningOptions()
    assert v.lens_margin == 2e-4 and v.light_pipe_margin == 2e-4 and v.rcm_tolerance == 5e-5
    assert p.max_step == 2e-4 and p.max_step_angle == 0.05
    # nodes at most max_step apart keep at least margin - max_step / 2 between them
    assert v.lens_margin - p.max_step / 2 > 0 and v.light_pipe_margin - p.max_step / 2 > 0
    assert p.validity == v


def test_retina_margin_defaults_to_the_robot_file():
    robot = Robot.reference()
    assert ValidityChecker(robot).inner_radius == pytest.approx(
        robot.eye.radius - robot.eye.retina_margin)
    c = ValidityChecker(robot, ValidityOptions(retina_margin=0.001))
    assert c.inner_radius == pytest.approx(robot.eye.radius - 0.001)


@pytest.mark.parametrize("field, value", [
    ("lens_margin", -1e-4), ("light_pipe_margin", float("nan")), ("rcm_tolerance", 0.0),
    ("sight_exclusion", "1mm"), ("retina_margin", -0.1), ("joint_tolerance", True),
    ("refine_band", float("inf")),
])
def test_bad_validity_option_names_the_field(field, value):
    with pytest.raises(ParameterError, match=f"ValidityOptions.{field}"):
        ValidityOptions(**{field: value})


@pytest.mark.parametrize("field, value", [
    ("max_step", 0.0), ("max_step_angle", -0.1), ("length_scale", float("nan")),
    ("dist_max", -0.01), ("roadmap_nodes", 1), ("neighbours", 2.5), ("query_neighbours", 0),
    ("simplify", "yes"), ("validity", {"lens_margin": 1e-4}),
])
def test_bad_planning_option_names_the_field(field, value):
    with pytest.raises(ParameterError, match=f"PlanningOptions.{field}"):
        PlanningOptions(**{field: value})


def test_round_trip_and_unknown_keys():
    p = PlanningOptions(max_step=1e-4, roadmap_nodes=50, validity=ValidityOptions(lens_margin=3e-4))
    assert PlanningOptions.from_dict(p.to_dict()) == p
    with pytest.raises(ParameterError, match="PlanningOptions.max_stepp"):
        PlanningOptions.from_dict({"max_stepp": 1e-4})
    with pytest.raises(ParameterError, match="ValidityOptions.lens"):
        PlanningOptions.from_dict({"validity": {"lens": 1e-4}})


def test_checker_rejects_other_options():
    with pytest.raises(ValueError, match="options"):
        ValidityChecker(Robot.reference(), {"lens_margin": 1e-4})
    for empty in ({}, 0, ""):  # not taken for "no options"
        with pytest.raises(ValueError, match="options: expected ValidityOptions"):
            ValidityChecker(Robot.reference(), empty)
        with pytest.raises(ValueError, match="options: expected PlanningOptions"):
            Planner(Robot.reference(), empty)
