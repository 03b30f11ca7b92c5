"""The fast (vectorised) path computes exactly what the reference path (each robot asking Mesa's
space for its neighbours and summing its own forces) computes: the same run, step by step, with
either kernel backend (numba, numpy), all-pairs or grid neighbour search, one belt or several."""

import random

import numpy as np
import pytest

from model import kernels
from model.fleet import FleetModel
from model.parameters import Parameters

BACKENDS = ["numpy"] + (["numba"] if kernels.numba is not None else [])


def snapshot(m):
    robots = [(r.state, r.area, r.item.unique_id if r.item else None) for r in m.fleet]
    items = (m.items_total, m.items_collected, m.items_lost, len(m.belt), len(m.carried),
             m.overlap_pairs, m.corridor_incursions)
    return robots, items, m.space.agent_positions.copy()


def fast_model(backend, seed, **kw):
    m = FleetModel(rng=seed, **kw)
    m.kernel = kernels.make_kernel(m, backend)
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


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("n, rule, seed", [(4, True, 1), (16, True, 2), (16, False, 3),
                                           (34, False, 4), (34, True, 5)])
def test_vectorised_and_reference_paths_give_the_same_run(backend, n, rule, seed):
    kw = dict(n_robots=n, corridor_rule=rule, duration=110, arrival_mean=2.0)
    fast = fast_model(backend, seed, **kw)
    assert fast.kernel.name == backend and not fast.kernel.t.grid
    run_side_by_side(fast, FleetModel(rng=seed, perception="reference", **kw), 2200)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("rule", [True, False])
def test_grid_neighbour_search_on_several_belts_gives_the_reference_run(backend, rule, monkeypatch):
    # the grid / k-d tree even for a small fleet
    monkeypatch.setattr(kernels, "GRID_FROM", {"numba": 0, "numpy": 0})
    kw = dict(n_robots=50, belts=3, corridor_rule=rule, duration=110, arrival_mean=2.0)
    fast = fast_model(backend, 7, **kw)
    assert fast.kernel.t.grid
    ref = FleetModel(rng=7, perception="reference", **kw)
    run_side_by_side(fast, ref, 2000)
    # every belt did its own work
    assert {it.belt for it in fast.belt} | {r.belt for r in fast.fleet if r.item} == {0, 1, 2}


def test_reference_path_is_selected_by_the_perception_parameter():
    m = FleetModel(rng=1, n_robots=3, duration=1, perception="reference")
    assert m.run()["steps"] == 20


@pytest.mark.parametrize("backend", BACKENDS)
def test_awake_robots_come_in_the_order_random_shuffle_gives(backend):
    rows = np.random.default_rng(0)
    for seed in range(5):
        ours, theirs = random.Random(seed), random.Random(seed)
        k = kernels.make_kernel(FleetModel(rng=1, n_robots=2, duration=1), backend)
        for n in [1, 2, 3, 16, 34, 100, 257, 1000] * 3:
            awake = rows.random(n) < 0.5
            order = list(range(n))
            theirs.shuffle(order)
            assert k.awake_in_order(ours, awake) == [i for i in order if awake[i]], (seed, n)


def test_one_belt_in_the_scaled_world_is_the_paper_world():
    from model.world import Floor, World

    p = Parameters()
    floor, world = Floor(p), World(p)
    assert len(floor.cells) == 1 and floor.dimensions == world.dimensions
    np.testing.assert_array_equal(floor.wall_table, world.wall_table)
    np.testing.assert_array_equal(floor.U[0], world.U)
    np.testing.assert_array_equal(floor.I[0], world.I)
    a = FleetModel(rng=3, n_robots=16, duration=60).run()
    two = FleetModel(rng=3, n_robots=32, belts=2, duration=60)
    assert [r.belt for r in two.fleet] == [0] * 16 + [1] * 16
    assert two.r_perc == pytest.approx(a["r_perc"])  # the same density, the same Eq. 10 radius
    two.run()
    for r in two.fleet:
        assert r.cell.rects[r.area].contains(*r.position)
