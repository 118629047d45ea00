"""The live parts as the API process sees them when the controller runs in its own process.

Each class has the methods of the inline part the routes, the feed, ``/ws/state`` and the viewer
use (:class:`~server.live.world.World`, :class:`~server.live.state.RobotState`,
:class:`~server.live.tasks.TaskManager`, :class:`~server.live.control.ControlLoop`,
:class:`~server.live.state.OperatorInputs`, :class:`~server.live.replay.ScenarioReplay`): reads
come from the controller's newest publication (no round trip: ``/health`` and ``/ws/state`` never
wait for the controller), changes are calls over the link (:class:`~server.controller.link.ControllerLink`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from planner import Obstacle, PlannerError, Scenario, load_shipped_scenario
from server.controller.link import ControllerLink
from server.errors import RemoteError
from server.live.state import StateSnapshot
from server.live.world import WorldSnapshot, WorldUpdate


def _publication(link: ControllerLink):  # type: ignore[no-untyped-def]
    pub = link.latest
    assert pub is not None, "the link publishes from its start"
    return pub


class RemoteWorld:
    def __init__(self, link: ControllerLink):
        self._link = link

    def snapshot(self) -> WorldSnapshot:
        snap = self._link.world
        assert snap is not None
        return snap

    @property
    def version(self) -> int:
        return self.snapshot().version

    def subscribe(self, listener: Callable[[WorldSnapshot], None]) -> Callable[[], None]:
        return self._link.subscribe(listener)

    @staticmethod
    def _errors(raw: list[tuple | None]) -> tuple[PlannerError | None, ...]:
        return tuple(None if e is None else RemoteError(*e) for e in raw)  # type: ignore[misc]

    def apply_each(
        self, updates: Sequence[WorldUpdate]
    ) -> tuple[WorldSnapshot | None, tuple[PlannerError | None, ...]]:
        snap, errors = self._link.call("apply_each", list(updates))
        self._link.observe_world(snap)  # the caller reads its own write
        return snap, self._errors(errors)

    async def apply_each_async(
        self, updates: Sequence[WorldUpdate]
    ) -> tuple[WorldSnapshot | None, tuple[PlannerError | None, ...]]:
        snap, errors = await self._link.call_async("apply_each", list(updates))
        self._link.observe_world(snap)
        return snap, self._errors(errors)

    def apply(self, update: WorldUpdate) -> WorldSnapshot:
        snap, (error,) = self.apply_each((update,))
        if error is not None:
            raise error
        assert snap is not None
        return snap

    def replace(self, obstacles: tuple[Obstacle, ...], *, feed_stamp: float | None = None) -> WorldSnapshot:
        return self.apply(WorldUpdate(full=obstacles, feed_stamp=feed_stamp))

    def upsert(self, obstacles: tuple[Obstacle, ...]) -> WorldSnapshot:
        return self._link.call("world_upsert", obstacles)  # answered after a fresh publication

    def remove(self, obstacle_id: str) -> WorldSnapshot:
        return self._link.call("world_remove", obstacle_id)

    def clear(self) -> WorldSnapshot:
        return self._link.call("world_clear")


class RemoteState:
    def __init__(self, link: ControllerLink):
        self._link = link

    def snapshot(self) -> StateSnapshot:
        return _publication(self._link).state

    def record(self, kind: str, message: str, data: dict[str, Any] | None = None, **_: Any) -> int:
        """Append a service event in the controller's ring; returns its id (the mirror holds it by then).

        ``ControllerUnavailable`` when the controller is gone.
        """
        return self._link.call("state_record", kind, message, data)


class RemoteOperator:
    def __init__(self, link: ControllerLink):
        self._link = link

    @property
    def safety_distance_m(self) -> float:
        return _publication(self._link).safety_distance_m

    @safety_distance_m.setter
    def safety_distance_m(self, value: float) -> None:
        self._link.call("operator_set", safety_distance_m=float(value))

    @property
    def goal(self) -> np.ndarray | None:
        return _publication(self._link).goal

    @goal.setter
    def goal(self, value: object) -> None:
        self._link.call("operator_set", goal=np.asarray(value, dtype=float))


class RemoteTask:
    """A task's record as the controller last answered it (``public()`` is that answer)."""

    def __init__(self, record: dict[str, Any]):
        self._record = record
        self.id: str = record["id"]
        self.state: str = record["state"]

    @property
    def active(self) -> bool:
        return self.state in ("running", "holding")

    def public(self) -> dict[str, Any]:
        return self._record


class RemoteTasks:
    def __init__(self, link: ControllerLink):
        self._link = link

    def start(self, goal: object, q_start: object | None = None, **options: Any) -> RemoteTask:
        goal = np.asarray(goal, dtype=float)
        q = None if q_start is None else np.asarray(q_start, dtype=float)
        return RemoteTask(self._link.call("task_start", goal, q, **options))

    def check_safety_floor(self, safety_distance: float) -> None:
        self._link.call("check_safety_floor", float(safety_distance))

    def get(self, task_id: str) -> RemoteTask:
        return RemoteTask(self._link.call("task_get", task_id))

    def list(self) -> list[RemoteTask]:
        return [RemoteTask(r) for r in self._link.call("task_list")]

    def stop(self, task_id: str) -> RemoteTask:
        return RemoteTask(self._link.call("task_stop", task_id))

    def stop_active(self) -> RemoteTask | None:
        r = self._link.call("task_stop_active")
        return None if r is None else RemoteTask(r)

    @property
    def active(self) -> RemoteTask | None:
        r = self._link.call("task_active")
        return None if r is None else RemoteTask(r)

    def close(self) -> None:
        """Nothing here: stopping the controller stops its task (``ControllerLink.stop``)."""


class RemoteControl:
    def __init__(self, link: ControllerLink):
        self._link = link

    @property
    def feed_stale(self) -> bool:
        return _publication(self._link).feed_stale

    @property
    def link_down(self) -> str | None:
        return _publication(self._link).link_down

    def stats(self) -> dict[str, Any]:
        return self._link.call("control_stats")

    def reset_stats(self) -> None:
        self._link.call("control_reset_stats")

    def start(self) -> None:
        """Nothing here: the controller process runs its loop from its start."""

    def stop(self) -> None:
        """Nothing here: ``ControllerLink.stop`` stops the loop (the arm halts)."""


class RemoteReplay:
    def __init__(self, link: ControllerLink):
        self._link = link

    def start(self, name: str, *, rate_hz: float = 100.0, loop: bool = False) -> Scenario:
        scenario = load_shipped_scenario(name)  # refused here, before the controller is asked
        self._link.call("replay_start", name, rate_hz, loop)
        return scenario

    def stop(self) -> None:
        self._link.call("replay_stop")

    @property
    def running(self) -> bool:
        return _publication(self._link).replay_running

    def status(self) -> dict[str, Any]:
        return self._link.call("replay_status")
