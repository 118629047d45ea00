"""OMRM benchmark on the default database: the paper's simulation set-up (section V-B).

Set-up. Start x0 = (0.42, 0.10, 0.26) m with the elbow-up, tool-down configuration ``Q0``
(the database candidate at x0 with the highest elbow among those whose tool axis points
within 12 deg of straight down, refined onto x0). A 0.3 x 0.1 x 0.1 m box. Each query is
"the robot is at Q0, the next waypoint x1 = x0 + offset is one A* step (a 2 cm grid,
26-connected) toward a goal below the box, and the start configuration moved to x1 (by
damped least squares from Q0, the paper's eq. 5 iterated) hits the box with its body".

The five static scenarios (``SCENARIOS``) came from a seeded random search (numpy seed 0,
3000 draws) over: a step direction with no upward component; a box with a random yaw placed
on a random point of the upper arm, forearm, wrist 1 or wrist 2 of the moved configuration
and then pushed along a random direction until Q0 clears it by d_s + 1 mm; kept when the
moved configuration collides with its body while wrist 3 and the gripper stay clear, the goal
x0 + 0.15 m * direction lies 2 cm or more below the box's bottom face, and OMRM succeeds.
Most such draws are easy (the median draw needs 1 candidate check); the five kept are the
ones whose lowest-RMSE free candidate ranked lowest (ranks 975, 70, 47, 43, 24 on the
4 deg database), i.e. the ones where the reconfiguration is not a nudge. Their numbers are
written out below so they can move into scenario files; :func:`_validate` re-checks the
stated properties on every run and reports them under ``metrics.scenarios_valid``. Because
Q0 is only 1 mm outside d_s, every transition from it grazes the box: these five are the
hardest queries for the transition check and the refinement.

Moving person (``PERSON``): a capsule arm (radius 0.05 m, 0.4 m long, horizontal along x)
sweeps across the robot's path at ``PERSON['velocity']`` while the tool follows a straight
path of 2 cm waypoints from x0 toward ``PERSON['goal']``; at each waypoint the start
configuration's family (damped least squares from the previous configuration) is tried and,
when it would come closer than d_s to the arm's position at that time, OMRM is asked
(current configuration -> that waypoint, with the arm where it is then). That sweep is
closed-loop: each answer is the next query's current configuration, so the queries it
produces depend on the OMRM under test (refined answers end elsewhere than unrefined ones,
and the sweep stops at the first failure). The benchmark's query set therefore uses the 24
person queries that sweep produced with the original implementation (commit 90428de,
unrefined answers kept whenever a refinement collided), frozen in ``PERSON_QUERIES``; the
closed-loop sweep with the OMRM under test is run once more and reported separately under
``metrics.closed_loop``. Query set: 5 static + 24 person = 29 queries, every method on the
same ones.

Metrics (every method on the same queries, timed back to back per query):

- OMRM with its default options (d_s = 0.02 m, refinement and transition check on), timed
  as in the control loop: ``time_ms_median``, ``time_ms_p99`` over an interleaved run
  (``repeats`` rounds, each query once per round, the rounds in a seeded shuffled order,
  other work between calls: database queries for other targets and an FK batch, so that
  caches are as cold as between two control ticks); ``warm_time_ms_median``,
  ``warm_time_ms_p99``: each query repeated ``repeats`` times back to back (warm caches),
  over all runs of all queries, answered or not, and from those runs
  ``time_ms_p99_answered``, stage medians, ``time_ms_median_excl_lookup``;
- precision: ``position_error_m_max`` over every answer, ``position_error_m_max_refined``
  over the refined ones, ``last_resort`` (answers returned unrefined because no candidate
  tried could be refined below 1 mm with a free end and transition: count, share, names),
  ``via_unrefined`` (answers whose transition passes through the unrefined candidate because
  the straight motion to the refined one collides: names);
- the literal paper-style OMRM (:func:`planner.omrm.reconfigure_literal`: full argsort, FCL
  on each ranked candidate in order, no refinement or transition check, timed back to back): ``speedup_vs_literal``
  = literal median / OMRM warm median, and ``same_answers``: OMRM with refinement and the
  transition check off (the same answers as the literal algorithm, checked per query) with
  its own speedup; ``speedup_by_literal_rank`` splits the per-query speedups at literal rank 16;
- ``require_refined``: the same queries with ``require_refined=True``;
- ``collisions`` counts answers (default and require_refined runs) whose end configuration
  or transition touches an obstacle, itself or the table (FCL distance < 0, FCL self collide,
  plane), checked with FCL alone on the end and on transition samples 2 mm apart;
  ``safety_violations`` counts end configurations closer than d_s and transition samples
  closer than min(d_s, the start's clearance) - 5 mm (what the 1 cm check spacing
  guarantees); ``same_answers.end_collisions`` checks the raw run's ends the same way;
- ``held_out`` (:func:`held_out`): 200 seeded random queries (:func:`held_out_queries`: a
  standing person, sometimes a side table, a target 2-20 cm from the current tool point,
  d_s in {2, 3, 5} cm) answered by OMRM's complete search (``OMRMOptions.complete``, what
  ``/reconfigure`` runs) and by the default options, against a dense closed-form IK
  reference (:func:`reference_answer`: the UR closed form over 1,024 tool-axis directions,
  8 branches each, the lowest-RMSE solution free at its end and along its straight motion
  with the same collision code): ``success_rate``, ``reference_success_rate``,
  ``joint_change_rad_mean`` (mean absolute joint change of the answers),
  ``reference_joint_change_rad_mean``, ``paired_lower`` / ``paired_higher`` (both answered:
  OMRM's RMSE below / above the reference's), ``false_none_free`` (OMRM answered no where
  the reference found a free answer), failures by kind, the default options' counterparts;
- queries OMRM cannot answer go to the RRT-Connect fallback (0.5 s budget), as the hybrid
  planner does: ``fallback_after_omrm_failure``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner import collision as C
from planner import fallback
from planner import kinematics as K
from planner import omrm as O
from planner.obstacles import Obstacle, make_obstacle

X0 = (0.42, 0.10, 0.26)
Q0 = (
    -3.1115787686979113,
    -1.6700439511155554,
    1.8032335684030831,
    -1.6168261968391426,
    -1.7420663140856658,
    0.0,
)
BOX_SIZE = (0.3, 0.1, 0.1)
SAFETY = 0.02
_S3 = 0.034641016151377546  # the search's step lengths [m], written as used
SCENARIOS: tuple[dict[str, Any], ...] = (
    {
        "name": "box-over-forearm-diag",
        "offset": tuple(_S3 * v for v in (0.57735, -0.57735, -0.57735)),
        "box_center": (0.1814, -0.0113, 0.4379),
        "box_wxyz": (0.47966, 0.0, 0.0, 0.87746),
    },
    {
        "name": "box-at-wrist1-back",
        "offset": tuple(_S3 * v for v in (-0.57735, -0.57735, -0.57735)),
        "box_center": (0.3465, -0.0062, 0.4173),
        "box_wxyz": (0.99902, 0.0, 0.0, -0.04431),
    },
    {
        "name": "box-at-wrist1-left",
        "offset": tuple(_S3 * v for v in (-0.70711, 0.0, -0.70711)),
        "box_center": (0.2566, 0.1136, 0.4173),
        "box_wxyz": (0.49644, 0.0, 0.0, 0.86807),
    },
    {
        "name": "box-at-wrist2-right",
        "offset": tuple(_S3 * v for v in (0.0, -0.70711, -0.70711)),
        "box_center": (0.3193, 0.0151, 0.4173),
        "box_wxyz": (0.86322, 0.0, 0.0, -0.50483),
    },
    {
        "name": "box-at-wrist1-low",
        "offset": tuple(_S3 * v for v in (-0.70711, 0.0, -0.70711)),
        "box_center": (0.219, -0.0595, 0.4173),
        "box_wxyz": (0.23533, 0.0, 0.0, -0.97192),
    },
)
PERSON: dict[str, Any] = {
    "radius": 0.05,
    "length": 0.4,
    "start": (0.30, 0.45, 0.45),  # arm centre at t = 0 [m]
    "velocity": (0.0, -0.5, 0.0),  # [m/s]
    "goal": (0.42, 0.40, 0.22),  # tool path x0 -> goal in 2 cm waypoints
    "waypoint_dt": 0.04,  # [s] per waypoint (0.5 m/s tool speed)
    "heights": (0.40, 0.45, 0.50),  # one sweep per arm height [m]
}


# The 24 person queries of the original closed-loop sweep (see the module docstring):
# (name, current configuration [rad], target [m], arm centre [m]); the arm is PERSON's capsule.
# fmt: off
PERSON_QUERIES: tuple[tuple[str, tuple[float, ...], tuple[float, ...], tuple[float, ...]], ...] = (
    ("person-0.40-6", (-2.9625082589038, -1.6158098603637234, 1.7798014607481967, -1.6624022000343492, -1.6356141559814175, 0.0),
     (0.42, 0.21250000000000002, 0.245), (0.3, 0.33, 0.4)),
    ("person-0.40-7", (-2.9428525428852326, -1.6755160819145563, 1.8849555921538759, -1.8151424220741026, -1.6057029118347832, 0.0),
     (0.42, 0.23125000000000004, 0.2425), (0.3, 0.31, 0.4)),
    ("person-0.40-8", (-3.0710691243629213, -1.6672759061376556, 1.8708528990208468, -1.7453292519943295, -1.316672967076891, 0.0),
     (0.42, 0.25, 0.24), (0.3, 0.29000000000000004, 0.4)),
    ("person-0.40-9", (-3.1860879283939942, -1.6831072047434794, 1.9496468660156523, -1.7447630403214611, -1.0457621170204126, 0.0),
     (0.42, 0.26875000000000004, 0.2375), (0.3, 0.27, 0.4)),
    ("person-0.40-10", (-3.254004133299655, -1.6057029118347832, 1.9547687622336491, -1.6057029118347832, -0.837758040957278, 0.0),
     (0.42, 0.28750000000000003, 0.23500000000000001), (0.3, 0.25, 0.4)),
    ("person-0.40-11", (-3.2829217620873736, -1.6057029118347832, 2.0245819323134224, -1.6057029118347832, -0.6981317007977319, 0.0),
     (0.42, 0.30625, 0.2325), (0.3, 0.23, 0.4)),
    ("person-0.40-12", (-3.3082431794235694, -1.6210691526832073, 2.159586074532933, -1.742913447051466, -0.48605007046433146, 0.0),
     (0.42, 0.32500000000000007, 0.23), (0.3, 0.21000000000000002, 0.4)),
    ("person-0.40-13", (-3.257375493894534, -1.6755160819145563, 2.3891912900462575, -0.7237395658961999, 0.4886921905584125, 0.0),
     (0.42, 0.34375, 0.2275), (0.3, 0.19, 0.4)),
    ("person-0.40-14", (-3.1030681748544993, -1.614536810230303, 2.5057951949539397, -1.1208616789566634, 0.7674662725359422, 0.0),
     (0.42, 0.36250000000000004, 0.225), (0.3, 0.16999999999999998, 0.4)),
    ("person-0.40-15", (-2.9688465481767126, -1.5777692224180597, 2.4882062008259287, -1.1132981361116763, 0.9735619025564184, 0.0),
     (0.42, 0.3812500000000001, 0.2225), (0.3, 0.15000000000000002, 0.4)),
    ("person-0.45-6", (-2.9625082589038, -1.6158098603637234, 1.7798014607481967, -1.6624022000343492, -1.6356141559814175, 0.0),
     (0.42, 0.21250000000000002, 0.245), (0.3, 0.33, 0.45)),
    ("person-0.45-7", (-2.941091913013104, -1.6772682642551935, 1.8734537570332672, -1.8218938917174874, -1.6030513673093012, 0.0),
     (0.42, 0.23125000000000004, 0.2425), (0.3, 0.31, 0.45)),
    ("person-0.45-8", (-3.021588480087648, -1.6830370749961183, 1.888690792290509, -1.8091333369917721, -1.3992983540817934, 0.0),
     (0.42, 0.25, 0.24), (0.3, 0.29000000000000004, 0.45)),
    ("person-0.45-9", (-3.1047069202501123, -1.753448668131287, 2.0208404002610854, -1.9536673967674996, -1.1866332078552804, 0.0),
     (0.42, 0.26875000000000004, 0.2375), (0.3, 0.27, 0.45)),
    ("person-0.45-10", (-3.174600115497444, -1.7659459923872838, 2.1019782448544775, -2.0134221358257745, -0.9844004629087836, 0.0),
     (0.42, 0.28750000000000003, 0.23500000000000001), (0.3, 0.25, 0.45)),
    ("person-0.45-11", (-3.2037994361305864, -1.7586742258448045, 2.1680707916139, -2.0888089856294045, -0.8409293521186098, 0.0),
     (0.42, 0.30625, 0.2325), (0.3, 0.23, 0.45)),
    ("person-0.45-12", (-3.2251021009955356, -1.73118705274802, 2.229722235026596, -2.1689299591387745, -0.695825820566703, 0.0),
     (0.42, 0.32500000000000007, 0.23), (0.3, 0.21000000000000002, 0.45)),
    ("person-0.45-13", (-3.20845917920263, -1.6791119679050488, 2.22377415309704, -2.167655338777761, -0.6223984702134202, 0.0),
     (0.42, 0.34375, 0.2275), (0.3, 0.19, 0.45)),
    ("person-0.45-14", (-3.197459637924518, -1.6755160819145563, 2.373647782712288, -2.5830872929516078, -0.5585053606381853, 0.0),
     (0.42, 0.36250000000000004, 0.225), (0.3, 0.16999999999999998, 0.45)),
    ("person-0.45-15", (-3.0604298848586433, -1.6064811719840852, 2.4404916532348766, -0.978237330179122, 0.767823587285364, 0.0),
     (0.42, 0.3812500000000001, 0.2225), (0.3, 0.15000000000000002, 0.45)),
    ("person-0.45-16", (-3.019444307935741, -1.6057029118347832, 2.3308745561879, -0.6989192475546976, 0.7679448708775052, 0.0),
     (0.42, 0.4, 0.22), (0.3, 0.13, 0.45)),
    ("person-0.50-6", (-2.9625082589038, -1.6158098603637234, 1.7798014607481967, -1.6624022000343492, -1.6356141559814175, 0.0),
     (0.42, 0.21250000000000002, 0.245), (0.3, 0.33, 0.5)),
    ("person-0.50-7", (-2.9791863296159047, -1.5361690356841917, 1.6862224648371926, -1.5283098518036218, -1.5392526103945667, 0.0),
     (0.42, 0.23125000000000004, 0.2425), (0.3, 0.31, 0.5)),
    ("person-0.50-8", (-3.0229457237741686, -1.4599867747557203, 1.610746523138196, -1.3963916705091206, -1.3970378234375378, 0.0),
     (0.42, 0.25, 0.24), (0.3, 0.29000000000000004, 0.5)),
)
# fmt: on
_ARM_WXYZ = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)  # local z -> base x


@dataclass(frozen=True, eq=False)
class Query:
    name: str
    q_current: np.ndarray
    target: np.ndarray
    obstacles: tuple[Obstacle, ...]


def _naive(robot, q: np.ndarray, x: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The current configuration's family at x: damped least squares from q (eq. 5 iterated)."""
    return O.refine_configuration(robot, q, x, tol_m=1e-9, iters=30)[0]


