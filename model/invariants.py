"""Invariants of a run, checked after every step when switched on (``FleetModel.checker``).

Off by default (it costs a Python scan of all agents). Tests switch it on with
``model.checker = InvariantChecker()``; a violation raises ``InvariantViolation`` naming the step.

It also records what the run reached (``states_seen``, ``transitions_seen``), only by looking at
the robots after each step, so a run with the checker on is the same run as without.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from agents.item import ItemStatus
from agents.state import ALLOWED_TRANSITIONS, ROBOT_AREAS, State
from model import mesa_adapter
from model.compiling import compiled

#: closed loop: a robot tracked again (failed -> s1 or s4) may make its next transition in the
#: same step (the controller's tick)
_AFTER_TRACK = {new for first in (State.COVER, State.RETURN) for old, new in ALLOWED_TRANSITIONS
                if old is first}


class InvariantViolation(AssertionError):
    pass


class InvariantChecker:
    """Checks the model after each step; remembers states to check transitions between steps."""

    def __init__(self, model=None):
        # the robots' states to check the first step's transitions against: s1 (every robot
        # starts in it), or those of ``model`` as it is now (a scene set up by hand)
        self._robot_state: dict[int, State] = {} if model is None else {
            r.unique_id: r.state for r in model.fleet}
        self._picked: set[int] = set()  # items ever seen carried
        self._carried: set[int] = set()  # those carried after the last step
        self._failed_at: dict[int, tuple[float, float]] = {}  # where each failed robot stands
        self._finished: set[int] = set()
        self._rects: np.ndarray | None = None  # the allowed areas' bounds (contact_problems)
        self._cells: np.ndarray | None = None  # each robot's belt (contact_problems)
        self._belts: np.ndarray | None = None  # each belt's bounds (_belt_problems)
        #: the states robots were seen in after a step (s1 from the start: every robot starts in it;
        #: a state is added when a robot changes to it)
        self.states_seen: set[State] = {State.COVER, *self._robot_state.values()}
        #: how often each (old, new) state change was seen from one step to the next. A robot makes
        #: at most one transition a step (``Robot.step``), so none is missed.
        self.transitions_seen: Counter[tuple[State, State]] = Counter()

    def __call__(self, model) -> None:
        problems = self.problems(model)
        if problems:
            raise InvariantViolation(f"step {model.steps}: " + "; ".join(problems))

    def problems(self, model) -> list[str]:
        """Every invariant this step breaks, one sentence each (none: an empty list)."""
        out = self._belt_problems(model)
        engaged = self._robot_problems(model, out)
        out += self._item_problems(model, engaged)
        states = [int(r.state) for r in model.fleet]  # (the robots' own, not the model's arrays)
        if states != model.state_codes.tolist() or \
                [int(r.area) for r in model.fleet] != model.area_codes.tolist():
            out.append("the model's state/area arrays disagree with the robots")
        if model.p.contact == "rigid":
            out += self.contact_problems(model, states)
        return out + self._obstacle_problems(model) + self._count_problems(model)

    def _obstacle_problems(self, model) -> list[str]:
        """No footprint overlaps an obstacle of its cell (a layout file's; beyond the paper)."""
        out: list[str] = []
        n, r = model.p.n_robots, model.footprint / 2
        tolerance = 1e-6 * model.footprint
        xy = model.space.agent_positions[:n]
        for b, cell in enumerate(model.floor.cells):
            if not cell.cell.obstacles:
                continue
            mine = np.flatnonzero(model.belt_codes == b)
            for k, o in enumerate(cell.cell.obstacles, start=1):
                inside = mine[np.sqrt(o.gap2(xy[mine, 0], xy[mine, 1])) < r - tolerance]
                out += [f"robot row {i} overlaps obstacle {k} of belt {b}" for i in inside]
        return out

    def _belt_problems(self, model) -> list[str]:
        """Every item is counted once; positions are numbers; items on the belt are on it."""
        out: list[str] = []
        total = model.items_collected + model.items_lost + len(model.belt) + len(model.carried)
        if model.items_total != total:
            out.append(f"items_total {model.items_total} != collected + lost + on belt + carried "
                       f"{total}")
        if not np.isfinite(model.space.agent_positions).all():
            out.append("a position is NaN or infinite")
        items = list(model.belt)
        if not items:
            return out
        # (one pass over the items; the sentences in the same order as one check at a time)
        picked, statuses, back = self._picked, [], []
        for item in items:
            if item.status is not ItemStatus.ON_BELT:
                statuses.append(f"item {item.unique_id} on the belt list has status {item.status}")
            if item.unique_id in picked:  # (the items done with are among those picked)
                back.append(item.unique_id)
        out += statuses
        out += [f"item {uid} is back on the belt after being picked or lost" for uid in sorted(back)]
        # (all items at once: each on its own belt's rectangle)
        xy = model.space.agent_positions[mesa_adapter.rows(model.space, items)]
        if self._belts is None:  # (x0, x1, y0, y1) of each belt, once
            self._belts = np.array([(c.belt.x0, c.belt.x1, c.belt.y0, c.belt.y1)
                                    for c in model.floor.cells])
        b = self._belts[[item.belt for item in items]] if len(self._belts) > 1 else self._belts
        on = (b[:, 0] <= xy[:, 0]) & (xy[:, 0] <= b[:, 1]) & (b[:, 2] <= xy[:, 1]) & (xy[:, 1] <= b[:, 3])
        if not on.all():
            for i in np.flatnonzero(~on).tolist():
                out.append(f"item {items[i].unique_id} at {items[i].position} is off the belt")
        return out

    def _robot_problems(self, model, out: list[str]) -> dict:
        """Each robot is in an area its state allows and changed state along Fig. 2c; a failed
        one stays put and holds nothing; an s3 robot carries its item. Returns how many robots
        engage each item."""
        world, p = model.world, model.p  # (allowed areas are the same on every belt)
        engaged: dict = {}
        # in the closed loop a camera's error may leave a robot, for a while, in an
        # area its state does not allow, and a grip may miss (the robot goes on in s3, empty)
        ideal = not p.closed_loop
        COVER, FAILED, ENGAGE, UNLOAD = State.COVER, State.FAILED, State.ENGAGE, State.UNLOAD
        previous, seen = self._robot_state, self.states_seen
        # (rows 0..n-1 of the positions are the robots, in fleet order)
        xy = model.space.agent_positions[:p.n_robots].tolist()
        for robot, (x, y) in zip(model.fleet, xy, strict=True):
            state, area, uid, item = robot.state, robot.area, robot.unique_id, robot.item
            rect = robot.cell.rects[area]
            if not (rect.x0 <= x <= rect.x1 and rect.y0 <= y <= rect.y1):
                out.append(f"robot {uid} at ({x}, {y}) is not in its area {area.name}")
            if ideal and area not in world.allowed_areas(state):
                out.append(f"robot {uid} in {state.label} is in {area.name}, not allowed")
            before = previous.get(uid, COVER)
            if before is not state:
                self.transitions_seen[before, state] += 1
                if (before, state) not in ALLOWED_TRANSITIONS and not (
                        p.closed_loop and before is FAILED and state in _AFTER_TRACK):
                    out.append(f"robot {uid} went {before.label} -> {state.label}")
                previous[uid] = state
                seen.add(state)
            if state is FAILED:  # beyond the paper: it never moves, never engages
                if before is FAILED and self._failed_at.get(uid) != (x, y):
                    out.append(f"failed robot {uid} moved from {self._failed_at.get(uid)} to "
                               f"({x}, {y})")
                self._failed_at[uid] = (x, y)
                if item is not None:
                    out.append(f"failed robot {uid} holds item {item.unique_id}")
            elif state is ENGAGE and (ideal or item is not None):
                engaged[item] = engaged.get(item, 0) + 1
            elif state is UNLOAD and (item is None and ideal or item is not None
                                      and item.carrier is not robot):
                out.append(f"robot {uid} in s3 carries no item")
        return engaged

    def _item_problems(self, model, engaged: dict) -> list[str]:
        """Condition 2 of §2.2 and the engagement counts; carried items are on their robots."""
        out: list[str] = []
        for item, count in engaged.items():
            if count > model.p.n_eng_max:
                out.append(f"item {item.unique_id} engaged by {count} > n_eng_max robots")
            if item.on_belt and item.n_engaged != count:
                out.append(f"item {item.unique_id} counts {item.n_engaged} engaging robots, "
                           f"not {count}")
        carried = list(model.carried)
        consistent = [item.status is ItemStatus.CARRIED and item.carrier.item is item for item in carried]
        if carried:  # (where every consistently carried item is, against where its robot is)
            rows = mesa_adapter.rows(model.space, carried)
            carriers = mesa_adapter.rows(model.space, [item.carrier for item in carried])
            here = (model.space.agent_positions[rows] == model.space.agent_positions[carriers]).all(1)
        for i, item in enumerate(carried):
            if not consistent[i]:
                out.append(f"item {item.unique_id} is carried inconsistently")
            elif not here[i]:
                out.append(f"item {item.unique_id} is not where its robot is")
            if item.unique_id in self._finished:
                out.append(f"item {item.unique_id} carried again after being collected")
        # an item seen carried after the last step and not now is done with: collected, or
        # dropped by a failing robot
        now = {item.unique_id for item in carried}
        self._picked |= now
        self._finished |= self._carried - now
        self._carried = now
        return out

    def _count_problems(self, model) -> list[str]:
        """The model's counts of robots by state agree with the robots and the failures."""
        out: list[str] = []
        counts = {s: 0 for s in State}
        for robot in model.fleet:
            counts[robot.state] += 1
        if counts != model.state_counts:
            out.append(f"state counts {model.state_counts} != robots' states {counts}")
        untracked = getattr(model, "untracked", 0)  # (the closed loop's robots lost from view)
        if counts[State.FAILED] != model.failures - model.repairs + untracked:
            out.append(f"{counts[State.FAILED]} robots failed, but {model.failures} failures, "
                       f"{model.repairs} repairs and {untracked} robots untracked")
        return out

    #: how far a footprint may reach into another or past a wall by rounding, in L
    TOLERANCE = 1e-9
    #: points on a footprint's rim checked against the areas its state allows
    RIM = np.exp(2j * np.pi * np.arange(32) / 32)
    _RIM_COS, _RIM_SIN = RIM.real.copy(), RIM.imag.copy()

    def contact_problems(self, model, states: list[int]) -> list[str]:
        """Under rigid contact: no two footprints overlap, and every footprint lies in the areas
        its robot's state allows (checked at 32 points of its rim), computed here from the
        positions and the robots' ``states`` (their values, read from the robots), independently
        of the kernels (``footprint_faults``)."""
        out = []
        n = model.p.n_robots
        P = np.ascontiguousarray(model.space.agent_positions[:n])
        diameter = model.footprint
        states = np.array(states)
        # a robot taken off the ceiling (failure_mode "remove") is in nobody's way
        on = ~((states == State.FAILED) & (model.p.failure_mode == "remove"))
        # (in the closed loop a state may change where it does not allow the footprint, by a
        # camera's error, see ``problems``: there the walls are those of the navigation area)
        if model.p.closed_loop:
            states[:] = State.RETURN
        if self._cells is None:  # (a robot's belt never changes)
            self._cells = np.array([r.cell.index for r in model.fleet])
            self._pairs = np.empty((n * (n - 1) // 2, 2), dtype=np.int64)
            self._outside = np.empty(n, dtype=np.int64)
        B = self._allowed_rects(model)[self._cells, states]  # (n, K, 4), padded with empty ones
        radius = diameter / 2 - self.TOLERANCE
        count = footprint_faults(P, on, B, max(diameter - self.TOLERANCE, 0.0), radius,
                                 self._RIM_COS, self._RIM_SIN, self._pairs,
                                 self._outside)
        for i, j in self._pairs[:min(count, 3)].tolist():
            dx, dy = P[i, 0] - P[j, 0], P[i, 1] - P[j, 1]
            d = math.sqrt(dx * dx + dy * dy)
            out.append(f"robots {model.fleet[i].unique_id} and {model.fleet[j].unique_id} overlap "
                       f"(centres {d:.12f} apart, footprint {diameter})")
        for i in np.flatnonzero(self._outside >= 0).tolist():
            robot, k = model.fleet[i], int(self._outside[i])
            X = P[i, 0] + radius * self.RIM.real[k]
            Y = P[i, 1] + radius * self.RIM.imag[k]
            out.append(f"robot {robot.unique_id} in {robot.state.label} at "
                       f"({robot.x}, {robot.y}): its footprint leaves the areas its state "
                       f"allows at ({X:.6f}, {Y:.6f})")
        return out

    def _allowed_rects(self, model) -> np.ndarray:
        """(cells, states, K, 4): the bounds (x0, x1, y0, y1) of the areas each state allows in
        each cell of the floor (indexed by the cell's index and the state's value), padded to the
        number of robot areas with rectangles that contain nothing; made once."""
        if self._rects is None:
            self._rects = np.full((len(model.floor.cells), max(State) + 1, len(ROBOT_AREAS), 4),
                                  (np.inf, -np.inf, np.inf, -np.inf))
            for cell in model.floor.cells:
                for state in State:
                    for k, area in enumerate(sorted(cell.allowed_areas(state))):
                        rect = cell.rects[area]
                        self._rects[cell.index, state, k] = (rect.x0, rect.x1, rect.y0, rect.y1)
        return self._rects


@compiled
def footprint_faults(P, on, B, reach, radius, rim_cos, rim_sin, pairs, outside) -> int:
    """The geometry of ``InvariantChecker.contact_problems``, compiled (the checker runs after
    every step of the fuzz runs): the pairs (i < j, in that order) of robots ``on`` the ceiling
    whose centres are closer than ``reach`` go into ``pairs``, their number is returned; and
    ``outside[i]`` is the first of the rim points (x + radius cos, y + radius sin) of robot i
    that lies in none of its allowed rectangles ``B[i]`` (x0, x1, y0, y1), or -1 (a robot whose
    whole disc lies in one rectangle has its whole rim there)."""
    n = P.shape[0]
    count = 0
    for i in range(n):
        for j in range(i + 1, n):
            dx, dy = P[i, 0] - P[j, 0], P[i, 1] - P[j, 1]
            if on[i] and on[j] and dx * dx + dy * dy < reach * reach:
                pairs[count, 0], pairs[count, 1] = i, j
                count += 1
    for i in range(n):
        outside[i] = -1
        if not on[i]:
            continue
        x, y = P[i, 0], P[i, 1]
        whole = False
        for k in range(B.shape[1]):
            if (B[i, k, 0] <= x - radius and x + radius <= B[i, k, 1] and B[i, k, 2] <= y - radius
                    and y + radius <= B[i, k, 3]):
                whole = True
                break
        if whole:
            continue
        for q in range(rim_cos.shape[0]):
            px, py = x + radius * rim_cos[q], y + radius * rim_sin[q]
            inside = False
            for k in range(B.shape[1]):
                if B[i, k, 0] <= px <= B[i, k, 1] and B[i, k, 2] <= py <= B[i, k, 3]:
                    inside = True
                    break
            if not inside:
                outside[i] = q
                break
    return count
