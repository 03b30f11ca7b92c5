"""Interrupted and damaged work: SIGKILL at random moments, corrupt or locked results folders,
unwritable outputs. Nothing already written is lost or damaged; every refusal is one line."""

import fcntl
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

FLEET = str(Path(sys.executable).parent / "fleet")
SWEEP = ["sweep", "--robots", "4,8,12", "--replicates", "4", "--rule", "both", "--duration", "400",
         "--processes", "2", "--no-progress"]


def fleet(*args):
    return subprocess.run([FLEET, *args], capture_output=True, text=True, timeout=600)


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != ".lock"}


def _parts(out: Path) -> list[Path]:
    return sorted((out / "parts").glob("run-*.json")) if (out / "parts").exists() else []


#: the same sweep in one process (the uninterrupted run and the last resume: the rows do not depend
#: on the processes, ``test_sweep.py``; the kills hit a sweep with its worker processes)
INLINE = [*SWEEP[:SWEEP.index("--processes")], "--processes", "1", "--no-progress"]


def test_sigkill_at_random_moments_then_resume_equals_an_uninterrupted_sweep(tmp_path):
    res = fleet(*INLINE, "--out", str(tmp_path / "whole"))
    assert res.returncode == 0, res.stderr
    whole = pd.read_parquet(tmp_path / "whole" / "runs.parquet")
    out = tmp_path / "killed"
    rng = random.Random(2026)  # the moments are random but the test is repeatable
    # one kill during start-up, then kills after a random number of finished runs plus a random
    # delay (mid-run, mid-write: wherever it lands)
    moments = [("start-up", rng.uniform(0.05, 1.0))] + \
        [("after runs", k) for k in sorted(rng.sample(range(2, 22), 4))]
    seen = []
    for kind, value in moments:
        proc = subprocess.Popen([FLEET, *SWEEP, "--out", str(out)], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, start_new_session=True)
        if kind == "start-up":
            time.sleep(value)
        else:
            deadline = time.time() + 120
            while len(_parts(out)) < value and proc.poll() is None and time.time() < deadline:
                time.sleep(0.01)
            time.sleep(rng.uniform(0.0, 0.2))
        assert proc.poll() is None, "the sweep finished before the kill"
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its workers, no clean-up
        proc.wait()
        parts = _parts(out)
        for p in parts:  # only whole files: each parses and names its run
            assert json.loads(p.read_text())["row"]["run_id"] == int(p.stem.split("-")[1])
        assert not (out / "runs.parquet").exists()
        seen.append(len(parts))
    assert seen == sorted(seen) and 0 < seen[-1] < 24, seen  # nothing finished is ever lost
    finished = {p: p.stat().st_mtime_ns for p in _parts(out)}
    res = fleet(*INLINE, "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert {p: p.stat().st_mtime_ns for p in finished} == finished  # none of them run again
    resumed = pd.read_parquet(out / "runs.parquet")
    pd.testing.assert_frame_equal(resumed, whole)
    assert list(resumed.run_id) == list(range(24))  # none lost, none twice
    assert not list(out.rglob("*.tmp"))  # temporary files of interrupted writes are cleared
    print(f"{len(moments)} kills, finished runs after each: {seen}")


@pytest.fixture(scope="module")
def finished_once(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished") / "done"
    res = fleet("sweep", "--robots", "4", "--replicates", "2", "--duration", "20", "--no-progress",
                "--out", str(out))
    assert res.returncode == 0, res.stderr
    return out


@pytest.fixture
def finished(finished_once, tmp_path):
    """A finished sweep's folder of this test's own, to break (a copy of one sweep run once)."""
    out = tmp_path / "done"
    shutil.copytree(finished_once, out)
    return out


def _refused(out, args, message):
    before = snapshot(out)
    res = fleet(*args)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in res.stderr, res.stderr
    assert snapshot(out) == before  # nothing already written was touched


SAME = ["sweep", "--robots", "4", "--replicates", "2", "--duration", "20", "--no-progress"]


def test_a_corrupt_experiment_file_in_the_results_folder_is_one_line(finished):
    (finished / "experiment.json").write_text("{ half a file")
    _refused(finished, [*SAME, "--out", str(finished)], "is not a valid experiment file (corrupt)")


def test_a_corrupt_run_result_is_one_line_naming_it(finished):
    part = finished / "parts" / "run-000001.json"
    part.write_text('{"key": ')
    _refused(finished, [*SAME, "--out", str(finished)], "run-000001.json: is not a valid run result")


def test_a_run_result_from_elsewhere_is_refused(finished):
    part = finished / "parts" / "run-000001.json"
    data = json.loads(part.read_text())
    data["key"] = data["key"].replace('"seed": 2', '"seed": 99')
    part.write_text(json.dumps(data))
    _refused(finished, [*SAME, "--out", str(finished)], "belongs to another experiment")


def test_a_report_of_a_corrupt_runs_table_is_one_line(finished):
    (finished / "runs.parquet").write_bytes(b"PAR1 not really")
    _refused(finished, ["report", str(finished), "--no-fig4c"], "runs.parquet")


def test_a_second_sweep_into_a_folder_in_use_is_refused(tmp_path):
    out = tmp_path / "busy"
    proc = subprocess.Popen([FLEET, *SWEEP, "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.time() + 60
        while not (out / ".lock").exists() and time.time() < deadline:
            time.sleep(0.05)
        res = fleet(*SWEEP, "--out", str(out))
        assert res.returncode == 2
        assert "another sweep is writing into this folder" in res.stderr
        assert len(res.stderr.strip().splitlines()) == 1
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    with open(out / ".lock", "a+") as lock:  # the lock died with its process: the folder is free
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)  # (a sweep into it after a kill runs:
        # the random-kill test above resumes five times into the folder of a killed sweep)


@pytest.mark.parametrize("args, message", [
    (["sweep", "--robots", "4", "--duration", "5", "--out", "/proc/fleet-results"],
     "cannot write there"),
    (["run", "--robots", "4", "--duration", "5", "--trace", "/proc/fleet-trace.parquet"],
     "fleet-trace.parquet"),
])
def test_an_output_that_cannot_be_written_is_one_line(args, message):
    res = fleet(*args)
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.stderr


def test_an_output_folder_inside_a_file_is_one_line(tmp_path):
    (tmp_path / "file").write_text("keep me")
    res = fleet("sweep", "--robots", "4", "--duration", "5", "--out", str(tmp_path / "file" / "x"))
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert (tmp_path / "file").read_text() == "keep me"


def test_memory_stays_flat_over_a_long_run_beyond_the_data_asked_for():
    """20 simulated minutes at 34 robots, recording only at the end: the Python heap after minute
    2 does not grow (benchmarks/memory_long_run.py measures the full hour)."""
    import tracemalloc

    from model.fleet import FleetModel

    model = FleetModel(rng=3, n_robots=34, duration=1200, record_every=10**9)
    for _ in range(2 * 60 * 20):
        model.step()
    tracemalloc.start()
    try:
        base = tracemalloc.take_snapshot()
        model.run()
        grown = sum(s.size_diff for s in tracemalloc.take_snapshot().compare_to(base, "filename"))
    finally:
        tracemalloc.stop()
    assert model.steps == 24000 and model.items_total > 250
    assert grown < 64 * 1024, f"the heap grew by {grown} bytes over 18 simulated minutes"
