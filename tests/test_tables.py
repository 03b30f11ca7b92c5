"""The g_e table (Eq. 9 over replicates) from hand-made runs, its markdown exactly, a summary that
says how many runs failed, the Fig. 4c replay's check of the run it replays, and the atomic writes
every results file goes through."""

import json
import os

import pandas as pd
import pytest

import analysis.report as report
from analysis.metrics import global_evaluation, summary_markdown
from model.errors import InputError
from model.files import atomic_write, atomic_write_text


def hand_runs():
    # 16 robots, rule off: lost ratios 0.1, 0.3 (g_e 0.2); rule on: 0.0, 0.02, 0.04 (g_e 0.02)
    return pd.DataFrame({
        "k_a": [50.0] * 5,
        "n_robots": [16] * 5,
        "corridor_rule": [False, False, True, True, True],
        "lost_ratio": [0.1, 0.3, 0.0, 0.02, 0.04],
        "overlap_pairs_mean": [0.5, 1.5, 0.0, 0.0, 0.3],
        "corridor_incursions": [2, 4, 0, 0, 0],
    })


def test_g_e_is_the_mean_of_the_runs_lost_ratios_with_their_spread():
    t = global_evaluation(hand_runs(), by=["k_a", "n_robots", "corridor_rule"])
    off, on = t.iloc[0], t.iloc[1]
    assert (off["replicates"], on["replicates"]) == (2, 3)
    assert off["g_e"] == pytest.approx(0.2) and on["g_e"] == pytest.approx(0.02)
    assert (off["min"], off["max"], on["median"]) == (0.1, 0.3, 0.02)
    assert on["q1"] == pytest.approx(0.01) and on["q3"] == pytest.approx(0.03)
    assert off["overlap_pairs_mean"] == 1.0 and off["corridor_incursions_mean"] == 3.0


def test_the_g_e_table_in_markdown_exactly():
    t = global_evaluation(hand_runs(), by=["k_a", "n_robots", "corridor_rule"])
    assert summary_markdown(t) == (
        "| k_a | robots | rule | replicates | g_e (%) | median (%) | IQR (%) | min–max (%) | "
        "overlapping pairs | s3 corridor entries |\n"
        "|---:|---:|:---:|---:|---:|---:|---:|---:|---:|---:|\n"
        "| 50 | 16 | off | 2 | 20.00 | 20.00 | 15.00–25.00 | 10.00–30.00 | 1.00 | 3.0 |\n"
        "| 50 | 16 | on | 3 | 2.00 | 2.00 | 1.00–3.00 | 0.00–4.00 | 0.10 | 0.0 |\n")


def test_each_varied_parameter_has_its_own_column_before_the_fleet_size():
    runs = hand_runs().assign(belt_speed=0.05)
    md = summary_markdown(global_evaluation(runs, by=["k_a", "belt_speed", "n_robots",
                                                      "corridor_rule"])).splitlines()
    assert md[0].startswith("| k_a | belt_speed | robots | rule | replicates |")
    assert md[1].startswith("|---:|---:|---:|:---:|")
    assert md[2].startswith("| 50 | 0.05 | 16 | off | 2 |")
    assert md[3].startswith("| 50 | 0.05 | 16 | on | 3 |")
    assert len({line.count("|") for line in md}) == 1  # every row has the header's cells


def test_crowding_columns_appear_where_the_runs_have_them():
    runs = hand_runs().assign(speed_ratio_mean=[0.9, 0.7, 1.0, 1.0, 0.4],
                              stalled_share=[0.01, 0.03, 0.0, 0.0, 0.3])
    t = global_evaluation(runs, by=["n_robots", "corridor_rule"])
    assert t["speed_ratio_mean"].tolist() == pytest.approx([0.8, 0.8])
    md = summary_markdown(t).splitlines()
    assert md[0].endswith("s3 corridor entries | speed achieved / commanded | stalled moves (%) |")
    assert md[2].endswith("| 3.0 | 0.80 | 2.0 |") and md[3].endswith("| 0.0 | 0.80 | 10.0 |")


def test_the_summary_says_how_many_runs_failed(tmp_path, monkeypatch):
    runs = hand_runs().drop(columns="k_a")
    runs["run_id"], runs["seed"], runs["duration_s"] = range(5), range(1, 6), 600.0
    runs.to_parquet(tmp_path / "runs.parquet")
    pd.DataFrame({"run_id": [7, 8, 9], "error": ["ValueError: x"] * 3}).to_csv(
        tmp_path / "failed.csv", index=False)
    monkeypatch.setattr(report, "boxplot_figures", lambda runs, folder: [])
    text = report.write_report(tmp_path, fig4c=False)["summary"].read_text(encoding="utf-8")
    assert ("**3 runs failed** and are left out of every figure below; their parameters and "
            "errors are in `failed.csv`.") in text
    (tmp_path / "failed.csv").unlink()
    assert "runs failed" not in report.write_report(tmp_path, fig4c=False)["summary"].read_text()


