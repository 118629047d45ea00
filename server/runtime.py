"""Everything the service holds while it runs, created in the app's lifespan and closed after.

Order of start: robot model → configuration database → hybrid planner (and its warm-up) → world → robot state →
simulated arm → control loop → task manager → scenario replay → planning threads → viewer. :func:`open_runtime`
stops them in reverse order, so the viewer's port is free when it returns.

The database is loaded with :func:`planner.ensure_database` (settings ``db_step_deg`` and
``db_cell_m``): the cached file when there is one, else it is built once (with a progress bar)
and cached. Tests pass a small one to :func:`open_runtime`.

Start-up says what it does: one INFO line on the ``server.runtime`` logger per phase (``start-up:
database …``, ``start-up: compiled kernels …``, ``start-up: planner warm-up …``), each with its time, so a
first start that builds the database and compiles the numba kernels (minutes) is not a silent wait.
numba keeps the compiled kernels on disk (``cache=True``: ``$NUMBA_CACHE_DIR``, else ``__pycache__`` beside
each module), so the next start only loads them.
"""

from __future__ import annotations

import gc
import logging
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import planner as planner_package
from planner import (
    ConfigurationDatabase,
    GridSpec,
    HybridPlanner,
    PlannerError,
    RobotModel,
    ensure_database,
    load_robot,
    scenario_names,
    warm_up_omrm,
    workspace_grid,
)
from server import precompile
from server.controller.link import ControllerLink
from server.controller.remote import (
    RemoteControl,
    RemoteOperator,
    RemoteReplay,
    RemoteState,
    RemoteTasks,
    RemoteWorld,
)
from server.errors import ServiceError, error_body
from server.live.control import ControlLoop
from server.live.driver import Driver, SimulatedArm
from server.live.replay import ScenarioReplay
from server.live.state import OperatorInputs, RobotState
from server.live.tasks import TaskManager
from server.live.workers import ProcessPlanning, ThreadPlanning
from server.live.world import World
from server.settings import Settings
from server.viewer.gate import GatedViewer
from server.viewer.scene import Viewer

log = logging.getLogger(__name__)


@dataclass
class Runtime:
    """The service's live parts, built by :func:`open_runtime` and reached through ``server.deps``."""

    settings: Settings
    robot: RobotModel
    database: ConfigurationDatabase
    planner: HybridPlanner
    world: World | RemoteWorld
    state: RobotState | RemoteState
    operator: OperatorInputs | RemoteOperator
    driver: Driver | None  # None: the driver is the controller process's
    control: ControlLoop | RemoteControl
    tasks: TaskManager | RemoteTasks
    replay: ScenarioReplay | RemoteReplay
    viewer: Viewer | None
    planning_pool: ThreadPlanning | ProcessPlanning  # /path, /reconfigure (server.live.workers)
    batch_pool: ThreadPlanning | ProcessPlanning  # /plan
    controller: ControllerLink | None = None  # settings.controller == "process"
    scratch: Path | None = None  # a temporary copy of an in-memory database for the controller

    def database_summary(self) -> dict | None:
        """The database's ``info()`` (header and sizes), or ``None`` when none is loaded."""
        info = getattr(self.database, "info", None)
        return dict(info()) if callable(info) else None


def grid_from(settings: Settings, robot: RobotModel) -> GridSpec:
    """The A* grid: ``robot``'s whole workspace at ``grid_cell_m``, or the part ``grid_origin`` and ``grid_shape`` give."""
    return workspace_grid(robot, settings.grid_cell_m, settings.grid_origin, settings.grid_shape)


def kernel_cache_dir() -> Path:
    """Where numba keeps the planner's compiled kernels: ``$NUMBA_CACHE_DIR``, else the package's own tree."""
    env = os.environ.get("NUMBA_CACHE_DIR")
    return Path(env) if env else Path(planner_package.__file__ or ".").parent


