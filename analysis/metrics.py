"""The paper's global evaluation value g_e (Eq. 9), the summary table of a sweep, and ``percent``,
which every table and sentence of the analysis prints a ratio with."""

from __future__ import annotations

import pandas as pd

GROUP = ["n_robots", "corridor_rule"]


def global_evaluation(runs: pd.DataFrame, by: list[str] | None = None) -> pd.DataFrame:
    """Eq. 9 per configuration: g_e = (1/R) sum over the R replicates of n_lost / n_tot.

    ``runs`` has one row per run with a ``lost_ratio`` column (n_lost / n_tot of that run). Returns
    one row per configuration with g_e (the mean), the median, quartiles, min, max and the number
    of replicates, plus the mean overlapping robot pairs and corridor incursions where present.
    """
    by = list(by) if by is not None else [c for c in GROUP if c in runs.columns]
    if runs.empty:
        raise ValueError("global_evaluation: the results table has no runs")
    g = runs.groupby(by, sort=True)
    lr = g["lost_ratio"]
    table = pd.DataFrame({
        "replicates": lr.size(),
        "g_e": lr.mean(),
        "median": lr.median(),
        "q1": lr.quantile(0.25),
        "q3": lr.quantile(0.75),
        "min": lr.min(),
        "max": lr.max(),
    })
    for column, name in (("items_total", "items_total_mean"),
                         ("overlap_pairs_mean", "overlap_pairs_mean"),
                         ("corridor_incursions", "corridor_incursions_mean"),
                         *((c, c) for c in CROWDING)):
        if column in runs.columns:
            table[name] = g[column].mean()
    return table.reset_index()


#: the crowding read-outs of a run (means over the replicates), shown where a results table has them
CROWDING = {"contacts_mean": "pairs in contact", "speed_ratio_mean": "speed achieved / commanded",
            "stalled_share": "stalled moves (%)", "s1_lower_share": "s1 in lower half (%)"}
STATS = {"n_robots", "corridor_rule", "replicates", "g_e", "median", "q1", "q3", "min", "max",
         "items_total_mean", "overlap_pairs_mean", "corridor_incursions_mean", *CROWDING,
         "longest_stall_s", "coverage_mean", "contacts_max"}


def percent(ratio: float, unit: str = " %") -> str:
    """A ratio in percent with two decimals: 0.0123 -> '1.23 %' (``unit`` '' in a table's cell, as
    its header says %); 'n/a' when it is missing."""
    return "n/a" if ratio is None or pd.isna(ratio) else f"{100 * ratio:.2f}{unit}"


def summary_markdown(table: pd.DataFrame) -> str:
    """The g_e table as markdown: one row per configuration (other varied parameters first, then
    the fleet size), g_e and spread for each rule."""
    extra = [c for c in table.columns if c not in STATS]
    crowding = [c for c in CROWDING if c in table.columns]
    lines = ["| " + "".join(f"{c} | " for c in extra) + "robots | rule | replicates | g_e (%) | "
             "median (%) | IQR (%) | min–max (%) | overlapping pairs | s3 corridor entries |"
             + "".join(f" {CROWDING[c]} |" for c in crowding),
             "|" + "---:|" * len(extra) + "---:|:---:|---:|---:|---:|---:|---:|---:|---:|"
             + "---:|" * len(crowding)]
    for _, r in table.iterrows():
        rule = "on" if r["corridor_rule"] else "off"
        cells = "".join(f"{_cell(r[c])} | " for c in extra)
        ge, median, q1, q3, lo, hi = (percent(r[c], "") for c in ("g_e", "median", "q1", "q3",
                                                                    "min", "max"))
        lines.append(
            f"| {cells}{int(r['n_robots'])} | {rule} | {int(r['replicates'])} | {ge} | {median} | "
            f"{q1}–{q3} | {lo}–{hi} | "
            f"{r.get('overlap_pairs_mean', float('nan')):.2f} | "
            f"{r.get('corridor_incursions_mean', float('nan')):.1f} |"
            + "".join(f" {_crowding_cell(c, r[c])} |" for c in crowding))
    return "\n".join(lines) + "\n"


def _cell(value) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def _crowding_cell(column: str, value: float) -> str:
    return f"{100 * value:.1f}" if column.endswith("share") else f"{value:.2f}"
