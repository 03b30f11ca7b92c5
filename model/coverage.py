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

from model.kernels import coverage

#: spacing of the points at which coverage is measured, in L
CELL = 0.05


class Coverage:
    """The measuring grid of one model's floor, and the running means of both measures."""

    def __init__(self, model):
        L = model.p.L
        self.cell = CELL * L
        cells = model.floor.cells
        first = cells[0].cell.working  # (every cell's working area is of this size)
        self.width = first.x1 - first.x0
        self.length = first.y1 - first.y0
        self.nx = max(1, round(self.width / self.cell))
        self.ny = max(1, round(self.length / self.cell))
        self.r = model.r_perc
        self.reach = math.ceil(self.r / self.cell) + 1  # cells from a robot's to its disc's edge
        self._x0 = np.array([c.x0 for c in cells], dtype=float)
        self._marks = np.zeros(len(cells) * self.nx * self.ny, dtype=np.int64)
        self._stamp = 0
        self.samples = 0
        self._covered_sum = 0.0
        self._lower = 0
        self._s1 = 0
        self.last = 0.0

    def measure(self, model) -> None:
        """Measure both where the fleet stands now (one compiled call: ``kernels.coverage``)."""
        self._stamp += 1
        covered, lower, idle = coverage(model.space.agent_positions[:model.p.n_robots],
                                        model.state_codes, model.belt_codes, self._x0, self.cell,
                                        self.nx, self.ny, self.r, self.reach, self.length,
                                        self._stamp, self._marks)
        self._lower += lower
        self._s1 += idle
        self.last = covered / (self.nx * self.ny * len(self._x0))
        self._covered_sum += self.last
        self.samples += 1

    @property
    def mean(self) -> float:
        return self._covered_sum / self.samples if self.samples else self.last

    @property
    def lower_share(self) -> float:
        return self._lower / self._s1 if self._s1 else 0.5
