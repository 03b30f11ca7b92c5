"""The central allocation policies, beyond the paper (agents/allocation.py): the intercept time by hand and
against a brute-force simulation of the motion it models, greedy and optimal matchings on
hand-made cost matrices and against brute force, and hand-placed scenes in which each policy must
choose a known robot-item pairing."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from agents.allocation import NEVER, assignment_pairs, choose, greedy_pairs, intercept_time
from agents.state import TRANSITIONS, State
from model.fleet import FleetModel
from model.invariants import InvariantChecker

V_C, V_B, G = 0.1, 0.05, 0.1  # the defaults: v_max, belt_speed, grasp_radius (L, s)


# -- the intercept time ------------------------------------------------------------------------------
def test_an_item_above_the_robot_is_never_intercepted():
    assert intercept_time(0.0, 0.0, V_C, V_B, G) == NEVER
    assert intercept_time(0.0, -0.05, V_C, V_B, G) == NEVER  # (even inside the grasping area)


def test_an_item_already_in_the_grasping_area_costs_nothing():
    assert intercept_time(0.06, 0.08, V_C, V_B, G) == 0.0  # 0.1 away: on the rim


def test_a_robot_in_the_items_lane_waits_for_it():
    # 0.5 below, caught 0.1 below: 0.4 L at 0.05 L/s = 8 s
    assert intercept_time(0.0, 0.5, V_C, V_B, G) == pytest.approx(8.0, abs=1e-12)


def test_a_robot_that_must_wait_in_the_lane_after_crossing():
    # 0.4 across (4 s at 0.1 L/s), 0.45 below: the item is 0.1 below after 7 s > 4 s
    assert intercept_time(0.4, 0.45, V_C, V_B, G) == pytest.approx(7.0, abs=1e-12)
    # 0.4 across, 0.25 below: the rim is reached while still crossing, before 4 s:
    # (0.4 - 0.1 t)^2 + (0.25 - 0.05 t)^2 = 0.01: 0.0125 t^2 - 0.105 t + 0.2125 = 0, t = 3.4
    assert intercept_time(0.4, 0.25, V_C, V_B, G) == pytest.approx(3.4, abs=1e-12)


def test_a_robot_meets_the_item_while_still_crossing():
    # (0.3 - 0.1 t)^2 + (0.1 - 0.05 t)^2 = 0.01: 0.0125 t^2 - 0.07 t + 0.09 = 0, t = 2 (or 3.6)
    assert intercept_time(0.3, 0.1, V_C, V_B, G) == pytest.approx(2.0, abs=1e-12)


def test_an_item_that_passes_before_the_robot_reaches_its_lane_is_never_intercepted():
    # 0.5 across takes 5 s; the item 0.05 below is 0.1 above the robot after 3 s
    assert intercept_time(0.5, 0.05, V_C, V_B, G) == NEVER


def first_contact(dx, gap, v_c, v_b, grasp, h=2e-4):
    """Brute force: the first t on a grid of step h at which the robot (crossing at v_c, then in
    the lane) has the item (coming up at v_b) within ``grasp``, before it is above the robot."""
    if gap <= 0:
        return NEVER
    t = np.arange(0.0, (gap + grasp) / v_b + 2 * h, h)
    e = np.maximum(dx - v_c * t, 0.0)
    rise = gap - v_b * t
    hit = np.flatnonzero(e * e + rise * rise <= grasp * grasp)
    return float(t[hit[0]]) if hit.size else NEVER


@given(dx=st.floats(0.0, 1.0), gap=st.floats(-0.2, 1.0), v_c=st.floats(0.03, 0.3),
       v_b=st.floats(0.02, 0.2), grasp=st.floats(0.03, 0.2))
def test_the_intercept_time_is_the_first_contact_of_the_motion_it_models(dx, gap, v_c, v_b, grasp):
    h = 2e-4
    t = intercept_time(dx, gap, v_c, v_b, grasp)
    assume(gap <= 0 or (gap + grasp) / v_b < 60)  # (a grid the brute force can walk)
    wider = first_contact(dx, gap, v_c, v_b, grasp * (1 + 1e-3), h)
    narrower = first_contact(dx, gap, v_c, v_b, grasp * (1 - 1e-3), h)
    if t == NEVER:
        assert narrower == NEVER
    else:
        assert wider <= t + h
        assert narrower == NEVER or narrower >= t - h


# -- greedy and optimal matchings ---------------------------------------------------------------------
def greedy(cost):
    item_of = np.empty(cost.shape[0], dtype=np.int64)
    greedy_pairs(np.asarray(cost, dtype=float), np.empty(cost.shape[1], dtype=np.int64), item_of)
    return item_of.tolist()


def test_greedy_takes_the_earliest_pair_first_and_may_leave_a_robot_out():
    cost = np.array([[1.0, 2.0], [3.0, NEVER]])
    assert greedy(cost) == [0, -1]  # robot 0 takes item 0 (1 s); robot 1 cannot catch item 1
    assert assignment_pairs(cost).tolist() == [1, 0]  # both served: 2 s + 3 s


def test_greedy_and_assignment_differ_where_the_earliest_pair_is_not_the_best_total():
    cost = np.array([[1.0, 2.0], [3.0, 100.0]])
    assert greedy(cost) == [0, 1]  # 1 + 100
    assert assignment_pairs(cost).tolist() == [1, 0]  # 2 + 3


def test_ties_go_to_the_first_pair_in_row_major_order():
    assert greedy(np.ones((2, 2))) == [0, 1]
    assert greedy(np.array([[5.0, 5.0], [5.0, 1.0]])) == [0, 1]


def test_more_robots_than_items_and_nothing_feasible():
    cost = np.array([[4.0], [2.0], [NEVER]])
    assert greedy(cost) == [-1, 0, -1]
    assert assignment_pairs(cost).tolist() == [-1, 0, -1]
    never = np.full((2, 3), NEVER)
    assert greedy(never) == [-1, -1] and assignment_pairs(never).tolist() == [-1, -1]
    assert choose("greedy", np.zeros((0, 2))).tolist() == []


def test_choose_refuses_the_local_rule():
    with pytest.raises(ValueError, match="paper"):
        choose("paper", np.zeros((1, 1)))


costs = st.integers(1, 4).flatmap(lambda r: st.integers(1, 4).flatmap(
    lambda c: st.lists(st.one_of(st.just(NEVER), st.integers(0, 20).map(float)),
                       min_size=r * c, max_size=r * c).map(lambda v: np.array(v).reshape(r, c))))


def matchings(cost):
    """Every matching of rows to columns using finite entries only: {row: column}."""
    rows, cols = cost.shape
    out = [{}]
    for k in range(1, min(rows, cols) + 1):
        for rs in itertools.combinations(range(rows), k):
            for cs in itertools.permutations(range(cols), k):
                if all(math.isfinite(cost[r, c]) for r, c in zip(rs, cs)):
                    out.append(dict(zip(rs, cs)))
    return out


@given(cost=costs)
def test_the_assignment_serves_the_most_robots_at_the_least_total_time(cost):
    item_of = assignment_pairs(cost).tolist()
    chosen = {r: c for r, c in enumerate(item_of) if c >= 0}
    assert len(set(chosen.values())) == len(chosen)
    assert all(math.isfinite(cost[r, c]) for r, c in chosen.items())
    best = max(matchings(cost), key=lambda m: (len(m), -sum(cost[r, c] for r, c in m.items())))
    assert len(chosen) == len(best)
    assert sum(cost[r, c] for r, c in chosen.items()) == sum(cost[r, c] for r, c in best.items())


@given(cost=costs)
def test_each_greedy_pair_is_the_earliest_among_the_robots_and_items_left(cost):
    item_of = greedy(cost)
    pairs = sorted(((cost[r, c], r, c) for r, c in enumerate(item_of) if c >= 0))
    free_rows, free_cols = set(range(cost.shape[0])), set(range(cost.shape[1]))
    for t, r, c in pairs:
        rest = [cost[i, j] for i in free_rows for j in free_cols]
        assert t == min(rest)
        free_rows.discard(r)
        free_cols.discard(c)
    assert all(not math.isfinite(cost[i, j]) for i in free_rows for j in free_cols)


# -- hand-placed scenes (on both paths: the reference path's allocator is Python, the fast path's
# compiled) ------------------------------------------------------------------------------------------
@pytest.fixture(params=["vectorised", "reference"])
def path(request):
    return request.param


def scene(policy, robots, items, perception="vectorised", **params):
    params = {"arrival_mean": 1e6, "arrival_sd": 0.0, "perception": perception, **params}
    m = FleetModel(rng=0, n_robots=len(robots), policy=policy, **params)
    m.place_robots(robots)
    placed = [m.add_item(x, y) for x, y in items]
    m.checker = InvariantChecker()
    return m, placed


# Robot 0 at (0.1, 0.6), robot 1 at (0.5, 0.45); item 0 at (0.5, 0.2), item 1 at (0.95, 0.3).
# Intercept times (the belt moves 0.0025 first): robot 1 - item 0: in its lane, 0.25 below: 3 s;
# robot 0 - item 0: 0.4 across (4 s), 0.4 below: waits to 6 s; robot 0 - item 1: 0.85 across
# takes 8.5 s, the item passes 0.1 above it after 8 s: never; robot 1 - item 1: 3.54 s.
ROBOTS = [(0.1, 0.6), (0.5, 0.45)]
ITEMS = [(0.5, 0.2), (0.95, 0.3)]


def test_the_hand_scene_costs_are_what_the_comment_says():
    assert intercept_time(0.0, 0.25, V_C, V_B, G) == pytest.approx(3.0)
    assert intercept_time(0.4, 0.4, V_C, V_B, G) == pytest.approx(6.0)
    assert intercept_time(0.85, 0.3, V_C, V_B, G) == NEVER
    assert 3.0 < intercept_time(0.45, 0.15, V_C, V_B, G) < 6.0


def engaged(m):
    return [r.item for r in m.fleet]


def test_greedy_gives_the_earliest_pair_first_and_leaves_robot_0_free(path):
    m, (i0, i1) = scene("greedy", ROBOTS, ITEMS, path)
    m.step()
    assert engaged(m) == [None, i0]
    assert m.fleet[0].state is State.COVER and m.fleet[1].state is State.ENGAGE


def test_the_assignment_serves_both_robots(path):
    m, (i0, i1) = scene("assignment", ROBOTS, ITEMS, path)
    m.step()
    assert engaged(m) == [i0, i1]
    assert [r.state for r in m.fleet] == [State.ENGAGE, State.ENGAGE]
    assert i0.n_engaged == 1 and i1.n_engaged == 1


def test_the_papers_rule_engages_only_within_r_ea(path):
    m, (i0, i1) = scene("paper", ROBOTS, ITEMS, path)  # r_ea = 0.3: only robot 1 - item 0 (0.25 away)
    m.step()
    assert engaged(m) == [None, i0]


def test_central_policies_never_give_an_item_above_a_robot_nor_one_on_another_belt(path):
    for policy in ("greedy", "assignment"):
        m, (above,) = scene(policy, [(0.5, 0.5)], [(0.5, 0.7)], path)
        m.step()
        assert engaged(m) == [None] and above.n_engaged == 0
        # two belts: the robot of belt 1 does not take the item of belt 0, though it is free
        m, (item,) = scene(policy, [(0.5, 0.9), (1.5 + 0.5, 0.9)], [(0.5, 0.2)], path, belts=2)
        m.step()
        assert engaged(m) == [item, None]


def test_an_engaged_robot_keeps_its_item_and_a_new_item_goes_to_a_free_robot(path):
    for policy in ("greedy", "assignment"):
        m, (first,) = scene(policy, [(0.5, 0.9), (0.1, 0.9)], [(0.5, 0.1)], path)
        m.step()
        assert engaged(m) == [first, None]
        # a new item right under robot 0, in its grasping area soon: robot 0 keeps its first item
        # (no s2 -> s2 in Fig. 2c); the new one goes to robot 1, the robot still free
        second = m.add_item(0.45, 0.7)
        m.step()
        assert engaged(m) == [first, second]


@pytest.mark.parametrize("policy", ["greedy", "assignment"])
def test_central_policies_run_the_papers_machine(policy):
    m = FleetModel(rng=4, n_robots=16, policy=policy, duration=200, arrival_mean=2.0)
    m.checker = checker = InvariantChecker()
    m.run()
    assert m.items_collected > 30
    seen = set(checker.transitions_seen)
    # the paper's transitions only; all but the release (s2 -> s1), which needs another robot to
    # pick the item (one robot per item here) or the robot to miss it (an allocator gives only
    # items it can catch; only a push of the others makes it miss one), so it is rare
    assert seen <= TRANSITIONS
    assert seen >= TRANSITIONS - {(State.ENGAGE, State.COVER)}
