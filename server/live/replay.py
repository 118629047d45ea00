"""Server-side replay of a shipped scenario's obstacles, through the same ingestion path as the feed.

Each frame is what a feed client would send (:func:`scenario_frame`: ``{"stamp", "obstacles"}``
in the ``/ws/obstacles`` schema), serialised to JSON and decoded by
:func:`server.live.ingest.decode_frame` before :meth:`World.apply`, so a replay exercises the same
validation, versioning and watchdog stamps as a live sensor. ``hybrid-planner feed`` sends the
same frames over a WebSocket (``server/clients/feed.py``).

After the scenario's last event + 1 s the replay keeps sending the final scene (a sensor looking
at a scene that no longer moves), or starts over with ``loop=True``, until :meth:`stop`. When it
stops, the feed goes silent and the watchdog halts a running task, as with any feed.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Sequence
from typing import Any

from planner import Obstacle, Scenario, load_shipped_scenario
from server.live.ingest import FrameRejected, decode_frame
from server.live.world import World

log = logging.getLogger(__name__)

END_MARGIN_S = 1.0


def scenario_frame(obstacles: Sequence[Obstacle], stamp: float) -> dict[str, Any]:
    """A full-set feed frame: ``{"stamp": s, "obstacles": [...]}`` (``FeedFrame``)."""
    return {"stamp": float(stamp), "obstacles": [o.to_dict() for o in obstacles]}


def replay_end_s(scenario: Scenario) -> float:
    """When a replay of ``scenario`` has shown everything: its last event + 1 s."""
    return scenario.last_event_s() + END_MARGIN_S


class ScenarioReplay:
    """At most one replay at a time, in its own thread."""

    def __init__(self, world: World, *, max_frame_bytes: int):
        self.world, self.max_frame_bytes = world, max_frame_bytes
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._scenario: Scenario | None = None
        self._rate, self._loop = 100.0, False
        self._t, self._frames = 0.0, 0

    def start(self, name: str, *, rate_hz: float = 100.0, loop: bool = False) -> Scenario:
        """Replay the shipped scenario ``name`` (replacing a replay in progress).

        ``name`` is checked against the shipped names before anything is read; nothing changes
        when it is refused.

        Raises:
            UnknownScenario: not a shipped name (the message lists the shipped ones).
            ScenarioError: a broken shipped file.
        """
        scenario = load_shipped_scenario(name)
        with self._lock:
            self._halt()
            self._scenario, self._rate, self._loop = scenario, float(rate_hz), bool(loop)
            self._t, self._frames = 0.0, 0
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, args=(scenario,), name="replay", daemon=True)
            self._thread.start()
        return scenario

    def stop(self) -> None:
        with self._lock:
            self._halt()

    def _halt(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def status(self) -> dict[str, Any]:
        """JSON-ready (``ReplayPublic``)."""
        return {
            "scenario": None if self._scenario is None else self._scenario.name,
            "running": self.running,
            "t": self._t,
            "frames": self._frames,
            "rate_hz": self._rate,
            "loop": self._loop,
            "world_version": self.world.version,
        }

    def _run(self, scenario: Scenario) -> None:
        period = 1.0 / self._rate
        end = replay_end_s(scenario)
        t0 = time.monotonic()
        k = 0
        while not self._stop.is_set():
            elapsed = k * period
            t = elapsed % end if self._loop else min(elapsed, end)
            frame = scenario_frame(scenario.obstacles_at(t), stamp=elapsed)
            try:
                update, _ = decode_frame({"text": json.dumps(frame)}, self.max_frame_bytes, time.monotonic())
                self.world.apply(update)
            except (FrameRejected, ValueError) as exc:
                log.error("replay of %s stopped: frame at t=%.3f s rejected: %s", scenario.name, t, exc)
                return
            self._t, self._frames = t, self._frames + 1
            k += 1
            delay = t0 + k * period - time.monotonic()
            if delay < -1.0:  # far behind (a suspended process): shift the clock, do not burst
                t0 = time.monotonic() - k * period
                delay = 0.0
            self._stop.wait(max(0.0, delay))
