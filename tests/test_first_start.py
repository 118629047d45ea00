"""A first start says what it does: ``hybrid-planner serve`` prints one line per start-up phase, in order,
each with its time, and a second start finds the database the first one built (server.runtime, server.serve).

The services run as real processes on 127.0.0.1 (benchmarks.harness.ServiceProcess) with a coarse
database in a fresh data folder; the compiled kernels come from the project's own numba cache.
How long a start takes is measured by ``hybrid-planner bench service`` (first_start_s, second_start_s).
"""

from __future__ import annotations

import re
import time

from benchmarks.harness import ServiceProcess
from server.runtime import warm_caches
from server.settings import Settings

COARSE = {"HYBRID_PLANNER_DB_STEP_DEG": "20"}  # builds in a few seconds

PHASES = (
    r"start-up: database \(ur5e, eta 20 deg\): loading",
    r"start-up: database (built|found) \S+ur5e-eta20deg-zeta10mm\.hpdb in \d+\.\d\d s",
    r"start-up: compiled kernels: loading, \d+ cached in \S+ \(",
    r"start-up: compiled kernels ready in \d+\.\d\d s \((all loaded from the cache|\d+ compiled and cached)\)",
    r"start-up: planner warm-up \(",
    r"start-up: planner warm-up took \d+\.\d\d s",
    r"start-up: planning: \d+ \+ \d+ worker processes \(/path and /reconfigure, /plan\)",
    r"start-up: controller process: starting \(control loop, task, driver, live world\)",
    r"start-up: controller process \d+ ready in \d+\.\d\d s \(niceness -?\d+",
    r"hybrid-planner: ready: API on http://127\.0\.0\.1:\d+ \(landing page /\), viewer on (off|http://\S+)",
)


def _phase_lines(svc: ServiceProcess) -> list[str]:
    deadline = time.monotonic() + 30
    while not any("ready:" in line for line in svc.output) and time.monotonic() < deadline:
        time.sleep(0.05)  # the ready line comes right after the viewer line ServiceProcess waits for
    return [line.strip() for line in list(svc.output) if "start-up:" in line or "ready:" in line]


def _assert_in_order(lines: list[str]) -> None:
    assert len(lines) == len(PHASES), "\n".join(lines)
    for pattern, line in zip(PHASES, lines, strict=True):
        assert re.search(pattern, line), f"expected /{pattern}/, got: {line}"


def test_serve_prints_each_start_up_phase_in_order_and_a_second_start_finds_the_database(tmp_path):
    env = {**COARSE, "HYBRID_PLANNER_DATA_DIR": str(tmp_path)}
    with ServiceProcess(env, timeout=240) as svc:
        first = _phase_lines(svc)
        port = svc.port
    _assert_in_order(first)
    assert "database built" in first[1], first[1]
    assert f"API on http://127.0.0.1:{port} " in first[-1]
    assert (tmp_path / "ur5e-eta20deg-zeta10mm.hpdb").is_file()

    with ServiceProcess(env, timeout=240) as svc:
        second = _phase_lines(svc)
    _assert_in_order(second)
    assert "database found" in second[1], second[1]
    assert "all loaded from the cache" in second[3], second[3]


def test_without_warm_up_the_kernel_and_warm_up_phases_are_left_out(tmp_path):
    env = {**COARSE, "HYBRID_PLANNER_DATA_DIR": str(tmp_path), "HYBRID_PLANNER_WARM_UP": "false"}
    with ServiceProcess(env, timeout=240) as svc:
        lines = _phase_lines(svc)
    assert "hybrid-planner: ready:" in lines[-1], lines
    assert not any("compiled kernels" in line or "warm-up" in line for line in lines), lines
    assert any("start-up: database built" in line for line in lines), lines


def test_warm_caches_builds_the_database_once_and_stops(tmp_path, monkeypatch, caplog):
    monkeypatch.setenv("HYBRID_PLANNER_DATA_DIR", str(tmp_path))
    settings = Settings(viewer_port=0, db_step_deg=20.0)
    with caplog.at_level("INFO", logger="server.runtime"):
        warm_caches(settings)
        warm_caches(settings)
    built = [r.getMessage() for r in caplog.records if r.getMessage().startswith("start-up: database ")]
    assert [m.split()[2] for m in built if " in " in m] == ["built", "found"], built
    assert (tmp_path / "ur5e-eta20deg-zeta10mm.hpdb").is_file()
