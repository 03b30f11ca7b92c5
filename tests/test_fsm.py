"""The four-state machine of §2 (Fig. 2c) and the forces of each state, on hand-placed scenes."""

import math

import numpy as np
import pytest
from conftest import HAND_WORLD

from agents.item import ItemStatus
from agents.state import (
    TRANSITIONS,
    Area,
    State,
    makes_transition,
    may_choose,
    may_engage,
    may_grasp,
    must_release,
)
from model.fleet import FleetModel
from model.invariants import InvariantChecker


def scene(robots, items=(), **params):
    """A model with hand-placed robots and items and no random arrivals."""
    params = {"arrival_mean": 1e6, "arrival_sd": 0.0, **HAND_WORLD, **params}
    m = FleetModel(rng=0, n_robots=len(robots), **params)
    m.place_robots(robots)
    placed = [m.add_item(x, y) for x, y in items]
    m.transition_log = []
    m.checker = InvariantChecker()
    return m, placed


def log_of(m, robot):
    return [(old, new) for _, rid, old, new in m.transition_log if rid == robot.unique_id]


# -- s1 -> s2: both conditions of §2.2 --------------------------------------------------------------
def test_engages_an_item_inside_the_engaging_area():
    m, (item,) = scene([(0.5, 1.0)], [(0.6, 0.8)])
    m.step()
    robot = m.fleet[0]
    assert robot.state is State.ENGAGE and robot.item is item and item.n_engaged == 1


def test_does_not_engage_an_item_beyond_r_ea():
    m, _ = scene([(0.5, 1.0)], [(0.5, 0.65)])  # 0.35 - 0.0025 > 0.3 away after the belt moves
    m.step()
    assert m.fleet[0].state is State.COVER


def test_r_ea_is_a_parameter():
    m, _ = scene([(0.5, 1.0)], [(0.5, 0.65)], r_ea=0.4)
    m.step()
    assert m.fleet[0].state is State.ENGAGE


def test_does_not_engage_an_item_already_above_the_robot():
    m, _ = scene([(0.5, 1.0)], [(0.55, 1.05)])
    m.step()
    assert m.fleet[0].state is State.COVER


def test_an_item_level_with_the_robot_is_not_below_it():
    """Only an item strictly below the robot may be engaged (``may_engage``, our reading of
    §2.2): one level with it (y_i = y_m) may not."""
    assert may_engage(0.1, 0.999, 1.0, 0.3) and not may_engage(0.1, 1.0, 1.0, 0.3)


def test_engages_the_nearest_eligible_item():
    m, (far, near) = scene([(0.5, 1.0)], [(0.5, 0.75), (0.6, 0.9)])
    m.step()
    assert m.fleet[0].item is near


@pytest.mark.parametrize("n_eng_max", [1, 2])
def test_no_more_than_n_eng_max_robots_engage_one_item(n_eng_max):
    m, (item,) = scene([(0.3, 1.0), (0.5, 1.05), (0.7, 1.0)], [(0.5, 0.85)], n_eng_max=n_eng_max)
    m.step()
    engaged = [r for r in m.fleet if r.state is State.ENGAGE]
    assert len(engaged) == n_eng_max == item.n_engaged
    assert all(r.item is item for r in engaged)


def test_a_robot_blocked_by_n_eng_max_takes_the_next_item():
    m, (a, b) = scene([(0.45, 1.0), (0.55, 1.0)], [(0.5, 0.85), (0.5, 0.75)])
    m.step()
    assert {r.item for r in m.fleet} == {a, b}


# -- s2 -> s3 and the two ways back to s1 ------------------------------------------------------------
def test_grasps_inside_the_grasping_area_and_carries_the_item():
    m, (item,) = scene([(0.5, 1.0)], [(0.5, 0.95)])
    m.step()  # engage
    m.step()  # grasp: the item is 0.045 away, inside grasp_radius 0.1
    robot = m.fleet[0]
    assert robot.state is State.UNLOAD and item.status is ItemStatus.CARRIED
    assert item.carrier is robot and robot.item is item
    np.testing.assert_array_equal(item.position, robot.position)
    assert m.items_in_flight == 1 and m.items_carried == 1 and m.items_on_belt == 0


def test_grasp_radius_is_a_parameter():
    m, _ = scene([(0.5, 1.0)], [(0.5, 0.95)], grasp_radius=0.02)
    m.step()
    m.step()
    assert m.fleet[0].state is State.ENGAGE


