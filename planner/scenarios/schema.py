"""The scenario file format: a start, a goal, a grid and time-stamped obstacle trajectories.

Scenario files are YAML (or JSON) shipped in ``planner/scenarios/*.yaml``. Positions are in
the robot base frame [m], times in seconds from the scenario start, orientations ``wxyz``.
An obstacle moves linearly between its keyframes, rests at the first keyframe before it and
at the last one after it, and exists only in ``[appear_s, vanish_s)``. Its velocity is the
slope of the current keyframe segment (zero while it rests).

An obstacle may add ``jitter``: small seeded pseudo-random displacements on top of its
keyframe motion (a hand's tremor, motion-capture noise). Every ``period_s`` a new offset is
drawn uniformly from ``[-amplitude_m, amplitude_m]`` per axis, and the offset moves linearly
between consecutive draws, so its slope adds to the velocity: the planner sees the jittery
velocities a finite-difference estimate of such a signal gives. The same seed gives the same
jitter on every run.
"""

from __future__ import annotations

import functools
import itertools
import json
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from planner.errors import ScenarioError
from planner.obstacles import Obstacle, make_obstacle

Finite = Annotated[float, Field(allow_inf_nan=False)]
Vec3 = Annotated[
    list[Annotated[float, Field(ge=-10.0, le=10.0, allow_inf_nan=False)]], Field(min_length=3, max_length=3)
]
Quat = Annotated[list[Annotated[float, Field(allow_inf_nan=False)]], Field(min_length=4, max_length=4)]
Joints = Annotated[
    list[Annotated[float, Field(ge=-2 * np.pi, le=2 * np.pi, allow_inf_nan=False)]],
    Field(min_length=6, max_length=6),
]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Keyframe(_Strict):
    t: Annotated[float, Field(ge=0.0, le=3600.0, allow_inf_nan=False)]
    position: Vec3
    orientation: Quat | None = None


class Jitter(_Strict):
    """Seeded piecewise-linear jitter added to an obstacle's keyframe motion (see the module)."""

    amplitude_m: Annotated[float, Field(gt=0.0, le=0.05, allow_inf_nan=False)]
    period_s: Annotated[float, Field(ge=0.005, le=10.0, allow_inf_nan=False)]
    seed: Annotated[int, Field(ge=0)] = 0

    def offset(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(displacement (3,) [m], its velocity (3,) [m/s]) at time ``t`` >= 0 [s]."""
        i = int(t // self.period_s)
        knots = _jitter_knots(self.seed, self.amplitude_m, -(-(i + 2) // 1024))
        s = t / self.period_s - i
        a, b = knots[i], knots[i + 1]
        return a + s * (b - a), (b - a) / self.period_s


@functools.lru_cache(maxsize=64)
def _jitter_knots(seed: int, amplitude: float, blocks: int) -> np.ndarray:
    """The first ``1024 blocks`` jitter offsets (1024 blocks, 3) [m]: prefixes of one seeded
    sequence, so a longer run does not change the offsets of a shorter one."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-amplitude, amplitude, size=(blocks * 1024, 3))


class ScenarioObstacle(_Strict):
    id: Annotated[str, Field(min_length=1, max_length=64)]
    kind: Literal["box", "sphere", "cylinder", "capsule"]
    role: Literal["person", "object"] = "object"
    size: Vec3 | None = None
    radius: Annotated[float, Field(gt=0.0, le=10.0)] | None = None
    length: Annotated[float, Field(gt=0.0, le=10.0)] | None = None
    orientation: Quat | None = None
    keyframes: Annotated[list[Keyframe], Field(min_length=1)]
    appear_s: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] = 0.0
    vanish_s: Annotated[float, Field(gt=0.0, allow_inf_nan=False)] | None = None
    jitter: Jitter | None = None

    @model_validator(mode="after")
    def _check(self) -> ScenarioObstacle:
        times = [k.t for k in self.keyframes]
        if any(b <= a for a, b in itertools.pairwise(times)):
            raise ValueError(f"obstacle {self.id!r}: keyframe times must increase strictly, got {times}")
        # Build once so that a bad size/radius is reported at load time with the field name.
        self.at(self.keyframes[0].t, validate_only=True)
        return self

    def at(self, t: float, *, validate_only: bool = False) -> Obstacle | None:
        """The obstacle at time ``t`` [s], or None when it does not exist then."""
        if not validate_only and (t < self.appear_s or (self.vanish_s is not None and t >= self.vanish_s)):
            return None
        keys = self.keyframes
        times = np.array([k.t for k in keys])
        i = int(np.searchsorted(times, t, side="right")) - 1
        velocity = np.zeros(3)
        if i < 0:
            pos, quat = np.array(keys[0].position), keys[0].orientation
        elif i >= len(keys) - 1:
            pos, quat = np.array(keys[-1].position), keys[-1].orientation
        else:
            a, b = keys[i], keys[i + 1]
            s = (t - a.t) / (b.t - a.t)
            pa, pb = np.array(a.position), np.array(b.position)
            pos = pa + s * (pb - pa)
            velocity = (pb - pa) / (b.t - a.t)
            quat = a.orientation if s < 0.5 or b.orientation is None else b.orientation
        if self.jitter is not None and not validate_only:
            offset, drift = self.jitter.offset(max(float(t), 0.0))
            pos, velocity = pos + offset, velocity + drift
        return make_obstacle(
            self.id,
            self.kind,
            pos,
            orientation=quat if quat is not None else self.orientation,
            size=self.size,
            radius=self.radius,
            length=self.length,
            velocity=velocity,
            role=self.role,
        )


