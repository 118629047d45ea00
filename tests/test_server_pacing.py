"""server.live.pacing: back-to-back jobs compute at most ``duty`` of the wall time; a job at an idle pool starts at once."""

from __future__ import annotations

import itertools
import time

import pytest

from server.live.pacing import PacedThreadPool


def busy(seconds: float) -> float:
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        pass
    return t0


def test_back_to_back_jobs_are_spaced_by_the_duty_cycle() -> None:
    with PacedThreadPool(1, duty=0.5, max_rest_s=1.0) as pool:
        t0 = time.monotonic()
        starts = [f.result() for f in [pool.submit(busy, 0.02) for _ in range(6)]]
        wall = time.monotonic() - t0
    gaps = [b - a for a, b in itertools.pairwise(starts)]
    assert min(gaps) >= 0.04 - 1e-3  # 20 ms of work, then 20 ms of rest
    assert wall >= 6 * 0.02 + 5 * 0.02 - 1e-3


def test_a_job_at_an_idle_pool_starts_at_once_and_rests_are_capped() -> None:
    with PacedThreadPool(1, duty=0.1, max_rest_s=0.005) as pool:
        pool.submit(busy, 0.05).result()  # would rest 0.45 s unpaced by the cap
        time.sleep(0.01)
        t0 = time.monotonic()
        started = pool.submit(time.monotonic).result()
    assert started - t0 < 0.005


def test_duty_one_is_a_plain_pool_and_bad_duties_are_refused() -> None:
    with PacedThreadPool(1) as pool:
        assert pool.submit(lambda: 42).result() == 42
    with pytest.raises(ValueError, match="duty"):
        PacedThreadPool(1, duty=0.0)
