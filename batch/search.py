"""A calibration search: Latin hypercubes one after the other, each in the box where the previous
one came nearest to the paper's findings (``fleet calibrate FILE``, ``docs/calibration.md``).

A search file is an experiment file (``batch/experiment.py``) whose ``[lhs]`` table is the first
box, with a ``[search]`` table::

    [search]
    rounds = 3      # Latin hypercubes, one after the other
    keep = 4        # the best candidates of a round span the next round's box
    pad = 0.1       # ... widened by this share of the round's box on each side
    draws = 100     # bootstrap resamples behind each candidate's hold shares (0: none)

Round r is the experiment with its ``[lhs]`` over box r and seeded ``lhs.seed + r - 1``; its runs
go into ``OUT/round-r``, a results folder of its own (it resumes as any sweep does). Box r + 1
spans, parameter by parameter, the ``keep`` best candidates of round r (``analysis.calibration``
ranks them; the caller hands them here), widened by ``pad`` times box r's width on each side and
kept within box r. The order is by the hold shares (``analysis.calibration.hold_shares``: how
often the findings hold when a candidate's replicates are resampled) when ``draws`` > 0, so that a
candidate whose verdicts one lucky run decides ranks below one they hold on. So a search is
fixed by its file: the same file gives the same rounds, boxes and runs, and an interrupted
search, run again, goes on where it stopped.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

from batch.config import ConfigError, read_toml
from batch.experiment import Experiment
from model.parameters import Parameters

SEARCH_KEYS = {"rounds", "keep", "pad", "draws"}


@dataclass
class Search:
    """A search file: the experiment of its first round, and how the rounds follow."""

    experiment: Experiment
    rounds: int
    keep: int
    pad: float
    draws: int = 0

    @property
    def box(self) -> dict[str, list[float]]:
        """The first round's box: parameter -> [low, high]."""
        return {name: list(r) for name, r in self.experiment.lhs["ranges"].items()}

    def round_experiment(self, r: int, box: dict[str, list[float]]) -> Experiment:
        """Round ``r`` (1, 2, ...): the experiment over ``box``, its own seed and name."""
        exp = copy.deepcopy(self.experiment)
        exp.name = f"{self.experiment.name}-round-{r}"
        exp.lhs["ranges"] = {name: [float(lo), float(hi)] for name, (lo, hi) in box.items()}
        exp.lhs["seed"] = self.experiment.lhs["seed"] + r - 1
        exp.check(f"round {r} of the search")
        return exp


def read_search(path: str | Path) -> Search:
    """A search file, checked completely (one clear line for each problem)."""
    path = Path(path)
    source = f"search file {path}"
    data = read_toml(path, source)
    table = data.pop("search", None)
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: no [search] table (rounds, keep, pad): a search file is an "
                          "experiment file with an [lhs] box and a [search] table")
    unknown = set(table) - SEARCH_KEYS
    if unknown:
        raise ConfigError(f"{source}: [search]: unknown key '{sorted(unknown)[0]}' (allowed: "
                          f"{', '.join(sorted(SEARCH_KEYS))})")
    rounds, keep, pad = table.get("rounds", 3), table.get("keep", 4), table.get("pad", 0.1)
    draws = table.get("draws", 0)
    for name, value, low in (("rounds", rounds, 1), ("keep", keep, 1), ("draws", draws, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ConfigError(f"{source}: [search] {name} = {value!r}: must be a whole number "
                              f"of at least {low}")
    if isinstance(pad, bool) or not isinstance(pad, (int, float)) or not 0 < pad <= 1:
        raise ConfigError(f"{source}: [search] pad = {pad!r}: must be a number in (0, 1]")
    if "lhs" not in data:
        raise ConfigError(f"{source}: no [lhs] table: the search needs a box to start in")
    exp = Experiment.from_dict(data, source=source)
    whole = [n for n in exp.lhs["ranges"] if type(Parameters.spec(n).default) is int]
    if whole:
        raise ConfigError(f"{source}: [lhs] {whole[0]} is a whole number; a search narrows boxes "
                          "of real numbers (sweep it in [sweep] instead)")
    if keep > exp.lhs["points"]:
        raise ConfigError(f"{source}: [search] keep = {keep} is more than the {exp.lhs['points']} "
                          "points of a round ([lhs] points)")
    return Search(exp, rounds, keep, float(pad), draws)


def next_box(box: dict[str, list[float]], best: list[dict], pad: float) -> dict[str, list[float]]:
    """The box after ``box``: for each parameter, from the lowest to the highest value among the
    ``best`` candidates (dicts of parameter values), widened by ``pad`` times the box's width on
    each side, within ``box``."""
    if not best:
        raise ValueError("next_box needs at least one candidate")
    out = {}
    for name, (lo, hi) in box.items():
        values = [float(c[name]) for c in best]
        margin = pad * (hi - lo)
        out[name] = [max(lo, min(values) - margin), min(hi, max(values) + margin)]
    return out
