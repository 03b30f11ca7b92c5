"""The studies beyond the paper (issue 15, ``fleet study``, docs/studies.md): from the results folder
of one study, a tidy table, figures and a ``summary.md`` that answers the study's question in
numbers taken from the table.

* ``policies``: would smarter allocation save robots? g_e against fleet size under the paper's
  local rule and the central ``greedy`` and ``assignment`` allocators, at each load (a mean gap
  between items, ``arrival_mean``, and its standard deviation, ``arrival_sd``);
* ``failures``: what if robots break? g_e against the failure rate, per fleet size and way of
  failing (``stop``: the robot stays where it broke, an obstacle; ``remove``: it is taken away);
* ``capacity``: how many robots for my belt? the smallest fleet for g_e <= 1 % and <= 5 % at each
  arrival rate (a Poisson stream) and belt speed;
* ``camera`` (issue 16): what does a real camera cost? g_e of the closed loop (the controller fed
  by a camera, ``control/camera.py``) as the camera gets worse one way at a time: tracking noise
  (with and without the controller's grip margin), latency, detection drops, a slower camera.

Definitions, the same in every table and sentence:

* g_e is Eq. 9, the mean lost ratio over the replicates (``analysis.metrics.global_evaluation``).
* The *smallest fleet* for a threshold t is the smallest fleet size tried whose g_e <= t (compared
  up to ``EDGE``, as the report's findings). A curve may dip below t and rise over it again at
  larger fleets (the crowding of Fig. 4 beyond 30 robots): the smallest fleet is still the first
  size at or below t, and the first larger size over t again is reported beside it (``above_again``)
  so that a closing window is not hidden. When no size reaches t the smallest fleet is missing
  (NaN in the CSV files, "none up to N" in the text, N the largest fleet tried).
* Its *replicate spread*: replicate r of every configuration has the same seed (common random
  numbers), so each replicate has a curve of its own, lost ratio against fleet size. Its smallest
  fleet is found the same way, and the spread is the min and max over the replicates. A replicate
  that never reaches t makes the max missing (more than the largest fleet tried) and is counted in
  ``unreached``.
* Two results differ *beyond the replicate spread* only when their min–max ranges over the
  replicates do not overlap; otherwise the text says the difference is within the spread.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from analysis.metrics import global_evaluation
from analysis.report import EDGE, ReportError, load_runs
from model.files import atomic_write, atomic_write_text
from model.parameters import Parameters

#: the g_e thresholds of the fleet sizing: "nearly all items" (finding 2's 1 %) and a looser 5 %
THRESHOLDS = (0.01, 0.05)
#: the paper's fleet: where the policies and failures sentences read g_e (else the nearest size)
REFERENCE_FLEET = 16
#: the columns of a load of the policies study: the mean gap between items and its sd
LOAD = ("arrival_mean", "arrival_sd")


class StudyError(ReportError):
    """A study that does not exist or a folder that is not one (the CLI exits with status 2)."""


@dataclass(frozen=True)
class Study:
    name: str
    question: str
    #: what tells one configuration from another, fleet size included
    columns: tuple[str, ...]
    #: run columns averaged per configuration in the table, where the runs have them
    means: tuple[str, ...] = ()

    @property
    def groups(self) -> list[str]:
        """The columns of one curve against fleet size (a line of the figure, a sizing row)."""
        return [c for c in self.columns if c != "n_robots"]


STUDIES = {
    "policies": Study("policies", "Would smarter allocation save robots?",
                      ("arrival_mean", "arrival_sd", "policy", "n_robots")),
    "failures": Study("failures", "What if robots break?",
                      ("failure_mode", "n_robots", "failure_rate"),
                      ("failures", "items_dropped", "robots_failed")),
    "capacity": Study("capacity", "How many robots for my belt?",
                      ("arrival_mean", "belt_speed", "n_robots")),
    "camera": Study("camera", "What does a real camera cost?",
                    ("camera_noise", "grip_margin", "camera_latency", "camera_drop", "camera_every",
                     "n_robots"), ("grip_misses", "tracks_lost")),
}

#: headers of the markdown tables
HEADERS = {"policy": "policy", "n_robots": "robots", "failure_mode": "failed robot",
           "failure_rate": "failures per robot-hour", "arrival_mean": "mean gap (s)",
           "arrival_sd": "gap sd (s)",
           "items_per_minute": "items per minute", "belt_speed": "belt speed (L/s)",
           "failures_mean": "failures per run", "failures_expected": "expected failures",
           "items_dropped_mean": "items dropped per run",
           "robots_failed_mean": "robots failed at the end"}
PANEL_TITLES = {"stop": "failed robots stop (and stay as obstacles)", "remove": "failed robots removed"}
MODE_WORDS = {"stop": "when a failed robot stops where it is", "remove": "when it is removed"}


def study_of(kind: str) -> Study:
    if kind not in STUDIES:
        raise StudyError(f"study '{kind}': no such study (choose {', '.join(STUDIES)})")
    return STUDIES[kind]


def label(threshold: float) -> str:
    """The column suffix of a threshold: 0.01 -> '1pct'."""
    return f"{100 * threshold:g}pct"


# -- loading ------------------------------------------------------------------------------------------
def load_study(kind: str, folder: str | Path) -> tuple[Study, pd.DataFrame]:
    """The study and the runs of its results folder. A configuration column the sweep held fixed
    (so not in runs.parquet) is filled with its value from experiment.json, else the default."""
    study = study_of(kind)
    runs = load_runs(folder)
    fixed = experiment_parameters(folder)
    for column in study.columns:
        if column not in runs.columns:
            runs[column] = fixed.get(column, Parameters.spec(column).default)
    return study, runs


def experiment_parameters(folder: str | Path) -> dict:
    """The fixed parameters of the folder's experiment.json (empty if it has none)."""
    path = Path(folder) / "experiment.json"
    try:
        return dict(json.loads(path.read_text(encoding="utf-8")).get("fixed", {}))
    except (OSError, ValueError, AttributeError):
        return {}


