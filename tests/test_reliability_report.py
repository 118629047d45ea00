"""RELIABILITY.md names real tests, and the bench rewrites only its figures section."""

from __future__ import annotations

import re
from pathlib import Path

from benchmarks import reliability

ROOT = Path(__file__).resolve().parent.parent


def test_every_test_the_promise_table_names_exists() -> None:
    text = (ROOT / "RELIABILITY.md").read_text()
    table = [line for line in text.splitlines() if line.startswith("| ") and "::" in line]
    assert len(table) >= 8
    named = 0
    for line in table:
        current: str | None = None
        for file, name in re.findall(r"`(tests/[\w/]+\.py)?::(\w+)`", line):
            current = file or current
            assert current is not None, line
            source = (ROOT / current).read_text()
            assert re.search(rf"^def {name}\(|^{name} = ", source, re.M), f"{current}::{name} does not exist"
            named += 1
    assert named >= 20


def test_write_figures_replaces_only_the_figures_section(tmp_path: Path) -> None:
    m = {
        "duration_s": 5.0, "clients": 20, "requests": 100, "requests_per_s": 20.0, "http_5xx": 0,
        "error_rate": 0.0, "reconfigure_ms_p50": 1.0, "reconfigure_ms_p99": 2.0,
        "reconfigure_planner_ms_p99": 1.0, "path_ms_p50": 1.0, "path_ms_p99": 2.0,
        "control_period_ms_p50": 20.0, "control_period_ms_p99": 21.0, "control_period_ms_max": 25.0,
        "control_jitter_ms": 1.0, "tick_ms_p99": 2.0, "feed_frames": 500, "tasks_run": 1,
        "rss_mb_before": 300.0, "rss_mb_after_load": 301.0, "rss_mb_after": 302.0,
        "bad_inputs_tried": 22, "bad_inputs_5xx": 0, "faults_tried": 5, "faults_survived": 5,
        "load_control_period_ms_p99": 21.0, "control_period_ms_worst_phase": "hog", "decision_ms_p99": 12.0,
        "decision_ms_worst_phase": "load", "idle_health_ms_p50": 1.0, "idle_health_ms_p99": 3.0,
    }  # fmt: skip
    result = {
        "quick": True,
        "metrics": m,
        "targets_met": {
            "http_5xx": True,
            "control_period_ms_p99": True,
            "decision_ms_p99": False,
            "idle_health_ms_p99": True,
        },
        "details": {"load_average": (0.5, 0.5, 0.5), "cpus": 2},
    }
    doc = tmp_path / "R.md"
    doc.write_text(f"# head\n\n{reliability.START}\nold\n{reliability.END}\n\ntail\n")
    reliability.write_figures(doc, result)
    text = doc.read_text()
    assert text.startswith("# head") and text.rstrip().endswith("tail") and "old" not in text
    assert "| faults survived | 5 of 5 | met |" in text and "| 1 ms / 2 ms |  |" in text
    assert "(target <= 25 ms, period 20 ms) | 21 ms (hog) | met |" in text
    assert "the worst phase (target <= 10 ms) | 12 ms (load) | **missed** |" in text
    reliability.write_figures(doc, result)  # idempotent: one section
    assert doc.read_text().count(reliability.START) == 1
