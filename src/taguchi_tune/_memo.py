"""``Memo``: a small thread-safe memo of recent values, the oldest dropped first.

For inputs that recur call after call but are no good as ``functools.lru_cache`` keys (array
bytes, object identities checked by the caller): the simulator's plant matrices and path
inputs, a study worker's re-evaluations (docs/benchmarks.md, "Outside the kernel").
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

__all__ = ["Memo"]

V = TypeVar("V")


class Memo(Generic[V]):
    """At most ``entries`` values (and ``max_bytes`` of them by ``size``), the oldest dropped
    first; safe to share between threads (a value computed twice at once is kept once).

    Parameters
    ----------
    entries
        Values kept at most.
    max_bytes, size
        With both: the values' total ``size`` kept at most; a value larger than that alone is
        not kept.
    """

    def __init__(self, entries: int, max_bytes: int | None = None,
                 size: Callable[[V], int] | None = None) -> None:
        self.entries = int(entries)
        self._budget = (int(max_bytes), size) if max_bytes is not None and size else None
        self._values: dict[Hashable, V] = {}
        self._lock = threading.Lock()

    def get(self, key: Hashable) -> V | None:
        """The value kept for ``key``, or ``None``."""
        with self._lock:
            return self._values.get(key)

    def put(self, key: Hashable, value: V) -> None:
        """Keep ``value`` for ``key``, dropping the oldest values to make room."""
        limit, size = self._budget or (0, None)
        if size is not None and size(value) > limit:
            return

        def full() -> bool:
            if len(self._values) >= self.entries:
                return True
            return size is not None and size(value) + sum(
                size(v) for v in self._values.values()) > limit

        with self._lock:
            self._values.pop(key, None)
            while self._values and full():
                self._values.pop(next(iter(self._values)))  # the oldest entry
            self._values[key] = value

    def clear(self) -> None:
        """Drop every value."""
        with self._lock:
            self._values.clear()

    def __len__(self) -> int:
        with self._lock:
            return len(self._values)
