"""Where databases live and how a file becomes a database: paths, loading, the cache.

:func:`load_database` memory-maps a file (:mod:`planner.database.fileformat`) after checking
that it fits the robot and its checksum; :func:`ensure_database` keeps the default database
cached in :func:`data_dir`, rebuilding it when it is missing, corrupt or mismatched.
"""

from __future__ import annotations

import json
import logging
import math
import os
from pathlib import Path

from planner.errors import DatabaseError, DatabaseMismatch
from planner.kinematics.factored import SweepTables
from planner.robot import RobotModel, load_robot

from .build import _resolve_robot, build_database
from .core import ConfigurationDatabase
from .fileformat import map_arrays, open_file, verify_data
from .header import DEFAULT_CELL_M, DEFAULT_STEP_DEG, PRUNE_RULES, DatabaseHeader

log = logging.getLogger(__name__)


def data_dir() -> Path:
    """Per-user database directory: ``$HYBRID_PLANNER_DATA_DIR``, else ``$XDG_CACHE_HOME/hybrid-planner``, else ``~/.cache/hybrid-planner``."""
    env = os.environ.get("HYBRID_PLANNER_DATA_DIR")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg).expanduser() if xdg else Path.home() / ".cache") / "hybrid-planner"


def default_database_path(
    robot_name: str, step_deg: float = DEFAULT_STEP_DEG, cell: float = DEFAULT_CELL_M
) -> Path:
    """Default file of a robot's database, e.g. ``<data_dir>/ur5e-eta4deg-zeta10mm.hpdb``."""
    return data_dir() / f"{robot_name}-eta{float(step_deg):g}deg-zeta{float(cell) * 1000:g}mm.hpdb"


def _mismatch(path: Path, header: DatabaseHeader, want: dict) -> DatabaseMismatch:
    have = header.settings()
    cmd = f"hybrid-planner db build --robot {want.get('robot', header.robot)}"
    if "step_deg" in want:
        cmd += f" --step-deg {want['step_deg']:g}"
    if "cell_m" in want:
        cmd += f" --cell {want['cell_m']:g}"
    return DatabaseMismatch(
        f"database {path} does not match the request: the file has {json.dumps(have, sort_keys=True)}, "
        f"the request needs {json.dumps(want, sort_keys=True)}; rebuild it with `{cmd}`"
    )


def load_database(
    path: str | os.PathLike | None = None,
    robot: str | RobotModel | None = "ur5e",
    step_deg: float | None = None,
    cell: float | None = None,
    *,
    warm_up: bool = True,
) -> ConfigurationDatabase:
    """Memory-map a saved database after checking its integrity and that it fits the robot.

    Args:
        path: the file; ``None`` takes :func:`default_database_path` of the robot, eta and zeta
            (4 deg and 0.01 m when not given).
        robot: the robot (name or model) the database must have been built for; ``None`` takes
            the robot named in the file.
        step_deg: eta [deg] the file must have (``None``: any).
        cell: zeta [m] the file must have (``None``: any).
        warm_up: run :meth:`ConfigurationDatabase.warm_up`, so that the first query does not pay
            for loading the compiled kernel (once per process).

    Raises:
        DatabaseMismatch: the header was written for another robot, kinematics (hash), eta, zeta
            or file format; the message shows both.
        DatabaseError: the file is missing, truncated or corrupt.
    """
    model = None if robot is None else _resolve_robot(robot)
    if path is None:
        name = model.name if model is not None else "ur5e"
        path = default_database_path(
            name, DEFAULT_STEP_DEG if step_deg is None else step_deg, DEFAULT_CELL_M if cell is None else cell
        )
    path = Path(path)
    mm, header, meta, data_offset = open_file(path)
    if model is None:
        model = load_robot(header.robot)
    want: dict = {
        "robot": model.name,
        "kinematics_hash": model.kinematics_hash,
        "tool_offset_m": model.tool_offset,
    }
    if step_deg is not None:
        want["step_deg"] = float(step_deg)
    if cell is not None:
        want["cell_m"] = float(cell)
    have = header.settings()
    if any(
        have[k] != v if isinstance(v, str) else not math.isclose(have[k], v, rel_tol=1e-9, abs_tol=1e-12)
        for k, v in want.items()
    ):
        raise _mismatch(path, header, want)

    verify_data(path, mm, meta, data_offset)
    arrays = map_arrays(mm, meta, data_offset)
    n = header.n_steps
    sub = arrays["sub_start"]
    if (
        arrays["A"].shape != (n * n, 12)
        or arrays["b"].shape != (n * n, 4)
        or sub.shape != (header.n_rho * header.n_z * header.subcells**2 + 1,)
        or sub[0] != 0
        or sub[-1] != header.configurations
        or arrays["offsets"].shape != (2, header.configurations)
        or arrays["psi"].shape != (header.configurations,)
    ):
        raise DatabaseError(f"database {path} is inconsistent: array shapes do not match its header")
    tables = SweepTables(
        n=n, step_rad=math.radians(header.step_deg), A=arrays["A"], b=arrays["b"], lower=None, upper=None
    )
    db = ConfigurationDatabase(
        model, header, tables, arrays["configs"], sub, arrays["offsets"], arrays["psi"], path=path
    )
    log.info("loaded configuration database %s (%d configurations)", path, header.configurations)
    if warm_up:
        db.warm_up()
    return db


def ensure_database(
    robot: str | RobotModel = "ur5e",
    step_deg: float = DEFAULT_STEP_DEG,
    cell: float = DEFAULT_CELL_M,
    progress: bool = True,
    *,
    warm_up: bool = True,
) -> ConfigurationDatabase:
    """Load the cached default database, (re)building it when missing, corrupt or mismatched.

    The reason for a rebuild is logged at WARNING. The cached file has every pruning rule on.
    ``warm_up`` as in :func:`load_database`.
    """
    model = _resolve_robot(robot)
    path = default_database_path(model.name, step_deg, cell)
    try:
        db = load_database(path, model, step_deg, cell, warm_up=warm_up)
        if all(db.header.prune.get(r, False) for r in PRUNE_RULES):
            return db
        reason = f"database {path} was built with pruning {db.header.prune}; the default has every rule on"
    except DatabaseError as exc:
        reason = str(exc)
    log.warning("building the configuration database: %s", reason)
    built = build_database(model, step_deg, cell, progress=progress)
    try:
        built.save(path)
    except OSError as exc:
        log.warning("cannot cache the configuration database at %s (%s); using it from memory", path, exc)
        if warm_up:
            built.warm_up()
        return built
    return load_database(path, model, step_deg, cell, warm_up=warm_up)


def build_cli(
    robot: str = "ur5e",
    step_deg: float = DEFAULT_STEP_DEG,
    cell: float = DEFAULT_CELL_M,
    out: str | os.PathLike | None = None,
    progress: bool = True,
) -> Path:
    """``hybrid-planner db build``: build with every pruning rule and save; returns the file."""
    model = _resolve_robot(robot)
    db = build_database(model, step_deg, cell, progress=progress)
    path = Path(out) if out is not None else default_database_path(model.name, step_deg, cell)
    return db.save(path)
