"""Experiment files (grid and Latin hypercube) on local processes and on Dask: identical rows, a
Dask worker killed mid-sweep, runs that raise, bad experiment files."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import distributed  # the test extra installs it (upside-down-fleet[dask]): missing is a failure
import pandas as pd
import pytest

from batch.config import ConfigError
from batch.executors import DaskExecutor
from batch.experiment import Experiment

FLEET = str(Path(sys.executable).parent / "fleet")


def fleet(*args, timeout=600):
    return subprocess.run([FLEET, *args], capture_output=True, text=True, timeout=timeout)


def write(tmp_path, text, name="exp.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


LHS = """
name = "lhs_two"
seeds = [3, 8]
duration = 40
[fixed]
n_robots = 12
[sweep]
corridor_rule = [false, true]
[lhs]
points = 5
seed = 11
k_a = [30.0, 200.0]
arrival_mean = [2.0, 6.0]
"""


@pytest.fixture(scope="module")
def cluster():
    """A real Dask cluster on this machine: 2 worker processes (each restarted by its nanny)."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address="127.0.0.1:0") as c, \
            distributed.Client(c) as client:
        yield c, client


def test_latin_hypercube_experiment_gives_identical_rows_locally_and_on_a_local_cluster(tmp_path):
    exp = write(tmp_path, LHS)
    spec = Experiment.from_toml(exp)
    points = {tuple(sorted((k, p[k]) for k in ("k_a", "arrival_mean"))) for p in spec.combinations()}
    assert len(points) == 5  # 5 sampled points, each crossed with both rules
    local = fleet("sweep", "--config", str(exp), "--out", str(tmp_path / "local"), "--no-progress")
    dask = fleet("sweep", "--config", str(exp), "--out", str(tmp_path / "dask"), "--no-progress",
                 "--scheduler", "local", "--processes", "2")
    assert local.returncode == 0, local.stderr
    assert dask.returncode == 0, dask.stderr
    a = pd.read_parquet(tmp_path / "local" / "runs.parquet")
    b = pd.read_parquet(tmp_path / "dask" / "runs.parquet")
    assert len(a) == 5 * 2 * 2 and list(a.run_id) == list(range(20))
    pd.testing.assert_frame_equal(a, b)  # bit-identical rows
    # the Latin hypercube: each of 5 equal strata of each range holds exactly one point
    for name, (lo, hi) in (("k_a", (30.0, 200.0)), ("arrival_mean", (2.0, 6.0))):
        values = sorted(set(a[name]))
        strata = sorted(int((v - lo) / (hi - lo) * 5) for v in values)
        assert strata == [0, 1, 2, 3, 4], (name, values)
    assert sorted(a.seed.unique()) == [3, 8]
    # the summary table has a row per sampled configuration and rule
    rows = [line for line in local.stdout.splitlines() if line.startswith("| ")]
    assert rows[0].startswith("| k_a | arrival_mean | robots | rule |") and len(rows) == 1 + 5 * 2


