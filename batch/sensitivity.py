"""A global sensitivity analysis of the model's parameters: its design, sample and runs.

Which of the parameters the paper leaves open decide its findings? The standard answer for an
agent-based model is a global sensitivity analysis (ten Broeke et al., JASSS 2016): Morris screening
over every open parameter, then Sobol' indices on the few that Morris ranks highest. SALib does the
statistics (sampling here, the indices in ``analysis.sensitivity``); the runs are an ordinary
experiment (``batch.experiment``) whose configurations are SALib's sample points, so they go through
the sweep machinery of ``fleet sweep``: local processes or Dask, one row per run in runs.parquet,
resumable after an interruption, failed runs recorded.

Design file (``experiments/sensitivity_morris.toml``)::

    name = "sensitivity_morris"
    method = "morris"          # or "sobol"
    samples = 10               # Morris: trajectories r; Sobol: base sample N (a power of 2)
    levels = 4                 # Morris: levels of its grid (even)
    second_order = false       # Sobol: S1 and ST only, N (D + 2) points (S2 is not computed)
    sample_seed = 2026         # of SALib's sample and of the bootstrap confidence intervals
    robots = [16, 32]          # fleet sizes (each one gets its own indices)
    rule = "both"              # corridor rule: "on", "off" or "both"
    seeds = [1, 2, 3]          # the replicates of every sample point (common random numbers)
    duration = 600
    outputs = ["g_e", "lost_ratio_spread", "speed_ratio_mean", "stalled_share"]
    out = "results/sensitivity_morris"
    [fixed]                    # parameters held at one value (else the model's defaults)
    [parameters]               # the sampled ones and their ranges
    k_a = [30.0, 200.0]        # a number: [low, high] inside the parameter's valid range
    n_eng_max = [1, 3]         # a whole number: each of 1, 2, 3 equally likely
    corridor_rule = [false, true]
    contact = ["none", "rigid"]  # a choice: the choices to pick from, each equally likely
    [quick]                    # what `--quick` changes (any key above but quick; its
    samples = 2                # [quick.parameters] and [quick.fixed] change those lines only)

SALib samples the unit cube; a point's coordinate u in [0, 1] becomes the parameter's value:
low + u (high - low) for a number; low + floor(u (high - low + 1)) for a whole number (the last
stratum includes u = 1); the k-th of K choices for u in [k/K, (k+1)/K) (a boolean: false below 0.5).
Every sample point is checked as a whole (``Parameters``) before a run starts.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from batch.config import ConfigError, read_toml
from batch.experiment import Experiment
from model.files import atomic_write_text
from model.parameters import ParameterError, Parameters, unknown_name_message

#: the file of the results folder that says what was sampled (``Design.to_json``), which
#: ``analysis.sensitivity`` reads back (docs/sensitivity.md lists the folder's files)
DESIGN_FILE = "sensitivity.json"

#: the methods of SALib this command runs (sampler and analysis), and what else SALib offers
METHODS = ("morris", "sobol")
OTHER_SALIB_METHODS = ("fast", "rbd_fast", "delta", "dgsm", "ff", "pawn", "hdmr", "enhanced_hdmr",
                       "rsa", "discrepancy", "radial_ee", "sobol_jansen", "shapley")
KEYS = {"name", "method", "samples", "levels", "second_order", "sample_seed", "robots", "rule",
        "seeds", "duration", "outputs", "out", "confidence", "resamples", "fixed", "parameters",
        "quick"}
RULES = {"on": [True], "off": [False], "both": [False, True]}


@dataclass(frozen=True)
class Range:
    """What a sampled parameter may take: ``kind`` is "float", "int", "bool" or "choice"."""

    name: str
    kind: str
    low: float | None = None
    high: float | None = None
    choices: tuple = ()

    def value(self, u: float) -> Any:
        """The parameter's value at the unit-cube coordinate ``u`` (see the module's docstring)."""
        if self.kind == "float":
            return self.low + u * (self.high - self.low)
        if self.kind == "int":
            low, high = int(self.low), int(self.high)
            return min(low + math.floor(u * (high - low + 1)), high)
        k = min(math.floor(u * len(self.choices)), len(self.choices) - 1)
        return self.choices[k]

    def to_json(self) -> dict:
        out = {"name": self.name, "kind": self.kind}
        if self.kind in ("float", "int"):
            out.update(low=self.low, high=self.high)
        else:
            out["choices"] = list(self.choices)
        return out


@dataclass
class Design:
    """A sensitivity analysis as the design file states it (checked completely on reading)."""

    name: str
    method: str
    samples: int
    ranges: list[Range]
    seeds: list[int]
    levels: int = 4
    second_order: bool = False
    sample_seed: int = 1
    robots: list[int] | None = None
    rules: list[bool] | None = None
    duration: float | None = None
    outputs: list[str] = field(default_factory=lambda: ["g_e"])
    out: str | None = None
    confidence: float = 0.95
    resamples: int = 1000
    fixed: dict[str, Any] = field(default_factory=dict)

    # -- SALib's sample ---------------------------------------------------------------------------
    def problem(self) -> dict:
        """SALib's problem: every parameter on the unit interval (mapped by ``Range.value``)."""
        return {"num_vars": len(self.ranges), "names": [r.name for r in self.ranges],
                "bounds": [[0.0, 1.0]] * len(self.ranges)}

    def unit_sample(self) -> np.ndarray:
        """SALib's sample of the unit cube, one row per sample point. A warning of SALib's or
        scipy's about the sample size (a Sobol' base sample that is not a power of 2, an odd number
        of Morris levels) is a refusal: it is raised as a ``ConfigError``."""
        from SALib.sample import morris, sobol

        with warnings.catch_warnings():
            warnings.simplefilter("error")
            try:
                if self.method == "morris":
                    return morris.sample(self.problem(), self.samples, num_levels=self.levels,
                                         seed=self.sample_seed)
                return sobol.sample(self.problem(), self.samples,
                                    calc_second_order=self.second_order, seed=self.sample_seed)
            except (ValueError, UserWarning, RuntimeWarning) as err:
                what = (f"samples = {self.samples}, levels = {self.levels}"
                        if self.method == "morris" else f"samples = {self.samples}")
                text = " ".join(str(err).split())
                raise ConfigError(f"{self.name}: SALib's {self.method} sampler refuses {what}: "
                                  f"{text}") from None

    def points(self, unit: np.ndarray | None = None) -> list[dict[str, Any]]:
        unit = self.unit_sample() if unit is None else unit
        return [{r.name: r.value(float(u)) for r, u in zip(self.ranges, row)} for row in unit]

    # -- the runs ---------------------------------------------------------------------------------
    def experiment(self, unit: np.ndarray | None = None) -> Experiment:
        """The runs: every sample point x fleet size x rule x seed (one experiment; checked)."""
        sweep = {}
        if self.robots is not None:
            sweep["n_robots"] = list(self.robots)
        if self.rules is not None:
            sweep["corridor_rule"] = list(self.rules)
        exp = Experiment(name=self.name, fixed=dict(self.fixed), sweep=sweep,
                         replicates=len(self.seeds), seeds=list(self.seeds),
                         duration=self.duration, design=self.points(unit))
        try:
            exp.check(self.name)
        except ConfigError as err:
            raise ConfigError(f"{err}; narrow the ranges in [parameters] so that every "
                              "combination is valid") from None
        return exp

    def groups(self) -> list[str]:
        """The columns whose every combination gets its own indices."""
        return [c for c, v in (("n_robots", self.robots), ("corridor_rule", self.rules)) if v]

    def runs_needed(self) -> int:
        per_point = len(self.seeds) * len(self.robots or [0]) * len(self.rules or [0])
        d = len(self.ranges)
        points = {"morris": self.samples * (d + 1),
                  "sobol": self.samples * (2 * d + 2 if self.second_order else d + 2)}[self.method]
        return points * per_point

    def to_json(self, unit: np.ndarray) -> dict:
        """What ``analysis.sensitivity`` needs, stored as ``sensitivity.json``."""
        return {"name": self.name, "method": self.method, "samples": self.samples,
                "levels": self.levels, "second_order": self.second_order,
                "sample_seed": self.sample_seed, "confidence": self.confidence,
                "resamples": self.resamples, "outputs": self.outputs, "groups": self.groups(),
                "seeds": self.seeds, "parameters": [r.to_json() for r in self.ranges],
                "unit_sample": unit.tolist()}


