"""``/ws/state``'s fan-out: one sender task builds each state once and hands it to every reader.

The control loop only publishes :class:`~server.live.state.RobotState` snapshots (its thread does
nothing for readers). :class:`StateFanout` runs one asyncio task on the event loop while at least
one reader is connected: every ``period`` [s] it builds the state (:func:`state_message`) once,
as a :class:`StateFrame`, and offers that same frame to every :class:`Reader`. A frame's text is
serialised once per distinct ``(path needed, first unseen event)`` pair and cached, so all the
readers that kept up (the same path and events seen) send the very same string.

Each reader holds at most one frame: a frame not sent yet is replaced by the newer one (the
newest state wins; a slow reader gets fewer frames and never a queue). A frame's text carries
``path`` when that reader has not seen its ``path_version`` and the events that reader has not
seen, so dropped frames lose it no path and no event still in the ring.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable

from server.api.schemas import EventPublic, StateMessage, StateTask, TimingsPublic
from server.runtime import Runtime

log = logging.getLogger(__name__)


def state_message(rt: Runtime) -> StateMessage:
    """The current state, with its path and every event in the state's ring."""
    s = rt.state.snapshot()
    w = rt.world.snapshot()
    goal = s.goal if s.goal is not None else rt.operator.goal
    return StateMessage(
        seq=s.seq,
        t=s.t,
        q=s.q.tolist(),
        tool_position=s.tool_position.tolist(),
        world_version=w.version,
        feed_age_s=w.feed_age(),
        task=StateTask(
            id=s.task_id,
            state=s.task_state,
            progress=s.progress,
            goal=None if goal is None else goal.tolist(),
            safety_distance_m=rt.operator.safety_distance_m,
        ),
        path_version=s.path_version,
        path=None if s.path is None else s.path.tolist(),
        timings=TimingsPublic(astar_ms=s.astar_ms, omrm_ms=s.omrm_ms, clearance_m=s.clearance_m),
        events=[EventPublic.model_validate(e) for e in s.events],
    )


class StateFrame:
    """One state for every reader; its JSON text per what a reader has seen, built once per variant."""

    def __init__(self, message: StateMessage):
        self.message = message
        self.path_version = message.path_version
        self.last_event = message.events[-1].id if message.events else 0
        self._texts: dict[tuple[bool, int], str] = {}

    def text_for(self, seen_path: int, seen_event: int) -> str:
        """The text for a reader that has seen path ``seen_path`` and events up to id ``seen_event``."""
        with_path = seen_path != self.path_version
        events = [e for e in self.message.events if e.id > seen_event]
        key = (with_path, events[0].id if events else -1)
        text = self._texts.get(key)
        if text is None:
            message = self.message
            if len(events) != len(message.events):
                message = message.model_copy(update={"events": events})
            text = message.model_dump_json(exclude=None if with_path else {"path"})
            self._texts[key] = text
        return text


class Reader:
    """One ``/ws/state`` connection's slot: at most one frame waits, the newest."""

    def __init__(self) -> None:
        self._frame: StateFrame | None = None
        self._ready = asyncio.Event()
        self._closed = False
        self.dropped = 0  # frames replaced before they were sent

    def offer(self, frame: StateFrame) -> None:
        if self._frame is not None:
            self.dropped += 1
        self._frame = frame
        self._ready.set()

    def close(self) -> None:
        self._closed = True
        self._ready.set()

    async def next(self) -> StateFrame | None:
        """The newest frame not sent yet (waits for one); None once closed."""
        while self._frame is None:
            if self._closed:
                return None
            self._ready.clear()
            await self._ready.wait()
        frame, self._frame = self._frame, None
        return frame


class StateFanout:
    """Builds a :class:`StateFrame` every ``period`` [s] with ``build`` and offers it to every reader.

    Its task runs on the event loop of the first :meth:`add` while any reader is connected.
    """

    def __init__(self, build: Callable[[], StateMessage], period: float):
        self._build = build
        self._period = period
        self._readers: set[Reader] = set()
        self._task: asyncio.Task[None] | None = None

    @property
    def readers(self) -> int:
        return len(self._readers)

    def add(self) -> Reader:
        """A new reader; it gets the next frame built."""
        reader = Reader()
        self._readers.add(reader)
        if self._task is None or self._task.done():
            self._task = asyncio.get_running_loop().create_task(self._run(), name="state-fanout")
        return reader

    async def remove(self, reader: Reader) -> None:
        """Forget ``reader``; the task stops with the last reader."""
        reader.close()
        self._readers.discard(reader)
        if not self._readers and self._task is not None:
            task, self._task = self._task, None
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        next_t = loop.time()
        while self._readers:
            try:
                frame = StateFrame(self._build())
            except Exception:  # one bad state must not end the stream
                log.exception("building the /ws/state frame failed")
            else:
                for reader in tuple(self._readers):
                    reader.offer(frame)
            next_t += self._period
            now = loop.time()
            if next_t < now:  # behind (a busy loop): skip ticks, do not burst
                next_t = now
            await asyncio.sleep(next_t - now)


def fanout_of(app_state: object, rt: Runtime) -> StateFanout:
    """The app's one :class:`StateFanout` for ``rt`` (made on first use, kept in ``app.state``)."""
    held = getattr(app_state, "state_fanout", None)
    if isinstance(held, tuple) and held[0] is rt:
        return held[1]
    fanout = StateFanout(lambda: state_message(rt), 1.0 / rt.settings.control_rate_hz)
    app_state.state_fanout = (rt, fanout)  # type: ignore[attr-defined]
    return fanout