def _load_database(settings: Settings, robot: RobotModel) -> ConfigurationDatabase:
    """``ensure_database`` with a line before and after: found (loaded) or built, and the time [s].

    Its query kernels are loaded with the others (:func:`_load_kernels`) when ``settings.warm_up``.
    """
    log.info(
        "start-up: database (%s, eta %g deg): loading, built once when missing…",
        robot.name,
        settings.db_step_deg,
    )
    wall0, t0 = time.time(), time.perf_counter()
    database = ensure_database(
        robot, settings.db_step_deg, settings.db_cell_m, progress=True, warm_up=not settings.warm_up
    )
    path = database.path
    built = path is None or path.stat().st_mtime >= wall0  # written by this call
    log.info(
        "start-up: database %s %s in %.2f s",
        "built" if built else "found",
        path if path is not None else "(in memory only)",
        time.perf_counter() - t0,
    )
    return database


def cached_kernels() -> int:
    """How many compiled functions numba has in its on-disk cache (index files in :func:`kernel_cache_dir`)."""
    where = kernel_cache_dir()
    return sum(1 for _ in where.rglob("*.nbi")) if where.is_dir() else 0


CONTROLLER_START_TIMEOUT_S = 300.0  # it loads the database and the kernels the start-up has just cached

# Fewer compiled functions than this in numba's cache (the service reaches about 45; the database
# build alone caches 8) means a first start: compile in a second process too (server.precompile).
COLD_CACHE_BELOW = 20


def _start_precompile(settings: Settings) -> subprocess.Popen | None:
    """On a cold kernel cache, start :mod:`server.precompile` beside the start-up (logged); else None."""
    cached = cached_kernels()
    if not settings.warm_up or cached >= COLD_CACHE_BELOW:
        return None
    child = precompile.start(settings.robot)
    log.info(
        "start-up: %d compiled kernels cached: compiling in a second process too (pid %d), in reverse order",
        cached,
        child.pid,
    )
    return child


def _stop_precompile(child: subprocess.Popen | None) -> None:
    if child is None:
        return
    running = child.poll() is None
    code = precompile.stop(child)
    log.info("start-up: compiling process %s (exit %s)", "stopped" if running else "finished", code)


def _load_kernels(database: ConfigurationDatabase) -> None:
    """Load the database's and OMRM's compiled kernels from numba's cache, compiling those it lacks; timed."""
    before = cached_kernels()
    log.info(
        "start-up: compiled kernels: loading, %d cached in %s (any missing are compiled now: minutes, once)…",
        before,
        kernel_cache_dir(),
    )
    t0 = time.perf_counter()
    database.warm_up()
    warm_up_omrm(database)
    compiled = cached_kernels() - before
    how = f"{compiled} compiled and cached" if compiled else "all loaded from the cache"
    log.info("start-up: compiled kernels ready in %.2f s (%s)", time.perf_counter() - t0, how)


def _warm_up(planner: HybridPlanner) -> None:
    """Run the planner's warm-up (it loads, or compiles, the kernels of A* and a control tick); timed."""
    log.info("start-up: planner warm-up (A*, eq. 5 step, motion checks, OMRM)…")
    before = cached_kernels()
    took = planner.warm_up()
    compiled = cached_kernels() - before
    log.info(
        "start-up: planner warm-up took %.2f s%s", took, f" ({compiled} kernels compiled)" if compiled else ""
    )


def _wire_viewer(viewer: Viewer, rt: Runtime) -> None:
    """The viewer's buttons call the same functions as ``/tasks`` and ``/replay``; refusals become events."""

    def refused(what: str, exc: Exception) -> None:
        body = error_body(exc)
        rt.state.record("task_error", f"{what} refused: {body['detail']}", body)

    def start(goal: np.ndarray | None) -> None:
        if goal is None:
            rt.state.record("task_error", "start refused: no goal (drag the goal gizmo first)")
            return
        try:
            rt.tasks.start(goal)  # the safety distance of the slider (OperatorInputs)
        except (PlannerError, ServiceError) as exc:  # the controller process's refusals are ServiceErrors
            refused("start", exc)

    def replay(name: str) -> None:
        try:
            scenario = rt.replay.start(name)
        except (PlannerError, ServiceError) as exc:
            refused(f"replay of {name}", exc)
            return
        viewer.set_goal(np.array(scenario.goal))
        rt.state.record("replay", f"replaying scenario {name}", {"scenario": name})

    def stop() -> None:
        rt.tasks.stop_active()

    viewer.on_start_task(start)
    viewer.on_stop_task(stop)
    viewer.on_replay(replay)
    viewer.on_stop_replay(rt.replay.stop)


