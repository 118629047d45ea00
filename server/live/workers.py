"""The one-shot planning pools: ``/path`` and ``/reconfigure`` in one, ``/plan`` in another.

With ``settings.planning == "process"`` (the default) each pool is a set of worker processes
(:class:`ProcessPlanning`): every worker maps the same database file and holds a planner of its
own, so a request computes outside the API process: the event loop, the WebSockets and the
viewer never wait for its interpreter lock, and two requests compute on two cores. With
``"thread"`` the pool is threads of the API process around its own planner
(:class:`ThreadPlanning`, paced: ``server.live.pacing``).

Either way a pool holds at most ``settings.planning_queue`` requests (computing or waiting);
one more is refused at once with :class:`~server.errors.PlanningBusy` (429, ``Retry-After``),
never queued without bound. A request whose client left before its turn is dropped from the
queue (its cancellation cancels the queued job). A worker that dies (it should not) is replaced
with the whole pool: the requests it was computing answer 503.

The jobs are :mod:`server.live.oneshot`'s functions by name (:data:`JOBS`); a worker answers
``(200, json)`` or ``(status, error body)`` as ``server.errors`` maps the exception.
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from fastapi import Response

from planner import GridSpec, HybridPlanner, load_database, load_robot
from server.errors import INTERNAL_ERROR, PlanningBusy, RemoteError, error_body, status_for
from server.live import oneshot
from server.live.pacing import PacedThreadPool

log = logging.getLogger(__name__)

JOBS: dict[str, Callable[..., bytes]] = {
    "path": oneshot.path_json,
    "reconfigure": oneshot.reconfigure_json,
    "plan": oneshot.plan_json,
}

_planner: HybridPlanner | None = None  # a worker process's own


def _exit_with_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.2)
    os._exit(3)  # the API process is gone: a worker must not outlive it


def _init_worker(robot: str, db_path: str, grid: GridSpec, warm_up: bool, parent: int) -> None:
    """A worker process's start: its planner on the shared database file (the kernels from numba's cache)."""
    global _planner
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True).start()
    model = load_robot(robot)
    _planner = HybridPlanner(model, load_database(db_path, model, warm_up=warm_up), grid)
    if warm_up:
        _planner.warm_up()


def _run(job: str, args: tuple) -> tuple[int, Any]:
    """In a worker: ``JOBS[job](planner, *args)`` as ``(200, json bytes)`` or ``(status, error body)``."""
    assert _planner is not None, "the worker's initializer sets it"
    try:
        return 200, JOBS[job](_planner, *args)
    except Exception as exc:
        code = status_for(exc)
        if code == 500:  # the traceback to the log, never into an answer
            log.exception("planning job %s failed", job)
            return code, INTERNAL_ERROR
        return code, error_body(exc)


def _ready() -> int:
    return os.getpid()


class _Bounded:
    """The queue bound shared by both kinds of pool (event-loop side: no lock needed)."""

    def __init__(self, name: str, limit: int):
        self.name, self.limit, self.busy = name, limit, 0

    def admit(self) -> None:
        if self.busy >= self.limit:
            raise PlanningBusy(self.name, self.limit)
        self.busy += 1

    def done(self) -> None:
        self.busy -= 1


class ThreadPlanning:
    """A pool of threads of the API process around its planner (``planning="thread"``)."""

    def __init__(
        self, planner: HybridPlanner, workers: int, *, name: str, limit: int, duty: float = 1.0
    ) -> None:
        self.planner = planner
        self.kind = "thread"
        self.workers = workers
        self._bound = _Bounded(name, limit)
        self._pool: Executor = PacedThreadPool(workers, duty=duty, thread_name_prefix=name)

    async def run(self, job: str, *args: Any) -> Response:
        self._bound.admit()
        try:
            fn = JOBS[job]
            out = await asyncio.get_running_loop().run_in_executor(
                self._pool, lambda: fn(self.planner, *args)
            )
        finally:
            self._bound.done()
        return Response(out, media_type="application/json")

    def start(self) -> None:
        """Nothing to start: the threads are made on the first request."""

    def shutdown(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)  # a plan in progress ends on its own


class ProcessPlanning:
    """A pool of worker processes, each with a planner on the database file at ``db_path``."""

    def __init__(
        self, robot: str, db_path: str, grid: GridSpec, workers: int, *, name: str, limit: int, warm_up: bool
    ) -> None:
        self.kind = "process"
        self.workers = workers
        self._bound = _Bounded(name, limit)
        self._args = (robot, db_path, grid, warm_up, os.getpid())
        self._lock = threading.Lock()
        self._pool = self._new_pool()

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            self.workers,
            mp_context=multiprocessing.get_context("spawn"),  # never fork a process with threads
            initializer=_init_worker,
            initargs=self._args,
        )

    def start(self) -> None:
        """Start every worker now (each loads the planner), not on the first requests."""
        for _ in range(self.workers):
            self._pool.submit(_ready)

    async def run(self, job: str, *args: Any) -> Response:
        self._bound.admit()
        pool = self._pool
        try:
            status, out = await asyncio.get_running_loop().run_in_executor(pool, _run, job, args)
        except BrokenProcessPool:
            self._replace(pool)
            raise RemoteError(
                503,
                {
                    "error": "PlanningWorkerDied",
                    "detail": "a planning worker process died; the pool was restarted: retry",
                },
            ) from None
        finally:
            self._bound.done()
        if status != 200:
            raise RemoteError(status, out)
        return Response(out, media_type="application/json")

    def _replace(self, broken: ProcessPoolExecutor) -> None:
        with self._lock:
            if self._pool is broken:
                log.error("a planning worker process died: restarting the pool")
                broken.shutdown(wait=False, cancel_futures=True)
                self._pool = self._new_pool()
                self.start()

    def _processes(self) -> list[Any]:
        return list((getattr(self._pool, "_processes", None) or {}).values())  # the executor's own

    def pids(self) -> list[int]:
        return [p.pid for p in self._processes() if p.pid is not None]

    def shutdown(self) -> None:
        """Stop the workers (a job in progress is abandoned: its client gets no answer)."""
        processes = self._processes()
        self._pool.shutdown(wait=False, cancel_futures=True)
        for p in processes:
            p.join(5.0)
            if p.is_alive():
                p.terminate()
                p.join(2.0)
