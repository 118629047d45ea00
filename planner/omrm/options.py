"""OMRM's options, its result and what it needs from a configuration database (see :mod:`planner.omrm`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np

from planner.collision import check_safety
from planner.errors import InvalidInput, NoCollisionFreeCandidate, UnreachableTarget
from planner.robot import RobotModel

STAGES = ("lookup", "rmse", "rank", "collision", "refine", "transition", "total")
PRECISION_M = 1e-3  # [m] a refined answer's tool position error is below this
CLOSE_GOAL_M = 2.5e-4  # [m] the clearance goal of the second refinement pass (the first: GOAL_M, 1 mm)

# Why a search found no answer (OMRMResult.failure).
UNREACHABLE = "unreachable"  # the database has no candidate for the target
NONE_FREE = "none_free"  # every candidate collides, lies outside the cone or needs a colliding transition
BUDGET = "budget"  # a latency bound (max_transitions, transition_budget, screen_budget) ended the search
FAILURES = (UNREACHABLE, NONE_FREE, BUDGET)
COMPLETE_BUDGET_MS = 250.0  # [ms] the default hard bound of OMRMOptions.complete()


class CandidateSource(Protocol):
    """What OMRM needs from a configuration database (see planner.database)."""

    @property
    def robot(self) -> RobotModel: ...

    def query(self, position: object) -> Any: ...


def _positive_int_or_none(name: str, value: object, minimum: int) -> None:
    if value is not None and (not isinstance(value, int | np.integer) or value < minimum):
        raise InvalidInput(f"{name} must be None or an integer >= {minimum}, got {value!r}")


@dataclass(frozen=True)
class OMRMOptions:
    """Options of :func:`reconfigure` (all validated on construction).

    Attributes:
        safety_distance: d_s [m] >= 0; a capsule closer than this to an obstacle collides.
        refine: collision-aware refinement of the picked candidate's tool position.
        transition_check: check the joint motion from the current configuration.
        cone_axis: (3,) direction in the base frame, or None for no orientation cone.
        cone_angle_rad: half angle [rad] in [0, pi] of the cone about ``cone_axis``.
        batch: how many ranks the first (fused RMSE) pass selects; the rest of the ranking
            is bucketed when the walk goes past them.
        refine_tol_m: refinement stops below this tool position error [m].
        refine_iters: at most this many refinement steps.
        refine_damping: damping lambda [m] of the least-squares steps.
        refine_lookahead: when a collision-free candidate (with a free transition) cannot
            be refined below 1 mm, at most this many further collision-free candidates are
            tried before it is returned unrefined (``refined=False``).
        max_step_m: largest motion [m] of any capsule point between transition checks.
        verify_start: raise StartInCollision when the current configuration collides.
        max_transitions: give up (ok=False, "use the fallback planner") after this many
            collision-free candidates whose direct transition collides (None: no limit). A
            candidate whose straight joint motion sweeps through the obstacle is usually
            followed by ones that need even larger motions; this bounds the latency.
        transition_budget: give up once the transition walks of one query have spent this
            many samples (layer (a) samples; one decided by FCL counts
            ``planner.collision.FCL_SAMPLE_COST``); None: no limit.
        screen_budget: give up after screening this many ranked candidates (None: all C).
        coarse_samples: evenly spread samples of a candidate's transition checked before
            anything else is done with it (refinement, the full walk): a candidate whose
            transition certainly collides at one of them is skipped at once.
        via_unrefined: when the straight motion to a refined configuration collides, pass
            through the unrefined candidate instead (the motion to it and the small
            refinement motion after it both checked); the answer then carries ``via``.
        require_refined: skip candidates that cannot be refined below 1 mm (with a free
            end and transition) instead of ever returning one unrefined.
        hard_budget_ms: wall time [ms] after which the search ends with ``failure="budget"``
            (checked before each collision-free candidate is considered); None: no limit.
        minimize_joint_change: after the search has its answer, lower its RMSE to the current
            configuration along the answer's self-motion manifold (the 3-dimensional null
            space of the tool-position task, :func:`planner.refine.minimize_joint_change`);
            the moved configuration is kept only if it passes every check an answer passes
            (position, limits, |det J|, layer (a) and FCL, cone, transition) with a lower RMSE.
            It moves the answer off the database's grid, as the refinement does: with
            ``refine=False`` it does not run.
        fcl_all_pairs: ask FCL about every capsule-obstacle pair of every candidate layer
            (a) does not prove colliding, not only the pairs it left open. Same answers
            (FCL's GJK distance is never below the true one, and a proved pair has
            lb >= d_s + 10 um); slower.
    """

    safety_distance: float = 0.02
    refine: bool = True
    transition_check: bool = True
    cone_axis: tuple[float, float, float] | None = None
    cone_angle_rad: float | None = None
    batch: int = 16
    refine_tol_m: float = 1e-4
    refine_iters: int = 20
    refine_damping: float = 1e-3
    refine_lookahead: int = 4
    max_step_m: float = 0.01
    verify_start: bool = False
    max_transitions: int | None = 16
    transition_budget: int | None = 4000
    screen_budget: int | None = None
    coarse_samples: int = 12
    fcl_all_pairs: bool = False
    via_unrefined: bool = True
    require_refined: bool = False
    hard_budget_ms: float | None = None
    minimize_joint_change: bool = False

    def complete(self, hard_budget_ms: float = COMPLETE_BUDGET_MS) -> OMRMOptions:
        """These options without the soft latency bounds, within one hard wall-time bound.

        ``max_transitions``, ``transition_budget`` and ``screen_budget`` are lifted, so the
        search ends "none free" only after every candidate is shown colliding at its end or
        in its transition; ``hard_budget_ms`` [ms] > 0 still ends it (``failure="budget"``).
        ``minimize_joint_change`` is switched on.
        """
        return replace(
            self,
            max_transitions=None,
            transition_budget=None,
            screen_budget=None,
            hard_budget_ms=hard_budget_ms,
            minimize_joint_change=True,
        )

    def __post_init__(self) -> None:
        object.__setattr__(self, "safety_distance", check_safety(self.safety_distance))
        if not isinstance(self.batch, int | np.integer) or self.batch < 1:
            raise InvalidInput(f"batch must be an integer >= 1, got {self.batch!r}")
        if (self.cone_axis is None) != (self.cone_angle_rad is None):
            raise InvalidInput("cone_axis and cone_angle_rad must be given together (or neither)")
        if self.cone_axis is not None:
            axis = np.asarray(self.cone_axis, dtype=float).reshape(-1)
            if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-9:
                raise InvalidInput(f"cone_axis must be a finite non-zero 3-vector, got {self.cone_axis!r}")
            object.__setattr__(self, "cone_axis", tuple(float(v) for v in axis / np.linalg.norm(axis)))
            angle = float(self.cone_angle_rad)  # type: ignore[arg-type]
            if not math.isfinite(angle) or not 0.0 <= angle <= math.pi:
                raise InvalidInput(f"cone_angle_rad must be in [0, pi], got {self.cone_angle_rad!r}")
            object.__setattr__(self, "cone_angle_rad", angle)
        for name in ("refine_tol_m", "refine_damping", "max_step_m"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v <= 0.0:
                raise InvalidInput(f"{name} must be a finite number > 0, got {getattr(self, name)!r}")
        _positive_int_or_none("max_transitions", self.max_transitions, 0)
        if self.hard_budget_ms is not None:
            ms = float(self.hard_budget_ms)
            if not math.isfinite(ms) or ms <= 0.0:
                raise InvalidInput(
                    f"hard_budget_ms must be None or a finite number > 0 [ms], got {self.hard_budget_ms!r}"
                )
        _positive_int_or_none("transition_budget", self.transition_budget, 1)
        _positive_int_or_none("screen_budget", self.screen_budget, 1)
        if not isinstance(self.coarse_samples, int | np.integer) or self.coarse_samples < 1:
            raise InvalidInput(f"coarse_samples must be an integer >= 1, got {self.coarse_samples!r}")
        if self.require_refined and not self.refine:
            raise InvalidInput("require_refined needs refine=True")
        for name in ("refine_iters", "refine_lookahead"):
            v = getattr(self, name)
            if not isinstance(v, int | np.integer) or v < 0:
                raise InvalidInput(f"{name} must be an integer >= 0, got {v!r}")


_DEFAULT_OPTIONS = OMRMOptions()


@dataclass(frozen=True, eq=False)
class OMRMResult:
    """Outcome of one reconfiguration; ``ok=False`` means no alternative configuration.

    Attributes:
        ok: a configuration was found.
        q: (6,) [rad] the configuration theta*_k, or None.
        joint_change_rmse: RMSE [rad] over the six joints between ``q`` and the current one.
        joint_change_mean_abs: mean absolute joint change [rad].
        position_error: |F(q) - target| [m].
        candidates: C, the number of database candidates for the target.
        checked: how many ranked candidates were screened (the answer included).
        timings_ms: per stage (lookup, rmse, rank, collision, refine, transition, total) [ms].
        target: (3,) [m] the target x_k the search was asked for, base frame (read-only).
        reason: why ``ok`` is False (None otherwise).
        rank: 0-based position of the answer in the RMSE ranking, or None.
        refined: the answer is refined (error < ``PRECISION_M``). False with refinement on
            means the last resort: no candidate tried could be refined.
        fcl_checks: configurations FCL was asked about (transition samples included).
        transitions_skipped: FCL-free candidates skipped because their transition collides.
        transition_samples: transition walk work spent (see ``OMRMOptions.transition_budget``).
        via: (6,) [rad] a configuration the motion passes through: the transition is
            current -> ``via`` -> ``q``, each straight joint motion checked (the straight
            motion current -> ``q`` collides). None: straight to ``q``.
        free_at_end: ranked candidates found free at their end (screen and FCL).
        transitions_checked: free candidates whose transition got a verdict (free or colliding).
        transitions_free: of those, the ones whose transition is free.
        singular_rejected: configurations (refined or not) dropped because |det J| of the
            flange Jacobian is below ``robot.singularity_det_min``.
        minimized: the answer was moved along its self-motion manifold to a lower RMSE
            (``OMRMOptions.minimize_joint_change``).
        fallback_tried: the fallback planner was asked after this search (set by its caller).
        failure: None when ``ok``; otherwise one of :data:`FAILURES`: ``"unreachable"`` (the
            database has no candidate for the target), ``"none_free"`` (every candidate
            collides, none lies in the orientation cone, or none has a free transition) or
            ``"budget"`` (a latency bound ended the search).
    """

    ok: bool
    q: np.ndarray | None
    joint_change_rmse: float
    joint_change_mean_abs: float
    position_error: float
    candidates: int
    checked: int
    timings_ms: dict[str, float]
    target: np.ndarray
    reason: str | None = None
    rank: int | None = None
    refined: bool = False
    fcl_checks: int = 0
    transitions_skipped: int = 0
    transition_samples: int = 0
    via: np.ndarray | None = None
    failure: str | None = None
    free_at_end: int = 0
    transitions_checked: int = 0
    transitions_free: int = 0
    singular_rejected: int = 0
    minimized: bool = False
    fallback_tried: bool = False

    def counts(self) -> dict[str, object]:
        """What the search examined: the failure kind and its counters (the 409 body's ``search``)."""
        return {
            "failure": self.failure,
            "candidates": self.candidates,
            "checked": self.checked,
            "free_at_end": self.free_at_end,
            "transitions_checked": self.transitions_checked,
            "transitions_free": self.transitions_free,
            "fallback_tried": self.fallback_tried,
        }

    def raise_for_failure(self) -> None:
        """Do nothing when ``ok``; otherwise raise the planner error of :attr:`failure`.

        Raises:
            UnreachableTarget: ``failure == "unreachable"``.
            NoCollisionFreeCandidate: any other failure (no free candidate, or a bound ended
                the search), carrying :meth:`counts`.
        """
        if self.failure is None:
            return
        if self.failure == UNREACHABLE:
            raise UnreachableTarget(f"position {self.target.tolist()} m: {self.reason}")
        raise NoCollisionFreeCandidate(
            f"{self.reason} ({self.checked} of {self.candidates} candidates examined)", self.counts()
        )
