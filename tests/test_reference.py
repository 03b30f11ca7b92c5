"""The fast (vectorised) path computes exactly what the reference path (each robot asking Mesa's
space for its neighbours and summing its own forces) computes: the same run, step by step, with
all-pairs or grid neighbour search, one belt or several, under parameters other than the
defaults; and the robots' order is Mesa's shuffle_do order."""

import random

import numpy as np
import pytest

from model import kernels, mesa_adapter
from model.fleet import FleetModel
from model.parameters import Parameters


def slow_cases(cases):
    """Parameter sets marked ``slow``: left out of ``pytest -m quick`` (the reference path at 30
    robots and more takes 8-18 s a run)."""
    return [pytest.param(*case, marks=pytest.mark.slow) for case in cases]


def snapshot(m):
    robots = [(r.state, r.area, r.item.unique_id if r.item else None) for r in m.fleet]
    items = (m.items_total, m.items_collected, m.items_lost, len(m.belt), len(m.carried),
             m.overlap_pairs, m.corridor_incursions)
    return robots, items, m.space.agent_positions.copy()


def fast_model(seed, grid=None, **kw):
    m = FleetModel(rng=seed, **kw)
    m.kernel = kernels.Kernel(m, grid=grid)
    return m


def run_side_by_side(fast, ref, steps):
    worst = 0.0
    for step in range(steps):
        fast.step()
        ref.step()
        a, b = snapshot(fast), snapshot(ref)
        assert a[0] == b[0], f"step {step + 1}: states, areas or engagements differ"
        assert a[1] == b[1], f"step {step + 1}: item counts differ"
        worst = max(worst, float(np.abs(a[2] - b[2]).max(initial=0.0)))
        assert worst <= 1e-9, f"step {step + 1}: positions differ by {worst}"
    assert fast.items_collected > 0  # the runs did something
    assert worst == 0.0  # same operations in the same order: the same bits


@pytest.mark.parametrize("n, rule, seed", [(4, True, 1), (16, True, 2), (16, False, 3),
                                           *slow_cases([(34, False, 4), (34, True, 5)])])
def test_vectorised_and_reference_paths_give_the_same_run(n, rule, seed):
    kw = dict(n_robots=n, corridor_rule=rule, duration=110, arrival_mean=2.0)
    fast = fast_model(seed, **kw)
    assert not fast.kernel.grid
    run_side_by_side(fast, FleetModel(rng=seed, perception="reference", **kw), 2200)


# asymmetric constants, so that a swap of two of them (c_ua for c_ic, the radii of two states,
# an item's x for its y) in one path shows
OFF_DEFAULTS = dict(c_ua=7.0, c_ic=13.0, k_a=60.0, r_perc_ea=0.14, r_edge_nav=0.07, v_max=0.13,
                    grasp_radius=0.08, r_ea=0.35, n_eng_max=2, belt_speed=0.07)


@pytest.mark.parametrize("rule, seed", [(False, 11), (True, 12)])
def test_both_paths_give_the_same_run_away_from_the_defaults(rule, seed):
    kw = dict(n_robots=24, corridor_rule=rule, duration=110, arrival_mean=1.5, **OFF_DEFAULTS)
    run_side_by_side(fast_model(seed, **kw), FleetModel(rng=seed, perception="reference", **kw),
                     2200)


# rigid contact and every option of the world: the contact limits (robots in ascending order,
# then the obstacles in table order) are the same operations on both paths too
CONTACT_CASES = [
    (16, True, 21, dict(contact="rigid")),
    (34, False, 22, dict(contact="rigid")),  # the corridor jams: stalls, contacts
    (30, False, 23, dict(contact="rigid", layout="lower_unload", edge_walls="region",
                         cover_factor=2.0, arrival_floor="clip")),
    (34, True, 24, dict(contact="rigid", k1=1.0, corridor_length=0.4, corridor_opening=0.3,
                        cover_factor=2.0, r_perc_ea_mode="capped")),
]


@pytest.mark.parametrize("n, rule, seed, options", [c if c[0] < 30 else slow_cases([c])[0]
                                                    for c in CONTACT_CASES])
def test_both_paths_give_the_same_run_under_rigid_contact(n, rule, seed, options):
    kw = dict(n_robots=n, corridor_rule=rule, duration=110, arrival_mean=2.0, **options)
    fast, ref = fast_model(seed, **kw), FleetModel(rng=seed, perception="reference", **kw)
    run_side_by_side(fast, ref, 2200)  # (the whole run: 110 s of 20 steps)
    assert not fast.running and not ref.running
    assert fast.overlap_pairs_max == 0 and fast.contacts_max > 0
    assert ref.summary() == fast.summary()  # the crowding read-outs too