def _viewer(
    settings: Settings, robot: RobotModel, world: World, state: RobotState, operator: OperatorInputs
) -> Viewer:
    """The viser viewer of the runtime's parts behind its gate (not started).

    With controls (goal gizmo, task and replay buttons, safety slider) only on a loopback bind
    without a token: viser has no authentication, so with a token configured nothing in the
    viewer may start, stop or change a task, a replay or a setting. Its socket takes only
    browsers of ``settings.websocket_origins`` (``server.viewer.gate``).
    """
    return GatedViewer(
        robot,
        world,
        state,
        operator,
        host=settings.host,
        port=settings.viewer_port,
        origins=settings.websocket_origins,
        controls=settings.is_loopback and not settings.token_value,
        scenarios=scenario_names(),
        min_safety_distance_m=settings.min_safety_distance_m,
    )


def _live_inline(settings: Settings, robot: RobotModel, planner: HybridPlanner) -> dict[str, Any]:
    """The live parts as threads of this process (``settings.controller == "inline"``)."""
    world = World()
    state = RobotState(robot)
    operator = OperatorInputs(settings.safety_distance_m)
    driver = SimulatedArm(robot, state.snapshot().q)
    control = ControlLoop(
        driver,
        state,
        world,
        rate_hz=settings.control_rate_hz,
        max_rate_hz=settings.control_max_rate_hz,
        stale_after_s=settings.stale_after_ms / 1000.0,
    )
    tasks = TaskManager(
        planner, control, driver, state, world, operator, min_safety_distance_m=settings.min_safety_distance_m
    )
    replay = ScenarioReplay(world, max_frame_bytes=settings.ws_max_frame_bytes)
    return {
        "world": world,
        "state": state,
        "operator": operator,
        "driver": driver,
        "control": control,
        "tasks": tasks,
        "replay": replay,
    }


def _live_process(settings: Settings, db_path: Path, grid: GridSpec) -> dict[str, Any]:
    """The live parts in the controller process, and their stand-ins here (``settings.controller == "process"``).

    The controller maps the database file at ``db_path``.
    """
    log.info("start-up: controller process: starting (control loop, task, driver, live world)…")
    t0 = time.perf_counter()
    link = ControllerLink(settings, str(db_path), grid)
    ready = link.start(CONTROLLER_START_TIMEOUT_S)
    log.info(
        "start-up: controller process %d ready in %.2f s (%s)",
        ready.pid,
        time.perf_counter() - t0,
        ready.priority,
    )
    return {
        "world": RemoteWorld(link),
        "state": RemoteState(link),
        "operator": RemoteOperator(link),
        "driver": None,
        "control": RemoteControl(link),
        "tasks": RemoteTasks(link),
        "replay": RemoteReplay(link),
        "controller": link,
    }


def _database_file(database: ConfigurationDatabase) -> tuple[Path, Path | None]:
    """The database's file for the other processes to map, and a temporary folder made for it (or None).

    An in-memory database (tests build small ones) is written to a temporary folder first.
    """
    if database.path is not None:
        return database.path, None
    scratch = Path(tempfile.mkdtemp(prefix="hybrid-planner-"))
    return database.save(scratch / "database.hpdb"), scratch


def _planning_pools(
    settings: Settings, robot: RobotModel, planner: HybridPlanner, db_path: Path | None, grid: GridSpec
) -> tuple[ThreadPlanning | ProcessPlanning, ThreadPlanning | ProcessPlanning]:
    """The /path + /reconfigure pool and the /plan pool (``settings.planning``), started."""
    n, limit = settings.planning_worker_count(), settings.planning_queue
    if settings.planning == "thread" or db_path is None:
        return (
            ThreadPlanning(planner, n, name="planning", limit=limit, duty=settings.planning_duty),
            ThreadPlanning(planner, settings.batch_workers, name="batch-plan", limit=limit),
        )
    args = (robot.name, str(db_path), grid)
    pools = (
        ProcessPlanning(*args, n, name="planning", limit=limit, warm_up=settings.warm_up),
        ProcessPlanning(
            *args, settings.batch_workers, name="batch-plan", limit=limit, warm_up=settings.warm_up
        ),
    )
    for p in pools:
        p.start()
    log.info(
        "start-up: planning: %d + %d worker processes (/path and /reconfigure, /plan), loading in the background",
        n,
        settings.batch_workers,
    )
    return pools


