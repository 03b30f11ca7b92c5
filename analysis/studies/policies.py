"""The policies study: would smarter allocation save robots? The answer, per load from the fewest
items per minute up (the smallest fleet under each policy, whether a central allocator saves
robots beyond the replicate spread, g_e at the paper's fleet, which policy is best where, the
comparison paired by seed), and the figure: g_e against fleet size, one line per policy."""

from __future__ import annotations

import math

import pandas as pd

from analysis.metrics import percent
from analysis.report import EDGE
from analysis.studies.comparison import load_names, loads
from analysis.studies.plots import line_with_band, percent_axis
from analysis.studies.registry import LOAD, THRESHOLDS, label
from analysis.studies.sizing import missing, ranges_overlap, reference_fleet, select, sizing_range
from analysis.studies.text import ask, fleet_text, listing, range_text, sizes_text, spread_note, tpct


def policies_answer(table: pd.DataFrame, sizing: pd.DataFrame, comparison: pd.DataFrame,
                    runs: pd.DataFrame | None = None) -> str:
    """Per load, from the fewest items per minute up: the smallest fleet under each policy (and
    its replicate spread), whether a central allocator saves robots beyond the spread, g_e at 16
    robots, which policy is best where, the comparison paired by seed and (with ``runs``) whether
    the central allocators gave the same runs. With two loads or more, how the smallest fleets
    change from one load to the next."""
    keys = loads(sizing)
    lines = []
    for key, (short, full) in zip(keys, load_names(keys)):
        lines += load_paragraphs(select(table, key), select(sizing, key),
                                 select(comparison, key),
                                 None if runs is None else select(runs, key), short, full)
    if len(keys) > 1:
        lines.append(across_loads_text(sizing))
    return ask("policies", lines)


def load_paragraphs(table, sizing, comparison, runs, short: str, full: str) -> list[str]:
    """The answer's paragraphs of one load (``short``, ``full``: its names; '' for none)."""
    lines = []
    for k, t in enumerate(THRESHOLDS):
        items = [f"{fleet_text(r[f'n_{label(t)}'], r['largest_fleet'])} with {r['policy']}"
                 f"{spread_note(r, t)}" for _, r in sizing.iterrows()]
        head = (f"At {full}, the smallest fleet with g_e ≤ {tpct(t)} is " if full and k == 0
                else f"The smallest fleet with g_e ≤ {tpct(t)} is ")
        lines.append(f"{head}{listing(items)}. " + saving_text(sizing, t) + closing_text(sizing, t))
    lines = [" ".join(lines)]
    n = reference_fleet(table["n_robots"])
    at = table[table["n_robots"] == n]
    where = f"At {short} and {n} robots" if short else f"At {n} robots"
    lines.append(f"{where} g_e is " + listing(
        [f"{percent(r['g_e'])} with {r['policy']} (min–max {range_text(r['min'], r['max'])})"
         for _, r in at.iterrows()]) + ". " + best_where_text(comparison))
    lead = f"At {short}, paired by seed" if short else "Paired by seed"
    lines.append((paired_text(comparison, lead) + same_runs_text(runs)).strip())
    return lines


def across_loads_text(sizing: pd.DataFrame) -> str:
    """How each policy's smallest fleet changes from load to load: 'From 15 to 30 items per
    minute, the smallest fleet in robots: for g_e ≤ 1 % paper 10 → 14, greedy 10 → 12 ...'."""
    keys = loads(sizing)
    shorts = [short for short, _ in load_names(keys)]
    rates = [s.removesuffix(" items per minute") for s in shorts]
    span = (f"From {' to '.join(rates)} items per minute" if all(" " not in r for r in rates)
            else f"From {' to '.join(shorts)}")
    bits = []
    for t in THRESHOLDS:
        lab = label(t)
        per = []
        for policy in dict.fromkeys(sizing["policy"]):
            rows = [select(sizing, {**key, "policy": policy}) for key in keys]
            needs = [fleet_text(r.iloc[0][f"n_{lab}"], r.iloc[0]["largest_fleet"], "")
                     if len(r) else "n/a" for r in rows]
            per.append(f"{policy} {' → '.join(needs)}")
        bits.append(f"for g_e ≤ {tpct(t)} {listing(per)}")
    return f"{span}, the smallest fleet in robots: " + "; ".join(bits) + "."


def same_runs_text(runs: pd.DataFrame | None) -> str:
    """' Policies greedy and assignment gave the same lost ratio in every run.' where two policies
    did; for two central allocators that did not, in how many runs they differ and which lost less
    (the runs of one load, paired by fleet size and replicate)."""
    if runs is None or runs.empty:
        return ""
    index = [c for c in (*LOAD, "n_robots", "replicate") if c in runs.columns]
    ratio = runs.pivot_table(index=index, columns="policy", values="lost_ratio")
    policies = [p for p in dict.fromkeys(runs["policy"]) if p in ratio]
    out = []
    for i, a in enumerate(policies):
        for b in policies[i + 1:]:
            d = (ratio[a] - ratio[b]).dropna()
            if (d.abs() <= EDGE).all():
                out.append(f" Policies {a} and {b} gave the same lost ratio in every run.")
            elif "paper" not in (a, b):
                less_a, less_b = int((d < -EDGE).sum()), int((d > EDGE).sum())
                out.append(f" Policies {a} and {b} gave different lost ratios in "
                           f"{less_a + less_b} of {len(d)} runs: {a} lost less in {less_a}, "
                           f"{b} in {less_b}.")
    return "".join(out)


