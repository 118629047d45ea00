"""What the viewer draws besides the robot: primitive shapes and capsules, the obstacles of the world,
and the A* path (a spline through the waypoints, the waypoints, start and goal markers)."""

from __future__ import annotations

from typing import Any

import numpy as np
import viser

from planner import Obstacle
from server.viewer.legend import GOAL_RGB, OBSTACLE_RGB, PATH_RGB, PERSON_RGB, RGB, START_RGB, is_person


def add_shape(
    scene: viser.SceneApi, name: str, kind: str, dims: tuple[float, ...], rgb: RGB, **kw: Any
) -> Any:
    """A cylinder (radius, length along local z), box (lx, ly, lz) or sphere (radius,) [m] named ``name``."""
    if kind == "cylinder":
        return scene.add_cylinder(name, radius=dims[0], height=dims[1], color=rgb, **kw)
    if kind == "box":
        return scene.add_box(name, dimensions=(dims[0], dims[1], dims[2]), color=rgb, **kw)
    return scene.add_icosphere(name, radius=dims[0], color=rgb, subdivisions=2, **kw)


def add_capsule(
    scene: viser.SceneApi, name: str, radius: float, length: float, rgb: RGB, **kw: Any
) -> list[Any]:
    """A capsule along local z of ``name`` (an existing frame): cylinder plus two spheres (their handles)."""
    shapes = []
    if length > 1e-9:
        shapes.append(add_shape(scene, f"{name}/body", "cylinder", (radius, length), rgb, **kw))
    for end, z in (("a", -length / 2), ("b", length / 2)):
        shapes.append(
            add_shape(scene, f"{name}/{end}", "sphere", (radius,), rgb, position=(0.0, 0.0, z), **kw)
        )
    return shapes


def sync_obstacles(
    scene: viser.SceneApi, drawn: dict[str, tuple[tuple, Any]], obstacles: tuple[Obstacle, ...]
) -> None:
    """Bring ``drawn`` (id → (shape key, frame handle)) to ``obstacles``: moved ones keep their node.

    People (:func:`~server.viewer.legend.is_person`) red and translucent, objects orange.
    """
    current = {o.id for o in obstacles}
    for oid in list(drawn):
        if oid not in current:
            drawn.pop(oid)[1].remove()
    for o in obstacles:
        person = is_person(o)
        key = (o.kind, tuple(o.size), o.radius, o.length, person)
        old = drawn.get(o.id)
        if old is not None and old[0] == key:
            old[1].position, old[1].wxyz = o.position, o.orientation
            continue
        if old is not None:
            old[1].remove()
        name = f"/obstacles/{o.id}"
        node = scene.add_frame(name, show_axes=False, position=o.position, wxyz=o.orientation)
        rgb, opacity = (PERSON_RGB, 0.55) if person else (OBSTACLE_RGB, 0.85)
        if o.kind == "capsule":
            add_capsule(scene, name, o.radius, o.length, rgb, opacity=opacity)
        elif o.kind == "cylinder":
            add_shape(scene, f"{name}/shape", "cylinder", (o.radius, o.length), rgb, opacity=opacity)
        elif o.kind == "box":
            add_shape(scene, f"{name}/shape", "box", tuple(o.size), rgb, opacity=opacity)
        else:
            add_shape(scene, f"{name}/shape", "sphere", (o.radius,), rgb, opacity=opacity)
        drawn[o.id] = (key, node)


def draw_path(
    scene: viser.SceneApi, path: np.ndarray | None, start: np.ndarray | None, goal: np.ndarray | None
) -> list[Any]:
    """Add the path (M, 3) [m] and its start and goal (3,) [m] under ``/path``; returns the new handles."""
    nodes: list[Any] = []
    if path is not None and len(path) >= 2:
        nodes.append(scene.add_spline_catmull_rom("/path/line", points=path, thickness=0.006, color=PATH_RGB))
    if path is not None and len(path):
        nodes.append(
            scene.add_point_cloud(
                "/path/waypoints",
                points=path.astype(np.float32),
                colors=PATH_RGB,
                point_size=0.012,
                point_shape="circle",
            )
        )
    if start is not None:
        nodes.append(scene.add_icosphere("/path/start", radius=0.025, color=START_RGB, position=start))
    if goal is not None:
        nodes.append(scene.add_icosphere("/path/goal", radius=0.025, color=GOAL_RGB, position=goal))
    return nodes
