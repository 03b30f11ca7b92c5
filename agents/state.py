"""The robots' state machine (Fig. 2c): its four states, the areas of Fig. 2a a robot can be in,
its transitions, and the guards that both paths check.

``Robot.step`` (``agents/robot.py``) runs the machine. Whether a robot has a decision to make this
step (``has_decision``) and whether it may engage an item (``may_engage``) are stated here once, as
``@compilable`` functions: the robot checks them, and the fast path's kernel (``model/kernels.py``)
calls the same functions for the whole fleet to know which robots to wake.
"""

from enum import IntEnum

from agents.compilable import compilable


class State(IntEnum):
    """FSM states of §2.1-2.4. The value is the paper's index (s1..s4)."""

    COVER = 1  #: s1, §2.1: spread uniformly over the working area
    ENGAGE = 2  #: s2, §2.2: move to intercept one engaged item
    UNLOAD = 3  #: s3, §2.3: carry the picked item to the unload area
    RETURN = 4  #: s4, §2.4: go back to the working area through the inlet corridor
    #: beyond the paper: out of order; never moves, never engages (``model.failures``)
    FAILED = 5

    @property
    def label(self) -> str:
        return "failed" if self is State.FAILED else f"s{self.value}"


#: the paper's four states (Fig. 2c): the ones with forces, walls and transitions of §2
FSM_STATES = (State.COVER, State.ENGAGE, State.UNLOAD, State.RETURN)


class Area(IntEnum):
    """Areas of Fig. 2a. A robot is always in WA, UA or IC; items start in ARRIVAL."""

    WA = 0  #: working area (on the belt, under the navigation surface)
    UA = 1  #: unload area
    IC = 2  #: inlet corridor
    ARRIVAL = 3  #: items arrival area (on the belt, not navigable)


#: the areas a robot can be in (the navigation area NA of §2.3)
ROBOT_AREAS = (Area.WA, Area.UA, Area.IC)

#: The transitions of Fig. 2c; no other transition ever happens.
TRANSITIONS = frozenset({
    (State.COVER, State.ENGAGE),
    (State.ENGAGE, State.COVER),
    (State.ENGAGE, State.UNLOAD),
    (State.UNLOAD, State.RETURN),
    (State.RETURN, State.COVER),
})

#: Beyond the paper: a robot of any state may fail; once repaired it goes on in s1 if it
#: is in the working area, else in s4 (back to the working area through the corridor).
FAILURE_TRANSITIONS = frozenset({(s, State.FAILED) for s in FSM_STATES}
                                | {(State.FAILED, State.COVER), (State.FAILED, State.RETURN)})
#: every change of state a robot may make: the paper's and the failures'
ALLOWED_TRANSITIONS = TRANSITIONS | FAILURE_TRANSITIONS


@compilable
def may_engage(distance, item_y, robot_y, r_ea):
    """s1 -> s2, condition 1 of §2.2: the item is inside the engaging area (within r_ea of the
    robot's centre). Only an item still below the robot counts: one above it would make the
    s2 -> s1 release of §2.2 fire at once (our reading, ``docs/model.md``). Condition 2 (fewer
    than n_eng_max robots engage it) is the item's count, checked by ``Robot.choose_item``."""
    return distance <= r_ea and item_y < robot_y


@compilable
def may_choose(n_engaged, n_eng_max):
    """s1 -> s2, condition 2 of §2.2: fewer than n_eng_max robots engage the item already."""
    return n_engaged < n_eng_max


@compilable
def may_grasp(distance, grasp_radius):
    """s2 -> s3 (§2.2): the engaged item is inside the grasping area."""
    return distance <= grasp_radius


@compilable
def must_release(item_y, robot_y):
    """s2 -> s1 (§2.2): the item passed above the robot (y_m > y_i) before it was intercepted."""
    return item_y > robot_y


@compilable
def has_decision(state, area, sees_item, arrived):
    """Whether a robot's step can make a transition of Fig. 2c this step:

    * s1 -> s2 needs an item it may engage (``sees_item``: ``may_engage`` holds for one, §2.2);
    * s2 always has one to check: grasp (s2 -> s3) or release (s2 -> s1), §2.2;
    * s3 -> s4 fires once the robot has reached the unload area (§2.3);
    * s4 -> s1 fires once it is back in the working area (§2.4).

    ``arrived``: the robot is wholly in its area (``forces.footprint_inside``): with soft
    footprints its centre is; under rigid contact its whole footprint is, so that the walls of its
    new state (the unload area's side is a wall to s4, the corridor's mouth to s1) never cut it.

    A failed robot (beyond the paper) has none: it never engages, nor moves on.
    """
    if state == State.FAILED:
        return False
    if state == State.COVER:
        return sees_item
    if state == State.ENGAGE:
        return True
    if state == State.UNLOAD:
        return area == Area.UA and arrived
    return area == Area.WA and arrived


@compilable
def makes_transition(state, free_item, grasps, releases):
    """Whether a robot that ``has_decision`` makes its transition this step, from what the frame
    shows it (``StateMachine.step`` does it): s1 if one of the items it may engage is free
    (``may_choose``), s2 if it may grasp its item or must release it, s3 and s4 always (they
    have arrived). The compiled fast path asks this to know which steps leave every robot's
    state as it was (``kernels.quiet_step``)."""
    if state == State.COVER:
        return free_item
    if state == State.ENGAGE:
        return grasps or releases
    return state != State.FAILED
