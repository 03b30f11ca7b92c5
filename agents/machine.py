"""The robots' four-state machine (§2.1-2.4, Fig. 2c), written once for every robot it drives.

Two kinds of robot run this machine: the simulated robot (``agents/robot.py``: a Mesa agent in the
continuous space) and a real robot tracked by a camera (``control/controller.py``: a plain record
per tracker id). Both are a ``StateMachine``: the transitions, their guards and what each does to
the item are this file's, and nothing else changes a robot's state or an item's count of engaging
robots.

``step`` decides this step's transition from the vision frame. The transitions themselves are
public operations (``engage``, ``grasp``, ``release``, ``unload``, ``rejoin``, ``fail``,
``resume``): the closed loop (``control/loop.py``) calls them by name to make a simulated robot
follow what the controller decided for it.

A machine lives in a *host*, ``self.model``: the simulated world (``FleetModel``) or the
controller (``FleetController``). The machine asks its host only for

* ``perception``: this step's vision frame (the items it may engage, distances, positions);
* ``p.n_eng_max``, ``grasp_radius``, ``contact_radius``: the constants of §2.2 and the footprint;
* ``pick(item, robot)``, ``collect(item)``, ``drop(item)``: what a grasp, an unload and a failure
  do to the item;
* ``on_transition(robot, old, new)``: told of every change of state.

and of itself for ``x``, ``y`` (where it is, as the frame saw it), ``row``, ``cell`` (the
``World`` of its belt), ``area``, ``state``, ``item`` and ``target_x``. An item is anything with
``status``, ``on_belt`` and ``n_engaged``.
"""

from __future__ import annotations

from agents.forces import footprint_inside
from agents.item import ItemStatus
from agents.state import ALLOWED_TRANSITIONS, Area, State, has_decision, may_choose, may_grasp, must_release