# -- the tables -------------------------------------------------------------------------------------
def summary_table(runs: pd.DataFrame, study: Study, fixed: dict | None = None) -> pd.DataFrame:
    """One row per configuration: its parameters, g_e (Eq. 9), the median, min and max lost ratio
    over the replicates, their number, and the means of the study's own run columns. Failures:
    also the failures expected if each robot fails once at most (never repaired)."""
    columns = [c for c in study.columns if c in runs.columns]  # (load_study fills them all)
    table = global_evaluation(runs, by=columns)[[*columns, "g_e", "median", "min", "max",
                                                 "replicates"]]
    present = [c for c in study.means if c in runs.columns]
    if present:
        means = runs.groupby(columns, sort=True)[present].mean().add_suffix("_mean").reset_index()
        table = table.merge(means, on=columns, how="left")
    if study.name == "failures":
        repair = (fixed or {}).get("repair_time", Parameters.spec("repair_time").default)
        if "repair_time" not in runs.columns and repair == 0:
            duration = runs.groupby(columns, sort=True)["duration_s"].mean().reset_index()
            table = table.merge(duration, on=columns, how="left")
            table["failures_expected"] = [expected_failures(n, r, d) for n, r, d in zip(
                table["n_robots"], table["failure_rate"], table["duration_s"])]
            table = table.drop(columns="duration_s")
    if "arrival_mean" in table.columns:
        table.insert(table.columns.get_loc("arrival_mean") + 1, "items_per_minute",
                     60.0 / table["arrival_mean"])
    if study.name == "camera":
        return camera_factors(table)
    return ordered(table)


