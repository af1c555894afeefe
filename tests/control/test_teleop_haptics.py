"""Force feedback in the simulation: exactly zero without contact (a teleoperated run in free
space, FBG noise on), smooth and bounded with it (a bent snake pressing the retina and
retracting, the simulation's true tip force as the oracle), never from a flagged estimate; the
frame conversion against the simulation's own tip force; invariants on any estimate sequence."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from sheris.force import ForceEstimator
from sheris.force.status import Status
from sheris.sim import SimOptions, Simulation
from sheris.sim.scripted import retina_contact_configuration
from sheris.teleop import (HapticFeedback, StreamPlayer, TeleopConfig, TeleopSession,
                           force_feedback, scripted_stream, tip_force_in_eye)

from .plant import aimed

DT = 1e-3


def stats(forces) -> dict:
    """Median, p95 and peak of the device force's magnitude (N), and the share non-zero."""
    n = np.linalg.norm(np.asarray(forces), axis=1)
    return {"median": float(np.median(n)), "p95": float(np.percentile(n, 95)),
            "peak": float(n.max()), "nonzero": float(np.mean(n > 0.0))}


def _recording(haptics):
    """Wrap haptics.estimate to keep (t, estimate, tip pose) of every call."""
    calls, estimate = [], haptics.estimate

    def record(t, est, pose, index=0):
        calls.append((t, est, np.array(pose)))
        return estimate(t, est, pose, index)

    haptics.estimate = record
    return calls


@pytest.fixture(scope="module")
def free_run(robot):
    """3 s of teleoperation in free space (a 1 mm circle of the tip), FBG noise on."""
    session = TeleopSession(robot, q0=aimed(robot, np.array([0.0, 0.0, -0.009])))
    calls = _recording(session.haptics)
    player = StreamPlayer(scripted_stream("circle", duration=3.0, radius=0.01, period=2.0))
    feedback, true_force = [], []
    for _ in range(3000):
        session.play(player)
        feedback.append(session.feedback.force_in_device)
        true_force.append(session.sim.state().tip_force_in_base)
    return session, np.array(feedback), np.array(true_force), calls


def test_no_feedback_at_all_without_contact(free_run):
    session, feedback, true_force, calls = free_run
    assert np.all(true_force == 0.0) and len(calls) == 300  # free space; 100 estimates/s
    assert np.all(feedback == 0.0)  # exactly zero, every cycle
    assert "no contact" in session.status()["feedback_reason"]
    # the estimates are noisy: the old memoryless feedback (fixed 0.5 mN dead band) buzzes
    config = TeleopConfig()
    before = stats([force_feedback(tip_force_in_eye(e.tip_force_in_tip[0], pose),
                                   config).force_in_device for _, e, pose in calls])
    print("\nno contact, before:", before, " after:", stats(feedback))
    assert before["nonzero"] > 0.5 and before["p95"] > 0.03


def oblique_contact_configuration(robot, depth, q_eye=(0.0, 0.45, -0.7, 0.4, 0.0)):
    """Joints on the RCM with the shaft's roll and pitch and the snake's bend of ``q_eye`` (eye
    coordinates), inserted until the tip lies ``depth`` (m) beyond the retina sphere (negative:
    inside it), by bisection. The shaft meets the retina obliquely: the straight-on approach of
    the scripted scenes loads the snake almost along its lever, which the FBGs cannot sense."""
    q_eye = np.array(q_eye, dtype=float)
    lo, hi = 0.0, 0.03
    for _ in range(60):
        q_eye[0] = 0.5 * (lo + hi)
        tip = robot.forward(robot.from_eye(q_eye))[:3, 3]
        beyond = np.linalg.norm(tip - robot.eye.centre_in_base) - robot.eye.radius
        lo, hi = (q_eye[0], hi) if beyond < depth else (lo, q_eye[0])
    q = robot.from_eye(q_eye)
    assert robot.within_limits(q)
    return q


