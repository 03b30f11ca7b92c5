"""The model on random seeded runs: invariants, determinism, arrivals, belt, data collection."""

import numpy as np
import pytest
from conftest import HAND_WORLD
from hypothesis import given
from hypothesis import strategies as st

from agents.item import ItemStatus
from agents.state import State
from model import kernels, mesa_adapter
from model.fleet import FleetModel
from model.invariants import InvariantChecker
from model.recording import trace_frame
from model.spawning import interarrival, place_fleet


@given(n=st.integers(1, 40), rule=st.booleans(), seed=st.integers(0, 2**32 - 1),
       belt=st.floats(0.02, 0.15), mean=st.floats(0.5, 8.0), sd=st.just(0.0) | st.floats(1e-9, 4.0),
       n_eng_max=st.integers(1, 3), compliance=st.sampled_from([0.0, 0.0, 0.5, 1.0]))
def test_invariants_hold_on_random_runs(n, rule, seed, belt, mean, sd, n_eng_max, compliance):
    m = FleetModel(rng=seed, n_robots=n, corridor_rule=rule, belt_speed=belt, arrival_mean=mean,
                   arrival_sd=sd, n_eng_max=n_eng_max, duration=60, contact_compliance=compliance)
    m.checker = InvariantChecker()  # raises on any violation, after every step
    s = m.run()
    assert s["items_total"] == s["items_collected"] + s["items_lost"] + s["items_in_flight"]
    assert 0.0 <= s["lost_ratio"] <= 1.0
    assert np.isfinite(m.space.agent_positions).all()


@given(belts=st.integers(2, 4), per_belt=st.integers(1, 20), rule=st.booleans(),
       seed=st.integers(0, 2**32 - 1), grid=st.booleans(),
       compliance=st.sampled_from([0.0, 0.5]))
def test_invariants_hold_in_the_scaled_world(belts, per_belt, rule, seed, grid, compliance):
    m = FleetModel(rng=seed, n_robots=belts * per_belt, belts=belts, corridor_rule=rule,
                   arrival_mean=2.0, duration=40, contact_compliance=compliance)
    m.kernel = kernels.Kernel(m, grid=grid)
    m.checker = InvariantChecker()  # robots stay in their own belt's areas, items on their belts
    s = m.run()
    assert s["items_total"] == s["items_collected"] + s["items_lost"] + s["items_in_flight"]
    assert sorted({r.belt for r in m.fleet}) == list(range(belts))


@pytest.mark.parametrize("rule", [True, False])
def test_long_run_keeps_every_invariant(rule):
    m = FleetModel(rng=11, n_robots=30, corridor_rule=rule, duration=240)
    m.checker = InvariantChecker()
    m.run()
    assert m.items_collected > 0


def test_checker_catches_a_broken_state():
    m = FleetModel(rng=1, n_robots=4, duration=10)
    m.checker = InvariantChecker()
    m.step()
    m.fleet[0].position = (1.3, 1.0)  # outside every area
    with pytest.raises(AssertionError, match="not in its area"):
        m.checker(m)
    m2 = FleetModel(rng=1, n_robots=4, duration=10)
    m2.items_total += 1
    with pytest.raises(AssertionError, match="items_total"):
        InvariantChecker()(m2)


