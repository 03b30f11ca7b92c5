"""Fuzzing: random runs with the invariant checker on after every step (model/invariants.py), long
and loaded enough to reach the whole state machine: items are engaged, released, grasped, carried,
unloaded and lost (docs/reliability.md has the figures).

Two kinds of run:

* ``machine_runs``: every parameter over a wide range, drawn together so that the run reaches the
  whole machine: it lasts for an item's trip along the whole belt and two round trips of a robot;
  items arrive faster than the fleet can serve them (load 1.5-10), so some are lost; a robot's
  step is at most half the corridor's width, its grasping area wider than its step and well
  inside its engaging area, 2-5 robots may engage one item (a robot releases one that another
  picked), and the pulls to U and I are strong enough to get robots through the openings;
* ``wide_runs``: every parameter independently over wide ranges; only the duration (long enough,
  at most MAX_STEPS steps) and the floor of the arrival mean (at most MAX_ITEMS items on the
  belts) depend on the others. Many of them never lose an item, or jam.

Every draw is a valid parameter set: nothing is skipped but a fleet too dense for random placement.
The invariant tests run RUNS machine runs and RUNS // 2 wide ones, new ones each time;
``test_fuzz_runs_reach_the_whole_state_machine`` runs fixed-seed batches of BATCH machine runs and
BATCH // 4 wide ones (in PARTS parts, a test each) and asserts that at least 90% of the machine
runs reach every state and transition, an unload and a loss. RUNS and BATCH are 20 and 100 in
CI, 1,000 and 1,000 with HYPOTHESIS_PROFILE=long; FUZZ_BATCH=N sets BATCH alone.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import Phase, assume, event, given, seed, settings
from hypothesis import strategies as st

from agents.allocation import POLICIES
from agents.state import FAILURE_TRANSITIONS, FSM_STATES, TRANSITIONS, State
from model import kernels
from model.fleet import FleetModel
from model.invariants import InvariantChecker
from model.parameters import ParameterError, Parameters, fleet_capacity

PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
RUNS = {"ci": 20, "long": 1000}[PROFILE]
BATCH = int(os.environ.get("FUZZ_BATCH", {"ci": 100, "long": 1000}[PROFILE]))
BATCH_SEED = 12
SHARE = 0.9  # of the batch of machine runs that must reach the whole machine

SPS = (2, 5, 10, 20, 40)
CONTACTS = ("none", "rigid")  # both contact models, every other option of the world too
MAX_STEPS = 5000  # per run (its duration * steps_per_second)
MAX_ITEMS = 300  # items the belts would hold at once if no robot picked any
_DEFAULT = Parameters()  # (the geometry is not fuzzed)
K1, K2, K4 = _DEFAULT.k1, _DEFAULT.k2, _DEFAULT.k4  # working area's length, arrival area's, corridor's width
TRIP = K1 + K2  # an item's trip from its arrival to where it is lost (L)
STEP = K4 / 2  # longest step of a robot in "machine" runs: half the corridor's width
#: what random placement says when it cannot fit a dense fleet (model/spawning.py)
PLACEMENT = "could not place that many robots without overlap"
DENSE = 0.4  # share of the working area the footprints cover, from which placement may fail


@dataclass(frozen=True)
class Run:
    mode: str
    params: dict
    seed: int
    grid: bool


@dataclass(frozen=True)
class Reached:
    """What one run reached: states and transitions seen by the checker, items unloaded, lost."""

    states: frozenset
    transitions: Counter
    collected: int
    lost: int

    @property
    def unload(self) -> bool:
        return self.collected > 0

    @property
    def loss(self) -> bool:
        return self.lost > 0

    @property
    def whole_machine(self) -> bool:
        return (self.states >= frozenset(FSM_STATES) and set(self.transitions) >= TRANSITIONS
                and self.unload and self.loss)


def _steps_per_second(draw, duration: float, v_max: float, longest: float = STEP) -> int:
    """One of SPS that keeps the run within MAX_STEPS steps and a robot's step within ``longest``
    (the smallest that keeps the step if none does both; the largest of SPS if none keeps it)."""
    short = [s for s in SPS if v_max / s <= longest] or [SPS[-1]]
    return draw(st.sampled_from([s for s in short if s * duration <= MAX_STEPS] or short[:1]))


def _log_uniform(draw, lo: float, hi: float) -> float:
    return min(hi, max(lo, math.exp(draw(st.floats(math.log(lo), math.log(hi))))))


def _machine(draw, per_belt: int, n: int) -> dict:
    belt = _log_uniform(draw, 0.02, 0.3)
    # arrival rate / what the fleet can serve; the belts then hold about n * load * ratio items
    load = draw(st.floats(1.5, max(1.5, min(10.0, MAX_ITEMS / n))))
    # v_max / belt_speed: slow enough that a lone robot misses an item now and then
    ratio = draw(st.floats(1.0, max(1.0, min(10.0, 1.0 + 2 * per_belt, MAX_ITEMS / (n * load)))))
    v_max = min(1.0, max(0.02, belt * ratio))
    round_trip = 3.0 / v_max  # grasp, carry to the unload area, back through the corridor (~3 L)
    mean = min(20.0, max(0.05, round_trip / (per_belt * load)))
    duration = draw(st.floats(1.3, 2.0)) * max(K2 / belt + 2 * round_trip,
                                               round_trip / load + TRIP / belt + mean)
    sps = _steps_per_second(draw, duration, v_max)
    step = max(0.01, v_max / sps)
    # engaging areas that span the belt's width at least once; a grasping area wider than a
    # robot's step (else it may never grasp) and well inside the engaging area (it may miss)
    r_ea = draw(st.floats(max(3 * step, min(1.5, 0.5 / per_belt)), 1.5))
    edge = draw(st.floats(0.01, 0.5))
    return dict(belt_speed=belt, v_max=v_max, arrival_mean=mean,
                arrival_sd=draw(st.just(0.0) | st.floats(1e-9, mean)), duration=duration,
                steps_per_second=sps, r_ea=r_ea,
                grasp_radius=draw(st.floats(step, max(step, min(0.5, r_ea / 3)))),  # (r_ea / 3 may
                # round below step)
                n_eng_max=draw(st.integers(2, 5)), r_edge_nav=edge,
                k_a=_log_uniform(draw, 10.0, 1000.0),  # a spring the edges do not hold back
                # pulls to U and I that the edges and the other robots cannot hold back for long:
                # where the corridor's walls repel its middle, a weak pull to I holds an s4 robot
                # in the unload area at the corridor's mouth for good (c_ic = 5, r_edge_nav = 0.2)
                c_ua=_log_uniform(draw, 5.0, 100.0),
                c_ic=_log_uniform(draw, 5.0 if edge <= K4 / 2 else 20.0, 100.0))


def _wide(draw, belts: int) -> dict:
    belt, v_max = draw(st.floats(0.005, 0.3)), draw(st.floats(0.01, 1.0))
    mean = draw(st.floats(max(0.2, belts * TRIP / (belt * MAX_ITEMS)), 20.0))
    duration = 1.5 * max(K2 / belt + 6.0 / v_max, TRIP / belt + 2 * mean)
    # any step Parameters allows: shorter than the corridor's width
    sps = _steps_per_second(draw, duration, v_max, longest=0.999 * K4)
    return dict(belt_speed=belt, v_max=v_max, arrival_mean=mean,
                arrival_sd=draw(st.just(0.0) | st.floats(1e-9, 10.0)),  # (0, or 1e-9 and more)
                duration=min(duration, MAX_STEPS / sps), steps_per_second=sps,
                r_ea=draw(st.floats(0.02, 1.5)), grasp_radius=draw(st.floats(0.01, 0.5)),
                n_eng_max=draw(st.integers(1, 5)), c_ua=draw(st.floats(0.1, 100.0)),
                c_ic=draw(st.floats(0.1, 100.0)), r_edge_nav=draw(st.floats(0.01, 0.5)),
                k_a=draw(st.floats(0.5, 1000.0)))


def _common(draw) -> tuple[dict, int]:
    belts, per_belt = draw(st.integers(1, 3)), draw(st.integers(1, 60))
    rule = draw(st.booleans())
    r_perc_ea, r_perc_ea_mode = draw(st.floats(0.01, 0.8)), draw(st.sampled_from(["fixed", "capped"]))
    footprint = draw(st.floats(0.02, 0.15))
    # no more robots than the densest packing fits (Parameters refuses more; 59 footprints of
    # 0.147 L on one belt were drawn once), drawn in the same order as before so that every
    # other draw gives the same run
    per_belt = min(per_belt, fleet_capacity(K1, footprint))
    return dict(
        n_robots=per_belt * belts, belts=belts, corridor_rule=rule,
        r_perc_ea=r_perc_ea, r_perc_ea_mode=r_perc_ea_mode,
        footprint_diameter=footprint, contact=draw(st.sampled_from(CONTACTS)),
        layout=draw(st.sampled_from(["upper_unload", "lower_unload"])),
        edge_walls=draw(st.sampled_from(["area", "region"])),
        arrival_floor=draw(st.sampled_from(["truncate", "clip"])),
        cover_factor=draw(st.floats(0.5, 3.0))), per_belt


@st.composite
def machine_runs(draw) -> Run:
    params, per_belt = _common(draw)
    params |= _machine(draw, per_belt, params["n_robots"])
    if params["contact"] == "rigid":
        # under rigid contact an s3 robot meeting an s4 robot head-on in the corridor, without
        # the rule, stalls both for good (the spiral of §4), and so may a dense crowd at the
        # corridor's mouth when its walls repel across its whole width (r_edge_nav > k4 / 2) or
        # a footprint as wide as the corridor: machine runs, which are to reach the whole
        # machine, keep the rule on, the edge radius within half the corridor and the footprint
        # within 0.8 of it; wide runs draw all of them freely
        params["corridor_rule"] = True
        params["r_edge_nav"] = min(params["r_edge_nav"], K4 / 2)
        params["footprint_diameter"] = min(params["footprint_diameter"], 0.8 * K4)
    # Eq. 2 from every segment of the region (edge_walls = "region") can hold an s4 robot hovering
    # above the corridor's mouth for good, pushed up by the two segments that meet at its corner
    # (docs/calibration.md): wide runs draw it, machine runs keep the sides of the robot's area
    params["edge_walls"] = "area"
    return Run("machine", params, draw(st.integers(0, 2**32 - 1)), draw(st.booleans()))


@st.composite
def wide_runs(draw) -> Run:
    params, _ = _common(draw)
    params |= _wide(draw, params["belts"])
    return Run("wide", params, draw(st.integers(0, 2**32 - 1)), draw(st.booleans()))


@st.composite
def beyond_runs(draw) -> Run:
    """A machine or wide run with the options beyond the paper drawn too: any allocation policy,
    Poisson arrivals, failures (up to several per robot and run) of either mode, with or
    without repair."""
    run = draw(machine_runs() | wide_runs())
    duration = run.params["duration"]
    per_run = draw(st.floats(0.1, 5.0))  # failures per robot over the run
    params = {**run.params, "policy": draw(st.sampled_from(POLICIES)),
              "arrival_process": draw(st.sampled_from(["normal", "poisson"])),
              "failure_rate": draw(st.just(0.0) | st.just(3600.0 * per_run / duration)),
              "failure_mode": draw(st.sampled_from(["stop", "remove"])),
              "repair_time": draw(st.just(0.0) | st.floats(0.01, duration / 2))}
    return Run(f"{run.mode}+beyond", params, run.seed, run.grid)


def dense(run: Run) -> bool:
    """Whether the run's footprints cover so much of a working area that placement may fail."""
    p = run.params
    return p["n_robots"] // p["belts"] * math.pi * (p["footprint_diameter"] / 2) ** 2 / K1 >= DENSE


