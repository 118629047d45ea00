"""What the viewer's colours mean, and the status line: the colours of every drawn kind, the legend
shown in the panel, the clearance warning rule, and the initial camera. No viser server here
(:mod:`server.viewer.scene` draws with these).
"""

from __future__ import annotations

import numpy as np

from planner import Obstacle

RGB = tuple[int, int, int]

PERSON_RGB: RGB = (220, 50, 50)
OBSTACLE_RGB: RGB = (235, 160, 50)
CAPSULE_RGB: RGB = (
    60,
    200,
    120,
)  # the collision capsules while the clearance is at least the safety distance
CAPSULE_WARN_RGB: RGB = (235, 30, 30)  # ... and below it
GHOST_RGB: RGB = (120, 170, 255)
PATH_RGB: RGB = (30, 90, 220)
START_RGB: RGB = (40, 200, 80)
GOAL_RGB: RGB = (230, 60, 60)
TARGET_RGB: RGB = (40, 110, 230)  # the goal gizmo's ball
WARN_HEX = "#d11f1f"

# The initial camera [m], base frame: from the front-right, a little above, looking at the
# workspace between the base and the people beside the arm (the arm at its home pose fills
# about half the height of a 1280×800 view; tests/test_viewer.py checks it).
CAMERA_POSITION = (0.95, -0.62, 0.68)
CAMERA_LOOK_AT = (0.25, 0.08, 0.3)
CAMERA_UP = (0.0, 0.0, 1.0)


def hex_colour(rgb: RGB) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def _swatch(rgb: RGB, what: str) -> str:
    return f'<span style="color:{hex_colour(rgb)}">■</span> {what}'


LEGEND_MD = "  \n".join(
    (
        _swatch(PERSON_RGB, "person (translucent)"),
        _swatch(OBSTACLE_RGB, "object"),
        _swatch(PATH_RGB, "A* path and waypoints"),
        _swatch(START_RGB, "path start") + " · " + _swatch(GOAL_RGB, "path goal"),
        _swatch(TARGET_RGB, "target (drag the gizmo)"),
        _swatch(CAPSULE_RGB, "safety margin: collision capsules")
        + " · "
        + _swatch(CAPSULE_WARN_RGB, "below the safety distance"),
        _swatch(GHOST_RGB, "the pose before a reconfiguration"),
    )
)


def is_person(o: Obstacle) -> bool:
    """Drawn as a person: capsules, or ids naming one, unless the obstacle says it is an object."""
    if getattr(o, "role", None) == "object":
        return False
    low = o.id.lower()
    return o.kind == "capsule" or "person" in low or "human" in low


def too_close(clearance_m: float | None, safety_distance_m: float) -> bool:
    """Whether the arm's clearance [m] is below the safety distance [m] (no clearance known: no)."""
    return clearance_m is not None and bool(np.isfinite(clearance_m)) and clearance_m < safety_distance_m


def capsule_rgb(clearance_m: float | None, safety_distance_m: float) -> RGB:
    """The collision capsules' colour: red while :func:`too_close`, else green."""
    return CAPSULE_WARN_RGB if too_close(clearance_m, safety_distance_m) else CAPSULE_RGB


def status_markdown(
    task: str, world_version: int, n_obstacles: int, feed_age_s: float | None,
    clearance_m: float | None, safety_distance_m: float,
) -> str:  # fmt: skip
    """The panel's status line; the clearance in red (with a warning) below the safety distance."""
    feed = "none" if feed_age_s is None else f"{feed_age_s:.1f} s ago"
    text = f"**task** {task} · **world** v{world_version}, {n_obstacles} obstacles · **feed** {feed}"
    if clearance_m is None or not np.isfinite(clearance_m):
        return text + f" · **clearance** – (safety {safety_distance_m * 100:.1f} cm)"
    figure = f"{clearance_m * 100:.1f} cm"
    if too_close(clearance_m, safety_distance_m):
        figure = (
            f'<span style="color:{WARN_HEX}"><b>{figure} ⚠ below {safety_distance_m * 100:.1f} cm</b></span>'
        )
    else:
        figure += f" (safety {safety_distance_m * 100:.1f} cm)"
    return text + f" · **clearance** {figure}"
