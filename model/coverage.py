"""How well the idle fleet covers the working area (§2.1: "the robots uniformly cover the working
area"), measured once per simulated second.

* ``coverage``: the share of the working area within r_perc (Eq. 10) of an s1 robot, measured on a
  grid of points ``CELL`` L apart (the centres of its cells): 1 when the idle robots' perception
  discs leave no part of the area uncovered. With n robots' discs of r_perc (Eq. 10) the discs' area
  adds up to the working area, so a perfect cover without overlaps would be 1.
* ``s1_lower_share``: the share of the s1 robots in the lower half of the working area (where items
  enter). Spread uniformly along the belt, half of them would be there (0.5).
"""

from __future__ import annotations

import math

import numpy as np

from agents.state import State

#: spacing of the points at which coverage is measured, in L
CELL = 0.05


class Coverage:
    """The measuring grid of one model's floor, and the running means of both measures."""

    def __init__(self, model):
        L = model.p.L
        self.cell = CELL * L
        cells = model.floor.cells
        self.x0 = [c.x0 for c in cells]
        self.width = L
        self.length = model.p.k1 * L
        self.nx = max(1, round(self.width / self.cell))
        self.ny = max(1, round(self.length / self.cell))
        self.r = model.r_perc
        reach = math.ceil(self.r / self.cell) + 1
        di, dj = np.meshgrid(np.arange(-reach, reach + 1), np.arange(-reach, reach + 1))
        self._di, self._dj = di.ravel(), dj.ravel()
        self.samples = 0
        self._covered_sum = 0.0
        self._lower = 0
        self._s1 = 0
        self.last = 0.0

    def measure(self, model) -> None:
        n = model.p.n_robots
        idle = np.flatnonzero(model.state_codes == int(State.COVER))
        P = model.space.agent_positions[:n][idle]
        belts = model.belt_codes[idle]
        covered = 0
        if len(idle):
            x0 = np.asarray(self.x0)[belts]
            ci = np.floor((P[:, 0] - x0) / self.cell).astype(np.int64)
            cj = np.floor(P[:, 1] / self.cell).astype(np.int64)
            i = ci[:, None] + self._di[None, :]
            j = cj[:, None] + self._dj[None, :]
            cx = x0[:, None] + (i + 0.5) * self.cell
            cy = (j + 0.5) * self.cell
            near = ((cx - P[:, 0:1]) ** 2 + (cy - P[:, 1:2]) ** 2 <= self.r * self.r) \
                & (i >= 0) & (i < self.nx) & (j >= 0) & (j < self.ny)
            keys = (belts[:, None] * self.ny + j) * self.nx + i
            covered = len(np.unique(keys[near]))
            self._lower += int(np.count_nonzero(P[:, 1] < self.length / 2))
            self._s1 += len(idle)
        self.last = covered / (self.nx * self.ny * len(self.x0))
        self._covered_sum += self.last
        self.samples += 1

    @property
    def mean(self) -> float:
        return self._covered_sum / self.samples if self.samples else self.last

    @property
    def lower_share(self) -> float:
        return self._lower / self._s1 if self._s1 else 0.5