def build(run: Run) -> FleetModel:
    """The run's model. Every draw is a valid parameter set, so a ParameterError is a failure;
    only the densest fleets may fail random placement, and then with its own clear message."""
    try:
        model = FleetModel(Parameters(**run.params), rng=run.seed)
    except ParameterError as error:
        if PLACEMENT not in str(error) or not dense(run):
            raise
        event("random placement could not fit the fleet")
        assume(False)
    model.kernel = kernels.Kernel(model, grid=run.grid)
    return model


def simulate(run: Run, model: FleetModel | None = None) -> Reached:
    """The run (its model, if built already) with the invariant checker on after every step; what
    it reached."""
    model = build(run) if model is None else model
    model.checker = checker = InvariantChecker()  # raises InvariantViolation naming step and rule
    model.transition_log = []  # the model's own log of transitions, to check what the checker saw
    summary = model.run()
    assert summary["items_total"] == (summary["items_collected"] + summary["items_lost"]
                                      + summary["items_in_flight"])
    assert 0.0 <= summary["lost_ratio"] <= 1.0
    assert np.isfinite(model.space.agent_positions).all()
    assert checker.transitions_seen == Counter((old, new) for _, _, old, new in model.transition_log)
    return Reached(frozenset(checker.states_seen), checker.transitions_seen,
                   summary["items_collected"], summary["items_lost"])


