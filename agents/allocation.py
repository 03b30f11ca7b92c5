"""Which item a free robot engages: the paper's local rule, or a central allocator (beyond the paper).

The paper's robots choose for themselves (§2.2): an s1 robot engages the nearest item within r_ea
below it that fewer than n_eng_max robots engage (``Robot.choose_item``). Its fleet is tracked by
a central vision system, so a central allocator is a realistic alternative, and a line engineer
asks whether one would save robots. Parameter ``policy``:

* ``"paper"``: the local rule of §2.2 (nothing here is used);
* ``"greedy"``: each step the free robots take items in order of earliest intercept: the pair of
  free robot and free item with the smallest intercept time is matched, then the next among the
  rest, and so on (one robot per item);
* ``"assignment"``: each step, the assignment of free robots to free items that matches as many
  as can be intercepted and, among those, minimises the sum of the intercept times
  (``scipy.optimize.linear_sum_assignment``).

Only the choice of item changes. The forces, states and transitions of §2 stay as they are: the
chosen robot goes s1 -> s2 with that item, moves under Eq. 6, grasps (s2 -> s3) or releases
(s2 -> s1) by the paper's conditions. So an engaged robot is never re-assigned: Fig. 2c has no
s2 -> s2 transition, and a release followed by a new engagement would be two transitions in one
step. The allocation is re-solved every step among the robots still free (s1) and the items no
robot engages, so whatever changed (an item arrived, a robot came back, robots moved) counts.

What the central policies see: every item on the robot's belt below it (the camera sees the
whole belt, the arrival area too; r_ea and n_eng_max are the local rule's and do not apply). An
item above a robot is never given to it: the paper's release (the item passed above the robot)
would fire at once.

The intercept time is that of the paper's s2 motion, not of a straight pursuit. Under Eq. 5 an
engaged robot is pulled across the belt (along x) only; at the constant speed v_c of Eq. 4 it
reaches the item's lane and waits there while the item comes up at belt speed; it grasps once
the item is within the grasping radius. ``intercept_time`` is the earliest time this happens,
repulsions aside.
"""

from __future__ import annotations

import math

import numpy as np

from agents.compilable import compilable

#: the policies of parameter ``policy``; the first is the paper's
POLICIES = ("paper", "greedy", "assignment")
#: an intercept that cannot happen (the item would pass the robot first)
NEVER = math.inf


@compilable
def intercept_time(dx, gap, v_c, v_b, grasp):
    """Earliest time (s) at which a free robot, moving across the belt at v_c towards the lane of
    an item (Eq. 5 pulls along x only; Eq. 4: constant speed), has the item within ``grasp`` of
    its centre, the item coming up the belt at v_b; ``NEVER`` if the item passes it first.

    ``dx``: |x_item - x_robot|; ``gap``: y_robot - y_item (> 0: the item is below the robot).
    The robot's offset across the belt is e(t) = max(dx - v_c t, 0) and the item's distance
    below it h(t) = gap - v_b t; the grasp needs e^2 + h^2 <= grasp^2.

    * While it still moves (t <= dx / v_c): (dx - v_c t)^2 + (gap - v_b t)^2 = grasp^2, whose
      smaller root, if it lies in that interval, is the answer.
    * Else it waits in the lane: t = max(dx / v_c, (gap - grasp) / v_b), if the item is not yet
      more than ``grasp`` above it then (t <= (gap + grasp) / v_b).
    """
    if gap <= 0.0:
        return NEVER  # above the robot (or level with it): the release of §2.2 would fire
    if dx * dx + gap * gap <= grasp * grasp:
        return 0.0
    t_lane = dx / v_c
    a = v_c * v_c + v_b * v_b
    b = -2.0 * (dx * v_c + gap * v_b)
    c = dx * dx + gap * gap - grasp * grasp
    disc = b * b - 4.0 * a * c
    if disc >= 0.0:
        t = (-b - math.sqrt(disc)) / (2.0 * a)
        if 0.0 <= t <= t_lane:
            return t
    t = max(t_lane, (gap - grasp) / v_b)
    if t * v_b <= gap + grasp:
        return t
    return NEVER


