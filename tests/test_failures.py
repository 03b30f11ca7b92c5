"""Robot failures and repairs (beyond the paper, model/failures.py): the failure times' distribution, a
failed robot that never moves nor engages and is counted, what happens to its item, the two
failure modes, repairs, a failure rate of 0 that changes nothing, and bad values refused."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from agents.item import ItemStatus
from agents.state import FAILURE_TRANSITIONS, TRANSITIONS, Area, State
from model.failures import failure_stream, time_to_failure
from model.fleet import FleetModel
from model.invariants import InvariantChecker

FLEET = [str(Path(sys.executable).parent / "fleet")]
QUIET = dict(arrival_mean=1e6, arrival_sd=0.0)
#: a rate so low that no robot fails unless a test sets its failure time
RARE = 1e-9


def fail_at(m, row, t):
    """Make robot ``row`` of ``m`` (built with failures on) fail at time t."""
    m.failure_times.fails_at[row] = t


# -- the distribution -----------------------------------------------------------------------------
def test_failure_times_are_exponential_with_mean_3600_over_the_rate():
    draws = time_to_failure(failure_stream(7), 4.0, 20_000)  # 4 per robot-hour: mean 900 s
    assert stats.kstest(draws, "expon", args=(0, 900.0)).pvalue > 0.01
    assert abs(draws.mean() - 900.0) < 3 * 900.0 / np.sqrt(len(draws))


def test_in_a_run_each_robot_fails_after_an_exponential_time():
    times = []
    for seed in range(4):
        m = FleetModel(rng=seed, n_robots=30, failure_rate=60.0, failure_mode="remove",
                       duration=900, arrival_mean=3.0)
        m.transition_log = []
        m.run()
        first = {}
        for step, robot, _old, new in m.transition_log:
            if new is State.FAILED:
                first.setdefault(robot, step / m.p.steps_per_second)
        assert len(first) == 30  # (P(a robot lasts 900 s) = e^-15)
        times += first.values()
    # a failure at time t shows at the first step at or after it: at most one step (0.05 s) late
    assert stats.kstest(np.array(times) - 0.025, "expon", args=(0, 60.0)).pvalue > 0.01


def test_a_failure_rate_of_0_draws_nothing_and_changes_nothing():
    plain = FleetModel(rng=5, n_robots=16, duration=120, arrival_mean=2.0)
    other = FleetModel(rng=5, n_robots=16, duration=120, arrival_mean=2.0, failure_rate=0.0,
                       failure_mode="remove", repair_time=30.0)
    assert other.failure_times is None
    while plain.running:
        plain.step()
        other.step()
        assert np.array_equal(plain.space.agent_positions, other.space.agent_positions)
    assert plain.summary() == other.summary()
    assert plain.rng.bit_generator.state == other.rng.bit_generator.state


def test_common_random_numbers_a_higher_rate_fails_each_robot_earlier():
    low = FleetModel(rng=3, n_robots=8, failure_rate=2.0).failure_times.fails_at
    high = FleetModel(rng=3, n_robots=8, failure_rate=8.0).failure_times.fails_at
    np.testing.assert_allclose(high, low / 4)


# -- a failed robot -------------------------------------------------------------------------------
def test_a_stopped_robot_never_moves_never_engages_and_is_counted():
    m = FleetModel(rng=2, n_robots=16, duration=200, arrival_mean=2.0, failure_rate=RARE)
    m.checker = InvariantChecker()  # (it checks that failed robots never move, hold nothing)
    fail_at(m, 3, 20.0)
    robot = m.fleet[3]
    while m.sim_time < 20.0:
        m.step()
    m.step()
    assert robot.state is State.FAILED and robot.item is None
    where = robot.position.copy()
    others = m.space.agent_positions[:16].copy()
    m.run()
    assert np.array_equal(robot.position, where)
    assert robot.state is State.FAILED
    assert m.state_counts[State.FAILED] == 1 and m.failures == 1 and m.repairs == 0
    assert m.summary()["robots_by_state"]["failed"] == 1
    assert m.datacollector.get_model_vars_dataframe()["robots_failed"].iloc[-1] == 1
    assert (np.abs(m.space.agent_positions[:16] - others).sum(axis=1) > 0).sum() >= 14


def until(m, predicate, limit=4000):
    for _ in range(limit):
        if predicate():
            return
        m.step()
    pytest.fail("the situation never came")


def test_a_carried_item_is_lost_and_an_engaged_item_stays_on_the_belt():
    m = FleetModel(rng=1, n_robots=16, duration=600, arrival_mean=1.5, failure_rate=RARE)
    m.checker = InvariantChecker()
    until(m, lambda: any(r.state is State.UNLOAD for r in m.fleet))
    carrier = next(r for r in m.fleet if r.state is State.UNLOAD)
    carried, lost = carrier.item, m.items_lost
    fail_at(m, carrier.row, 0.0)
    m.step()
    assert carrier.state is State.FAILED and carried.status is ItemStatus.LOST
    assert m.items_dropped == 1 and m.items_lost == lost + 1
    # Eq. 9 counts the dropped item among the lost: n_lost / (n_lost + collected + carried)
    decided = m.items_lost + m.items_collected + m.items_carried
    assert m.lost_ratio == pytest.approx(m.items_lost / decided)
    assert m.lost_ratio > (m.items_lost - m.items_dropped) / decided
    until(m, lambda: any(r.state is State.ENGAGE for r in m.fleet))
    engager = next(r for r in m.fleet if r.state is State.ENGAGE)
    item = engager.item
    fail_at(m, engager.row, 0.0)
    m.step()
    assert engager.state is State.FAILED and m.items_dropped == 1
    assert item.status is not ItemStatus.LOST or item.position[1] > m.world.rects[Area.WA].y1
    assert item.n_engaged == sum(r.item is item and r.state is State.ENGAGE for r in m.fleet)


# Two robots in s1 in the middle of the working area, 0.12 apart: with two robots r_perc (Eq. 10)
# is 0.418 L, so robot 0 feels no wall, only robot 1 (0.12 < 2 r_perc).
PAIR = [(0.5, 0.55), (0.62, 0.55)]


@pytest.mark.parametrize("mode", ["stop", "remove"])
def test_the_others_still_feel_a_stopped_robot_but_not_a_removed_one(mode):
    m = FleetModel(rng=0, n_robots=2, failure_rate=RARE, failure_mode=mode, motion_noise=0.0,
                   **QUIET)  # (a robot that drives exactly its command: a position by hand)
    m.place_robots(PAIR)
    fail_at(m, 1, 0.0)
    m.step()
    a, b = m.fleet
    assert b.state is State.FAILED and tuple(b.position) == PAIR[1]
    if mode == "stop":  # pushed straight away from it at v_c: one step of 0.1 L/s * 0.05 s
        np.testing.assert_allclose(a.position, (0.5 - 0.005, 0.55), atol=1e-12)
        assert m.overlap_pairs == 0
    else:  # nothing pushes it: R = 0, so v = 0 (Eq. 4)
        assert tuple(a.position) == PAIR[0]


def test_a_stopped_robot_is_repaired_in_place_and_fails_again_later():
    m = FleetModel(rng=0, n_robots=2, failure_rate=RARE, repair_time=10.0, **QUIET)
    m.place_robots(PAIR)
    m.transition_log = []
    m.checker = InvariantChecker()
    fail_at(m, 1, 5.0)
    while m.sim_time < 16.0:
        m.step()
    changes = [(round(step / 20, 2), old, new) for step, rid, old, new in m.transition_log]
    assert changes == [(5.0, State.COVER, State.FAILED), (15.0, State.FAILED, State.COVER)]
    assert m.repairs == 1 and m.failure_times.fails_at[1] > 15.0
    assert {(o, n) for _, o, n in changes} <= FAILURE_TRANSITIONS


def test_a_robot_repaired_outside_the_working_area_returns_through_the_corridor():
    m = FleetModel(rng=1, n_robots=16, duration=600, arrival_mean=1.5, failure_rate=RARE,
                   repair_time=2.0)
    m.checker = InvariantChecker()
    until(m, lambda: any(r.state is State.UNLOAD and r.area is Area.UA for r in m.fleet))
    robot = next(r for r in m.fleet if r.state is State.UNLOAD and r.area is Area.UA)
    fail_at(m, robot.row, 0.0)
    m.step()
    assert robot.state is State.FAILED
    until(m, lambda: robot.state is not State.FAILED)
    assert robot.state is State.RETURN


def test_a_removed_robot_goes_back_only_once_no_footprint_covers_its_place():
    m = FleetModel(rng=0, n_robots=2, failure_rate=RARE, failure_mode="remove", repair_time=1.0,
                   **QUIET)
    m.place_robots(PAIR)
    m.checker = InvariantChecker()
    fail_at(m, 1, 0.0)
    m.step()
    # robot 0 moves onto robot 1's place: allowed, robot 1 is off the ceiling
    m.space.agent_positions[0] = (0.56, 0.55)
    for _ in range(40):  # 2 s: the repair is due after 1 s, but the place is covered
        m.step()
    assert m.fleet[1].state is State.FAILED and m.repairs == 0
    m.space.agent_positions[0] = (0.3, 0.55)
    m.step()
    assert m.fleet[1].state is State.COVER and m.repairs == 1


@pytest.mark.parametrize("mode", ["stop", "remove"])
def test_every_invariant_holds_with_failures_and_repairs(mode):
    m = FleetModel(rng=6, n_robots=24, duration=200, arrival_mean=2.0, failure_rate=60.0,
                   failure_mode=mode, repair_time=20.0, corridor_rule=False)
    m.checker = checker = InvariantChecker()
    m.run()
    assert m.failures > 20 and m.repairs > 10
    assert set(checker.transitions_seen) <= TRANSITIONS | FAILURE_TRANSITIONS
    assert {(s, State.FAILED) for s in (State.COVER, State.UNLOAD, State.RETURN)} \
        <= set(checker.transitions_seen)


# -- bad values -----------------------------------------------------------------------------------
@pytest.mark.parametrize("assignment, says", [
    ("policy=smart", "policy = 'smart': must be one of 'paper', 'greedy', 'assignment'"),
    ("failure_rate=-1", "failure_rate = -1.0: must be >= 0"),
    ("failure_rate=nan", "failure_rate = nan: must be a finite number"),
    ("failure_mode=explode", "failure_mode = 'explode': must be one of 'stop', 'remove'"),
    ("repair_time=-5", "repair_time = -5.0: must be >= 0"),
    ("arrival_process=uniform", "arrival_process = 'uniform': must be one of 'normal', 'poisson'"),
])
def test_bad_values_get_one_clear_line_and_exit_2(assignment, says):
    res = subprocess.run([*FLEET, "run", "--duration", "1", "--set", assignment],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0] and "Traceback" not in res.stderr


def test_fleet_run_reports_failures_and_a_seed_fixes_them_in_any_process():
    import json

    args = ["--robots", "12", "--seed", "3", "--duration", "60", "--set", "failure_rate=60",
            "--set", "repair_time=20", "--set", "policy=assignment"]
    out = subprocess.run([*FLEET, "run", *args, "--json"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    s = json.loads(out.stdout)
    here = FleetModel(rng=3, n_robots=12, duration=60, failure_rate=60.0, repair_time=20.0,
                      policy="assignment").run()
    assert {k: v for k, v in s.items() if k != "parameters"} == json.loads(json.dumps(here))
    assert s["failures"] > 0 and s["robots_by_state"]["failed"] == s["failures"] - s["repairs"]
    text = subprocess.run([*FLEET, "run", *args], capture_output=True, text=True, timeout=120)
    assert (f"allocation: assignment; failures {s['failures']}, repairs {s['repairs']}"
            in text.stdout)


def test_a_failure_or_repair_due_exactly_now_happens_now():
    # fail_due and repair_due act on every time up to now (with 1e-12 of slack for the sum of
    # steps): a robot due at exactly that instant changes this step, not the next
    m = FleetModel(rng=0, n_robots=2, failure_rate=RARE, repair_time=10.0, **QUIET)
    m.place_robots(PAIR)
    for _ in range(3):
        m.step()
    times = m.failure_times
    times.fails_at[1] = m.sim_time + 1e-12
    times.fail_due(m)
    assert m.fleet[1].state is State.FAILED and m.fleet[0].state is State.COVER
    assert times.count == 1 and times.repaired_at[1] == pytest.approx(m.sim_time + 10.0)
    times.repaired_at[1] = m.sim_time + 1e-12
    assert times.repair_due(m) == 1
    assert m.fleet[1].state is State.COVER and times.repairs == 1
