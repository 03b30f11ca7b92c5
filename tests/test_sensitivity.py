"""``fleet sensitivity`` end to end in subprocesses: a parameter with no effect, the same indices on
Dask, the notebook, and each kind of bad input refused in one line before a run starts (the shipped
designs and resume after SIGKILL: test_sensitivity_runs.py; the analysis: test_sensitivity_indices.py)."""

import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

FLEET = str(Path(sys.executable).parent / "fleet")
ROOT = Path(__file__).resolve().parents[1]


def fleet(*args, timeout=600):
    return subprocess.run([FLEET, *args], capture_output=True, text=True, timeout=timeout)


def write(tmp_path, text, name="design.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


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


@pytest.mark.slow  # (a Jupyter kernel)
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


@pytest.mark.slow  # (a Dask cluster)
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
    (design_text({"method": '"sobol"', "samples": "4", "second_order": "true"}),
     "computes first-order and total indices"),
    ("method = \n", "not valid TOML"),
]


#: one of each kind through the command (all of them in-process: test_sensitivity_indices.py)
CLI_BAD = [case for case in BAD if case[1].startswith((
    "unknown parameter", "low must be below", "outside the valid range: k_a", "method = 'bogus'",
    "SALib's sobol sampler refuses", "output 'lost_items'", "corridor_length + k3", "not valid TOML"))]


@pytest.mark.parametrize("text,message", CLI_BAD, ids=[m[:40] for _, m in CLI_BAD])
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
