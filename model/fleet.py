"""FleetModel: the paper's pick-and-place world on Mesa (§2-3).

One step (1 / steps_per_second simulated seconds):

1. the belt moves every item on it up by belt_speed * dt; new items arrive (§3); items that passed
   the top of the working area unpicked are lost (``Conveyor``); (beyond the paper) robots due to
   fail fail (``model.failures``);
2. the vision system takes one frame (``Perception``); under a central ``policy`` (beyond the
   paper) the allocator chooses the item of every free robot from it (``agents/allocation.py``)
   instead of each robot's local rule of §2.2;
3. every robot, in random order, makes its FSM transition (``Robot.step``);
4. the whole fleet moves at once: the resultant force of each robot's state (Eq. 3 / 6 / 7 / 8)
   gives its velocity (Eq. 4); ``World.confine`` keeps it in the areas its state allows; carried
   items move with their robots;
5. (beyond the paper) robots due for repair work again; the run's statistics (crowding, coverage:
   ``RunStatistics``) and data collection.

Phases 2-4 run one of two ways with the same result bit for bit: each robot on its own through
Mesa (``perception = "reference"``), or the whole fleet at once in compiled kernels (the default).
On the compiled path, a step in which Python has nothing to decide (no item arrives or is lost,
no robot fails or makes a transition: most steps) is compiled, phases 1-5 but the repairs and the
records (``quiet_run``); a whole run (``run``, or ``run_ahead``) goes through each stretch of such
steps between two records in one compiled call.
A third, the closed loop (a controller fed by a camera decides for the robots), is
``control.ClosedLoopModel``.

What the model reads out (the items' counts of Eq. 9, the run's statistics) is ``ReadOuts``
(``model/recording.py``); the robots are placed by ``spawning.spawn_robots``.
"""

from __future__ import annotations

from functools import partial
from types import MethodType

import numpy as np
from mesa import DataCollector, Model
from mesa.experimental.continuous_space import ContinuousSpace

from agents.robot import Robot
from agents.state import Area, State
from model import mesa_adapter
from model.conveyor import Conveyor
from model.failures import Failures
from model.kernels import CONFINE, NEEDS_PYTHON, Kernel
from model.parameters import ParameterError, Parameters
from model.perception import Perception, ReferencePerception, sees
from model.recording import AGENT_REPORTERS, MODEL_REPORTERS, ReadOuts
from model.rules import allocate_free, configure, decide
from model.spawning import spawn_robots
from model.statistics import RunStatistics, summary


