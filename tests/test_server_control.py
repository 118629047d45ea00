"""server.live.state, server.live.driver and server.live.control: the hooks the task control loop will use."""

from __future__ import annotations

import time

import numpy as np
import pytest
from server_fixtures import HOME_Q

from planner import InvalidInput, make_obstacle, tool_position
from server.live.control import ControlLoop
from server.live.driver import SimulatedArm
from server.live.state import OperatorInputs, RobotState
from server.live.world import World


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_robot_state_tracks_q_path_and_events(ur5e):
    s = RobotState(ur5e)
    snap = s.snapshot()
    np.testing.assert_allclose(snap.tool_position, tool_position(ur5e, HOME_Q)[0])
    assert s.set_q(HOME_Q).seq == snap.seq  # unchanged q: no new state
    q = HOME_Q + 0.1
    assert s.set_q(q).seq == snap.seq + 1
    np.testing.assert_allclose(s.snapshot().tool_position, tool_position(ur5e, q)[0])
    with pytest.raises(InvalidInput):
        s.set_q([0.0] * 5)
    with pytest.raises(ValueError):
        s.snapshot().q[0] = 1.0  # read-only
    s.set_path([[0.3, 0, 0.3], [0.4, 0, 0.3]], start=[0.3, 0, 0.3], goal=[0.4, 0, 0.3])
    path = s.snapshot().path
    assert path is not None and path.shape == (2, 3) and s.snapshot().path_version == 1
    e = s.record_reconfiguration(HOME_Q, q, ("forearm_link",))
    assert s.snapshot().events[-1] == e and e.data is not None and e.data["links"] == ["forearm_link"]
    s.set_timings(astar_ms=1.5)
    s.set_timings(omrm_ms=0.4, clearance_m=0.12)
    snap = s.snapshot()
    assert (snap.astar_ms, snap.omrm_ms, snap.clearance_m) == (1.5, 0.4, 0.12)
    with pytest.raises(InvalidInput, match="idle"):
        s.set_task_state("flying")  # type: ignore[arg-type]


def test_event_ring_keeps_the_newest(ur5e):
    s = RobotState(ur5e, max_events=5)
    for i in range(12):
        s.record("note", f"n{i}")
    assert [e.message for e in s.snapshot().events] == [f"n{i}" for i in range(7, 12)]
    assert [e.id for e in s.snapshot().events] == list(range(8, 13))


def test_operator_inputs_are_checked():
    op = OperatorInputs(0.02)
    op.safety_distance_m = 0.05
    op.goal = [0.4, 0.1, 0.3]
    assert op.safety_distance_m == 0.05 and op.goal is not None and op.goal.tolist() == [0.4, 0.1, 0.3]
    with pytest.raises(InvalidInput):
        op.safety_distance_m = -0.1
    with pytest.raises(InvalidInput):
        op.goal = [np.nan, 0, 0]


def test_simulated_arm_moves_at_its_speed_limit(ur5e):
    clock = Clock()
    arm = SimulatedArm(ur5e, np.zeros(6), speed=1.0, clock=clock)
    arm.command(np.array([0.5, -2.0, 0, 0, 0, 0]))
    clock.t = 1.0
    np.testing.assert_allclose(arm.read(), [0.5, -1.0, 0, 0, 0, 0])
    arm.halt()
    clock.t = 5.0
    np.testing.assert_allclose(arm.read(), [0.5, -1.0, 0, 0, 0, 0])
    with pytest.raises(InvalidInput, match="limits"):
        arm.command(np.full(6, 7.0))


def test_control_loop_mirrors_the_arm_and_halts_on_a_stale_feed(ur5e):
    clock = Clock()
    arm = SimulatedArm(ur5e, HOME_Q, speed=1.0, clock=clock)
    state, world = RobotState(ur5e), World()
    targets = []

    class Forward:
        def tick(self, now, q, snap):
            targets.append(now)
            return q + 0.5

    loop = ControlLoop(arm, state, world, rate_hz=50, stale_after_s=0.2, controller=Forward())
    loop.step(now=time.monotonic())
    clock.t = 0.1
    loop.step(now=time.monotonic())
    np.testing.assert_allclose(state.snapshot().q, HOME_Q + 0.1)
    assert len(targets) == 2

    world.replace((make_obstacle("p", "capsule", [0.5, 0, 0.5], radius=0.1, length=0.5),), feed_stamp=1.0)
    loop.step(now=time.monotonic() + 0.5)  # the feed went silent
    assert loop.feed_stale and len(targets) == 2 and state.snapshot().events[-1].kind == "feed_stale"
    q_halted = arm.read()
    clock.t = 1.0
    np.testing.assert_allclose(arm.read(), q_halted)  # halted
    world.replace(world.snapshot().obstacles, feed_stamp=2.0)
    loop.step()
    assert not loop.feed_stale and len(targets) == 3 and state.snapshot().events[-1].kind == "feed_ok"


def test_a_failing_controller_is_dropped_and_the_task_fails(ur5e):
    state = RobotState(ur5e)

    class Broken:
        def tick(self, now, q, snap):
            raise RuntimeError("boom")

    loop = ControlLoop(SimulatedArm(ur5e), state, World(), rate_hz=50, stale_after_s=0.2, controller=Broken())
    loop.step()
    assert loop.controller is None and state.snapshot().task_state == "failed"
    assert "boom" in state.snapshot().events[-1].message


def test_control_thread_runs_at_its_rate_and_stops(ur5e):
    calls = []

    class Count:
        def tick(self, now, q, snap):
            calls.append(now)

    loop = ControlLoop(
        SimulatedArm(ur5e), RobotState(ur5e), World(), rate_hz=100, stale_after_s=0.2, controller=Count()
    )
    loop.start()
    time.sleep(0.5)
    loop.stop()
    n = len(calls)
    assert 25 <= n <= 60
    time.sleep(0.05)
    assert len(calls) == n


def test_a_world_that_raises_halts_the_arm_and_neither_thread_dies(ur5e, monkeypatch):
    """An unexpected exception in the world (here: its snapshot) must not end the loop or the watchdog:
    the arm is halted while it lasts and the loop ticks again once the world answers."""
    calls = []

    class Count:
        def tick(self, now, q, snap):
            calls.append(now)

    arm, world = SimulatedArm(ur5e), World()
    world.replace((make_obstacle("p", "sphere", [-0.8, -0.8, 1.5], radius=0.05),), feed_stamp=1.0)
    loop = ControlLoop(arm, RobotState(ur5e), world, rate_hz=100, stale_after_s=10.0, controller=Count())
    halts = []
    real_halt = arm.halt
    monkeypatch.setattr(arm, "halt", lambda: (halts.append(time.monotonic()), real_halt()))
    loop.start()
    try:
        time.sleep(0.2)
        real_snapshot = world.snapshot

        def broken():
            raise RuntimeError("world broken")

        monkeypatch.setattr(world, "snapshot", broken)
        time.sleep(0.3)
        assert halts, "the watchdog did not halt the arm while the world raised"
        monkeypatch.setattr(world, "snapshot", real_snapshot)
        n = len(calls)
        time.sleep(0.3)
        assert loop._thread is not None and loop._thread.is_alive()
        assert loop._watchdog is not None and loop._watchdog.is_alive()
        assert len(calls) > n + 10  # ticking again
    finally:
        loop.stop()
