"""FleetModel: the paper's pick-and-place world on Mesa (§2-3).

One step (1 / steps_per_second simulated seconds):

1. the belt moves every item on it up by belt_speed * dt; new items arrive (§3); items that passed
   the top of the working area unpicked are lost; (beyond the paper) robots due to fail fail
   (``model.failures``);
2. the vision system takes one frame (``Perception``); under a central ``policy`` (beyond the
   paper) the allocator chooses the item of every free robot from it (``agents/allocation.py``)
   instead of each robot's local rule of §2.2;
3. every robot, in random order, makes its FSM transition (``Robot.step``);
4. the whole fleet moves at once: the resultant force of each robot's state (Eq. 3 / 6 / 7 / 8)
   gives its velocity (Eq. 4); ``World.confine`` keeps it in the areas its state allows; carried
   items move with their robots;
5. (beyond the paper) robots due for repair work again; robot-robot distances for the next step,
   overlap count, data collection.
"""

from __future__ import annotations

import numpy as np
from mesa import DataCollector, Model
from mesa.experimental.continuous_space import ContinuousSpace

from agents.forces import distance
from agents.item import Item, ItemStatus
from agents.robot import Robot
from agents.state import Area, State
from model import mesa_adapter
from control.camera import Camera
from control.controller import FleetController
from model.coverage import Coverage
from model.failures import Failures
from model.kernels import Kernel
from model.parameters import Parameters
from model.perception import Perception, ReferencePerception
from model.recording import AGENT_REPORTERS, MODEL_REPORTERS
from model.rules import allocate_free, configure, decide
from model.spawning import interarrival, place_fleet, poisson_gap