class FleetModel(ReadOuts, Model):
    """A fleet of upside-down robots picking items off a conveyor belt.

    ``FleetModel(rng=1, n_robots=16, corridor_rule=False)``: keyword arguments are the fields of
    ``Parameters`` (``docs/parameters.md``); ``parameters=`` takes a whole ``Parameters``. One
    integer ``rng`` fixes the run exactly.
    """

    #: whether this class runs ``closed_loop = true`` (``control.ClosedLoopModel`` does)
    runs_closed_loop = False
    #: whether steps in which Python decides nothing are one compiled call (``quiet_step``); set
    #: per model from its parameters (a class whose steps decide otherwise sets it False)
    quiet_steps = True
    #: whether a ``step()`` may go on through the quiet steps after it, up to the next step that
    #: records (``record_every``) or measures coverage, or the end: for loops that read only the
    #: records and the summary (``run``, the sweeps); the run is the same either way
    run_ahead = False

    def __init__(self, parameters: Parameters | None = None, *, rng=None, **overrides):
        base = parameters if parameters is not None else Parameters()
        p = base.replace(**overrides) if overrides else base
        if p.closed_loop and not self.runs_closed_loop:
            raise ParameterError("closed_loop = true: the closed loop is control.ClosedLoopModel "
                                 "(control.model_class(parameters) gives the class to run)")
        super().__init__(rng=rng)
        # Mesa's step, lean (the adapter), and running ahead where nothing looks (``run_ahead``)
        self.step = MethodType(partial(mesa_adapter.lean_step, ahead=self._run_ahead), self)
        self.seed = mesa_adapter.seed(self)
        configure(self, p, self.seed)  # the floor of Fig. 2a and the constants (model/rules.py)
        self.n_steps = max(1, round(p.duration * p.steps_per_second))
        self.space = ContinuousSpace(self.floor.dimensions, torus=False, random=self.random,
                                     n_agents=p.n_robots + 64 * p.belts)
        self.fleet: list[Robot] = spawn_robots(self)  # (model/spawning.py)
        self.robots = self.agents_by_type[Robot]
        # each robot's state, area and belt as arrays for the kernels (kept by on_transition and
        # moved; the invariant checker compares them with the robots' own attributes)
        self.state_codes = np.full(p.n_robots, int(State.COVER), dtype=np.int64)
        self.area_codes = np.full(p.n_robots, int(Area.WA), dtype=np.int64)
        self.belt_codes = np.array([r.belt for r in self.fleet], dtype=np.int64)
        self.target_x = np.zeros(p.n_robots)  # x of the item each s2 robot engages (Eq. 5)
        self.target_item = np.full(p.n_robots, -1, dtype=np.int64)  # and that item's unique_id
        self.commanded = np.zeros(p.n_robots)  # each robot's commanded speed this step (Eq. 4)
        self.heading = np.zeros(p.n_robots)  # each robot's heading error (motion_noise), radians
        self.state_counts = {s: 0 for s in State}
        self.state_counts[State.COVER] = p.n_robots
        self.conveyor = Conveyor(self)
        self.belt, self.carried = self.conveyor.items, self.conveyor.carried
        #: failure and repair times (None without failures: nothing is drawn, the run is unchanged)
        self.failure_times = Failures(self) if p.failure_rate > 0 else None
        self.kernel = Kernel(self)  # (the reference path uses it only to count pairs)
        self.perception: Perception | None = None
        self.transition_log: list | None = None  # set to a list to record (step, robot, old, new)
        self.checker = None  # set to a model.invariants.InvariantChecker to check every step
        self.stats = RunStatistics(self)
        self._loud = -1  # a step found not quiet already (``quiet_run``)
        # the reference path and central policies decide in Python every step
        self.quiet_steps = (self.quiet_steps and p.perception != "reference"
                            and p.policy == "paper")
        self.stats.count_pairs(self)
        self.stats.measure_coverage(self)
        self.datacollector = DataCollector(model_reporters=MODEL_REPORTERS,
                                           agent_reporters=AGENT_REPORTERS if p.trace else None)
        self.datacollector.collect(self)

    def summary(self) -> dict:
        """The run's final figures (what ``fleet run --json`` prints)."""
        return summary(self)

    # -- stepping -------------------------------------------------------------------------------------
    def step(self) -> None:
        """One step (Mesa counted it already: ``self.steps`` is its number)."""
        if not (self.quiet_steps and self.steps != self._loud and self.quiet_run(self.steps, 1)):
            self.conveyor.run(self.sim_time)
            if self.failure_times is not None:
                self.failure_times.fail_due(self)
            self.decide_and_move()
            if self.failure_times is not None:
                self.failure_times.repair_due(self)
            self.stats.end_step(self)
        elif self.failure_times is not None and self.failure_times.repair_due(self):
            self.stats.recount_pairs(self)  # (a robot repaired may be back among the pairs)
        self.end_of_step()

    def end_of_step(self) -> None:
        """Coverage once a second, the invariant checker, the end of the run and the records."""
        if self.steps % self.p.steps_per_second == 0:
            self.stats.measure_coverage(self)
        if self.checker is not None:
            self.checker(self)
        if self.steps >= self.n_steps:
            self.running = False
        if self.steps % self.p.record_every == 0 or not self.running:
            mesa_adapter.collect(self.datacollector, self)

    def run(self) -> dict:
        """Run to the end of ``duration`` and return ``summary()``; quiet steps run ahead
        (``run_ahead``), which gives the same run as stepping one step at a time."""
        ahead, self.run_ahead = self.run_ahead, True
        try:
            while self.running:
                self.step()
        finally:
            self.run_ahead = ahead
        return self.summary()

    def decide_and_move(self) -> None:
        """Phases 2-4 of the step (the module's docstring)."""
        if self.p.perception == "reference":  # each robot on its own, through Mesa
            self.perception = ReferencePerception(self, self.belt)
            if self.p.policy != "paper":
                allocate_free(self)
            self.robots.shuffle_do("step")
            before = self.space.agent_positions[:self.p.n_robots].copy()
            self.robots.do("plan_move")  # every robot plans from the same positions ...
            if self.motion.compliance > 0.0:
                self.robots.do("feel_pushes")  # (from the plans of all: compliant contact)
            self.robots.do("advance")  # ... then all move
            self.conveyor.carry()
            self.stats.tally_moves(self, before, self.space.agent_positions[:self.p.n_robots])
        else:  # the whole fleet at once (model/rules.py, model/kernels.py)
            decide(self, *sees(self), self.random)
            P = self.perception.robot_xy  # the frame's copy: no robot has moved since it was taken
            new, self.commanded, outside = self.kernel.move(P, self.state_codes, self.area_codes,
                                                            self.belt_codes, self.target_x,
                                                            self.heading, self.steps,
                                                            self.stats.stall_steps)
            self.apply_moves(P, new, outside)

    # Most steps change nothing that Python decides: no item arrives or is lost, no robot fails
    # or is repaired, and no robot makes a transition (the awake ones, mostly s2 robots closing
    # in, check their guards and go on). Such a step is compiled (``kernels.quiet_step``): the
    # same belt, frame, order, move and counts as the step above, with every robot's ``step``
    # left out, since each would do nothing. Any other step is the step above, as it always was.
    def quiet_run(self, first: int, limit: int) -> int:
        """Steps ``first``, ``first`` + 1, ... (at most ``limit``) as quiet ones, in one compiled
        call, until one is not quiet (that one is left as it was); returns how many were done,
        each but for ``end_of_step``. Mesa's counts follow (``first`` is this step or the next).
        A repair due ends the run before its step, but for a single step (``step`` repairs)."""
        what, done, n_out, ratio, *counts = self.kernel.quiet_steps(
            self, first, limit, self.next_due(repairs=limit > 1), self.stats.ratio_sum)
        if done or what == CONFINE:
            self.perception = None  # (no frame for Python: no robot asked)
        if done:
            self.stats.add_quiet(done, ratio, *counts)
            self.commanded = self.kernel.moved(0)[2]
        if what == CONFINE:  # the step after them moved, but robots left their areas
            mesa_adapter.count_steps_to(self, first + done)
            P, new, self.commanded, outside = self.kernel.moved(n_out)
            self.apply_moves(P, new, outside)
            self.stats.end_step(self)
            return done + 1
        if what == NEEDS_PYTHON:  # (the step after them is Python's: its next try is spared)
            self._loud = first + done
        mesa_adapter.count_steps_to(self, first + done - 1)
        return done

    def next_due(self, repairs: bool = True) -> float:
        """The time of the next thing a quiet step cannot do: an arrival, a failure, a repair."""
        due = self.conveyor.next_arrival
        if self.failure_times is not None:
            due = min(due, self.failure_times.next_change(repairs))
        return due

    # ``run_ahead``: a step is followed at once by the quiet steps after it, in the same compiled
    # call, up to the next step that records or measures coverage, or the end: nothing looks at
    # the model in between, so stepping one step at a time would give the same run.
    def _run_ahead(self) -> None:
        """(``lean_step``'s ``ahead``) After a step, with ``run_ahead``: the quiet steps after it."""
        if not (self.run_ahead and self.quiet_steps and self.running and self.checker is None):
            return
        s, p = self.steps, self.p
        last = min(s - s % p.record_every + p.record_every,
                   s - s % p.steps_per_second + p.steps_per_second, self.n_steps)
        if last > s and self.quiet_run(s + 1, last - s):
            self.end_of_step()

    def apply_moves(self, P, new, outside) -> None:
        """Move the fleet from ``P`` to ``new``; the rows ``outside`` leave their area there and are
        kept in the areas their state allows (``World.confine``)."""
        fleet = self.fleet
        for i in outside.tolist():
            robot = fleet[i]
            area, new[i, 0], new[i, 1] = robot.cell.confine(
                robot.area, robot.state, P[i, 0], P[i, 1], new[i, 0], new[i, 1])
            self.moved(robot, area)
        self.space.agent_positions[:self.p.n_robots] = new
        self.conveyor.carry()
        self.stats.tally_moves(self, P, new)

    def moved(self, robot: Robot, area: Area) -> None:
        """Record that ``robot`` is now in ``area`` (it may have passed an opening)."""
        if area is not robot.area:
            if area is Area.IC and robot.state is State.UNLOAD:
                self.stats.corridor_incursions += 1  # an s3 robot entered the corridor (§4)
            robot.area = area
            self.area_codes[robot.row] = area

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
        self.stats.count_pairs(self)

    def add_item(self, x: float, y: float):
        """Put an item on the belt at (x, y) now (besides the random arrivals)."""
        cells = [c for c in self.floor.cells if c.belt.contains(x, y)]
        if not cells:
            raise ValueError(f"add_item: ({x}, {y}) is not on a belt")
        return self.conveyor.add(x, y, cells[0].index)

    # -- what the robots' state machines ask of their host (agents/machine.py) ------------------------
    def pick(self, item, robot: Robot) -> None:
        self.conveyor.pick(item, robot)

    def collect(self, item) -> None:
        self.conveyor.collect(item)

    def drop(self, item) -> None:
        self.conveyor.drop(item)

    def on_transition(self, robot: Robot, old: State, new: State) -> None:
        """Keep the fleet's arrays (for the kernels) and counts in step with ``robot``'s state."""
        self.state_codes[robot.row] = new
        if new is State.ENGAGE:
            self.target_x[robot.row] = robot.target_x
            self.target_item[robot.row] = -1 if robot.item is None else robot.item.unique_id
        self.conveyor.changed()  # (an engagement count may have changed)
        self.state_counts[old] -= 1
        self.state_counts[new] += 1
        if self.transition_log is not None:
            self.transition_log.append((self.steps, robot.unique_id, old, new))
