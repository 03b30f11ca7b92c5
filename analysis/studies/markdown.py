"""The markdown tables of summary.md: a table from (header, alignment, cell) columns, the table of
g_e per configuration and the table of the smallest fleets."""

from __future__ import annotations

import pandas as pd

from analysis.metrics import percent
from analysis.studies.registry import THRESHOLDS, label
from analysis.studies.sizing import missing
from analysis.studies.text import fleet_text, num, spread_text, tpct

#: headers of the markdown tables
HEADERS = {"policy": "policy", "n_robots": "robots", "failure_mode": "failed robot",
           "failure_rate": "failures per robot-hour", "arrival_mean": "mean gap (s)",
           "arrival_sd": "gap sd (s)",
           "items_per_minute": "items per minute", "belt_speed": "belt speed (L/s)",
           "failures_mean": "failures per run", "failures_expected": "expected failures",
           "items_dropped_mean": "items dropped per run",
           "robots_failed_mean": "robots failed at the end"}
#: the replicates, and g_e, the median and the min–max in percent: the columns of every table of g_e
GE_COLUMNS = [("replicates", "---:", lambda r: int(r["replicates"])),
              ("g_e (%)", "---:", lambda r: percent(r["g_e"], "")),
              ("median (%)", "---:", lambda r: percent(r["median"], "")),
              ("min–max (%)", "---:", lambda r: f"{percent(r['min'], '')}–{percent(r['max'], '')}")]


def markdown_table(frame: pd.DataFrame, columns: list[tuple[str, str, object]]) -> str:
    """``columns``: (header, alignment '---:' or ':---', function of a row giving the cell)."""
    lines = ["| " + " | ".join(h for h, _, _ in columns) + " |",
             "|" + "|".join(a for _, a, _ in columns) + "|"]
    for _, r in frame.iterrows():
        lines.append("| " + " | ".join(str(cell(r)) for _, _, cell in columns) + " |")
    return "\n".join(lines) + "\n"


def value_column(name: str):
    """The column of a parameter: its header, its alignment and its value in a row."""
    if name in ("policy", "failure_mode"):
        return (HEADERS[name], ":---", lambda r: r[name])
    if name == "n_robots":
        return (HEADERS[name], "---:", lambda r: int(r[name]))
    return (HEADERS.get(name, name), "---:", lambda r: num(round(float(r[name]), 3)))


def summary_markdown(table: pd.DataFrame) -> str:
    """The configurations table: parameters, replicates, g_e, median, min–max, study columns."""
    keys = [c for c in ("arrival_mean", "items_per_minute", "arrival_sd", "policy", "failure_mode",
                        "belt_speed", "n_robots", "failure_rate") if c in table.columns]
    columns = [value_column(c) for c in keys]
    columns += GE_COLUMNS
    for c in ("failures_mean", "failures_expected", "items_dropped_mean", "robots_failed_mean"):
        if c in table.columns:
            columns.append((HEADERS[c], "---:", lambda r, c=c: f"{r[c]:.1f}"))
    return markdown_table(table, columns)


def sizing_markdown(sizing: pd.DataFrame) -> str:
    """The smallest fleets per curve and threshold, their replicate spread and closing windows."""
    keys = [c for c in ("arrival_mean", "items_per_minute", "arrival_sd", "policy", "belt_speed")
            if c in sizing.columns]
    columns = [value_column(c) for c in keys]
    for t in THRESHOLDS:
        lab = label(t)
        columns += [(f"robots for g_e ≤ {tpct(t)}", "---:",
                     lambda r, lab=lab: fleet_text(r[f"n_{lab}"], r["largest_fleet"], "")),
                    (f"per replicate ({tpct(t)})", "---:", lambda r, t=t: spread_text(r, t)),
                    (f"over {tpct(t)} again at", "---:",
                     lambda r, lab=lab: "" if missing(r[f"above_again_{lab}"])
                     else int(r[f"above_again_{lab}"]))]
    return markdown_table(sizing, columns)
