"""The ``hybrid-planner`` command: ``db``, ``bench``, ``scenario``, ``serve`` and ``feed``.

Each sub-command imports what it runs inside its handler, so that ``--help`` and small
commands start without loading the service or the benchmarks.
"""

from __future__ import annotations

import argparse
import inspect
import json
import sys
from pathlib import Path
from typing import Any

BENCH_SUITES = ("database", "omrm", "astar", "scenarios", "compare", "service", "reliability")


def _emit(result: dict[str, Any], json_path: str | None) -> None:
    text = json.dumps(result, indent=2, sort_keys=False, default=float)
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(text + "\n")
    print(text)


def _cmd_db(args: argparse.Namespace) -> int:
    from planner import database

    if args.db_command == "build":
        path = database.build_cli(
            robot=args.robot, step_deg=args.step_deg, cell=args.cell, out=args.out, progress=not args.quiet
        )
        print(json.dumps(database.load_database(path, robot=args.robot).info(), indent=2))
        return 0
    info = database.load_database(args.path, robot=args.robot).info()
    print(json.dumps(info, indent=2))
    return 0


def _bench_suite(name: str) -> Any:
    """The benchmark module behind ``hybrid-planner bench NAME``."""
    import benchmarks.astar
    import benchmarks.compare
    import benchmarks.database
    import benchmarks.omrm
    import benchmarks.reliability
    import benchmarks.scenarios
    import benchmarks.service

    return {
        "database": benchmarks.database,
        "omrm": benchmarks.omrm,
        "astar": benchmarks.astar,
        "scenarios": benchmarks.scenarios,
        "compare": benchmarks.compare,
        "service": benchmarks.service,
        "reliability": benchmarks.reliability,
    }[name]


def _cmd_bench(args: argparse.Namespace) -> int:
    suites = BENCH_SUITES if args.suite == "all" else (args.suite,)
    results = {}
    for suite in suites:
        module = _bench_suite(suite)
        accepted = inspect.signature(module.run).parameters
        kwargs: dict[str, Any] = {"quick": args.quick}
        for name in ("runs", "markdown", "soak", "rate"):
            if getattr(args, name) is not None and name in accepted:
                kwargs[name] = getattr(args, name)
        results[suite] = module.run(**kwargs)
    if len(suites) == 1 and results:
        _emit(results[suites[0]], args.json)
    else:
        _emit({"suites": results}, args.json)
    return 0


def _cmd_scenario(args: argparse.Namespace) -> int:
    from planner import scenarios

    if args.scenario_command == "list":
        for name, summary in scenarios.list_scenarios():
            print(f"{name:20s} {summary}")
        return 0
    from planner.scenarios.runner import run_cli

    result = run_cli(args.name, mode=args.mode, json_path=args.json)
    return 0 if result.get("reached_goal") and result.get("collisions", 1) == 0 else 1


def _cmd_serve(args: argparse.Namespace) -> int:
    from server.serve import serve

    serve(host=args.host, port=args.port, viewer_port=args.viewer_port, robot=args.robot)
    return 0


def _cmd_feed(args: argparse.Namespace) -> int:
    from server.clients.feed import main as feed

    return int(feed(args.scenario, url=args.url, rate=args.rate, token=args.token) or 0)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hybrid-planner", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    db = sub.add_parser("db", help="build or inspect the configuration database")
    dbs = db.add_subparsers(dest="db_command", required=True)
    b = dbs.add_parser("build", help="build a configuration database")
    b.add_argument("--robot", default="ur5e")
    b.add_argument("--step-deg", type=float, default=4.0, help="joint grid step eta [deg]")
    b.add_argument("--cell", type=float, default=0.01, help="tolerance zeta = cell size [m]")
    b.add_argument("--out", default=None, help="output file (default: the per-user data directory)")
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    i = dbs.add_parser("info", help="print a database's header and sizes as JSON")
    i.add_argument("--path", default=None)
    i.add_argument("--robot", default="ur5e")
    db.set_defaults(func=_cmd_db)

    bench = sub.add_parser("bench", help="run a benchmark suite")
    bench.add_argument("suite", choices=(*BENCH_SUITES, "all"))
    bench.add_argument("--json", default=None, help="also write the result to this file")
    bench.add_argument("--markdown", default=None, help="(compare) write the markdown table here")
    bench.add_argument("--runs", type=int, default=None, help="(compare) runs per scenario")
    bench.add_argument("--quick", action="store_true", help="fewer repetitions (smoke runs)")
    bench.add_argument(
        "--soak",
        type=float,
        default=None,
        metavar="MINUTES",
        help="(reliability) instead of the suite, its load for MINUTES, sampling the service's RSS",
    )
    bench.add_argument(
        "--rate",
        type=float,
        default=None,
        metavar="HZ",
        help="(reliability) requests/s per client of the open-loop phase (default 5; 0: skip it)",
    )
    bench.set_defaults(func=_cmd_bench)

    sc = sub.add_parser("scenario", help="list or run the shipped scenarios")
    scs = sc.add_subparsers(dest="scenario_command", required=True)
    scs.add_parser("list")
    r = scs.add_parser("run")
    r.add_argument("name", help="scenario name or a path to a scenario file")
    r.add_argument("--json", default=None)
    r.add_argument("--mode", default="paper", choices=("paper", "adaptive", "both"))
    sc.set_defaults(func=_cmd_scenario)

    s = sub.add_parser("serve", help="run the API server and the 3D viewer")
    s.add_argument("--host", default="127.0.0.1")
    s.add_argument("--port", type=int, default=8000)
    s.add_argument("--viewer-port", type=int, default=8080)
    s.add_argument("--robot", default="ur5e")
    s.set_defaults(func=_cmd_serve)

    f = sub.add_parser("feed", help="replay a scenario's obstacles into /ws/obstacles")
    f.add_argument("scenario")
    f.add_argument("--url", default="ws://127.0.0.1:8000/ws/obstacles")
    f.add_argument("--rate", type=float, default=100.0, help="frames per second")
    f.add_argument("--token", default=None, help="API token (default: $HYBRID_PLANNER_TOKEN)")
    f.set_defaults(func=_cmd_feed)
    return p


def main(argv: list[str] | None = None) -> int:
    from planner.errors import PlannerError

    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except PlannerError as exc:
        print(f"hybrid-planner: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
