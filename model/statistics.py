"""What a run measures besides the items' counts (beyond the paper's Eq. 9): crowding and coverage.

``RunStatistics`` keeps, step by step,

* overlapping pairs (robot footprints that intersect) and pairs in contact (``Kernel.pairs``);
* how fast the fleet moved against the speed Eq. 4 commanded, and stalls (``Kernel.crowding``);
* s3 robots entering the inlet corridor (possible without the corridor rule of §4);
* coverage of the working area by the s1 robots, once per simulated second (``model.coverage``);
* jams and the corridor's head-on encounters, once per simulated second (``model.jams``);
* in the closed loop: grips that missed and robots the controller lost track of;

and ``summary`` gives the run's final figures (what ``fleet run --json`` prints).
"""

from __future__ import annotations

import numpy as np

from agents.state import State
from model.coverage import Coverage
from model.jams import JamWatch


class RunStatistics:
    """The running figures of one ``FleetModel``."""

    def __init__(self, model):
        n = model.p.n_robots
        self.overlap_pairs = self.contacts = 0  # in the last step
        self.overlap_pairs_max = self.contacts_max = 0
        self._overlap_sum = self._contact_sum = 0
        self.stall_steps = np.zeros(n, dtype=np.int64)  # each robot's current stall, in steps
        self._ratio_sum = 0.0
        self._moving = self._stalled = 0  # robot-steps that commanded a move / stalled
        self.stalled = 0  # robots stalled in the last step
        self.longest_stall_steps = 0
        self.corridor_incursions = 0
        self.grip_misses = 0  # closed loop: grips commanded with the item out of reach
        self.tracks_lost = 0  # closed loop: robots the controller lost track of
        self._coverage = Coverage(model)  # §2.1
        self.jam_watch = JamWatch(model)
        self._dt = model.dt
        self._steps = 0  # steps ended (the model's steps)

    # -- each step --------------------------------------------------------------------------------
    def count_pairs(self, model) -> None:
        """Overlapping and touching robot pairs where the fleet stands now."""
        self.overlap_pairs, self.contacts = model.kernel.pairs(
            model.space.agent_positions[:model.p.n_robots], model.state_codes)
        self.overlap_pairs_max = max(self.overlap_pairs_max, self.overlap_pairs)
        self.contacts_max = max(self.contacts_max, self.contacts)

    def tally_moves(self, model, before, after) -> None:
        """The fleet moved from ``before`` to ``after`` commanding ``model.commanded``."""
        self.add_moves(*model.kernel.crowding(before, after, model.commanded, self.stall_steps))

    def add_moves(self, ratio_sum: float, moving: int, stalled: int, longest: int) -> None:
        """Add one step's crowding counts (``Kernel.crowding``)."""
        self._ratio_sum += ratio_sum
        self._moving += moving
        self._stalled += stalled
        self.stalled = stalled
        self.longest_stall_steps = max(self.longest_stall_steps, longest)

    def end_step(self, model) -> None:
        """After a step's moves (a step of Python's): the pairs and their sums."""
        self._steps += 1
        self.count_pairs(model)
        self._overlap_sum += self.overlap_pairs
        self._contact_sum += self.contacts

    def recount_pairs(self, model) -> None:
        """The last step's pairs again (robots were repaired after it was counted). A robot
        repaired stands where it failed, so the pairs counted before are still pairs: the count
        can only grow, and a maximum it set stays right."""
        over, touching = self.overlap_pairs, self.contacts
        self.count_pairs(model)
        self._overlap_sum += self.overlap_pairs - over
        self._contact_sum += self.contacts - touching

    def add_quiet(self, steps: int, ratio_sum: float, moving: int, stalled: int, stalled_last: int,
                  longest: int, over_sum: int, touch_sum: int, over_max: int, touch_max: int,
                  over_last: int, touch_last: int) -> None:
        """What ``steps`` quiet steps in a row counted (``kernels.quiet_steps``): the same sums as
        ``add_moves`` and ``end_step`` step by step; ``ratio_sum`` is the new ``ratio_sum``."""
        self._steps += steps
        self._ratio_sum = ratio_sum
        self._moving += moving
        self._stalled += stalled
        self.stalled = stalled_last
        self.longest_stall_steps = max(self.longest_stall_steps, longest)
        self.overlap_pairs, self.contacts = over_last, touch_last
        self.overlap_pairs_max = max(self.overlap_pairs_max, over_max)
        self.contacts_max = max(self.contacts_max, touch_max)
        self._overlap_sum += over_sum
        self._contact_sum += touch_sum

    @property
    def ratio_sum(self) -> float:
        """The sum of achieved / commanded speed over the robot-steps so far (``add_moves``)."""
        return self._ratio_sum

    def measure_coverage(self, model) -> None:
        """The measurements once a second: coverage, and jams (a model at its start, with no
        step run, has no stalls to look at)."""
        self._coverage.measure(model)
        if self._steps:
            self.jam_watch.measure(model)

    @property
    def jam_robots(self) -> int:
        """Stalled robots in the largest touching cluster, at the last measurement (``model.jams``)."""
        return self.jam_watch.largest

    # -- read-outs --------------------------------------------------------------------------------
    @property
    def overlap_pairs_mean(self) -> float:
        """Mean number of robot pairs whose footprints intersect, per step run so far."""
        return self._overlap_sum / self._steps if self._steps else float(self.overlap_pairs)

    @property
    def contacts_mean(self) -> float:
        """Mean number of robot pairs in contact (footprints within 5 % of a diameter), per step."""
        return self._contact_sum / self._steps if self._steps else float(self.contacts)

    @property
    def speed_ratio_mean(self) -> float:
        """Achieved speed / commanded speed (v_c) over the robot-steps that commanded a move
        (1 where nothing ever slowed a robot; robots at rest, R_i = 0, are left out)."""
        return self._ratio_sum / self._moving if self._moving else 1.0

    @property
    def stalled_share(self) -> float:
        """Share of the robot-steps commanding a move that achieved under 10 % of it."""
        return self._stalled / self._moving if self._moving else 0.0

    @property
    def longest_stall_s(self) -> float:
        """The longest time any robot stayed stalled, in simulated seconds."""
        return self.longest_stall_steps * self._dt

    @property
    def coverage(self) -> float:
        """Share of the working area within r_perc of an s1 robot, at the last measurement."""
        return self._coverage.last

    @property
    def coverage_mean(self) -> float:
        """``coverage`` averaged over the run's measurements (§2.1)."""
        return self._coverage.mean

    @property
    def s1_lower_share(self) -> float:
        """Share of the s1 robots in the lower half of the working area, over the run's
        measurements (0.5 if the idle fleet were spread uniformly along the belt)."""
        return self._coverage.lower_share


