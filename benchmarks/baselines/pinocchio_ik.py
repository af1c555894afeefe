"""Damped least squares IK over the 7 robot joints with Pinocchio (a baseline, not a product).

The model is Pinocchio's own, built from the URDF sheris generates (``to_urdf``); Pinocchio
ignores ``<mimic>``, so the 24 virtual snake joints are independent there and the 7 joints map
onto its q through the coupling matrix C (``q_pin = C q``, Jacobians ``J_pin C``). Three tasks,
stacked: the tip position (3, divided by the length scale L), the tip direction (the rotation
vector taking the tip's z onto the target, with the tip rotation projected across z), and the
RCM (the vector from the trocar to the shaft line, over L). Each iteration solves
``dq = J^T (J J^T + lambda^2 I)^-1 e`` and clamps q to the joint limits. Converged: the same
position and direction tolerances as sheris, and the RCM within 1e-9 m.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from sheris.description import coupling_matrix, pinocchio_joint_order, to_urdf


def _skew_cols(w, v):
    """Columns w_i x v for the columns w_i of w (3 x n)."""
    return np.cross(w.T, v).T


class PinocchioDLS:
    """``solve(position_in_eye, direction_in_eye, q0)`` -> (q, converged, iterations)."""

    def __init__(self, robot, length_scale=0.005, damping=1e-4, max_iterations=200,
                 tol_rcm=1e-9):
        self.model = pin.buildModelFromXML(to_urdf(robot.params))
        self.data = self.model.createData()
        self.C = np.asarray(coupling_matrix(robot.params, pinocchio_joint_order(self.model)))
        self.tip = self.model.getFrameId("tip")
        self.base = self.model.getFrameId("snake_base")
        self.lower, self.upper = robot.lower, robot.upper
        self.trocar = np.array(robot.eye.instrument_trocar_in_base)
        self.centre = np.array(robot.eye.centre_in_base)
        self.L, self.lam2, self.max_iterations, self.tol_rcm = (
            length_scale, damping ** 2, max_iterations, tol_rcm)

    def solve(self, position_in_eye, direction_in_eye, q0, tol_position=1e-7, tol_direction=1e-6):
        m, data, C, L = self.model, self.data, self.C, self.L
        p_goal = np.asarray(position_in_eye, float) + self.centre
        d_goal = np.asarray(direction_in_eye, float)
        d_goal = d_goal / np.linalg.norm(d_goal)
        q = np.clip(np.asarray(q0, float), self.lower, self.upper)
        for it in range(1, self.max_iterations + 1):
            pin.computeJointJacobians(m, data, C @ q)  # forward kinematics included
            pin.updateFramePlacements(m, data)
            tip, base = data.oMf[self.tip], data.oMf[self.base]
            p, d = tip.translation, tip.rotation[:, 2]
            p_S, u = base.translation, base.rotation[:, 2]
            J = pin.getFrameJacobian(m, data, self.tip, pin.LOCAL_WORLD_ALIGNED) @ C
            JS = pin.getFrameJacobian(m, data, self.base, pin.LOCAL_WORLD_ALIGNED) @ C
            # errors
            e_p = p_goal - p
            c = np.cross(d, d_goal)
            sn, cs = np.linalg.norm(c), d @ d_goal
            theta = np.arctan2(sn, cs)
            e_d = c * (theta / sn) if sn > 1e-300 else np.zeros(3)
            w = p_S - self.trocar
            rcm = w - u * (u @ w)
            if (np.linalg.norm(e_p) <= tol_position and theta <= tol_direction
                    and np.linalg.norm(rcm) <= self.tol_rcm):
                return q, True, it
            # task Jacobians
            J_d = J[3:] - np.outer(d, d @ J[3:])  # rotation across the tip axis
            dw, du = JS[:3], _skew_cols(JS[3:], u)  # d p_S / dq, d u / dq
            # rcm = w - u (u.w): d rcm = dw - du (u.w) - u (du.w + u.dw)
            J_rcm = dw - du * (u @ w) - u[:, None] * (w @ du + u @ dw)
            E = np.concatenate([e_p / L, e_d, -rcm / L])
            A = np.vstack([J[:3] / L, J_d, J_rcm / L])
            q = np.clip(q + A.T @ np.linalg.solve(A @ A.T + self.lam2 * np.eye(9), E),
                        self.lower, self.upper)
        return q, False, self.max_iterations
