"""FleetController: the paper's state machine and forces driving a real, camera-tracked fleet.

The paper's fleet is run by "a computer vision system that tracks the position of each agent and
item": a central loop that sees positions and sends each robot a velocity. ``FleetController`` is
that loop, a plain object with no Mesa and no simulated belt inside. Configured with the same
``Parameters`` as the simulator, it takes one *frame* per control tick (the time and the tracked
robots and items, each ``(id, x, y)`` in the model's units, multiples of L) and answers each
robot's *command*: its velocity (vx, vy) in L/s, its state, and the events of the tick (an item
engaged, gripped, released, unloaded). Ids are the tracker's; robots and items may appear and
disappear.

It is a host of state machines (``agents/machine.py``) like the simulator, and each tick runs the
simulator's own step (``model/rules.py``: the vision frame, the transitions in Mesa's order, the
forces of ``Kernel.move``). So with an ideal camera a closed loop (``FleetModel`` with
``closed_loop = true``) is the run of ``fleet run`` bit for bit.

What a camera really delivers (docs/controller.md):

* an object missing from a frame is *predicted*: a robot at its last commanded velocity, an item
  on the belt at belt speed; after ``track_timeout`` s unseen it is forgotten (a forgotten robot's
  engaged item is free again; an item is forgotten at once once predicted past the working area:
  lost);
* a robot first seen in the working area starts in s1, elsewhere in the navigation area in s4
  (it goes back through the corridor); one seen outside the navigation area is not tracked;
* a robot is in the area the camera sees it in (on a shared edge, in the one it was in); seen
  beyond the outer walls of the navigation area (a camera's error), it is held at the nearest
  point of the area it was in, so the forces there push it back;
* an item the controller has gripped is carried until unloaded, wherever the camera sees it;
  items seen off the belts (e.g. dropped in the unload area) are ignored;
* the controller does not compensate latency: it treats a frame's time as now.

A frame that cannot be used (time not after the last frame's, a position that is not a finite
number, an id twice) raises ``FrameError`` and changes nothing: the caller reports it and goes on
with the next frame (``fleet control``).
"""

from __future__ import annotations

import math
import random as stdlib_random
from dataclasses import dataclass, field

import numpy as np

from agents.item import ItemRecord, ItemStatus
from agents.machine import StateMachine
from agents.state import ROBOT_AREAS, Area, State
from model.errors import InputError
from model.kernels import Kernel
from model.parameters import Parameters
from model.rules import configure, decide


class FrameError(InputError):
    """A frame the controller cannot use; the message names the problem."""


# -- what goes in and out ---------------------------------------------------------------------------
@dataclass
class Frame:
    """One camera frame: time ``t`` (s) and the tracked robots and items, ids with positions in
    the model's units (``robot_xy``: (n, 2), ``item_xy``: (m, 2)). An object not listed is
    unseen this tick."""

    t: float
    robot_ids: list = field(default_factory=list)
    robot_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    item_ids: list = field(default_factory=list)
    item_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    @classmethod
    def of(cls, t: float, robots=(), items=()) -> Frame:
        """A frame from ``(id, x, y)`` triples."""
        robots, items = list(robots), list(items)
        return cls(float(t), [r[0] for r in robots],
                   np.array([r[1:3] for r in robots], dtype=float).reshape(-1, 2),
                   [i[0] for i in items], np.array([i[1:3] for i in items], dtype=float).reshape(-1, 2))


@dataclass(frozen=True)
class Event:
    """Something a robot did this tick: ``kind`` is ``engage`` (s1 -> s2, ``item`` the engaged
    one), ``grip`` (s2 -> s3), ``release`` (s2 -> s1), ``unload`` (s3 -> s4: its item is
    dropped in the unload area; None if it carried none), ``rejoin`` (s4 -> s1), ``track``
    (a robot seen for the first time, or again after it was lost: it starts in s1 in the working
    area, else in s4), ``lost`` (the robot was unseen for ``track_timeout`` s and is forgotten;
    the item it carried, if any, with it)."""

    kind: str
    robot: object
    item: object = None
    state: State | None = None  #: (``track``) the state it starts in


