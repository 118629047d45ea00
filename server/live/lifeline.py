"""A child process that must not outlive the process that started it (:func:`exit_with_parent`)."""

from __future__ import annotations

import os
import threading
import time


def _watch(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.2)
    os._exit(3)


def exit_with_parent(parent: int) -> None:
    """Exit this process (code 3) as soon as ``parent`` is no longer its parent (a daemon thread polls
    every 0.2 s): a planning worker or a compiling helper never runs on as an orphan."""
    threading.Thread(target=_watch, args=(parent,), name="lifeline", daemon=True).start()
