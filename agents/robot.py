"""The simulated upside-down robot: a Mesa agent in the continuous space that runs the four-state
machine of Fig. 2c (``agents/machine.py``, shared with the real robots of ``control/controller.py``).

Each step of the model has two phases:

1. ``step``: the robots, in Mesa's random order, make the transitions of Fig. 2c from what the
   vision system sees this step (``model.perception``); the order decides which robot wins an item.
2. The whole fleet moves at once, each robot under the forces of its state (``agents/forces.py``).
   On the reference path (``perception="reference"``) each robot does it itself: ``plan_move``
   asks Mesa's space for its neighbours and sums its forces, ``advance`` moves it. The fast path
   computes the same for the whole fleet in one compiled call (``model/kernels.py``), from the
   same functions, with the same result.

This file holds what only a simulated robot has: its place in Mesa's space and the motion of the
reference path.
"""

from __future__ import annotations

import numpy as np

from agents.base import PlacedAgent
from agents.forces import (
    TOUCH_MARGIN,
    achieve,
    command,
    contact_limits,
    heading_error,
    neighbour_forces,
    push_from,
    stays,
    steps_aside,
    yields,
)
from agents.item import Item
from agents.machine import StateMachine
from agents.state import Area, State


class Robot(StateMachine, PlacedAgent):
    """A robot of the fleet: footprint diameter 0.1 L (§2), constant speed v_c (Eq. 4)."""

    kind = "robot"

    def __init__(self, space, model, x: float, y: float, cell, row: int):
        super().__init__(space, model)
        self.position = (x, y)
        self.row = row  # its row in space.agent_positions and in the model's arrays
        self.cell = cell  # the World (belt, working area, unload area, corridor) it serves
        self.belt = cell.index
        self.state = State.COVER
        self.area = Area.WA
        self.item: Item | None = None  # the engaged item in s2, the carried one in s3
        self.target_x = 0.0  # in s2: the x its spring pulls towards (Eq. 5)

    # -- motion on the reference path: each robot senses and sums its own forces -------------------------
    def plan_move(self) -> None:
        """Where this robot goes this step (every robot plans from the same positions).

        It asks Mesa's space for the agents within its perception radius of this state (and,
        under rigid contact, within the reach of contact); the robots among them, in ascending
        row order (the fast path's order), give Eq. 1 and the limits of rigid contact
        (``forces.neighbour_forces``); the walls, its state's own force, Eq. 4 and contact are
        ``forces.motion``, with its heading error of this step (``forces.heading_error``). A robot
        that ``stays`` plans to stay.
        """
        m = self.model
        x, y, state = self.x, self.y, self.state
        if stays(state):
            m.commanded[self.row] = 0.0
            self._plan = (x, y, x, y)
            self._excess = (0.0, 0.0)
            return
        r, r_edge = m.radii[state]
        k = m.motion
        reach = k.v_c * k.dt
        rigid = k.footprint > 0.0
        search = max(r, k.footprint + 2 * reach) if rigid else r
        others, xy, states = self._robots_near(search)
        walls = self.cell.walls_for(state, self.area)
        obstacles = self.cell.obstacles_for(state)
        limits = np.empty((len(others) + len(obstacles) if rigid else 0, 3))
        push_x, push_y, n_limits = neighbour_forces(x, y, xy, range(len(others)), len(others),
                                                    states, m.p.failure_mode == "remove", r,
                                                    k.footprint, reach, limits)
        m.heading[self.row] = e = heading_error(float(m.heading[self.row]), m.steps, self.row, k)
        aside = steps_aside(int(m.stall_steps[self.row]), k)
        cvx, cvy, m.commanded[self.row] = command(state, x, y, push_x, push_y, walls, r_edge,
                                                  self.target_x, self.cell.goals, k, e, aside)
        vx, vy = achieve(cvx, cvy, x, y, k, obstacles, limits, n_limits)
        self._velocity = (vx, vy)
        self._excess = ((cvx - vx) * k.dt, (cvy - vy) * k.dt)  # (what contact held back)
        self._plan = (x, y, x + vx * k.dt, y + vy * k.dt)  # (one step at the velocity, as the
        # fast path and a commanded real robot)

    def _robots_near(self, radius: float):
        """(robots, their positions, their states): the robots Mesa's space finds within a hair
        more than ``radius`` (a superset; the rules test the distances exactly), in ascending row
        order, the fast path's order (the robot itself may be among them)."""
        near, _ = self.get_neighbors_in_radius(radius * (1 + 1e-9))
        others = sorted((a for a in near if isinstance(a, Robot)), key=lambda a: a.row)
        return others, np.array([(a.x, a.y) for a in others]).reshape(-1, 2), [a.state for a in others]

    def feel_pushes(self) -> None:
        """Under compliant contact, after every robot planned (``plan_move``): pushed by its
        touching neighbours (``forces.push_from``, from what contact held back of their
        commands), this robot goes as far as its contact limits allow (``forces.yields``)."""
        m = self.model
        k = m.motion
        x, y = self.x, self.y
        if stays(self.state):
            return
        touch = k.footprint * (1.0 + TOUCH_MARGIN)
        reach = k.footprint + 2 * k.v_c * k.dt  # (the limits' reach: a diameter plus two steps)
        others, xy, states = self._robots_near(max(touch, reach))
        excess = np.array([a._excess for a in others]).reshape(-1, 2)
        ex, ey = self._excess
        px, py = push_from(x, y, ex, ey, xy, excess, range(len(others)), len(others), states,
                           touch, k.compliance)
        if px == 0.0 and py == 0.0:
            return
        obstacles = self.cell.obstacles_for(self.state)
        limits = np.empty((len(others) + len(obstacles), 3))
        n_limits = contact_limits(x, y, xy, range(len(others)), len(others), states,
                                  m.p.failure_mode == "remove", k, obstacles, limits)
        vx, vy = self._velocity
        ux, uy = yields(vx * k.dt, vy * k.dt, px, py, k, limits, n_limits)
        vx, vy = ux / k.dt, uy / k.dt
        self._plan = (x, y, x + vx * k.dt, y + vy * k.dt)

    def advance(self) -> None:
        """Move to the planned point, kept in the areas this state allows (``World.confine``)."""
        x, y, nx, ny = self._plan
        area = self.area
        if not self.cell.rects[area].contains(nx, ny):
            area, nx, ny = self.cell.confine(area, self.state, x, y, nx, ny)
        self.model.moved(self, area)
        self.position = (nx, ny)
