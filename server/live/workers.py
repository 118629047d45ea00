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
queue; one whose worker is computing leaves it to finish (the answer is dropped). A worker that
dies (it should not) is replaced: the request it was computing answers 503.

The jobs are :mod:`server.live.oneshot`'s functions by name (:data:`JOBS`); a worker answers
``(200, json)`` or ``(status, error body)`` as ``server.errors`` maps the exception.
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
import os
import signal
from collections.abc import Callable
from concurrent.futures import Executor
from multiprocessing.connection import Connection
from typing import Any

from fastapi import Response

from planner import GridSpec, HybridPlanner, load_database, load_robot
from server.errors import INTERNAL_ERROR, PlanningBusy, RemoteError, error_body, status_for
from server.live import oneshot
from server.live.lifeline import exit_with_parent
from server.live.pacing import PacedThreadPool

log = logging.getLogger(__name__)

JOBS: dict[str, Callable[..., bytes]] = {
    "path": oneshot.path_json,
    "reconfigure": oneshot.reconfigure_json,
    "plan": oneshot.plan_json,
}

_planner: HybridPlanner | None = None  # a worker process's own


def _init_worker(robot: str, db_path: str, grid: GridSpec, warm_up: bool, parent: int, nice: int) -> None:
    """A worker process's start: its planner on the shared database file (the kernels from numba's cache).

    It lowers its own priority by ``nice`` first (always allowed): when the cores are contended the
    controller and the API's I/O (the feed, /health, the WebSockets) run before planning.
    """
    global _planner
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a terminal's Ctrl-C is the API's to handle
    exit_with_parent(parent)  # the API process gone: a worker must not outlive it
    if nice > 0:
        os.nice(nice)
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


def _serve(conn: Connection, *init: Any) -> None:
    """A worker process: :func:`_init_worker`, ``ready``, then one answer per request until end of file."""
    _init_worker(*init)
    try:
        conn.send(("ready", os.getpid()))
        while True:
            job, args = conn.recv()
            conn.send(_run(job, args))
    except (EOFError, OSError):
        return  # the API closed its end (it stopped, or it is gone): stop


class _Worker:
    """One worker process and the API's end of its pipe."""

    def __init__(self, ctx: Any, init: tuple, name: str):
        self.conn, child = ctx.Pipe(duplex=True)
        self.process = ctx.Process(target=_serve, args=(child, *init), name=name, daemon=True)
        self.process.start()
        child.close()


def _died() -> RemoteError:
    return RemoteError(
        503,
        {"error": "PlanningWorkerDied", "detail": "a planning worker process died; it was replaced: retry"},
    )


class ProcessPlanning:
    """A pool of worker processes, each with a planner on the database file at ``db_path``.

    Each worker has a pipe of its own, read by the event loop itself (``add_reader``): a request is
    one pickled message each way, with no thread between the loop and the worker. Idle workers
    wait in a queue; a request takes one, or waits for one.
    """

    def __init__(
        self,
        robot: str,
        db_path: str,
        grid: GridSpec,
        workers: int,
        *,
        name: str,
        limit: int,
        warm_up: bool,
        nice: int = 0,
    ) -> None:
        self.kind = "process"
        self.workers = workers
        self.name = name
        self._bound = _Bounded(name, limit)
        self._init = (robot, db_path, grid, warm_up, os.getpid(), nice)
        self._ctx = multiprocessing.get_context("spawn")  # never fork a process with threads
        self._all: list[_Worker] = []
        self._idle: asyncio.Queue[_Worker] | None = None

    def _spawn(self) -> _Worker:
        return _Worker(self._ctx, self._init, f"hybrid-planner-{self.name}")

    def start(self) -> None:
        """Start every worker now (each loads its planner in the background), not on the first requests."""
        self._all = [self._spawn() for _ in range(self.workers)]

    def _queue(self) -> asyncio.Queue[_Worker]:
        if self._idle is None:  # made on the event loop that serves the requests
            self._idle = asyncio.Queue()
            for w in self._all:
                self._idle.put_nowait(w)
        return self._idle

    async def run(self, job: str, *args: Any) -> Response:
        self._bound.admit()
        try:
            idle = self._queue()
            worker = await idle.get()
            status, out = await self._ask(worker, idle, (job, args))
        finally:
            self._bound.done()
        if status != 200:
            raise RemoteError(status, out)
        return Response(out, media_type="application/json")

    async def _ask(self, worker: _Worker, idle: asyncio.Queue[_Worker], message: tuple) -> tuple[int, Any]:
        """Send ``message`` to ``worker`` and await its answer; the worker goes back to ``idle`` after it.

        A caller that gives up (its client left) leaves the worker to finish: its answer is read and
        dropped, then the worker is idle again.
        """
        loop = asyncio.get_running_loop()
        answer: asyncio.Future[tuple[int, Any]] = loop.create_future()
        fd = worker.conn.fileno()

        def readable() -> None:
            try:
                reply = worker.conn.recv()
            except (EOFError, OSError):
                loop.remove_reader(fd)
                idle.put_nowait(self._replace(worker))
                if not answer.done():
                    answer.set_exception(_died())
                return
            if reply[0] == "ready":  # the worker's first message, once it has loaded
                return
            loop.remove_reader(fd)
            idle.put_nowait(worker)
            if not answer.done():
                answer.set_result(reply)

        loop.add_reader(fd, readable)
        try:
            worker.conn.send(message)
        except (OSError, EOFError, ValueError):
            loop.remove_reader(fd)
            idle.put_nowait(self._replace(worker))
            raise _died() from None
        return await answer

    def _replace(self, dead: _Worker) -> _Worker:
        log.error("a planning worker process (%s) died: starting another", dead.process.pid)
        dead.conn.close()
        dead.process.join(1.0)
        new = self._spawn()
        self._all = [new if w is dead else w for w in self._all]
        return new

    def pids(self) -> list[int]:
        return [w.process.pid for w in self._all if w.process.pid is not None]

    def shutdown(self) -> None:
        """Stop the workers (end of file on their pipes; a job in progress is abandoned)."""
        for w in self._all:
            w.conn.close()
        for w in self._all:
            w.process.join(5.0)
            if w.process.is_alive():
                w.process.terminate()
                w.process.join(2.0)
