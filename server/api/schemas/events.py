"""The one event schema on the wire: :class:`planner.Event` as ``/ws/state``, ``/tasks`` and ``/plan`` send it."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field, computed_field, field_validator


class EventPublic(BaseModel):
    """A planner or service event (built from a :class:`planner.Event`'s attributes).

    ``message`` repeats ``detail`` (the name ``/ws/state`` has always used); ``data`` is null
    when the event carries none.
    """

    model_config = ConfigDict(from_attributes=True)

    id: int = Field(
        0, description="position in its stream (the /ws/state ring, a task's events, a plan's events), from 1"
    )
    kind: str = Field(
        description="planner: replan, reconfigure, return, fallback, hold, resume, slow, goal_reached, failed; "
        "service: e.g. started, feed_stale, feed_ok, resync, stopped, task, task_error, replay, client_closed"
    )
    t: float = Field(
        description="[s]: /ws/state: server monotonic time; a task's: since it started; /plan: simulated time"
    )
    step: int = Field(0, description="planning step (waypoints reached so far); 0 for the service's events")
    detail: str = ""
    time_ms: float = Field(0.0, description="compute time of the decision [ms]")
    data: dict | None = None

    @field_validator("data", mode="before")
    @classmethod
    def _empty_is_null(cls, value: Any) -> Any:
        return value or None

    @computed_field  # type: ignore[prop-decorator]
    @property
    def message(self) -> str:
        """The same text as ``detail``."""
        return self.detail