# -- the camera study ---------------------------------------------------------------------------------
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
        words = []
        for factor, _, _ in CAMERA_FACTORS:
            curve = camera_curve(table, n, factor)
            curve = curve[curve["factor"] != "ideal"]
            if curve.empty:
                continue
            worst = curve.iloc[-1]
            beyond = not ranges_overlap((base["min"], base["max"]), (worst["min"], worst["max"]))
            words.append(f"{factor.capitalize()}: " + ", ".join(
                f"{pct(r['g_e'])} at {camera_level_text(factor, r['level'])}"
                for _, r in curve.iterrows()) + (" (the worst level beyond the replicate spread "
                                                 "of the ideal camera)." if beyond else " (all "
                                                 "within the ideal camera's spread)."))
        head = (f"At {n} robots the ideal camera loses {pct(base['g_e'])} (min–max "
                f"{range_text(base['min'], base['max'])}; the run of `fleet run`).")
        if base["g_e"] > 0.01 + EDGE:
            head += (" That is over 1 % already, so no level of an imperfection can be said to "
                     "keep it there.")
        elif not tolerance.empty:
            said = []
            for _, r in tolerance[tolerance["n_robots"] == n].iterrows():
                if r["within"] and not r["over"]:
                    said.append(f"{r['factor']} at every level tried")
                elif r["within"]:
                    said.append(f"{r['factor']} at {_levels_text(r['factor'], r['within'])} "
                                f"(not at {_levels_text(r['factor'], r['over'])})")
                else:
                    said.append(f"{r['factor']} at no level tried")
            head += " It stays at or below 1 % with " + "; ".join(said) + "."
        lines.append(" ".join([head, *words]))
    return _ask("camera", lines or ["No ideal-camera runs found."])


def camera_markdown(table: pd.DataFrame) -> str:
    columns = [("robots", "---:", lambda r: int(r["n_robots"])),
               ("camera", ":---", lambda r: "ideal" if r["factor"] == "ideal" else
                f"{r['factor'].split(',')[0]} {camera_level_text(r['factor'], r['level'])}"
                if r["factor"] != "mixed" else "mixed"),
               ("replicates", "---:", lambda r: int(r["replicates"])),
               ("g_e (%)", "---:", lambda r: f"{100 * r['g_e']:.2f}"),
               ("median (%)", "---:", lambda r: f"{100 * r['median']:.2f}"),
               ("min–max (%)", "---:", lambda r: f"{100 * r['min']:.2f}–{100 * r['max']:.2f}")]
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
                _line_with_band(ax, curve, "level", 0.12, marker="os"[k], ms=3,
                                ls=("-", "--")[k], color=colours[i % len(colours)],
                                label=f"{n} robots" + (", grip margin 2σ" if k else ""))
        ax.set_xlabel(CAMERA_UNITS[factors[0]])
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7, frameon=False)
    for ax in axes[0]:
        _percent_axis(ax)
    fig.suptitle("The closed loop through a real camera: lost items vs each imperfection "
                 "(band: replicates' min–max)", fontsize=10)
    return fig


def expected_failures(n_robots: int, rate: float, duration: float) -> float:
    """Failures in a run if each of n robots fails once at most after an exponential time of mean
    3600 / rate s: n (1 - exp(-rate duration / 3600))."""
    return n_robots * -math.expm1(-rate * duration / 3600.0)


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
        part, part_runs = _select(table, key), _select(runs, key)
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


def _select(frame: pd.DataFrame, key: dict) -> pd.DataFrame:
    mask = pd.Series(True, index=frame.index)
    for column, value in key.items():
        mask &= frame[column] == value
    return frame[mask]