@dataclass
class Commands:
    """The controller's answer to one frame: for each tracked robot (``ids``, in the controller's
    order) its velocity (``velocity[k]`` = (vx, vy) in the model's units per second), its
    state and the speed Eq. 4 commands (v_c or 0, ``commanded``); the tick's ``events`` in the
    order they happened; ``warnings``: objects of the frame that are not tracked, and why."""

    t: float
    ids: list
    velocity: np.ndarray
    states: list
    commanded: np.ndarray
    events: list
    warnings: list


# -- what the controller remembers of each robot and item -------------------------------------------
class TrackedRobot(StateMachine):
    """A real robot as the controller knows it: the state machine's memory, and where the camera
    last saw it (or where it should be since: ``x``, ``y``)."""

    def __init__(self, controller, track_id, row: int, cell, x: float, y: float, t: float):
        self.model = controller  # the machine's host (agents/machine.py)
        self.unique_id = track_id
        self.row = row
        self.cell = cell
        self.belt = cell.index
        self.x, self.y = x, y
        area = cell.area_of(x, y)
        self.area = area
        self.state = State.COVER if area is Area.WA else State.RETURN
        self.item = None
        self.target_x = 0.0
        self.seen = t  # when the camera last saw it
        self.velocity = (0.0, 0.0)  # its last command


class TrackedItem(ItemRecord):
    """An item as the controller knows it: on the belt (``status``) and how many robots engage it
    (condition 2 of §2.2), where it was last seen or should be since."""

    def __init__(self, track_id, belt: int, x: float, y: float, t: float):
        self.unique_id = track_id
        self.x, self.y = x, y
        self.seen = t
        self._start(belt)


