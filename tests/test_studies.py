"""``fleet study``: the tables and sentences on hand-made runs with known answers (in-process), each
quick study end to end through the command (subprocess), resume, Ctrl-C and bad input."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from analysis import studies
from analysis.report import ReportError
from analysis.studies import (
    above_again,
    best_of,
    fleet_sizing,
    policy_comparison,
    replicate_smallest,
    smallest_fleet,
    summary_table,
    write_study,
)
from analysis.studies.comparison import load_names, loads
from analysis.studies.policies import best_where_text, same_runs_text, saving_text
from analysis.studies.text import fleet_text, spread_text

FLEET = str(Path(sys.executable).parent / "fleet")


def fleet(*args, timeout=600):
    return subprocess.run([FLEET, *args], capture_output=True, text=True, timeout=timeout)


def make_runs(curves: dict, columns: tuple[str, ...], extra=None) -> pd.DataFrame:
    """A runs table from ``{(value of columns...): {n_robots: [lost ratio of replicate 0, 1, ...]}}``;
    ``extra(config, n, replicate)`` gives more run columns (failures, items_dropped)."""
    rows = []
    for key, curve in curves.items():
        key = key if isinstance(key, tuple) else (key,)
        for n, ratios in curve.items():
            for r, ratio in enumerate(ratios):
                row = {**dict(zip(columns, key)), "n_robots": n, "corridor_rule": True,
                       "replicate": r, "seed": 1 + r, "lost_ratio": ratio, "duration_s": 600.0}
                rows.append({**row, **(extra(row) if extra else {})})
    runs = pd.DataFrame(rows)
    runs.insert(0, "run_id", range(len(runs)))
    return runs


def folder_of(tmp_path, runs: pd.DataFrame, fixed=None) -> Path:
    runs.to_parquet(tmp_path / "runs.parquet", index=False)
    (tmp_path / "experiment.json").write_text(json.dumps({"fixed": fixed or {}}))
    return tmp_path


# -- smallest fleet ---------------------------------------------------------------------------------
def test_smallest_fleet_of_a_curve_that_dips_below_and_rises_again():
    """The smallest fleet is the smallest size at or below the threshold even if a larger one is
    over it again; that larger size is reported as above_again."""
    curve = pd.Series({4: 0.20, 6: 0.008, 8: 0.02, 10: 0.0, 12: 0.0, 14: 0.03})
    assert smallest_fleet(curve, 0.01) == 6 and above_again(curve, 0.01) == 8
    assert smallest_fleet(curve, 0.05) == 6 and above_again(curve, 0.05) is None
    assert smallest_fleet(curve, 0.0) == 10 and above_again(curve, 0.0) == 14
    assert smallest_fleet(curve.sample(frac=1, random_state=3), 0.01) == 6  # order of the index


def test_smallest_fleet_at_exactly_the_threshold_and_never_reached():
    assert smallest_fleet(pd.Series({4: 0.30 - 0.25, 6: 0.0}), 0.05) == 4  # 0.04999999999999999
    assert smallest_fleet(pd.Series({4: 0.05 + 1e-6, 6: 0.0}), 0.05) == 6
    never = pd.Series({4: 0.5, 6: 0.2, 8: float("nan")})
    assert smallest_fleet(never, 0.01) is None and above_again(never, 0.01) is None


def test_the_replicate_spread_is_the_smallest_fleet_of_each_replicates_curve():
    runs = make_runs({("x",): {4: [0.30, 0.0, 0.5], 6: [0.0, 0.02, 0.5], 8: [0.0, 0.0, 0.5]}},
                     ("policy",))
    assert replicate_smallest(runs, 0.01).tolist() == [6, 4, None]
    table = summary_table(runs, studies.STUDIES["policies"])
    sizing = fleet_sizing(runs, table, ["policy"])
    row = sizing.iloc[0]
    assert row["n_1pct"] is pd.NA  # g_e: 26.7 %, 17.3 %, 16.7 %
    assert (row["rep_min_1pct"], row["unreached_1pct"]) == (4, 1) and row["rep_max_1pct"] is pd.NA
    assert spread_text(row, 0.01) == "4–>8"
    assert fleet_text(row["n_1pct"], row["largest_fleet"]) == "none up to 8"


# -- policies ---------------------------------------------------------------------------------------
POLICIES = {  # fleet size: lost ratios of replicates 0, 1, 2 (at 15 items a minute)
    "paper": {4: [0.30, 0.20, 0.25], 6: [0.05, 0.02, 0.08], 8: [0.01, 0.0, 0.02],
              10: [0.0, 0.0, 0.0], 12: [0.0, 0.03, 0.0]},
    "greedy": {4: [0.10, 0.12, 0.08], 6: [0.0, 0.01, 0.02], 8: [0.02, 0.03, 0.04],
               10: [0.0, 0.0, 0.0], 12: [0.0, 0.0, 0.0]},
    "assignment": {n: [0.5, 0.5, 0.5] for n in (4, 6, 8, 10, 12)},
}
BUSY = {  # at 30 items a minute: both allocators save robots; assignment beats greedy twice
    "paper": {4: [0.6, 0.5, 0.55], 6: [0.2, 0.1, 0.15], 8: [0.05, 0.03, 0.04],
              10: [0.01, 0.0, 0.02], 12: [0.0, 0.0, 0.0]},
    "greedy": {4: [0.4, 0.35, 0.3], 6: [0.04, 0.03, 0.05], 8: [0.0, 0.01, 0.0],
               10: [0.0, 0.0, 0.0], 12: [0.0, 0.0, 0.0]},
    "assignment": {4: [0.38, 0.35, 0.3], 6: [0.04, 0.03, 0.05], 8: [0.0, 0.0, 0.0],
                   10: [0.0, 0.0, 0.0], 12: [0.0, 0.0, 0.0]},
}


@pytest.fixture
def policies(tmp_path):
    """Two loads with arrival_mean a run column and arrival_sd fixed (only in experiment.json);
    the shipped policies.toml gives both per load ([[design]]): the quick study end to end."""
    curves = {**{(4.0, k): v for k, v in POLICIES.items()}, **{(2.0, k): v for k, v in BUSY.items()}}
    runs = make_runs(curves, ("arrival_mean", "policy"))
    return write_study("policies", folder_of(tmp_path, runs, {"corridor_rule": True,
                                                              "arrival_sd": 1.0})), tmp_path


def test_policies_sizing_table(policies):
    result, folder = policies
    sizing = pd.read_csv(folder / "fleet_sizing.csv")
    assert list(sizing.columns[:4]) == ["arrival_mean", "items_per_minute", "arrival_sd", "policy"]
    assert sizing[["items_per_minute", "policy"]].values.tolist() == [  # the model's order
        [15.0, "paper"], [15.0, "greedy"], [15.0, "assignment"],
        [30.0, "paper"], [30.0, "greedy"], [30.0, "assignment"]]
    assert (sizing["arrival_sd"] == 1.0).all()
    got = sizing[sizing.arrival_mean == 4.0].set_index("policy")
    assert got.loc["paper", ["n_1pct", "rep_min_1pct", "rep_max_1pct", "n_5pct"]].tolist() \
        == [8, 8, 10, 6]
    assert got.loc["greedy", ["n_1pct", "above_again_1pct", "rep_min_1pct", "rep_max_1pct"]] \
        .tolist() == [6, 8, 6, 10]
    assert got.loc["assignment", ["n_1pct", "rep_min_1pct", "unreached_1pct"]].isna().tolist() \
        == [True, True, False] and got.loc["assignment", "unreached_1pct"] == 3
    busy = sizing[sizing.arrival_mean == 2.0].set_index("policy")
    assert busy[["n_1pct", "rep_min_1pct", "rep_max_1pct", "n_5pct", "rep_min_5pct"]].values \
        .tolist() == [[10, 10, 12, 8, 8], [8, 8, 8, 6, 6], [8, 8, 8, 6, 6]]
    table = pd.read_csv(folder / "summary.csv")
    assert table["arrival_mean"].tolist() == [4.0] * 15 + [2.0] * 15  # 15 items a minute first
    comparison = result["comparison"]
    assert comparison[["items_per_minute", "n_robots"]].values.tolist()[4:6] == [[15, 12], [30, 4]]
    assert comparison.loc[5, ["less_greedy", "same_greedy", "less_assignment"]].tolist() == [3, 0, 3]


def test_policies_answer_in_numbers(policies):
    result, folder = policies
    answer = result["answer"]
    quiet, quiet_at, quiet_paired, busy, busy_at, busy_paired, across = answer.split("\n\n")
    assert quiet.startswith("**Would smarter allocation save robots?** At 15 items per minute "
                            "(mean gap 4 s, sd 1 s), the smallest fleet with g_e ≤ 1 % is 8 robots "
                            "with paper (replicates 8–10), 6 robots with greedy (replicates 6–10) "
                            "and none up to 12 with assignment.")
    assert "So greedy saves 2 robots on the paper's rule, but within the replicate spread" in quiet
    assert "overlap). Larger fleets go over 1 % again: from 8 robots with greedy." in quiet
    assert "The smallest fleet with g_e ≤ 5 % is 6 robots with paper (replicates 6–8), 6 robots " \
           "with greedy (replicates 6) and none up to 12 with assignment. No saving" in quiet
    # 12 robots is the size nearest the paper's 16
    assert quiet_at.startswith("At 15 items per minute and 12 robots g_e is 1.00 % with paper "
                               "(min–max 0.00–3.00 %), 0.00 % with greedy (min–max 0.00–0.00 %) "
                               "and 50.00 % with assignment")
    assert "greedy loses least at 4 robots, beyond the replicate spread" in quiet_at
    assert "at 6–12 robots paper and greedy lose least (within the replicate spread of each " \
           "other), and assignment more, beyond it." in quiet_at
    assert quiet_paired == (
        "At 15 items per minute, paired by seed (replicate r has the same arrivals and starting "
        "positions under every policy): greedy lost less than the paper's rule in 7 of 15 runs, "
        "the same in 5 and more in 3; assignment lost less than the paper's rule in 0 of 15 runs, "
        "the same in 0 and more in 15. Policies greedy and assignment gave different lost ratios "
        "in 15 of 15 runs: greedy lost less in 15, assignment in 0.")
    assert busy.startswith("At 30 items per minute (mean gap 2 s, sd 1 s), the smallest fleet with "
                           "g_e ≤ 1 % is 10 robots with paper (replicates 10–12), 8 robots with "
                           "greedy (replicates 8) and 8 robots with assignment (replicates 8). So "
                           "greedy saves 2 robots on the paper's rule, beyond the replicate spread")
    assert "5 % is 8 robots with paper (replicates 8), 6 robots with greedy (replicates 6) and 6 " \
           "robots with assignment (replicates 6). So greedy saves 2 robots" in busy
    assert busy_at.startswith("At 30 items per minute and 12 robots g_e is 0.00 % with paper")
    assert busy_paired.endswith("greedy lost less than the paper's rule in 11 of 15 runs, the same "
                                "in 4 and more in 0; assignment lost less than the paper's rule in "
                                "11 of 15 runs, the same in 4 and more in 0. Policies greedy and "
                                "assignment gave different lost ratios in 2 of 15 runs: greedy lost "
                                "less in 0, assignment in 2.")
    assert across == ("From 15 to 30 items per minute, the smallest fleet in robots: for g_e ≤ 1 % "
                      "paper 8 → 10, greedy 6 → 8 and assignment none up to 12 → 8; for g_e ≤ 5 % "
                      "paper 6 → 8, greedy 6 → 6 and assignment none up to 12 → 6.")
    text = (folder / "summary.md").read_text()
    assert text.startswith("# Study: would smarter allocation save robots? (policies)")
    assert "| 4 | 15 | 1 | 12 | 1.00 | 0.00 | 50.00 | 1/2/0 | 0/0/3 | greedy | clear | paper, " \
           "greedy |" in text
    assert answer in text and "| 4 | 15 | 1 | greedy | 8 | 3 | 3.00 | 3.00 | 2.00–4.00 |" in text
    assert "| 2 | 30 | 1 | paper | 10 | 10–12 |" in text
    assert "| paper | none up to" not in text and "| assignment | none up to 12 | none up to 12 |" in text
    assert all((folder / f"study_policies.{ext}").stat().st_size > 1000 for ext in ("png", "svg"))


def test_a_policies_folder_of_the_one_load_design(tmp_path):
    """Runs without arrival_mean or arrival_sd (a design of one load): that load is Table 1's
    from the defaults, or experiment.json's fixed values."""
    runs = make_runs({(k,): v for k, v in POLICIES.items()}, ("policy",))
    result = write_study("policies", folder_of(tmp_path, runs, {"corridor_rule": True}))
    assert result["answer"].startswith("**Would smarter allocation save robots?** At 15 items per "
                                       "minute (mean gap 4 s, sd 2 s), the smallest fleet with "
                                       "g_e ≤ 1 % is 8 robots with paper")
    assert "From " not in result["answer"] and len(result["answer"].split("\n\n")) == 3
    assert result["sizing"][["arrival_mean", "arrival_sd"]].drop_duplicates().values.tolist() \
        == [[4.0, 2.0]]
    result = write_study("policies", folder_of(tmp_path, runs, {"arrival_mean": 3.0}))
    assert "At 20 items per minute (mean gap 3 s, sd 2 s), the smallest" in result["answer"]


