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

Modules, upstream first: :mod:`~planner.hybrid.workspace` (:func:`workspace_grid`, a robot's A* grid),
:mod:`~planner.hybrid.options` (:class:`HybridOptions`),
:mod:`~planner.hybrid.results` (the one :class:`Event` type, tick and run results),
:mod:`~planner.hybrid.context` (:class:`PlanningContext`, what a session reads),
:mod:`~planner.hybrid.tracking` (the eq. 5 step, bounded-speed motion, motion checks),
:mod:`~planner.hybrid.ahead` (reconfiguring towards a waypoint ahead),
:mod:`~planner.hybrid.policy` (eq. 5 step, OMRM, fallback or hold; the adaptive hysteresis),
:mod:`~planner.hybrid.monitor` (the adaptive mode's separation monitoring),
:mod:`~planner.hybrid.session` (:class:`Session`, one control tick per :meth:`Session.step`),
:mod:`~planner.hybrid.planner` (:class:`HybridPlanner`: queries, request checks, sessions, plans).
"""

from __future__ import annotations

from .context import PlanningContext
from .options import MODES, HybridOptions
from .planner import HybridPlanner
from .results import EVENT_KINDS, Event, PlanResult, StepResult
from .session import Session
from .workspace import workspace_grid

__all__ = [
    "EVENT_KINDS",
    "MODES",
    "Event",
    "HybridOptions",
    "HybridPlanner",
    "PlanResult",
    "PlanningContext",
    "Session",
    "StepResult",
    "workspace_grid",
]
