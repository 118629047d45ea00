"""The controller in a process of its own: the promises of RELIABILITY.md across the process boundary.

In-process servers (``ServerThread``) with ``controller="process"`` for what the API process sees;
real ``hybrid-planner serve`` processes (``ServiceProcess``) for what needs signals: a hung API
holds the arm, a killed API leaves no controller behind, a killed controller turns /health 503.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
import websockets
from server_fixtures import PAPER_START_Q, SMALL_STEP_DEG, make_app, process_alive, wait_gone

from benchmarks.harness import ServerThread, ServiceProcess, port_is_free
from planner import ensure_database

GOAL = [0.42, 0.40, 0.26]
STALE_MS = 200.0


def _descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (Linux /proc)."""
    parent: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    parent[int(entry)] = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
    out, frontier = [], [pid]
    while frontier:
        p = frontier.pop()
        kids = [c for c, pp in parent.items() if pp == p]
        out += kids
        frontier += kids
    return out


@pytest.fixture()
def srv() -> Iterator[ServerThread]:
    with ServerThread(make_app(controller="process", stale_after_ms=STALE_MS), timeout=120) as s:
        yield s


def _task(url: str, **extra: Any) -> dict[str, Any]:
    body = {"goal": GOAL, "q_start": PAPER_START_Q, "max_tool_speed": 0.03, **extra}
    r = httpx.post(f"{url}/tasks", json=body, timeout=30)
    assert r.status_code == 201, r.text
    return r.json()


def _state_q(url: str) -> np.ndarray:
    async def one() -> np.ndarray:
        async with websockets.connect(url.replace("http", "ws") + "/ws/state") as ws:
            return np.array(json.loads(await ws.recv())["q"])

    return asyncio.run(one())


def test_the_control_loop_runs_in_another_process_that_health_reports(srv: ServerThread) -> None:
    h = httpx.get(f"{srv.url}/health").json()
    c = h["controller"]
    assert c["mode"] == "process" and c["pid"] != os.getpid() and process_alive(c["pid"])
    assert "niceness" in c["priority"] and c["api_link"] is None
    # the arm's state streams from the controller: a task started over HTTP moves it
    q0 = _state_q(srv.url)
    _task(srv.url)
    time.sleep(0.6)
    assert np.max(np.abs(_state_q(srv.url) - q0)) > 1e-3
    stats = httpx.get(f"{srv.url}/stats").json()
    assert stats["ticks"] > 10


def test_errors_of_the_controller_keep_their_status_and_body(srv: ServerThread) -> None:
    r = httpx.get(f"{srv.url}/tasks/nope")
    assert (
        r.status_code == 404 and r.json()["error"] == "UnknownTask" and "no task 'nope'" in r.json()["detail"]
    )
    r = httpx.delete(f"{srv.url}/obstacles/ghost")
    assert r.status_code == 404 and r.json()["error"] == "UnknownObstacle"
    r = httpx.post(f"{srv.url}/tasks", json={"goal": GOAL, "safety_distance": 0.001})
    assert r.status_code == 422 and "safety floor" in r.json()["detail"]
    _task(srv.url)
    r = httpx.post(f"{srv.url}/tasks", json={"goal": GOAL})
    assert r.status_code == 409 and r.json()["error"] == "TaskConflict"


def test_a_stale_feed_holds_the_arm_within_stale_after_across_the_boundary(srv: ServerThread) -> None:
    async def feed_then_go_silent() -> float:
        async with websockets.connect(f"{srv.ws_url}/ws/obstacles") as ws:
            frame = {"id": "far", "kind": "sphere", "position": [-0.8, -0.8, 1.5], "radius": 0.05}
            for k in range(30):
                await ws.send(json.dumps({"stamp": k * 0.02, "obstacles": [frame]}))
                assert "version" in json.loads(await ws.recv())
                await asyncio.sleep(0.02)
                if k == 5:
                    await asyncio.to_thread(_task, srv.url)
            t_last = time.monotonic()
            await asyncio.sleep(1.0)
            return t_last

    async def watch(seconds: float) -> list[tuple[float, np.ndarray]]:
        out = []
        async with websockets.connect(f"{srv.ws_url}/ws/state") as ws:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                m = json.loads(await ws.recv())
                out.append((time.monotonic(), np.array(m["q"])))
        return out

    async def both() -> tuple[float, list[tuple[float, np.ndarray]]]:
        w = asyncio.create_task(watch(2.2))
        t_last = await feed_then_go_silent()
        return t_last, await w

    t_last, samples = asyncio.run(both())
    moved = [t for (_, a), (t, b) in itertools.pairwise(samples) if not np.array_equal(a, b)]
    assert moved and moved[0] < t_last, "the task moved the arm while the feed ran"
    stopped_ms = (moved[-1] - t_last) * 1e3
    # stale_after, a control period, a /ws/state period and the publication's period
    assert stopped_ms <= STALE_MS + 3 * 20.0 + 10.0, stopped_ms
    assert httpx.get(f"{srv.url}/health").json()["feed_stale"] is True
    task = httpx.get(f"{srv.url}/tasks").json()[-1]
    assert task["state"] == "holding" and any(e["kind"] == "feed_stale" for e in task["events"])


