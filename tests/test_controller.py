"""The controller of a real fleet (control/controller.py, docs/controller.md).

* The closed loop with an ideal camera is ``fleet run`` bit for bit: the simulation's robots and
  the controller's take their decisions and velocities from the same code.
* The controller on hand-made frames: what it answers (hand-computed), robots and items that
  appear and vanish, frames it cannot use.
* The closed loop's invariants hold with noise, latency, drops and a slow camera (hypothesis).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import HAND_WORLD
from hypothesis import given
from hypothesis import strategies as st

from agents.item import ItemStatus
from agents.state import State
from control.controller import FleetController, Frame, FrameError
from control.loop import ClosedLoopModel
from model.fleet import FleetModel
from model.invariants import InvariantChecker
from model.parameters import ParameterError


# -- one code path -------------------------------------------------------------------------------
def _run(closed_loop: bool, **kw):
    m = (ClosedLoopModel if closed_loop else FleetModel)(rng=11, **kw)
    m.transition_log = []
    summary = m.run()
    return m, summary


IDENTITY = [(n, rule, contact) for n in (4, 16, 34) for rule in (True, False)
            for contact in ("none", "rigid")]


@pytest.mark.parametrize("n, rule, contact", IDENTITY)
def test_closed_loop_with_an_ideal_camera_is_fleet_run_bit_for_bit(n, rule, contact):
    # (robots that drive exactly what they are commanded: with actuation noise under rigid
    # contact the two part, as control/loop.py says; the test below has noise without contact)
    kw = dict(n_robots=n, corridor_rule=rule, contact=contact, duration=90, motion_noise=0.0)
    sim, s_sim = _run(False, **kw)
    loop, s_loop = _run(True, **kw)
    assert s_sim["items_collected"] > 0 and len(sim.transition_log) > 10  # a run with events
    s_loop.pop("closed_loop"), s_sim.pop("closed_loop")
    assert s_loop == s_sim
    assert loop.transition_log == sim.transition_log
    assert np.array_equal(loop.space.agent_positions, sim.space.agent_positions)
    assert loop.controller.frames == loop.steps  # it answered every step


@pytest.mark.parametrize("policy", ["greedy", "assignment"])
def test_closed_loop_is_fleet_run_under_a_central_policy(policy):
    kw = dict(n_robots=16, policy=policy, duration=60, motion_noise=0.0)
    sim, s_sim = _run(False, **kw)
    loop, s_loop = _run(True, **kw)
    assert sim.transition_log == loop.transition_log and s_sim["items_collected"] > 0
    assert np.array_equal(loop.space.agent_positions, sim.space.agent_positions)


@pytest.mark.parametrize("n", [16, 34])
def test_with_actuation_noise_and_soft_footprints_the_closed_loop_is_still_fleet_run(n):
    """The noise turns a robot's command alike in both; what parts them under rigid contact is
    the loop's contact step on a command the controller already kept clear (control/loop.py),
    and soft footprints have none."""
    kw = dict(n_robots=n, contact="none", motion_noise=0.4, motion_noise_time=1.0, duration=60)
    sim, s_sim = _run(False, **kw)
    loop, s_loop = _run(True, **kw)
    assert s_sim["items_collected"] > 0 and len(sim.transition_log) > 10
    assert loop.transition_log == sim.transition_log
    assert np.array_equal(loop.space.agent_positions, sim.space.agent_positions)


def test_a_controller_apart_from_the_model_answers_the_model_s_frames_the_same():
    """A second controller, fed the frames the closed loop's controller got, gives the same
    commands: the controller holds nothing of the simulator."""
    loop = ClosedLoopModel(rng=4, n_robots=8, duration=40)
    loop.frame_log = []
    answers = []
    while loop.running:
        loop.step()
        answers.append(loop.commands)
    other = FleetController(loop.p, seed=loop.seed)
    for frame, theirs in zip(loop.frame_log, answers, strict=True):
        mine = other.tick(frame)
        assert mine.ids == theirs.ids and mine.states == theirs.states
        assert np.array_equal(mine.velocity, theirs.velocity)
        assert mine.events == theirs.events


# -- the controller on hand-made frames ------------------------------------------------------------
def controller(**kw):
    return FleetController(seed=1, n_robots=1, **{**HAND_WORLD, **kw})


def test_a_robot_engages_the_item_below_it_and_its_spring_pulls_it_across():
    """One robot at (0.5, 1.0), an item at (0.6, 0.8): 0.224 L away (within r_ea = 0.3) and
    below it, so it engages (s1 -> s2). In s2 nothing but the spring of Eq. 5 acts (no robot;
    every wall farther than r_perc_ea = 0.18): R = (k_a * 0.1, 0), so v = (v_c, 0)."""
    c = controller()
    out = c.tick(Frame.of(0.05, robots=[(7, 0.5, 1.0)], items=[("a", 0.6, 0.8)]))
    assert out.ids == [7] and out.states == [State.ENGAGE]
    assert [(e.kind, e.robot, e.item) for e in out.events] == [("track", 7, None),
                                                             ("engage", 7, "a")]
    assert out.velocity.tolist() == [[0.1, 0.0]] and out.commanded.tolist() == [0.1]


def test_an_item_out_of_sight_for_a_frame_stays_engaged_and_one_lost_from_view_is_released():
    c = controller(track_timeout=0.5)
    c.tick(Frame.of(0.05, robots=[(7, 0.5, 1.0)], items=[("a", 0.6, 0.8)]))
    out = c.tick(Frame.of(0.10, robots=[(7, 0.505, 1.0)]))  # the item is missing: predicted
    assert out.states == [State.ENGAGE] and not out.events
    item = c.items["a"]
    assert item.y == pytest.approx(0.8 + c.belt_speed * 0.05)  # moved up at belt speed
    out = c.tick(Frame.of(0.70, robots=[(7, 0.51, 1.0)]))  # unseen for 0.65 s > 0.5 s
    assert out.states == [State.COVER]
    assert [(e.kind, e.item) for e in out.events] == [("release", "a")]
    assert "a" not in c.items


def test_a_robot_lost_from_view_frees_its_item_and_starts_again_when_seen_again():
    c = FleetController(seed=1, n_robots=2, track_timeout=0.5, **HAND_WORLD)
    c.tick(Frame.of(0.05, robots=[(1, 0.5, 1.0), (2, 0.2, 2.0)], items=[("a", 0.6, 0.8)]))
    assert c.robots[1].state is State.ENGAGE and c.items["a"].n_engaged == 1
    out = c.tick(Frame.of(0.2, robots=[(2, 0.2, 2.0)], items=[("a", 0.6, 0.9)]))
    assert out.ids == [1, 2]  # robot 1 is predicted (it keeps its command)
    assert c.robots[1].x == pytest.approx(0.5 + 0.1 * 0.15)
    out = c.tick(Frame.of(0.8, robots=[(2, 0.2, 2.0)], items=[("a", 0.6, 1.0)]))
    assert out.ids == [2] and ("lost", 1) in [(e.kind, e.robot) for e in out.events]
    assert c.items["a"].n_engaged == 0  # free again
    # back in view, in the unload area: a new track in s4 (it goes back through the corridor)
    ua_x, ua_y = c.world.rects[c.world.area_of(*c.world.U)].centre
    out = c.tick(Frame.of(0.85, robots=[(2, 0.2, 2.0), (1, ua_x, ua_y)]))
    assert out.ids == [2, 1] and out.states[1] is State.RETURN
    assert ("track", 1) in [(e.kind, e.robot) for e in out.events]


def test_grip_unload_and_rejoin_on_hand_made_frames():
    """The whole cycle from frames alone: the item comes within the grasping area (0.1 L) ->
    grip; the robot seen in the unload area -> unload; seen back in the working area -> s1."""
    c = controller()
    c.tick(Frame.of(0.05, robots=[(7, 0.5, 1.0)], items=[("a", 0.6, 0.8)]))
    out = c.tick(Frame.of(0.10, robots=[(7, 0.55, 1.0)], items=[("a", 0.6, 0.95)]))
    assert out.states == [State.UNLOAD] and [e.kind for e in out.events] == ["grip"]
    assert c.items["a"].carrier is c.robots[7]
    # the camera still sees the carried item on the robot: it stays carried
    out = c.tick(Frame.of(0.15, robots=[(7, 0.56, 1.0)], items=[("a", 0.56, 1.0)]))
    assert out.states == [State.UNLOAD] and c.items["a"].carrier is c.robots[7]
    ux, uy = c.world.U
    item = c.items["a"]
    out = c.tick(Frame.of(0.20, robots=[(7, ux, uy)]))
    assert out.states == [State.RETURN]
    assert [(e.kind, e.item) for e in out.events] == [("unload", "a")]
    assert item.status is ItemStatus.COLLECTED and "a" not in c.items
    ix, iy = c.world.I
    out = c.tick(Frame.of(0.25, robots=[(7, ix - 0.1, iy)]))
    assert out.states == [State.COVER] and [e.kind for e in out.events] == ["rejoin"]


def test_a_robot_lost_from_view_while_carrying_gives_its_item_up():
    """An s3 robot unseen for longer than ``track_timeout``: its carried item is lost (out of
    sight, nobody can deliver it) and the controller holds it no longer."""
    c = FleetController(seed=1, n_robots=2, track_timeout=0.5, **HAND_WORLD)
    c.tick(Frame.of(0.05, robots=[(7, 0.5, 1.0), (8, 0.2, 2.0)], items=[("a", 0.6, 0.8)]))
    out = c.tick(Frame.of(0.10, robots=[(7, 0.55, 1.0), (8, 0.2, 2.0)], items=[("a", 0.6, 0.95)]))
    assert out.states[0] is State.UNLOAD
    item = c.items["a"]
    out = c.tick(Frame.of(0.80, robots=[(8, 0.2, 2.0)]))
    assert out.ids == [8] and [(e.kind, e.robot) for e in out.events] == [("lost", 7)]
    assert item.status is ItemStatus.LOST and c.items == {}


def test_the_grip_margin_holds_the_grip_until_the_item_is_well_inside():
    c = controller(grip_margin=0.03)  # grips within 0.1 - 0.03 = 0.07 L
    c.tick(Frame.of(0.05, robots=[(7, 0.5, 1.0)], items=[("a", 0.6, 0.8)]))
    out = c.tick(Frame.of(0.10, robots=[(7, 0.55, 1.0)], items=[("a", 0.6, 0.92)]))  # 0.094
    assert out.states == [State.ENGAGE]
    out = c.tick(Frame.of(0.15, robots=[(7, 0.56, 1.0)], items=[("a", 0.6, 0.96)]))  # 0.057
    assert out.states == [State.UNLOAD]


@pytest.mark.parametrize("frame, message", [
    (Frame.of(0.05, robots=[(1, 0.5, 1.0)]), "not after the last frame"),
    (Frame.of(0.01, robots=[(1, 0.5, 1.0)]), "not after the last frame"),
    (Frame.of(0.2, robots=[(1, 0.5, 1.0), (1, 0.6, 1.0)]), "robot id 1 appears twice"),
    (Frame.of(0.2, items=[("a", math.nan, 1.0)]), "item 'a': its position is not a finite"),
    (Frame.of(math.inf), "must be a finite number"),
    (Frame(True), "must be a finite number"),
    (Frame(0.2, [[1]], np.array([[0.5, 1.0]])), "each must be a number or a string"),
    (Frame(0.2, [1], np.array([[0.5, 1.0, 0.0]])), r"shape \(1, 3\): must be \(n, 2\)"),
])
def test_a_frame_it_cannot_use_is_refused_and_changes_nothing(frame, message):
    c = controller()
    first = c.tick(Frame.of(0.05, robots=[(1, 0.5, 1.0)], items=[("a", 0.6, 0.8)]))
    with pytest.raises(FrameError, match=message):
        c.tick(frame)
    # the next good frame is answered as if the bad one had never come
    fresh = controller()
    fresh.tick(Frame.of(0.05, robots=[(1, 0.5, 1.0)], items=[("a", 0.6, 0.8)]))
    good = Frame.of(0.3, robots=[(1, 0.52, 1.0)], items=[("a", 0.6, 0.85)])
    a, b = c.tick(good), fresh.tick(good)
    assert first.states == [State.ENGAGE]
    assert a.states == b.states and np.array_equal(a.velocity, b.velocity) and a.events == b.events


def test_objects_off_the_navigation_area_or_the_belt_are_not_tracked():
    c = controller()
    out = c.tick(Frame.of(0.05, robots=[(1, 5.0, 5.0), (2, 0.5, 1.0)],
                          items=[("off", 1.2, 2.4), ("on", 0.1, 0.1)]))
    assert out.ids == [2] and len(out.warnings) == 1 and "robot 1" in out.warnings[0]
    assert list(c.items) == ["on"]


def test_robots_and_items_come_and_go_at_random_and_the_answers_stay_finite():
    rng = np.random.default_rng(3)
    c = FleetController(seed=2, n_robots=6)
    t = 0.0
    for _ in range(400):
        t += 0.05
        robots = [(i, *rng.uniform([0, 0], [1, 2.5])) for i in range(8) if rng.random() < 0.7]
        items = [(f"i{k}", *rng.uniform([0, -0.3], [1, 2.5])) for k in range(10)
                 if rng.random() < 0.6]
        out = c.tick(Frame.of(t, robots, items))
        assert np.isfinite(out.velocity).all()
        speed = np.hypot(*out.velocity.T) if len(out.ids) else np.zeros(0)
        assert (speed <= c.motion.v_c * (1 + 1e-12)).all()
        assert len(out.ids) == len(set(out.ids)) == len(c.fleet)
        for robot in c.fleet:
            assert robot.state in (State.COVER, State.ENGAGE, State.UNLOAD, State.RETURN)
            if robot.state is State.ENGAGE:
                assert robot.item.on_belt
        for item in c.belt:
            assert item.n_engaged == sum(r.item is item and r.state is State.ENGAGE
                                         for r in c.fleet)


# -- the camera's imperfections -------------------------------------------------------------------
def test_camera_parameters_need_the_closed_loop():
    with pytest.raises(ParameterError, match="camera_noise = 0.01: the camera only exists in the "
                                             "closed loop; set closed_loop = true"):
        FleetModel(rng=1, camera_noise=0.01)
    with pytest.raises(ParameterError, match="failures are not simulated in the closed loop"):
        ClosedLoopModel(rng=1, failure_rate=1.0)


@given(seed=st.integers(0, 10_000), n=st.sampled_from([4, 16, 32]),
       noise=st.sampled_from([0.0, 0.005, 0.02]), latency=st.integers(0, 8),
       drop=st.sampled_from([0.0, 0.2, 0.6]), every=st.integers(1, 8),
       contact=st.sampled_from(["none", "rigid"]), rule=st.booleans())
def test_closed_loop_invariants_hold_with_noise_latency_drops_and_a_slow_camera(
        seed, n, noise, latency, drop, every, contact, rule):
    m = ClosedLoopModel(rng=seed, n_robots=n, camera_noise=noise, camera_latency=latency,
                        camera_drop=drop, camera_every=every, contact=contact,
                        corridor_rule=rule, duration=40, arrival_mean=1.0, arrival_sd=0.5)
    m.checker = InvariantChecker()
    s = m.run()  # the checker raises on the first step that breaks one
    assert s["items_total"] == s["items_collected"] + s["items_lost"] + s["items_in_flight"]
    assert m.untracked == m.state_counts[State.FAILED]


def test_an_ideal_camera_draws_nothing_and_a_noisy_one_changes_the_run():
    ideal = ClosedLoopModel(rng=2, n_robots=8, duration=30)
    ideal.run()
    assert ideal.camera.rng.bit_generator.state == ClosedLoopModel(
        rng=2, n_robots=8).camera.rng.bit_generator.state
    noisy = ClosedLoopModel(rng=2, n_robots=8, duration=30, camera_noise=0.005)
    noisy.run()
    assert not np.array_equal(noisy.space.agent_positions[:8], ideal.space.agent_positions[:8])


def test_the_camera_s_errors_are_independent_normal_errors_of_sigma_on_each_coordinate():
    m = ClosedLoopModel(rng=3, n_robots=16, camera_noise=0.01, arrival_mean=1e6,
                   arrival_sd=0.0)
    for k in range(200):
        m.add_item(0.004 * k, 0.004 * k)
    truth = np.vstack([m.space.agent_positions[:16], [it.position for it in m.belt]])
    frame = m.camera.take(m, 1)
    error = np.vstack([frame.robot_xy, frame.item_xy]) - truth
    assert error.shape == (216, 2)
    assert 0.008 < error.std() < 0.012 and abs(error.mean()) < 0.002
    assert len(np.unique(error)) == error.size  # one draw per coordinate of each object
    assert abs(np.corrcoef(error[:, 0], error[:, 1])[0, 1]) < 0.2


def test_latency_delivers_each_frame_k_steps_late_with_its_own_time():
    m = ClosedLoopModel(rng=1, n_robots=4, duration=2, camera_latency=3)
    m.frame_log = []
    m.run()
    assert [round(f.t / m.dt) for f in m.frame_log] == list(range(1, m.steps - 2))
    m = ClosedLoopModel(rng=1, n_robots=4, duration=2, camera_every=4)
    m.frame_log = []
    m.run()
    seen = [len(f.robot_ids) for f in m.frame_log]
    assert seen == [4 if k % 4 == 0 else 0 for k in range(m.steps)]
