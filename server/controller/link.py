"""The API process's side of the controller process: start it, call it, mirror what it publishes, watch it.

:class:`ControllerLink` spawns :func:`server.controller.service.main` (a fresh interpreter: the
API process has threads, so it is never forked), waits for its ``ready``, and then keeps

- a reader thread that takes every message from the pipe: answers resolve the waiting calls,
  publications replace the mirror (:attr:`latest`) and wake the world's subscribers;
- :meth:`call` (from any thread, waits) and :meth:`call_async` (from the event loop, awaits):
  a request and its answer; an error answer raises :class:`~server.errors.RemoteError` with the
  controller's own status and body;
- :meth:`beat`, which the app's event loop calls every ``BEAT_PERIOD_S`` (so a hung loop stops
  the heartbeat and the controller holds the arm).

When the controller process dies, every waiting and later call raises
:class:`~server.errors.ControllerUnavailable` (503) and :attr:`failure` says why; nothing
restarts it: a controller that died with an arm in an unknown state is for a person to restart.
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

from planner import GridSpec
from server.controller import service
from server.controller.service import Publication, Ready
from server.errors import ControllerUnavailable, RemoteError
from server.live.world import WorldSnapshot
from server.settings import Settings

log = logging.getLogger(__name__)

BEAT_PERIOD_S = 0.05  # the API's heartbeat period [s]
CALL_TIMEOUT_S = 10.0  # longest a call waits for its answer [s] (a task start checks the scene)


class ControllerLink:
    """The controller process and the pipe to it (see the module docstring)."""

    def __init__(self, settings: Settings, db_path: str, grid: GridSpec):
        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe(duplex=True)
        self.process = ctx.Process(
            target=service.main,
            args=(child, settings, db_path, grid, os.getpid()),
            name="hybrid-planner-controller",
            daemon=False,  # stopped by stop(); a daemon would be killed without halting the arm
        )
        self._child = child
        self._send_lock = threading.Lock()
        self._pending: dict[int, Future] = {}
        self._pending_lock = threading.Lock()
        self._next = 1
        self._listeners: list[Callable[[WorldSnapshot], None]] = []
        self._world_lock = threading.Lock()
        self.latest: Publication | None = None
        self.world: WorldSnapshot | None = None
        self.ready: Ready | None = None
        self.failure: str | None = None
        self._reader: threading.Thread | None = None
        self._stopping = False

    # --- life ------------------------------------------------------------------------------
    def start(self, timeout_s: float) -> Ready:
        """Start the process and wait for its ``ready`` (it loads the database and its kernels).

        Raises:
            ControllerUnavailable: it failed (the message says why) or was not ready in time.
        """
        self.process.start()
        self._child.close()  # ours is the other end; the child's copy lives in the child
        if not self._conn.poll(timeout_s):
            self._kill()
            raise ControllerUnavailable(f"the controller process was not ready within {timeout_s:g} s")
        try:
            kind, payload = self._conn.recv()
        except (EOFError, OSError):
            self.process.join(5.0)
            raise ControllerUnavailable(
                f"the controller process exited while starting (exit code {self.process.exitcode})"
            ) from None
        if kind != "ready":
            self.process.join(5.0)
            raise ControllerUnavailable(f"the controller process could not start: {payload}")
        self.ready = payload
        self._take(payload.publication)
        self._reader = threading.Thread(target=self._read, name="controller-link", daemon=True)
        self._reader.start()
        log.info("controller process %d ready (%s)", payload.pid, payload.priority)
        return payload

    @property
    def alive(self) -> bool:
        return self.failure is None and self.process.is_alive()

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """Ask the controller to stop (the task stops, the arm halts), wait, then terminate; its exit code."""
        self._stopping = True
        if self.process.is_alive():
            try:
                self._send(("stop",))
            except ControllerUnavailable:
                pass
            self.process.join(timeout_s)
        if self.process.is_alive():
            log.error("controller process did not stop within %g s: terminating it", timeout_s)
            self._kill()
        if self._reader is not None:
            self._reader.join(1.0)
        self._conn.close()
        return self.process.exitcode

    def _kill(self) -> None:
        self.process.terminate()
        self.process.join(3.0)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()

    # --- messages --------------------------------------------------------------------------
    def _send(self, message: tuple) -> None:
        if self.failure is not None:
            raise ControllerUnavailable(self.failure)
        try:
            with self._send_lock:
                self._conn.send(message)
        except (OSError, EOFError, ValueError) as exc:
            raise ControllerUnavailable(f"the controller process is unreachable ({exc})") from None

    def beat(self) -> None:
        """One heartbeat (the app's event loop sends them); silently nothing once the controller is gone."""
        try:
            self._send(("beat", time.monotonic()))
        except ControllerUnavailable:
            pass

    def _submit(self, method: str, args: tuple, kwargs: dict) -> Future:
        future: Future = Future()
        with self._pending_lock:
            rid = self._next
            self._next += 1
            self._pending[rid] = future
        try:
            self._send(("call", rid, method, args, kwargs))
        except ControllerUnavailable as exc:
            with self._pending_lock:
                self._pending.pop(rid, None)
            future.set_exception(exc)
        return future

    def call(self, method: str, *args: Any, **kwargs: Any) -> Any:
        """Call ``method`` of :class:`~server.controller.service.ControllerService` and wait for its answer.

        Raises:
            RemoteError: the controller refused it (its status and body).
            ControllerUnavailable: the controller is gone or did not answer in ``CALL_TIMEOUT_S``.
        """
        future = self._submit(method, args, kwargs)
        try:
            return future.result(CALL_TIMEOUT_S)
        except TimeoutError:
            raise ControllerUnavailable(
                f"the controller did not answer {method} within {CALL_TIMEOUT_S:g} s"
            ) from None

    async def call_async(self, method: str, *args: Any, **kwargs: Any) -> Any:
        """:meth:`call` for the event loop: awaits the answer without blocking the loop."""
        future = asyncio.wrap_future(self._submit(method, args, kwargs))
        try:
            return await asyncio.wait_for(future, CALL_TIMEOUT_S)
        except TimeoutError:
            raise ControllerUnavailable(
                f"the controller did not answer {method} within {CALL_TIMEOUT_S:g} s"
            ) from None

    def subscribe(self, listener: Callable[[WorldSnapshot], None]) -> Callable[[], None]:
        """Call ``listener(snapshot)`` for every new world version published (in the reader thread)."""
        self._listeners.append(listener)

        def unsubscribe() -> None:
            if listener in self._listeners:
                self._listeners.remove(listener)

        return unsubscribe

    def observe_world(self, snap: WorldSnapshot | None) -> None:
        """A world a call answered with: the mirror takes it when it is newer than the one it has."""
        if snap is not None and (self.world is None or snap.version > self.world.version):
            self._set_world(snap)

    def _set_world(self, snap: WorldSnapshot) -> None:
        with self._world_lock:
            if self.world is not None and snap.version <= self.world.version:
                return
            self.world = snap
        for listener in tuple(self._listeners):
            try:
                listener(snap)
            except Exception:
                log.exception("world listener failed")

    def _take(self, pub: Publication) -> None:
        self.latest = pub
        if pub.world is not None:
            self._set_world(pub.world)

    def _read(self) -> None:
        """The reader thread: answers and publications until the pipe ends."""
        while True:
            try:
                message = self._conn.recv()
            except (EOFError, OSError):
                break
            kind = message[0]
            if kind == "pub":
                self._take(message[1])
                continue
            with self._pending_lock:
                future = self._pending.pop(message[1], None)
            if future is None or future.cancelled():  # a caller that gave up (timeout, client gone)
                continue
            if kind == "ret":
                future.set_result(message[2])
            else:
                status, body = message[2]
                future.set_exception(RemoteError(status, body))
        self._fail()

    def _fail(self) -> None:
        self.process.join(1.0)
        code = self.process.exitcode
        self.failure = (
            "the controller process stopped"
            if self._stopping
            else f"the controller process died (exit code {code}); the arm's driver holds; restart the service"
        )
        if not self._stopping:
            log.error("%s", self.failure)
        with self._pending_lock:
            pending, self._pending = self._pending, {}
        for future in pending.values():
            future.set_exception(ControllerUnavailable(self.failure))


async def heartbeat(link: ControllerLink) -> None:
    """Beat every ``BEAT_PERIOD_S`` from the event loop until cancelled (the app's lifespan runs it).

    From the loop, not a thread of its own: a loop that hangs stops beating, and the controller
    holds the arm (``api_stale_after_ms``).
    """
    while True:
        link.beat()
        await asyncio.sleep(BEAT_PERIOD_S)
