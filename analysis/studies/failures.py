"""The failures study: what if robots break? The failures expected in a run, the answer (g_e from
the lowest to the highest failure rate under each way of failing) and the figure: g_e against the
failure rate, one line per fleet size, one panel per way of failing."""

from __future__ import annotations

import math

import pandas as pd

from analysis.metrics import percent
from analysis.report import EDGE
from analysis.studies.plots import line_with_band, percent_axis
from analysis.studies.sizing import missing, ranges_overlap, reference_fleet
from analysis.studies.text import ask, listing, num, range_text
from model.parameters import Parameters

PANEL_TITLES = {"stop": "failed robots stop (and stay as obstacles)", "remove": "failed robots removed"}
MODE_WORDS = {"stop": "when a failed robot stops where it is", "remove": "when it is removed"}


def expected_failures(n_robots: int, rate: float, duration: float) -> float:
    """Failures in a run if each of n robots fails once at most after an exponential time of mean
    3600 / rate s: n (1 - exp(-rate duration / 3600))."""
    return n_robots * -math.expm1(-rate * duration / 3600.0)


def with_expected_failures(table: pd.DataFrame, runs: pd.DataFrame, columns: list[str],
                           fixed: dict) -> pd.DataFrame:
    """``table`` (one row per configuration of ``columns``) with ``failures_expected`` when robots
    are never repaired (``repair_time`` 0 and not varied), each failing once at most."""
    repair = fixed.get("repair_time", Parameters.spec("repair_time").default)
    if "repair_time" in runs.columns or repair != 0:
        return table
    duration = runs.groupby(columns, sort=True)["duration_s"].mean().reset_index()
    table = table.merge(duration, on=columns, how="left")
    table["failures_expected"] = [expected_failures(n, r, d) for n, r, d in zip(
        table["n_robots"], table["failure_rate"], table["duration_s"])]
    return table.drop(columns="duration_s")


def failures_answer(table: pd.DataFrame) -> str:
    """g_e at the reference fleet from the lowest to the highest failure rate under each way of
    failing, the failures and dropped items per run, whether the change and the two ways differ
    beyond the replicate spread, and g_e at the highest rate for every fleet size."""
    n = reference_fleet(table["n_robots"])
    lo_rate, hi_rate = float(table["failure_rate"].min()), float(table["failure_rate"].max())
    modes = list(dict.fromkeys(table["failure_mode"]))
    start = "with no failures" if lo_rate == 0 else f"at {num(lo_rate)} failures per robot-hour"
    lines = []
    if lo_rate == hi_rate:
        lines.append(f"Only one failure rate was run ({num(lo_rate)} per robot-hour); at {n} "
                     f"robots g_e is " + listing([f"{percent(_row(table, m, n, lo_rate)['g_e'])} "
                                                  f"({m})" for m in modes]) + ".")
        return ask("failures", lines)
    parts, counts = [], []
    for k, mode in enumerate(modes):
        lo, hi = _row(table, mode, n, lo_rate), _row(table, mode, n, hi_rate)
        words = MODE_WORDS.get(mode, f"with failure_mode {mode}")
        head = f"to {percent(hi['g_e'])} " + (f"at {num(hi_rate)} failures per robot-hour " if k == 0
                                           else "") + words
        parts.append(f"{head} ({_change_spread(lo, hi)})")
        counts.append(_counts_text(hi, mode))
    lines.append(f"At {n} robots g_e goes from {percent(_row(table, modes[0], n, lo_rate)['g_e'])} "
                 f"{start} " + ", and ".join(parts) + ".")
    counts = [c for c in counts if c]
    if counts:
        lines.append(f"At {num(hi_rate)} failures per robot-hour and {n} robots: "
                     + "; ".join(counts) + ".")
    if len(modes) >= 2:
        a, b = (_row(table, m, n, hi_rate) for m in modes[:2])
        within = ranges_overlap((a["min"], a["max"]), (b["min"], b["max"]))
        lines.append(f"At {num(hi_rate)} per robot-hour, {modes[0]} and {modes[1]} differ by "
                     + ("less than the replicate spread (their min–max ranges overlap)." if within
                        else "more than the replicate spread (their min–max ranges do not "
                        "overlap)."))
    by_size = []
    for mode in modes:
        rows = table[(table["failure_mode"] == mode) & (table["failure_rate"] == hi_rate)]
        by_size.append(f"{mode}: " + ", ".join(f"{int(r['n_robots'])} robots {percent(r['g_e'])}"
                                               for _, r in rows.iterrows()))
    lines.append(f"At {num(hi_rate)} failures per robot-hour by fleet size, " + "; ".join(by_size)
                 + ".")
    return ask("failures", lines)


def _row(table: pd.DataFrame, mode: str, n: int, rate: float) -> pd.Series:
    part = table[(table["failure_mode"] == mode) & (table["n_robots"] == n)
                 & (table["failure_rate"] == rate)]
    if part.empty:
        return pd.Series({"g_e": math.nan, "min": math.nan, "max": math.nan})
    return part.iloc[0]


def _change_spread(lo: pd.Series, hi: pd.Series) -> str:
    if abs(hi["g_e"] - lo["g_e"]) <= EDGE:
        return "no change"
    if ranges_overlap((lo["min"], lo["max"]), (hi["min"], hi["max"])):
        return "within the replicate spread: the min–max ranges overlap"
    return f"beyond the replicate spread: min–max {range_text(lo['min'], lo['max'])} against " \
           f"{range_text(hi['min'], hi['max'])}"


def _counts_text(row: pd.Series, mode: str) -> str:
    """'stop: 11.8 failures per run (11.8 expected), 3.2 carried items dropped' from a row."""
    bits = []
    if not missing(row.get("failures_mean")):
        bits.append(f"{row['failures_mean']:.1f} failures per run")
        if not missing(row.get("failures_expected")):
            bits[-1] += f" ({row['failures_expected']:.1f} expected)"
    if not missing(row.get("items_dropped_mean")):
        bits.append(f"{row['items_dropped_mean']:.1f} carried items dropped")
    if not missing(row.get("robots_failed_mean")):
        bits.append(f"{row['robots_failed_mean']:.1f} robots down at the end")
    return f"{mode}: " + ", ".join(bits) if bits else ""


def failures_figure(table: pd.DataFrame):
    """g_e against the failure rate, one line per fleet size, one panel per way of failing."""
    import matplotlib.pyplot as plt

    modes = list(dict.fromkeys(table["failure_mode"]))
    fig, axes = plt.subplots(1, len(modes), figsize=(5.2 * len(modes), 3.8), dpi=150,
                             sharey=True, squeeze=False)
    for ax, mode in zip(axes[0], modes):
        for n, part in table[table["failure_mode"] == mode].groupby("n_robots", sort=True):
            line_with_band(ax, part, "failure_rate", 0.15, marker="o", ms=3,
                            label=f"{int(n)} robots")
        ax.set_xlabel("failures per robot-hour")
        ax.set_title(PANEL_TITLES.get(mode, f"failure_mode {mode}"), fontsize=9)
        ax.legend(fontsize=7, frameon=False)
    for ax in axes[0]:  # after every panel is drawn: set_ylim would freeze the shared scale
        percent_axis(ax)
    fig.suptitle("Robot failures: lost items vs failure rate (band: replicates' min–max)",
                 fontsize=10)
    return fig
