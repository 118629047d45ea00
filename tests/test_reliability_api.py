"""Reliability of the HTTP API: schemathesis against our own OpenAPI schema, hypothesis on the request models.

Promise: a bad message never moves the robot and never half-applies a world update. Every
schema-invalid request gets a 4xx (a 422 naming the field), no request gets a 5xx, every response
matches the documented schema, and after any rejected request the world is as it was.

Schema-valid requests may still be refused with a 422 that the schema cannot express (a joint
outside this robot's limits, a goal outside the A* grid or inside an obstacle), so schemathesis'
``positive_data_acceptance`` check is left out; everything else it checks is on.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from schemathesis.checks import positive_data_acceptance
from server_fixtures import make_app

from benchmarks.harness import ServerThread
from server.main import create_app
from server.settings import Settings

EXAMPLES_PER_OPERATION = 30
# /plan simulates a whole run per request: fewer examples, short runs (see the hook below).
SLOW_OPERATIONS = {"POST /plan": 8}


# The operations, from a schema-only app (its lifespan never runs: no database is loaded).
OPERATIONS = sorted(
    f"{method.upper()} {path}"
    for path, item in create_app(Settings(), start_viewer=False).openapi()["paths"].items()
    for method in item
)


@pytest.fixture(scope="module")
def server() -> Iterator[ServerThread]:
    """A real uvicorn on a free loopback port (schemathesis' ASGI client would re-run the lifespan per call)."""
    with ServerThread(make_app(), timeout=60) as srv:
        yield srv


@pytest.fixture(scope="module")
def operations(server: ServerThread) -> dict[str, Any]:
    schema = schemathesis.openapi.from_url(f"{server.url}/openapi.json")
    ops = (result.ok() for result in schema.get_all_operations())  # type: ignore[union-attr]
    return {f"{op.method.upper()} {op.path}": op for op in ops}


@pytest.mark.parametrize("label", OPERATIONS)
def test_api_conforms_to_its_schema_and_never_fails(
    label: str, operations: dict[str, Any], server: ServerThread
) -> None:
    """No 5xx, documented status codes and bodies, schema-invalid input refused with a 4xx."""
    op = operations[label]

    @given(case=op.as_strategy())
    @settings(
        max_examples=SLOW_OPERATIONS.get(label, EXAMPLES_PER_OPERATION),
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    def check(case: Any) -> None:
        if label in SLOW_OPERATIONS and isinstance(case.body, dict):
            case.body["max_duration_s"] = 1.0  # a whole simulated run per request: keep it short
        case.call_and_validate(base_url=server.url, excluded_checks=[positive_data_acceptance])

    check()


# --- hypothesis: hostile request bodies ------------------------------------------------------

GOOD_SPHERE = {"id": "ball", "kind": "sphere", "position": [0.3, -0.3, 0.4], "radius": 0.05}
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])
HUGE = st.sampled_from([1e300, -1e300, 1e6])


def _deep(depth: int) -> str:
    return "[" * depth + "]" * depth


# Each bad obstacle with the field the 422 must name (a path fragment of ``loc``).
BAD_OBSTACLE = st.one_of(
    st.tuples(NON_FINITE, st.integers(0, 2)).map(
        lambda a: ({**GOOD_SPHERE, "position": [a[0] if i == a[1] else 0.1 for i in range(3)]}, "position")
    ),
    HUGE.map(lambda v: ({**GOOD_SPHERE, "position": [v, 0.0, 0.0]}, "position")),
    st.integers(0, 2).flatmap(
        lambda n: st.sampled_from([n, 4, 5000]).map(
            lambda m: ({**GOOD_SPHERE, "position": [0.1] * m}, "position")
        )
    ),
    st.floats(max_value=0.0, allow_nan=False).map(lambda r: ({**GOOD_SPHERE, "radius": r}, "radius")),
    st.floats(max_value=0.0, allow_nan=False).map(
        lambda e: ({"id": "b", "kind": "box", "position": [0, 0, 0.5], "size": [0.1, e, 0.1]}, "size")
    ),
    st.text(min_size=1, max_size=10)
    .filter(lambda k: k not in {"box", "sphere", "cylinder", "capsule"})
    .map(lambda k: ({**GOOD_SPHERE, "kind": k}, "kind")),
    st.text(
        alphabet=st.characters(min_codepoint=0x80, max_codepoint=0x10FFFF, exclude_categories=["Cs"]),
        min_size=1,
        max_size=70,
    ).map(lambda i: ({**GOOD_SPHERE, "id": i}, "id")),
    st.sampled_from([65, 1000]).map(lambda n: ({**GOOD_SPHERE, "id": "x" * n}, "id")),
    st.sampled_from(["colour", "__proto__", "mass"]).map(lambda k: ({**GOOD_SPHERE, k: 1}, k)),
)