# -- reading a design file ----------------------------------------------------------------------------
def read_design(path: str | Path, quick: bool = False) -> Design:
    path = Path(path)
    source = f"sensitivity file {path}"
    data = read_toml(path, source)
    return design_from_dict(data, source, quick)


def design_from_dict(data: dict, source: str = "sensitivity design", quick: bool = False) -> Design:
    """The design of a design file's tables (``quick``: with its [quick] changes), every key
    checked; ``source`` names the file in errors."""
    data = _with_quick(data, source, quick)
    name = data.get("name", "sensitivity")
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f"{source}: name must be a non-empty string")
    method = _method(data, source)
    sampling = _sampling(data, method, source)
    seeds = _seeds(data, source)
    ranges, fixed = _sampled(data, method, source)
    robots, rules, duration = _grid(data, source)
    outputs = data.get("outputs", ["g_e"])
    if not isinstance(outputs, list) or not outputs or not all(isinstance(o, str) for o in outputs):
        raise ConfigError(f"{source}: outputs = {outputs!r}: must be a non-empty list of names, "
                          "e.g. [\"g_e\", \"lost_ratio_spread\"]")
    if len(set(outputs)) != len(outputs):
        raise ConfigError(f"{source}: outputs = {outputs!r}: each output once")
    out = data.get("out")
    if out is not None and (not isinstance(out, str) or not out.strip()):
        raise ConfigError(f"{source}: out must be a folder name (a non-empty string)")
    return Design(name=name, method=method, ranges=ranges, seeds=seeds, robots=robots,
                  rules=rules, duration=duration, outputs=list(outputs), out=out, fixed=fixed,
                  **sampling)


