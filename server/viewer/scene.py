"""The 3D viewer (viser): the one module that owns the viser server. It draws, it plans nothing.

What it shows, refreshed by its own thread at ``rate_hz`` (off the request path):
- the robot from our URDF (its cylinder visuals), posed from :class:`~server.live.state.RobotState`:
  one scene node per URDF link, all posed inside one ``server.atomic()`` block;
- optionally the collision capsules (``RobotModel.capsule_*``), attached to their links so
  they cost nothing per frame; green, and red while the state's clearance is below the safety
  distance (the status line's clearance figure turns red with them: :mod:`server.viewer.legend`);
- the obstacles of the :class:`~server.live.world.World` when its version changes (people — capsules,
  or ids containing "person"/"human" — red and translucent);
- the A* path (a spline through the waypoints) with start and goal markers;
- a translucent ghost of an old configuration for ``FLASH_S`` [s] after a reconfiguration
  (:meth:`Viewer.flash_reconfiguration`, also triggered by ``reconfigure`` events).

Every client starts with the camera on the arm and the workspace beside it; the panel sits in a
fixed column beside the scene (it covers none of it) and ends with a legend of the colours.
GUI: a draggable goal gizmo (written to :class:`~server.live.state.OperatorInputs`), start / stop task
buttons, a safety-distance slider (OperatorInputs: the next task's safety distance), a scenario
picker with replay / stop buttons, and a collision-geometry toggle. The buttons only call the
callbacks the app registered (the same functions as ``/tasks`` and ``/replay``); a slider or picker
value is used only within its range (:mod:`server.viewer.inputs`; the slider starts at the floor). With
``controls=False`` (a non-loopback bind: viser has no authentication) the viewer is view-only:
no gizmo, buttons, slider or picker.
"""

from __future__ import annotations

import contextlib
import io
import logging
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import viser

from planner import Obstacle, RobotModel, link_frames
from server.live.state import OperatorInputs, RobotState
from server.live.world import World
from server.settings import MIN_SAFETY_DISTANCE_M
from server.viewer.geometry import wxyz_from_matrix, z_to
from server.viewer.inputs import InputChecks
from server.viewer.legend import (
    CAMERA_LOOK_AT,
    CAMERA_POSITION,
    CAMERA_UP,
    GHOST_RGB,
    LEGEND_MD,
    TARGET_RGB,
    capsule_rgb,
    status_markdown,
)
from server.viewer.markers import add_capsule, add_shape, draw_path, sync_obstacles
from server.viewer.robot_visuals import urdf_links

log = logging.getLogger(__name__)

FLASH_S = 1.0
SLIDER_MAX_M = 0.2  # the safety-distance slider's top [m]