class StateMachine:
    """The machine of Fig. 2c; mixed into every kind of robot (see the module's docstring)."""

    state: State
    area: Area
    item: object | None
    target_x: float

    # -- the state machine (Fig. 2c) -------------------------------------------------------------------
    def step(self) -> None:
        """Make this step's transition of Fig. 2c, if ``has_decision`` says there may be one."""
        state = self.state
        items = self.model.perception.engageable(self.row) if state is State.COVER else ()
        arrived = False  # (only s3 and s4 ask whether they have reached their area)
        if state is State.UNLOAD or state is State.RETURN:
            rect = self.cell.rects[self.area]
            arrived = footprint_inside(self.x, self.y, rect.x0, rect.x1, rect.y0, rect.y1,
                                       self.model.contact_radius)
        if not has_decision(state, self.area, len(items) > 0, arrived):
            return
        if state is State.COVER:
            item = self.choose_item(items)
            if item is not None:
                self.engage(item)
        elif state is State.ENGAGE:
            if self.can_grasp():  # an item in the grasping area is caught, even if just above
                self.grasp()
            elif self.should_release():
                self.release()
        elif state is State.UNLOAD:
            self.unload()
        else:
            self.rejoin()

    def _go(self, new: State) -> None:
        old = self.state
        if (old, new) not in ALLOWED_TRANSITIONS:
            raise AssertionError(f"robot {self.unique_id}: transition {old.label}->{new.label} "
                                 "is not in the paper's state machine")
        self.state = new
        self.model.on_transition(self, old, new)

    # -- §2.1 s1: the robots uniformly cover the working area --------------------------------------------
    # An s1 robot moves away from the robots within r_perc (Eq. 1; r_perc from the fleet size, Eq. 10)
    # and from the edges of the working area (Eq. 2): Eq. 3, with no force of its own. It leaves s1
    # only to engage an item (§2.2).

    # -- §2.2 s2: the robot engages the item -----------------------------------------------------------
    def choose_item(self, items: list):
        """s1 -> s2: the first of ``items`` (the perception frame's items that ``may_engage``,
        condition 1, nearest first) still on the belt and engaged by fewer than n_eng_max robots
        (condition 2), or None."""
        n_max = self.model.p.n_eng_max
        for item in items:
            if item.status is ItemStatus.ON_BELT and may_choose(item.n_engaged, n_max):
                return item
        return None

    def engage(self, item, target_x: float | None = None) -> None:
        """s1 -> s2: count itself among the item's engaging robots and aim the spring of Eq. 5 at
        the item's x as the frame sees it, or at ``target_x`` (items move along y only, so the
        target stays where it is). ``item`` None: the item is gone already (in the closed loop,
        the world may have lost the item the controller engaged); the robot engages nothing."""
        self.item = item
        if target_x is None:
            target_x = self.model.perception.item_x(item)
        self.target_x = target_x
        self._go(State.ENGAGE)
        if item is not None:
            item.n_engaged += 1

    def can_grasp(self) -> bool:
        """s2 -> s3: the engaged item is still on the belt and inside the grasping area."""
        item = self.item
        return item.on_belt and may_grasp(self.model.perception.distance(self.row, item),
                                          self.model.grasp_radius)

    def grasp(self, caught: bool = True) -> None:
        """s2 -> s3: pick the item: it leaves the belt and moves with this robot (``model.pick``).
        Not ``caught`` (in the closed loop: a grip commanded with the item out of reach), the
        robot goes on in s3 empty and the item stays on the belt."""
        self._go(State.UNLOAD)
        item = self.item
        if item is not None:
            item.n_engaged -= 1
        if caught and item is not None:
            self.model.pick(item, self)
        else:
            self.item = None

    def should_release(self) -> bool:
        """s2 -> s1: another robot picked the item, or it passed above the robot (y_m > y_i)
        before the robot intercepted it; another robot may still pick it later."""
        item = self.item
        if not item.on_belt:
            return True
        return must_release(self.model.perception.item_y(item),
                            self.model.perception.robot_y(self.row))

    def release(self) -> None:
        """s2 -> s1: stop engaging the item."""
        self._go(State.COVER)
        if self.item is not None:
            self.item.n_engaged -= 1
        self.item = None

    # While in s2 the robot moves under Eq. 6: Eq. 1 within the reduced radius r_perc_ea < r_perc
    # (so s1 robots give way to it) and Eq. 2, plus the spring of Eq. 5 (``forces.own_force``).

    # -- §2.3 s3: the robot moves to the unload area -----------------------------------------------------
    # Pulled to the unload area's barycentre U (Eq. 7), with the s2 perception radius and the edges of
    # the navigation area; without the corridor rule of §4 it may pass through the inlet corridor.
    def unload(self) -> None:
        """s3 -> s4: in the unload area the item is dropped and counted (``model.collect``); a
        robot whose grip missed has none."""
        self._go(State.RETURN)
        if self.item is not None:
            self.model.collect(self.item)
        self.item = None

    # -- §2.4 s4: the robot enters the working area moving along the inlet corridor ---------------------
    # Pulled to the waypoint I at the corridor's end in the working area (Eq. 8); only s4 may always
    # use the corridor (``World.portals``).
    def rejoin(self) -> None:
        """s4 -> s1: back in the working area."""
        self._go(State.COVER)

    # -- beyond the paper: failures ---------------------------------------------------------------
    # A robot may fail (``model.failures`` draws when): it halts in its own state, never moving nor
    # engaging; with failure_mode "remove" it is also taken off the ceiling (the others no longer
    # see it). Once repaired it goes on from where it is.
    def fail(self) -> None:
        """-> failed. An engaged item stays on the belt for another robot; a carried one falls
        and is lost (``model.drop``). (The closed loop also calls it for a robot the controller
        lost track of, and the controller for one it forgets.)"""
        if self.item is None:  # (closed loop: it engaged an item the world had lost, or its
            pass  # grip missed)
        elif self.state is State.ENGAGE:
            self.item.n_engaged -= 1
        elif self.state is State.UNLOAD:
            self.model.drop(self.item)
        self.item = None
        self._go(State.FAILED)

    def resume(self, state: State | None = None) -> None:
        """failed -> s1 if wholly in the working area (``footprint_inside``, as s4 -> s1), else
        s4: it goes back to the working area through the corridor. ``state``: the one the
        controller chose (the closed loop: a robot tracked again starts in it)."""
        if state is not None:
            self._go(state)
            return
        wa = self.cell.rects[Area.WA]
        inside = self.area is Area.WA and footprint_inside(self.x, self.y, wa.x0, wa.x1, wa.y0,
                                                           wa.y1, self.model.contact_radius)
        self._go(State.COVER if inside else State.RETURN)

    # -- read-outs ------------------------------------------------------------------------------------
    @property
    def state_name(self) -> str:
        return self.state.label