def test_checker_names_each_broken_rule_on_a_hand_set_scene():
    """Each rule of the checker fails on a scene broken by hand in just that way, and only then."""
    m = FleetModel(rng=1, n_robots=3, contact="rigid", arrival_mean=1e6, arrival_sd=0.0,
                   footprint_diameter=0.1, duration=10)
    m.place_robots([(0.3, 0.3), (0.6, 0.3), (0.5, 0.7)])
    on_belt, carried = m.add_item(0.8, 0.5), m.add_item(0.5, 0.6)
    s3 = m.fleet[2]
    m.pick(carried, s3)
    s3.item = carried
    m.on_transition(s3, s3.state, State.UNLOAD)
    s3.state = State.UNLOAD
    m.conveyor.carry()
    assert InvariantChecker(m).problems(m) == []
    item_row, carried_row = mesa_adapter.rows(m.space, [on_belt, carried])
    row = {"robot 0": m.fleet[0].row, "robot 1": m.fleet[1].row, "item": item_row,
           "carried": carried_row}

    def broken(who, xy) -> list[str]:
        """What a checker says with ``who`` moved to ``xy`` (and nothing else changed)."""
        before = m.space.agent_positions[row[who]].copy()
        m.space.agent_positions[row[who]] = xy
        try:
            return InvariantChecker(m).problems(m)
        finally:
            m.space.agent_positions[row[who]] = before

    # a centre 0.01 inside the working area's left side (x = 0): the rim, 0.05 out, is not; the
    # first of its 32 points (counter-clockwise from +x) left of x = 0 is the 11th, at 112.5 deg
    r, angle = 0.05 - InvariantChecker.TOLERANCE, np.radians(112.5)
    assert broken("robot 0", (0.01, 0.3)) == [
        f"robot {m.fleet[0].unique_id} in s1 at (0.01, 0.3): its footprint leaves the areas its "
        f"state allows at ({0.01 + r * np.cos(angle):.6f}, {0.3 + r * np.sin(angle):.6f})"]
    overlap = broken("robot 1", (0.35, 0.3))  # 0.05 from robot 0, footprints 0.1 wide
    assert len(overlap) == 1 and overlap[0].startswith(
        f"robots {m.fleet[0].unique_id} and {m.fleet[1].unique_id} overlap (centres 0.05")
    off = broken("item", (1.2, 0.5))  # right of the belt (x <= 1)
    assert len(off) == 1 and off[0].startswith(f"item {on_belt.unique_id} at ") \
        and off[0].endswith("is off the belt")
    assert broken("carried", (0.5, 0.71)) == [f"item {carried.unique_id} is not where its robot is"]


def test_checker_remembers_the_items_picked_and_done_with_across_steps():
    """An item seen carried may not be back on the belt later, and one seen carried, then not
    (collected), may not be carried again: the checker's memory from one step to the next."""
    m = FleetModel(rng=1, n_robots=3, arrival_mean=1e6, arrival_sd=0.0, duration=10)
    m.place_robots([(0.3, 0.3), (0.6, 0.3), (0.5, 0.7)])
    item, s3 = m.add_item(0.5, 0.6), m.fleet[2]
    m.pick(item, s3)
    s3.item = item
    m.on_transition(s3, s3.state, State.UNLOAD)
    s3.state = State.UNLOAD
    m.conveyor.carry()
    checker = InvariantChecker(m)
    assert checker.problems(m) == []  # (seen carried)
    conveyor, back = m.conveyor, f"item {item.unique_id} is back on the belt after being picked or lost"
    conveyor.carried.remove(item)  # back on the belt, by hand, its robot going back (s4)
    conveyor.items.append(item)
    item.status, item.carrier, s3.item = ItemStatus.ON_BELT, None, None
    m.on_transition(s3, State.UNLOAD, State.RETURN)
    s3.state = State.RETURN
    assert back not in InvariantChecker(m).problems(m)  # (a checker that never saw it carried)
    assert checker.problems(m) == [back]
    conveyor.items.remove(item)  # collected (left in the space, to be carried again below)
    item.status = ItemStatus.COLLECTED
    conveyor.collected += 1
    again = InvariantChecker(m)
    assert again.problems(m) == [] and checker.problems(m) == []
    conveyor.collected -= 1  # and carried again, by robot 0
    conveyor.carried.append(item)
    item.status, item.carrier, m.fleet[0].item = ItemStatus.CARRIED, m.fleet[0], item
    conveyor.carry()
    assert checker.problems(m) == [f"item {item.unique_id} carried again after being collected"]
    assert again.problems(m) == []  # (it never saw it carried)


def test_same_seed_same_run_different_seed_different_run():
    runs = [FleetModel(rng=s, n_robots=16, duration=120, trace=True, record_every=1)
            for s in (3, 3, 4)]
    for m in runs:
        m.run()
    a, b, c = (m.datacollector.get_agent_vars_dataframe() for m in runs)
    assert runs[0].summary() == runs[1].summary()
    assert a.equals(b)
    assert not a.equals(c)


def test_the_model_is_scale_free_in_L():
    """Lengths are multiples of L and constants per L: doubling L doubles every position."""
    a = FleetModel(rng=8, n_robots=16, duration=60)
    b = FleetModel(rng=8, n_robots=16, duration=60, L=2.0)
    for _ in range(a.n_steps):
        a.step()
        b.step()
    assert [r.state for r in a.fleet] == [r.state for r in b.fleet]
    np.testing.assert_allclose(b.space.agent_positions, 2 * a.space.agent_positions, atol=1e-9)
    assert a.summary()["items_collected"] == b.summary()["items_collected"]


