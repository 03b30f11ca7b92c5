"""The table of g_e per configuration (summary.csv): one row per configuration of a study, with
what each study adds (the failures expected, the camera's imperfection and level)."""

from __future__ import annotations

import pandas as pd

from analysis.metrics import global_evaluation
from analysis.studies.camera import camera_factors
from analysis.studies.failures import with_expected_failures
from analysis.studies.registry import Study
from analysis.studies.sizing import ordered


def summary_table(runs: pd.DataFrame, study: Study, fixed: dict | None = None) -> pd.DataFrame:
    """One row per configuration: its parameters, g_e (Eq. 9), the median, min and max lost ratio
    over the replicates, their number, and the means of the study's own run columns. Failures:
    also the failures expected if each robot fails once at most (never repaired)."""
    columns = [c for c in study.columns if c in runs.columns]  # (load_study fills them all)
    table = global_evaluation(runs, by=columns)[[*columns, "g_e", "median", "min", "max",
                                                 "replicates"]]
    present = [c for c in study.means if c in runs.columns]
    if present:
        means = runs.groupby(columns, sort=True)[present].mean().add_suffix("_mean").reset_index()
        table = table.merge(means, on=columns, how="left")
    if study.name == "failures":
        table = with_expected_failures(table, runs, columns, fixed or {})
    if "arrival_mean" in table.columns:
        table.insert(table.columns.get_loc("arrival_mean") + 1, "items_per_minute",
                     60.0 / table["arrival_mean"])
    if study.name == "camera":
        return camera_factors(table)
    return ordered(table)
