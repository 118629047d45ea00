"""Shared fixtures: the robot model, seeded randomness, and coarse databases built once."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import settings

from planner.robot import load_robot

# Apps built inside the test process (TestClient, ServerThread) run the control loop and the planning
# in their own threads: one app per test stays cheap. The shipped default, a controller process, is what
# `hybrid-planner serve` runs, and what the tests that start it (benchmarks.harness.ServiceProcess,
# which passes no HYBRID_PLANNER_* variable on) and tests/test_controller_process.py exercise.
os.environ.setdefault("HYBRID_PLANNER_CONTROLLER", "inline")
os.environ.setdefault("HYBRID_PLANNER_PLANNING", "thread")

settings.register_profile("ci", max_examples=40, deadline=None, derandomize=True)
settings.load_profile("ci")


@pytest.fixture(scope="session")
def ur5e():
    return load_robot("ur5e")


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def default_db():
    """The default (eta = 4 deg, zeta = 0.01 m) database: loaded from the per-user cache, or
    built once (a few seconds) when it is missing or stale."""
    from planner.database import ensure_database

    return ensure_database("ur5e", progress=False)


X0 = np.array([0.42, 0.10, 0.26])  # [m] the paper's start position of the tool


@pytest.fixture(scope="session")
def coarse_db():
    """An eta = 12 deg, zeta = 0.02 m database (a second or two to build), for OMRM and refinement tests."""
    from planner.database import build_database

    return build_database("ur5e", step_deg=12.0, cell=0.02)


@pytest.fixture(scope="session")
def q_start(coarse_db):
    """A free, tool-down configuration of ``coarse_db`` at X0 (refined onto it), theta6 = 0.3."""
    from planner import collision as C
    from planner.refine import refine_configuration

    c = coarse_db.query(X0)
    Q = np.concatenate([c.q, np.full((len(c), 1), 0.3)], axis=1)
    _, _, tool_z = C.forward(coarse_db.robot, Q)
    q, err = refine_configuration(coarse_db.robot, Q[int(np.argmin(tool_z[:, 2]))], X0, tol_m=1e-9, iters=30)
    assert err < 1e-6
    return q
