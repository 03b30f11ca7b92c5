"""The camera study: what does a real camera cost? Each configuration's imperfection (the factor)
and its level, the levels at which g_e stays at or below 1 %, the answer, the table and the figure:
g_e against each imperfection's level, one line per fleet size."""

from __future__ import annotations

import math

import pandas as pd

from analysis.metrics import percent
from analysis.report import EDGE
from analysis.studies.markdown import GE_COLUMNS, markdown_table
from analysis.studies.plots import line_with_band, percent_axis
from analysis.studies.sizing import ranges_overlap
from analysis.studies.text import ask, listing, num, range_text

#: the camera's imperfections, each made worse alone: (factor, its column, its ideal value)
CAMERA_FACTORS = (("noise", "camera_noise", 0.0), ("noise, grip margin 2σ", "camera_noise", 0.0),
                  ("latency", "camera_latency", 0), ("drops", "camera_drop", 0.0),
                  ("camera rate", "camera_every", 1))
CAMERA_COLUMNS = ("camera_noise", "camera_latency", "camera_drop", "camera_every")
CAMERA_UNITS = {"noise": "σ (L)", "noise, grip margin 2σ": "σ (L)", "latency": "steps late",
                "drops": "share missing", "camera rate": "steps between frames"}


def camera_factor(row) -> str:
    """Which imperfection a configuration of the camera study has ('ideal': none)."""
    worse = [c for c in CAMERA_COLUMNS if row[c] != {"camera_every": 1}.get(c, 0)]
    if not worse:
        return "ideal"
    if len(worse) > 1:
        return "mixed"
    name = {"camera_noise": "noise", "camera_latency": "latency", "camera_drop": "drops",
            "camera_every": "camera rate"}[worse[0]]
    if name == "noise" and row["grip_margin"] > 0:
        return "noise, grip margin 2σ"
    return name


def camera_factors(table: pd.DataFrame) -> pd.DataFrame:
    """The camera study's table with each configuration's ``factor`` (``camera_factor``) and
    ``level`` (the value of that factor's parameter; 0 or 1 step for the ideal camera), by fleet
    size, factor and level."""
    table = table.copy()
    table["factor"] = [camera_factor(r) for _, r in table.iterrows()]
    column = {name: col for name, col, _ in CAMERA_FACTORS}
    table["level"] = [float(r[column[f]]) if f in column else math.nan
                      for f, (_, r) in zip(table["factor"], table.iterrows())]
    order = {name: k for k, (name, _, _) in enumerate(CAMERA_FACTORS)}
    table["_order"] = table["factor"].map(lambda f: -1 if f == "ideal" else order.get(f, 99))
    table = table.sort_values(["n_robots", "_order", "level"], kind="stable")
    return table.drop(columns="_order").reset_index(drop=True)


def camera_curve(table: pd.DataFrame, n: int, factor: str) -> pd.DataFrame:
    """One factor's rows at fleet size n, from the ideal camera (its level 0, or 1 step) up."""
    part = table[table["n_robots"] == n]
    ideal = part[part["factor"] == "ideal"].copy()
    ideal["level"] = 1.0 if factor == "camera rate" else 0.0
    return pd.concat([ideal, part[part["factor"] == factor]]).sort_values("level")


def camera_level_text(factor: str, level: float) -> str:
    if factor == "noise, grip margin 2σ":
        return f"σ = {num(level)} L (margin {num(2 * level)} L)"
    if factor.startswith("noise"):
        return f"σ = {num(level)} L"
    if factor == "latency":
        return f"{int(level)} steps"
    if factor == "drops":
        return f"{100 * level:g} %"
    return f"every {int(level)} steps"


def camera_tolerance(table: pd.DataFrame, threshold: float = 0.01) -> pd.DataFrame:
    """Per fleet size and imperfection: the levels tried whose g_e is at or below ``threshold``
    and those over it (the curves need not rise steadily: 5 replicates of a few hundred items)."""
    rows = []
    for n in sorted(table["n_robots"].unique()):
        for factor, _, _ in CAMERA_FACTORS:
            curve = camera_curve(table, n, factor)
            curve = curve[curve["factor"] != "ideal"]
            if curve.empty:
                continue
            ok = curve["g_e"] <= threshold + EDGE
            rows.append({"n_robots": int(n), "factor": factor,
                         "within": curve.loc[ok, "level"].tolist(),
                         "over": curve.loc[~ok, "level"].tolist()})
    return pd.DataFrame(rows)


def _levels_text(factor: str, levels: list) -> str:
    return listing([camera_level_text(factor, v) for v in levels])


