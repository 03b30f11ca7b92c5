"""The camera of the closed loop: what the controller sees of the simulated world.

A real vision system does not deliver the simulator's true positions. ``Camera`` turns them into
the frames a ``FleetController`` gets, through four imperfections, each a parameter
(``docs/parameters.md``, ``docs/controller.md``):

* ``camera_noise``: each position is off by a normal error of standard deviation sigma (in L) in
  x and in y, drawn anew for every frame;
* ``camera_drop``: each robot and each item is missing from a frame with probability p;
* ``camera_every``: a frame is taken every k-th control step only; in between the controller gets
  an empty frame and predicts;
* ``camera_latency``: a frame reaches the controller this many steps after it was taken, with the
  time it was taken (the controller does not know it is late).

The frame lists the robots (ids: their ``unique_id``) in row order and the items on the belts in
the belt's order; carried items are on their robots and not listed. The errors come from a random
stream of their own, derived from the run's seed, so that an ideal camera draws nothing and a
closed loop with it is the run of ``fleet run`` bit for bit.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from control.controller import Frame
from model import mesa_adapter

#: the camera stream's key beside the run's seed (``numpy.random.default_rng([seed, STREAM])``)
STREAM = 0xCA3E


class Camera:
    """The frames of one closed-loop run (``ClosedLoopModel``, ``closed_loop = true``)."""

    def __init__(self, model):
        p = model.p
        self.noise, self.drop = p.camera_noise * p.L, p.camera_drop
        self.every, self.latency = p.camera_every, p.camera_latency
        self.sps = p.steps_per_second
        self.rng = np.random.default_rng([int(model.seed), STREAM])
        self._sent: deque = deque()  # (step taken, frame) not yet delivered

    def frame(self, model) -> Frame | None:
        """The frame that reaches the controller at this step (``model.steps``): the one taken
        ``camera_latency`` steps ago, an empty one if none was taken then, None before the
        first frame can arrive (the robots get no command yet)."""
        step = model.steps
        if (step - 1) % self.every == 0:
            self._sent.append((step, self.take(model, step)))
        due = step - self.latency
        if due < 1:
            return None
        if self._sent and self._sent[0][0] == due:
            return self._sent.popleft()[1]
        return Frame(due / self.sps)  # (no frame was taken then: the controller predicts)

    def take(self, model, step: int) -> Frame:
        """A frame of the world as it is now, through the camera's noise and drops."""
        n = model.p.n_robots
        pos = model.space.agent_positions
        robot_xy = pos[:n].copy()
        items = model.belt
        item_xy = pos[mesa_adapter.rows(model.space, items)] if items else np.zeros((0, 2))
        robot_ids = [r.unique_id for r in model.fleet]
        item_ids = [it.unique_id for it in items]
        if self.noise > 0.0:
            robot_xy = robot_xy + self.rng.normal(0.0, self.noise, robot_xy.shape)
            item_xy = item_xy + self.rng.normal(0.0, self.noise, item_xy.shape)
        if self.drop > 0.0:
            keep = self.rng.random(n + len(items)) >= self.drop
            robot_ids = [i for i, k in zip(robot_ids, keep[:n]) if k]
            robot_xy = robot_xy[keep[:n]]
            item_ids = [i for i, k in zip(item_ids, keep[n:]) if k]
            item_xy = item_xy[keep[n:]]
        return Frame(step / self.sps, robot_ids, robot_xy, item_ids, item_xy)