def summary(model) -> dict:
    """The run's final figures (what ``fleet run --json`` prints)."""
    p, s = model.p, model.stats
    return {
        "n_robots": p.n_robots,
        "seed": model.seed,
        "corridor_rule": p.corridor_rule,
        "duration_s": round(model.sim_time, 9),
        "steps": model.steps,
        "items_total": model.items_total,
        "items_collected": model.items_collected,
        "items_lost": model.items_lost,
        "items_dropped": model.items_dropped,
        "items_in_flight": model.items_in_flight,
        "items_on_belt": model.items_on_belt,
        "items_carried": model.items_carried,
        "lost_ratio": model.lost_ratio,
        "overlap_pairs_mean": s.overlap_pairs_mean,
        "overlap_pairs_max": s.overlap_pairs_max,
        "corridor_incursions": s.corridor_incursions,
        "contact": p.contact,
        "contacts_mean": s.contacts_mean,
        "contacts_max": s.contacts_max,
        "speed_ratio_mean": s.speed_ratio_mean,
        "stalled_share": s.stalled_share,
        "longest_stall_s": s.longest_stall_s,
        "coverage_mean": s.coverage_mean,
        "s1_lower_share": s.s1_lower_share,
        "policy": p.policy,
        "failures": model.failures,
        "repairs": model.repairs,
        "closed_loop": p.closed_loop,
        "grip_misses": s.grip_misses,
        "tracks_lost": s.tracks_lost,
        "robots_by_state": {state.label: model.state_counts[state] for state in State},
        **s.jam_watch.summary(model),
        "motion_noise": p.motion_noise,
        "r_perc": model.r_perc,
        "r_perc_ea": model.r_perc_ea,
    }