@pytest.fixture(scope="module")
def contact_run(robot):
    """The snake inserted at 1 mm/s from 0.4 mm before the retina to 0.6 mm past it (12 mN),
    held, retracted; a NaN grating between 1.6 s and 1.7 s. Returns per cycle: t, the rendered
    force, the simulation's true tip force and its part across the lever (what the FBGs can
    sense: along the lever it is not observable for this snake), the ForceFeedback; the
    estimates."""
    sim = Simulation(robot, SimOptions(seed=3))
    sim.reset(oblique_contact_configuration(robot, -0.0004))
    estimator = ForceEstimator.from_robot(robot)
    haptics = HapticFeedback(TeleopConfig())
    calls = _recording(haptics)
    rows = []
    for k in range(3500):
        s = sim.state()
        t = s.t
        speed = 1e-3 if t < 1.0 else (0.0 if t < 1.8 else (-1e-3 if t < 3.0 else 0.0))
        if k % 10 == 0:
            shifts = np.array(s.fbg_shifts)
            if 1.6 <= t < 1.7:
                shifts[4] = np.nan  # a grating drops out
            est = estimator.estimate(shifts, s.q)
            haptics.estimate(t, est, s.tip_pose)
            lever = s.tip_pose[:3, :3] @ est.lever_direction_in_tip[0]
            q_eye, _ = robot.to_eye(s.q)
            J = robot.from_eye_jacobian(q_eye)
        fb = haptics.step(t)
        f = np.array(s.tip_force_in_base)
        rows.append((t, fb, f, f - lever * (lever @ f)))
        sim.command_velocity(J @ np.array([speed, 0.0, 0.0, 0.0, 0.0]))
        sim.step(1)
    t = np.array([r[0] for r in rows])
    out = np.array([r[1].force_in_device for r in rows])
    truth = np.array([r[2] for r in rows])
    lateral = np.array([r[3] for r in rows])
    return t, out, truth, lateral, [r[1] for r in rows], calls


def test_contact_feedback_is_bounded_rate_limited_and_smooth(contact_run):
    t, out, truth, lateral, feedback, calls = contact_run
    c = TeleopConfig()
    magnitude = np.linalg.norm(out, axis=1)
    touching = np.linalg.norm(truth, axis=1) > 0.0
    assert touching.any() and not touching[0]
    print("\ncontact:", stats(out), " true tip force peak [N]:",
          float(np.linalg.norm(truth, axis=1).max()), " across the lever:",
          float(np.linalg.norm(lateral, axis=1).max()))
    # before the first touch: nothing
    first = int(np.argmax(touching))
    assert np.all(out[:first] == 0.0)
    # pressing: felt, and bounded
    pressing = (t > 1.2) & (t < 1.6)
    assert np.all(magnitude[pressing] > 0.05) and magnitude.max() <= c.force_limit
    # rate limited, every cycle; smooth: no more variation than the scaled true force has
    steps = np.linalg.norm(np.diff(out, axis=0), axis=1)
    assert steps.max() <= c.force_rate_limit * DT * (1 + 1e-9)
    jerk = np.linalg.norm(np.diff(out, 2, axis=0), axis=1)
    assert jerk.max() <= 2 * c.force_rate_limit * DT * (1 + 1e-9)
    # smooth: the memoryless feedback (each estimate rendered as it comes, held for 10
    # cycles) varies many times more over the run; the ripple while holding still is small
    before = np.array([force_feedback(tip_force_in_eye(e.tip_force_in_tip[0], pose),
                                      c).force_in_device for _, e, pose in calls])
    before = np.repeat(before, 10, axis=0)[:len(out)]
    variation = steps.sum()
    variation_before = np.linalg.norm(np.diff(before, axis=0), axis=1).sum()
    holding = (t > 1.2) & (t < 1.55)
    print("variation [N]: before", variation_before, "after", variation,
          " ripple while holding [N]:", float(np.std(magnitude[holding])),
          " contact, before:", stats(before))
    assert variation < variation_before / 4
    assert np.std(magnitude[holding]) < 0.25 * np.mean(magnitude[holding])
    # it points the way the retina pushes across the lever, in the device frame
    truth_in_device = lateral[pressing] @ c.R_eye_device  # rows: R_DE f = R_ED^T f
    cos = np.sum(out[pressing] * truth_in_device, axis=1) / (
        magnitude[pressing] * np.linalg.norm(truth_in_device, axis=1))
    assert cos.min() > math.cos(math.radians(25.0))
    # retracted: back to exactly zero
    assert np.all(out[t > 3.3] == 0.0)