def _box(s: dict[str, Any]) -> Obstacle:
    return make_obstacle(s["name"], "box", s["box_center"], s["box_wxyz"], size=BOX_SIZE)


def _arm(name: str, center: Any) -> Obstacle:
    return make_obstacle(name, "capsule", center, _ARM_WXYZ, radius=PERSON["radius"], length=PERSON["length"])


def _validate(robot, checker: C.FclChecker) -> list[bool]:  # type: ignore[no-untyped-def]
    """Re-check every static scenario: Q0 free, the moved start hits with its body, goal below."""
    q0, x0 = np.array(Q0), np.array(X0)
    out = []
    for s in SCENARIOS:
        box = _box(s)
        offset = np.array(s["offset"])
        naive = _naive(robot, q0, x0 + offset)
        d = checker.pair_distances(naive, [box])[:, 0]
        gripper = [i for i, n in enumerate(robot.capsule_link) if n in ("gripper", "wrist_3_link")]
        goal = x0 + 0.15 * offset / np.linalg.norm(offset)
        out.append(
            bool(
                checker.is_free(q0, [box], SAFETY)
                and d.min() < SAFETY
                and all(d[i] >= SAFETY for i in gripper)
                and goal[2] <= box.position[2] - BOX_SIZE[2] / 2 - 0.02
            )
        )
    return out


