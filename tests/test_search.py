"""The calibration search (``fleet calibrate``): its file, how one round's box follows from the last,
and a small search end to end through the CLI (rounds, files, resume, bad input)."""

import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from analysis.calibration import hold_shares, rank, search_order
from batch.config import ConfigError
from batch.search import next_box, read_search
from cli.main import main

FLEET = str(Path(sys.executable).parent / "fleet")

SEARCH = """name = "tiny_search"
replicates = 1
seed = 3
duration = 20
[sweep]
n_robots = [4, 16, 24, 30, 32]
corridor_rule = [false, true]
[lhs]
points = 3
seed = 5
motion_noise = [0.2, 0.5]
k1 = [1.0, 1.2]
[search]
rounds = 2
keep = 2
pad = 0.1
draws = 4
"""


def write(tmp_path, text=SEARCH, name="search.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# -- the box of the next round --------------------------------------------------------------------
def test_next_box_spans_the_best_candidates_widened_and_kept_in_the_box():
    box = {"a": [0.0, 1.0], "b": [10.0, 20.0]}
    best = [{"a": 0.4, "b": 19.5}, {"a": 0.6, "b": 12.0}]
    out = next_box(box, best, 0.1)
    # a: [0.4 - 0.1, 0.6 + 0.1]; b: [12 - 1, 19.5 + 1 -> 20 (the box's edge)]
    assert out["a"] == pytest.approx([0.3, 0.7])
    assert out["b"] == pytest.approx([11.0, 20.0])


def test_next_box_of_one_candidate_at_the_edge_keeps_a_width():
    out = next_box({"a": [0.0, 2.0]}, [{"a": 0.0}], 0.25)
    assert out["a"] == pytest.approx([0.0, 0.5])


def test_next_box_needs_a_candidate():
    with pytest.raises(ValueError):
        next_box({"a": [0.0, 1.0]}, [], 0.1)


def test_the_search_order_puts_more_findings_first_then_the_smaller_shortfall():
    ranked = pd.DataFrame({"held": [1, 2, 2, 1], "shortfall": [0.0, -0.3, -0.1, -0.05],
                           "margin4": [0.0, 0.1, -0.2, 0.3], "name": ["w", "x", "y", "z"]})
    assert search_order(ranked)["name"].tolist() == ["y", "x", "w", "z"]


def test_with_hold_shares_the_search_order_puts_all_four_most_often_first():
    ranked = pd.DataFrame({"held": [4, 3, 3, 2], "shortfall": [0.0, -0.01, -0.2, -0.5],
                           "margin4": [0.0] * 4, "p1": [1.0, 1.0, 1.0, 1.0],
                           "p2": [1.0, 1.0, 1.0, 1.0], "p3": [0.5, 0.9, 0.7, 0.9],
                           "p4": [0.5, 0.9, 0.9, 0.2], "p_all": [0.3, 0.8, 0.6, 0.2],
                           "name": ["lucky", "robust", "second", "far"]})
    out = search_order(ranked)
    assert out["name"].tolist() == ["robust", "second", "lucky", "far"]
    assert out["p_sum"].tolist() == pytest.approx([3.8, 3.6, 3.0, 3.1])
    tie = ranked.assign(p_all=0.0)  # then the most findings expected to hold
    assert search_order(tie)["name"].tolist() == ["robust", "second", "far", "lucky"]


def crowded_runs(collapses: int) -> pd.DataFrame:
    """15 replicates at each size, both rules: every finding holds; without the rule at 30 robots
    ``collapses`` runs lose 40 % (finding 4 rests on them)."""
    ge = {4: 0.3, 16: 0.0, 24: 0.0, 30: 0.0, 32: 0.05, 34: 0.1}
    rows = []
    for n, g in ge.items():
        for rule in (False, True):
            for r in range(15):
                lost = 0.4 if not rule and n == 30 and r < collapses else g
                rows.append((n, rule, lost, 0))
    return pd.DataFrame(rows, columns=["n_robots", "corridor_rule", "lost_ratio",
                                       "corridor_incursions"])


def test_hold_shares_say_how_often_a_finding_holds_when_the_replicates_are_redrawn():
    robust, lucky = crowded_runs(8), crowded_runs(1)
    assert rank(robust, [])[["f1", "f2", "f3", "f4"]].iloc[0].tolist() == [True] * 4
    assert rank(lucky, [])[["f1", "f2", "f3", "f4"]].iloc[0].tolist() == [True] * 4
    assert hold_shares(robust, 50) == {"p1": 1.0, "p2": 1.0, "p3": 1.0, "p4": 1.0, "p_all": 1.0}
    # one collapse in 15: a resample draws it at least once with probability 1 - (14/15)^15 = 0.645
    shares = hold_shares(lucky, 200)
    assert shares["p4"] == pytest.approx(1 - (14 / 15) ** 15, abs=0.11)  # (3.3 binomial sd)
    assert shares["p_all"] == shares["p4"] and shares["p1"] == shares["p3"] == 1.0
    # seeded: the same runs give the same shares (here through rank), another seed others
    assert rank(lucky, [], draws=200)[list(shares)].iloc[0].to_dict() == shares
    assert hold_shares(lucky, 200, seed=1) != shares


# -- the file -------------------------------------------------------------------------------------
def test_a_search_file_gives_each_round_its_box_seed_and_name(tmp_path):
    search = read_search(write(tmp_path))
    assert (search.rounds, search.keep, search.pad, search.draws) == (2, 2, 0.1, 4)
    assert search.box == {"motion_noise": [0.2, 0.5], "k1": [1.0, 1.2]}
    second = search.round_experiment(2, {"motion_noise": [0.3, 0.4], "k1": [1.05, 1.1]})
    assert second.name == "tiny_search-round-2"
    assert second.lhs["seed"] == 6
    assert second.lhs["ranges"] == {"motion_noise": [0.3, 0.4], "k1": [1.05, 1.1]}
    assert search.experiment.lhs["ranges"]["k1"] == [1.0, 1.2]  # the first round's is kept


@pytest.mark.parametrize("change, message", [
    (("[search]\nrounds = 2\nkeep = 2\npad = 0.1\n", ""), "no [search] table"),
    (("rounds = 2", "rounds = 0"), "rounds = 0: must be a whole number of at least 1"),
    (("keep = 2", "keep = 4"), "keep = 4 is more than the 3 points"),
    (("pad = 0.1", "pad = 0"), "pad = 0: must be a number in (0, 1]"),
    (("draws = 4", "draws = -1"), "draws = -1: must be a whole number of at least 0"),
    (("draws = 4", "draws = 2.5"), "draws = 2.5: must be a whole number of at least 0"),
    (("pad = 0.1", "pad = 0.1\nsteps = 3"), "unknown key 'steps'"),
    (("k1 = [1.0, 1.2]", "k1 = [1.0, 1.2]\nbelts = [1, 3]"), "belts is a whole number"),
    (("k1 = [1.0, 1.2]", "k1 = [1.3, 1.2]"), "expected finite low < high"),
])
def test_bad_search_files_are_one_clear_error(tmp_path, change, message):
    with pytest.raises(ConfigError) as err:
        read_search(write(tmp_path, SEARCH.replace(*change)))
    assert message in str(err.value)


def test_a_search_without_a_box_is_refused(tmp_path):
    text = SEARCH.replace("[lhs]\npoints = 3\nseed = 5\nmotion_noise = [0.2, 0.5]\n"
                          "k1 = [1.0, 1.2]\n", "")
    with pytest.raises(ConfigError, match="no \\[lhs\\] table"):
        read_search(write(tmp_path, text))


# -- end to end -----------------------------------------------------------------------------------
def calibrate(*args):
    return subprocess.run([FLEET, "calibrate", *args], capture_output=True, text=True, timeout=600)


def test_fleet_calibrate_runs_its_rounds_each_in_the_box_the_last_one_chose(tmp_path, capsys):
    """The command in this process (its runs in one process too; the command line itself, exit
    status and errors, is the next test's)."""
    out = tmp_path / "out"
    argv = ["calibrate", "--config", str(write(tmp_path)), "--out", str(out), "--processes", "1",
            "--no-progress"]
    assert main(argv) == 0
    stdout = capsys.readouterr().out
    every = pd.read_csv(out / "candidates.csv")
    assert sorted(every["round"].unique()) == [1, 2]
    assert len(every) == 6  # 3 candidates a round
    first = pd.read_parquet(out / "round-1" / "runs.parquet")
    second = pd.read_parquet(out / "round-2" / "runs.parquet")
    assert len(first) == len(second) == 3 * 5 * 2
    # round 2's box: round 1's two nearest candidates, widened by a tenth of the box
    ranked = every[every["round"] == 1].reset_index(drop=True)
    box = next_box({"motion_noise": [0.2, 0.5], "k1": [1.0, 1.2]},
                   ranked.head(2)[["motion_noise", "k1"]].to_dict("records"), 0.1)
    for name, (lo, hi) in box.items():
        assert second[name].between(lo, hi).all()
        assert second[name].max() - second[name].min() <= hi - lo
    assert every.equals(search_order(every))  # nearest first
    text = (out / "search.md").read_text()
    assert "## Round 1: 30 runs" in text and "## Round 2: 30 runs" in text
    assert "## Nearest candidate" in text
    first = every.iloc[0]
    held = ", ".join(str(k) for k in (1, 2, 3, 4) if first[f"f{k}"] is True or first[f"f{k}"] == 1)
    assert f"findings held: {held or 'none'}; shortfall {first['shortfall']:.3f}; all four in " \
        f"{first['p_all']:.0%} of resamples." in text
    assert "p1..p4: the share of 4 bootstrap resamples" in text
    assert every[["p1", "p2", "p3", "p4", "p_all"]].isin([0.0, 1.0]).all().all()  # (1 replicate)
    assert "round 1: 30 runs" in stdout and "round 2: 30 runs" in stdout
    # the same command again finds every run done and writes the same candidates
    parts = sorted((out / "round-2" / "parts").glob("run-*.json"))
    stamps = [p.stat().st_mtime_ns for p in parts]
    assert main(argv) == 0
    assert [p.stat().st_mtime_ns for p in parts] == stamps  # (nothing run again)
    assert pd.read_csv(out / "candidates.csv").equals(every)


@pytest.mark.slow  # (a subprocess)
def test_fleet_calibrate_with_a_bad_file_is_one_line_and_exit_2(tmp_path, capsys):
    res = calibrate("--config", str(write(tmp_path, SEARCH.replace("keep = 2", "keep = 9"))))
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "keep = 9 is more than the 3 points" in res.stderr
    assert "Traceback" not in res.stderr
    assert main(["calibrate", "--config", str(tmp_path / "nowhere.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nowhere.toml: not found" in err
