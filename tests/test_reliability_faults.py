"""Faults: a bad database file, the feed dropping mid-task, the planner raising during a task, clients
vanishing mid-request, SIGTERM during a task.

Promises: a truncated, corrupt or wrong-version database file is detected, reported and rebuilt,
never used; a stale or lost feed stops motion within ``stale_after_ms``; an exception in the
planner ends the task ``failed`` with the reason while the arm holds and the server keeps
serving; SIGTERM during a task stops the arm, exits cleanly and frees both ports.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import logging
import os
import signal
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
import websockets
from server_fixtures import PAPER_START_Q, SMALL_STEP_DEG, make_app

from benchmarks.harness import ServerThread, ServiceProcess, port_is_free
from planner import DatabaseError, ensure_database, load_database
from planner.database import default_database_path

GOAL = [0.45, 0.25, 0.25]
STALE_MS = 200.0


# --- the database file -------------------------------------------------------------------------


def _truncate(p: Path) -> None:
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])


def _corrupt(p: Path) -> None:
    data = bytearray(p.read_bytes())
    i = len(data) - 4096  # in the data section
    data[i] ^= 0xFF
    p.write_bytes(bytes(data))


def _wrong_version(p: Path) -> None:
    data = bytearray(p.read_bytes())
    data[8:12] = struct.pack("<I", 999)  # the preamble: magic (8 bytes), then the format version
    p.write_bytes(bytes(data))


def _not_a_database(p: Path) -> None:
    p.write_bytes(b"hello" * 100)


FAULTS: dict[str, tuple[Callable[[Path], None], str]] = {
    "truncated": (_truncate, "truncated"),
    "corrupt": (_corrupt, "corrupt"),
    "wrong version": (_wrong_version, "format version 999"),
    "not a database": (_not_a_database, "not a hybrid-planner configuration database"),
}


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    d = tmp_path_factory.mktemp("hpdb")
    old = os.environ.get("HYBRID_PLANNER_DATA_DIR")
    os.environ["HYBRID_PLANNER_DATA_DIR"] = str(d)
    try:
        ensure_database("ur5e", step_deg=SMALL_STEP_DEG, progress=False, warm_up=False)
        yield d
    finally:
        if old is None:
            os.environ.pop("HYBRID_PLANNER_DATA_DIR", None)
        else:
            os.environ["HYBRID_PLANNER_DATA_DIR"] = old


@pytest.mark.parametrize("fault", sorted(FAULTS))
def test_a_bad_database_file_is_detected_reported_and_rebuilt(
    data_dir: Path, fault: str, caplog: pytest.LogCaptureFixture
) -> None:
    path = default_database_path("ur5e", SMALL_STEP_DEG)
    assert path.parent == data_dir and path.exists()
    good = load_database(path, "ur5e", SMALL_STEP_DEG, warm_up=False)
    expected = len(good.query(np.array([0.42, 0.1, 0.26])).index)
    del good
    damage, word = FAULTS[fault]
    damage(path)
    with pytest.raises(DatabaseError, match=word):  # never used: loading refuses it
        load_database(path, "ur5e", SMALL_STEP_DEG, warm_up=False)
    with caplog.at_level(logging.WARNING, logger="planner.database"):
        db = ensure_database("ur5e", step_deg=SMALL_STEP_DEG, progress=False, warm_up=False)
    assert any(word in r.getMessage() for r in caplog.records), [r.getMessage() for r in caplog.records]
    assert len(db.query(np.array([0.42, 0.1, 0.26])).index) == expected
    load_database(path, "ur5e", SMALL_STEP_DEG, warm_up=False)  # the rebuilt file is sound


# --- tasks on an in-process server ---------------------------------------------------------------


@pytest.fixture()
def srv() -> Iterator[ServerThread]:
    with ServerThread(make_app(stale_after_ms=STALE_MS), timeout=60) as s:
        yield s


def runtime(srv: ServerThread) -> Any:
    app: Any = srv.server.config.app
    return app.state.runtime


def start_task(srv: ServerThread, **extra: Any) -> dict[str, Any]:
    body = {"goal": GOAL, "q_start": PAPER_START_Q, "max_tool_speed": 0.03, **extra}
    r = httpx.post(f"{srv.url}/tasks", json=body, timeout=30)
    assert r.status_code == 201, r.text
    return r.json()


def watch_q(srv: ServerThread, seconds: float) -> list[tuple[float, np.ndarray]]:
    rt, out = runtime(srv), []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        out.append((time.monotonic(), rt.state.snapshot().q.copy()))
        time.sleep(0.002)
    return out


def last_motion(samples: list[tuple[float, np.ndarray]]) -> float:
    """Monotonic time of the last sample whose q differs from the previous one."""
    t_last = samples[0][0]
    for (_, a), (t, b) in itertools.pairwise(samples):
        if not np.array_equal(a, b):
            t_last = t
    return t_last


def test_the_feed_dropping_mid_task_holds_the_arm_within_stale_after(srv: ServerThread) -> None:
    async def feed_then_go_silent() -> float:
        async with websockets.connect(f"{srv.ws_url}/ws/obstacles") as ws:
            frame = {"id": "far", "kind": "sphere", "position": [-0.8, -0.8, 1.5], "radius": 0.05}
            for k in range(30):  # 0.6 s at 50 Hz, the task running
                await ws.send(json.dumps({"stamp": k * 0.02, "obstacles": [frame]}))
                await ws.recv()
                await asyncio.sleep(0.02)
                if k == 5:
                    start_task(srv)
            t_last = time.monotonic()
            await asyncio.sleep(1.0)  # connected but silent
            return t_last

    samples: list[tuple[float, np.ndarray]] = []
    watcher = threading.Thread(target=lambda: samples.extend(watch_q(srv, 2.0)))
    watcher.start()
    t_last_frame = asyncio.run(feed_then_go_silent())
    watcher.join()
    moving_before = [t for t in (last_motion(samples[: i + 50]) for i in range(0, 50)) if t]
    assert moving_before
    stopped_after_ms = (last_motion(samples) - t_last_frame) * 1e3
    print(f"arm stopped {stopped_after_ms:.0f} ms after the last frame (stale_after {STALE_MS:.0f} ms)")
    assert stopped_after_ms <= STALE_MS + 2 * 20.0 + 10.0
    health = httpx.get(f"{srv.url}/health").json()
    assert health["feed_stale"] is True
    task = httpx.get(f"{srv.url}/tasks").json()[-1]
    assert task["state"] == "holding" and any(e["kind"] == "feed_stale" for e in task["events"])


def test_a_slow_planner_tick_while_the_feed_drops_sends_nothing_late(srv: ServerThread) -> None:
    """A 0.6 s planner tick (> stale_after) that starts just before the feed goes silent, with the
    arm still moving: the watchdog halts it at the stale deadline (not when the tick ends), and
    the target computed by the slow tick is not sent."""
    rt = runtime(srv)
    commands: list[float] = []
    real_command = rt.driver.command

    def counting_command(q: Any) -> None:
        commands.append(time.monotonic())
        real_command(q)

    rt.driver.command = counting_command

    async def scenario() -> float:
        async with websockets.connect(f"{srv.ws_url}/ws/obstacles") as ws:
            frame = {"id": "far", "kind": "sphere", "position": [-0.8, -0.8, 1.5], "radius": 0.05}
            for k in range(25):
                await ws.send(json.dumps({"stamp": k * 0.02, "obstacles": [frame]}))
                await ws.recv()
                await asyncio.sleep(0.02)
                if k == 5:
                    start_task(srv)
            controller = rt.control.controller
            assert controller is not None
            real_tick = controller.tick

            def slow_tick(*args: Any) -> Any:
                time.sleep(0.6)
                return real_tick(*args)

            controller.tick = slow_tick
            t_last = time.monotonic()
            # Once a slow tick is under way, the arm is set moving toward a target 1 rad away
            # (1 s at the driver's speed): it must stop at the stale deadline, not when the tick ends.
            await asyncio.sleep(0.05)
            q_far = rt.driver.read()
            q_far[0] += 1.0 if q_far[0] < 0.0 else -1.0
            real_command(q_far)
            await asyncio.sleep(1.5)
            return t_last

    samples: list[tuple[float, np.ndarray]] = []
    watcher = threading.Thread(target=lambda: samples.extend(watch_q(srv, 2.2)))
    watcher.start()
    t_last_frame = asyncio.run(scenario())
    watcher.join()
    late = [t for t in commands if t > t_last_frame + STALE_MS / 1e3]
    assert not late, f"{len(late)} commands sent after the feed went stale"
    stopped_after_ms = (last_motion(samples) - t_last_frame) * 1e3
    print(f"slow tick: arm stopped {stopped_after_ms:.0f} ms after the last frame")
    assert stopped_after_ms <= STALE_MS + 50.0
    assert httpx.get(f"{srv.url}/health").json()["feed_stale"] is True


def test_an_exception_in_the_planner_fails_the_task_and_the_arm_holds(srv: ServerThread) -> None:
    task = start_task(srv)
    rt = runtime(srv)
    time.sleep(0.2)
    controller = rt.control.controller
    assert controller is not None

    def boom(*args: Any) -> None:
        raise RuntimeError("injected planner fault")

    controller.tick = boom
    deadline = time.monotonic() + 2.0
    while httpx.get(f"{srv.url}/tasks/{task['id']}").json()["state"] != "failed":
        assert time.monotonic() < deadline, "the task did not fail"
        time.sleep(0.02)
    ended = httpx.get(f"{srv.url}/tasks/{task['id']}").json()
    assert "injected planner fault" in json.dumps(ended)
    samples = watch_q(srv, 0.5)
    assert all(np.array_equal(samples[0][1], q) for _, q in samples), "the arm moved after the fault"
    assert httpx.get(f"{srv.url}/health").status_code == 200
    ticks = httpx.get(f"{srv.url}/stats").json()["ticks"]
    time.sleep(0.2)
    assert httpx.get(f"{srv.url}/stats").json()["ticks"] > ticks  # the loop still runs
    start_task(srv)  # and a new task can start


def test_clients_vanishing_mid_request_do_not_hurt_the_server(srv: ServerThread) -> None:
    ticks = httpx.get(f"{srv.url}/stats").json()["ticks"]
    t0 = time.monotonic()
    for k in range(60):
        s = socket.create_connection(("127.0.0.1", srv.port), timeout=5)
        if k % 3 == 0:  # body announced, half sent
            s.sendall(b"PUT /obstacles HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n")
            s.sendall(b'Content-Length: 1000\r\n\r\n{"obstacles": [')
        elif k % 3 == 1:  # headers cut short
            s.sendall(b"POST /path HTTP/1.1\r\nHost: x\r\nContent-Le")
        else:  # a whole slow request, gone before the answer
            body = json.dumps({"goal": GOAL, "q_start": PAPER_START_Q, "max_duration_s": 2.0}).encode()
            s.sendall(
                b"POST /plan HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                + f"Content-Length: {len(body)}\r\n\r\n".encode()
                + body
            )
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        s.close()
    assert httpx.get(f"{srv.url}/obstacles").json()["version"] == 0  # no half-applied update
    assert httpx.get(f"{srv.url}/health", timeout=10).status_code == 200
    elapsed = time.monotonic() - t0
    assert httpx.get(f"{srv.url}/stats").json()["ticks"] - ticks >= 0.5 * 50 * elapsed


# --- SIGTERM on a subprocess server --------------------------------------------------------------


def test_sigterm_during_a_task_holds_the_arm_exits_cleanly_and_frees_both_ports(data_dir: Path) -> None:
    env = {"HYBRID_PLANNER_DATA_DIR": str(data_dir), "HYBRID_PLANNER_DB_STEP_DEG": str(SMALL_STEP_DEG)}
    _corrupt(default_database_path("ur5e", SMALL_STEP_DEG))  # the service must rebuild it, not use it
    svc = ServiceProcess(env=env, viewer=True, timeout=120)
    with svc:
        assert svc._proc is not None
        body = {"goal": GOAL, "q_start": PAPER_START_Q, "max_tool_speed": 0.03}
        r = httpx.post(f"{svc.url}/tasks", json=body, timeout=30)
        assert r.status_code == 201, r.text
        time.sleep(0.3)
        assert httpx.get(f"{svc.url}/tasks").json()[-1]["state"] in ("running", "holding")
        os.kill(svc._proc.pid, signal.SIGTERM)
        code = svc._proc.wait(timeout=20)
        time.sleep(0.3)  # the drain thread reads the last lines
    out = "".join(svc.output)
    assert code == 0, out
    assert "corrupt" in out  # the damaged database was reported (and rebuilt)
    assert "task stopped, arm halted and holding" in out
    assert "Application shutdown complete" in out
    assert "Traceback" not in out, out
    assert port_is_free(svc.port) and port_is_free(svc.viewer_port)
