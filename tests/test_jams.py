"""Jam and corridor-encounter read-outs (model/jams.py) on hand-made stall patterns, and in runs."""

from types import SimpleNamespace

import numpy as np
import pytest

from agents.state import Area, State
from model.fleet import FleetModel
from model.jams import JAM_LASTS_S, JAM_ROBOTS, STALLED_S, JamWatch, clusters

SPS = 20
TOUCH = 0.105


def test_clusters_join_the_points_within_touch_of_each_other():
    xy = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0], [1.0, 1.0], [1.0, 1.1], [5.0, 5.0]])
    assert clusters(xy, TOUCH) == [[0, 1, 2], [3, 4], [5]]
    assert clusters(xy, 0.09) == [[0], [1], [2], [3], [4], [5]]
    assert clusters(xy[[2, 0, 1]], TOUCH) == [[0, 1, 2]]  # (a chain, in any order)
    assert clusters(np.zeros((0, 2)), TOUCH) == []


class Scene:
    """A stand-in for a model: positions, stalls, states and areas set by hand, time in seconds."""

    def __init__(self, xy):
        n = len(xy)
        self.p = SimpleNamespace(n_robots=n, steps_per_second=SPS)
        self.kernel = SimpleNamespace(touch=TOUCH)
        self.space = SimpleNamespace(agent_positions=np.array(xy, dtype=float))
        self.stats = SimpleNamespace(stall_steps=np.zeros(n, dtype=np.int64))
        self.state_codes = np.full(n, int(State.COVER), dtype=np.int64)
        self.area_codes = np.full(n, int(Area.WA), dtype=np.int64)
        self.sim_time = 0.0
        self.items_total = self.items_lost = 0
        self.watch = JamWatch(self)

    def second(self, stalled=(), **change):
        """One simulated second on: the robots ``stalled`` have been stalled for STALLED_S s."""
        self.sim_time += 1.0
        for name, value in change.items():
            setattr(self, name, value)
        self.stats.stall_steps[:] = 0
        self.stats.stall_steps[list(stalled)] = int(STALLED_S * SPS)
        self.watch.measure(self)

    def figures(self):
        return self.watch.summary(self)


LINE = [[0.1 * i, 0.5] for i in range(5)]  # five robots in a row, each touching the next


def test_a_cluster_that_holds_long_enough_is_a_jam_and_one_that_ends_dissolved():
    s = Scene(LINE)
    for _ in range(3):
        s.second()
    for _ in range(int(JAM_LASTS_S) + 1):  # (seen at t = 4, ..., 9 s; gone at 10 s: 6 s)
        s.second(stalled=range(JAM_ROBOTS))
    assert s.watch.largest == JAM_ROBOTS
    for _ in range(4):
        s.second()
    f = s.figures()
    assert f["jams"] == f["jams_dissolved"] == 1
    assert f["jam_longest_s"] == JAM_LASTS_S + 1
    assert f["jam_time_share"] == pytest.approx((JAM_LASTS_S + 1) / s.sim_time)


def test_a_cluster_of_exactly_the_shortest_time_is_a_jam():
    s = Scene(LINE)
    s.second()
    for _ in range(int(JAM_LASTS_S)):  # (seen at t = 2, ..., 6 s; gone at 7 s: 5 s)
        s.second(stalled=range(JAM_ROBOTS))
    s.second()
    assert s.figures()["jams"] == 1 and s.figures()["jam_longest_s"] == JAM_LASTS_S


def test_too_few_too_short_or_apart_is_no_jam():
    short = Scene(LINE)
    for _ in range(int(JAM_LASTS_S) - 1):
        short.second(stalled=range(5))
    short.second()
    too_few = Scene(LINE)
    apart = Scene([[0.0, 0.0], [0.3, 0.0], [0.6, 0.0], [0.9, 0.0], [1.2, 0.0]])
    for _ in range(10):
        too_few.second(stalled=range(JAM_ROBOTS - 1))
        apart.second(stalled=range(5))
    for s in (short, too_few, apart):
        assert s.figures()["jams"] == 0 and s.figures()["jam_time_share"] == 0.0
    assert apart.watch.largest == 1


