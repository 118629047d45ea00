"""Field types shared by every schema: bounded finite numbers, vectors, ids, and the strict base model.

Frames and units: positions in the robot base frame [m], quaternions ``wxyz``, joint angles
[rad], velocities [m/s], durations [ms] unless a name says ``_s``.
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

MAX_OBSTACLES = 64  # per request or feed frame
MAX_COORD_M = 10.0  # |x|, |y|, |z| of any position [m]
MAX_EXTENT_M = 10.0  # largest radius, length or box edge [m]
MAX_SPEED_M_S = 20.0  # largest obstacle velocity component [m/s]

# The request models' examples: the paper's simulation set-up (scenario paper-sim-1).
EXAMPLE_Q = [
    3.088992,
    -1.761026,
    1.896187,
    -1.729074,
    -1.612932,
    0.0,
]  # [rad], tool at EXAMPLE_START, gripper down
EXAMPLE_START = [0.42, 0.10, 0.26]  # [m]
EXAMPLE_GOAL = [0.45, 0.25, 0.25]  # [m], below EXAMPLE_BOX
EXAMPLE_BOX = {
    "id": "box",
    "kind": "box",
    "position": [0.45, 0.25, 0.4],
    "size": [0.3, 0.1, 0.1],
    "role": "object",
}
EXAMPLE_PERSON = {
    "id": "person-1",
    "kind": "capsule",
    "position": [-0.3, -0.6, 0.7],
    "radius": 0.15,
    "length": 0.9,
    "velocity": [0.0, 0.1, 0.0],
    "role": "person",
}


def examples(*bodies: dict[str, Any]) -> ConfigDict:
    """``model_config`` of a strict request model whose OpenAPI examples are ``bodies``."""
    return ConfigDict(extra="forbid", json_schema_extra={"examples": list(bodies)})


Finite = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Coord = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-MAX_COORD_M, le=MAX_COORD_M)]
Extent = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0.0, le=MAX_EXTENT_M)]
Speed = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-MAX_SPEED_M_S, le=MAX_SPEED_M_S)]
QuatPart = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-1.0, le=1.0)]

Vec3 = Annotated[list[Coord], Field(min_length=3, max_length=3, description="[x, y, z] [m], base frame")]
Wxyz = Annotated[list[Finite], Field(min_length=4, max_length=4, description="unit quaternion [w, x, y, z]")]
JointVector = Annotated[list[Finite], Field(min_length=6, max_length=6, description="joint angles [rad]")]
ObstacleId = Annotated[
    str,
    Field(
        min_length=1,
        max_length=64,
        pattern=r"^[A-Za-z0-9_.:\-]+$",
        description="1-64 characters: letters, digits, _ . : -",
    ),
]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ErrorBody(BaseModel):
    """Every error response: ``error`` names what went wrong, ``detail`` says why in one line of text.

    Validation errors (422) add ``errors``: one entry per bad field (``loc``, ``msg``, ``type``,
    ``ctx`` with the allowed range); other errors may add fields of their own.
    """

    model_config = ConfigDict(extra="allow")

    error: str = Field(
        description="exception class or HTTP phrase, e.g. ValidationError, NoPath, Unauthorized"
    )
    detail: str = Field(description="the reason and what is allowed, one line")
    errors: list[dict[str, Any]] | None = Field(None, description="validation errors: one entry per field")


ERROR_TEXT: dict[int, str] = {
    401: "missing or wrong token (the service has a token)",
    403: "the request's Origin is not allowed (a page of another site)",
    404: "unknown id or scenario",
    409: "no free configuration or path, or the arm is busy",
    413: "request body over the limit",
    422: "invalid input: the field and the allowed range",
    429: "a planning pool is full (setting planning_queue): retry after the Retry-After seconds",
    500: "internal error (never with a stack trace)",
    503: "the controller process is not running: nothing reaches the arm",
}


def error_responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` for the error statuses ``codes`` (500 is always added)."""
    return {code: {"model": ErrorBody, "description": ERROR_TEXT[code]} for code in sorted({*codes, 500})}
