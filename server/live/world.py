"""The live obstacle state: versioned, thread-safe, newest update wins, never half-applied.

Writers (the REST routes and the ``/ws/obstacles`` feed) build a :class:`WorldUpdate` from
fully validated planner :class:`~planner.Obstacle` objects first; :meth:`World.apply` then
checks the result and swaps it in under the lock, bumping ``version``. Readers (control loop,
viewer, ``/ws/state``) take an immutable :class:`WorldSnapshot` and never hold the lock.
Listeners (:meth:`World.subscribe`) are told after every change, so the control loop can plan
with a new obstacle state at once instead of waiting for its next periodic tick.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

from planner import InvalidObstacle, Obstacle, PlannerError, obstacle_from_dict
from server.errors import UnknownObstacle

MAX_WORLD_OBSTACLES = 64
log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class WorldSnapshot:
    """The world at one version. ``stamp`` is the monotonic time [s] the last feed frame was
    applied (``None``: no feed frame yet); ``feed_stamp`` is that frame's own (client) stamp.
    ``received`` is the monotonic time [s] the information in this version arrived (for feed
    frames applied together: the oldest one's arrival), the start of the decision latency."""

    version: int
    obstacles: tuple[Obstacle, ...]
    stamp: float | None
    feed_stamp: float | None
    received: float | None = None

    def feed_age(self, now: float | None = None) -> float | None:
        """Seconds since the last feed frame, or ``None`` when there has been none."""
        if self.stamp is None:
            return None
        return max(0.0, (time.monotonic() if now is None else now) - self.stamp)

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(o.id for o in self.obstacles)


@dataclass(frozen=True, slots=True)
class WorldUpdate:
    """A change: ``full`` replaces everything, then ``remove`` and ``upsert`` apply (in that order).

    ``feed_stamp`` marks an update from the live feed (it refreshes the watchdog stamp).
    ``received`` is the monotonic time [s] it arrived (default: when it is applied).
    """

    full: tuple[Obstacle, ...] | None = None
    upsert: tuple[Obstacle, ...] = ()
    remove: frozenset[str] = frozenset()
    feed_stamp: float | None = None
    received: float | None = None


def build_obstacles(specs: Iterable[Mapping]) -> tuple[Obstacle, ...]:
    """Validate every obstacle description into a planner Obstacle (all or nothing).

    Raises:
        InvalidObstacle: a description :func:`planner.make_obstacle` rejects, or a repeated id.
    """
    obstacles = tuple(obstacle_from_dict({k: v for k, v in dict(s).items() if v is not None}) for s in specs)
    _check_unique(o.id for o in obstacles)
    return obstacles


def _check_unique(ids: Iterable[str]) -> None:
    dup = sorted(i for i, n in Counter(ids).items() if n > 1)
    if dup:
        raise InvalidObstacle(f"obstacle ids must be unique; repeated: {dup}")


class WorldView(Protocol):
    """What a reader of the world needs: a :class:`World` here, or the controller process's (``server.controller``)."""

    def snapshot(self) -> WorldSnapshot: ...

    async def apply_each_async(
        self, updates: Sequence[WorldUpdate]
    ) -> tuple[WorldSnapshot | None, tuple[PlannerError | None, ...]]: ...


class World:
    """The obstacle set shared by every part of the service."""

    def __init__(self, obstacles: Iterable[Obstacle] = (), *, max_obstacles: int = MAX_WORLD_OBSTACLES):
        self._lock = threading.Lock()
        self._max = max_obstacles
        self._snapshot = WorldSnapshot(0, (), None, None)
        self._listeners: list[Callable[[WorldSnapshot], None]] = []
        if obstacles:
            self.replace(tuple(obstacles))

    def snapshot(self) -> WorldSnapshot:
        """The current state (immutable; no lock held by the caller)."""
        return self._snapshot  # a single reference read: atomic

    @property
    def version(self) -> int:
        return self._snapshot.version

    def subscribe(self, listener: Callable[[WorldSnapshot], None]) -> Callable[[], None]:
        """Call ``listener(snapshot)`` after every change (in the writer's thread: keep it short).

        Returns a function that unsubscribes it.
        """
        with self._lock:
            self._listeners.append(listener)

        def unsubscribe() -> None:
            with self._lock:
                if listener in self._listeners:
                    self._listeners.remove(listener)

        return unsubscribe

    def _notify(self, snap: WorldSnapshot) -> WorldSnapshot:
        for listener in tuple(self._listeners):
            try:
                listener(snap)
            except Exception:
                log.exception("world listener failed")
        return snap

    def apply(self, update: WorldUpdate) -> WorldSnapshot:
        """Apply ``update`` whole, bump the version and return the new snapshot.

        Removing an id that is not there is a no-op (feed deltas are idempotent).

        Raises:
            InvalidObstacle: repeated ids, or more than ``max_obstacles`` afterwards; nothing changes.
        """
        snap, (error,) = self.apply_each((update,))
        if error is not None:
            raise error
        assert snap is not None
        return snap

    def apply_each(
        self, updates: Sequence[WorldUpdate]
    ) -> tuple[WorldSnapshot | None, tuple[PlannerError | None, ...]]:
        """Apply ``updates`` in order as if one by one, under one lock hold and one version bump.

        Each update is judged alone against the world the accepted ones before it left; a refused
        update changes nothing and the next one is judged without it. So the answers are those of
        applying the updates one at a time, and the result is the world after the last accepted one.
        The new snapshot's ``feed_stamp`` is the last accepted feed update's, its ``received`` the
        earliest accepted ``received``.

        Returns:
            The new snapshot (``None``: every update was refused and nothing changed) and, per
            update, ``None`` (applied) or the error that refused it (``InvalidObstacle``: repeated
            ids, or more than ``max_obstacles`` afterwards).
        """
        errors: list[PlannerError | None] = []
        accepted: list[WorldUpdate] = []
        with self._lock:
            current = {o.id: o for o in self._snapshot.obstacles}
            for update in updates:
                try:
                    current = self._merged(current, update)
                except PlannerError as exc:
                    errors.append(exc)
                    continue
                errors.append(None)
                accepted.append(update)
            snap = self._swap_locked(current, accepted) if accepted else None
        return (None if snap is None else self._notify(snap)), tuple(errors)

    async def apply_each_async(
        self, updates: Sequence[WorldUpdate]
    ) -> tuple[WorldSnapshot | None, tuple[PlannerError | None, ...]]:
        """:meth:`apply_each`, awaitable like the controller process's world (the feed awaits either)."""
        return self.apply_each(updates)

    def _merged(self, current: Mapping[str, Obstacle], update: WorldUpdate) -> dict[str, Obstacle]:
        """The obstacles by id after ``update`` on ``current`` (neither is changed).

        Raises:
            InvalidObstacle: repeated ids in the update, or more than ``max_obstacles`` afterwards.
        """
        if update.full is not None:
            _check_unique(o.id for o in update.full)
        _check_unique(o.id for o in update.upsert)
        base = current.values() if update.full is None else update.full
        merged = {o.id: o for o in base if o.id not in update.remove}
        merged.update((o.id, o) for o in update.upsert)
        if len(merged) > self._max:
            raise InvalidObstacle(f"the world would hold {len(merged)} obstacles; at most {self._max}")
        return merged

    def _swap_locked(
        self, obstacles: Mapping[str, Obstacle], applied: Sequence[WorldUpdate]
    ) -> WorldSnapshot:
        """Install ``obstacles`` as the next version after the (non-empty) ``applied`` updates."""
        old = self._snapshot
        feed = [u.feed_stamp for u in applied if u.feed_stamp is not None]
        received = [u.received for u in applied if u.received is not None]
        now = time.monotonic()
        self._snapshot = WorldSnapshot(
            version=old.version + 1,
            obstacles=tuple(obstacles.values()),
            stamp=now if feed else old.stamp,
            feed_stamp=feed[-1] if feed else old.feed_stamp,
            received=min(received) if received else now,
        )
        return self._snapshot

    def replace(self, obstacles: tuple[Obstacle, ...], *, feed_stamp: float | None = None) -> WorldSnapshot:
        """Replace every obstacle."""
        return self.apply(WorldUpdate(full=obstacles, feed_stamp=feed_stamp))

    def upsert(self, obstacles: tuple[Obstacle, ...]) -> WorldSnapshot:
        """Add obstacles, or replace those whose id is already there."""
        return self.apply(WorldUpdate(upsert=obstacles))

    def remove(self, obstacle_id: str) -> WorldSnapshot:
        """Remove one obstacle.

        Raises:
            UnknownObstacle: no obstacle has that id (the message lists the known ids).
        """
        with self._lock:  # check and apply under one lock hold: no race with another remover
            if obstacle_id not in self._snapshot.ids:
                raise UnknownObstacle(obstacle_id, self._snapshot.ids)
            current = {o.id: o for o in self._snapshot.obstacles}
            current.pop(obstacle_id)
            snap = self._swap_locked(current, (WorldUpdate(remove=frozenset({obstacle_id})),))
        return self._notify(snap)

    def clear(self) -> WorldSnapshot:
        """Remove every obstacle."""
        return self.apply(WorldUpdate(full=()))
