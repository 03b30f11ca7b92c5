"""What the vision system sees at the start of a step, computed once for the whole fleet (§2).

The paper's fleet is steered by a camera that tracks every robot and item. ``Perception`` is one
frame of it: robot-item distances and each robot's engageable items, computed with numpy once per
step, so that a robot's ``step`` never scans the agents itself.
"""

from __future__ import annotations

import math

import numpy as np


class Perception:
    """One frame: ``dist`` (robots x items), ``eligible`` (within r_ea, below the robot, on its
    belt), ``any_`` (a robot has an eligible item) and ``awake`` (the rows whose FSM can make a
    transition), as computed by ``model.kernels``."""

    def __init__(self, robot_xy: np.ndarray, items: list, item_xy: np.ndarray, dist, eligible,
                 any_, awake):
        self.robot_xy = robot_xy
        self.items = list(items)  # a frame: the belt list changes as robots pick
        self.item_xy = item_xy
        self._col = dict(zip(self.items, range(len(self.items))))
        self.dist = dist
        self._eligible = eligible
        self._any = any_
        self.awake = awake

    def engageable(self, row: int) -> list:
        """Items within r_ea of robot ``row`` and below it, nearest first."""
        if not self._any[row]:
            return []
        cols = np.flatnonzero(self._eligible[row])
        cols = cols[np.argsort(self.dist[row, cols], kind="stable")]
        return [self.items[k] for k in cols]

    def distance(self, row: int, item) -> float:
        return float(self.dist[row, self._col[item]])

    def item_y(self, item) -> float:
        return float(self.item_xy[self._col[item], 1])

    def item_x(self, item) -> float:
        return float(self.item_xy[self._col[item], 0])

    def robot_y(self, row: int) -> float:
        return float(self.robot_xy[row, 1])


class ReferencePerception:
    """The same questions as ``Perception``, answered the plain Mesa way: each robot asks the
    continuous space for the agents around it and measures the distances itself
    (``perception="reference"``). Only items on the robot's own belt count. Ties in distance are
    broken by the belt's order, as in ``Perception``."""

    def __init__(self, model, items: list):
        self.model = model
        self._order = {item: k for k, item in enumerate(items)}

    def engageable(self, row: int) -> list:
        robot = self.model.fleet[row]
        rx, ry = (float(v) for v in robot.position)
        r_ea = self.model.r_ea
        near, _ = robot.get_neighbors_in_radius(r_ea * (1 + 1e-9))  # a superset; exact test below
        found = []
        for agent in near:
            if agent in self._order and agent.belt == robot.belt:
                ix, iy = (float(v) for v in agent.position)
                dx, dy = ix - rx, iy - ry
                d = math.sqrt(dx * dx + dy * dy)
                if d <= r_ea and iy < ry:
                    found.append((d, self._order[agent], agent))
        return [item for _, _, item in sorted(found, key=lambda t: (t[0], t[1]))]

    def distance(self, row: int, item) -> float:
        rx, ry = (float(v) for v in self.model.fleet[row].position)
        ix, iy = (float(v) for v in item.position)
        dx, dy = ix - rx, iy - ry
        return math.sqrt(dx * dx + dy * dy)

    def item_y(self, item) -> float:
        return float(item.position[1])

    def item_x(self, item) -> float:
        return float(item.position[0])

    def robot_y(self, row: int) -> float:
        return float(self.model.fleet[row].position[1])
