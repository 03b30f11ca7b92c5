"""A study's results folder: its runs, with the configuration columns a sweep held fixed filled in."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from analysis.report import ReportError, load_runs
from analysis.studies.registry import STUDIES, Study
from model.parameters import Parameters


class StudyError(ReportError):
    """A study that does not exist or a folder that is not one (the CLI exits with status 2)."""


def study_of(kind: str) -> Study:
    if kind not in STUDIES:
        raise StudyError(f"study '{kind}': no such study (choose {', '.join(STUDIES)})")
    return STUDIES[kind]


def load_study(kind: str, folder: str | Path) -> tuple[Study, pd.DataFrame]:
    """The study and the runs of its results folder. A configuration column the sweep held fixed
    (so not in runs.parquet) is filled with its value from experiment.json, else the default."""
    study = study_of(kind)
    runs = load_runs(folder)
    fixed = experiment_parameters(folder)
    for column in study.columns:
        if column not in runs.columns:
            runs[column] = fixed.get(column, Parameters.spec(column).default)
    return study, runs


def experiment_parameters(folder: str | Path) -> dict:
    """The fixed parameters of the folder's experiment.json (empty if it has none)."""
    path = Path(folder) / "experiment.json"
    try:
        return dict(json.loads(path.read_text(encoding="utf-8")).get("fixed", {}))
    except (OSError, ValueError, AttributeError):
        return {}