def test_loads_and_their_names():
    keys = loads(pd.DataFrame({"arrival_mean": [2.0, 4.0, 2.0, 4.0],
                                       "arrival_sd": [1.0, 1.0, 2.0, 1.0]}))
    assert keys == [{"arrival_mean": 4.0, "arrival_sd": 1.0}, {"arrival_mean": 2.0, "arrival_sd": 1.0},
                    {"arrival_mean": 2.0, "arrival_sd": 2.0}]
    assert load_names(keys) == [
        ("15 items per minute", "15 items per minute (mean gap 4 s, sd 1 s)"),
        ("30 items per minute (sd 1 s)", "30 items per minute (mean gap 2 s, sd 1 s)"),
        ("30 items per minute (sd 2 s)", "30 items per minute (mean gap 2 s, sd 2 s)")]
    assert loads(pd.DataFrame({"policy": ["paper"]})) == [{}]


def test_policy_verdicts():
    def part(**ranges):
        return pd.DataFrame({k: {"g_e": (lo + hi) / 2, "min": lo, "max": hi}
                             for k, (lo, hi) in ranges.items()}).T

    assert best_of(part(a=(0.0, 0.1), b=(0.2, 0.3))) == ("a", ["a"], "clear")
    assert best_of(part(a=(0.0, 0.2), b=(0.2, 0.3))) == ("a", ["a", "b"], "within spread")
    assert best_of(part(a=(0.1, 0.1), b=(0.1, 0.1))) == ("", [], "tie")
    assert best_of(part(a=(0.3, 0.4), b=(0.0, 0.1), c=(0.05, 0.3))) == ("b", ["b", "c"], "clear")