class FleetModel(Model):
    """A fleet of upside-down robots picking items off a conveyor belt.

    ``FleetModel(rng=1, n_robots=16, corridor_rule=False)``: keyword arguments are the fields of
    ``Parameters`` (``docs/parameters.md``); ``parameters=`` takes a whole ``Parameters``. One
    integer ``rng`` fixes the run exactly.
    """

    def __init__(self, parameters: Parameters | None = None, *, rng=None, **overrides):
        base = parameters if parameters is not None else Parameters()
        p = base.replace(**overrides) if overrides else base
        super().__init__(rng=rng)
        self.seed = mesa_adapter.seed(self)
        configure(self, p)  # the floor of Fig. 2a and the constants (model/rules.py)
        self.n_steps = max(1, round(p.duration * p.steps_per_second))

        self.space = ContinuousSpace(self.floor.dimensions, torus=False, random=self.random,
                                     n_agents=p.n_robots + 64 * p.belts)
        self.fleet: list[Robot] = []
        for cell in self.floor.cells:  # robots spread evenly over the belts, rows belt by belt
            share = p.n_robots // p.belts + (cell.index < p.n_robots % p.belts)
            wa = cell.rects[Area.WA]
            start = place_fleet(self.rng, share, wa.x1 - wa.x0, wa.y1 - wa.y0, self.footprint)
            for x, y in start:
                self.fleet.append(Robot(self.space, self, cell.x0 + x, y, cell, len(self.fleet)))
        # the robots are the space's first agents: rows 0..n-1, before any item arrives
        assert mesa_adapter.rows(self.space, self.fleet) == list(range(p.n_robots))
        self.robots = self.agents_by_type[Robot]
        self.belt: list[Item] = []  # items on the belt, highest (oldest) first
        self.carried: list[Item] = []

        self.items_total = 0
        self.items_collected = 0
        self.items_lost = 0
        self.items_dropped = 0  # carried items lost because their robot failed (in items_lost)
        # each robot's state and area as arrays for the vectorised motion (kept by on_transition
        # and _move_fleet; the invariant checker compares them with the robots' own attributes)
        self.state_codes = np.full(p.n_robots, int(State.COVER), dtype=np.int64)
        self.area_codes = np.full(p.n_robots, int(Area.WA), dtype=np.int64)
        self.belt_codes = np.array([r.belt for r in self.fleet], dtype=np.int64)
        self.target_x = np.zeros(p.n_robots)  # x of the item each s2 robot engages (Eq. 5)
        self.state_counts = {s: 0 for s in State}
        self.state_counts[State.COVER] = p.n_robots
        self.overlap_pairs = 0
        self._overlap_sum = 0
        self.overlap_pairs_max = 0
        # crowding: touching pairs, achieved against commanded speed, stalls (kernels.crowding)
        self.contacts = 0
        self._contact_sum = 0
        self.contacts_max = 0
        self.commanded = np.zeros(p.n_robots)  # each robot's commanded speed this step (Eq. 4)
        self._stall_run = np.zeros(p.n_robots, dtype=np.int64)
        self._ratio_sum = 0.0
        self._moving = 0
        self._stalled = 0
        self.stalled = 0  # robots stalled in the last step
        self.longest_stall_steps = 0
        self.corridor_incursions = 0
        self.transition_log: list | None = None  # set to a list to record (step, robot, old, new)
        self.checker = None  # set to a model.invariants.InvariantChecker to check every step
        self.perception: Perception | None = None
        self._next_arrival = [self._gap() for _ in self.floor.cells]  # one arrival process per belt
        #: failure and repair times (None without failures: nothing is drawn, the run is unchanged)
        self.failure_times = Failures(self) if p.failure_rate > 0 else None
        self.kernel = Kernel(self)  # (the reference path uses it only to count overlaps)
        #: the closed loop (issue 16): a controller fed by a camera decides for the robots
        self.controller = self.camera = None
        self.grip_misses = 0  # closed loop: grips commanded with the item out of reach
        self.untracked = 0  # closed loop: robots the controller lost track of (now)
        self.tracks_lost = 0
        self.frame_log: list | None = None  # closed loop: set to a list to record every frame
        #: closed loop: {robot id: (vx, vy)} to use instead of the controller's velocities (at
        #: every step until changed), each kept to at most v_c; or a function of the step's
        #: Commands (None when no frame arrived) returning such a dict (``learning/env.py``); None:
        #: the controller's velocities
        self.actions = None
        self.commands = None  # closed loop: the controller's last Commands
        if p.closed_loop:
            self.controller = FleetController(p, seed=self.seed)
            self.camera = Camera(self)
            self._row_of = {r.unique_id: r.row for r in self.fleet}
        self._update_pairs()
        self._coverage = Coverage(self)  # §2.1, measured once per simulated second
        self._coverage.measure(self)
        self.datacollector = DataCollector(model_reporters=MODEL_REPORTERS,
                                           agent_reporters=AGENT_REPORTERS if p.trace else None)
        self.datacollector.collect(self)

    # -- read-outs ------------------------------------------------------------------------------------
    @property
    def sim_time(self) -> float:
        """Simulated seconds since the start."""
        return self.steps / self.p.steps_per_second

    @property
    def items_on_belt(self) -> int:
        return len(self.belt)

    @property
    def items_carried(self) -> int:
        return len(self.carried)

    @property
    def items_in_flight(self) -> int:
        """Items on the belt or carried by a robot."""
        return len(self.belt) + len(self.carried)

    @property
    def lost_ratio(self) -> float:
        """n_lost / n_tot of Eq. 9, with n_tot = lost + picked (collected or being carried).

        Items still on the belt are left out: their fate is not decided yet. 0 while n_tot = 0.
        """
        decided = self.items_lost + self.items_collected + len(self.carried)
        return self.items_lost / decided if decided else 0.0

    @property
    def failures(self) -> int:
        """How many times a robot failed so far (beyond the paper)."""
        return self.failure_times.count if self.failure_times is not None else 0

    @property
    def repairs(self) -> int:
        return self.failure_times.repairs if self.failure_times is not None else 0

    @property
    def overlap_pairs_mean(self) -> float:
        """Mean number of robot pairs whose footprints intersect, over the steps run so far."""
        return self._overlap_sum / self.steps if self.steps else float(self.overlap_pairs)

    @property
    def coverage(self) -> float:
        """Share of the working area within r_perc of an s1 robot, at the last measurement
        (``model.coverage``: once per simulated second)."""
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

    @property
    def contacts_mean(self) -> float:
        """Mean number of robot pairs in contact (footprints within 5 % of a diameter), per step."""
        return self._contact_sum / self.steps if self.steps else float(self.contacts)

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
    def stall_steps(self) -> np.ndarray:
        """For each robot row, how many steps in a row it has been stalled (0: it is not)."""
        return self._stall_run

    @property
    def longest_stall_s(self) -> float:
        """The longest time any robot stayed stalled, in simulated seconds."""
        return self.longest_stall_steps * self.dt

    def summary(self) -> dict:
        """The run's final figures (what ``fleet run --json`` prints)."""
        return {
            "n_robots": self.p.n_robots,
            "seed": self.seed,
            "corridor_rule": self.p.corridor_rule,
            "duration_s": round(self.sim_time, 9),
            "steps": self.steps,
            "items_total": self.items_total,
            "items_collected": self.items_collected,
            "items_lost": self.items_lost,
            "items_dropped": self.items_dropped,
            "items_in_flight": self.items_in_flight,
            "items_on_belt": self.items_on_belt,
            "items_carried": self.items_carried,
            "lost_ratio": self.lost_ratio,
            "overlap_pairs_mean": self.overlap_pairs_mean,
            "overlap_pairs_max": self.overlap_pairs_max,
            "corridor_incursions": self.corridor_incursions,
            "contact": self.p.contact,
            "contacts_mean": self.contacts_mean,
            "contacts_max": self.contacts_max,
            "speed_ratio_mean": self.speed_ratio_mean,
            "stalled_share": self.stalled_share,
            "longest_stall_s": self.longest_stall_s,
            "coverage_mean": self.coverage_mean,
            "s1_lower_share": self.s1_lower_share,
            "policy": self.p.policy,
            "failures": self.failures,
            "repairs": self.repairs,
            "closed_loop": self.p.closed_loop,
            "grip_misses": self.grip_misses,
            "tracks_lost": self.tracks_lost,
            "robots_by_state": {s.label: self.state_counts[s] for s in State},
            "r_perc": self.r_perc,
            "r_perc_ea": self.r_perc_ea,
        }

    # -- stepping -------------------------------------------------------------------------------------
    def step(self) -> None:
        self._run_belt()
        if self.failure_times is not None:
            self.failure_times.fail_due(self)
        if self.p.perception == "reference":
            self.perception = ReferencePerception(self, self.belt)
            if self.p.policy != "paper":
                allocate_free(self)
            self.robots.shuffle_do("step")
            before = self.space.agent_positions[:self.p.n_robots].copy()
            self.robots.do("plan_move")  # every robot plans from the same positions ...
            self.robots.do("advance")  # ... then all move
            self._carry()
            self._tally(before, self.space.agent_positions[:self.p.n_robots])
        elif self.controller is not None:
            self._closed_loop()
        else:
            decide(self, *self._frame(), self.random)  # (model/rules.py)
            self._move_fleet()
        if self.failure_times is not None:
            self.failure_times.repair_due(self)
        self._update_pairs()
        self._overlap_sum += self.overlap_pairs
        self._contact_sum += self.contacts
        if self.steps % self.p.steps_per_second == 0:
            self._coverage.measure(self)
        if self.checker is not None:
            self.checker(self)
        if self.steps >= self.n_steps:
            self.running = False
        if self.steps % self.p.record_every == 0 or not self.running:
            self.datacollector.collect(self)

    def run(self) -> dict:
        """Run to the end of ``duration`` and return ``summary()``."""
        while self.running:
            self.step()
        return self.summary()

    def _gap(self) -> float:
        p = self.p
        if p.arrival_process == "poisson":
            return poisson_gap(self.rng, p.arrival_mean)
        return interarrival(self.rng, p.arrival_mean, p.arrival_sd, p.min_interarrival,
                            p.arrival_floor)

    def _run_belt(self) -> None:
        """Move the belt, let new items arrive, and lose the ones that passed the working area."""
        pos = self.space.agent_positions
        now = self.sim_time
        # rows n.. of the positions are all items; carried ones move too, but _carry puts them
        # back on their robots before anyone looks (one slice is cheaper than picking rows)
        pos[self.p.n_robots:, 1] += self.belt_speed * self.dt
        if min(self._next_arrival) <= now + 1e-12:
            self._arrive(now)
        top = self.world.rects[Area.WA].y1
        if self.belt and self.belt[0].position[1] > top:  # the oldest item is the highest
            lost = [it for it in self.belt if it.position[1] > top]
            for item in lost:
                item.status = ItemStatus.LOST
                self.belt.remove(item)
                self.items_lost += 1
                item.remove()

    def _arrive(self, now: float) -> None:
        """Items whose arrival time has come start on their belts (§3: inter-arrival times from
        a normal of mean mu and sd sigma on each belt; x uniform across the belt)."""
        arrivals = []
        for b, cell in enumerate(self.floor.cells):
            while self._next_arrival[b] <= now + 1e-12:
                arrivals.append((self._next_arrival[b], b, cell.x0 + self.rng.uniform(0.0, self.p.L)))
                self._next_arrival[b] += self._gap()
        for t, b, x in sorted(arrivals):  # in order of arrival: the belt list stays highest first
            # where it has got to since it arrived (never below the belt's start: the arrival
            # time may exceed `now` by a rounding error)
            y = self.world.belt.y0 + self.belt_speed * max(0.0, now - t)
            self.belt.append(Item(self.space, self, x, y, t, belt=b))
            self.items_total += 1

    def _frame(self):
        """(robot_xy, items, item_xy, item_belt): where the vision system sees the fleet and the
        items on the belts now (``rules.decide``)."""
        pos = self.space.agent_positions
        items = self.belt
        if items:
            item_xy = pos[mesa_adapter.rows(self.space, items)]
            if self.p.belts == 1:
                item_belt = np.zeros(len(items), dtype=np.int64)
            else:
                item_belt = np.array([it.belt for it in items], dtype=np.int64)
        else:
            item_xy, item_belt = np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
        return pos[:self.p.n_robots].copy(), items, item_xy, item_belt

    def _move_fleet(self) -> None:
        """All robots move at once under the forces of their states (Eq. 3, 6, 7, 8 -> Eq. 4)."""
        P = self.perception.robot_xy  # the frame's copy: no robot has moved since it was taken
        new, self.commanded, outside = self.kernel.move(P, self.state_codes, self.area_codes,
                                                        self.belt_codes, self.target_x)
        self._apply(P, new, outside)

    def _closed_loop(self) -> None:
        """Phases 2-4 in the closed loop (issue 16): the camera's frame goes to the controller,
        whose events the world mirrors (``_mirror``) and whose velocities move the robots: one
        step at the commanded velocity (under rigid contact the closest that keeps the footprints
        clear, ``Kernel.contact_filter``), kept in their areas by ``World.confine``."""
        n = self.p.n_robots
        P = self.space.agent_positions[:n].copy()
        V, commanded = np.zeros((n, 2)), np.zeros(n)
        frame = self.camera.frame(self)
        commands = None
        if frame is not None:
            if self.frame_log is not None:
                self.frame_log.append(frame)
            self.commands = commands = self.controller.tick(frame)
            self._mirror(commands.events)
            rows = [self._row_of[i] for i in commands.ids]
            V[rows], commanded[rows] = commands.velocity, commands.commanded
        actions = self.actions(commands) if callable(self.actions) else self.actions
        if actions:
            v_c = self.motion.v_c
            for rid, (vx, vy) in actions.items():
                speed = float(np.hypot(vx, vy))
                if not np.isfinite(speed):
                    raise ValueError(f"action of robot {rid!r}: ({vx}, {vy}) is not a finite "
                                     "velocity")
                row = self._row_of[rid]
                if self.fleet[row].state is State.FAILED:  # (untracked: it has no command)
                    continue
                scale = v_c / speed if speed > v_c else 1.0
                V[row] = (vx * scale, vy * scale)
                commanded[row] = v_c if speed > 0 else 0.0
        if self.motion.footprint > 0.0:
            V = self.kernel.contact_filter(P, V, self.state_codes, self.area_codes,
                                           self.belt_codes)
        new = P + V * self.dt
        b = self.kernel.bounds[self.belt_codes, self.area_codes]  # (n, 4): each robot's area
        inside = (b[:, 0] <= new[:, 0]) & (new[:, 0] <= b[:, 1]) & (b[:, 2] <= new[:, 1]) & (
            new[:, 1] <= b[:, 3])
        self.commanded = commanded
        self._apply(P, new, np.flatnonzero(~inside))

    def _mirror(self, events) -> None:
        """What the controller's events do in the world: a robot engages, grips (the item comes
        only if it really is in the grasping area: else the grip misses and the robot goes on
        empty), releases, unloads what it carries; a robot the controller lost stops where it is
        (shown as failed; the item it carried falls) until it is tracked again."""
        items = {it.unique_id: it for it in self.belt} if events else {}
        for event in events:
            robot = self.fleet[self._row_of[event.robot]]
            kind, item = event.kind, robot.item
            if kind == "engage":
                robot.item = item = items.get(event.item)  # (None: the world lost it already)
                robot._go(State.ENGAGE)
                if item is not None:
                    item.n_engaged += 1
                    robot.target_x = item.x
            elif kind == "release":
                robot._go(State.COVER)
                if item is not None:
                    item.n_engaged -= 1
                robot.item = None
            elif kind == "grip":
                robot._go(State.UNLOAD)
                if item is not None:
                    item.n_engaged -= 1
                if item is not None and item.on_belt and distance(
                        robot.x, robot.y, item.x, item.y) <= self.grasp_radius:
                    self.pick(item, robot)
                else:
                    robot.item = None
                    self.grip_misses += 1
            elif kind == "unload":
                robot._go(State.RETURN)
                if item is not None:
                    self.collect(item)
                robot.item = None
            elif kind == "rejoin":
                robot._go(State.COVER)
            elif kind == "lost":
                robot.fail()  # (an engaged item is free again, a carried one falls)
                self.untracked += 1
                self.tracks_lost += 1
            elif kind == "track" and robot.state is State.FAILED:
                robot._go(event.state)
                self.untracked -= 1

    def _apply(self, P, new, outside) -> None:
        """Move the fleet from ``P`` to ``new``; the rows ``outside`` leave their area there."""
        n = self.p.n_robots
        pos = self.space.agent_positions
        fleet = self.fleet
        for i in outside.tolist():  # rows whose move would leave their area
            robot = fleet[i]
            area, new[i, 0], new[i, 1] = robot.cell.confine(
                robot.area, robot.state, P[i, 0], P[i, 1], new[i, 0], new[i, 1])
            self.moved(robot, area)
        pos[:n] = new
        self._carry()
        self._tally(P, new)

    def _tally(self, before, after) -> None:
        ratio_sum, moving, stalled, longest = self.kernel.crowding(before, after, self.commanded,
                                                                   self._stall_run)
        self._ratio_sum += ratio_sum
        self._moving += moving
        self._stalled += stalled
        self.stalled = stalled
        self.longest_stall_steps = max(self.longest_stall_steps, longest)

    def moved(self, robot: Robot, area: Area) -> None:
        """Record that ``robot`` is now in ``area`` (it may have passed an opening)."""
        if area is not robot.area:
            if area is Area.IC and robot.state is State.UNLOAD:
                self.corridor_incursions += 1  # an s3 robot entered the corridor (no rule, §4)
            robot.area = area
            self.area_codes[robot.row] = area

    def _carry(self) -> None:
        """Carried items move with their robots."""
        if self.carried:
            pos = self.space.agent_positions
            for item, row in zip(self.carried, mesa_adapter.rows(self.space, self.carried)):
                pos[row] = pos[item.carrier.row]

    def _update_pairs(self) -> None:
        self.overlap_pairs, self.contacts = self.kernel.pairs(
            self.space.agent_positions[:self.p.n_robots], self.state_codes)
        self.overlap_pairs_max = max(self.overlap_pairs_max, self.overlap_pairs)
        self.contacts_max = max(self.contacts_max, self.contacts)

    # -- hand-placed scenarios (tests, notebooks) ----------------------------------------------------
    def place_robots(self, xy) -> None:
        """Put the fleet at the given (n, 2) positions in the working area (all robots stay in s1)."""
        xy = np.asarray(xy, dtype=float)
        n = self.p.n_robots
        if xy.shape != (n, 2):
            raise ValueError(f"place_robots: expected {n} positions (shape ({n}, 2)), got {xy.shape}")
        for robot, (x, y) in zip(self.fleet, xy):
            if not robot.cell.rects[Area.WA].contains(x, y):
                raise ValueError(f"place_robots: ({x}, {y}) is outside the working area of "
                                 f"robot {robot.unique_id}'s belt {robot.belt}")
        self.space.agent_positions[:n] = xy
        self._update_pairs()

    def add_item(self, x: float, y: float) -> Item:
        """Put an item on the belt at (x, y) now (besides the random arrivals)."""
        cells = [c for c in self.floor.cells if c.belt.contains(x, y)]
        if not cells:
            raise ValueError(f"add_item: ({x}, {y}) is not on a belt")
        item = Item(self.space, self, x, y, self.sim_time, belt=cells[0].index)
        self.belt.append(item)
        self.belt.sort(key=lambda it: -it.position[1])  # keep the highest first
        self.items_total += 1
        return item

    # -- called by robots -----------------------------------------------------------------------------
    def pick(self, item: Item, robot: Robot) -> None:
        """``robot`` grasps ``item``: it leaves the belt and moves with the robot."""
        item.status = ItemStatus.CARRIED
        item.carrier = robot
        self.belt.remove(item)
        self.carried.append(item)

    def collect(self, item: Item) -> None:
        """The carried ``item`` is dropped in the unload area and counted."""
        item.status = ItemStatus.COLLECTED
        self.carried.remove(item)
        self.items_collected += 1
        item.remove()

    def drop(self, item: Item) -> None:
        """The carried ``item`` falls: its robot failed (beyond the paper). It is lost."""
        item.status = ItemStatus.LOST
        self.carried.remove(item)
        self.items_lost += 1
        self.items_dropped += 1
        item.remove()

    def spot_is_free(self, robot: Robot) -> bool:
        """Whether ``robot`` (taken off the ceiling) can be put back where it was: no footprint
        of a robot on the ceiling overlaps its own (always, with soft footprints)."""
        if self.p.contact != "rigid":
            return True
        P = self.space.agent_positions[:self.p.n_robots]
        d2 = ((P - P[robot.row]) ** 2).sum(axis=1)
        on = self.state_codes != State.FAILED
        return not bool((on & (d2 < self.footprint ** 2)).any())

    def on_transition(self, robot: Robot, old: State, new: State) -> None:
        """Keep the fleet's arrays (for the kernels) and counts in step with ``robot``'s state."""
        self.state_codes[robot.row] = new
        if new is State.ENGAGE:
            self.target_x[robot.row] = robot.target_x
        self.state_counts[old] -= 1
        self.state_counts[new] += 1
        if self.transition_log is not None:
            self.transition_log.append((self.steps, robot.unique_id, old, new))

