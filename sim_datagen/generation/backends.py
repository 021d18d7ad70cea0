"""Execution backends: the same :func:`run_shard` on local processes or as Ray tasks.

Both take the shard tasks and call ``on_done(task, summary)`` in the parent as each shard
finishes (the parent alone writes the manifest), and ``on_progress(labelled, positive)`` as
trials finish.  No scheduling of our own: a process pool or Ray's scheduler hands out shards.
"""

from __future__ import annotations

import os
import queue as queue_mod
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from .shard_worker import run_shard


class WorkerDied(RuntimeError):
    """A worker process ended without finishing its shard (killed, out of memory, ...)."""


def _drain(q, on_progress) -> None:
    while True:
        try:
            labelled, positive = q.get_nowait()
        except (queue_mod.Empty, EOFError, OSError):
            return
        on_progress(labelled, positive)


def run_local(tasks, workers: int, on_done, on_progress, fn=run_shard) -> None:
    """Run ``fn(task, progress_queue)`` for each of ``tasks`` on ``workers`` spawned processes
    (1 = still a separate process); ``fn`` is :func:`run_shard` unless another module-level
    function (picklable, same signature) is given, e.g. the label audit's per-scene job."""
    import multiprocessing as mp

    if not tasks:
        return
    ctx = mp.get_context("spawn")       # no forked copies of PhysX / open3d thread pools
    with ctx.Manager() as manager:
        progress = manager.Queue()
        pool = ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=ctx)
        try:
            pending = {pool.submit(fn, t, progress): t for t in tasks}
            while pending:
                done, _ = wait(pending, timeout=0.25, return_when=FIRST_COMPLETED)
                _drain(progress, on_progress)
                for fut in done:
                    task = pending.pop(fut)
                    try:
                        summary = fut.result()
                    except BrokenProcessPool:
                        raise WorkerDied(f"a worker process died while running {task.name}; finished shards "
                                         f"are kept, rerun the same command to resume") from None
                    on_done(task, summary)
            _drain(progress, on_progress)
        except BaseException:
            for proc in list(getattr(pool, "_processes", {}).values()):   # our own workers only
                if proc.is_alive():
                    proc.terminate()
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        pool.shutdown(wait=True)


def ray_isolation_problem(address: str | None) -> str | None:
    """Why starting a local Ray cluster here is not allowed, or None (Ray binds to the
    machine's network address, so it may only start inside a private network namespace;
    docs/architecture.md)."""
    if address:
        return None
    if os.environ.get("O2O_IN_NETNS") == "1" or os.environ.get("O2O_ALLOW_RAY_NETWORK") == "1":
        return None
    return ("--backend ray without --ray-address starts a local Ray cluster, which binds to this machine's "
            "network address; run it through tools/hermetic.sh (private network namespace) or set "
            "O2O_ALLOW_RAY_NETWORK=1")


def run_ray(tasks, workers: int, on_done, on_progress, address: str | None = None,
            max_retries: int = 2) -> None:
    """Run ``tasks`` as Ray tasks (one CPU each).  Without ``address`` a local cluster of
    ``workers`` CPUs is started (and shut down after); with it, the cluster at that address
    is joined (the output folder must then be on storage every node sees).  A task whose
    worker dies is retried by Ray (shards are deterministic, so a retry writes the same file).
    """
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    if not tasks:
        return
    started = False
    if not ray.is_initialized():
        kwargs = dict(include_dashboard=False, log_to_driver=False, configure_logging=False)
        if address:
            ray.init(address=address, **kwargs)
        else:
            ray.init(num_cpus=workers, **kwargs)
        started = True
    pending: dict = {}
    try:
        remote = ray.remote(num_cpus=1, max_retries=max_retries)(run_shard)
        pending.update({remote.remote(t, None): t for t in tasks})
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
            for ref in ready:
                task = pending.pop(ref)
                summary = ray.get(ref)
                on_progress(summary["trials"], summary["positives"])
                on_done(task, summary)
    except BaseException:
        for ref in list(pending):
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()
