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
    """A start or goal A* cannot search from: the base of :class:`OutsideWorkspace` and :class:`InObstacle`.

    Raised as itself only by the cell-index entry point (``planner.astar.astar``) for an index
    outside the grid; every position [m] raises one of the two subclasses.
    """

    def body_fields(self) -> dict[str, object]:
        """JSON-ready fields the service adds to the error body (none here)."""
        return {}


def _rounded(p: object) -> list[float] | None:
    import numpy as np

    return None if p is None else [round(float(v), 4) for v in np.asarray(p, dtype=float).reshape(-1)]


class OutsideWorkspace(OutsideGrid):
    """A start or goal position outside the planning workspace (the A* grid's box).

    Attributes:
        name: which position (``start_m``, ``goal_m``, ...).
        point: (3,) [m] the position, base frame.
        lower, upper: (3,) [m] the min and max corner of the workspace (max faces excluded).
    """

    def __init__(self, name: str, point: object, lower: object, upper: object, note: str = ""):
        import numpy as np

        self.name = name
        self.point, self.lower, self.upper = (
            np.asarray(v, dtype=float).copy() for v in (point, lower, upper)
        )
        axes = ", ".join(f"{a} in [{self.lower[i]:.3f}, {self.upper[i]:.3f})" for i, a in enumerate("xyz"))
        super().__init__(f"{name} {_rounded(self.point)} m is outside the planning workspace: {axes} m{note}")

    def body_fields(self) -> dict[str, object]:
        return {
            "point": _rounded(self.point),
            "workspace": {"lower": _rounded(self.lower), "upper": _rounded(self.upper)},
        }


class InObstacle(OutsideGrid):
    """A start or goal in an occupied cell of the A* grid (within the inflation of an obstacle).

    Attributes:
        name: which position or cell (``start_m``, ``goal_idx``, ...).
        point: (3,) [m] the position, or None when the caller gave a cell index.
        cell: (3,) int the occupied cell's index.
        nearest_free: (3,) [m] centre of the nearest free cell, or None (none is free, or no metres known).
        nearest_cell: (3,) int index of that cell, or None when the grid has no free cell.
    """

    def __init__(
        self,
        name: str,
        point: object | None,
        cell: object,
        nearest_cell: object | None,
        nearest_free: object | None,
        note: str = "",
    ):
        import numpy as np

        self.name = name
        self.point = None if point is None else np.asarray(point, dtype=float).copy()
        self.cell = np.asarray(cell, dtype=np.int64).copy()
        self.nearest_cell = None if nearest_cell is None else np.asarray(nearest_cell, dtype=np.int64).copy()
        self.nearest_free = None if nearest_free is None else np.asarray(nearest_free, dtype=float).copy()
        where = (
            f"{name} {self.cell.tolist()} is an occupied cell"
            if point is None
            else f"{name} {_rounded(self.point)} m lies in occupied cell {self.cell.tolist()} (an inflated obstacle)"
        )
        if self.nearest_cell is None:
            hint = "the grid has no free cell"
        elif self.nearest_free is None:
            hint = f"nearest free cell: {self.nearest_cell.tolist()}"
        else:
            hint = f"nearest free cell centre: {_rounded(self.nearest_free)} m"
        super().__init__(f"{where}; {hint}{note}")

    def body_fields(self) -> dict[str, object]:
        return {
            "point": _rounded(self.point),
            "cell": self.cell.tolist(),
            "nearest_free": _rounded(self.nearest_free),
        }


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
