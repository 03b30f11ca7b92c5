"""What the studies' figures share: the percent axis with the thresholds marked, and a g_e line
with the replicates' min–max as a band."""

from __future__ import annotations

import pandas as pd

from analysis.studies.registry import THRESHOLDS
from analysis.studies.text import tpct


def percent_axis(ax, thresholds: bool = True) -> None:
    if thresholds:
        for t, style in zip(THRESHOLDS, (":", "--")):
            ax.axhline(100 * t, color="0.5", lw=0.7, ls=style)
            ax.annotate(f"{tpct(t)}", (1.0, 100 * t), xycoords=("axes fraction", "data"),
                        fontsize=6, color="0.4", xytext=(2, 0), textcoords="offset points",
                        va="center")
    ax.set_ylabel("lost items g_e (%)")
    ax.set_ylim(bottom=0)
    ax.grid(lw=0.3, alpha=0.5)


def line_with_band(ax, part: pd.DataFrame, x: str, alpha: float, **style) -> None:
    """g_e (%) of ``part`` against column ``x``, with the replicates' min–max as a band."""
    line, = ax.plot(part[x], 100 * part["g_e"], lw=1.2, **style)
    ax.fill_between(part[x], 100 * part["min"], 100 * part["max"], color=line.get_color(),
                    alpha=alpha, lw=0)
