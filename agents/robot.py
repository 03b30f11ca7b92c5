"""The upside-down robot and its four-state machine (§2.1-2.4, Fig. 2c).

A robot is a Mesa agent in the continuous space. Each step of the model has two phases:

1. ``step``: the robots, in Mesa's random order, make the transitions of Fig. 2c from what the
   vision system sees this step (``model.perception``); the order decides which robot wins an item.
2. The whole fleet moves at once, each robot under the forces of its state (``agents/forces.py``).
   On the reference path (``perception="reference"``) each robot does it itself: ``plan_move``
   asks Mesa's space for its neighbours and sums its forces, ``advance`` moves it. The fast path
   computes the same for the whole fleet in one compiled call (``model/kernels.py``), from the
   same functions, with the same result.

The file follows the paper: the machine, then one section per state (§2.1 to §2.4) with what a
robot decides in it and what moves it, then the motion of the reference path.
"""

from __future__ import annotations

import numpy as np

from agents.base import PlacedAgent
from agents.forces import add_repulsion, add_robot_limit, footprint_inside, motion
from agents.item import Item, ItemStatus
from agents.state import ALLOWED_TRANSITIONS, Area, State, has_decision


class Robot(PlacedAgent):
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

    # -- the state machine (Fig. 2c) -------------------------------------------------------------------
    def step(self) -> None:
        """Make this step's transition of Fig. 2c, if ``has_decision`` says there may be one."""
        state = self.state
        items = self.model.perception.engageable(self.row) if state is State.COVER else ()
        arrived = False  # (only s3 and s4 ask whether they have reached their area)
        if state is State.UNLOAD or state is State.RETURN:
            rect = self.cell.rects[self.area]
            arrived = footprint_inside(self.x, self.y, rect.x0, rect.x1, rect.y0, rect.y1,
                                       self.model.contact_radius)
        if not has_decision(state, self.area, len(items) > 0, arrived):
            return
        if state is State.COVER:
            item = self.choose_item(items)
            if item is not None:
                self.engage(item)
        elif state is State.ENGAGE:
            if self.can_grasp():  # an item in the grasping area is caught, even if just above
                self.grasp()
            elif self.should_release():
                self.release()
        elif state is State.UNLOAD:
            self.unload()
        else:
            self.rejoin()

    def _go(self, new: State) -> None:
        old = self.state
        if (old, new) not in ALLOWED_TRANSITIONS:
            raise AssertionError(f"robot {self.unique_id}: transition {old.label}->{new.label} "
                                 "is not in the paper's state machine")
        self.state = new
        self.model.on_transition(self, old, new)

    # -- §2.1 s1: the robots uniformly cover the working area --------------------------------------------
    # An s1 robot moves away from the robots within r_perc (Eq. 1; r_perc from the fleet size, Eq. 10)
    # and from the edges of the working area (Eq. 2): Eq. 3, with no force of its own. It leaves s1
    # only to engage an item (§2.2).

    # -- §2.2 s2: the robot engages the item -----------------------------------------------------------
    def choose_item(self, items: list) -> Item | None:
        """s1 -> s2: the first of ``items`` (the perception frame's items that ``may_engage``,
        condition 1, nearest first) still on the belt and engaged by fewer than n_eng_max robots
        (condition 2), or None."""
        n_max = self.model.p.n_eng_max
        for item in items:
            if item.status is ItemStatus.ON_BELT and item.n_engaged < n_max:
                return item
        return None

    def engage(self, item: Item) -> None:
        """s1 -> s2: count itself among the item's engaging robots and aim the spring of Eq. 5 at
        the item's x (items move along y only, so the target stays where it is)."""
        self.item = item
        self.target_x = self.model.perception.item_x(item)
        self._go(State.ENGAGE)
        item.n_engaged += 1

    def can_grasp(self) -> bool:
        """s2 -> s3: the engaged item is still on the belt and inside the grasping area."""
        item = self.item
        return item.on_belt and (self.model.perception.distance(self.row, item)
                                 <= self.model.grasp_radius)

    def grasp(self) -> None:
        """s2 -> s3: pick the item: it leaves the belt and moves with this robot (``model.pick``)."""
        self._go(State.UNLOAD)
        self.item.n_engaged -= 1
        self.model.pick(self.item, self)

    def should_release(self) -> bool:
        """s2 -> s1: another robot picked the item, or it passed above the robot (y_m > y_i)
        before the robot intercepted it; another robot may still pick it later."""
        item = self.item
        if not item.on_belt:
            return True
        return self.model.perception.item_y(item) > self.model.perception.robot_y(self.row)

    def release(self) -> None:
        """s2 -> s1: stop engaging the item."""
        self._go(State.COVER)
        self.item.n_engaged -= 1
        self.item = None

    # While in s2 the robot moves under Eq. 6: Eq. 1 within the reduced radius r_perc_ea < r_perc
    # (so s1 robots give way to it) and Eq. 2, plus the spring of Eq. 5 (``forces.own_force``).

    # -- §2.3 s3: the robot moves to the unload area -----------------------------------------------------
    # Pulled to the unload area's barycentre U (Eq. 7), with the s2 perception radius and the edges of
    # the navigation area; without the corridor rule of §4 it may pass through the inlet corridor.
    def unload(self) -> None:
        """s3 -> s4: in the unload area the item is dropped and counted (``model.collect``)."""
        self._go(State.RETURN)
        self.model.collect(self.item)
        self.item = None

    # -- §2.4 s4: the robot enters the working area moving along the inlet corridor ---------------------
    # Pulled to the waypoint I at the corridor's end in the working area (Eq. 8); only s4 may always
    # use the corridor (``World.portals``).
    def rejoin(self) -> None:
        """s4 -> s1: back in the working area."""
        self._go(State.COVER)

    # -- beyond the paper (issue 15): failures -------------------------------------------------------
    # A robot may fail (``model.failures`` draws when): it halts in its own state, never moving nor
    # engaging; with failure_mode "remove" it is also taken off the ceiling (the others no longer
    # see it). Once repaired it goes on from where it is.
    def fail(self) -> None:
        """-> failed. An engaged item stays on the belt for another robot; a carried one falls
        and is lost (``model.drop``)."""
        if self.state is State.ENGAGE:
            self.item.n_engaged -= 1
        elif self.state is State.UNLOAD:
            self.model.drop(self.item)
        self.item = None
        self._go(State.FAILED)

    def resume(self) -> None:
        """failed -> s1 if wholly in the working area (``footprint_inside``, as s4 -> s1), else
        s4: it goes back to the working area through the corridor."""
        wa = self.cell.rects[Area.WA]
        inside = self.area is Area.WA and footprint_inside(self.x, self.y, wa.x0, wa.x1, wa.y0,
                                                           wa.y1, self.model.contact_radius)
        self._go(State.COVER if inside else State.RETURN)

    # -- motion on the reference path: each robot senses and sums its own forces -------------------------
    def plan_move(self) -> None:
        """Where this robot goes this step (every robot plans from the same positions).

        It asks Mesa's space for the agents within its perception radius of this state (and,
        under rigid contact, within the reach of contact) and adds Eq. 1 for each robot among
        them, in ascending row order (the fast path's order), with the limit each sets under
        rigid contact; the walls, its state's own force, Eq. 4 and contact are ``forces.motion``.
        """
        m = self.model
        x, y, state = self.x, self.y, self.state
        if state is State.FAILED:  # it stays, commanding nothing
            m.commanded[self.row] = 0.0
            self._plan = (x, y, x, y)
            return
        r, r_edge = m.radii[state]
        k = m.motion
        reach = k.v_c * k.dt
        rigid = k.footprint > 0.0
        search = max(r, k.footprint + 2 * reach) if rigid else r
        near, _ = self.get_neighbors_in_radius(search * (1 + 1e-9))  # a superset; exact tests below
        walls = self.cell.walls_for(state, self.area)
        obstacles = self.cell.obstacles_for(state)
        limits = np.empty((len(near) + len(obstacles) if rigid else 0, 3))
        n_limits = 0
        push_x = push_y = 0.0
        hidden = m.p.failure_mode == "remove"  # failed robots are off the ceiling: unseen
        for other in sorted((a for a in near if isinstance(a, Robot)), key=lambda a: a.row):
            if hidden and other.state is State.FAILED:
                continue
            push_x, push_y = add_repulsion(push_x, push_y, x - other.x, y - other.y, r)
            if rigid:
                n_limits = add_robot_limit(limits, n_limits, other.x - x, other.y - y,
                                           k.footprint, reach)
        nx, ny, m.commanded[self.row] = motion(state, x, y, push_x, push_y, walls, r_edge,
                                               self.target_x, self.cell.goals, k, obstacles,
                                               limits, n_limits)
        self._plan = (x, y, nx, ny)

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
