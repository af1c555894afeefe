"""Force sensing: accuracy with 1.5 pm noise and 200-sample averaging, and estimation speed.

Accuracy: random in-eye configurations (dist 4-20 mm, roll and tilt within ±0.3 rad, snake
bend within its limits, tip inside the eye), random tip forces (ball of 10 mN) and sclera
forces (ball of 100 mN); each configuration's shifts are the mean of 200 noisy interrogator
samples (1.5 pm std per grating each). Errors against the truth:

* tip force, what segment I resolves (the part perpendicular to its lever), every sample;
* tip force in 3-D where the estimator reports the component along the lever observable, and
  the along-lever component's error over all bent samples had it been reported everywhere;
* sclera force (lateral, base frame); insertion depth where the sclera force is >= 5 mN.

Every configuration also gets a random temperature change of up to ±5 °C per segment (the
common-mode removal makes it irrelevant, as the tests show exactly).

Speed: estimation time per sample for N samples with a configuration each (kinematics
included) and for one configuration, against two baselines that solve the same 6-reading,
5-unknown linear model (tip force 3, sclera force 2) by weighted least squares: a per-sample
loop (``Robot.link_frames`` + ``numpy.linalg.solve``) and the batched ``numpy.linalg.solve``
on stacked normal equations. One sample per call, as a 1 kHz loop calls them (a different
configuration each call): ``FbgSensor.wavelength_shifts``, ``ForceEstimator.estimate`` and
the simulation's FBG read (``kinematics.geometry`` of one row + ``shifts_from_geometry``),
side by side with the batched time per sample of the same work. Medians of the repeats, run
interleaved; the machine is shared, so the numbers carry the load of the moment.

OpenBLAS runs single-threaded here (unless OPENBLAS_NUM_THREADS is set): only the baselines
call it (sheris.force uses no BLAS), and after their LAPACK calls its idle threads spin on the
2 cores, which measured the single-sample loops up to 2x slower; the batched baseline is no
slower single-threaded (its matrices are 5x5).

The C++ core's one-sample path against the Python float path it replaced
(``wavelength_shifts_floats``, ``estimate_floats``), side by side in this process: sensor,
estimate, and both (the target: <= 3 µs together, >= 10x faster), median of interleaved
repeats of a loop of single calls, and the p99 of single calls timed one by one; the core's
estimate also with the fields a loop reads (tip and sclera force, status) and all 14; and the
lean path (``sheris.force.readout.OneSampleReadout``: sensor and estimate in one core call,
into buffers made once), whose time is the target's.

ForceMonitor: ``ForceMonitor.step`` per sample (a stream at one configuration, as a 1 kHz
loop calls it; the step in the core) beside the Python step it replaced (``PythonStepMonitor``,
the baseline) and the one-sample ``estimate`` of the same samples, interleaved; and with
``--faults R`` the fault campaign of docs/force.md: R runs of 300 samples for each grating and
fault kind (dead, stuck, jump, drift; onset uniform in samples 30-150, random configuration,
loads, temperature ramp), plus healthy runs for the false-alarm rate: latency to the flag
(median, p95, max), misses, and the worst unflagged error in std after the 100-sample latency.

    .venv/bin/python benchmarks/force.py [--samples 4000] [--speed 100000] [--repeats 7]
        [--faults 0] [--healthy 20000] [--json]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy loads OpenBLAS

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from sheris import Robot  # noqa: E402
from sheris.force import FbgSensor, ForceEstimator, ForceMonitor  # noqa: E402
from sheris.force.campaign import (FAULT_KINDS, fault_run, random_configurations,  # noqa: E402
                                   random_loads, run_monitor)
from sheris.force.monitor import PythonStepMonitor  # noqa: E402
from sheris.force.readout import OneSampleReadout  # noqa: E402
from sheris.sim.sensors import SMALL_BLOCK  # noqa: E402

AVERAGED = 200
TARGETS = {"tip_mN": 0.3, "sclera_mN": 2.0, "depth_mm": 0.5, "time_us": 2.0, "one_call_us": 30.0,
           "core_pair_us": 3.0, "core_ratio": 10.0}


def rms(a) -> float:
    a = np.asarray(a)
    return float(np.sqrt(np.mean(a ** 2))) if a.size else float("nan")


def accuracy(robot, sensor, estimator, n, rng) -> dict:
    q = random_configurations(robot, rng, n)
    tip, sclera = random_loads(rng, n)
    shifts = np.empty((n, 9))
    for lo in range(0, n, 500):  # the mean of 200 raw interrogator samples per configuration
        hi = min(lo + 500, n)
        dT = np.repeat(rng.uniform(-5.0, 5.0, (hi - lo, 3)), AVERAGED, 0)
        raw = sensor.wavelength_shifts_batch(
            np.repeat(q[lo:hi], AVERAGED, 0), np.repeat(tip[lo:hi], AVERAGED, 0),
            np.repeat(sclera[lo:hi], AVERAGED, 0), temperature_change=dT, noise=True, rng=rng)
        shifts[lo:hi] = raw.reshape(hi - lo, AVERAGED, 9).mean(axis=1)
    e = estimator.estimate(shifts, q, n_averaged=AVERAGED)
    g = estimator.kinematics.geometry(q)
    z = g.shaft_axis_in_base
    sclera_lat = sclera - np.sum(sclera * z, 1)[:, None] * z
    lever = e.lever_direction_in_tip
    along = np.sum(tip * lever, 1)
    tip_perp = tip - along[:, None] * lever
    est_perp = e.tip_force_in_tip - np.sum(e.tip_force_in_tip * lever, 1)[:, None] * lever
    obs = e.axial_observable
    # the along-lever component everywhere (what a 3-D report would carry where flagged)
    bent = np.hypot(*g.tip_in_snake_base[:, :2].T) > 1e-9
    f_all = _along_lever(estimator, shifts, q)
    tight = bent & (e.axial_std <= TARGETS["tip_mN"] * 1e-3)  # a limit at the target instead
    big = np.linalg.norm(sclera_lat, axis=1) >= 0.005
    known = e.depth_known
    depth_err = (e.insertion_depth - g.dist)[big & known]
    return {
        "samples": n,
        "tip_perp_rms_mN": 1e3 * rms(np.linalg.norm(est_perp - tip_perp, axis=1)),
        "tip_lateral_in_tip_rms_mN": 1e3 * rms(
            (e.tip_force_in_tip[:, :2] - np.where(obs[:, None], tip, tip_perp)[:, :2])),
        "tip_3d_rms_mN_where_observable": 1e3 * rms(
            np.linalg.norm(e.tip_force_in_tip - tip, axis=1)[obs]),
        "observable_fraction": float(obs.mean()),
        "tip_along_lever_rms_mN_all_bent": 1e3 * rms((f_all - along)[bent]),
        "tip_3d_rms_mN_where_axial_std_le_target": 1e3 * rms(np.hypot(
            np.linalg.norm(est_perp - tip_perp, axis=1), f_all - along)[tight]),
        "fraction_axial_std_le_target": float(tight.mean()),
        "axial_std_median_mN": 1e3 * float(np.median(e.axial_std[bent])),
        "sclera_rms_mN": 1e3 * rms(np.linalg.norm(e.sclera_force_in_base - sclera_lat, axis=1)),
        "sclera_max_mN": 1e3 * float(np.max(np.linalg.norm(
            e.sclera_force_in_base - sclera_lat, axis=1))),
        "depth_rms_mm_sclera_ge_5mN": 1e3 * rms(depth_err),
        "depth_max_mm_sclera_ge_5mN": 1e3 * float(np.abs(depth_err).max()),
        "depth_known_fraction_sclera_ge_5mN": float(known[big].mean()),
        "best_axial_std_mN": 1e3 * best_axial_std(robot, estimator),
    }


def _along_lever(estimator, shifts, q) -> np.ndarray:
    """The estimator's along-lever tip component for every sample (no observability cut)."""
    params = estimator.params
    huge = dataclasses.replace(params.estimator, axial_std_limit=1e9)
    loose = ForceEstimator(estimator.robot, dataclasses.replace(params, estimator=huge))
    e = loose.estimate(shifts, q, n_averaged=AVERAGED)
    return np.sum(e.tip_force_in_tip * e.lever_direction_in_tip, 1)


