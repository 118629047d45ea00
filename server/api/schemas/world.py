"""Obstacles (``PUT /obstacles``, request bodies) and the obstacle feed frames (``/ws/obstacles``)."""

from __future__ import annotations

from collections import Counter
from typing import Annotated, Literal

from pydantic import BaseModel, Field, model_validator

from server.api.schemas.common import (
    EXAMPLE_BOX,
    EXAMPLE_PERSON,
    MAX_OBSTACLES,
    ErrorBody,
    Extent,
    Finite,
    ObstacleId,
    QuatPart,
    Speed,
    Strict,
    Vec3,
    examples,
)

# --- obstacles ---------------------------------------------------------------------------


class _ObstacleBase(Strict):
    id: ObstacleId
    position: Vec3
    orientation: Annotated[list[QuatPart], Field(min_length=4, max_length=4)] | None = Field(
        None, description="wxyz (normalised by the service); default identity"
    )
    velocity: Annotated[list[Speed], Field(min_length=3, max_length=3)] | None = Field(
        None, description="[vx, vy, vz] [m/s]; default zero"
    )
    role: Literal["person", "object"] | None = Field(
        None,
        description="person: speed and separation monitoring in the adaptive mode; object: the fixed "
        "safety distance; default: the planner's (person, the cautious choice)",
    )


class BoxIn(_ObstacleBase):
    kind: Literal["box"]
    size: Annotated[list[Extent], Field(min_length=3, max_length=3)] = Field(
        description="full edge lengths [lx, ly, lz] [m]"
    )


class SphereIn(_ObstacleBase):
    kind: Literal["sphere"]
    radius: Extent = Field(description="[m]")


class CylinderIn(_ObstacleBase):
    kind: Literal["cylinder"]
    radius: Extent = Field(description="[m]")
    length: Extent = Field(description="height along the local z axis, centred on position [m]")


class CapsuleIn(_ObstacleBase):
    kind: Literal["capsule"]
    radius: Extent = Field(description="[m]")
    length: Extent = Field(description="segment length along local z (total extent length + 2 radius) [m]")


ObstacleIn = Annotated[BoxIn | SphereIn | CylinderIn | CapsuleIn, Field(discriminator="kind")]


def unique_ids(obstacles: list[ObstacleIn]) -> None:
    dup = sorted(i for i, n in Counter(o.id for o in obstacles).items() if n > 1)
    if dup:
        raise ValueError(f"obstacle ids must be unique; repeated: {dup}")


class ObstaclesPut(Strict):
    """The whole world: replaces every obstacle."""

    model_config = examples({"obstacles": [EXAMPLE_PERSON, EXAMPLE_BOX]})

    obstacles: list[ObstacleIn] = Field(max_length=MAX_OBSTACLES)

    @model_validator(mode="after")
    def _check(self) -> ObstaclesPut:
        unique_ids(self.obstacles)
        return self


class ObstaclePublic(BaseModel):
    id: str
    kind: Literal["box", "sphere", "cylinder", "capsule"]
    position: list[float]
    orientation: list[float] = Field(description="wxyz, unit")
    velocity: list[float]
    size: list[float] | None = None
    radius: float | None = None
    length: float | None = None
    role: str | None = None


class WorldPublic(BaseModel):
    version: int = Field(description="bumped by every change")
    obstacles: list[ObstaclePublic]
    stamp: float | None = Field(description="client stamp of the last applied feed frame; null: no feed yet")
    feed_age_s: float | None = Field(description="seconds since the last feed frame; null: no feed yet")


# --- obstacle feed (/ws/obstacles) -------------------------------------------------------


class FeedFrame(Strict):
    """One feed frame: either the full set (``obstacles``) or a delta (``upsert`` / ``remove``)."""

    model_config = examples(
        {"stamp": 0.0, "obstacles": [EXAMPLE_PERSON, EXAMPLE_BOX]},
        {"stamp": 0.02, "upsert": [{**EXAMPLE_PERSON, "position": [-0.3, -0.598, 0.7]}], "remove": []},
    )

    stamp: Finite = Field(description="sender's time stamp [s]; must not go backwards on a connection")
    obstacles: list[ObstacleIn] | None = Field(None, max_length=MAX_OBSTACLES)
    upsert: list[ObstacleIn] | None = Field(None, max_length=MAX_OBSTACLES)
    remove: list[ObstacleId] | None = Field(None, max_length=MAX_OBSTACLES)

    @model_validator(mode="after")
    def _check(self) -> FeedFrame:
        full, delta = self.obstacles is not None, self.upsert is not None or self.remove is not None
        if full == delta:
            raise ValueError("a frame holds either 'obstacles' (the full set) or 'upsert'/'remove', not both")
        unique_ids(self.obstacles or self.upsert or [])
        both = {o.id for o in self.upsert or []} & set(self.remove or [])
        if both:
            raise ValueError(f"ids both upserted and removed in one frame: {sorted(both)}")
        return self


class FeedAck(BaseModel):
    """The answer to the frames applied together in one world version (each frame gets one answer)."""

    version: int = Field(description="world version that holds these frames' effect")
    stamp: float = Field(description="stamp of the newest frame this ack answers")
    superseded: int = Field(
        0, description="older frames this ack answers besides the newest (len(stamps) - 1)"
    )
    stamps: list[float] = Field(
        default_factory=list, description="stamps of every frame this ack answers, oldest first (last: stamp)"
    )


class FeedError(ErrorBody):
    """The answer to a rejected feed frame: the one error body, with the frame's stamp when it had one."""

    stamp: float | None = Field(None, description="the rejected frame's stamp; null: none could be read")
