"""Jams, and the corridor's head-on encounters, measured once per simulated second.

A crowded fleet does not slow down evenly: robots lock into a cluster in which nobody can move,
and the cluster either dissolves or holds to the end of the run, losing every item the fleet
could not reach meanwhile (the paper's 41.8 % run of 30 robots, §4). These read-outs say which
happened, and when:

* a robot is *stalled* when it achieved under 10 % of its commanded speed in every step of the
  last ``STALLED_S`` seconds (``RunStatistics.stall_steps``, the crowding counts);
* a *jam* is a connected cluster of at least ``JAM_ROBOTS`` stalled robots, each touching
  another (centres within 1.05 footprint diameters, ``Kernel.pairs``' touch), present at every
  measurement for at least ``JAM_LASTS_S`` seconds; it *dissolved* if it ended before the run did.

Per run: ``jams``, ``jams_dissolved``, ``jam_time_share`` (of the run's time), ``jam_longest_s``.

The corridor mechanism of §4 ("pushed into the inlet corridor, moving against the normal
flow"): an *encounter* is an s3 robot and an s4 robot touching, both in the inlet corridor, not
touching at the last measurement. Per run: ``corridor_encounters``, and
``lost_ratio_after_encounter``, the share of the items arriving from the first encounter on that
were lost (items lost since, over items arrived since; empty without an encounter).
"""

from __future__ import annotations

import numpy as np

from agents.state import Area, State
from model.rules import steps_of

#: a robot is stalled for a jam after this many seconds in a row achieving under 10 % of its
#: commanded speed
STALLED_S = 2.0
#: the fewest stalled robots, each touching another, that make a jam
JAM_ROBOTS = 3
#: the shortest time such a cluster must hold to count as a jam
JAM_LASTS_S = 5.0

_IC, _UNLOAD, _RETURN = int(Area.IC), int(State.UNLOAD), int(State.RETURN)


def clusters(xy: np.ndarray, touch: float) -> list[list[int]]:
    """The connected groups of the points ``xy`` (rows), two points connected when at most
    ``touch`` apart; each group in ascending row order, the groups by their first row."""
    n = len(xy)
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    if n > 1:
        d2 = ((xy[:, None, :] - xy[None, :, :]) ** 2).sum(-1)
        for i, j in np.argwhere(np.triu(d2 <= touch * touch, 1)).tolist():
            parent[root(j)] = root(i)
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(root(i), []).append(i)
    return sorted(groups.values())


class JamWatch:
    """The jams and corridor encounters of one run, from measurements once a second."""

    def __init__(self, model):
        self.touch = model.kernel.touch
        self.stalled_steps = steps_of(model.p, STALLED_S)
        self.largest = 0  # stalled robots in the largest touching cluster, at the last measurement
        self.jams = self.dissolved = 0
        self.jam_time = self.longest = 0.0
        self._since: float | None = None  # when the cluster present now formed
        self._pairs: set[tuple[int, int]] = set()  # s3/s4 pairs touching in the corridor
        self.encounters = 0
        self._at_first: tuple[int, int] | None = None  # (items total, lost) at the first one
        self._recorded: tuple[int, dict] | None = None  # (step, summary) the records last read

    def measure(self, model) -> None:
        """Look at the fleet where it stands now (at time ``model.sim_time``)."""
        n = model.p.n_robots
        xy = model.space.agent_positions[:n]
        stalled = (model.stats.stall_steps >= self.stalled_steps).nonzero()[0]
        if len(stalled) > 1:
            self.largest = max(len(g) for g in clusters(xy[stalled], self.touch))
        else:
            self.largest = len(stalled)
        t = model.sim_time
        if self.largest >= JAM_ROBOTS:
            if self._since is None:
                self._since = t
        elif self._since is not None:  # (it dissolved)
            if self._long_enough(t - self._since):
                self.dissolved += 1
                self._add(t - self._since)
            self._since = None
        self._encounters(model, xy)

    @staticmethod
    def _long_enough(lasted: float) -> bool:
        return lasted >= JAM_LASTS_S - 1e-9

    def _add(self, lasted: float) -> None:
        self.jams += 1
        self.jam_time += lasted
        self.longest = max(self.longest, lasted)

    def _encounters(self, model, xy) -> None:
        corridor = (model.area_codes == _IC).nonzero()[0].tolist()
        pairs = set()
        if len(corridor) > 1:  # (rarely more than a few robots: plain Python)
            states = model.state_codes[corridor].tolist()
            s3 = [i for i, s in zip(corridor, states) if s == _UNLOAD]
            s4 = [i for i, s in zip(corridor, states) if s == _RETURN]
            reach = self.touch * self.touch
            pairs = {(a, b) for a in s3 for b in s4
                     if (xy[a, 0] - xy[b, 0]) ** 2 + (xy[a, 1] - xy[b, 1]) ** 2 <= reach}
        new = pairs - self._pairs
        if new and self._at_first is None:
            self._at_first = (model.items_total, model.items_lost)
        self.encounters += len(new)
        self._pairs = pairs

    # -- read-outs ------------------------------------------------------------------------------
    def recorded(self, model) -> dict:
        """``summary`` for the DataCollector, which asks for each figure apart: once a step."""
        if self._recorded is None or self._recorded[0] != model.steps:
            self._recorded = (model.steps, self.summary(model))
        return self._recorded[1]

    def summary(self, model) -> dict:
        """The run's jam and encounter figures so far (a cluster still holding counts as a jam
        that did not dissolve, if it has held long enough)."""
        jams, jam_time, longest = self.jams, self.jam_time, self.longest
        if self._since is not None and self._long_enough(model.sim_time - self._since):
            lasted = model.sim_time - self._since
            jams, jam_time, longest = jams + 1, jam_time + lasted, max(longest, lasted)
        after = None
        if self._at_first is not None:
            arrived = model.items_total - self._at_first[0]
            after = (model.items_lost - self._at_first[1]) / arrived if arrived else 0.0
        return {"jams": jams, "jams_dissolved": self.dissolved,
                "jam_time_share": jam_time / model.sim_time if model.sim_time > 0 else 0.0,
                "jam_longest_s": longest, "corridor_encounters": self.encounters,
                "lost_ratio_after_encounter": after}
