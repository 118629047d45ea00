"""Benchmark of the running service on loopback: decision latency, feed throughput, /reconfigure over HTTP.

The service runs as its own process (``hybrid-planner serve``, no viewer), so the client driving
it shares no interpreter lock with it, as a sensor and an operator would not.

- ``decision_ms_p50/p99``: tasks run back and forth under a person (a capsule) streamed into
  ``/ws/obstacles`` at 100 Hz; the service's control loop timestamps each world version's arrival
  (the ingest reader, on receipt) and the end of the first control tick that planned with it
  (its command sent); ``GET /stats`` reports the distribution (``DELETE /stats`` clears it first).
- ``max_feed_rate_hz``: frames pushed at stepped rates for a few seconds each while a slow task
  runs; a rate counts as accepted when the sender achieved it, every frame was acknowledged (acks
  plus the frames they superseded), the 99th percentile of the ack lag (a frame's send to the ack
  of the version holding it) stays under ``MAX_LAG_MS`` and the lag does not grow from the first
  to the last quarter of the run. The highest accepted rate is reported.
- ``reconfigure_http_ms_p50/p99``: ``POST /reconfigure`` over one keep-alive HTTP connection,
  client-side wall time, on the paper's set-up (paper-sim-1: start, goal and the box in the
  request); ``reconfigure_free_*`` without obstacles, ``reconfigure_planner_ms_p50`` the planner's
  own time (``timings_ms.total``) and ``reconfigure_service_cpu_ms`` the service process's CPU
  time per request, to split HTTP overhead from OMRM and from waiting for a core.

- ``first_start_s``: a ``hybrid-planner serve`` process started with nothing cached (fresh temporary
  ``HYBRID_PLANNER_DATA_DIR`` for the database and ``NUMBA_CACHE_DIR`` for the compiled kernels)
  until ``GET /health`` answers 200: it builds the database and compiles every kernel;
  ``second_start_s`` the same with the same folders again (load, nothing compiled). ``details.start_up``
  keeps each start's phase lines (``start-up: …``, with their times).

On a shared machine the wall times include waiting for a core: ``details`` gives the load
average, and ``tick_cpu_ms_p99`` the control thread's own CPU time per tick.

Targets: decision_ms_p99 <= 10 at 100 Hz; >= 1,000 feed frames/s with bounded lag; POST
/reconfigure p50 <= 2 ms.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import tempfile
import time
import urllib.request
from typing import Any

import numpy as np

PAPER_START_Q = [3.088992, -1.761026, 1.896187, -1.729074, -1.612932, 0.0]
PAPER_GOAL = [0.45, 0.25, 0.25]
PAPER_BOX = {"id": "box", "kind": "box", "position": [0.45, 0.25, 0.4], "size": [0.3, 0.1, 0.1]}
GOALS = ([0.45, 0.45, 0.22], [0.42, 0.1, 0.26])  # under the person's reach, and back to the start
FEED_HZ = 100.0
MAX_LAG_MS = 50.0
TARGETS = {"decision_ms_p99": 10.0, "max_feed_rate_hz": 1000.0, "reconfigure_http_ms_p50": 2.0}


def person(t: float) -> dict:
    """A forearm (capsule along x) reaching in over the first goal, then swaying slowly along y."""
    reach = min(max(t, 0.0) / 0.6, 1.0)
    y = 0.75 - 0.3 * reach + (0.0 if reach < 1.0 else 0.04 * math.sin(2.0 * math.pi * (t - 0.6) / 3.0))
    return {
        "id": "person-arm",
        "kind": "capsule",
        "position": [0.45, y, 0.38],
        "orientation": [0.7071067811865476, 0.0, 0.7071067811865476, 0.0],
        "radius": 0.05,
        "length": 0.3,
    }


def _pct(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


# --- decision latency ---------------------------------------------------------------------------


async def _decisions(svc: Any, n_tasks: int) -> dict[str, Any]:
    import httpx
    import websockets

    async with (
        websockets.connect(f"{svc.ws_url}/ws/obstacles", open_timeout=10) as ws,
        httpx.AsyncClient(base_url=svc.url, timeout=30) as http,
    ):
        stop = asyncio.Event()

        async def drain() -> None:
            async for _ in ws:
                pass

        async def feed() -> None:
            t0 = time.monotonic()
            k = 0
            while not stop.is_set():
                t = time.monotonic() - t0
                await ws.send(json.dumps({"stamp": t, "obstacles": [person(t)]}))
                k += 1
                await asyncio.sleep(max(0.0, t0 + k / FEED_HZ - time.monotonic()))

        tasks = [asyncio.create_task(drain()), asyncio.create_task(feed())]
        await asyncio.sleep(0.3)
        await http.delete("/stats")
        states: list[str] = []
        try:
            for i in range(n_tasks):
                body: dict[str, Any] = {"goal": GOALS[i % 2]}
                if i == 0:
                    body["q_start"] = PAPER_START_Q
                r = await http.post("/tasks", json=body)
                if r.status_code != 201:
                    states.append(f"refused: {r.json().get('error')}")
                    continue
                tid = r.json()["id"]
                deadline = time.monotonic() + 20
                while True:
                    task = (await http.get(f"/tasks/{tid}")).json()
                    if task["state"] not in ("running", "holding") or time.monotonic() > deadline:
                        break
                    await asyncio.sleep(0.05)
                if task["state"] in ("running", "holding"):
                    await http.delete(f"/tasks/{tid}")
                states.append(task["state"])
            stats = (await http.get("/stats")).json()
        finally:
            stop.set()
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
    return {"stats": stats, "task_states": states}


# --- feed throughput ------------------------------------------------------------------------------


async def _flood(svc: Any, rate: float, duration: float) -> dict[str, Any]:
    import websockets

    frames = [json.dumps({"stamp": 0.0, "obstacles": [person(0.3)]})]  # template
    template = frames[0].replace('"stamp": 0.0', '"stamp": {stamp}')
    sent: dict[float, float] = {}
    acks: list[tuple[float, float, int]] = []  # (receive time, stamp, superseded)
    rejected = 0
    async with websockets.connect(f"{svc.ws_url}/ws/obstacles", open_timeout=10, max_queue=None) as ws:

        async def receive() -> None:
            nonlocal rejected
            async for m in ws:
                body = json.loads(m)
                if "version" in body:
                    acks.append((time.monotonic(), float(body["stamp"]), int(body.get("superseded", 0))))
                else:
                    rejected += 1

        reader = asyncio.create_task(receive())
        t0 = time.monotonic()
        k = 0
        while (now := time.monotonic()) - t0 < duration:
            due = int((now - t0) * rate)
            while k < due:
                stamp = k / rate
                sent[stamp] = time.monotonic()
                await ws.send(template.replace("{stamp}", repr(stamp)))
                k += 1
            await asyncio.sleep(0.001)
        elapsed = time.monotonic() - t0
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            if sum(1 + a[2] for a in acks) + rejected >= k:
                break
            await asyncio.sleep(0.01)
        reader.cancel()
        await asyncio.gather(reader, return_exceptions=True)
    covered = sum(1 + a[2] for a in acks)
    lags = [(r - sent[s]) * 1e3 for r, s, _ in acks if s in sent]
    q = max(1, len(lags) // 4)
    first, last = (float(np.median(lags[:q])), float(np.median(lags[-q:]))) if lags else (math.inf, math.inf)
    achieved = k / elapsed
    lag_p99 = _pct(lags, 99)
    ok = (
        achieved >= 0.95 * rate
        and covered == k
        and rejected == 0
        and lag_p99 is not None
        and lag_p99 <= MAX_LAG_MS
        and last <= first + 10.0
    )
    return {
        "rate_hz": rate,
        "achieved_hz": achieved,
        "frames": k,
        "acks": len(acks),
        "covered": covered,
        "rejected": rejected,
        "lag_ms_p50": _pct(lags, 50),
        "lag_ms_p99": lag_p99,
        "lag_ms_first_quarter": first,
        "lag_ms_last_quarter": last,
        "accepted": ok,
    }


async def _feed_rates(svc: Any, rates: tuple[float, ...], duration: float) -> list[dict[str, Any]]:
    import httpx

    out = []
    async with httpx.AsyncClient(base_url=svc.url, timeout=30) as http:
        # A slow task keeps the control loop planning while the frames pour in.
        r = await http.post(
            "/tasks", json={"goal": GOALS[0], "q_start": PAPER_START_Q, "max_tool_speed": 0.01}
        )
        tid = r.json().get("id") if r.status_code == 201 else None
        try:
            for rate in rates:
                res = await _flood(svc, rate, duration)
                out.append(res)
                if not res["accepted"]:
                    break
        finally:
            if tid is not None:
                await http.delete(f"/tasks/{tid}")
    return out


# --- POST /reconfigure -----------------------------------------------------------------------------


def _reconfigure(svc: Any, n: int) -> dict[str, Any]:
    """Client wall time per request over one keep-alive connection (``http.client``: the lightest
    stdlib client, so the numbers are the service's), the planner's own time, and the service
    process's CPU time per request (unaffected by other processes competing for the cores)."""
    import http.client

    out: dict[str, Any] = {}
    conn = http.client.HTTPConnection("127.0.0.1", svc.port, timeout=10)
    headers = {"Content-Type": "application/json"}
    try:
        for name, obstacles in (("paper", [PAPER_BOX]), ("free", [])):
            body = json.dumps({"position": PAPER_GOAL, "q": PAPER_START_Q, "obstacles": obstacles})
            wall, server = [], []
            cpu0 = 0.0
            for i in range(n + 20):
                if i == 20:  # after the warm-up (connection, caches)
                    cpu0 = svc.cpu_seconds() or 0.0
                t0 = time.perf_counter()
                conn.request("POST", "/reconfigure", body, headers)
                r = conn.getresponse()
                data = r.read()
                dt = (time.perf_counter() - t0) * 1e3
                assert r.status == 200, data
                if i >= 20:
                    wall.append(dt)
                    server.append(json.loads(data)["timings_ms"]["total"])
            cpu1 = svc.cpu_seconds()
            out[name] = {
                "p50": _pct(wall, 50),
                "p99": _pct(wall, 99),
                "planner_p50": _pct(server, 50),
                "service_cpu_ms_per_request": None if cpu1 is None else (cpu1 - cpu0) * 1e3 / n,
            }
    finally:
        conn.close()
    return out


def _start(env: dict[str, str], timeout: float) -> tuple[float, list[str]]:
    """Seconds from spawning ``hybrid-planner serve`` until ``GET /health`` answers 200, and its phase lines."""
    from benchmarks.harness import ServiceProcess

    t0 = time.perf_counter()
    with ServiceProcess(env, timeout=timeout) as svc:
        while True:
            try:
                with urllib.request.urlopen(f"{svc.url}/health", timeout=5.0) as reply:
                    if reply.status == 200:
                        break
            except OSError:
                pass
            if time.perf_counter() - t0 > timeout:
                raise RuntimeError("GET /health did not answer 200 in time:\n" + "".join(svc.output))
            time.sleep(0.05)
        elapsed = time.perf_counter() - t0
        lines = [ln.strip() for ln in svc.output if "start-up:" in ln or "ready:" in ln]
    return elapsed, lines


def start_times(step_deg: float, timeout: float = 1200.0) -> dict[str, Any]:
    """A first start with nothing cached and a second one with its caches: ``first_start_s``, ``second_start_s``.

    Both use fresh temporary folders for the database (``HYBRID_PLANNER_DATA_DIR``) and the
    compiled kernels (``NUMBA_CACHE_DIR``), removed afterwards.
    """
    with tempfile.TemporaryDirectory(prefix="hybrid-planner-first-start-") as tmp:
        env = {
            "HYBRID_PLANNER_DB_STEP_DEG": f"{step_deg:g}",
            "HYBRID_PLANNER_DATA_DIR": os.path.join(tmp, "data"),
            "NUMBA_CACHE_DIR": os.path.join(tmp, "numba"),
        }
        load_before = os.getloadavg()[0]
        first, first_lines = _start(env, timeout)
        second, second_lines = _start(env, timeout)
    return {
        "first_start_s": first,
        "second_start_s": second,
        "details": {"load_average_1min_before": load_before, "first": first_lines, "second": second_lines},
    }


# --- the suite ---------------------------------------------------------------------------------------


def run(quick: bool = False) -> dict:
    """Start the service, measure, stop it.

    Args:
        quick: the small database (eta = 8 deg, built in ~2 s when not cached), fewer tasks,
            rates and requests (a smoke run). Otherwise the default database (eta = 4 deg).

    Returns:
        ``{"suite": "service", "metrics": {...}, "details": {...}, "targets": {...}}``; times [ms].
    """
    from benchmarks.harness import ServiceProcess

    step_deg = 8.0 if quick else 4.0
    env = {"HYBRID_PLANNER_DB_STEP_DEG": f"{step_deg:g}", "HYBRID_PLANNER_CONTROL_RATE_HZ": "50"}
    rates = (1000.0, 2000.0, 4000.0) if quick else (500.0, 1000.0, 2000.0, 4000.0, 8000.0, 16000.0)
    with ServiceProcess(env) as svc:
        decisions = asyncio.run(_decisions(svc, n_tasks=2 if quick else 6))
        floods = asyncio.run(_feed_rates(svc, rates, duration=1.5 if quick else 3.0))
        reconf = _reconfigure(svc, n=100 if quick else 500)
    starts = start_times(step_deg)
    stats = decisions["stats"]
    accepted = [f["rate_hz"] for f in floods if f["accepted"]]
    metrics = {
        "decision_ms_p50": stats["decision_ms"]["p50"],
        "decision_ms_p99": stats["decision_ms"]["p99"],
        "decision_ms_max": stats["decision_ms"]["max"],
        "decisions": stats["decisions"],
        "tick_ms_p50": stats["tick_ms"]["p50"],
        "tick_ms_p99": stats["tick_ms"]["p99"],
        "tick_cpu_ms_p99": stats["tick_cpu_ms"]["p99"],
        "max_feed_rate_hz": max(accepted) if accepted else 0.0,
        "reconfigure_http_ms_p50": reconf["paper"]["p50"],
        "reconfigure_http_ms_p99": reconf["paper"]["p99"],
        "reconfigure_planner_ms_p50": reconf["paper"]["planner_p50"],
        "reconfigure_service_cpu_ms": reconf["paper"]["service_cpu_ms_per_request"],
        "reconfigure_free_http_ms_p50": reconf["free"]["p50"],
        "reconfigure_free_http_ms_p99": reconf["free"]["p99"],
        "first_start_s": starts["first_start_s"],
        "second_start_s": starts["second_start_s"],
    }
    met = {
        "decision_ms_p99": metrics["decision_ms_p99"] is not None
        and metrics["decision_ms_p99"] <= TARGETS["decision_ms_p99"],
        "max_feed_rate_hz": metrics["max_feed_rate_hz"] >= TARGETS["max_feed_rate_hz"],
        "reconfigure_http_ms_p50": metrics["reconfigure_http_ms_p50"] is not None
        and metrics["reconfigure_http_ms_p50"] <= TARGETS["reconfigure_http_ms_p50"],
    }
    return {
        "suite": "service",
        "metrics": metrics,
        "targets": {k: {"target": v, "met": met[k]} for k, v in TARGETS.items()},
        "details": {
            "database_step_deg": step_deg,
            "load_average_1min": os.getloadavg()[0],
            "cpus": os.cpu_count(),
            "feed_hz": FEED_HZ,
            "task_states": decisions["task_states"],
            "feed_rates": floods,
            "reconfigure": reconf,
            "start_up": starts["details"],
        },
    }
