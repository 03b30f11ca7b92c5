"""What the vision system sees at the start of a step, computed once for the whole fleet (§2).

The paper's fleet is steered by a camera that tracks every robot and item. ``Perception`` is one
frame of it: robot-item distances and each robot's engageable items, computed with numpy once per
step, so that a robot's ``step`` never scans the agents itself.
"""

from __future__ import annotations

import numpy as np


class Perception:
    def __init__(self, robot_xy: np.ndarray, items: list, item_xy: np.ndarray, r_ea: float):
        self.robot_xy = robot_xy
        self.items = list(items)  # a frame: the belt list changes as robots pick
        self.item_xy = item_xy
        self._col = {item: k for k, item in enumerate(self.items)}
        if len(items):
            delta = item_xy[None, :, :] - robot_xy[:, None, :]
            self.dist = np.sqrt(delta[..., 0] ** 2 + delta[..., 1] ** 2)
            # condition 1 of §2.2 (within r_ea) and the item still below the robot
            eligible = (self.dist <= r_ea) & (item_xy[None, :, 1] < robot_xy[:, None, 1])
            self._any = eligible.any(axis=1)
            self._eligible = eligible
        else:
            self.dist = np.zeros((len(robot_xy), 0))
            self._any = np.zeros(len(robot_xy), dtype=bool)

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
