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
    [fixed]                 # parameters held at one value
    belt_speed = 0.05
    [sweep]                 # parameters crossed with each other: lists or "start:stop:step"
    n_robots = "4:34:2"     # 4, 6, ..., 34 (stop included)
    corridor_rule = [false, true]
"""

from __future__ import annotations

import itertools
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from batch.config import ConfigError
from model.fleet import MODEL_REPORTERS
from model.parameters import ParameterError, Parameters, unknown_name_message

TOP_KEYS = {"name", "replicates", "seed", "duration", "series", "fixed", "sweep"}


@dataclass(frozen=True)
class RunSpec:
    """One run of an experiment: its place in the grid, its parameters and its seed."""

    run_id: int
    replicate: int
    seed: int
    params: dict[str, Any]  # every parameter that differs from the defaults or is swept
    swept: tuple[str, ...]
    series: tuple[str, ...] = ()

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

    # -- building ---------------------------------------------------------------------------------
    @classmethod
    def from_toml(cls, path: str | Path) -> Experiment:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"experiment file {path}: not found") from None
        except (IsADirectoryError, UnicodeDecodeError):
            raise ConfigError(f"experiment file {path}: not a TOML text file") from None
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"experiment file {path}: not valid TOML ({err})") from None
        except OSError as err:
            raise ConfigError(f"experiment file {path}: cannot be read ({err.strerror})") from None
        return cls.from_dict(data, source=f"experiment file {path}")

    @classmethod
    def from_dict(cls, data: dict, source: str = "experiment") -> Experiment:
        for key in data:
            if key not in TOP_KEYS:
                raise ConfigError(f"{source}: unknown key '{key}' (allowed: "
                                  f"{', '.join(sorted(TOP_KEYS))})")
        for table in ("fixed", "sweep"):
            if not isinstance(data.get(table, {}), dict):
                raise ConfigError(f"{source}: '{table}' must be a table of parameter = value")
        exp = cls(name=data.get("name", "sweep"), fixed=dict(data.get("fixed", {})),
                  replicates=data.get("replicates", 1), seed=data.get("seed", 1),
                  duration=data.get("duration"), series=list(data.get("series", [])))
        for name, value in data.get("sweep", {}).items():
            exp.sweep[name] = parse_values(name, value, source)
        exp.check(source)
        return exp

    def check(self, source: str = "experiment") -> None:
        """Every problem is found here, before a run starts."""
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"{source}: name must be a non-empty string")
        if isinstance(self.replicates, bool) or not isinstance(self.replicates, int) \
                or self.replicates < 1:
            raise ConfigError(f"{source}: replicates = {self.replicates!r}: must be a whole "
                              "number >= 1")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"{source}: seed = {self.seed!r}: must be a whole number >= 0")
        names = set(Parameters.names())
        for name in [*self.fixed, *self.sweep]:
            if name not in names:
                raise ConfigError(f"{source}: {unknown_name_message(name)}")
        both = set(self.fixed) & set(self.sweep)
        if both:
            raise ConfigError(f"{source}: '{sorted(both)[0]}' is both fixed and swept")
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
        try:
            for params in self.combinations():
                Parameters.from_dict(params)
        except ParameterError as err:
            raise ConfigError(f"{source}: {err}") from None

    # -- expanding --------------------------------------------------------------------------------
    def combinations(self) -> list[dict[str, Any]]:
        base = dict(self.fixed)
        if self.duration is not None:
            base["duration"] = float(self.duration)
        names = list(self.sweep)
        return [{**base, **dict(zip(names, values))}
                for values in itertools.product(*(self.sweep[n] for n in names))]

    def runs(self) -> list[RunSpec]:
        """Configurations (in grid order) x replicates; replicate r of every configuration has
        seed ``seed + r`` (common random numbers across configurations)."""
        out = []
        for params in self.combinations():
            for r in range(self.replicates):
                out.append(RunSpec(run_id=len(out), replicate=r, seed=self.seed + r,
                                   params=params, swept=tuple(self.sweep),
                                   series=tuple(self.series)))
        return out

    def to_json(self) -> dict:
        return {"name": self.name, "fixed": self.fixed, "sweep": self.sweep,
                "replicates": self.replicates, "seed": self.seed, "duration": self.duration,
                "series": self.series}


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
