"""The whole service end to end: a REAL uvicorn server on a free loopback port, a person (a capsule)
streamed into /ws/obstacles at 100 Hz with the `websockets` client while a task runs, /ws/state recorded.

Checks, independently of the planner: every configuration the arm reported (and the motion between
two reports) is collision-free against the obstacles of the world version it was reported with, using
python-fcl on the URDF's own collision cylinders placed by yourdfpy's kinematics. Then the watchdog:
the feed stops during a second task, the arm holds with a ``feed_stale`` event within
``stale_after_ms`` + one control period, and the task resumes and ends when frames come back.
"""

from __future__ import annotations

import asyncio
import json
import time
from dataclasses import dataclass, field

import fcl
import httpx
import numpy as np
import pytest
import websockets
import yourdfpy
from server_fixtures import PAPER_START_Q, make_app

from benchmarks.harness import ServerThread, port_is_free
from planner import make_obstacle

RATE_HZ = 100.0
STALE_MS = 200.0
CONTROL_HZ = 50.0
GOAL = [0.45, 0.45, 0.22]
BACK = [0.42, 0.1, 0.26]  # the paper start's tool position
JITTER_S = 0.01  # scheduling slack of the control thread on a shared 2-core machine
PERSON = {"radius": 0.05, "length": 0.3, "x": 0.45, "z": 0.38, "y0": 0.75, "y1": 0.45, "reach_s": 0.6}


def person(t: float) -> dict:
    """A person's forearm (a horizontal capsule along x) reaching in along -y over the goal, then staying."""
    p = PERSON
    s = min(max(t, 0.0) / p["reach_s"], 1.0)
    vy = (p["y1"] - p["y0"]) / p["reach_s"] if s < 1.0 else 0.0
    return {
        "id": "person-arm",
        "kind": "capsule",
        "position": [p["x"], p["y0"] + s * (p["y1"] - p["y0"]), p["z"]],
        "orientation": [0.7071067811865476, 0.0, 0.7071067811865476, 0.0],
        "radius": p["radius"],
        "length": p["length"],
        "velocity": [0.0, vy, 0.0],
    }


# --- the independent collision check ---------------------------------------------------------


class UrdfCollisionModel:
    """The URDF's collision cylinders as python-fcl objects, posed by yourdfpy (not by the planner)."""

    def __init__(self, urdf_path: str):
        self.urdf = yourdfpy.URDF.load(urdf_path, build_scene_graph=True, load_meshes=False)
        self.parts = []
        for link in self.urdf.robot.links:
            for c in link.collisions:
                cyl = c.geometry.cylinder
                assert cyl is not None, f"{link.name}: only cylinders are expected in our URDF"
                origin = np.eye(4) if c.origin is None else np.asarray(c.origin)
                obj = fcl.CollisionObject(fcl.Cylinder(cyl.radius, cyl.length), fcl.Transform())
                self.parts.append((link.name, origin, obj))
        assert len(self.parts) >= 6

    def min_distance(self, q: np.ndarray, obstacles: list[fcl.CollisionObject]) -> float:
        """Smallest link-obstacle distance [m] at ``q``; 0 when any pair touches or overlaps."""
        self.urdf.update_cfg(q)
        d_min = np.inf
        for link, origin, obj in self.parts:
            T = self.urdf.get_transform(link, self.urdf.base_link) @ origin
            obj.setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))
            for ob in obstacles:
                if fcl.collide(obj, ob, fcl.CollisionRequest(), fcl.CollisionResult()) > 0:
                    return 0.0
                d_min = min(d_min, fcl.distance(obj, ob, fcl.DistanceRequest(), fcl.DistanceResult()))
        return float(d_min)


def fcl_obstacles(specs: list[dict]) -> list[fcl.CollisionObject]:
    out = []
    for s in specs:
        o = make_obstacle(
            s["id"],
            s["kind"],
            s["position"],
            orientation=s.get("orientation"),
            radius=s.get("radius"),
            length=s.get("length"),
            size=s.get("size"),
        )
        geom = fcl.Capsule(o.radius, o.length) if o.kind == "capsule" else fcl.Box(*o.size)
        out.append(fcl.CollisionObject(geom, fcl.Transform(o.rotation, o.position)))
    return out


# --- the run ----------------------------------------------------------------------------------


@dataclass
class Run:
    states: list[dict] = field(default_factory=list)  # every /ws/state frame
    sent: dict[float, list[dict]] = field(default_factory=dict)  # stamp -> the frame's obstacles
    acks: dict[int, float] = field(default_factory=dict)  # world version -> stamp of its newest frame
    tasks: list[str] = field(default_factory=list)
    last_frame_stamp: float | None = None  # server monotonic time the last frame before the pause was applied

    def obstacles_of(self, version: int) -> list[dict]:
        return [] if version not in self.acks else self.sent[self.acks[version]]

    def events(self, kind: str) -> list[dict]:
        return [e for s in self.states for e in s["events"] if e["kind"] == kind]


@pytest.fixture(scope="module")
def served():
    app = make_app(stale_after_ms=STALE_MS, control_rate_hz=CONTROL_HZ)
    with ServerThread(app) as srv:
        yield srv, app
    assert port_is_free(srv.port)


