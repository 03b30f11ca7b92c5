"""The conveyor belts of §3: items arrive, ride up the belt at belt speed, and those no robot picked
before the top of the working area are lost.

``Conveyor`` keeps the items of one model: the ones on the belts (``items``, highest, i.e. oldest,
first), the ones robots carry (``carried``), and the counts of Eq. 9. It is what the state machine's
``pick``, ``collect`` and ``drop`` do to an item (``agents/machine.py``).
"""

from __future__ import annotations

import numpy as np

from agents.item import Item, ItemStatus
from agents.state import Area
from model import mesa_adapter
from model.spawning import interarrival, poisson_gap


class Conveyor:
    """The belts of one ``FleetModel``: arrivals, motion, losses, and the items' counts."""

    def __init__(self, model):
        self.model = model
        self.items: list[Item] = []  # on the belts, highest (oldest) first
        self.carried: list[Item] = []
        self.total = 0
        self.collected = 0
        self.lost = 0
        self.dropped = 0  # carried items lost because their robot failed (in ``lost``)
        self._next_arrival = [self._gap() for _ in model.floor.cells]  # one process per belt
        self._frame = None  # what ``frame`` gives, until an item or an engagement changes

    def frame(self) -> tuple:
        """(rows, belts, ids, engaged counts) of the items on the belts, in belt order, and the
        rows of the carried items and of their carriers, as arrays (the compiled step's input,
        ``kernels.quiet_step``); kept until an item arrives, is lost or put on a belt by hand, or
        a robot changes state (``changed``; every pick, unload and drop comes with a change of
        state)."""
        if self._frame is None:
            space = self.model.space
            on, carried = self.items, self.carried
            self._frame = (np.array(mesa_adapter.rows(space, on), dtype=np.int64),
                           np.array([it.belt for it in on], dtype=np.int64),
                           np.array([it.unique_id for it in on], dtype=np.int64),
                           np.array([it.n_engaged for it in on], dtype=np.int64),
                           np.array(mesa_adapter.rows(space, carried), dtype=np.int64),
                           np.array([it.carrier.row for it in carried], dtype=np.int64))
        return self._frame

    def changed(self) -> None:
        """Items, their rows or their engagement counts changed: ``frame`` is taken again."""
        self._frame = None

    def arrival_due(self, now: float) -> bool:
        """Whether an item arrives on some belt this step (``run``)."""
        return self.next_arrival <= now + 1e-12

    @property
    def next_arrival(self) -> float:
        """When the next item arrives, on any belt."""
        return min(self._next_arrival)

    # -- each step --------------------------------------------------------------------------------
    def run(self, now: float) -> None:
        """Move the belts by one step, let new items arrive, lose the ones past the working area."""
        m = self.model
        # rows n.. of the positions are all items; carried ones move too, but ``carry`` puts them
        # back on their robots before anyone looks (one slice is cheaper than picking rows)
        m.space.agent_positions[m.p.n_robots:, 1] += m.belt_speed * m.dt
        if self.arrival_due(now):
            self._arrive(now)
        top = m.world.rects[Area.WA].y1
        if self.items and self.items[0].position[1] > top:  # the oldest item is the highest
            self.changed()
            for item in [it for it in self.items if it.position[1] > top]:
                item.status = ItemStatus.LOST
                self.items.remove(item)
                self.lost += 1
                item.remove()

    def _gap(self) -> float:
        p, rng = self.model.p, self.model.rng
        if p.arrival_process == "poisson":
            return poisson_gap(rng, p.arrival_mean)
        return interarrival(rng, p.arrival_mean, p.arrival_sd, p.min_interarrival, p.arrival_floor)

    def _arrive(self, now: float) -> None:
        """Items whose arrival time has come start on their belts (§3: inter-arrival times from a
        normal of mean mu and sd sigma on each belt; x uniform across the belt)."""
        self.changed()
        m = self.model
        arrivals = []
        for b, cell in enumerate(m.floor.cells):
            while self._next_arrival[b] <= now + 1e-12:
                arrivals.append((self._next_arrival[b], b, cell.x0 + m.rng.uniform(0.0, m.p.L)))
                self._next_arrival[b] += self._gap()
        for t, b, x in sorted(arrivals):  # in order of arrival: the list stays highest first
            # where it has got to since it arrived (never below the belt's start: the arrival
            # time may exceed `now` by a rounding error)
            y = m.world.belt.y0 + m.belt_speed * max(0.0, now - t)
            self.items.append(Item(m.space, m, x, y, t, belt=b))
            self.total += 1

    def carry(self) -> None:
        """Carried items move with their robots."""
        if self.carried:
            pos = self.model.space.agent_positions
            for item, row in zip(self.carried, mesa_adapter.rows(self.model.space, self.carried)):
                pos[row] = pos[item.carrier.row]

    # -- what happens to an item ------------------------------------------------------------------
    def add(self, x: float, y: float, belt: int) -> Item:
        """Put an item on belt ``belt`` at (x, y) now (besides the random arrivals)."""
        self.changed()
        m = self.model
        item = Item(m.space, m, x, y, m.sim_time, belt=belt)
        self.items.append(item)
        self.items.sort(key=lambda it: -it.position[1])  # keep the highest first
        self.total += 1
        return item

    def pick(self, item: Item, robot) -> None:
        """``robot`` grasps ``item``: it leaves the belt and moves with the robot."""
        item.status = ItemStatus.CARRIED
        item.carrier = robot
        self.items.remove(item)
        self.carried.append(item)

    def collect(self, item: Item) -> None:
        """The carried ``item`` is dropped in the unload area and counted."""
        item.status = ItemStatus.COLLECTED
        self.carried.remove(item)
        self.collected += 1
        item.remove()

    def drop(self, item: Item) -> None:
        """The carried ``item`` falls: its robot failed (beyond the paper). It is lost."""
        item.status = ItemStatus.LOST
        self.carried.remove(item)
        self.lost += 1
        self.dropped += 1
        item.remove()

    # -- read-outs --------------------------------------------------------------------------------
    @property
    def lost_ratio(self) -> float:
        """n_lost / n_tot of Eq. 9, with n_tot = lost + picked (collected or being carried).

        Items still on the belt are left out: their fate is not decided yet. 0 while n_tot = 0.
        """
        decided = self.lost + self.collected + len(self.carried)
        return self.lost / decided if decided else 0.0
