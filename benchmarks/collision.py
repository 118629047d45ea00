"""Collision throughput: the compiled fast check against layer (a) and FCL, in one process.

Scene: a person (vertical capsule, r 0.15 m, 1.2 m) beside a 0.3 x 0.2 x 0.2 m box on the
table, safety distance 0.02 m.

- ``configs_per_s``: :func:`planner.collision.fast_classify` on single configurations drawn
  uniformly in the joint limits, on the calling thread only (``parallel=False``): one verdict
  (FREE / COLLIDING / AMBIGUOUS) per configuration; ``configs_per_s_threads`` the same batch
  on every numba thread (``threads``). ``exact_configs_per_s``: :func:`fast_free` (FCL
  decides the AMBIGUOUS). ``classify_configs_per_s``: layer (a) as it was
  (:func:`planner.collision.classify`). ``fcl_configs_per_s``: the FCL-only reference
  (:meth:`FclChecker.is_free`, every pair) on a subset, and the agreement on it
  (``false_free``: configurations the fast path calls free and FCL colliding: must be 0).
- ``motion_configs_per_s``: states per second along free motions at 1 cm resolution: the
  motions go from a random free configuration 1 rad (joint space) in a random direction to
  another free configuration, the compiled bisection check
  (:func:`planner.collision.fast_motions`) visits them, and the states counted are the n + 1
  samples of each motion's schedule (each proven free, by its own verdict or a neighbour's
  margin); ``motion_evaluated_per_s`` counts the verdicts actually computed.
  ``fcl_motion_configs_per_s``: FCL-only on the same schedules (a subset);
  ``walk_motion_configs_per_s``: the exact walk :func:`planner.collision.motion_free` on the
  same motions, its own samples counted.

Repetitions are interleaved (fast, reference, fast, ...); rates are medians over them.
"""

from __future__ import annotations

import time

import numba
import numpy as np

from planner.collision import (
    FREE,
    PARALLEL_MIN,
    FclChecker,
    ObstacleSet,
    classify,
    fast_classify,
    fast_free,
    fast_motions,
    motion_free,
    motion_samples,
)
from planner.obstacles import make_obstacle
from planner.robot import load_robot

SAFETY_M = 0.02
STEP_M = 0.01
SEED = 16


def scene() -> ObstacleSet:
    """A person (vertical capsule) beside a box on the table, in front of the arm."""
    return ObstacleSet.from_obstacles(
        [
            make_obstacle("person", "capsule", (0.35, -0.55, 0.75), radius=0.15, length=1.2),
            make_obstacle("box", "box", (0.45, 0.15, 0.1), size=(0.3, 0.2, 0.2)),
        ]
    )


def _rate(count: int, fn) -> float:  # type: ignore[no-untyped-def]
    t0 = time.perf_counter()
    fn()
    return count / (time.perf_counter() - t0)


def _free_motions(robot, ob: ObstacleSet, n: int, rng: np.random.Generator, checker: FclChecker):  # type: ignore[no-untyped-def]
    """(Q0, Q1) (n, 6) [rad]: free 1 rad motions between free configurations (exact walk)."""
    Q0: list[np.ndarray] = []
    Q1: list[np.ndarray] = []
    while len(Q0) < n:
        q0 = rng.uniform(-np.pi, np.pi, (256, 6))
        d = rng.normal(size=(256, 6))
        q1 = q0 + d / np.linalg.norm(d, axis=1, keepdims=True)
        ok = fast_free(robot, q0, ob, SAFETY_M, checker) & fast_free(robot, q1, ob, SAFETY_M, checker)
        for a, b in zip(q0[ok], q1[ok], strict=True):
            if len(Q0) < n and motion_free(robot, a, b, ob, SAFETY_M, STEP_M, checker)[0]:
                Q0.append(a)
                Q1.append(b)
    return np.array(Q0), np.array(Q1)


