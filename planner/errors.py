"""One exception tree for the planner.

Every message says what was wrong and what would have been allowed. ``server/`` maps
these classes to HTTP statuses in one place (``server/errors.py``).
"""

from __future__ import annotations


class PlannerError(Exception):
    """Root of every error the planner raises on purpose."""


class InvalidInput(PlannerError, ValueError):
    """An argument has the wrong shape, a non-finite value or is out of its range."""


class RobotModelError(PlannerError):
    """A robot could not be loaded (unknown name, broken URDF or settings)."""


class UnknownRobot(RobotModelError):
    """No robot folder of that name exists (the message lists the available robots)."""


class DatabaseError(PlannerError):
    """A configuration database is missing, corrupt, or was built for other settings."""


class DatabaseMismatch(DatabaseError):
    """A database file's header does not match the robot or the requested settings."""


class InvalidObstacle(InvalidInput):
    """An obstacle has a non-positive size, a NaN pose or an unknown kind."""


class UnreachableTarget(PlannerError):
    """No stored configuration reaches the requested tool position."""


class NoCollisionFreeCandidate(PlannerError):
    """OMRM found candidates, but none of them is free of collision (or a bound ended the search).

    ``counts``: what the search examined (``OMRMResult.counts``), or an empty dict.
    """

    def __init__(self, message: str, counts: dict[str, object] | None = None):
        super().__init__(message)
        self.counts = dict(counts or {})


class StartInCollision(PlannerError):
    """The current configuration already collides (or is closer than the safety distance)."""


class NoPath(PlannerError):
    """A* found no free path between start and goal on the grid."""


class OutsideGrid(InvalidInput):
    """A start or goal lies outside the A* grid or inside an inflated obstacle."""


class FallbackFailed(PlannerError):
    """The sampling-based fallback planner found no joint-space path in its time budget."""


class ScenarioError(InvalidInput):
    """A scenario file is missing or does not match the scenario schema."""


class UnknownScenario(ScenarioError, LookupError):
    """A name that is not one of the shipped scenarios (the message lists the shipped names)."""


def check_finite(name: str, value: object) -> None:
    """Raise :class:`InvalidInput` naming ``name`` when ``value`` holds NaN or inf."""
    import numpy as np

    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{name} must be finite (no NaN or inf); got {arr.tolist()!r}")
