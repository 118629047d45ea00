"""The second compiling process of a first start (server.precompile) and when the start-up runs it."""

from __future__ import annotations

import logging
import os
import subprocess
import sys

import pytest
from server_fixtures import process_alive, wait_gone

from server import precompile, runtime
from server.settings import Settings


def test_a_cold_cache_starts_the_compiling_process_and_start_up_stops_it(tmp_path, monkeypatch, caplog):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))  # nothing cached
    assert runtime.cached_kernels() == 0
    with caplog.at_level(logging.INFO, logger="server.runtime"):
        child = runtime._start_precompile(Settings(viewer_port=0))
        assert child is not None and child.poll() is None
        runtime._stop_precompile(child)
    assert child.returncode is not None and not process_alive(child.pid)
    text = caplog.text
    assert f"compiling in a second process too (pid {child.pid})" in text
    assert "compiling process stopped" in text


def test_a_warm_cache_or_no_warm_up_starts_nothing(tmp_path, monkeypatch):
    for i in range(runtime.COLD_CACHE_BELOW):
        (tmp_path / f"k{i}.nbi").write_bytes(b"")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert runtime._start_precompile(Settings(viewer_port=0)) is None
    (tmp_path / "k0.nbi").unlink()
    assert runtime._start_precompile(Settings(viewer_port=0, warm_up=False)) is None


def test_the_compiling_process_exits_with_its_parent(tmp_path):
    """A parent that dies without stopping it (a crash, SIGKILL) leaves no compiler running."""
    code = (
        "import sys\n"
        "from server import precompile\n"
        "child = precompile.start('ur5e')\n"
        "print(child.pid, flush=True)\n"
    )
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60)
    pid = int(out.stdout.split()[0])
    assert wait_gone(pid, 10.0), "the compiling process outlived its parent"


@pytest.mark.parametrize("argv", [["--robot", "no-such-robot"]])
def test_an_unknown_robot_fails_the_child_not_the_service(argv, tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    with pytest.raises(Exception, match="no-such-robot"):
        precompile.main(argv)
