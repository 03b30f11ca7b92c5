"""``fleet sensitivity`` end to end on the shipped designs in quick mode, and resume after SIGKILL
(a file of its own, so that pytest-xdist's loadfile gives it its own worker)."""

import json
import os
import signal
import subprocess
import time

import numpy as np
import pandas as pd
import pytest
from test_sensitivity import FLEET, ROOT, fleet, write


@pytest.mark.parametrize("name", ["sensitivity_morris", "sensitivity_sobol"])
def test_shipped_design_in_quick_mode_end_to_end(tmp_path, name):
    out = tmp_path / name
    res = fleet("sensitivity", "--config", str(ROOT / "experiments" / f"{name}.toml"), "--quick",
                "--out", str(out), "--no-progress")
    assert res.returncode == 0, res.stderr
    t = pd.read_csv(out / "indices.csv")
    runs = pd.read_parquet(out / "runs.parquet")
    design = json.loads((out / "sensitivity.json").read_text())
    params = [p["name"] for p in design["parameters"]]
    groups = runs[design["groups"]].drop_duplicates()
    assert len(t) == len(params) * len(design["outputs"]) * len(groups)
    assert set(t.parameter) == set(params) and set(t.output) == set(design["outputs"])
    method = design["method"]
    cols = ["mu_star", "mu_star_conf", "sigma"] if method == "morris" else \
        ["S1", "S1_conf", "ST", "ST_conf"]
    assert {"output", "parameter", "method", *cols} <= set(t.columns)
    assert np.isfinite(t[cols]).all().all() and (t.method == method).all()
    d = len(params)
    points = design["samples"] * ((d + 1) if method == "morris" else (d + 2))
    assert len(runs) == points * len(design["seeds"]) * len(groups)
    assert (out / "sensitivity.png").stat().st_size > 10_000
    summary = (out / "summary.md").read_text()
    assert summary.startswith(f"# Sensitivity: {name}_quick ({method})")
    assert "## g_e" in summary and "## Overall" in summary
    assert "indices:" in res.stdout and "summary.md" in res.stdout


RESUME = """
name = "resume"
method = "sobol"
samples = 4
sample_seed = 3
robots = [6, 10]
seeds = [1, 2]
duration = 90
outputs = ["g_e", "stalled_share"]
[parameters]
belt_speed = [0.03, 0.09]
grasp_radius = [0.05, 0.15]
"""


def test_resume_after_sigkill_gives_the_indices_of_an_uninterrupted_run(tmp_path):
    design = write(tmp_path, RESUME)
    args = ["sensitivity", "--config", str(design), "--processes", "2", "--no-progress"]
    out = tmp_path / "killed"
    proc = subprocess.Popen([FLEET, *args, "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    parts = out / "parts"
    deadline = time.time() + 180
    while time.time() < deadline and len(list(parts.glob("run-*.json"))) < 5:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    kept = len(list(parts.glob("run-*.json")))
    assert 5 <= kept < 4 * 4 * 2 * 2, "the kill must land mid-run"
    assert not (out / "indices.csv").exists()
    # (resumed and run whole in one process: the indices do not depend on the processes)
    inline = [*args[:args.index("--processes")], "--processes", "1", "--no-progress"]
    res = fleet(*inline, "--out", str(out))
    assert res.returncode == 0, res.stderr
    whole = fleet(*inline, "--out", str(tmp_path / "whole"))
    assert whole.returncode == 0, whole.stderr
    pd.testing.assert_frame_equal(pd.read_csv(out / "indices.csv"),
                                  pd.read_csv(tmp_path / "whole" / "indices.csv"))
    pd.testing.assert_frame_equal(pd.read_parquet(out / "runs.parquet"),
                                  pd.read_parquet(tmp_path / "whole" / "runs.parquet"))
