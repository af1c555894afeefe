"""``Simulation``: SHER + I²RIS in the eye on MuJoCo, stepped with velocity commands.

Each physics step: the tissue forces (the sclera at the trocar's port, the retina, the eye's
outer wall; geometry in ``sheris.sim.contact``) are computed from the current positions and
velocities and applied to the shaft and the tip; the velocity actuators follow the commanded
joint velocities; MuJoCo integrates (``implicitfast``). At the sensor rate a sample is logged:
joints, tip pose, RCM error, the true forces and the 9 FBG wavelengths of the sensor model.

The per-step work (the forces written into MuJoCo's ``qfrc_applied``, the sample written into
the log's block of rows) is one call into the C++ core (``_core.SimStepper``, working on
MjData's arrays as views); the FBG wavelengths are computed from the rows in batches.

The step is split as MuJoCo's ``mj_step2`` then ``mj_step1``, so that after every step the
positions, velocities and forces in MuJoCo's data all belong to the current time.

With ``SimOptions.plant`` set, a :class:`~sheris.sim.plant.Plant` stands between the commands
and MuJoCo's actuators (latency, hold, actuator dynamics, friction, the snake's cables) and
between the robot and :meth:`Simulation.state` (delay, noise, encoders); the recording keeps the
truth. Without it (the ideal plant) none of that code runs.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import mujoco
import numpy as np

from .. import _core
from ..description.coupling import virtual_joints
from ..force import FbgSensor
from ..kinematics import checks
from ..kinematics.robot import Robot
from .mjcf import to_mjcf
from .options import SimOptions
from .plant_core import CorePlant
from .plant_snake import SnakeCompensator
from .recording import Recording, SimState
from .sensors import SensorLog

def _readonly(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def dof_chain(m: mujoco.MjModel, body: int) -> list[int]:
    """The dofs that move ``body`` (from its own back to the root), as ``mj_jac`` walks them."""
    while body and not m.body_dofnum[body]:
        body = int(m.body_parentid[body])
    if not body:
        return []
    chain, i = [], int(m.body_dofadr[body] + m.body_dofnum[body] - 1)
    while i >= 0:
        chain.append(i)
        i = int(m.dof_parentid[i])
    return chain


def _mat_to_quat(R: np.ndarray) -> np.ndarray:
    """MuJoCo quaternions (w, x, y, z) of rotation matrices (N, 3, 3)."""
    quat = np.empty((len(R), 4))
    for i in range(len(R)):
        mujoco.mju_mat2Quat(quat[i], R[i].ravel())
    return quat


class Simulation:
    """A MuJoCo simulation of ``robot`` in its eye. See :class:`SimOptions` for the settings.

    The MuJoCo model and data are ``sim.model`` and ``sim.data`` (read them, do not step them
    yourself). After construction the robot rests at q = 0 (clipped to the limits); call
    :meth:`reset` with a start configuration.
    """

    def __init__(self, robot: Robot, options: SimOptions | None = None):
        if not isinstance(robot, Robot):
            raise ValueError(f"robot: expected a sheris Robot (got {type(robot).__name__})")
        options = SimOptions() if options is None else options
        if not isinstance(options, SimOptions):
            raise ValueError(f"options: expected SimOptions (got {type(options).__name__})")
        if options.plant is not None and options.plant.eye_rotation and not options.eye_rotation:
            options = replace(options, eye_rotation=True)  # the realistic preset's eye moves
        self.robot = robot
        self.options = options
        self.mjcf = to_mjcf(robot, options)
        self.model = m = mujoco.MjModel.from_xml_string(self.mjcf)
        self._data = mujoco.MjData(m)
        self._fbg = FbgSensor.from_robot(robot)
        self._core = robot.model
        self._coupled = options.snake_model == "coupled"

        joints = [m.joint(name).id for name in robot.joint_names]
        self._qadr = np.array([m.jnt_qposadr[j] for j in joints])
        self._dadr = np.array([m.jnt_dofadr[j] for j in joints])
        self._tool = m.body("tool").id
        self._tip_body = m.body("tip").id
        self._tip_site = m.site("tip").id
        self._eye_body = m.body("eye").id
        self._trocar_site = m.site("instrument_trocar").id
        if options.eye_rotation:
            self._eye_qadr = m.jnt_qposadr[m.joint("eye_orbit").id]
        if self._coupled:
            virtual = virtual_joints(robot.params)
            self._virtual_qadr = np.array([m.jnt_qposadr[m.joint(v.name).id] for v in virtual])
            master = {robot.joint_names[5]: 5, robot.joint_names[6]: 6}
            self._virtual_master = np.array([master[v.master] for v in virtual])
            self._virtual_ratio = np.array([v.multiplier for v in virtual])
        else:
            self._mocap = np.array([m.body_mocapid[m.body(f"{name}_link").id]
                                    for name in robot.frame_names[7:-1]]
                                   + [m.body_mocapid[self._tip_body]])
        snake = robot.frame_names[7:-1]  # the virtual snake joints, S to the tip
        self._snake_bodies = np.array([m.body(f"{name}_link").id for name in snake])
        self._plant = (CorePlant(options.plant, robot, options.timestep)
                       if options.plant is not None else None)
        snake = options.plant.snake if options.plant is not None else None
        period = options.control_steps * options.timestep
        self._compensator = (SnakeCompensator(snake, robot, period)
                             if snake is not None and snake.compensate else None)
        self._bind_views()
        if self._plant is not None:  # the plant reads the true joints, writes MuJoCo's ctrl
            b = int(self._dadr[0])
            self._plant.bind(self._q, self._qd, self._data.qfrc_applied[b + 5:b + 7],
                             self._data.ctrl)
        self._stepper = self._make_stepper()
        # the core stepper's outputs are views of its own buffers, rewritten in place by each
        # step: taken once (each property read makes a new array object); another stepper's
        # (a test's oracle) are read each time
        st = self._stepper
        self._views = (st.tip_pose, st.tip_force, st.sclera_force) \
            if type(st) is _core.SimStepper else None
        self._sensor_steps = options.sensor_steps
        self._control_steps = options.control_steps
        self.reset(np.clip(np.zeros(7), robot.lower, robot.upper))

    # ---- set-up --------------------------------------------------------------------------------
    def reset(self, q0, seed: int | None = None) -> None:
        """Restart at joints ``q0`` (7,) (m, rad) at rest, time 0, zero command, the eye in its
        neutral pose, the noise re-seeded (with ``seed``, default ``SimOptions.seed``).
        ``ValueError`` if q0 is not finite or outside the joint limits, or seed is not a
        non-negative integer."""
        q0 = checks.vector("q0", q0, 7)
        if seed is None:
            seed = self.options.seed
        elif isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed: expected a non-negative integer (got {seed!r})")
        r = self.robot
        for i, name in enumerate(r.joint_names):
            if not r.lower[i] <= q0[i] <= r.upper[i]:
                raise ValueError(f"q0[{i}] ({name}): outside the joint limits "
                                 f"[{r.lower[i]!r}, {r.upper[i]!r}] (got {q0[i]!r})")
        m, d = self.model, self._data
        mujoco.mj_resetData(m, d)
        self._q[:] = q0
        if self._coupled:
            d.qpos[self._virtual_qadr] = q0[self._virtual_master] * self._virtual_ratio
        stepper = self._stepper
        stepper.steps = 0
        self._cmd = np.zeros(7)
        if self._plant is not None:
            self._command_row[:] = 0.0
            self._plant.reset(q0, np.zeros(7), np.random.default_rng((int(seed), 0x9A17)))
            if self._compensator is not None:
                self._compensator.reset()
                self._compensator.bend(np.asarray(q0)[5:7])  # relaxed at the start
                self._cmd_time = 0.0
        self._log = SensorLog(self._fbg, np.random.default_rng(int(seed)),
                              self.options.fbg_noise, self.options.temperature_change, stepper)
        mujoco.mj_forward(m, d)
        stepper.update()
        stepper.sample()

    def command_velocity(self, qd) -> None:
        """Command joint velocities ``qd`` (7,) (m/s, rad/s), held until the next command.
        ``ValueError`` naming the joint if not finite or beyond its speed limit (never
        clamped)."""
        qd = checks.vector("qd", qd, 7)
        # on Python floats (~1 µs; numpy's compare and any ~6 µs on 7 numbers): every cycle
        if not all(map(float.__le__, map(abs, qd.tolist()), self._speed_limits)):
            vmax = self.robot.velocity_limit
            i = int(np.argmax(np.abs(qd) > vmax * (1.0 + 1e-12)))
            raise ValueError(f"qd[{i}] ({self.robot.joint_names[i]}): beyond the speed limit "
                             f"±{vmax[i]!r} (got {qd[i]!r})")
        self._cmd = qd
        if self._plant is None:
            self._data.ctrl[:] = qd
        else:  # the plant drives MuJoCo's actuators; the log shows the command
            self._command_row[:] = qd
            if self._compensator is not None:  # the cables' feedforward: bend -> motor rates
                qd = qd.copy()
                qd[5:7] = self._compensator.motor_velocity(qd[5:7], self.time - self._cmd_time)
                self._cmd_time = self.time
            self._plant.command(qd)
        if self._stepper.steps % self._sensor_steps == 0:  # the sample of this instant shows it
            self._log.set_latest_command(qd)

    def push_eye(self, force_in_base, point_in_base) -> None:
        """Push the eye with ``force_in_base`` (3,) N applied at ``point_in_base`` (3,) m (on
        its wall: a hand or a second instrument loading the sclera), held until changed; it
        turns the eye about its centre (needs ``SimOptions.eye_rotation``). ``ValueError`` if
        not finite or the eye cannot turn."""
        f = checks.vector("force_in_base", force_in_base, 3)
        p = checks.vector("point_in_base", point_in_base, 3)
        if not self.options.eye_rotation:
            raise ValueError("push_eye: the eye is fixed (SimOptions.eye_rotation is False)")
        d = self._data
        # the ball joint at the centre takes the force; only its moment turns the eye
        d.xfrc_applied[self._eye_body, 3:] = np.cross(p - self.robot.eye.centre_in_base, f)

    # ---- stepping --------------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps with the current command."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n: expected a non-negative integer number of steps (got {n!r})")
        m, d = self.model, self._data
        advance, step1, step2 = self._stepper.advance, mujoco.mj_step1, mujoco.mj_step2
        if self._plant is not None:
            self._step_plant(int(n))
            return
        for _ in range(int(n)):
            step2(m, d)
            step1(m, d)
            if advance():  # the log's block of rows is full
                self._log.retire()

    def _step_plant(self, n: int) -> None:
        m, d = self.model, self._data
        advance, step1, step2 = self._stepper.advance, mujoco.mj_step1, mujoco.mj_step2
        drive = self._plant.step  # MuJoCo's true joints in, its ctrl out (one core call)
        plant, samples, every = self._plant, self._gaps, self._sensor_steps
        k = self._stepper.steps
        for _ in range(n):
            drive()
            step2(m, d)
            step1(m, d)
            if advance():
                self._log.retire()
            k += 1
            if samples is not None and k % every == 0:
                samples.append(plant.gap)  # the motors beyond the sample's bend

    def run(self, duration: float, controller=None, record: bool = True, *, on_frame=None,
            frame_rate: float = 30.0) -> Recording | None:
        """Run for ``duration`` (s, a whole number of timesteps).

        ``controller(state) -> qd`` (7,) is called every control period
        (``SimOptions.control_rate``) with the current :class:`SimState`, and its output is
        commanded (a bad output raises ``ValueError`` naming the joint). ``on_frame(sim)`` is
        called at the step nearest each multiple of ``1 / frame_rate`` s from the start (for
        rendering video: the frames keep the video's time base on average). Returns the
        samples from the start to the end of the run, both included, when ``record``, else
        None. Paced to the wall clock when ``SimOptions.realtime``."""
        steps = self.steps_for(duration)
        if controller is not None and not callable(controller):
            raise ValueError(f"controller: expected a callable state -> qd (got {controller!r})")
        if on_frame is not None and not callable(on_frame):
            raise ValueError(f"on_frame: expected a callable sim -> None (got {on_frame!r})")
        next_frame = math.inf  # step of the next frame (none without on_frame)
        if on_frame is not None:
            if isinstance(frame_rate, bool) or not isinstance(frame_rate, (int, float)) or \
                    not 0.0 < frame_rate <= 1.0 / self.options.timestep:
                raise ValueError(f"frame_rate: expected a rate in (0, 1/timestep] Hz "
                                 f"(got {frame_rate!r})")
            frame_period = 1.0 / (frame_rate * self.options.timestep)  # steps, >= 1
            frames = next_frame = 0
        control_steps = self._control_steps if controller is not None else 0
        # Without a controller, still return every 10 ms (pacing, frames).
        idle_steps = max(1, round(0.01 / self.options.timestep))
        if record:
            self._start_log()
        wall0, t0, done = time.perf_counter(), self.time, 0
        while done < steps:
            if control_steps and done % control_steps == 0:
                self.command_velocity(controller(self.state()))
            if next_frame == done:
                on_frame(self)
                frames += 1
                next_frame = max(done + 1, int(frames * frame_period + 0.5))
            n = min(steps, next_frame) - done
            for period in (control_steps, idle_steps):
                if period:
                    n = min(n, period - done % period)
            self.step(n)
            done += n
            if self.options.realtime:
                ahead = (self.time - t0) - (time.perf_counter() - wall0)
                if ahead > 0.0:
                    time.sleep(ahead)
        if next_frame == done:
            on_frame(self)
        return self._stop_log() if record else None

    def steps_for(self, duration) -> int:
        """Physics steps in ``duration`` (s); ``ValueError`` unless it is a finite, non-negative
        whole number of timesteps."""
        if isinstance(duration, bool) or not isinstance(duration, (int, float)) or \
                not np.isfinite(duration) or duration < 0:
            raise ValueError(f"duration: expected a finite time >= 0 s (got {duration!r})")
        steps = duration / self.options.timestep
        n = round(steps)
        if abs(steps - n) > 1e-6 * max(1.0, steps):
            raise ValueError(f"duration: must be a whole number of timesteps "
                             f"({self.options.timestep!r} s) (got {duration!r})")
        return n

    def start_recording(self) -> None:
        """Keep every sensor sample from now on (for stepping by hand with :meth:`step`)."""
        self._start_log()

    def stop_recording(self) -> Recording:
        """The samples since :meth:`start_recording` (with a plant, also the snake's motor
        angles per sample, rad, as ``extra["snake_motor"]`` (N, 2): with ``q[:, 5:7]``, the real
        bend, the record :func:`~sheris.sim.plant_snake.identify` fits)."""
        return self._stop_log()

    def _start_log(self) -> None:
        self._log.start()
        if self._plant is not None:
            self._gaps = [self._plant.gap]

    def _stop_log(self) -> Recording:
        rec = self._log.stop(self._meta())
        if self._plant is None:
            return rec
        motor = rec.q[:, 5:7] + np.array(self._gaps)
        self._gaps = None
        return replace(rec, extra={**rec.extra, "snake_motor": motor})

    # ---- reading ---------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return self._stepper.steps * self.options.timestep

    def state(self) -> SimState:
        """The current :class:`SimState` (FBG: the latest sensor sample, computed when read).
        With a plant, the joints are as measured (the snake at its motors, or at its modelled
        bend when the plant's compensator is on) and the tip pose is their forward kinematics;
        the forces and the RCM error stay true."""
        stepper = self._stepper
        views = self._views
        tip_pose, tip_force, sclera_force = views if views is not None else (
            stepper.tip_pose, stepper.tip_force, stepper.sclera_force)
        q, qd = self._q, self._qd
        if self._plant is not None:
            q, qd = self._plant.measure(q, qd)
            if self._compensator is not None:  # the snake at its modelled bend
                q[5:7] = self._compensator.bend(q[5:7])
            tip_pose = self.robot.forward(q)
        return SimState.packed(self.time, q, qd, self._cmd, tip_pose, stepper.rcm_error,
                               tip_force, sclera_force, self._log.fbg_reader(),
                               self._eye_rotation())

    @property
    def data(self) -> mujoco.MjData:
        """MuJoCo's data, with the kinematic snake's bodies placed for the current joints."""
        self.sync_visuals()
        return self._data

    def virtual_joint_angles(self) -> np.ndarray:
        """The 2n virtual snake joint angles (rad) as the simulated scene has them: the coupled
        model's hinge positions, or, for the kinematic model, the rotation about each joint's
        axis between consecutive snake bodies (the first from the simulated tool body)."""
        d = self._data
        if self._coupled:
            return d.qpos[self._virtual_qadr].copy()
        self.sync_visuals()
        m = self.model
        R = [d.xmat[self._tool].reshape(3, 3)]
        R += [d.xmat[m.body(f"{n}_link").id].reshape(3, 3) for n in self.robot.frame_names[7:-1]]
        out = np.empty(len(R) - 1)
        for k, v in enumerate(virtual_joints(self.robot.params)):
            R_rel = R[k].T @ R[k + 1]
            # Rot_y(a) = [[c, 0, s], ...]; Rot_x(a) = [[1, 0, 0], [0, c, -s], [0, s, c]].
            out[k] = (np.arctan2(R_rel[0, 2], R_rel[0, 0]) if v.axis[1]
                      else np.arctan2(R_rel[2, 1], R_rel[1, 1]))
        return out

    def sync_visuals(self) -> None:
        """Place the kinematic snake's mocap bodies from the kinematics core (exactly) and
        update MuJoCo's kinematics; a no-op for the coupled model."""
        if self._coupled:
            return
        d = self._data
        frames = _core.forward_frames(self._core, self._q)
        snake = frames[7:]
        d.mocap_pos[self._mocap] = snake[:, :3, 3]
        d.mocap_quat[self._mocap] = _mat_to_quat(snake[:, :3, :3])
        mujoco.mj_kinematics(self.model, d)

    # ---- internals -------------------------------------------------------------------------------
    def _bind_views(self) -> None:
        """Views into MuJoCo's data for the step loop (its buffers never move)."""
        d, m = self._data, self.model
        a, b = int(self._qadr[0]), int(self._dadr[0])
        # The MJCF declares the 7 joints first and in order, so a slice (a view; fancy
        # indexing would copy and then go stale) reads them.
        if not (np.array_equal(self._qadr, np.arange(a, a + 7))
                and np.array_equal(self._dadr, np.arange(b, b + 7))):
            raise RuntimeError("MJCF: the 7 actuated joints must come first, in order")
        self._q = d.qpos[a:a + 7]
        self._speed_limits = (self.robot.velocity_limit * (1.0 + 1e-12)).tolist()
        self._qd = d.qvel[b:b + 7]
        self._zero_rotation = _readonly(np.zeros(3))
        self._command_row = np.zeros(7)  # the log's command column, with a plant
        self._gaps = None  # the cables' gap (motor - bend) per sample, while recording

    def _eye_rotation(self) -> np.ndarray:
        if not self.options.eye_rotation:
            return self._zero_rotation
        out = np.zeros(3)
        mujoco.mju_quat2Vel(out, self._data.qpos[self._eye_qadr:self._eye_qadr + 4], 1.0)
        return out

    def _make_stepper(self):
        """The per-step work: the core's stepper on MuJoCo's arrays."""
        m, d, opt = self.model, self._data, self.options
        options = {"timestep": opt.timestep, "sensor_steps": opt.sensor_steps,
                   "sclera_stiffness": opt.sclera_stiffness, "sclera_damping": opt.sclera_damping,
                   "retina_stiffness": opt.retina_stiffness, "retina_damping": opt.retina_damping,
                   "trocar_radius": opt.trocar_radius, "eye_rotation": opt.eye_rotation,
                   "coupled": self._coupled}
        if opt.plant is not None and opt.plant.shaft is not None:  # the elastic shaft
            beam = opt.plant.shaft.beam(self.robot.params.tool.shaft_length)
            options["flexural_rigidity"] = beam.flexural_rigidity
        views = {name: getattr(d, name) for name in (
            "qpos", "qvel", "ctrl", "xpos", "xmat", "site_xpos", "site_xmat", "cvel", "cdof",
            "subtree_com", "qfrc_applied")}
        if self._plant is not None:
            views["ctrl"] = self._command_row
        indices = {"qadr": int(self._qadr[0]), "dadr": int(self._dadr[0]), "tool": self._tool,
                   "tip_body": self._tip_body, "eye_body": self._eye_body,
                   "tip_site": self._tip_site, "trocar_site": self._trocar_site,
                   "robot_root": int(m.body_rootid[self._tool]),
                   "eye_root": int(m.body_rootid[self._eye_body]),
                   "eye_qadr": int(self._eye_qadr) if opt.eye_rotation else -1,
                   "snake_bodies": self._snake_bodies.tolist(),
                   "tool_dofs": dof_chain(m, self._tool), "tip_dofs": dof_chain(m, self._tip_body),
                   "eye_dofs": dof_chain(m, self._eye_body)}
        return _core.SimStepper(self._core, options, views, indices)

    def _meta(self) -> dict:
        return {"robot": self.robot.params.name, "source": self.robot.params.source,
                "joint_names": list(self.robot.joint_names), "options": self.options.to_dict()}
