"""Sensitivity indices, figures and a plain-words summary from a sensitivity results folder.

The folder holds the runs (runs.parquet, one row per run, with its sample ``point``) and
``sensitivity.json``: the method, SALib's unit-cube sample and the outputs (written by
``batch.sensitivity``). For every output and every fleet size x rule, each sample point's value is
computed over its replicates, and SALib's analysis (``SALib.analyze.morris`` / ``sobol``) turns the
sample and the values into indices:

* Morris (elementary effects, on the unit cube): mu* (the mean absolute effect of moving the
  parameter across 2/3 of its range, in the output's units: the ranking), its bootstrap confidence
  half-width, sigma (the effects' spread: interactions or non-linearity) and mu;
* Sobol': S1 (the share of the output's variance due to the parameter alone) and ST (alone and
  in interaction with others), with their bootstrap confidence half-widths.

Replicate noise is reported beside them, so that a small index can be told from noise: for Morris
the ``noise_floor``, the mu* a parameter would get if its change only re-drew the noise (the
expected |difference| of two independent means over the replicates, 2 SE / sqrt(pi), per unit of
the Morris step); for Sobol' the ``noise_share``, the part of the output's variance across sample
points that the noise of a mean over the replicates alone accounts for.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from model.errors import InputError
from model.files import atomic_write, atomic_write_text

#: the design as ``batch.sensitivity`` writes it into the results folder (docs/sensitivity.md; a
#: test checks that the two names agree)
DESIGN_FILE = "sensitivity.json"

#: outputs computed from a point's replicates beyond the mean of a run column
OUTPUTS = {
    "g_e": "lost items, g_e of Eq. 9: the mean lost ratio over the replicates",
    "lost_ratio_spread": "the lost ratio's spread across the replicates (max - min)",
}
MORRIS_COLUMNS = ["mu_star", "mu_star_conf", "sigma", "mu", "noise_floor"]
SOBOL_COLUMNS = ["S1", "S1_conf", "ST", "ST_conf", "noise_share"]


class SensitivityError(InputError):
    """A design or results folder the analysis cannot use (the CLI exits with status 2)."""


def check_outputs(outputs: list[str], columns: list[str], replicates: int) -> None:
    """That every output can be computed from runs with these ``columns`` (before any run)."""
    allowed = [*OUTPUTS, *columns]
    for name in outputs:
        if name not in allowed:
            raise SensitivityError(f"output '{name}': not an output (allowed: the derived "
                                   f"{', '.join(OUTPUTS)}, or the mean over the replicates of a "
                                   f"run's {', '.join(columns)})")
    if "lost_ratio_spread" in outputs and replicates < 2:
        raise SensitivityError("output 'lost_ratio_spread' needs at least 2 seeds (a spread "
                               "across replicates)")


def describe(output: str) -> str:
    return OUTPUTS.get(output, f"{output} (mean over the replicates)")


# -- from runs to one value per sample point ---------------------------------------------------------
def point_values(runs: pd.DataFrame, design: dict) -> pd.DataFrame:
    """One row per group (fleet size, rule) and sample point: every output (NaN where a run of the
    point failed or the output is undefined) and its standard error over the replicates."""
    groups, outputs = design["groups"], design["outputs"]
    n_points, replicates = len(design["unit_sample"]), len(design["seeds"])
    rows = []
    for key, g in runs.groupby([*groups, "point"], sort=True):
        key = key if isinstance(key, tuple) else (key,)
        row = dict(zip([*groups, "point"], key))
        complete = len(g) == replicates
        lost = g["lost_ratio"].astype(float)
        for name in outputs:
            if name == "g_e":
                values = lost
            elif name == "lost_ratio_spread":
                values = None
                row[name] = float(lost.max() - lost.min()) if complete else math.nan
                row[f"{name}_se"] = math.nan
                continue
            else:
                values = pd.to_numeric(g[name], errors="coerce").astype(float)
            row[name] = float(values.mean()) if complete and values.notna().all() else math.nan
            row[f"{name}_se"] = (float(values.std(ddof=1) / math.sqrt(len(values)))
                                 if complete and len(values) > 1 else math.nan)
        rows.append(row)
    table = pd.DataFrame(rows)
    # every point of every group, also those with no finished run at all
    if groups:
        combos = table[groups].drop_duplicates() if len(table) else pd.DataFrame(columns=groups)
        full = combos.merge(pd.DataFrame({"point": range(n_points)}), how="cross")
    else:
        full = pd.DataFrame({"point": range(n_points)})
    return full.merge(table, on=[*groups, "point"], how="left")


# -- the indices ---------------------------------------------------------------------------------------
def problem_of(design: dict) -> dict:
    names = [p["name"] for p in design["parameters"]]
    return {"num_vars": len(names), "names": names, "bounds": [[0.0, 1.0]] * len(names)}


def morris_indices(problem: dict, X: np.ndarray, Y: np.ndarray, *, levels: int = 4,
                   confidence: float = 0.95, resamples: int = 1000, seed: int = 1,
                   se: np.ndarray | None = None) -> pd.DataFrame:
    """SALib's Morris analysis of the values ``Y`` at the sample ``X``, one row per parameter.

    ``seed`` fixes the bootstrap of the confidence intervals; its default is a design's default
    ``sample_seed``, so the indices of a default ``fleet sensitivity`` come out the same here.

    Trajectories with a missing value (NaN in ``Y``) are left out; no complete trajectory gives NaN
    indices. ``se``: each point's standard error over its replicates (for the noise floor)."""
    from SALib.analyze import morris

    d = problem["num_vars"]
    names = problem["names"]
    size = d + 1
    keep = [t for t in range(len(Y) // size) if np.isfinite(Y[t * size:(t + 1) * size]).all()]
    out = pd.DataFrame({"parameter": names})
    out["trajectories"] = len(keep)
    if not keep:
        for c in MORRIS_COLUMNS:
            out[c] = math.nan
        return out
    rows = np.concatenate([np.arange(t * size, (t + 1) * size) for t in keep])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        si = morris.analyze(problem, np.asarray(X, float)[rows], np.asarray(Y, float)[rows],
                            num_resamples=resamples, conf_level=confidence, num_levels=levels,
                            seed=seed)
    for c in ("mu_star", "mu_star_conf", "sigma", "mu"):
        out[c] = np.asarray(si[c], dtype=float)
    delta = levels / (2.0 * (levels - 1))
    if se is not None and np.isfinite(se[rows]).any():
        out["noise_floor"] = float(2 * np.nanmedian(se[rows]) / math.sqrt(math.pi) / delta)
    else:
        out["noise_floor"] = math.nan
    return out


def sobol_indices(problem: dict, Y: np.ndarray, *, second_order: bool = False,
                  confidence: float = 0.95, resamples: int = 1000, seed: int = 1,
                  se: np.ndarray | None = None) -> pd.DataFrame:
    """SALib's Sobol' analysis of the values ``Y`` (in the order of SALib's sample), one row per
    parameter; NaN indices if a value is missing (Sobol's estimators need every point). ``seed``:
    as for ``morris_indices``."""
    from SALib.analyze import sobol

    out = pd.DataFrame({"parameter": problem["names"]})
    Y = np.asarray(Y, float)
    out["points_missing"] = int((~np.isfinite(Y)).sum())
    if not np.isfinite(Y).all():
        for c in SOBOL_COLUMNS:
            out[c] = math.nan
        return out
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (a constant output: SALib warns and gives zeros)
        si = sobol.analyze(problem, Y, calc_second_order=second_order, num_resamples=resamples,
                           conf_level=confidence, seed=np.random.default_rng(seed))
    for c in ("S1", "S1_conf", "ST", "ST_conf"):
        out[c] = np.asarray(si[c], dtype=float)
    variance = float(np.var(Y))
    if se is not None and np.isfinite(se).all() and variance > 0:
        out["noise_share"] = float(np.mean(se ** 2) / variance)
    else:
        out["noise_share"] = 0.0 if variance == 0 and se is not None else math.nan
    return out


def load(folder: str | Path) -> tuple[dict, pd.DataFrame]:
    """The design (``sensitivity.json``) and the runs of a sensitivity results folder."""
    folder = Path(folder)
    meta, runs_path = folder / DESIGN_FILE, folder / "runs.parquet"
    if not meta.exists():
        raise SensitivityError(f"{folder}: no {DESIGN_FILE}: not the results folder of a "
                               "completed fleet sensitivity (run the same command again to "
                               "finish it)")
    if not runs_path.exists():
        raise SensitivityError(f"{folder}: no runs.parquet: the runs have not completed")
    try:
        design = json.loads(meta.read_text(encoding="utf-8"))
        runs = pd.read_parquet(runs_path)
    except Exception as err:
        raise SensitivityError(f"{folder}: cannot read its results ({type(err).__name__}: {err})"
                               ) from None
    return design, runs


def indices(folder: str | Path) -> pd.DataFrame:
    """The tidy table of indices: one row per output, fleet size, rule and parameter."""
    design, runs = load(folder)
    values = point_values(runs, design)
    problem = problem_of(design)
    X = np.asarray(design["unit_sample"], dtype=float)
    groups = design["groups"]
    parts = []
    for key, g in (values.groupby(groups, sort=True) if groups else [((), values)]):
        key = key if isinstance(key, tuple) else (key,)
        g = g.sort_values("point")
        for name in design["outputs"]:
            Y = g[name].to_numpy(float)
            se = g[f"{name}_se"].to_numpy(float)
            common = dict(confidence=design["confidence"], resamples=design["resamples"],
                          seed=design["sample_seed"], se=se)
            if design["method"] == "morris":
                table = morris_indices(problem, X, Y, levels=design["levels"], **common)
            else:
                table = sobol_indices(problem, Y, second_order=design["second_order"], **common)
            table.insert(0, "method", design["method"])
            for col, value in reversed(list(zip(groups, key))):
                table.insert(0, col, value)
            table.insert(0, "output", name)
            parts.append(table)
    return pd.concat(parts, ignore_index=True)


# -- the summary in plain words -----------------------------------------------------------------------
def _group_label(row, groups: list[str]) -> str:
    bits = []
    if "n_robots" in groups:
        bits.append(f"{int(row['n_robots'])} robots")
    if "corridor_rule" in groups:
        bits.append(f"rule {'on' if row['corridor_rule'] else 'off'}")
    return ", ".join(bits) or "all runs"


def _num(v: float) -> str:
    return "n/a" if not np.isfinite(v) else f"{v:.3g}"


def summary_markdown(table: pd.DataFrame, design: dict) -> str:
    """Per output and group: the parameters that matter, ranked, in a sentence each; those that
    cannot be told from noise; and overall which parameters matter anywhere."""
    groups, method = design["groups"], design["method"]
    names = [p["name"] for p in design["parameters"]]
    score = "mu_star" if method == "morris" else "ST"
    lines = _introduction(table, design)
    matters: dict[str, int] = dict.fromkeys(names, 0)
    for output in design["outputs"]:
        lines += [f"## {output}: {describe(output)}", ""]
        sub = table[table["output"] == output]
        for _, part in (sub.groupby(groups, sort=True) if groups else [((), sub)]):
            first = part.iloc[0]
            label = _group_label(first, groups)
            ranked = part.sort_values(score, ascending=False, na_position="last")
            if not np.isfinite(ranked[score]).any():
                missing = (f"{int(first.get('points_missing', 0))} sample points without a value"
                           if method == "sobol" else "no complete trajectory")
                lines.append(f"- **{label}**: no indices ({missing}: failed runs or an undefined "
                             "output).")
                continue
            if method == "morris":
                sentence, top = _morris_sentence(label, part, ranked, design["samples"])
            else:
                sentence, top = _sobol_sentence(label, part, ranked)
            for p in top["parameter"]:
                matters[p] += 1
            lines.append(sentence)
        lines.append("")
    return "\n".join(lines + _overall(matters, names, design)) + "\n"


def _introduction(table: pd.DataFrame, design: dict) -> list[str]:
    """The summary's title, what was sampled, how to read the indices and the ranking table."""
    groups, method = design["groups"], design["method"]
    names = [p["name"] for p in design["parameters"]]
    confidence = 100 * design.get("confidence", 0.95)
    lines = [f"# Sensitivity: {design['name']} ({method})", "",
             f"{len(names)} parameters sampled ({', '.join(names)}); "
             f"{len(design['unit_sample'])} sample points x {len(design['seeds'])} replicates "
             f"(seeds {', '.join(map(str, design['seeds']))})"
             + (f" x {len(table[groups].drop_duplicates())} groups" if groups else "") + ".", ""]
    if method == "morris":
        lines += ["mu* is the mean absolute elementary effect (Morris, on the unit cube): the change "
                  "of the output when one parameter takes a step of 2/3 of its range, divided by "
                  "2/3 (flipping a choice changes the output by 2/3 mu* on average), ± its "
                  f"{confidence:g} % bootstrap half-width; a parameter "
                  "with mu* below the noise floor cannot be told from replicate noise. Outputs in "
                  "their own units "
                  "(g_e and the spread as fractions: 0.1 is 10 points of lost items).", ""]
    else:
        lines += ["ST is the share of the output's variance a parameter accounts for alone and in "
                  f"interactions, S1 alone (Sobol'), ± the {confidence:g} % "
                  "bootstrap half-width; noise share is the "
                  "part of the variance that the replicates' noise alone would give.", ""]
    lines += [f"The three parameters with the highest {'mu*' if method == 'morris' else 'ST'} per "
              "output, fleet size and rule:", "", ranking_markdown(table, design)]
    return lines


def _morris_sentence(label: str, part: pd.DataFrame, ranked: pd.DataFrame,
                     samples: int) -> tuple[str, pd.DataFrame]:
    """The sentence of one output and group (its indices ``part``, ``ranked`` by mu*; Morris) and
    the parameters that decide it."""
    first = part.iloc[0]
    floor = float(first["noise_floor"])
    threshold = floor if np.isfinite(floor) else 0.0
    top = ranked[(ranked["mu_star"] > threshold) & (ranked["mu_star"] > ranked["mu_star_conf"])]
    zero = ranked[ranked["mu_star"] == 0]["parameter"].tolist()
    words = [f"{r.parameter} ({_num(r.mu_star)} ± {_num(r.mu_star_conf)}, "
             f"σ {_num(r.sigma)})" for r in top.itertuples()]
    rest = ranked[~ranked["parameter"].isin([*top["parameter"], *zero])]
    uncertain = rest[rest["mu_star"] > threshold]
    below = rest[rest["mu_star"] <= threshold]["parameter"].tolist()
    sentence = (f"- **{label}**: decided by {', then '.join(words)}"
                if words else f"- **{label}**: no parameter stands out of the noise")
    sentence += f"; noise floor {_num(floor)}."
    if len(uncertain):
        sentence += (" Uncertain (above the floor but within its confidence half-width: "
                     "large effects at a few sample points only; more trajectories "
                     "would rank them): " + ", ".join(
                         f"{r.parameter} ({_num(r.mu_star)} ± {_num(r.mu_star_conf)})"
                         for r in uncertain.itertuples()) + ".")
    if below:
        sentence += f" Below the noise floor: {', '.join(below)}."
    if zero:
        sentence += f" No effect at all (mu* = 0): {', '.join(zero)}."
    trajectories = int(first["trajectories"])
    if trajectories and trajectories < samples:
        sentence += f" ({trajectories} of {samples} trajectories complete.)"
    return sentence, top


def _sobol_sentence(label: str, part: pd.DataFrame,
                    ranked: pd.DataFrame) -> tuple[str, pd.DataFrame]:
    """The sentence of one output and group (its indices ``part``, ``ranked`` by ST; Sobol') and
    the parameters that decide it."""
    share = float(part["noise_share"].iloc[0])
    top = ranked[(ranked["ST"] > ranked["ST_conf"]) & (ranked["ST"] > 0.05)]
    words = [f"{r.parameter} (ST {_num(r.ST)} ± {_num(r.ST_conf)}, S1 {_num(r.S1)})"
             for r in top.itertuples()]
    sentence = (f"- **{label}**: decided by {', then '.join(words)}" if words else
                f"- **{label}**: no parameter has ST above both 0.05 and its "
                "half-width")
    s1 = float(np.nansum(part["S1"].clip(lower=0)))
    sentence += (f"; the S1 add up to {_num(s1)} (the rest is interactions and "
                 f"noise; noise share {_num(share)}).")
    if float(part["ST"].max()) > 1:
        sentence += (" An ST above 1 (impossible for converged estimates): the sample "
                     "is too small for this output.")
    widest = float(part["ST_conf"].max())
    if widest > 0.1:
        sentence += (f" The intervals are wide (up to ± {_num(widest)}): a larger "
                     "sample (samples) narrows them.")
    return sentence, top


def _overall(matters: dict[str, int], names: list[str], design: dict) -> list[str]:
    """The closing section: which parameters decide some output, and which none."""
    never = [p for p, n in matters.items() if n == 0]
    ranked_all = sorted((p for p in names if matters[p]), key=lambda p: -matters[p])
    lines = ["## Overall", ""]
    if ranked_all:
        lines.append("Parameters that decide at least one output (how many of the "
                     f"{len(design['outputs'])} outputs x groups): "
                     + ", ".join(f"{p} ({matters[p]})" for p in ranked_all) + ".")
    if never:
        lines.append("")
        lines.append("Parameters that decide none of them in these ranges (candidates to leave at "
                     "their defaults): " + ", ".join(never) + ".")
    return lines


def ranking_markdown(table: pd.DataFrame, design: dict, top: int = 3) -> str:
    """A table: one row per output and group, its ``top`` parameters by mu* (Morris) or ST
    (Sobol') with their half-widths, and the noise they stand out of."""
    groups, method = design["groups"], design["method"]
    score = "mu_star" if method == "morris" else "ST"
    noise = "noise_floor" if method == "morris" else "noise_share"
    head = ["output", *groups, *(f"#{k + 1}" for k in range(top)), noise.replace("_", " ")]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    keys = ["output", *groups]
    order = {o: i for i, o in enumerate(design["outputs"])}
    parts = sorted(table.groupby(keys, sort=True), key=lambda kv: (order[kv[0][0]], kv[0][1:]))
    for key, part in parts:
        ranked = part[part[score] > 0].sort_values(score, ascending=False).head(top)
        cells = [str(key[0])]
        for col, value in zip(groups, key[1:]):
            cells.append(("on" if value else "off") if col == "corridor_rule" else str(value))
        cells += [f"{r.parameter} {_num(getattr(r, score))} ± {_num(getattr(r, score + '_conf'))}"
                  for r in ranked.itertuples()]
        cells += ["(all 0)" if ranked.empty and not k else "–" for k in range(top - len(ranked))]
        cells.append(_num(float(part[noise].iloc[0])))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# -- figures ---------------------------------------------------------------------------------------
def figure(table: pd.DataFrame, design: dict, path: Path, label_top: int = 6) -> Path:
    """The figure of ``draw``, written to ``path`` (its suffix is the format)."""
    import matplotlib.pyplot as plt

    fig = draw(table, design, label_top)
    atomic_write(path, lambda tmp: fig.savefig(tmp, format=path.suffix[1:]))
    plt.close(fig)
    return path


def draw(table: pd.DataFrame, design: dict, label_top: int = 6):
    """Morris: mu* against sigma, one panel per output (rows) and group (columns), the noise
    floor dashed, the ``label_top`` largest mu* named. Sobol': S1 and ST bars with their
    confidence intervals. A matplotlib Figure, to adjust in a notebook before saving."""
    import matplotlib.pyplot as plt

    groups, outputs = design["groups"], design["outputs"]
    keys = table[groups].drop_duplicates().sort_values(groups).to_dict("records") if groups \
        else [{}]
    method = design["method"]
    n_params = len(design["parameters"])
    width = 3.6 if method == "morris" else max(3.6, 0.32 * n_params + 1.2)
    fig, axes = plt.subplots(len(outputs), len(keys), squeeze=False, dpi=150,
                             figsize=(width * len(keys), 3.2 * len(outputs)))
    for i, output in enumerate(outputs):
        for j, key in enumerate(keys):
            ax = axes[i][j]
            part = table[table["output"] == output]
            for col, value in key.items():
                part = part[part[col] == value]
            title = f"{output}: {_group_label(pd.Series(key), groups)}" if key else output
            ax.set_title(title, fontsize=8)
            ax.tick_params(labelsize=7)
            if method == "morris":
                _morris_panel(ax, part, label_top)
            else:
                _sobol_panel(ax, part)
    fig.tight_layout()
    return fig


def _morris_panel(ax, part: pd.DataFrame, label_top: int) -> None:
    ok = part[np.isfinite(part["mu_star"])]
    if ok.empty or not (ok["mu_star"] > 0).any():
        text = "no indices" if ok.empty else "every mu* = 0\n(no parameter changes it)"
        ax.text(0.5, 0.5, text, ha="center", va="center", fontsize=7, transform=ax.transAxes)
        ax.set_xticks([])
        ax.set_yticks([])
        return
    ax.errorbar(ok["mu_star"], ok["sigma"], xerr=ok["mu_star_conf"], fmt="o", ms=3.5, lw=0.7,
                color="#2166ac", ecolor="#92c5de", capsize=1.5)
    for r in ok.sort_values("mu_star", ascending=False).head(label_top).itertuples():
        if r.mu_star > 0:
            ax.annotate(r.parameter, (r.mu_star, r.sigma), fontsize=6, xytext=(3, 2),
                        textcoords="offset points")
    floor = float(ok["noise_floor"].iloc[0])
    if np.isfinite(floor):
        ax.axvline(floor, color="0.5", ls="--", lw=0.7, label="noise floor")
        ax.legend(fontsize=6, loc="lower right", frameon=False)
    top = max(float((ok["mu_star"] + ok["mu_star_conf"]).max()),
              floor if np.isfinite(floor) else 0.0)
    ax.set_xlim(0, 1.15 * top)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("mu* (mean |elementary effect|)", fontsize=7)
    ax.set_ylabel("sigma", fontsize=7)
    ax.grid(lw=0.3, alpha=0.5)


def _sobol_panel(ax, part: pd.DataFrame) -> None:
    ok = part.sort_values("ST", ascending=False)
    x = np.arange(len(ok))
    if not np.isfinite(ok["ST"]).any():
        ax.text(0.5, 0.5, "no indices", ha="center", va="center", transform=ax.transAxes)
        return
    ax.bar(x - 0.2, ok["S1"], 0.4, yerr=ok["S1_conf"], label="S1", color="#92c5de",
           error_kw=dict(lw=0.7, capsize=1.5))
    ax.bar(x + 0.2, ok["ST"], 0.4, yerr=ok["ST_conf"], label="ST", color="#2166ac",
           error_kw=dict(lw=0.7, capsize=1.5))
    ax.set_xticks(x, ok["parameter"], rotation=60, ha="right", fontsize=6)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_ylabel("Sobol' index", fontsize=7)
    ax.legend(fontsize=6, frameon=False)
    ax.grid(axis="y", lw=0.3, alpha=0.5)


def write_report(folder: str | Path) -> dict:
    """indices.csv, sensitivity.png / .svg and summary.md in the results folder."""
    import matplotlib

    matplotlib.use("Agg")
    folder = Path(folder)
    design, _ = load(folder)
    table = indices(folder)
    atomic_write(folder / "indices.csv", lambda tmp: table.to_csv(tmp, index=False))
    figures = [figure(table, design, folder / f"sensitivity.{ext}") for ext in ("png", "svg")]
    text = summary_markdown(table, design)
    atomic_write_text(folder / "summary.md", text)
    score = "mu_star" if design["method"] == "morris" else "ST"
    return {"table": table, "figures": figures, "summary": folder / "summary.md", "text": text,
            "complete": bool(np.isfinite(table[score]).all())}
