"""Every request model's OpenAPI example works: posted to its route on a real service (uvicorn, the
small database) it is answered with 2xx; the feed frame's examples are acknowledged on /ws/obstacles.

The examples are read from the served ``/openapi.json``, as Swagger UI and ReDoc show them, and sent
in the order the document lists the routes, each to the world the previous ones left (what a person
trying them one after another in /docs gets).
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
import websockets
from server_fixtures import make_app

from benchmarks.harness import ServerThread
from server.api.schemas import FeedFrame

REF = "#/components/schemas/"


@pytest.fixture(scope="module")
def srv() -> Iterator[ServerThread]:
    with ServerThread(make_app(), timeout=60) as s:
        yield s


def _request_examples(doc: dict[str, Any]) -> list[tuple[str, str, str, dict[str, Any]]]:
    """(method, path, model, example) of every operation that takes a JSON body."""
    out = []
    for path, operations in doc["paths"].items():
        for method, operation in operations.items():
            body = operation.get("requestBody")
            if body is None:
                continue
            ref = body["content"]["application/json"]["schema"]["$ref"]
            model = ref.removeprefix(REF)
            examples = doc["components"]["schemas"][model].get("examples")
            assert examples, f"{method.upper()} {path}: {model} has no OpenAPI example"
            out += [(method.upper(), path, model, example) for example in examples]
    return out


def test_every_request_models_example_is_answered_with_2xx(srv: ServerThread):
    with httpx.Client(base_url=srv.url, timeout=120) as http:
        doc = http.get("/openapi.json").json()
        cases = _request_examples(doc)
        assert {model for _, _, model, _ in cases} >= {
            "FkRequest",
            "ObstaclesPut",
            "PathRequest",
            "ReconfigureRequest",
            "PlanRequest",
            "TaskCreate",
            "ReplayRequest",
        }
        answers = {}
        try:
            for method, path, model, example in cases:
                r = http.request(method, path, json=example)
                assert 200 <= r.status_code < 300, (method, path, model, r.status_code, r.text)
                answers[model] = r.json()
        finally:
            for task in http.get("/tasks").json():
                http.delete(f"/tasks/{task['id']}")
            http.delete("/replay")
    assert answers["ReconfigureRequest"]["position_error"] < 1e-3  # OMRM reached the paper's goal
    assert answers["PlanRequest"]["reached_goal"] is True
    assert answers["TaskCreate"]["state"] == "running"
    assert len(answers["PathRequest"]["waypoints"]) >= 2


def test_the_feed_frame_examples_are_acknowledged(srv: ServerThread):
    examples = FeedFrame.model_json_schema()["examples"]
    assert len(examples) >= 2  # a full set and a delta

    async def run() -> list[dict[str, Any]]:
        answers = []
        async with websockets.connect(f"{srv.ws_url}/ws/obstacles", open_timeout=5) as ws:
            for frame in examples:
                await ws.send(json.dumps(frame))
                answers.append(json.loads(await asyncio.wait_for(ws.recv(), 5)))
        return answers

    answers = asyncio.run(run())
    assert all("error" not in a and "version" in a for a in answers), answers
    assert [a["stamp"] for a in answers] == [f["stamp"] for f in examples]
