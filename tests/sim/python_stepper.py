"""The simulation's per-step work in Python, as it was before the core's ``SimStepper``: the
test oracle of the C++ path (same interface; ``PythonSimulation`` steps with it).

The tissue forces in plain float arithmetic from ``sheris.sim.contact`` and ``mj_applyFT``,
the sample written with numpy, row by row.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from sheris import _core
from sheris.sim import Simulation, contact

_ZERO3 = np.zeros(3)
_ZERO_V = (0.0, 0.0, 0.0)


class PythonStepper:
    """``_core.SimStepper``'s interface: update, sample, advance, set_block, rows, steps and
    the state of the last update (tip_pose, rcm_error, tip_force, sclera_force)."""

    def __init__(self, sim: Simulation):
        self.sim = sim
        m, d = sim.model, sim._data
        self.m, self.d, self.opt, self.robot = m, d, sim.options, sim.robot
        self.coupled = sim._coupled
        self.core = sim._core
        b = int(sim._dadr[0])
        self.q, self.qd = sim._q, sim._qd
        self.qfrc_robot = d.qfrc_applied[b:b + 7]
        self.tool, self.tip_body, self.eye_body = sim._tool, sim._tip_body, sim._eye_body
        self.tool_origin = d.xpos[self.tool]
        self.tool_R = d.xmat[self.tool].reshape(3, 3)
        self.tip_x = d.site_xpos[sim._tip_site]
        self.tip_R = d.site_xmat[sim._tip_site].reshape(3, 3)
        self.trocar_now = d.site_xpos[sim._trocar_site]
        self.tool_cvel = d.cvel[self.tool]
        self.tip_cvel = d.cvel[self.tip_body]
        self.robot_com = d.subtree_com[m.body_rootid[self.tool]]
        self.eye_cvel = d.cvel[self.eye_body]
        self.eye_com = d.subtree_com[m.body_rootid[self.eye_body]]
        self.trocar_fixed = tuple(self.robot.eye.instrument_trocar_in_base.tolist())
        self.centre = tuple(self.robot.eye.centre_in_base.tolist())
        self.radius2 = self.robot.eye.radius ** 2
        self.shaft_length = self.robot.params.tool.shaft_length
        self.snake_frames = slice(7, len(self.robot.frame_names) - 1)
        self.snake_bodies = sim._snake_bodies
        self.steps = 0
        self.block, self.rows = None, 0
        self.tip_pose = np.eye(4)
        self.rcm_error = 0.0
        self.tip_force = self.sclera_force = _ZERO3

    def set_block(self, block, rows):
        self.block, self.rows = block, rows

    def advance(self) -> bool:
        self.steps += 1
        self.update()
        if self.steps % self.opt.sensor_steps:
            return False
        self.sample()
        return self.rows == len(self.block)

    def sample(self) -> None:
        sim = self.sim
        row = self.block[self.rows]
        row[0] = self.steps * self.opt.timestep
        row[1:8] = self.q
        row[8:15] = self.qd
        row[15:22] = sim._cmd
        row[22:38] = self.tip_pose.ravel()
        row[38] = self.rcm_error
        row[39:42] = self.tip_force
        row[42:45] = self.sclera_force
        row[54:57] = sim._eye_rotation()
        self.rows += 1

    def update(self) -> None:
        m, d, opt = self.m, self.d, self.opt
        qfrc = d.qfrc_applied
        qfrc[:] = 0.0
        origin = self.tool_origin.tolist()
        R = self.tool_R
        axis = (float(R[0, 2]), float(R[1, 2]), float(R[2, 2]))
        if opt.eye_rotation:
            trocar = self.trocar_now.tolist()
            trocar_v = contact.point_velocity(self.eye_cvel.tolist(), self.eye_com.tolist(),
                                              trocar)
        else:
            trocar, trocar_v = self.trocar_fixed, (0.0, 0.0, 0.0)
        if self.coupled:
            tip_pose = np.eye(4)
            tip_pose[:3, :3] = self.tip_R
            tip_pose[:3, 3] = self.tip_x
        else:
            tip_pose = _core.forward(self.core, self.q)
        tip = tip_pose[:3, 3].tolist()
        sclera, point, e = contact.sclera_force(
            trocar, trocar_v, origin, axis, self.tool_cvel.tolist(), self.robot_com.tolist(),
            opt.sclera_stiffness, opt.sclera_damping)
        force = tip_force = _ZERO3
        held = contact.shaft_in_port(origin, axis, trocar, self.shaft_length, opt.trocar_radius)
        if held:
            force = np.array(sclera)
            mujoco.mj_applyFT(m, d, force, _ZERO3, np.array(point), self.tool, qfrc)
            if opt.eye_rotation:
                mujoco.mj_applyFT(m, d, -force, _ZERO3, np.array(trocar), self.eye_body, qfrc)
        r = (tip[0] - self.centre[0], tip[1] - self.centre[1], tip[2] - self.centre[2])
        r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
        if r2 != self.radius2:
            in_eye = held or contact.tool_in_eye(self.centre_line(origin, axis, tip),
                                                 self.centre, self.robot.eye.radius, trocar,
                                                 opt.trocar_radius)
            if r2 > self.radius2 and in_eye:
                tip_force = self.tip_contact(tip, qfrc, contact.retina_force)
            elif r2 < self.radius2 and not in_eye:
                tip_force = self.tip_contact(tip, qfrc, contact.outer_wall_force)
        self.tip_pose = tip_pose
        self.rcm_error = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        self.sclera_force, self.tip_force = force, tip_force

    def centre_line(self, origin, axis, tip) -> list:
        """S0, the snake base S, the snake's joints, the tip (m)."""
        L = self.shaft_length
        points = [origin, [origin[0] + L * axis[0], origin[1] + L * axis[1],
                           origin[2] + L * axis[2]]]
        if self.coupled:
            points += self.d.xpos[self.snake_bodies].tolist()
        else:
            points += _core.forward_frames(self.core, self.q)[self.snake_frames, :3, 3].tolist()
        points.append(tip)
        return points

    def tip_contact(self, tip, qfrc, model) -> np.ndarray:
        m, d, opt = self.m, self.d, self.opt
        if self.coupled:
            tip_v = contact.point_velocity(self.tip_cvel.tolist(), self.robot_com.tolist(), tip)
        else:
            J = _core.jacobian(self.core, self.q)[:3]
            tip_v = (J @ self.qd).tolist() if opt.retina_damping else _ZERO_V
        force, _ = model(tip, tip_v, self.centre, self.robot.eye.radius,
                         opt.retina_stiffness, opt.retina_damping)
        force = np.array(force)
        point = np.array(tip)
        if self.coupled:
            mujoco.mj_applyFT(m, d, force, _ZERO3, point, self.tip_body, qfrc)
        else:
            self.qfrc_robot += J.T @ force
        if opt.eye_rotation:
            mujoco.mj_applyFT(m, d, -force, _ZERO3, point, self.eye_body, qfrc)
        return force


class PythonSimulation(Simulation):
    """A :class:`Simulation` stepped by :class:`PythonStepper` (the oracle)."""

    def _make_stepper(self):
        return PythonStepper(self)