def test_start_positions_are_in_the_working_area_without_overlap():
    for seed in range(5):
        m = FleetModel(rng=seed, n_robots=60, duration=1)
        P = m.space.agent_positions[:60]
        assert (P[:, 0] >= 0.05).all() and (P[:, 0] <= 0.95).all()
        assert (P[:, 1] >= 0.05).all() and (P[:, 1] <= m.p.k1 - 0.05).all()
        assert m.overlap_pairs == 0


def test_placement_gives_up_with_a_clear_error():
    with pytest.raises(ValueError, match="could not place"):
        place_fleet(np.random.default_rng(0), 200, 1.0, 2.5, 0.1, tries_per_robot=64)


def test_interarrival_times_are_a_truncated_normal():
    rng = np.random.default_rng(0)
    gaps = np.array([interarrival(rng, 4.0, 2.0, 0.05) for _ in range(20000)])
    assert gaps.min() >= 0.05
    # truncation at 0.05 (z = -1.975) raises the mean by sd * phi(a) / (1 - Phi(a)) = 0.1165
    assert gaps.mean() == pytest.approx(4.1165, abs=0.05)
    assert interarrival(rng, 4.0, 0.0, 0.05) == 4.0
    assert interarrival(rng, 0.01, 0.0, 0.05) == 0.05
    assert interarrival(rng, -100.0, 1.0, 0.05) >= 0.05  # far tail: never loops, never below


def test_items_arrive_uniformly_across_the_belt_and_move_at_belt_speed():
    m = FleetModel(rng=2, n_robots=1, duration=2000, arrival_mean=0.2, arrival_sd=0.05)
    xs, ys0 = [], {}
    for _ in range(2000):
        m.step()
        for it in m.belt:
            if it.unique_id not in ys0:
                ys0[it.unique_id] = (m.steps, it.y)
                xs.append(it.x)
    assert len(xs) > 400
    assert 0.0 <= min(xs) < 0.02 and 0.98 < max(xs) <= 1.0
    counts, _ = np.histogram(xs, bins=5, range=(0, 1))
    assert counts.min() > 0.6 * len(xs) / 5  # no fifth of the belt starved
    # an item keeps moving up by belt_speed * dt per step
    it = next(i for i in m.belt if i.unique_id in ys0)
    step0, y0 = ys0[it.unique_id]
    assert it.y - y0 == pytest.approx(0.05 / 20 * (m.steps - step0))
    assert all(y0 <= -0.5 + 0.05 / 20 for _, y0 in ys0.values())


def test_an_item_passing_the_top_unpicked_is_lost():
    m = FleetModel(rng=0, n_robots=1, arrival_mean=1e6, arrival_sd=0.0, duration=100, **HAND_WORLD)
    m.place_robots([(0.05, 0.05)])
    item = m.add_item(0.95, 2.49)
    for _ in range(5):
        m.step()
    assert item.status is ItemStatus.LOST and m.items_lost == 1 and m.items_on_belt == 0
    assert m.lost_ratio == 1.0


def test_lost_ratio_leaves_out_items_still_on_the_belt():
    m = FleetModel(rng=0, n_robots=1, duration=10)
    m.items_lost, m.items_collected = 1, 3
    assert m.lost_ratio == 0.25
    m.items_lost = m.items_collected = 0
    assert m.lost_ratio == 0.0


def test_data_collector_reports_the_named_variables():
    m = FleetModel(rng=1, n_robots=16, duration=30)
    m.run()
    df = m.datacollector.get_model_vars_dataframe()
    for col in ["items_total", "items_collected", "items_lost", "items_in_flight", "lost_ratio",
                "robots_s1", "robots_s2", "robots_s3", "robots_s4", "overlap_pairs", "time_s"]:
        assert col in df.columns
    assert len(df) == 30 * 20 // 20 + 1  # every second plus the start
    assert (df[["robots_s1", "robots_s2", "robots_s3", "robots_s4"]].sum(axis=1) == 16).all()
    assert df["time_s"].iloc[-1] == 30.0
    last = df.iloc[-1]
    assert last["items_total"] == last["items_collected"] + last["items_lost"] + \
        last["items_in_flight"]


