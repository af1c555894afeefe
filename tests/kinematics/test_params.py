"""Validation of the robot parameter file: every bad value is a ``ParameterError`` whose
message names the field and the offending value."""

from __future__ import annotations

import math

import pytest

from sheris import ParameterError, Robot
from sheris.model import params

# (id, [(old, new), ...] applied once each to the reference file, field, value in the message)
CASES = [
    ("missing-key", [("shaft_length = 0.060", "")], "tool.shaft_length", None),
    ("missing-section", [("[eye.lens]\ncentre = [0.0, 0.0, 0.007]          # in E\n"
                          "semi_axes = [0.0045, 0.0045, 0.0020]\n", "")], "eye.lens", None),
    ("wrong-type-number", [("lower = -0.050", 'lower = "low"')], "joints[0].lower", "'low'"),
    ("wrong-type-bool", [("velocity = 0.010", "velocity = true")], "joints[0].velocity",
     "True"),
    ("wrong-type-integer", [("joint_count = 12", "joint_count = 12.0")], "snake.joint_count",
     "12.0"),
    ("wrong-type-vector", [("instrument_trocar_in_base = [0.0, 0.0, -0.065]",
                            "instrument_trocar_in_base = [0.0, -0.065]")],
     "eye.instrument_trocar_in_base", "[0.0, -0.065]"),
    ("wrong-type-table", [("[tool]\nmount = { xyz = [0.0, 0.0, 0.0], rpy = [3.141592653589793, "
                           "0.0, 0.0] }", "[tool]\nmount = 3.0")], "tool.mount", "3.0"),
    ("non-finite-nan", [("rolling_radius = 0.00005", "rolling_radius = nan")],
     "snake.rolling_radius", "nan"),
    ("non-finite-inf", [("radius = 0.012", "radius = inf")], "eye.radius", "inf"),
    ("non-finite-vector", [("semi_axes = [0.0045, 0.0045, 0.0020]",
                            "semi_axes = [0.0045, -inf, 0.0020]")], "eye.lens.semi_axes[1]",
     "-inf"),
    ("lower-above-upper", [("lower = -0.050", "lower = 0.060")], "joints[0].lower", "0.06"),
    ("snake-lower-above-upper", [("[snake.yaw]\nname = \"snake_yaw\"\nlower = "
                                  "-0.7853981633974483", "[snake.yaw]\nname = \"snake_yaw\"\n"
                                  "lower = 0.9")], "snake.yaw.lower", "0.9"),
    ("negative-length", [("link_length = 0.00015", "link_length = -0.00015")],
     "snake.link_length", "-0.00015"),
    ("zero-shaft", [("shaft_length = 0.060", "shaft_length = 0.0")], "tool.shaft_length",
     "0.0"),
    ("negative-speed", [("velocity = 0.5", "velocity = -0.5")], "joints[3].velocity", "-0.5"),
    ("unknown-key", [("shaft_radius = 0.00045", "shaft_radius = 0.00045\ncolour = \"red\"")],
     "tool.colour", "'red'"),
    ("unknown-top-level", [('name = "sher_iris"', 'name = "sher_iris"\nspeed = 3')], "speed",
     "3"),
    ("unknown-origin-key", [("origin = { xyz = [0.0, 0.0, 0.0], rpy = [0.0, 0.0, 0.0] }",
                             "origin = { xyz = [0.0, 0.0, 0.0], rpy = [0.0, 0.0, 0.0], "
                             "quat = [1, 0, 0, 0] }")], "joints[0].origin.quat", "[1, 0, 0, 0]"),
    ("bad-format", [('format = "sheris.robot/1"', 'format = "sheris.robot/2"')], "format",
     "'sheris.robot/2'"),
    ("odd-joint-count", [("joint_count = 12", "joint_count = 11")], "snake.joint_count", "11"),
    ("non-unit-axis", [("axis = [1.0, 0.0, 0.0]", "axis = [1.0, 1.0, 0.0]")], "joints[0].axis",
     "[1.0, 1.0, 0.0]"),
    ("bad-joint-type", [('type = "revolute"', 'type = "spherical"')], "joints[3].type",
     "'spherical'"),
    ("sher-structure", [('type = "revolute"', 'type = "prismatic"')], "joints[3].type",
     "'prismatic'"),
    ("duplicate-name", [('name = "sher_y"', 'name = "sher_x"')], "joints.name", "'sher_x'"),
    ("trocar-polar", [("polar = 0.7908308327370451, azimuth = 0.5235987755982988",
                       "polar = 3.5, azimuth = 0.5235987755982988")],
     "eye.instrument_trocar.polar", "3.5"),
    ("limbus-outside-eye", [("limbus_radius = 0.00575", "limbus_radius = 0.02")],
     "eye.limbus_radius", "0.02"),
]


@pytest.mark.parametrize("edits, field, value", [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_bad_value(reference_text, write_params, edits, field, value):
    text = reference_text
    for old, new in edits:
        assert old in text, f"the reference file no longer contains {old!r}"
        text = text.replace(old, new, 1)
    with pytest.raises(ParameterError) as info:
        Robot.from_file(write_params(text))
    err = info.value
    assert err.field == field
    message = str(err)
    assert message.startswith(f"{field}: ")
    if value is None:
        assert "missing" in message
    else:
        assert f"(got {value})" in message


def test_coplanar_stage_axes(reference_text, write_params):
    # the z stage moving along x: three unit axes, but they span a plane only
    text = reference_text.replace("axis = [0.0, 0.0, 1.0]", "axis = [1.0, 0.0, 0.0]", 1)
    path = write_params(text)
    with pytest.raises(ParameterError) as info:
        Robot.from_file(path)
    assert info.value.field == "joints[0:3].axis"
    assert "coplanar" in str(info.value)
    assert info.value.value == [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]


def test_invalid_toml(reference_text, write_params):
    path = write_params(reference_text.replace("[tool]", "[tool", 1))
    with pytest.raises(ParameterError, match=r"^file: not valid TOML") as info:
        Robot.from_file(path)
    assert info.value.value == str(path)


def test_missing_file(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(ParameterError, match=r"^file: cannot read") as info:
        Robot.from_file(path)
    assert str(path) in str(info.value)


def test_parameter_error_is_a_value_error():
    # so the CLI reports it as a one-line error (exit 2) like any bad input
    assert issubclass(ParameterError, ValueError)


def test_reference_file_round_trip(reference_text):
    p = params.loads(reference_text)
    assert p.name == "sher_iris"
    assert p.joint_names == ("sher_x", "sher_y", "sher_z", "sher_roll", "sher_tilt",
                             "snake_yaw", "snake_pitch")
    assert p.snake.bending_length == pytest.approx(12 * (2 * 0.00005 + 0.00015), rel=1e-15)
    assert p.tool.mount.rpy == (math.pi, 0.0, 0.0)
