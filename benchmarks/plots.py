"""Figures of a scenario run: ``hybrid-planner scenario run ... --plot FILE.png`` and the one
``hybrid-planner bench scenarios --markdown`` embeds.

Draws what :func:`planner.scenarios.runner.run_series` returns. matplotlib is an optional
extra (``pip install 'hybrid-planner[plot]'``); the library never imports it, and only this
module does, through :func:`require_matplotlib` first.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

INSTALL_HINT = (
    "--plot needs matplotlib: pip install 'hybrid-planner[plot]' (or: pip install 'matplotlib>=3.7')"
)
MAX_EVENT_LABELS = 24  # more events than this are told apart by colour (the legend) only
EVENT_COLOURS = {
    "replan": "tab:red",
    "reconfigure": "tab:purple",
    "return": "tab:cyan",
    "fallback": "magenta",
    "hold": "black",
    "resume": "tab:gray",
    "slow": "goldenrod",
    "goal_reached": "tab:green",
    "failed": "darkred",
}  # one colour per planner event kind (planner.hybrid.results.EVENT_KINDS), the same in every figure


class PlotUnavailable(RuntimeError):
    """matplotlib is not installed; the message says how to install it."""


def require_matplotlib() -> None:
    """Raise :class:`PlotUnavailable` unless matplotlib can be imported."""
    try:
        import matplotlib  # noqa: F401
    except ImportError as exc:
        raise PlotUnavailable(INSTALL_HINT) from exc


def plot_paths(path: str | Path, modes: tuple[str, ...]) -> dict[str, Path]:
    """Where each mode's figure goes: ``path`` itself for one mode, else ``STEM-MODE.png`` beside it."""
    p = Path(path)
    if len(modes) == 1:
        return {modes[0]: p}
    return {m: p.with_name(f"{p.stem}-{m}{p.suffix or '.png'}") for m in modes}


def _array(values: list) -> np.ndarray:
    """A JSON list (None for missing) as a float array with NaN."""
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def _event_lines(ax: Any, events: list[dict], colours: dict[str, str], label: bool) -> None:
    """Vertical lines at the events' times, coloured by kind; ``label``: text with the kind too."""
    for e in events:
        ax.axvline(e["t"], color=colours[e["kind"]], lw=1.0, ls=":")
        if label:
            ax.text(
                e["t"],
                0.98,
                e["kind"],
                transform=ax.get_xaxis_transform(),
                rotation=90,
                va="top",
                ha="right",
                fontsize=7,
                color=colours[e["kind"]],
            )


def _distances(ax: Any, s: dict, colours: dict[str, str]) -> None:
    """Clearance, the safety distance and each person's S_p and separation over time."""
    t = _array(s["t"])
    ax.plot(t, _array(s["min_clearance_m"]), color="tab:blue", lw=1.6, label="min clearance (FCL check)")
    ax.axhline(s["safety_distance_m"], color="black", lw=1.0, ls="--", label="safety distance")
    people = sorted(s["people"])
    for k, pid in enumerate(people):
        c = ("tab:orange", "tab:green", "tab:olive", "tab:cyan")[k % 4]
        row = s["people"][pid]
        ax.plot(t, _array(row["separation_m"]), color=c, lw=1.2, label=f"separation to {pid}")
        ax.plot(
            t,
            _array(row["required_separation_m"]),
            color=c,
            lw=1.2,
            ls="--",
            label=f"S_p (required) for {pid}",
        )
    _event_lines(ax, s["events"], colours, label=len(s["events"]) <= MAX_EVENT_LABELS)
    for kind, colour in colours.items():
        ax.plot([], [], color=colour, lw=1.0, ls=":", label=f"event: {kind}")
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("distance [m]")
    title = "Clearance to every obstacle"
    ax.set_title(title + ("; separation and S_p to each person while the arm moves" if people else ""))
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    ax.grid(alpha=0.3)


def _joints(ax: Any, s: dict, colours: dict[str, str]) -> None:
    t, q = _array(s["t"]), np.array(s["q"], dtype=float).reshape(len(s["t"]), -1)
    for j in range(q.shape[1]):
        ax.plot(t, q[:, j], lw=1.2, label=f"θ{j + 1}")
    _event_lines(ax, s["events"], colours, label=False)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("joint angle [rad]")
    ax.set_title("Joint angles")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    ax.grid(alpha=0.3)


def _tool_path(ax: Any, tool: np.ndarray, i: int, j: int) -> None:
    """The tool point's path projected on axes ``i``, ``j`` (0 = x, 1 = y, 2 = z) [m]."""
    names = "xyz"
    ax.plot(tool[:, i], tool[:, j], color="tab:blue", lw=1.4, label="tool path")
    ax.plot(tool[-1, i], tool[-1, j], "X", color="tab:red", ms=8, label="end")
    ax.plot(tool[0, i], tool[0, j], "o", color="tab:green", ms=11, mfc="none", mew=2, label="start")
    ax.set_xlabel(f"{names[i]} [m]")
    ax.set_ylabel(f"{names[j]} [m]")
    ax.set_title(f"Tool path, {names[i]}–{names[j]} (base frame)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)


def plot_run(series: dict, title: str, path: str | Path) -> Path:
    """Write one run's figure to ``path`` (PNG): distances and events, joints, tool path.

    Args:
        series: :func:`planner.scenarios.runner.run_series` of the run.
        title: the figure's title (scenario and mode).
        path: the PNG to write; its folder is made if missing.

    Raises:
        PlotUnavailable: matplotlib is not installed.
    """
    require_matplotlib()
    from matplotlib.figure import Figure

    kinds = dict.fromkeys(e["kind"] for e in series["events"])
    colours = {k: EVENT_COLOURS.get(k, "tab:brown") for k in kinds}
    fig = Figure(figsize=(12, 11), layout="constrained")
    grid = fig.add_gridspec(3, 2, height_ratios=(1.2, 1.0, 1.1))
    _distances(fig.add_subplot(grid[0, :]), series, colours)
    _joints(fig.add_subplot(grid[1, :]), series, colours)
    tool = np.array(series["tool"], dtype=float).reshape(len(series["t"]), 3)
    _tool_path(fig.add_subplot(grid[2, 0]), tool, 0, 1)
    _tool_path(fig.add_subplot(grid[2, 1]), tool, 0, 2)
    fig.suptitle(title, fontsize=13)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    return out
