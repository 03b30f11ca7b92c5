"""Eq. 1, 2, 4, 5, 7, 8, 10 on hand-placed robots, against answers computed by hand."""

import math

import numpy as np
import pytest

from agents import forces
from agents.state import State
from model.parameters import Parameters
from model.world import Area, World


def test_f_is_one_over_d_inside_the_radius_and_zero_outside():
    assert forces.f_repulsion(0.1, 0.2) == pytest.approx(10.0)
    assert forces.f_repulsion(0.2, 0.2) == pytest.approx(5.0)  # d = r counts (d <= r)
    assert forces.f_repulsion(0.21, 0.2) == 0.0
    assert forces.f_repulsion(0.0, 0.2) == 0.0  # undefined at d = 0: no force


def test_eq1_repulsion_between_two_robots():
    P = np.array([[0.5, 1.0], [0.6, 1.0]])
    dx, dy, dist = forces.pair_geometry(P)
    F = forces.robot_repulsion(dx, dy, dist, 0.2)
    # robot 0: (P0 - P1)/|P0 - P1| * 1/0.1 = (-1, 0) * 10
    np.testing.assert_allclose(F, [[-10.0, 0.0], [10.0, 0.0]], atol=1e-12)


def test_eq1_sum_ignores_robots_outside_the_radius_and_accepts_one_radius_per_robot():
    P = np.array([[0.0, 0.0], [0.3, 0.4], [0.0, 0.2], [0.9, 0.9]])
    dx, dy, dist = forces.pair_geometry(P)
    F = forces.robot_repulsion(dx, dy, dist, np.array([0.5, 0.1, 0.1, 0.1]))
    # robot 0 sees robot 1 at d = 0.5: (-0.6, -0.8) * 2, and robot 2 at d = 0.2: (0, -1) * 5
    np.testing.assert_allclose(F[0], [-1.2, -1.6 - 5.0], atol=1e-12)
    # robot 1 (radius 0.1) sees nobody; robot 3 is alone
    np.testing.assert_allclose(F[1], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(F[3], [0.0, 0.0], atol=1e-12)


@pytest.fixture
def world():
    return World(Parameters())


def _edges(world, P, state=State.COVER, area=Area.WA, r=0.2):
    walls = world.walls_for(state, area)
    P = np.atleast_2d(np.asarray(P, dtype=float))
    return forces.edge_repulsion(P, walls, np.tile(np.arange(len(walls)), (len(P), 1)), r)


def test_eq2_bottom_edge_of_the_working_area(world):
    # Eq. 2 for the 1st wall: [0, f(y_i, r_perc)] when y_i < r_perc
    np.testing.assert_allclose(_edges(world, [0.5, 0.05]), [[0.0, 20.0]], atol=1e-9)
    np.testing.assert_allclose(_edges(world, [0.5, 0.25]), [[0.0, 0.0]], atol=1e-12)


def test_eq2_all_four_edges_add_up(world):
    # near the bottom-left corner: left wall (1/0.05, 0) + bottom wall (0, 1/0.1)
    np.testing.assert_allclose(_edges(world, [0.05, 0.1]), [[20.0, 10.0]], atol=1e-9)
    # near the top-right corner (x = 1, y = 2.5): (-1/0.1, 0) + (0, -1/0.04)
    np.testing.assert_allclose(_edges(world, [0.9, 2.46]), [[-10.0, -25.0]], atol=1e-9)


def test_eq2_a_robot_touching_a_wall_is_pushed_along_its_inward_normal(world):
    F = _edges(world, [0.5, 0.0])
    assert F[0, 0] == 0.0 and F[0, 1] == pytest.approx(1.0 / forces.WALL_CONTACT)


def test_eq2_corridor_opening_has_no_wall_for_s4_but_has_one_for_s3_under_the_rule(world):
    y = 1.45  # inside the opening (1.3 .. 1.65) on the WA's right side x = 1
    # s4 never feels the opening: only the WA's other walls are far away
    # (the wall ends at 1.3 and 1.65 are sqrt(0.05^2 + 0.15^2) = 0.158 > 0.1 away)
    assert _edges(world, [0.95, y], State.RETURN, Area.WA, r=0.1)[0, 0] == pytest.approx(0.0)
    # s3 with the corridor rule: the opening is a wall, force -1/0.05 in x
    F = _edges(world, [0.95, y], State.UNLOAD, Area.WA, r=0.1)
    np.testing.assert_allclose(F, [[-20.0, 0.0]], atol=1e-9)
    # s3 without the rule: no wall there
    free = World(Parameters(corridor_rule=False))
    assert _edges(free, [0.95, y], State.UNLOAD, Area.WA, r=0.1)[0, 0] == pytest.approx(0.0)


def test_eq4_velocity_has_constant_speed_along_the_resultant():
    np.testing.assert_allclose(forces.velocity(np.array([[3.0, 4.0]]), 0.1), [[0.06, 0.08]])
    np.testing.assert_allclose(forces.velocity(np.array([[0.0, 0.0]]), 0.1), [[0.0, 0.0]])
    v = forces.velocity(np.array([[1e9, -2e9]]), 0.1)
    assert math.hypot(*v[0]) == pytest.approx(0.1)


def test_eq5_spring_towards_the_engaged_item_is_horizontal():
    np.testing.assert_allclose(forces.spring_force([0.2, 0.7], [0.5, 0.4], 100.0),
                               [[30.0, 0.0], [-30.0, 0.0]], atol=1e-12)


def test_eq7_attraction_to_the_unload_barycentre(world):
    np.testing.assert_allclose(world.U, [1.25, 2.25])
    P = np.array([[0.65, 1.45], [1.25, 1.25]])
    # U - P = (0.6, 0.8) -> unit * 10; (0, 1) * 10
    np.testing.assert_allclose(forces.goal_attraction(P, world.U, 10.0), [[6.0, 8.0], [0.0, 10.0]])


def test_eq8_attraction_to_the_corridor_waypoint(world):
    np.testing.assert_allclose(world.I, [0.925, 1.475])
    P = np.array([[0.925 + 0.3, 1.475 + 0.4], [0.925, 1.475]])
    np.testing.assert_allclose(forces.goal_attraction(P, world.I, 5.0), [[-3.0, -4.0], [0.0, 0.0]])


def test_eq10_perception_radius():
    # OPA = 2.5 / 16, r = sqrt(OPA / pi)
    assert forces.perception_radius(2.5, 16) == pytest.approx(0.2230155, abs=1e-7)
    assert forces.perception_radius(2.5, 34) == pytest.approx(math.sqrt(2.5 / 34 / math.pi))
