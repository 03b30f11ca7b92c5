"""Every parameter of the simulator, in one place, with its default, unit and meaning.

Lengths are in units of the belt width L, speeds in L/s, times in s. The values the paper states
(Table 1 and §2) are marked "paper"; the ones it leaves open are marked "open" and their reasoning is
in ``docs/parameters.md``. ``Parameters`` validates itself on construction: a wrong value raises one
``ParameterError`` that names the parameter and says what is allowed.
"""

from __future__ import annotations

import difflib
import math
import numbers
from dataclasses import MISSING, asdict, dataclass, field, fields
from typing import Any

import numpy as np

from model.errors import InputError


class ParameterError(InputError):
    """A parameter value (or name) that the model cannot accept."""


def _p(default, unit, doc, source, *, lo=None, lo_open=False, hi=None, hi_open=False, choices=None):
    """A dataclass field carrying its unit, meaning, source and allowed range."""
    meta = dict(unit=unit, doc=doc, source=source, lo=lo, lo_open=lo_open, hi=hi, hi_open=hi_open,
                choices=choices)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class Parameters:
    """All model parameters (see ``docs/parameters.md`` for the reasoning behind each default)."""

    # --- Table 1 and §2 of the paper ------------------------------------------------------------
    n_robots: int = _p(16, "", "number of robots in the fleet", "paper, Table 1", lo=1)
    arrival_mean: float = _p(4.0, "s", "mean time between item arrivals (mu)", "paper, Table 1",
                             lo=0, lo_open=True)
    arrival_sd: float = _p(2.0, "s", "standard deviation of the time between arrivals (sigma)",
                           "paper, Table 1", lo=0)
    steps_per_second: int = _p(20, "1/s", "simulation steps per simulated second (sps)",
                               "paper, Table 1", lo=1, hi=10_000)
    r_ea: float = _p(0.3, "L", "radius of the engaging area (condition 1 of s1->s2)",
                     "paper, Table 1", lo=0, lo_open=True)
    v_max: float = _p(0.1, "L/s", "constant robot speed v_c of Eq. 4", "paper, Table 1",
                      lo=0, lo_open=True)
    n_eng_max: int = _p(1, "", "most robots engaging one item at once (condition 2 of s1->s2)",
                        "paper, Table 1 (n_targeting_robots)", lo=1)
    footprint_diameter: float = _p(0.1, "L", "robot footprint diameter", "paper, §2",
                                   lo=0, lo_open=True)
    corridor_rule: bool = _p(True, "", "s3 robots may not enter the inlet corridor (the fix of §4)",
                             "paper, §4")
    contact: str = _p("rigid", "", "'none': soft footprints, the paper's forces only steer and "
                      "footprints may overlap; 'rigid': footprints never overlap nor cross a wall, "
                      "each robot achieves the velocity closest to its commanded one (Eq. 4) that "
                      "keeps them clear (docs/model.md)", "open (beyond the paper)",
                      choices=("none", "rigid"))

    # --- Geometry of Fig. 2a (the paper names k1..k4 but gives no values) -------------------------
    L: float = _p(1.0, "", "belt width: the unit of every length; the model is scale-free in L",
                  "paper, §2", lo=0, lo_open=True)
    k1: float = _p(1.1, "L", "length of the working area along the belt", "open (Fig. 2a)",
                   lo=0, lo_open=True)
    k2: float = _p(0.5, "L", "length of the items arrival area (belt before the working area)",
                   "open (Fig. 2a)", lo=0, lo_open=True)
    k3: float = _p(0.5, "L", "side of the square unload area beside the top of the working area",
                   "open (Fig. 2a)", lo=0, lo_open=True)
    k4: float = _p(0.24, "L", "width of the inlet corridor", "open (Fig. 2a)", lo=0, lo_open=True)
    layout: str = _p("upper_unload", "", "'upper_unload': the unload area beside the top of the "
                     "working area, the corridor below it down to an opening in the working area's "
                     "side; 'lower_unload': the unload area beside the bottom, the corridor from it up "
                     "the whole side to an opening at the top of the working area, where I lies "
                     "(Eq. 8: 'to the top of the inlet corridor'; docs/model.md)", "open (Fig. 2a)",
                     choices=("upper_unload", "lower_unload"))
    layout_file: str = _p("", "", "a layout file (TOML, docs/layouts.md) whose cells, one per "
                          "belt, replace the paper's cell: then layout, k1..k4, corridor_length "
                          "and corridor_opening are not used and belts is the file's number of "
                          "cells; empty: the paper's cell", "beyond the paper")
    corridor_length: float = _p(0.4, "L", "length of the inlet corridor below the unload area "
                                "(upper_unload; in lower_unload the corridor runs the whole k1 - k3)",
                                "open (Fig. 2a)", lo=0, lo_open=True)
    corridor_opening: float = _p(0.18, "L", "height of the corridor's opening into the working area",
                                 "open (Fig. 2a)", lo=0, lo_open=True)

    # --- Values the paper leaves open ------------------------------------------------------------
    belt_speed: float = _p(0.05, "L/s", "conveyor belt speed", "open", lo=0, lo_open=True)
    k_a: float = _p(100.0, "1/L^2", "spring constant of the engaging force (Eq. 5)", "open",
                    lo=0, lo_open=True)
    c_ua: float = _p(10.0, "1/L", "attraction to the unload barycentre U (Eq. 7)", "open",
                     lo=0, lo_open=True)
    c_ic: float = _p(10.0, "1/L", "attraction to the corridor waypoint I (Eq. 8)", "open",
                     lo=0, lo_open=True)
    r_perc_ea: float = _p(0.18, "L", "reduced perception radius in s2, s3, s4 (Eq. 6)", "open",
                          lo=0, lo_open=True)
    r_perc_ea_mode: str = _p("capped", "", "'fixed': use r_perc_ea as given even where Eq. 10 makes "
                             "r_perc smaller; 'capped': use min(r_perc_ea, r_perc_ea_cap * r_perc)",
                             "open", choices=("fixed", "capped"))
    r_perc_ea_cap: float = _p(0.8, "", "largest r_perc_ea / r_perc ratio in 'capped' mode", "open",
                              lo=0, lo_open=True, hi=1, hi_open=True)
    r_edge_nav: float = _p(0.1, "L", "edge-repulsion radius in s3 and s4 (Eq. 2 on NA)", "open",
                           lo=0, lo_open=True)
    edge_walls: str = _p("area", "", "which walls push a robot (Eq. 2, §2.3 'by considering the "
                         "navigation area'): 'area': the sides of the area it is in, minus the "
                         "openings its state may pass; 'region': every boundary segment of the region "
                         "its state may use (a segment shared by two of its areas once; a corner once "
                         "per segment that ends there)", "open", choices=("area", "region"))
    cover_factor: float = _p(2.0, "", "s1 robots feel the robots within cover_factor * r_perc "
                             "(Eq. 1 with Eq. 10; 1 reads Eq. 1 literally: the other robot's centre in "
                             "my perception area; 2: our perception areas overlap)", "open",
                             lo=0, lo_open=True, hi=10)
    grasp_radius: float = _p(0.1, "L", "radius of the grasping area (s2->s3)", "open",
                             lo=0, lo_open=True)
    min_interarrival: float = _p(0.05, "s", "lower bound of the truncated-normal inter-arrival time",
                                 "open", lo=0, lo_open=True)
    arrival_floor: str = _p("truncate", "", "how gaps below min_interarrival are avoided: "
                            "'truncate': drawn from the normal truncated there (a redraw); 'clip': "
                            "a normal draw, raised to min_interarrival", "open",
                            choices=("truncate", "clip"))
    arrival_process: str = _p("normal", "", "'normal': the gaps between arrivals are Normal(mu, "
                              "sigma) kept above min_interarrival (Table 1, §3); 'poisson': exponential "
                              "gaps of mean mu (a Poisson stream, sigma and min_interarrival unused)",
                              "beyond the paper", choices=("normal", "poisson"))
    duration: float = _p(600.0, "s", "simulated run length", "open", lo=0, lo_open=True)

    # --- Beyond the paper: allocation, failures (docs/studies.md) ----------------------------------
    policy: str = _p("paper", "", "which item a free (s1) robot engages: 'paper': the local rule of "
                     "§2.2 (an item within r_ea below it, fewer than n_eng_max engaging it, nearest "
                     "first); 'greedy': central, the free robots take items in order of earliest "
                     "intercept, one robot per item; 'assignment': central, the assignment of free "
                     "robots to items that minimises the sum of intercept times "
                     "(agents/allocation.py)", "beyond the paper",
                     choices=("paper", "greedy", "assignment"))
    failure_rate: float = _p(0.0, "1/h", "failures per robot-hour: each working robot fails after "
                             "an exponential time of mean 3600 / failure_rate s (0: never)",
                             "beyond the paper", lo=0, hi=3.6e6)
    failure_mode: str = _p("stop", "", "'stop': a failed robot halts where it is and stays an "
                           "obstacle (the others still see it, Eq. 1, and under rigid contact it "
                           "blocks); 'remove': it is taken off the ceiling at once", "beyond the "
                           "paper", choices=("stop", "remove"))
    repair_time: float = _p(0.0, "s", "how long a failed robot is out before it works again (0: "
                            "never repaired)", "beyond the paper", lo=0)

    # --- Beyond the paper: actuation noise (docs/model.md) -------------------------------------------
    motion_noise: float = _p(0.4, "rad", "actuation noise: each moving robot drives its commanded "
                             "heading (Eq. 4) turned by an error of this standard deviation, which "
                             "wanders with correlation time motion_noise_time (wheel slip, unequal "
                             "motors; before rigid contact, so a robot blocked head-on may slide "
                             "off); 0: robots drive exactly what they are commanded, nothing is "
                             "drawn", "beyond the paper", lo=0, hi=math.pi)
    motion_noise_time: float = _p(1.0, "s", "correlation time of the heading error of "
                                  "motion_noise (an Ornstein-Uhlenbeck process, the same at any "
                                  "steps_per_second; 0: a fresh error each step, whose effect then "
                                  "depends on steps_per_second)", "beyond the paper", lo=0, hi=3600)

    stall_escape: float = _p(0.0, "s", "an extension of the paper's controller: a robot that has "
                             "achieved under 10 % of its commanded speed for this many seconds in a "
                             "row steps aside, its command turned 90 degrees to its right (keep "
                             "right), until it moves again (0: never; not in the closed loop)",
                             "beyond the paper", lo=0, hi=3600)

    contact_compliance: float = _p(0.0, "", "compliant contact (rigid contact only): a robot "
                                   "blocked by a touching neighbour pushes it, and the harder "
                                   "presser of a pair slides the other by this share of the "
                                   "difference of their blocked pushes, as far as the other's own "
                                   "contact allows (magnetic adhesion overcome; equal pushes "
                                   "head-on cancel); 0: rigid footprints never push (not in the "
                                   "closed loop)", "beyond the paper", lo=0, hi=1)

    # --- Beyond the paper: the controller and its camera (docs/controller.md) --------------------
    closed_loop: bool = _p(False, "", "run the fleet as a real one is run: each step the simulator "
                           "gives a camera frame of its true positions to a FleetController "
                           "(control/controller.py), which answers each robot's velocity and state; "
                           "with an ideal camera the same run bit for bit", "beyond the paper")
    camera_noise: float = _p(0.0, "L", "tracking noise: each position in a frame is off by a "
                             "normal error of this standard deviation in x and in y (closed loop "
                             "only)", "beyond the paper", lo=0, hi=1)
    camera_latency: int = _p(0, "steps", "a frame reaches the controller this many steps after "
                             "it was taken (closed loop only)", "beyond the paper",
                             lo=0, hi=10_000)
    camera_drop: float = _p(0.0, "", "probability that a robot or an item is missing from a frame "
                            "(each independently; closed loop only)", "beyond the paper",
                            lo=0, hi=1, hi_open=True)
    camera_every: int = _p(1, "steps", "the camera takes a frame every this many steps (1: at the "
                           "control rate, steps_per_second); between frames the controller "
                           "predicts (closed loop only)", "beyond the paper",
                           lo=1, hi=10_000)
    grip_margin: float = _p(0.0, "L", "the controller grips (s2 -> s3) once it sees the item within "
                            "grasp_radius - grip_margin; the gripper reaches grasp_radius (a margin "
                            "for the camera's error: with noise, a grip fired at the edge of the "
                            "grasping area misses about half the time)", "open", lo=0)
    track_timeout: float = _p(1.0, "s", "how long the controller keeps predicting a robot or an "
                              "item the camera no longer sees before it forgets it",
                              "open", lo=0, lo_open=True)

    # --- The scaled world (beyond the paper) --------------------------------------------------------
    belts: int = _p(1, "", "copies of the Fig. 2a world side by side, each with its own belt, arrivals "
                    "(mu, sigma each), unload area and corridor; n_robots is the whole fleet, spread "
                    "evenly. belts = B with n_robots = 16 B keeps the paper's 16-robot density",
                    "open (scaled world)", lo=1, hi=1000)

    # --- Implementation (never changes the run) ---------------------------------------------------
    perception: str = _p("vectorised", "", "'vectorised': perception, forces and moves computed once "
                         "per step for the whole fleet by the compiled kernels (model/kernels.py); "
                         "'reference': each robot asks Mesa's continuous space for its neighbours "
                         "and sums its own forces (the same run, slower; the plain Mesa way)",
                         "implementation", choices=("vectorised", "reference"))

    # --- Recording (never changes the dynamics) --------------------------------------------------
    record_every: int = _p(20, "steps", "DataCollector interval (the last step is always recorded)",
                           "recording", lo=1)
    trace: bool = _p(False, "", "also collect per-agent kind, state, x, y (agent reporters)",
                     "recording")

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            _check_value(f, value)
            # numpy scalars (from batch_run or a sweep grid) become plain Python values
            object.__setattr__(self, f.name, _kind(f)(value))
        self._check_layout()

    # -- cross-parameter checks ---------------------------------------------------------------------
    def _check_layout(self) -> None:
        cells = self._layout_file_cells()
        # the numbers the checks below need of the floor, in L: the shortest arrival area, the
        # narrowest corridor, and how many footprints fit in the working areas
        if cells is None:
            self._check_paper_cell()
            arrival, corridor = self.k2, self.k4
            capacity = fleet_capacity(self.k1, self.footprint_diameter) * self.belts
            where = ("the" if self.belts == 1 else f"the {self.belts} belts'") + \
                f" 1 x {self.k1} L working area"
            sps = self.steps_per_second
            arrival_what = (f"k2 = {self.k2} L", f"k2 * steps_per_second = {self.k2 * sps}")
            corridor_what = (f"k4 = {self.k4} L", f"k4 * steps_per_second = {self.k4 * sps:g}")
        else:
            arrival = min(c.arrival.y1 - c.arrival.y0 for c in cells)
            corridor = min(c.corridor.x1 - c.corridor.x0 for c in cells)
            # (no centre lies on an obstacle: its area is not free)
            capacity = sum(fleet_capacity(c.working.size - sum(o.area for o in c.obstacles),
                                          self.footprint_diameter) for c in cells)
            where = f"the working areas of layout file {self.layout_file!r}" + (
                " less their obstacles" if any(c.obstacles for c in cells) else "")
            sps, of = self.steps_per_second, f"in layout file {self.layout_file!r}"
            arrival_what = (f"{arrival:g} L {of}", f"{arrival * sps:g}")
            corridor_what = (f"{corridor:g} L {of}", f"{corridor * sps:g}")
        self._check_run(arrival, corridor, arrival_what, corridor_what)
        # Densest packing of equal discs (hexagonal, pi / sqrt(12)) is a hard limit; random
        # placement (model.spawning) may give up earlier and says so.
        if self.n_robots > capacity:
            raise ParameterError(f"n_robots = {self.n_robots}: that many footprints of diameter "
                                 f"{self.footprint_diameter} L cannot fit without overlap in "
                                 f"{where} (at most {capacity})")

    def _layout_file_cells(self):
        """The cells of ``layout_file`` (in L), checked as a floor, with ``belts`` set to their
        number; None without a layout file. The file is read here once: ``floor_layout`` keeps
        what was read and checked, for the floor to be built from (``layout.cells_of``)."""
        object.__setattr__(self, "floor_layout", None)
        if not self.layout_file:
            return None
        from model.layout import LayoutError, check_cells, read_layout

        try:
            layout = read_layout(self.layout_file)
            cells = layout.cells
            check_cells(cells, self.footprint_diameter,
                        f"layout file {self.layout_file!r}{layout.lengths()}")
        except LayoutError as err:
            raise ParameterError(str(err)) from None
        for name in PAPER_CELL:  # (a value beside a layout file would be silently unused)
            if getattr(self, name) != Parameters.spec(name).default:
                raise ParameterError(f"{name} = {getattr(self, name)!r}: layout file "
                                     f"{self.layout_file!r} gives the cells, so {name} is not "
                                     "used; leave it at its default")
        if self.belts not in (1, len(cells)):
            raise ParameterError(f"belts = {self.belts}: layout file {self.layout_file!r} has "
                                 f"{len(cells)} cell(s), one per belt; leave belts out")
        if self.contact != "rigid" and any(c.obstacles for c in cells):
            raise ParameterError(f"contact = {self.contact!r}: layout file {self.layout_file!r} "
                                 "has obstacles, which only rigid contact keeps footprints out "
                                 "of; use contact = 'rigid'")
        object.__setattr__(self, "belts", len(cells))
        object.__setattr__(self, "floor_layout", layout)
        return cells

    def _check_paper_cell(self) -> None:
        """The paper's cell (``layout``, k1..k4, the corridor) is a valid world."""
        if self.k4 > self.k3:
            raise ParameterError(f"k4 = {self.k4}: the corridor width must be at most the unload "
                                 f"area's side k3 = {self.k3}")
        if self.k4 < self.footprint_diameter:
            raise ParameterError(f"k4 = {self.k4}: the corridor must be at least one footprint "
                                 f"(footprint_diameter = {self.footprint_diameter}) wide")
        if self.layout == "lower_unload":
            if self.k3 >= self.k1:
                raise ParameterError(f"k3 = {self.k3}: in layout 'lower_unload' the unload area's "
                                     f"side must be shorter than the working area (k1 = {self.k1})")
            if self.corridor_opening > self.k1 - self.k3:
                raise ParameterError(f"corridor_opening = {self.corridor_opening}: must be at most "
                                     f"the corridor's length k1 - k3 = {self.k1 - self.k3:g}")
        elif self.corridor_length + self.k3 > self.k1:
            raise ParameterError(f"corridor_length = {self.corridor_length}: corridor_length + k3 "
                                 f"must be at most k1 = {self.k1}")
        if self.layout == "upper_unload" and self.corridor_opening > self.corridor_length:
            raise ParameterError(f"corridor_opening = {self.corridor_opening}: must be at most "
                                 f"corridor_length = {self.corridor_length}")
        if self.footprint_diameter >= min(1.0, self.k1):
            raise ParameterError(f"footprint_diameter = {self.footprint_diameter}: must be smaller "
                                 f"than the working area (1 x k1 = {self.k1})")

    def _check_run(self, arrival: float, corridor: float, arrival_what: tuple[str, str],
                   corridor_what: tuple[str, str]) -> None:
        """The checks of one run's parameters together, given the floor's shortest arrival area
        and narrowest corridor (in L, and how to name each and its bound on a step)."""
        if self.contact_compliance > 0 and self.contact != "rigid":
            raise ParameterError(f"contact_compliance = {self.contact_compliance}: footprints "
                                 f"push only under rigid contact (contact = {self.contact!r}); "
                                 "set contact = 'rigid' or use 0")
        if self.duration * self.steps_per_second > MAX_STEPS:
            raise ParameterError(f"duration = {self.duration}: with {self.steps_per_second} steps "
                                 f"per second that is more than {MAX_STEPS:,} steps; at most "
                                 f"{MAX_STEPS / self.steps_per_second:g} s")
        if self.duration * self.steps_per_second < 1:
            raise ParameterError(f"duration = {self.duration}: must last at least one step "
                                 f"(1 / steps_per_second = {1 / self.steps_per_second} s)")
        if self.belt_speed / self.steps_per_second >= arrival:
            raise ParameterError(f"belt_speed = {self.belt_speed}: an item must move less than the "
                                 f"arrival area ({arrival_what[0]}) in one step, so belt_speed must "
                                 f"be < {arrival_what[1]} L/s")
        if self.v_max / self.steps_per_second >= corridor:
            # a wider step crosses the corridor at once: an s4 robot bounces from wall to wall
            # (each touch pushes it straight back) and never gets through
            raise ParameterError(f"v_max = {self.v_max}: a robot must move less than the inlet "
                                 f"corridor's width ({corridor_what[0]}) in one step, so v_max must "
                                 f"be < {corridor_what[1]} L/s")
        if self.grip_margin >= self.grasp_radius:
            raise ParameterError(f"grip_margin = {self.grip_margin}: must be smaller than "
                                 f"grasp_radius = {self.grasp_radius}")
        camera = {"camera_noise": 0.0, "camera_latency": 0, "camera_drop": 0.0, "camera_every": 1}
        if not self.closed_loop:
            for name, ideal in camera.items():
                if getattr(self, name) != ideal:
                    raise ParameterError(f"{name} = {getattr(self, name)}: the camera only "
                                         "exists in the closed loop; set closed_loop = true")
        elif self.failure_rate > 0:
            raise ParameterError(f"failure_rate = {self.failure_rate}: failures are not "
                                 "simulated in the closed loop (closed_loop = true); use 0")
        elif self.stall_escape > 0:
            raise ParameterError(f"stall_escape = {self.stall_escape}: the controller of the "
                                 "closed loop does not step aside (closed_loop = true); use 0")
        elif self.contact_compliance > 0:
            raise ParameterError(f"contact_compliance = {self.contact_compliance}: the closed "
                                 "loop's contact is rigid (closed_loop = true); use 0")
        elif self.perception != "vectorised":
            raise ParameterError(f"perception = {self.perception!r}: the closed loop's controller "
                                 "runs the compiled path; use 'vectorised'")

    # -- conversions ------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def replace(self, **changes: Any) -> Parameters:
        """A copy with ``changes`` applied (validated, unknown names rejected)."""
        return Parameters.from_dict({**self.to_dict(), **changes})

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> Parameters:
        names = cls.names()
        for name in values:
            if name not in names:
                raise ParameterError(unknown_name_message(name))
        return cls(**values)

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]

    @classmethod
    def spec(cls, name: str):
        """The dataclass field of ``name`` (with ``.metadata`` holding unit, doc, range)."""
        for f in fields(cls):
            if f.name == name:
                return f
        raise ParameterError(unknown_name_message(name))

    @classmethod
    def check_value(cls, name: str, value: Any) -> None:
        """Raise ``ParameterError`` unless ``value`` is of ``name``'s type and in its own range
        (the checks that involve other parameters are made when ``Parameters`` are built)."""
        _check_value(cls.spec(name), value)

    @classmethod
    def parse_value(cls, name: str, text: str) -> Any:
        """Convert the text of ``--set NAME=VALUE`` to the parameter's type (not yet validated)."""
        kind = _kind(cls.spec(name))
        text = text.strip()
        if kind is bool:
            low = text.lower()
            if low in ("true", "on", "yes", "1"):
                return True
            if low in ("false", "off", "no", "0"):
                return False
            raise ParameterError(f"{name} = {text!r}: must be true or false")
        if kind is int:
            try:
                return int(text)
            except ValueError:
                raise ParameterError(f"{name} = {text!r}: must be a whole number") from None
        if kind is float:
            try:
                return float(text)
            except ValueError:
                raise ParameterError(f"{name} = {text!r}: must be a number") from None
        return text


