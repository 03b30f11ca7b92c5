"""fleet reproduce --quick end to end: results, Fig. 4a/4b/4c, tables, summary, the notebook."""

import subprocess
import sys
from pathlib import Path

import nbformat
import pandas as pd
import pytest
from nbclient import NotebookClient

FLEET = str(Path(sys.executable).parent / "fleet")
ROOT = Path(__file__).parents[1]


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro") / "quick"
    res = subprocess.run([FLEET, "reproduce", "--quick", "--out", str(out), "--no-progress"],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    return out, res.stdout


def test_reproduce_writes_results_figures_and_tables(quick):
    out, stdout = quick
    for name in ["runs.parquet", "runs.csv", "summary.csv", "summary_table.md", "summary.md",
                 "fig4c.png", *(f"fig4{x}.{ext}" for x in ("a", "b", "ab")
                                for ext in ("png", "svg", "pdf"))]:
        path = out / name
        assert path.exists(), name
        if not name.endswith((".csv", ".md")):  # tables can be short; figures cannot
            assert path.stat().st_size > 1000, name
        else:
            assert path.read_text().strip(), name
        assert str(out / "summary.md") in stdout or name != "summary.md"
    runs = pd.read_parquet(out / "runs.parquet")
    assert len(runs) == 4 * 2 * 2
    summary = pd.read_csv(out / "summary.csv")
    assert len(summary) == 8 and {"g_e", "median", "q1", "q3", "min", "max"} <= set(summary)
    text = (out / "summary.md").read_text()
    assert "Findings of the paper" in text and "| 16 | on |" in text
    assert "finding 1:" in stdout and "figures:" in stdout


def test_reproduce_holds_a_set_parameter_in_every_run(quick, tmp_path):
    """``--set motion_noise=0``: the paper's sweep with the paper's exact actuation; the command
    is recorded, and the runs are those of ``fleet sweep`` with the same setting."""
    out, _ = quick
    exact = tmp_path / "exact"
    res = subprocess.run([FLEET, "reproduce", "--quick", "--set", "motion_noise=0", "--out",
                          str(exact), "--no-progress"], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "`fleet reproduce --quick --set motion_noise=0`" in (exact / "summary.md").read_text()
    runs, noisy = pd.read_parquet(exact / "runs.parquet"), pd.read_parquet(out / "runs.parquet")
    sweep = tmp_path / "sweep"
    res = subprocess.run([FLEET, "sweep", "--config", str(ROOT / "experiments" /
                                                          "paper_fig4_quick.toml"),
                          "--set", "motion_noise=0", "--out", str(sweep), "--no-progress"],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    same = pd.read_parquet(sweep / "runs.parquet")
    keys = ["n_robots", "corridor_rule", "seed"]
    pd.testing.assert_series_equal(runs.sort_values(keys)["lost_ratio"].reset_index(drop=True),
                                   same.sort_values(keys)["lost_ratio"].reset_index(drop=True))
    assert not runs.sort_values(keys)["lost_ratio"].reset_index(drop=True).equals(
        noisy.sort_values(keys)["lost_ratio"].reset_index(drop=True)) or \
        not runs.sort_values(keys)["speed_ratio_mean"].reset_index(drop=True).equals(
            noisy.sort_values(keys)["speed_ratio_mean"].reset_index(drop=True))


def test_figures_are_real_images(quick):
    out, _ = quick
    assert (out / "fig4a.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "fig4c.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "fig4ab.pdf").read_bytes()[:4] == b"%PDF"
    assert b"<svg" in (out / "fig4b.svg").read_bytes()[:2000]


def test_report_command_rewrites_from_the_folder(quick, tmp_path):
    out, _ = quick
    (out / "fig4a.png").unlink()
    res = subprocess.run([FLEET, "report", str(out), "--no-fig4c"], capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert (out / "fig4a.png").exists()
    res = subprocess.run([FLEET, "report", str(tmp_path)], capture_output=True, text=True)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "is not a results folder (no runs.parquet, no experiment.json)" in res.stderr
    # a sweep that was stopped: its folder says how far it got
    stopped = tmp_path / "stopped"
    (stopped / "parts").mkdir(parents=True)
    (stopped / "experiment.json").write_text("{}")
    for k in (1, 2):
        (stopped / "parts" / f"run-{k:06d}.json").write_text("{}")
    res = subprocess.run([FLEET, "report", str(stopped)], capture_output=True, text=True)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "the sweep has not completed (2 runs finished in parts/)" in res.stderr


def test_the_notebook_runs_top_to_bottom(quick, monkeypatch):
    out, _ = quick
    monkeypatch.setenv("FLEET_RESULTS", str(out))
    path = ROOT / "analysis" / "paper_figures.ipynb"
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs)  # the figure was drawn
    text = "".join(o.get("text", "") for o in outputs)
    assert "16 runs from" in text and "reproduced" in text
