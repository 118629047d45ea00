"""Robot models: ``robots/<name>/`` (a URDF and a ``robot.yaml``) loaded into a frozen RobotModel.

The URDF is parsed by yourdfpy. The model keeps what the planner needs as plain arrays:
the serial chain of revolute joints (origins and axes), the tool point, and the collision
geometry as capsules attached to the chain's frames.

Frames: frame 0 is the base link; frame i (1..n) is the child link of actuated joint i,
so ``base_T_frame[i] = base_T_frame[i-1] @ origin[i-1] @ Rot(axis[i-1], q[i-1])``.
Every collision cylinder of the URDF becomes a capsule with the same axis segment and
radius (a conservative superset of the cylinder).
"""

from __future__ import annotations

import functools
import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from planner.errors import RobotModelError, UnknownRobot

N_JOINTS = 6


def robots_dir() -> Path:
    """Folder holding one sub-folder per robot (``HYBRID_PLANNER_ROBOTS_DIR`` overrides it)."""
    env = os.environ.get("HYBRID_PLANNER_ROBOTS_DIR")
    return Path(env) if env else Path(__file__).resolve().parent.parent / "robots"


def available_robots() -> list[str]:
    """Names of the robots that have a ``robot.yaml`` under :func:`robots_dir`."""
    root = robots_dir()
    return sorted(p.parent.name for p in root.glob("*/robot.yaml")) if root.is_dir() else []


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A serial arm with revolute joints, a tool point and capsule collision geometry.

    All arrays are read-only. Units: metres and radians; transforms are 4x4 homogeneous.
    """

    name: str
    urdf_path: Path
    joint_names: tuple[str, ...]
    lower: np.ndarray  # (n,) [rad]
    upper: np.ndarray  # (n,) [rad]
    velocity_limit: np.ndarray  # (n,) [rad/s] from the URDF
    joint_origin: np.ndarray  # (n, 4, 4) frame_{i-1}_T_joint_i at zero angle
    joint_axis: np.ndarray  # (n, 3) unit axis in the joint frame
    frame_names: tuple[str, ...]  # (n + 1,) base link, then each joint's child link
    last_T_flange: np.ndarray  # (4, 4) frame n -> flange
    last_T_tool: np.ndarray  # (4, 4) frame n -> tool centre point
    tool_offset: float  # [m] tcp distance from the flange along its z axis
    capsule_link: tuple[str, ...]  # (K,) link that owns each capsule
    capsule_frame: np.ndarray  # (K,) int, chain frame each capsule moves with
    capsule_a: np.ndarray  # (K, 3) [m] segment start in that frame
    capsule_b: np.ndarray  # (K, 3) [m] segment end in that frame
    capsule_radius: np.ndarray  # (K,) [m]
    self_pairs: np.ndarray  # (P, 2) int capsule index pairs checked for self-collision
    plane_checked: np.ndarray  # (K,) bool, capsules that must stay above the mounting plane
    mounting_plane_z: float  # [m]
    singularity_det_min: float  # [m^3]
    max_joint_speed: float  # [rad/s]
    home_q: np.ndarray  # (n,) [rad] the start/rest pose (``home_q_deg`` in robot.yaml)
    reach: float  # [m] largest flange distance from the shoulder joint's centre (``reach_m`` in robot.yaml)
    workspace: np.ndarray  # (2, 3) [m] min and max corner of the box that holds every reachable tool point
    settings: dict

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def n_capsules(self) -> int:
        return len(self.capsule_link)

    @property
    def links(self) -> tuple[str, ...]:
        """Links that carry collision geometry, in order of first appearance."""
        return tuple(dict.fromkeys(self.capsule_link))

    @functools.cached_property
    def kinematics_hash(self) -> str:
        """Hash of everything the tool point, the collision geometry and the database's pruning
        depend on (a change to any of them invalidates a cached database)."""
        h = hashlib.sha256()
        for arr in (
            self.joint_origin,
            self.joint_axis,
            self.last_T_tool,
            self.capsule_frame,
            self.capsule_a,
            self.capsule_b,
            self.capsule_radius,
            self.self_pairs,
            self.plane_checked,
            np.array([self.mounting_plane_z, self.singularity_det_min]),
        ):
            h.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
        return h.hexdigest()[:16]

    def describe(self) -> dict:
        """JSON-ready summary: joints, limits, links, tool offset."""
        return {
            "name": self.name,
            "joints": list(self.joint_names),
            "lower": self.lower.tolist(),
            "upper": self.upper.tolist(),
            "velocity_limit": self.velocity_limit.tolist(),
            "links": list(self.links),
            "tool_offset": self.tool_offset,
            "mounting_plane_z": self.mounting_plane_z,
            "home_q": self.home_q.tolist(),
            "reach_m": self.reach,
            "kinematics_hash": self.kinematics_hash,
        }


def _freeze(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.setflags(write=False)


def _transform(xyz: np.ndarray | None = None, R: np.ndarray | None = None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if xyz is not None:
        T[:3, 3] = xyz
    return T


def _read_settings(name: str) -> tuple[dict, Path, object]:
    """``robots/<name>/robot.yaml``, the URDF's path and the parsed URDF (yourdfpy)."""
    import yourdfpy

    folder = robots_dir() / name
    settings_path = folder / "robot.yaml"
    if not settings_path.is_file():
        raise UnknownRobot(f"unknown robot {name!r}; available robots: {', '.join(available_robots())}")
    try:
        settings = yaml.safe_load(settings_path.read_text()) or {}
        urdf_path = folder / settings.get("urdf", f"{name}.urdf")
        urdf = yourdfpy.URDF.load(str(urdf_path), build_scene_graph=False, load_meshes=False)
    except Exception as exc:  # a broken file must say which file
        raise RobotModelError(f"robot {name!r}: cannot read {settings_path} or its URDF: {exc}") from exc
    return settings, urdf_path, urdf