def test_bad_frames_change_nothing_across_the_boundary(srv: ServerThread) -> None:
    good = {"id": "p", "kind": "sphere", "position": [0.6, 0.4, 0.3], "radius": 0.05}

    async def feed() -> list[dict]:
        async with websockets.connect(f"{srv.ws_url}/ws/obstacles") as ws:
            answers = []
            many = [{**good, "id": f"o{i}", "position": [0.6, -0.5 + 0.01 * i, 0.3]} for i in range(60)]
            for body in (
                {"stamp": 1.0, "obstacles": [good]},
                {"stamp": 2.0, "obstacles": [good, good]},  # repeated id: refused by the API's schema
                {"stamp": 3.0, "upsert": [{**good, "radius": -1}]},
                {"stamp": 4.0, "upsert": many[:50]},  # 51 obstacles: fine
                {"stamp": 5.0, "upsert": many[50:] + [{**good, "id": f"x{i}"} for i in range(10)]},  # 71
            ):
                await ws.send(json.dumps(body))
                answers.append(json.loads(await ws.recv()))
            return answers

    q0 = _state_q(srv.url)
    answers = asyncio.run(feed())
    assert "version" in answers[0] and "version" in answers[3]
    # the last is refused by the controller's world (its limit), with the controller's own error
    assert [answers[i].get("error") for i in (1, 2, 4)] == [
        "ValidationError",
        "ValidationError",
        "InvalidObstacle",
    ]
    assert answers[4]["stamp"] == 5.0 and "at most 64" in answers[4]["detail"]
    world = httpx.get(f"{srv.url}/obstacles").json()
    assert world["version"] == answers[3]["version"] and len(world["obstacles"]) == 51
    assert np.array_equal(_state_q(srv.url), q0)  # no task: nothing moved the arm


def test_a_dead_controller_turns_health_503_and_refuses_commands(srv: ServerThread) -> None:
    pid = httpx.get(f"{srv.url}/health").json()["controller"]["pid"]
    os.kill(pid, signal.SIGKILL)
    assert wait_gone(pid, 5.0)
    deadline = time.monotonic() + 5.0
    while httpx.get(f"{srv.url}/health").status_code != 503 and time.monotonic() < deadline:
        time.sleep(0.05)
    r = httpx.get(f"{srv.url}/health")
    assert r.status_code == 503 and r.json()["error"] == "ControllerUnavailable", r.text
    assert "died" in r.json()["detail"]
    r = httpx.post(f"{srv.url}/tasks", json={"goal": GOAL}, timeout=10)
    assert r.status_code == 503 and r.json()["error"] == "ControllerUnavailable"
    r = httpx.put(f"{srv.url}/obstacles", json={"obstacles": []}, timeout=10)
    assert r.status_code == 503
    assert httpx.get(f"{srv.url}/robot").status_code == 200  # the API itself keeps serving


# --- real `hybrid-planner serve` processes --------------------------------------------------------


@pytest.fixture(scope="module")
def env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    d = tmp_path_factory.mktemp("hpdb")
    old = os.environ.get("HYBRID_PLANNER_DATA_DIR")
    os.environ["HYBRID_PLANNER_DATA_DIR"] = str(d)
    try:
        ensure_database("ur5e", step_deg=SMALL_STEP_DEG, progress=False, warm_up=False)
    finally:
        if old is None:
            os.environ.pop("HYBRID_PLANNER_DATA_DIR", None)
        else:
            os.environ["HYBRID_PLANNER_DATA_DIR"] = old
    return {"HYBRID_PLANNER_DATA_DIR": str(d), "HYBRID_PLANNER_DB_STEP_DEG": str(SMALL_STEP_DEG)}


def test_a_hung_api_process_holds_the_arm_until_it_answers_again(env: dict[str, str]) -> None:
    with ServiceProcess(env={**env, "HYBRID_PLANNER_API_STALE_AFTER_MS": "300"}, timeout=120) as svc:
        assert svc.pid is not None
        _task(svc.url)
        time.sleep(0.5)
        q_before = _state_q(svc.url)
        os.kill(svc.pid, signal.SIGSTOP)  # the API hangs: no heartbeat, no request answered
        time.sleep(2.0)
        os.kill(svc.pid, signal.SIGCONT)
        q_after = _state_q(svc.url)
        events = httpx.get(f"{svc.url}/tasks").json()[-1]["events"]
        kinds = [e["kind"] for e in events]
        # held within api_stale_after (0.3 s at <= 1 rad/s per joint), not for the 2 s it hung
        assert np.max(np.abs(q_after - q_before)) < 0.45, (q_before, q_after)
        assert "feed_stale" in kinds  # the task's hold, told by the loop (reason: the API link)
        assert any("API process silent" in e["detail"] for e in events)
        assert httpx.get(f"{svc.url}/health").json()["controller"]["api_link"] is None  # back