class GridPlacement(_Strict):
    """The A* grid: the robot's whole workspace at ``cell`` [m], or the part ``origin`` [m] and ``shape`` give
    (both or neither; inside the workspace, :func:`planner.hybrid.workspace_grid`)."""

    origin: Vec3 | None = None
    cell: Annotated[float, Field(gt=0.001, le=0.2)] = 0.02
    shape: Annotated[list[Annotated[int, Field(ge=2, le=400)]], Field(min_length=3, max_length=3)] | None = (
        None
    )

    @model_validator(mode="after")
    def _both_or_neither(self) -> GridPlacement:
        if (self.origin is None) != (self.shape is None):
            raise ValueError("give both origin [m] and shape (cells) of a narrower A* grid, or neither")
        return self


class Expectations(_Strict):
    """What a run of this scenario must show (checked by the tests)."""

    min_reconfigurations: Annotated[int, Field(ge=0)] = 0
    min_replans: Annotated[int, Field(ge=0)] = 0


class Scenario(_Strict):
    name: Annotated[str, Field(min_length=1, max_length=64)]
    description: str = ""
    robot: str = "ur5e"
    start_q: Joints | None = None
    start_position: Vec3 | None = None
    goal: Vec3
    grid: GridPlacement = Field(default_factory=GridPlacement)
    safety_distance: Annotated[float, Field(ge=0.0, le=0.5)] = 0.02
    dt: Annotated[float, Field(gt=0.0, le=0.5)] = 0.02
    max_duration_s: Annotated[float, Field(gt=0.0, le=600.0)] = 30.0
    obstacles: list[ScenarioObstacle] = Field(default_factory=list)
    expect: Expectations = Field(default_factory=Expectations)

    @model_validator(mode="after")
    def _check(self) -> Scenario:
        if (self.start_q is None) == (self.start_position is None):
            raise ValueError(
                "give exactly one of start_q (6 joint angles [rad]) or start_position ([x, y, z] m)"
            )
        ids = [o.id for o in self.obstacles]
        if len(set(ids)) != len(ids):
            raise ValueError(f"obstacle ids must be unique, got {ids}")
        return self

    def obstacles_at(self, t: float) -> list[Obstacle]:
        """Every obstacle that exists at time ``t`` [s]."""
        out = [o.at(t) for o in self.obstacles]
        return [o for o in out if o is not None]

    def last_event_s(self) -> float:
        """Time [s] after which no obstacle moves, appears or vanishes any more."""
        ends = [0.0]
        for o in self.obstacles:
            ends += [o.keyframes[-1].t, o.appear_s] + ([o.vanish_s] if o.vanish_s is not None else [])
        return max(ends)


def load_scenario_file(path: Path) -> Scenario:
    """Parse and validate one scenario file (YAML or JSON).

    Raises:
        ScenarioError: the file is missing, not YAML/JSON, or does not match the schema; the
            message names the file and the offending fields.
    """
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario file {path}: {exc.strerror}") from exc
    try:
        data = json.loads(text) if str(path).endswith(".json") else yaml.safe_load(text)
    except (yaml.YAMLError, json.JSONDecodeError) as exc:
        raise ScenarioError(f"scenario file {path} is not valid YAML/JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario file {path} must hold a mapping at the top level")
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        raise ScenarioError(f"scenario file {path}: {problems}") from exc
