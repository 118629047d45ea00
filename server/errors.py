"""The service's exception tree and the one place that maps it, and the planner's, to HTTP responses.

:class:`ServiceError` is the root of what the service itself refuses (an unknown id, a busy arm);
the planner's own refusals are :class:`planner.PlannerError`. :data:`STATUS` maps both trees to
HTTP statuses. Every error body is ``{"error": <class name or HTTP phrase>, "detail": <one line of
text>}`` (:func:`error_reply`); validation errors add ``"errors"``, one entry per bad field, and a
start or goal the A* grid refuses adds where it is (:func:`error_body`).
Unknown exceptions become a generic 500 (the traceback goes to the log, never into the body).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from http import HTTPStatus
from typing import Any

import numpy as np
from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException

from planner import (
    DatabaseError,
    FallbackFailed,
    InObstacle,
    InvalidInput,
    NoCollisionFreeCandidate,
    NoPath,
    OutsideWorkspace,
    PlannerError,
    RobotModelError,
    StartInCollision,
    UnknownScenario,
    UnreachableTarget,
)

log = logging.getLogger(__name__)


class ServiceError(Exception):
    """Root of the service's own errors: a request the live state refuses (its message says why)."""


class UnknownObstacle(ServiceError, LookupError):
    """An obstacle id that is not in the world (HTTP 404)."""

    def __init__(self, obstacle_id: str, known: Iterable[str]):
        known = sorted(known)
        super().__init__(
            f"no obstacle {obstacle_id!r}; known ids: {', '.join(known) if known else '(none, the world is empty)'}"
        )


class UnknownTask(ServiceError, LookupError):
    """A task id the service does not know (HTTP 404); ``kept``: how many recent tasks it keeps."""

    def __init__(self, task_id: str, known: list[str], kept: int):
        super().__init__(
            f"no task {task_id!r}; known: {', '.join(known) if known else '(none yet)'} "
            f"(the last {kept} are kept)"
        )


class TaskConflict(ServiceError):
    """A task is already running on the arm (HTTP 409)."""

    def __init__(self, active_id: str):
        super().__init__(
            f"task {active_id} is still active on this arm; stop it first (DELETE /tasks/{active_id}) "
            "or wait for it to end"
        )


class StartMismatch(ServiceError):
    """A ``q_start`` (6,) [rad] a real arm is not within ``tolerance_rad`` of (HTTP 409).

    Only the simulated arm can be moved there.
    """

    def __init__(self, q_now: np.ndarray, q_start: np.ndarray, tolerance_rad: float):
        super().__init__(
            f"the arm is at {np.round(q_now, 4).tolist()} rad, not at q_start "
            f"{np.round(q_start, 4).tolist()} rad (tolerance {tolerance_rad} rad); only the simulated "
            "arm can be moved there: omit q_start or move the arm first"
        )


class ControllerUnavailable(ServiceError):
    """The controller process is gone or does not answer (HTTP 503): nothing reaches the arm now."""


class PlanningBusy(ServiceError):
    """A planning pool already holds its ``limit`` of requests (HTTP 429 with ``Retry-After``)."""

    RETRY_AFTER_S = 1

    def __init__(self, pool: str, limit: int):
        super().__init__(
            f"the {pool} pool already holds {limit} requests (setting planning_queue); retry after "
            f"{self.RETRY_AFTER_S} s"
        )


class RemoteError(ServiceError):
    """An error the controller process answered with: its HTTP status and body, passed on as they are."""

    def __init__(self, status: int, body: dict[str, Any]):
        super().__init__(str(body.get("detail", "")))
        self.status, self.body = int(status), dict(body)


# Checked in order: the first class the exception is an instance of decides.
# InvalidInput covers InvalidObstacle, OutsideGrid and ScenarioError; DatabaseError covers DatabaseMismatch.
STATUS: tuple[tuple[type[Exception], int], ...] = (
    (UnknownScenario, 404),  # a ScenarioError (InvalidInput): requests name shipped scenarios only
    (OutsideWorkspace, 422),  # start or goal outside the A* grid: the body adds point and workspace
    (InObstacle, 422),  # start or goal in an inflated obstacle: the body adds point, cell and nearest_free
    (InvalidInput, 422),
    (UnreachableTarget, 422),
    (NoCollisionFreeCandidate, 409),
    (StartInCollision, 409),
    (NoPath, 409),
    (FallbackFailed, 409),
    (RobotModelError, 404),  # requests reach a robot only by name: an unknown name
    (DatabaseError, 503),
    (UnknownObstacle, 404),
    (UnknownTask, 404),
    (TaskConflict, 409),
    (StartMismatch, 409),
    (ControllerUnavailable, 503),
    (PlanningBusy, 429),
)