# beyond the paper: every allocation policy, failures of both modes with and without repair, Poisson
# arrivals: the allocator's costs and matching, the failed robots' stillness and (when taken off)
# invisibility are the same operations on both paths
BEYOND_CASES = [
    (4, True, 31, dict(policy="greedy")),
    (16, False, 32, dict(policy="assignment", contact="none")),
    (34, True, 33, dict(policy="greedy", failure_rate=20.0, repair_time=15.0)),
    (16, True, 34, dict(failure_rate=30.0, failure_mode="remove", repair_time=10.0,
                        arrival_process="poisson")),
    (34, False, 35, dict(policy="assignment", failure_rate=20.0, failure_mode="remove",
                         repair_time=5.0, belts=2)),
    (24, True, 36, dict(policy="assignment", failure_rate=40.0, contact="none")),
]


@pytest.mark.parametrize("n, rule, seed, options", BEYOND_CASES)
def test_both_paths_give_the_same_run_under_every_policy_and_with_failures(n, rule, seed, options):
    kw = dict(n_robots=n, corridor_rule=rule, duration=70, arrival_mean=1.5, **options)
    fast = fast_model(seed, **kw)
    run_side_by_side(fast, FleetModel(rng=seed, perception="reference", **kw), 1400)
    if options.get("failure_rate"):
        assert fast.failures > 0


def test_grid_and_all_pairs_agree_under_rigid_contact():
    kw = dict(n_robots=60, belts=2, corridor_rule=False, duration=60, contact="rigid")
    grid, pairs = fast_model(8, grid=True, **kw), fast_model(8, grid=False, **kw)
    for _ in range(1200):
        grid.step()
        pairs.step()
    assert grid.summary() == pairs.summary()
    np.testing.assert_array_equal(grid.space.agent_positions, pairs.space.agent_positions)


@pytest.mark.slow
@pytest.mark.parametrize("rule", [True, False])
def test_grid_neighbour_search_on_several_belts_gives_the_reference_run(rule):
    kw = dict(n_robots=50, belts=3, corridor_rule=rule, duration=110, arrival_mean=2.0)
    fast = fast_model(7, grid=True, **kw)  # the grid even for a small fleet
    assert fast.kernel.grid
    ref = FleetModel(rng=7, perception="reference", **kw)
    run_side_by_side(fast, ref, 2000)
    # every belt did its own work
    assert {it.belt for it in fast.belt} | {r.belt for r in fast.fleet if r.item} == {0, 1, 2}


def test_the_perception_parameter_selects_the_reference_path(monkeypatch):
    from agents.robot import Robot

    planned = []
    plan = Robot.plan_move
    monkeypatch.setattr(Robot, "plan_move", lambda self: planned.append(self) or plan(self))
    FleetModel(rng=1, n_robots=3, duration=1).run()
    assert planned == []  # the fast path never asks a robot to plan
    FleetModel(rng=1, n_robots=3, duration=1, perception="reference").run()
    assert len(planned) == 3 * 20  # every robot, every step


def test_awake_robots_come_in_the_order_random_shuffle_gives():
    rows = np.random.default_rng(0)
    for seed in range(5):
        ours, theirs = random.Random(seed), random.Random(seed)
        k = kernels.Kernel(FleetModel(rng=1, n_robots=2, duration=1))
        for n in [1, 2, 3, 16, 34, 100, 257, 1000] * 3:
            awake = rows.random(n) < 0.5
            order = mesa_adapter.shuffle_do_order(theirs, n)
            assert k.awake_in_order(ours, awake) == [i for i in order if awake[i]], (seed, n)


def test_one_belt_in_the_scaled_world_is_the_paper_world():
    from model.world import Floor, World

    p = Parameters()
    floor, world = Floor(p), World(p)
    assert len(floor.cells) == 1 and floor.dimensions == world.dimensions
    np.testing.assert_array_equal(floor.cells[0].wall_table, world.wall_table)
    np.testing.assert_array_equal(floor.goals[0], world.goals)
    a = FleetModel(rng=3, n_robots=16, duration=60).run()
    two = FleetModel(rng=3, n_robots=32, belts=2, duration=60)
    assert [r.belt for r in two.fleet] == [0] * 16 + [1] * 16
    assert two.r_perc == pytest.approx(a["r_perc"])  # the same density, the same Eq. 10 radius
    two.run()
    for r in two.fleet:
        assert r.cell.rects[r.area].contains(*r.position)


# -- quiet steps: one compiled call where Python decides nothing -----------------------------------
QUIET_CASES = [
    (16, True, 41, {}),
    (34, False, 42, dict(contact="none")),
    (34, True, 43, dict(failure_rate=30.0, repair_time=10.0)),
    (48, False, 44, dict(belts=3, arrival_process="poisson")),
    (24, False, 45, dict(failure_rate=30.0, failure_mode="remove", repair_time=5.0)),
]


