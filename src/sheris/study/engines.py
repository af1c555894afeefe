"""Where a study's tasks run: in this process, in a local process pool, or on Ray.

Every engine calls the same :func:`~sheris.study.task.run_task` and hands each result to
``on_result`` as it finishes (in any order). A pool's workers ignore Ctrl-C: the driver
catches it, stops them and says what was done. Ray is optional (``pip install
'sheris[ray]'``): ``address`` ``"local"`` starts a local Ray cluster of ``workers`` CPUs
(``ray.init()``), anything else joins that cluster (``ray.init(address=...)``; its nodes need
sheris installed); the run files come back to the driver, so no shared file system is needed.
"""

from __future__ import annotations

import signal

from .task import run_task

_STUDY = None


def serial(study, todo, on_result) -> None:
    """Run the tasks ``todo`` ((label, k) pairs) here, one after the other."""
    for label, k in todo:
        on_result(run_task(study, label, k))


def _init_worker(study) -> None:
    global _STUDY
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver handles Ctrl-C
    _STUDY = study


def _pool_task(job):
    return run_task(_STUDY, *job)


def pool(study, todo, on_result, workers: int) -> None:
    """Run the tasks in ``workers`` local processes (forked where the platform can: they
    inherit the study; the driver has built no simulation, so none is copied)."""
    import multiprocessing as mp

    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    with mp.get_context(method).Pool(workers, initializer=_init_worker,
                                     initargs=(study,)) as p:
        for result in p.imap_unordered(_pool_task, list(todo), chunksize=1):
            on_result(result)


def _ray():
    try:
        import ray
    except ImportError:
        raise ValueError("--ray: Ray is not installed (pip install 'sheris[ray]')") from None
    return ray


def ray_engine(study, todo, on_result, address: str, workers: int) -> None:
    """Run the tasks as Ray tasks (one CPU each) on the cluster at ``address`` (see the
    module doc)."""
    ray = _ray()
    started = not ray.is_initialized()
    if started:
        kwargs = dict(include_dashboard=False, logging_level="ERROR", log_to_driver=False)
        try:
            if address == "local":
                ray.init(num_cpus=workers, **kwargs)
            else:
                ray.init(address=address, **kwargs)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise ValueError(f"--ray: cannot start or join Ray at {address!r} "
                             f"({str(exc).splitlines()[0]})") from None
    remote = ray.remote(num_cpus=1)(run_task)
    ref = ray.put(study)
    pending = [remote.remote(ref, label, k) for label, k in todo]
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            on_result(ray.get(ready[0]))
    except BaseException:
        for r in pending:
            ray.cancel(r, force=True)
        raise
    finally:
        if started:
            ray.shutdown()
