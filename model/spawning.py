"""Random placement of the fleet and the items' arrival process (§3; a Poisson stream beyond it)."""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr, ndtri

from agents.robot import Robot
from agents.state import Area
from model import mesa_adapter
from model.parameters import ParameterError


def place_fleet(rng: np.random.Generator, n: int, width: float, length: float,
                diameter: float, tries_per_robot: int = 5000, blocked=(), x0: float = 0.0
                ) -> np.ndarray:
    """Uniform random positions in the working area [0, width] x [0, length], footprints inside it
    and not overlapping (random sequential placement, §3), nor overlapping the obstacles
    ``blocked`` (``model/shapes.py``, on the floor, where the working area starts at x = ``x0``).
    Raises ParameterError if it gives up."""
    r = diameter / 2
    placed = np.empty((n, 2))
    for i in range(n):
        for _ in range(0, tries_per_robot, 64):
            cand = np.column_stack([rng.uniform(r, width - r, 64), rng.uniform(r, length - r, 64)])
            for o in blocked:  # (candidates on an obstacle are left out)
                cand = cand[o.gap2(cand[:, 0] + x0, cand[:, 1]) >= r * r]
            if not len(cand):
                continue
            if i:
                gap = np.sqrt(((cand[:, None, :] - placed[None, :i, :]) ** 2).sum(-1)).min(axis=1)
                free = np.flatnonzero(gap >= diameter)
            else:
                free = np.array([0])
            if free.size:
                placed[i] = cand[free[0]]
                break
        else:
            raise ParameterError(
                f"n_robots = {n}: could not place that many robots without overlap in the "
                f"{width:g} x {length:g} working area (placed {i}); use fewer robots")
    return placed


def spawn_robots(model) -> list[Robot]:
    """The model's robots, spread evenly over the belts, rows belt by belt, each belt's share
    placed at random in its working area (``place_fleet``)."""
    p, fleet = model.p, []
    for cell in model.floor.cells:
        share = p.n_robots // p.belts + (cell.index < p.n_robots % p.belts)
        wa = cell.rects[Area.WA]
        start = place_fleet(model.rng, share, wa.x1 - wa.x0, wa.y1 - wa.y0, model.footprint,
                            blocked=cell.cell.obstacles, x0=cell.x0)
        for x, y in start:
            fleet.append(Robot(model.space, model, cell.x0 + x, y, cell, len(fleet)))
    # the robots are the space's first agents: rows 0..n-1, before any item arrives
    assert mesa_adapter.rows(model.space, fleet) == list(range(p.n_robots))
    return fleet


def interarrival(rng: np.random.Generator, mean: float, sd: float, lowest: float,
                 floor: str = "truncate") -> float:
    """Time to the next item: Normal(mean, sd) (§3, Table 1), never below ``lowest`` > 0.

    ``floor = "truncate"``: the normal truncated to [lowest, inf), drawn by inverting the normal
    CDF on the allowed tail, so one uniform number gives one gap (a redraw without a rejection
    loop). ``floor = "clip"``: a normal draw (the same uniform number through the whole CDF)
    raised to ``lowest``: the short gaps pile up at the bound, about 2 % more items at Table 1.
    """
    if sd == 0:
        return max(mean, lowest)
    if floor == "clip":
        return max(mean + sd * float(ndtri(1.0 - rng.random())), lowest)
    a = (lowest - mean) / sd
    tail = ndtr(-a)  # P(Z > a)
    if tail == 0.0:
        return lowest
    z = -ndtri((1.0 - rng.random()) * tail)  # Z > a, with P(Z > z) uniform on (0, tail]
    return max(mean + sd * z, lowest)


def poisson_gap(rng: np.random.Generator, mean: float) -> float:
    """Time to the next item of a Poisson stream (beyond the paper, ``arrival_process =
    "poisson"``): exponential of mean ``mean``, from one uniform number like ``interarrival``."""
    return -mean * float(np.log1p(-rng.random()))