def test_killing_a_dask_worker_mid_sweep_still_gives_every_run_exactly_once(tmp_path, cluster):
    cluster_, client = cluster
    exp = write(tmp_path, """
name = "kill_a_worker"
replicates = 6
duration = 900
[sweep]
n_robots = [10, 16]
""")
    out = tmp_path / "out"
    proc = subprocess.Popen([FLEET, "sweep", "--config", str(exp), "--out", str(out),
                             "--no-progress", "--scheduler", cluster_.scheduler_address],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 300
        while len(list((out / "parts").glob("run-*.json"))) < 2:
            assert proc.poll() is None and time.time() < deadline, proc.stderr.read()
            time.sleep(0.05)
        done_at_kill = len(list((out / "parts").glob("run-*.json")))
        pids = client.run(os.getpid)  # {worker address: pid}, both workers busy with runs
        victim = sorted(pids.values())[0]
        os.kill(victim, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    assert done_at_kill < 12  # the kill came mid-sweep
    with pytest.raises(ProcessLookupError):
        os.kill(victim, 0)  # that worker process is really gone
    runs = pd.read_parquet(out / "runs.parquet")
    assert list(runs.run_id) == list(range(12))  # every run, exactly once
    assert not (out / "failed.csv").exists()
    # and the same rows as an undisturbed sweep on local processes
    ref = fleet("sweep", "--config", str(exp), "--out", str(tmp_path / "ref"), "--no-progress")
    assert ref.returncode == 0, ref.stderr
    pd.testing.assert_frame_equal(runs, pd.read_parquet(tmp_path / "ref" / "runs.parquet"))


@pytest.mark.parametrize("where", [[], ["--scheduler", "local", "--processes", "2"]],
                         ids=["local processes", "dask"])
def test_a_run_that_raises_is_recorded_as_failed_and_the_sweep_completes(tmp_path, where):
    # 115 robots pass the parameter check (the hexagonal bound is 127) but random placement
    # cannot fit them: those runs raise inside the model
    exp = write(tmp_path, """
name = "some_fail"
replicates = 2
duration = 20
[sweep]
n_robots = [8, 115]
""")
    out = tmp_path / "out"
    res = fleet("sweep", "--config", str(exp), "--out", str(out), "--no-progress", *where)
    assert res.returncode == 0, res.stderr
    assert "2 of 4 runs failed" in res.stderr and "failed.csv" in res.stderr
    assert "Traceback" not in res.stderr
    runs = pd.read_parquet(out / "runs.parquet")
    assert list(runs.n_robots) == [8, 8]
    failed = pd.read_csv(out / "failed.csv")
    assert list(failed.run_id) == [2, 3] and list(failed.seed) == [1, 2]
    assert failed.error.str.contains("could not place").all()
    assert all(json.loads(p)["n_robots"] == 115 for p in failed.parameters)
    # a resume tries the failed runs again (and records them again), keeping the finished ones
    again = fleet("sweep", "--config", str(exp), "--out", str(out), "--no-progress")
    assert again.returncode == 0 and "2 of 4 runs failed" in again.stderr
    pd.testing.assert_frame_equal(runs, pd.read_parquet(out / "runs.parquet"))


BAD = [
    ('name = "x"\nwho = 1\n', "unknown key 'who'"),
    ('[lhs]\nk_a = [1.0, 2.0]\n', "points = N"),
    ('[lhs]\npoints = 0\nk_a = [1.0, 2.0]\n', "points = 0: must be a whole number >= 1"),
    ('[lhs]\npoints = 4\n', "no ranges"),
    ('[lhs]\npoints = 4\nk_a = [5.0, 2.0]\n', "expected finite low < high"),
    ('[lhs]\npoints = 4\nk_a = [1.0]\n', "expected [low, high]"),
    ('[lhs]\npoints = 4\nk_aa = [1.0, 2.0]\n', "did you mean 'k_a'"),
    ('[lhs]\npoints = 4\ncorridor_rule = [0, 1]\n', "only numbers can be sampled"),
    ('[lhs]\npoints = 4\nn_robots = [4.5, 10]\n', "whole-number bounds"),
    ('[lhs]\npoints = 4\nk_a = [-5.0, 2.0]\n', "k_a"),
    ('[fixed]\nk_a = 5.0\n[lhs]\npoints = 4\nk_a = [1.0, 2.0]\n', "both fixed and sampled"),
    ('[sweep]\nk_a = [1.0]\n[lhs]\npoints = 4\nk_a = [1.0, 2.0]\n', "both swept and sampled"),
    ('seeds = [1, 1]\n', "seeds must all differ"),
    ('seeds = []\n', "seeds must be a non-empty list"),
    ('seeds = [1, 2]\nreplicates = 3\n', "replicates = 3 but seeds lists 2"),
    ('seeds = [1, 2]\nseed = 4\n', "not both"),
    ('seeds = [1, -2]\n', "-2 is not a whole number >= 0"),
    ('out = 3\n', "out must be a folder name"),
    ('lhs = 3\n', "'lhs' must be a table"),
    ('design = 3\n', "expected one or more [[design]] tables"),
    ('[[design]]\nk_a = 5.0\n[[design]]\nc_ua = 5.0\n', "must name the same parameters"),
    ('[[design]]\nk_a = 5.0\n[[design]]\nk_a = 5.0\n', "two configurations are the same"),
    ('[[design]]\nk_a = [5.0]\n', "one value per configuration"),
    ('[[design]]\nk_aa = 5.0\n', "did you mean 'k_a'"),
    ('[[design]]\nk_a = -5.0\n', "k_a = -5.0: must be > 0"),
    ('[fixed]\nk_a = 5.0\n[[design]]\nk_a = 6.0\n', "both fixed and in the design"),
    ('[sweep]\nk_a = [1.0]\n[[design]]\nk_a = 6.0\n', "both swept and in the design"),
    ('[[design]]\nk_a = 6.0\n[lhs]\npoints = 4\nc_ua = [1.0, 2.0]\n', "cannot be combined"),
]


def test_design_tables_are_configurations_crossed_with_the_sweep(tmp_path):
    path = write(tmp_path, 'seeds = [3, 4]\nduration = 1\n[sweep]\nn_robots = [4, 6]\n'
                 '[[design]]\narrival_mean = 4.0\narrival_sd = 2.0\n'
                 '[[design]]\narrival_mean = 2.0\narrival_sd = 1.0\n')
    runs = Experiment.from_toml(path).runs()
    got = [(r.params["n_robots"], r.params["arrival_mean"], r.params["arrival_sd"], r.seed, r.point)
           for r in runs]
    assert got == [(4, 4.0, 2.0, 3, 0), (4, 4.0, 2.0, 4, 0), (4, 2.0, 1.0, 3, 1),
                   (4, 2.0, 1.0, 4, 1), (6, 4.0, 2.0, 3, 0), (6, 4.0, 2.0, 4, 0),
                   (6, 2.0, 1.0, 3, 1), (6, 2.0, 1.0, 4, 1)]
    assert runs[0].swept == ("n_robots", "arrival_mean", "arrival_sd")


@pytest.mark.parametrize("text, message", BAD)
def test_bad_experiment_files_are_one_line_before_anything_runs(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError, match=None) as err:
        Experiment.from_toml(path)
    assert message in str(err.value)
    res = fleet("sweep", "--config", str(path), "--out", str(tmp_path / "out"), "--no-progress")
    assert res.returncode == 2 and res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]
    assert not (tmp_path / "out").exists()  # nothing ran, nothing was written


@pytest.mark.parametrize("address, message", [
    ("udp://1.2.3.4", "expected 'local' or the scheduler's address"),
    ("tcp://127.0.0.1:9", "cannot reach a Dask scheduler there"),
])
def test_bad_scheduler_is_one_line_before_anything_is_created(tmp_path, address, message):
    """Checked before the results folder is made or a progress bar starts (progress is on)."""
    exp = write(tmp_path, 'duration = 1\n[fixed]\nn_robots = 4\n')
    res = fleet("sweep", "--config", str(exp), "--out", str(tmp_path / "o"),
                "--scheduler", address, timeout=120)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("address, message", [
    ("tcp://127.0.0.1:x", "expected 'local' or the scheduler's address, tcp://HOST:PORT"),
    ("tcp://127.0.0.1:9", "nothing listens at 127.0.0.1:9, the connection was refused"),
    ("tcp://no-such-host.invalid:8786", "unknown host 'no-such-host.invalid'"),
])
def test_an_address_no_scheduler_can_answer_at_is_refused_at_once(address, message):
    """Said at once, not after Dask's 15 s of retrying (its own error reads otherwise): the
    address is malformed, nothing listens there, or the host does not exist."""
    with pytest.raises(ConfigError) as err:
        DaskExecutor(address, None)
    assert message in str(err.value) and address in str(err.value)


def test_experiment_file_out_is_the_default_folder(tmp_path):
    exp = write(tmp_path, f'name = "here"\nduration = 5\nout = "{tmp_path / "from_file"}"\n'
                          '[fixed]\nn_robots = 4\n')
    res = fleet("sweep", "--config", str(exp), "--no-progress")
    assert res.returncode == 0, res.stderr
    assert len(pd.read_parquet(tmp_path / "from_file" / "runs.parquet")) == 1


def test_ctrl_c_stops_a_dask_sweep_cleanly_and_local_processes_finish_it(tmp_path):
    out = tmp_path / "o"
    args = ["sweep", "--config", str(Path(__file__).parents[1] / "experiments" /
                                     "paper_fig4_quick.toml"), "--out", str(out), "--no-progress"]
    proc = subprocess.Popen([FLEET, *args, "--scheduler", "local", "--processes", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    deadline = time.time() + 300
    while len(list((out / "parts").glob("run-*.json"))) < 2:
        assert proc.poll() is None and time.time() < deadline, proc.stderr.read()
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal sends to the whole group
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert err.strip().splitlines() == [line for line in err.strip().splitlines()
                                        if line.startswith("fleet: interrupted after")], err
    done = len(list((out / "parts").glob("run-*.json")))
    assert f"after {done} of 16 runs" in err
    res = fleet(*args)  # resumed on the other executor
    assert res.returncode == 0, res.stderr
    assert list(pd.read_parquet(out / "runs.parquet").run_id) == list(range(16))
