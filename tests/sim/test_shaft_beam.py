"""The elastic shaft: the Euler–Bernoulli beam against the closed-form cantilever (F L^3 / 3EI,
the load between clamp and end, two-load superposition) as an independent oracle; the FBG
model's segment loads are the beam's moments at the gratings (one physics); the simulation's
bent tip and RCM point follow the beam."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sheris.force import FbgSensor
from sheris.force.beam import ShaftBeam, section_moment
from sheris.force.geometry import ShaftGeometry
from sheris.force.params import SEGMENT_GRATINGS
from sheris.model import ParameterError
from sheris.sim import SimOptions, Simulation
from sheris.sim import plant_params

BEAM = ShaftBeam(length=0.06, outer_diameter=0.0009, inner_diameter=0.0006,
                 youngs_modulus=193e9)
O, Z = np.zeros(3), np.array([0.0, 0.0, 1.0])


def cantilever(F: float, a: float, x: float, EI: float) -> tuple[float, float]:
    """Deflection and slope at x of a cantilever with a lateral point load F at a (Gere &
    Timoshenko, Mechanics of Materials, table of beam deflections)."""
    if x <= a:
        return F * x * x * (3.0 * a - x) / (6.0 * EI), F * x * (2.0 * a - x) / (2.0 * EI)
    return F * a * a * (3.0 * x - a) / (6.0 * EI), F * a * a / (2.0 * EI)


def test_section_properties():
    assert BEAM.second_moment == pytest.approx(math.pi * (0.9e-3 ** 4 - 0.6e-3 ** 4) / 64)
    assert BEAM.flexural_rigidity == pytest.approx(193e9 * 2.5845e-14, rel=1e-4)
    with pytest.raises(ValueError, match="inner_diameter"):
        ShaftBeam(0.06, 0.0009, 0.0009, 193e9)
    with pytest.raises(ValueError, match="youngs_modulus"):
        ShaftBeam(0.06, 0.0009, 0.0, -1.0)


def test_a_tip_load_gives_F_L3_over_3EI():
    L, EI, F = BEAM.length, BEAM.flexural_rigidity, 0.01
    u, slope = BEAM.deflection(L, O, Z, L * Z, np.array([F, 0, 0]), -1.0, np.zeros(3))
    assert u[0] == pytest.approx(F * L ** 3 / (3 * EI), rel=1e-12)
    assert slope[0] == pytest.approx(F * L ** 2 / (2 * EI), rel=1e-12)
    assert abs(u[1]) < 1e-18 and abs(u[2]) < 1e-18


@settings(max_examples=60, deadline=None, derandomize=True)
@given(a=st.floats(0.002, 0.058), x=st.floats(0.001, 0.06), fs=st.floats(-0.2, 0.2),
       ft=st.floats(-0.05, 0.05), angle=st.floats(0, 2 * math.pi))
def test_two_loads_superpose_as_the_closed_forms(a, x, fs, ft, angle):
    """Sclera load at a, tip load at the end (each in its own lateral direction): the beam's
    deflection and slope at x are the sum of the two closed-form cantilevers."""
    L, EI = BEAM.length, BEAM.flexural_rigidity
    e1 = np.array([math.cos(angle), math.sin(angle), 0.0])
    e2 = np.array([-math.sin(angle), math.cos(angle), 0.0])
    u, slope = BEAM.deflection(x, O, Z, L * Z, ft * e2, a, fs * e1)
    us, ss = cantilever(fs, a, x, EI)
    ut, st_ = cantilever(ft, L, x, EI)
    want_u, want_slope = us * e1 + ut * e2, ss * e1 + st_ * e2
    scale = (abs(fs) + abs(ft)) * L ** 3 / EI + 1e-30
    assert np.abs(u - want_u).max() <= 1e-12 * scale
    assert np.abs(slope - want_slope).max() <= 1e-12 * scale / L


def test_the_tip_moves_with_the_shaft_end_and_its_slope():
    L, EI, F = BEAM.length, BEAM.flexural_rigidity, 0.05
    snake = 0.003
    tip = (L + snake) * Z
    dp, rotation = BEAM.tip_displacement(O, Z, tip, np.zeros(3), 0.045, np.array([F, 0, 0]))
    d, s = cantilever(F, 0.045, L, EI)
    assert dp[0] == pytest.approx(d + s * snake, rel=1e-12)
    assert rotation[1] == pytest.approx(s, rel=1e-12)  # turned about y, toward +x


def test_fibre_strain_is_the_moment_over_EI():
    M = np.array([0.0, 1e-4, 0.0])  # bends the shaft toward +x
    r = 0.0003
    assert BEAM.fibre_strain(M, Z, np.array([r, 0, 0])) == pytest.approx(
        -1e-4 * r / BEAM.flexural_rigidity)
    assert BEAM.fibre_strain(M, Z, np.array([-r, 0, 0])) == pytest.approx(
        1e-4 * r / BEAM.flexural_rigidity)


def test_the_fbg_loads_are_the_beams_moments(robot):
    """One physics: each segment's shifts are its calibration matrix times the beam's
    moment at the grating section (segment I: at the nominal lever arm), for random loads
    and insertion depths on a straight snake."""
    sensor = FbgSensor.from_robot(robot)
    K = sensor.calibration.matrices
    rng = np.random.default_rng(3)
    length = robot.params.snake.length
    for _ in range(20):
        dist = rng.uniform(-0.002, 0.03)
        g = ShaftGeometry.straight(length, dist)
        f_tip, f_s = rng.normal(0, 0.01, 3), rng.normal(0, 0.05, 3)
        f_s[2] = 0.0
        shifts = sensor.shifts_from_geometry(g, f_tip, f_s)[0]
        tip = np.array([0.0, 0.0, length])
        contact = np.array([0.0, 0.0, -dist])
        for j, a in enumerate(sensor.params.segment_positions):
            section = np.array([0.0, 0.0, -a])
            M = np.array(section_moment(section, tip, f_tip, contact, f_s, a > dist))
            load = M[:2] if j else np.array([M[1], -M[0]]) / sensor.lever_I
            want = K[j] @ load + sensor.calibration.bias[list(SEGMENT_GRATINGS[j])]
            assert np.allclose(shifts[list(SEGMENT_GRATINGS[j])], want, rtol=1e-12, atol=1e-24)
            # and the beam's curvature there is that moment over EI
            kappa = np.cross(M, Z) / BEAM.flexural_rigidity
            assert np.allclose(kappa * BEAM.flexural_rigidity, [M[1], -M[0], 0.0])


def test_the_shaft_table_is_validated(robot):
    section = {"material": "x", "outer_diameter": 0.0009, "inner_diameter": 0.001,
               "youngs_modulus": 1e9, "source": "y"}
    with pytest.raises(ParameterError, match="plant.shaft.inner_diameter"):
        plant_params.from_section({"shaft": section})
    with pytest.raises(ParameterError, match="plant.shaft.youngs_modulus"):
        plant_params.from_section({"shaft": {**section, "inner_diameter": 0.0,
                                              "youngs_modulus": 0.0}})
    with pytest.raises(ParameterError, match="plant.eye_rotation"):
        plant_params.from_section({"eye_rotation": "on"})
    shipped = plant_params.from_robot_params(robot.params)
    assert shipped.shaft is not None and shipped.eye_rotation
    assert shipped.shaft.youngs_modulus == 193e9 and "MatWeb" in shipped.shaft.source


def _bent_run(robot, q_start, shaft):
    """A run with the tool 0.3 mm off the RCM (the sclera loaded) on a plant with only the
    elastic shaft (or none)."""
    plant = plant_params.PlantParams(shaft=shaft)
    sim = Simulation(robot, SimOptions(plant=plant, fbg_noise=False))
    q = q_start.copy()
    q[0] += 0.0003
    sim.reset(q)
    return sim, sim.run(0.05)


def test_the_simulated_tip_and_rcm_point_follow_the_beam(robot, q_start):
    """The core's bent tip: the rigid tip plus the beam's tip displacement under the sample's
    sclera force and the previous sample's tip force; the RCM error is the bent shaft's."""
    shaft = plant_params.from_robot_params(robot.params).shaft
    beam = shaft.beam(robot.params.tool.shaft_length)
    sim, rec = _bent_run(robot, q_start, shaft)
    _, rigid = _bent_run(robot, q_start, None)
    assert np.linalg.norm(rec.sclera_force_in_base[-1]) > 1e-3  # loaded
    trocar = np.asarray(robot.eye.instrument_trocar_in_base)
    for k in range(1, len(rec), 7):
        frames = robot.link_frames(rec.q[k])
        T = robot.forward(rec.q[k])
        S = frames[robot.frame_names.index("snake_base")]
        z = S[:3, 2]
        origin = S[:3, 3] - robot.params.tool.shaft_length * z
        x_c = float(z @ (trocar - origin))
        dp, rotation = beam.tip_displacement(origin, z, T[:3, 3], rec.tip_force_in_base[k - 1],
                                             x_c, rec.sclera_force_in_base[k])
        assert np.allclose(rec.tip_pose[k][:3, 3], T[:3, 3] + dp, rtol=0, atol=1e-12), k
        u, _ = beam.deflection(x_c, origin, z, T[:3, 3], rec.tip_force_in_base[k - 1], x_c,
                               np.zeros(3))
        point = origin + x_c * z
        f = rec.sclera_force_in_base[k]
        bent = point + u + x_c ** 3 / (3 * beam.flexural_rigidity) * f
        assert rec.rcm_error[k] == pytest.approx(np.linalg.norm(bent - trocar), rel=1e-9)
    # the shaft yields: with the same stages the sclera force is smaller than on a rigid one
    assert np.linalg.norm(rec.sclera_force_in_base[-1]) < np.linalg.norm(
        rigid.sclera_force_in_base[-1])
