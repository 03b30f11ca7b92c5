"""Eq. 1, 2, 4, 5, 7, 8, 10 and their composition (Eq. 3, 6) on hand-placed robots, against
answers computed by hand. Both paths call these very functions (``@compilable``)."""

import math

import numpy as np
import pytest
from conftest import HAND_WORLD

from agents import forces
from agents.forces import Motion
from agents.state import Area, State
from model.parameters import Parameters
from model.world import World


def approx(pair, abs=1e-9):
    return pytest.approx(pair, abs=abs)


# -- Eq. 1 ----------------------------------------------------------------------------------------
def test_eq1_repulsion_between_two_robots():
    # robot i at (0.5, 1.0), robot l at (0.6, 1.0): (P_i - P_l) / 0.1 * (1 / 0.1) = (-10, 0)
    assert forces.add_repulsion(0.0, 0.0, 0.5 - 0.6, 0.0, 0.2) == approx((-10.0, 0.0))
    # and l is pushed the other way
    assert forces.add_repulsion(0.0, 0.0, 0.6 - 0.5, 0.0, 0.2) == approx((10.0, 0.0))


def test_eq1_f_is_one_over_d_inside_the_radius_and_zero_outside():
    # along the diagonal (0.3, 0.4): d = 0.5, unit (0.6, 0.8), f = 2
    assert forces.add_repulsion(0.0, 0.0, 0.3, 0.4, 0.5) == approx((1.2, 1.6))  # d = r counts
    assert forces.add_repulsion(0.0, 0.0, 0.3, 0.4, 0.4999) == (0.0, 0.0)  # beyond r
    assert forces.add_repulsion(0.0, 0.0, 0.0, 0.0, 0.5) == (0.0, 0.0)  # d = 0: undefined
    assert math.hypot(*forces.add_repulsion(0.0, 0.0, 0.0, -0.05, 0.2)) == pytest.approx(20.0)


def test_eq1_adds_each_perceived_robot_to_the_sum_of_eq3():
    # robot 0 at (0, 0) sees robot 1 at (0.3, 0.4), d = 0.5: (-0.6, -0.8) * 2, and robot 2 at
    # (0, 0.2): (0, -1) * 5; robot 3 at (0.9, 0.9) is beyond r = 0.5 and adds nothing
    push = (0.0, 0.0)
    for x, y in [(0.3, 0.4), (0.0, 0.2), (0.9, 0.9)]:
        push = forces.add_repulsion(*push, 0.0 - x, 0.0 - y, 0.5)
    assert push == approx((-1.2, -1.6 - 5.0))


# -- Eq. 2 ----------------------------------------------------------------------------------------
@pytest.fixture
def world():
    return World(Parameters(**HAND_WORLD))


def _edges(world, P, state=State.COVER, area=Area.WA, r=0.2):
    fx = fy = 0.0
    for wall in world.walls_for(state, area):
        ex, ey = forces.edge_repulsion(P[0], P[1], wall, r)
        fx, fy = fx + ex, fy + ey
    return fx, fy


def test_eq2_bottom_edge_of_the_working_area(world):
    # Eq. 2 for the 1st wall: [0, f(y_i, r_perc)] when y_i < r_perc
    assert _edges(world, (0.5, 0.05)) == approx((0.0, 20.0))
    assert _edges(world, (0.5, 0.25)) == (0.0, 0.0)


def test_eq2_all_four_edges_add_up(world):
    # near the bottom-left corner: left wall (1/0.05, 0) + bottom wall (0, 1/0.1)
    assert _edges(world, (0.05, 0.1)) == approx((20.0, 10.0))
    # near the top-right corner (x = 1, y = 2.5): (-1/0.1, 0) + (0, -1/0.04)
    assert _edges(world, (0.9, 2.46)) == approx((-10.0, -25.0))


def test_eq2_a_robot_touching_a_wall_is_pushed_along_its_inward_normal(world):
    fx, fy = _edges(world, (0.5, 0.0))
    assert fx == 0.0 and fy == pytest.approx(1.0 / forces.WALL_CONTACT)


def test_eq2_the_nearest_point_of_a_segment_sets_the_direction():
    wall = (1.0, 1.0, 1.3, 2.0, -1.0, 0.0, 0.0)  # x = 1 for y in [1.3, 2.0], normal -x
    # below the segment's end: the force points from (1, 1.3) to (0.94, 1.22): d = 0.1
    assert forces.edge_repulsion(0.94, 1.22, wall, 0.2) == approx((-6.0, -8.0))


def test_eq2_corridor_opening_has_no_wall_for_s4_but_has_one_for_s3_under_the_rule(world):
    y = 1.45  # inside the opening (1.3 .. 1.65) on the WA's right side x = 1
    # s4 never feels the opening: only the WA's other walls are far away
    # (the wall ends at 1.3 and 1.65 are sqrt(0.05^2 + 0.15^2) = 0.158 > 0.1 away)
    assert _edges(world, (0.95, y), State.RETURN, Area.WA, r=0.1) == (0.0, 0.0)
    # s3 with the corridor rule: the opening is a wall, force -1/0.05 in x
    assert _edges(world, (0.95, y), State.UNLOAD, Area.WA, r=0.1) == approx((-20.0, 0.0))
    # s3 without the rule: no wall there
    free = World(Parameters(**HAND_WORLD, corridor_rule=False))
    assert _edges(free, (0.95, y), State.UNLOAD, Area.WA, r=0.1) == (0.0, 0.0)


