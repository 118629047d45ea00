"""Predicted occupancy of moving obstacles, and their velocities estimated from frames.

The paper (section VII) treats people as obstacles at their current pose and names human
motion prediction as future work. This module gives the planner the simplest prediction
that is still a guarantee under its assumption: every obstacle keeps its current velocity
for the horizon H (translation only; the model has no angular velocity), and
:func:`predict` returns shapes whose union contains everything the obstacle sweeps over
[0, H]. Checking a configuration against them keeps it clear of where the person can be
within H, as long as the person does not speed up or turn.

:class:`VelocityEstimator` fills in velocities for feeds that only give poses (a
motion-capture stream): finite differences of successive frames, exponentially smoothed.

Frames and units: base frame, metres, seconds, velocities [m/s]; ids are the feed's
obstacle ids.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace

import numpy as np

from planner.errors import InvalidInput
from planner.obstacles import Obstacle

DEFAULT_MAX_COPIES = 64


def _quat_z_to(u: np.ndarray) -> np.ndarray:
    """Unit quaternion wxyz (4,) of the shortest rotation taking +z to the unit vector ``u``."""
    w = 1.0 + float(u[2])
    if w < 1e-9:  # u = -z: half a turn about x
        return np.array([0.0, 1.0, 0.0, 0.0])
    q = np.array([w, -float(u[1]), float(u[0]), 0.0])
    return q / np.linalg.norm(q)


def _spacing(ob: Obstacle) -> float:
    """Largest distance [m] allowed between consecutive copies: the radius, or a box's
    smallest half extent."""
    return float(ob.size.min() / 2.0) if ob.kind == "box" else ob.radius


def _decimals(step: float) -> int:
    """Decimals that tell sample times ``step`` [s] apart (at least 3: milliseconds)."""
    return max(3, math.ceil(-math.log10(step)) + 1)


def _time_label(t: float, decimals: int) -> str:
    """``t`` [s] without trailing zeros: 0, 0.25, 0.333."""
    return f"{t:.{decimals}f}".rstrip("0").rstrip(".")


def swept_sphere(ob: Obstacle, horizon_s: float) -> Obstacle:
    """The exact volume a sphere sweeps moving at its velocity for ``horizon_s`` [s]: a capsule.

    The sphere's centre runs along the segment from p to p + v H, and the points within
    ``radius`` of a segment are exactly a capsule of that radius about it. The capsule keeps
    the sphere's id and velocity.
    """
    travel = ob.velocity * horizon_s
    length = float(np.linalg.norm(travel))
    if length == 0.0:
        return ob
    return replace(
        ob,
        kind="capsule",
        position=ob.position + travel / 2.0,
        orientation=_quat_z_to(travel / length),
        length=length,
    )


def predict(
    obstacles: Iterable[Obstacle],
    horizon_s: float = 0.5,
    step_s: float | None = None,
    *,
    max_copies: int = DEFAULT_MAX_COPIES,
) -> list[Obstacle]:
    """Shapes whose union contains the volume each obstacle sweeps over the next ``horizon_s``.

    - An obstacle with zero velocity (or ``horizon_s = 0``) is returned unchanged (the same
      object).
    - A sphere becomes the capsule it sweeps (:func:`swept_sphere`), exact.
    - A capsule, cylinder or box becomes copies at the times ``t_i = i H / n``, i = 0..n,
      each moved to ``p + v t_i`` and inflated (:meth:`Obstacle.inflated`) by half the gap
      ``g = |v| H / n`` between consecutive copies; ids get ``@t_i`` suffixes ("arm@0.25").
      ``n`` is the smallest count that keeps ``g`` at most the obstacle's radius (a box: its
      smallest half extent), or that keeps ``H / n <= step_s`` when ``step_s`` is given, and
      at most ``max_copies - 1``; where that cap binds, ``g`` and the inflation grow
      instead (the union still contains the swept volume, with more slack).

    Why the copies contain the swept volume: let x be swept, i.e. x is in the obstacle at
    some time t in [0, H], x in O + v t. Let t_i be the sample time nearest t, so
    |t - t_i| <= H / (2n). Then ``y = x - v (t - t_i)`` lies in O + v t_i, and
    ``|x - y| = |v| |t - t_i| <= |v| H / (2n) = g / 2``: x is within g / 2 of the copy at
    t_i. Inflating a shape by m contains every point within m of it (exactly for spheres
    and capsules, and as a superset for cylinders and boxes, which grow by m along each axis),
    so x is inside the inflated copy. The choice of n only bounds the slack: with
    g <= radius, a copy grows by at most half its radius.

    Args:
        obstacles: obstacles with velocities [m/s] in the base frame.
        horizon_s: H >= 0 [s].
        step_s: optional largest time between copies [s] (> 0).
        max_copies: largest number of copies per obstacle (>= 2).

    Returns:
        The predicted shapes, in the order of ``obstacles`` (copies of one obstacle in time
        order). Copies and capsules keep the obstacle's velocity.

    Raises:
        InvalidInput: a negative or non-finite horizon, a non-positive step, or
            ``max_copies < 2``.
    """
    H = float(horizon_s)
    if not (math.isfinite(H) and H >= 0.0):
        raise InvalidInput(f"horizon_s must be a finite number >= 0 [s], got {horizon_s!r}")
    if step_s is not None and not (math.isfinite(step_s) and step_s > 0.0):
        raise InvalidInput(f"step_s must be a finite number > 0 [s] or None, got {step_s!r}")
    if max_copies < 2:
        raise InvalidInput(f"max_copies must be >= 2, got {max_copies}")
    out: list[Obstacle] = []
    for ob in obstacles:
        speed = float(np.linalg.norm(ob.velocity))
        if speed == 0.0 or H == 0.0:
            out.append(ob)
        elif ob.kind == "sphere":
            out.append(swept_sphere(ob, H))
        else:
            out.extend(_sampled_copies(ob, H, speed, step_s, max_copies))
    return out


def _sampled_copies(
    ob: Obstacle, H: float, speed: float, step_s: float | None, max_copies: int
) -> list[Obstacle]:
    if step_s is None:
        n = math.ceil(speed * H / _spacing(ob))
    else:
        n = math.ceil(H / step_s)
    n = min(max(n, 1), max_copies - 1)
    dt = H / n
    grown = ob.inflated(speed * dt / 2.0)  # half the gap between consecutive copies
    times = np.arange(n + 1) * dt
    positions = ob.position + times[:, None] * ob.velocity  # (n + 1, 3)
    decimals = _decimals(dt)
    # The constructor rather than dataclasses.replace, which is slower; tests check no field is lost.
    return [
        Obstacle(
            id=f"{ob.id}@{_time_label(t, decimals)}",
            kind=grown.kind,
            position=positions[i],
            orientation=grown.orientation,
            size=grown.size,
            radius=grown.radius,
            length=grown.length,
            velocity=grown.velocity,
        )
        for i, t in enumerate(times.tolist())
    ]


# --- Velocities from successive frames --------------------------------------------------------


@dataclass
class _Track:
    position: np.ndarray  # (3,) [m] at the last frame
    velocity: np.ndarray  # (3,) [m/s] current estimate (zeros while unknown)
    known: bool


class VelocityEstimator:
    """Velocities of obstacles from successive frames of their positions.

    Per id it keeps the last position; at each new frame the finite difference
    ``(p_k - p_{k-1}) / (t_k - t_{k-1})`` is smoothed exponentially,
    ``v_k = alpha * raw_k + (1 - alpha) * v_{k-1}`` (the first difference is taken as is).
    A constant velocity is therefore recovered exactly from the second frame on, and
    ``alpha = 1`` switches smoothing off.

    - An id seen for the first time (or again after it disappeared) has velocity zero and
      ``known`` False: hand that to :func:`planner.safety.separation.separation_margins`, which then
      assumes the ISO 13855 walking speed.
    - An id missing from a frame is forgotten: when it comes back it starts afresh, so a
      person leaving the field of view and re-entering elsewhere does not produce a jump.
    - Time going backwards (a restarted feed or a replayed log) forgets every track.
    - A frame with the same time as the last one is a duplicate: estimates stay as they are.
    - A non-zero velocity in the feed is a measurement and is kept as it is (and seeds the
      smoothing); a zero velocity is treated as "not given". ``keep_feed_velocity=False``
      estimates every velocity from positions.
    """

    def __init__(self, alpha: float = 0.5, *, keep_feed_velocity: bool = True) -> None:
        if not (math.isfinite(alpha) and 0.0 < alpha <= 1.0):
            raise InvalidInput(f"alpha must be in (0, 1] (1 = no smoothing), got {alpha!r}")
        self.alpha = float(alpha)
        self.keep_feed_velocity = keep_feed_velocity
        self._t: float | None = None
        self._tracks: dict[str, _Track] = {}

    def reset(self) -> None:
        """Forget every track."""
        self._t = None
        self._tracks = {}

    def is_known(self, obstacle_id: str) -> bool:
        """Whether the last :meth:`update` gave ``obstacle_id`` a measured or estimated velocity."""
        track = self._tracks.get(obstacle_id)
        return track is not None and track.known

    def known(self, obstacles: Iterable[Obstacle]) -> np.ndarray:
        """(M,) bool, :meth:`is_known` of each obstacle (the ``velocity_known`` of
        :func:`planner.safety.separation.separation_margins`)."""
        return np.array([self.is_known(ob.id) for ob in obstacles], dtype=bool)

    def update(self, obstacles: Iterable[Obstacle], t: float) -> list[Obstacle]:
        """Take one frame at time ``t`` [s] and return its obstacles with velocities filled in.

        Raises:
            InvalidInput: ``t`` is not finite, or an id appears twice in the frame.
        """
        t = float(t)
        if not math.isfinite(t):
            raise InvalidInput(f"frame time t must be finite [s], got {t!r}")
        if self._t is not None and t < self._t:
            self.reset()
        dt = None if self._t is None else t - self._t
        tracks: dict[str, _Track] = {}
        out: list[Obstacle] = []
        for ob in obstacles:
            if ob.id in tracks:
                raise InvalidInput(f"obstacle id {ob.id!r} appears twice in one frame; ids must be unique")
            prev = self._tracks.get(ob.id)
            if self.keep_feed_velocity and np.any(ob.velocity != 0.0):
                track = _Track(ob.position.copy(), ob.velocity.copy(), True)
                tracks[ob.id] = track
                out.append(ob)
                continue
            if prev is None or dt is None:
                track = _Track(ob.position.copy(), np.zeros(3), False)
            elif dt == 0.0:
                track = prev  # a duplicate frame: nothing new to difference
            else:
                raw = (ob.position - prev.position) / dt
                v = self.alpha * raw + (1.0 - self.alpha) * prev.velocity if prev.known else raw
                track = _Track(ob.position.copy(), v, True)
            tracks[ob.id] = track
            out.append(replace(ob, velocity=track.velocity.copy()))
        self._tracks = tracks
        self._t = t
        return out
