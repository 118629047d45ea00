"""Service settings from the environment (prefix ``HYBRID_PLANNER_``), via pydantic-settings.

Example: ``HYBRID_PLANNER_PORT=9000 HYBRID_PLANNER_TOKEN=s3cret hybrid-planner serve --host 0.0.0.0``.
List values (``HYBRID_PLANNER_CORS_ORIGINS``) are JSON: ``'["http://example.org:8000"]'``.
"""

from __future__ import annotations

import ipaddress
import os
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

STATIC_DIR = Path(__file__).resolve().parent.parent / "static"
MIN_SAFETY_DISTANCE_M = 0.02  # the default safety floor [m]: the paper's d_s


class Settings(BaseSettings):
    """Everything the service reads at start-up. Immutable once the app is created."""

    model_config = SettingsConfigDict(env_prefix="HYBRID_PLANNER_", frozen=True, extra="ignore")

    host: str = Field(default="127.0.0.1", description="API bind address")
    port: int = Field(default=8000, ge=0, le=65535, description="API port")
    viewer_port: int = Field(default=8080, ge=0, le=65535, description="viser port; 0 = no viewer")
    robot: str = Field(default="ur5e", min_length=1, max_length=64, description="robot folder under robots/")
    token: SecretStr | None = Field(
        default=None, description="bearer token for write endpoints and WebSockets; required off loopback"
    )
    control_rate_hz: float = Field(
        default=50.0, gt=0, le=1000, description="control loop and /ws/state rate [Hz]"
    )
    stale_after_ms: float = Field(
        default=200.0, gt=0, description="obstacle feed older than this is stale [ms]"
    )
    controller: Literal["process", "inline"] = Field(
        default="process",
        description="where the control loop, task, driver and live world run: a process of their own "
        "(process) or threads of the API process (inline: tests, debugging)",
    )
    api_stale_after_ms: float = Field(
        default=500.0,
        gt=0,
        le=10_000,
        description="the controller process holds the arm when the API process has been silent this long [ms]",
    )
    controller_nice: int = Field(
        default=-10,
        ge=-20,
        le=19,
        description="niceness the controller process asks for (lower: more CPU when the cores are contended; "
        "needs the privilege, else it says so in /health)",
    )
    max_body_bytes: int = Field(default=1 << 20, gt=0, description="largest HTTP request body [bytes]")
    ws_max_frame_bytes: int = Field(default=64 << 10, gt=0, description="largest feed frame accepted [bytes]")
    ws_send_buffer_bytes: int = Field(
        default=64 << 10,
        ge=4 << 10,
        le=16 << 20,
        description="per /ws/state connection: the server's socket send buffer (SO_SNDBUF) and its transport's "
        "write high-water mark [bytes]; bounds what a client that reads nothing holds and how soon its sends block",
    )
    ws_send_timeout_s: float = Field(
        default=5.0,
        gt=0.0,
        le=600.0,
        description="/ws/state: a client whose frame cannot be sent for this long (it reads nothing) is closed "
        "with 1008 [s]",
    )
    cors_origins: list[str] | None = Field(
        default=None,
        description="browser origins allowed besides the service's own: CORS (default: only the service's "
        "own) and the Origin of a WebSocket handshake (the viewer's included; always also the service's own)",
    )
    safety_distance_m: float = Field(
        default=0.02, ge=0.0, le=0.5, description="robot-obstacle clearance of a task by default [m]"
    )
    min_safety_distance_m: float = Field(
        default=MIN_SAFETY_DISTANCE_M,
        ge=0.0,
        le=0.5,
        description="the safety floor: a task (POST /tasks, the viewer) with a smaller safety distance is "
        "refused [m]; safety_distance_m must not be below it",
    )
    control_max_rate_hz: float = Field(
        default=200.0,
        gt=0,
        le=2000,
        description="the loop also ticks as soon as a new obstacle state arrives, at most this often [Hz]",
    )
    db_step_deg: float = Field(default=4.0, gt=0.5, le=30.0, description="database joint grid step eta [deg]")
    db_cell_m: float = Field(default=0.01, gt=0.0, le=0.1, description="database tolerance zeta [m]")
    grid_origin: tuple[float, float, float] | None = Field(
        default=None,
        description="A* grid min corner [m], base frame, with grid_shape: a grid narrower than the robot's "
        "workspace, which it must lie inside (e.g. the paper's 1 m cube: [-0.1, -0.4, 0.0] with [50, 50, 50]); "
        "unset: the whole workspace (GET /robot's grid)",
    )
    grid_cell_m: float = Field(default=0.02, gt=0.001, le=0.2, description="A* cell edge [m]")
    grid_shape: tuple[int, int, int] | None = Field(
        default=None, description="A* cells along x, y, z, with grid_origin; unset: the whole workspace"
    )
    warm_up: bool = Field(
        default=True, description="run one small plan at start-up (loads the compiled kernels before a task)"
    )
    planning: Literal["process", "thread"] = Field(
        default="process",
        description="where POST /path, /reconfigure and /plan compute: worker processes on the same database "
        "file (process), or threads of the API process (thread: tests, debugging)",
    )
    planning_workers: int | None = Field(
        default=None,
        ge=1,
        le=64,
        description="POST /path and /reconfigure computed at once; default: one worker process per core "
        "(planning=thread: 1, since a thread holds the interpreter lock)",
    )
    planning_nice: int = Field(
        default=5,
        ge=0,
        le=19,
        description="how much the planning worker processes lower their priority: on contended cores the "
        "controller and the API's I/O (feed, /health, WebSockets) run first",
    )
    planning_queue: int = Field(
        default=32,
        ge=1,
        le=4096,
        description="requests a planning pool holds (computing or waiting); one more answers 429 with Retry-After",
    )
    planning_duty: float = Field(
        default=0.5,
        gt=0.0,
        le=1.0,
        description="largest share of the wall time the /path and /reconfigure threads compute back to back "
        "(server.live.pacing; 1 = unpaced): leaves the interpreter lock to the control loop under saturating load",
    )
    gil_switch_interval_s: float | None = Field(
        default=0.001,
        gt=0.0,
        le=0.1,
        description="the interpreter's thread switch interval while the service runs [s] (sys.setswitchinterval, "
        "restored at shutdown; None: leave Python's): how long a thread that wants the interpreter lock, such "
        "as the control loop's, waits behind a busy one",
    )
    reconfigure_budget_ms: float = Field(
        default=250.0,
        gt=0,
        le=10_000,
        description="POST /reconfigure: wall-time bound [ms] of OMRM's complete search; when it runs out "
        "the fallback planner (RRT-Connect, fallback time) answers with a path",
    )
    batch_workers: int = Field(
        default=1,
        ge=1,
        le=64,
        description="POST /plan computed at once (more wait), in a pool of its own: a plan of seconds never "
        "holds up /path and /reconfigure",
    )
    access_log: bool = Field(
        default=False,
        description="hybrid-planner serve: log every HTTP request (uvicorn's access log); off by default: the "
        "log line is a noticeable share of the event loop's time under load",
    )
    max_plan_samples: int = Field(
        default=500, ge=2, le=100_000, description="POST /plan subsamples longer trajectories to this many"
    )
    static_dir: Path = Field(default=STATIC_DIR, description="folder served at / and /static")

    def planning_worker_count(self) -> int:
        """``planning_workers``, or its default: the cores for processes, 1 for threads."""
        if self.planning_workers is not None:
            return self.planning_workers
        return max(1, os.cpu_count() or 1) if self.planning == "process" else 1

    @model_validator(mode="after")
    def _safety_default_above_floor(self) -> Settings:
        if self.safety_distance_m < self.min_safety_distance_m:
            raise ValueError(
                f"safety_distance_m {self.safety_distance_m:g} m is below the safety floor "
                f"min_safety_distance_m {self.min_safety_distance_m:g} m: raise it to at least the floor"
            )
        return self

    @model_validator(mode="after")
    def _grid_origin_with_shape(self) -> Settings:
        if (self.grid_origin is None) != (self.grid_shape is None):
            raise ValueError(
                "set both grid_origin [m] and grid_shape (cells) for a narrower A* grid, or neither for the "
                "robot's whole workspace"
            )
        return self

    @property
    def is_loopback(self) -> bool:
        """True when the API only listens on this machine (127.0.0.0/8, ::1 or localhost)."""
        if self.host == "localhost":
            return True
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            return False

    @property
    def token_value(self) -> str | None:
        return self.token.get_secret_value() if self.token is not None else None

    def own_origins(self, port: int) -> list[str]:
        """The origins of this service's listener on ``port``: 127.0.0.1, localhost and ``host`` (not a wildcard)."""
        hosts = dict.fromkeys(["127.0.0.1", "localhost", self.host])
        return [
            f"http://[{h}]:{port}" if ":" in h else f"http://{h}:{port}"
            for h in hosts
            if h not in ("0.0.0.0", "::")
        ]

    def allowed_origins(self) -> list[str]:
        """CORS origins: the configured list, or the API's own origins."""
        if self.cors_origins is not None:
            return list(self.cors_origins)
        return self.own_origins(self.port)

    def websocket_origins(self, port: int) -> frozenset[str]:
        """The ``Origin`` values a WebSocket handshake to the listener on ``port`` may carry.

        Its own origins and ``cors_origins``, lower case without a trailing slash; a handshake
        without ``Origin`` (not a browser) is allowed by the callers, every other one refused.
        """
        return frozenset(o.lower().rstrip("/") for o in (*self.own_origins(port), *(self.cors_origins or ())))

    def origin_allowed(self, origins: list[str], port: int) -> bool:
        """Whether a request carrying these ``Origin`` header values may reach the listener on ``port``.

        No ``Origin``: a client that is not a browser, allowed. One value: allowed when it is in
        :meth:`websocket_origins`. Several values: refused.
        """
        if not origins:
            return True
        return len(origins) == 1 and origins[0].strip().lower().rstrip("/") in self.websocket_origins(port)

    def check_exposure(self) -> None:
        """Refuse a non-loopback bind address without a token.

        Raises:
            ValueError: ``host`` is not a loopback address and ``HYBRID_PLANNER_TOKEN`` is unset.
        """
        if not self.is_loopback and not self.token_value:
            raise ValueError(
                f"refusing to listen on {self.host!r} without a token: set HYBRID_PLANNER_TOKEN "
                "(clients then send 'Authorization: Bearer <token>'), or bind to 127.0.0.1"
            )