def _with_quick(data: dict, source: str, quick: bool) -> dict:
    """The design file's keys, checked; with ``quick``, its [quick] table's over them (and the
    name and folder get ``_quick``, unless [quick] gives its own)."""
    for key in data:
        if key not in KEYS:
            raise ConfigError(f"{source}: unknown key '{key}' (allowed: {', '.join(sorted(KEYS))})")
    overrides = data.get("quick", {})
    if not isinstance(overrides, dict):
        raise ConfigError(f"{source}: 'quick' must be a table of the keys --quick changes")
    for key in overrides:
        if key not in KEYS - {"quick"}:
            raise ConfigError(f"{source}: [quick]: unknown key '{key}' (allowed: "
                              f"{', '.join(sorted(KEYS - {'quick'}))})")
    if not quick:
        return data
    if not overrides:
        raise ConfigError(f"{source}: --quick needs a [quick] table (the keys it changes, e.g. "
                          "samples = 2)")
    merged = {**data, **overrides}
    for table in ("fixed", "parameters"):  # [quick.parameters] changes some ranges only
        if isinstance(data.get(table), dict) and isinstance(overrides.get(table), dict):
            merged[table] = {**data[table], **overrides[table]}
    merged.setdefault("name", "sensitivity")
    if "name" not in overrides:
        merged["name"] = f"{merged['name']}_quick"
    if "out" in merged and "out" not in overrides:
        merged["out"] = f"{merged['out']}_quick"
    return merged


def _method(data: dict, source: str) -> str:
    method = data.get("method")
    if method is None:
        raise ConfigError(f"{source}: method is missing; give method = \"morris\" or \"sobol\"")
    if method not in METHODS:
        if method in OTHER_SALIB_METHODS:
            raise ConfigError(f"{source}: method = {method!r}: SALib offers it but fleet "
                              f"sensitivity runs only {' and '.join(METHODS)}")
        raise ConfigError(f"{source}: method = {method!r}: not a method SALib offers here "
                          f"(allowed: {', '.join(METHODS)})")
    return method


