"""The adaptive mode's per-tick separation monitoring (:mod:`planner.safety.adaptive`).

One :class:`SeparationMonitor` per adaptive session: each tick it turns the sensed world into
the world the motion checks use (obstacles grown by the required separation and predicted
ahead), remembers each obstacle's recent requirement, and says how much of a tick's motion
the speed limit allows.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planner import collision
from planner.obstacles import Obstacle
from planner.safety import adaptive

from .context import PlanningContext


class SeparationMonitor:
    """Speed and separation monitoring for one session.

    Invariant: ``held[id]`` lists the (t [s], S_static [m]) of obstacle ``id`` over the last
    ``adaptive.hold_s`` seconds of the ticks that saw it, so a requirement does not drop while
    an obstacle pauses.
    """

    def __init__(self, context: PlanningContext) -> None:
        options = context.options
        self.context = context
        self.separation = adaptive.separation_params(context.robot, options.adaptive, options.safety_distance)
        self.held: dict[str, list[tuple[float, float]]] = {}

    def assess(self, q: np.ndarray, world: collision.ObstacleSet, dt: float, t: float) -> adaptive.SafetyView:
        """The safety view of the world for the arm at ``q`` (6,) [rad], at time ``t`` [s] of a
        tick of ``dt`` [s]; records this tick's requirements."""
        options = self.context.options
        current = list(world.obstacles)
        view = adaptive.assess(
            self.context.robot,
            q,
            current,
            self.separation,
            options.adaptive,
            safety_distance=options.safety_distance,
            dt=dt,
            floor=self._held_floor(current, t),
        )
        self._hold_requirements(current, view.required_static, t)
        return view

    def speed_scale(self, q: np.ndarray, q_next: np.ndarray, dt: float, view: adaptive.SafetyView) -> float:
        """Fraction of the tick's motion ``q`` -> ``q_next`` (6,) [rad] the speed limit allows
        (the directed speed towards each person, :func:`planner.safety.adaptive.speed_scale`)."""
        return adaptive.speed_scale(self.context.robot, view, q, (q_next - q) / dt, self.separation, dt)

    def _held_floor(self, obstacles: Sequence[Obstacle], t: float) -> list[float]:
        """Each obstacle's largest S_static over the last ``hold_s`` before ``t`` [m] (0 when new)."""
        horizon = t - self.context.options.adaptive.hold_s
        out = []
        for ob in obstacles:
            past = [v for seen, v in self.held.get(ob.id, ()) if seen > horizon]
            out.append(max(past, default=0.0))
        return out

    def _hold_requirements(self, obstacles: Sequence[Obstacle], required: np.ndarray, t: float) -> None:
        """Keep each obstacle's requirements of the last ``hold_s`` and add this tick's ``required`` (N,) [m]."""
        horizon = t - self.context.options.adaptive.hold_s
        held = {}
        for ob, s in zip(obstacles, required.tolist(), strict=True):
            held[ob.id] = [(seen, v) for seen, v in self.held.get(ob.id, ()) if seen > horizon] + [(t, s)]
        self.held = held