def test_no_winner_within_the_spread_and_no_policy_losing_an_item():
    runs = make_runs({("paper",): {4: [0.1, 0.3], 6: [0.0, 0.0]},
                      ("greedy",): {4: [0.2, 0.25], 6: [0.0, 0.0]}}, ("policy",))
    comparison = policy_comparison(summary_table(runs, studies.STUDIES["policies"]))
    assert comparison["verdict"].tolist() == ["within spread", "tie"]
    assert best_where_text(comparison) == (
        "Best where: at 4 robots the policies differ by less than the replicate spread (their "
        "min–max ranges overlap), so there is no winner; at 6 robots no policy loses an item.")


def test_policies_that_gave_the_same_runs_are_named():
    curve = {4: [0.3, 0.1], 6: [0.0, 0.02]}
    runs = make_runs({("paper",): {4: [0.3, 0.2], 6: [0.0, 0.0]}, ("greedy",): curve,
                      ("assignment",): curve}, ("policy",))
    assert same_runs_text(runs) == (" Policies greedy and assignment gave the same lost "
                                            "ratio in every run.")
    assert same_runs_text(runs[runs.policy != "assignment"]) == ""


def test_a_paper_rule_that_never_reaches_the_threshold():
    runs = make_runs({("paper",): {4: [0.3, 0.3], 6: [0.2, 0.2]},
                      ("greedy",): {4: [0.0, 0.0], 6: [0.0, 0.0]}}, ("policy",))
    table = summary_table(runs, studies.STUDIES["policies"])
    sizing = fleet_sizing(runs, table, ["policy"])
    assert saving_text(sizing, 0.01) == (
        "So the paper's rule does not reach it up to 6 robots, greedy does with 4, beyond the "
        "replicate spread (the replicates' smallest fleets do not overlap).")
    assert saving_text(sizing[sizing.policy == "paper"], 0.01) == ""
    never = fleet_sizing(runs.assign(lost_ratio=0.5), table.assign(g_e=0.5), ["policy"])
    assert saving_text(never, 0.01) == "No policy reaches it up to 6 robots."


