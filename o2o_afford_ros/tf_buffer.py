"""A time-indexed buffer of rigid transforms with chain lookup: tf2's core rules, pure numpy.

The node's pip-only route has no ``tf2_ros``; :mod:`o2o_afford_ros.tf_listener` feeds this
buffer from ``/tf`` and ``/tf_static``.  The rules are tf2's (BufferCore):

- a frame has one parent; ``set_transform(parent, child, ...)`` records the pose of
  ``child`` in ``parent`` at a time stamp (ns).  Static transforms hold at every time.
- ``lookup(target, source, stamp_ns)`` -> [4, 4] float64 ``T`` with
  ``p_target = T[:3, :3] @ p_source + T[:3, 3]``, through the frames' common ancestor.
  Between two samples of a moving frame the translation is interpolated linearly and the
  rotation by slerp; a time before the first or after the last sample of any frame on the
  chain is an *extrapolation* error (a single sample answers only its own time).
  ``stamp_ns == 0`` means "latest": the latest time at which every moving frame on the
  chain has data.
- samples older than ``cache_s`` (10 s, tf2's default) behind a frame's newest are dropped;
  a sample older than that (time jumped back: a bag replayed in a loop, a simulator reset)
  starts the frame's history anew, as tf2_ros clears its buffer on a jump back.

Errors are :class:`TransformError` (a ``LookupError``) with ``kind`` ``unknown_frame``,
``disconnected`` or ``extrapolation`` and a message that names the frames and times.
Frame names lose a leading ``/`` (tf2 does the same).  Thread-safe: the executor thread
adds transforms while the worker waits for them (:meth:`wait_for`).
"""

from __future__ import annotations

import bisect
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from o2o_afford_ros.geometry import invert
from o2o_core.geometry.rotations import quat_xyzw_to_matrix

#: Seconds of history kept per moving frame (tf2's default cache time).
DEFAULT_CACHE_S = 10.0


class TransformError(LookupError):
    """A transform that cannot be looked up.  ``kind``: unknown_frame | disconnected | extrapolation."""

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


def _name(frame: str) -> str:
    return frame[1:] if frame.startswith("/") else frame


def _seconds(stamp_ns: int) -> str:
    return f"{stamp_ns / 1e9:.3f} s"


def matrix(translation, quat_xyzw) -> np.ndarray:
    """[4, 4] float64 of a translation [3] and a unit quaternion (x, y, z, w)."""
    out = np.eye(4)
    out[:3, :3] = quat_xyzw_to_matrix(np.asarray(quat_xyzw, np.float64), normalize=True)
    out[:3, 3] = np.asarray(translation, np.float64)
    return out


def slerp(q0: np.ndarray, q1: np.ndarray, ratio: float) -> np.ndarray:
    """Spherical interpolation of unit quaternions (x, y, z, w), the shorter way round."""
    q0, q1 = np.asarray(q0, np.float64), np.asarray(q1, np.float64)
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:                       # nearly equal: normalised linear interpolation
        q = q0 + ratio * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(min(dot, 1.0))
    return (np.sin((1 - ratio) * theta) * q0 + np.sin(ratio * theta) * q1) / np.sin(theta)


@dataclass
class _History:
    """The samples of one frame: its parent, sorted stamps (ns), translations, quaternions."""

    parent: str
    static: bool
    stamps: list[int] = field(default_factory=list)
    translations: list[np.ndarray] = field(default_factory=list)
    quaternions: list[np.ndarray] = field(default_factory=list)

    def at(self, stamp_ns: int, child: str) -> np.ndarray:
        """Pose of the frame in its parent at ``stamp_ns`` -> [4, 4]; TransformError outside the data."""
        if self.static:
            return matrix(self.translations[-1], self.quaternions[-1])
        first, last = self.stamps[0], self.stamps[-1]
        if stamp_ns < first or stamp_ns > last:
            where = "past" if stamp_ns < first else "future"
            raise TransformError("extrapolation", (
                f"transform {self.parent} -> {child} at {_seconds(stamp_ns)} would need extrapolation "
                f"into the {where}: its data cover {_seconds(first)} .. {_seconds(last)}"))
        i = bisect.bisect_left(self.stamps, stamp_ns)
        if self.stamps[i] == stamp_ns:
            return matrix(self.translations[i], self.quaternions[i])
        t0, t1 = self.stamps[i - 1], self.stamps[i]
        ratio = (stamp_ns - t0) / (t1 - t0)
        translation = self.translations[i - 1] + ratio * (self.translations[i] - self.translations[i - 1])
        return matrix(translation, slerp(self.quaternions[i - 1], self.quaternions[i], ratio))