def test_the_report_writes_the_g_e_table_as_csv_and_replays_fig4c_only_when_asked(tmp_path,
                                                                                   monkeypatch):
    runs = hand_runs().drop(columns="k_a")
    runs["run_id"], runs["seed"], runs["duration_s"] = range(5), range(1, 6), 600.0
    runs.to_parquet(tmp_path / "runs.parquet")
    monkeypatch.setattr(report, "boxplot_figures", lambda runs, folder: [])
    replayed = []
    monkeypatch.setattr(report, "_fig4c", lambda folder, runs: replayed.append(folder) or {})
    out = report.write_report(tmp_path, fig4c=False)
    assert replayed == [] and out["fig4c"] is None
    written = pd.read_csv(tmp_path / "summary.csv")
    assert written["g_e"].tolist() == pytest.approx([0.2, 0.02])
    assert written["replicates"].tolist() == [2, 3]
    assert list(written.columns) == list(out["table"].columns)
    assert report.write_report(tmp_path)["fig4c"] == {} and replayed == [tmp_path]


def test_a_table_without_the_read_outs_shows_them_as_nan_and_an_empty_one_is_refused():
    t = global_evaluation(hand_runs().drop(columns=["overlap_pairs_mean", "corridor_incursions"]),
                          by=["n_robots", "corridor_rule"])
    assert summary_markdown(t).splitlines()[2] == (
        "| 16 | off | 2 | 20.00 | 20.00 | 15.00–25.00 | 10.00–30.00 | nan | nan |")
    with pytest.raises(ValueError, match="^global_evaluation: the results table has no runs$"):
        global_evaluation(hand_runs().iloc[:0])


@pytest.mark.parametrize("seed, n_robots, matches", [(3, 16, True), (4, 16, False),
                                                     (3, 20, False)])
def test_fig4c_replays_only_the_run_that_runs_parquet_names(tmp_path, monkeypatch, seed,
                                                            n_robots, matches):
    """The replayed run's stored parameters must agree with its row: same seed AND same fleet."""
    (tmp_path / "parts").mkdir()
    key = json.dumps({"params": {"n_robots": n_robots}, "seed": seed})
    (tmp_path / "parts" / "run-000005.json").write_text(json.dumps({"key": key}))
    chosen = pd.Series({"run_id": 5, "seed": 3, "n_robots": 16})
    monkeypatch.setattr(report, "pick_run", lambda runs: chosen)
    replayed = []
    monkeypatch.setattr(report, "render_congestion",
                        lambda params, seed, path: replayed.append((params, seed, path)) or {})
    if matches:
        assert report._fig4c(tmp_path, pd.DataFrame())["run_id"] == 5
        assert replayed == [({"n_robots": 16}, 3, tmp_path / "fig4c.png")]
    else:
        with pytest.raises(InputError, match="run 5 does not match runs.parquet"):
            report._fig4c(tmp_path, pd.DataFrame())
        assert replayed == []


def test_an_atomic_write_goes_through_a_hidden_tmp_file_beside_the_target(tmp_path):
    seen = []

    def write(tmp):
        seen.append(os.path.basename(tmp))
        with open(tmp, "w") as fh:
            fh.write("new")

    atomic_write(tmp_path / "runs.csv", write)
    assert (tmp_path / "runs.csv").read_text() == "new"
    # the name the sweep's clean-up and its "not a results folder" check rely on: .NAME.*.tmp
    assert seen[0].startswith(".runs.csv.") and seen[0].endswith(".tmp")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs.csv"]
    atomic_write_text(tmp_path / "summary.md", "é")
    assert (tmp_path / "summary.md").read_text(encoding="utf-8") == "é"


def test_a_write_that_fails_leaves_the_old_file_whole_and_no_tmp_file(tmp_path):
    target = tmp_path / "runs.csv"
    target.write_text("old")

    def broken(tmp):
        with open(tmp, "w") as fh:
            fh.write("half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(target, broken)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["runs.csv"]


def test_the_same_runs_draw_the_same_fig4_and_leave_numpy_alone(tmp_path):
    """The replicates' sideways jitter is seeded: the same table gives the same PNG bytes, and the
    caller's global numpy generator is where it was."""
    import numpy as np

    from analysis.figures import boxplot_figures

    np.random.seed(7)
    expected = np.random.random()
    np.random.seed(7)
    first = {p.name: p.read_bytes() for p in boxplot_figures(hand_runs(), tmp_path)
             if p.suffix == ".png"}
    assert np.random.random() == expected
    second = {p.name: p.read_bytes() for p in boxplot_figures(hand_runs(), tmp_path)
              if p.suffix == ".png"}
    assert first.keys() == {"fig4a.png", "fig4b.png", "fig4ab.png"} and first == second
