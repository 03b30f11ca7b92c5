"""The capacity study: how many robots for my belt? The answer (the smallest fleet at each arrival
rate and belt speed, per threshold) and the figure: robots needed against the arrival rate."""

from __future__ import annotations

import math

import pandas as pd

from analysis.studies.registry import STUDIES, THRESHOLDS, label
from analysis.studies.sizing import missing, ranges_overlap, sizing_range
from analysis.studies.text import fleet_text, listing, num, spread_note, tpct


def capacity_answer(sizing: pd.DataFrame) -> str:
    """Per threshold: at each arrival rate and belt speed the robots needed (and the replicate
    spread); then where larger fleets go over the threshold again, and whether the belt speeds'
    different fleets differ within or beyond the replicate spread."""
    lines = [f"**{STUDIES['capacity'].question}** With Poisson arrivals, the smallest fleet:"]
    notes = []
    rates = sizing.sort_values("items_per_minute", kind="stable")
    for t in THRESHOLDS:
        lab = label(t)
        per_rate, again, within, beyond = [], [], [], []
        for gap, part in rates.groupby("arrival_mean", sort=False):
            rate = f"{num(round(60 / gap, 2))} items/min"
            cells = [f"{fleet_text(r[f'n_{lab}'], r['largest_fleet'])} at {num(r['belt_speed'])} "
                     f"L/s{spread_note(r, t)}" for _, r in part.iterrows()]
            per_rate.append(f"{rate}: " + ", ".join(cells))
            closes = [f"{int(r[f'above_again_{lab}'])} robots ({num(r['belt_speed'])} L/s)"
                      for _, r in part.iterrows() if not missing(r[f"above_again_{lab}"])]
            if closes:
                again.append(f"at {rate} from {listing(closes)}")
            verdict = speeds_verdict(part, t)
            (within if verdict == "within" else beyond if verdict == "beyond" else []).append(rate)
        lines.append(f"- g_e ≤ {tpct(t)}: " + "; ".join(per_rate) + ".")
        if again:
            notes.append(f"Larger fleets go over {tpct(t)} again: " + "; ".join(again) + ".")
        for rates_, words in ((within, "within"), (beyond, "beyond")):
            if rates_:
                notes.append(f"Where the belt speeds need different fleets for {tpct(t)}, the "
                             f"difference is {words} the replicate spread ({listing(rates_)}).")
    return "\n".join(lines) + ("\n\n" + " ".join(notes) if notes else "")


def speeds_verdict(part: pd.DataFrame, threshold: float) -> str:
    """At one arrival rate: '' if the belt speeds need the same fleet (or there is one speed),
    'within' if their fleets differ but the replicate spreads overlap, else 'beyond'."""
    lab = label(threshold)
    rows = [r for _, r in part.iterrows()]
    needs = {None if missing(r[f"n_{lab}"]) else int(r[f"n_{lab}"]) for r in rows}
    if len(rows) < 2 or len(needs) < 2:
        return ""
    spreads = [sizing_range(r, threshold) for r in rows]
    return "within" if all(ranges_overlap(a, b) for a in spreads for b in spreads) else "beyond"


def capacity_figure(sizing: pd.DataFrame):
    """Robots needed against the arrival rate (items per minute), one colour per belt speed, a
    style per threshold; error bars: the replicate spread. A rate where no fleet tried reaches the
    threshold is drawn as an open triangle above the largest fleet."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    fig, ax = plt.subplots(figsize=(7.6, 4.0), dpi=150)
    largest = int(sizing["largest_fleet"].max())
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    speeds = list(dict.fromkeys(sizing["belt_speed"]))
    for i, speed in enumerate(speeds):
        part = sizing[sizing["belt_speed"] == speed].sort_values("items_per_minute")
        for j, (t, style, marker) in enumerate(zip(THRESHOLDS, ("-", "--"), ("o", "s"))):
            _capacity_line(ax, part, t, colours[i % len(colours)], style, marker,
                           offset=0.25 * (2 * i + j - len(speeds)), largest=largest,
                           name=f"{num(speed)} L/s, g_e ≤ {tpct(t)}")
    ax.axhline(largest + 2, color="0.6", lw=0.6, ls=":")
    ax.annotate(f"not reached up to {largest}", (0.0, largest + 2), fontsize=6, color="0.4",
                xycoords=("axes fraction", "data"), xytext=(3, 2), textcoords="offset points")
    ax.set_xlabel("arrival rate (items per minute, Poisson)")
    ax.set_ylabel("robots needed")
    ax.set_ylim(0, largest + 4)
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(lw=0.3, alpha=0.5)
    ax.set_title("Fleet sizing: smallest fleet with g_e ≤ 1 % / 5 % (bars: replicates' spread)",
                 fontsize=9)
    ax.legend(fontsize=7, frameon=False, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def _capacity_line(ax, part, threshold, colour, style, marker, offset, largest, name):
    """One belt speed's robots needed for ``threshold`` against the arrival rate, with the
    replicate spread as error bars (up to the mean curve's fleet at least: replicates whose curves
    go over the threshold again may all reach it with fewer robots); a rate no fleet tried reaches
    is an open triangle above the largest fleet."""
    lab = label(threshold)
    x = part["items_per_minute"].to_numpy(float) + offset
    n = [math.nan if missing(v) else float(v) for v in part[f"n_{lab}"]]
    lo = [math.nan if missing(v) else float(v) for v in part[f"rep_min_{lab}"]]
    hi = [largest + 2 if missing(v) and not missing(m) else (math.nan if missing(v) else float(v))
          for v, m in zip(part[f"rep_max_{lab}"], part[f"rep_min_{lab}"])]
    ax.plot(x, n, ls=style, marker=marker, ms=4, lw=1.1, color=colour, label=name)
    ok = [k for k in range(len(x)) if not math.isnan(n[k]) and not math.isnan(lo[k])]
    if ok:
        ax.errorbar([x[k] for k in ok], [n[k] for k in ok], fmt="none", ecolor=colour, lw=0.8,
                    capsize=2, yerr=[[n[k] - lo[k] for k in ok], [max(hi[k] - n[k], 0.0) for k in ok]])
    unreached = [k for k in range(len(x)) if math.isnan(n[k])]
    for k in unreached:  # some replicates reach it though the mean curve does not
        if not math.isnan(lo[k]):
            ax.plot([x[k], x[k]], [lo[k], largest + 2], ls=":", lw=0.8, color=colour)
            ax.plot([x[k]], [lo[k]], ls="none", marker="_", ms=5, color=colour)
    if unreached:
        ax.plot([x[k] for k in unreached], [largest + 2] * len(unreached), ls="none", marker="^",
                ms=5, mfc="none", color=colour)