class TransformBuffer:
    """See the module docstring."""

    def __init__(self, cache_s: float = DEFAULT_CACHE_S):
        self.cache_ns = int(cache_s * 1e9)
        self._frames: dict[str, _History] = {}
        self._cond = threading.Condition()

    def set_transform(self, parent: str, child: str, stamp_ns: int, translation, quat_xyzw,
                      static: bool = False) -> None:
        """Record the pose of ``child`` in ``parent`` at ``stamp_ns`` (ns since the epoch).

        A new parent for a frame, a static/moving switch or a jump back in time by more than
        the cache starts its history anew.
        """
        parent, child = _name(parent), _name(child)
        if not parent or not child or parent == child:
            raise ValueError(f"a transform needs two different frame names, got {parent!r} -> {child!r}")
        quat = np.asarray(quat_xyzw, np.float64)
        if not np.isfinite(quat).all() or np.linalg.norm(quat) < 1e-9 or \
                not np.isfinite(np.asarray(translation, np.float64)).all():
            raise ValueError(f"transform {parent} -> {child}: non-finite values or a zero quaternion")
        with self._cond:
            history = self._frames.get(child)
            jumped_back = (not static and history is not None and history.stamps
                           and int(stamp_ns) < history.stamps[-1] - self.cache_ns)
            if history is None or history.parent != parent or history.static != static or jumped_back:
                history = self._frames[child] = _History(parent, static)
            if static:
                history.stamps, history.translations, history.quaternions = [int(stamp_ns)], \
                    [np.asarray(translation, np.float64)], [quat / np.linalg.norm(quat)]
            else:
                i = bisect.bisect_left(history.stamps, int(stamp_ns))
                if i < len(history.stamps) and history.stamps[i] == int(stamp_ns):
                    history.translations[i] = np.asarray(translation, np.float64)
                    history.quaternions[i] = quat / np.linalg.norm(quat)
                else:
                    history.stamps.insert(i, int(stamp_ns))
                    history.translations.insert(i, np.asarray(translation, np.float64))
                    history.quaternions.insert(i, quat / np.linalg.norm(quat))
                keep = bisect.bisect_left(history.stamps, history.stamps[-1] - self.cache_ns)
                if keep:
                    del history.stamps[:keep], history.translations[:keep], history.quaternions[:keep]
            self._cond.notify_all()

    def frames(self) -> list[str]:
        """Every frame name the buffer knows (children and parents), sorted."""
        with self._cond:
            names = set(self._frames) | {h.parent for h in self._frames.values()}
        return sorted(names)

    def _chain(self, frame: str) -> list[str]:
        """[frame, its parent, ..., the root]."""
        chain = [frame]
        while chain[-1] in self._frames:
            chain.append(self._frames[chain[-1]].parent)
            if len(chain) > 10000:
                raise TransformError("disconnected", f"the frames above {frame!r} form a loop")
        return chain

    def lookup(self, target: str, source: str, stamp_ns: int = 0) -> np.ndarray:
        """[4, 4] mapping points of ``source`` into ``target`` at ``stamp_ns`` (0: latest)."""
        target, source = _name(target), _name(source)
        with self._cond:
            if target == source:
                return np.eye(4)
            known = set(self._frames) | {h.parent for h in self._frames.values()}
            for frame in (source, target):
                if frame not in known:
                    raise TransformError("unknown_frame", f"frame {frame!r} does not exist in the TF "
                                         f"tree (known: {', '.join(sorted(known)) or 'none'})")
            up_source, up_target = self._chain(source), self._chain(target)
            common = next((f for f in up_source if f in set(up_target)), None)
            if common is None:
                raise TransformError("disconnected", f"frames {source!r} and {target!r} are not "
                                     f"connected (roots {up_source[-1]!r} and {up_target[-1]!r})")
            edges_source = up_source[:up_source.index(common)]      # frames below common
            edges_target = up_target[:up_target.index(common)]
            moving = [self._frames[f] for f in edges_source + edges_target if not self._frames[f].static]
            if stamp_ns == 0 and moving:
                stamp_ns = min(h.stamps[-1] for h in moving)
            to_common_from_source = np.eye(4)
            for frame in edges_source:
                to_common_from_source = self._frames[frame].at(stamp_ns, frame) @ to_common_from_source
            to_common_from_target = np.eye(4)
            for frame in edges_target:
                to_common_from_target = self._frames[frame].at(stamp_ns, frame) @ to_common_from_target
        return invert(to_common_from_target) @ to_common_from_source

    def wait_for(self, target: str, source: str, stamp_ns: int, timeout_s: float) -> np.ndarray:
        """:meth:`lookup`, waiting up to ``timeout_s`` for the transforms to arrive; the last
        TransformError when they do not."""
        deadline = time.monotonic() + max(0.0, timeout_s)
        while True:
            try:
                return self.lookup(target, source, stamp_ns)
            except TransformError:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise
                with self._cond:
                    self._cond.wait(min(remaining, 0.05))