class Viewer:
    """Owns a ``viser.ViserServer``; :meth:`start` and :meth:`stop` bracket its life."""

    def __init__(
        self,
        robot: RobotModel,
        world: World,
        state: RobotState,
        operator: OperatorInputs,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        rate_hz: float = 30.0,
        controls: bool = True,
        scenarios: tuple[str, ...] | list[str] = (),
        min_safety_distance_m: float = MIN_SAFETY_DISTANCE_M,
    ):
        self.robot, self.world, self.state, self.operator = robot, world, state, operator
        self.host, self.requested_port, self.period, self.controls = host, port, 1.0 / rate_hz, controls
        self.scenarios = tuple(scenarios)
        top = max(SLIDER_MAX_M, min_safety_distance_m, operator.safety_distance_m)
        self.checks = InputChecks(state, (min_safety_distance_m, top), self.scenarios, self.admits)
        self.server: viser.ViserServer | None = None
        self._attach, self._visuals = urdf_links(robot)
        self._links = tuple(self._visuals)  # links that have something to draw
        self._callbacks: dict[str, list[Callable[..., Any]]] = {
            k: [] for k in ("start", "stop", "goal", "replay", "stop_replay")
        }
        self._flashes: queue.SimpleQueue[tuple[np.ndarray, tuple[str, ...]]] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._refresh_lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._nodes: dict[str, Any] = {}
        self._obstacles: dict[str, tuple[tuple, Any]] = {}
        self._seen_q: np.ndarray | None = None
        self._seen_world = self._seen_path = -1
        self._seen_event = 0
        self._seen_status = ""
        self._capsule_colour: tuple[int, int, int] | None = None
        self._path_nodes: list[Any] = []
        self._ghost_until = 0.0
        self.draws = 0  # completed refreshes (tests wait on it)

    # --- app hooks -------------------------------------------------------------------------

    def on_start_task(self, callback: Callable[[np.ndarray | None], None]) -> None:
        """Call ``callback(goal)`` when a person presses "Start task" (goal (3,) [m] or None)."""
        self._callbacks["start"].append(callback)

    def on_stop_task(self, callback: Callable[[], None]) -> None:
        self._callbacks["stop"].append(callback)

    def on_goal_moved(self, callback: Callable[[np.ndarray], None]) -> None:
        """Call ``callback(goal)`` (3,) [m] whenever the goal gizmo moves."""
        self._callbacks["goal"].append(callback)

    def on_replay(self, callback: Callable[[str], None]) -> None:
        """Call ``callback(scenario_name)`` when a person presses "Replay scenario"."""
        self._callbacks["replay"].append(callback)

    def on_stop_replay(self, callback: Callable[[], None]) -> None:
        self._callbacks["stop_replay"].append(callback)

    def request_replay(self, name: str | None = None) -> None:
        """What the "Replay scenario" button does (``name`` default: the picker's choice; one of ``scenarios``)."""
        picker = self._nodes.get("scenario")
        choice = name if name is not None else (str(picker.value) if picker is not None else None)
        if choice is not None and self.checks.scenario(choice) is not None:
            self._fire("replay", choice)

    def admits(self, event: Any) -> bool:
        """Whether the viser GUI ``event`` may act (every client here; see ``GatedViewer``)."""
        return True

    def _if_admitted(self, action: Callable[[], None]) -> Callable[[Any], None]:
        return lambda event: action() if self.admits(event) else None

    def request_stop_replay(self) -> None:
        self._fire("stop_replay")

    def request_start_task(self) -> None:
        """What the "Start task" button does: call the start callbacks with the current goal."""
        self._fire("start", self.operator.goal)

    def request_stop_task(self) -> None:
        """What the "Stop task" button does."""
        self._fire("stop")

    def set_goal(self, position: object) -> None:
        """Move the goal gizmo to ``position`` (3,) [m] as if it had been dragged there."""
        goal = np.asarray(position, dtype=float).reshape(3)
        gizmo = self._nodes.get("gizmo")
        if gizmo is not None:
            gizmo.position = goal
        self._goal_moved(goal)

    def _goal_moved(self, goal: np.ndarray) -> None:
        self.operator.goal = goal
        self._fire("goal", goal)

    def _fire(self, which: str, *args: Any) -> None:
        for cb in self._callbacks[which]:
            try:
                cb(*args)
            except Exception:
                log.exception("viewer %s callback failed", which)

    @property
    def port(self) -> int:
        """The port viser listens on (viser moves to the next port when the requested one is busy)."""
        return self.server.get_port() if self.server is not None else self.requested_port

    def flash_reconfiguration(
        self, q_old: object, q_new: object, link_names: tuple[str, ...] | None = None
    ) -> None:
        """Show ``q_old`` as a translucent ghost for ``FLASH_S`` [s] while the robot moves to ``q_new``.

        Args:
            q_old, q_new: (n,) [rad]; ``q_new`` is drawn by the live robot as the state follows it.
            link_names: links to ghost (default: all). Thread-safe; drawn by the viewer thread.
        """
        del q_new  # the live robot shows it
        q = np.asarray(q_old, dtype=float).reshape(self.robot.n_joints)
        links = tuple(link_names) if link_names else self._links
        self._flashes.put((q, tuple(lk for lk in links if lk in self._visuals)))

    # --- life cycle --------------------------------------------------------------------------

    def start(self) -> None:
        # viser prints a banner with its own URL whatever ``verbose`` says; behind the gate that URL
        # is not the viewer's, and the service prints the right one.
        with contextlib.redirect_stdout(io.StringIO()):
            self.server = viser.ViserServer(host=self.host, port=self.requested_port, verbose=False)
        try:
            if self.server.get_port() != self.requested_port:
                log.warning("viewer port %d busy; viser took %d", self.requested_port, self.server.get_port())
            self._build()
            self.refresh()
        except Exception:
            self.server.stop()
            self.server = None
            raise
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="viewer", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        if self.server is not None:
            self.server.stop()
            self.server = None

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            try:
                self.refresh()
            except Exception:
                log.exception("viewer refresh failed")

    # --- scene ---------------------------------------------------------------------------

    def _frame_camera(self, client: Any) -> None:
        """Point a newly connected client's camera at the arm and its workspace."""
        with client.atomic():
            client.camera.up_direction = CAMERA_UP
            client.camera.position = CAMERA_POSITION
            client.camera.look_at = CAMERA_LOOK_AT

    def _build(self) -> None:
        server = self.server
        assert server is not None
        scene = server.scene
        server.initial_camera.position = CAMERA_POSITION
        server.initial_camera.look_at = CAMERA_LOOK_AT
        server.initial_camera.up = CAMERA_UP
        server.on_client_connect(self._frame_camera)
        scene.add_grid("/ground", width=3.0, height=3.0, cell_size=0.1, section_size=0.5)
        for root, opacity in (("/robot", None), ("/ghost", 0.35)):
            self._nodes[root] = scene.add_frame(root, show_axes=False, visible=root == "/robot")
            for link, visuals in self._visuals.items():
                self._nodes[f"{root}/{link}"] = scene.add_frame(f"{root}/{link}", show_axes=False)
                for k, v in enumerate(visuals):
                    R, t = v.link_T_visual[:3, :3], v.link_T_visual[:3, 3]
                    rgb = v.rgb if root == "/robot" else GHOST_RGB
                    add_shape(
                        scene,
                        f"{root}/{link}/v{k}",
                        v.kind,
                        v.dims,
                        rgb,
                        wxyz=wxyz_from_matrix(R),
                        position=t,
                        opacity=opacity,
                    )
        # Collision capsules, in the frame of the link that owns each one.
        r = self.robot
        self._nodes["/robot/collision"] = []
        self._capsule_shapes: list[Any] = []
        for k in range(r.n_capsules):
            link = r.capsule_link[k]
            frame, frame_T_link = self._attach[link]
            assert frame == r.capsule_frame[k]
            link_T_frame = np.linalg.inv(frame_T_link)
            a = (link_T_frame @ np.append(r.capsule_a[k], 1.0))[:3]
            b = (link_T_frame @ np.append(r.capsule_b[k], 1.0))[:3]
            length = float(np.linalg.norm(b - a))
            axis = (b - a) / length if length > 1e-9 else np.array([0.0, 0.0, 1.0])
            if f"/robot/{link}" not in self._nodes:
                self._nodes[f"/robot/{link}"] = scene.add_frame(f"/robot/{link}", show_axes=False)
            node = scene.add_frame(
                f"/robot/{link}/capsule{k}",
                show_axes=False,
                position=(a + b) / 2,
                wxyz=wxyz_from_matrix(z_to(axis)),
                visible=False,
            )
            rgb = capsule_rgb(None, 0.0)
            self._capsule_shapes += add_capsule(
                scene, f"/robot/{link}/capsule{k}", float(r.capsule_radius[k]), length, rgb, opacity=0.45
            )
            self._nodes["/robot/collision"].append(node)
        self._nodes["/robot/collision/shapes"] = self._capsule_shapes
        self._build_gui()
        with server.gui.add_folder("Legend"):
            self._nodes["legend"] = server.gui.add_markdown(LEGEND_MD)

    def _build_gui(self) -> None:
        server = self.server
        assert server is not None
        gui = server.gui
        # No share button: a share URL would tunnel this unauthenticated viewer to the internet.
        gui.configure_theme(show_share_button=False, control_width="medium")
        # Docked at the right edge, beside the canvas: the panel never covers the arm, the people or the path.
        gui.main_panel.dock_right()
        self._status = gui.add_markdown("starting…")
        self._nodes["status"] = self._status
        show = gui.add_checkbox("Show collision capsules", False, hint="the capsules the planner checks")

        @show.on_update
        def _(_: Any) -> None:
            warn = self._capsule_colour is not None and self._capsule_colour != capsule_rgb(None, 0.0)
            for node in self._nodes["/robot/collision"]:
                node.visible = bool(show.value) or warn

        self._show_collision = show
        if not self.controls:
            return
        goal0 = self.operator.goal
        if goal0 is None:
            goal0 = self.state.snapshot().tool_position + np.array([0.0, 0.25, 0.0])
            self.operator.goal = goal0
        gizmo = server.scene.add_transform_controls(
            "/goal_gizmo", scale=0.15, disable_rotations=True, position=tuple(goal0)
        )
        server.scene.add_icosphere("/goal_gizmo/ball", radius=0.02, color=TARGET_RGB)

        @gizmo.on_update
        def _(event: Any) -> None:
            if self.admits(event):
                self._goal_moved(np.asarray(gizmo.position, dtype=float))

        with gui.add_folder("Task"):
            start = gui.add_button("Start task", color="green", hint="plan to the goal gizmo and go")
            stop = gui.add_button("Stop task", color="red")
            low, high = self.checks.safety_range  # [m]: the safety floor to the top
            slider = gui.add_slider("Safety distance [m]", low, high, 0.005, self.operator.safety_distance_m)
        start.on_click(self._if_admitted(self.request_start_task))
        stop.on_click(self._if_admitted(self.request_stop_task))
        self.checks.bind(
            slider, self.checks.safety_distance, lambda v: setattr(self.operator, "safety_distance_m", v)
        )
        self._nodes.update(gizmo=gizmo, slider=slider)
        if self.scenarios:
            with gui.add_folder("Scenario replay"):
                picker = gui.add_dropdown("Scenario", self.scenarios, initial_value=self.scenarios[0])
                self.checks.bind(picker, self.checks.scenario)
                replay = gui.add_button(
                    "Replay scenario", hint="its obstacles, as a live feed; goal gizmo to its goal"
                )
                stop_replay = gui.add_button("Stop replay", hint="the feed goes silent: a running task halts")
            replay.on_click(self._if_admitted(self.request_replay))
            stop_replay.on_click(self._if_admitted(self.request_stop_replay))
            self._nodes.update(scenario=picker, replay=replay)

    @property
    def show_collision(self) -> bool:
        return bool(self._show_collision.value)

    @show_collision.setter
    def show_collision(self, value: bool) -> None:
        self._show_collision.value = bool(value)  # type: ignore[misc]  # viser's setter; fires on_update

    # --- refresh ---------------------------------------------------------------------------

    def _link_poses(self, q: np.ndarray, links: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        """Positions (L, 3) and wxyz (L, 4) of ``links`` at ``q`` (base frame)."""
        F = link_frames(self.robot, q)[0]
        T = np.stack([F[self._attach[lk][0]] @ self._attach[lk][1] for lk in links])
        return T[:, :3, 3], wxyz_from_matrix(T[:, :3, :3])

    def refresh(self) -> None:
        """Bring the scene up to date (called by the viewer thread; tests may call it directly)."""
        with self._refresh_lock:
            self._refresh()

    def _refresh(self) -> None:
        server = self.server
        if server is None:
            return
        s = self.state.snapshot()
        w = self.world.snapshot()
        now = time.monotonic()
        with server.atomic():
            if self._seen_q is None or not np.array_equal(self._seen_q, s.q):
                P, Q = self._link_poses(s.q, self._links)
                for lk, p, qw in zip(self._links, P, Q, strict=True):
                    node = self._nodes[f"/robot/{lk}"]
                    node.position, node.wxyz = p, qw
                self._seen_q = s.q
            if w.version != self._seen_world:
                self._sync_obstacles(w.obstacles)
                self._seen_world = w.version
            if s.path_version != self._seen_path:
                for handle in self._path_nodes:
                    handle.remove()
                self._path_nodes = draw_path(server.scene, s.path, s.start, s.goal)
                self._seen_path = s.path_version
            for e in s.events:
                if e.id > self._seen_event and e.kind == "reconfigure" and e.data:
                    self.flash_reconfiguration(
                        e.data["q_old"], e.data["q_new"], tuple(e.data.get("links") or ())
                    )
            if s.events:
                self._seen_event = max(self._seen_event, s.events[-1].id)
            self._draw_flash(now)
            self._colour_capsules(s.clearance_m)
        progress = "" if s.progress is None else f" {s.progress * 100:.0f}%"
        status = status_markdown(
            f"{s.task_state}{progress}",
            w.version,
            len(w.obstacles),
            w.feed_age(now),
            s.clearance_m,
            self.operator.safety_distance_m,
        )
        if status != self._seen_status:
            self._status.content = status
            self._seen_status = status
        self.draws += 1

    def _colour_capsules(self, clearance_m: float | None) -> None:
        """Capsules red, and shown whatever the checkbox says, while the clearance is below the safety distance."""
        rgb = capsule_rgb(clearance_m, self.operator.safety_distance_m)
        if rgb == self._capsule_colour:
            return
        warn = rgb != capsule_rgb(None, 0.0)
        for shape in self._capsule_shapes:
            shape.color = rgb
        for node in self._nodes["/robot/collision"]:
            node.visible = warn or self.show_collision
        self._capsule_colour = rgb

    @property
    def capsule_colour(self) -> tuple[int, int, int] | None:
        """The collision capsules' colour as last drawn (RGB)."""
        return self._capsule_colour

    def _draw_flash(self, now: float) -> None:
        flash = None
        while not self._flashes.empty():  # the newest flash wins
            flash = self._flashes.get_nowait()
        ghost = self._nodes["/ghost"]
        if flash is None:
            if self._ghost_until and now > self._ghost_until:
                ghost.visible = False
                self._ghost_until = 0.0
            return
        q, links = flash
        P, Q = self._link_poses(q, self._links)
        for lk, p, qw in zip(self._links, P, Q, strict=True):
            node = self._nodes[f"/ghost/{lk}"]
            node.position, node.wxyz, node.visible = p, qw, lk in links
        ghost.visible = True
        self._ghost_until = now + FLASH_S

    @property
    def ghost_visible(self) -> bool:
        return self._ghost_until > 0.0

    def _sync_obstacles(self, obstacles: tuple[Obstacle, ...]) -> None:
        assert self.server is not None
        sync_obstacles(self.server.scene, self._obstacles, obstacles)

    @property
    def drawn_obstacles(self) -> tuple[str, ...]:
        """Ids of the obstacles in the scene."""
        return tuple(self._obstacles)

    @property
    def links(self) -> tuple[str, ...]:
        """URDF links drawn (each is a scene node ``/robot/<link>``, ghost copies ``/ghost/<link>``)."""
        return self._links

    def node(self, name: str) -> Any:
        """The scene handle of a node this viewer made, e.g. ``"/robot/forearm_link"`` (tests, debugging)."""
        if name.startswith("/obstacles/"):
            return self._obstacles[name.removeprefix("/obstacles/")][1]
        if name == "/path":
            return tuple(self._path_nodes)
        return self._nodes[name]
