"""A thread pool that leaves the interpreter lock to others part of the time (:class:`PacedThreadPool`).

The one-shot planning routes (``/path``, ``/reconfigure``) run in such a pool, so that under
saturating load its threads do not hold the interpreter lock the control loop's thread needs
every tick. Pacing bounds the pool's share of the wall time: after a job of ``t`` s the next one
starts no sooner than ``t * (1 / duty - 1)`` s later (at most ``max_rest_s``). A request arriving
at an idle pool starts at once; only back-to-back jobs are spaced.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, TypeVar

T = TypeVar("T")


class PacedThreadPool(ThreadPoolExecutor):
    """A :class:`ThreadPoolExecutor` whose jobs, back to back, compute at most ``duty`` of the wall time.

    Args:
        workers: threads.
        duty: (0, 1]; 1 = no pacing.
        max_rest_s: the longest pause between two jobs [s].
    """

    def __init__(
        self, workers: int, *, duty: float = 1.0, max_rest_s: float = 0.02, thread_name_prefix: str = ""
    ):
        if not 0.0 < duty <= 1.0:
            raise ValueError(f"duty must be in (0, 1]; got {duty}")
        super().__init__(workers, thread_name_prefix=thread_name_prefix)
        self.duty, self.max_rest_s = float(duty), float(max_rest_s)
        self._lock = threading.Lock()
        self._next_start = 0.0  # monotonic [s]

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> Future[T]:
        if self.duty >= 1.0:
            return super().submit(fn, *args, **kwargs)
        return super().submit(self._paced, fn, args, kwargs)

    def _paced(self, fn: Callable[..., T], args: tuple, kwargs: dict) -> T:
        with self._lock:
            wait = self._next_start - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        t0 = time.monotonic()
        try:
            return fn(*args, **kwargs)
        finally:
            now = time.monotonic()
            rest = min((now - t0) * (1.0 / self.duty - 1.0), self.max_rest_s)
            with self._lock:
                self._next_start = max(self._next_start, now + rest)