def test_the_trace_is_one_row_per_agent_and_recorded_step():
    m = FleetModel(rng=1, n_robots=4, duration=2, trace=True, record_every=10)
    m.run()
    t = trace_frame(m)
    assert list(t.columns) == ["step", "time_s", "agent_id", "kind", "state", "x", "y"]
    robots = t[t["kind"] == "robot"]
    assert sorted(robots["step"].unique().tolist()) == [0, 10, 20, 30, 40]
    assert (robots.groupby("step").size() == 4).all()
    assert (t["time_s"] == t["step"] / 20).all() and set(robots["state"]) <= {"s1", "s2", "s3", "s4"}


def test_a_simulated_run_reports_no_closed_loop_misses():
    s = FleetModel(rng=1, n_robots=4, duration=2).run()
    assert (s["grip_misses"], s["tracks_lost"]) == (0, 0)


def test_overlapping_pairs_are_counted():
    m = FleetModel(rng=0, n_robots=3, arrival_mean=1e6, arrival_sd=0.0, duration=10, **HAND_WORLD)
    m.place_robots([(0.5, 1.0), (0.55, 1.0), (0.5, 2.0)])
    assert m.overlap_pairs == 1
    m.place_robots([(0.5, 1.0), (0.62, 1.0), (0.5, 2.0)])
    assert m.overlap_pairs == 0


def test_capped_mode_keeps_r_perc_ea_below_r_perc():
    fixed = FleetModel(rng=0, n_robots=34, duration=1, **HAND_WORLD)
    capped = FleetModel(rng=0, n_robots=34, duration=1, **{**HAND_WORLD, "r_perc_ea_mode": "capped"})
    assert fixed.r_perc_ea == 0.18 > fixed.r_perc
    assert capped.r_perc_ea == pytest.approx(0.8 * capped.r_perc)


def test_arrivals_on_the_step_boundaries_stay_on_the_belt():
    """Gaps of exactly one step (0.05 s) add up with rounding errors; no item may start below the
    belt (regression: it raised 'outside the bounds of the space')."""
    m = FleetModel(rng=3, n_robots=4, arrival_mean=0.05, arrival_sd=0.0, duration=60)
    m.checker = InvariantChecker()
    s = m.run()
    assert s["items_total"] == 60 * 20


def _step_until(m, done, limit=20_000):
    for _ in range(limit):
        if done():
            return
        m.step()
    raise AssertionError("the scenario did not get there")


def test_lost_ratio_at_the_end_of_a_run_counts_carried_items_and_leaves_out_the_belt():
    """Eq. 9's n_lost / n_tot at the end of a hand-built run: one item collected, one carried,
    one lost, one still on the belt -> 1 lost of 3 decided = 1/3 (the belt's item is not decided;
    a carried item is picked, so it counts)."""
    m = FleetModel(rng=0, n_robots=2, arrival_mean=1e6, arrival_sd=0.0, duration=1e4, **HAND_WORLD)
    m.place_robots([(0.5, 1.0), (0.5, 2.0)])
    lower = m.fleet[0]
    m.add_item(0.5, 0.9)  # just below the lower robot: engaged and grasped at once
    _step_until(m, lambda: lower.state is State.UNLOAD)
    _step_until(m, lambda: m.items_collected == 1)  # unloaded: collected
    cover = next(r for r in m.fleet if r.state is State.COVER)
    m.add_item(cover.position[0], cover.position[1] - 0.05)
    _step_until(m, lambda: m.items_carried == 1)  # grasped: carried at the end
    far_x = 0.02 if m.fleet[1].position[0] > 0.5 else 0.98
    m.add_item(far_x, 2.499)  # at the top of the working area: lost in a step or two
    _step_until(m, lambda: m.items_lost == 1, limit=5)
    m.add_item(0.5, -0.45)  # just arrived on the belt: not decided yet
    assert (m.items_total, m.items_collected, m.items_carried, m.items_lost, m.items_on_belt) \
        == (4, 1, 1, 1, 1)
    assert m.lost_ratio == pytest.approx(1 / 3)
    s = m.summary()
    assert s["lost_ratio"] == pytest.approx(1 / 3) and s["items_in_flight"] == 2
