"""Bad input kinds to the force API: text and bools (which numpy would read as numbers) get a
ValueError naming the field, from the estimator, the monitor, the shaft geometry, the batch
sensor and the readout's noise alike (found by a fuzz of the API's entry points)."""

from __future__ import annotations

import numpy as np
import pytest

from sheris.control.cases import aimed
from sheris.force.monitor import ForceMonitor
from sheris.force.readout import OneSampleReadout


@pytest.fixture(scope="module")
def sample(robot, sensor):
    q = aimed(robot, np.array([0.0015, 0.001, -0.007]))
    shifts = sensor.wavelength_shifts(q, [0.01, 0.0, 0.0], [0.0, 0.02, 0.0])
    return q, shifts


def test_the_estimator_and_the_monitor_refuse_text_for_q_and_shifts(estimator, sample):
    q, shifts = sample
    text_q, text_shifts = [str(v) for v in q], [str(v) for v in shifts]
    estimator.estimate(shifts, q)  # its lean path (the core's arrays) is set up from here on
    for call, field in ((lambda: estimator.estimate(np.ones(9, dtype=bool), q), "shifts"),
                        (lambda: estimator.estimate(shifts, text_q), "q"),
                        (lambda: estimator.estimate(text_shifts, q), "shifts"),
                        (lambda: estimator.estimate(shifts, np.array([True] * 7)), "q"),
                        (lambda: estimator.estimate(shifts, {}), "q"),
                        (lambda: ForceMonitor(estimator).step(shifts, np.array(text_q)), "q"),
                        (lambda: ForceMonitor(estimator).step(text_shifts, q), "shifts")):
        with pytest.raises(ValueError, match=f"^{field}: expected"):
            call()
    assert estimator.estimate(shifts, q).tip_force_in_tip.shape == (1, 3)  # numbers still work


def test_the_geometry_and_the_batch_sensor_refuse_text_and_bools(sensor, sample):
    q, _ = sample
    with pytest.raises(ValueError, match="^q: expected"):
        sensor.kinematics.geometry([str(v) for v in q])
    for bad in (True, "0.5", np.array([True, False, True])):
        with pytest.raises(ValueError, match="^temperature_change: expected"):
            sensor.wavelength_shifts_batch(q[None], [0.01, 0, 0], [0, 0, 0], temperature_change=bad)
    with pytest.raises(ValueError, match="^tip_force_in_tip: expected"):
        sensor.wavelength_shifts_batch(q[None], ["0.01", "0", "0"], [0, 0, 0])


def test_the_readout_checks_its_noise_on_the_lean_path(sensor, estimator, sample):
    """With a float temperature change the noise went straight to the core, which read a bool
    array as 1 m of noise and took NaN: now both are refused, as on the checked path."""
    q, _ = sample
    readout = OneSampleReadout(sensor, estimator)
    zero = np.zeros(3)
    for noise in (np.ones(9, dtype=bool), np.full(9, np.nan), ["0"] * 9):
        for t in (0.0, np.zeros(3)):  # the lean path and the checked one
            with pytest.raises(ValueError, match="^noise: "):
                readout(q, zero, zero, temperature_change=t, noise=noise)
    assert readout(q, zero, zero, noise=np.zeros(9)) == readout(q, zero, zero)
