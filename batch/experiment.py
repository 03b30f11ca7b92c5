"""An experiment: fixed parameters, swept parameters, replicates with explicit seeds, run length.

It is read from a TOML file and/or ``fleet sweep`` options, checked completely before anything runs,
and expands into a deterministic list of runs (``RunSpec``). Its canonical JSON form is stored in the
results folder, so that resuming can tell a folder of the same experiment from another one.

TOML form (see ``experiments/paper_fig4.toml``)::

    name = "paper_fig4"
    replicates = 7          # seeds seed, seed + 1, ... (the same for every configuration)
    seed = 1
    duration = 600          # simulated seconds per run
    series = ["lost_ratio"] # optional: per-step time series of these model variables
    out = "results/fig4"    # optional: the results folder (relative to where fleet runs)
    [fixed]                 # parameters held at one value
    belt_speed = 0.05
    [sweep]                 # parameters crossed with each other: lists or "start:stop:step"
    n_robots = "4:34:2"     # 4, 6, ..., 34 (stop included)
    corridor_rule = [false, true]

Instead of ``replicates``/``seed``, ``seeds = [11, 12, 13]`` gives each replicate's seed. A Latin
hypercube sample (``scipy.stats.qmc.LatinHypercube``) of N points over ranges, crossed with the grid
of ``[sweep]`` (if any)::

    [lhs]
    points = 40             # N configurations, one per stratum of every range
    seed = 3                # of the sample (default: the experiment's seed)
    k_a = [30.0, 200.0]     # parameter = [low, high]; whole-number parameters get whole numbers
    arrival_mean = [2.0, 6.0]

Configurations that vary several parameters together (not a grid), each crossed with the grid of
``[sweep]``: one ``[[design]]`` table per configuration, each naming the same parameters::

    [[design]]
    arrival_mean = 4.0      # Table 1: 4 +- 2 s
    arrival_sd = 2.0
    [[design]]
    arrival_mean = 2.0      # twice as busy, the same coefficient of variation
    arrival_sd = 1.0
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from batch.config import ConfigError, read_toml
from model.parameters import ParameterError, Parameters, unknown_name_message
from model.recording import MODEL_REPORTERS

TOP_KEYS = {"name", "replicates", "seed", "seeds", "duration", "series", "out", "fixed", "sweep",
            "lhs", "design"}
LHS_KEYS = {"points", "seed"}
#: most runs one experiment may hold (a typo like 4:100000000 should not hang the check)
MAX_RUNS = 1_000_000


@dataclass(frozen=True)
class RunSpec:
    """One run of an experiment: its place in the grid, its parameters and its seed."""

    run_id: int
    replicate: int
    seed: int
    params: dict[str, Any]  # every parameter that differs from the defaults or is swept
    swept: tuple[str, ...]
    series: tuple[str, ...] = ()
    point: int | None = None  # its point of an explicit design (a sensitivity sample), if any

    def key(self) -> str:
        return json.dumps({"params": self.params, "seed": self.seed}, sort_keys=True)


@dataclass
class Experiment:
    name: str = "sweep"
    fixed: dict[str, Any] = field(default_factory=dict)
    sweep: dict[str, list] = field(default_factory=dict)
    replicates: int = 1
    seed: int = 1
    duration: float | None = None
    series: list[str] = field(default_factory=list)
    seeds: list[int] | None = None  # explicit seed per replicate (else seed, seed + 1, ...)
    out: str | None = None  # default results folder
    lhs: dict[str, Any] = field(default_factory=dict)  # {"points": N, "seed": S, "ranges": {...}}
    #: explicit configurations (a sensitivity sample, batch.sensitivity), crossed with the grid
    design: list[dict[str, Any]] = field(default_factory=list)

    # -- building ---------------------------------------------------------------------------------
    @classmethod
    def from_toml(cls, path: str | Path) -> Experiment:
        path = Path(path)
        data = read_toml(path, f"experiment file {path}")
        return cls.from_dict(data, source=f"experiment file {path}")

    @classmethod
    def from_dict(cls, data: dict, source: str = "experiment") -> Experiment:
        for key in data:
            if key not in TOP_KEYS:
                raise ConfigError(f"{source}: unknown key '{key}' (allowed: "
                                  f"{', '.join(sorted(TOP_KEYS))})")
        for table in ("fixed", "sweep", "lhs"):
            if not isinstance(data.get(table, {}), dict):
                raise ConfigError(f"{source}: '{table}' must be a table of parameter = value")
        series = data.get("series", [])
        if not isinstance(series, list):
            raise ConfigError(f"{source}: series must be a list of model variable names")
        seeds = data.get("seeds")
        if seeds is not None:
            if not isinstance(seeds, list) or not seeds:
                raise ConfigError(f"{source}: seeds must be a non-empty list of whole numbers")
            if "replicates" in data and data["replicates"] != len(seeds):
                raise ConfigError(f"{source}: replicates = {data['replicates']!r} but seeds lists "
                                  f"{len(seeds)}; give one of them, or make them agree")
            if "seed" in data:
                raise ConfigError(f"{source}: give seed (of replicate 0) or seeds (one per "
                                  "replicate), not both")
        out = data.get("out")
        if out is not None and (not isinstance(out, str) or not out.strip()):
            raise ConfigError(f"{source}: out must be a folder name (a non-empty string)")
        exp = cls(name=data.get("name", "sweep"), fixed=dict(data.get("fixed", {})),
                  replicates=len(seeds) if seeds is not None else data.get("replicates", 1),
                  seed=data.get("seed", 1), duration=data.get("duration"), series=list(series),
                  seeds=list(seeds) if seeds is not None else None, out=out)
        for name, value in data.get("sweep", {}).items():
            exp.sweep[name] = parse_values(name, value, source)
        if "design" in data:
            exp.design = parse_design(data["design"], source)
        if "lhs" in data:
            exp.lhs = parse_lhs(data["lhs"], source)
            if exp.lhs["seed"] is None:
                exp.lhs["seed"] = exp.seed if _whole(exp.seed) else 0
        exp.check(source)
        return exp

    def check(self, source: str = "experiment") -> None:
        """Every problem is found here, before a run starts."""
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"{source}: name must be a non-empty string")
        self._check_seeds(source)
        self._check_names(source)
        if self.lhs:
            check_lhs(self.lhs, source)
        if "duration" in self.fixed or "duration" in self.sweep:
            if self.duration is not None:
                raise ConfigError(f"{source}: give duration once (top level or as a parameter)")
        for var in self.series:
            if var not in MODEL_REPORTERS:
                raise ConfigError(f"{source}: series variable '{var}' is not a model variable "
                                  f"(allowed: {', '.join(MODEL_REPORTERS)})")
        for name, values in self.sweep.items():
            if not values:
                raise ConfigError(f"{source}: sweep of '{name}' is empty")
        total = self.replicates * (self.lhs.get("points") or len(self.design) or 1)
        for values in self.sweep.values():
            total *= len(values)
        if total > MAX_RUNS:
            raise ConfigError(f"{source}: {total:,} runs (configurations x replicates); at most "
                              f"{MAX_RUNS:,} in one experiment: split it")
        try:
            for params in self.combinations():
                Parameters.from_dict(params)
        except ParameterError as err:
            raise ConfigError(f"{source}: {err}") from None

    def _check_seeds(self, source: str) -> None:
        if isinstance(self.replicates, bool) or not isinstance(self.replicates, int) \
                or self.replicates < 1:
            raise ConfigError(f"{source}: replicates = {self.replicates!r}: must be a whole "
                              "number >= 1")
        if not _whole(self.seed) or self.seed < 0:
            raise ConfigError(f"{source}: seed = {self.seed!r}: must be a whole number >= 0")
        if self.seeds is not None:
            bad = [s for s in self.seeds if not _whole(s) or s < 0]
            if bad:
                raise ConfigError(f"{source}: seeds: {bad[0]!r} is not a whole number >= 0")
            if len(set(self.seeds)) != len(self.seeds):
                raise ConfigError(f"{source}: seeds must all differ (replicates with one seed "
                                  "would be the same run)")
            if self.replicates != len(self.seeds):
                raise ConfigError(f"{source}: replicates = {self.replicates} but seeds lists "
                                  f"{len(self.seeds)}")

    def _check_names(self, source: str) -> None:
        """Every parameter named is one, and each is given one way only (fixed, swept, sampled
        or in the design)."""
        names = set(Parameters.names())
        ranges = self.lhs.get("ranges", {})
        designed = dict.fromkeys(k for point in self.design for k in point)
        if self.design and self.lhs:
            raise ConfigError(f"{source}: an explicit design and [lhs] cannot be combined")
        for name in [*self.fixed, *self.sweep, *ranges, *designed]:
            if name not in names:
                raise ConfigError(f"{source}: {unknown_name_message(name)}")
        for a, b, what in ((self.fixed, self.sweep, "both fixed and swept"),
                           (self.fixed, ranges, "both fixed and sampled ([lhs])"),
                           (self.sweep, ranges, "both swept and sampled ([lhs])"),
                           (self.fixed, designed, "both fixed and in the design"),
                           (self.sweep, designed, "both swept and in the design")):
            both = set(a) & set(b)
            if both:
                raise ConfigError(f"{source}: '{sorted(both)[0]}' is {what}")

    # -- expanding --------------------------------------------------------------------------------
    @property
    def varied(self) -> tuple[str, ...]:
        """The parameters that differ between configurations: swept, then sampled."""
        designed = dict.fromkeys(k for point in self.design for k in point)
        return (*self.sweep, *self.lhs.get("ranges", {}), *designed)

    def combinations(self) -> list[dict[str, Any]]:
        """The grid of ``[sweep]`` (in order), each crossed with the Latin hypercube points or the
        explicit design's points (in their order)."""
        base = dict(self.fixed)
        if self.duration is not None:
            base["duration"] = float(self.duration)
        names = list(self.sweep)
        points = lhs_points(self.lhs) if self.lhs else (self.design or [{}])
        return [{**base, **dict(zip(names, values)), **point}
                for values in itertools.product(*(self.sweep[n] for n in names))
                for point in points]

    def replicate_seeds(self) -> list[int]:
        return list(self.seeds) if self.seeds is not None else \
            [self.seed + r for r in range(self.replicates)]

    def runs(self) -> list[RunSpec]:
        """Configurations x replicates; replicate r of every configuration has the same seed
        (``seeds[r]``, or ``seed + r``: common random numbers across configurations)."""
        out = []
        seeds = self.replicate_seeds()
        for k, params in enumerate(self.combinations()):
            point = k % len(self.design) if self.design else None
            for r, seed in enumerate(seeds):
                out.append(RunSpec(run_id=len(out), replicate=r, seed=seed, params=params,
                                   swept=self.varied, series=tuple(self.series), point=point))
        return out

    def to_json(self) -> dict:
        data = {"name": self.name, "fixed": self.fixed, "sweep": self.sweep,
                "replicates": self.replicates, "seed": self.seed, "duration": self.duration,
                "series": self.series}
        if self.seeds is not None:  # (only when used: older results folders stay resumable)
            data["seeds"] = self.seeds
        if self.lhs:
            data["lhs"] = self.lhs
        if self.design:
            data["design"] = self.design
        return data


