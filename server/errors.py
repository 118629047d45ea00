"""The one place that maps planner exceptions (and anything unexpected) to HTTP responses.

Every error body is ``{"error": <class name or HTTP phrase>, "detail": <message or list>}``; validation errors
add ``"message"``, a one-line summary. Unknown exceptions become a generic 500 (the traceback
goes to the log, never into the body).
"""

from __future__ import annotations

import logging
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException

from planner import (
    DatabaseError,
    FallbackFailed,
    InvalidInput,
    NoCollisionFreeCandidate,
    NoPath,
    PlannerError,
    RobotModelError,
    StartInCollision,
    UnreachableTarget,
)
from server.live.tasks import StartMismatch, TaskConflict, UnknownTask
from server.live.world import UnknownObstacle

log = logging.getLogger(__name__)

# Checked in order: the first class the exception is an instance of decides.
# InvalidInput covers InvalidObstacle, OutsideGrid and ScenarioError; DatabaseError covers DatabaseMismatch.
STATUS: tuple[tuple[type[PlannerError], int], ...] = (
    (InvalidInput, 422),
    (UnreachableTarget, 422),
    (NoCollisionFreeCandidate, 409),
    (StartInCollision, 409),
    (NoPath, 409),
    (FallbackFailed, 409),
    (RobotModelError, 404),  # requests reach a robot only by name: an unknown name
    (DatabaseError, 503),
)


def status_for(exc: PlannerError) -> int:
    """HTTP status of a planner exception (500 for a PlannerError not in :data:`STATUS`)."""
    return next((code for cls, code in STATUS if isinstance(exc, cls)), 500)


def error_body(exc: BaseException) -> dict[str, Any]:
    """The JSON error body of a planner exception (also sent on the WebSockets)."""
    return {"error": type(exc).__name__, "detail": str(exc)}


def validation_errors(errors: Any) -> list[dict[str, Any]]:
    """Pydantic errors without the echoed input: location, message, type and bounds (``ctx``)."""
    return [
        {
            k: jsonable_encoder(e[k], custom_encoder={Exception: str})
            for k in ("loc", "msg", "type", "ctx")
            if k in e
        }
        for e in errors
    ]


def summary(errors: list[dict[str, Any]]) -> str:
    return "; ".join(f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in errors)


async def _planner_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, PlannerError)
    code = status_for(exc)
    if code == 500:
        log.error("unmapped planner error on %s", request.url.path, exc_info=exc)
    return JSONResponse(error_body(exc), status_code=code)


async def _validation_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    errors = validation_errors(exc.errors())
    body = {"error": "ValidationError", "detail": errors, "message": summary(errors)}
    return JSONResponse(body, status_code=422)


# Service (not planner) errors: an unknown id is 404, a busy arm 409.
SERVICE_STATUS: tuple[tuple[type[Exception], int], ...] = (
    (UnknownObstacle, 404),
    (UnknownTask, 404),
    (TaskConflict, 409),
    (StartMismatch, 409),
)


async def _service_error(request: Request, exc: Exception) -> JSONResponse:
    code = next(code for cls, code in SERVICE_STATUS if isinstance(exc, cls))
    return JSONResponse({"error": type(exc).__name__, "detail": str(exc.args[0])}, status_code=code)


def _unparsable_body(cause: BaseException) -> JSONResponse:
    """FastAPI's 400 for a body its JSON decoder gave up on, as the same 422 as any other bad JSON."""
    if isinstance(cause, RecursionError):
        why = "JSON nested too deeply"
    elif isinstance(cause, UnicodeError):
        why = "body is not UTF-8"
    else:
        why = f"body could not be decoded ({type(cause).__name__})"
    errors = [{"loc": ["body"], "msg": f"JSON decode error: {why}", "type": "json_invalid"}]
    return JSONResponse({"error": "ValidationError", "detail": errors, "message": summary(errors)}, 422)


async def _http_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, HTTPException)
    if exc.status_code == 400 and exc.__cause__ is not None:  # fastapi: "error parsing the body"
        return _unparsable_body(exc.__cause__)
    body = {"error": HTTPStatus(exc.status_code).phrase, "detail": exc.detail}
    return JSONResponse(body, status_code=exc.status_code, headers=exc.headers)


async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
    log.error("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
    return JSONResponse({"error": "InternalError", "detail": "internal server error"}, status_code=500)


def install(app: FastAPI) -> None:
    """Register the handlers on ``app``."""
    app.add_exception_handler(PlannerError, _planner_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
    for cls, _ in SERVICE_STATUS:
        app.add_exception_handler(cls, _service_error)
    app.add_exception_handler(HTTPException, _http_error)
    app.add_exception_handler(Exception, _unexpected)
