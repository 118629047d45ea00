"""Reliability under load, on loopback: the service as its own process, clients hammering it.

``run(quick=False, rate=OFFERED_HZ)``:

- a real ``hybrid-planner serve`` subprocess (no viewer; database from the per-user cache, or
  ``$HYBRID_PLANNER_DATA_DIR``: the default eta = 4 deg, quick: eta = 8 deg);
- a 100 Hz ``/ws/obstacles`` feed (a person's forearm) and tasks running back and forth the
  whole time;
- ``CLIENTS`` = 20 concurrent HTTP clients (:class:`LeanHttp`, one keep-alive connection each)
  alternating ``POST /reconfigure`` and ``POST /path`` for 30 s (quick: 5 s), bounded in count
  as well: first closed-loop (saturating), then open-loop at ``rate`` requests/s per client;
- from ``GET /stats`` (cleared first): the control-loop period p50/p99 and jitter, the tick time;
- the service's VmRSS (``/proc/<pid>/status``) before and after, its CPU time per request, and
  the load generator's own CPU (it shares the machine's cores with the service);
- the viewers phase (:func:`_viewers`): ``VIEWERS`` = 200 ``/ws/state`` readers
  (:class:`LeanStateReader`) beside a running task and a 50 Hz feed for 30 s (quick: 8 s):
  ``viewers_state_rate_hz_min`` / ``_median`` (frames/s per reader), ``viewers_false_stale_holds``
  (``feed_stale`` events less than ``STALE_AFTER_S`` after a feed frame was sent),
  ``viewers_control_period_ms_p99``; ``python -m benchmarks.reliability viewers [--quick]`` runs it
  alone (:func:`run_viewers`);
- a short built-in fault run against the same process: bad HTTP bodies, bad feed frames, a frame
  over the hard limit, clients vanishing mid-request, the feed going silent during a task;
  ``bad_inputs_tried``, ``bad_inputs_5xx`` and ``faults_survived`` of ``faults_tried``.

The closed-loop clients send their next request when the last one is answered, so the service
is saturated and a request's latency is mostly its wait behind the other clients' (Little's
law: about ``CLIENTS / requests_per_s`` on average); ``reconfigure_planner_ms_p99`` is OMRM's
own time in the same requests. The open-loop phase (``offered_*``) is the latency at a stated
offered load below saturation, counted from each request's scheduled time. The target is
judged on the closed-loop figure.

``run(soak=MINUTES)`` (:func:`run_soak`): the closed-loop load for that long instead, sampling
the service's RSS every ``SOAK_SAMPLE_S``; reports its growth slope after a warm-up and its max.

Targets: zero 5xx; control-loop period p99 <= 2x nominal (20 ms -> 40 ms); POST /reconfigure
p99 <= 20 ms under load; with 200 viewers every reader >= 45 frames/s and no false stale hold. ``run`` also rewrites the figures in ``RELIABILITY.md`` (between the
``<!-- figures -->`` markers; a soak: the ``<!-- soak -->`` ones) when that file is there.

Everything binds 127.0.0.1 on OS-picked ports, and every loop is bounded in count and time.
"""

from __future__ import annotations

import asyncio
import base64
import bisect
import contextlib
import json
import math
import os
import socket
import struct
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.service import GOALS, PAPER_BOX, PAPER_START_Q, person

CLIENTS = 20
FEED_HZ = 100.0
MAX_REQUESTS = 200_000  # per run, whatever the duration (a soak: MAX_REQUESTS_PER_S a second)
MAX_REQUESTS_PER_S = 2_000
NOMINAL_PERIOD_MS = 20.0
TARGETS = {
    "http_5xx": 0,
    "idle_health_ms_p99": 5.0,
    "decision_ms_p99": 10.0,
    "control_period_ms_p99": 25.0,
    "hog_control_period_ms_p99": 25.0,
    "hog_decision_ms_p99": 10.0,
    "reconfigure_ms_p99_offered": 20.0,
}
OFFERED_HZ = 5.0  # the open-loop phase: requests/s per client (20 clients: 100/s)
PROBE_HZ = 20.0  # GET /health beside the clients: the floor of a request's latency
IDLE_S = 10.0  # the probe alone against the idle service first (no feed, no task, no client)
SOAK_SAMPLE_S = 5.0
SOAK_WARM_UP_S = 60.0
REPORT = Path(__file__).resolve().parents[1] / "RELIABILITY.md"  # the repository root
START, END = "<!-- figures:start -->", "<!-- figures:end -->"
SOAK_START, SOAK_END = "<!-- soak:start -->", "<!-- soak:end -->"

RECONFIGURE = {"position": [0.45, 0.25, 0.25], "q": PAPER_START_Q, "obstacles": [PAPER_BOX]}
PATH = {"start": [0.42, 0.1, 0.26], "goal": [0.45, 0.25, 0.25], "obstacles": [PAPER_BOX]}