# -- failures ---------------------------------------------------------------------------------------
def failure_counts(row):
    return {"failures": row["failure_rate"] * row["n_robots"] / 8 + row["replicate"],
            "items_dropped": row["failure_rate"] / 4, "robots_failed": 1.0}


@pytest.fixture
def failures(tmp_path):
    curves = {("stop", 0.0): {8: [0.02, 0.04], 16: [0.0, 0.0]},
              ("stop", 8.0): {8: [0.20, 0.30], 16: [0.10, 0.14]},
              ("remove", 0.0): {8: [0.02, 0.04], 16: [0.0, 0.0]},
              ("remove", 8.0): {8: [0.10, 0.20], 16: [0.0, 0.02]}}
    runs = make_runs(curves, ("failure_mode", "failure_rate"), failure_counts)
    return write_study("failures", folder_of(tmp_path, runs, {"repair_time": 0.0})), tmp_path


def test_failures_table(failures):
    result, folder = failures
    table = pd.read_csv(folder / "summary.csv")
    assert list(table.columns[:8]) == ["failure_mode", "n_robots", "failure_rate", "g_e", "median",
                                       "min", "max", "replicates"]
    assert table["failure_mode"].tolist()[:4] == ["stop"] * 4  # the model's order: stop, remove
    row = table[(table.failure_mode == "stop") & (table.n_robots == 16) & (table.failure_rate == 8)]
    assert row[["g_e", "failures_mean", "items_dropped_mean"]].iloc[0].tolist() \
        == pytest.approx([0.12, 16.5, 2.0])
    assert row["failures_expected"].iloc[0] == pytest.approx(16 * (1 - math.exp(-8 / 6)))


