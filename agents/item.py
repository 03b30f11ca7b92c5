"""Items carried by the conveyor belt (§2, Fig. 2b)."""

from __future__ import annotations

from enum import Enum

from agents.base import PlacedAgent


class ItemStatus(Enum):
    ON_BELT = "on_belt"  #: moving up the belt at belt speed
    CARRIED = "carried"  #: picked, moving with its robot (s3)
    COLLECTED = "collected"  #: dropped in the unload area
    LOST = "lost"  #: passed the top of the working area unpicked


class ItemRecord:
    """What the state machine knows of an item (``agents/machine.py``): whether it is on its belt
    (``status``), how many robots engage it (condition 2 of §2.2) and who carries it. The
    simulated ``Item`` and the controller's ``TrackedItem`` (``control/controller.py``) are one."""

    def _start(self, belt: int) -> None:
        self.belt = belt  # which belt carries it (the scaled world has several)
        self.status = ItemStatus.ON_BELT
        self.n_engaged = 0
        self.carrier = None

    @property
    def on_belt(self) -> bool:
        return self.status is ItemStatus.ON_BELT


class Item(ItemRecord, PlacedAgent):
    """An item on the belt. The belt (the model) moves all items at once; a robot picks it.

    ``n_engaged`` counts the robots engaging it (condition 2 of §2.2); ``carrier`` is the robot
    carrying it once picked.
    """

    kind = "item"

    def __init__(self, space, model, x: float, y: float, spawn_time: float, belt: int = 0):
        super().__init__(space, model)
        self.position = (x, y)
        self.spawn_time = spawn_time
        self._start(belt)

    @property
    def state_name(self) -> str:
        return self.status.value
