"""A second process that compiles the planner's kernels beside a first start (``python -m server.precompile``).

On a machine with nothing in numba's on-disk cache the service's start-up is mostly compiling
(about a minute of LLVM, one core). The start-up (``server.runtime``) then runs this module in a
child process: it builds a coarse database in memory and warms a planner on it in *reverse*
order (``HybridPlanner.warm_up(reverse=True)``), so it compiles the kernels the service reaches
last while the service builds its database and compiles the ones it reaches first. Both write
the same cache (numba writes each file whole, then renames it); each process loads what the
other has saved by the time it gets there. The kernels' argument types do not depend on the
database's resolution, so the coarse database's compilations are the service's (it is saved and
memory-mapped as the service's is: a read-only array is another type to numba).

The child only ever writes numba's cache: it answers nothing, holds no port, and exits when it is
done, when its parent goes away, or on SIGTERM (the service stops it once its own warm-up ends).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from server.live.lifeline import exit_with_parent

PRECOMPILE_STEP_DEG = 12.0  # coarse: built in about a second once its kernels are compiled
PRECOMPILE_CELL_M = 0.02


def start(robot: str) -> subprocess.Popen:
    """Start the compiling child for ``robot`` (same interpreter and environment); returns its process."""
    return subprocess.Popen(
        [sys.executable, "-m", "server.precompile", "--robot", robot, "--parent", str(os.getpid())],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # a Ctrl-C in the terminal goes to the service, which stops it
    )


def stop(child: subprocess.Popen, timeout_s: float = 5.0) -> int | None:
    """Stop the child (SIGTERM, then SIGKILL after ``timeout_s``); returns its exit code."""
    if child.poll() is None:
        child.terminate()
        try:
            child.wait(timeout_s)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
    return child.returncode


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m server.precompile", description=__doc__)
    parser.add_argument("--robot", default="ur5e")
    parser.add_argument("--parent", type=int, default=None, help="exit when this process is gone")
    args = parser.parse_args(argv)
    if args.parent is not None:
        exit_with_parent(args.parent)
    from planner import HybridPlanner, build_database, load_database, load_robot

    robot = load_robot(args.robot)
    with tempfile.TemporaryDirectory(prefix="hybrid-planner-precompile-") as tmp:
        # Saved and memory-mapped like the service's: numba types a read-only array apart from a
        # writable one, so kernels compiled on the in-memory database would not be the service's.
        path = build_database(robot, PRECOMPILE_STEP_DEG, PRECOMPILE_CELL_M).save(Path(tmp) / "coarse.hpdb")
        database = load_database(path, robot, warm_up=False)
        HybridPlanner(robot, database).warm_up(reverse=True)
        database.warm_up()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
