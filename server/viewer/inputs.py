"""Checks of the values viewer clients send, before the viewer acts on them.

viser checks neither a slider's value against its range nor a dropdown's against its options,
so any client can send any number or string. :class:`InputChecks` accepts a safety distance
only inside ``safety_range`` [m] (its low end is the safety floor) and a scenario only when it
is one of ``scenarios``; a refusal is an ``input_refused`` event in the
:class:`~server.live.state.RobotState` ring and the caller changes nothing.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from server.live.state import RobotState

log = logging.getLogger(__name__)

ECHO_CHARS = 64  # a refused value is quoted in its event up to this many characters


class InputChecks:
    """The allowed values of the viewer's widgets; refusals go to ``state``'s event ring."""

    def __init__(
        self,
        state: RobotState,
        safety_range: tuple[float, float],
        scenarios: tuple[str, ...],
        admits: Callable[[Any], bool] = lambda event: True,
    ):
        self.state, self.admits = state, admits
        self.safety_range = (float(safety_range[0]), float(safety_range[1]))
        self.scenarios = tuple(scenarios)

    def bind(
        self, handle: Any, check: Callable[[Any], Any], accept: Callable[[Any], None] | None = None
    ) -> None:
        """On every update of the viser ``handle``: ``accept(value)`` when the event's client is
        admitted (``admits``) and ``check`` allows the value, else set the handle back to the last
        allowed value (the refusal is recorded)."""
        last = [handle.value]

        @handle.on_update
        def _(event: Any) -> None:
            if self.admits(event):
                value = check(handle.value)
            else:
                value = None
                self.refuse(
                    str(getattr(handle, "label", "widget")), handle.value, "a client of the viewer port only"
                )
            if value is None:
                if handle.value != last[0]:
                    handle.value = last[0]  # fires this callback again, with an allowed value
                return
            last[0] = value
            if accept is not None:
                accept(value)

    def safety_distance(self, value: object) -> float | None:
        """``value`` as a safety distance [m], or ``None`` (refused) outside ``safety_range`` or not a number."""
        low, high = self.safety_range
        try:
            v = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            v = float("nan")
        if low <= v <= high:
            return v
        self.refuse(
            "Safety distance [m]", value, f"allowed: {low:g} to {high:g} m ({low:g} m is the safety floor)"
        )
        return None

    def scenario(self, value: object) -> str | None:
        """``value`` when it is one of ``scenarios``, else ``None`` (refused)."""
        if isinstance(value, str) and value in self.scenarios:
            return value
        self.refuse("Scenario", value, f"allowed: {', '.join(self.scenarios) or '(none)'}")
        return None

    def refuse(self, widget: str, value: object, allowed: str) -> None:
        """Record an ``input_refused`` event naming ``widget``, the value (shortened) and what is allowed."""
        text = repr(value)
        shown = text if len(text) <= ECHO_CHARS else text[:ECHO_CHARS] + "…"
        log.warning("viewer: %s value %s refused", widget, shown)
        self.state.record(
            "input_refused",
            f"viewer: {widget} value {shown} refused, nothing changed; {allowed}",
            {"widget": widget},
        )
