"""Numbers of the fleet sizing: the rows of a table in the study's order, the smallest fleet of a
curve (and where it goes over the threshold again), each replicate's smallest fleet and their
spread, and the small selections the studies share."""

from __future__ import annotations

import math

import pandas as pd

from analysis.report import EDGE
from analysis.studies.registry import REFERENCE_FLEET, THRESHOLDS, label
from model.parameters import Parameters


def ordered(table: pd.DataFrame) -> pd.DataFrame:
    """Rows in the order of the study's columns; the choices of a parameter (policy, failure_mode)
    in the order the model lists them (paper, greedy, assignment) rather than alphabetical. The
    loads of the policies study come first and from the quietest up (the paper's 15 items a
    minute before 30, as its sentences read them); capacity keeps its tables by mean gap."""
    by = [c for c in ("arrival_mean", "arrival_sd", "policy", "failure_mode", "belt_speed",
                      "n_robots", "failure_rate") if c in table.columns]
    rate_up = "policy" in table.columns

    def key(column: pd.Series) -> pd.Series:
        if column.name == "arrival_mean" and rate_up:
            return -column
        choices = Parameters.spec(column.name).metadata["choices"]
        if choices:
            return column.map({c: i for i, c in enumerate(choices)}).fillna(len(choices))
        return column

    return table.sort_values(by, key=key, kind="stable").reset_index(drop=True)


def smallest_fleet(curve: pd.Series, threshold: float) -> int | None:
    """The smallest fleet size (``curve``'s index) whose value is at most ``threshold``, even if a
    larger fleet is over it again; None if no size reaches it. Missing values are skipped."""
    curve = curve.dropna().sort_index()
    reached = curve[curve <= threshold + EDGE]
    return int(reached.index[0]) if len(reached) else None


def above_again(curve: pd.Series, threshold: float) -> int | None:
    """The first fleet size above the smallest fleet whose value is over ``threshold`` again (a
    window that closes, as Fig. 4's beyond 30 robots); None if it never rises over it."""
    first = smallest_fleet(curve, threshold)
    if first is None:
        return None
    curve = curve.dropna().sort_index()
    over = curve[(curve.index > first) & (curve > threshold + EDGE)]
    return int(over.index[0]) if len(over) else None


def replicate_smallest(runs: pd.DataFrame, threshold: float) -> pd.Series:
    """The smallest fleet of each replicate's own curve (its lost ratio against fleet size), one
    value per replicate (None where that replicate never reaches the threshold)."""
    values = {}
    for replicate, part in runs.groupby("replicate", sort=True):
        curve = part.groupby("n_robots")["lost_ratio"].mean()
        values[int(replicate)] = smallest_fleet(curve, threshold)
    return pd.Series(values, dtype=object)


def fleet_sizing(runs: pd.DataFrame, table: pd.DataFrame, groups: list[str],
                 thresholds: tuple[float, ...] = THRESHOLDS) -> pd.DataFrame:
    """Per curve (a value of ``groups``): for each threshold the smallest fleet of g_e, the first
    size over it again, and the replicate spread (``rep_min``, ``rep_max``; ``unreached``: the
    replicates that never reach it, which leave ``rep_max`` missing)."""
    rows = []
    keys = table[groups].drop_duplicates().to_dict("records") if groups else [{}]
    for key in keys:
        part, part_runs = select(table, key), select(runs, key)
        curve = part.set_index("n_robots")["g_e"]
        row = {**key, "largest_fleet": int(curve.index.max()),
               "replicates": int(part["replicates"].max())}
        for t in thresholds:
            lab = label(t)
            per = replicate_smallest(part_runs, t)
            reached = [int(v) for v in per if v is not None]
            row[f"n_{lab}"] = smallest_fleet(curve, t)
            row[f"above_again_{lab}"] = above_again(curve, t)
            row[f"rep_min_{lab}"] = min(reached) if reached else None
            row[f"rep_max_{lab}"] = max(reached) if reached and len(reached) == len(per) else None
            row[f"unreached_{lab}"] = len(per) - len(reached)
        rows.append(row)
    sizing = pd.DataFrame(rows)
    for column in sizing.columns:
        if column.startswith(("n_", "above_again_", "rep_")):
            sizing[column] = pd.array([None if v is None or pd.isna(v) else int(v)
                                       for v in sizing[column]], dtype="Int64")
    if "arrival_mean" in sizing.columns:
        sizing.insert(sizing.columns.get_loc("arrival_mean") + 1, "items_per_minute",
                      60.0 / sizing["arrival_mean"])
    return ordered(sizing) if len(sizing) else sizing


def sizing_range(row, threshold: float) -> tuple[float, float]:
    """The replicate spread of a sizing row as numbers (a missing end: infinitely many robots)."""
    lab = label(threshold)
    lo, hi = row[f"rep_min_{lab}"], row[f"rep_max_{lab}"]
    return (math.inf if missing(lo) else float(lo), math.inf if missing(hi) else float(hi))


def reference_fleet(sizes) -> int:
    """REFERENCE_FLEET if it was run, else the fleet size nearest to it (the smaller on a tie)."""
    sizes = sorted(int(s) for s in sizes)
    return min(sizes, key=lambda n: (abs(n - REFERENCE_FLEET), n))


def select(frame: pd.DataFrame, key: dict) -> pd.DataFrame:
    mask = pd.Series(True, index=frame.index)
    for column, value in key.items():
        mask &= frame[column] == value
    return frame[mask]


def missing(value) -> bool:
    return value is None or pd.isna(value)


def ranges_overlap(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Whether two min–max ranges share a value (then their difference is within the spread)."""
    return a[0] <= b[1] + EDGE and b[0] <= a[1] + EDGE
