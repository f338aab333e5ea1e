"""Fan-out of the session's messages to the pages listening (server-sent events)."""

from __future__ import annotations

import queue
import threading
from typing import Any

QUEUE_SIZE = 256
"""Messages held for one slow listener; beyond that its oldest are dropped."""


class Broadcaster:
    """Every published message goes to every listener's queue; ``None`` ends a listener."""

    def __init__(self) -> None:
        """No listeners yet."""
        self._lock = threading.Lock()
        self._queues: list[queue.Queue[dict[str, Any] | None]] = []
        self._last: dict[str, dict[str, Any]] = {}
        self._closed = False

    def listen(self) -> queue.Queue[dict[str, Any] | None]:
        """A new listener's queue, primed with the latest message of each type."""
        q: queue.Queue[dict[str, Any] | None] = queue.Queue(QUEUE_SIZE)
        with self._lock:
            for msg in self._last.values():
                q.put_nowait(msg)
            if self._closed:
                q.put_nowait(None)
            self._queues.append(q)
        return q

    def forget(self, q: queue.Queue[dict[str, Any] | None]) -> None:
        """Stop sending to ``q``."""
        with self._lock:
            if q in self._queues:
                self._queues.remove(q)

    def publish(self, msg: dict[str, Any]) -> None:
        """Send ``msg`` (a JSON-serialisable dict with a ``type``) to every listener."""
        with self._lock:
            self._last[msg["type"]] = msg
            for q in self._queues:
                _put(q, msg)

    def close(self) -> None:
        """End every listener (after the messages already queued)."""
        with self._lock:
            self._closed = True
            for q in self._queues:
                _put(q, None)


def _put(q: queue.Queue[dict[str, Any] | None], msg: dict[str, Any] | None) -> None:
    while True:
        try:
            q.put_nowait(msg)
            return
        except queue.Full:
            try:
                q.get_nowait()
            except queue.Empty:
                pass
