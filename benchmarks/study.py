"""``sheris study`` against running the same runs directly, and its engines against each other.

1. Overhead per run: the circle (capped at ``--seconds`` of simulated time, realistic plant,
   the tool mount drawn per sample) run directly (``run_trajectory`` with the drawn robot built
   beforehand, ``summarise``, ``EvaluationRun.save``) and as a study task (the sample built
   from the study file, the robot built, the run, its metrics, its run file and record written
   atomically), interleaved run by run in this process (the direct run is given the drawn
   parameters and builds the robot); CPU seconds (``time.process_time``:
   the machine is shared), median and p99, the ratio of the medians (target <= 1.05).
2. Scaling: a study of ``--runs`` such runs (a new directory each time) on 1 worker (this
   process), on 2 local processes and on Ray's local cluster of 2 CPUs (skipped without Ray);
   wall seconds, the speed-ups (targets: 2 workers >= 1.8x one; Ray within 15 % of the pool).
   Ray's start-up (``ray.init`` and its workers importing sheris, which a forked pool worker
   inherits) is timed apart and the ratio given without and with it.
   Wall time counts what the other users of the machine take: the load average is printed
   before and after each.

    .venv/bin/python benchmarks/study.py [--runs 200] [--pairs 10] [--seconds 1.0] [--no-ray]
        [--only overhead|scaling]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import tempfile
import time
from pathlib import Path

import numpy as np

STUDY = """\
format = "sheris.study/1"
name = "bench"
samples = {samples}
seed = 1
plant = "realistic"
duration = {seconds}

[[cases]]
mode = "trajectory"
names = ["circle"]

[[vary]]
field = "robot.tool.mount.xyz"
distribution = "normal"
std = 20e-6
"""


def _load():
    return f"{os.getloadavg()[0]:.2f}"


def _stats(x) -> str:
    x = np.asarray(x)
    return f"median {np.median(x):.3f} s, p99 {np.percentile(x, 99):.3f} s (n = {len(x)})"


def overhead(tmp: Path, pairs: int, seconds: float) -> None:
    from sheris.evaluation import run_trajectory, summarise
    from sheris.kinematics.robot import Robot
    from sheris.sim import SimOptions
    from sheris.study import loads
    from sheris.study.sample import build, run_seeds
    from sheris.study.store import StudyDir
    from sheris.study.task import run_task
    from sheris.trajectories import build as build_trajectory

    study = loads(STUDY.format(samples=pairs, seconds=seconds))
    store = StudyDir(tmp / "overhead", study)
    nominal = Robot.reference()
    config = build(study, 0).config
    traj = build_trajectory(nominal, "circle", dt=config.timestep)
    run_task(study, "circle", 0)  # warm: the trajectory cache, the imports
    direct, task = [], []
    for k in range(pairs):
        sample = build(study, k)  # outside the timing: the drawn parameters, given
        noise, _ = run_seeds(study.seed, k, 0)
        options = SimOptions(timestep=config.timestep, seed=noise, plant=sample.plant)
        t0 = time.process_time()
        robot = Robot(sample.robot_params)  # a drawn robot is built to be run
        # settle 0.5 s as the study's case; the cap below is the study's duration
        short = _capped(traj, seconds - 0.5)
        run = run_trajectory(robot, short, config, sim_options=options, settle=0.5)
        summarise(robot, run)
        run.save(tmp / f"direct-{k}.npz")
        direct.append(time.process_time() - t0)
        t0 = time.process_time()
        store.write(run_task(study, "circle", k))
        task.append(time.process_time() - t0)
    print(f"1. overhead per run ({seconds:g} s of the circle, realistic plant), CPU time; "
          f"load {_load()}")
    print(f"   direct:     {_stats(direct)}")
    print(f"   study task: {_stats(task)}")
    print(f"   ratio of the medians {np.median(task) / np.median(direct):.3f} (target <= 1.05)")


def _capped(traj, seconds: float):
    """The trajectory cut at ``seconds`` (as the study's duration cap cuts the run)."""
    import dataclasses

    from sheris.trajectories.timing import TimedSamples

    s = traj.samples
    n = int(round(seconds / traj.dt)) + 1
    fields = {f.name: getattr(s, f.name)[:n] for f in dataclasses.fields(TimedSamples)}
    return dataclasses.replace(traj, samples=TimedSamples(**fields))


def _ray_start(cpus: int) -> float:
    """Start a local Ray cluster of ``cpus`` CPUs as the study's engine would, and have each
    worker import sheris (what a forked pool worker inherits): its wall seconds."""
    import ray

    t0 = time.perf_counter()
    ray.init(num_cpus=cpus, include_dashboard=False, logging_level="ERROR",
             log_to_driver=False)

    @ray.remote(num_cpus=1)
    def warm():
        import sheris.study.task  # noqa: F401

        time.sleep(0.5)  # hold the CPU: the next warm task goes to another worker
        return os.getpid()

    pids = set(ray.get([warm.remote() for _ in range(cpus)]))
    assert len(pids) == cpus, pids
    return time.perf_counter() - t0


def _cpu() -> float:
    """CPU seconds of this process and of its reaped descendants (a pool's workers; Ray's
    daemons and workers once it is shut down)."""
    import resource

    me, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF,
                                                 resource.RUSAGE_CHILDREN))
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _descendants_cpu() -> float:
    """CPU seconds of this process's live descendants (Linux /proc; 0 elsewhere): Ray's
    daemons and workers before it is shut down (they are not reaped by this process)."""
    procs = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        procs[int(stat.parent.name)] = (int(fields[1]), int(fields[11]) + int(fields[12]))
    tree, grown = {os.getpid()}, True
    while grown:
        new = {pid for pid, (ppid, _) in procs.items() if ppid in tree and pid not in tree}
        tree |= new
        grown = bool(new)
    tree.discard(os.getpid())
    return sum(procs[pid][1] for pid in tree) / os.sysconf("SC_CLK_TCK")


