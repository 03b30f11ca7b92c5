"""Rigid contact (``contact = "rigid"``): the limits of ``agents/forces.py`` on hand-computed
cases, and hand-placed scenes in the model: head-on in the corridor, sliding along a wall, an s3
robot through a crowd of s1 robots, the passages between areas."""

import math

import numpy as np
import pytest
from conftest import HAND_WORLD
from hypothesis import given
from hypothesis import strategies as st

from agents import forces
from agents.forces import Motion
from agents.item import ItemStatus
from agents.state import Area, State
from model.coverage import Coverage
from model.fleet import FleetModel
from model.invariants import InvariantChecker

D = 0.1  # footprint diameter
STEP = 0.1 * 0.05  # v_c * dt at the defaults: 0.005 L per step
RIGID = Motion(k_a=100.0, c_ua=10.0, c_ic=10.0, v_c=0.1, dt=0.05, footprint=D)


def feasible(ux, uy, limits, m):
    return forces.closest_feasible(ux, uy, limits, m, forces.CONTACT_SLACK * D)


def limits_of(*rows):
    out = np.empty((len(rows) + 8, 3))
    for q, row in enumerate(rows):
        out[q] = row
    return out, len(rows)


# -- the limits, by hand -------------------------------------------------------------------------
def test_a_robot_may_close_half_the_gap_to_another():
    limits = np.empty((4, 3))
    # a robot 0.11 to the right: gap 0.01, this one may close 0.005 of it (minus the slack)
    m = forces.add_robot_limit(limits, 0, 0.11, 0.0, D, STEP + 1.0)
    assert m == 1
    assert limits[0, :2].tolist() == [1.0, 0.0]
    assert limits[0, 2] == pytest.approx(0.005, abs=2e-12)
    # one farther than a diameter and two steps cannot bind this step: no limit
    assert forces.add_robot_limit(limits, 1, 0.0, D + 2 * STEP, D, STEP) == 1
    # a robot at the same point (or itself) sets none
    assert forces.add_robot_limit(limits, 1, 0.0, 0.0, D, STEP) == 1


def test_a_wall_limits_the_footprint_not_the_centre():
    limits = np.empty((4, 3))
    right = (1.0, 1.0, 0.0, 2.5, -1.0, 0.0, 0.0)  # the working area's right side, normal -x
    m = forces.add_wall_limit(limits, 0, 0.948, 1.0, right, D / 2, STEP)
    assert m == 1 and limits[0, :2].tolist() == [1.0, 0.0]
    assert limits[0, 2] == pytest.approx(0.002, abs=2e-12)  # 1 - 0.948 - 0.05
    # a wall segment's end is a post: a footprint rounds it
    post = (1.0, 1.0, 0.0, 1.3, -1.0, 0.0, 0.0)
    m = forces.add_wall_limit(limits, 0, 1.03, 1.33, post, D / 2, STEP)
    assert m == 1
    assert limits[0, :2] == pytest.approx([-0.7071067811865475, -0.7071067811865475])


def test_free_moves_are_kept_head_on_stops_and_a_slant_slides():
    limits, m = limits_of((1.0, 0.0, 0.0))  # touching an obstacle to the right (n = +x, b = 0)
    assert feasible(0.0, STEP, limits, m) == (0.0, STEP)  # along it: free
    assert feasible(-STEP, 0.0, limits, m) == (-STEP, 0.0)  # away: free
    assert feasible(STEP, 0.0, limits, m) == (0.0, 0.0)  # head-on: stops
    u = STEP / math.sqrt(2)
    assert feasible(u, u, limits, m) == (0.0, u)  # at 45 degrees: slides


