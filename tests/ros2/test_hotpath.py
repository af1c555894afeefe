"""The control loop's hot path against the slower, general code it stands in for: the servo
velocity check's fast path (against the general checks), the ring's one-copy row (against
a row built field by field), the node's forces (the streaming monitor: a grating that dies
mid-run is declared on ``warning`` and the forces it carried are flagged invalid)."""

from __future__ import annotations

import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sheris import Robot
from sheris.ros2 import commands as cmd
from sheris.ros2 import dds
from sheris.ros2.node import RobotNode
from sheris.ros2.ring import FIELDS, WIDTH, RowBuilder, StateRing, snapshot
from sheris.ros2.robot import SimulatedRobot

ROBOT = Robot.reference()
NAMES = list(ROBOT.joint_names)
VMAX = ROBOT.velocity_limit.tolist()


def general(values, names):
    """The general checks alone (the oracle): the values in the robot's order, or the line."""
    try:
        qd = cmd.joint_values("/t", "velocity", values, names, ROBOT.joint_names)
    except cmd.Refused as exc:
        return str(exc)
    over = [i for i in range(7) if abs(qd[i]) > VMAX[i]]
    return f"over {over[0]}" if over else qd


def velocity(i, draw):
    kind = draw(st.sampled_from(("in", "in", "in", "edge", "over", "nan", "inf")))
    return {"in": lambda: draw(st.floats(-VMAX[i], VMAX[i])), "edge": lambda: VMAX[i],
            "over": lambda: VMAX[i] * draw(st.floats(1.0000001, 1e3)),
            "nan": lambda: float("nan"), "inf": lambda: float("-inf")}[kind]()


@st.composite
def servo_messages(draw):
    n = draw(st.sampled_from((7, 7, 7, 6, 8, 0)))
    values = [velocity(i % 7, draw) for i in range(n)]
    names = draw(st.sampled_from(("none", "order", "shuffled", "unknown", "twice", "short")))
    if names == "none":
        return values, []
    joints = list(NAMES)
    if names == "shuffled":
        random.Random(draw(st.integers(0, 1000))).shuffle(joints)
    elif names == "unknown":
        joints[draw(st.integers(0, 6))] = "elbow"
    elif names == "twice":
        joints[1] = joints[0]
    elif names == "short":
        joints = joints[:6]
    return values, joints


@settings(max_examples=200, deadline=None)
@given(servo_messages())
def test_the_fast_servo_check_takes_what_the_general_one_takes(message):
    values, names = message
    want = general(values, names)
    try:
        got = cmd.joint_velocity("/t", values, names, ROBOT)
    except cmd.Refused as exc:
        assert isinstance(want, str), f"refused {exc} but the general checks take {want}"
        return
    assert not isinstance(want, str), f"took {got} but the general checks say {want!r}"
    assert got.dtype == float and got.shape == (7,) and np.array_equal(got, want)


def test_the_fast_servo_check_falls_back_to_name_the_field():
    with pytest.raises(cmd.Refused, match=r"velocity\[5\] \(snake_yaw\) beyond the speed"):
        cmd.joint_velocity("/t", [0.0] * 5 + [VMAX[5] * 1.01, 0.0], NAMES, ROBOT)
    with pytest.raises(cmd.Refused, match=r"velocity\[2\] \(sher_z\) is not finite"):
        cmd.joint_velocity("/t", [0.0, 0.0, float("nan")] + [0.0] * 4, [], ROBOT)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 10_000), st.lists(st.floats(width=64), min_size=WIDTH - 1,
                                        max_size=WIDTH - 1))
def test_a_row_put_in_parts_is_the_row_built_field_by_field(cycle, values):
    a, b = StateRing(8), StateRing(8)
    try:
        builder = RowBuilder()
        builder.row[1:] = values
        a.put(cycle, builder.row)
        parts, v = [], np.array(values)
        for name, (start, n) in FIELDS.items():
            if name != "stamp":  # each field as its own array, the scalars as tuples
                parts.append((v[start - 1],) if n == 1 else v[start - 1:start - 1 + n])
        b.put_parts(cycle, parts)
        ra, rb = a.get(cycle), b.get(cycle)
        assert ra is not None and rb is not None and a.head == b.head == cycle
        assert np.array_equal(ra, rb, equal_nan=True)
    finally:
        a.close()
        b.close()


class DeadGrating(SimulatedRobot):
    """The simulation with FBG grating ``k`` reading exactly 0 from step ``after`` on."""

    def __init__(self, robot, k, after):
        super().__init__(robot)
        self.k, self.after, self.steps = k, after, 0

    def advance(self):
        super().advance()
        self.steps += 1

    def state(self):
        s = super().state()
        if self.steps < self.after:
            return s
        shifts = np.array(s.fbg_shifts)
        shifts[self.k] = 0.0
        return type(s).packed(s.t, s.q, s.qd, s.q_cmd, s.tip_pose, s.rcm_error,
                              s.tip_force_in_base, s.sclera_force_in_base, shifts,
                              s.eye_rotation)


@pytest.fixture()
def participant():
    node = dds.Node(random.SystemRandom().randint(150, 230))
    yield node
    node.close()


def test_a_grating_dying_mid_run_is_said_once_and_its_forces_flagged(participant):
    """Grating 4 reads exactly 0 from step 200: the monitor declares it dead (one line on
    ``warning``), and the forces its segment carried are published as invalid (the unknown
    one zeros, ``force_valid`` 0: CRTK's zero stamp), never as NaN or as the dead grating's numbers."""
    backend = DeadGrating(ROBOT, k=4, after=200)
    rn = RobotNode(ROBOT, backend, participant)
    rn._state_command("enable")
    valid = []
    for i in range(400):  # the loop's cycles, by hand (no thread, no publisher)
        rn._cycle(i * 1e-3)
        valid.append(rn._forces_last[2])
        row = rn._ring.latest()
        assert row is not None and int(row[0]) == rn.cycles
        s = snapshot(row)
        assert np.isfinite(s.tip_force).all() and np.isfinite(s.sclera_force).all()
        if not s.force_valid:  # the unknown one is zeros (the other may still be known)
            assert not s.tip_force.any() or not s.sclera_force.any()
    warnings = [text for kind, text in rn._lines if kind == "warning"]
    assert len(warnings) == 1 and warnings[0].startswith("fbg: grating 4 declared dead")
    assert rn._monitor.faulty_gratings.tolist() == [k == 4 for k in range(9)]
    assert all(valid[:200]) and not any(valid[201:])
    s = snapshot(rn._ring.latest())  # the row holds the state after the cycle's step
    after = backend.state()
    assert np.array_equal(s.q, after.q) and np.array_equal(s.tip_pose, after.tip_pose)
    assert s.fbg[4] == 0.0 and not s.force_valid