def _whole(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def parse_design(tables, source: str) -> list[dict[str, Any]]:
    """``[[design]]``: a list of configurations, each a table of parameter = one value, all
    naming the same parameters (values are checked with the rest of the experiment)."""
    where = f"{source}: [[design]]"
    if not isinstance(tables, list) or not tables or not all(isinstance(t, dict) for t in tables):
        raise ConfigError(f"{where}: expected one or more [[design]] tables of parameter = value")
    names = list(tables[0])
    for k, table in enumerate(tables):
        if not table:
            raise ConfigError(f"{where}: configuration {k + 1} is empty")
        if sorted(table) != sorted(names):
            raise ConfigError(f"{where}: configuration {k + 1} names {sorted(table)}, the first "
                              f"{sorted(names)}; every configuration must name the same parameters")
        for name, value in table.items():
            if isinstance(value, (dict, list)):
                raise ConfigError(f"{where}: {name} = {value!r}: one value per configuration")
    if len({json.dumps(t, sort_keys=True) for t in tables}) != len(tables):
        raise ConfigError(f"{where}: two configurations are the same")
    return [dict(t) for t in tables]


def parse_lhs(table: dict, source: str) -> dict:
    """``[lhs]``: points, an optional seed, and parameter = [low, high] ranges."""
    ranges = {k: v for k, v in table.items() if k not in LHS_KEYS}
    return {"points": table.get("points"), "seed": table.get("seed"), "ranges": ranges}


def check_lhs(lhs: dict, source: str) -> None:
    where = f"{source}: [lhs]"
    points, seed, ranges = lhs.get("points"), lhs.get("seed"), lhs.get("ranges", {})
    if points is None:
        raise ConfigError(f"{where}: points = N (the number of sampled configurations) is missing")
    if not _whole(points) or points < 1:
        raise ConfigError(f"{where}: points = {points!r}: must be a whole number >= 1")
    if seed is not None and (not _whole(seed) or seed < 0):
        raise ConfigError(f"{where}: seed = {seed!r}: must be a whole number >= 0")
    if not ranges:
        raise ConfigError(f"{where}: no ranges; add lines like k_a = [30.0, 200.0]")
    for name, bounds in ranges.items():
        kind = type(Parameters.spec(name).default)
        if kind not in (int, float):
            raise ConfigError(f"{where}: {name} is a {kind.__name__} parameter; only numbers can "
                              "be sampled (sweep it in [sweep] instead)")
        ok = (isinstance(bounds, list) and len(bounds) == 2
              and all(isinstance(v, int | float) and not isinstance(v, bool) for v in bounds))
        if not ok:
            raise ConfigError(f"{where}: {name} = {bounds!r}: expected [low, high] (two numbers)")
        lo, hi = bounds
        if not all(math.isfinite(v) for v in bounds) or not lo < hi:
            raise ConfigError(f"{where}: {name} = {bounds!r}: expected finite low < high")
        if kind is int and not (float(lo).is_integer() and float(hi).is_integer()):
            raise ConfigError(f"{where}: {name} = {bounds!r}: {name} is a whole number; give "
                              "whole-number bounds")


def lhs_points(lhs: dict) -> list[dict[str, Any]]:
    """The Latin hypercube sample: ``points`` configurations, one in each of ``points`` equal
    strata of every range (scipy.stats.qmc.LatinHypercube; whole-number parameters take
    low + floor(u (high - low + 1)))."""
    from scipy.stats import qmc

    ranges = lhs["ranges"]
    names = list(ranges)
    rng = np.random.default_rng(lhs["seed"] if lhs.get("seed") is not None else 0)
    try:
        unit = qmc.LatinHypercube(d=len(names), rng=rng).random(lhs["points"])
    except TypeError:  # scipy < 1.15 names it seed
        unit = qmc.LatinHypercube(d=len(names), seed=rng).random(lhs["points"])
    points = []
    for u in unit:
        point = {}
        for name, value in zip(names, u.tolist()):
            lo, hi = ranges[name]
            if type(Parameters.spec(name).default) is int:
                point[name] = min(int(lo) + math.floor(value * (int(hi) - int(lo) + 1)), int(hi))
            else:
                point[name] = float(lo) + value * (float(hi) - float(lo))
        points.append(point)
    return points


def parse_values(name: str, value: Any, source: str = "sweep") -> list:
    """A sweep's values: a list, one value, or the text "start:stop:step" (stop included)."""
    if isinstance(value, list):
        return list(value)
    if isinstance(value, str) and ":" in value:
        return parse_range(name, value, source)
    if isinstance(value, dict):
        raise ConfigError(f"{source}: sweep of '{name}' must be a list or \"start:stop:step\"")
    return [value]


def parse_range(name: str, text: str, source: str = "sweep") -> list:
    parts = text.split(":")
    if len(parts) not in (2, 3):
        raise ConfigError(f"{source}: {name} = {text!r}: expected start:stop or start:stop:step")
    try:
        nums = [float(p) for p in parts]
    except ValueError:
        raise ConfigError(f"{source}: {name} = {text!r}: start, stop and step must be "
                          "numbers") from None
    start, stop = nums[0], nums[1]
    step = nums[2] if len(nums) == 3 else 1.0
    if step <= 0 or not all(map(lambda v: v == v and abs(v) != float("inf"), nums)):
        raise ConfigError(f"{source}: {name} = {text!r}: step must be a finite number > 0")
    if stop < start:
        raise ConfigError(f"{source}: {name} = {text!r}: stop must not be below start")
    count = int((stop - start) / step + 1e-9) + 1
    if count > MAX_RUNS:
        raise ConfigError(f"{source}: {name} = {text!r}: {count:,} values; at most {MAX_RUNS:,}")
    values = [start + k * step for k in range(count)]
    if all(v.is_integer() for v in nums):
        return [int(v) for v in values]
    return [round(v, 12) for v in values]


def parse_robots(text: str) -> list[int]:
    """``--robots``: "4:34:2" (stop included) or "4,8,16"."""
    text = text.strip()
    if ":" in text:
        values = parse_range("--robots", text, "--robots")
    else:
        try:
            values = [int(v) for v in text.split(",") if v.strip()]
        except ValueError:
            values = []
    if not values or not all(isinstance(v, int) for v in values):
        raise ConfigError(f"--robots {text!r}: expected whole numbers like 4,8,16 or a range "
                          "like 4:34:2")
    return values
