"""Calibration: the fit recovers an as-built tool's matrices and bias from a synthetic rig
campaign (exactly without noise, within the least-squares std with it), residuals and
held-out validation; calibration files round trip and fail with the field named."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sheris import ParameterError
from sheris.force import FbgSensor, ForceEstimator
from sheris.force.calibration import (FORMAT, calibration_from_document, fit, load_calibration,
                                      save_calibration, to_document, validate)
from sheris.force.campaign import RigData, as_built, rig_campaign, rig_validation
from sheris.force.params import SEGMENT_GRATINGS
from sheris.force.sensor import segment_loads

from .conftest import PM


@pytest.fixture(scope="module")
def tool(robot, sensor):
    """An as-built tool: matrices 10 % off the nominal ones, a 50 pm bias."""
    return FbgSensor.from_robot(robot, calibration=as_built(sensor.params,
                                                            np.random.default_rng(5)))


def test_noise_free_campaign_recovers_the_tool_exactly(tool):
    data = rig_campaign(tool, np.random.default_rng(0), noise=False)
    cal, report = fit(tool, data)
    for got, want in zip(cal.matrices, tool.calibration.matrices):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    np.testing.assert_allclose(cal.bias, tool.calibration.bias, atol=1e-24)
    assert max(report.residual_rms) < 1e-22
    assert report.unloaded == 20 and report.readings == (32, 128, 128)


def test_noisy_campaign_within_the_least_squares_std(tool):
    n_avg = 200
    data = rig_campaign(tool, np.random.default_rng(1), n_averaged=n_avg)
    cal, report = fit(tool, data)
    sigma = tool.params.noise_std / np.sqrt(n_avg)
    loads = segment_loads(tool.params, tool.lever_I, data.geometry(
        tool.robot.params.snake.length), data.tip_force, data.shaft_force)
    for j, (got, want) in enumerate(zip(cal.matrices, tool.calibration.matrices)):
        A = loads[np.any(loads[:, j] != 0, axis=1), j]
        std = sigma * np.sqrt(np.diag(np.linalg.inv(A.T @ A)))  # per column of K_j
        z = (got - want) / std
        assert np.abs(z).max() < 5.0, j
        # residuals are the grating noise (3 gratings x readings - 2 x 3 fitted numbers)
        assert report.residual_rms[j] == pytest.approx(sigma, rel=0.25)
    np.testing.assert_allclose(cal.bias, tool.calibration.bias, atol=5 * sigma / np.sqrt(20))


def test_validation_on_held_out_loads(robot, tool):
    cal, _ = fit(tool, rig_campaign(tool, np.random.default_rng(2)))
    held_out = rig_validation(tool, np.random.default_rng(3), 300)
    good = validate(ForceEstimator.from_robot(robot, calibration=cal), held_out)
    nominal = validate(ForceEstimator.from_robot(robot), held_out)
    assert good["readings"] == 300 and good["tip_force"]["count"] == 300
    # the calibrated tool: noise-level errors (0.07 mN per tip component at 200 samples)
    assert good["tip_force"]["rms"] < 0.2e-3
    assert good["sclera_force"]["rms"] < 1e-3
    assert good["contact_position"]["rms"] < 0.2e-3
    # the nominal matrices on the as-built tool are far off: calibration matters
    assert nominal["tip_force"]["rms"] > 20 * good["tip_force"]["rms"]


def test_temperature_drift_in_the_campaign_spares_the_common_mode_free_matrices(tool):
    """Temperature drift during the campaign leaves the estimator's common-mode-free part of
    each matrix intact."""
    drift = rig_campaign(tool, np.random.default_rng(4), noise=False, temperature_drift=2.0)
    cal, report = fit(tool, drift)
    assert min(report.residual_rms) > 1 * PM  # the drift shows in the residuals
    P = np.eye(3) - 1.0 / 3.0
    for got, want in zip(cal.matrices, tool.calibration.matrices):
        np.testing.assert_allclose(P @ got, P @ want, rtol=0, atol=1e-9 * np.abs(want).max())


def test_fit_errors(tool):
    data = rig_campaign(tool, np.random.default_rng(0), noise=False, unloaded=2)
    loaded = np.any(data.tip_force != 0, axis=1) | np.any(data.shaft_force != 0, axis=1)
    with pytest.raises(ValueError, match="no unloaded reading"):
        fit(tool, RigData(data.tip_force[loaded], data.shaft_force[loaded],
                          data.shaft_position[loaded], data.shifts[loaded]))
    x_only = np.abs(data.tip_force[:, 1]) < 1e-12
    rows = x_only & (np.all(data.shaft_force == 0, axis=1))
    with pytest.raises(ValueError, match="segment I needs loads in at least two lateral"):
        fit(tool, RigData(data.tip_force[rows], data.shaft_force[rows],
                          data.shaft_position[rows], data.shifts[rows]))
    bad = data.shifts.copy()
    bad[5, 2] = np.nan
    with pytest.raises(ValueError, match=r"shifts\[5\]: rig readings must be finite"):
        fit(tool, RigData(data.tip_force, data.shaft_force, data.shaft_position, bad))
    with pytest.raises(ValueError, match=r"shaft_position\[0\]: must be >= 0"):
        RigData(data.tip_force, data.shaft_force, -1.0 - data.shaft_position, data.shifts)
    with pytest.raises(ValueError, match=r"tip_force: expected shape"):
        RigData(data.tip_force[:3], data.shaft_force, data.shaft_position, data.shifts)


# ---- files ----------------------------------------------------------------------------------

def test_file_round_trip(tmp_path, tool):
    cal, report = fit(tool, rig_campaign(tool, np.random.default_rng(0)))
    path = save_calibration(tmp_path / "cal.json", cal, report=report, source="rig.csv")
    doc = json.loads(path.read_text())
    assert doc["format"] == FORMAT and doc["units"]["K_II"] == "m/(N*m)"
    assert doc["fit"]["readings"] == list(report.readings)
    back = load_calibration(path)
    for a, b in zip(back.matrices + (back.bias,), cal.matrices + (cal.bias,)):
        np.testing.assert_array_equal(a, b)


def _doc(tool):
    return json.loads(json.dumps(to_document(tool.calibration)))


BAD_DOCS = [
    (lambda d: d.update(format="sheris.force_calibration/2"), "format", "/2"),
    (lambda d: d.pop("format"), "format", None),
    (lambda d: d["units"].update(K_I="pm/mN"), "units.K_I", "'pm/mN'"),
    (lambda d: d.pop("K_II"), "K_II", None),
    (lambda d: d.update(K_I=d["K_I"][:2]), "K_I", None),
    (lambda d: d["K_III"][1].__setitem__(0, "x"), "K_III[1][0]", "'x'"),
    (lambda d: d["K_I"][2].__setitem__(1, math.nan), "K_I[2][1]", "nan"),
    (lambda d: d.update(K_II=[[1e-7, 1e-7]] * 3), "K_II", None),
    (lambda d: d.update(bias=d["bias"][:8]), "bias", None),
    (lambda d: d["bias"].__setitem__(4, math.inf), "bias[4]", "inf"),
    (lambda d: d.update(temperature=1.0), "temperature", "1.0"),
    (lambda d: d.update(fit=[1, 2]), "fit", "[1, 2]"),
]


@pytest.mark.parametrize("change, field, shown", BAD_DOCS,
                         ids=[b[1] + "-" + str(i) for i, b in enumerate(BAD_DOCS)])
def test_bad_calibration_document(tool, change, field, shown):
    doc = _doc(tool)
    change(doc)
    with pytest.raises(ParameterError) as info:
        calibration_from_document(doc)
    assert info.value.field == field
    if shown is not None:
        assert shown in str(info.value)


def test_bad_calibration_files(tmp_path):
    with pytest.raises(ParameterError, match=r"^file: cannot read"):
        load_calibration(tmp_path / "missing.json")
    path = tmp_path / "broken.json"
    path.write_text("{not json")
    with pytest.raises(ParameterError, match=r"^file: not valid JSON"):
        load_calibration(path)
    path.write_text("[1, 2]")
    with pytest.raises(ParameterError, match=r"expected a table"):
        load_calibration(path)


def test_rig_campaign_layout(tool):
    data = rig_campaign(tool, np.random.default_rng(0), noise=False)
    assert len(data) == 20 + 8 * 4 + 8 * 3 * 4
    tip_rows = np.any(data.tip_force != 0, axis=1)
    shaft_rows = np.any(data.shaft_force != 0, axis=1)
    assert not np.any(tip_rows & shaft_rows)
    assert sorted(set(data.shaft_position[shaft_rows])) == [0.005, 0.010, 0.015, 0.020]
    # shaft loads (distal of II, proximal of I) leave segment I unloaded
    seg_I = list(SEGMENT_GRATINGS[0])
    np.testing.assert_allclose(data.shifts[shaft_rows][:, seg_I],
                               np.tile(tool.calibration.bias[seg_I], (shaft_rows.sum(), 1)),
                               atol=1e-24)
