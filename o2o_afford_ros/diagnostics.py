"""The node's running statistics and their /diagnostics message.

:class:`NodeStats` is thread-safe (the worker thread, the executor's callbacks and the
diagnostics timer all touch it).  Window sizes are fixed, so memory stays flat.
"""

from __future__ import annotations

import threading
import time
from collections import deque

import numpy as np

#: How long after an error the status stays WARN.
ERROR_HOLD_S = 10.0


class NodeStats:
    """Counters and recent timings of the node.

    Attributes (read through :meth:`snapshot`): received scene/object clouds, processed,
    dropped (replaced by a newer cloud before processing: latest wins), rejected (bad
    input), service calls, recent latencies (ms, receive -> published), input and answer
    times, and the *input age* of each answer: its cloud's header stamp -> the answer's
    publication, on the node's clock (how stale the scene is that a planner gets).
    """

    def __init__(self, window: int = 100):
        self._lock = threading.Lock()
        self._arrivals: deque[float] = deque(maxlen=window)
        self._answers: deque[float] = deque(maxlen=window)
        self._latency_ms: deque[float] = deque(maxlen=window)
        self._inference_ms: deque[float] = deque(maxlen=window)
        self._input_age_ms: deque[float] = deque(maxlen=window)
        self.counts = dict(scene_received=0, object_received=0, processed=0, dropped=0,
                           rejected=0, service_calls=0, service_failures=0, notes=0,
                           start_collisions=0)
        self.last_error = ""
        self._last_error_time = -1e9
        self.last_error_kind = ""

    def count(self, name: str, amount: int = 1) -> None:
        with self._lock:
            self.counts[name] += amount

    def scene_arrived(self) -> None:
        with self._lock:
            self.counts["scene_received"] += 1
            self._arrivals.append(time.monotonic())

    def processed(self, latency_ms: float, inference_ms: float, input_age_ms: float | None = None) -> None:
        """One answer published: ``latency_ms`` receive -> published, the prediction's
        ``inference_ms``, and ``input_age_ms`` header stamp -> published (None: unstamped cloud)."""
        with self._lock:
            self.counts["processed"] += 1
            self._answers.append(time.monotonic())
            self._latency_ms.append(latency_ms)
            self._inference_ms.append(inference_ms)
            if input_age_ms is not None:
                self._input_age_ms.append(input_age_ms)

    def error(self, kind: str, message: str, rejected: bool = True) -> None:
        with self._lock:
            if rejected:
                self.counts["rejected"] += 1
            self.last_error, self.last_error_kind = message, kind
            self._last_error_time = time.monotonic()

    def snapshot(self) -> dict:
        """A consistent copy: counts, input_rate_hz, answer_rate_hz, latency/inference
        medians, input_age_ms_{last,median} (-1 before the first stamped answer),
        since_answer_s (-1 before the first answer), last error."""
        with self._lock:
            now = time.monotonic()
            ages = self._input_age_ms
            return dict(**self.counts, input_rate_hz=_rate(self._arrivals, now),
                        answer_rate_hz=_rate(self._answers, now),
                        input_age_ms_last=ages[-1] if ages else -1.0,
                        input_age_ms_median=float(np.median(ages)) if ages else -1.0,
                        since_answer_s=now - self._answers[-1] if self._answers else -1.0,
                        latency_ms_median=float(np.median(self._latency_ms)) if self._latency_ms else 0.0,
                        latency_ms_last=self._latency_ms[-1] if self._latency_ms else 0.0,
                        inference_ms_median=float(np.median(self._inference_ms)) if self._inference_ms else 0.0,
                        last_error=self.last_error, last_error_kind=self.last_error_kind,
                        error_age_s=time.monotonic() - self._last_error_time)


def _rate(times: deque, now: float, stale_s: float = 5.0) -> float:
    """Events per second over the window of monotonic ``times``; 0 once none came for ``stale_s``."""
    if len(times) < 2 or times[-1] <= times[0] or now - times[-1] > stale_s:
        return 0.0
    return (len(times) - 1) / (times[-1] - times[0])


def score_calibration(predictor) -> str:
    """What the published scores are: the Predictor's calibration method (``prior``,
    ``temperature``, ``isotonic``: calibrated success probabilities), ``none`` (the network's
    raw sigmoid: weights without a calibration sidecar), empty without a model."""
    if predictor is None:
        return ""
    calibration = getattr(predictor, "calibration", None)
    return "none" if calibration is None else str(calibration.method)


def diagnostic_array(stamp, node_name: str, stats: dict, info: dict):
    """diagnostic_msgs/DiagnosticArray with one status for the node.

    Level: ERROR when the model failed to load, OK with the state as message for a managed
    node that is not active, WARN within :data:`ERROR_HOLD_S` of an input
    error or while no object cloud has arrived, else OK.  ``info``: task, device,
    model_id, trigger, has_object (bool), object_source (``object_cloud``, ``object_mesh``
    or empty: what the acting object comes from), model_error (str), dtype (the precision in use),
    dtype_fallback (why a requested bf16 runs as fp32; empty when it does not),
    score_calibration (:func:`score_calibration`), state (lifecycle state of a managed
    node; absent for the plain node).
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    state = info.get("state")
    if info.get("model_error"):
        level, message = DiagnosticStatus.ERROR, f"no model: {info['model_error']}"
    elif state is not None and state != "active":  # a managed node that is not running
        level, message = DiagnosticStatus.OK, f"{state}: not processing inputs"
    elif stats["last_error"] and stats["error_age_s"] < ERROR_HOLD_S:
        level, message = DiagnosticStatus.WARN, stats["last_error"]
    elif not info.get("has_object"):
        level, message = DiagnosticStatus.WARN, "waiting for an object_cloud (or set object_mesh)"
    else:
        level, message = DiagnosticStatus.OK, "ok"
    values = {
        "task": info.get("task", ""), "device": info.get("device", ""),
        "model_id": info.get("model_id", ""), "trigger": info.get("trigger", ""),
        "dtype": info.get("dtype", ""), "dtype_fallback": info.get("dtype_fallback", ""),
        "score_calibration": info.get("score_calibration", ""),
        "object_source": info.get("object_source", ""),
        "latency_ms_median": f"{stats['latency_ms_median']:.1f}",
        "latency_ms_last": f"{stats['latency_ms_last']:.1f}",
        "inference_ms_median": f"{stats['inference_ms_median']:.1f}",
        "input_rate_hz": f"{stats['input_rate_hz']:.2f}",
        "answer_rate_hz": f"{stats['answer_rate_hz']:.2f}",
        "input_age_ms_last": f"{stats['input_age_ms_last']:.1f}",
        "input_age_ms_median": f"{stats['input_age_ms_median']:.1f}",
        "since_answer_s": f"{stats['since_answer_s']:.2f}",
        "scene_received": str(stats["scene_received"]), "object_received": str(stats["object_received"]),
        "processed": str(stats["processed"]), "dropped": str(stats["dropped"]),
        "rejected": str(stats["rejected"]), "service_calls": str(stats["service_calls"]),
        "start_collisions": str(stats["start_collisions"]),
        "service_failures": str(stats["service_failures"]),
        "last_error": stats["last_error"], "last_error_kind": stats["last_error_kind"],
    }
    status = DiagnosticStatus(level=level, name=f"{node_name.lstrip('/')}: affordance",
                              message=message, hardware_id=str(info.get("device", "")),
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    if "state" in info:
        status.values.append(KeyValue(key="state", value=str(info["state"])))
    array = DiagnosticArray(status=[status])
    if stamp is not None:
        array.header.stamp = stamp
    return array
