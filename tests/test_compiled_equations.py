"""Each equation through the default, compiled fast path: hand-placed robots, one model step, the
displacement computed by hand. (tests/test_forces.py checks the same functions called from
Python; here a constant the model passes wrongly, or a kernel that mixes up rows, shows too.)

One step moves a robot v_c dt = 0.1 L/s * 0.05 s = 0.005 L along its resultant R (Eq. 4), so the
direction of R is what a step shows: each scenario sets two forces against each other, so that the
relative size of each term (1/d of Eq. 1 and 2, k_a, c_ua, c_ic) sets the direction."""

import math

import numba
import pytest
from conftest import HAND_WORLD
from pytest import approx

from agents.state import Area, State
from model import kernels
from model.fleet import FleetModel

STEP = 0.1 * 0.05  # v_c * dt at the defaults


def fleet(n, **kw):
    m = FleetModel(rng=0, n_robots=n, arrival_mean=1e6, arrival_sd=0.0, duration=100,
                   **{**HAND_WORLD, **kw})
    assert isinstance(m.kernel, kernels.Kernel) and not numba.config.DISABLE_JIT  # compiled
    assert m.p.perception != "reference"
    return m


def moved(m, row, r):
    """Where robot ``row`` of ``m`` must be after a step along resultant ``r``."""
    x, y = m.space.agent_positions[row]
    norm = math.hypot(*r)
    return x + STEP * r[0] / norm, y + STEP * r[1] / norm


def put(m, robot, state, area, xy):
    """Hand-place ``robot`` at ``xy`` in ``area`` and ``state`` (the model's arrays kept in step)."""
    m.space.agent_positions[robot.row] = xy
    old, robot.state = robot.state, state
    m.on_transition(robot, old, state)
    m.moved(robot, area)


def test_eq1_to_eq4_three_s1_robots_push_each_other_with_one_over_d():
    # r_perc = sqrt(2.5 / 3 / pi) = 0.515 (Eq. 10) for robots and walls; A at x = 0.5 is 0.5 from
    # both side walls (their pushes, 2 each, cancel), every robot is > 0.515 from the bottom
    m = fleet(3)
    m.place_robots([(0.5, 0.6), (0.6, 0.6), (0.5, 0.8)])  # A, B, C
    ra = (-10.0, -5.0)  # from B: (-0.1, 0) / 0.1^2; from C: (0, -0.2) / 0.2^2
    rb = (10.0 + 2.0 - 2.5, -4.0)  # from A (10, 0); from C (0.1, -0.2) / 0.05; right wall 1 / 0.4
    rc = (-2.0, 5.0 + 4.0)  # from A (0, 5); from B (-0.1, 0.2) / 0.05; side walls cancel
    expected = [moved(m, 0, ra), moved(m, 1, rb), moved(m, 2, rc)]
    m.step()
    assert [tuple(p) for p in m.space.agent_positions[:3]] == [approx(e, abs=1e-12)
                                                                for e in expected]


def test_eq5_and_eq6_the_spring_against_an_s1_robot_within_the_reduced_radius():
    # robot 0 engages the item at x 0.7 (0.25 away, below it): spring k_a (0.7 - 0.5) = (20, 0);
    # robot 1, 0.15 above it (within r_perc_ea = 0.18), pushes it (0, -0.15) / 0.15^2; no wall is
    # within 0.18 of robot 0. Robot 1 (s1, r_perc = 0.631 for 2 robots) is pushed up by robot 0.
    m = fleet(2)
    m.place_robots([(0.5, 0.6), (0.5, 0.75)])
    m.add_item(0.7, 0.45)
    expected = [moved(m, 0, (20.0, -0.15 / 0.15**2)), moved(m, 1, (0.0, 0.15 / 0.15**2))]
    m.step()
    assert [r.state for r in m.fleet] == [State.ENGAGE, State.COVER]
    assert [tuple(p) for p in m.space.agent_positions[:2]] == [approx(e, abs=1e-12)
                                                                for e in expected]


@pytest.mark.parametrize("c_ua, c_ic", [(10.0, 5.0), (4.0, 25.0)])
def test_eq7_an_s3_robot_near_the_left_wall_is_pulled_to_u_with_c_ua(c_ua, c_ic):
    m = fleet(1, c_ua=c_ua, c_ic=c_ic)
    put(m, m.fleet[0], State.UNLOAD, Area.WA, (0.05, 0.6))
    ux, uy = 1.25 - 0.05, 2.25 - 0.6  # U - P, U the unload area's barycentre
    d = math.hypot(ux, uy)
    r = (1 / 0.05 + c_ua * ux / d, c_ua * uy / d)  # the left wall (r_edge_nav 0.1) and Eq. 7
    expected = moved(m, 0, r)
    m.step()
    assert tuple(m.space.agent_positions[0]) == approx(expected, abs=1e-12)


@pytest.mark.parametrize("c_ua, c_ic", [(10.0, 5.0), (4.0, 25.0)])
def test_eq8_an_s4_robot_under_the_unload_area_roof_is_pulled_to_i_with_c_ic(c_ua, c_ic):
    m = fleet(1, c_ua=c_ua, c_ic=c_ic)
    put(m, m.fleet[0], State.RETURN, Area.UA, (1.25, 2.44))
    ix, iy = 0.925 - 1.25, 1.475 - 2.44  # I - P, I the corridor's waypoint in the working area
    d = math.hypot(ix, iy)
    r = (c_ic * ix / d, -1 / 0.06 + c_ic * iy / d)  # Eq. 8 and the top wall, 0.06 away
    expected = moved(m, 0, r)
    m.step()
    assert tuple(m.space.agent_positions[0]) == approx(expected, abs=1e-12)
