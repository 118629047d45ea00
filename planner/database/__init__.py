"""The offline configuration database of section IV-A: tool position -> joint configurations.

Contract (as in the paper): joints 1..5 on a grid of step eta over [-180 deg, 180 deg), the
sixth joint left out (held at 0; it does not move a tool point on the flange axis), tolerance
zeta. For a desired tool position x, :meth:`ConfigurationDatabase.query` returns every stored
configuration theta with ||F(theta) - x|| <= zeta.

Base-joint symmetry. Joint 1 turns everything downstream about the base z axis, so the tool
point of (theta1, theta2..theta5) is the theta1 = 0 point rotated by theta1. Only the theta1 = 0
sweep (n^4 configurations, n = 360 / eta) is stored, binned by (rho = hypot(px, py), z) in
square cells of side zeta (each split into S x S sub-cells stored contiguously, so that a query
can skip the parts of a cell farther than zeta). Next to its four uint8 grid indices, each
configuration keeps its tool point's (rho_c, z_c) as two int32 offsets (zeta / 2^32) and its
azimuth psi_c = atan2(py_c, px_c) as a float64: 20 bytes. A query visits the sub-cells within
zeta of the target's (rho, z), keeps the configurations whose error hypot(rho_c - rho, z_c - z)
is <= zeta (decided exactly; see :mod:`~planner.database.query`) and recovers
theta1 = atan2(y, x) - psi_c, so theta1 is exact, not a grid value, and "every stored
configuration" means every stored (theta2..theta5) with its theta1.

Modules, in data-flow order (each imports only from those above it):

- :mod:`~planner.database.pruning`: build-time pruning (mounting plane, self-collision,
  singularity) on the factored theta1 = 0 kinematics tables of
  :mod:`planner.kinematics.factored` (the joint grid, :class:`SweepTables`; re-exported here);
- :mod:`~planner.database.header`: defaults and :class:`DatabaseHeader`;
- :mod:`~planner.database.fileformat`: the file's bytes (layout, checksums, memory map);
- :mod:`~planner.database.query`: :class:`Candidates` and the compiled query kernel;
- :mod:`~planner.database.core`: :class:`ConfigurationDatabase`;
- :mod:`~planner.database.build`: the sweep kernels and :func:`build_database`;
- :mod:`~planner.database.storage`: paths, :func:`load_database`, :func:`ensure_database`.

Frames and units: positions in the robot base frame [m], angles [rad] unless a name says
``_deg``. Stored configurations are grid indices (uint8, one per joint 2..5):
theta_j = -pi + index * eta.
"""

from planner.kinematics.factored import SweepTables, grid_angles, grid_size, sweep_tables

from .build import build_database
from .core import ConfigurationDatabase
from .header import (
    DEFAULT_CELL_M,
    DEFAULT_STEP_DEG,
    DEFAULT_SUBCELLS,
    FORMAT_VERSION,
    PRUNE_RULES,
    DatabaseHeader,
)
from .pruning import PruneTables, prune_tables
from .query import SEARCH_SLACK_M, Candidates
from .storage import build_cli, data_dir, default_database_path, ensure_database, load_database

__all__ = [
    "DEFAULT_CELL_M",
    "DEFAULT_STEP_DEG",
    "DEFAULT_SUBCELLS",
    "FORMAT_VERSION",
    "PRUNE_RULES",
    "SEARCH_SLACK_M",
    "Candidates",
    "ConfigurationDatabase",
    "DatabaseHeader",
    "PruneTables",
    "SweepTables",
    "build_cli",
    "build_database",
    "data_dir",
    "default_database_path",
    "ensure_database",
    "grid_angles",
    "grid_size",
    "load_database",
    "prune_tables",
    "sweep_tables",
]
