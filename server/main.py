"""The ASGI app (:func:`create_app`) and ``hybrid-planner serve`` (:func:`serve`)."""

from __future__ import annotations

import signal
import sys
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from types import FrameType
from typing import Any

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.staticfiles import StaticFiles

from planner import ConfigurationDatabase, RobotModel
from server import errors
from server.api.middleware import BodySizeLimit
from server.api.routes import api_router
from server.api.ws_protocol import bounded_ws_protocol
from server.runtime import Runtime, open_runtime
from server.settings import Settings


def create_app(
    settings: Settings | None = None,
    *,
    robot: RobotModel | None = None,
    database: ConfigurationDatabase | None = None,
    start_viewer: bool | None = None,
    on_ready: Callable[[Runtime], None] | None = None,
) -> FastAPI:
    """The service. Heavy state (robot, database, planner, viewer) is built in the lifespan (see ``server.runtime``).

    Args:
        settings: default: from the ``HYBRID_PLANNER_*`` environment.
        robot, database: already loaded ones (tests pass a small database); default: loaded in
            the lifespan (the database with ``ensure_database``: built once when not cached).
        start_viewer: default: when ``settings.viewer_port`` is not 0.
        on_ready: called with the runtime once everything is up.

    Raises:
        ValueError: a non-loopback ``settings.host`` without a token.
    """
    settings = settings or Settings()
    settings.check_exposure()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        with open_runtime(settings, robot=robot, database=database, start_viewer=start_viewer) as rt:
            app.state.runtime = rt
            if on_ready is not None:
                on_ready(rt)
            yield
        app.state.runtime = None

    app = FastAPI(title="hybrid-planner", version="0.1.0", lifespan=lifespan)
    app.state.settings = settings  # for uvicorn_options() before the lifespan has run
    errors.install(app)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(
        CORSMiddleware,
        allow_origins=settings.allowed_origins(),
        allow_methods=["GET", "PUT", "POST", "DELETE"],
        allow_headers=["Authorization", "Content-Type"],
    )
    app.include_router(api_router)
    app.mount("/static", StaticFiles(directory=settings.static_dir), name="static")
    return app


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


def serve(host: str = "127.0.0.1", port: int = 8000, viewer_port: int = 8080, robot: str = "ur5e") -> None:
    """Run the API with uvicorn (and the viewer), printing both URLs once they are up.

    Arguments override the ``HYBRID_PLANNER_*`` environment; the other settings come from it.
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
        print(f"hybrid-planner: API docs  http://{host}:{port}/docs", flush=True)
        viewer = f"http://{host}:{rt.viewer.port}" if rt.viewer is not None else "off"
        print(f"hybrid-planner: viewer    {viewer}", flush=True)

    app = create_app(settings, robot=model, on_ready=announce)
    # uvicorn shuts down gracefully on SIGTERM (lifespan: the task is stopped, the arm halted, the
    # viewer's port freed) and then re-raises the signal; exit 0 then instead of dying by it.
    previous = signal.signal(signal.SIGTERM, _exit_cleanly)
    sys.setswitchinterval(settings.switch_interval_ms / 1000.0)
    try:
        uvicorn.run(app, host=host, port=port, log_level="info", **uvicorn_options(settings))
    finally:
        signal.signal(signal.SIGTERM, previous)


def _exit_cleanly(signum: int, frame: FrameType | None) -> None:
    raise SystemExit(0)