def _sampling(data: dict, method: str, source: str) -> dict:
    """The sample's size and seed, the method's own settings and the bootstrap's."""
    samples = _whole(data, "samples", source, low=1, required=True)
    levels = _whole(data, "levels", source, low=2, default=4)
    if "levels" in data and method != "morris":
        raise ConfigError(f"{source}: levels is Morris's; method {method!r} has none")
    if "second_order" in data and method != "sobol":
        raise ConfigError(f"{source}: second_order is Sobol's; method {method!r} has none")
    second_order = data.get("second_order", False)
    if second_order is not False:
        raise ConfigError(f"{source}: second_order = {second_order!r}: fleet sensitivity computes "
                          "first-order and total indices (S1, ST: N (D + 2) points); leave it "
                          "false or out")
    sample_seed = _whole(data, "sample_seed", source, low=0, default=1)
    resamples = _whole(data, "resamples", source, low=2, default=1000)
    confidence = data.get("confidence", 0.95)
    if isinstance(confidence, bool) or not isinstance(confidence, int | float) \
            or not 0 < confidence < 1:
        raise ConfigError(f"{source}: confidence = {confidence!r}: must be a number between 0 "
                          "and 1 (e.g. 0.95)")
    return {"samples": samples, "levels": levels, "second_order": second_order,
            "sample_seed": sample_seed, "resamples": resamples, "confidence": float(confidence)}


def _seeds(data: dict, source: str) -> list[int]:
    seeds = data.get("seeds")
    if seeds is None:
        raise ConfigError(f"{source}: seeds is missing: give each replicate's seed, e.g. "
                          "seeds = [1, 2, 3]")
    if not isinstance(seeds, list) or not seeds or not all(
            isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
        raise ConfigError(f"{source}: seeds = {seeds!r}: must be a non-empty list of whole "
                          "numbers >= 0")
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"{source}: seeds = {seeds!r}: must all differ")
    return list(seeds)


def _sampled(data: dict, method: str, source: str) -> tuple[list[Range], dict[str, Any]]:
    """The sampled parameters' ranges ([parameters]) and the fixed values ([fixed])."""
    table = data.get("parameters")
    if not isinstance(table, dict) or not table:
        raise ConfigError(f"{source}: [parameters] is missing or empty; add the sampled "
                          "parameters with their ranges, e.g. k_a = [30.0, 200.0]")
    ranges = [parse_range(n, v, source) for n, v in table.items()]
    if method == "sobol" and len(ranges) < 2:
        raise ConfigError(f"{source}: Sobol' indices need at least 2 sampled parameters")
    fixed = data.get("fixed", {})
    if not isinstance(fixed, dict):
        raise ConfigError(f"{source}: 'fixed' must be a table of parameter = value")
    for n in fixed:
        if n not in Parameters.names():
            raise ConfigError(f"{source}: [fixed]: {unknown_name_message(n)}")
        if n in table:
            raise ConfigError(f"{source}: '{n}' is both fixed and sampled")
    return ranges, dict(fixed)


def _grid(data: dict, source: str) -> tuple[list[int] | None, list[bool] | None, float | None]:
    """The fleet sizes, the corridor rule and the run length every sample point is run at (none
    of them also sampled or fixed)."""
    table, fixed = data["parameters"], data.get("fixed", {})
    robots = data.get("robots")
    if robots is not None:
        if not isinstance(robots, list) or not robots or not all(
                isinstance(n, int) and not isinstance(n, bool) for n in robots):
            raise ConfigError(f"{source}: robots = {robots!r}: must be a list of fleet sizes, "
                              "e.g. [16, 32]")
        if len(set(robots)) != len(robots):
            raise ConfigError(f"{source}: robots = {robots!r}: each fleet size once")
    rule = data.get("rule")
    if rule is not None and rule not in RULES:
        raise ConfigError(f"{source}: rule = {rule!r}: must be \"on\", \"off\" or \"both\"")
    for key, param in (("robots", "n_robots"), ("rule", "corridor_rule")):
        if data.get(key) is not None and (param in table or param in fixed):
            raise ConfigError(f"{source}: {param} is {'sampled' if param in table else 'fixed'} "
                              f"and {key} is given too: give one")
    duration = data.get("duration")
    if duration is not None:
        if isinstance(duration, bool) or not isinstance(duration, int | float):
            raise ConfigError(f"{source}: duration = {duration!r}: must be a number of seconds")
        if "duration" in table or "duration" in fixed:
            raise ConfigError(f"{source}: duration is given at the top and in a table: give it "
                              "once")
        duration = float(duration)
    return robots, RULES[rule] if rule else None, duration