def camera_answer(table: pd.DataFrame) -> str:
    """g_e of the ideal camera and of every level of each imperfection, per fleet size; whether
    the worst level differs from the ideal beyond the replicate spread; at which levels g_e stays
    at or below 1 %."""
    lines = []
    tolerance = camera_tolerance(table)
    for n in sorted(int(n) for n in table["n_robots"].unique()):
        part = table[table["n_robots"] == n]
        ideal = part[part["factor"] == "ideal"]
        if ideal.empty:
            continue
        base = ideal.iloc[0]
        words = [_factor_text(table, n, factor, base) for factor, _, _ in CAMERA_FACTORS]
        head = (f"At {n} robots the ideal camera loses {percent(base['g_e'])} (min–max "
                f"{range_text(base['min'], base['max'])}; the closed loop with a perfect camera).")
        if base["g_e"] > 0.01 + EDGE:
            head += (" That is over 1 % already, so no level of an imperfection can be said to "
                     "keep it there.")
        elif not tolerance.empty:
            head += _tolerance_text(tolerance[tolerance["n_robots"] == n])
        lines.append(" ".join([head, *(w for w in words if w)]))
    return ask("camera", lines or ["No ideal-camera runs found."])


def _factor_text(table: pd.DataFrame, n: int, factor: str, base: pd.Series) -> str:
    """'Latency: 0.50 % at 5 steps, 1.20 % at 10 steps (all within the ideal camera's spread).'
    ('' when the factor was not tried at n robots)."""
    curve = camera_curve(table, n, factor)
    curve = curve[curve["factor"] != "ideal"]
    if curve.empty:
        return ""
    worst = curve.iloc[-1]
    beyond = not ranges_overlap((base["min"], base["max"]), (worst["min"], worst["max"]))
    return f"{factor.capitalize()}: " + ", ".join(
        f"{percent(r['g_e'])} at {camera_level_text(factor, r['level'])}"
        for _, r in curve.iterrows()) + (" (the worst level beyond the replicate spread of the "
                                         "ideal camera)." if beyond else " (all within the "
                                         "ideal camera's spread).")


def _tolerance_text(tolerance: pd.DataFrame) -> str:
    """' It stays at or below 1 % with noise at every level tried; drops at no level tried.' from
    the rows of one fleet size of ``camera_tolerance``."""
    said = []
    for _, r in tolerance.iterrows():
        if r["within"] and not r["over"]:
            said.append(f"{r['factor']} at every level tried")
        elif r["within"]:
            said.append(f"{r['factor']} at {_levels_text(r['factor'], r['within'])} "
                        f"(not at {_levels_text(r['factor'], r['over'])})")
        else:
            said.append(f"{r['factor']} at no level tried")
    return " It stays at or below 1 % with " + "; ".join(said) + "."


def camera_markdown(table: pd.DataFrame) -> str:
    columns = [("robots", "---:", lambda r: int(r["n_robots"])),
               ("camera", ":---", lambda r: "ideal" if r["factor"] == "ideal" else
                f"{r['factor'].split(',')[0]} {camera_level_text(r['factor'], r['level'])}"
                if r["factor"] != "mixed" else "mixed"),
               *GE_COLUMNS]
    for c, head in (("grip_misses_mean", "grips missed per run"),
                    ("tracks_lost_mean", "robots lost from view per run")):
        if c in table.columns:
            columns.append((head, "---:", lambda r, c=c: f"{r[c]:.1f}"))
    return markdown_table(table, columns)


def camera_figure(table: pd.DataFrame):
    """g_e against each imperfection's level (one panel each; noise with and without the grip
    margin), one line per fleet size, the replicates' min–max as a band."""
    import matplotlib.pyplot as plt

    panels = (("noise", ("noise", "noise, grip margin 2σ")), ("latency", ("latency",)),
              ("drops", ("drops",)), ("camera rate", ("camera rate",)))
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8), dpi=150, sharey=True, squeeze=False)
    sizes = sorted(int(n) for n in table["n_robots"].unique())
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (title, factors) in zip(axes[0], panels):
        for i, n in enumerate(sizes):
            for k, factor in enumerate(factors):
                curve = camera_curve(table, n, factor)
                if len(curve) < 2:
                    continue
                line_with_band(ax, curve, "level", 0.12, marker="os"[k], ms=3,
                                ls=("-", "--")[k], color=colours[i % len(colours)],
                                label=f"{n} robots" + (", grip margin 2σ" if k else ""))
        ax.set_xlabel(CAMERA_UNITS[factors[0]])
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7, frameon=False)
    for ax in axes[0]:
        percent_axis(ax)
    fig.suptitle("The closed loop through a real camera: lost items vs each imperfection "
                 "(band: replicates' min–max)", fontsize=10)
    return fig