def test_a_corner_of_two_limits():
    # touching on the right and above: a move up-right stops; up-left slides left
    limits, m = limits_of((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    assert feasible(STEP, STEP, limits, m) == (0.0, 0.0)
    assert feasible(-STEP, STEP, limits, m) == (-STEP, 0.0)
    # a wedge where sliding along either limit breaks the other: the corner is the nearest point.
    # Along x <= 0.001: (0.001, 0), but 0.6 * 0.001 > 0.0002; along the second:
    # (0.005, 0) - 0.0028 (0.6, -0.8) = (0.00332, 0.00224), but 0.00332 > 0.001. The corner:
    # x = 0.001 and 0.6 x - 0.8 y = 0.0002, so y = 0.0005
    limits, m = limits_of((1.0, 0.0, 0.001), (0.6, -0.8, 0.0002))
    x, y = feasible(STEP, 0.0, limits, m)
    assert x == pytest.approx(0.001, abs=1e-15) and y == pytest.approx(0.0005, abs=1e-15)


def test_motion_under_contact_slides_a_robot_along_a_wall():
    """An s3 robot touching the working area's right side, U up and to the right at 45 degrees,
    no edge force (r_edge tiny): it slides up at v_c / sqrt(2) and commands v_c."""
    right = [[1.0, 1.0, 0.0, 2.5, -1.0, 0.0, 0.0]]  # (model.shapes.WALL_COLUMNS)
    x, y = 0.95, 1.0
    goals = (x + 1.0, y + 1.0, 0.0, 0.0)
    vx, vy, commanded = forces.motion(State.UNLOAD, x, y, 0.0, 0.0, right, 1e-6, 0.0, goals,
                                      RIGID, right, np.empty((4, 3)), 0)
    assert commanded == 0.1
    nx, ny = x + vx * RIGID.dt, y + vy * RIGID.dt
    assert nx == pytest.approx(x, abs=1e-12) and ny == pytest.approx(y + STEP / math.sqrt(2))
    # the same robot with soft footprints goes through the wall's line (confine stops it later)
    soft = RIGID._replace(footprint=0.0)
    vx, _, _ = forces.motion(State.UNLOAD, x, y, 0.0, 0.0, right, 1e-6, 0.0, goals, soft, right,
                             np.empty((4, 3)), 0)
    assert x + vx * soft.dt == pytest.approx(x + STEP / math.sqrt(2))


# -- hand-placed scenes in the model -----------------------------------------------------------------
def scene(positions, rule=True, **params):
    params = {"arrival_mean": 1e6, "arrival_sd": 0.0, **HAND_WORLD, "contact": "rigid", **params}
    m = FleetModel(rng=0, n_robots=len(positions), corridor_rule=rule, **params)
    m.place_robots([(0.5, 0.2 + 0.2 * k) for k in range(len(positions))])
    return m


def put(m, robot, state, area, x, y):
    """Move ``robot`` to (x, y) in ``area`` and ``state`` by hand (an s3 robot gets an item)."""
    m.space.agent_positions[robot.row] = (x, y)
    robot.area = area
    m.area_codes[robot.row] = area
    if state is State.UNLOAD:
        item = m.add_item(0.5, 0.0)
        m.pick(item, robot)
        robot.item = item
    m.on_transition(robot, robot.state, state) if state is not robot.state else None
    robot.state = state
    m.conveyor.carry()
    m.stats.count_pairs(m)
    m.checker = InvariantChecker(m)  # checks every step from here on


def test_two_robots_head_on_in_the_corridor_stall_and_never_overlap():
    m = scene([0, 1], rule=False)
    down, up = m.fleet
    put(m, down, State.RETURN, Area.IC, 1.075, 1.92)  # s4 going down to I
    put(m, up, State.UNLOAD, Area.IC, 1.075, 1.72)  # s3 going up to U against the flow
    for _ in range(400):
        m.step()
    assert down.area is Area.IC and up.area is Area.IC
    assert down.state is State.RETURN and up.state is State.UNLOAD
    gap = math.dist(down.position, up.position) - D
    assert 0.0 <= gap < 1e-3  # touching, not overlapping
    before = m.space.agent_positions[:2].copy()
    for _ in range(100):
        m.step()
    # commanded 0.5 L each in these 5 s: achieved under 1e-3 L (the gap left halves each step)
    assert np.abs(m.space.agent_positions[:2] - before).max() < 1e-3
    # (Eq. 4 may command them nothing at last: with c = 10 the pull to the goal equals Eq. 1's
    # push 1 / d at contact, d = 0.1; either way neither gets past the other)
    assert m.overlap_pairs_max == 0


def test_with_soft_footprints_they_overlap_there_instead():
    m = scene([0, 1], rule=False, contact="none")
    down, up = m.fleet
    put(m, down, State.RETURN, Area.IC, 1.075, 1.92)
    put(m, up, State.UNLOAD, Area.IC, 1.075, 1.72)
    for _ in range(400):
        m.step()
    assert m.overlap_pairs_max == 1


def test_an_s3_robot_passes_a_crowd_of_s1_robots_that_give_way():
    """A row of s1 robots across the working area, 0.12 apart, blocks an s3 robot below it; the
    s1 robots feel it within r_perc and move aside (§2.3); it reaches the unload area and no
    footprints ever overlap (the checker runs every step)."""
    crowd = [(0.06 + 0.12 * k, 1.5) for k in range(8)]
    m = scene(crowd + [0])
    m.place_robots(crowd + [(0.5, 1.2)])
    carrier = m.fleet[-1]
    put(m, carrier, State.UNLOAD, Area.WA, 0.5, 1.2)
    for _ in range(60 * 20):
        m.step()
        if carrier.state is not State.UNLOAD:
            break
    assert carrier.state is State.RETURN and m.items_collected == 1
    assert m.overlap_pairs_max == 0


def test_s3_becomes_s4_only_once_its_whole_footprint_is_in_the_unload_area():
    m = scene([0])
    robot = m.fleet[0]
    m.transition_log = []
    put(m, robot, State.UNLOAD, Area.WA, 0.9, 2.2)
    while robot.state is State.UNLOAD:
        m.step()
        assert m.steps < 400
    ua = m.world.rects[Area.UA]
    x, y = robot.position
    assert x >= ua.x0 + D / 2 and ua.y0 + D / 2 <= y <= ua.y1 - D / 2
    # with soft footprints it turns at the first step its centre is in the area
    soft = scene([0], contact="none")
    put(soft, soft.fleet[0], State.UNLOAD, Area.WA, 0.9, 2.2)
    while soft.fleet[0].state is State.UNLOAD:
        soft.step()
    assert soft.fleet[0].position[0] < ua.x0 + D / 2


def test_s4_becomes_s1_only_once_its_whole_footprint_is_back_in_the_working_area():
    m = scene([0])
    robot = m.fleet[0]
    put(m, robot, State.RETURN, Area.IC, 1.075, 1.5)
    crossed = None
    while robot.state is State.RETURN:
        m.step()
        if robot.area is Area.WA and crossed is None:
            crossed = m.steps
        assert m.steps < 400
    assert crossed is not None and m.steps > crossed  # in the WA a while before it turns s1
    assert robot.position[0] <= 1.0 - D / 2
    assert m.items_collected == 0 and m.fleet[0].item is None


def test_a_robot_that_carries_an_item_keeps_it_through_a_stall():
    m = scene([0, 1], rule=False)
    down, up = m.fleet
    put(m, down, State.RETURN, Area.IC, 1.075, 1.92)
    put(m, up, State.UNLOAD, Area.IC, 1.075, 1.72)
    for _ in range(200):
        m.step()
    assert up.item.status is ItemStatus.CARRIED and np.array_equal(up.item.position, up.position)


# -- the read-outs ---------------------------------------------------------------------------------
def test_crowding_counts_achieved_against_commanded_speed_and_stalls():
    from model import kernels

    P = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])
    new = np.array([[0.005, 0.0], [1.0, 1.0004], [2.0004, 2.0]])
    commanded = np.array([0.1, 0.1, 0.0])  # the third robot was commanded nothing (R = 0)
    run = np.array([0, 4, 7])
    ratio_sum, moving, stalled, longest = kernels.crowding(P, new, commanded, 0.05, run)
    # robot 0 achieved its whole step (ratio 1), robot 1 0.0004 / 0.005 = 0.08 < 0.1: stalled
    assert ratio_sum == pytest.approx(1.08) and moving == 2 and stalled == 1
    assert run.tolist() == [0, 5, 0] and longest == 5