def test_releases_when_another_robot_picks_the_item():
    m, (item,) = scene([(0.5, 1.0), (0.7, 1.1)], [(0.5, 0.95)], n_eng_max=2)
    m.step()
    a, b = m.fleet
    assert a.state is b.state is State.ENGAGE
    for _ in range(2):
        m.step()
    assert a.state is State.UNLOAD and item.carrier is a
    assert b.state is State.COVER and b.item is None
    assert log_of(m, b) == [(State.COVER, State.ENGAGE), (State.ENGAGE, State.COVER)]


def test_releases_when_the_item_passes_above_the_robot():
    m, (item,) = scene([(0.1, 0.5)], [(0.35, 0.45)], grasp_radius=0.05)
    robot = m.fleet[0]
    for _ in range(30):
        m.step()
    assert log_of(m, robot) == [(State.COVER, State.ENGAGE), (State.ENGAGE, State.COVER)]
    released = [s for s, rid, old, new in m.transition_log if new is State.COVER][0]
    # the item passes y = 0.5 after 0.05 / (0.05 L/s) = 1 s = 20 steps: released in step 21
    assert released == 21
    assert item.status is ItemStatus.ON_BELT and item.n_engaged == 0


# -- s3 -> s4 -> s1 ----------------------------------------------------------------------------------
def test_full_cycle_unloads_in_the_unload_area_and_returns_through_the_corridor():
    m, (item,) = scene([(0.95, 2.2)], [(0.95, 2.15)])
    robot = m.fleet[0]
    areas = []
    for _ in range(800):
        m.step()
        areas.append((robot.state, robot.area))
        if robot.state is State.COVER and log_of(m, robot)[-1][1] is State.COVER:
            break
    assert log_of(m, robot) == [(State.COVER, State.ENGAGE), (State.ENGAGE, State.UNLOAD),
                                (State.UNLOAD, State.RETURN), (State.RETURN, State.COVER)]
    assert m.items_collected == 1 and item.status is ItemStatus.COLLECTED
    # it unloaded in the unload area and came back through the corridor
    assert (State.UNLOAD, Area.UA) in areas and (State.RETURN, Area.IC) in areas
    assert robot.area is Area.WA


def test_with_the_rule_an_s3_robot_never_enters_the_corridor_and_without_it_may():
    # picked low in the working area, U lies beyond the corridor opening (the case of §4)
    seen = {}
    for rule in (True, False):
        m, _ = scene([(0.8, 1.0)], [(0.8, 0.95)], corridor_rule=rule)
        robot = m.fleet[0]
        path = []
        for _ in range(600):
            m.step()
            path.append((robot.state, robot.area))
        seen[rule] = path
    assert (State.UNLOAD, Area.IC) not in seen[True]
    assert (State.UNLOAD, Area.UA) in seen[True]
    assert (State.UNLOAD, Area.IC) in seen[False]


# -- the forces of each state, one step on hand-placed robots ----------------------------------------
def test_eq3_one_step_of_two_robots_in_s1():
    m, _ = scene([(0.5, 1.0), (0.56, 1.08)])
    r = m.r_perc  # Eq. 10 with 2 robots: sqrt(2.5 / 2 / pi) = 0.63
    assert r == pytest.approx(math.sqrt(2.5 / 2 / math.pi))
    m.step()
    # robot 0: repulsion (-0.06, -0.08) / 0.1 * (1 / 0.1) = (-6, -8); left and right walls cancel
    # (both 0.5 away); floor (1.0) and top (1.5) are beyond r
    np.testing.assert_allclose(m.fleet[0].position, [0.5 - 0.003, 1.0 - 0.004], atol=1e-12)
    # robot 1: (6, 8) + left wall (1/0.56, 0) + right wall (-1/0.44, 0)
    R = np.array([6 + 1 / 0.56 - 1 / 0.44, 8.0])
    np.testing.assert_allclose(m.fleet[1].position, np.array([0.56, 1.08]) + R / np.hypot(*R)
                               * 0.1 / 20, atol=1e-12)


