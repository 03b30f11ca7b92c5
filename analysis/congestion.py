"""Fig. 4c: the world at an instant of congestion around the unload area and the corridor, found
by replaying a real run of a sweep (runs are exactly reproducible from their seed): the run with
the most head-on encounters in the corridor, then the longest jam (``model/jams.py``), and in it
the instant with the largest jam, then the most crowding of the corridor and unload area."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from agents.state import Area, State
from analysis.snapshot import save_snapshot
from model.fleet import FleetModel


def congestion_score(model: FleetModel) -> int:
    """Robots crowding the corridor and unload area: robots in IC or UA, plus robots of the WA
    within 0.2 L of the corridor's wall above its opening, plus 2 per s3 robot in the corridor."""
    world = model.world
    P = model.space.agent_positions[: model.p.n_robots]
    areas, states = model.area_codes, model.state_codes
    ic = world.rects[Area.IC]
    near = (areas == Area.WA) & (P[:, 0] >= ic.x0 - 0.2 * model.p.L) & (P[:, 1] >= ic.y0)
    return int(np.count_nonzero(areas != Area.WA) + np.count_nonzero(near)
               + 2 * np.count_nonzero((areas == Area.IC) & (states == State.UNLOAD)))


#: what makes a run the one to replay, in order (each column where the runs have it)
PICK_BY = ("corridor_encounters", "jam_longest_s", "corridor_incursions", "lost_ratio", "n_robots")


def pick_run(runs: pd.DataFrame) -> pd.Series:
    """The run to replay: without the rule if there are such runs; the most head-on encounters
    of s3 and s4 robots in the corridor (the congestion of §4), then the longest jam, then the
    most s3 robots entering the corridor, the most items lost, the largest fleet, the lowest
    run_id."""
    pool = runs[~runs["corridor_rule"]] if (~runs["corridor_rule"]).any() else runs
    keys = [k for k in PICK_BY if k in pool.columns]
    order = pool.sort_values([*keys, "run_id"], ascending=[False] * len(keys) + [True])
    return order.iloc[0]


def find_congestion(params: dict, seed: int) -> tuple[int, int]:
    """(step, score) of the most congested step of the run: the largest jam (robots in the
    largest cluster of stalled robots, ``model.jam_robots``), then the highest
    ``congestion_score``; the first one on ties."""
    model = FleetModel(rng=seed, **params)
    best_step, best = 0, (-1, -1)
    while model.running:
        model.step()
        score = (model.jam_robots, congestion_score(model))
        if score > best:
            best_step, best = model.steps, score
    return best_step, best[1]


def render_congestion(params: dict, seed: int, path: str | Path) -> dict:
    """Replay the run to its most congested step and draw it; returns what was drawn."""
    step, score = find_congestion(params, seed)
    model = FleetModel(rng=seed, **params)
    while model.steps < step:
        model.step()
    title = (f"Fig. 4c: congestion at t = {model.sim_time:.1f} s ({model.p.n_robots} robots, "
             f"rule {'on' if model.p.corridor_rule else 'off'}, seed {seed})")
    save_snapshot(model, path, title=title)
    return {"step": step, "time_s": model.sim_time, "score": score, "seed": seed,
            "n_robots": model.p.n_robots, "corridor_rule": model.p.corridor_rule}