def static_queries() -> list[Query]:
    q0, x0 = np.array(Q0), np.array(X0)
    return [Query(s["name"], q0, x0 + np.array(s["offset"]), (_box(s),)) for s in SCENARIOS]


def person_queries() -> list[Query]:
    """The frozen person queries (the original closed-loop sweep's, see the module docstring)."""
    return [
        Query(name, np.array(q), np.array(x), (_arm(f"arm-{name}", c),)) for name, q, x, c in PERSON_QUERIES
    ]


def queries() -> list[Query]:
    """The benchmark's query set: 5 static + 24 person queries."""
    return static_queries() + person_queries()


def person_sweep(db, checker: C.FclChecker, options: O.OMRMOptions | None = None) -> list[tuple[Query, Any]]:  # type: ignore[no-untyped-def]
    """The closed-loop sweep with the OMRM under test: (query, result) for every OMRM call.

    The tool walks toward ``PERSON['goal']`` while the arm sweeps; a waypoint whose start
    family would come closer than d_s to the arm is a query, and its answer is the next
    current configuration; a failure ends that height's sweep (the fallback planner's turn).
    """
    robot = db.robot
    out: list[tuple[Query, Any]] = []
    x0, goal = np.array(X0), np.array(PERSON["goal"])
    n_steps = math.ceil(np.linalg.norm(goal - x0) / 0.02)
    for h in PERSON["heights"]:
        q = np.array(Q0)
        start = np.array(PERSON["start"], dtype=float)
        start[2] = h
        for k in range(1, n_steps + 1):
            x = x0 + (goal - x0) * k / n_steps
            arm = _arm(f"arm-{h:.2f}-{k}", start + np.array(PERSON["velocity"]) * PERSON["waypoint_dt"] * k)
            naive = _naive(robot, q, x)
            if checker.is_free(naive, [arm], SAFETY) and C.motion_free(robot, q, naive, [arm], SAFETY)[0]:
                q = naive
                continue
            query = Query(f"person-{h:.2f}-{k}", q.copy(), x, (arm,))
            res = O.reconfigure(db, q, x, [arm], options, checker)
            out.append((query, res))
            if not res.ok:
                break
            q = np.array(res.q)
    return out