#: the parameters that build the paper's cell, which a layout file replaces
PAPER_CELL = ("layout", "k1", "k2", "k3", "k4", "corridor_length", "corridor_opening")


def fleet_capacity(k1: float, footprint_diameter: float) -> int:
    """Hard upper bound on robots that fit in a working area of k1 L² (the paper's 1 x k1)
    without overlap.

    Discs whose centres lie in the area cover at most pi/sqrt(12) (hexagonal packing) of it.
    """
    r = footprint_diameter / 2
    return int(k1 * (math.pi / math.sqrt(12)) / (math.pi * r * r))


def unknown_name_message(name: str) -> str:
    names = Parameters.names()
    close = difflib.get_close_matches(str(name), names, n=1)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    return f"unknown parameter '{name}'{hint} (valid: {', '.join(names)})"


def _kind(f) -> type:
    default = f.default if f.default is not MISSING else None
    return type(default)


def _describe_range(meta) -> str:
    lo, hi = meta["lo"], meta["hi"]
    parts = []
    if lo is not None:
        parts.append(f"{'>' if meta['lo_open'] else '>='} {lo}")
    if hi is not None:
        parts.append(f"{'<' if meta['hi_open'] else '<='} {hi}")
    return " and ".join(parts)


#: magnitudes a float parameter may take (0 aside, where its range allows it)
MIN_MAGNITUDE, MAX_MAGNITUDE = 1e-9, 1e9
#: longest run, in steps (at the default 20 steps/s: about 1.6 simulated years)
MAX_STEPS = 10**9