def test_failures_answer_in_numbers(failures):
    result, folder = failures
    answer = result["answer"]
    assert answer.startswith("**What if robots break?** At 16 robots g_e goes from 0.00 % with no "
                             "failures to 12.00 % at 8 failures per robot-hour when a failed robot "
                             "stops where it is (beyond the replicate spread: min–max 0.00–0.00 % "
                             "against 10.00–14.00 %), and to 1.00 % when it is removed (within the "
                             "replicate spread: the min–max ranges overlap).")
    expected = 16 * (1 - math.exp(-8 / 6))
    assert f"stop: 16.5 failures per run ({expected:.1f} expected), 2.0 carried items dropped" in answer
    assert "stop and remove differ by more than the replicate spread" in answer
    assert "stop: 8 robots 25.00 %, 16 robots 12.00 %; remove: 8 robots 15.00 %, 16 robots 1.00 %" \
        in answer
    assert answer in (folder / "summary.md").read_text()


# -- capacity ---------------------------------------------------------------------------------------
@pytest.fixture
def capacity(tmp_path):
    curves = {(4.0, 0.05): {2: [0.3, 0.2], 4: [0.0, 0.02], 8: [0.0, 0.0]},
              (4.0, 0.08): {2: [0.5, 0.4], 4: [0.04, 0.06], 8: [0.0, 0.0]},
              (2.0, 0.05): {2: [0.6, 0.6], 4: [0.04, 0.04], 8: [0.1, 0.2]},
              (2.0, 0.08): {2: [0.7, 0.7], 4: [0.3, 0.3], 8: [0.2, 0.3]}}
    runs = make_runs(curves, ("arrival_mean", "belt_speed"))
    return write_study("capacity", folder_of(tmp_path, runs, {"arrival_process": "poisson"})), \
        tmp_path


def test_capacity_sizing_table(capacity):
    result, folder = capacity
    sizing = pd.read_csv(folder / "fleet_sizing.csv")
    assert sizing[["arrival_mean", "items_per_minute", "belt_speed"]].values.tolist() == \
        [[2.0, 30.0, 0.05], [2.0, 30.0, 0.08], [4.0, 15.0, 0.05], [4.0, 15.0, 0.08]]
    nan = float("nan")
    assert sizing["n_1pct"].tolist() == pytest.approx([nan, nan, 4, 8], nan_ok=True)
    assert sizing["n_5pct"].tolist() == pytest.approx([4, nan, 4, 4], nan_ok=True)
    assert sizing.loc[0, "above_again_5pct"] == 8  # 4 %, then 15 % at 8 robots
    assert sizing.loc[2, ["rep_min_1pct", "rep_max_1pct"]].tolist() == [4, 8]
    assert sizing.loc[3, ["rep_min_5pct", "rep_max_5pct", "unreached_5pct"]].tolist() == [4, 8, 0]
    assert sizing.loc[1, "unreached_1pct"] == 2


