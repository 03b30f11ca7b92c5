"""The calibration search's candidates, ranked by the findings of §4 they reproduce
(``docs/calibration.md``).

A calibration sweep varies open parameters (a ``[sweep]`` grid or an ``[lhs]`` sample) at the fleet
sizes that decide the findings. Each distinct setting of the varied parameters (other than the
fleet size and the rule) is one *candidate*; ``check_findings`` decides its four findings from its
own runs, exactly as ``fleet report`` does for a whole sweep, with the same thresholds.

    python -m analysis.calibration RESULTS_FOLDER [--top N]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import pandas as pd

from analysis.metrics import global_evaluation
from analysis.report import ReportError, check_findings, load_runs
from model.parameters import Parameters

#: columns of runs.parquet that are not parameters of a candidate
NOT_CANDIDATE = {"run_id", "replicate", "seed", "n_robots", "corridor_rule"}


def candidate_columns(runs: pd.DataFrame) -> list[str]:
    """The varied parameters (columns that are parameters), but the fleet size and the rule."""
    names = set(Parameters.names()) - NOT_CANDIDATE
    return [c for c in runs.columns if c in names]


#: bootstrap resamples behind a candidate's hold shares (``hold_shares``)
DRAWS = 100


def hold_shares(group: pd.DataFrame, draws: int = DRAWS, seed: int = 0) -> dict[str, float]:
    """How much a candidate's verdicts rest on a few of its runs: in ``draws`` bootstrap resamples
    of its runs (the replicates of each fleet size and rule drawn with replacement, as many as it
    has; seeded, so the same runs give the same shares), the share in which each finding holds
    (``p1``..``p4``) and in which all four hold at once (``p_all``).

    A crowded outcome is a rare collapse or none: a verdict that one run decides holds in about
    half the resamples, one that no single run decides in (nearly) all. The verdicts themselves
    stay ``check_findings``' on the runs as they are; the shares only steer the search."""
    rng = np.random.default_rng(seed)
    columns = [c for c in ("n_robots", "corridor_rule", "lost_ratio", "corridor_incursions")
               if c in group]
    runs = group[columns].reset_index(drop=True)
    cells = runs.groupby(["n_robots", "corridor_rule"], sort=True).indices
    sizes, rules = zip(*cells) if cells else ((), ())
    lost = runs["lost_ratio"].to_numpy()
    held = np.zeros((draws, 4), dtype=bool)
    for d in range(draws):
        picks = [rng.choice(rows, size=len(rows)) for rows in cells.values()]
        # (g_e of each fleet size and rule, Eq. 9: all that check_findings reads of the table)
        table = pd.DataFrame({"n_robots": sizes, "corridor_rule": rules,
                              "g_e": [lost[rows].mean() for rows in picks]})
        findings = check_findings(table, runs.iloc[np.concatenate(picks)])
        held[d] = [bool(f.holds) for f in findings]
    shares = {f"p{k + 1}": float(held[:, k].mean()) for k in range(4)}
    shares["p_all"] = float(held.all(axis=1).mean())
    return shares


def _spread(d: pd.DataFrame) -> float:
    return float(d["lost_ratio"].max() - d["lost_ratio"].min()) if len(d) else float("nan")


def rank(runs: pd.DataFrame, by: list[str], draws: int = 0) -> pd.DataFrame:
    """One row per candidate: its parameters, which findings hold, and the numbers they rest on;
    the most findings first, then the widest margin of finding 4 (its spread at 30-32 robots
    without the rule over twice the larger of the other two spreads). With ``draws`` > 0 also
    its ``hold_shares`` from that many resamples."""
    rows = []
    for key, group in runs.groupby(by, sort=True) if by else [((), runs)]:
        key = key if isinstance(key, tuple) else (key,)
        table = global_evaluation(group, by=["n_robots", "corridor_rule"])
        findings = check_findings(table, group)
        ge = {(int(r.n_robots), bool(r.corridor_rule)): r.g_e for r in table.itertuples()}
        off, on = group[~group["corridor_rule"]], group[group["corridor_rule"]]
        big_off = _spread(off[off["n_robots"].between(30, 32)])
        mid_off = _spread(off[off["n_robots"].between(14, 24)])
        big_on = _spread(on[on["n_robots"].between(30, 32)])
        row = dict(zip(by, key))
        row.update({f"f{f.number}": f.holds for f in findings})
        row["held"] = sum(bool(f.holds) for f in findings)
        row.update({f"m{f.number}": f.margin for f in findings})
        margins = [f.margin for f in findings if f.margin is not None]
        row["shortfall"] = sum(min(m, 0.0) for m in margins) if margins else float("nan")
        if draws:
            row.update(hold_shares(group, draws))
        row.update({
            "ge4_off": ge.get((4, False)), "ge4_on": ge.get((4, True)),
            "ge16_off": ge.get((16, False)), "ge16_on": ge.get((16, True)),
            "worst14_30_on": max((g for (n, r), g in ge.items() if r and 14 <= n <= 30),
                                 default=float("nan")),
            "ge30_on": ge.get((30, True)), "ge32_on": ge.get((32, True)),
            "ge34_on": ge.get((34, True)),
            "spread30_32_off": big_off, "spread14_24_off": mid_off, "spread30_32_on": big_on,
            "margin4": big_off - 2 * max(mid_off, big_on),
            "runs": len(group),
        })
        rows.append(row)
    out = pd.DataFrame(rows)
    return out.sort_values(["held", "margin4"], ascending=False, kind="stable").reset_index(drop=True)


def search_order(ranked: pd.DataFrame) -> pd.DataFrame:
    """The candidates from nearest to the paper's four findings to farthest, as a calibration
    search reads them (``batch/search.py``). With hold shares (``rank(..., draws)``): the largest
    share of resamples holding all four first, then the most findings expected to hold (the sum
    of p1..p4). Then, and alone without them: the most findings held, then the smallest shortfall
    (the margins of the findings that fail, summed: how far they are from holding, in lost-ratio
    units), then the widest margin of finding 4."""
    keys = (["p_all", "p_sum"] if "p_all" in ranked else []) + ["held", "shortfall", "margin4"]
    if "p_all" in ranked:
        ranked = ranked.assign(p_sum=ranked[["p1", "p2", "p3", "p4"]].sum(axis=1))
    return ranked.sort_values(keys, ascending=False, kind="stable").reset_index(drop=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m analysis.calibration", description=__doc__)
    parser.add_argument("folder")
    parser.add_argument("--top", type=int, default=15)
    args = parser.parse_args(argv)
    try:
        runs = load_runs(args.folder)
    except ReportError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    ranked = rank(runs, candidate_columns(runs))
    ranked.to_csv(f"{args.folder}/candidates.csv", index=False)
    with pd.option_context("display.width", 250, "display.max_columns", 40,
                           "display.float_format", "{:.3f}".format):
        print(ranked.head(args.top).to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
