"""The fast (vectorised) path computes exactly what the reference path (each robot asking Mesa's
space for its neighbours and summing its own forces) computes: the same run, step by step."""

import numpy as np
import pytest

from model.fleet import FleetModel


def snapshot(m):
    robots = [(r.state, r.area, r.item.unique_id if r.item else None) for r in m.fleet]
    items = (m.items_total, m.items_collected, m.items_lost, len(m.belt), len(m.carried),
             m.overlap_pairs, m.corridor_incursions)
    return robots, items, m.space.agent_positions.copy()


@pytest.mark.parametrize("n, rule, seed", [(4, True, 1), (16, True, 2), (16, False, 3),
                                           (34, False, 4), (34, True, 5)])
def test_vectorised_and_reference_paths_give_the_same_run(n, rule, seed):
    kw = dict(n_robots=n, corridor_rule=rule, duration=110, arrival_mean=2.0)
    fast = FleetModel(rng=seed, **kw)
    ref = FleetModel(rng=seed, perception="reference", **kw)
    worst = 0.0
    for step in range(2200):
        fast.step()
        ref.step()
        a, b = snapshot(fast), snapshot(ref)
        assert a[0] == b[0], f"step {step + 1}: states, areas or engagements differ"
        assert a[1] == b[1], f"step {step + 1}: item counts differ"
        worst = max(worst, float(np.abs(a[2] - b[2]).max(initial=0.0)))
        assert worst <= 1e-9, f"step {step + 1}: positions differ by {worst}"
    assert fast.items_collected > 0  # the runs did something
    assert worst == 0.0  # same operations in the same order: the same bits


def test_reference_path_is_selected_by_the_perception_parameter():
    m = FleetModel(rng=1, n_robots=3, duration=1, perception="reference")
    assert m.run()["steps"] == 20
