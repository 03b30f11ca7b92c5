"""The files of a study's results folder: summary.csv, fleet_sizing.csv (policies, capacity), the
figure (PNG, SVG) and summary.md, which answers the study's question."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from analysis.figures import save_figure
from analysis.studies.camera import camera_answer, camera_figure, camera_markdown
from analysis.studies.capacity import capacity_answer, capacity_figure
from analysis.studies.comparison import comparison_markdown, policy_comparison
from analysis.studies.configurations import summary_table
from analysis.studies.failures import failures_answer, failures_figure
from analysis.studies.loading import experiment_parameters, load_study
from analysis.studies.markdown import sizing_markdown, summary_markdown
from analysis.studies.policies import policies_answer, policies_figure
from analysis.studies.sizing import fleet_sizing
from model.files import atomic_write, atomic_write_text

#: the formats of a study's figure
FORMATS = ("png", "svg")
#: the last section of summary.md
DEFINITIONS = (
    "g_e is Eq. 9: the mean over the replicates of a run's lost ratio n_lost / n_tot (items still "
    "on the belt at the end left out). The smallest fleet for a threshold is the smallest fleet "
    "size tried whose g_e is at or below it, even if a larger fleet is over it again (that size "
    "is given as \"over … again at\"); \"none up to N\" means no size tried reaches it. Per "
    "replicate: the same smallest fleet on each replicate's own curve (replicate r has the same "
    "seed in every configuration), min–max over the replicates; \"6–>34\" means some replicate "
    "never reaches it. Two results differ beyond the replicate spread only when their min–max "
    "ranges over the replicates do not overlap.")

#: each study's figure, from its table of g_e per configuration and its smallest fleets
FIGURES = {"policies": lambda t, s: policies_figure(t), "failures": lambda t, s: failures_figure(t),
           "capacity": lambda t, s: capacity_figure(s), "camera": lambda t, s: camera_figure(t)}


def write_study(kind: str, folder: str | Path, command: str | None = None) -> dict:
    """summary.csv (and fleet_sizing.csv for policies and capacity), the figure (PNG, SVG) and
    summary.md of a study's results folder. Returns the tables, the answer (the paragraph that
    answers the study's question), the text of summary.md and the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    folder = Path(folder)
    study, runs = load_study(kind, folder)
    table = summary_table(runs, study, experiment_parameters(folder))
    files = [folder / "summary.csv"]
    atomic_write(files[0], lambda tmp: table.to_csv(tmp, index=False))
    sizing = comparison = None
    if kind in ("policies", "capacity"):
        sizing = fleet_sizing(runs, table, study.groups)
        files.append(folder / "fleet_sizing.csv")
        atomic_write(files[-1], lambda tmp: sizing.to_csv(tmp, index=False))
    if kind == "policies":
        comparison = policy_comparison(table, runs)
        answer = policies_answer(table, sizing, comparison, runs)
    elif kind == "failures":
        answer = failures_answer(table)
    elif kind == "camera":
        answer = camera_answer(table)
    else:
        answer = capacity_answer(sizing)
    figures = save_figure(FIGURES[kind](table, sizing), folder / f"study_{kind}", FORMATS)
    text = summary_text(study, runs, folder, answer, table, sizing, comparison, figures, command)
    atomic_write_text(folder / "summary.md", text)
    return {"study": study, "table": table, "sizing": sizing, "comparison": comparison,
            "answer": answer, "text": text, "summary": folder / "summary.md",
            "files": files, "figures": figures}


def summary_text(study, runs, folder, answer, table, sizing, comparison, figures, command) -> str:
    """summary.md: heading, the runs, the answer, the tables, the figures, the definitions."""
    lines = [f"# Study: {study.question[0].lower() + study.question[1:]} ({study.name})", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    replicates = int(table["replicates"].max())
    lines += [f"{len(runs)} runs: {len(table)} configurations × up to {replicates} replicates, "
              f"{runs['duration_s'].max():g} s simulated per run.", ""]
    failed = folder / "failed.csv"
    if failed.exists():
        lines += [f"**{len(pd.read_csv(failed))} runs failed** and are left out of every table "
                  "and figure; their parameters and errors are in `failed.csv`.", ""]
    lines += ["## Answer", "", answer, ""]
    if sizing is not None:
        lines += ["## Smallest fleets", "", sizing_markdown(sizing)]
    if comparison is not None:
        lines += ["## Policies side by side", "", comparison_markdown(comparison)]
    configurations = camera_markdown(table) if study.name == "camera" else summary_markdown(table)
    lines += ["## g_e per configuration", "", configurations, "## Figures", ""]
    lines += [f"![{study.name}]({figures[0].name})", "",
              "Files: " + ", ".join(f"`{p.name}`" for p in figures) + ".", "",
              "## Definitions", "", DEFINITIONS, ""]
    return "\n".join(lines)