def test_a_robot_is_stalled_below_a_tenth_of_its_commanded_speed():
    """The threshold itself: 0.09 and 0.11 of the commanded step on either side of 0.1, and 0.3,
    which a threshold of a half would count as stalled too."""
    from model import kernels

    P = np.zeros((3, 2))
    new = np.array([[0.09, 0.0], [0.11, 0.0], [0.3, 0.0]])  # commanded steps of 1 (0.1 x 10 s)
    run = np.zeros(3, dtype=np.int64)
    _, moving, stalled, longest = kernels.crowding(P, new, np.full(3, 0.1), 10.0, run)
    assert (moving, stalled, longest) == (3, 1, 1) and run.tolist() == [1, 0, 0]


def test_pairs_count_overlaps_and_contacts():
    m = FleetModel(rng=0, n_robots=4, duration=1, **HAND_WORLD)
    P = np.array([[0.2, 0.5], [0.29, 0.5], [0.5, 0.5], [0.604, 0.5]])  # 0.09, 0.104 apart
    assert m.kernel.pairs(P) == (1, 2)  # one overlap; two in contact (within 5 % of D)


@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 90), spread=st.floats(0.15, 4.0),
       removed=st.booleans())
def test_pairs_on_the_grid_are_all_the_pairs(seed, n, spread, removed):
    """The pairs counted cell by cell on the grid are those of all pairs and of a count by hand,
    on random scenes: crowds packed closer than a footprint, robots off the floor (in the edge
    cells), failed robots that others see or that are taken off the ceiling."""
    from model import kernels

    m = FleetModel(rng=0, n_robots=n, belts=3, duration=1,
                   failure_mode="remove" if removed else "stop")
    (x0, x1), (y0, y1) = m.floor.dimensions
    rng = np.random.default_rng(seed)
    P = rng.uniform((x0 - 0.2, y0 - 0.2), (min(x0 + spread, x1 + 0.2), min(y0 + spread, y1 + 0.2)),
                    (n, 2))
    states = rng.choice([int(State.COVER), int(State.FAILED)], n, p=(0.8, 0.2))
    seen = ~(removed & (states == int(State.FAILED)))
    i, j = np.triu_indices(n, 1)
    d = np.sqrt((P[j, 0] - P[i, 0]) ** 2 + (P[j, 1] - P[i, 1]) ** 2)
    both = seen[i] & seen[j]
    k = kernels.Kernel(m, grid=True)
    by_hand = (int((both & (d < k.footprint - kernels.CONTACT_TOLERANCE)).sum()),
               int((both & (d < k.touch)).sum()))
    assert k.pairs(P, states) == kernels.Kernel(m, grid=False).pairs(P, states) == by_hand


