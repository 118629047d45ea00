"""The step-by-step hybrid planner of the paper's section II (eq. 4a-4d).

Per planning step k: obstacles O^T_k -> A* waypoint x_k -> theta_k by the Jacobian
pseudo-inverse step of eq. 5 from theta_{k-1} -> whole-body check with the safety distance
-> OMRM if it collides -> the sampling-based fallback if OMRM fails -> hold still if
everything fails.

The planner runs at the control rate: :meth:`Session.step` is one control tick. It moves the
arm towards the current joint target at bounded joint and tool speed, and checks every
tick's motion against the newest obstacles before it is executed; a motion that is not free
is never commanded (the arm holds and says why). The same loop serves the online service
(one call per control tick with the newest world) and the batch :meth:`HybridPlanner.plan`
over a scenario.

Modules: :mod:`~planner.hybrid.options` (options, events, results),
:mod:`~planner.hybrid.planner` (:class:`HybridPlanner`), :mod:`~planner.hybrid.session`
(:class:`Session`, one control tick per :meth:`Session.step`).
"""

from __future__ import annotations

from .options import MODES, HybridOptions
from .planner import HybridPlanner
from .results import EVENT_KINDS, Event, PlanResult, StepResult
from .session import Session

__all__ = [
    "EVENT_KINDS",
    "MODES",
    "Event",
    "HybridOptions",
    "HybridPlanner",
    "PlanResult",
    "Session",
    "StepResult",
]