def _loc_names(body: dict[str, Any]) -> str:
    return json.dumps([e.get("loc") for e in body.get("errors", [])]) + body["detail"]


@pytest.fixture(scope="module")
def client(server: ServerThread) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=server.url, timeout=30.0) as c:
        c.delete("/replay")  # the schema fuzzing may have left a replay writing into the world
        for task in c.get("/tasks").json():
            c.delete(f"/tasks/{task['id']}")
        yield c


def _world(client: httpx.Client) -> dict[str, Any]:
    w = client.get("/obstacles").json()
    return {"version": w["version"], "obstacles": w["obstacles"]}


@given(bad=BAD_OBSTACLE, good_before=st.booleans())
@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
def test_a_bad_obstacle_is_refused_with_its_field_and_changes_nothing(
    client: httpx.Client, bad: tuple[dict[str, Any], str], good_before: bool
) -> None:
    obstacle, field = bad
    others = [{**GOOD_SPHERE, "id": "good"}] if good_before else []
    before = _world(client)
    body = {"obstacles": [*others, obstacle]}
    r = client.put("/obstacles", content=json.dumps(body), headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    reply = r.json()
    assert reply["error"] == "ValidationError" and field in _loc_names(reply), reply
    assert _world(client) == before  # all or nothing: the good obstacle beside it was not applied either
    # The same obstacle in a planning request: refused too, and the request's world is not the live one.
    for path, extra in (
        ("/path", {"start": [0.4, 0.1, 0.3], "goal": [0.4, 0.3, 0.3]}),
        ("/reconfigure", {"position": [0.42, 0.1, 0.26], "q": [3.09, -1.76, 1.9, -1.73, -1.61, 0.0]}),
    ):
        r = client.post(
            path, content=json.dumps({**extra, **body}), headers={"content-type": "application/json"}
        )
        assert r.status_code == 422 and field in _loc_names(r.json()), r.text
    assert _world(client) == before


BAD_VECTORS = st.one_of(
    st.lists(st.floats(-1, 1), max_size=5),
    st.lists(st.floats(-1, 1), min_size=7, max_size=20),
    st.lists(NON_FINITE, min_size=6, max_size=6),
    st.sampled_from([[0.1] * 100_000, "abc", {"q": 1}, [[0.1] * 6], [True] * 6]),
)


@given(
    q=BAD_VECTORS, goal=st.one_of(st.just([0.45, 0.25, 0.25]), st.lists(NON_FINITE, min_size=3, max_size=3))
)
@example(q=[True] * 6, goal=[0.45, 0.25, 0.25])  # JSON booleans are not joint angles
@example(q=[True] * 6, goal=[math.nan, 0.0, 0.0])
@settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
def test_a_bad_configuration_or_goal_never_starts_a_task_or_moves_the_arm(
    client: httpx.Client, q: Any, goal: list[float]
) -> None:
    tasks_before = len(client.get("/tasks").json())
    world_before = _world(client)
    for path, body, field in (
        ("/tasks", {"goal": goal, "q_start": q}, "q_start"),
        ("/reconfigure", {"position": [0.42, 0.1, 0.26], "q": q}, "q"),
        ("/fk", {"q": q}, "q"),
        ("/plan", {"goal": [0.45, 0.25, 0.25], "q_start": q, "max_duration_s": 1.0}, "q_start"),
    ):
        r = client.post(path, content=json.dumps(body), headers={"content-type": "application/json"})
        assert r.status_code == 422, (path, r.text)
        assert field in _loc_names(r.json()), r.text
    assert len(client.get("/tasks").json()) == tasks_before
    assert _world(client) == world_before


@pytest.mark.parametrize(
    "raw, why",
    [
        ('{"obstacles": ' + _deep(100_000) + "}", "nested too deeply"),
        ('{"obstacles": [' + '{"a":' * 50_000 + "1" + "}" * 50_000 + "]}", "nested too deeply"),
        ("not json", "JSON decode error"),
        ('{"obstacles": [}', "JSON decode error"),
        (b"\xff\xfe{", "not UTF-8"),
        ('{"obstacles": [{"id": "a", "kind": "sphere", "position": [NaN, 0, 0], "radius": 0.1}]}', "finite"),
        (
            '{"obstacles": [{"id": "a", "kind": "sphere", "position": [Infinity, 0, 0], "radius": 0.1}]}',
            "finite",
        ),
    ],
)
def test_unparsable_bodies_are_a_422_and_change_nothing(
    client: httpx.Client, raw: str | bytes, why: str
) -> None:
    before = _world(client)
    t0 = time.monotonic()
    r = client.put("/obstacles", content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 422 and why in r.text, r.text
    assert r.json()["error"] == "ValidationError" and "Traceback" not in r.text
    assert time.monotonic() - t0 < 5.0
    assert _world(client) == before
