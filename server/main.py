"""The ASGI app: :func:`create_app` (``hybrid-planner serve`` runs it: ``server.serve``)."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.staticfiles import StaticFiles

from planner import ConfigurationDatabase, RobotModel
from server import errors
from server.api.middleware import BodySizeLimit, OriginCheck
from server.api.routes import api_router, pages, unknown
from server.controller.link import heartbeat
from server.deps import SelectSubprotocol, redact_tokens_in_logs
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

    Its lifespan adds :class:`~server.deps.RedactTokens` to the log handlers (no token in the log).

    Raises:
        ValueError: a non-loopback ``settings.host`` without a token.
    """
    settings = settings or Settings()
    settings.check_exposure()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        redact_tokens_in_logs()  # the server's logging is configured by now
        with open_runtime(settings, robot=robot, database=database, start_viewer=start_viewer) as rt:
            app.state.runtime = rt
            beat = None if rt.controller is None else asyncio.create_task(heartbeat(rt.controller))
            if on_ready is not None:
                on_ready(rt)
            try:
                yield
            finally:
                if beat is not None:
                    beat.cancel()
        app.state.runtime = None

    # /docs and /redoc: server.api.routes.pages, with their assets from a package (no CDN)
    app = FastAPI(title="hybrid-planner", version="0.1.0", lifespan=lifespan, docs_url=None, redoc_url=None)
    app.openapi = pages.openapi_for(app, token=bool(settings.token_value))  # type: ignore[method-assign]
    app.state.settings = settings  # for server.serve.uvicorn_options before the lifespan has run
    errors.install(app)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(OriginCheck, settings=settings)
    app.add_middleware(
        CORSMiddleware,
        allow_origins=settings.allowed_origins(),
        allow_methods=["GET", "PUT", "POST", "DELETE"],
        allow_headers=["Authorization", "Content-Type"],
    )
    app.add_middleware(SelectSubprotocol)
    app.include_router(api_router)
    unknown.install(app)  # a WebSocket to an unknown path: 404
    app.mount(pages.DOCS_ASSETS_URL, StaticFiles(directory=pages.DOCS_ASSETS), name="docs-assets")
    app.mount("/static", StaticFiles(directory=settings.static_dir), name="static")
    return app