def _walk_chain(name: str, urdf: object, base: str) -> tuple[list, dict[str, tuple[int, np.ndarray]]]:
    """The actuated joints from ``base`` with their folded origins, and each link's (frame, frame_T_link).

    Fixed joints fold into the next actuated joint's origin; a link hanging off a fixed joint
    moves with the frame of the last actuated joint before it.
    """
    joints_by_parent: dict[str, list] = {}
    for j in urdf.robot.joints:  # type: ignore[attr-defined]
        joints_by_parent.setdefault(j.parent, []).append(j)
    chain = []  # (joint, origin) for actuated joints
    pending = np.eye(4)
    link = base
    fixed_T: dict[str, tuple[int, np.ndarray]] = {base: (0, np.eye(4))}
    while link in joints_by_parent:
        children = joints_by_parent[link]
        if len(children) != 1:
            raise RobotModelError(
                f"robot {name!r}: link {link!r} has {len(children)} child joints; need a chain"
            )
        j = children[0]
        origin = np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=float)
        if j.type in ("revolute", "continuous"):
            chain.append((j, pending @ origin))
            pending = np.eye(4)
            fixed_T[j.child] = (len(chain), np.eye(4))
        elif j.type == "fixed":
            pending = pending @ origin
            frame, T = fixed_T[link]
            fixed_T[j.child] = (frame, T @ origin)
        else:
            raise RobotModelError(f"robot {name!r}: joint {j.name!r} of type {j.type!r} is not supported")
        link = j.child
    if len(chain) != N_JOINTS:
        raise RobotModelError(f"robot {name!r}: need {N_JOINTS} revolute joints, found {len(chain)}")
    return chain, fixed_T