def coverage_by_numpy(cover, model):
    """The coverage count of ``cover``'s grid written out in numpy: every grid point within r of
    an s1 robot, counted once (the oracle of the compiled ``kernels.coverage``)."""
    idle = np.flatnonzero(model.state_codes == int(State.COVER))
    P = model.space.agent_positions[:model.p.n_robots][idle]
    belts = model.belt_codes[idle]
    x0 = cover._x0[belts]
    k = np.arange(-cover.reach, cover.reach + 1)
    i = np.floor((P[:, 0] - x0) / cover.cell).astype(np.int64)[:, None, None] + k[None, None, :]
    j = np.floor(P[:, 1] / cover.cell).astype(np.int64)[:, None, None] + k[None, :, None]
    cx, cy = x0[:, None, None] + (i + 0.5) * cover.cell, (j + 0.5) * cover.cell
    near = ((cx - P[:, 0, None, None]) ** 2 + (cy - P[:, 1, None, None]) ** 2 <= cover.r ** 2) \
        & (i >= 0) & (i < cover.nx) & (j >= 0) & (j < cover.ny)
    keys = (belts[:, None, None] * cover.ny + j) * cover.nx + i
    return len(np.unique(keys[near])), int((P[:, 1] < cover.length / 2).sum()), len(idle)


@pytest.mark.parametrize("seed", range(6))
def test_the_compiled_coverage_counts_what_numpy_counts(seed):
    rng = np.random.default_rng(seed)
    belts = 1 + seed % 3
    m = FleetModel(rng=seed, n_robots=8 * belts, belts=belts, duration=1, **HAND_WORLD)
    for _ in range(3):
        for robot in m.fleet:  # some robots engaged, some near the edges or outside the area
            m.state_codes[robot.row] = rng.choice([State.COVER, State.COVER, State.ENGAGE])
            cell = robot.cell
            m.space.agent_positions[robot.row] = (cell.x0 + rng.uniform(-0.1, 1.1),
                                                  rng.uniform(-0.1, 2.6))
        cover = Coverage(m)
        cover.measure(m)
        covered, lower, idle = coverage_by_numpy(cover, m)
        assert covered > 0 and idle > 0
        assert cover.last == covered / (cover.nx * cover.ny * belts)
        assert (cover._lower, cover._s1) == (lower, idle)
        cover.measure(m)  # a second measurement of the same scene counts the same
        assert cover.mean == cover.last


def test_coverage_of_the_idle_fleet():
    """16 robots (r_perc^2 pi = WA / 16) in four tight groups: four discs inside the working
    area cover 4/16 of it; two groups in its lower half."""
    m = FleetModel(rng=0, n_robots=16, duration=1, **HAND_WORLD)
    groups = [(0.3, 0.4), (0.7, 0.9), (0.3, 1.7), (0.7, 2.2)]
    m.place_robots([(x + 0.001 * k, y) for x, y in groups for k in range(4)])
    cover = Coverage(m)  # a fresh measure of this scene
    cover.measure(m)
    # (measured at the centres of 0.05 L cells: a disc of radius 0.223 L covers 60 of its 62.5)
    assert cover.last == pytest.approx(0.25, rel=0.05)
    assert cover.lower_share == 0.5 and cover.mean == cover.last
    m.place_robots([(x + 0.001 * k, 2.4) for x, _ in groups for k in range(4)])
    cover.measure(m)  # all at y = 2.4: two discs (x = 0.3, 0.7), each cut by the top edge
    r, d = m.r_perc, 0.1
    outside = r * r * math.acos(d / r) - d * math.sqrt(r * r - d * d)  # the segment beyond it
    assert cover.last == pytest.approx(2 * (math.pi * r * r - outside) / 2.5, rel=0.06)
    assert cover.lower_share == 0.25  # (0.5 then 0: the mean over both measurements)