def _independent_check(robot, checker: C.FclChecker, q0, res, obstacles) -> tuple[bool, bool]:  # type: ignore[no-untyped-def]
    """(collides, violates) for the end configuration and the transition (through ``res.via``
    when there is one), FCL only.

    The transition may start closer than d_s when a person came close (OMRM then only
    forbids coming closer than the start is), so its threshold is min(d_s, start) - 5 mm.
    """
    collides = violates = False
    trans_min = min(SAFETY, checker.distance(q0, obstacles)) - 0.005
    path = [q0] if res.via is None else [q0, np.asarray(res.via)]
    legs = list(zip(path, [*path[1:], np.asarray(res.q)], strict=True))
    for leg, (a, b) in enumerate(legs):
        ts = C.motion_samples(robot, a, b, 0.002)
        for i, t in enumerate(ts):
            q = a + t * (b - a)
            end = leg == len(legs) - 1 and i == len(ts) - 1
            d = checker.distance(q, obstacles)
            if d < 0 or checker.self_collision(q) or C.plane_collision(robot, q)[0]:
                collides = True
            if d < (SAFETY if end else trans_min):
                violates = True
    return collides, violates


def _end_collides(robot, checker: C.FclChecker, q, obstacles) -> bool:  # type: ignore[no-untyped-def]
    return bool(
        checker.distance(q, obstacles) < SAFETY or checker.self_collision(q) or C.plane_collision(robot, q)[0]
    )


def _median(v: list[float]) -> float:
    return float(np.median(v)) if v else math.nan


def _p99(v: list[float]) -> float:
    return float(np.percentile(v, 99)) if v else math.nan


def _timed(fn, reps: int) -> tuple[Any, list[float]]:  # type: ignore[no-untyped-def]
    times, res = [], None
    for _ in range(reps):
        res = fn()
        times.append(res.timings_ms["total"])
    return res, times


def _other_work(db, robot, rng: np.random.Generator, targets: np.ndarray) -> None:  # type: ignore[no-untyped-def]
    """What a control tick does besides OMRM: database queries for other targets, an FK batch."""
    for x in targets[rng.choice(len(targets), 3)] + rng.uniform(-0.05, 0.05, (3, 3)):
        db.query(x)
    C.forward(robot, rng.uniform(-np.pi, np.pi, (512, robot.n_joints)))


def interleaved_times(
    db, qs: list[Query], packed: list, checker: C.FclChecker, rounds: int, seed: int = 0
) -> list[float]:  # type: ignore[no-untyped-def]
    """OMRM's total time [ms] per call, each query once per round in a shuffled order, other work between calls."""
    rng = np.random.default_rng(seed)
    targets = np.array([q.target for q in qs], dtype=float)
    times: list[float] = []
    for _ in range(rounds):
        for i in rng.permutation(len(qs)):
            _other_work(db, db.robot, rng, targets)
            res = O.reconfigure(db, qs[i].q_current, qs[i].target, packed[i], checker=checker)
            times.append(res.timings_ms["total"])
    return times


