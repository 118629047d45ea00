"""Shared fixtures of the server tests: one small configuration database per test session.

Import the fixtures into a test module (``from server_fixtures import small_db, ...``); the
database itself is built once per process (``functools.cache``), however many modules use it.
"""

from __future__ import annotations

import functools
import os
import time
from typing import Any

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from planner import ConfigurationDatabase, build_database, load_robot
from server.main import create_app
from server.settings import Settings

SMALL_STEP_DEG = 8.0  # ~2 s to build; the paper-sim scenarios and the e2e person still succeed

# The UR5e's home pose (home_q_deg in robots/ur5e/robot.yaml) [rad]: where RobotState and SimulatedArm start.
HOME_Q = load_robot("ur5e").home_q

# The paper's simulation start (tool at (0.42, 0.10, 0.26) m, gripper down, elbow up) [rad].
PAPER_START_Q = [3.088992, -1.761026, 1.896187, -1.729074, -1.612932, 0.0]


@functools.cache
def small_database() -> ConfigurationDatabase:
    return build_database(load_robot("ur5e"), step_deg=SMALL_STEP_DEG)


@pytest.fixture(scope="session")
def small_db() -> ConfigurationDatabase:
    return small_database()


def process_alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, exited but not yet reaped, counts as gone; Linux /proc)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def wait_gone(pid: int, seconds: float) -> bool:
    """Wait up to ``seconds`` for ``pid`` to be gone; True when it is."""
    end = time.monotonic() + seconds
    while process_alive(pid) and time.monotonic() < end:
        time.sleep(0.05)
    return not process_alive(pid)


def make_app(**settings: Any) -> FastAPI:
    """The service with the small database and no viewer (``settings`` as ``Settings`` fields)."""
    db = small_database()
    return create_app(Settings(**settings), robot=db.robot, database=db, start_viewer=False)


def make_client(**settings: Any) -> TestClient:
    return TestClient(make_app(**settings), raise_server_exceptions=False)