def best_axial_std(robot, estimator) -> float:
    """The smallest std of the along-lever tip component over a grid of in-eye configurations:
    the best the nominal sensor can do with 200-sample averaging."""
    grid = np.array([[d, 0.0, 0.0, p, y] for d in np.linspace(0.004, 0.02, 17)
                     for p in np.linspace(-0.785, 0.785, 9) for y in np.linspace(-0.785, 0.785, 9)])
    q = robot.from_eye_batch(grid)
    inside = robot.eye.depth_inside(robot.forward_batch(q)[:, :3, 3]) > robot.eye.retina_margin
    # the std does not depend on the shifts; not exactly 0 (that reads as a dead grating)
    e = estimator.estimate(np.full((int(inside.sum()), 9), 1e-15), q[inside],
                           n_averaged=AVERAGED)
    return float(np.min(e.axial_std))


# ---- baselines ------------------------------------------------------------------------------

class Baseline:
    """The same linear model solved per sample: readings (6) = A(q) x, x = (F_S, F_s lateral),
    weighted least squares through the normal equations."""

    def __init__(self, estimator):
        self.robot = robot = estimator.robot
        self.a = estimator.params.segment_positions
        self.W = estimator.model.W
        self.weights = 1.0 / np.sqrt(np.concatenate([np.diag(c) for c in
                                                     estimator.model.unit_cov]))
        self.i_s = robot.frame_names.index("snake_base")
        self.trocar = robot.eye.instrument_trocar_in_base
        self.bias = estimator.calibration.bias

    def model(self, p_ts, dist):
        """A (6, 5): y_j = (p_z + a_j) F_lat - F_z p_xy + (a_j - d) F_s."""
        A = np.zeros((6, 5))
        for j, a in enumerate(self.a):
            r = slice(2 * j, 2 * j + 2)
            A[r, 0:2] = (p_ts[2] + a) * np.eye(2)
            A[r, 2] = -p_ts[:2]
            if a > dist:
                A[r, 3:5] = (a - dist) * np.eye(2)
        return A * self.weights[:, None]

    def loop(self, shifts, q):
        out = np.empty((len(q), 5))
        for i in range(len(q)):
            frames = self.robot.link_frames(q[i])
            S, T = frames[self.i_s], frames[-1]
            p_ts = S[:3, :3].T @ (T[:3, 3] - S[:3, 3])
            dist = S[:3, 2] @ (S[:3, 3] - self.trocar)
            A = self.model(p_ts, dist)
            y = ((shifts[i] - self.bias) @ self.W) * self.weights
            out[i] = np.linalg.solve(A.T @ A, A.T @ y)
        return out

    def batched(self, shifts, q):
        frames = self.robot.link_frames_batch(q)
        S, T = frames[:, self.i_s], frames[:, -1]
        p_ts = np.einsum("nji,nj->ni", S[:, :3, :3], T[:, :3, 3] - S[:, :3, 3])
        dist = np.einsum("ni,ni->n", S[:, :3, 2], S[:, :3, 3] - self.trocar)
        n = len(q)
        A = np.zeros((n, 6, 5))
        for j, a in enumerate(self.a):
            A[:, 2 * j, 0] = A[:, 2 * j + 1, 1] = p_ts[:, 2] + a
            A[:, 2 * j:2 * j + 2, 2] = -p_ts[:, :2]
            lever = np.where(a > dist, a - dist, 0.0)
            A[:, 2 * j, 3] = A[:, 2 * j + 1, 4] = lever
        A *= self.weights[None, :, None]
        y = ((shifts - self.bias) @ self.W) * self.weights
        At = np.swapaxes(A, 1, 2)
        return np.linalg.solve(At @ A, (At @ y[..., None]))[..., 0]


