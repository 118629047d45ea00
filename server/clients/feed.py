"""``hybrid-planner feed SCENARIO``: replay a scenario's obstacles into a running service's ``/ws/obstacles``.

Sends one full-set frame (:func:`server.live.replay.scenario_frame`, stamp = scenario time [s]) every
``1 / rate`` s until the scenario's last event + 1 s (or Ctrl-C), reads the acks as they come,
and prints what was acknowledged at the end. Example::

    hybrid-planner serve &                        # the API on :8000
    hybrid-planner feed paper-sim-1 --rate 100    # then POST /tasks, or the viewer's Start task
"""

from __future__ import annotations

import asyncio
import json
import os
import sys
import time
from dataclasses import dataclass, field
from typing import Any

from planner import PlannerError, load_scenario
from server.live.replay import replay_end_s, scenario_frame


@dataclass
class FeedReport:
    sent: int = 0
    acked: int = 0  # acks received (each may cover several frames: ``superseded``)
    superseded: int = 0
    errors: list[dict[str, Any]] = field(default_factory=list)
    versions: list[int] = field(default_factory=list)

    def lines(self) -> list[str]:
        v = self.versions
        out = [
            f"sent {self.sent} frames; {self.acked} acks covering {self.acked + self.superseded} frames "
            f"({self.superseded} superseded by newer ones)",
            f"acked world versions: {v[0]}..{v[-1]}" if v else "acked world versions: none",
        ]
        out += [f"rejected: {e.get('error')}: {e.get('detail')}" for e in self.errors[:5]]
        if len(self.errors) > 5:
            out.append(f"... and {len(self.errors) - 5} more rejected frames")
        return out


async def _stream(scenario_name: str, url: str, rate: float, token: str | None, report: FeedReport) -> None:
    import websockets

    scenario = load_scenario(scenario_name)
    end = replay_end_s(scenario)
    headers = {"Authorization": f"Bearer {token}"} if token else None
    period = 1.0 / rate
    async with websockets.connect(url, additional_headers=headers, open_timeout=10) as ws:

        async def receive() -> None:
            async for message in ws:
                body = json.loads(message)
                if "version" in body:
                    report.acked += 1
                    report.superseded += int(body.get("superseded", 0))
                    report.versions.append(int(body["version"]))
                else:
                    report.errors.append(body)

        reader = asyncio.create_task(receive())
        try:
            t0 = time.monotonic()
            k = 0
            while (t := k * period) <= end:
                await ws.send(json.dumps(scenario_frame(scenario.obstacles_at(t), stamp=t)))
                report.sent += 1
                k += 1
                await asyncio.sleep(max(0.0, t0 + k * period - time.monotonic()))
            # Let the last acks arrive (the server answers within a few ms).
            deadline = time.monotonic() + 1.0
            while report.acked + report.superseded + len(report.errors) < report.sent:
                if time.monotonic() > deadline or reader.done():
                    break
                await asyncio.sleep(0.01)
        finally:
            reader.cancel()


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
    report = FeedReport()
    code = 0
    try:
        asyncio.run(_stream(scenario, url, rate, token, report))
    except KeyboardInterrupt:
        print("hybrid-planner feed: interrupted", file=sys.stderr)
    except PlannerError as exc:
        print(f"hybrid-planner feed: {exc}", file=sys.stderr)
        return 2
    except (OSError, TimeoutError) as exc:
        print(f"hybrid-planner feed: cannot reach {url}: {exc}", file=sys.stderr)
        code = 1
    except Exception as exc:  # websockets' ConnectionClosed, InvalidStatus (401/403), ...
        print(f"hybrid-planner feed: {url}: {type(exc).__name__}: {exc}", file=sys.stderr)
        code = 1
    for line in report.lines():
        print(f"hybrid-planner feed: {line}")
    return code
