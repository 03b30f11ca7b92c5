"""Robot failures and repairs (beyond the paper; docs/studies.md).

The paper's robots never fail. Here each working robot fails after an exponential time of mean
3600 / ``failure_rate`` s (a constant hazard: ``failure_rate`` failures per robot-hour), counted
from the start or from its last repair. What a failure does to the robot and its item is the
robot's (``Robot.fail``); ``failure_mode`` says whether it stays as an obstacle ("stop") or is
taken off the ceiling ("remove"). After ``repair_time`` s (0: never) it works again
(``Robot.resume``) where it is; a robot that was taken off is put back at the same place as soon
as no footprint covers it (under rigid contact; at once with soft footprints).

The times are drawn from a random stream of their own, derived from the run's seed, so that
``failure_rate = 0`` draws nothing and changes nothing (the run is bit for bit the one without
failures), and so that runs at different rates share their uniform numbers: one seed's failure
times scale as 1 / failure_rate (common random numbers across a study's rates).
"""

from __future__ import annotations

import math

import numpy as np

from agents.state import State

#: the failure stream's key beside the run's seed (``numpy.random.default_rng([seed, STREAM])``)
STREAM = 0xFA11


def failure_stream(seed) -> np.random.Generator:
    """The failure times' own generator for a run of ``seed``."""
    return np.random.default_rng([int(seed), STREAM])


def time_to_failure(rng: np.random.Generator, rate_per_hour: float, size=None):
    """Exponential time(s) to the next failure, mean 3600 / rate_per_hour s."""
    return rng.exponential(3600.0 / rate_per_hour, size)


class Failures:
    """When each robot of ``model`` fails and is repaired; ``fail_due`` and ``repair_due`` make it
    happen."""

    def __init__(self, model):
        p = model.p
        n = p.n_robots
        self.rate = p.failure_rate
        self.repair_time = p.repair_time
        self.remove = p.failure_mode == "remove"
        self.rng = failure_stream(model.seed)
        self.fails_at = model.sim_time + time_to_failure(self.rng, self.rate, n)
        self.repaired_at = np.full(n, math.inf)
        self.count = 0  #: failures so far
        self.repairs = 0  #: repairs so far

    def next_change(self, repairs: bool = True) -> float:
        """When the next robot fails or (``repairs``) is due for repair."""
        due = self.fails_at.min()
        return float(min(due, self.repaired_at.min()) if repairs else due)

    def fail_due(self, model) -> None:
        """At the start of a step (before the vision frame): the robots due to fail fail."""
        now = model.sim_time + 1e-12  # (times are sums of steps: rounding is no reason to wait)
        for row in np.flatnonzero(self.fails_at <= now).tolist():
            model.fleet[row].fail()
            self.count += 1
            self.fails_at[row] = math.inf
            if self.repair_time > 0:
                self.repaired_at[row] = model.sim_time + self.repair_time

    def repair_due(self, model) -> int:
        """At the end of a step (after the moves): the robots due for repair work again, and
        draw their next failure time; returns how many. So a robot makes at most one change of
        state a step: it fails before the robots decide, and is repaired after they moved."""
        now = model.sim_time + 1e-12
        repaired = 0
        for row in np.flatnonzero(self.repaired_at <= now).tolist():
            robot = model.fleet[row]
            if self.remove and not spot_is_free(model, robot):
                continue  # put back once nothing covers its place
            robot.resume()
            self.repaired_at[row] = math.inf
            self.fails_at[row] = model.sim_time + time_to_failure(self.rng, self.rate)
            self.repairs += 1
            repaired += 1
        return repaired


def spot_is_free(model, robot) -> bool:
    """Whether ``robot`` (taken off the ceiling) can be put back where it was: no footprint of a
    robot on the ceiling overlaps its own (always, with soft footprints)."""
    if model.p.contact != "rigid":
        return True
    P = model.space.agent_positions[:model.p.n_robots]
    d2 = ((P - P[robot.row]) ** 2).sum(axis=1)
    on = model.state_codes != State.FAILED
    return not bool((on & (d2 < model.footprint ** 2)).any())
