"""Coarse-grained CPU parallelism for inference: whole tasks on threads, single-threaded ops inside.

On a small CPU that other processes share, torch's per-op thread teams stall at every
barrier when a core is taken away; running independent tasks (the two encoders, blocks
of seeds) on their own threads, each with one torch thread, keeps both cores busy with
no per-op synchronisation.  torch ops and the k-d tree queries release the GIL.

``torch.set_num_threads`` is process-wide: it is set to 1 while the tasks run and
restored afterwards, so call these helpers from one thread at a time (the Predictor
does).  Inference/grad mode is thread-local and is passed on to the workers.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor

import torch


def run_tasks(tasks: Iterable[Callable[[], object]], workers: int) -> list:
    """Run zero-argument callables on ``workers`` threads; results in task order.

    ``workers <= 1`` runs them in order on the calling thread with torch's own threads.
    """
    tasks = list(tasks)
    if workers <= 1 or len(tasks) <= 1:
        return [task() for task in tasks]
    inference = torch.is_inference_mode_enabled()
    grad = torch.is_grad_enabled()

    def wrapped(task):
        with torch.inference_mode(inference), torch.set_grad_enabled(grad):
            return task()

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with ThreadPoolExecutor(max_workers=int(workers)) as pool:
            return list(pool.map(wrapped, tasks))
    finally:
        torch.set_num_threads(threads)


def default_workers(device: torch.device) -> int:
    """Worker threads for ``device``: torch's CPU thread count on CPU, 1 on CUDA."""
    return torch.get_num_threads() if device.type == "cpu" else 1
