"""The upside-down robot and its four-state machine (§2.1-2.4, Fig. 2c).

Each step has two phases. In ``step`` every robot, in random order, looks at what the vision system
sees this step (``model.perception``) and makes the transitions of its FSM; the order decides which
robot wins an item. Then the whole fleet moves at once from the forces of each robot's state (Eq. 3
in s1, Eq. 6 in s2, Eq. 7 in s3, Eq. 8 in s4, all through Eq. 4): computed for all robots together
by the model (``perception="vectorised"``), or by each robot in ``plan_move`` and ``advance``
(``perception="reference"``), with the same result.
"""

from __future__ import annotations

import math

from agents.base import PlacedAgent
from agents.forces import WALL_CONTACT
from agents.item import Item, ItemStatus
from agents.state import TRANSITIONS, State
from model.world import Area


class Robot(PlacedAgent):
    """A robot of the fleet: footprint diameter 0.1 L, constant speed v_c (Eq. 4)."""

    kind = "robot"

    def __init__(self, space, model, x: float, y: float, cell):
        super().__init__(space, model)
        self.row = len(space.active_agents) - 1  # row in space.agent_positions; robots come first
        self.position = (x, y)
        self.cell = cell  # the World (belt, working area, unload area, corridor) it serves
        self.belt = cell.index
        self.state = State.COVER
        self.area = Area.WA
        self.item: Item | None = None  # the engaged item in s2, the carried one in s3

    # -- the FSM --------------------------------------------------------------------------------------
    def step(self) -> None:
        """Make this step's transition, if any (at most one)."""
        state = self.state
        if state is State.COVER:
            item = self.choose_item()
            if item is not None:
                self.engage(item)
        elif state is State.ENGAGE:
            if self.can_grasp():
                self.grasp()
            elif self.should_release():
                self.release()
        elif state is State.UNLOAD:
            if self.area is Area.UA:
                self.unload()
        elif self.area is Area.WA:  # s4 back in the working area
            self._go(State.COVER)

    def choose_item(self) -> Item | None:
        """s1 -> s2 (§2.2): the nearest item meeting both conditions, or None.

        Condition 1: the item is within r_ea. Condition 2: fewer than n_eng_max robots engage it.
        Only items still below the robot are considered (one above it would be released at once).
        """
        n_max = self.model.p.n_eng_max
        for item in self.model.perception.engageable(self.row):
            if item.status is ItemStatus.ON_BELT and item.n_engaged < n_max:
                return item
        return None

    def can_grasp(self) -> bool:
        """s2 -> s3 (§2.2): the engaged item is inside the grasping area."""
        item = self.item
        return item.on_belt and (self.model.perception.distance(self.row, item)
                                 <= self.model.grasp_radius)

    def should_release(self) -> bool:
        """s2 -> s1 (§2.2): another robot picked the item, or it passed above the robot (y_m > y_i)."""
        item = self.item
        if not item.on_belt:
            return True
        return self.model.perception.item_y(item) > self.model.perception.robot_y(self.row)

    def engage(self, item: Item) -> None:
        self.item = item
        self._go(State.ENGAGE)
        item.n_engaged += 1

    def release(self) -> None:
        self._go(State.COVER)
        self.item.n_engaged -= 1
        self.item = None

    def grasp(self) -> None:
        self._go(State.UNLOAD)
        self.item.n_engaged -= 1
        self.model.pick(self.item, self)

    def unload(self) -> None:
        """s3 -> s4 (§2.3): in the unload area the item is dropped and counted."""
        self._go(State.RETURN)
        self.model.collect(self.item)
        self.item = None

    def _go(self, new: State) -> None:
        old = self.state
        if (old, new) not in TRANSITIONS:
            raise AssertionError(f"robot {self.unique_id}: transition {old.label}->{new.label} "
                                 "is not in the paper's state machine")
        self.state = new
        self.model.on_transition(self, old, new)

    # -- the reference path (perception="reference"): sense and sum the forces one robot at a time --
    def plan_move(self) -> None:
        """Resultant force of this robot's state (Eq. 3 / 6 / 7 / 8), velocity (Eq. 4), target point.

        Every robot plans from the same positions (no robot has moved yet), adding the terms in
        the order the vectorised path adds them, so both paths give the same bits.
        """
        m, world = self.model, self.cell
        x, y = (float(v) for v in self.position)
        state = self.state
        r = m.r_perc if state is State.COVER else m.r_perc_ea
        rx = ry = 0.0
        near, _ = self.get_neighbors_in_radius(r * (1 + 1e-9))  # a superset; exact test below
        for other in sorted((a for a in near if isinstance(a, Robot)), key=lambda a: a.row):
            ox, oy = (float(v) for v in other.position)
            dx, dy = x - ox, y - oy
            d = math.sqrt(dx * dx + dy * dy)
            if 0 < d <= r:  # Eq. 1: (P_i - P_l) / d * (1 / d)
                weight = 1.0 / (d * d)
                rx += weight * dx
                ry += weight * dy
        ex = ey = 0.0
        r_edge = float(m._edge_radius[int(state) - 1])
        for x0, x1, y0, y1, nx, ny in world.walls_for(state, self.area).tolist():  # Eq. 2
            dx = x - min(max(x, x0), x1)
            dy = y - min(max(y, y0), y1)
            d = math.sqrt(dx * dx + dy * dy)
            touching = d < WALL_CONTACT
            if touching:
                d = WALL_CONTACT
            if d <= r_edge:
                ux, uy = (nx, ny) if touching else (dx / d, dy / d)
                magnitude = 1.0 / d
                ex += ux * magnitude
                ey += uy * magnitude
        rx, ry = rx + ex, ry + ey
        if state is State.ENGAGE:  # Eq. 5
            rx = rx + m.k_a * (m.perception.item_x(self.item) - x)
            ry = ry + 0.0
        elif state is not State.COVER:  # Eq. 7 towards U, Eq. 8 towards I
            (gx, gy), c = (world.I, m.c_ic) if state is State.RETURN else (world.U, m.c_ua)
            dx, dy = float(gx) - x, float(gy) - y
            norm = math.sqrt(dx * dx + dy * dy)
            if norm > 0:
                rx, ry = rx + c * dx / norm, ry + c * dy / norm
        norm = math.sqrt(rx * rx + ry * ry)  # Eq. 4
        vx, vy = (rx * m.v_c / norm, ry * m.v_c / norm) if norm > 0 else (0.0, 0.0)
        self._plan = (x, y, x + vx * m.dt, y + vy * m.dt)

    def advance(self) -> None:
        """Move to the planned point, kept in the areas this state allows (``World.confine``)."""
        x, y, nx, ny = self._plan
        area = self.area
        if not self.cell.rects[area].contains(nx, ny):
            area, nx, ny = self.cell.confine(area, self.state, x, y, nx, ny)
        self.model.moved(self, area)
        self.position = (nx, ny)

    # -- read-outs ------------------------------------------------------------------------------------
    @property
    def state_name(self) -> str:
        return self.state.label