def parse_range(name: str, bounds: Any, source: str) -> Range:
    """One line of ``[parameters]``: the parameter and what it may take (checked against its
    valid range in ``Parameters``)."""
    where = f"{source}: [parameters] {name} = {bounds!r}"
    if name not in Parameters.names():
        raise ConfigError(f"{source}: [parameters]: {unknown_name_message(name)}")
    spec = Parameters.spec(name)
    kind = type(spec.default)
    if kind is bool:
        if not (isinstance(bounds, list) and sorted(bounds) == [False, True]
                and all(isinstance(b, bool) for b in bounds)):
            raise ConfigError(f"{where}: {name} is true or false; sample it as [false, true]")
        return Range(name, "bool", choices=(False, True))
    if kind is str:
        choices = spec.metadata["choices"]
        if not (isinstance(bounds, list) and len(bounds) >= 2
                and all(isinstance(b, str) for b in bounds)):
            raise ConfigError(f"{where}: {name} is a choice; list two or more of "
                              f"{', '.join(map(repr, choices))}")
        for b in bounds:
            if b not in choices:
                raise ConfigError(f"{where}: {b!r} is not a choice of {name} (allowed: "
                                  f"{', '.join(map(repr, choices))})")
        if len(set(bounds)) != len(bounds):
            raise ConfigError(f"{where}: each choice once")
        return Range(name, "choice", choices=tuple(bounds))
    ok = (isinstance(bounds, list) and len(bounds) == 2
          and all(isinstance(v, int | float) and not isinstance(v, bool) for v in bounds))
    if not ok:
        raise ConfigError(f"{where}: expected [low, high] (two numbers)")
    low, high = bounds
    if not all(math.isfinite(v) for v in bounds):
        raise ConfigError(f"{where}: the bounds must be finite numbers")
    if not low < high:
        raise ConfigError(f"{where}: low must be below high (reversed or equal bounds)")
    if kind is int and not (float(low).is_integer() and float(high).is_integer()):
        raise ConfigError(f"{where}: {name} is a whole number; give whole-number bounds")
    for v in bounds:
        try:
            Parameters.check_value(name, int(v) if kind is int else float(v))
        except ParameterError as err:
            raise ConfigError(f"{where}: outside the valid range: {err}") from None
    return Range(name, "int" if kind is int else "float", float(low), float(high))


def _whole(data: dict, key: str, source: str, *, low: int, default: int | None = None,
           required: bool = False) -> int:
    if key not in data:
        if required:
            raise ConfigError(f"{source}: {key} is missing (the base sample size: Morris's "
                              "trajectories, Sobol's N)")
        return default
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigError(f"{source}: {key} = {value!r}: must be a whole number >= {low}")
    return value


# -- running ----------------------------------------------------------------------------------------
def prepare(design: Design) -> tuple[np.ndarray, Experiment]:
    """SALib's sample and the experiment of its runs (every problem found here, nothing run)."""
    unit = design.unit_sample()
    return unit, design.experiment(unit)


def write_design(design: Design, unit: np.ndarray, out: str | Path) -> Path:
    """``sensitivity.json`` in the results folder (after ``run_experiment`` has checked that the
    folder is new or holds these same runs)."""
    path = Path(out) / DESIGN_FILE
    atomic_write_text(path, json.dumps(design.to_json(unit), indent=1))
    return path
