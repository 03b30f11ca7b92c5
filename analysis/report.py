"""Figures, tables and ``summary.md`` from a results folder (``fleet report DIR``)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.congestion import pick_run, render_congestion
from analysis.figures import boxplot_figures
from analysis.metrics import global_evaluation, percent, summary_markdown
from model.errors import InputError
from model.files import atomic_write, atomic_write_text


class ReportError(InputError):
    """A results folder that cannot be reported on (bad input: the CLI exits with status 2)."""


@dataclass
class Finding:
    number: int
    claim: str
    holds: bool | None  # None: the sweep does not have what it takes to decide
    evidence: str
    #: by how much the finding's tightest condition holds (> 0) or fails (< 0), in lost-ratio
    #: units (0.05: 5 points); None when not decided. A calibration search moves towards it
    #: (``analysis/calibration.py``); the verdict is ``holds``, not its sign
    margin: float | None = None

    @property
    def mark(self) -> str:
        return {True: "reproduced", False: "not reproduced", None: "not evaluated"}[self.holds]


def load_runs(folder: str | Path) -> pd.DataFrame:
    folder = Path(folder)
    path = folder / "runs.parquet"
    if not folder.is_dir():
        raise ReportError(f"{folder}: no such results folder")
    if not path.exists():
        if not (folder / "experiment.json").exists():
            raise ReportError(f"{folder}: is not a results folder (no runs.parquet, no "
                              "experiment.json); give the --out folder of a fleet sweep or "
                              "fleet reproduce")
        done = len(list((folder / "parts").glob("run-*.json")))
        raise ReportError(f"{folder}: no runs.parquet: the sweep has not completed ({done} runs "
                          "finished in parts/); run the same fleet sweep command again to finish it")
    try:
        runs = pd.read_parquet(path)
    except Exception as err:  # pyarrow raises several types for a damaged file
        raise ReportError(f"{path}: cannot be read ({type(err).__name__}); it may be "
                          "corrupt") from None
    missing = {"n_robots", "corridor_rule", "lost_ratio", "run_id", "seed"} - set(runs.columns)
    if missing:
        raise ReportError(f"{path}: missing columns {', '.join(sorted(missing))}")
    return runs


def _ge(table: pd.DataFrame, n: int, rule: bool) -> float | None:
    """g_e of ``n`` robots with the rule on or off, None if the table has no such row (on the
    columns' arrays: the calibration's resamples ask thousands of times)."""
    hit = np.flatnonzero((table["n_robots"].to_numpy() == n)
                         & (table["corridor_rule"].to_numpy() == rule))
    return float(table["g_e"].to_numpy()[hit[0]]) if len(hit) else None


#: how far two ratios may differ by rounding alone and still count as equal: 0.30 - 0.25 is
#: 0.04999999999999999 in floating point, and a fall of 5 points must count as 5 points. Lost ratios
#: are ratios of item counts (a few hundred per run), so real differences are far above this.
EDGE = 1e-9


def _at_least(a: float, b: float) -> bool:
    return a >= b - EDGE


def _at_most(a: float, b: float) -> bool:
    return a <= b + EDGE


def _above(a: float, b: float) -> bool:
    return a > b + EDGE


class Conditions:
    """The conditions of one finding, each asked once: whether they all hold (compared up to
    ``EDGE``) and the margin of the tightest (how far a is beyond b, in the direction asked)."""

    def __init__(self):
        self.holds = True
        self.margin = math.inf

    def _add(self, ok: bool, margin: float) -> bool:
        self.holds = self.holds and ok
        self.margin = min(self.margin, margin)
        return ok

    def at_least(self, a: float, b: float) -> bool:
        return self._add(_at_least(a, b), a - b)

    def at_most(self, a: float, b: float) -> bool:
        return self._add(_at_most(a, b), b - a)

    def above(self, a: float, b: float) -> bool:
        return self._add(_above(a, b), a - b)


def check_findings(table: pd.DataFrame, runs: pd.DataFrame) -> list[Finding]:
    """The four findings of the paper's §4, decided from the sweep's numbers (each threshold
    compared up to ``EDGE``)."""
    sizes = sorted(table["n_robots"].unique())
    return [_falls_towards_16(table, sizes), _all_items_at_16(table), _reliable_14_to_30(table, sizes),
            _variable_at_30_32(runs)]


def _pct(ratio: float) -> str:
    """A ratio as the findings say it: '1.23%'."""
    return percent(ratio, "%")


def _falls_towards_16(table: pd.DataFrame, sizes: list[int]) -> Finding:
    """Finding 1: the lost ratio falls from the smallest fleet towards 16."""
    ev, c = [], Conditions()
    small = [n for n in sizes if n <= 16]
    for rule in (False, True):
        ges = [_ge(table, n, rule) for n in small]
        if len(small) >= 2 and 16 in small and all(g is not None for g in ges):
            c.at_least(ges[0] - ges[-1], 0.05)
            for a, b in zip(ges, ges[1:]):
                c.at_most(b - a, 0.005)
            ev.append(f"rule {'on' if rule else 'off'}: " + ", ".join(
                f"{n}: {_pct(g)}" for n, g in zip(small, ges)))
    return Finding(1, "the lost ratio falls as the fleet grows from 4 towards 16 robots "
                   "(by at least 5 points, never rising by more than 0.5)",
                   c.holds if ev else None, "; ".join(ev) or "needs sizes up to 16",
                   c.margin if ev else None)


def _all_items_at_16(table: pd.DataFrame) -> Finding:
    """Finding 2: 16 robots intercept (nearly) all items."""
    ev, c = [], Conditions()
    for rule in (False, True):
        g = _ge(table, 16, rule)
        if g is not None:
            c.at_most(g, 0.01)
            ev.append(f"g_e(16, rule {'on' if rule else 'off'}) = {_pct(g)}")
    return Finding(2, "about 16 robots intercept (nearly) all items: g_e at 16 ≤ 1%",
                   c.holds if ev else None, "; ".join(ev) or "needs 16 robots",
                   c.margin if ev else None)


def _reliable_14_to_30(table: pd.DataFrame, sizes: list[int]) -> Finding:
    """Finding 3: with the rule, reliable from 14 to 30 robots, degrading beyond 30."""
    on = {n: g for n in sizes if (g := _ge(table, n, True)) is not None}  # not every size has both
    mid = [g for n, g in on.items() if 14 <= n <= 30]
    beyond = {n: g for n, g in on.items() if n > 30}
    if not (mid and beyond and 30 in on):
        return Finding(3, "with the rule reliable from 14 to 30 robots, degrading beyond",
                       None, "needs sizes 14..30 and above 30 with the rule")
    worst_mid = max(mid)
    c = Conditions()
    c.at_most(worst_mid, 0.01)
    for g in beyond.values():
        c.above(g, on[30])
    c.above(max(beyond.values()), 0.01)
    ev = (f"with the rule, worst g_e for 14..30 robots = {_pct(worst_mid)}; beyond 30: "
          + ", ".join(f"{n}: {_pct(g)}" for n, g in beyond.items()))
    return Finding(3, "with the rule the fleet is reliable (g_e ≤ 1%) from 14 to 30 "
                   "robots and degrades (g_e > 1% and above g_e(30)) beyond 30", c.holds, ev,
                   c.margin)


def _variable_at_30_32(runs: pd.DataFrame) -> Finding:
    """Finding 4: without the rule, high run-to-run variability at 30-32 robots, from s3 robots
    in the corridor."""
    big_off = runs[(~runs["corridor_rule"]) & runs["n_robots"].between(30, 32)]
    mid_off = runs[(~runs["corridor_rule"]) & runs["n_robots"].between(14, 24)]
    big_on = runs[runs["corridor_rule"] & runs["n_robots"].between(30, 32)]
    if len(big_off) < 2 or len(mid_off) < 2:
        return Finding(4, "without the rule, high variability at 30-32 robots", None,
                       "needs 30-32 and 14-24 robots without the rule")
    spread = lambda d: float(d["lost_ratio"].max() - d["lost_ratio"].min())  # noqa: E731
    s_big, s_mid = spread(big_off), spread(mid_off)
    s_on = spread(big_on) if len(big_on) >= 2 else 0.0
    corr = big_off[["corridor_incursions", "lost_ratio"]].corr().iloc[0, 1] \
        if "corridor_incursions" in big_off and big_off["lost_ratio"].std() > 0 else float("nan")
    c = Conditions()
    c.at_least(s_big, 0.05)
    c.above(s_big, 2 * max(s_mid, s_on))
    ev = (f"without the rule, range of lost ratios at 30-32 robots = {_pct(s_big)} "
          f"(worst run {_pct(big_off['lost_ratio'].max())}) against {_pct(s_mid)} at 14-24 "
          f"robots and {_pct(s_on)} at 30-32 with the rule; mean s3 corridor entries per run "
          f"{big_off['corridor_incursions'].mean():.1f}, correlation with the lost ratio "
          f"{corr:.2f}")
    return Finding(4, "without the rule, fleets of 30-32 robots vary strongly from run to "
                   "run (range ≥ 5 points and over twice that at 14-24 robots or with the "
                   "rule), through s3 robots in the corridor", c.holds, ev, c.margin)


def write_report(folder: str | Path, command: str | None = None, fig4c: bool = True) -> dict:
    """Write the table (CSV, markdown), Fig. 4a/4b/4ab, Fig. 4c and summary.md into ``folder``."""
    folder = Path(folder)
    runs = load_runs(folder)
    table = global_evaluation(runs)
    atomic_write(folder / "summary.csv", lambda tmp: table.to_csv(tmp, index=False))
    md_table = summary_markdown(table)
    atomic_write_text(folder / "summary_table.md", md_table)
    figures = boxplot_figures(runs, folder)
    snapshot = _fig4c(folder, runs) if fig4c else None
    findings = check_findings(table, runs)
    text = _summary_text(folder, runs, md_table, findings, snapshot, command)
    atomic_write_text(folder / "summary.md", text)
    return {"table": table, "findings": findings, "figures": figures, "fig4c": snapshot,
            "summary": folder / "summary.md"}


def _summary_text(folder: Path, runs: pd.DataFrame, md_table: str, findings: list[Finding],
                  snapshot: dict | None, command: str | None) -> str:
    """summary.md: heading, the runs, the g_e table, the findings, the figures."""
    lines = ["# Reproduction of Fig. 4 (Formigli et al.)", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    lines += [f"{len(runs)} runs: fleet sizes {', '.join(map(str, sorted(runs['n_robots'].unique())))}"
              f"; {runs.groupby(['n_robots', 'corridor_rule']).size().max()} replicates each; "
              f"{runs['duration_s'].max():g} s simulated per run.", ""]
    failed = folder / "failed.csv"
    if failed.exists():
        n_failed = len(pd.read_csv(failed))
        lines += [f"**{n_failed} runs failed** and are left out of every figure below; their "
                  "parameters and errors are in `failed.csv`.", ""]
    lines += ["g_e is Eq. 9: the mean over replicates of n_lost / n_tot, where n_tot counts the "
              "items picked or lost by the end of the run (items still on the belt are left out).",
              "", md_table, "## Findings of the paper's §4", ""]
    for f in findings:
        lines.append(f"{f.number}. **{f.mark}**: {f.claim}. {f.evidence}.")
    lines += ["", "## Figures", "", *_figure_lines(folder, snapshot)]
    return "\n".join(lines) + "\n"


def _figure_lines(folder: Path, snapshot: dict | None) -> list[str]:
    """The figures written, one item each, and what Fig. 4c replays."""
    lines = []
    for name, label in (("fig4ab.png", "Fig. 4a and 4b"), ("fig4a.png", "Fig. 4a"),
                        ("fig4b.png", "Fig. 4b"), ("fig4c.png", "Fig. 4c")):
        if (folder / name).exists():
            lines.append(f"- {label}: `{name}`")
    if snapshot:
        lines.append(f"- Fig. 4c replays run {snapshot['run_id']} ({snapshot['n_robots']} robots, "
                     f"rule {'on' if snapshot['corridor_rule'] else 'off'}, seed "
                     f"{snapshot['seed']}) at t = {snapshot['time_s']:.1f} s, its most congested "
                     "instant.")
    return lines


def run_parameters(folder: Path, run_id: int) -> tuple[dict, int] | None:
    """The parameters (those that differ from the defaults or were varied) and seed of one run of
    a results folder, from its ``parts/run-NNNNNN.json`` (``key``: the run's parameters and seed,
    as the sweep ran it); None if the folder has no such file."""
    path = folder / "parts" / f"run-{run_id:06d}.json"
    if not path.exists():
        return None
    try:
        key = json.loads(json.loads(path.read_text(encoding="utf-8"))["key"])
        return dict(key["params"]), int(key["seed"])
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError):
        raise ReportError(f"{path}: is not a valid run result (corrupt)") from None


def _fig4c(folder: Path, runs: pd.DataFrame) -> dict | None:
    chosen = pick_run(runs)
    found = run_parameters(folder, int(chosen["run_id"]))
    if found is None:
        return None
    params, seed = found
    if seed != chosen["seed"] or params.get("n_robots", chosen["n_robots"]) != chosen["n_robots"]:
        raise ReportError(f"{folder / 'parts'}: run {int(chosen['run_id'])} does not match "
                          "runs.parquet; the folder was changed by hand")
    info = render_congestion(params, seed, folder / "fig4c.png")
    info["run_id"] = int(chosen["run_id"])
    return info
