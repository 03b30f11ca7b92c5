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


def _spread(d: pd.DataFrame) -> float:
    return float(d["lost_ratio"].max() - d["lost_ratio"].min()) if len(d) else float("nan")


def rank(runs: pd.DataFrame, by: list[str]) -> pd.DataFrame:
    """One row per candidate: its parameters, which findings hold, and the numbers they rest on;
    the most findings first, then the widest margin of finding 4 (its spread at 30-32 robots
    without the rule over twice the larger of the other two spreads)."""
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
    search reads them (``batch/search.py``): the most findings held first, then the smallest
    shortfall (the margins of the findings that fail, summed: how far they are from holding, in
    lost-ratio units), then the widest margin of finding 4."""
    return ranked.sort_values(["held", "shortfall", "margin4"], ascending=False,
                              kind="stable").reset_index(drop=True)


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