def timed(f, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def speed(robot, sensor, estimator, n, repeats, rng) -> dict:
    q = random_configurations(robot, rng, n)
    tip, sclera = random_loads(rng, n)
    shifts = sensor.wavelength_shifts_batch(q, tip, sclera, noise=True, rng=rng,
                                            n_averaged=AVERAGED)
    base = Baseline(estimator)
    n_loop = min(n, 2000)
    # correctness of the baselines: noise-free, they give the same forces
    clean = sensor.wavelength_shifts_batch(q[:50], tip[:50], sclera[:50])
    ref = estimator.estimate(clean, q[:50], n_averaged=AVERAGED)
    x = base.loop(clean, q[:50])
    g50 = estimator.kinematics.geometry(q[:50])
    tip_T = np.einsum("nji,nj->ni", g50.R_snake_base_tip, x[:, :3])
    sclera_B = np.einsum("nij,nj->ni", g50.R_base_snake_base[:, :, :2], x[:, 3:])
    agree = max(float(np.abs(tip_T - ref.tip_force_in_tip)[ref.axial_observable].max()),
                float(np.abs(sclera_B - ref.sclera_force_in_base).max()))
    assert np.allclose(base.batched(clean, q[:50]), x, rtol=1e-9, atol=1e-12)
    geometry = estimator.kinematics.geometry(q)
    n_one = min(n, 2000)  # one sample per call: a loop over this many
    kin = sensor.kinematics
    cases = {
        "sensor_per_sample_q": lambda: sensor.wavelength_shifts_batch(q, tip, sclera),
        "estimate_per_sample_q": lambda: estimator.estimate(shifts, q, n_averaged=AVERAGED),
        "kinematics_only": lambda: estimator.kinematics.geometry(q),
        "estimator_only": lambda: estimator.estimate_from_geometry(shifts, geometry,
                                                                   n_averaged=AVERAGED),
        "estimate_one_q": lambda: estimator.estimate(shifts, q[0], n_averaged=AVERAGED),
        "baseline_batched_solve": lambda: base.batched(shifts, q),
    }
    one_call = {
        "sensor_one_call": lambda: [sensor.wavelength_shifts(q[i], tip[i], sclera[i])
                                    for i in range(n_one)],
        "estimate_one_call": lambda: [estimator.estimate(shifts[i], q[i], n_averaged=AVERAGED)
                                      for i in range(n_one)],
        "sim_fbg_read_one_call": lambda: [sensor.shifts_from_geometry(
            kin.geometry(q[i:i + 1]), tip[i:i + 1], sclera[i:i + 1], noise=True, rng=rng)
            for i in range(n_one)],
    }
    results = {k: [] for k in (*cases, *one_call)}
    loop = []
    for _ in range(repeats):  # interleaved, so the machine's load hits all cases alike
        for k, f in cases.items():
            results[k].append(timed(f, 1) / n * 1e6)
        for k, f in one_call.items():
            results[k].append(timed(f, 1) / n_one * 1e6)
    for _ in range(max(1, repeats // 3)):
        loop.append(timed(lambda: base.loop(shifts[:n_loop], q[:n_loop]), 1) / n_loop * 1e6)
    out = {k: statistics.median(v) for k, v in results.items()}
    out["ratio_sensor_one_call_over_batched"] = out["sensor_one_call"] / out[
        "sensor_per_sample_q"]
    out["ratio_estimate_one_call_over_batched"] = out["estimate_one_call"] / out[
        "estimate_per_sample_q"]
    out["baseline_loop_solve"] = statistics.median(loop)
    out["ratio_loop_over_ours"] = out["baseline_loop_solve"] / out["estimate_per_sample_q"]
    out["ratio_batched_over_ours"] = out["baseline_batched_solve"] / out["estimate_per_sample_q"]
    out["samples"] = n
    out["baseline_agrees_N"] = agree
    return out


def core_speed(robot, sensor, estimator, repeats, rng, n=2000) -> dict:
    """µs per call, one sample a call at a new configuration each: the C++ core's path and the
    Python float path, interleaved repeats (median) and single calls (p99)."""
    q = random_configurations(robot, rng, n)
    tip, sclera = random_loads(rng, n)
    shifts = sensor.wavelength_shifts_batch(q, tip, sclera, noise=True, rng=rng)
    fields = [f.name for f in dataclasses.fields(estimator.estimate(shifts[0], q[0]))]

    def read3(e):
        return e.tip_force_in_tip, e.sclera_force_in_base, e.status

    def read_all(e):
        return [getattr(e, name) for name in fields]

    paths = {}
    for name, shifts_of, estimate_of in (
            ("core", sensor.wavelength_shifts, estimator.estimate),
            ("python", sensor.wavelength_shifts_floats, estimator.estimate_floats)):
        paths[f"{name}_sensor"] = lambda i, f=shifts_of: f(q[i], tip[i], sclera[i])
        paths[f"{name}_estimate"] = lambda i, f=estimate_of: f(shifts[i], q[i])
        paths[f"{name}_pair"] = lambda i, f=shifts_of, g=estimate_of: g(
            f(q[i], tip[i], sclera[i]), q[i])
    readout = OneSampleReadout(sensor, estimator)  # the lean path: one call, buffers made once
    paths["readout_pair"] = lambda i: readout(q[i], tip[i], sclera[i])
    paths["readout_pair_read3"] = lambda i: (readout(q[i], tip[i], sclera[i]),
                                             readout.tip_force_in_tip, readout.sclera_force_in_base)
    paths["core_estimate_read3"] = lambda i: read3(estimator.estimate(shifts[i], q[i]))
    paths["core_estimate_read_all"] = lambda i: read_all(estimator.estimate(shifts[i], q[i]))
    paths["python_estimate_read3"] = lambda i: read3(estimator.estimate_floats(shifts[i], q[i]))
    loops = {k: [] for k in paths}
    cpu = {k: [] for k in paths}
    for _ in range(repeats):
        for k, f in paths.items():
            t0, c0 = time.perf_counter(), time.thread_time()
            for i in range(n):
                f(i)
            loops[k].append((time.perf_counter() - t0) / n * 1e6)
            cpu[k].append((time.thread_time() - c0) / n * 1e6)
    out = {}
    for k, f in paths.items():
        single = []
        for i in range(n):
            t0 = time.perf_counter_ns()
            f(i)
            single.append((time.perf_counter_ns() - t0) * 1e-3)
        out[k] = statistics.median(loops[k])
        out[k + "_cpu"] = statistics.median(cpu[k])
        out[k + "_p99"] = float(np.percentile(single, 99))
    for k in ("sensor", "estimate", "pair"):
        out[f"ratio_{k}"] = out[f"python_{k}"] / out[f"core_{k}"]
        out[f"ratio_{k}_cpu"] = out[f"python_{k}_cpu"] / out[f"core_{k}_cpu"]
    out["ratio_estimate_read3"] = out["python_estimate_read3"] / out["core_estimate_read3"]
    for k in ("readout_pair", "readout_pair_read3"):
        out[f"ratio_python_pair_over_{k}"] = out["python_pair"] / out[k]
        out[f"ratio_python_pair_over_{k}_cpu"] = out["python_pair_cpu"] / out[k + "_cpu"]
    out["ratio_core_pair_over_readout"] = out["core_pair"] / out["readout_pair"]
    out["calls"] = n
    return out


class NumpyEvidenceMonitor(ForceMonitor):
    """The monitor with its evidence on numpy (the path before the core's): the baseline."""

    def _evidence(self, x, q, sigma, bad):
        self._update(~bad, *self.evidence_numpy(x, self.estimator.kinematics.columns_one(q),
                                                sigma, bad))


def monitor_speed(sensor, estimator, repeats, rng, n=2000) -> dict:
    """µs per sample: ForceMonitor.step against ForceEstimator.estimate, one sample a call,
    the same healthy stream (one configuration, moving loads), interleaved repeats."""
    run = fault_run(sensor, rng, "none", 0, samples=n, onset=0)
    monitor = ForceMonitor(estimator)

    def steps():
        monitor.reset()
        for i in range(n):
            monitor.step(run.shifts[i], run.q)

    def estimates():
        for i in range(n):
            estimator.estimate(run.shifts[i], run.q)

    numpy_monitor = NumpyEvidenceMonitor(estimator)
    python_monitor = PythonStepMonitor(estimator)  # the step in Python: the path before

    def python_steps():
        python_monitor.reset()
        for i in range(n):
            python_monitor.step(run.shifts[i], run.q)

    # a moving configuration (a new q every sample: the evidence's basis is computed anew)
    moving = run.q + rng.normal(0.0, 1e-5, (n, 7))

    def steps_moving():
        monitor.reset()
        for i in range(n):
            monitor.step(run.shifts[i], moving[i])

    def python_steps_moving():
        python_monitor.reset()
        for i in range(n):
            python_monitor.step(run.shifts[i], moving[i])

    def numpy_steps():
        numpy_monitor.reset()
        for i in range(n):
            numpy_monitor.step(run.shifts[i], run.q)

    per = {"monitor_step": [], "estimate_one_call": [], "monitor_step_cpu": [],
           "estimate_one_call_cpu": [], "numpy_evidence_monitor_step": [],
           "python_monitor_step": [], "python_monitor_step_cpu": [],
           "monitor_step_moving_cpu": [], "python_monitor_step_moving_cpu": []}
    single = []
    for _ in range(repeats):
        per["monitor_step"].append(timed(steps, 1) / n * 1e6)
        per["estimate_one_call"].append(timed(estimates, 1) / n * 1e6)
        per["numpy_evidence_monitor_step"].append(timed(numpy_steps, 1) / n * 1e6)
        per["python_monitor_step"].append(timed(python_steps, 1) / n * 1e6)
        # thread CPU time too: on the shared machine it moves less with the load
        for key, f in (("monitor_step_cpu", steps), ("estimate_one_call_cpu", estimates),
                       ("python_monitor_step_cpu", python_steps),
                       ("monitor_step_moving_cpu", steps_moving),
                       ("python_monitor_step_moving_cpu", python_steps_moving)):
            t0 = time.thread_time()
            f()
            per[key].append((time.thread_time() - t0) / n * 1e6)
    monitor.reset()
    for i in range(n):  # each call on its own, for the p99 a 1 kHz loop sees
        t0 = time.perf_counter()
        monitor.step(run.shifts[i], run.q)
        single.append((time.perf_counter() - t0) * 1e6)
    out = {k: statistics.median(v) for k, v in per.items()}
    out["monitor_step_p99"] = float(np.percentile(single, 99))
    out["monitor_step_max"] = float(np.max(single))
    out["ratio_monitor_over_estimate"] = out["monitor_step"] / out["estimate_one_call"]
    out["ratio_python_step_over_core"] = out["python_monitor_step"] / out["monitor_step"]
    out["ratio_python_step_over_core_cpu"] = out["python_monitor_step_cpu"] / out[
        "monitor_step_cpu"]
    out["ratio_python_step_over_core_moving_cpu"] = out["python_monitor_step_moving_cpu"] / out[
        "monitor_step_moving_cpu"]
    out["ratio_numpy_evidence_over_core"] = out["numpy_evidence_monitor_step"] / out[
        "monitor_step"]
    out["ratio_monitor_over_estimate_cpu"] = out["monitor_step_cpu"] / out[
        "estimate_one_call_cpu"]
    return out


def fault_table(sensor, estimator, runs, healthy, seed) -> dict:
    """The fault campaign: per kind the latency (samples from the onset to the flag) and the
    worst unflagged error (in std) after 100 samples; healthy runs: declared faults."""
    monitor = ForceMonitor(estimator)
    table = {}
    for kind in FAULT_KINDS:
        lat, worst, misses, false_alarms, wrong = [], [], 0, 0, 0
        for grating in range(9):
            for r in range(runs):
                rng = np.random.default_rng([seed, FAULT_KINDS.index(kind), grating, r])
                run = fault_run(sensor, rng, kind, grating, onset=int(rng.integers(30, 151)))
                o = run_monitor(monitor, run)
                false_alarms += o.false_alarm
                if o.latency is None:
                    misses += 1
                else:
                    lat.append(o.latency)
                wrong += bool(set(o.declared) - {grating})
                worst.append(o.worst_after)
        lat = np.array(lat) if lat else np.array([np.nan])
        table[kind] = {"runs": 9 * runs, "latency_median": float(np.median(lat)),
                       "latency_p95": float(np.percentile(lat, 95)),
                       "latency_max": float(np.max(lat)), "missed": misses,
                       "over_100": int(np.sum(lat > 100)), "false_alarms": false_alarms,
                       "also_declared_other_gratings": wrong,
                       "worst_unflagged_after_100_std": float(np.max(worst))}
    declared, samples, worst = 0, 0, 0.0
    per_run = 2000
    for r in range(max(1, healthy // per_run)):
        run = fault_run(sensor, np.random.default_rng([seed, 99, r]), "none", 0,
                        samples=per_run, onset=0)
        o = run_monitor(monitor, run, settle=0)
        declared += len(o.declared)
        samples += per_run
        worst = max(worst, o.worst_after)
    table["healthy"] = {"samples": samples, "declared_faults": declared,
                        "false_alarm_rate_per_sample": declared / samples,
                        "worst_unflagged_std": worst}
    return table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=4000, help="accuracy: configurations")
    ap.add_argument("--speed", type=int, default=100000, help="speed: samples per call")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--faults", type=int, default=0,
                    help="fault campaign: runs per grating and kind (0: skip)")
    ap.add_argument("--healthy", type=int, default=20000,
                    help="fault campaign: healthy samples for the false-alarm rate")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    robot = Robot.reference()
    sensor = FbgSensor.from_robot(robot)
    estimator = ForceEstimator.from_robot(robot)
    rng = np.random.default_rng(args.seed)
    load_start = os.getloadavg()
    acc = accuracy(robot, sensor, estimator, args.samples, rng)
    spd = speed(robot, sensor, estimator, args.speed, args.repeats, rng)
    core = core_speed(robot, sensor, estimator, args.repeats, rng)
    mon = monitor_speed(sensor, estimator, args.repeats, rng)
    faults = fault_table(sensor, estimator, args.faults, args.healthy, args.seed) \
        if args.faults else None
    load = {"start": load_start, "end": os.getloadavg()}
    if args.json:
        print(json.dumps({"accuracy": acc, "speed_us_per_sample": spd, "core_us": core,
                          "monitor_us": mon,
                          "faults": faults, "targets": TARGETS, "load_average": load},
                         indent=2))
        return
    print(f"accuracy: {acc['samples']} configurations, 1.5 pm noise, {AVERAGED}-sample means")
    rows = [
        ("tip force, segment I's two components (RMS |err|)", acc["tip_perp_rms_mN"], "mN",
         TARGETS["tip_mN"]),
        ("tip force x_T, y_T per component (RMS)", acc["tip_lateral_in_tip_rms_mN"], "mN",
         TARGETS["tip_mN"]),
        ("tip force 3-D where observable (RMS |err|)", acc["tip_3d_rms_mN_where_observable"],
         "mN", TARGETS["tip_mN"]),
        ("  observable fraction (axial_std_limit 1 mN)", acc["observable_fraction"], "", None),
        ("tip force 3-D where its std <= 0.3 mN (RMS |err|)",
         acc["tip_3d_rms_mN_where_axial_std_le_target"], "mN", TARGETS["tip_mN"]),
        ("  fraction of samples", acc["fraction_axial_std_le_target"], "", None),
        ("tip force along the lever, all bent (RMS)", acc["tip_along_lever_rms_mN_all_bent"],
         "mN", TARGETS["tip_mN"]),
        ("  median std along the lever", acc["axial_std_median_mN"], "mN", None),
        ("  best std along the lever (45° bend, deepest)", acc["best_axial_std_mN"], "mN",
         TARGETS["tip_mN"]),
        ("sclera force (RMS |err|)", acc["sclera_rms_mN"], "mN", TARGETS["sclera_mN"]),
        ("insertion depth, sclera >= 5 mN (RMS)", acc["depth_rms_mm_sclera_ge_5mN"], "mm",
         TARGETS["depth_mm"]),
        ("  reported known among sclera >= 5 mN", acc["depth_known_fraction_sclera_ge_5mN"], "",
         None),
    ]
    for name, value, unit, target in rows:
        t = "" if target is None else f"target <= {target}  {'ok' if value <= target else 'MISSED'}"
        print(f"  {name:<52} {value:9.4f} {unit:<3} {t}")
    print(f"speed: {spd['samples']} samples per call, µs per sample (median of "
          f"{args.repeats})")
    for k in ("estimate_per_sample_q", "kinematics_only", "estimator_only", "estimate_one_q",
              "baseline_batched_solve", "baseline_loop_solve"):
        print(f"  {k:<28} {spd[k]:9.3f}")
    print(f"  ratio loop / ours {spd['ratio_loop_over_ours']:.0f}x, batched solve / ours "
          f"{spd['ratio_batched_over_ours']:.1f}x (baselines agree to "
          f"{spd['baseline_agrees_N']:.1e} N noise-free); target <= {TARGETS['time_us']} µs")
    limit = TARGETS["one_call_us"]
    print(f"one sample per call (a new configuration each), µs per call, against the batched "
          f"µs per sample; target <= {limit} µs a call")
    for name, one, batched in (("sensor, wavelength_shifts", "sensor_one_call",
                                "sensor_per_sample_q"),
                               ("estimator, estimate", "estimate_one_call",
                                "estimate_per_sample_q")):
        ok = "ok" if spd[one] <= limit else "MISSED"
        print(f"  {name:<28} {spd[one]:9.2f}  batched {spd[batched]:6.3f}  "
              f"ratio {spd[one] / spd[batched]:5.1f}x  {ok}")
    print(f"  {'simulation FBG read, batch':<28} {spd['sim_fbg_read_one_call']:9.2f}  (geometry "
          f"of one row + shifts_from_geometry, with noise: the batch path, which the simulation "
          f"now takes for blocks over {SMALL_BLOCK} samples only)")
    print(f"one sample per call, the C++ core against the Python float path it replaced "
          f"(same process, interleaved; {core['calls']} calls, median of {args.repeats} / p99 "
          f"of single calls, µs)")
    print(f"  {'':<28} {'core':>9} {'p99':>7}   {'python':>8} {'p99':>7}   ratio   "
          f"thread CPU: core, python, ratio")
    for name, key in (("sensor, wavelength_shifts", "sensor"), ("estimator, estimate", "estimate"),
                      ("sensor + estimate", "pair"),
                      ("estimate + read 3 fields", "estimate_read3")):
        cpu = (f"   {core['core_' + key + '_cpu']:6.2f} {core['python_' + key + '_cpu']:7.2f} "
               f"{core['ratio_' + key + '_cpu']:5.1f}x" if key != "estimate_read3" else "")
        print(f"  {name:<28} {core['core_' + key]:9.2f} {core['core_' + key + '_p99']:7.2f}   "
              f"{core['python_' + key]:8.2f} {core['python_' + key + '_p99']:7.2f}   "
              f"{core['ratio_' + key]:5.1f}x{cpu}")
    print(f"  {'estimate + read all 14':<28} {core['core_estimate_read_all']:9.2f} "
          f"{core['core_estimate_read_all_p99']:7.2f}")
    for name, key in (("readout (lean): both, 1 call", "readout_pair"),
                      ("  + read tip and sclera", "readout_pair_read3")):
        print(f"  {name:<28} {core[key]:9.2f} {core[key + '_p99']:7.2f}   "
              f"{core['python_pair']:8.2f} {core['python_pair_p99']:7.2f}   "
              f"{core['ratio_python_pair_over_' + key]:5.1f}x   {core[key + '_cpu']:6.2f} "
              f"{core['python_pair_cpu']:7.2f} "
              f"{core['ratio_python_pair_over_' + key + '_cpu']:5.1f}x")
    print(f"  the API pair (wavelength_shifts + estimate) over the readout: "
          f"{core['ratio_core_pair_over_readout']:.2f}x")
    ok = core["readout_pair"] <= TARGETS["core_pair_us"] and core[
        "ratio_python_pair_over_readout_pair"] >= TARGETS["core_ratio"]
    print(f"  target: sensor + estimate <= {TARGETS['core_pair_us']} µs (the readout) and >= "
          f"{TARGETS['core_ratio']:.0f}x the Python path: {'ok' if ok else 'MISSED'}")
    print(f"  {'monitor, ForceMonitor.step':<28} {mon['monitor_step']:9.2f}  Python step "
          f"{mon['python_monitor_step']:6.1f}  ratio {mon['ratio_python_step_over_core']:5.1f}x"
          f"  (thread CPU {mon['monitor_step_cpu']:.2f} / {mon['python_monitor_step_cpu']:.1f}, "
          f"{mon['ratio_python_step_over_core_cpu']:.1f}x)")
    print(f"  {'  moving configuration':<28} thread CPU {mon['monitor_step_moving_cpu']:.2f} / "
          f"{mon['python_monitor_step_moving_cpu']:.1f} (Python step), "
          f"{mon['ratio_python_step_over_core_moving_cpu']:.1f}x")
    print(f"  {'monitor, ForceMonitor.step':<28} {mon['monitor_step']:9.2f}  numpy evidence "
          f"{mon['numpy_evidence_monitor_step']:6.1f}  ratio "
          f"{mon['ratio_numpy_evidence_over_core']:5.1f}x")
    print(f"  {'monitor, ForceMonitor.step':<28} {mon['monitor_step']:9.2f}  estimate "
          f"{mon['estimate_one_call']:6.2f}  ratio {mon['ratio_monitor_over_estimate']:5.2f}x  "
          f"p99 {mon['monitor_step_p99']:.1f}, max {mon['monitor_step_max']:.0f} µs a call")
    print(f"  {'  thread CPU time':<28} {mon['monitor_step_cpu']:9.2f}  estimate "
          f"{mon['estimate_one_call_cpu']:6.2f}  ratio "
          f"{mon['ratio_monitor_over_estimate_cpu']:5.2f}x")
    if faults:
        print("fault campaign (ForceMonitor, 1 averaged sample per step, latency in samples)")
        print(f"  {'kind':<7} {'runs':>5} {'median':>7} {'p95':>6} {'max':>6} {'>100':>5} "
              f"{'missed':>7} {'false':>6} {'others':>7} {'worst unflagged after 100':>27}")
        for kind in FAULT_KINDS:
            t = faults[kind]
            print(f"  {kind:<7} {t['runs']:5d} {t['latency_median']:7.0f} "
                  f"{t['latency_p95']:6.0f} {t['latency_max']:6.0f} {t['over_100']:5d} "
                  f"{t['missed']:7d} {t['false_alarms']:6d} "
                  f"{t['also_declared_other_gratings']:7d} "
                  f"{t['worst_unflagged_after_100_std']:25.2f} σ")
        h = faults["healthy"]
        print(f"  healthy: {h['declared_faults']} faults declared in {h['samples']} samples "
              f"(rate {h['false_alarm_rate_per_sample']:.1e} per sample), worst unflagged "
              f"{h['worst_unflagged_std']:.2f} σ")
    print("load average (1, 5, 15 min) at the start {:.2f} {:.2f} {:.2f}, at the end "
          "{:.2f} {:.2f} {:.2f}".format(*load["start"], *load["end"]))


if __name__ == "__main__":
    main()