# -- Eq. 4, 5, 7, 8, 10 ---------------------------------------------------------------------------
def test_eq4_velocity_has_constant_speed_along_the_resultant():
    assert forces.velocity(3.0, 4.0, 0.1) == approx((0.06, 0.08))
    assert forces.velocity(0.0, 0.0, 0.1) == (0.0, 0.0)
    assert math.hypot(*forces.velocity(1e9, -2e9, 0.1)) == pytest.approx(0.1)


def test_eq5_spring_towards_the_engaged_item_is_horizontal():
    assert forces.spring(0.2, 0.5, 100.0) == approx((30.0, 0.0))
    assert forces.spring(0.7, 0.4, 100.0) == approx((-30.0, 0.0))


def test_eq7_attraction_to_the_unload_barycentre(world):
    assert world.U.tolist() == pytest.approx([1.25, 2.25])
    # U - P = (0.6, 0.8) -> unit * 10; (0, 1) * 10
    assert forces.attraction(0.65, 1.45, *world.U, 10.0) == approx((6.0, 8.0))
    assert forces.attraction(1.25, 1.25, *world.U, 10.0) == approx((0.0, 10.0))


def test_eq8_attraction_to_the_corridor_waypoint(world):
    assert world.I.tolist() == pytest.approx([0.925, 1.475])
    assert forces.attraction(0.925 + 0.3, 1.475 + 0.4, *world.I, 5.0) == approx((-3.0, -4.0))
    assert forces.attraction(0.925, 1.475, *world.I, 5.0) == (0.0, 0.0)  # at the goal


def test_eq10_perception_radius():
    # OPA = 2.5 / 16, r = sqrt(OPA / pi)
    assert forces.perception_radius(2.5, 16) == pytest.approx(0.2230155, abs=1e-7)
    assert forces.perception_radius(2.5, 34) == pytest.approx(math.sqrt(2.5 / 34 / math.pi))


# -- which force in which state, and their sum (Eq. 3, Eq. 6) --------------------------------------
K = Motion(k_a=100.0, c_ua=10.0, c_ic=5.0, v_c=0.1, dt=0.05, footprint=0.0)
GOALS = (1.25, 2.25, 0.925, 1.475)  # U, then I
NO_LIMITS = np.empty((0, 3))


def test_each_state_adds_its_own_force():
    x, y = 0.65, 1.45
    assert forces.own_force(State.COVER, x, y, 0.9, GOALS, K) == (0.0, 0.0)  # Eq. 3: none
    assert forces.own_force(State.ENGAGE, x, y, 0.9, GOALS, K) == approx((25.0, 0.0))  # Eq. 5
    assert forces.own_force(State.UNLOAD, x, y, 0.9, GOALS, K) == approx((6.0, 8.0))  # Eq. 7
    # Eq. 8: I - P = (0.275, 0.025), times c_ic / |I - P|
    d = math.hypot(0.275, 0.025)
    assert forces.own_force(State.RETURN, x, y, 0.9, GOALS, K) == approx((5 * 0.275 / d,
                                                                          5 * 0.025 / d))


def test_motion_sums_repulsions_walls_and_the_state_force_then_moves_at_v_c(world):
    # an s2 robot at (0.05, 1.0) near the left wall (r_edge 0.1: force (20, 0)), pushed down by a
    # robot (0, -10), its item at x = 0.2 (spring 100 * 0.15 = 15): R = (35, -10)
    walls = world.walls_for(State.ENGAGE, Area.WA)
    vx, vy, speed = forces.motion(State.ENGAGE, 0.05, 1.0, 0.0, -10.0, walls, 0.1, 0.2, GOALS, K,
                                  [], NO_LIMITS, 0)
    assert speed == 0.1
    # the velocity: v_c = 0.1 along R (the step of dt = 0.05 s goes 0.1 * 0.05 along it)
    unit = 0.1 / math.hypot(35.0, -10.0)
    assert (vx, vy) == approx((35.0 * unit, -10.0 * unit), abs=1e-12)
    # nothing acts on an s1 robot in the open: it stays
    walls = world.walls_for(State.COVER, Area.WA)
    assert forces.motion(State.COVER, 0.5, 1.0, 0.0, 0.0, walls, 0.2, 0.0, GOALS, K, [],
                         NO_LIMITS, 0) == (0.0, 0.0, 0.0)


def test_perception_radii_by_state():
    radii = forces.radii_by_state(0.22, 0.18, 0.1)
    assert radii == {State.COVER: (0.22, 0.22), State.ENGAGE: (0.18, 0.18),
                     State.UNLOAD: (0.18, 0.1), State.RETURN: (0.18, 0.1)}


def test_eq1_and_eq2_reach_exactly_to_r():
    """f(d, r) = 1/d for d <= r (Eq. 1, 2): a robot or a wall exactly r away still pushes, with 1/r
    (numbers exact in binary: r = 0.25)."""
    assert forces.add_repulsion(0.0, 0.0, 0.25, 0.0, 0.25) == (4.0, 0.0)
    assert forces.add_repulsion(0.0, 0.0, 0.25 + 2**-40, 0.0, 0.25) == (0.0, 0.0)
    left = (0.0, 0.0, 0.0, 2.5, 1.0, 0.0, 0.0)  # the working area's left edge, normal +x
    assert forces.edge_repulsion(0.25, 1.0, left, 0.25) == (4.0, 0.0)
    assert forces.edge_repulsion(0.25 + 2**-40, 1.0, left, 0.25) == (0.0, 0.0)
