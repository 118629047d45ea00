"""`hybrid-planner feed SCENARIO` against a REAL uvicorn server: frames arrive, acks are counted, errors are clear."""

from __future__ import annotations

import pytest
from server_fixtures import make_app

from benchmarks.harness import ServerThread, free_port
from cli.main import main as cli
from server.clients import feed as feed_module
from server.clients.feed import main as feed

TOKEN = "feed-cli-token"


@pytest.fixture(scope="module")
def srv():
    app = make_app(token=TOKEN)
    with ServerThread(app) as s:
        yield s, app


def test_feed_replays_a_scenario_and_prints_the_acked_versions(srv, capsys):
    s, app = srv
    v0 = app.state.runtime.world.version
    code = cli(["feed", "paper-sim-1", "--url", f"{s.ws_url}/ws/obstacles", "--rate", "50", "--token", TOKEN])
    out = capsys.readouterr().out
    assert code == 0, out
    w = app.state.runtime.world.snapshot()
    assert w.ids == ("box",) and w.feed_stamp == pytest.approx(1.0, abs=0.021)  # last event (0) + 1 s
    assert "sent 51 frames" in out  # t = 0, 0.02, ..., 1.0
    assert f"acked world versions: {v0 + 1}..{w.version}" in out
    # A progress line at least at the end: every frame answered, the world version reached.
    progress = [line for line in out.splitlines() if line.startswith("hybrid-planner feed: t ")]
    assert "t 1.00/1.00 s: sent 51 frames, 51 answered" in progress[-1]
    assert progress[-1].endswith(f", 0 rejected, world version {w.version}")


def test_feed_prints_progress_while_it_sends(srv, capsys, monkeypatch):
    s, _ = srv
    monkeypatch.setattr(feed_module, "PROGRESS_EVERY_S", 0.0)  # a line after every frame
    assert feed("paper-sim-1", url=f"{s.ws_url}/ws/obstacles", rate=50, token=TOKEN) == 0
    lines = [x for x in capsys.readouterr().out.splitlines() if x.startswith("hybrid-planner feed: t ")]
    assert len(lines) == 52  # one per frame and the last after the final answers
    sent = [int(x.split("sent ")[1].split()[0]) for x in lines]
    assert sent[:-1] == list(range(1, 52)) and sent[-1] == 51


def test_feed_reports_a_refused_token_and_an_unreachable_service(srv, capsys):
    s, _ = srv
    assert feed("paper-sim-1", url=f"{s.ws_url}/ws/obstacles", rate=50, token="wrong") == 1
    captured = capsys.readouterr()
    assert "403" in captured.err and "token" in captured.err
    assert "sent" not in captured.out  # no summary as if frames had gone out
    assert feed("paper-sim-1", url=f"ws://127.0.0.1:{free_port()}/ws/obstacles", rate=50) == 1
    captured = capsys.readouterr()
    assert "cannot reach" in captured.err and "sent" not in captured.out
    assert feed("no-such-scenario", url=f"{s.ws_url}/ws/obstacles", token=TOKEN) == 2
    assert "paper-sim-1" in capsys.readouterr().err  # the message lists the shipped ones
    assert feed("paper-sim-1", url=f"{s.ws_url}/ws/obstacles", rate=0) == 2
