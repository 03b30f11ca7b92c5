"""Fuzzing: runs with parameters drawn from their full valid ranges, the invariant checker on after
every step (model/invariants.py). 40 runs per CI run; HYPOTHESIS_PROFILE=long runs 1,000."""

import os

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from model import kernels
from model.fleet import FleetModel
from model.invariants import InvariantChecker
from model.parameters import ParameterError, Parameters

RUNS = {"ci": 40, "long": 1000}[os.environ.get("HYPOTHESIS_PROFILE", "ci")]

fleets = st.fixed_dictionaries({
    "n_robots": st.integers(1, 60),
    "corridor_rule": st.booleans(),
    "arrival_mean": st.floats(0.2, 20.0),
    "arrival_sd": st.just(0.0) | st.floats(1e-9, 10.0),  # (0, or 1e-9 and more: docs/parameters.md)
    "belt_speed": st.floats(0.005, 0.3),
    "v_max": st.floats(0.01, 1.0),
    "r_ea": st.floats(0.02, 1.5),
    "grasp_radius": st.floats(0.01, 0.5),
    "r_perc_ea": st.floats(0.01, 0.8),
    "r_perc_ea_mode": st.sampled_from(["fixed", "capped"]),
    "n_eng_max": st.integers(1, 5),
    "k_a": st.floats(0.5, 1000.0),
    "c_ua": st.floats(0.1, 100.0),
    "c_ic": st.floats(0.1, 100.0),
    "r_edge_nav": st.floats(0.01, 0.5),
    "footprint_diameter": st.floats(0.02, 0.15),
    "steps_per_second": st.sampled_from([2, 5, 10, 20, 40]),
    "belts": st.integers(1, 3),
})


@settings(max_examples=RUNS)
@given(params=fleets, seed=st.integers(0, 2**32 - 1), seconds=st.floats(5.0, 40.0),
       grid=st.booleans())
def test_every_invariant_holds_on_runs_from_the_full_valid_ranges(params, seed, seconds, grid):
    params = {**params, "n_robots": params["n_robots"] * params["belts"], "duration": seconds}
    try:
        Parameters(**params)
    except ParameterError:
        assume(False)  # (a combination the model refuses up front, with a clear error)
    try:
        model = FleetModel(rng=seed, **params)
    except ParameterError:  # random placement could not fit a dense fleet: a clear error too
        assume(False)
    model.kernel = kernels.Kernel(model, grid=grid)
    model.checker = InvariantChecker()  # raises InvariantViolation naming the step and the rule
    summary = model.run()
    assert summary["items_total"] == (summary["items_collected"] + summary["items_lost"]
                                      + summary["items_in_flight"])
    assert 0.0 <= summary["lost_ratio"] <= 1.0
    assert np.isfinite(model.space.agent_positions).all()