def _check_value(f, value: Any) -> None:
    """Raise ParameterError unless ``value`` has the field's type and lies in its range."""
    name, meta, kind = f.name, f.metadata, _kind(f)
    if kind is bool:
        if not isinstance(value, (bool, np.bool_)):
            raise ParameterError(f"{name} = {value!r}: must be true or false")
        return
    if kind is str:
        if meta["choices"] is None:  # (free text: a file's path)
            if not isinstance(value, str):
                raise ParameterError(f"{name} = {value!r}: must be a text (a file's path)")
            return
        if value not in meta["choices"]:
            allowed = ", ".join(repr(c) for c in meta["choices"])
            raise ParameterError(f"{name} = {value!r}: must be one of {allowed}")
        return
    wanted = numbers.Integral if kind is int else numbers.Real
    if isinstance(value, bool) or not isinstance(value, wanted):
        what = "a whole number" if kind is int else "a number"
        raise ParameterError(f"{name} = {value!r}: must be {what}")
    if not math.isfinite(value):
        raise ParameterError(f"{name} = {value!r}: must be a finite number")
    lo, hi = meta["lo"], meta["hi"]
    bad_lo = lo is not None and (value <= lo if meta["lo_open"] else value < lo)
    bad_hi = hi is not None and (value >= hi if meta["hi_open"] else value > hi)
    if bad_lo or bad_hi:
        raise ParameterError(f"{name} = {value!r}: must be {_describe_range(meta)}"
                             + (f" {meta['unit']}" if meta["unit"] else ""))
    if kind is float and value != 0 and not MIN_MAGNITUDE <= abs(value) <= MAX_MAGNITUDE:
        # beyond these, squares and ratios of lengths, speeds and constants under- or overflow
        raise ParameterError(f"{name} = {value!r}: must be between {MIN_MAGNITUDE:g} and "
                             f"{MAX_MAGNITUDE:g}" + (f" {meta['unit']}" if meta["unit"] else "")
                             + (" (or 0)" if lo == 0 and not meta["lo_open"] else ""))
