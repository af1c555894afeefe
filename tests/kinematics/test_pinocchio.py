"""Forward kinematics and the tip Jacobian against Pinocchio, loaded from the generated URDF.

Pinocchio is an independent implementation of the same chain: it reads only the URDF. Each
test runs twice, once with Pinocchio ignoring ``<mimic>`` (its default: 31 independent joints,
``q_pin = C @ q`` with the 31x7 coupling) and once honouring it (``mimic=True``: nq = 7, C a
permutation), so both the URDF's geometry and its mimic tags are checked.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from sheris import Robot
from sheris.description import coupling_matrix, pinocchio_joint_order, to_urdf

from parameter_files import random_offsets, with_origins

CONFIGURATIONS = 60
TOL_POSE = 1e-12   # m and rotation-matrix entries, over a ~0.1 m chain
TOL_JAC = 1e-11


class PinRobot:
    """A Pinocchio model of a robot's URDF and the map of our 7 joints onto its q."""

    def __init__(self, robot: Robot, mimic: bool):
        self.model = pin.buildModelFromXML(to_urdf(robot.params), mimic=mimic)
        self.data = self.model.createData()
        self.C = coupling_matrix(robot.params, pinocchio_joint_order(self.model))
        self.tip = self.model.getFrameId("tip", pin.FrameType.BODY)
        # Our frame i is the child link of joint i (fixed frames keep their link names).
        self.frames = [self.model.getFrameId(_link_name(robot, name), pin.FrameType.BODY)
                       for name in robot.frame_names]

    def frames_forward(self, q):
        pin.framesForwardKinematics(self.model, self.data, self.C @ q)
        return np.array([self.data.oMf[i].homogeneous for i in self.frames])

    def jacobian(self, q):
        q_pin = self.C @ q
        J = pin.computeFrameJacobian(self.model, self.data, q_pin, self.tip,
                                     pin.LOCAL_WORLD_ALIGNED)
        return J @ self.C


def _link_name(robot: Robot, frame: str) -> str:
    return frame if frame in ("tool", "snake_base", "tip") else f"{frame}_link"


def _configurations(robot: Robot, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.lower, robot.upper, size=(CONFIGURATIONS, 7))


@pytest.fixture(scope="module", params=[False, True], ids=["independent", "mimic"])
def mimic(request):
    return request.param



def test_model_sizes(robot, mimic):
    p = PinRobot(robot, mimic)
    n_virtual = 2 * robot.params.snake.joint_count
    assert p.model.nq == (7 if mimic else 7 + n_virtual)
    assert p.C.shape == (p.model.nq, 7)
    assert len(p.frames) == len(robot.frame_names)


def test_every_frame_matches(any_robot, mimic):
    p = PinRobot(any_robot, mimic)
    for q in _configurations(any_robot, 1):
        np.testing.assert_allclose(any_robot.link_frames(q), p.frames_forward(q),
                                   rtol=0, atol=TOL_POSE)


def test_tip_pose_matches(any_robot, mimic):
    p = PinRobot(any_robot, mimic)
    Q = _configurations(any_robot, 2)
    ours = any_robot.forward_batch(Q)
    for q, T in zip(Q, ours):
        np.testing.assert_allclose(T, p.frames_forward(q)[-1], rtol=0, atol=TOL_POSE)


def test_jacobian_matches(any_robot, mimic):
    p = PinRobot(any_robot, mimic)
    Q = _configurations(any_robot, 3)
    ours = any_robot.jacobian_batch(Q)
    for q, J in zip(Q, ours):
        np.testing.assert_allclose(J, p.jacobian(q), rtol=0, atol=TOL_JAC)


@pytest.mark.parametrize("seed", [7, 8, 9])
def test_other_random_offsets(tmp_path, reference_text, seed):
    """Several offset files, also with a tool mount far from the nominal Rot_x(pi)."""
    rng = np.random.default_rng(seed)
    path = tmp_path / "robot.toml"
    path.write_text(with_origins(reference_text, random_offsets(rng, rng.uniform(-3, 3, 3))),
                    encoding="utf-8")
    robot = Robot.from_file(path)
    p = PinRobot(robot, mimic=False)
    for q in _configurations(robot, seed)[:20]:
        np.testing.assert_allclose(robot.link_frames(q), p.frames_forward(q), rtol=0,
                                   atol=TOL_POSE)
        np.testing.assert_allclose(robot.jacobian(q), p.jacobian(q), rtol=0, atol=TOL_JAC)