def test_eq6_an_engaged_robot_follows_the_spring():
    m, _ = scene([(0.5, 1.0)], [(0.7, 0.8)])
    m.step()  # engages, then moves under Eq. 6: spring (100 * 0.2, 0), no wall within r_perc_ea
    np.testing.assert_allclose(m.fleet[0].position, [0.505, 1.0], atol=1e-12)


def test_eq7_a_loaded_robot_heads_for_the_unload_barycentre():
    m, (item,) = scene([(0.5, 1.0)], [(0.5, 0.95)])
    m.step()
    np.testing.assert_allclose(m.fleet[0].position, [0.5, 1.0], atol=1e-12)  # spring is 0
    m.step()  # grasps, then moves towards U = (1.25, 2.25)
    d = np.array([0.75, 1.25])
    expected = np.array([0.5, 1.0]) + d / np.hypot(*d) * 0.005
    np.testing.assert_allclose(m.fleet[0].position, expected, atol=1e-12)
    np.testing.assert_allclose(item.position, expected, atol=1e-12)


# -- no other transition, on random runs -------------------------------------------------------------
@pytest.mark.parametrize("rule", [True, False])
def test_random_runs_make_only_the_papers_transitions(rule):
    m = FleetModel(rng=5, n_robots=20, corridor_rule=rule, duration=300, **HAND_WORLD)
    m.transition_log = []
    m.run()
    kinds = {(old, new) for _, _, old, new in m.transition_log}
    assert kinds <= TRANSITIONS
    assert kinds == TRANSITIONS  # in 5 minutes every transition happens at least once


def test_s1_robots_give_way_to_an_engaged_robot_but_not_the_reverse():
    """§2.2: r_perc_ea < r_perc, so an s1 robot feels an s2 robot that does not feel it."""
    m, _ = scene([(0.5, 1.0), (0.5, 1.2)], [(0.7, 0.8)], r_ea=0.3)
    assert m.r_perc_ea < 0.2 < m.r_perc
    m.step()
    a, b = m.fleet
    assert a.state is State.ENGAGE and b.state is State.COVER
    # a: only the spring (100 * 0.2, 0) -> straight right; b: pushed straight up, away from a
    np.testing.assert_allclose(a.position, [0.505, 1.0], atol=1e-12)
    np.testing.assert_allclose(b.position, [0.5, 1.205], atol=1e-12)


def test_corridor_incursions_are_counted_only_without_the_rule():
    counts = {}
    for rule in (True, False):
        m, _ = scene([(0.8, 1.0)], [(0.8, 0.95)], corridor_rule=rule)
        for _ in range(600):
            m.step()
        counts[rule] = m.corridor_incursions
    assert counts == {True: 0, False: 1}


def test_the_guards_of_a_transition_by_hand():
    """Condition 2 of §2.2 and the grasp and release guards at their edges, and which of them
    decides each state's transition (``makes_transition``, what the compiled quiet step asks)."""
    assert may_choose(1, 2) and not may_choose(2, 2)
    assert may_grasp(0.05, 0.05) and not may_grasp(0.0500001, 0.05)
    assert must_release(1.2, 1.1) and not must_release(1.1, 1.1)
    assert makes_transition(State.COVER, True, False, False)
    assert not makes_transition(State.COVER, False, True, True)
    assert makes_transition(State.ENGAGE, False, True, False)
    assert makes_transition(State.ENGAGE, False, False, True)
    assert not makes_transition(State.ENGAGE, True, False, False)
    assert makes_transition(State.UNLOAD, False, False, False)
    assert makes_transition(State.RETURN, False, False, False)
    assert not makes_transition(State.FAILED, True, True, True)


def test_a_robot_whose_items_are_all_engaged_enough_does_not_engage():
    """An s1 robot sees an item that n_eng_max robots engage already: its step does nothing, on
    a quiet step as on a step of Python's."""
    for quiet in (True, False):
        m = FleetModel(rng=1, n_robots=3, n_eng_max=1, duration=10, **HAND_WORLD)
        m.quiet_steps = quiet
        m.place_robots([(0.3, 1.0), (0.32, 1.3), (0.8, 2.3)])
        m.add_item(0.31, 0.8)
        m.step()  # both robots above it may engage it; the first in Mesa's order does
        assert sorted(r.state for r in m.fleet[:2]) == [State.COVER, State.ENGAGE]
        for _ in range(5):
            m.step()
            assert sorted(r.state for r in m.fleet[:2]) == [State.COVER, State.ENGAGE]
