"""server.live.world: versioning, all-or-nothing updates, coalescing of feed frames, thread safety."""

from __future__ import annotations

import threading

import pytest
from hypothesis import given
from hypothesis import strategies as st

from planner import InvalidObstacle, make_obstacle
from server.live.world import World, WorldUpdate, build_obstacles


def sphere(i: str, x: float = 0.0):
    return make_obstacle(i, "sphere", [x, 0.0, 0.5], radius=0.1)


def state(world: World) -> dict[str, float]:
    return {o.id: float(o.position[0]) for o in world.snapshot().obstacles}


def test_every_change_bumps_the_version_and_snapshots_are_immutable():
    w = World()
    s0 = w.snapshot()
    assert (s0.version, s0.obstacles, s0.stamp, s0.feed_age()) == (0, (), None, None)
    w.replace((sphere("a"), sphere("b")))
    w.upsert((sphere("a", 1.0),))
    w.remove("b")
    w.clear()
    assert w.version == 4 and s0.version == 0 and s0.obstacles == ()
    with pytest.raises(AttributeError):
        w.snapshot().version = 9  # type: ignore[misc]


def test_feed_updates_refresh_the_stamp_and_rest_updates_do_not():
    w = World()
    w.replace((sphere("a"),))
    assert w.snapshot().stamp is None
    snap = w.replace((sphere("a"),), feed_stamp=12.5)
    age = snap.feed_age()
    assert snap.feed_stamp == 12.5 and age is not None and age < 1.0
    again = w.upsert((sphere("b"),))
    assert (again.stamp, again.feed_stamp) == (snap.stamp, 12.5)


def test_invalid_updates_change_nothing():
    w = World(max_obstacles=3)
    w.replace((sphere("a"), sphere("b")))
    before = w.snapshot()
    with pytest.raises(InvalidObstacle, match="at most 3"):
        w.upsert((sphere("c"), sphere("d")))
    with pytest.raises(InvalidObstacle, match="unique"):
        w.replace((sphere("x"), sphere("x")))
    with pytest.raises(LookupError, match="known ids: a, b"):
        w.remove("zz")
    with pytest.raises(InvalidObstacle, match="radius"):
        build_obstacles(
            [
                {"id": "ok", "kind": "sphere", "position": [0, 0, 0], "radius": 0.1},
                {"id": "bad", "kind": "sphere", "position": [0, 0, 0], "radius": -1},
            ]
        )
    assert w.snapshot() is before


updates = st.one_of(
    st.builds(
        lambda ids, x: WorldUpdate(full=tuple(sphere(i, x) for i in sorted(ids))),
        st.sets(st.sampled_from("abcde"), max_size=4),
        st.floats(-1, 1),
    ),
    st.builds(
        lambda up, rm, x: WorldUpdate(
            upsert=tuple(sphere(i, x) for i in sorted(up)), remove=frozenset(rm - up)
        ),
        st.sets(st.sampled_from("abcde"), max_size=3),
        st.sets(st.sampled_from("abcde"), max_size=3),
        st.floats(-1, 1),
    ),
)


@given(st.lists(updates, min_size=1, max_size=6), st.sets(st.sampled_from("abcde")))
def test_applying_frames_together_has_the_effect_of_applying_them_in_order(seq, initial):
    one_by_one, together = World(), World()
    start = tuple(sphere(i, 0.5) for i in sorted(initial))
    one_by_one.replace(start)
    together.replace(start)
    for u in seq:
        one_by_one.apply(u)
    snap, errors = together.apply_each(seq)
    assert errors == (None,) * len(seq) and snap is not None
    assert state(together) == state(one_by_one)
    assert together.version == 2  # one bump for the whole batch


def test_concurrent_writers_never_lose_a_version():
    w = World()

    def writer(k: int) -> None:
        for n in range(200):
            w.upsert((sphere(f"w{k}", n / 200),))

    threads = [threading.Thread(target=writer, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert w.version == 800 and len(w.snapshot().obstacles) == 4