def test_a_robot_stalled_too_briefly_does_not_count():
    s = Scene(LINE)
    for _ in range(10):
        s.second()
        s.stats.stall_steps[:JAM_ROBOTS] = int(STALLED_S * SPS) - 1
        s.watch.measure(s)
    assert s.figures()["jams"] == 0 and s.watch.largest == 0


def test_a_jam_still_holding_at_the_end_counts_and_did_not_dissolve():
    s = Scene(LINE)
    s.second()
    for _ in range(20):  # (seen at t = 2 s, ..., 21 s: it has held for 19 s when the run ends)
        s.second(stalled=range(5))
    f = s.figures()
    assert f["jams"] == 1 and f["jams_dissolved"] == 0 and f["jam_longest_s"] == 19.0


def test_two_jams_one_after_the_other():
    s = Scene(LINE)
    for run in (7, 9):
        s.second()
        for _ in range(run):
            s.second(stalled=range(4))
    s.second()
    f = s.figures()
    assert f["jams"] == 2 and f["jams_dissolved"] == 2 and f["jam_longest_s"] == 9.0
    assert f["jam_time_share"] == pytest.approx(16.0 / s.sim_time)


def test_corridor_encounters_count_s3_meeting_s4_in_the_corridor_and_the_losses_after():
    s = Scene([[1.1, 0.3], [1.1, 0.4], [0.5, 0.5]])
    s.area_codes[:2] = Area.IC
    s.state_codes[:] = [State.UNLOAD, State.RETURN, State.COVER]
    s.items_total, s.items_lost = 10, 1
    s.second()
    assert s.figures()["corridor_encounters"] == 1
    s.second(items_total=14, items_lost=3)  # (the same encounter, still touching)
    assert s.figures()["corridor_encounters"] == 1
    assert s.figures()["lost_ratio_after_encounter"] == pytest.approx(2 / 4)
    s.space.agent_positions[1] = (1.1, 0.55)  # apart, then together again: a second one
    s.second()
    s.space.agent_positions[1] = (1.1, 0.4)
    s.second()
    assert s.figures()["corridor_encounters"] == 2
    s.area_codes[1] = Area.WA  # the s4 robot out of the corridor: no encounter
    s.second()
    s.second()
    assert s.figures()["corridor_encounters"] == 2


def test_no_encounter_leaves_the_lost_ratio_after_empty():
    s = Scene(LINE)
    s.second()
    assert s.figures()["corridor_encounters"] == 0 and s.figures()["lost_ratio_after_encounter"] is None


def test_a_run_reports_its_jams_consistently():
    m = FleetModel(rng=1, n_robots=34, corridor_rule=True, duration=300)
    f = m.run()
    assert 0 <= f["jams_dissolved"] <= f["jams"]
    assert f["jam_longest_s"] <= f["jam_time_share"] * f["duration_s"] + 1e-9
    assert f["jam_longest_s"] <= f["longest_stall_s"] + 1.0 + 1e-9  # (a jam is of stalled robots)
    assert (f["jams"] == 0) == (f["jam_longest_s"] == 0.0)
    records = m.datacollector.get_model_vars_dataframe()
    assert {"jam_robots", "jams", "jam_time_share"} <= set(records.columns)
    assert records["jams"].iloc[-1] == f["jams"]


def test_a_sweep_row_carries_the_jam_figures_of_its_run():
    from batch.experiment import RunSpec
    from batch.sweep import METRICS, run_one

    params = {"n_robots": 32, "corridor_rule": True, "duration": 200.0}
    row, _ = run_one(RunSpec(0, 0, 1, params, ("n_robots",)))
    m = FleetModel(rng=1, **params)
    f = m.run()
    for name in ("jams", "jams_dissolved", "jam_time_share", "jam_longest_s", "corridor_encounters"):
        assert name in METRICS and row[name] == f[name], name
    after = f["lost_ratio_after_encounter"]
    assert row["lost_ratio_after_encounter"] == after or (after is None and row[
        "lost_ratio_after_encounter"] is None)