def _build(
    settings: Settings, robot: RobotModel, database: ConfigurationDatabase, start_viewer: bool | None
) -> Runtime:
    """Every part of the runtime, wired together and not yet started (the planner warmed up)."""
    grid = grid_from(settings, robot)
    planner = HybridPlanner(robot, database, grid)
    if settings.warm_up:
        _load_kernels(database)
        _warm_up(planner)
    processes = settings.controller == "process" or settings.planning == "process"
    db_path, scratch = _database_file(database) if processes else (None, None)
    pool, batch = _planning_pools(
        settings, robot, planner, db_path, grid
    )  # they load while the controller starts
    try:
        if settings.controller == "process":
            assert db_path is not None
            live = _live_process(settings, db_path, grid)
        else:
            live = _live_inline(settings, robot, planner)
    except Exception:
        for p in (pool, batch):
            p.shutdown()
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)
        raise
    with_viewer = start_viewer if start_viewer is not None else settings.viewer_port != 0
    viewer = _viewer(settings, robot, live["world"], live["state"], live["operator"]) if with_viewer else None
    rt = Runtime(
        settings,
        robot,
        database,
        planner,
        viewer=viewer,
        planning_pool=pool,
        batch_pool=batch,
        scratch=scratch,
        **live,
    )
    if viewer is not None:
        _wire_viewer(viewer, rt)
    return rt


@contextmanager
def open_runtime(
    settings: Settings,
    *,
    robot: RobotModel | None = None,
    database: ConfigurationDatabase | None = None,
    start_viewer: bool | None = None,
) -> Iterator[Runtime]:
    """Build and start the runtime; stop it on exit, in reverse order.

    While it runs, the interpreter's switch interval is ``settings.gil_switch_interval_s``
    (when set); the previous one is restored on exit.

    Args:
        settings: service settings.
        robot: a loaded robot model (default: ``load_robot(settings.robot)``).
        database: a configuration database for ``robot`` (default: ``ensure_database``).
        start_viewer: start viser (default: when ``settings.viewer_port`` is not 0).
    """
    robot = robot if robot is not None else load_robot(settings.robot)
    helper = _start_precompile(settings)
    try:
        if database is None:
            database = _load_database(settings, robot)
        rt = _build(settings, robot, database, start_viewer)
    finally:
        _stop_precompile(helper)
    switch = sys.getswitchinterval()
    if settings.gil_switch_interval_s is not None:
        sys.setswitchinterval(settings.gil_switch_interval_s)
    rt.control.start()
    try:
        if rt.viewer is not None:
            rt.viewer.start()
        # What start-up allocated (robot, database, planner, kernels) lives as long as the service:
        # moved out of the collector's generations, a full collection no longer pauses every thread
        # for long enough to miss the control loop's stale-feed deadline.
        gc.collect()
        gc.freeze()
        yield rt
    finally:
        gc.unfreeze()
        sys.setswitchinterval(switch)
        if rt.viewer is not None:
            rt.viewer.stop()
        if rt.controller is not None:
            rt.controller.stop()  # its replay and task stop, the arm halts, the process exits
        else:
            rt.replay.stop()
            rt.tasks.close()
            rt.control.stop()
        for p in (rt.planning_pool, rt.batch_pool):
            p.shutdown()
        if rt.scratch is not None:
            shutil.rmtree(rt.scratch, ignore_errors=True)


def warm_caches(settings: Settings | None = None) -> None:
    """Start the runtime without a viewer and stop it again, so that the next start only loads.

    The database is built when it is missing and every compiled kernel the service reaches is
    written to numba's on-disk cache (``docker/Dockerfile`` runs this at image build time).
    """
    with open_runtime(settings if settings is not None else Settings(viewer_port=0), start_viewer=False):
        pass