def _capsules(name: str, urdf: object, fixed_T: dict[str, tuple[int, np.ndarray]]) -> tuple[list, ...]:
    """Every collision cylinder as a capsule: (links, frames, segment starts, segment ends, radii)."""
    cap_link, cap_frame, cap_a, cap_b, cap_r = [], [], [], [], []
    for lk in urdf.robot.links:  # type: ignore[attr-defined]
        for c in lk.collisions:
            if c.geometry.cylinder is None:
                raise RobotModelError(
                    f"robot {name!r}: link {lk.name!r} has a non-cylinder collision; only cylinders are supported"
                )
            if lk.name not in fixed_T:
                raise RobotModelError(f"robot {name!r}: link {lk.name!r} is not on the chain")
            frame, frame_T_link = fixed_T[lk.name]
            T = frame_T_link @ (np.eye(4) if c.origin is None else np.asarray(c.origin, dtype=float))
            half = c.geometry.cylinder.length / 2.0
            cap_link.append(lk.name)
            cap_frame.append(frame)
            cap_a.append((T @ np.array([0.0, 0.0, -half, 1.0]))[:3])
            cap_b.append((T @ np.array([0.0, 0.0, half, 1.0]))[:3])
            cap_r.append(float(c.geometry.cylinder.radius))
    if not cap_link:
        raise RobotModelError(f"robot {name!r}: the URDF has no collision geometry")
    return cap_link, cap_frame, cap_a, cap_b, cap_r


def _self_pairs(name: str, cap_link: list[str], settings: dict) -> np.ndarray:
    """(P, 2) capsule index pairs of different links not listed in ``self_collision_skip``."""
    link_names = set(cap_link)
    skip = set()
    for pair in settings.get("self_collision_skip", []):
        a, b = pair
        if a not in link_names or b not in link_names:
            raise RobotModelError(f"robot {name!r}: self_collision_skip names unknown link in {pair}")
        skip.add(frozenset((a, b)))
    pairs = [
        (i, k)
        for i in range(len(cap_link))
        for k in range(i + 1, len(cap_link))
        if cap_link[i] != cap_link[k] and frozenset((cap_link[i], cap_link[k])) not in skip
    ]
    return np.array(pairs, dtype=np.int64).reshape(-1, 2)