# -- the controller ---------------------------------------------------------------------------------
class FleetController:
    """The fleet's central loop: ``tick(frame) -> Commands``.

    ``FleetController(parameters, seed=1)`` (or keyword overrides as ``FleetModel``): ``seed``
    fixes the order in which robots decide (Mesa's ``shuffle_do`` order, drawn as the simulator
    draws it). Eq. 10 uses the fleet size of the parameters (``n_robots``), not the number of
    robots tracked at the moment.
    """

    def __init__(self, parameters: Parameters | None = None, *, seed=None, **overrides):
        base = parameters if parameters is not None else Parameters()
        p = base.replace(**overrides) if overrides else base
        configure(self, p)
        # the grip fires this much inside the grasping area: a margin for the camera's error
        self.grasp_radius = (p.grasp_radius - p.grip_margin) * p.L
        self.random = stdlib_random.Random(seed)  # as Mesa seeds Model.random from an int rng
        self.kernel = Kernel(self)
        self.fleet: list[TrackedRobot] = []  # in the order first seen (their rows)
        self.robots: dict = {}  # tracker id -> TrackedRobot
        self.belt: list[TrackedItem] = []  # items on the belts, in the order first seen
        self.items: dict = {}  # tracker id -> TrackedItem (on a belt or carried)
        self.state_codes = np.zeros(0, dtype=np.int64)
        self.area_codes = np.zeros(0, dtype=np.int64)
        self.belt_codes = np.zeros(0, dtype=np.int64)
        self.target_x = np.zeros(0)
        self.t: float | None = None
        self.perception = None
        self.frames = 0
        self._events: list[Event] = []
        self._top = self.world.rects[Area.WA].y1

    # -- one tick ---------------------------------------------------------------------------------
    def tick(self, frame: Frame) -> Commands:
        """Take one frame, make this tick's transitions and return every robot's command."""
        self._check(frame)
        elapsed = 0.0 if self.t is None else frame.t - self.t
        self.t = frame.t
        self.frames += 1
        self._events = []
        warnings: list[str] = []
        self._see_robots(frame, elapsed, warnings)
        self._see_items(frame, elapsed)
        n = len(self.fleet)
        robot_xy = np.array([(r.x, r.y) for r in self.fleet], dtype=float).reshape(n, 2)
        items = self.belt
        item_xy = np.array([(it.x, it.y) for it in items], dtype=float).reshape(len(items), 2)
        item_belt = np.array([it.belt for it in items], dtype=np.int64)
        decide(self, robot_xy, items, item_xy, item_belt, self.random)
        if n:
            # (no actuation noise: the controller commands, a real robot's errors are its own;
            # it keeps no stalls, so none steps aside: stall_escape is refused in the closed loop)
            _, commanded, _ = self.kernel.move(robot_xy, self.state_codes, self.area_codes,
                                               self.belt_codes, self.target_x, np.zeros(n), 0,
                                               np.zeros(n, dtype=np.int64))
            velocity, commanded = self.kernel.velocities.copy(), commanded.copy()
        else:
            velocity, commanded = np.zeros((0, 2)), np.zeros(0)
        for robot, v in zip(self.fleet, velocity.tolist()):
            robot.velocity = v
        return Commands(frame.t, [r.unique_id for r in self.fleet], velocity,
                        [r.state for r in self.fleet], commanded, self._events, warnings)

    def _check(self, frame: Frame) -> None:
        t = frame.t
        if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)) or \
                not math.isfinite(t):
            raise FrameError(f"frame time t = {t!r}: must be a finite number of seconds")
        if self.t is not None and not t > self.t:
            raise FrameError(f"frame at t = {t!r} s is not after the last frame's t = {self.t!r} "
                             "s: out of order or repeated; skipped")
        if self.t is not None and not math.isfinite((t - self.t) / self.dt):
            # (the ticks since the last frame must be a number: tick() counts them)
            raise FrameError(f"frame at t = {t!r} s is too far after the last frame's t = "
                             f"{self.t!r} s: the time between them overflows; skipped")
        for what, ids, xy in (("robot", frame.robot_ids, frame.robot_xy),
                              ("item", frame.item_ids, frame.item_xy)):
            if len(ids) != len(xy):
                raise FrameError(f"{len(ids)} {what} ids but {len(xy)} positions")
            if np.ndim(xy) != 2 or np.shape(xy)[1] != 2:
                raise FrameError(f"{what} positions of shape {np.shape(xy)}: must be (n, 2)")
            try:
                distinct = len(set(ids))
            except TypeError:
                raise FrameError(f"{what} ids {ids!r}: each must be a number or a string") from None
            if distinct != len(ids):
                twice = next(i for i in ids if ids.count(i) > 1)
                raise FrameError(f"{what} id {twice!r} appears twice in the frame")
            if len(xy) and not np.isfinite(xy).all():
                bad = ids[int(np.flatnonzero(~np.isfinite(xy).all(axis=1))[0])]
                raise FrameError(f"{what} {bad!r}: its position is not a finite number")

    def _see_robots(self, frame: Frame, elapsed: float, warnings: list) -> None:
        seen = set()
        for rid, (x, y) in zip(frame.robot_ids, frame.robot_xy.tolist()):
            seen.add(rid)
            robot = self.robots.get(rid)
            if robot is None:
                self._new_robot(rid, x, y, warnings)
            else:
                robot.seen = frame.t
                self._place(robot, x, y)
        lost = []
        for robot in self.fleet:
            if robot.unique_id in seen:
                continue
            if frame.t - robot.seen > self.p.track_timeout:
                lost.append(robot)
            else:  # predicted: where its last command took it
                vx, vy = robot.velocity
                self._place(robot, robot.x + vx * elapsed, robot.y + vy * elapsed)
        for robot in lost:
            self._forget_robot(robot)

    def _place(self, robot: TrackedRobot, x: float, y: float) -> None:
        """The robot is now at (x, y), in the area the camera sees it in; seen beyond the outer
        walls of the navigation area (a camera's error: it cannot be there), it is held at the
        nearest point of the area it was in."""
        cell, area = robot.cell, robot.area
        if not cell.rects[area].contains(x, y):
            seen_in = cell.area_of(x, y)
            if seen_in in ROBOT_AREAS:
                robot.area = seen_in
                self.area_codes[robot.row] = seen_in
            else:
                x, y = cell.rects[area].clip(x, y)
        robot.x, robot.y = x, y

    def _new_robot(self, rid, x: float, y: float, warnings: list) -> None:
        cell = self._cell_at(x)
        if cell is None or cell.area_of(x, y) not in ROBOT_AREAS:
            warnings.append(f"robot {rid!r} at ({x:g}, {y:g}) is outside the navigation area: "
                            "not tracked")
            return
        robot = TrackedRobot(self, rid, len(self.fleet), cell, x, y, self.t)
        self.fleet.append(robot)
        self.robots[rid] = robot
        self._events.append(Event("track", rid, state=robot.state))
        self.state_codes = np.append(self.state_codes, int(robot.state))
        self.area_codes = np.append(self.area_codes, int(robot.area))
        self.belt_codes = np.append(self.belt_codes, robot.belt)
        self.target_x = np.append(self.target_x, 0.0)

    def _forget_robot(self, robot: TrackedRobot) -> None:
        """A robot unseen for ``track_timeout`` s: it fails as far as its item is concerned (an
        engaged one is free again, a carried one, out of sight, is given up) and is forgotten."""
        robot.fail()
        self._events.append(Event("lost", robot.unique_id))
        keep = [k for k, r in enumerate(self.fleet) if r is not robot]
        self.fleet = [self.fleet[k] for k in keep]
        del self.robots[robot.unique_id]
        for row, r in enumerate(self.fleet):
            r.row = row
        self.state_codes, self.area_codes = self.state_codes[keep], self.area_codes[keep]
        self.belt_codes, self.target_x = self.belt_codes[keep], self.target_x[keep]

    def _see_items(self, frame: Frame, elapsed: float) -> None:
        seen = set()
        for iid, (x, y) in zip(frame.item_ids, frame.item_xy.tolist()):
            seen.add(iid)
            item = self.items.get(iid)
            if item is None:
                cell = self._cell_at(x)
                if cell is not None and cell.belt.contains(x, y) and y <= self._top:
                    item = TrackedItem(iid, cell.index, x, y, frame.t)
                    self.items[iid] = item
                    self.belt.append(item)
            elif item.on_belt and self.floor.cells[item.belt].belt.contains(x, y):
                item.x, item.y, item.seen = x, y, frame.t  # (seen off its belt: predicted)
        gone = []
        ticks = round(elapsed / self.dt)  # (a whole number of ticks: the simulator's own step)
        step = (self.belt_speed * self.dt * ticks if abs(elapsed - ticks * self.dt) < 1e-9
                else self.belt_speed * elapsed)
        for item in self.belt:
            if item.unique_id not in seen:  # predicted: moving up the belt
                item.y += step
            if item.y > self._top or frame.t - item.seen > self.p.track_timeout:
                gone.append(item)
        for item in gone:  # lost (or lost from view): robots engaging it let it go
            item.status = ItemStatus.LOST
            self.belt.remove(item)
            del self.items[item.unique_id]

    def _cell_at(self, x: float):
        for cell in self.floor.cells:
            if cell.dimensions[0][0] <= x <= cell.dimensions[0][1]:
                return cell
        return None

    # -- what the machines ask of their host (agents/machine.py) ------------------------------------
    def pick(self, item: TrackedItem, robot: TrackedRobot) -> None:
        item.status = ItemStatus.CARRIED
        item.carrier = robot
        self.belt.remove(item)
        self._events.append(Event("grip", robot.unique_id, item.unique_id))

    def collect(self, item: TrackedItem) -> None:
        item.status = ItemStatus.COLLECTED
        self.items.pop(item.unique_id, None)

    def drop(self, item: TrackedItem) -> None:  # (a carried item given up with its robot)
        item.status = ItemStatus.LOST
        self.items.pop(item.unique_id, None)

    def on_transition(self, robot: TrackedRobot, old: State, new: State) -> None:
        self.state_codes[robot.row] = new
        if new is State.FAILED:  # (a robot being forgotten: its event is ``lost``)
            return
        if new is State.ENGAGE:
            self.target_x[robot.row] = robot.target_x
            self._events.append(Event("engage", robot.unique_id, robot.item.unique_id))
        elif old is State.ENGAGE and new is State.COVER:
            self._events.append(Event("release", robot.unique_id, robot.item.unique_id))
        elif old is State.UNLOAD:
            self._events.append(Event("unload", robot.unique_id,
                                      None if robot.item is None else robot.item.unique_id))
        elif old is State.RETURN:
            self._events.append(Event("rejoin", robot.unique_id))
