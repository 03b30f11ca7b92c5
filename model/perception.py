"""What the vision system sees at the start of a step, computed once for the whole fleet (§2).

The paper's fleet is steered by a camera that tracks every robot and item. ``Perception`` is one
frame of it: each robot's engageable items, computed for the whole fleet once per step
(``model.kernels``), so that a robot's ``step`` never scans the agents itself.
"""

from __future__ import annotations

import numpy as np

from agents.forces import distance
from agents.state import may_engage
from model import mesa_adapter


class Perception:
    """One frame, as computed by ``model.kernels.perceive``: for each robot row the items on its
    belt it ``may_engage`` (nearest first, ties in belt order) as columns
    ``cols[start[row]:start[row + 1]]`` of ``items``, and ``awake`` (the rows that
    ``has_decision``). Distances are measured when asked, from the frame's positions."""

    def __init__(self, robot_xy: np.ndarray, items: list, item_xy: np.ndarray, start, cols, awake):
        self.robot_xy = robot_xy
        self.items = list(items)  # a frame: the belt list changes as robots pick
        self.item_xy = item_xy
        self._col = dict(zip(self.items, range(len(self.items))))
        self._start = start
        self._cols = cols
        self.awake = awake
        self.assigned = None  # under a central policy: {robot row: its item} (``assign``)

    def assign(self, assigned: dict, free) -> None:
        """A central policy's choice: free robot ``row`` may engage ``assigned[row]`` only, and
        the free robots without one have nothing to decide."""
        self.assigned = assigned
        self.awake[free] = False
        self.awake[list(assigned)] = True

    def engageable(self, row: int) -> list:
        """Items within r_ea of robot ``row``, below it and on its belt, nearest first (under a
        central policy: the item assigned to it, if any)."""
        if self.assigned is not None:
            return _assigned(self.assigned, row)
        a, b = self._start[row], self._start[row + 1]
        if a == b:
            return []
        items = self.items
        return [items[k] for k in self._cols[a:b].tolist()]

    def distance(self, row: int, item) -> float:
        (x0, y0), (x1, y1) = self.robot_xy[row].tolist(), self.item_xy[self._col[item]].tolist()
        return distance(x0, y0, x1, y1)

    def item_y(self, item) -> float:
        return float(self.item_xy[self._col[item], 1])

    def item_x(self, item) -> float:
        return float(self.item_xy[self._col[item], 0])

    def items_xy(self, items: list) -> np.ndarray:
        """(k, 2): where the frame saw ``items``."""
        return self.item_xy[[self._col[item] for item in items]]

    def robot_y(self, row: int) -> float:
        return float(self.robot_xy[row, 1])


class ReferencePerception:
    """The same questions as ``Perception``, answered the plain Mesa way: each robot asks the
    continuous space for the agents around it and measures the distances itself
    (``perception="reference"``). Only items on the robot's own belt count. Ties in distance are
    broken by the belt's order, as in ``Perception``."""

    def __init__(self, model, items: list):
        self.model = model
        self.items = list(items)
        self._order = {item: k for k, item in enumerate(items)}
        self.assigned = None

    def assign(self, assigned: dict, free) -> None:
        self.assigned = assigned

    def engageable(self, row: int) -> list:
        if self.assigned is not None:
            return _assigned(self.assigned, row)
        robot = self.model.fleet[row]
        rx, ry = robot.x, robot.y
        r_ea = self.model.r_ea
        near, _ = robot.get_neighbors_in_radius(r_ea * (1 + 1e-9))  # a superset; exact test below
        found = []
        for agent in near:
            if agent in self._order and agent.belt == robot.belt:
                d = distance(rx, ry, agent.x, agent.y)
                if may_engage(d, agent.y, ry, r_ea):
                    found.append((d, self._order[agent], agent))
        return [item for _, _, item in sorted(found, key=lambda t: (t[0], t[1]))]

    def distance(self, row: int, item) -> float:
        robot = self.model.fleet[row]
        return distance(robot.x, robot.y, item.x, item.y)

    def item_y(self, item) -> float:
        return float(item.position[1])

    def item_x(self, item) -> float:
        return float(item.position[0])

    def items_xy(self, items: list) -> np.ndarray:
        return np.array([item.position for item in items], dtype=float).reshape(-1, 2)

    @property
    def robot_xy(self) -> np.ndarray:
        return self.model.space.agent_positions[:self.model.p.n_robots]

    def robot_y(self, row: int) -> float:
        return float(self.model.fleet[row].position[1])


def _assigned(assigned: dict, row: int) -> list:
    item = assigned.get(row)
    return [] if item is None else [item]


def sees(model):
    """(robot_xy, items, item_xy, item_belt): where the vision system sees the simulated fleet and
    the items on the belts now (the input of ``rules.decide``)."""
    pos = model.space.agent_positions
    items = model.belt
    if items:
        item_xy = pos[mesa_adapter.rows(model.space, items)]
        if model.p.belts == 1:
            item_belt = np.zeros(len(items), dtype=np.int64)
        else:
            item_belt = np.array([it.belt for it in items], dtype=np.int64)
    else:
        item_xy, item_belt = np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
    return pos[:model.p.n_robots].copy(), items, item_xy, item_belt