def ranges_overlap(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Whether two min–max ranges share a value (then their difference is within the spread)."""
    return a[0] <= b[1] + EDGE and b[0] <= a[1] + EDGE


def _missing(value) -> bool:
    return value is None or pd.isna(value)


def sizing_range(row, threshold: float) -> tuple[float, float]:
    """The replicate spread of a sizing row as numbers (a missing end: infinitely many robots)."""
    lab = label(threshold)
    lo, hi = row[f"rep_min_{lab}"], row[f"rep_max_{lab}"]
    return (math.inf if _missing(lo) else float(lo), math.inf if _missing(hi) else float(hi))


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
        load_runs = None if runs is None else _select(runs, key)
        rate = {"items_per_minute": 60.0 / key["arrival_mean"]} if "arrival_mean" in key else {}
        for n, part in _select(table, key).groupby("n_robots", sort=True):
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


def best_of(part: pd.DataFrame) -> tuple[str, list[str], str]:
    """(best, winners, verdict) of rows indexed by name with g_e, min and max (see
    ``policy_comparison``)."""
    if len(part) < 2 or part["g_e"].max() - part["g_e"].min() <= EDGE:
        return "", [], "tie"
    best = str(part["g_e"].idxmin())
    lowest = (part.loc[best, "min"], part.loc[best, "max"])
    winners = [str(p) for p, r in part.iterrows() if ranges_overlap(lowest, (r["min"], r["max"]))]
    return best, winners, "clear" if len(winners) < len(part) else "within spread"


# -- the numbers in words ------------------------------------------------------------------------------
def pct(value: float) -> str:
    """A ratio as the tables print it: 0.0123 -> '1.23 %'."""
    return "n/a" if _missing(value) else f"{100 * value:.2f} %"


def range_text(lo: float, hi: float) -> str:
    """A min–max range of ratios as the tables print it: '0.00–7.14 %'."""
    return f"{100 * lo:.2f}–{100 * hi:.2f} %"


def tpct(threshold: float) -> str:
    """A threshold in words: 0.01 -> '1 %'."""
    return f"{100 * threshold:g} %"


def num(value: float) -> str:
    return "n/a" if _missing(value) else f"{value:g}"


def fleet_text(n, largest: int, unit: str = " robots") -> str:
    """A smallest fleet in words: '10 robots', or 'none up to 34' when it is missing."""
    return f"none up to {largest}" if _missing(n) else f"{int(n)}{unit}"


def spread_text(row, threshold: float) -> str:
    """The replicate spread of a sizing row: '6–10', '6–>34' (some replicates never reach it) or
    'none up to 34' (no replicate does)."""
    lab = label(threshold)
    lo, hi, largest = row[f"rep_min_{lab}"], row[f"rep_max_{lab}"], int(row["largest_fleet"])
    if _missing(lo):
        return f"none up to {largest}"
    if _missing(hi):
        return f"{int(lo)}–>{largest}"
    return str(int(lo)) if int(lo) == int(hi) else f"{int(lo)}–{int(hi)}"


def spread_note(row, threshold: float) -> str:
    """' (replicates 6–10)' after a smallest fleet; '' when no replicate reaches the threshold
    either (the fleet already reads 'none up to N')."""
    if _missing(row[f"rep_min_{label(threshold)}"]):
        return ""
    return f" (replicates {spread_text(row, threshold)})"


def sizes_text(sizes: list[int]) -> str:
    """Consecutive fleet sizes of the table: '8', '8 and 16', '4–8'."""
    if len(sizes) == 1:
        return str(sizes[0])
    if len(sizes) == 2:
        return f"{sizes[0]} and {sizes[1]}"
    return f"{sizes[0]}–{sizes[-1]}"


def listing(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def reference_fleet(sizes) -> int:
    """REFERENCE_FLEET if it was run, else the fleet size nearest to it (the smaller on a tie)."""
    sizes = sorted(int(s) for s in sizes)
    return min(sizes, key=lambda n: (abs(n - REFERENCE_FLEET), n))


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
        lines += load_paragraphs(_select(table, key), _select(sizing, key),
                                 _select(comparison, key),
                                 None if runs is None else _select(runs, key), short, full)
    if len(keys) > 1:
        lines.append(across_loads_text(sizing))
    return _ask("policies", lines)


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
        [f"{pct(r['g_e'])} with {r['policy']} (min–max {range_text(r['min'], r['max'])})"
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
            rows = [_select(sizing, {**key, "policy": policy}) for key in keys]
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
             for _, r in sizing.iterrows() if not _missing(r[f"above_again_{lab}"])]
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
    need = {p: math.inf if _missing(r[f"n_{lab}"]) else int(r[f"n_{lab}"]) for p, r in rows.items()}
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
        values = [float(r[c]) for c in g_cols if not _missing(r[c])]
        if out and out[-1][0] == key:
            out[-1][1].append(int(r["n_robots"]))
            out[-1][2].extend(values)
        else:
            out.append((key, [int(r["n_robots"])], values))
    return out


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
                     f"robots g_e is " + listing([f"{pct(_row(table, m, n, lo_rate)['g_e'])} "
                                                  f"({m})" for m in modes]) + ".")
        return _ask("failures", lines)
    parts, counts = [], []
    for k, mode in enumerate(modes):
        lo, hi = _row(table, mode, n, lo_rate), _row(table, mode, n, hi_rate)
        words = MODE_WORDS.get(mode, f"with failure_mode {mode}")
        head = f"to {pct(hi['g_e'])} " + (f"at {num(hi_rate)} failures per robot-hour " if k == 0
                                           else "") + words
        parts.append(f"{head} ({_change_spread(lo, hi)})")
        counts.append(_counts_text(hi, mode))
    lines.append(f"At {n} robots g_e goes from {pct(_row(table, modes[0], n, lo_rate)['g_e'])} "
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
        by_size.append(f"{mode}: " + ", ".join(f"{int(r['n_robots'])} robots {pct(r['g_e'])}"
                                               for _, r in rows.iterrows()))
    lines.append(f"At {num(hi_rate)} failures per robot-hour by fleet size, " + "; ".join(by_size)
                 + ".")
    return _ask("failures", lines)


def _ask(kind: str, paragraphs: list[str]) -> str:
    """The question in bold before the first paragraph of its answer, paragraphs apart."""
    paragraphs = [p for p in paragraphs if p]
    paragraphs[0] = f"**{STUDIES[kind].question}** {paragraphs[0]}"
    return "\n\n".join(paragraphs)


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
    if not _missing(row.get("failures_mean")):
        bits.append(f"{row['failures_mean']:.1f} failures per run")
        if not _missing(row.get("failures_expected")):
            bits[-1] += f" ({row['failures_expected']:.1f} expected)"
    if not _missing(row.get("items_dropped_mean")):
        bits.append(f"{row['items_dropped_mean']:.1f} carried items dropped")
    if not _missing(row.get("robots_failed_mean")):
        bits.append(f"{row['robots_failed_mean']:.1f} robots down at the end")
    return f"{mode}: " + ", ".join(bits) if bits else ""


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
                      for _, r in part.iterrows() if not _missing(r[f"above_again_{lab}"])]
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
    needs = {None if _missing(r[f"n_{lab}"]) else int(r[f"n_{lab}"]) for r in rows}
    if len(rows) < 2 or len(needs) < 2:
        return ""
    spreads = [sizing_range(r, threshold) for r in rows]
    return "within" if all(ranges_overlap(a, b) for a in spreads for b in spreads) else "beyond"


# -- markdown ------------------------------------------------------------------------------------------
def markdown_table(frame: pd.DataFrame, columns: list[tuple[str, str, object]]) -> str:
    """``columns``: (header, alignment '---:' or ':---', function of a row giving the cell)."""
    lines = ["| " + " | ".join(h for h, _, _ in columns) + " |",
             "|" + "|".join(a for _, a, _ in columns) + "|"]
    for _, r in frame.iterrows():
        lines.append("| " + " | ".join(str(cell(r)) for _, _, cell in columns) + " |")
    return "\n".join(lines) + "\n"


def _value_column(name: str):
    if name in ("policy", "failure_mode"):
        return (HEADERS[name], ":---", lambda r: r[name])
    if name == "n_robots":
        return (HEADERS[name], "---:", lambda r: int(r[name]))
    return (HEADERS.get(name, name), "---:", lambda r: num(round(float(r[name]), 3)))


def summary_markdown(table: pd.DataFrame) -> str:
    """The configurations table: parameters, replicates, g_e, median, min–max, study columns."""
    keys = [c for c in ("arrival_mean", "items_per_minute", "arrival_sd", "policy", "failure_mode",
                        "belt_speed", "n_robots", "failure_rate") if c in table.columns]
    columns = [_value_column(c) for c in keys]
    columns += [("replicates", "---:", lambda r: int(r["replicates"])),
                ("g_e (%)", "---:", lambda r: f"{100 * r['g_e']:.2f}"),
                ("median (%)", "---:", lambda r: f"{100 * r['median']:.2f}"),
                ("min–max (%)", "---:", lambda r: f"{100 * r['min']:.2f}–{100 * r['max']:.2f}")]
    for c in ("failures_mean", "failures_expected", "items_dropped_mean", "robots_failed_mean"):
        if c in table.columns:
            columns.append((HEADERS[c], "---:", lambda r, c=c: f"{r[c]:.1f}"))
    return markdown_table(table, columns)


def sizing_markdown(sizing: pd.DataFrame) -> str:
    """The smallest fleets per curve and threshold, their replicate spread and closing windows."""
    keys = [c for c in ("arrival_mean", "items_per_minute", "arrival_sd", "policy", "belt_speed")
            if c in sizing.columns]
    columns = [_value_column(c) for c in keys]
    for t in THRESHOLDS:
        lab = label(t)
        columns += [(f"robots for g_e ≤ {tpct(t)}", "---:",
                     lambda r, lab=lab: fleet_text(r[f"n_{lab}"], r["largest_fleet"], "")),
                    (f"per replicate ({tpct(t)})", "---:", lambda r, t=t: spread_text(r, t)),
                    (f"over {tpct(t)} again at", "---:",
                     lambda r, lab=lab: "" if _missing(r[f"above_again_{lab}"])
                     else int(r[f"above_again_{lab}"]))]
    return markdown_table(sizing, columns)


def comparison_markdown(comparison: pd.DataFrame) -> str:
    """g_e of each policy side by side per load and fleet size, the lowest and the verdict."""
    policies = [c[4:] for c in comparison.columns if c.startswith("g_e_")]
    columns = [_value_column(c) for c in ("arrival_mean", "items_per_minute", "arrival_sd")
               if c in comparison.columns]
    columns += [("robots", "---:", lambda r: int(r["n_robots"]))]
    columns += [(f"{p} g_e (%)", "---:", lambda r, p=p: f"{100 * r[f'g_e_{p}']:.2f}")
                for p in policies]
    columns += [(f"{p} vs paper: less/same/more", "---:",
                 lambda r, p=p: f"{r[f'less_{p}']}/{r[f'same_{p}']}/{r[f'more_{p}']}")
                for p in policies if f"less_{p}" in comparison.columns]
    columns += [("lowest", ":---", lambda r: r["best"] or "(tie)"),
                ("verdict", ":---", lambda r: r["verdict"]),
                ("lose least (beyond the spread of the rest)", ":---",
                 lambda r: r["winners"] if r["verdict"] == "clear" else "")]
    return markdown_table(comparison, columns)


DEFINITIONS = (
    "g_e is Eq. 9: the mean over the replicates of a run's lost ratio n_lost / n_tot (items still "
    "on the belt at the end left out). The smallest fleet for a threshold is the smallest fleet "
    "size tried whose g_e is at or below it, even if a larger fleet is over it again (that size "
    "is given as \"over … again at\"); \"none up to N\" means no size tried reaches it. Per "
    "replicate: the same smallest fleet on each replicate's own curve (replicate r has the same "
    "seed in every configuration), min–max over the replicates; \"6–>34\" means some replicate "
    "never reaches it. Two results differ beyond the replicate spread only when their min–max "
    "ranges over the replicates do not overlap.")


# -- figures ------------------------------------------------------------------------------------------
def _percent_axis(ax, thresholds: bool = True) -> None:
    if thresholds:
        for t, style in zip(THRESHOLDS, (":", "--")):
            ax.axhline(100 * t, color="0.5", lw=0.7, ls=style)
            ax.annotate(f"{tpct(t)}", (1.0, 100 * t), xycoords=("axes fraction", "data"),
                        fontsize=6, color="0.4", xytext=(2, 0), textcoords="offset points",
                        va="center")
    ax.set_ylabel("lost items g_e (%)")
    ax.set_ylim(bottom=0)
    ax.grid(lw=0.3, alpha=0.5)


def policies_figure(table: pd.DataFrame):
    """g_e against fleet size, one line per policy, the replicates' min–max as a band; one panel
    per load (from the fewest items per minute up), on a common scale."""
    import matplotlib.pyplot as plt

    keys = loads(table)
    fig, axes = plt.subplots(1, len(keys), figsize=(5.6 * len(keys), 3.8), dpi=150, sharey=True,
                             squeeze=False)
    styles = [("-", "o", 3), ("--", "s", 5), (":", "^", 6)]  # lines that coincide still show
    for ax, key, (_, full) in zip(axes[0], keys, load_names(keys)):
        part_of_load = _select(table, key)
        for k, (policy, part) in enumerate(part_of_load.groupby("policy", sort=False)):
            ls, marker, ms = styles[k % len(styles)]
            _line_with_band(ax, part, "n_robots", 0.18, ls=ls, marker=marker, ms=ms,
                            mfc="none" if k else None, label=policy)
        ax.set_xlabel("number of robots")
        if full:
            ax.set_title(full, fontsize=9)
        ax.legend(title="policy", fontsize=7, title_fontsize=7, frameon=False)
    for ax in axes[0]:  # after every panel is drawn: set_ylim would freeze the shared scale
        _percent_axis(ax)
    fig.suptitle("Allocation policies: lost items vs fleet size (band: replicates' min–max)",
                 fontsize=10)
    return fig


def _line_with_band(ax, part: pd.DataFrame, x: str, alpha: float, **style) -> None:
    """g_e (%) of ``part`` against column ``x``, with the replicates' min–max as a band."""
    line, = ax.plot(part[x], 100 * part["g_e"], lw=1.2, **style)
    ax.fill_between(part[x], 100 * part["min"], 100 * part["max"], color=line.get_color(),
                    alpha=alpha, lw=0)


def failures_figure(table: pd.DataFrame):
    """g_e against the failure rate, one line per fleet size, one panel per way of failing."""
    import matplotlib.pyplot as plt

    modes = list(dict.fromkeys(table["failure_mode"]))
    fig, axes = plt.subplots(1, len(modes), figsize=(5.2 * len(modes), 3.8), dpi=150,
                             sharey=True, squeeze=False)
    for ax, mode in zip(axes[0], modes):
        for n, part in table[table["failure_mode"] == mode].groupby("n_robots", sort=True):
            _line_with_band(ax, part, "failure_rate", 0.15, marker="o", ms=3,
                            label=f"{int(n)} robots")
        ax.set_xlabel("failures per robot-hour")
        ax.set_title(PANEL_TITLES.get(mode, f"failure_mode {mode}"), fontsize=9)
        ax.legend(fontsize=7, frameon=False)
    for ax in axes[0]:  # after every panel is drawn: set_ylim would freeze the shared scale
        _percent_axis(ax)
    fig.suptitle("Robot failures: lost items vs failure rate (band: replicates' min–max)",
                 fontsize=10)
    return fig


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
    lab = label(threshold)
    x = part["items_per_minute"].to_numpy(float) + offset
    n = [math.nan if _missing(v) else float(v) for v in part[f"n_{lab}"]]
    lo = [math.nan if _missing(v) else float(v) for v in part[f"rep_min_{lab}"]]
    hi = [largest + 2 if _missing(v) and not _missing(m) else (math.nan if _missing(v) else float(v))
          for v, m in zip(part[f"rep_max_{lab}"], part[f"rep_min_{lab}"])]
    ax.plot(x, n, ls=style, marker=marker, ms=4, lw=1.1, color=colour, label=name)
    ok = [k for k in range(len(x)) if not math.isnan(n[k]) and not math.isnan(lo[k])]
    if ok:
        ax.errorbar([x[k] for k in ok], [n[k] for k in ok], fmt="none", ecolor=colour, lw=0.8,
                    capsize=2, yerr=[[n[k] - lo[k] for k in ok], [hi[k] - n[k] for k in ok]])
    missing = [k for k in range(len(x)) if math.isnan(n[k])]
    for k in missing:  # some replicates reach it though the mean curve does not
        if not math.isnan(lo[k]):
            ax.plot([x[k], x[k]], [lo[k], largest + 2], ls=":", lw=0.8, color=colour)
            ax.plot([x[k]], [lo[k]], ls="none", marker="_", ms=5, color=colour)
    if missing:
        ax.plot([x[k] for k in missing], [largest + 2] * len(missing), ls="none", marker="^",
                ms=5, mfc="none", color=colour)


FIGURES = {"policies": lambda t, s: policies_figure(t), "failures": lambda t, s: failures_figure(t),
           "capacity": lambda t, s: capacity_figure(s), "camera": lambda t, s: camera_figure(t)}


def save_figure(fig, base: Path) -> list[Path]:
    """``base``.png and .svg, written atomically."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    paths = []
    for fmt in ("png", "svg"):
        path = base.with_suffix(f".{fmt}")
        atomic_write(path, lambda tmp, fmt=fmt: fig.savefig(tmp, format=fmt, bbox_inches="tight"))
        paths.append(path)
    plt.close(fig)
    return paths


# -- the report -----------------------------------------------------------------------------------
def write_study(kind: str, folder: str | Path, command: str | None = None) -> dict:
    """summary.csv (and fleet_sizing.csv for policies and capacity), the figure (PNG, SVG) and
    summary.md of a study's results folder. Returns the tables, the answer (the paragraph that
    answers the study's question), the text of summary.md and the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    folder = Path(folder)
    study, runs = load_study(kind, folder)
    table = summary_table(runs, study, experiment_parameters(folder))
    files = [folder / "summary.csv"]
    atomic_write(files[0], lambda tmp: table.to_csv(tmp, index=False))
    sizing = comparison = None
    if kind in ("policies", "capacity"):
        sizing = fleet_sizing(runs, table, study.groups)
        files.append(folder / "fleet_sizing.csv")
        atomic_write(files[-1], lambda tmp: sizing.to_csv(tmp, index=False))
    if kind == "policies":
        comparison = policy_comparison(table, runs)
        answer = policies_answer(table, sizing, comparison, runs)
    elif kind == "failures":
        answer = failures_answer(table)
    elif kind == "camera":
        answer = camera_answer(table)
    else:
        answer = capacity_answer(sizing)
    figures = save_figure(FIGURES[kind](table, sizing), folder / f"study_{kind}")
    text = summary_text(study, runs, folder, answer, table, sizing, comparison, figures, command)
    atomic_write_text(folder / "summary.md", text)
    return {"study": study, "table": table, "sizing": sizing, "comparison": comparison,
            "answer": answer, "text": text, "summary": folder / "summary.md",
            "files": files, "figures": figures}


def summary_text(study, runs, folder, answer, table, sizing, comparison, figures, command) -> str:
    """summary.md: heading, the runs, the answer, the tables, the figures, the definitions."""
    lines = [f"# Study: {study.question[0].lower() + study.question[1:]} ({study.name})", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    replicates = int(table["replicates"].max())
    lines += [f"{len(runs)} runs: {len(table)} configurations × up to {replicates} replicates, "
              f"{runs['duration_s'].max():g} s simulated per run.", ""]
    failed = folder / "failed.csv"
    if failed.exists():
        lines += [f"**{len(pd.read_csv(failed))} runs failed** and are left out of every table "
                  "and figure; their parameters and errors are in `failed.csv`.", ""]
    lines += ["## Answer", "", answer, ""]
    if sizing is not None:
        lines += ["## Smallest fleets", "", sizing_markdown(sizing)]
    if comparison is not None:
        lines += ["## Policies side by side", "", comparison_markdown(comparison)]
    configurations = camera_markdown(table) if study.name == "camera" else summary_markdown(table)
    lines += ["## g_e per configuration", "", configurations, "## Figures", ""]
    lines += [f"![{study.name}]({figures[0].name})", "",
              "Files: " + ", ".join(f"`{p.name}`" for p in figures) + ".", "",
              "## Definitions", "", DEFINITIONS, ""]
    return "\n".join(lines)
