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

BENCH_SUITES = (
    "database", "omrm", "astar", "collision", "fallback", "scenarios", "compare", "service", "reliability",
)  # fmt: skip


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
    import benchmarks.collision
    import benchmarks.compare
    import benchmarks.database
    import benchmarks.fallback
    import benchmarks.omrm
    import benchmarks.reliability
    import benchmarks.scenarios
    import benchmarks.service

    return {
        "database": benchmarks.database,
        "omrm": benchmarks.omrm,
        "astar": benchmarks.astar,
        "collision": benchmarks.collision,
        "fallback": benchmarks.fallback,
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
    if args.scenario_command == "list":
        _list_scenarios()
        return 0
    if args.plot:
        from benchmarks.plots import PlotUnavailable, require_matplotlib

        try:
            require_matplotlib()
        except PlotUnavailable as exc:
            print(f"hybrid-planner: error: {exc}", file=sys.stderr)
            return 2
    from planner.scenarios.runner import run_cli

    result = run_cli(args.name, mode=args.mode, json_path=args.json)
    if args.plot:
        _plot_scenario(result, args.plot)
    return 0 if result.get("reached_goal") and result.get("collisions", 1) == 0 else 1


def _png_path(text: str) -> str:
    """``--plot``'s argument: a file name ending in .png."""
    if Path(text).suffix.lower() != ".png" or not Path(text).stem:
        raise argparse.ArgumentTypeError(f"expected a file name ending in .png, got {text!r}")
    return text


def _list_scenarios() -> None:
    """Every shipped scenario's name and whole description, wrapped to the terminal."""
    import shutil
    import textwrap

    from planner.scenarios import load_shipped_scenario, scenario_names

    width = max(40, min(100, shutil.get_terminal_size((100, 24)).columns))
    names = scenario_names()
    pad = max(len(n) for n in names) + 2
    for name in names:
        text = " ".join(load_shipped_scenario(name).description.split())
        wrap = textwrap.TextWrapper(width, f"{name:<{pad}}", " " * pad, break_on_hyphens=False)
        print(wrap.fill(text or "-"))


def _plot_scenario(result: dict[str, Any], plot: str) -> None:
    """One figure per mode of ``scenario run``'s result (see :func:`benchmarks.plots.plot_paths`)."""
    from benchmarks.plots import plot_paths, plot_run

    modes = ("paper", "adaptive") if "paper" in result and "adaptive" in result else (result["mode"],)
    for mode, path in plot_paths(plot, modes).items():
        run = result if len(modes) == 1 else result[mode]
        written = plot_run(run["series"], f"{result['scenario']} — {mode} mode", path)
        print(f"figure: {written}")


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
    scs.add_parser("list", help="the shipped scenarios and their descriptions")
    r = scs.add_parser("run", help="plan and execute a scenario, checked by an independent FCL pass")
    r.add_argument("name", help="scenario name or a path to a scenario file")
    r.add_argument(
        "--json",
        default=None,
        metavar="FILE",
        help="write the summary and the per-tick time series (key 'series') to FILE",
    )
    r.add_argument(
        "--mode",
        default="paper",
        choices=("paper", "adaptive", "both"),
        help="paper: the paper's fixed safety distance; adaptive: ISO/TS 15066 speed and separation "
        "monitoring; both: run each and compare them side by side (default: paper)",
    )
    r.add_argument(
        "--plot",
        default=None,
        metavar="FILE.png",
        type=_png_path,
        help="draw clearance, separation, events, joint angles and the tool path to FILE.png "
        "(with --mode both: FILE-paper.png and FILE-adaptive.png); needs matplotlib",
    )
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