def status_for(exc: Exception) -> int:
    """HTTP status of a planner or service exception (500 for one not in :data:`STATUS`)."""
    if isinstance(exc, RemoteError):
        return exc.status
    return next((code for cls, code in STATUS if isinstance(exc, cls)), 500)


def error_body(exc: BaseException) -> dict[str, Any]:
    """The JSON error body of a planner or service exception (also sent on the WebSockets).

    An exception with ``counts`` (:class:`planner.NoCollisionFreeCandidate`) adds them as ``search``;
    one with ``body_fields()`` (:class:`planner.OutsideWorkspace`: ``point``, ``workspace: {lower,
    upper}``; :class:`planner.InObstacle`: ``point``, ``cell``, ``nearest_free``) adds those.
    """
    if isinstance(exc, RemoteError):
        return dict(exc.body)
    counts = getattr(exc, "counts", None)
    fields = exc.body_fields() if isinstance(exc, OutsideWorkspace | InObstacle) else {}
    return {
        "error": type(exc).__name__,
        "detail": str(exc),
        **({"search": counts} if counts else {}),
        **fields,
    }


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
    """One line of ``loc: msg`` per validation error, joined by ``; ``."""
    return "; ".join(f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in errors)


def error_reply(status: int, error: str, detail: str, **extra: Any) -> JSONResponse:
    """The one error body: ``{"error", "detail", **extra}`` (``schemas.ErrorBody``)."""
    return JSONResponse({"error": error, "detail": detail, **extra}, status_code=status)


def validation_reply(errors: list[dict[str, Any]]) -> JSONResponse:
    """422 ``ValidationError``: ``detail`` the :func:`summary`, ``errors`` the entries."""
    return error_reply(422, "ValidationError", summary(errors), errors=errors)


async def _domain_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, PlannerError | ServiceError)
    code = status_for(exc)
    if code == 500:
        log.error("unmapped %s on %s", type(exc).__name__, request.url.path, exc_info=exc)
    reply = error_reply(code, **error_body(exc))
    if isinstance(exc, PlanningBusy):
        reply.headers["Retry-After"] = str(exc.RETRY_AFTER_S)
    return reply


async def _validation_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    return validation_reply(validation_errors(exc.errors()))


def _unparsable_body(cause: BaseException) -> JSONResponse:
    """FastAPI's 400 for a body its JSON decoder gave up on, as the same 422 as any other bad JSON."""
    if isinstance(cause, RecursionError):
        why = "JSON nested too deeply"
    elif isinstance(cause, UnicodeError):
        why = "body is not UTF-8"
    else:
        why = f"body could not be decoded ({type(cause).__name__})"
    return validation_reply([{"loc": ["body"], "msg": f"JSON decode error: {why}", "type": "json_invalid"}])


async def _http_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, HTTPException)
    if exc.status_code == 400 and exc.__cause__ is not None:  # fastapi: "error parsing the body"
        return _unparsable_body(exc.__cause__)
    phrase = HTTPStatus(exc.status_code).phrase
    detail = str(exc.detail)
    if exc.status_code in (404, 405) and detail == phrase:  # no such route, or not with this method
        detail = f"no route {request.method} {request.url.path}; the API's routes are listed at /docs"
    reply = error_reply(exc.status_code, phrase, detail)
    reply.headers.update(exc.headers or {})
    return reply


INTERNAL_ERROR = {"error": "InternalError", "detail": "internal server error"}  # a 500's whole body


async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
    log.error("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
    return error_reply(500, **INTERNAL_ERROR)


def install(app: FastAPI) -> None:
    """Register the handlers on ``app``."""
    app.add_exception_handler(PlannerError, _domain_error)
    app.add_exception_handler(ServiceError, _domain_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(HTTPException, _http_error)
    app.add_exception_handler(Exception, _unexpected)