def scaling(tmp: Path, runs: int, seconds: float, ray: bool) -> None:
    from sheris.study import loads
    from sheris.study.runner import run_study

    study = loads(STUDY.format(samples=runs, seconds=seconds))
    engines = [("1 worker", dict(workers=1)), ("2 workers", dict(workers=2))]
    if ray:
        engines.append(("Ray local, 2 CPUs", dict(workers=2, ray="local")))
    wall, cpu, start = {}, {}, 0.0
    print(f"2. a study of {runs} runs ({seconds:g} s of the circle each), wall time; CPU: the "
          "tasks' own (sum over the runs) and the engine's whole (its processes, start-up "
          "included)")
    for name, kwargs in engines:
        before = _load()
        c0 = _cpu()
        if "ray" in kwargs:  # its start-up timed apart: the engine uses the running cluster
            start = _ray_start(kwargs["workers"])
            print(f"   Ray start-up (ray.init, 2 workers importing sheris) {start:.1f} s; "
                  f"load {before} before")
            before = _load()
        t0 = time.perf_counter()
        outcome = run_study(study, tmp / name.replace(" ", "-"), **kwargs)
        wall[name] = time.perf_counter() - t0
        live = 0.0
        if "ray" in kwargs:
            import ray as _ray

            live = _descendants_cpu()  # the daemons' and workers' (not reaped by us)
            _ray.shutdown()
        cpu[name] = _cpu() - c0 + live
        assert outcome.computed == runs and not outcome.interrupted
        records = outcome.records.values()
        errors = sum(r["error"] is not None for r in records)
        tasks = sum(r["cpu_seconds"] for r in records)
        print(f"   {name:<18} {wall[name]:7.1f} s ({wall[name] / runs:.3f} s/run, {errors} "
              f"errors); CPU: tasks {tasks:.1f} s, engine {cpu[name]:.1f} s; load {before} "
              f"before, {_load()} after")
    one, two = wall["1 worker"], wall["2 workers"]
    print(f"   2 workers / 1 worker speed-up {one / two:.2f}x (target >= 1.8)")
    if ray:
        r = wall["Ray local, 2 CPUs"]
        print(f"   Ray local / pool wall time {r / two:.2f} without Ray's start-up, "
              f"{(r + start) / two:.2f} with it (target <= 1.15; the pool's start, a fork, is "
              f"in its time); CPU {cpu['Ray local, 2 CPUs'] / cpu['2 workers']:.2f} (the "
              "engine's whole, start-up included)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=200, help="runs of the scaling study")
    ap.add_argument("--pairs", type=int, default=10, help="direct/task pairs of the overhead")
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated time per run (s)")
    ap.add_argument("--no-ray", action="store_true")
    ap.add_argument("--only", choices=("overhead", "scaling"), default=None)
    args = ap.parse_args()
    print(f"load average {_load()} (1 min) on {os.cpu_count()} CPUs")
    with tempfile.TemporaryDirectory(prefix="sheris-bench-study-") as tmp:
        if args.only in (None, "overhead"):
            overhead(Path(tmp), args.pairs, args.seconds)
        ray = not args.no_ray and importlib.util.find_spec("ray") is not None
        if args.only in (None, "scaling"):
            scaling(Path(tmp), args.runs, args.seconds, ray)


if __name__ == "__main__":
    main()
