"""The upside-down robot and its four-state machine (§2.1-2.4, Fig. 2c).

Each step has two phases. In ``step`` every robot, in random order, looks at what the vision system
sees this step (``model.perception``) and makes the transitions of its FSM; the order decides which
robot wins an item. Then the model moves the whole fleet at once from the forces of each robot's
state (Eq. 3 in s1, Eq. 6 in s2, Eq. 7 in s3, Eq. 8 in s4, all through Eq. 4).
"""

from __future__ import annotations

from agents.base import PlacedAgent
from agents.item import Item, ItemStatus
from agents.state import TRANSITIONS, State
from model.world import Area


class Robot(PlacedAgent):
    """A robot of the fleet: footprint diameter 0.1 L, constant speed v_c (Eq. 4)."""

    kind = "robot"

    def __init__(self, space, model, x: float, y: float):
        super().__init__(space, model)
        self.row = len(space.active_agents) - 1  # row in space.agent_positions; robots come first
        self.position = (x, y)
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
        self._go(State.ENGAGE)
        self.item = item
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

    # -- read-outs ------------------------------------------------------------------------------------
    @property
    def state_name(self) -> str:
        return self.state.label
