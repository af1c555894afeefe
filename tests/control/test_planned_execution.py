"""A path planned around the lens by ``sheris.planning`` is followed by the constrained
controller in the simulation: planning and control judge the lens by the same (exact)
distance, so a path the planner finds clear is not pushed off by the controller's rows.

The planner's margins are set to the controller's clearances (``lens_margin = lens_clearance``,
``light_pipe_margin = light_pipe_clearance``, ``rcm_tolerance`` the controller's): a planned
configuration then meets every clearance the controller enforces, since the planner's capsules
are never farther from the lens than the controller's axis points and shaft segment.
"""

import numpy as np
import pytest

from sheris.control import Controller, ControllerConfig
from sheris.control.constraints import ConstraintModel
from sheris.control.modes import ControlLoop, TrajectoryMode
from sheris.planning import Planner, PlanningOptions, ValidityOptions
from sheris.sim import SimOptions, Simulation

# in front of the lens and behind it (eye coordinates: dist, roll_rod, pitch_rod, pitch_snake,
# yaw_snake; m, rad): the straight line between them crosses the lens
LENS_FRONT = [0.0005, 0.8911, -0.7726, -0.4954, -0.6748]
LENS_BEHIND = [0.0079, 0.8224, -0.0752, -0.526, -0.5826]
TOL = 1e-9  # m: rounding in the recorded clearances


def test_a_path_planned_around_the_lens_is_tracked(robot):
    # every cycle "ok" is asserted below: the largest budget keeps a loaded machine's rare
    # deadline cycle (stolen time on the thread clock) out of a tracking test
    config = ControllerConfig(cycle_budget=1.0)
    validity = ValidityOptions(lens_margin=config.lens_clearance,
                               light_pipe_margin=config.light_pipe_clearance,
                               rcm_tolerance=config.rcm_tolerance)
    planner = Planner(robot, PlanningOptions(roadmap_nodes=300, validity=validity), seed=1)
    assert planner.plan_eye(LENS_FRONT, LENS_BEHIND, method="linear").status == "linear_blocked"
    result = planner.plan_eye(LENS_FRONT, LENS_BEHIND)
    assert result.ok and result.planner == "PRM"
    traj = planner.time(result, limit_fraction=0.5).tip_trajectory()

    sim = Simulation(robot, SimOptions(seed=0))
    sim.reset(traj.q_start)
    loop = ControlLoop(Controller(robot, config), TrajectoryMode(traj, start_time=0.0))
    rec = sim.run(traj.duration + 0.2, controller=loop, record=True)

    p_ref, _ = traj.reference(rec.t)
    err = np.linalg.norm(robot.eye.to_eye(rec.tip_pose[:, :3, 3]) - p_ref, axis=1)
    assert np.sqrt(np.mean(err ** 2)) <= 20e-6
    assert rec.rcm_error.max() <= 50e-6
    # zero violations: no cycle relaxed a constraint, and every recorded state keeps the
    # controller's clearances
    assert {out.status for _, out, *_ in loop.log} == {"ok"}
    model = ConstraintModel(robot, config)
    lens = []
    for q in rec.q:
        e, _ = robot.rcm_error_vector(q)
        c = model.clearances(robot.link_frames(q), e)
        assert c.rcm_error <= config.rcm_tolerance + TOL
        assert c.retina >= robot.eye.retina_margin - TOL
        assert c.lens >= config.lens_clearance - TOL
        assert c.light_pipe >= config.light_pipe_clearance - TOL
        lens.append(c.lens)
    # the path does pass the lens closely (within 0.5 mm of the clearance)
    assert min(lens) < config.lens_clearance + 0.5e-3
    report = planner.checker.check_q(rec.q)
    assert np.all(report.valid), report.reasons(report.first_invalid())
    assert rec.t[-1] == pytest.approx(traj.duration + 0.2, abs=2e-3)
