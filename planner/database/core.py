"""The configuration database object: the theta1 = 0 sweep binned by (rho, z), and its queries.

Contract (as in the paper): joints 1..5 on a grid of step eta over [-180 deg, 180 deg), the
sixth joint left out (held at 0; it does not move a tool point on the flange axis), tolerance
zeta. For a desired tool position x, :meth:`ConfigurationDatabase.query` returns every stored
configuration theta with ||F(theta) - x|| <= zeta.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np

from planner.errors import DatabaseError, InvalidInput
from planner.kinematics.factored import SweepTables
from planner.robot import RobotModel

from .fileformat import write_file
from .header import DatabaseHeader
from .query import (
    ROUNDING_SLACK_M,
    SEARCH_SLACK_M,
    Candidates,
    _empty,
    _Joints,
    _joints_kernel,
    _query_kernel,
)


class ConfigurationDatabase:
    """An immutable configuration database: the theta1 = 0 sweep binned by (rho, z).

    Build one with :func:`build_database`, load a saved one with :func:`load_database` or
    :func:`ensure_database`, query it with :meth:`query`. Arrays are read-only (memory-mapped
    when loaded from a file).
    """

    def __init__(
        self,
        robot: RobotModel,
        header: DatabaseHeader,
        tables: SweepTables,
        configs: np.ndarray,
        sub_start: np.ndarray,
        offsets: np.ndarray,
        psi: np.ndarray,
        path: Path | None = None,
    ) -> None:
        N = header.configurations
        n_sub = header.n_rho * header.n_z * header.subcells**2
        if configs.dtype != np.uint8 or configs.shape != (N, 4) or not configs.flags.c_contiguous:
            raise DatabaseError(
                f"configs must be C-contiguous ({N}, 4) uint8; got {configs.shape} {configs.dtype}"
            )
        if sub_start.dtype != np.int64 or sub_start.shape != (n_sub + 1,):
            raise DatabaseError(f"sub-cell offsets must be ({n_sub + 1},) int64; got {sub_start.shape}")
        if offsets.dtype != np.int32 or offsets.shape != (2, N) or not offsets.flags.c_contiguous:
            raise DatabaseError(
                f"offsets must be C-contiguous (2, {N}) int32; got {offsets.shape} {offsets.dtype}"
            )
        if psi.dtype != np.float64 or psi.shape != (N,):
            raise DatabaseError(f"psi must be ({N},) float64; got {psi.shape} {psi.dtype}")
        self._robot = robot
        self._header = header
        self._tables = tables
        self._configs = configs
        self._words = configs.view(np.dtype("<u4")).reshape(N)  # the four indices as one word
        self._sub_start = sub_start
        self._offsets = offsets
        self._psi = psi
        self._path = path
        self._fine = header.cell_m / header.subcells
        self._grid = -np.pi + np.arange(tables.n) * tables.step_rad  # as grid_angles()
        self._grid.setflags(write=False)
        self._grid_cos_sin = np.ascontiguousarray(np.stack([np.cos(self._grid), np.sin(self._grid)]))
        self._grid_cos_sin.setflags(write=False)
        self._margin = 2.0 * header.position_error_m + ROUNDING_SLACK_M
        h, t, zeta = header, tables, header.cell_m
        self._reach = (h.rho_max_m + zeta, h.z_min_m - zeta, h.z_max_m + zeta, zeta)  # stored extents + zeta
        self._kernel_args = (
            self._words, offsets, psi, sub_start, t.A, t.b, t.n, self._fine, h.subcells, h.z0_m,
            h.n_rho, h.n_z, zeta, h.position_quantum_m,
        )  # fmt: skip

    @property
    def robot(self) -> RobotModel:
        return self._robot

    @property
    def header(self) -> DatabaseHeader:
        return self._header

    @property
    def tables(self) -> SweepTables:
        """The (theta2, theta3) and (theta4, theta5) tables the stored offsets and azimuths were computed from."""
        return self._tables

    @property
    def configs(self) -> np.ndarray:
        """Stored configurations (N, 4) uint8: grid indices of joints 2..5, sorted by sub-cell."""
        return self._configs

    @property
    def offsets(self) -> np.ndarray:
        """(2, N) int32: each configuration's tool-point rho (row 0) and z (row 1) at theta1 = 0, as
        offsets from its zeta cell's centre in units of ``header.position_quantum_m`` (zeta / 2^32).

        See :meth:`tool_rho_z` for the positions in metres.
        """
        return self._offsets

    @property
    def psi(self) -> np.ndarray:
        """(N,) [rad]: each configuration's tool-point azimuth atan2(py, px) at theta1 = 0."""
        return self._psi

    @property
    def error_bound(self) -> float:
        """Bound [m] on |reported error - float64 error| of a candidate (twice the stored position error, plus rounding)."""
        return self._margin

    def tool_rho_z(self, index: np.ndarray | None = None) -> np.ndarray:
        """Stored tool-point (rho, z) (N, 2) [m] at theta1 = 0 (all, or ``configs[index]``), from :attr:`offsets`."""
        h = self._header
        k = np.arange(len(self)) if index is None else np.asarray(index, dtype=np.int64)
        cell = np.searchsorted(self._sub_start, k, side="right") - 1
        cell //= h.subcells**2
        out = self._offsets[:, k].T.astype(np.float64) * h.position_quantum_m
        out[:, 0] += (cell // h.n_z + 0.5) * h.cell_m
        out[:, 1] += h.z0_m + (cell % h.n_z + 0.5) * h.cell_m
        return out

    @property
    def sub_start(self) -> np.ndarray:
        """(n_rho * n_z * S^2 + 1,) int64: sub-cell j holds ``configs[sub_start[j]:sub_start[j + 1]]``."""
        return self._sub_start

    @property
    def cell_start(self) -> np.ndarray:
        """(n_rho * n_z + 1,) int64: zeta cell c (= ir * n_z + iz) holds ``configs[cell_start[c]:cell_start[c + 1]]``."""
        return self._sub_start[:: self._header.subcells**2]

    @property
    def path(self) -> Path | None:
        return self._path

    @property
    def step_rad(self) -> float:
        return self._tables.step_rad

    @property
    def tolerance(self) -> float:
        """zeta [m]."""
        return self._header.cell_m

    def __len__(self) -> int:
        return int(self._configs.shape[0])

    def nbytes(self) -> int:
        """Bytes of the arrays (configurations, offsets, azimuths, sub-cell starts, the two tables)."""
        t = self._tables
        return int(
            self._configs.nbytes + self._offsets.nbytes + self._psi.nbytes + self._sub_start.nbytes
            + t.A.nbytes + t.b.nbytes
        )  # fmt: skip

    def info(self) -> dict:
        """JSON-ready summary: robot, step_deg, cell_m, configurations, cells, bytes, build_s, pruned, path, ..."""
        h = self._header
        size = self._path.stat().st_size if self._path is not None and self._path.exists() else self.nbytes()
        return {
            "robot": h.robot,
            "kinematics_hash": h.kinematics_hash,
            "step_deg": h.step_deg,
            "cell_m": h.cell_m,
            "tool_offset_m": h.tool_offset_m,
            "configurations": h.configurations,
            "swept": h.swept,
            "cells": h.cells_nonempty,
            "grid": {"n_rho": h.n_rho, "n_z": h.n_z, "z0_m": h.z0_m, "subcells": h.subcells},
            "bytes": int(size),
            "build_s": h.build_s,
            "prune": dict(h.prune),
            "pruned": dict(h.pruned),
            "rho_max_m": h.rho_max_m,
            "z_range_m": [h.z_min_m, h.z_max_m],
            "created_utc": h.created_utc,
            "position_error_m": h.position_error_m,
            "format_version": h.format_version,
            "path": None if self._path is None else str(self._path),
        }

    def configurations(self, index: np.ndarray | None = None) -> np.ndarray:
        """Stored configurations as angles (N, 4) [rad] of joints 2..5 (all, or ``configs[index]``)."""
        c = self._configs if index is None else self._configs[index]
        return -np.pi + c.astype(np.float64) * self.step_rad

    def query(self, position: object) -> Candidates:
        """Every stored configuration whose tool point is within zeta of ``position``.

        Args:
            position: (3,) [m] desired tool position in the robot base frame.

        Returns:
            :class:`Candidates` (index (C,), error (C,) [m], and q (C, 5) [rad] computed on
            first access); when C == 0, ``reason`` says why (out of reach, or no stored
            configuration within zeta).

        Raises:
            InvalidInput: ``position`` is not a finite (3,) vector.
        """
        try:
            p = np.asarray(position, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidInput(f"position must be a (3,) vector of floats [m]; got {position!r}") from exc
        if p.shape != (3,):
            raise InvalidInput(f"position must have shape (3,) [m]; got {p.shape}")
        x, y, z = p.tolist()
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            raise InvalidInput(f"position must be finite (no NaN or inf); got {[x, y, z]}")
        rho_lim, z_lo, z_hi, zeta = self._reach
        if math.hypot(x, y) > rho_lim or not z_lo <= z <= z_hi:
            return _empty(self._empty_reason(x, y, z))
        err, idx = _query_kernel(*self._kernel_args, x, y, z, zeta, SEARCH_SLACK_M, self._margin)
        if idx.shape[0] == 0:
            return _empty(self._empty_reason(x, y, z))
        err.setflags(write=False)
        idx.setflags(write=False)
        joints = _Joints(self._words, self._psi, self._grid, math.atan2(y, x), self._grid_cos_sin)
        return Candidates(index=idx, error=err, reason=None, joints=joints)

    def warm_up(self) -> float:
        """Run the query kernels once, so that numba has loaded (or compiled) them; returns the seconds it took.

        The first query in a process otherwise pays for loading (or compiling) them. Cheap after
        the first call. The service calls it at start-up (through
        :func:`~planner.database.load_database`).
        """
        h = self._header
        t0 = time.perf_counter()
        x, y, z = 0.5 * h.rho_max_m, 0.0, 0.5 * (h.z_min_m + h.z_max_m)
        _, idx = _query_kernel(*self._kernel_args, x, y, z, h.cell_m, SEARCH_SLACK_M, self._margin)
        _joints_kernel(idx[:1], self._words, self._psi, self._grid, 0.0)
        return time.perf_counter() - t0

    def query_many(self, positions: object) -> list[Candidates]:
        """:meth:`query` for each row of ``positions`` (M, 3) [m]."""
        try:
            P = np.asarray(positions, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidInput(f"positions must be an (M, 3) array of floats [m]; got {positions!r}") from exc
        if P.ndim != 2 or P.shape[1] != 3:
            raise InvalidInput(f"positions must have shape (M, 3) [m]; got {P.shape}")
        return [self.query(p) for p in P]

    def _empty_reason(self, x: float, y: float, z: float) -> str:
        h = self._header
        rho, zeta = math.hypot(x, y), h.cell_m
        if h.configurations == 0:
            return "the database stores no configuration (everything was pruned)"
        if rho > h.rho_max_m + zeta:
            return (
                f"out of reach: radius {rho:.3f} m beyond the largest stored radius {h.rho_max_m:.3f} m "
                f"(+ zeta = {zeta} m)"
            )
        if not h.z_min_m - zeta <= z <= h.z_max_m + zeta:
            return (
                f"out of reach: height {z:.3f} m outside the stored heights "
                f"[{h.z_min_m:.3f}, {h.z_max_m:.3f}] m (+- zeta = {zeta} m)"
            )
        return f"no stored configuration within zeta = {zeta} m of this point (radius {rho:.3f} m, height {z:.3f} m)"

    def save(self, path: str | os.PathLike) -> Path:
        """Write the database to ``path`` (atomically: a temporary file, then a rename)."""
        arrays = {
            "configs": self._configs,
            "sub_start": self._sub_start,
            "A": self._tables.A,
            "b": self._tables.b,
            "offsets": self._offsets,
            "psi": self._psi,
        }
        return write_file(Path(path), self._header, arrays)