def test_a_flagged_estimate_is_never_rendered_and_the_force_decays(contact_run):
    t, out, truth, lateral, feedback, calls = contact_run
    flagged = (t > 1.6005) & (t < 1.6995)
    assert all(not f.valid and "estimate flagged: NONFINITE" in f.reason
               for f, bad in zip(feedback, flagged) if bad)
    magnitude = np.linalg.norm(out, axis=1)
    i0 = int(np.argmax(flagged))
    decay = magnitude[i0:i0 + 100]
    assert np.all(np.diff(decay) <= 1e-15)  # decays, at the rate limit until zero
    assert decay[-1] == 0.0 and np.all(magnitude[(t > 1.66) & (t < 1.7)] == 0.0)
    assert magnitude[(t > 1.75) & (t < 1.8)].min() > 0.05  # recovers on good estimates


def test_tip_force_in_eye_matches_the_simulation(robot):
    sim = Simulation(robot)
    sim.reset(retina_contact_configuration(robot, 0.0004, bend=(0.3, -0.2)))
    s = sim.state()
    assert np.linalg.norm(s.tip_force_in_base) > 1e-3
    np.testing.assert_allclose(tip_force_in_eye(s.tip_force_in_tip, s.tip_pose),
                               s.tip_force_in_base, rtol=0, atol=1e-15)


# ---- invariants on any estimate sequence ----------------------------------------------------
_estimate = st.tuples(
    st.floats(0.001, 0.05),  # time step (s)
    st.lists(st.floats(-0.05, 0.05), min_size=3, max_size=3),  # tip force in T (N)
    st.floats(0.0, 3e-3),  # std per component (N)
    st.sampled_from([0, int(Status.AXIAL_UNOBSERVABLE), int(Status.NONFINITE),
                     int(Status.DEAD_GRATING), 1 << 14]),  # 1 << 14: a bit added later
    st.lists(st.floats(-math.pi, math.pi), min_size=3, max_size=3))  # tip orientation


@settings(max_examples=200, deadline=None)
@given(st.lists(_estimate, min_size=1, max_size=40))
def test_feedback_invariants_for_any_estimates(sequence):
    c = TeleopConfig()
    h = HapticFeedback(c)
    t, previous = 0.0, np.zeros(3)
    for dt, f, std, status, rpy in sequence:
        pose = np.eye(4)
        pose[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
        est = SimpleNamespace(status=np.array([status]), tip_force_in_tip=np.array([f]),
                              tip_force_std_in_tip=np.full((1, 3), std))
        goal = h.estimate(t, est, pose)
        if status & ~int(Status.AXIAL_UNOBSERVABLE):
            assert not goal.valid and np.all(goal.force_in_device == 0.0)
            assert goal.reason.startswith("estimate flagged")
        elif np.linalg.norm(f) <= c.force_deadband:
            assert h.deadband >= c.force_deadband
        for k in range(int(round(dt / DT))):
            t += DT
            out = h.step(t).force_in_device
            assert np.linalg.norm(out) <= c.force_limit * (1 + 1e-12)
            assert np.linalg.norm(out - previous) <= c.force_rate_limit * DT * (1 + 1e-9)
            previous = out
