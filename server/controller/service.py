"""The controller process: the control loop, the task's session, the driver and the live world.

:func:`main` runs in a process of its own, started and supervised by the API process
(:class:`server.controller.link.ControllerLink`). It builds the live stack (the same classes as
an inline runtime: :class:`~server.live.world.World`, :class:`~server.live.state.RobotState`, the
driver, :class:`~server.live.control.ControlLoop`, :class:`~server.live.tasks.TaskManager`,
:class:`~server.live.replay.ScenarioReplay`) around its own planner on the same memory-mapped
database file, and talks to the API over one duplex pipe (``multiprocessing.connection``):

- requests ``("call", id, method, args, kwargs)`` → ``("ret", id, value)`` or
  ``("err", id, (status, body))`` (the error's HTTP status and body, mapped here by
  ``server.errors``: the API answers them as they are);
- ``("beat", t)``: the API's heartbeat, sent from its event loop;
- ``("stop",)``: stop the task (the arm halts), the loop and the process;
- publications ``("pub", Publication)``: the state, the world (when its version changed), the
  feed and link flags and the operator's inputs, whenever something changed (at most every
  ``PUBLISH_PERIOD_S``), from a thread of their own: the control loop's thread never waits for
  the pipe.

Why a pipe: the messages are small (a state is about 0.5 kB pickled) and few (≤ 200/s); a pipe
gives ordering, message framing, and end-of-file when the other side dies, with no shared-memory
layout to keep in step between two processes. A dead API (end of file, or a parent that is no
longer ours) halts the arm and ends the process; a silent one (no heartbeat for
``api_stale_after_ms``, e.g. a hung event loop) holds the arm like a stale obstacle feed until it
beats again. The process asks for a raised scheduling priority (``controller_nice``) and reports
whether it got it.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from planner import GridSpec, HybridPlanner, load_database, load_robot
from server.errors import INTERNAL_ERROR, error_body, status_for
from server.live.control import ControlLoop
from server.live.driver import SimulatedArm
from server.live.replay import ScenarioReplay
from server.live.state import OperatorInputs, RobotState, StateSnapshot
from server.live.tasks import Task, TaskManager
from server.live.world import World, WorldSnapshot, WorldUpdate
from server.settings import Settings

log = logging.getLogger(__name__)

PUBLISH_PERIOD_S = 0.005  # the publisher looks for a change this often [s]
BEAT_CHECK_S = 0.02  # the link watchdog's period [s]


@dataclass(frozen=True, slots=True)
class Publication:
    """What the controller tells the API about itself; ``world`` is ``None`` when its version is unchanged."""

    state: StateSnapshot
    world: WorldSnapshot | None
    feed_stale: bool
    link_down: str | None
    safety_distance_m: float
    goal: np.ndarray | None
    replay_running: bool


@dataclass(frozen=True, slots=True)
class Ready:
    """The first publication: the process is up. ``priority``: what the scheduling request gave."""

    pid: int
    nice: int
    priority: str
    publication: Publication


def raise_priority(nice: int) -> tuple[int, str]:
    """Ask for niceness ``nice`` (lower: more CPU when contended); returns the niceness and what happened."""
    before = os.getpriority(os.PRIO_PROCESS, 0)
    if nice >= before:
        return before, f"niceness {before} (none asked)"
    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
    except OSError as exc:  # an unprivileged user may not lower it
        return before, f"niceness {before}: could not raise the priority to {nice} ({exc.strerror})"
    return os.getpriority(os.PRIO_PROCESS, 0), f"niceness {nice} (raised from {before})"


class ControllerService:
    """The live stack of the controller process and the calls the API may make on it."""

    def __init__(self, settings: Settings, db_path: str, grid: GridSpec):
        robot = load_robot(settings.robot)
        database = load_database(db_path, robot, warm_up=settings.warm_up)
        self.planner = HybridPlanner(robot, database, grid)
        if settings.warm_up:
            self.planner.warm_up()
        self.world = World()
        self.state = RobotState(robot)
        self.operator = OperatorInputs(settings.safety_distance_m)
        self.driver = SimulatedArm(robot, self.state.snapshot().q)
        self.control = ControlLoop(
            self.driver,
            self.state,
            self.world,
            rate_hz=settings.control_rate_hz,
            max_rate_hz=settings.control_max_rate_hz,
            stale_after_s=settings.stale_after_ms / 1000.0,
        )
        self.tasks = TaskManager(
            self.planner,
            self.control,
            self.driver,
            self.state,
            self.world,
            self.operator,
            min_safety_distance_m=settings.min_safety_distance_m,
        )
        self.replay = ScenarioReplay(self.world, max_frame_bytes=settings.ws_max_frame_bytes)

    def publication(self, world_version: int | None) -> Publication:
        w = self.world.snapshot()
        return Publication(
            state=self.state.snapshot(),
            world=None if w.version == world_version else w,
            feed_stale=self.control.feed_stale,
            link_down=self.control.link_down,
            safety_distance_m=self.operator.safety_distance_m,
            goal=self.operator.goal,
            replay_running=self.replay.running,
        )

    # --- the calls (names are the API's; every value returned pickles) ---------------------
    def apply_each(self, updates: list[WorldUpdate]) -> tuple[WorldSnapshot | None, list[tuple | None]]:
        snap, errors = self.world.apply_each(updates)
        return snap, [None if e is None else (status_for(e), error_body(e)) for e in errors]

    def world_replace(self, obstacles: tuple) -> WorldSnapshot:
        return self.world.replace(obstacles)

    def world_upsert(self, obstacles: tuple) -> WorldSnapshot:
        return self.world.upsert(obstacles)

    def world_remove(self, obstacle_id: str) -> WorldSnapshot:
        return self.world.remove(obstacle_id)

    def world_clear(self) -> WorldSnapshot:
        return self.world.clear()

    def task_start(self, goal: Any, q_start: Any = None, **options: Any) -> dict:
        return self.tasks.start(goal, q_start, **options).public()

    def task_get(self, task_id: str) -> dict:
        return self.tasks.get(task_id).public()

    def task_list(self) -> list[dict]:
        return [t.public() for t in self.tasks.list()]

    def task_stop(self, task_id: str) -> dict:
        return self.tasks.stop(task_id).public()

    def task_stop_active(self) -> dict | None:
        task: Task | None = self.tasks.stop_active()
        return None if task is None else task.public()

    def task_active(self) -> dict | None:
        task = self.tasks.active
        return None if task is None else task.public()

    def check_safety_floor(self, safety_distance: float) -> None:
        self.tasks.check_safety_floor(safety_distance)

    def state_record(self, kind: str, message: str, data: dict | None = None) -> int:
        return self.state.record(kind, message, data).id

    def control_stats(self) -> dict:
        return self.control.stats()

    def control_reset_stats(self) -> dict:
        self.control.reset_stats()
        return self.control.stats()

    def operator_set(self, *, safety_distance_m: float | None = None, goal: Any = None) -> None:
        if safety_distance_m is not None:
            self.operator.safety_distance_m = safety_distance_m
        if goal is not None:
            self.operator.goal = goal

    def replay_start(self, name: str, rate_hz: float = 100.0, loop: bool = False) -> dict:
        self.replay.start(name, rate_hz=rate_hz, loop=loop)
        return self.replay.status()

    def replay_stop(self) -> dict:
        self.replay.stop()
        return self.replay.status()

    def replay_status(self) -> dict:
        return self.replay.status()

    def close(self) -> None:
        """Stop the replay and the task (the arm halts and holds), then the loop."""
        self.replay.stop()
        self.tasks.close()
        self.control.stop()


CALLS = frozenset(
    name for name, fn in vars(ControllerService).items() if callable(fn) and not name.startswith("_")
) - {"publication", "close"}
# Calls that change what the publication shows, answered after a fresh publication: the API reads
# its own writes (a recorded event, a started task, a new safety distance) as soon as the call
# returns. A feed batch (apply_each) answers with the world it made instead.
CHANGES = CALLS - {"apply_each", "control_stats", "task_get", "task_list", "task_active", "replay_status"}


class _Server:
    """The process's threads around one :class:`ControllerService` and its end of the pipe."""

    def __init__(self, conn: Connection, service: ControllerService, api_stale_after_s: float, parent: int):
        self.conn, self.service, self.parent = conn, service, parent
        self.api_stale_after_s = api_stale_after_s
        self.send_lock = threading.Lock()
        self.stop = threading.Event()
        self.last_beat = time.monotonic()

    def send(self, message: tuple) -> None:
        with self.send_lock:
            self.conn.send(message)

    def serve(self) -> None:
        """Answer the API's requests until ``stop``, end of file or a parent that is gone."""
        while not self.stop.is_set():
            try:
                if not self.conn.poll(0.2):
                    if os.getppid() != self.parent:
                        log.error("controller: the API process is gone: halting the arm")
                        return
                    continue
                message = self.conn.recv()
            except (EOFError, OSError):
                log.error("controller: the link to the API process closed: halting the arm")
                return
            kind = message[0]
            if kind == "beat":
                self.last_beat = time.monotonic()
            elif kind == "call":
                self._call(*message[1:])
            elif kind == "stop":
                return

    def _call(self, rid: int, method: str, args: tuple, kwargs: dict) -> None:
        self.last_beat = time.monotonic()  # any message shows the API is alive
        try:
            if method not in CALLS:
                raise AttributeError(f"no controller call {method!r}")
            value = getattr(self.service, method)(*args, **kwargs)
            reply: tuple = ("ret", rid, value)
            if method in CHANGES:
                self.send(("pub", self.service.publication(None)))
        except Exception as exc:
            code = status_for(exc)
            if code == 500:  # the traceback to the log, never into an answer
                log.exception("controller call %s failed", method)
            reply = ("err", rid, (code, INTERNAL_ERROR if code == 500 else error_body(exc)))
        try:
            self.send(reply)
        except (OSError, EOFError):
            self.stop.set()

    def publish(self) -> None:
        """Send a publication whenever the state, world, flags or inputs changed."""
        last: tuple | None = None
        version: int | None = None
        while not self.stop.wait(PUBLISH_PERIOD_S):
            pub = self.service.publication(version)
            key = (pub.state.seq, pub.feed_stale, pub.link_down, pub.safety_distance_m, pub.replay_running)
            goal = None if pub.goal is None else tuple(pub.goal)
            if pub.world is None and (key, goal) == last:
                continue
            try:
                self.send(("pub", pub))
            except (OSError, EOFError):
                self.stop.set()
                return
            last = (key, goal)
            if pub.world is not None:
                version = pub.world.version

    def watch_link(self) -> None:
        """Hold the arm while the API has been silent for longer than ``api_stale_after_s``."""
        control = self.service.control
        while not self.stop.wait(BEAT_CHECK_S):
            silent = time.monotonic() - self.last_beat
            if silent > self.api_stale_after_s:
                if control.link_down is None:
                    control.hold_for_link(f"API process silent for {silent:.3f} s")
            elif control.link_down is not None:
                control.hold_for_link(None)


def main(conn: Connection, settings: Settings, db_path: str, grid: GridSpec, parent: int) -> None:
    """The controller process's entry point (``multiprocessing`` spawn target)."""
    logging.basicConfig(level=logging.INFO, format="%(levelname)s:     controller: %(message)s")
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a terminal's Ctrl-C is the API's to handle
    nice, priority = raise_priority(settings.controller_nice)
    try:
        service = ControllerService(settings, db_path, grid)
    except Exception as exc:  # the API says why the controller could not start
        conn.send(("failed", f"{type(exc).__name__}: {exc}"))
        conn.close()
        raise
    server = _Server(conn, service, settings.api_stale_after_ms / 1000.0, parent)
    signal.signal(signal.SIGTERM, lambda signum, frame: server.stop.set())
    service.control.start()
    threads = [
        threading.Thread(target=server.publish, name="publisher", daemon=True),
        threading.Thread(target=server.watch_link, name="link-watchdog", daemon=True),
    ]
    try:
        server.send(("ready", Ready(os.getpid(), nice, priority, service.publication(None))))
        for t in threads:
            t.start()
        server.serve()
    finally:
        server.stop.set()
        service.close()  # the arm halts and holds
        for t in threads:
            t.join(timeout=1.0)
        conn.close()
