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
    """Every error response: ``error`` names what went wrong, ``detail`` says why (a message, or for a
    validation error one entry per bad field: ``loc``, ``msg``, ``type``, ``ctx`` with the allowed range)."""

    error: str = Field(
        description="exception class or HTTP phrase, e.g. ValidationError, NoPath, Unauthorized"
    )
    detail: str | list[dict[str, Any]] = Field(
        description="the reason; validation errors: one entry per field"
    )
    message: str | None = Field(None, description="validation errors: a one-line summary")


ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    code: {"model": ErrorBody, "description": text}
    for code, text in (
        (401, "missing or wrong token (write endpoints, when a token is configured)"),
        (404, "unknown id, robot or scenario"),
        (409, "no free configuration or path; the arm is busy"),
        (413, "request body over the limit"),
        (422, "invalid input: the field and the allowed range"),
        (500, "internal error (never with a stack trace)"),
        (503, "the configuration database is unusable"),
    )
}