@compilable
def intercept_costs(rxy, rbelt, ixy, ibelt, v_c, v_b, grasp):
    """The intercept time of every free robot (rows: positions ``rxy``, belts ``rbelt``) for
    every free item (columns); ``NEVER`` for an item on another belt or one it cannot catch."""
    cost = np.full((rxy.shape[0], ixy.shape[0]), NEVER)
    for i in range(rxy.shape[0]):
        for j in range(ixy.shape[0]):
            if rbelt[i] == ibelt[j]:
                cost[i, j] = intercept_time(abs(ixy[j, 0] - rxy[i, 0]), rxy[i, 1] - ixy[j, 1],
                                            v_c, v_b, grasp)
    return cost


@compilable
def greedy_pairs(cost, robot_of, item_of):
    """Greedy matching on ``cost`` (rows: free robots, columns: free items; ``NEVER``: cannot):
    repeatedly the smallest finite entry whose row and column are both unused (ties: the first in
    row-major order), until none is left. Writes the matched column of each row into
    ``item_of`` (-1: none) and the row of each column into ``robot_of``; returns the count."""
    n_rows, n_cols = cost.shape
    for i in range(n_rows):
        item_of[i] = -1
    for j in range(n_cols):
        robot_of[j] = -1
    matched = 0
    while True:
        best = NEVER
        bi = -1
        bj = -1
        for i in range(n_rows):
            if item_of[i] >= 0:
                continue
            for j in range(n_cols):
                if robot_of[j] < 0 and cost[i, j] < best:
                    best = cost[i, j]
                    bi = i
                    bj = j
        if bi < 0:
            return matched
        item_of[bi] = bj
        robot_of[bj] = bi
        matched += 1


def assignment_pairs(cost: np.ndarray) -> np.ndarray:
    """The optimal assignment on ``cost`` (as ``greedy_pairs``): the most pairs with a finite
    cost and, among those, the least total cost. Returns the column of each row (-1: none).

    ``linear_sum_assignment`` needs a finite matrix: an impossible pair costs more than all
    possible ones together (so the most pairs come first) and is dropped afterwards."""
    from scipy.optimize import linear_sum_assignment

    item_of = np.full(cost.shape[0], -1, dtype=np.int64)
    finite = np.isfinite(cost)
    if not finite.any():
        return item_of
    big = 1.0 + cost.shape[0] * float(cost[finite].max(initial=0.0)) * 2.0 + 1e6
    rows, cols = linear_sum_assignment(np.where(finite, cost, big))
    keep = finite[rows, cols]
    item_of[rows[keep]] = cols[keep]
    return item_of


def choose(policy: str, cost: np.ndarray, greedy=greedy_pairs) -> np.ndarray:
    """The column (item) each row (free robot) of ``cost`` engages under ``policy`` (-1: none);
    ``greedy``: the greedy matcher (the fast path passes its compiled ``greedy_pairs``)."""
    if policy == "greedy":
        item_of = np.empty(cost.shape[0], dtype=np.int64)
        greedy(cost, np.empty(cost.shape[1], dtype=np.int64), item_of)
        return item_of
    if policy == "assignment":
        return assignment_pairs(cost)
    raise ValueError(f"policy {policy!r}: no central allocation (allowed: greedy, assignment)")


def allocate(policy: str, robot_xy, robot_belt, item_xy, item_belt, v_c: float, v_b: float,
             grasp: float) -> np.ndarray:
    """The item (column of ``item_xy``) each free robot (row of ``robot_xy``) engages this step
    under ``policy`` (-1: none): the reference path's call (the fast path compiles the same
    functions, ``model/kernels.py``)."""
    return choose(policy, intercept_costs(robot_xy, robot_belt, item_xy, item_belt, v_c, v_b, grasp))