@pytest.mark.parametrize("n, rule, seed, options", QUIET_CASES)
def test_quiet_steps_give_the_run_of_python_steps(n, rule, seed, options):
    """The fast path with quiet steps against the same path deciding every step in Python: the
    same run step by step, the same statistics and records; and most steps are quiet."""
    kw = dict(n_robots=n, corridor_rule=rule, duration=60, arrival_mean=1.5, **options)
    quiet, python = FleetModel(rng=seed, **kw), FleetModel(rng=seed, **kw)
    python.quiet_steps = False
    assert quiet.quiet_steps
    kinds = counted_quiet_steps(quiet)
    run_side_by_side(quiet, python, 1200)
    assert quiet.summary() == python.summary()
    pd_q = quiet.datacollector.get_model_vars_dataframe()
    pd_p = python.datacollector.get_model_vars_dataframe()
    assert pd_q.equals(pd_p)
    assert (python.stats.stall_steps == quiet.stats.stall_steps).all()
    done = sum(d for _, d in kinds) + sum(what == kernels.CONFINE for what, _ in kinds)
    assert any(what == kernels.NEEDS_PYTHON for what, _ in kinds)
    assert done > 0.5 * 1200, f"only {done} of 1200 steps were quiet"


def counted_quiet_steps(model) -> list:
    """Record (what, steps done) of each of ``model``'s calls of ``Kernel.quiet_steps``."""
    kinds = []
    of = model.kernel.quiet_steps

    def counted(*args):
        out = of(*args)
        kinds.append(out[:2])
        return out

    model.kernel.quiet_steps = counted
    return kinds


AHEAD_CASES = [*QUIET_CASES, (30, True, 46, dict(record_every=7, duration=43.33))]


@pytest.mark.parametrize("n, rule, seed, options", AHEAD_CASES)
def test_running_ahead_gives_the_run_of_one_step_at_a_time(n, rule, seed, options):
    """``run()`` (quiet steps run ahead between the records) and ``step()`` with ``run_ahead``
    give the run of stepping one step at a time: the same summary, records, positions and
    counts of Mesa; an event scheduled through Mesa runs at its time either way (till then Mesa
    steps singly); and running ahead takes far fewer calls."""
    kw = dict(dict(n_robots=n, corridor_rule=rule, duration=60, arrival_mean=1.5), **options)
    single, ran, ahead = (FleetModel(rng=seed, **kw) for _ in range(3))
    ahead.run_ahead = True
    seen, notes = [], []
    for m in (single, ahead):
        def note(m=m):
            seen.append((m is ahead, m.steps, m.time, m.items_total))

        notes.append(note)  # (Mesa keeps a weak reference to it)
        m.schedule_event(note, at=301.5)
    calls = 0  # of ``ahead.step()`` once nothing else is pending (Mesa steps singly till then)
    while single.running:
        single.step()
    while ahead.running:
        ahead.step()
        calls += ahead.steps > 302
    ran.run()
    assert seen[0][1:] == seen[1][1:] and seen[0][1] == 301 and len(seen) == 2
    records = single.datacollector.get_model_vars_dataframe()
    for m in (ran, ahead):
        assert m.summary() == single.summary()
        assert m.datacollector.get_model_vars_dataframe().equals(records)
        assert (m.space.agent_positions == single.space.agent_positions).all()
        assert (m.stats.stall_steps == single.stats.stall_steps).all()
        assert (m.steps, m.time, m.running) == (single.steps, single.time, False)
        assert m._default_schedule.execution_count == single.steps
    assert not ran.run_ahead  # (``run`` sets it for its loop only)
    if options.get("failure_mode") != "remove":  # (there a repair that waits for its spot to
        # clear is due every step, and each such step is a single one)
        assert calls < (single.steps - 302) / 2, f"{calls} calls for {single.steps - 302} steps"


def test_the_reference_path_and_central_policies_decide_every_step_in_python():
    assert not FleetModel(rng=1, n_robots=4, perception="reference").quiet_steps
    assert not FleetModel(rng=1, n_robots=4, policy="greedy").quiet_steps
    from control.loop import ClosedLoopModel

    assert not ClosedLoopModel(rng=1, n_robots=4).quiet_steps


# -- a neighbour at the edge of the perception radius ------------------------------------------------
def test_a_robot_at_the_edge_of_the_perception_radius_counts_the_same_on_both_paths():
    """Two robots in s1, 1e-10 of r_perc inside (then outside) each other's radius: Eq. 1's f = 1/d
    holds up to d = r inclusive, so inside, each pushes the other by about 1/r, on both paths. The
    reference path asks Mesa's space for a little more than the radius and keeps the exact test
    of the fast path; asking for a little less would drop the neighbour and move the robots
    otherwise."""
    kw = dict(n_robots=2, arrival_mean=1e6, arrival_sd=0.0, duration=1.0)
    after = {}
    for inside in (True, False):
        fast, ref = fast_model(1, **kw), FleetModel(rng=1, perception="reference", **kw)
        r = fast.radii[fast.fleet[0].state][0]
        d = r * (1 - 1e-10 if inside else 1 + 1e-10)
        for m in (fast, ref):
            m.place_robots([(0.1, 0.1), (0.1 + d / np.sqrt(2), 0.1 + d / np.sqrt(2))])
            m.step()
        assert np.array_equal(fast.space.agent_positions[:2], ref.space.agent_positions[:2])
        after[inside] = fast.space.agent_positions[:2].copy()
    # (robot 0 sits on the corner's diagonal, which every force keeps it on; robot 1 does not)
    assert np.abs(after[True][1] - after[False][1]).max() > 1e-6  # inside, the push counted