def closing_text(sizing: pd.DataFrame, threshold: float) -> str:
    """' Larger fleets go over 1 % again (from 32 robots with paper, ...).' where they do."""
    lab = label(threshold)
    again = [f"{int(r[f'above_again_{lab}'])} robots with {r['policy']}"
             for _, r in sizing.iterrows() if not missing(r[f"above_again_{lab}"])]
    if not again:
        return ""
    return f" Larger fleets go over {tpct(threshold)} again: from {listing(again)}."


def saving_text(sizing: pd.DataFrame, threshold: float) -> str:
    """Whether a central allocator reaches the threshold with fewer robots than the paper's rule,
    and whether that saving is beyond the replicate spread."""
    lab = label(threshold)
    rows = {r["policy"]: r for _, r in sizing.iterrows()}
    if "paper" not in rows or len(rows) < 2:
        return ""
    largest = int(sizing["largest_fleet"].max())
    need = {p: math.inf if missing(r[f"n_{lab}"]) else int(r[f"n_{lab}"]) for p, r in rows.items()}
    best = min((p for p in rows if p != "paper"), key=lambda p: need[p])
    if math.isinf(need[best]) and math.isinf(need["paper"]):
        return f"No policy reaches it up to {largest} robots."
    if need[best] >= need["paper"]:
        return "No saving: no central allocator reaches it with fewer robots than the paper's rule."
    saved = (f"the paper's rule does not reach it up to {int(rows['paper']['largest_fleet'])} "
             f"robots, {best} does with "
             f"{need[best]}" if math.isinf(need["paper"])
             else f"{best} saves {need['paper'] - need[best]} robots on the paper's rule")
    within = ranges_overlap(sizing_range(rows["paper"], threshold), sizing_range(rows[best], threshold))
    return (f"So {saved}, " + ("but within the replicate spread (the replicates' smallest fleets "
                               "overlap)." if within else "beyond the replicate spread (the "
                               "replicates' smallest fleets do not overlap)."))


def best_where_text(comparison: pd.DataFrame) -> str:
    """Which policy loses least at which fleet sizes, in runs of consecutive sizes."""
    policies = [c[4:] for c in comparison.columns if c.startswith("g_e_")]
    phrases = []
    for (winners, verdict), sizes, values in _runs_of(comparison):
        where = sizes_text(sizes)
        losers = [p for p in policies if p not in winners]
        if verdict == "clear" and len(winners) == 1:
            phrases.append(f"{winners[0]} loses least at {where} robots, beyond the replicate "
                           f"spread (its worst replicate loses less than any of {listing(losers)})")
        elif verdict == "clear":
            phrases.append(f"at {where} robots {listing(list(winners))} lose least (within the "
                           f"replicate spread of each other), and {listing(losers)} more, beyond it")
        elif verdict == "within spread":
            phrases.append(f"at {where} robots the policies differ by less than the replicate "
                           "spread (their min–max ranges overlap), so there is no winner")
        elif all(v <= EDGE for v in values):
            phrases.append(f"at {where} robots no policy loses an item")
        else:
            phrases.append(f"at {where} robots all policies give the same g_e")
    return ("Best where: " + "; ".join(phrases) + ".") if phrases else ""


def _runs_of(comparison: pd.DataFrame):
    """Consecutive rows with the same verdict (and, when clear, the same winners): the key
    (winners, verdict), the fleet sizes and every g_e in the run."""
    out = []
    g_cols = [c for c in comparison.columns if c.startswith("g_e_")]
    for _, r in comparison.iterrows():
        winners = tuple(w for w in r["winners"].split(", ") if w) if r["verdict"] == "clear" else ()
        key = (winners, r["verdict"])
        values = [float(r[c]) for c in g_cols if not missing(r[c])]
        if out and out[-1][0] == key:
            out[-1][1].append(int(r["n_robots"]))
            out[-1][2].extend(values)
        else:
            out.append((key, [int(r["n_robots"])], values))
    return out


def paired_text(comparison: pd.DataFrame, lead: str = "Paired by seed") -> str:
    """The paired comparison with the paper's rule, summed over the fleet sizes (of one load)."""
    bits = []
    for p in [c[5:] for c in comparison.columns if c.startswith("less_")]:
        less, same, more = (int(comparison[f"{k}_{p}"].sum()) for k in ("less", "same", "more"))
        bits.append(f"{p} lost less than the paper's rule in {less} of {less + same + more} "
                    f"runs, the same in {same} and more in {more}")
    if not bits:
        return ""
    return (f"{lead} (replicate r has the same arrivals and starting positions under every "
            "policy): " + "; ".join(bits) + ".")


def policies_figure(table: pd.DataFrame):
    """g_e against fleet size, one line per policy, the replicates' min–max as a band; one panel
    per load (from the fewest items per minute up), on a common scale."""
    import matplotlib.pyplot as plt

    keys = loads(table)
    fig, axes = plt.subplots(1, len(keys), figsize=(5.6 * len(keys), 3.8), dpi=150, sharey=True,
                             squeeze=False)
    styles = [("-", "o", 3), ("--", "s", 5), (":", "^", 6)]  # lines that coincide still show
    for ax, key, (_, full) in zip(axes[0], keys, load_names(keys)):
        part_of_load = select(table, key)
        for k, (policy, part) in enumerate(part_of_load.groupby("policy", sort=False)):
            ls, marker, ms = styles[k % len(styles)]
            line_with_band(ax, part, "n_robots", 0.18, ls=ls, marker=marker, ms=ms,
                            mfc="none" if k else None, label=policy)
        ax.set_xlabel("number of robots")
        if full:
            ax.set_title(full, fontsize=9)
        ax.legend(title="policy", fontsize=7, title_fontsize=7, frameon=False)
    for ax in axes[0]:  # after every panel is drawn: set_ylim would freeze the shared scale
        percent_axis(ax)
    fig.suptitle("Allocation policies: lost items vs fleet size (band: replicates' min–max)",
                 fontsize=10)
    return fig