def _pct(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def rss_mb(pid: int | None) -> float | None:
    """VmRSS of process ``pid`` [MiB] (Linux ``/proc``; None elsewhere)."""
    try:
        for line in open(f"/proc/{pid}/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


# --- load ---------------------------------------------------------------------------------------


async def _background(
    svc: Any,
    stop: asyncio.Event,
    counts: dict[str, int],
    *,
    feed_hz: float = FEED_HZ,
    sent: list[float] | None = None,
) -> None:
    """The feed at ``feed_hz`` (its send times [s, monotonic] appended to ``sent``) and tasks back and forth until ``stop``."""
    import httpx
    import websockets

    async with (
        websockets.connect(f"{svc.ws_url}/ws/obstacles", open_timeout=10) as ws,
        httpx.AsyncClient(base_url=svc.url, timeout=30) as http,
    ):

        async def drain() -> None:
            async for _ in ws:
                pass

        async def feed() -> None:
            t0, k = time.monotonic(), 0
            while not stop.is_set():
                t = time.monotonic() - t0
                await ws.send(json.dumps({"stamp": t, "obstacles": [person(t)]}))
                if sent is not None:
                    sent.append(time.monotonic())
                counts["feed_frames"] += 1
                k += 1
                await asyncio.sleep(max(0.0, t0 + k / feed_hz - time.monotonic()))

        async def tasks() -> None:
            i = 0
            while not stop.is_set():
                body: dict[str, Any] = {"goal": GOALS[i % 2], "max_tool_speed": 0.1}
                if i == 0:
                    body["q_start"] = PAPER_START_Q
                i += 1
                r = await http.post("/tasks", json=body)
                if r.status_code != 201:
                    await asyncio.sleep(0.1)
                    continue
                counts["tasks"] += 1
                tid = r.json()["id"]
                while not stop.is_set():
                    if (await http.get(f"/tasks/{tid}")).json()["state"] not in ("running", "holding"):
                        break
                    await asyncio.sleep(0.1)
            for t in (await http.get("/tasks")).json():
                if t["state"] in ("running", "holding"):
                    await http.delete(f"/tasks/{t['id']}")

        jobs = [asyncio.create_task(j) for j in (drain(), feed(), tasks())]
        await stop.wait()
        await asyncio.wait(jobs[2:], timeout=5)
        for j in jobs:
            j.cancel()
        await asyncio.gather(*jobs, return_exceptions=True)


class LeanHttp:
    """One keep-alive HTTP/1.1 connection on asyncio streams: the load generator's client.

    httpx spent ~0.4 of a core generating the 20 clients' load on the 2-core machine the
    service runs on; this sends pre-encoded bodies and reads ``Content-Length`` responses
    (all this service sends), so the CPU goes to the service being measured. A connection the
    server closed is reopened on the next request.
    """

    def __init__(self, host: str, port: int, *, timeout: float = 30.0):
        self.host, self.port, self.timeout = host, port, timeout
        self._reader: asyncio.StreamReader | None = None
        self._writer: asyncio.StreamWriter | None = None

    async def request(self, method: str, path: str, body: bytes = b"") -> tuple[int, bytes]:
        """Send one request and read its response: ``(status, body)``.

        Raises:
            OSError, asyncio.IncompleteReadError, TimeoutError, ValueError: a transport failure
            (the connection is dropped; the next request opens a new one).
        """
        try:
            return await asyncio.wait_for(self._exchange(method, path, body), self.timeout)
        except BaseException:
            await self.close()
            raise

    async def _exchange(self, method: str, path: str, body: bytes) -> tuple[int, bytes]:
        if self._writer is None:
            self._reader, self._writer = await asyncio.open_connection(self.host, self.port)
        assert self._reader is not None
        head = (
            f"{method} {path} HTTP/1.1\r\nHost: {self.host}:{self.port}\r\n"
            f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n\r\n"
        )
        self._writer.write(head.encode() + body)
        status = int((await self._reader.readuntil(b"\r\n")).split(b" ", 2)[1])
        length, close = None, False
        while (line := await self._reader.readuntil(b"\r\n")) != b"\r\n":
            name, _, value = line.partition(b":")
            name = name.strip().lower()
            if name == b"content-length":
                length = int(value)
            elif name == b"connection" and value.strip().lower() == b"close":
                close = True
        if length is None:
            raise ValueError(f"{method} {path}: response without Content-Length")
        data = await self._reader.readexactly(length)
        if close:
            await self.close()
        return status, data

    async def close(self) -> None:
        writer, self._reader, self._writer = self._writer, None, None
        if writer is not None:
            writer.close()
            with contextlib.suppress(OSError, ConnectionError):
                await writer.wait_closed()


def _requests() -> tuple[tuple[str, bytes], tuple[str, bytes]]:
    return ("/reconfigure", json.dumps(RECONFIGURE).encode()), ("/path", json.dumps(PATH).encode())


TRANSPORT_ERRORS = (OSError, asyncio.IncompleteReadError, TimeoutError, ValueError)  # what LeanHttp raises


async def _scheduled(t_mono: float) -> float:
    """Sleep until monotonic ``t_mono`` [s]; returns that time on the ``perf_counter`` clock, so a
    latency counts from the scheduled send (a late wake-up is part of it: no coordinated omission)."""
    await asyncio.sleep(max(0.0, t_mono - time.monotonic()))
    return t_mono - time.monotonic() + time.perf_counter()


async def _load(
    svc: Any,
    duration: float,
    *,
    rate_hz: float | None = None,
    rss_every_s: float | None = None,
    background: bool = True,
    clients: int = CLIENTS,
) -> dict[str, Any]:
    """``CLIENTS`` clients alternating /reconfigure and /path for ``duration`` s beside the feed and tasks.

    Args:
        rate_hz: None: closed loop (each client sends its next request when the last one is
            answered: the service is saturated). Else open loop: each client starts a request
            every ``1 / rate_hz`` s on a fixed schedule, and a latency counts from the request's
            scheduled time (a client still waiting for its previous answer sends late, and that
            wait is part of the latency: no coordinated omission).
        rss_every_s: also sample the service's VmRSS this often: ``rss`` = [(t [s], MiB), ...].
        background: run the feed and the tasks (False: the service idle but for the probe).
        clients: how many planning clients (0: only the probe).

    Beside the clients a probe sends ``GET /health`` (answered in the event loop, no
    planning) every ``1 / PROBE_HZ`` s on a fixed schedule: ``latencies["/health"]`` is what a
    trivial request waits under the same conditions, the floor of any request's latency.
    """
    import httpx

    stop = asyncio.Event()
    counts = {"feed_frames": 0, "tasks": 0}
    feeder = asyncio.create_task(_background(svc, stop, counts)) if background else None
    await asyncio.sleep(0.5)  # the feed and the first task are going
    async with httpx.AsyncClient(base_url=svc.url, timeout=30) as http:
        await http.delete("/stats")
    latencies: dict[str, list[float]] = {"/reconfigure": [], "/path": [], "/health": []}
    statuses: dict[int, int] = {}
    planner_ms: list[float] = []
    rss: list[tuple[float, float]] = []
    errors = 0
    budget = [max(MAX_REQUESTS, int(MAX_REQUESTS_PER_S * duration))]
    t_start = time.monotonic()
    deadline = t_start + duration
    plan = _requests()

    async def client(k: int) -> None:
        nonlocal errors
        http = LeanHttp("127.0.0.1", int(svc.port))
        i = k
        next_t = t_start + (k / CLIENTS) / rate_hz if rate_hz else 0.0  # spread the open-loop clients
        try:
            while time.monotonic() < deadline and budget[0] > 0:
                budget[0] -= 1
                path, body = plan[i % 2]
                i += 1
                if rate_hz:
                    t0 = await _scheduled(next_t)
                    next_t += 1.0 / rate_hz
                else:
                    t0 = time.perf_counter()
                try:
                    status, data = await http.request("POST", path, body)
                except TRANSPORT_ERRORS:
                    errors += 1
                    continue
                latencies[path].append((time.perf_counter() - t0) * 1e3)
                statuses[status] = statuses.get(status, 0) + 1
                if path == "/reconfigure" and status == 200:
                    planner_ms.append(float(json.loads(data)["timings_ms"].get("total", math.nan)))
        finally:
            await http.close()

    async def probe() -> None:
        http = LeanHttp("127.0.0.1", int(svc.port))
        next_t = t_start
        try:
            for _ in range(int(duration * PROBE_HZ) + 1):
                t0 = await _scheduled(next_t)
                if time.monotonic() >= deadline:
                    break
                next_t += 1.0 / PROBE_HZ
                try:
                    status, _ = await http.request("GET", "/health")
                except TRANSPORT_ERRORS:
                    continue
                if status == 200:
                    latencies["/health"].append((time.perf_counter() - t0) * 1e3)
        finally:
            await http.close()

    async def sample_rss() -> None:
        assert rss_every_s is not None
        while time.monotonic() < deadline:
            value = rss_mb(svc.pid)
            if value is not None:
                rss.append((time.monotonic() - t_start, value))
            await asyncio.sleep(rss_every_s)

    sampler = asyncio.create_task(sample_rss()) if rss_every_s else None
    cpu0, own0 = svc.cpu_seconds(), time.process_time()
    t0 = time.monotonic()
    await asyncio.gather(probe(), *(client(k) for k in range(clients)))
    elapsed = time.monotonic() - t0
    cpu1, own1 = svc.cpu_seconds(), time.process_time()
    if sampler is not None:
        await sampler
    async with httpx.AsyncClient(base_url=svc.url, timeout=30) as http:
        stats = (await http.get("/stats")).json()
    stop.set()
    if feeder is not None:
        await feeder
    total = sum(statuses.values()) + errors
    return {
        "elapsed_s": elapsed,
        "requests": total,
        "statuses": statuses,
        "transport_errors": errors,
        "latencies": latencies,
        "planner_ms": planner_ms,
        "stats": stats,
        "rss": rss,
        "service_cpu_s": None if cpu0 is None or cpu1 is None else cpu1 - cpu0,
        "generator_cpu_s": own1 - own0,
        **counts,
        "error_rate": (errors + sum(n for c, n in statuses.items() if c >= 400)) / max(total, 1),
    }


# --- viewers: many /ws/state readers --------------------------------------------------------------

VIEWERS = 200
VIEWERS_FEED_HZ = 50.0
VIEWERS_WARM_UP_S = 2.0  # after the last reader connected, before the window opens
STALE_AFTER_S = 0.2  # the service's default stale_after_ms
VIEWERS_TARGETS = {"viewers_state_rate_hz_min": 45.0, "viewers_false_stale_holds": 0}


class LeanStateReader:
    """One ``/ws/state`` connection on asyncio streams that counts the frames it reads in a window.

    The ``websockets`` client spends tens of microseconds a frame, and 200 readers at 50 Hz would
    take the load generator's share of the 2 cores; this reads frame headers and payloads and
    answers pings, nothing more. With ``keep_events`` it also decodes each frame and keeps the
    events (by id).
    """

    def __init__(self, host: str, port: int, *, keep_events: bool = False):
        self.host, self.port, self.keep_events = host, port, keep_events
        self.frames = 0  # text frames inside the window
        self.events: dict[int, dict[str, Any]] = {}
        self.window = (math.inf, math.inf)  # monotonic [s]
        self.closed_with: int | None = None

    async def run(self, connected: asyncio.Event | None = None) -> None:
        reader, writer = await asyncio.open_connection(self.host, self.port)
        try:
            key = base64.b64encode(os.urandom(16)).decode()
            writer.write(
                f"GET /ws/state HTTP/1.1\r\nHost: {self.host}:{self.port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n".encode()
            )
            head = await reader.readuntil(b"\r\n\r\n")
            if b" 101 " not in head.split(b"\r\n", 1)[0]:
                raise ConnectionError(f"/ws/state refused: {head[:80]!r}")
            if connected is not None:
                connected.set()
            await self._read(reader, writer)
        finally:
            writer.close()
            with contextlib.suppress(OSError, ConnectionError):
                await writer.wait_closed()

    async def _read(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        while True:
            b0, b1 = await reader.readexactly(2)
            n = b1 & 0x7F
            if n == 126:
                (n,) = struct.unpack("!H", await reader.readexactly(2))
            elif n == 127:
                (n,) = struct.unpack("!Q", await reader.readexactly(8))
            payload = await reader.readexactly(n)
            opcode = b0 & 0x0F
            if opcode == 0x1:
                now = time.monotonic()
                if self.window[0] <= now <= self.window[1]:
                    self.frames += 1
                if self.keep_events:
                    for e in json.loads(payload).get("events", ()):
                        self.events[int(e["id"])] = e
            elif opcode == 0x9:  # ping: answer with a masked pong
                mask = os.urandom(4)
                writer.write(
                    bytes([0x8A, 0x80 | n]) + mask + bytes(c ^ mask[i % 4] for i, c in enumerate(payload))
                )
            elif opcode == 0x8:
                self.closed_with = struct.unpack("!H", payload[:2])[0] if n >= 2 else 1005
                return


def false_stale_holds(events: list[dict[str, Any]], sent: list[float], window: tuple[float, float]) -> int:
    """``feed_stale`` events in ``window`` (monotonic [s]) whose last feed frame before them was sent
    less than ``STALE_AFTER_S`` earlier: the feed was on time, the service was late."""
    count = 0
    for e in events:
        t = float(e["t"])
        if e["kind"] != "feed_stale" or not window[0] <= t <= window[1]:
            continue
        i = bisect.bisect_right(sent, t)
        if i > 0 and t - sent[i - 1] < STALE_AFTER_S:
            count += 1
    return count


async def _viewers(svc: Any, duration: float, viewers: int = VIEWERS) -> dict[str, Any]:
    """``viewers`` /ws/state readers beside a running task and a ``VIEWERS_FEED_HZ`` feed for ``duration`` [s]."""
    import httpx

    stop = asyncio.Event()
    counts = {"feed_frames": 0, "tasks": 0}
    sent: list[float] = []
    feeder = asyncio.create_task(_background(svc, stop, counts, feed_hz=VIEWERS_FEED_HZ, sent=sent))
    readers = [LeanStateReader("127.0.0.1", int(svc.port), keep_events=(k == 0)) for k in range(viewers)]
    jobs = []
    for r in readers:  # one at a time: the handshakes must not stall the running task
        connected = asyncio.Event()
        jobs.append(asyncio.create_task(r.run(connected)))
        await asyncio.wait_for(connected.wait(), 30)
    await asyncio.sleep(VIEWERS_WARM_UP_S)
    async with httpx.AsyncClient(base_url=svc.url, timeout=30) as http:
        await http.delete("/stats")
        t0 = time.monotonic()
        window = (t0, t0 + duration)
        for r in readers:
            r.window = window
        cpu0, own0 = svc.cpu_seconds(), time.process_time()
        await asyncio.sleep(duration)
        cpu1, own1 = svc.cpu_seconds(), time.process_time()
        stats = (await http.get("/stats")).json()
    await asyncio.sleep(0.3)  # the window's last events reach reader 0
    stop.set()
    await feeder
    for j in jobs:
        j.cancel()
    await asyncio.gather(*jobs, return_exceptions=True)
    rates = sorted(r.frames / duration for r in readers)
    events = list(readers[0].events.values())
    return {
        "viewers": viewers,
        "viewers_duration_s": duration,
        "viewers_state_rate_hz_min": rates[0],
        "viewers_state_rate_hz_median": float(np.median(rates)),
        "viewers_false_stale_holds": false_stale_holds(events, sent, window),
        "viewers_stale_holds": sum(
            1 for e in events if e["kind"] == "feed_stale" and window[0] <= e["t"] <= window[1]
        ),
        "viewers_control_period_ms_p99": stats["period_ms"]["p99"],
        "viewers_decision_ms_p99": stats["decision_ms"]["p99"],
        "viewers_tick_ms_p99": stats["tick_ms"]["p99"],
        "viewers_feed_frames": counts["feed_frames"],
        "viewers_tasks_run": counts["tasks"],
        "viewers_closed_by_server": sum(1 for r in readers if r.closed_with is not None),
        "viewers_service_cores": None if cpu0 is None or cpu1 is None else (cpu1 - cpu0) / duration,
        "viewers_generator_cores": (own1 - own0) / duration,
        "stale_events": [
            {"t": e["t"], "detail": e.get("detail"), "since_window_s": e["t"] - window[0]}
            for e in events
            if e["kind"] == "feed_stale" and window[0] <= e["t"] <= window[1]
        ],
    }


def viewers_met(m: dict[str, Any]) -> dict[str, bool]:
    return {
        "viewers_state_rate_hz_min": m["viewers_state_rate_hz_min"]
        >= VIEWERS_TARGETS["viewers_state_rate_hz_min"],
        "viewers_false_stale_holds": m["viewers_false_stale_holds"]
        == VIEWERS_TARGETS["viewers_false_stale_holds"],
    }


def run_viewers(quick: bool = False) -> dict[str, Any]:
    """The viewers phase alone against a fresh service (30 s, quick: 8 s); writes no report."""
    from benchmarks.harness import ServiceProcess

    env = {"HYBRID_PLANNER_DB_STEP_DEG": "8"} if quick else {}
    with ServiceProcess(env=env, timeout=300) as svc:
        time.sleep(0.5)
        metrics = asyncio.run(_viewers(svc, 8.0 if quick else 30.0))
    stale_events = metrics.pop("stale_events")
    return {
        "suite": "reliability",
        "phase": "viewers",
        "quick": quick,
        "metrics": metrics,
        "targets": VIEWERS_TARGETS,
        "targets_met": viewers_met(metrics),
        "details": {"load_average": os.getloadavg(), "cpus": os.cpu_count(), "stale_events": stale_events},
    }


# --- a short fault run --------------------------------------------------------------------------

BAD_BODIES: list[tuple[str, str, bytes]] = [
    ("PUT", "/obstacles", b"{"),
    ("PUT", "/obstacles", b"[" * 50_000),
    (
        "PUT",
        "/obstacles",
        b'{"obstacles": [{"id": "a", "kind": "sphere", "position": [NaN, 0, 0], "radius": 1}]}',
    ),
    ("PUT", "/obstacles", b'{"obstacles": [{"id": "a", "kind": "blob", "position": [0, 0, 0]}]}'),
    (
        "PUT",
        "/obstacles",
        b'{"obstacles": [{"id": "a", "kind": "box", "position": [0, 0, 0], "size": [-1, 1, 1]}]}',
    ),
    (
        "PUT",
        "/obstacles",
        b'{"obstacles": [{"id": "\xe2\x80\xae", "kind": "sphere", "position": [0, 0, 0], "radius": 1}]}',
    ),
    ("PUT", "/obstacles", b"\xff\xfe"),
    ("POST", "/reconfigure", b'{"position": [0.4, 0.1, 0.3], "q": [1, 2, 3]}'),
    ("POST", "/reconfigure", b'{"position": [1e308, 0, 0], "q": [0, 0, 0, 0, 0, 0]}'),
    ("POST", "/path", b'{"start": [0, 0], "goal": "x"}'),
    ("POST", "/fk", b'{"q": [' + b"0.1," * 100_000 + b"0.1]}"),
    ("POST", "/tasks", b'{"goal": [Infinity, 0, 0]}'),
    ("POST", "/tasks", b'{"goal": [0.4, 0.1, 0.3], "q_start": [0, 0, 0, 0, 0, 0, 0]}'),
    ("POST", "/plan", b'{"goal": [0.4, 0.1, 0.3], "dt": 0}'),
    ("POST", "/replay", b'{"scenario": "../../etc/passwd"}'),
]
BAD_FRAMES: list[str | bytes] = [
    "{not json",
    b"\x00binary",
    json.dumps({"stamp": 1.0, "obstacles": [], "pad": "x" * (70 << 10)}),
    json.dumps({"stamp": 1.0, "obstacles": [{"kind": "blob"}]}),
    json.dumps({"stamp": "now", "obstacles": []}),
    json.dumps({"stamp": 2.0, "obstacles": [], "upsert": []}),
    "[" * 50_000,
]


def _vanish(port: int, request: bytes) -> None:
    s = socket.create_connection(("127.0.0.1", port), timeout=5)
    s.sendall(request)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # RST
    s.close()


async def _faults(svc: Any) -> dict[str, Any]:
    import httpx
    import websockets

    tried = fives = 0
    survived: dict[str, bool] = {}
    async with httpx.AsyncClient(base_url=svc.url, timeout=30) as http:

        async def healthy() -> bool:
            try:
                return (await http.get("/health")).status_code == 200
            except httpx.HTTPError:
                return False

        version0 = (await http.get("/obstacles")).json()["version"]
        for method, path, body in BAD_BODIES:
            r = await http.request(method, path, content=body, headers={"content-type": "application/json"})
            tried += 1
            fives += r.status_code >= 500
        survived["bad HTTP bodies (world unchanged)"] = (
            await healthy() and (await http.get("/obstacles")).json()["version"] == version0
        )

        async with websockets.connect(f"{svc.ws_url}/ws/obstacles", open_timeout=10, max_size=None) as ws:
            for frame in BAD_FRAMES:
                await ws.send(frame)
                reply = json.loads(await asyncio.wait_for(ws.recv(), 5))
                tried += 1
                fives += "error" not in reply
        survived["bad feed frames"] = await healthy()

        code = None
        async with websockets.connect(f"{svc.ws_url}/ws/obstacles", open_timeout=10, max_size=None) as ws:
            await ws.send("x" * (2 << 20))
            try:
                await asyncio.wait_for(ws.recv(), 5)
            except websockets.ConnectionClosed as exc:
                code = exc.rcvd.code if exc.rcvd else None
        survived["frame over the hard limit (1009)"] = code == 1009 and await healthy()

        port = int(svc.port)
        for k in range(30):
            if k % 2:
                _vanish(port, b"PUT /obstacles HTTP/1.1\r\nHost: x\r\nContent-Length: 999\r\n\r\n{")
            else:
                _vanish(port, b"GET /ws/state HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\n")
        survived["clients vanishing mid-request"] = await healthy()

        # The feed going silent during a task: the arm must hold within stale_after_ms.
        ok = False
        for t in (await http.get("/tasks")).json():
            if t["state"] in ("running", "holding"):
                await http.delete(f"/tasks/{t['id']}")
        async with websockets.connect(f"{svc.ws_url}/ws/obstacles", open_timeout=10) as ws:
            far = {"id": "far", "kind": "sphere", "position": [-0.8, -0.8, 1.5], "radius": 0.05}
            for k in range(10):
                await ws.send(json.dumps({"stamp": 1000.0 + k * 0.02, "obstacles": [far]}))
                await ws.recv()
                await asyncio.sleep(0.02)
            task_body = {"goal": GOALS[0], "max_tool_speed": 0.05}
            r = await http.post("/tasks", json=task_body)
            if r.status_code == 201:
                tid = r.json()["id"]
                await asyncio.sleep(0.6)  # silent
                task = (await http.get(f"/tasks/{tid}")).json()
                health = (await http.get("/health")).json()
                ok = health["feed_stale"] and task["state"] in ("holding", "done")
                await http.delete(f"/tasks/{tid}")
        survived["feed silent during a task (hold)"] = ok
    return {
        "bad_inputs_tried": tried,
        "bad_inputs_5xx": fives,
        "faults_tried": len(survived),
        "faults_survived": sum(survived.values()),
        "faults": survived,
    }


# --- hogs: one CPU-bound process per core beside the service ------------------------------------

HOG_CODE = "while True: pass"


async def _hog(svc: Any, duration: float) -> dict[str, Any]:
    """One busy-looping process per core at normal priority beside a task and a ``FEED_HZ`` feed.

    What an unrelated job (a compiler, another service) does to the controller: its period and
    its decisions, from ``/stats``, with no planning client.
    """
    import subprocess
    import sys

    hogs = [
        subprocess.Popen([sys.executable, "-c", HOG_CODE], stdin=subprocess.DEVNULL)
        for _ in range(os.cpu_count() or 1)
    ]
    try:
        load = await _load(svc, duration, clients=0)
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    stats = load["stats"]
    return {
        "hog_processes": len(hogs),
        "hog_control_period_ms_p99": stats["period_ms"]["p99"],
        "hog_decision_ms_p99": stats["decision_ms"]["p99"],
        "hog_decisions": stats["decisions"],
        "hog_health_ms_p99": _pct(load["latencies"]["/health"], 99),
        "hog_stats": stats,
    }


# --- the run ------------------------------------------------------------------------------------


def _metrics(load: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    lat = load["latencies"]
    n, cpu = load["requests"], load["service_cpu_s"]
    return {
        f"{prefix}requests": n,
        f"{prefix}requests_per_s": n / load["elapsed_s"],
        f"{prefix}reconfigure_ms_p50": _pct(lat["/reconfigure"], 50),
        f"{prefix}reconfigure_ms_p99": _pct(lat["/reconfigure"], 99),
        f"{prefix}reconfigure_planner_ms_p99": _pct(load["planner_ms"], 99),
        f"{prefix}path_ms_p50": _pct(lat["/path"], 50),
        f"{prefix}path_ms_p99": _pct(lat["/path"], 99),
        f"{prefix}health_ms_p50": _pct(lat["/health"], 50),
        f"{prefix}health_ms_p99": _pct(lat["/health"], 99),
        f"{prefix}control_period_ms_p99": load["stats"]["period_ms"]["p99"],
        f"{prefix}decision_ms_p99": load["stats"]["decision_ms"]["p99"],
        f"{prefix}service_cpu_ms_per_request": None if cpu is None else 1e3 * cpu / max(n, 1),
        f"{prefix}generator_cores": load["generator_cpu_s"] / load["elapsed_s"],
    }


PHASES = ("", "offered_", "viewers_", "hog_")  # the phases with a task and a feed (their metric prefixes)


def _at_most(value: float | None, target: float) -> bool:
    """A figure within its target (a missing one is not)."""
    return value is not None and value <= target


def _worst(metrics: dict[str, Any]) -> dict[str, Any]:
    """``control_period_ms_p99`` and ``decision_ms_p99`` of the worst phase, and which phase that was.

    The saturating load's own figures stay as ``load_control_period_ms_p99``, ``load_decision_ms_p99``.
    """
    out: dict[str, Any] = {
        "load_control_period_ms_p99": metrics.get("control_period_ms_p99"),
        "load_decision_ms_p99": metrics.get("decision_ms_p99"),
    }
    for name in ("control_period_ms_p99", "decision_ms_p99"):
        values: dict[str, float] = {}
        for p in PHASES:
            v = metrics.get(p + name)
            if v is not None:
                values[p or "load_"] = float(v)
        if values:
            phase = max(values, key=values.__getitem__)
            out[name] = values[phase]
            out[name.replace("_p99", "_worst_phase")] = phase.rstrip("_")
    return out


def run(quick: bool = False, rate: float = OFFERED_HZ, soak: float | None = None) -> dict[str, Any]:
    """The reliability suite (module docstring); returns ``{"suite": "reliability", "metrics": ...}``.

    Args:
        rate: the open-loop phase's rate per client [requests/s] (0: skip that phase).
        soak: instead of the suite, a soak of this many minutes (:func:`run_soak`).
    """
    if soak is not None:
        return run_soak(soak, quick=quick)
    from benchmarks.harness import ServiceProcess

    duration = 5.0 if quick else 30.0
    env = {"HYBRID_PLANNER_DB_STEP_DEG": "8"} if quick else {}
    with ServiceProcess(env=env, timeout=300) as svc:
        time.sleep(0.5)
        rss_before = rss_mb(svc.pid)
        idle = asyncio.run(_load(svc, IDLE_S if not quick else 2.0, background=False, clients=0))
        load = asyncio.run(_load(svc, duration))
        rss_after_load = rss_mb(svc.pid)
        offered = asyncio.run(_load(svc, duration, rate_hz=rate)) if rate > 0 else None
        viewers = asyncio.run(_viewers(svc, 8.0 if quick else 30.0))
        viewers_stale_events = viewers.pop("stale_events")
        hog = asyncio.run(_hog(svc, duration))
        hog_stats = hog.pop("hog_stats")
        faults = asyncio.run(_faults(svc))
        rss_after = rss_mb(svc.pid)
    stats = load["stats"]
    statuses = dict(load["statuses"])
    for c, k in (offered or {}).get("statuses", {}).items():
        statuses[c] = statuses.get(c, 0) + k
    fives = sum(n for c, n in statuses.items() if int(c) >= 500)
    metrics: dict[str, Any] = {
        "duration_s": round(load["elapsed_s"], 2),
        "clients": CLIENTS,
        "http_5xx": fives,
        "error_rate": load["error_rate"],
        **_metrics(load),
        "control_period_ms_p50": stats["period_ms"]["p50"],
        "control_period_ms_max": stats["period_ms"]["max"],
        "control_jitter_ms": stats["period_jitter_ms"],
        "tick_ms_p99": stats["tick_ms"]["p99"],
        "feed_frames": load["feed_frames"],
        "tasks_run": load["tasks"],
        "idle_health_ms_p50": _pct(idle["latencies"]["/health"], 50),
        "idle_health_ms_p99": _pct(idle["latencies"]["/health"], 99),
        "rss_mb_before": rss_before,
        "rss_mb_after_load": rss_after_load,
        "rss_mb_after": rss_after,
        **{k: v for k, v in faults.items() if k != "faults"},
        **viewers,
        **hog,
    }
    if offered is not None:
        metrics.update(_metrics(offered, "offered_"), offered_rate_per_client_hz=rate)
        metrics["offered_error_rate"] = offered["error_rate"]
        metrics["reconfigure_ms_p99_offered"] = metrics["offered_reconfigure_ms_p99"]
    metrics.update(_worst(metrics))
    met = {
        "http_5xx": fives + faults["bad_inputs_5xx"] == 0,
        **{k: _at_most(metrics.get(k), v) for k, v in TARGETS.items() if k != "http_5xx"},
        **viewers_met(metrics),
    }
    result = {
        "suite": "reliability",
        "quick": quick,
        "metrics": metrics,
        "targets": {**TARGETS, **VIEWERS_TARGETS},
        "targets_met": met,
        "details": {
            "statuses": {str(k): v for k, v in sorted(statuses.items())},
            "faults": faults["faults"],
            "load_average": os.getloadavg(),
            "cpus": os.cpu_count(),
            "stats": stats,
            "offered_stats": None if offered is None else offered["stats"],
            "viewers_stale_events": viewers_stale_events,
            "hog_stats": hog_stats,
        },
    }
    if REPORT.exists():
        write_figures(REPORT, result)
    return result


# --- a soak -------------------------------------------------------------------------------------


def rss_slope(samples: list[tuple[float, float]], warm_up_s: float) -> float | None:
    """Least-squares growth of ``samples`` [(t [s], RSS [MiB]), ...] after ``warm_up_s`` [MiB/min]."""
    tail = [(t, v) for t, v in samples if t >= warm_up_s]
    if len(tail) < 3:
        return None
    t, v = np.array(tail).T
    return float(np.polyfit(t / 60.0, v, 1)[0])


def run_soak(minutes: float, *, quick: bool = False) -> dict[str, Any]:
    """The suite's closed-loop load (20 clients, the feed, tasks) for ``minutes``, sampling the service's RSS.

    Reports the RSS before, its max and last, and its growth slope after a warm-up of
    ``max(SOAK_WARM_UP_S, 10 % of the run)`` [MiB/min] (a bounded service levels off: its
    slope tends to 0; a leak of one object per request would show as a steady climb). Rewrites
    the soak section of ``RELIABILITY.md``.
    """
    from benchmarks.harness import ServiceProcess

    duration = 60.0 * minutes
    warm_up = max(SOAK_WARM_UP_S, 0.1 * duration)
    env = {"HYBRID_PLANNER_DB_STEP_DEG": "8"} if quick else {}
    with ServiceProcess(env=env, timeout=300) as svc:
        time.sleep(0.5)
        rss_before = rss_mb(svc.pid)
        load = asyncio.run(_load(svc, duration, rss_every_s=SOAK_SAMPLE_S))
        health_ok = httpx_health(svc.url)
    rss = load["rss"]
    values = [v for _, v in rss]
    metrics = {
        "minutes": round(load["elapsed_s"] / 60.0, 2),
        **_metrics(load),
        "http_5xx": sum(n for c, n in load["statuses"].items() if int(c) >= 500),
        "error_rate": load["error_rate"],
        "tasks_run": load["tasks"],
        "feed_frames": load["feed_frames"],
        "rss_mb_before": rss_before,
        "rss_mb_max": max(values) if values else None,
        "rss_mb_last": values[-1] if values else None,
        "rss_warm_up_s": warm_up,
        "rss_mb_at_warm_up": next((v for t, v in rss if t >= warm_up), None),
        "rss_slope_mb_per_min": rss_slope(rss, warm_up),
        "health_after": health_ok,
    }
    result = {
        "suite": "reliability-soak",
        "quick": quick,
        "metrics": metrics,
        "details": {"rss": rss, "load_average": os.getloadavg(), "cpus": os.cpu_count()},
    }
    if REPORT.exists():
        write_soak(REPORT, result)
    return result


def httpx_health(url: str) -> bool:
    import httpx

    try:
        return httpx.get(f"{url}/health", timeout=10).status_code == 200
    except httpx.HTTPError:
        return False


def _fmt(v: Any, unit: str = "") -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return f"{v:.3g}{unit}" if abs(v) < 1000 else f"{v:.0f}{unit}"
    return f"{v}{unit}"


def figures_markdown(result: dict[str, Any]) -> str:
    m, met = result["metrics"], result["targets_met"]
    ok = {True: "met", False: "**missed**"}
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    load = result["details"]["load_average"]
    rows = [
        (
            "HTTP 5xx under load + fault run (target 0)",
            _fmt(m["http_5xx"] + m["bad_inputs_5xx"]),
            ok[met["http_5xx"]],
        ),
        ("error rate under load (4xx/transport)", _fmt(m["error_rate"]), ""),
        (
            f"requests ({m.get('clients', CLIENTS)} closed-loop keep-alive clients, saturating)",
            f"{m['requests']} in {m['duration_s']} s ({_fmt(m['requests_per_s'])}/s)",
            "",
        ),
        (
            "POST /reconfigure p50 / p99, saturated (the target is on the offered load below)",
            f"{_fmt(m['reconfigure_ms_p50'], ' ms')} / {_fmt(m['reconfigure_ms_p99'], ' ms')}",
            "",
        ),
        (
            "POST /reconfigure: OMRM's own time p99 (timings_ms.total)",
            _fmt(m["reconfigure_planner_ms_p99"], " ms"),
            "",
        ),
        (
            "POST /path p50 / p99, saturated",
            f"{_fmt(m['path_ms_p50'], ' ms')} / {_fmt(m['path_ms_p99'], ' ms')}",
            "",
        ),
    ]
    rows.append(
        (
            "GET /health p50 / p99 (the probe: a request with no planning): idle service (target p99 <= 5 ms) "
            "/ saturated (the same-run floor)",
            f"{_fmt(m.get('idle_health_ms_p50'), ' ms')} / {_fmt(m.get('idle_health_ms_p99'), ' ms')}; "
            f"{_fmt(m.get('health_ms_p50'), ' ms')} / {_fmt(m.get('health_ms_p99'), ' ms')}",
            ok[met["idle_health_ms_p99"]],
        )
    )
    if m.get("service_cpu_ms_per_request") is not None:
        rows.append(
            (
                "service CPU per request / load generator's CPU, saturated",
                f"{_fmt(m['service_cpu_ms_per_request'], ' ms')} / {_fmt(m['generator_cores'])} cores",
                "",
            )
        )
    if m.get("offered_requests") is not None:
        rate = m["offered_rate_per_client_hz"]
        rows += [
            (
                f"open loop: {_fmt(rate)} requests/s per client ({_fmt(rate * m.get('clients', CLIENTS))}/s offered)",
                f"{m['offered_requests']} answered ({_fmt(m['offered_requests_per_s'])}/s), "
                f"error rate {_fmt(m['offered_error_rate'])}",
                "",
            ),
            (
                "POST /reconfigure p50 / p99 at that offered load (target p99 <= 20 ms)",
                f"{_fmt(m['offered_reconfigure_ms_p50'], ' ms')} / {_fmt(m['offered_reconfigure_ms_p99'], ' ms')}",
                ok[met["reconfigure_ms_p99_offered"]],
            ),
            (
                "GET /health p50 / p99 at that offered load (the floor)",
                f"{_fmt(m.get('offered_health_ms_p50'), ' ms')} / {_fmt(m.get('offered_health_ms_p99'), ' ms')}",
                "",
            ),
            (
                "POST /path p50 / p99 / control period p99 at that offered load",
                f"{_fmt(m['offered_path_ms_p50'], ' ms')} / {_fmt(m['offered_path_ms_p99'], ' ms')} / "
                f"{_fmt(m['offered_control_period_ms_p99'], ' ms')}",
                "",
            ),
        ]
    rows += [
        (
            "control period p50 / p99 / max, saturated",
            f"{_fmt(m['control_period_ms_p50'], ' ms')} / {_fmt(m['load_control_period_ms_p99'], ' ms')} / "
            f"{_fmt(m['control_period_ms_max'], ' ms')}",
            "",
        ),
        (
            "control period p99, the worst phase (target <= 25 ms, period 20 ms)",
            f"{_fmt(m['control_period_ms_p99'], ' ms')} ({m.get('control_period_ms_worst_phase')})",
            ok[met["control_period_ms_p99"]],
        ),
        (
            "decision p99 (a world version's arrival to its command), the worst phase (target <= 10 ms)",
            f"{_fmt(m.get('decision_ms_p99'), ' ms')} ({m.get('decision_ms_worst_phase')})",
            ok[met["decision_ms_p99"]],
        ),
        ("control period jitter (std)", _fmt(m["control_jitter_ms"], " ms"), ""),
        ("control tick p99", _fmt(m["tick_ms_p99"], " ms"), ""),
        ("feed frames at 100 Hz / tasks run (saturated phase)", f"{m['feed_frames']} / {m['tasks_run']}", ""),
        (
            "service RSS before / after load / after faults",
            f"{_fmt(m['rss_mb_before'], ' MiB')} / {_fmt(m['rss_mb_after_load'], ' MiB')} / {_fmt(m['rss_mb_after'], ' MiB')}",
            "",
        ),
        (
            "bad inputs tried (HTTP bodies + feed frames) / answered 5xx",
            f"{m['bad_inputs_tried']} / {m['bad_inputs_5xx']}",
            "",
        ),
        (
            "faults survived",
            f"{m['faults_survived']} of {m['faults_tried']}",
            ok[m["faults_survived"] == m["faults_tried"]],
        ),
    ]
    if "viewers" in m:
        rows += [
            (
                f"viewers: {m['viewers']} /ws/state readers, a task and a 50 Hz feed for "
                f"{_fmt(m['viewers_duration_s'])} s: frames/s per reader, slowest / median (target >= 45)",
                f"{_fmt(m['viewers_state_rate_hz_min'])} / {_fmt(m['viewers_state_rate_hz_median'])}",
                ok[met["viewers_state_rate_hz_min"]],
            ),
            (
                "viewers: false stale-feed holds (feed on time; target 0) / control period p99",
                f"{m['viewers_false_stale_holds']} / {_fmt(m['viewers_control_period_ms_p99'], ' ms')}",
                ok[met["viewers_false_stale_holds"]],
            ),
        ]
    if "hog_processes" in m:
        rows += [
            (
                f"hog: {m['hog_processes']} busy-looping processes (one per core, normal priority) beside a task "
                "and a 100 Hz feed: control period p99 (target <= 25 ms)",
                _fmt(m["hog_control_period_ms_p99"], " ms"),
                ok[met["hog_control_period_ms_p99"]],
            ),
            (
                "hog: decision p99 (target <= 10 ms) / GET /health p99 beside them",
                f"{_fmt(m['hog_decision_ms_p99'], ' ms')} / {_fmt(m['hog_health_ms_p99'], ' ms')}",
                ok[met["hog_decision_ms_p99"]],
            ),
        ]
    lines = [
        f"Measured {when} by `hybrid-planner bench reliability{' --quick' if result['quick'] else ''}` "
        f"({result['details']['cpus']} cores, load average {load[0]:.2f} at the end).",
        "",
        "| figure | value | target |",
        "| --- | --- | --- |",
        *(f"| {a} | {b} | {c} |" for a, b, c in rows),
    ]
    return "\n".join(lines)


def soak_markdown(result: dict[str, Any]) -> str:
    m = result["metrics"]
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    load = result["details"]["load_average"]
    slope = m["rss_slope_mb_per_min"]
    rows = [
        ("duration", f"{_fmt(m['minutes'])} min", ""),
        ("requests / rate", f"{m['requests']} ({_fmt(m['requests_per_s'])}/s)", ""),
        ("HTTP 5xx / error rate", f"{m['http_5xx']} / {_fmt(m['error_rate'])}", ok_text(m["http_5xx"] == 0)),
        ("tasks run / feed frames", f"{m['tasks_run']} / {m['feed_frames']}", ""),
        (
            "POST /reconfigure p50 / p99 (saturated)",
            f"{_fmt(m['reconfigure_ms_p50'], ' ms')} / {_fmt(m['reconfigure_ms_p99'], ' ms')}",
            "",
        ),
        (
            "service RSS before / after warm-up / max / last",
            f"{_fmt(m['rss_mb_before'], ' MiB')} / {_fmt(m['rss_mb_at_warm_up'], ' MiB')} / "
            f"{_fmt(m['rss_mb_max'], ' MiB')} / {_fmt(m['rss_mb_last'], ' MiB')}",
            "",
        ),
        (
            f"RSS growth after the first {_fmt(m['rss_warm_up_s'])} s (least squares)",
            "n/a" if slope is None else f"{slope:+.3f} MiB/min",
            "",
        ),
        ("/health answers after the soak", "yes" if m["health_after"] else "no", ok_text(m["health_after"])),
    ]
    lines = [
        f"Measured {when} by `hybrid-planner bench reliability --soak {_fmt(m['minutes'])}"
        f"{' --quick' if result['quick'] else ''}` ({result['details']['cpus']} cores, load average "
        f"{load[0]:.2f} at the end; RSS sampled every {_fmt(SOAK_SAMPLE_S)} s).",
        "",
        "| figure | value | target |",
        "| --- | --- | --- |",
        *(f"| {a} | {b} | {c} |" for a, b, c in rows),
    ]
    return "\n".join(lines)


def ok_text(met: bool) -> str:
    return "met" if met else "**missed**"


def _replace_section(path: Path, start: str, end: str, body: str, title: str) -> None:
    text = path.read_text()
    block = f"{start}\n{body}\n{end}"
    if start in text and end in text:
        head, rest = text.split(start, 1)
        text = head + block + rest.split(end, 1)[1]
    else:
        text = text.rstrip("\n") + f"\n\n## {title}\n\n" + block + "\n"
    path.write_text(text)


def write_figures(path: Path, result: dict[str, Any]) -> None:
    """Replace the text between the figures markers of ``path`` (append the section when missing)."""
    _replace_section(path, START, END, figures_markdown(result), "Figures")


def write_soak(path: Path, result: dict[str, Any]) -> None:
    """Replace the text between the soak markers of ``path`` (append the section when missing)."""
    _replace_section(path, SOAK_START, SOAK_END, soak_markdown(result), "Soak")


def main(argv: list[str] | None = None) -> int:
    """``python -m benchmarks.reliability viewers [--quick] [--json PATH]``: one phase alone."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m benchmarks.reliability", description=main.__doc__)
    p.add_argument("phase", choices=("viewers",))
    p.add_argument("--quick", action="store_true")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    result = run_viewers(quick=args.quick)
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        Path(args.json).write_text(text)
    return 0 if all(result["targets_met"].values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
