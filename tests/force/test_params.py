"""The [force_sensor] section: the shipped numbers, and every bad value failing with
ParameterError naming the field and the value."""

from __future__ import annotations

import copy
import math
import tomllib

import numpy as np
import pytest

from sheris import ParameterError, Robot
from sheris.force import FbgSensor
from sheris.force.params import SECTION, from_section, nominal_matrices


@pytest.fixture(scope="module")
def section(reference_text):
    return tomllib.loads(reference_text)[SECTION]


def test_shipped_numbers(sensor):
    p = sensor.params
    np.testing.assert_array_equal(p.segment_positions, [0.0015, 0.025, 0.031])
    assert p.segment_spacing == pytest.approx(0.006)
    assert p.noise_std == 1.5e-12 and p.temperature_coefficient == 1e-11
    # the file's matrices are the nominal ones of its fibre angles and sensitivities
    K_I, K_II, K_III = nominal_matrices(p.fibre_angles, 1.2e-9, 3.5e-7)
    for got, want in zip(p.calibration.matrices, (K_I, K_II, K_III)):
        np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-24)
    np.testing.assert_array_equal(p.calibration.bias, np.zeros(9))
    assert not p.calibration.K_I.flags.writeable


def _set(data, path, value):
    keys = path.split(".")
    for k in keys[:-1]:
        data = data[k]
    if value is _DELETE:
        del data[keys[-1]]
    else:
        data[keys[-1]] = value


_DELETE = object()
K = [[1.2e-9, 0.0], [-6e-10, 1.04e-9], [-6e-10, -1.04e-9]]

BAD = [
    # (path to change, new value, field in the message, value in the message)
    ("segment_positions", _DELETE, "force_sensor.segment_positions", None),
    ("noise_std", _DELETE, "force_sensor.noise_std", None),
    ("calibration", _DELETE, "force_sensor.calibration", None),
    ("calibration.bias", _DELETE, "force_sensor.calibration.bias", None),
    ("estimator.drift_limit", _DELETE, "force_sensor.estimator.drift_limit", None),
    ("segment_positions", "near the tip", "force_sensor.segment_positions", "'near the tip'"),
    ("noise_std", "1.5 pm", "force_sensor.noise_std", "'1.5 pm'"),
    ("estimator.mismatch_sigma", True, "force_sensor.estimator.mismatch_sigma", "True"),
    ("fibre_angles", [0.0, 2.0], "force_sensor.fibre_angles", "[0.0, 2.0]"),
    ("calibration.K_I", K[:2], "force_sensor.calibration.K_I", None),
    ("calibration.K_II", [[0.0, 1e-7, 0.0]] * 3, "force_sensor.calibration.K_II[0]", None),
    ("calibration.bias", [0.0] * 8, "force_sensor.calibration.bias", None),
    ("noise_std", math.nan, "force_sensor.noise_std", "nan"),
    ("fibre_angles", [0.0, math.inf, 4.0], "force_sensor.fibre_angles[1]", "inf"),
    ("calibration.K_I", [K[0], [math.inf, 0.0], K[2]], "force_sensor.calibration.K_I[1][0]",
     "inf"),
    ("calibration.bias", [0.0] * 3 + [math.nan] + [0.0] * 5, "force_sensor.calibration.bias[3]",
     "nan"),
    ("noise_std", -1e-12, "force_sensor.noise_std", "-1e-12"),
    ("temperature_coefficient", -1e-11, "force_sensor.temperature_coefficient", "-1e-11"),
    ("saturation", 0.0, "force_sensor.saturation", "0.0"),
    ("estimator.depth_force_threshold", -0.005, "force_sensor.estimator.depth_force_threshold",
     "-0.005"),
    ("estimator.axial_std_limit", 0.0, "force_sensor.estimator.axial_std_limit", "0.0"),
    ("segment_positions", [-0.001, 0.025, 0.031], "force_sensor.segment_positions[0]", "-0.001"),
    ("segment_positions", [0.0015, 0.031, 0.025], "force_sensor.segment_positions[2]", "0.025"),
    ("extra", 1.0, "force_sensor.extra", "1.0"),
    ("calibration.K_IV", K, "force_sensor.calibration.K_IV", None),
    ("estimator.threshold", 0.005, "force_sensor.estimator.threshold", "0.005"),
    ("calibration.K_II", [[1e-7, 2e-7]] * 3, "force_sensor.calibration.K_II", None),
]


@pytest.mark.parametrize("path, value, field, shown", BAD,
                         ids=[f"{b[0]}={'missing' if b[1] is _DELETE else b[1]!r}"[:60]
                              for b in BAD])
def test_bad_value_names_field_and_value(section, path, value, field, shown):
    data = copy.deepcopy(section)
    _set(data, path, value)
    with pytest.raises(ParameterError) as info:
        from_section(data)
    assert info.value.field == field
    assert str(info.value).startswith(field + ":")
    if shown is not None:
        assert shown in str(info.value)


def test_segments_must_lie_on_the_shaft(reference_text, write_params):
    text = reference_text.replace("segment_positions = [0.0015, 0.025, 0.031]",
                                  "segment_positions = [0.0015, 0.025, 0.061]")
    robot = Robot.from_file(write_params(text))  # the robot loader keeps the section raw
    with pytest.raises(ParameterError, match=r"force_sensor.segment_positions\[2\]: must lie "
                                             r"on the shaft .*0\.061"):
        FbgSensor.from_robot(robot)


def test_missing_section(reference_text, write_params):
    text = reference_text[:reference_text.index("# FBG force sensing")]
    robot = Robot.from_file(write_params(text))
    with pytest.raises(ParameterError, match=r"^force_sensor: missing"):
        FbgSensor.from_robot(robot)


def test_a_lab_file_changes_the_numbers(reference_text, write_params):
    text = reference_text.replace("noise_std = 1.5e-12", "noise_std = 2.0e-12")
    assert FbgSensor.from_robot(Robot.from_file(write_params(text))).params.noise_std == 2e-12