def test_capacity_answer_in_numbers(capacity):
    result, folder = capacity
    answer = result["answer"]
    assert answer.startswith("**How many robots for my belt?** With Poisson arrivals, the smallest "
                             "fleet:\n- g_e ≤ 1 %: 15 items/min: 4 robots at 0.05 L/s (replicates "
                             "4–8), 8 robots at 0.08 L/s (replicates 8); 30 items/min: none up to "
                             "8 at 0.05 L/s, none up to 8 at 0.08 L/s.")
    assert "- g_e ≤ 5 %: 15 items/min: 4 robots at 0.05 L/s (replicates 4), 4 robots at 0.08 L/s " \
           "(replicates 4–8); 30 items/min: 4 robots at 0.05 L/s (replicates 4), none up to 8 " \
           "at 0.08 L/s." in answer
    assert answer.endswith("\n\nWhere the belt speeds need different fleets for 1 %, the "
                           "difference is within the replicate spread (15 items/min). Larger "
                           "fleets go over 5 % again: at 30 items/min from 8 robots (0.05 L/s). "
                           "Where the belt speeds need different fleets for 5 %, the difference "
                           "is beyond the replicate spread (30 items/min).")
    text = (folder / "summary.md").read_text()
    assert "| 2 | 30 | 0.05 | none up to 8 | none up to 8 |  | 4 | 4 | 8 |" in text


def test_replicates_that_reach_the_threshold_before_the_mean_curve(tmp_path):
    """Each replicate's curve goes under 1 % early and over it again, so the mean curve reaches 1 %
    only at 8 robots, after every replicate's smallest fleet (2 and 4): the table says so and the
    figure is still drawn (its bar spans the replicates' fleets up to the mean curve's)."""
    runs = make_runs({(4.0, 0.05): {2: [0.0, 0.3], 4: [0.3, 0.0], 8: [0.0, 0.0]}},
                     ("arrival_mean", "belt_speed"))
    result = write_study("capacity", folder_of(tmp_path, runs))
    row = result["sizing"].iloc[0]
    assert (row["n_1pct"], row["rep_min_1pct"], row["rep_max_1pct"]) == (8, 2, 4)
    assert "15 items/min: 8 robots at 0.05 L/s (replicates 2–4)" in result["answer"]
    assert (tmp_path / "study_capacity.png").stat().st_size > 1000


def test_the_command_offers_every_study():
    from cli.main import build_parser

    parser = build_parser()
    for name in studies.STUDIES:
        assert parser.parse_args(["study", name]).study == name


def test_the_study_names_are_read_without_the_analysis():
    """The command line builds its options from STUDY_NAMES: importing the package and reading
    them loads no pandas, matplotlib or seaborn."""
    code = ("import sys; from analysis.studies import STUDY_NAMES; print(STUDY_NAMES, "
            "[m for m in ('pandas', 'matplotlib', 'seaborn') if m in sys.modules])")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "('policies', 'failures', 'capacity', 'camera') []"


def test_the_package_offers_its_names_from_their_modules():
    assert studies.STUDY_NAMES == tuple(studies.STUDIES)
    for name in studies.__all__:
        assert getattr(studies, name) is not None, name
    assert studies.write_study is write_study and "write_study" in dir(studies)
    with pytest.raises(AttributeError, match="no attribute 'bogus'"):
        studies.bogus  # noqa: B018


def test_the_shipped_study_files():
    from importlib.resources import files

    from batch.experiment import Experiment

    sizes = {}
    for name in studies.STUDIES:
        for suffix in ("", "_quick"):
            path = files("batch") / "experiments" / "studies" / f"{name}{suffix}.toml"
            exp = Experiment.from_toml(path)
            assert exp.name == f"study_{name}{suffix}"
            assert set(studies.STUDIES[name].columns) <= {*exp.varied, *exp.fixed}
            sizes[name + suffix] = (len(exp.runs()), exp.duration)
    # the policies study's two loads: Table 1's arrivals and twice as busy at the same CV
    design = Experiment.from_toml(files("batch") / "experiments" / "studies" / "policies.toml").design
    assert design == [{"arrival_mean": 4.0, "arrival_sd": 2.0}, {"arrival_mean": 2.0, "arrival_sd": 1.0}]
    assert sizes == {"policies": (672, 600), "failures": (200, 600), "capacity": (680, 600),
                     "camera": (200, 600),
                     "policies_quick": (24, 120), "failures_quick": (8, 120),
                     "capacity_quick": (16, 120), "camera_quick": (12, 120)}


# -- the command end to end -------------------------------------------------------------------------
_QUICK = {}


