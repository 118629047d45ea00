"""``hybrid-planner serve``: the service under uvicorn (:func:`serve`) and the options it runs with."""

from __future__ import annotations

import copy
import signal
from types import FrameType
from typing import Any

from server.api.ws_protocol import bounded_ws_protocol
from server.deps import RedactTokens
from server.main import create_app
from server.runtime import Runtime
from server.settings import Settings


def uvicorn_options(settings: Settings) -> dict[str, Any]:
    """The uvicorn options the service runs with (``serve`` and ``benchmarks.harness.ServerThread``).

    ``ws_max_size``: the hard WebSocket message limit (bigger: close 1009); ``ws``: uvicorn's
    protocol with ``ws_send_buffer_bytes`` of send buffering per connection (``server.api.ws_protocol``);
    ``access_log``: off unless ``settings.access_log``.
    """
    return {
        "ws_max_size": settings.max_body_bytes,
        "ws": bounded_ws_protocol(settings.ws_send_buffer_bytes),
        "access_log": settings.access_log,
    }


def log_config() -> dict[str, Any]:
    """uvicorn's logging configuration with :class:`~server.deps.RedactTokens` on every handler.

    The service's own ``server.*`` loggers (the start-up phases of ``server.runtime``, the viewer's
    warnings) print at INFO through uvicorn's console handler, in its format.
    """
    from uvicorn.config import LOGGING_CONFIG

    config = copy.deepcopy(LOGGING_CONFIG)
    config["filters"] = {"redact_tokens": {"()": RedactTokens}}
    for handler in config["handlers"].values():
        handler["filters"] = ["redact_tokens"]
    config["loggers"]["server"] = {"handlers": ["default"], "level": "INFO", "propagate": False}
    return config


def serve(host: str = "127.0.0.1", port: int = 8000, viewer_port: int = 8080, robot: str = "ur5e") -> None:
    """Run the API with uvicorn (and the viewer), printing both URLs once they are up.

    Arguments override the ``HYBRID_PLANNER_*`` environment; the other settings come from it.

    Raises:
        SystemExit: a non-loopback ``host`` without a token (the message says how to set one).
        RobotModelError: an unknown ``robot`` (checked before anything starts).
    """
    import uvicorn

    from planner import load_robot

    settings = Settings(host=host, port=port, viewer_port=viewer_port, robot=robot)
    try:
        settings.check_exposure()
    except ValueError as exc:
        raise SystemExit(f"hybrid-planner serve: {exc}") from None
    model = load_robot(settings.robot)  # fail fast (the CLI prints RobotModelError nicely)

    def announce(rt: Runtime) -> None:
        api = f"http://{host}:{port}"
        viewer = f"http://{host}:{rt.viewer.port}" if rt.viewer is not None else "off"
        print(f"hybrid-planner: API docs  {api}/docs", flush=True)
        print(f"hybrid-planner: viewer    {viewer}", flush=True)
        print(f"hybrid-planner: ready: API on {api} (landing page /), viewer on {viewer}", flush=True)

    app = create_app(settings, robot=model, on_ready=announce)
    # uvicorn shuts down gracefully on SIGTERM (lifespan: the task is stopped, the arm halted, the
    # viewer's port freed) and then re-raises the signal; exit 0 then instead of dying by it.
    previous = signal.signal(signal.SIGTERM, _exit_cleanly)
    try:
        uvicorn.run(
            app, host=host, port=port, log_level="info", log_config=log_config(), **uvicorn_options(settings)
        )
    finally:
        signal.signal(signal.SIGTERM, previous)


def _exit_cleanly(signum: int, frame: FrameType | None) -> None:
    raise SystemExit(0)