def run(quick: bool = False) -> dict:
    """Run the suite; ``quick`` repeats each query fewer times."""
    from planner import database

    t_start = time.perf_counter()
    ensure = getattr(database, "ensure_database", None)
    db = ensure(progress=False) if ensure is not None else database.build_database("ur5e")
    robot = db.robot
    checker = C.FclChecker(robot)
    valid = _validate(robot, checker)
    qs = queries()
    reps = 3 if quick else 30
    lit_reps = 1 if quick else 3
    raw_opts = O.OMRMOptions(refine=False, transition_check=False)
    strict = O.OMRMOptions(require_refined=True)
    packed = [C.ObstacleSet.from_obstacles(q.obstacles) for q in qs]  # once per query, as per tick

    for q, ob in zip(qs, packed, strict=True):  # warm-up: compile and touch the database pages once
        O.reconfigure(db, q.q_current, q.target, ob, checker=checker)
        O.reconfigure(db, q.q_current, q.target, ob, raw_opts, checker)
        O.reconfigure_literal(db, q.q_current, q.target, ob, checker=checker)

    times: list[float] = []
    answered_times: list[float] = []
    raw_times: list[float] = []
    stages: dict[str, list[float]] = {s: [] for s in O.STAGES}
    results, raw_results, per_query = [], [], []
    same = True
    for q, ob in zip(qs, packed, strict=True):
        mine: list[float] = []
        for _ in range(reps):
            res = O.reconfigure(db, q.q_current, q.target, ob, checker=checker)
            mine.append(res.timings_ms["total"])
            for s in O.STAGES:
                stages[s].append(res.timings_ms[s])
        times += mine
        if res.ok:
            answered_times += mine
        raw, raw_t = _timed(
            lambda q=q, ob=ob: O.reconfigure(db, q.q_current, q.target, ob, raw_opts, checker), reps
        )
        raw_times += raw_t
        lit, lit_t = _timed(
            lambda q=q, ob=ob: O.reconfigure_literal(db, q.q_current, q.target, ob, checker=checker), lit_reps
        )
        agree = raw.ok == lit.ok and (
            not raw.ok or (raw.rank == lit.rank and np.allclose(raw.q, lit.q, atol=1e-12))
        )
        same &= bool(agree)
        results.append((q, res))
        raw_results.append((q, raw))
        per_query.append(
            {
                "name": q.name,
                "ok": res.ok,
                "candidates": res.candidates,
                "rank": res.rank,
                "checked": res.checked,
                "literal_rank": lit.rank,
                "transitions_skipped": res.transitions_skipped,
                "time_ms": _median(mine),
                "raw_time_ms": _median(raw_t),
                "literal_time_ms": _median(lit_t),
                "joint_change_rad": res.joint_change_mean_abs,
                "position_error_m": res.position_error,
                "refined": res.refined,
                "via": res.via is not None,
                "raw_equals_literal": bool(agree),
                "reason": res.reason,
            }
        )

    cold = interleaved_times(db, qs, packed, checker, reps)

    # The same queries with require_refined: every answer refined below 1 mm (or no answer).
    strict_times: list[float] = []
    strict_results = []
    for q, ob in zip(qs, packed, strict=True):
        sres, st = _timed(
            lambda q=q, ob=ob: O.reconfigure(db, q.q_current, q.target, ob, strict, checker),
            max(1, reps // 5),
        )
        strict_times += st
        strict_results.append((q, sres))
    strict_ok = [r for _, r in strict_results if r.ok]

    # What the hybrid planner does next when OMRM has no answer: the RRT-Connect fallback.
    fb_ok, fb_ms = 0, []
    failed = [(q, r) for q, r in results if not r.ok]
    for q, _ in failed:
        fb = fallback.plan_to_target(
            db, q.q_current, q.target, q.obstacles, safety=SAFETY, time_limit_s=0.2 if quick else 0.5,
            checker=checker, seed=1,
        )  # fmt: skip
        fb_ok += int(fb.ok)
        fb_ms.append(fb.time_ms)

    collisions = violations = 0
    for q, res in results + strict_results:
        if res.ok:
            c, v = _independent_check(robot, checker, q.q_current, res, q.obstacles)
            collisions += int(c)
            violations += int(v)
    raw_end_collisions = sum(
        _end_collides(robot, checker, np.array(r.q), q.obstacles) for q, r in raw_results if r.ok
    )
    sweep = person_sweep(db, checker)
    held = held_out(db, checker, 40 if quick else 200)
    ok = [res for _, res in results if res.ok]
    last = [q.name for q, r in results if r.ok and not r.refined]
    changes = np.array([r.joint_change_mean_abs for r in ok]) if ok else np.array([math.nan])
    omrm_median = _median(times)
    raw_median = _median(raw_times)
    literal_median = _median([p["literal_time_ms"] for p in per_query])
    ratios = [
        (p["literal_rank"], p["literal_time_ms"] / p["time_ms"])
        for p in per_query
        if p["literal_rank"] is not None
    ]
    metrics = {
        "queries": len(qs),
        "static_queries": len(SCENARIOS),
        "person_queries": len(PERSON_QUERIES),
        "scenarios_valid": valid,
        "time_ms_median": _median(cold),
        "time_ms_p99": _p99(cold),
        "warm_time_ms_median": omrm_median,
        "warm_time_ms_p99": _p99(times),
        "time_ms_p99_answered": _p99(answered_times),
        "time_ms_max": float(max(times)),
        **{f"{s}_ms_median": _median(stages[s]) for s in O.STAGES if s != "total"},
        "time_ms_median_excl_lookup": _median(
            [t - lk for t, lk in zip(times, stages["lookup"], strict=True)]
        ),
        "candidates_median": _median([p["candidates"] for p in per_query]),
        "standard_joint_change_rad_mean": float(np.mean(changes)),
        "joint_change_rad_std": float(np.std(changes)),
        "collisions": collisions,
        "safety_violations": violations,
        "standard_success_rate": len(ok) / len(results) if results else math.nan,
        "position_error_m_max": float(max((r.position_error for r in ok), default=math.nan)),
        "position_error_m_max_refined": float(
            max((r.position_error for r in ok if r.refined), default=math.nan)
        ),
        "last_resort": {
            "count": len(last),
            "share_of_answers": len(last) / len(ok) if ok else math.nan,
            "queries": last,
        },
        "via_unrefined": [q.name for q, r in results if r.ok and r.via is not None],
        "fallback_after_omrm_failure": {
            "queries": len(failed),
            "solved": fb_ok,
            "time_ms_median": _median(fb_ms),
        },
        "literal_time_ms_median": literal_median,
        "speedup_vs_literal": literal_median / omrm_median if omrm_median > 0 else math.nan,
        "per_query_speedup_median": _median([r for _, r in ratios]),
        "speedup_by_literal_rank": {
            "below_16": {
                "queries": sum(k < 16 for k, _ in ratios),
                "median": _median([r for k, r in ratios if k < 16]),
            },
            "16_or_more": {
                "queries": sum(k >= 16 for k, _ in ratios),
                "median": _median([r for k, r in ratios if k >= 16]),
            },
        },
        "same_answers": {
            "options": "refine=False, transition_check=False",
            "equal_to_literal": same,
            "time_ms_median": raw_median,
            "time_ms_p99": _p99(raw_times),
            "speedup_vs_literal": literal_median / raw_median if raw_median > 0 else math.nan,
            "end_collisions": int(raw_end_collisions),
        },
        "require_refined": {
            "time_ms_median": _median(strict_times),
            "time_ms_p99": _p99(strict_times),
            "success_rate": len(strict_ok) / len(strict_results) if strict_results else math.nan,
            "position_error_m_max": float(max((r.position_error for r in strict_ok), default=math.nan)),
            "joint_change_rad_mean": float(np.mean([r.joint_change_mean_abs for r in strict_ok]))
            if strict_ok
            else math.nan,
        },
        "closed_loop": {
            "queries": len(sweep),
            "answered": sum(r.ok for _, r in sweep),
            "refined": sum(r.ok and r.refined for _, r in sweep),
            "position_error_m_max": float(
                max((r.position_error for _, r in sweep if r.ok), default=math.nan)
            ),
            "time_ms_median": _median([r.timings_ms["total"] for _, r in sweep]),
            "ended_by": sorted({(r.reason or "")[:60] for _, r in sweep if not r.ok}),
        },
        "held_out": held,
        # The comparison with the reference, at the top (issue 15's names): the held-out set,
        # answered by the complete search /reconfigure runs.
        **{k: held[k] for k in HELD_OUT_HEADLINE},
        "per_query": per_query,
        "database": {k: db.info()[k] for k in ("step_deg", "cell_m", "configurations")},
        "repeats": reps,
        "bench_s": round(time.perf_counter() - t_start, 1),
    }
    return {"suite": "omrm", "metrics": _no_nan(metrics)}


# --- the held-out-style set against a dense closed-form IK reference ----------------------------
UR5E_D = np.array([0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996])
UR5E_A = np.array([0.0, -0.425, -0.3922, 0.0, 0.0, 0.0])
UR5E_ALPHA = np.array(
    [np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]
)  # UR's published DH: d, a [m], alpha [rad]


def _dh(i: int, theta: np.ndarray) -> np.ndarray:
    """(N, 4, 4) standard DH transform of joint i at angles theta (N,)."""
    c, s = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(UR5E_ALPHA[i]), np.sin(UR5E_ALPHA[i])
    T = np.zeros((theta.shape[0], 4, 4))
    T[:, 0, 0], T[:, 0, 1], T[:, 0, 2], T[:, 0, 3] = c, -s * ca, s * sa, UR5E_A[i] * c
    T[:, 1, 0], T[:, 1, 1], T[:, 1, 2], T[:, 1, 3] = s, c * ca, -c * sa, UR5E_A[i] * s
    T[:, 2, 1], T[:, 2, 2], T[:, 2, 3] = sa, ca, UR5E_D[i]
    T[:, 3, 3] = 1.0
    return T


def _inv(T: np.ndarray) -> np.ndarray:
    """(N, 4, 4) inverses of rigid transforms T (N, 4, 4)."""
    R = np.swapaxes(T[:, :3, :3], 1, 2)
    out = np.zeros_like(T)
    out[:, :3, :3] = R
    out[:, :3, 3] = -np.einsum("nij,nj->ni", R, T[:, :3, 3])
    out[:, 3, 3] = 1.0
    return out


def closed_form_ik(T: np.ndarray) -> np.ndarray:
    """(N, 8, 6) [rad] the 8 closed-form branches for base_T_flange poses T (N, 4, 4); NaN where a branch has none.

    The standard UR decomposition: theta1 from the wrist centre, theta5 and theta6 from the
    flange axes, theta2..theta4 from the planar two-link arm in frame 1.
    """
    N = T.shape[0]
    p05 = T[:, :3, 3] - UR5E_D[5] * T[:, :3, 2]
    r = np.hypot(p05[:, 0], p05[:, 1])
    psi = np.arctan2(p05[:, 1], p05[:, 0])
    with np.errstate(invalid="ignore"):
        phi = np.arccos(UR5E_D[3] / r)
    out = np.full((N, 8, 6), np.nan)
    for b in range(8):
        s1, s5, s3 = (1 if b & 4 else -1), (1 if b & 2 else -1), (1 if b & 1 else -1)
        t1 = psi + s1 * phi + np.pi / 2
        c1, si1 = np.cos(t1), np.sin(t1)
        p = T[:, :3, 3]
        c5 = (p[:, 0] * si1 - p[:, 1] * c1 - UR5E_D[3]) / UR5E_D[5]
        t5 = np.where(np.abs(c5) <= 1.0, s5 * np.arccos(np.clip(c5, -1.0, 1.0)), np.nan)
        R = T[:, :3, :3]
        sn5 = np.sin(t5)
        sn5 = np.where(np.abs(sn5) < 1e-9, 1e-9, sn5)
        t6 = np.arctan2(
            (-R[:, 0, 1] * si1 + R[:, 1, 1] * c1) / sn5, (R[:, 0, 0] * si1 - R[:, 1, 0] * c1) / sn5
        )
        T14 = _inv(_dh(0, t1)) @ T @ _inv(_dh(4, t5) @ _dh(5, t6))
        p14 = T14[:, :3, 3]
        L2 = p14[:, 0] ** 2 + p14[:, 1] ** 2
        with np.errstate(invalid="ignore"):
            t3 = s3 * np.arccos((L2 - UR5E_A[1] ** 2 - UR5E_A[2] ** 2) / (2 * UR5E_A[1] * UR5E_A[2]))
        t2 = np.arctan2(p14[:, 1], p14[:, 0]) - np.arctan2(
            UR5E_A[2] * np.sin(t3), UR5E_A[1] + UR5E_A[2] * np.cos(t3)
        )
        T34 = _inv(_dh(1, t2) @ _dh(2, t3)) @ T14
        t4 = np.arctan2(T34[:, 1, 0], T34[:, 0, 0])
        out[:, b] = np.stack([t1, t2, t3, t4, t5, t6], axis=1)
    return out


def _directions(n: int) -> np.ndarray:
    """(n, 3) unit vectors spread evenly over the sphere (Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = np.pi * (1.0 + 5**0.5) * k
    r = np.sqrt(1.0 - z**2)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def reference_configurations(robot, q_cur: np.ndarray, target: np.ndarray, n_dirs: int = 1024) -> np.ndarray:  # type: ignore[no-untyped-def]
    """(M, 6) [rad] every closed-form solution putting the tool point on ``target`` (3,) [m].

    Over ``n_dirs`` tool-axis directions, 8 branches each, checked with the project's FK
    (within 1e-6 m), each joint moved to the 2 pi-equivalent nearest ``q_cur`` within the
    limits, theta6 kept from ``q_cur`` (it does not move the tool point).
    """
    u = _directions(n_dirs)
    helper = np.where(np.abs(u[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    x = np.cross(helper, u)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    T = np.zeros((n_dirs, 4, 4))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2] = x, np.cross(u, x), u
    T[:, :3, 3] = target - robot.tool_offset * u
    T[:, 3, 3] = 1.0
    Q = closed_form_ik(T).reshape(-1, 6)
    Q = Q[np.isfinite(Q).all(axis=1)]
    Q[:, 5] = q_cur[5]
    Q = Q + 2 * np.pi * np.round((q_cur - Q) / (2 * np.pi))
    Q = np.where(Q > robot.upper, Q - 2 * np.pi, Q)
    Q = np.where(Q < robot.lower, Q + 2 * np.pi, Q)
    inside = np.all((Q >= robot.lower) & (Q <= robot.upper), axis=1)
    Q = Q[inside]
    return Q[np.linalg.norm(K.tool_position(robot, Q) - target, axis=1) < 1e-6]


def reference_answer(robot, checker: C.FclChecker, q_cur, target, ob, d_s: float, max_motions: int = 400):  # type: ignore[no-untyped-def]
    """The lowest-RMSE reference solution free at its end (FCL, d_s) and along its straight
    motion (:func:`planner.collision.motion_free`, 1 cm steps), or None; (answer, capped)."""
    Q = reference_configurations(robot, q_cur, target)
    if len(Q) == 0:
        return None, False
    Q = Q[np.argsort(np.sqrt(np.mean((Q - q_cur) ** 2, axis=1)), kind="stable")]
    motions = 0
    for q in Q[C.classify(robot, Q, ob, d_s) != C.COLLIDING]:
        if not checker.is_free(q, ob, d_s):
            continue
        if motions >= max_motions:
            return None, True
        motions += 1
        if C.motion_free(robot, q_cur, q, ob, d_s, 0.01, checker)[0]:
            return q, False
    return None, False


def held_out_queries(db, n: int, seed: int = 7) -> list[tuple[Query, float]]:  # type: ignore[no-untyped-def]
    """``n`` seeded random (query, d_s): a standing person (vertical cylinder, r 0.12-0.22 m,
    1.8 m tall) near the target's eq. 5 configuration, a side table box in 3 of 10, a target
    2-20 cm from the current tool point, d_s in {2, 3, 5} cm, the start clear by d_s + 1 cm."""
    rng = np.random.default_rng(seed)
    robot, checker = db.robot, C.FclChecker(db.robot)
    out: list[tuple[Query, float]] = []
    while len(out) < n:
        d_s = float(rng.choice([0.02, 0.03, 0.05]))
        rad, ang, z = rng.uniform(0.3, 0.65), rng.uniform(-np.pi, np.pi), rng.uniform(0.05, 0.5)
        c = db.query([rad * math.cos(ang), rad * math.sin(ang), z])
        if len(c) == 0:
            continue
        q_cur = np.append(c.q[rng.integers(len(c))], rng.uniform(-np.pi, np.pi))
        u = rng.normal(size=3)
        target = K.tool_position(robot, q_cur)[0] + u / np.linalg.norm(u) * rng.uniform(0.02, 0.20)
        S = K.capsule_segments(robot, _naive(robot, q_cur, target))[0]
        k = rng.integers(1, 8)
        xy = (S[k, 0] + rng.uniform() * (S[k, 1] - S[k, 0]))[:2] + rng.normal(size=2) * 0.1
        obstacles = [
            make_obstacle(
                "person",
                "cylinder",
                [xy[0], xy[1], 0.9],
                [1, 0, 0, 0],
                radius=rng.uniform(0.12, 0.22),
                length=1.8,
            )
        ]
        if rng.uniform() < 0.3:
            b = rng.uniform(-np.pi, np.pi)
            centre = [0.75 * math.cos(b), 0.75 * math.sin(b), rng.uniform(0.0, 0.3) - 0.02]
            obstacles.append(make_obstacle("table", "box", centre, [1, 0, 0, 0], size=[0.6, 0.6, 0.04]))
        if len(db.query(target)) == 0 or not checker.is_free(q_cur, obstacles, d_s + 0.01):
            continue
        out.append((Query(f"held_out_{len(out)}", q_cur, target, tuple(obstacles)), d_s))
    return out


def _held_out_collides(robot, checker: C.FclChecker, q0, res, d_s: float) -> tuple[bool, bool]:  # type: ignore[no-untyped-def]
    """(collides, violates) of an answer, FCL only: contact (or self, plane) anywhere along the
    transition (through ``res.via``) and at the end; the end closer than d_s - 0.1 mm."""
    path = [q0] if res.via is None else [q0, np.asarray(res.via)]
    collides = False
    for a, b in zip(path, [*path[1:], np.asarray(res.q)], strict=True):
        for t in C.motion_samples(robot, a, b, 0.002):
            q = a + t * (b - a)
            if (
                checker.distance(q, res.obstacles) < 0
                or checker.self_collision(q)
                or C.plane_collision(robot, q)[0]
            ):
                collides = True
    return collides, checker.distance(np.asarray(res.q), res.obstacles) < d_s - 1e-4


def _held_out_row(db, checker: C.FclChecker, q, d_s: float) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    """One held-out query: the complete search with and without minimize_joint_change, the
    default options, the reference; FCL collisions and |det J| of every answer."""
    robot = db.robot
    ob = C.ObstacleSet.from_obstacles(q.obstacles)
    complete = O.OMRMOptions(safety_distance=d_s).complete()
    row: dict[str, Any] = {
        "full": O.reconfigure(db, q.q_current, q.target, ob, complete, checker),
        "plain": O.reconfigure(
            db, q.q_current, q.target, ob, dataclasses.replace(complete, minimize_joint_change=False), checker
        ),
        "default": O.reconfigure(db, q.q_current, q.target, ob, O.OMRMOptions(safety_distance=d_s), checker),
    }
    ref, row["capped"] = reference_answer(robot, checker, q.q_current, q.target, ob, d_s)
    row["ref_ok"] = ref is not None
    row["ref_rmse"] = math.nan if ref is None else float(np.sqrt(np.mean((ref - q.q_current) ** 2)))
    row["ref_abs"] = math.nan if ref is None else float(np.mean(np.abs(ref - q.q_current)))
    collisions = violations = singular = 0
    for name in ("full", "plain", "default"):
        res = row[name]
        if not res.ok:
            continue
        c, v = _held_out_collides(robot, checker, q.q_current, _WithObstacles(res, q.obstacles), d_s)
        collisions, violations = collisions + c, violations + v
        singular += int(abs(np.linalg.det(K.flange_jacobian(robot, res.q)[0])) < robot.singularity_det_min)
    row.update(collisions=collisions, violations=violations, singular=singular)
    return row


class _WithObstacles:
    """An OMRMResult's q and via with the query's obstacles (for :func:`_held_out_collides`)."""

    def __init__(self, res: O.OMRMResult, obstacles: Any) -> None:
        self.q, self.via, self.obstacles = res.q, res.via, list(obstacles)


def _held_out_side(rows: list[dict[str, Any]], key: str) -> dict[str, Any]:
    """Success, joint change, paired comparison with the reference and times of one variant."""
    res = [r[key] for r in rows]
    both = [(r[key].joint_change_rmse, r["ref_rmse"]) for r in rows if r[key].ok and r["ref_ok"]]
    times = [x.timings_ms["total"] for x in res]
    return {
        "success_rate": float(np.mean([x.ok for x in res])),
        "joint_change_rad_mean": float(np.mean([x.joint_change_mean_abs for x in res if x.ok] or [math.nan])),
        "position_error_m_max": max((x.position_error for x in res if x.ok), default=math.nan),
        "paired": len(both),
        "paired_lower": sum(a < b - 1e-9 for a, b in both),
        "paired_higher": sum(a > b + 1e-9 for a, b in both),
        "false_none_free": sum(not r[key].ok and r["ref_ok"] for r in rows),
        "failures": {k: sum(x.failure == k for x in res) for k in O.FAILURES},
        "time_ms_median": _median(times),
        "time_ms_p99": _p99(times),
        "minimized": sum(x.minimized for x in res),
    }


HELD_OUT_HEADLINE = (
    "success_rate",
    "reference_success_rate",
    "joint_change_rad_mean",
    "reference_joint_change_rad_mean",
    "paired_lower",
    "paired_higher",
    "false_none_free",
)
"""The held-out comparison's metrics that ``run`` also reports at the top of its ``metrics``."""


def held_out(db, checker: C.FclChecker, n: int = 200, seed: int = 7) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    """OMRM (the service's complete search, with minimize_joint_change as complete() sets it and
    without, and the default options) against the reference on :func:`held_out_queries`."""
    rows = [_held_out_row(db, checker, q, d_s) for q, d_s in held_out_queries(db, n, seed)]
    full, plain, default = (_held_out_side(rows, k) for k in ("full", "plain", "default"))
    return {
        "queries": len(rows),
        **{k: v for k, v in full.items() if k != "minimized"},
        "minimized": full["minimized"],
        "reference_success_rate": float(np.mean([r["ref_ok"] for r in rows])),
        "reference_capped": sum(r["capped"] for r in rows),
        "reference_joint_change_rad_mean": float(np.nanmean([r["ref_abs"] for r in rows] or [math.nan])),
        "collisions": sum(r["collisions"] for r in rows),
        "violations": sum(r["violations"] for r in rows),
        "below_singularity_threshold": sum(r["singular"] for r in rows),
        "without_minimize": {k: v for k, v in plain.items() if k != "minimized"},
        "default_success_rate": default["success_rate"],
        "default_false_none_free": default["false_none_free"],
        "default_failures": default["failures"],
        "default_time_ms_median": default["time_ms_median"],
    }


def _no_nan(value: Any) -> Any:
    """NaN -> None, so that json.dumps writes valid JSON."""
    if isinstance(value, dict):
        return {k: _no_nan(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_no_nan(v) for v in value]
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


def main() -> None:
    import json
    import sys

    print(json.dumps(run(quick="--quick" in sys.argv), indent=1, default=float))


if __name__ == "__main__":
    main()