def quick_study(name: str, tmp_path_factory):
    """``fleet study NAME --quick`` run once per test session: (name, results folder, result)."""
    if name not in _QUICK:
        out = tmp_path_factory.mktemp(name) / "out"
        res = fleet("study", name, "--quick", "--out", str(out), "--no-progress")
        assert res.returncode == 0, res.stderr
        _QUICK[name] = (name, out, res)
    return _QUICK[name]


@pytest.fixture(params=list(studies.STUDIES))
def quick(request, tmp_path_factory):
    return quick_study(request.param, tmp_path_factory)


def test_a_quick_study_end_to_end(quick):
    name, out, res = quick
    study = studies.STUDIES[name]
    for f in ("runs.parquet", "summary.csv", "summary.md", f"study_{name}.png", f"study_{name}.svg"):
        assert (out / f).exists(), f
    runs = pd.read_parquet(out / "runs.parquet")
    table = pd.read_csv(out / "summary.csv")
    columns = [c for c in study.columns if c in runs]  # (the columns the runs vary)
    expect = runs.groupby(columns)["lost_ratio"].agg(mean_="mean", min_="min", max_="max",
                                                      size_="size").reset_index()
    got = table.merge(expect, on=columns)
    assert len(got) == len(table) == len(expect)
    for ours, theirs in (("g_e", "mean_"), ("min", "min_"), ("max", "max_")):
        assert got[ours].tolist() == pytest.approx(got[theirs].tolist(), abs=1e-12)
    assert (got["replicates"] == got["size_"]).all()
    text = (out / "summary.md").read_text()
    answer = res.stdout.split("\nsummary: ")[0]
    assert answer in text and f"summary: {out / 'summary.md'}" in res.stdout
    for number in _numbers_said(name, runs):
        assert number in answer, number


def _numbers_said(name: str, runs: pd.DataFrame) -> list[str]:
    """Numbers the answer must say, recomputed here from runs.parquet."""
    ge = lambda part: f"{100 * part['lost_ratio'].mean():.2f} %"  # noqa: E731
    if name == "policies":  # per load: g_e of each policy at 16 robots
        said = []
        for gap, rate in ((4.0, "15"), (2.0, "30")):
            at = runs[(runs.arrival_mean == gap) & (runs.n_robots == 16)]
            said.append(f"At {rate} items per minute and 16 robots g_e is "
                        + ", ".join(f"{ge(at[at.policy == p])} with {p} (min–max "
                                    f"{100 * at[at.policy == p]['lost_ratio'].min():.2f}–"
                                    f"{100 * at[at.policy == p]['lost_ratio'].max():.2f} %)"
                                    for p in ("paper", "greedy")) + " and "
                        + f"{ge(at[at.policy == 'assignment'])} with assignment")
        return said
    if name == "failures":
        at16 = runs[runs.n_robots == 16]
        said = [f"from {ge(at16[at16.failure_rate == 0])} with no failures",
                f"to {ge(at16[at16.failure_rate == 8])} at 8 failures per robot-hour"]
        if "failures" in runs:
            said.append(f"{at16[at16.failure_rate == 8]['failures'].mean():.1f} failures per run")
        return said
    if name == "camera":  # at 16 robots: the ideal camera, and noise of 0.01 L without margin
        at16 = runs[runs.n_robots == 16]
        ideal = at16[(at16.camera_noise == 0) & (at16.camera_latency == 0)
                     & (at16.camera_drop == 0) & (at16.camera_every == 1)]
        noisy = at16[(at16.camera_noise == 0.01) & (at16.grip_margin == 0)]
        return [f"At 16 robots the ideal camera loses {ge(ideal)}",
                f"Noise: {ge(noisy)} at σ = 0.01 L"]
    said = []
    for gap, rate in ((4.0, "15"), (2.0, "30")):
        curve = runs[runs.arrival_mean == gap].groupby("n_robots")["lost_ratio"].mean()
        fits = curve[curve <= 0.01 + 1e-9]
        need = f"{fits.index[0]} robots" if len(fits) else "none up to 16"
        said.append(f"{rate} items/min: {need} at 0.05 L/s")
    return [said[0], said[1]]


