"""The online execution loop: read the arm, publish its state, watch the feed, step a controller.

Without a controller the loop mirrors the arm into :class:`~server.live.state.RobotState` and
watches the obstacle feed. A task plugs in as a :class:`Controller` (``ControlLoop.set_controller``):
each tick it gets the measured ``q`` and the newest world snapshot and returns a joint target
(or ``None`` to hold). The planner runs in this thread, never in the event loop. A controller
whose optional ``finished`` attribute turns true is detached after that tick (its last target
stands: the arm completes that step and stays).

When it ticks: every ``1 / rate_hz`` s, and also as soon as the world changes (a feed frame, a
REST update), but not more often than ``max_rate_hz``; after such a tick the periodic schedule
restarts from it. So a new obstacle state is planned with within one tick's compute time
instead of waiting up to a whole period.

Safety rules the loop enforces whatever the controller does:
- a stale feed (a feed was seen, and its last frame is older than ``stale_after_s``) halts the
  arm and skips the controller until frames arrive again (the controller's optional
  ``on_halt(now, reason)`` is told, from the loop's thread). A watchdog thread halts the arm
  at the moment the feed turns stale even while a long tick is still computing, and the
  feed is checked again, atomically with the watchdog, right before every command: a target
  computed while the feed went stale is never sent;
- a controller that raises is dropped, the arm halts and the task state becomes ``failed``
  (its optional ``on_error(exc)`` is told);
- :meth:`ControlLoop.set_controller` waits for a tick in progress, so after
  ``set_controller(None)`` returns no older command can reach the arm.

Instrumentation (:meth:`ControlLoop.stats`): tick durations, and for every world version the
controller planned with, the decision latency from the version's arrival
(:attr:`~server.live.world.WorldSnapshot.received`) to the end of that tick (its command sent).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from server.live.driver import Driver
from server.live.state import RobotState
from server.live.world import World, WorldSnapshot

log = logging.getLogger(__name__)

STATS_WINDOW = 4096  # ticks and decisions kept for the statistics


class Controller(Protocol):
    def tick(self, now: float, q: np.ndarray, world: WorldSnapshot) -> np.ndarray | None:
        """One control step at monotonic time ``now`` [s] from measured ``q`` (n,) [rad].

        Returns the joint target (n,) [rad] for the driver, or ``None`` to hold.
        """
        ...


@dataclass(frozen=True, slots=True)
class Decision:
    """The first tick that planned with a world version."""

    version: int
    received: float  # monotonic arrival of the version's information [s]
    start: float  # monotonic start of the tick [s]
    done: float  # monotonic end of the tick (command sent) [s]

    @property
    def latency_ms(self) -> float:
        return (self.done - self.received) * 1e3

    def public(self) -> dict[str, float | int]:
        return {
            "version": self.version,
            "latency_ms": self.latency_ms,
            "wait_ms": (self.start - self.received) * 1e3,
            "tick_ms": (self.done - self.start) * 1e3,
        }


def _percentiles(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"p50": None, "p99": None, "max": None}
    a = np.asarray(values)
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


class ControlLoop:
    """A thread ticking at ``rate_hz`` and on world changes; :meth:`step` is one tick (tests call it)."""

    def __init__(
        self,
        driver: Driver,
        state: RobotState,
        world: World,
        *,
        rate_hz: float,
        stale_after_s: float,
        max_rate_hz: float | None = None,
        controller: Controller | None = None,
    ):
        self.driver, self.state, self.world = driver, state, world
        self.period = 1.0 / rate_hz
        self.min_period = 1.0 / max(rate_hz, max_rate_hz if max_rate_hz is not None else rate_hz)
        self.stale_after_s = stale_after_s
        self._controller = controller
        self._stale = False
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._tick_lock = threading.Lock()
        # Serialises reading/halting/commanding the arm between the loop and the feed watchdog.
        self._drive_lock = threading.Lock()
        self._halt_untold: str | None = None  # a watchdog halt the controller has not been told of
        self._link_down: str | None = None  # why the command link is down (hold_for_link), or None
        self._thread: threading.Thread | None = None
        self._watchdog: threading.Thread | None = None
        self._unsubscribe: Any = None
        self._decided_version = -1
        self._ticks = 0
        self._tick_ms: deque[float] = deque(maxlen=STATS_WINDOW)
        self._tick_cpu_ms: deque[float] = deque(maxlen=STATS_WINDOW)
        self._period_ms: deque[float] = deque(maxlen=STATS_WINDOW)
        self._last_start: float | None = None
        self.decisions: deque[Decision] = deque(maxlen=STATS_WINDOW)

    @property
    def controller(self) -> Controller | None:
        return self._controller

    def set_controller(self, controller: Controller | None) -> None:
        """Hand the arm to ``controller`` (``None``: halt and hold still).

        Waits for a tick in progress, so no command of the previous controller follows.
        """
        with self._tick_lock:
            if controller is None:
                self.driver.halt()
            self._controller = controller
            self._decided_version = -1
        self._wake.set()

    @property
    def feed_stale(self) -> bool:
        return self._stale

    def step(self, now: float | None = None) -> None:
        with self._tick_lock:
            t0, c0 = time.perf_counter(), time.thread_time()
            if self._last_start is not None:
                self._period_ms.append((t0 - self._last_start) * 1e3)
            self._last_start = t0
            self._step(time.monotonic() if now is None else now)
            self._ticks += 1
            self._tick_ms.append((time.perf_counter() - t0) * 1e3)
            self._tick_cpu_ms.append((time.thread_time() - c0) * 1e3)

    def _step(self, now: float) -> None:
        with self._drive_lock:
            q = self.driver.read()
            self.state.set_q(q)
            snap = self.world.snapshot()
            age = snap.feed_age(now)
            stale = age is not None and age > self.stale_after_s
            if stale != self._stale:
                if stale:
                    self._halt_stale(f"obstacle feed silent for {age:.3f} s", "arm halted")
                else:
                    self._stale = False
                    self.state.record("feed_ok", "obstacle feed back")
        controller = self._controller
        self._tell_halt(controller, now)
        if controller is None or stale or self._link_down is not None:
            return
        try:
            p0 = time.perf_counter()
            target = controller.tick(now, q, snap)
            if target is not None and not self._command(target, now + time.perf_counter() - p0):
                return  # the feed went silent during the tick: halted, nothing sent
            if getattr(controller, "finished", False):  # its last target stands; nothing more to ask
                self._controller = None
        except Exception as exc:
            log.exception("controller failed; arm halted")
            self._controller = None
            self.driver.halt()
            self.state.set_task_state("failed", f"controller error: {type(exc).__name__}: {exc}")
            self._tell(controller, "on_error", exc)
            return
        if snap.version != self._decided_version:
            self._decided_version = snap.version
            if snap.received is not None:
                self.decisions.append(Decision(snap.version, snap.received, now, time.monotonic()))

    def _command(self, target: np.ndarray, now: float) -> bool:
        """Send ``target`` unless the feed is (or has just turned) stale at ``now`` [s]; True: sent."""
        with self._drive_lock:
            if not self._stale and self._link_down is None:
                age = self.world.snapshot().feed_age(now)
                if age is None or age <= self.stale_after_s:
                    self.driver.command(target)
                    return True
                self._halt_stale(f"obstacle feed silent for {age:.3f} s (during a tick)", "arm halted")
        self._tell_halt(self._controller, now)
        return False

    def _tell_halt(self, controller: Controller | None, now: float) -> None:
        """Tell ``controller`` of a stale-feed halt it has not been told of (this thread's or the watchdog's)."""
        with self._drive_lock:
            reason, self._halt_untold = self._halt_untold, None
        if reason is not None:
            self._tell(controller, "on_halt", now, reason)

    def _halt_stale(self, silent: str, halted: str) -> None:
        """Halt for a stale feed and record it (caller holds ``_drive_lock``); the controller is told later.

        The event says ``halted`` only while a task drives the arm; with none it says the feed is
        stale and that a task would hold until fresh data.
        """
        self._stale = True
        self.driver.halt()
        self.state.set_q(self.driver.read())
        reason = f"{silent}: {halted}"
        idle = f"{silent}: feed stale (no task is running; a task would hold until fresh data)"
        self.state.record("feed_stale", reason if self._controller is not None else idle)
        self._halt_untold = reason

    def hold_for_link(self, reason: str | None) -> None:
        """Hold the arm while the link the commands come over is down (``reason``); ``None``: it is back.

        The controller process calls it when the API process has been silent too long (a hung or
        dead API must not leave a task driving the arm). Like a stale feed: the arm halts at
        once, the task is told (``on_halt``: it holds and re-plans from the arm when released).
        """
        with self._drive_lock:
            if reason is not None and self._link_down is None:
                self._link_down = reason
                self.driver.halt()
                self.state.set_q(self.driver.read())
                task = "arm halted" if self._controller is not None else "no task is running"
                self.state.record("api_stale", f"{reason}: {task}")
                self._halt_untold = reason
            elif reason is None and self._link_down is not None:
                self._link_down = None
                self.state.record("api_ok", "API process link back")
        self._wake.set()

    @property
    def link_down(self) -> str | None:
        return self._link_down

    def _watch(self) -> None:
        """The feed watchdog: halt at the stale deadline, whatever the loop's thread is doing.

        It survives anything: a check that raises halts the arm (its state is unknown) and the
        watchdog carries on from the next period.
        """
        while not self._stop.is_set():
            try:
                self._watch_once()
            except Exception:
                log.exception("feed watchdog check failed; arm halted")
                with self._drive_lock:
                    self.driver.halt()
                self._stop.wait(self.period)

    def _watch_once(self) -> None:
        """One watchdog step: wait for the stale deadline (at most a period), halt if the feed is stale by then."""
        deadline = self._stale_deadline()
        now = time.monotonic()
        if deadline is None or deadline > now:
            self._stop.wait(self.period if deadline is None else min(self.period, deadline - now))
            return
        with self._drive_lock:
            age = self.world.snapshot().feed_age(time.monotonic())
            if not self._stale and age is not None and age > self.stale_after_s:
                self._halt_stale(f"obstacle feed silent for {age:.3f} s", "arm halted by the watchdog")
        self._wake.set()  # the loop tells the controller as soon as it is free

    @staticmethod
    def _tell(controller: Controller | None, hook: str, *args: Any) -> None:
        fn = getattr(controller, hook, None)
        if fn is None:
            return
        try:
            fn(*args)
        except Exception:
            log.exception("controller %s hook failed", hook)

    def stats(self) -> dict[str, Any]:
        """Tick count, tick wall and CPU (this thread's) durations [ms], decision latencies [ms], recent window.

        ``period_ms``: time between the starts of consecutive ticks (at most ``1 / rate_hz``
        when the loop keeps up; shorter when a world change triggers an early tick), and
        ``period_jitter_ms`` its standard deviation.

        A tick whose wall time is well above its CPU time waited: for a core (other processes) or
        for the interpreter lock (the event loop's threads). The slowest decisions split their
        latency into waiting for the tick (``wait_ms``) and the tick itself (``tick_ms``).
        """
        decisions = list(self.decisions)
        periods = list(self._period_ms)
        return {
            "ticks": self._ticks,
            "rate_hz": 1.0 / self.period,
            "max_rate_hz": 1.0 / self.min_period,
            "tick_ms": _percentiles(list(self._tick_ms)),
            "tick_cpu_ms": _percentiles(list(self._tick_cpu_ms)),
            "period_ms": _percentiles(periods),
            "period_jitter_ms": float(np.std(periods)) if periods else None,
            "decisions": len(self.decisions),
            "decision_ms": _percentiles([d.latency_ms for d in decisions]),
            "slowest_decisions": [d.public() for d in sorted(decisions, key=lambda d: -d.latency_ms)[:3]],
        }

    def reset_stats(self) -> None:
        self._tick_ms.clear()
        self._tick_cpu_ms.clear()
        self._period_ms.clear()
        self._last_start = None
        self.decisions.clear()

    def _on_world_change(self, snap: WorldSnapshot) -> None:
        self._wake.set()

    def _stale_deadline(self) -> float | None:
        """When the feed turns stale if no frame arrives (monotonic [s]); None: no feed, or already stale."""
        stamp = self.world.snapshot().stamp
        return None if stamp is None or self._stale else stamp + self.stale_after_s + 1e-4

    def _run(self) -> None:
        last = time.monotonic()
        next_t = last
        while not self._stop.is_set():
            try:
                self.step()
            except Exception:  # keep publishing: one bad tick must not kill the loop
                log.exception("control tick failed")
            last = time.monotonic()
            next_t += self.period
            if next_t < last:  # overran: skip the missed ticks instead of bursting
                next_t = last
            # Sleep until the next periodic tick, the moment the feed would turn stale, or a
            # world change (not sooner than min_period after this tick); an early tick
            # restarts the periodic schedule.
            wake_at = next_t
            try:
                deadline = self._stale_deadline()
            except Exception:  # as the tick that failed: logged there; tick again at the period
                deadline = None
            if deadline is not None and deadline < wake_at:
                wake_at = deadline
            woke = self._wake.wait(max(0.0, wake_at - time.monotonic()))
            if self._stop.is_set():
                break
            if woke:
                self._wake.clear()
                early = last + self.min_period - time.monotonic()
                if early > 0 and self._stop.wait(early):
                    break
                next_t = time.monotonic()
            elif wake_at < next_t:
                next_t = time.monotonic()

    def start(self) -> None:
        if self._thread is None:
            self._stop.clear()
            self._unsubscribe = self.world.subscribe(self._on_world_change)
            self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)
            self._thread.start()
            self._watchdog = threading.Thread(target=self._watch, name="feed-watchdog", daemon=True)
            self._watchdog.start()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._unsubscribe is not None:
            self._unsubscribe()
            self._unsubscribe = None
        for t in (self._thread, self._watchdog):
            if t is not None:
                t.join(timeout=5.0)
        self._thread = self._watchdog = None
        self.driver.halt()