def _configs(robot, ob: ObstacleSet, Q: np.ndarray, reps: int, n_fcl: int, checker: FclChecker) -> dict:  # type: ignore[no-untyped-def]
    fast_classify(robot, Q[:8], ob, SAFETY_M, parallel=False)  # load the kernels
    fast_classify(robot, Q[:PARALLEL_MIN], ob, SAFETY_M, parallel=True)
    classify(robot, Q[:8], ob, SAFETY_M)
    single, threads, exact, layer_a, fcl = [], [], [], [], []
    sub = Q[:n_fcl]
    for _ in range(reps):
        single.append(_rate(len(Q), lambda: fast_classify(robot, Q, ob, SAFETY_M, parallel=False)))
        fcl.append(_rate(len(sub), lambda: [checker.is_free(q, ob, SAFETY_M) for q in sub]))
        threads.append(_rate(len(Q), lambda: fast_classify(robot, Q, ob, SAFETY_M, parallel=True)))
        exact.append(_rate(len(Q), lambda: fast_free(robot, Q, ob, SAFETY_M, checker, parallel=False)))
        layer_a.append(_rate(len(Q), lambda: classify(robot, Q, ob, SAFETY_M)))
    truth = np.array([checker.is_free(q, ob, SAFETY_M) for q in sub])
    fast = fast_free(robot, sub, ob, SAFETY_M, checker)
    status = fast_classify(robot, Q, ob, SAFETY_M)
    return {
        "configs_per_s": float(np.median(single)),
        "configs_per_s_threads": float(np.median(threads)),
        "threads": int(numba.get_num_threads()),
        "exact_configs_per_s": float(np.median(exact)),
        "classify_configs_per_s": float(np.median(layer_a)),
        "fcl_configs_per_s": float(np.median(fcl)),
        "speedup_vs_fcl": float(np.median(single) / np.median(fcl)),
        "configs": len(Q),
        "free_fraction": float(np.mean(status == FREE)),
        "ambiguous_fraction": float(np.mean(status == 2)),
        "same_verdict_as_classify": bool(np.array_equal(status, classify(robot, Q, ob, SAFETY_M))),
        "fcl_compared": len(sub),
        "agreement_with_fcl": float(np.mean(fast == truth)),
        "false_free": int(np.sum(fast & ~truth)),
    }


def _motions(robot, ob: ObstacleSet, Q0: np.ndarray, Q1: np.ndarray, reps: int, n_fcl: int,
             checker: FclChecker) -> dict:  # type: ignore[no-untyped-def]  # fmt: skip
    status, used, samples = fast_motions(robot, Q0, Q1, ob, SAFETY_M, STEP_M)
    states, evaluated = int(samples.sum()), int(used.sum())
    walk_states = sum(len(motion_samples(robot, a, b, STEP_M)) for a, b in zip(Q0, Q1, strict=True))
    t_fast, t_fcl, t_walk = [], [], []
    m = min(n_fcl, len(Q0))
    fcl_states = int(samples[:m].sum())

    def fcl_only() -> None:
        for a, b, n in zip(Q0[:m], Q1[:m], samples[:m], strict=True):
            for t in np.linspace(0.0, 1.0, int(n)):
                checker.is_free(a + t * (b - a), ob, SAFETY_M)

    for _ in range(reps):
        t_fast.append(_rate(1, lambda: fast_motions(robot, Q0, Q1, ob, SAFETY_M, STEP_M)))
        t_fcl.append(_rate(1, fcl_only))
        t_walk.append(
            _rate(1, lambda: [motion_free(robot, a, b, ob, SAFETY_M, STEP_M, checker) for a, b in zip(Q0, Q1, strict=True)])
        )  # fmt: skip
    rate = float(np.median(t_fast))  # motion batches per second
    return {
        "motion_configs_per_s": rate * states,
        "motion_evaluated_per_s": rate * evaluated,
        "fcl_motion_configs_per_s": float(np.median(t_fcl)) * fcl_states,
        "walk_motion_configs_per_s": float(np.median(t_walk)) * walk_states,
        "motions": len(Q0),
        "motion_states": states,
        "motion_states_evaluated": evaluated,
        "walk_states": walk_states,
        "motions_all_free": bool(np.all(status == FREE)),
    }


def run(quick: bool = False) -> dict:
    """Measure both parts (see the module docstring).

    Returns:
        ``{"suite": "collision", "metrics": {...}}``; rates in configurations per second.
    """
    robot = load_robot("ur5e")
    ob = scene()
    checker = FclChecker(robot)
    rng = np.random.default_rng(SEED)
    Q = rng.uniform(robot.lower, robot.upper, (50_000 if quick else 400_000, 6))
    metrics = _configs(robot, ob, Q, 3 if quick else 5, 500 if quick else 3000, checker)
    Q0, Q1 = _free_motions(robot, ob, 50 if quick else 300, rng, checker)
    fast_motions(robot, Q0[:2], Q1[:2], ob, SAFETY_M, STEP_M)
    metrics.update(_motions(robot, ob, Q0, Q1, 3 if quick else 5, 10 if quick else 40, checker))
    metrics.update(safety_m=SAFETY_M, resolution_m=STEP_M)
    return {"suite": "collision", "metrics": metrics}


def main() -> None:
    """Print the metrics."""
    print(run())


if __name__ == "__main__":
    main()
