"""The A* grid: its placement and resolution (:class:`GridSpec`), cell indices and centres."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from planner.errors import InvalidInput

from .checks import _points

MAX_CELLS = 50_000_000


def _default_origin() -> np.ndarray:
    return np.array([-0.1, -0.4, 0.0])


@dataclass(frozen=True, eq=False)
class GridSpec:
    """Placement and resolution of the A* grid (the paper: a 1 m cube of 0.02 m cells).

    Attributes:
        origin: (3,) [m] min corner of the grid in the robot base frame (any array-like).
        cell: edge length of a cubic cell [m].
        shape: (nx, ny, nz) number of cells along x, y, z.
    """

    origin: np.ndarray = field(default_factory=_default_origin)
    cell: float = 0.02
    shape: tuple[int, int, int] = (50, 50, 50)

    def __post_init__(self) -> None:
        origin = np.asarray(self.origin, dtype=float).reshape(-1)
        if origin.shape != (3,) or not np.all(np.isfinite(origin)):
            raise InvalidInput(f"GridSpec origin must be 3 finite numbers [m], got {self.origin!r}")
        origin.setflags(write=False)
        cell = float(self.cell)
        if not math.isfinite(cell) or cell <= 0.0:
            raise InvalidInput(f"GridSpec cell must be a finite length > 0 [m], got {self.cell!r}")
        shape = tuple(int(n) for n in self.shape)
        if len(shape) != 3 or min(shape) < 1 or shape != tuple(self.shape):
            raise InvalidInput(f"GridSpec shape must be 3 integers >= 1, got {self.shape!r}")
        if math.prod(shape) > MAX_CELLS:
            raise InvalidInput(f"GridSpec shape {shape} has more than {MAX_CELLS} cells")
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "cell", cell)
        object.__setattr__(self, "shape", shape)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GridSpec):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def _key(self) -> tuple:
        return (tuple(self.origin.tolist()), self.cell, self.shape)

    @classmethod
    def covering(cls, lower: np.ndarray, upper: np.ndarray, cell: float) -> GridSpec:
        """The smallest grid of ``cell`` [m] cells with faces on multiples of ``cell`` that holds the box.

        Every point p with ``lower <= p <= upper`` (both faces included) lies in the grid; cells
        sit on the base frame's lattice of ``cell``, so grids of one cell size share their cells.

        Args:
            lower: (3,) [m] min corner of the box, base frame.
            upper: (3,) [m] max corner, ``upper >= lower``.
            cell: edge length of a cubic cell [m] > 0.

        Raises:
            InvalidInput: non-finite corners, ``upper < lower``, a bad cell or more than :data:`MAX_CELLS` cells.
        """
        lo, hi = _points("lower", lower)[0], _points("upper", upper)[0]
        size = float(cell)
        if not math.isfinite(size) or size <= 0.0:
            raise InvalidInput(f"GridSpec cell must be a finite length > 0 [m], got {cell!r}")
        if np.any(hi < lo):
            raise InvalidInput(f"upper {hi.tolist()} must not lie below lower {lo.tolist()} [m]")
        i_lo = np.floor(lo / size + 1e-9).astype(np.int64)  # a corner on the lattice stays put
        i_lo -= np.floor((lo - i_lo * size) / size).astype(np.int64) < 0  # ... unless rounding leaves it out
        i_hi = np.floor(hi / size + 1e-9).astype(np.int64) + 1  # the max face is excluded: one cell beyond
        i_hi += np.floor((hi - i_lo * size) / size).astype(np.int64) >= i_hi - i_lo
        nx, ny, nz = (int(n) for n in i_hi - i_lo)
        return cls(origin=i_lo * size, cell=size, shape=(nx, ny, nz))

    def holds(self, other: GridSpec, tol: float = 1e-9) -> bool:
        """Whether ``other``'s box lies inside this grid's box (to ``tol`` [m])."""
        return bool(np.all(other.origin >= self.origin - tol) and np.all(other.upper <= self.upper + tol))

    @property
    def upper(self) -> np.ndarray:
        """(3,) [m] max corner of the grid."""
        return self.origin + self.cell * np.asarray(self.shape)

    def describe(self) -> str:
        """The grid bounds in words, for error messages."""
        lo, hi = self.origin, self.upper
        axes = ", ".join(f"{a} in [{lo[i]:.3f}, {hi[i]:.3f})" for i, a in enumerate("xyz"))
        return f"{axes} m ({self.shape[0]}x{self.shape[1]}x{self.shape[2]} cells of {self.cell} m)"

    def index_of(self, points: np.ndarray) -> np.ndarray:
        """Index of the cell holding each point (outside points give out-of-range indices).

        Args:
            points: (M, 3) or (3,) [m] in the base frame.

        Returns:
            (M, 3) or (3,) int64 cell indices ``floor((p - origin) / cell)``.
        """
        P = _points("points", points)
        idx = np.floor((P - self.origin) / self.cell).astype(np.int64)
        return idx.reshape(np.shape(points)) if np.ndim(points) == 1 else idx

    def center_of(self, idx: np.ndarray) -> np.ndarray:
        """Centre of each cell.

        Args:
            idx: (M, 3) or (3,) integer cell indices.

        Returns:
            (M, 3) or (3,) [m] cell centres ``origin + (idx + 0.5) * cell``.
        """
        arr = np.asarray(idx)
        if arr.shape[-1:] != (3,) or arr.ndim > 2 or not np.issubdtype(arr.dtype, np.integer):
            raise InvalidInput(f"idx must be an integer array of shape (M, 3) or (3,), got {arr!r}")
        return self.origin + (arr + 0.5) * self.cell

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Whether each point lies in the grid (min faces included, max faces excluded).

        Args:
            points: (M, 3) or (3,) [m].

        Returns:
            (M,) bool, or a bool scalar array for a (3,) input.
        """
        idx = self.index_of(points)
        return np.all((idx >= 0) & (idx < np.asarray(self.shape)), axis=-1)


def _grid(value: object) -> GridSpec:
    if not isinstance(value, GridSpec):
        raise InvalidInput(f"grid must be a GridSpec, got {type(value).__name__}")
    return value
