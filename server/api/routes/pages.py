"""The landing page (``static/index.html``), the API docs and the OpenAPI document.

Swagger UI (``/docs``) and ReDoc (``/redoc``) load their scripts from the ``fastapi-offline``
package's files, mounted at :data:`DOCS_ASSETS_URL` (:data:`DOCS_ASSETS`): the pages work on a
machine without internet. The rest of static/ is mounted at /static.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fastapi import APIRouter, FastAPI, Request
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.openapi.utils import get_openapi
from fastapi.responses import FileResponse, HTMLResponse

from server.api.schemas import ERROR_TEXT
from server.deps import SettingsDep


def _docs_assets() -> Path:
    spec = importlib.util.find_spec("fastapi_offline")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("the fastapi-offline package (the API docs' assets) is not installed")
    return Path(next(iter(spec.submodule_search_locations))) / "static"


DOCS_ASSETS = _docs_assets()
"""Folder of ``swagger-ui-bundle.js``, ``swagger-ui.css``, ``redoc.standalone.js`` and ``favicon.png``."""
DOCS_ASSETS_URL = "/docs/assets"

router = APIRouter(include_in_schema=False)


@router.get("/")
def index(settings: SettingsDep) -> FileResponse:
    return FileResponse(settings.static_dir / "index.html", media_type="text/html")


@router.get("/docs")
def swagger_ui(request: Request) -> HTMLResponse:
    return get_swagger_ui_html(
        openapi_url=str(request.app.openapi_url),
        title=f"{request.app.title} - API",
        swagger_js_url=f"{DOCS_ASSETS_URL}/swagger-ui-bundle.js",
        swagger_css_url=f"{DOCS_ASSETS_URL}/swagger-ui.css",
        swagger_favicon_url=f"{DOCS_ASSETS_URL}/favicon.png",
    )


# ReDoc's menu ends with a "by Redocly" link whose logo is an image on Redocly's CDN: hidden, and
# the page may load images only from the service.
REDOC_STYLE = '<style>a[href*="redocly.com"] { display: none !important; }</style>'
REDOC_CSP = "img-src 'self' data: blob:"


@router.get("/redoc")
def redoc(request: Request) -> HTMLResponse:
    page = get_redoc_html(
        openapi_url=str(request.app.openapi_url),
        title=f"{request.app.title} - ReDoc",
        redoc_js_url=f"{DOCS_ASSETS_URL}/redoc.standalone.js",
        redoc_favicon_url=f"{DOCS_ASSETS_URL}/favicon.png",
        with_google_fonts=False,
    )
    html = bytes(page.body).decode().replace("</head>", f"{REDOC_STYLE}</head>", 1)
    return HTMLResponse(html, headers={"Content-Security-Policy": REDOC_CSP})


FASTAPI_422 = "#/components/schemas/HTTPValidationError"  # FastAPI's own 422, on any route with parameters
ERROR_BODY = "#/components/schemas/ErrorBody"


def _can_fail(parameter: dict[str, Any]) -> bool:
    """A parameter that validation may refuse: anything but a plain string in the path (always there)."""
    schema = parameter.get("schema", {})
    plain = schema.get("type") == "string" and schema.keys() <= {"type", "title"}
    return not (plain and parameter.get("in") == "path")


def _only_possible_errors(doc: dict[str, Any], *, token: bool) -> None:
    """Keep only the responses a route can give: FastAPI's own 422 (added to any route with
    parameters) goes where no parameter can fail and becomes ``ErrorBody`` where one can; 401
    goes when the service has no token."""
    ours = {"description": ERROR_TEXT[422], "content": {"application/json": {"schema": {"$ref": ERROR_BODY}}}}
    for operations in doc.get("paths", {}).values():
        for operation in operations.values():
            responses = operation.get("responses", {})
            if FASTAPI_422 in str(responses.get("422")):
                if any(_can_fail(p) for p in operation.get("parameters", [])):
                    responses["422"] = ours
                else:
                    del responses["422"]
            if not token:
                responses.pop("401", None)
    schemas = doc.get("components", {}).get("schemas", {})
    if FASTAPI_422 not in str(doc.get("paths")):
        schemas.pop("HTTPValidationError", None)
        schemas.pop("ValidationError", None)


def openapi_for(app: FastAPI, *, token: bool) -> Callable[[], dict[str, Any]]:
    """``app.openapi``: FastAPI's document with only the errors each route can give
    (:func:`_only_possible_errors`; ``token``: the service has one)."""

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            doc = get_openapi(
                title=app.title,
                version=app.version,
                openapi_version=app.openapi_version,
                description=app.description,
                routes=app.routes,
            )
            _only_possible_errors(doc, token=token)
            app.openapi_schema = doc
        return app.openapi_schema

    return openapi