def test_ctrl_c_keeps_the_finished_runs_and_the_same_command_resumes(tmp_path, tmp_path_factory):
    """Interrupted after two runs (one process, so the rest are still to run): exit 130, the runs
    kept; the same command finishes the study, with the tables of the uninterrupted one."""
    _, done_once, _ = quick_study("capacity", tmp_path_factory)
    out = tmp_path / "o"
    args = ["study", "capacity", "--quick", "--out", str(out), "--no-progress", "--processes", "1"]
    proc = subprocess.Popen([FLEET, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    parts = out / "parts"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(parts.glob("run-*.json"))) < 2:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal sends to the whole group
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err, err
    done = len(list(parts.glob("run-*.json")))
    assert 2 <= done < 16 and f"interrupted after {done} of 16 runs" in err
    assert "run the same command again to resume" in err and not (out / "summary.md").exists()
    res = fleet(*args)
    assert res.returncode == 0, res.stderr
    pd.testing.assert_frame_equal(pd.read_csv(done_once / "summary.csv"),
                                  pd.read_csv(out / "summary.csv"))
    assert (done_once / "fleet_sizing.csv").read_text() == (out / "fleet_sizing.csv").read_text()


def test_the_same_study_on_a_dask_cluster(tmp_path, tmp_path_factory):
    _, local, _ = quick_study("failures", tmp_path_factory)
    res = fleet("study", "failures", "--quick", "--out", str(tmp_path / "dask"), "--no-progress",
                "--scheduler", "local", "--processes", "2")
    assert res.returncode == 0, res.stderr
    pd.testing.assert_frame_equal(pd.read_parquet(local / "runs.parquet"),
                                  pd.read_parquet(tmp_path / "dask" / "runs.parquet"))
    assert (local / "summary.csv").read_text() == (tmp_path / "dask" / "summary.csv").read_text()


# -- bad input ---------------------------------------------------------------------------------------
def test_an_unknown_study_is_one_line_exit_2():
    res = fleet("study", "bogus")
    assert res.returncode == 2 and "invalid choice: 'bogus'" in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr


def test_an_out_that_is_a_file(tmp_path, capsys):
    from cli.main import main

    (tmp_path / "f").write_text("x")
    assert main(["study", "capacity", "--quick", "--out", str(tmp_path / "f")]) == 2
    err = capsys.readouterr().err
    assert "is a file, not a folder" in err and len(err.strip().splitlines()) == 1
    assert (tmp_path / "f").read_text() == "x"


@pytest.mark.parametrize("args, message", [
    (["study"], "the following arguments are required: NAME"),
    (["study", "policies", "--processes", "0"], "--processes 0: must be at least 1"),
    (["study", "policies", "--scheduler", "bogus"], "--scheduler 'bogus'"),
    (["study", "policies", "--quick", "--bogus"], "unrecognized arguments: --bogus"),
])
def test_bad_options_are_one_line_exit_2(args, message, capsys, tmp_path):
    from cli.main import main

    assert main([*args, *(["--out", str(tmp_path / "o")] if len(args) > 2 else [])]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o" / "parts").exists()


def test_a_folder_that_is_not_a_study(tmp_path):
    with pytest.raises(studies.StudyError, match="no such study"):
        write_study("bogus", tmp_path)
    with pytest.raises(ReportError, match="not a results folder"):
        write_study("policies", tmp_path)


def test_the_failures_figure_has_a_panel_for_each_way_of_failing(failures):
    import matplotlib.pyplot as plt

    from analysis.studies.failures import PANEL_TITLES, failures_figure

    _, folder = failures
    fig = failures_figure(pd.read_csv(folder / "summary.csv"))
    assert [ax.get_title() for ax in fig.axes] == [PANEL_TITLES["stop"], PANEL_TITLES["remove"]]
    plt.close(fig)


def test_the_camera_table_names_each_configuration():
    from analysis.studies.camera import camera_markdown

    rows = [("ideal", 0.0), ("noise", 0.0025), ("noise, grip margin 2σ", 0.005), ("latency", 4.0),
            ("drops", 0.5), ("frame interval", 20.0), ("mixed", 1.0)]
    table = pd.DataFrame({"n_robots": 16, "factor": [f for f, _ in rows],
                          "level": [lv for _, lv in rows], "replicates": 3, "g_e": 0.01,
                          "median": 0.01, "min": 0.0, "max": 0.02})
    cameras = [line.split("|")[2].strip() for line in camera_markdown(table).splitlines()[2:]]
    assert cameras == ["ideal", "noise σ = 0.0025 L", "noise σ = 0.005 L (margin 0.01 L)",
                       "latency 4 steps", "drops 50 %", "frame interval every 20 steps", "mixed"]