def test_a_killed_api_process_leaves_no_controller_and_sigterm_stops_both(env: dict[str, str]) -> None:
    svc = ServiceProcess(env=env, viewer=True, timeout=120)
    with svc:
        assert svc._proc is not None
        pid = httpx.get(f"{svc.url}/health").json()["controller"]["pid"]
        assert httpx.post(f"{svc.url}/path", json=PATH, timeout=60).status_code == 200
        children = _descendants(svc._proc.pid)
        assert pid in children and len(children) >= 3  # the controller and the planning workers
        os.kill(svc._proc.pid, signal.SIGKILL)
        svc._proc.wait(10)
        left = [p for p in children if not wait_gone(p, 5.0)]
        assert not left, f"processes outlived a killed API process: {left}"
    svc = ServiceProcess(env=env, viewer=True, timeout=120)
    with svc:
        assert svc._proc is not None
        pid = httpx.get(f"{svc.url}/health").json()["controller"]["pid"]
        _task(svc.url)
        os.kill(svc._proc.pid, signal.SIGTERM)
        code = svc._proc.wait(timeout=20)
        time.sleep(0.3)
    out = "".join(svc.output)
    assert code == 0, out
    assert wait_gone(pid, 5.0)
    assert "task stopped, arm halted and holding" in out and "Traceback" not in out, out
    assert port_is_free(svc.port) and port_is_free(svc.viewer_port)


def test_the_database_copy_of_an_in_memory_database_is_removed(tmp_path: Path) -> None:
    app: Any = make_app(controller="process")
    with ServerThread(app, timeout=120):
        scratch = app.state.runtime.scratch
        assert scratch is not None and (scratch / "database.hpdb").is_file()
    assert not scratch.exists()


# --- planning worker processes ---------------------------------------------------------------------

RECONFIGURE = {
    "position": [0.45, 0.25, 0.25],
    "q": PAPER_START_Q,
    "obstacles": [{"id": "box", "kind": "box", "position": [0.45, 0.25, 0.4], "size": [0.3, 0.1, 0.1]}],
}
PATH = {"start": [0.42, 0.1, 0.26], "goal": [0.45, 0.25, 0.25], "obstacles": RECONFIGURE["obstacles"]}


def _without_timings(body: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in body.items() if k not in ("timings_ms", "time_ms")}


def test_worker_processes_answer_as_the_api_process_would() -> None:
    with (
        ServerThread(make_app(planning="process", planning_workers=2), timeout=120) as proc,
        ServerThread(make_app(planning="thread"), timeout=60) as thread,
    ):
        rt: Any = proc.server.config.app.state.runtime
        pids = set()
        for path, body in (("/reconfigure", RECONFIGURE), ("/path", PATH)):
            a = httpx.post(f"{proc.url}{path}", json=body, timeout=60)
            b = httpx.post(f"{thread.url}{path}", json=body, timeout=60)
            assert a.status_code == b.status_code == 200, (a.text, b.text)
            assert _without_timings(a.json()) == _without_timings(b.json())
        for _ in range(6):
            pids.update(rt.planning_pool.pids())
        assert pids and os.getpid() not in pids
        far = {**RECONFIGURE, "position": [3.0, 0.0, 0.2]}
        a, b = (
            httpx.post(f"{proc.url}/reconfigure", json=far),
            httpx.post(f"{thread.url}/reconfigure", json=far),
        )
        assert a.status_code == b.status_code == 422 and a.json() == b.json()


def test_a_full_pool_answers_429_with_retry_after_and_a_dead_worker_503_then_recovers() -> None:
    app: Any = make_app(planning="process", planning_workers=1, batch_workers=1, planning_queue=1)
    plan = {"goal": [0.42, 0.40, 0.26], "q_start": PAPER_START_Q, "max_duration_s": 30.0, "dt": 0.002}
    with ServerThread(app, timeout=120) as srv:

        async def two() -> list[httpx.Response]:
            async with httpx.AsyncClient(base_url=srv.url, timeout=120) as http:
                first = asyncio.create_task(http.post("/plan", json=plan))
                await asyncio.sleep(0.3)
                second = await http.post("/plan", json=plan)
                return [await first, second]

        first, second = asyncio.run(two())
        assert first.status_code == 200, first.text
        assert second.status_code == 429 and second.headers["retry-after"] == "1"
        assert second.json()["error"] == "PlanningBusy" and "planning_queue" in second.json()["detail"]

        pool = app.state.runtime.planning_pool
        assert httpx.post(f"{srv.url}/path", json=PATH, timeout=60).status_code == 200
        (pid,) = pool.pids()

        os.kill(pid, signal.SIGKILL)
        assert wait_gone(pid, 5.0)
        answers = []
        deadline = time.monotonic() + 60.0
        while (not answers or answers[-1].status_code != 200) and time.monotonic() < deadline:
            answers.append(httpx.post(f"{srv.url}/path", json=PATH, timeout=120))
        assert answers[0].status_code == 503 and answers[0].json()["error"] == "PlanningWorkerDied"
        # then a replacement answers (rarely a second 503 first, never anything else)
        assert answers[-1].status_code == 200 and len(answers) <= 3, [a.text for a in answers]
        assert all(a.status_code == 200 or a.json()["error"] == "PlanningWorkerDied" for a in answers)
        assert pool.pids() and pid not in pool.pids()
