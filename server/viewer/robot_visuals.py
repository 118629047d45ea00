"""The robot's drawable parts from its URDF: primitive visuals per link, and where each link hangs.

No viser here (``server.viewer.scene`` draws these); only yourdfpy and the RobotModel's chain frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner import RobotModel

DEFAULT_RGB = (150, 155, 165)


@dataclass(frozen=True)
class Visual:
    kind: str  # cylinder | box | sphere
    link_T_visual: np.ndarray  # (4, 4)
    dims: tuple[float, ...]  # (radius, length) | (lx, ly, lz) | (radius,)
    rgb: tuple[int, int, int]


def urdf_links(robot: RobotModel) -> tuple[dict[str, tuple[int, np.ndarray]], dict[str, list[Visual]]]:
    """Each URDF link's chain frame and ``frame_T_link``, and its primitive visuals."""
    import yourdfpy

    urdf = yourdfpy.URDF.load(str(robot.urdf_path), build_scene_graph=False, load_meshes=False)
    parent_joint = {j.child: j for j in urdf.robot.joints}
    frame_index = {name: i for i, name in enumerate(robot.frame_names)}
    attach: dict[str, tuple[int, np.ndarray]] = {}

    def resolve(link: str) -> tuple[int, np.ndarray]:
        if link not in attach:
            if link in frame_index:
                attach[link] = (frame_index[link], np.eye(4))
            else:  # hangs off its parent by fixed joints
                j = parent_joint[link]
                f, T = resolve(j.parent)
                attach[link] = (f, T @ (np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=float)))
        return attach[link]

    colours = {
        m.name: tuple(int(255 * c) for c in m.color.rgba[:3])
        for m in urdf.robot.materials
        if m.color is not None
    }
    visuals: dict[str, list[Visual]] = {}
    for lk in urdf.robot.links:
        resolve(lk.name)
        for v in lk.visuals:
            g = v.geometry
            T = np.eye(4) if v.origin is None else np.asarray(v.origin, dtype=float)
            rgb = DEFAULT_RGB
            if v.material is not None:
                if v.material.color is not None:
                    rgb = tuple(int(255 * c) for c in v.material.color.rgba[:3])  # type: ignore[assignment]
                else:
                    rgb = colours.get(v.material.name, DEFAULT_RGB)  # type: ignore[assignment]
            if g.cylinder is not None:
                vis = Visual("cylinder", T, (g.cylinder.radius, g.cylinder.length), rgb)
            elif g.box is not None:
                vis = Visual("box", T, tuple(float(s) for s in g.box.size), rgb)
            elif g.sphere is not None:
                vis = Visual("sphere", T, (g.sphere.radius,), rgb)
            else:  # meshes are not drawn (our URDFs have none)
                continue
            visuals.setdefault(lk.name, []).append(vis)
    return attach, visuals
