"""The eye-coordinate IK of sheris, written again in plain numpy (a baseline, not a product).

Same method as the C++ core (cpp/src/ik*.cpp): unknowns x = q_eye, the RCM exact by construction,
Levenberg-Marquardt on 5 residuals (position / L, direction error along the tip's x and y) with
the analytic tip Jacobian in eye coordinates, the same analytic initial guess and restarts, the
joint box and the dist interval enforced by projection. What it leaves out: the active-set
reduction at bounds (irrelevant for reachable targets, which are interior). Its kinematics is a
separate implementation from the parameter file, so agreeing with the core is a check too.
"""

from __future__ import annotations

import numpy as np

from sheris.geometry import origin_matrix

SNAKE_SCALES = (1.0, 0.5, 0.0, -1.0, 1.5)


def _rot(axis, angle) -> np.ndarray:
    """Rodrigues: rotation by angle (rad) about the unit axis."""
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def _cross(a, b) -> np.ndarray:
    """a x b for 3-vectors (np.cross is several times slower on single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _rot_x(c, s):
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(c, s):
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


class NumpyEyeIK:
    """5-DoF IK of a robot (``sheris.Robot``) in numpy. ``solve`` returns (q, converged, evals)."""

    def __init__(self, robot, length_scale=0.005, max_iterations=30):
        p = robot.params
        self.L, self.max_iterations = length_scale, max_iterations
        T = np.eye(4)
        axes = []
        for i, joint in enumerate(p.joints):
            T = T @ origin_matrix(joint.origin)
            axes.append(T[:3, :3] @ np.array(joint.axis))
            if i == 2:
                self.stage_inv = np.linalg.inv(np.column_stack(axes))
            if i == 3:
                self.roll_base = T.copy()
        self.roll_axis = np.array(p.joints[3].axis)
        self.tilt_origin = origin_matrix(p.joints[4].origin)
        self.tilt_axis = np.array(p.joints[4].axis)
        self.mount = origin_matrix(p.tool.mount)
        self.shaft_length = p.tool.shaft_length
        s = p.snake
        self.n, self.gap, self.link, self.tip = s.joint_count, 2 * s.rolling_radius, s.link_length, s.tip_length
        self.trocar = np.array(robot.eye.instrument_trocar_in_base)
        self.centre = np.array(robot.eye.centre_in_base)
        self.lower, self.upper = robot.lower, robot.upper
        self.box_lo = np.array([0.0, self.lower[3], self.lower[4], self.lower[6], self.lower[5]])
        self.box_hi = np.array([0.0, self.upper[3], self.upper[4], self.upper[6], self.upper[5]])

    # ---- kinematics in eye coordinates ------------------------------------------------------
    def shaft(self, roll, tilt):
        """Snake base orientation, its position at zero stages, roll/tilt axes (base frame)."""
        B = self.roll_base
        a_roll = B[:3, :3] @ self.roll_axis
        R = B[:3, :3] @ _rot(self.roll_axis, roll)
        o_tilt = B[:3, 3] + R @ self.tilt_origin[:3, 3]
        R = R @ self.tilt_origin[:3, :3]
        a_tilt = R @ self.tilt_axis
        R = R @ _rot(self.tilt_axis, tilt)
        R_S = R @ self.mount[:3, :3]
        p0 = o_tilt + R @ self.mount[:3, 3] + self.shaft_length * R_S[:, 2]
        return R_S, p0, a_roll, a_tilt

    def snake(self, yaw, pitch):
        """Snake tip pose in its base frame and the tip Jacobian columns of (yaw, pitch)."""
        r = 1.0 / self.n
        Ry, Rx = _rot_y(np.cos(yaw * r), np.sin(yaw * r)), _rot_x(np.cos(pitch * r), np.sin(pitch * r))
        R, p = np.eye(3), np.zeros(3)
        W, M = np.zeros((2, 3)), np.zeros((2, 3))
        for k in range(1, self.n + 1):
            kind = 0 if k % 2 else 1
            for half in range(2):
                R = R @ (Ry if kind == 0 else Rx)
                w = R[:, 1] if kind == 0 else R[:, 0]
                W[kind] += w
                M[kind] += _cross(w, p)
                p = p + (self.gap if half == 0 else self.link) * R[:, 2]
        p = p + self.tip * R[:, 2]
        Jv = r * np.column_stack([_cross(W[0], p) - M[0], _cross(W[1], p) - M[1]])
        Jw = r * W.T
        return R, p, Jv, Jw

    def evaluate(self, x):
        R_S, _, a_roll, a_tilt = self.shaft(x[1], x[2])
        R_sn, p_sn, Jv, Jw = self.snake(x[4], x[3])
        u = R_S[:, 2]
        p_tip = self.trocar + x[0] * u + R_S @ p_sn
        arm = p_tip - self.trocar
        J = np.zeros((6, 5))
        J[:3, 0] = u
        J[:3, 1], J[3:, 1] = _cross(a_roll, arm), a_roll
        J[:3, 2], J[3:, 2] = _cross(a_tilt, arm), a_tilt
        J[:3, 3], J[3:, 3] = R_S @ Jv[:, 1], R_S @ Jw[:, 1]
        J[:3, 4], J[3:, 4] = R_S @ Jv[:, 0], R_S @ Jw[:, 0]
        return p_tip, R_S @ R_sn, J

    def stages(self, x):
        R_S, p0, _, _ = self.shaft(x[1], x[2])
        return self.stage_inv @ (self.trocar + x[0] * R_S[:, 2] - p0)

    def dist_interval(self, roll, tilt):
        R_S, p0, _, _ = self.shaft(roll, tilt)
        a, b = self.stage_inv @ (self.trocar - p0), self.stage_inv @ R_S[:, 2]
        lo, hi = 0.0, self.shaft_length
        for i in range(3):
            if abs(b[i]) < 1e-12:
                continue
            t1, t2 = sorted(((self.lower[i] - a[i]) / b[i], (self.upper[i] - a[i]) / b[i]))
            lo, hi = max(lo, t1), min(hi, t2)
        return lo, hi

    def joints(self, x):
        return np.concatenate([self.stages(x), [x[1], x[2], x[4], x[3]]])

    # ---- solver -----------------------------------------------------------------------------
    def _project(self, x):
        x = x.copy()
        x[1:] = np.clip(x[1:], self.box_lo[1:], self.box_hi[1:])
        lo, hi = self.dist_interval(x[1], x[2])
        x[0] = np.clip(x[0], lo, hi)
        return x

    def _shaft_angles(self, u):
        # Nominal closed form, then Gauss-Newton on the chain, as the core does.
        tilt, roll = np.arcsin(np.clip(u[1], -1, 1)), np.arctan2(-u[0], -u[2])
        for _ in range(4):
            R_S, _, a_roll, a_tilt = self.shaft(roll, tilt)
            e = u - R_S[:, 2]
            if e @ e < 1e-24:
                break
            Ju = np.column_stack([_cross(a_roll, R_S[:, 2]), _cross(a_tilt, R_S[:, 2])])
            step = np.linalg.solve(Ju.T @ Ju + 1e-12 * np.eye(2), Ju.T @ e)
            roll, tilt = roll + step[0], tilt + step[1]
        return (np.clip(roll, self.box_lo[1], self.box_hi[1]),
                np.clip(tilt, self.box_lo[2], self.box_hi[2]))

    def guess(self, p, d, scale):
        v = p - self.trocar
        roll, tilt = self._shaft_angles(v / np.linalg.norm(v))
        R_S = self.shaft(roll, tilt)[0]
        d_S = R_S.T @ d
        pitch = np.clip(-scale * np.arcsin(np.clip(d_S[1], -1, 1)), self.box_lo[3], self.box_hi[3])
        yaw = np.clip(scale * np.arctan2(d_S[0], d_S[2]), self.box_lo[4], self.box_hi[4])
        v = p - self.trocar - R_S @ self.snake(yaw, pitch)[1]
        dist = np.linalg.norm(v)
        roll, tilt = self._shaft_angles(v / dist)
        return self._project(np.array([dist, roll, tilt, pitch, yaw]))

    def _residual(self, x, p, d):
        p_tip, R, J = self.evaluate(x)
        dp = p - p_tip
        c = _cross(R[:, 2], d)
        sn, cs = np.linalg.norm(c), R[:, 2] @ d
        theta = np.arctan2(sn, cs)
        e = c * (theta / sn) if sn > 1e-300 else (np.zeros(3) if cs > 0 else theta * R[:, 0])
        r = np.concatenate([dp / self.L, [R[:, 0] @ e, R[:, 1] @ e]])
        M = np.vstack([J[:3] / self.L, R[:, 0] @ J[3:], R[:, 1] @ J[3:]])
        M[:, 0] *= self.L
        return r, M, np.linalg.norm(dp), theta

    def _run(self, x, p, d, tol_p, tol_d):
        r, M, ep, ed = self._residual(x, p, d)
        evals, lam = 1, 0.0
        while evals < self.max_iterations:
            if ep <= tol_p and ed <= tol_d:
                return x, True, evals, r @ r
            N, g = M.T @ M, M.T @ r
            scale = np.trace(N) / 5
            while evals < self.max_iterations:
                dx = np.linalg.solve(N + lam * scale * np.eye(5), g)
                dx[0] *= self.L
                x_new = self._project(x + dx)
                r_new, M_new, ep_new, ed_new = self._residual(x_new, p, d)
                evals += 1
                if r_new @ r_new < r @ r:
                    x, r, M, ep, ed = x_new, r_new, M_new, ep_new, ed_new
                    lam = 0.0 if lam < 1e-7 else lam / 8
                    break
                lam = max(1e-4, 8 * lam)
                if lam > 1e10:
                    return x, False, evals, r @ r
        return x, ep <= tol_p and ed <= tol_d, evals, r @ r

    def solve(self, position_in_eye, direction_in_eye, tol_position=1e-7, tol_direction=1e-6):
        p = np.asarray(position_in_eye, float) + self.centre
        d = np.asarray(direction_in_eye, float)
        d = d / np.linalg.norm(d)
        total, best = 0, None
        for scale in SNAKE_SCALES:
            x, ok, evals, cost = self._run(self.guess(p, d, scale), p, d, tol_position, tol_direction)
            total += evals
            if ok:
                return self.joints(x), True, total
            if best is None or cost < best[1]:
                best = (x, cost)
        return self.joints(best[0]), False, total