def _home(name: str, settings: dict, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """(n,) [rad] ``home_q_deg`` of robot.yaml, checked: n finite angles within the joint limits."""
    if "home_q_deg" not in settings:
        raise RobotModelError(f"robot {name!r}: robot.yaml needs home_q_deg, {N_JOINTS} joint angles [deg]")
    try:
        home = np.deg2rad(np.asarray(settings["home_q_deg"], dtype=np.float64))
    except (TypeError, ValueError) as exc:
        raise RobotModelError(f"robot {name!r}: home_q_deg must be {N_JOINTS} numbers [deg]: {exc}") from exc
    if home.shape != (N_JOINTS,) or not np.all(np.isfinite(home)):
        raise RobotModelError(f"robot {name!r}: home_q_deg must be {N_JOINTS} finite numbers [deg]")
    if np.any(home < lower) or np.any(home > upper):
        raise RobotModelError(f"robot {name!r}: home_q_deg lies outside the joint limits")
    return home


def _workspace(
    name: str, settings: dict, joint_origin: np.ndarray, axis0: np.ndarray, offset: float
) -> tuple:
    """``reach_m`` [m] of robot.yaml and the (2, 3) [m] box of every tool point above the mounting plane.

    The shoulder's centre c (joint 2's origin) lies on joint 1's axis, the base z axis, and every
    tool point is within R = reach + tool offset of it (triangle inequality), so x and y are in
    [-R, R] and z in [mounting plane, c_z + R].
    """
    try:
        reach = float(settings["reach_m"])
    except (KeyError, TypeError, ValueError) as exc:
        raise RobotModelError(
            f"robot {name!r}: robot.yaml needs reach_m, the flange's largest distance from the shoulder [m]"
        ) from exc
    if not np.isfinite(reach) or not 0.0 < reach <= 5.0:
        raise RobotModelError(f"robot {name!r}: reach_m must be in (0, 5] m, got {reach}")
    base_T_shoulder = joint_origin[0] @ joint_origin[1]
    c = base_T_shoulder[:3, 3]
    on_axis = np.allclose(joint_origin[0][:3, :3] @ axis0, [0, 0, 1]) and np.allclose(c[:2], 0, atol=1e-9)
    if not on_axis or not np.allclose(joint_origin[0][:2, 3], 0, atol=1e-9):
        raise RobotModelError(
            f"robot {name!r}: the workspace box needs joint 1 to turn about the base z axis with joint 2 on it"
        )
    r = reach + offset
    z0 = float(settings.get("mounting_plane_z_m", 0.0))
    return reach, np.array([[-r, -r, z0], [r, r, max(z0, c[2] + r)]])


@functools.lru_cache(maxsize=16)
def load_robot(name: str = "ur5e", tool_offset: float | None = None) -> RobotModel:
    """Load ``robots/<name>/`` into a :class:`RobotModel` (cached per name and tool offset).

    Args:
        name: robot folder name, e.g. ``"ur5e"`` or ``"ur10e"``.
        tool_offset: tcp distance from the flange [m]; ``None`` takes the settings file's value.

    Raises:
        RobotModelError: unknown name (the message lists the available robots), or a URDF or
            settings file that does not describe a 6-joint serial arm with the named links.
    """
    settings, urdf_path, urdf = _read_settings(name)
    base = settings.get("base_link", "base_link")
    tool_link = settings.get("tool_link", "tcp")
    flange_link = settings.get("flange_link", "flange")
    offset = float(settings.get("tool_offset_m", 0.0) if tool_offset is None else tool_offset)
    if not np.isfinite(offset) or not 0.0 <= offset <= 0.5:
        raise RobotModelError(f"tool offset must be in [0, 0.5] m, got {offset}")
    chain, fixed_T = _walk_chain(name, urdf, base)
    for needed in (flange_link, tool_link):
        if needed not in fixed_T or fixed_T[needed][0] != N_JOINTS:
            raise RobotModelError(f"robot {name!r}: link {needed!r} must hang off the last joint")

    lower = np.array([j.limit.lower if j.limit is not None else -2 * np.pi for j, _ in chain], dtype=float)
    upper = np.array([j.limit.upper if j.limit is not None else 2 * np.pi for j, _ in chain], dtype=float)
    axes = np.stack([np.asarray(j.axis if j.axis is not None else (0, 0, 1), dtype=float) for j, _ in chain])
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    last_T_flange = fixed_T[flange_link][1]
    cap_link, cap_frame, cap_a, cap_b, cap_r = _capsules(name, urdf, fixed_T)
    plane_skip = set(settings.get("plane_check_skip", []))
    joint_origin = np.stack([o for _, o in chain])
    reach, workspace = _workspace(name, settings, joint_origin, axes[0], offset)
    model = RobotModel(
        name=name,
        urdf_path=urdf_path,
        joint_names=tuple(j.name for j, _ in chain),
        lower=lower,
        upper=upper,
        velocity_limit=np.array(
            [j.limit.velocity if j.limit is not None else np.pi for j, _ in chain], dtype=float
        ),
        joint_origin=joint_origin,
        joint_axis=axes,
        frame_names=(base, *(j.child for j, _ in chain)),
        last_T_flange=last_T_flange,
        last_T_tool=last_T_flange @ _transform(np.array([0.0, 0.0, offset])),
        tool_offset=offset,
        capsule_link=tuple(cap_link),
        capsule_frame=np.array(cap_frame, dtype=np.int64),
        capsule_a=np.array(cap_a),
        capsule_b=np.array(cap_b),
        capsule_radius=np.array(cap_r),
        self_pairs=_self_pairs(name, cap_link, settings),
        plane_checked=np.array([lk not in plane_skip for lk in cap_link]),
        mounting_plane_z=float(settings.get("mounting_plane_z_m", 0.0)),
        singularity_det_min=float(settings.get("singularity_det_min_m3", 0.0)),
        max_joint_speed=float(settings.get("max_joint_speed_rad_s", 1.0)),
        home_q=_home(name, settings, lower, upper),
        reach=reach,
        workspace=workspace,
        settings=settings,
    )
    _freeze(*(v for v in vars(model).values() if isinstance(v, np.ndarray)))
    return model