async def _wait(pred, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        await asyncio.sleep(0.005)


async def _run(srv, app) -> Run:
    run = Run()
    feeding = asyncio.Event()
    feeding.set()

    def task_state(task_id: str) -> str | None:
        for s in reversed(run.states):
            if s["task"]["id"] == task_id:
                return s["task"]["state"]
        return None

    async with (
        websockets.connect(f"{srv.ws_url}/ws/state", open_timeout=5) as state_ws,
        websockets.connect(f"{srv.ws_url}/ws/obstacles", open_timeout=5) as feed_ws,
        httpx.AsyncClient(base_url=srv.url, timeout=10) as http,
    ):

        async def read_state() -> None:
            async for m in state_ws:
                run.states.append(json.loads(m))

        async def read_acks() -> None:
            async for m in feed_ws:
                ack = json.loads(m)
                assert "version" in ack, ack
                run.acks[ack["version"]] = ack["stamp"]

        async def feed() -> None:
            t0 = time.monotonic()
            k = 0
            while True:
                await feeding.wait()
                t = time.monotonic() - t0
                obstacles = [person(t)]
                run.sent[t] = obstacles
                await feed_ws.send(json.dumps({"stamp": t, "obstacles": obstacles}))
                k += 1
                await asyncio.sleep(max(0.0, t0 + k / RATE_HZ - time.monotonic()))

        readers = [asyncio.create_task(c) for c in (read_state(), read_acks(), feed())]
        try:
            await _wait(lambda: bool(run.acks), 5, "the first ack")
            # 1. A task while the person reaches in over the goal.
            r = await http.post("/tasks", json={"goal": GOAL, "q_start": PAPER_START_Q})
            assert r.status_code == 201, r.text
            run.tasks.append(r.json()["id"])
            await _wait(lambda: task_state(run.tasks[0]) in ("done", "failed"), 20, "the first task")
            # 2. Back to the start; the feed stops for 0.5 s on the way.
            r = await http.post("/tasks", json={"goal": BACK})
            assert r.status_code == 201, r.text
            run.tasks.append(r.json()["id"])
            await asyncio.sleep(0.25)
            feeding.clear()
            await asyncio.sleep(0.05)  # a frame being sent lands
            run.last_frame_stamp = app.state.runtime.world.snapshot().stamp
            await asyncio.sleep(0.5)
            feeding.set()
            await _wait(lambda: task_state(run.tasks[1]) in ("done", "failed"), 20, "the second task")
            await asyncio.sleep(0.1)
        finally:
            for t in readers:
                t.cancel()
            await asyncio.gather(*readers, return_exceptions=True)
    return run


def test_a_task_under_a_100_hz_person_feed_is_collision_free_and_the_watchdog_holds_and_resumes(served, ur5e):
    srv, app = served
    run = asyncio.run(_run(srv, app))

    # The first task reached the goal while the person reached in.
    first = httpx.get(f"{srv.url}/tasks/{run.tasks[0]}").json()
    assert first["state"] == "done", first["events"][-5:]
    assert first["counts"].get("replan", 0) >= 2  # the person moved into the path
    assert len(run.sent) > 100 and len(run.acks) > 50

    # Every reported configuration, and the motion between reports, is clear of the person.
    model = UrdfCollisionModel(str(ur5e.urdf_path))
    checked, d_min = 0, np.inf
    prev = None
    for s in run.states:
        q = np.array(s["q"])
        candidates = [q] if prev is None else list(prev[0] + np.linspace(0, 1, 4)[1:, None] * (q - prev[0]))
        worlds = [run.obstacles_of(s["world_version"])] + ([] if prev is None else [prev[1]])
        for obstacles in worlds:
            if not obstacles:
                continue
            fo = fcl_obstacles(obstacles)
            for qi in candidates:
                d_min = min(d_min, model.min_distance(qi, fo))
                checked += 1
        prev = (q, run.obstacles_of(s["world_version"]))
    assert checked > 200
    assert d_min > 0.0, "a reported configuration touches the person"

    # The watchdog: holding with feed_stale within stale_after + one control period of the last frame.
    second = httpx.get(f"{srv.url}/tasks/{run.tasks[1]}").json()
    assert second["state"] == "done", second["events"][-5:]
    kinds = [e["kind"] for e in second["events"]]
    assert "feed_stale" in kinds and "resync" in kinds and kinds.index("feed_stale") < kinds.index("resync")
    assert run.last_frame_stamp is not None
    (stale,) = run.events("feed_stale")
    print(
        [(e["kind"], round(e["t"], 3), round(e["time_ms"], 1)) for e in second["events"]],
        httpx.get(f"{srv.url}/stats").json(),
    )
    detected = stale["t"] - run.last_frame_stamp  # both server monotonic times
    budget = STALE_MS / 1000 + 1 / CONTROL_HZ
    assert STALE_MS / 1000 < detected <= budget + JITTER_S, (
        f"feed_stale {detected:.4f} s after the last frame"
    )
    i_stale = next(i for i, s in enumerate(run.states) if any(e["kind"] == "feed_stale" for e in s["events"]))
    i_ok = next(i for i, s in enumerate(run.states) if any(e["kind"] == "feed_ok" for e in s["events"]))
    held = run.states[i_stale + 1 : i_ok]
    assert len(held) >= 10  # 0.3 s of holding at the state rate
    assert all(s["task"]["state"] == "holding" for s in held)
    np.testing.assert_allclose([s["q"] for s in held], [held[0]["q"]] * len(held), atol=1e-12)  # it holds
    assert run.states[i_ok]["task"]["state"] in ("running", "holding", "done")
    print(
        f"e2e: {checked} configurations checked, min clearance {d_min:.4f} m; feed_stale after {detected:.4f} s"
    )
