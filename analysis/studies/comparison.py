"""The policies side by side: the loads of a policies table and their names, g_e of each policy
per load and fleet size with the lowest and the verdict, the comparison paired by seed with the
paper's rule, and its markdown table."""

from __future__ import annotations

import math

import pandas as pd

from analysis.metrics import percent
from analysis.report import EDGE
from analysis.studies.markdown import markdown_table, value_column
from analysis.studies.registry import LOAD
from analysis.studies.sizing import ranges_overlap, select
from analysis.studies.text import num


def loads(frame: pd.DataFrame) -> list[dict]:
    """The loads of a policies table (its values of ``LOAD``, the columns it has), from the fewest
    items per minute up; [{}] when it has no load column (one unnamed load)."""
    columns = [c for c in LOAD if c in frame.columns]
    if not columns:
        return [{}]
    keys = frame[columns].drop_duplicates().to_dict("records")
    return sorted(keys, key=lambda k: (-k.get("arrival_mean", 0.0), k.get("arrival_sd", 0.0)))


def load_names(keys: list[dict]) -> list[tuple[str, str]]:
    """(short, full) names of the loads: '15 items per minute' and '15 items per minute (mean gap
    4 s, sd 1 s)'; the short name says the sd too when two loads have the same rate."""
    rates = [num(round(60.0 / k["arrival_mean"], 2)) if "arrival_mean" in k else "" for k in keys]
    names = []
    for key, rate in zip(keys, rates):
        if not key:
            names.append(("", ""))
            continue
        gap = [f"mean gap {num(key['arrival_mean'])} s"] if "arrival_mean" in key else []
        gap += [f"sd {num(key['arrival_sd'])} s"] if "arrival_sd" in key else []
        short = f"{rate} items per minute" if rate else ", ".join(gap)
        if rate and rates.count(rate) > 1 and "arrival_sd" in key:
            short += f" (sd {num(key['arrival_sd'])} s)"
        names.append((short, f"{rate} items per minute ({', '.join(gap)})" if rate else short))
    return names


def policy_comparison(table: pd.DataFrame, runs: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per load (the ``LOAD`` columns the table has) and fleet size: g_e of each policy, the one
    with the lowest g_e (``best``), the policies whose min–max range over the replicates overlaps
    the best one's (``winners``, the best included) and the verdict: 'clear' (some policy loses
    more beyond the replicate spread: its best replicate loses more than the best policy's worst),
    'within spread' (every range overlaps the best one's: no winner) or 'tie' (the same g_e for
    all).

    With ``runs``, also the comparison paired by seed with the paper's rule (replicate r has the
    same arrivals and starting positions under every policy): ``less_P``, ``same_P``, ``more_P``,
    the replicates in which policy P lost a smaller, the same or a larger share than the paper's
    rule at that fleet size. Pairing removes the run-to-run noise the min–max ranges carry, so a
    steady small gain shows there even when the ranges overlap."""
    policies = list(dict.fromkeys(table["policy"]))
    rows = []
    for key in loads(table):
        load_runs = None if runs is None else select(runs, key)
        rate = {"items_per_minute": 60.0 / key["arrival_mean"]} if "arrival_mean" in key else {}
        for n, part in select(table, key).groupby("n_robots", sort=True):
            part = part.set_index("policy")
            best, winners, verdict = best_of(part)
            row = {**key, **rate, "n_robots": int(n),
                   **{f"g_e_{p}": part["g_e"].get(p, math.nan) for p in policies},
                   "best": best, "winners": ", ".join(winners), "verdict": verdict}
            if load_runs is not None and "paper" in policies:
                row.update(paired_with_paper(load_runs[load_runs["n_robots"] == n], policies))
            rows.append(row)
    frame = pd.DataFrame(rows)
    if "items_per_minute" in frame.columns:  # beside the mean gap, as in the other tables
        frame.insert(1, "items_per_minute", frame.pop("items_per_minute"))
    return frame


def paired_with_paper(runs: pd.DataFrame, policies: list[str]) -> dict:
    """For each policy but the paper's: in how many replicates it lost less, the same (up to
    ``EDGE``) or more than the paper's rule (the runs of one fleet size, paired by replicate)."""
    ratio = runs.pivot_table(index="replicate", columns="policy", values="lost_ratio")
    out = {}
    for p in policies:
        if p == "paper" or p not in ratio or "paper" not in ratio:
            continue
        d = (ratio[p] - ratio["paper"]).dropna()
        out[f"less_{p}"] = int((d < -EDGE).sum())
        out[f"more_{p}"] = int((d > EDGE).sum())
        out[f"same_{p}"] = int(len(d) - out[f"less_{p}"] - out[f"more_{p}"])
    return out


def best_of(part: pd.DataFrame) -> tuple[str, list[str], str]:
    """(best, winners, verdict) of rows indexed by name with g_e, min and max (see
    ``policy_comparison``)."""
    if len(part) < 2 or part["g_e"].max() - part["g_e"].min() <= EDGE:
        return "", [], "tie"
    best = str(part["g_e"].idxmin())
    lowest = (part.loc[best, "min"], part.loc[best, "max"])
    winners = [str(p) for p, r in part.iterrows() if ranges_overlap(lowest, (r["min"], r["max"]))]
    return best, winners, "clear" if len(winners) < len(part) else "within spread"


def comparison_markdown(comparison: pd.DataFrame) -> str:
    """g_e of each policy side by side per load and fleet size, the lowest and the verdict."""
    policies = [c[4:] for c in comparison.columns if c.startswith("g_e_")]
    columns = [value_column(c) for c in ("arrival_mean", "items_per_minute", "arrival_sd")
               if c in comparison.columns]
    columns += [("robots", "---:", lambda r: int(r["n_robots"]))]
    columns += [(f"{p} g_e (%)", "---:", lambda r, p=p: percent(r[f"g_e_{p}"], ""))
                for p in policies]
    columns += [(f"{p} vs paper: less/same/more", "---:",
                 lambda r, p=p: f"{r[f'less_{p}']}/{r[f'same_{p}']}/{r[f'more_{p}']}")
                for p in policies if f"less_{p}" in comparison.columns]
    columns += [("lowest", ":---", lambda r: r["best"] or "(tie)"),
                ("verdict", ":---", lambda r: r["verdict"]),
                ("lose least (beyond the spread of the rest)", ":---",
                 lambda r: r["winners"] if r["verdict"] == "clear" else "")]
    return markdown_table(comparison, columns)
