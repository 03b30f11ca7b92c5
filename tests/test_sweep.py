"""Sweeps end to end through the CLI: tidy rows, determinism, processes, Ctrl-C and resume (a real
kill at random moments and its resume: test_reliability.py)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from analysis.metrics import global_evaluation
from batch.config import ConfigError
from batch.experiment import Experiment, parse_range, parse_robots

FLEET = str(Path(sys.executable).parent / "fleet")
REQUIRED = ["n_robots", "replicate", "seed", "corridor_rule", "items_total", "items_collected",
            "items_lost", "lost_ratio"]


def fleet(*args, **kw):
    return subprocess.run([FLEET, *args], capture_output=True, text=True, timeout=600, **kw)


def sweep(out, *extra, processes=2):
    res = fleet("sweep", "--robots", "4,8", "--replicates", "2", "--rule", "both",
                "--duration", "40", "--out", str(out), "--processes", str(processes),
                "--no-progress", *extra)
    assert res.returncode == 0, res.stderr
    return pd.read_parquet(out / "runs.parquet")


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """The small sweep in two processes and in one ({processes: (folder, rows)}), each run once
    for the tests of this file that read it or run it again."""
    base = tmp_path_factory.mktemp("swept")
    return {p: (base / f"p{p}", sweep(base / f"p{p}", processes=p)) for p in (2, 1)}


def test_small_sweep_rows_columns_seeds(swept):
    folder, runs = swept[2]
    assert len(runs) == 2 * 2 * 2
    assert set(REQUIRED) <= set(runs.columns)
    assert not runs.duplicated(["n_robots", "corridor_rule", "replicate"]).any()
    assert sorted(runs["seed"].unique()) == [1, 2]
    assert (runs["seed"] == runs["replicate"] + 1).all()
    assert list(runs["run_id"]) == list(range(8))
    assert (runs["items_total"] == runs["items_collected"] + runs["items_lost"]
            + runs["items_in_flight"]).all()
    assert (runs["duration_s"] == 40.0).all() and (runs["steps"] == 800).all()
    csv = pd.read_csv(folder / "runs.csv")
    pd.testing.assert_frame_equal(csv, runs, check_dtype=False)


def test_same_sweep_twice_and_one_or_two_processes_give_identical_rows(tmp_path, swept):
    a = swept[2][1]
    b = sweep(tmp_path / "b", processes=2)
    c = swept[1][1]
    pd.testing.assert_frame_equal(a, b)
    pd.testing.assert_frame_equal(a, c)


def test_a_run_of_the_sweep_equals_fleet_run_with_its_seed(swept):
    runs = swept[1][1]
    row = runs[(runs["n_robots"] == 8) & (~runs["corridor_rule"]) & (runs["replicate"] == 1)].iloc[0]
    one = json.loads(fleet("run", "--robots", "8", "--no-corridor-rule", "--duration", "40",
                           "--seed", str(row["seed"]), "--json").stdout)
    for key in ("items_total", "items_collected", "items_lost", "lost_ratio"):
        assert one[key] == row[key]


def test_rerunning_a_complete_sweep_runs_nothing(swept):
    folder, runs = swept[2]
    parts = sorted((folder / "parts").iterdir())
    mtimes = [p.stat().st_mtime_ns for p in parts]
    pd.testing.assert_frame_equal(sweep(folder), runs)
    assert [p.stat().st_mtime_ns for p in parts] == mtimes


def test_series_table(tmp_path):
    res = fleet("sweep", "--robots", "4", "--replicates", "2", "--duration", "10",
                "--series", "lost_ratio,robots_s1", "--out", str(tmp_path / "s"), "--no-progress")
    assert res.returncode == 0, res.stderr
    series = pd.read_parquet(tmp_path / "s" / "series.parquet")
    assert list(series.columns) == ["run_id", "step", "time_s", "lost_ratio", "robots_s1"]
    assert sorted(series["run_id"].unique()) == [0, 1]
    assert series.groupby("run_id").size().eq(11).all()  # t = 0, 1, ..., 10 s


def test_config_file_sweeps_any_parameter(tmp_path):
    cfg = tmp_path / "exp.toml"
    cfg.write_text('name = "belt"\nreplicates = 1\nseed = 5\nduration = 20\n'
                   '[fixed]\nn_robots = 6\n[sweep]\nbelt_speed = "0.04:0.08:0.02"\n')
    res = fleet("sweep", "--config", str(cfg), "--out", str(tmp_path / "o"), "--no-progress")
    assert res.returncode == 0, res.stderr
    runs = pd.read_parquet(tmp_path / "o" / "runs.parquet")
    assert list(runs["belt_speed"]) == [0.04, 0.06, 0.08]
    assert (runs["n_robots"] == 6).all() and (runs["seed"] == 5).all()


@pytest.mark.parametrize("args, message", [
    (["--robots", "4:2"], "stop must not be below start"),
    (["--robots", "4,x"], "expected whole numbers"),
    (["--robots", "4:10:0"], "step must be a finite number > 0"),
    (["--robots", "0,4"], "n_robots = 0: must be >= 1"),
    (["--replicates", "0"], "replicates = 0: must be a whole number >= 1"),
    (["--rule", "maybe"], "invalid choice: 'maybe'"),
    (["--set", "n_robot=3"], "did you mean 'n_robots'"),
    (["--processes", "0"], "--processes 0: must be at least 1"),
    (["--series", "speed"], "series variable 'speed' is not a model variable"),
    (["--robots", "4:100000000:1"], "99,999,997 values; at most 1,000,000"),
    (["--replicates", "600000", "--rule", "both"],
     "1,200,000 runs (configurations x replicates); at most 1,000,000"),
])
def test_bad_sweep_input(tmp_path, args, message):
    res = fleet("sweep", "--out", str(tmp_path / "o"), "--duration", "5", *args)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert message in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()  # nothing was started


def test_resuming_into_a_folder_of_another_experiment_is_refused(tmp_path, swept):
    folder = swept[2][0]
    res = fleet("sweep", "--robots", "4", "--replicates", "1", "--duration", "40",
                "--out", str(folder))
    assert res.returncode == 2 and "holds results of a different experiment" in res.stderr
    assert len(list((folder / "parts").iterdir())) == 8  # untouched
    (tmp_path / "f").write_text("x")
    res = fleet("sweep", "--robots", "4", "--duration", "5", "--out", str(tmp_path / "f"))
    assert res.returncode == 2 and "is a file" in res.stderr


def test_experiment_files_are_checked_before_running(tmp_path):
    cases = [
        ('colour = "red"\n', "unknown key 'colour'"),
        ('[sweep]\nn_robot = [1, 2]\n', "did you mean 'n_robots'"),
        ('[sweep]\nn_robots = []\n', "sweep of 'n_robots' is empty"),
        ('[sweep]\nbelt_speed = "a:b"\n', "must be numbers"),
        ('[fixed]\nn_robots = 4\n[sweep]\nn_robots = [4]\n', "both fixed and swept"),
        ('[fixed]\nr_ea = -1\n', "r_ea = -1: must be > 0"),
        ('replicates = 2.5\n', "replicates = 2.5"),
        ('[sweep\n', "not valid TOML"),
    ]
    for text, message in cases:
        path = tmp_path / "e.toml"
        path.write_text(text)
        with pytest.raises(ConfigError, match=message.replace("[", r"\[")):
            Experiment.from_toml(path)


def test_ranges():
    assert parse_robots("4:34:2") == list(range(4, 35, 2))
    assert parse_robots("4,8,16") == [4, 8, 16]
    assert parse_range("x", "0.1:0.3:0.1") == [0.1, 0.2, 0.3]


def test_global_evaluation_on_a_hand_made_table():
    runs = pd.DataFrame({
        "n_robots": [4, 4, 4, 16, 16, 16],
        "corridor_rule": [True] * 6,
        "lost_ratio": [0.3, 0.1, 0.2, 0.0, 0.03, 0.0],
        "items_total": [100] * 6,
    })
    t = global_evaluation(runs).set_index("n_robots")
    assert t.loc[4, "g_e"] == pytest.approx(0.2)  # Eq. 9: (0.3 + 0.1 + 0.2) / 3
    assert t.loc[16, "g_e"] == pytest.approx(0.01)
    assert t.loc[4, "median"] == pytest.approx(0.2)
    assert (t.loc[4, "min"], t.loc[4, "max"]) == (0.1, 0.3)
    assert t.loc[4, "q1"] == pytest.approx(0.15) and t.loc[4, "q3"] == pytest.approx(0.25)
    assert t.loc[16, "replicates"] == 3


def test_ctrl_c_stops_cleanly_says_how_far_and_the_sweep_resumes(tmp_path):
    args = ["sweep", "--robots", "6,10", "--replicates", "4", "--rule", "both", "--duration",
            "300", "--processes", "2", "--no-progress", "--out", str(tmp_path / "o")]
    proc = subprocess.Popen([FLEET, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    parts = tmp_path / "o" / "parts"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(parts.glob("run-*.json"))) < 2:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal sends to the whole group
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert "Traceback" not in err
    assert "interrupted after" in err and "run the same command again to resume" in err
    done = len(list(parts.glob("run-*.json")))
    assert 2 <= done < 16 and f"after {done} of 16 runs" in err
    res = fleet(*args)
    assert res.returncode == 0, res.stderr
    assert len(pd.read_parquet(tmp_path / "o" / "runs.parquet")) == 16


def test_results_files_get_the_usual_permissions(tmp_path):
    from model.files import atomic_write_text

    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "a.txt", "x")
    finally:
        os.umask(old)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o644


def test_a_ctrl_c_that_a_library_swallows_still_stops_the_sweep(tmp_path, monkeypatch):
    """Code that catches KeyboardInterrupt (as Dask's client may, in the main thread) must not
    make a sweep carry on as if Ctrl-C had not been pressed."""
    import batch.sweep as sweep_module

    real = sweep_module.run_safely
    calls = []

    def swallowing(spec):
        calls.append(spec.run_id)
        if len(calls) == 2:
            try:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(1)  # (the handler runs here and raises)
            except KeyboardInterrupt:
                pass  # swallowed
        return real(spec)

    monkeypatch.setattr(sweep_module, "run_safely", swallowing)
    before = signal.getsignal(signal.SIGINT)  # (an xdist worker ignores SIGINT)
    exp = Experiment(name="swallow", sweep={"n_robots": [4, 6, 8]}, duration=5.0)
    with pytest.raises(sweep_module.SweepInterrupted) as stop:
        sweep_module.run_experiment(exp, tmp_path / "o", processes=1, progress=False)
    assert stop.value.done == len(list((tmp_path / "o" / "parts").glob("run-*.json")))
    assert signal.getsignal(signal.SIGINT) is before  # the handler given back
