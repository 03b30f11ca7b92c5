"""Compliant contact (``contact_compliance``): the push between two touching robots and how far a
pushed robot goes, by hand; in runs, zero compliance is rigid contact bit for bit, both paths give
the same run, the footprints still never overlap, and a crowded gridlock dissolves."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents import forces
from agents.forces import Motion, push_from, yields
from agents.state import State
from model.fleet import FleetModel
from model.invariants import InvariantChecker
from model.parameters import ParameterError, Parameters

D = 0.1  # the footprint's diameter
TOUCH = D * (1 + forces.TOUCH_MARGIN)
K = Motion(k_a=100.0, c_ua=10.0, c_ic=10.0, v_c=0.1, dt=0.05, footprint=D, compliance=0.5)
COVER = int(State.COVER)


def pushes(xy, excess, states=None, compliance=0.5):
    """The push onto each robot from the others (all of them candidates, ascending)."""
    xy, excess = np.array(xy, dtype=float), np.array(excess, dtype=float)
    states = [COVER] * len(xy) if states is None else states
    rows = np.arange(len(xy))
    return [push_from(x, y, ex, ey, xy, excess, rows, len(xy), states, TOUCH, compliance)
            for (x, y), (ex, ey) in zip(xy.tolist(), excess.tolist())]


def test_a_blocked_robot_pushes_a_neighbour_that_does_not_push_back():
    # A at the origin was held back 0.004 along +x; B touches it at +x and was not held back
    a, b = pushes([(0.0, 0.0), (0.1, 0.0)], [(0.004, 0.0), (0.0, 0.0)])
    assert a == (0.0, 0.0)  # (B presses less: A is not pushed)
    assert b == pytest.approx((0.5 * 0.004, 0.0))


def test_equal_pushes_head_on_cancel():
    a, b = pushes([(0.0, 0.0), (0.1, 0.0)], [(0.004, 0.0), (-0.004, 0.0)])
    assert a == (0.0, 0.0) and b == (0.0, 0.0)


def test_the_harder_presser_wins_by_the_difference_along_the_line_between_them():
    # B at distance 0.1 along (0.6, 0.8); A held back (0.005, 0): towards B 0.005 * 0.6 = 0.003;
    # B held back (0, -0.001): towards A 0.001 * 0.8 = 0.0008; B is pushed by 1.0 * 0.0022
    a, b = pushes([(0.0, 0.0), (0.06, 0.08)], [(0.005, 0.0), (0.0, -0.001)], compliance=1.0)
    assert a == (0.0, 0.0)
    assert b == pytest.approx((0.0022 * 0.6, 0.0022 * 0.8))


def test_robots_that_do_not_touch_or_do_not_move_neither_push_nor_are_pushed():
    far = pushes([(0.0, 0.0), (TOUCH * 1.001, 0.0)], [(0.004, 0.0), (0.0, 0.0)])
    assert far == [(0.0, 0.0), (0.0, 0.0)]
    failed = pushes([(0.0, 0.0), (0.1, 0.0)], [(0.004, 0.0), (0.0, 0.0)],
                    states=[int(State.FAILED), COVER])
    assert failed[1] == (0.0, 0.0)  # (a failed robot pushes no one; it is not asked itself)
    none = pushes([(0.0, 0.0), (0.1, 0.0)], [(0.004, 0.0), (0.0, 0.0)], compliance=0.0)
    assert none == [(0.0, 0.0), (0.0, 0.0)]


def test_a_pushed_robot_goes_only_as_far_as_its_own_contact_allows_and_one_step_at_most():
    limits = np.array([[1.0, 0.0, 0.001]])  # a robot or wall ahead along +x: at most 0.001
    assert yields(0.0, 0.0, 0.002, 0.0, K, limits, 1) == pytest.approx((0.001, 0.0))
    assert yields(0.0, 0.0, 0.0, 0.002, K, limits, 1) == (0.0, 0.002)  # (sideways: free)
    # its own step of 0.003 and a push of 0.004 along +y: no longer than v_c dt = 0.005
    assert yields(0.0, 0.003, 0.0, 0.004, K, limits, 1) == pytest.approx((0.0, 0.005))


# -- in runs --------------------------------------------------------------------------------------
def test_zero_compliance_is_rigid_contact_bit_for_bit():
    a = FleetModel(rng=5, n_robots=32, duration=60)
    b = FleetModel(rng=5, n_robots=32, duration=60, contact_compliance=0.0)
    assert a.run() == b.run()
    assert np.array_equal(a.space.agent_positions, b.space.agent_positions)


@pytest.mark.parametrize("rule", [True, False])
def test_both_paths_give_the_same_run_with_compliance(rule):
    """34 robots with noise, 20 s: robots touch and push from the start."""
    runs = []
    for perception in ("vectorised", "reference"):
        m = FleetModel(rng=34, n_robots=34, corridor_rule=rule, duration=20,
                       contact_compliance=0.5, motion_noise=0.1, perception=perception)
        runs.append((m.run(), m.space.agent_positions.copy()))
    (s1, p1), (s2, p2) = runs
    assert s1 == s2 and np.array_equal(p1, p2)
    rigid = FleetModel(rng=34, n_robots=34, corridor_rule=rule, duration=20, motion_noise=0.1)
    rigid.run()
    assert not np.array_equal(rigid.space.agent_positions, p1)  # (the pushes did something)


def test_grid_and_all_pairs_agree_under_compliance():
    from model import kernels

    runs = []
    for grid in (True, False):
        m = FleetModel(rng=8, n_robots=90, belts=3, duration=40, contact_compliance=0.7)
        m.kernel = kernels.Kernel(m, grid=grid)
        runs.append((m.run(), m.space.agent_positions.copy()))
    assert runs[0][0] == runs[1][0] and np.array_equal(runs[0][1], runs[1][1])


def test_footprints_never_overlap_under_compliance():
    m = FleetModel(rng=2, n_robots=34, duration=60, contact_compliance=1.0)
    m.checker = InvariantChecker()  # raises on any violation (an overlap among them), every step
    m.run()
    assert m.stats.overlap_pairs_max == 0


def test_a_crowded_gridlock_of_rigid_contact_dissolves_under_compliance():
    """32 robots with the rule, seed 1, robots that drive exactly their commands: under rigid
    contact the fleet gridlocks and loses most items; with half the blocked push passed on, it
    does not."""
    rigid = FleetModel(rng=1, n_robots=32, duration=600, motion_noise=0.0).run()
    compliant = FleetModel(rng=1, n_robots=32, duration=600, motion_noise=0.0,
                           contact_compliance=0.5).run()
    assert rigid["lost_ratio"] > 0.5
    assert compliant["lost_ratio"] < 0.05


@pytest.mark.parametrize("overrides, message", [
    ({"contact_compliance": -0.1}, "contact_compliance"),
    ({"contact_compliance": 1.5}, "contact_compliance"),
    ({"contact_compliance": 0.5, "contact": "none"}, "footprints push only under rigid contact"),
    ({"contact_compliance": 0.5, "closed_loop": True}, "the closed loop's contact is rigid"),
])
def test_bad_compliance_is_refused_with_what_is_allowed(overrides, message):
    with pytest.raises(ParameterError, match=message):
        Parameters().replace(**overrides)


@pytest.mark.slow  # (a subprocess)
def test_a_bad_compliance_on_the_command_line_is_one_line_and_exit_2():
    fleet = str(Path(sys.executable).parent / "fleet")
    res = subprocess.run([fleet, "run", "--duration", "1", "--set", "contact_compliance=2"],
                         capture_output=True, text=True)
    assert res.returncode == 2 and "contact_compliance" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
