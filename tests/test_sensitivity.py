"""``fleet sensitivity``: SALib's analyses through our code on functions with known indices, the
unit-cube mapping, a parameter with no effect, the command end to end, resume after SIGKILL, the
same indices on Dask, and every kind of bad input refused before a run starts."""

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from SALib.sample import morris as morris_sample
from SALib.sample import sobol as sobol_sample
from SALib.test_functions import Ishigami, Sobol_G

from analysis.sensitivity import morris_indices, point_values, sobol_indices
from batch.config import ConfigError
from batch.sensitivity import Range, design_from_dict, parse_range

FLEET = str(Path(sys.executable).parent / "fleet")
ROOT = Path(__file__).resolve().parents[1]


def fleet(*args, timeout=600):
    return subprocess.run([FLEET, *args], capture_output=True, text=True, timeout=timeout)


def write(tmp_path, text, name="design.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def unit_problem(d):
    return {"num_vars": d, "names": [f"x{i}" for i in range(d)], "bounds": [[0.0, 1.0]] * d}


# -- our analysis code on functions whose indices are known ---------------------------------------
def test_morris_of_a_linear_function_gives_its_slopes_exactly():
    # y = 3 x0 - 2 x1 + 0 x2: every elementary effect of x_i is its slope, whatever the trajectory
    problem = unit_problem(3)
    X = morris_sample.sample(problem, 8, num_levels=4, seed=3)
    Y = 3 * X[:, 0] - 2 * X[:, 1] + 0 * X[:, 2]
    t = morris_indices(problem, X, Y, levels=4, seed=1).set_index("parameter")
    np.testing.assert_allclose(t["mu_star"], [3, 2, 0], atol=1e-12)
    np.testing.assert_allclose(t["mu"], [3, -2, 0], atol=1e-12)
    np.testing.assert_allclose(t["sigma"], [0, 0, 0], atol=1e-12)
    assert t.loc["x2", "mu_star"] == 0.0  # exactly: its effects are all exactly 0
    assert (t["trajectories"] == 8).all()


def test_morris_leaves_out_a_trajectory_with_a_missing_value():
    problem = unit_problem(3)
    X = morris_sample.sample(problem, 6, num_levels=4, seed=5)
    Y = np.sin(3 * X[:, 0]) + X[:, 1] ** 2 + X[:, 0] * X[:, 2]
    holed = Y.copy()
    holed[4 * 2 + 1] = np.nan  # a point of trajectory 2 (4 points each)
    keep = np.r_[0:8, 12:24]
    full = morris_indices(problem, X[keep], Y[keep], seed=1)
    t = morris_indices(problem, X, holed, seed=1)
    assert (t["trajectories"] == 5).all()
    pd.testing.assert_frame_equal(t, full)


def test_sobol_recovers_the_g_function_indices_within_their_confidence_intervals():
    a = np.array([0.0, 1.0, 4.5, 9.0, 99.0])  # Saltelli's G-function: x0 decides most, x4 nothing
    problem = unit_problem(len(a))
    X = sobol_sample.sample(problem, 2048, calc_second_order=False, seed=7)
    t = sobol_indices(problem, Sobol_G.evaluate(X, a), seed=7)
    s1, st = Sobol_G.sensitivity_index(a), Sobol_G.total_sensitivity_index(a)
    assert (np.abs(t["S1"] - s1) <= t["S1_conf"]).all(), (t, s1)
    assert (np.abs(t["ST"] - st) <= t["ST_conf"]).all(), (t, st)
    assert list(t.sort_values("ST", ascending=False)["parameter"]) == [f"x{i}" for i in range(5)]


def test_sobol_recovers_the_ishigami_indices_within_their_confidence_intervals():
    problem = {"num_vars": 3, "names": ["x1", "x2", "x3"], "bounds": [[-math.pi, math.pi]] * 3}
    X = sobol_sample.sample(problem, 4096, calc_second_order=False, seed=11)
    t = sobol_indices(problem, Ishigami.evaluate(X), seed=11)
    a, b = 7.0, 0.1  # the analytic variances (Ishigami and Homma 1990)
    v1 = 0.5 * (1 + b * math.pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * math.pi**8 / 18 - b**2 * math.pi**8 / 50
    v = v1 + v2 + v13
    s1, st = np.array([v1, v2, 0]) / v, np.array([v1 + v13, v2, v13]) / v
    assert (np.abs(t["S1"] - s1) <= t["S1_conf"]).all(), (t, s1)
    assert (np.abs(t["ST"] - st) <= t["ST_conf"]).all(), (t, st)


def test_noise_share_and_floor_from_the_replicates_standard_error():
    problem = unit_problem(2)
    X = morris_sample.sample(problem, 4, num_levels=4, seed=1)
    Y = X[:, 0]
    se = np.full(len(Y), 0.03)
    t = morris_indices(problem, X, Y, levels=4, se=se)
    # 2 SE / sqrt(pi) per Morris step (2/3 of the range at 4 levels)
    assert t["noise_floor"].iloc[0] == pytest.approx(2 * 0.03 / math.sqrt(math.pi) / (2 / 3))
    Xs = sobol_sample.sample(problem, 64, calc_second_order=False, seed=1)
    Ys = Xs[:, 0]
    ts = sobol_indices(problem, Ys, se=np.full(len(Ys), 0.1))
    assert ts["noise_share"].iloc[0] == pytest.approx(0.01 / np.var(Ys))


def test_point_values_over_the_replicates_on_a_hand_made_table():
    runs = pd.DataFrame({"n_robots": [8] * 6, "point": [0, 0, 0, 1, 1, 1],
                         "lost_ratio": [0.1, 0.3, 0.2, 0.0, 0.5, 0.4],
                         "stalled_share": [0.0, 0.3, 0.3, 0.2, 0.2, 0.2]})
    design = {"groups": ["n_robots"], "outputs": ["g_e", "lost_ratio_spread", "stalled_share"],
              "unit_sample": [[0.0], [1.0], [0.5]], "seeds": [1, 2, 3]}
    v = point_values(runs, design).set_index("point")
    assert v.loc[0, "g_e"] == pytest.approx(0.2) and v.loc[1, "g_e"] == pytest.approx(0.3)
    assert v.loc[0, "lost_ratio_spread"] == pytest.approx(0.2)
    assert v.loc[1, "lost_ratio_spread"] == pytest.approx(0.5)
    assert v.loc[0, "stalled_share"] == pytest.approx(0.2)
    assert v.loc[1, "stalled_share_se"] == pytest.approx(0, abs=1e-15)
    assert v.loc[0, "g_e_se"] == pytest.approx(0.1 / math.sqrt(3))
    assert math.isnan(v.loc[2, "g_e"])  # a point without runs (they failed) has no value


# -- the unit cube -> parameter values ---------------------------------------------------------------
def test_whole_numbers_booleans_and_choices_take_each_value_equally_often():
    u = (np.arange(6000) + 0.5) / 6000
    ints = Range("n_eng_max", "int", 1.0, 3.0)
    assert sorted(set(map(ints.value, u))) == [1, 2, 3]
    assert [sum(ints.value(x) == k for x in u) for k in (1, 2, 3)] == [2000, 2000, 2000]
    assert ints.value(0.0) == 1 and ints.value(1.0) == 3  # the closed ends stay in bounds
    flag = parse_range("corridor_rule", [False, True], "t")
    assert (flag.value(0.0), flag.value(0.49), flag.value(0.5), flag.value(1.0)) == \
        (False, False, True, True)
    choice = parse_range("contact", ["rigid", "none"], "t")
    assert (choice.value(0.2), choice.value(0.7), choice.value(1.0)) == ("rigid", "none", "none")
    real = parse_range("k_a", [30.0, 200.0], "t")
    assert (real.value(0.0), real.value(1.0), real.value(0.5)) == (30.0, 200.0, 115.0)


def test_a_design_samples_the_stated_grid_with_its_seeds():
    design = design_from_dict({
        "method": "morris", "samples": 3, "levels": 4, "sample_seed": 5, "robots": [8, 12],
        "rule": "both", "seeds": [4, 9], "duration": 20,
        "parameters": {"k_a": [30.0, 200.0], "n_eng_max": [1, 2]}})
    exp = design.experiment()
    runs = exp.runs()
    assert len(runs) == 3 * 3 * 2 * 2 * 2 == design.runs_needed()
    assert {r.seed for r in runs} == {4, 9}
    assert {r.params["n_robots"] for r in runs} == {8, 12}
    assert {r.params["n_eng_max"] for r in runs} <= {1, 2}
    assert {r.point for r in runs} == set(range(9))
    # the same design gives the same sample (SALib's sampler is seeded)
    assert design_from_dict({**design_as_dict(design)}).experiment().to_json() == exp.to_json()


def design_as_dict(d):
    return {"method": d.method, "samples": d.samples, "levels": d.levels,
            "sample_seed": d.sample_seed, "robots": d.robots, "rule": "both", "seeds": d.seeds,
            "duration": d.duration,
            "parameters": {r.name: [r.low, r.high] if r.kind == "float" else [int(r.low), int(r.high)]
                           for r in d.ranges}}


# -- the model: a parameter with no effect, the command end to end -----------------------------------
NO_EFFECT = """
name = "no_effect"
method = "morris"
samples = 3
sample_seed = 4
robots = [8]
seeds = [1, 2]
duration = 60
outputs = ["g_e", "items_collected", "speed_ratio_mean"]
[parameters]
record_every = [1, 40]
belt_speed = [0.03, 0.09]
"""


@pytest.fixture(scope="module")
def no_effect(tmp_path_factory):
    """The NO_EFFECT design run once on local processes: (design file, results folder)."""
    tmp = tmp_path_factory.mktemp("no_effect")
    design = write(tmp, NO_EFFECT)
    res = fleet("sensitivity", "--config", str(design), "--out", str(tmp / "out"), "--no-progress")
    assert res.returncode == 0, res.stderr
    return design, tmp / "out"


def test_a_parameter_without_effect_gets_mu_star_exactly_zero(no_effect):
    _, out = no_effect
    t = pd.read_csv(out / "indices.csv")
    dead = t[t.parameter == "record_every"]
    assert len(dead) == 3 and (dead.mu_star == 0).all() and (dead.sigma == 0).all()
    live = t[(t.parameter == "belt_speed") & (t.output == "items_collected")]
    assert live.mu_star.iloc[0] > 0
    assert "No effect at all (mu* = 0): record_every" in (out / "summary.md").read_text()


def test_the_notebook_loads_the_indices(no_effect, monkeypatch):
    import nbformat
    from nbclient import NotebookClient

    _, out = no_effect
    monkeypatch.setenv("FLEET_RESULTS", str(out))  # (its runs.parquet serves the Fig. 4 cells)
    monkeypatch.setenv("FLEET_SENSITIVITY", str(out))
    path = ROOT / "analysis" / "paper_figures.ipynb"
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs)
    assert "morris: 6 indices, 18 runs from" in text
    html = "".join(o.get("data", {}).get("text/html", "") for o in outputs)
    assert "belt_speed" in html and "mu_star" in html


@pytest.mark.parametrize("name", ["sensitivity_morris", "sensitivity_sobol"])
def test_shipped_design_in_quick_mode_end_to_end(tmp_path, name):
    out = tmp_path / name
    res = fleet("sensitivity", "--config", str(ROOT / "experiments" / f"{name}.toml"), "--quick",
                "--out", str(out), "--no-progress")
    assert res.returncode == 0, res.stderr
    t = pd.read_csv(out / "indices.csv")
    runs = pd.read_parquet(out / "runs.parquet")
    import json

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
    res = fleet(*args, "--out", str(out))
    assert res.returncode == 0, res.stderr
    whole = fleet(*args, "--out", str(tmp_path / "whole"))
    assert whole.returncode == 0, whole.stderr
    pd.testing.assert_frame_equal(pd.read_csv(out / "indices.csv"),
                                  pd.read_csv(tmp_path / "whole" / "indices.csv"))
    pd.testing.assert_frame_equal(pd.read_parquet(out / "runs.parquet"),
                                  pd.read_parquet(tmp_path / "whole" / "runs.parquet"))


def test_the_same_indices_on_a_dask_cluster(tmp_path, no_effect):
    design, local = no_effect
    dask = fleet("sensitivity", "--config", str(design), "--out", str(tmp_path / "dask"),
                 "--no-progress", "--scheduler", "local", "--processes", "2")
    assert dask.returncode == 0, dask.stderr
    pd.testing.assert_frame_equal(pd.read_csv(local / "indices.csv"),
                                  pd.read_csv(tmp_path / "dask" / "indices.csv"))
    pd.testing.assert_frame_equal(pd.read_parquet(local / "runs.parquet"),
                                  pd.read_parquet(tmp_path / "dask" / "runs.parquet"))


# -- bad input: one line, exit 2, nothing run ----------------------------------------------------
GOOD = {"method": '"morris"', "samples": "2", "seeds": "[1, 2]", "duration": "20",
        "robots": "[8]"}


def design_text(top=None, params=None, drop=()):
    top = {**GOOD, **(top or {})}
    lines = [f"{k} = {v}" for k, v in top.items() if k not in drop]
    params = params if params is not None else {"k_a": "[30.0, 200.0]", "c_ua": "[5.0, 20.0]"}
    return "\n".join([*lines, "[parameters]", *(f"{k} = {v}" for k, v in params.items())]) + "\n"


BAD = [
    (design_text(params={"k_z": "[1.0, 2.0]"}), "unknown parameter 'k_z'"),
    (design_text(params={"k_a": "[200.0, 30.0]"}), "low must be below high (reversed"),
    (design_text(params={"k_a": "[-5.0, 30.0]"}), "outside the valid range: k_a = -5.0: must be > 0"),
    (design_text(params={"r_perc_ea_cap": "[0.5, 1.2]"}), "outside the valid range"),
    (design_text(params={"k_a": "[30.0]"}), "expected [low, high]"),
    (design_text(params={"n_eng_max": "[1, 2.5]"}), "whole-number bounds"),
    (design_text(params={"corridor_rule": "[0, 1]"}), "sample it as [false, true]"),
    (design_text(params={"contact": '["none", "soft"]'}), "'soft' is not a choice of contact"),
    (design_text({"method": '"bogus"'}), "method = 'bogus': not a method SALib offers"),
    (design_text({"method": '"fast"'}), "SALib offers it but fleet sensitivity runs only"),
    (design_text({"method": '"sobol"', "samples": "10"}), "SALib's sobol sampler refuses samples = 10"),
    (design_text({"levels": "3"}), "SALib's morris sampler refuses"),
    (design_text({"samples": "0"}), "samples = 0: must be a whole number >= 1"),
    (design_text(drop=("samples",)), "samples is missing"),
    (design_text(drop=("seeds",)), "seeds is missing"),
    (design_text({"seeds": "[1, 1]"}), "must all differ"),
    (design_text({"outputs": '["g_e", "lost_items"]'}), "output 'lost_items': not an output"),
    (design_text({"outputs": '["lost_ratio_spread"]', "seeds": "[3]"}), "needs at least 2 seeds"),
    (design_text({"rule": '"sometimes"'}), "rule = 'sometimes'"),
    (design_text(params={"k3": "[0.4, 0.9]", "corridor_length": "[0.3, 0.6]"}),
     "corridor_length + k3 must be at most k1"),
    (design_text({"second_order": "true"}), "second_order is Sobol's"),
    ("method = \n", "not valid TOML"),
]


@pytest.mark.parametrize("text,message", BAD, ids=[m[:40] for _, m in BAD])
def test_bad_design_one_line_exit_2_no_runs(tmp_path, text, message):
    out = tmp_path / "out"
    res = fleet("sensitivity", "--config", str(write(tmp_path, text)), "--out", str(out),
                "--no-progress", timeout=120)
    assert res.returncode == 2, (res.stdout, res.stderr)
    assert message in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    assert not out.exists()  # no runs started


def test_quick_without_a_quick_table_and_a_missing_file_are_refused(tmp_path):
    res = fleet("sensitivity", "--config", str(write(tmp_path, design_text())), "--quick")
    assert res.returncode == 2 and "needs a [quick] table" in res.stderr
    res = fleet("sensitivity", "--config", str(tmp_path / "nope.toml"))
    assert res.returncode == 2 and "not found" in res.stderr


def test_design_errors_name_the_problem_in_python_too():
    with pytest.raises(ConfigError, match="unknown key 'sample'"):
        design_from_dict({"sample": 3})
