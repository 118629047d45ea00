"""Baselines of the paper's comparison (section V, Table I), used only by ``hybrid-planner bench compare``.

- :mod:`benchmarks.baselines.trac_ik`: Trac-IK (pytracik) to the goal position with the start
  orientation, seeded with the start configuration, obstacles ignored;
- :mod:`benchmarks.baselines.sampling`: PRM* and RRT* (ompl) in joint space with our collision
  model, to goal configurations taken from the database.

Both wrap optional dependencies (the ``bench`` extra). Nothing here imports them at import
time: :func:`missing_dependency` says whether a baseline can run, and the baselines raise
:class:`BaselineUnavailable` (with the install hint) when it cannot.

The metrics every method is scored with live here so that they are literally the same
function for OMRM, Trac-IK and the planners.
"""

from __future__ import annotations

import importlib

import numpy as np

from planner.errors import PlannerError

INSTALL_HINT = "pip install 'hybrid-planner[bench]'"

# import name -> distribution name on PyPI
DEPENDENCIES: dict[str, str] = {"trac_ik": "pytracik", "ompl": "ompl"}


class BaselineUnavailable(PlannerError):
    """An optional dependency of a baseline is missing; the message says how to install it."""


def missing_dependency(module: str) -> str | None:
    """None when ``module`` imports, else a one-line reason with the install hint.

    Args:
        module: an import name of :data:`DEPENDENCIES` (``"trac_ik"`` or ``"ompl"``).
    """
    dist = DEPENDENCIES.get(module, module)
    try:
        importlib.import_module(module)
    except ImportError as exc:  # ModuleNotFoundError, or a broken wheel (missing shared library)
        return f"{dist} is not installed ({exc}); install it with: {INSTALL_HINT}"
    return None


def require(module: str) -> None:
    """Raise :class:`BaselineUnavailable` when ``module`` does not import."""
    reason = missing_dependency(module)
    if reason is not None:
        raise BaselineUnavailable(reason)


def joint_change(q_start: object, q_final: object) -> float:
    """The joint change effort of Table I [rad]: mean over the six joints of |theta_final - theta_start|.

    Angles are compared as they are (no wrapping): a joint that turns by 2 pi has moved 2 pi.

    Args:
        q_start: (6,) [rad] start configuration.
        q_final: (6,) [rad] the configuration the method ends in.
    """
    a = np.asarray(q_start, dtype=np.float64).reshape(-1)
    b = np.asarray(q_final, dtype=np.float64).reshape(-1)
    if a.shape != b.shape or a.size == 0:
        raise ValueError(f"q_start and q_final must have the same shape (n,), got {a.shape} and {b.shape}")
    return float(np.mean(np.abs(b - a)))


def path_length(path: object) -> float:
    """Joint-space length [rad] of a path (M, 6): the sum of the Euclidean lengths of its segments."""
    P = np.asarray(path, dtype=np.float64)
    if P.ndim != 2 or P.shape[0] < 1:
        raise ValueError(f"path must have shape (M, n) with M >= 1, got {P.shape}")
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())


__all__ = [
    "DEPENDENCIES",
    "INSTALL_HINT",
    "BaselineUnavailable",
    "joint_change",
    "missing_dependency",
    "path_length",
    "require",
]
