"""What the vision system sees at the start of a step, computed once for the whole fleet (§2).

The paper's fleet is steered by a camera that tracks every robot and item. ``Perception`` is one
frame of it: each robot's engageable items, computed for the whole fleet once per step
(``model.kernels``), so that a robot's ``step`` never scans the agents itself.
"""

from __future__ import annotations

import math

import numpy as np


class Perception:
    """One frame, as computed by ``model.kernels``: for each robot row its engageable items
    (within r_ea, below the robot, on its belt; nearest first, ties in belt order) as columns
    ``cols[start[row]:start[row + 1]]`` of ``items``, and ``awake`` (the rows whose FSM can make
    a transition). Distances are measured when asked, from the frame's positions, with the same
    arithmetic as the kernels."""

    def __init__(self, robot_xy: np.ndarray, items: list, item_xy: np.ndarray, start, cols, awake):
        self.robot_xy = robot_xy
        self.items = list(items)  # a frame: the belt list changes as robots pick
        self.item_xy = item_xy
        self._col = dict(zip(self.items, range(len(self.items))))
        self._start = start
        self._cols = cols
        self.awake = awake

    def engageable(self, row: int) -> list:
        """Items within r_ea of robot ``row``, below it and on its belt, nearest first."""
        a, b = self._start[row], self._start[row + 1]
        if a == b:
            return []
        items = self.items
        return [items[k] for k in self._cols[a:b].tolist()]

    def distance(self, row: int, item) -> float:
        k = self._col[item]
        dx = float(self.item_xy[k, 0]) - float(self.robot_xy[row, 0])
        dy = float(self.item_xy[k, 1]) - float(self.robot_xy[row, 1])
        return math.sqrt(dx * dx + dy * dy)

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
