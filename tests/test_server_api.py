"""The HTTP API through TestClient: every endpoint, its errors, the token and the body limit."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from fastapi.testclient import TestClient
from server_fixtures import make_app, make_client, small_database

import planner
from planner import link_frames, tool_transform
from server import deps, errors
from server.main import create_app
from server.settings import Settings

CAPSULE = {"id": "person-1", "kind": "capsule", "position": [0.5, 0.2, 0.6], "radius": 0.15, "length": 0.9}
BOX = {"id": "table", "kind": "box", "position": [0.0, 0.6, 0.2], "size": [0.8, 0.4, 0.05]}
SPHERE = {
    "id": "ball",
    "kind": "sphere",
    "position": [0.3, -0.3, 0.4],
    "radius": 0.05,
    "velocity": [0.1, 0, 0],
}
CYLINDER = {
    "id": "post",
    "kind": "cylinder",
    "position": [-0.4, 0.0, 0.5],
    "orientation": [0.0, 1.0, 0.0, 0.0],
    "radius": 0.05,
    "length": 1.0,
}
TOKEN = "s3cret-token"


@pytest.fixture()
def client():
    with make_client() as c:
        yield c


@pytest.fixture()
def authed():
    with make_client(token=TOKEN) as c:
        yield c


def messages(response) -> str:
    return json.dumps(response.json())


# --- health and robot ----------------------------------------------------------------------


def test_health(client):
    body = client.get("/health").json()
    assert body == {
        "status": "ok",
        "robot": "ur5e",
        "database": {k: v for k, v in small_database().info().items() if k != "path"},
        "world_version": 0,
        "feed_age_s": None,
        "feed_stale": False,
        "viewer_port": None,
        "controller": {
            "mode": "inline",
            "pid": os.getpid(),
            "priority": "the API process's",
            "api_link": None,
        },
    }


def test_health_reports_the_swapped_in_database(client):
    small_db = small_database()
    db = client.get("/health").json()["database"]
    assert db["step_deg"] == small_db.header.step_deg == 8.0
    assert db["configurations"] == small_db.header.configurations > 0


def test_robot_describes_the_model(client, ur5e):
    body = client.get("/robot").json()
    grid = body.pop("grid")  # the planner's A* grid beside the model (test_server_planning checks it)
    assert body == ur5e.describe() and set(grid) == {"lower", "upper", "cell", "shape"}
    assert len(body["joints"]) == 6 and body["tool_offset"] == pytest.approx(0.17)


def test_fk_matches_the_planner(client, ur5e, rng):
    q = rng.uniform(-np.pi, np.pi, 6)
    r = client.post("/fk", json={"q": q.tolist()})
    assert r.status_code == 200, r.text
    body = r.json()
    T = tool_transform(ur5e, q)[0]
    np.testing.assert_allclose(body["tool_position"], T[:3, 3], atol=1e-12)
    assert set(body["frames"]) >= set(ur5e.frame_names)
    F = link_frames(ur5e, q)[0]
    for i, name in enumerate(ur5e.frame_names):
        frame = body["frames"][name]
        np.testing.assert_allclose(frame["position"], F[i, :3, 3], atol=1e-12)
        np.testing.assert_allclose(_matrix(frame["wxyz"]), F[i, :3, :3], atol=1e-9)
    np.testing.assert_allclose(_matrix(body["tool_orientation"]), T[:3, :3], atol=1e-9)
    assert body["tool_orientation"][0] >= 0


def _matrix(wxyz: list[float]) -> np.ndarray:
    w, x, y, z = wxyz
    assert np.isclose(w * w + x * x + y * y + z * z, 1.0)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_fk_nan_is_422_naming_the_field(client):
    r = client.post(
        "/fk", content='{"q": [0, NaN, 0, 0, 0, 0]}', headers={"content-type": "application/json"}
    )
    assert r.status_code == 422
    body = r.json()
    assert body["errors"][0]["loc"] == ["body", "q", 1]
    assert "finite" in body["detail"] and "body.q.1" in body["detail"]
    assert "input" not in body["errors"][0]  # the input is not echoed back


@pytest.mark.parametrize("q", [[0.0] * 5, [0.0] * 7, [], "zeros"])
def test_fk_needs_exactly_six_numbers(client, q):
    r = client.post("/fk", json={"q": q})
    assert r.status_code == 422
    assert r.json()["errors"][0]["loc"][:2] == ["body", "q"]


def test_fk_outside_joint_limits_is_422(client):
    r = client.post("/fk", json={"q": [0, 0, 7.0, 0, 0, 0]})
    assert r.status_code == 422
    assert r.json()["error"] == "InvalidInput" and "q[2]" in r.json()["detail"]


def test_fk_rejects_unknown_fields(client):
    r = client.post("/fk", json={"q": [0.0] * 6, "degrees": True})
    assert r.status_code == 422 and "degrees" in messages(r)


# --- obstacles -----------------------------------------------------------------------------


def test_put_get_delete_obstacles(client):
    assert client.get("/obstacles").json()["version"] == 0
    r = client.put("/obstacles", json={"obstacles": [CAPSULE, BOX, SPHERE, CYLINDER]})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["version"] == 1 and [o["id"] for o in body["obstacles"]] == [
        "person-1",
        "table",
        "ball",
        "post",
    ]
    post = body["obstacles"][3]
    assert post["kind"] == "cylinder" and post["length"] == 1.0 and post["orientation"] == [0, 1, 0, 0]
    assert body["obstacles"][1]["size"] == [0.8, 0.4, 0.05] and body["obstacles"][1]["radius"] is None
    assert client.get("/obstacles").json() == body

    r = client.delete("/obstacles/table")
    assert r.status_code == 200 and r.json()["version"] == 2
    assert [o["id"] for o in r.json()["obstacles"]] == ["person-1", "ball", "post"]
    assert client.put("/obstacles", json={"obstacles": []}).json() == {
        "version": 3,
        "obstacles": [],
        "stamp": None,
        "feed_age_s": None,
    }


def test_delete_unknown_id_is_404_naming_known_ids(client):
    client.put("/obstacles", json={"obstacles": [CAPSULE, BOX]})
    r = client.delete("/obstacles/nobody")
    assert r.status_code == 404
    assert r.json()["error"] == "UnknownObstacle"
    assert (
        "nobody" in r.json()["detail"] and "person-1" in r.json()["detail"] and "table" in r.json()["detail"]
    )
    assert client.get("/obstacles").json()["version"] == 1


def test_unknown_kind_lists_the_allowed_kinds(client):
    r = client.put("/obstacles", json={"obstacles": [{**BOX, "kind": "cone"}]})
    assert r.status_code == 422
    for kind in planner.KINDS:
        assert kind in r.json()["detail"]


@pytest.mark.parametrize(
    ("obstacle", "where", "words"),
    [
        ({**CAPSULE, "radius": -0.1}, "radius", "greater than 0"),
        ({**CAPSULE, "length": 0}, "length", "greater than 0"),
        ({**BOX, "size": [0.1, 0.2]}, "size", "at least 3"),
        ({**BOX, "position": [0, 0, 11]}, "position", "less than or equal to 10"),
        ({**SPHERE, "velocity": [0, 0, 100]}, "velocity", "less than or equal to 20"),
        ({**SPHERE, "id": ""}, "id", "at least 1"),
        ({**SPHERE, "id": "x" * 65}, "id", "at most 64"),
        ({**SPHERE, "id": "a/b"}, "id", "pattern"),
        ({k: v for k, v in CAPSULE.items() if k != "length"}, "length", "Field required"),
        ({**SPHERE, "colour": "red"}, "colour", "Extra inputs"),
    ],
)
def test_bad_obstacle_fields_are_422_naming_the_field(client, obstacle, where, words):
    r = client.put("/obstacles", json={"obstacles": [obstacle]})
    assert r.status_code == 422, r.text
    assert where in r.json()["detail"] and words in r.json()["detail"], r.json()["detail"]


def test_repeated_ids_and_too_many_obstacles_are_422(client):
    r = client.put("/obstacles", json={"obstacles": [SPHERE, SPHERE]})
    assert r.status_code == 422 and "ball" in r.json()["detail"]
    many = [{**SPHERE, "id": f"s{i}"} for i in range(65)]
    r = client.put("/obstacles", json={"obstacles": many})
    assert r.status_code == 422 and "64" in r.json()["detail"]


def test_a_failed_put_leaves_the_world_unchanged(client):
    before = client.put("/obstacles", json={"obstacles": [CAPSULE, BOX]}).json()
    # Passes the schema, but the planner rejects it (a zero quaternion): nothing may change.
    bad = [SPHERE, {**CYLINDER, "orientation": [0, 0, 0, 0]}]
    r = client.put("/obstacles", json={"obstacles": bad})
    assert r.status_code == 422 and r.json()["error"] == "InvalidObstacle"
    assert "post" in r.json()["detail"] and "quaternion" in r.json()["detail"]
    nan = json.dumps({"obstacles": [SPHERE, {**CAPSULE, "radius": float("nan")}]})
    r = client.put("/obstacles", content=nan, headers={"content-type": "application/json"})
    assert r.status_code == 422 and "obstacles.1.capsule.radius" in r.json()["detail"]
    assert client.get("/obstacles").json() == before


# --- error mapping ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("exc", "status"),
    [
        (planner.InvalidInput, 422),
        (planner.InvalidObstacle, 422),
        (planner.OutsideGrid, 422),
        (planner.ScenarioError, 422),
        (planner.UnreachableTarget, 422),
        (planner.NoCollisionFreeCandidate, 409),
        (planner.StartInCollision, 409),
        (planner.NoPath, 409),
        (planner.FallbackFailed, 409),
        (planner.RobotModelError, 404),
        (planner.DatabaseError, 503),
        (planner.DatabaseMismatch, 503),
        (planner.PlannerError, 500),
    ],
)
def test_planner_errors_map_to_statuses(exc, status):
    assert errors.status_for(exc("x")) == status


def test_endpoint_errors_map_to_422_with_where_they_are():
    out = planner.OutsideWorkspace("goal_m", [2.0, 0.0, 0.1], [-1.0, -1.0, 0.0], [1.0, 1.0, 1.0])
    inside = planner.InObstacle("start_m", [0.1, 0.2, 0.3], [5, 6, 7], [5, 6, 9], [0.11, 0.13, 0.19])
    assert errors.status_for(out) == errors.status_for(inside) == 422
    assert errors.error_body(out) == {
        "error": "OutsideWorkspace",
        "detail": str(out),
        "point": [2.0, 0.0, 0.1],
        "workspace": {"lower": [-1.0, -1.0, 0.0], "upper": [1.0, 1.0, 1.0]},
    }
    assert errors.error_body(inside) == {
        "error": "InObstacle",
        "detail": str(inside),
        "point": [0.1, 0.2, 0.3],
        "cell": [5, 6, 7],
        "nearest_free": [0.11, 0.13, 0.19],
    }
    assert "nearest free cell centre: [0.11, 0.13, 0.19] m" in str(inside)


def _failing(exc: Exception):
    def dependency():
        raise exc

    return dependency


def test_planner_error_reaches_the_client_with_its_message():
    app = make_app()
    app.dependency_overrides[deps.get_robot] = _failing(
        planner.NoPath("no free path from (0, 0, 0) to (1, 1, 1)")
    )
    with TestClient(app) as c:
        r = c.get("/robot")
    assert r.status_code == 409
    assert r.json() == {"error": "NoPath", "detail": "no free path from (0, 0, 0) to (1, 1, 1)"}


def test_unexpected_errors_are_500_without_internals():
    app = make_app()
    app.dependency_overrides[deps.get_robot] = _failing(
        RuntimeError("secret at /home/x/planner/kinematics.py")
    )
    with TestClient(app, raise_server_exceptions=False) as c:
        r = c.post("/fk", json={"q": [0.0] * 6})
    assert r.status_code == 500
    assert r.json() == {"error": "InternalError", "detail": "internal server error"}
    assert "secret" not in r.text and "Traceback" not in r.text and ".py" not in r.text


def test_unknown_route_is_404_json(client):
    r = client.get("/nope")
    assert r.status_code == 404 and r.json()["error"] == "Not Found"


# --- token ---------------------------------------------------------------------------------


def test_writes_need_the_token_when_one_is_configured(authed):
    body = {"obstacles": [SPHERE]}
    r = authed.put("/obstacles", json=body)
    assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
    assert authed.put("/obstacles", json=body, headers={"Authorization": "Bearer wrong"}).status_code == 401
    assert authed.put("/obstacles", json=body, headers={"Authorization": f"Basic {TOKEN}"}).status_code == 401
    assert authed.put(f"/obstacles?token={TOKEN}", json=body).status_code == 401  # query only for WebSockets
    assert authed.delete("/obstacles/ball").status_code == 401
    good = {"Authorization": f"Bearer {TOKEN}"}
    assert authed.put("/obstacles", json=body, headers=good).status_code == 200
    assert authed.delete("/obstacles/ball", headers=good).status_code == 200
    # Reads stay open.
    assert authed.get("/obstacles").status_code == 200 and authed.get("/health").status_code == 200
    assert authed.post("/fk", json={"q": [0.0] * 6}).status_code == 200


def test_websockets_need_the_token_when_one_is_configured(authed):
    from starlette.websockets import WebSocketDisconnect

    for path in ("/ws/obstacles", "/ws/state"):
        for suffix, headers in (("", {}), ("?token=wrong", {}), ("", {"Authorization": "Bearer wrong"})):
            with (
                pytest.raises(WebSocketDisconnect) as info,
                authed.websocket_connect(path + suffix, headers=headers),
            ):
                pass
            assert info.value.code == 1008
    with authed.websocket_connect(f"/ws/state?token={TOKEN}") as ws:
        assert "q" in ws.receive_json()
    with authed.websocket_connect("/ws/obstacles", headers={"Authorization": f"Bearer {TOKEN}"}) as ws:
        ws.send_json({"stamp": 1.0, "obstacles": [SPHERE]})
        assert ws.receive_json()["version"] == 1


def test_non_loopback_bind_needs_a_token():
    with pytest.raises(ValueError, match="HYBRID_PLANNER_TOKEN"):
        create_app(Settings(host="0.0.0.0"))
    create_app(Settings(host="0.0.0.0", token=TOKEN))  # type: ignore[arg-type]  # pydantic coerces to SecretStr
    create_app(Settings(host="localhost"))
    assert Settings(host="127.0.0.2").is_loopback and not Settings(host="192.0.2.1").is_loopback


def test_settings_come_from_the_environment(monkeypatch):
    monkeypatch.setenv("HYBRID_PLANNER_PORT", "9001")
    monkeypatch.setenv("HYBRID_PLANNER_TOKEN", TOKEN)
    monkeypatch.setenv("HYBRID_PLANNER_CORS_ORIGINS", '["http://example.org"]')
    s = Settings()
    assert s.port == 9001 and s.token_value == TOKEN and s.allowed_origins() == ["http://example.org"]
    assert TOKEN not in repr(s)
    d = Settings(_env_file=None, port=8000)  # type: ignore[call-arg]  # pydantic-settings init option
    assert d.viewer_port == 8080 and d.control_rate_hz == 50 and d.stale_after_ms == 200
    assert d.max_body_bytes == 1 << 20 and d.ws_max_frame_bytes == 64 << 10 and d.safety_distance_m == 0.02


# --- limits, CORS, static -----------------------------------------------------------------


def test_body_size_limit_is_413():
    with make_client(max_body_bytes=2000) as c:
        big = {"obstacles": [{**SPHERE, "id": f"s{i}"} for i in range(40)]}
        r = c.put("/obstacles", json=big)
        assert r.status_code == 413 and "2000" in r.json()["detail"]

        def chunks():  # no Content-Length: the limit counts streamed bytes
            yield b'{"obstacles": ['
            for i in range(40):
                yield json.dumps({**SPHERE, "id": f"s{i}"}).encode() + b","
            yield b"]}"

        r = c.put("/obstacles", content=chunks(), headers={"content-type": "application/json"})
        assert r.status_code == 413
        assert c.get("/obstacles").json()["version"] == 0
        assert c.put("/obstacles", json={"obstacles": [SPHERE]}).status_code == 200


def test_cors_allows_only_the_services_own_origin(client):
    pre = {"Access-Control-Request-Method": "PUT"}
    own = client.options("/obstacles", headers={"Origin": "http://127.0.0.1:8000", **pre})
    assert own.status_code == 200 and own.headers["access-control-allow-origin"] == "http://127.0.0.1:8000"
    evil = client.options("/obstacles", headers={"Origin": "http://evil.example", **pre})
    assert "access-control-allow-origin" not in evil.headers


def test_landing_page_and_static_files(client):
    r = client.get("/")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert "/static/app.js" in r.text and "/docs" in r.text
    js = client.get("/static/app.js")
    assert js.status_code == 200 and "/ws/state" in js.text and "viewer_port" in js.text
    assert "http" not in client.get("/static/style.css").text  # nothing fetched from elsewhere
    assert client.get("/docs").status_code == 200 and "/obstacles" in client.get("/openapi.json").text


def test_the_service_sets_the_switch_interval_while_it_runs_and_restores_it() -> None:
    """The control loop's thread waits at most gil_switch_interval_s behind a busy thread."""
    import sys

    before = sys.getswitchinterval()
    with make_client(gil_switch_interval_s=0.002) as c:
        assert c.get("/health").status_code == 200
        assert sys.getswitchinterval() == pytest.approx(0.002)
    assert sys.getswitchinterval() == pytest.approx(before)


def test_the_service_freezes_what_start_up_allocated_and_unfreezes_it_on_exit() -> None:
    """A full garbage collection no longer walks the database, planner and kernels while the service runs."""
    import gc

    gc.unfreeze()
    with make_client() as c:
        assert c.get("/health").status_code == 200
        assert gc.get_freeze_count() > 0
    assert gc.get_freeze_count() == 0
