"""``hybrid-planner feed SCENARIO``: replay a scenario's obstacles into a running service's ``/ws/obstacles``.

Sends one full-set frame (:func:`server.live.replay.scenario_frame`, stamp = scenario time [s]) every
``1 / rate`` s until the scenario's last event + 1 s (or Ctrl-C) through the client's feed sender
(:meth:`server.clients.client.HybridPlannerClient.feed`), prints a progress line every second
(frames sent, answered, acked, rejected, world version) and a summary at the end. Example::

    hybrid-planner serve &                        # the API on :8000
    hybrid-planner feed paper-sim-1 --rate 100    # then POST /tasks, or the viewer's Start task
"""

from __future__ import annotations

import asyncio
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

from planner import PlannerError, load_scenario
from server.clients.client import ClientError, FeedSender, HybridPlannerClient
from server.live.replay import replay_end_s, scenario_frame

PROGRESS_EVERY_S = 1.0


@dataclass
class Replay:
    """What a replay has done so far; ``feed`` is set once the connection is open."""

    end_s: float
    t: float = 0.0
    feed: FeedSender | None = None

    def progress(self) -> str:
        f = self.feed
        if f is None:
            return "not connected"
        return (
            f"t {self.t:.2f}/{self.end_s:.2f} s: sent {f.sent} frames, {f.answered} answered "
            f"({f.acks} acks), {len(f.errors)} rejected, world version {f.version}"
        )

    def summary(self) -> list[str]:
        f = self.feed
        if f is None:
            return []
        out = [
            f"sent {f.sent} frames; {f.acks} acks covering {f.answered - len(f.errors)} frames "
            f"({f.answered - len(f.errors) - f.acks} superseded by newer ones)",
            f"acked world versions: {f.first_version}..{f.version}"
            if f.version is not None
            else "acked world versions: none",
        ]
        out += [f"rejected: {e.get('error')}: {e.get('detail')}" for e in f.errors[:5]]
        if len(f.errors) > 5:
            out.append(f"... and {len(f.errors) - 5} more rejected frames")
        return out


def http_url(ws_url: str) -> str:
    """The service's base URL from a WebSocket URL (``ws://host:port/ws/obstacles`` → ``http://host:port``)."""
    scheme, _, rest = ws_url.partition("://")
    return {"wss": "https", "ws": "http"}.get(scheme, scheme) + "://" + rest.split("/", 1)[0]


async def replay(
    scenario_name: str, url: str, rate: float, token: str | None, state: Replay, say: Callable[[str], None]
) -> None:
    """Send the scenario's frames at ``rate`` [frames/s], ``say`` a progress line every second."""
    scenario = load_scenario(scenario_name)
    period = 1.0 / rate
    with HybridPlannerClient(http_url(url), token) as client:
        async with client.feed(url) as feed:
            state.feed = feed
            t0 = time.monotonic()
            next_report, k = t0 + PROGRESS_EVERY_S, 0
            while (t := k * period) <= state.end_s:
                await feed.send(scenario_frame(scenario.obstacles_at(t), stamp=t))
                state.t, k = t, k + 1
                if time.monotonic() >= next_report:
                    say(state.progress())
                    next_report += PROGRESS_EVERY_S
                await asyncio.sleep(max(0.0, t0 + k * period - time.monotonic()))
            await feed.drain(timeout=1.0)  # the last answers (the server answers within a few ms)
            say(state.progress())


def main(
    scenario: str,
    url: str = "ws://127.0.0.1:8000/ws/obstacles",
    rate: float = 100.0,
    token: str | None = None,
) -> int:
    """Replay ``scenario`` (a shipped name or a file) into ``url`` at ``rate`` frames/s.

    Args:
        token: bearer token (default: ``$HYBRID_PLANNER_TOKEN``).

    Returns:
        0 when every frame was sent (Ctrl-C counts), 1 when the service could not be reached or
        closed the connection, 2 for a bad scenario or rate.
    """
    if not rate > 0:
        print(f"hybrid-planner feed: --rate must be > 0 frames/s, got {rate}", file=sys.stderr)
        return 2
    token = token if token is not None else os.environ.get("HYBRID_PLANNER_TOKEN")
    try:
        state = Replay(end_s=replay_end_s(load_scenario(scenario)))
    except PlannerError as exc:
        print(f"hybrid-planner feed: {exc}", file=sys.stderr)
        return 2

    def say(line: str) -> None:
        print(f"hybrid-planner feed: {line}", flush=True)

    try:
        asyncio.run(replay(scenario, url, rate, token, state, say))
    except KeyboardInterrupt:
        print("hybrid-planner feed: interrupted", file=sys.stderr)
    except ClientError as exc:  # the handshake failed (the message names the URL), or the connection broke
        if state.feed is None:
            print(f"hybrid-planner feed: {exc}", file=sys.stderr)
        else:
            print(f"hybrid-planner feed: {url}: {exc}; before that: {state.progress()}", file=sys.stderr)
        return 1
    for line in state.summary():
        say(line)
    return 0
