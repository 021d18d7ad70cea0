"""A one-item "latest wins" hand-off between ROS callbacks and the worker thread.

``put`` never blocks and never queues: a newer item replaces one that is still waiting
(and the replaced item is counted as dropped).  ``take`` blocks the worker until an item
arrives, the timeout passes, or :meth:`close` is called.  Memory is bounded by one item.
"""

from __future__ import annotations

import threading
from typing import Any


class LatestSlot:
    """Thread-safe single slot; see the module docstring."""

    def __init__(self):
        self._cond = threading.Condition()
        self._item: Any = None
        self._has_item = False
        self._closed = False
        self.dropped = 0

    def put(self, item: Any) -> bool:
        """Offer ``item``; returns True when it replaced (dropped) a waiting one."""
        with self._cond:
            replaced = self._has_item
            if replaced:
                self.dropped += 1
            self._item, self._has_item = item, True
            self._cond.notify()
            return replaced

    def take(self, timeout: float | None = None) -> Any:
        """The waiting item (removed), or None after ``timeout`` seconds or once closed."""
        with self._cond:
            if not self._has_item and not self._closed:
                self._cond.wait(timeout)
            if not self._has_item:
                return None
            item, self._item, self._has_item = self._item, None, False
            return item

    def close(self) -> None:
        """Wake the worker for good; later ``take`` calls return None at once."""
        with self._cond:
            self._closed = True
            self._item, self._has_item = None, False
            self._cond.notify_all()

    @property
    def closed(self) -> bool:
        return self._closed
