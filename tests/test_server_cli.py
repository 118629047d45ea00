"""`hybrid-planner serve` end to end: it starts, prints both URLs, answers, and frees its ports on Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import httpx

from benchmarks.harness import free_port, port_is_free


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("HYBRID_PLANNER_")}
    env["PYTHONUNBUFFERED"] = "1"
    return env


def test_serve_prints_urls_answers_and_stops_cleanly():
    port, vport = free_port(), free_port()
    cmd = [sys.executable, "-m", "cli", "serve", "--port", str(port), "--viewer-port", str(vport)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=_env())
    lines: list[str] = []
    try:
        assert proc.stdout is not None
        deadline = time.monotonic() + 30
        while not any("viewer" in line and "hybrid-planner" in line for line in lines):
            assert time.monotonic() < deadline and proc.poll() is None, "".join(lines)
            lines.append(proc.stdout.readline())
        out = "".join(lines)
        assert f"http://127.0.0.1:{port}/docs" in out and f"http://127.0.0.1:{vport}" in out
        assert httpx.get(f"http://127.0.0.1:{port}/health", timeout=5).json()["viewer_port"] == vport
        assert httpx.get(f"http://127.0.0.1:{vport}/", timeout=5).status_code == 200
    finally:
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0, out + rest
    assert port_is_free(port) and port_is_free(vport)


def test_serve_refuses_a_public_bind_without_a_token():
    cmd = [sys.executable, "-m", "cli", "serve", "--host", "0.0.0.0", "--port", str(free_port())]
    done = subprocess.run(cmd, capture_output=True, text=True, env=_env(), timeout=30)
    assert done.returncode != 0
    assert "HYBRID_PLANNER_TOKEN" in done.stderr
