"""Load and cache the node's predictors (the Predictor API: ``o2o_core.inference.Predictor``).

A predictor is keyed by (task, weights path, device, dtype).  Loading happens once per
key; the node loads its configured one at start and on a validated parameter change, and a
service request for another task loads that task's shipped weights on first use.  At most
:data:`MAX_CACHED` predictors are kept (least recently used goes first).
"""

from __future__ import annotations

import threading
import warnings
from collections import OrderedDict
from pathlib import Path

from o2o_core.models.checkpoint import shipped_weights_path
from o2o_core.tasks import get_task

MAX_CACHED = 4


def shipped_weights(task: str) -> Path:
    """Path of the shipped weights of ``task``: o2o_core/weights/<task>.safetensors."""
    return shipped_weights_path(task)


def resolve_weights(task: str, weights: str) -> Path:
    """The checkpoint to load for ``task``: ``weights`` when given, else the shipped one.

    Raises FileNotFoundError with a clear message when the file does not exist.
    """
    path = Path(weights).expanduser() if weights else shipped_weights(task)
    if not path.is_file():
        what = f"weights {weights!r}" if weights else f"shipped weights for task {task!r} ({path})"
        raise FileNotFoundError(f"{what} not found")
    return path


class PredictorCache:
    """Thread-safe LRU cache of loaded predictors."""

    def __init__(self):
        self._lock = threading.Lock()
        self._cache: OrderedDict[tuple, object] = OrderedDict()

    def clear(self) -> None:
        """Forget every cached predictor (their memory is freed once nothing else holds them)."""
        with self._lock:
            self._cache.clear()

    def get(self, task: str, weights: str = "", device: str = "auto", dtype: str = "fp32"):
        """The predictor for these settings, loading it if needed.

        Raises ValueError (unknown task, bad checkpoint: CheckpointError is a ValueError)
        or FileNotFoundError (missing weights).
        """
        get_task(task)  # unknown task -> ValueError naming the valid ones
        path = resolve_weights(task, weights)
        key = (task, str(path.resolve()), path.stat().st_mtime_ns, device, dtype)
        with self._lock:
            if key in self._cache:
                self._cache.move_to_end(key)
                return self._cache[key]
        from o2o_core.inference import Predictor

        with warnings.catch_warnings():  # a bf16 fallback is the node's to report (log + diagnostics)
            warnings.simplefilter("ignore", RuntimeWarning)
            predictor = Predictor.from_checkpoint(str(path), device=device, dtype=dtype)
        if getattr(predictor, "task", task) != task:
            raise ValueError(f"weights {path} are for task {predictor.task!r}, not {task!r}")
        with self._lock:
            self._cache[key] = predictor
            while len(self._cache) > MAX_CACHED:
                self._cache.popitem(last=False)
        return predictor
