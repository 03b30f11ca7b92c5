"""Fig. 4 of the paper from a results table: boxplots of the lost-item ratio against fleet size;
and ``save_figure``, which writes every figure of the analysis to its files."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from model.files import atomic_write

#: the formats of Fig. 4a, 4b and 4ab
FORMATS = ("png", "svg", "pdf")
COLOURS = {False: "#f4a582", True: "#92c5de"}
TITLES = {False: "without the corridor rule", True: "with the corridor rule (§4)"}
#: the seed of the replicates' sideways jitter, so that the same runs draw the same figure
JITTER_SEED = 0


def _paper_theme() -> None:
    """seaborn's theme for Fig. 4 (seaborn is imported only where it draws: the world's pictures,
    saved with ``save_figure`` too, and the live app that draws them do without it)."""
    import seaborn as sns

    sns.set_theme(style="ticks", context="paper")


def _box(ax, runs: pd.DataFrame, sizes: list[int], colour: str) -> None:
    import seaborn as sns

    data = runs.assign(lost_pct=100 * runs["lost_ratio"])
    sns.boxplot(data=data, x="n_robots", y="lost_pct", order=sizes, ax=ax, color=colour,
                width=0.6, linewidth=0.8, fliersize=0, whis=1.5)
    # seaborn jitters the points with numpy's global generator: seed it for this plot alone
    state = np.random.get_state()
    np.random.seed(JITTER_SEED)
    try:
        sns.stripplot(data=data, x="n_robots", y="lost_pct", order=sizes, ax=ax, color="k",
                      size=2.5, alpha=0.6, jitter=0.15)
    finally:
        np.random.set_state(state)
    ax.set_xlabel("number of robots")
    ax.set_ylabel("lost items (% of items picked or lost)")
    ax.grid(axis="y", lw=0.4, alpha=0.5)


def boxplot_figures(runs: pd.DataFrame, out: str | Path, stem: str = "fig4") -> list[Path]:
    """Write ``fig4a`` (rule off), ``fig4b`` (rule on) and ``fig4ab`` (both) as PNG, SVG, PDF."""
    out = Path(out)
    _paper_theme()
    sizes = sorted(runs["n_robots"].unique())
    written: list[Path] = []
    rules = [r for r in (False, True) if (runs["corridor_rule"] == r).any()]
    for rule, letter in ((False, "a"), (True, "b")):
        if rule not in rules:
            continue
        fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=200)
        _box(ax, runs[runs["corridor_rule"] == rule], sizes, COLOURS[rule])
        ax.set_title(f"Fig. 4{letter}: lost items vs fleet size, {TITLES[rule]}", fontsize=9)
        written += save_figure(fig, out / f"{stem}{letter}")
    if len(rules) == 2:
        written += save_figure(fig4_figure(runs), out / f"{stem}ab")
    return written


def fig4_figure(runs: pd.DataFrame):
    """Fig. 4a and 4b side by side (shared y axis): a Figure for a notebook or a file."""
    _paper_theme()
    sizes = sorted(runs["n_robots"].unique())
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), dpi=200, sharey=True)
    for ax, rule, letter in zip(axes, (False, True), "ab"):
        _box(ax, runs[runs["corridor_rule"] == rule], sizes, COLOURS[rule])
        ax.set_title(f"({letter}) {TITLES[rule]}", fontsize=9)
    axes[1].set_ylabel("")
    fig.suptitle("Lost items vs number of robots (boxes: replicates)", fontsize=10)
    return fig


def save_figure(fig, base: Path, formats: tuple[str, ...] = FORMATS,
                tight_layout: bool = True) -> list[Path]:
    """Write ``fig`` as ``base`` with each format's suffix (``base`` may carry one already), each
    file atomically, and close it; tight_layout first unless told not to. Returns the paths."""
    if tight_layout:
        fig.tight_layout()
    paths = []
    for fmt in formats:
        path = Path(base).with_suffix(f".{fmt}")
        atomic_write(path, lambda tmp, fmt=fmt: fig.savefig(tmp, format=fmt, bbox_inches="tight"))
        paths.append(path)
    plt.close(fig)
    return paths
