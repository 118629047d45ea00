"""A small typed Python client of the service: REST with httpx, the two WebSockets with websockets.

Example::

    c = HybridPlannerClient("http://127.0.0.1:8000")          # token=... when the service has one
    c.put_obstacles([{"id": "p", "kind": "capsule", "position": [0.5, 0.3, 0.3], "radius": 0.1,
                      "length": 0.6, "role": "person"}])
    task = c.start_task([0.4, -0.2, 0.3])
    async for state in c.stream_state(): ...                   # /ws/state, at the control rate
    async with c.feed() as feed:                               # /ws/obstacles
        answer = await feed.send_wait({"stamp": 0.0, "obstacles": []})

Every refusal raises :class:`ClientError` (the service's ``{error, detail}`` body); so does a
service that cannot be reached (status 0). Positions [m] in the robot base frame, ``q`` [rad].
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections import deque
from collections.abc import AsyncIterator, Callable, Mapping, Sequence
from typing import Any, cast

import httpx
import websockets
from websockets.asyncio.client import ClientConnection
from websockets.exceptions import ConnectionClosed, InvalidStatus

from server.clients.wire import (
    FeedAnswer,
    Fk,
    Health,
    Json,
    Path,
    Plan,
    Reconfiguration,
    Replay,
    Robot,
    Scenario,
    State,
    Task,
    World,
)

Vec = Sequence[float]
HANDSHAKE_HINT = " (a missing or wrong token, or an Origin the service does not allow)"


class ClientError(Exception):
    """A request the service refused (``status``: HTTP status; 0 when it could not be reached).

    ``error`` and ``detail`` come from the service's ``{error, detail, ...}`` body (``body``: all of it).
    """

    def __init__(self, status: int, error: str, detail: Any, body: Json | None = None):
        super().__init__(f"{status} {error}: {detail}" if status else f"{error}: {detail}")
        self.status, self.error, self.detail, self.body = status, error, detail, body or {}


def _ws_url(base_url: str, path: str) -> str:
    scheme, sep, rest = base_url.rstrip("/").partition("://")
    return {"https": "wss", "http": "ws"}.get(scheme, scheme) + sep + rest + path


def _refused(url: str, exc: Exception) -> ClientError:
    if isinstance(exc, InvalidStatus):  # the handshake's HTTP answer, with the service's error body if any
        r = exc.response
        try:
            body = json.loads(r.body or b"")
            return ClientError(r.status_code, body["error"], body["detail"], body)
        except (ValueError, TypeError, KeyError):
            return ClientError(r.status_code, r.reason_phrase, f"{url} refused the handshake{HANDSHAKE_HINT}")
    return ClientError(0, type(exc).__name__, f"cannot reach {url}: {exc}")


class FeedSender:
    """An open ``/ws/obstacles`` connection: :meth:`send` frames, read their answers.

    ``answered`` counts frames answered (an ack answers ``len(stamps)`` frames), ``version`` is the
    newest acknowledged world version; the last ``keep`` answers wait in a queue for :meth:`answer`.
    """

    def __init__(self, ws: ClientConnection, keep: int = 1000):
        self._ws = ws
        self._answers: deque[FeedAnswer] = deque(maxlen=keep)
        self._arrived = asyncio.Event()
        self.sent = self.acks = self.answered = 0
        self.errors: list[FeedAnswer] = []
        self.first_version: int | None = None
        self.version: int | None = None
        self.closed: ClientError | None = None
        self._reader = asyncio.create_task(self._read())

    async def _read(self) -> None:
        try:
            async for message in self._ws:
                body = cast(FeedAnswer, json.loads(message))
                if "version" in body:
                    self.acks += 1
                    self.answered += 1 + int(body.get("superseded", 0))
                    self.version = body["version"]
                    self.first_version = (
                        self.first_version if self.first_version is not None else self.version
                    )
                else:
                    self.answered += 1
                    self.errors = [*self.errors[-99:], body]
                self._answers.append(body)
                self._arrived.set()
        except ConnectionClosed:
            pass
        code = self._ws.close_code or 1006
        self.closed = ClientError(0, "ConnectionClosed", f"the service closed the feed ({code})")
        self._arrived.set()

    async def send(self, frame: Mapping[str, Any]) -> None:
        """Send one frame (``{"stamp", "obstacles"}`` or ``{"stamp", "upsert", "remove"}``); no wait."""
        if self.closed is not None:
            raise self.closed
        try:
            await self._ws.send(json.dumps(frame))
        except ConnectionClosed as exc:
            raise ClientError(0, "ConnectionClosed", f"the feed is closed: {exc}") from None
        self.sent += 1

    async def _until(self, done: Callable[[], bool]) -> None:
        while not done() and self.closed is None:
            self._arrived.clear()
            await self._arrived.wait()

    async def answer(self, timeout: float = 5.0) -> FeedAnswer:
        """The oldest answer not taken yet (waits up to ``timeout`` [s] for one).

        Raises:
            ClientError: the connection is closed and no answer is left.
            asyncio.TimeoutError: no answer within ``timeout``.
        """
        await asyncio.wait_for(self._until(lambda: bool(self._answers)), timeout)
        if not self._answers:
            assert self.closed is not None
            raise self.closed
        return self._answers.popleft()

    async def send_wait(self, frame: Mapping[str, Any], timeout: float = 5.0) -> FeedAnswer:
        """Send ``frame`` and return the answer naming its stamp (earlier answers are dropped)."""
        self._answers.clear()
        await self.send(frame)
        while True:
            got = await self.answer(timeout)
            if frame.get("stamp") in (got.get("stamps") or [got.get("stamp")]):  # type: ignore[list-item]
                return got

    async def drain(self, timeout: float = 1.0) -> bool:
        """Wait until every sent frame is answered (or ``timeout`` [s], or the connection ends)."""
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(self._until(lambda: self.answered >= self.sent), timeout)
        return self.answered >= self.sent

    async def aclose(self) -> None:
        self._reader.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await self._reader
        await self._ws.close()


class HybridPlannerClient:
    """The service at ``base_url`` (``http://127.0.0.1:8000``); ``token``: its bearer token, if any."""

    def __init__(
        self, base_url: str = "http://127.0.0.1:8000", token: str | None = None, timeout: float = 30.0
    ):
        self.base_url, self.token = base_url.rstrip("/"), token
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self._http = httpx.Client(base_url=self.base_url, headers=headers, timeout=timeout)

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> HybridPlannerClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _call(self, method: str, path: str, body: Json | None = None) -> Any:
        try:
            r = self._http.request(method, path, json=body)
        except httpx.TransportError as exc:
            raise ClientError(0, type(exc).__name__, f"cannot reach {self.base_url}: {exc}") from None
        if r.is_success:
            return r.json()
        try:
            body = r.json()
        except ValueError:
            raise ClientError(r.status_code, r.reason_phrase, r.text) from None
        detail = body.get("detail")
        if not isinstance(detail, str):  # validation errors: the one-line summary
            detail = body.get("message", detail)
        raise ClientError(r.status_code, body.get("error", r.reason_phrase), detail, body)

    @staticmethod
    def _body(**fields: Any) -> Json:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in fields.items() if v is not None}

    def health(self) -> Health:
        return cast(Health, self._call("GET", "/health"))

    def robot(self) -> Robot:
        """Joints, limits, links, tool offset and ``home_q`` [rad]."""
        return cast(Robot, self._call("GET", "/robot"))

    def fk(self, q: Vec) -> Fk:
        return cast(Fk, self._call("POST", "/fk", {"q": list(q)}))

    def obstacles(self) -> World:
        return cast(World, self._call("GET", "/obstacles"))

    def put_obstacles(self, obstacles: Sequence[Mapping[str, Any]]) -> World:
        return cast(World, self._call("PUT", "/obstacles", {"obstacles": list(obstacles)}))

    def remove_obstacle(self, obstacle_id: str) -> World:
        return cast(World, self._call("DELETE", f"/obstacles/{obstacle_id}"))

    def path(self, start: Vec, goal: Vec, **options: Any) -> Path:
        """A*; ``options``: obstacles, safety_distance, ee_clearance, shortcut."""
        return cast(
            Path, self._call("POST", "/path", self._body(start=list(start), goal=list(goal), **options))
        )

    def reconfigure(self, position: Vec, q: Vec, **options: Any) -> Reconfiguration:
        """OMRM; ``options``: obstacles, safety_distance, refine, transition_check."""
        body = self._body(position=list(position), q=list(q), **options)
        return cast(Reconfiguration, self._call("POST", "/reconfigure", body))

    def plan(self, goal: Vec, q_start: Vec | None = None, **options: Any) -> Plan:
        """The batch hybrid plan; ``options``: obstacles, safety_distance, dt, max_duration_s, max_samples, mode."""
        body = self._body(goal=list(goal), q_start=None if q_start is None else list(q_start), **options)
        return cast(Plan, self._call("POST", "/plan", body))

    def start_task(self, goal: Vec, q_start: Vec | None = None, **options: Any) -> Task:
        """``options``: safety_distance, max_joint_speed, max_tool_speed, mode."""
        body = self._body(goal=list(goal), q_start=None if q_start is None else list(q_start), **options)
        return cast(Task, self._call("POST", "/tasks", body))

    def task(self, task_id: str) -> Task:
        return cast(Task, self._call("GET", f"/tasks/{task_id}"))

    def tasks(self) -> list[Task]:
        return cast(list[Task], self._call("GET", "/tasks"))

    def stop_task(self, task_id: str) -> Task:
        return cast(Task, self._call("DELETE", f"/tasks/{task_id}"))

    def scenarios(self) -> list[Scenario]:
        return cast(list[Scenario], self._call("GET", "/scenarios"))

    def replay(self, name: str, rate_hz: float | None = None, loop: bool | None = None) -> Replay:
        return cast(
            Replay, self._call("POST", "/replay", self._body(scenario=name, rate_hz=rate_hz, loop=loop))
        )

    def stop_replay(self) -> Replay:
        return cast(Replay, self._call("DELETE", "/replay"))

    def stats(self) -> Json:
        return cast(Json, self._call("GET", "/stats"))

    async def _connect(self, url: str) -> ClientConnection:
        protocols = ["hybrid-planner", f"bearer.{self.token}"] if self.token else None
        try:
            return await websockets.connect(url, subprotocols=protocols, open_timeout=10)  # type: ignore[arg-type]
        except (OSError, asyncio.TimeoutError, websockets.InvalidHandshake) as exc:
            raise _refused(url, exc) from None

    async def stream_state(self, url: str | None = None) -> AsyncIterator[State]:
        """Every ``/ws/state`` message until the service closes the stream (or the caller stops)."""
        ws = await self._connect(url or _ws_url(self.base_url, "/ws/state"))
        try:
            async for message in ws:
                yield cast(State, json.loads(message))
        except ConnectionClosed:
            pass
        finally:
            await ws.close()

    @contextlib.asynccontextmanager
    async def feed(self, url: str | None = None) -> AsyncIterator[FeedSender]:
        """``async with client.feed() as f:`` an open ``/ws/obstacles`` (``url`` overrides the address)."""
        sender = FeedSender(await self._connect(url or _ws_url(self.base_url, "/ws/obstacles")))
        try:
            yield sender
        finally:
            await sender.aclose()