@pytest.mark.parametrize("half", [1, 2])  # (RUNS in two tests: either well within a minute)
@settings(max_examples=RUNS // 2)
@given(run=machine_runs())
def test_every_invariant_holds_on_machine_runs(half, run):
    reached = simulate(run)
    event("whole machine" if reached.whole_machine else "not all of it")


@settings(max_examples=RUNS // 2)
@given(run=wide_runs())
def test_every_invariant_holds_on_wide_runs(run):
    reached = simulate(run)
    event("whole machine" if reached.whole_machine else "not all of it")


@settings(max_examples=RUNS // 2)
@given(run=beyond_runs())
def test_every_invariant_holds_with_policies_failures_and_poisson_arrivals(run):
    reached = simulate(run)
    event(f"policy {run.params['policy']}")
    if reached.transitions.keys() & FAILURE_TRANSITIONS:
        event("robots failed")


def batch(runs, n: int, part: int = 0, parts: int = 1) -> list[Reached]:
    """Part ``part`` of ``parts`` of n runs drawn from the strategy ``runs`` from a fixed seed: every
    run is drawn, and built if its fleet is dense (so each part draws the same runs, and drops the
    same ones, a fleet too dense to place); the part's share (runs part, part + parts, ...) is
    simulated. The same runs for one Hypothesis version and the same modules loaded before:
    Hypothesis also draws constants it finds in the modules loaded so far (hence ``FRESH``, a
    process of its own, for the tests below)."""
    out: list[Reached] = []
    drawn = itertools.count()

    @seed(BATCH_SEED)
    @settings(max_examples=n, database=None, phases=[Phase.generate], deadline=None)
    @given(run=runs)
    def one(run):
        mine = next(drawn) % parts == part
        model = build(run) if mine or dense(run) else None  # (only a dense fleet may be dropped)
        if mine:
            out.append(simulate(run, model))

    one()
    return out


def shares(runs: list[Reached]) -> dict[str, float]:
    """The share of ``runs`` that reached each state, transition, an unload, a loss, all of it."""
    n = len(runs)
    out = {s.label: sum(s in r.states for r in runs) / n for s in State}
    for old, new in sorted(TRANSITIONS):
        out[f"{old.label}->{new.label}"] = sum((old, new) in r.transitions for r in runs) / n
    out["unload"] = sum(r.unload for r in runs) / n
    out["loss"] = sum(r.loss for r in runs) / n
    out["all"] = sum(r.whole_machine for r in runs) / n
    return out


#: the reach test's batches: BATCH machine runs and BATCH // 4 wide ones
BATCHES = (("machine", machine_runs, BATCH), ("wide", wide_runs, BATCH // 4))
#: how many parts the reach test simulates them in, a test and a process each (each well under a
#: minute; a worker runs every test of this file, ``--dist loadfile``, so they add up)
PARTS = 5


def reach_part(part: int = 0, parts: int = 1) -> dict[str, list]:
    """What each run of part ``part`` of ``parts`` of both batches reached, as JSON: per run, its
    states, its transitions [old, new, count], items collected and lost."""
    return {name: [{"states": sorted(s.value for s in r.states),
                    "transitions": sorted([o.value, w.value, c] for (o, w), c in r.transitions.items()),
                    "collected": r.collected, "lost": r.lost}
                   for r in batch(runs(), n, part, parts)]
            for name, runs, n in BATCHES}


def from_json(runs: list[dict]) -> list[Reached]:
    return [Reached(frozenset(State(s) for s in r["states"]),
                    Counter({(State(o), State(w)): c for o, w, c in r["transitions"]}),
                    r["collected"], r["lost"]) for r in runs]


def reach_table() -> dict[str, dict]:
    """Both whole batches' shares (and sizes), in one process (docs/build.py's table)."""
    return {name: {"n": len(runs), **shares(from_json(runs))} for name, runs in reach_part().items()}


#: a part in a fresh interpreter that loads only this file and conftest: Hypothesis draws
#: constants from the modules loaded so far, so in a pytest worker the runs would depend on which
#: test files ran before (under xdist's loadfile: 95% of the machine runs reached it all after one
#: order, 88% after another, the same code)
FRESH = """
import json, sys
sys.path.insert(0, sys.argv[1])
import conftest, test_fuzz
print(json.dumps(test_fuzz.reach_part(int(sys.argv[2]), int(sys.argv[3]))))
"""
_parts: dict[int, dict[str, list[Reached]]] = {}  # the parts simulated so far in this process


def reached(part: int) -> dict[str, list[Reached]]:
    """Part ``part`` of PARTS of the batches, simulated in a fresh process (once per process)."""
    if part not in _parts:
        here = Path(__file__).resolve().parent
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(here.parent), str(here)])}
        res = subprocess.run([sys.executable, "-c", FRESH, str(here), str(part), str(PARTS)],
                             capture_output=True, text=True, env=env, cwd=here.parent, timeout=1800)
        assert res.returncode == 0, res.stderr[-3000:]
        _parts[part] = {name: from_json(runs)
                        for name, runs in json.loads(res.stdout.strip().splitlines()[-1]).items()}
    return _parts[part]


@pytest.mark.parametrize("part", range(PARTS))
def test_fuzz_batch_keeps_every_invariant(part):
    """Each part of the reach test's batches: every run keeps every invariant (``simulate`` raises
    on the first broken one), and the part has runs of both kinds."""
    for name, _, _ in BATCHES:
        assert reached(part)[name], name


def test_fuzz_runs_reach_the_whole_state_machine():
    """At least SHARE of the machine runs reach every state and transition, an unload and a loss
    (the parts of the batches simulated by the test above, or now if it did not run)."""
    table = {}
    for name, _, n in BATCHES:
        runs = [r for part in range(PARTS) for r in reached(part)[name]]
        table[name] = shares(runs)
        print(f"\n{len(runs)} {name} runs (seed {BATCH_SEED}): "
              + ", ".join(f"{k} {v:.0%}" for k, v in table[name].items()))
        # (Hypothesis draws another run for one it drops, a fleet too dense to place: 1 today)
        assert len(runs) >= 0.95 * n
    assert table["machine"]["all"] >= SHARE, table


@settings(max_examples=4)
@given(run=machine_runs() | wide_runs())
def test_the_checker_and_the_transition_log_do_not_change_the_run(run):
    run = Run(run.mode, {**run.params, "duration": min(run.params["duration"], 30.0)}, run.seed,
              run.grid)
    plain, recorded = build(run), build(run)
    recorded.checker, recorded.transition_log = InvariantChecker(), []
    assert plain.run() == recorded.run()
    assert np.array_equal(plain.space.agent_positions, recorded.space.agent_positions)
