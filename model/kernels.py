"""The fast path: what is the same for every robot in a step, computed once for the whole fleet.

Each step the model asks the fleet a few questions, each answered by one compiled call:

* ``perceive``: the vision frame: the items each robot ``may_engage`` (nearest first, §2.2), and
  which robots ``has_decision`` this step (the others' ``Robot.step`` would do nothing);
* ``awake_in_order``: those robots in the order Mesa's ``shuffle_do`` would call the fleet
  (``mesa_adapter.ShuffleOrder``);
* ``move``: each robot's next position under the forces of its state (``forces.neighbour_forces``
  and ``forces.motion``: Eq. 1-8 and Eq. 4), and the rows whose move leaves their area (the model
  then calls ``World.confine``);
* ``pairs``: how many robot pairs' footprints intersect, and how many touch;
* ``crowding``: how fast the fleet moved against what Eq. 4 commanded (stalls);
* ``coverage``: how much of the working area the s1 robots' perception discs cover (§2.1);
* ``quiet_step``: a whole step in which Python has nothing to decide (the belt, ``perceive``,
  the order's words, ``move``, the carried items, ``crowding`` and ``pairs`` in one call), or
  nothing at all if some robot ``makes_transition`` or an item is lost;
* ``allocate``: under a central policy (beyond the paper), the item each free robot engages
  (``agents/allocation.py``);
* ``contact_filter``: in the closed loop, under rigid contact, what the robots achieve of the
  velocities a controller commanded.

No equation and no guard is written here. The loops call the very functions of ``agents/`` that
the reference path calls (``@compilable``), which numba compiles into them (``model/compiling.py``),
so both paths give the same run bit for bit (``tests/test_reference.py``). Without numba, or with
``NUMBA_DISABLE_JIT=1``, the same loops run as plain Python: the same results, much slower.

Neighbour search: all pairs below ``GRID_FROM`` robots, from there a uniform ``Grid`` of cells as
wide as the largest interaction radius. A robot's neighbours are visited in ascending order either
way, so the switch changes no bit (``docs/performance.md`` has the crossover).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from agents.allocation import choose, greedy_pairs, intercept_costs
from agents.forces import (
    CONTACT_SLACK,
    TOUCH_MARGIN,
    Motion,
    achieve,
    add_wall_limits,
    beyond,
    closest_feasible,
    command,
    contact_limits,
    distance,
    footprint_inside,
    heading_error,
    neighbour_forces,
    push_from,
    robot_limits,
    stays,
    steps_aside,
    turned,
    unseen,
    within_limits,
    yields,
)
from agents.state import (
    FSM_STATES,
    ROBOT_AREAS,
    Area,
    State,
    has_decision,
    makes_transition,
    may_choose,
    may_engage,
    may_grasp,
    must_release,
)
from model.compiling import CACHE as _CACHE  # noqa: F401  (the architecture test reads it here)
from model.compiling import (
    compiled,
    inline,
    numba,  # noqa: F401  (None without numba; the benchmarks report it)
)
from model.mesa_adapter import ShuffleOrder, shuffled_awake
from model.world import combo_index

N_STATES = len(FSM_STATES)

#: a robot-step achieving under this share of its commanded speed is *stalled*
STALLED_BELOW = 0.1
#: footprints closer than a diameter by more than this overlap (rounding of the contact limits
#: aside, ``forces.CONTACT_SLACK``); within a diameter plus ``TOUCH_MARGIN`` of one they touch
CONTACT_TOLERANCE = 1e-9

#: fleet size from which neighbour search uses a cell grid instead of all pairs: near where it
#: starts paying off (``benchmarks/performance.py``, docs/performance.md)
GRID_FROM = 250


class Grid(NamedTuple):
    """The cells of neighbour search over the floor (``enabled`` False: all pairs)."""

    enabled: bool
    cell: float  #: the width of a cell
    x0: float  #: the floor's lower left corner
    y0: float
    nx: int  #: cells across
    ny: int  #: cells up


# -- helpers --------------------------------------------------------------------------------------
@inline
def buckets(keys, n_buckets):
    """Counting sort: the indices with key b are members[start[b]:start[b + 1]], ascending."""
    start = np.zeros(n_buckets + 1, dtype=np.int64)
    for k in range(keys.shape[0]):
        start[keys[k] + 1] += 1
    for b in range(n_buckets):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    members = np.empty(keys.shape[0], dtype=np.int64)
    for k in range(keys.shape[0]):
        members[fill[keys[k]]] = k
        fill[keys[k]] += 1
    return start, members


@inline
def grid_cells(P, g):
    """Cell of each robot and the robots of each cell (ascending), in the ``Grid`` g."""
    n = P.shape[0]
    cid = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx = min(max(int((P[i, 0] - g.x0) / g.cell), 0), g.nx - 1)
        cy = min(max(int((P[i, 1] - g.y0) / g.cell), 0), g.ny - 1)
        cid[i] = cy * g.nx + cx
    start, members = buckets(cid, g.nx * g.ny)
    return cid, start, members


@inline
def candidates(c, start, members, g, buf):
    """The robots in the 3 x 3 cells around cell c (a robot's own), ascending, into buf; returns
    how many. (The three cells of a row are consecutive in ``members``: one range each.)"""
    cx, cy = c % g.nx, c // g.nx
    x0, x1 = max(cx - 1, 0), min(cx + 1, g.nx - 1)
    m = 0
    for yy in range(max(cy - 1, 0), min(cy + 2, g.ny)):
        row = yy * g.nx
        for q in range(start[row + x0], start[row + x1 + 1]):
            buf[m] = members[q]
            m += 1
    for q in range(1, m):  # insertion sort: a few runs, each ascending already
        j = buf[q]
        p = q
        while p > 0 and buf[p - 1] > j:
            buf[p] = buf[p - 1]
            p -= 1
        buf[p] = j
    return m


@inline
def neighbour_search(P, g):
    """(cid, start, members, buf): the cells of the ``Grid`` g (``members``: the robots cell by
    cell), and a buffer for ``candidates``; without the grid the candidates of every robot are
    buf = 0..n-1 itself, and so is ``members``."""
    buf = np.arange(P.shape[0])
    if g.enabled:
        cid, start, members = grid_cells(P, g)
        return cid, start, members, buf
    return buf, buf, buf, buf


# -- the kernels ----------------------------------------------------------------------------------
@compiled
def perceive(rxy, rbelt, ixy, ibelt, n_belts, r_ea, states, areas, bounds, radius):
    """(start, cols, awake): the columns of the items robot i may engage, nearest first (ties by
    column), are cols[start[i]:start[i + 1]]; awake[i] tells whether it has a decision (a
    footprint of ``radius`` wholly in its area: ``bounds[belt, area]``)."""
    n = rxy.shape[0]
    bstart, bitems = buckets(ibelt, n_belts)  # the items of each belt, in column order
    start = np.zeros(n + 1, dtype=np.int64)
    cols = np.empty(16, dtype=np.int64)
    dists = np.empty(16)
    awake = np.zeros(n, dtype=np.bool_)
    count = 0
    for i in range(n):
        b = rbelt[i]
        first = count
        for q in range(bstart[b], bstart[b + 1]):
            k = bitems[q]
            d = distance(rxy[i, 0], rxy[i, 1], ixy[k, 0], ixy[k, 1])
            if may_engage(d, ixy[k, 1], rxy[i, 1], r_ea):
                if count == cols.shape[0]:
                    cols = np.concatenate((cols, np.empty(count, dtype=np.int64)))
                    dists = np.concatenate((dists, np.empty(count)))
                p = count  # insertion: nearest first, ties by column (k ascending within a belt)
                while p > first and (dists[p - 1] > d or (dists[p - 1] == d and cols[p - 1] > k)):
                    cols[p] = cols[p - 1]
                    dists[p] = dists[p - 1]
                    p -= 1
                cols[p] = k
                dists[p] = d
                count += 1
        start[i + 1] = count
        a = areas[i]
        arrived = footprint_inside(rxy[i, 0], rxy[i, 1], bounds[b, a, 0], bounds[b, a, 1],
                                   bounds[b, a, 2], bounds[b, a, 3], radius)
        awake[i] = has_decision(states[i], a, count > first, arrived)
    return start, cols[:count].copy(), awake


@inline
def area_box(bounds, b, a):
    """(x0, x1, y0, y1) of area a of belt b, as numbers (a tuple: no array view)."""
    return bounds[b, a, 0], bounds[b, a, 1], bounds[b, a, 2], bounds[b, a, 3]


@inline
def step_at(i, x, y, vx, vy, dt, box, new, vel):
    """Robot i, at (x, y), moves one step at (vx, vy): its velocity into ``vel``, its next
    position into ``new``; returns whether that leaves its area's rectangle ``box``
    (x0, x1, y0, y1)."""
    nx = x + vx * dt
    ny = y + vy * dt
    vel[i, 0] = vx
    vel[i, 1] = vy
    new[i, 0] = nx
    new[i, 1] = ny
    return not (box[0] <= nx <= box[1] and box[2] <= ny <= box[3])


@inline
def yield_to_pushes(P, states, areas, belts, obstacles, obstacle_start, shaped, bounds, k, g,
                    failed_taken_off, cid, start, members, buf, limits, excess, new, vel, leaves):
    """Compliant contact, after every robot's move of this step is known (``move``): each robot
    pushed by its touching neighbours (``forces.push_from``, from their ``excess``: commanded
    minus achieved displacement) moves as far as its contact limits allow (``forces.yields``)."""
    touch = k.footprint * (1.0 + TOUCH_MARGIN)
    m = P.shape[0]
    cell = -1
    for q in range(P.shape[0]):
        i = members[q]
        x, y, s = P[i, 0], P[i, 1], states[i]
        if stays(s):
            continue
        if g.enabled and cid[i] != cell:
            cell = cid[i]
            m = candidates(cell, start, members, g, buf)
        px, py = push_from(x, y, excess[i, 0], excess[i, 1], P, excess, buf, m, states, touch,
                           k.compliance)
        if px == 0.0 and py == 0.0:
            continue
        b, a = belts[i], areas[i]
        o = b * N_STATES + s - 1
        n_limits = contact_limits(x, y, P, buf, m, states, failed_taken_off, k,
                                  obstacles[obstacle_start[o]:obstacle_start[o + 1]], limits,
                                  shaped)
        ux, uy = yields(vel[i, 0] * k.dt, vel[i, 1] * k.dt, px, py, k, limits, n_limits)
        leaves[i] = step_at(i, x, y, ux / k.dt, uy / k.dt, k.dt, area_box(bounds, b, a), new, vel)


@compiled
def move(P, states, areas, belts, target_x, heading, step, stall_run, walls, wall_start,
         obstacles, obstacle_start, shaped, bounds, goals, radii, motion_k, grid, failed_taken_off,
         new, vel, commanded, outside):
    """Each robot's velocity (``forces.neighbour_forces`` over the robots around it, in ascending
    order, then ``forces.motion``) into ``vel``, its next position (one step at that velocity)
    into ``new``, its commanded speed into ``commanded``, and the rows whose new position leaves
    their area into ``outside``; returns how many rows left. (Output arrays given, not returned:
    numba boxes each returned array through a Python call.) A robot that ``stays`` keeps its
    place. ``heading``: each robot's heading error (``forces.heading_error``), updated for the
    step numbered ``step``; ``stall_run``: each robot's stall so far, in steps
    (``forces.steps_aside``)."""
    k = Motion(*motion_k)
    g = Grid(*grid)
    reach = k.v_c * k.dt
    limits = np.empty((P.shape[0] + obstacles.shape[0] if k.footprint > 0.0 else 0, 3))
    leaves = np.empty(P.shape[0], dtype=np.bool_)
    compliant = k.compliance > 0.0
    excess = np.zeros((P.shape[0] if compliant else 0, 2))
    cid, start, members, buf = neighbour_search(P, g)
    # the robots cell by cell: those of a cell share their candidates, found once (each robot's
    # move depends on the frame alone, not on the order in which the robots are moved)
    m = P.shape[0]
    cell = -1
    for q in range(P.shape[0]):
        i = members[q]
        x, y, s, b, a = P[i, 0], P[i, 1], states[i], belts[i], areas[i]
        leaves[i] = False
        if stays(s):
            new[i, 0] = x
            new[i, 1] = y
            vel[i, 0] = 0.0
            vel[i, 1] = 0.0
            commanded[i] = 0.0
            continue
        if g.enabled and cid[i] != cell:
            cell = cid[i]
            m = candidates(cell, start, members, g, buf)
        push_x, push_y, n_limits = neighbour_forces(x, y, P, buf, m, states, failed_taken_off,
                                                    radii[s, 0], k.footprint, reach, limits)
        c = combo_index(b, s, a)
        goal = (goals[b, 0], goals[b, 1], goals[b, 2], goals[b, 3])  # (a tuple: no array view)
        o = b * N_STATES + s - 1
        e = heading_error(heading[i], step, i, k)
        heading[i] = e
        cvx, cvy, speed = command(s, x, y, push_x, push_y, walls[wall_start[c]:wall_start[c + 1]],
                                  radii[s, 1], target_x[i], goal, k, e, steps_aside(stall_run[i], k),
                                  shaped)
        vx, vy = achieve(cvx, cvy, x, y, k, obstacles[obstacle_start[o]:obstacle_start[o + 1]],
                         limits, n_limits, shaped)
        if compliant:
            excess[i, 0] = (cvx - vx) * k.dt
            excess[i, 1] = (cvy - vy) * k.dt
        commanded[i] = speed
        leaves[i] = step_at(i, x, y, vx, vy, k.dt, area_box(bounds, b, a), new, vel)
    if compliant:
        yield_to_pushes(P, states, areas, belts, obstacles, obstacle_start, shaped, bounds, k, g,
                        failed_taken_off, cid, start, members, buf, limits, excess, new, vel, leaves)
    n_out = 0
    for i in range(P.shape[0]):  # (in ascending order)
        if leaves[i]:
            outside[n_out] = i
            n_out += 1
    return n_out


#: what ``quiet_step`` did: nothing (the step needs Python: an item is lost or a robot makes a
#: transition), the whole step, or all but keeping the robots that left their area in the areas
#: their state allows (``World.confine``, Python's); and (``quiet_steps``) nothing, because
#: something Python handles is due by the step's time
NEEDS_PYTHON, DONE, CONFINE, DUE = 0, 1, 2, 3


@inline
def quiet_step(pos, n, shift, top, belt_rows, item_belt, item_ids, item_engaged, carried_rows,
               carrier_rows, n_eng_max, target_item, grasp_radius, n_belts, r_ea, states, areas,
               belts, target_x, heading, step, bounds, radius, words, at, order, walls, wall_start,
               obstacles, obstacle_start, shaped, goals, radii, motion_k, grid, failed_taken_off,
               footprint, touch, dt, stall_run, frame_xy, new, vel, commanded, outside):
    """A step in which Python has nothing to decide, in one call: the belt moves ``shift`` up
    (every item row of ``pos``: carried items are put back on their robots after the move), the
    vision frame (``perceive``) into ``frame_xy``, the robots' order drawn as ``shuffle_do``
    draws it (``shuffled_awake``), the fleet's move (``move``), the carried items on their
    robots, the crowding counts (``crowding``) and the pairs (``pairs``). The step is quiet if
    the oldest item on the belt stays below ``top`` and no robot ``makes_transition``: then
    skipping every robot's ``step`` changes nothing, since each would do nothing. If it is not,
    nothing is changed and the step is Python's (the model's ``step``, as the reference).

    Returns (what, next word, rows outside, ratio sum, moving, stalled, longest stall,
    overlapping, touching); ``outside[:rows outside]`` with ``CONFINE``."""
    k_items = belt_rows.shape[0]
    item_xy = np.empty((k_items, 2))
    for q in range(k_items):
        item_xy[q, 0] = pos[belt_rows[q], 0]
        item_xy[q, 1] = pos[belt_rows[q], 1] + shift
    if k_items > 0 and item_xy[0, 1] > top:  # (the oldest item is the highest: it is lost)
        return NEEDS_PYTHON, at, 0, 0.0, 0, 0, 0, 0, 0
    for i in range(n):
        frame_xy[i, 0] = pos[i, 0]
        frame_xy[i, 1] = pos[i, 1]
    start, cols, awake = perceive(frame_xy, belts, item_xy, item_belt, n_belts, r_ea, states,
                                  areas, bounds, radius)
    for i in range(n):
        if not awake[i]:
            continue
        free = grasps = releases = False
        if states[i] == State.COVER:  # (s1: one of its items may be chosen)
            for q in range(start[i], start[i + 1]):
                free = free or may_choose(item_engaged[cols[q]], n_eng_max)
        elif states[i] == State.ENGAGE:  # (s2: its item, if still on the belt)
            found = -1
            for q in range(k_items):
                if item_ids[q] == target_item[i]:
                    found = q
                    break
            grasps = releases = found < 0  # (an item no longer on the belt is released)
            if found >= 0:
                d = distance(frame_xy[i, 0], frame_xy[i, 1], item_xy[found, 0], item_xy[found, 1])
                grasps = may_grasp(d, grasp_radius)
                releases = must_release(item_xy[found, 1], frame_xy[i, 1])
        if makes_transition(states[i], free, grasps, releases):
            return NEEDS_PYTHON, at, 0, 0.0, 0, 0, 0, 0, 0
    count, following = shuffled_awake(words, at, awake, order)
    if following < 0:  # (the words ran out: Python draws more)
        return NEEDS_PYTHON, at, 0, 0.0, 0, 0, 0, 0, 0
    for r in range(n, pos.shape[0]):
        pos[r, 1] += shift
    n_out = move(frame_xy, states, areas, belts, target_x, heading, step, stall_run, walls,
                 wall_start, obstacles, obstacle_start, shaped, bounds, goals, radii, motion_k,
                 grid, failed_taken_off, new, vel, commanded, outside)
    if n_out > 0:
        return CONFINE, following, n_out, 0.0, 0, 0, 0, 0, 0
    for i in range(n):
        pos[i, 0] = new[i, 0]
        pos[i, 1] = new[i, 1]
    for q in range(carried_rows.shape[0]):
        pos[carried_rows[q], 0] = pos[carrier_rows[q], 0]
        pos[carried_rows[q], 1] = pos[carrier_rows[q], 1]
    ratio_sum, moving, stalled, longest = crowding(frame_xy, new, commanded, dt, stall_run)
    over, touching = pairs(pos[:n], states, footprint, touch, grid, failed_taken_off)
    return DONE, following, 0, ratio_sum, moving, stalled, longest, over, touching


@compiled
def quiet_steps(first, limit, per_second, next_due, ratio_total, pos, n, shift, top, belt_rows,
                item_belt, item_ids, item_engaged, carried_rows, carrier_rows, n_eng_max,
                target_item, grasp_radius, n_belts, r_ea, states, areas, belts, target_x, heading,
                bounds, radius, words, at, order, walls, wall_start, obstacles, obstacle_start,
                shaped, goals, radii, motion_k, grid, failed_taken_off, footprint, touch, dt,
                stall_run, frame_xy, new, vel, commanded, outside):
    """Steps ``first``, ``first`` + 1, ... (at most ``limit`` of them) while each is a
    ``quiet_step`` and nothing Python handles is due by its time (step / ``per_second`` s) at
    ``next_due`` s (an arrival, a failure, a repair). The items and the engagements do not change
    in a quiet step, so one frame of the belt serves every step of the run.

    Returns (what of the step that ended the run: ``DONE`` if ``limit`` steps were done, else
    ``DUE`` or ``NEEDS_PYTHON`` (nothing of it done) or ``CONFINE`` (done but for
    ``World.confine``); steps
    done; next word; rows outside; ``ratio_total`` plus each step's ratio sum, in step order (as
    Python adds them); over the steps done: robot-steps moving, robot-steps stalled, robots
    stalled in the last step, longest stall, overlapping pairs summed, touching pairs summed,
    their maxima, and their counts in the last step)."""
    done = 0
    what = DONE
    n_out = 0
    moving = stalled = stalled_last = longest = 0
    over_sum = touch_sum = over_max = touch_max = over_last = touch_last = 0
    while done < limit:
        if next_due <= (first + done) / per_second + 1e-12:  # (``Conveyor.arrival_due``, ...)
            what = DUE
            break
        what, following, n_out, ratio, mv, st, lg, over, touching = quiet_step(
            pos, n, shift, top, belt_rows, item_belt, item_ids, item_engaged, carried_rows,
            carrier_rows, n_eng_max, target_item, grasp_radius, n_belts, r_ea, states, areas,
            belts, target_x, heading, first + done, bounds, radius, words, at, order, walls,
            wall_start, obstacles, obstacle_start, shaped, goals, radii, motion_k, grid,
            failed_taken_off, footprint, touch, dt, stall_run, frame_xy, new, vel, commanded,
            outside)
        at = following
        if what != DONE:
            break
        done += 1
        ratio_total += ratio
        moving += mv
        stalled += st
        stalled_last = st
        longest = max(longest, lg)
        over_sum += over
        touch_sum += touching
        over_max = max(over_max, over)
        touch_max = max(touch_max, touching)
        over_last = over
        touch_last = touching
    return (what, done, at, n_out, ratio_total, moving, stalled, stalled_last, longest, over_sum,
            touch_sum, over_max, touch_max, over_last, touch_last)


@compiled
def actuate(V, states, heading, step, motion_k):
    """Actuation noise on velocities commanded from outside (the closed loop), in place: each
    robot that moves drives its ``V`` turned by its heading error of step ``step``
    (``forces.heading_error``, updated in ``heading``; ``forces.turned``), as ``move`` turns its
    own command. Row i's error depends on the run's noise key, the step and i alone."""
    k = Motion(*motion_k)
    for i in range(V.shape[0]):
        if stays(states[i]):
            continue
        e = heading_error(heading[i], step, i, k)
        heading[i] = e
        V[i, 0], V[i, 1] = turned(V[i, 0], V[i, 1], e)


@compiled
def contact_filter(P, V, region_state, belts, obstacles, obstacle_start, shaped, motion_k, grid,
                   out):
    """Under rigid contact, the velocities robots at ``P`` achieve when commanded ``V`` from
    outside (the closed loop: a controller's commands, computed from a camera's frame) into
    ``out``: each the closest to its command that keeps its footprint clear of the others and of
    the walls of the region of ``region_state`` (the limits of ``forces.motion``, from the true
    positions). A command that keeps clear is achieved as it is, bit for bit."""
    k = Motion(*motion_k)
    g = Grid(*grid)
    reach = k.v_c * k.dt
    slack = CONTACT_SLACK * k.footprint
    limits = np.empty((P.shape[0] + obstacles.shape[0], 3))
    cid, start, members, buf = neighbour_search(P, g)
    m = P.shape[0]
    for i in range(P.shape[0]):
        vx, vy = V[i, 0], V[i, 1]
        out[i, 0] = vx
        out[i, 1] = vy
        if vx == 0.0 and vy == 0.0:  # standing still always keeps clear
            continue
        if g.enabled:
            m = candidates(cid[i], start, members, g, buf)
        n_limits = robot_limits(P[i, 0], P[i, 1], P, buf, m, region_state, False, k.footprint,
                                reach, limits)  # (every robot blocks: none is unseen)
        o = belts[i] * N_STATES + region_state[i] - 1
        n_limits = add_wall_limits(limits, n_limits, P[i, 0], P[i, 1], obstacles,
                                   obstacle_start[o], obstacle_start[o + 1], k.footprint / 2.0,
                                   reach, shaped)
        ux = vx * k.dt
        uy = vy * k.dt
        if not within_limits(ux, uy, limits, n_limits, slack):
            ux, uy = closest_feasible(ux, uy, limits, n_limits, slack)
            out[i, 0] = ux / k.dt
            out[i, 1] = uy / k.dt


@inline
def pair_counts(P, i, j, footprint, touch):
    """(overlapping, touching) of robots i and j, each 0 or 1: closer than a footprint diameter
    (beyond ``CONTACT_TOLERANCE``), closer than ``touch``. The same either way round."""
    if beyond(P[j, 0] - P[i, 0], P[j, 1] - P[i, 1], touch):
        return 0, 0  # (farther than touching: in neither count)
    d = distance(P[i, 0], P[i, 1], P[j, 0], P[j, 1])
    return int(d < footprint - CONTACT_TOLERANCE), int(d < touch)


#: the cells after a cell, (dx, dy), that ``pairs`` pairs it with: with the cell itself and the
#: same four seen from the other side, the 3 x 3 cells around it
FORWARD_CELLS = ((1, 0), (-1, 1), (0, 1), (1, 1))


@compiled
def pairs(P, states, footprint, touch, grid, failed_taken_off):
    """(overlapping, touching): how many robot pairs are closer than one footprint diameter, and
    closer than ``touch`` (a diameter and a little: footprints in contact); robots no one sees
    (``forces.unseen``) are in no pair. With the grid, each pair of cells that touch is visited
    once (cells at least ``touch`` wide: every such pair of robots is in one)."""
    g = Grid(*grid)
    n = P.shape[0]
    overlapping = 0
    touching = 0
    if not g.enabled:
        for i in range(n):
            if unseen(states[i], failed_taken_off):
                continue
            for j in range(i + 1, n):
                if not unseen(states[j], failed_taken_off):
                    o, t = pair_counts(P, i, j, footprint, touch)
                    overlapping += o
                    touching += t
        return overlapping, touching
    cid, start, members = grid_cells(P, g)
    for cy in range(g.ny):
        for cx in range(g.nx):
            c = cy * g.nx + cx
            for q in range(start[c], start[c + 1]):
                i = members[q]
                if unseen(states[i], failed_taken_off):
                    continue
                for r in range(q + 1, start[c + 1]):  # (the cell's own pairs, each once)
                    j = members[r]
                    if not unseen(states[j], failed_taken_off):
                        o, t = pair_counts(P, i, j, footprint, touch)
                        overlapping += o
                        touching += t
                for dx, dy in FORWARD_CELLS:
                    xx, yy = cx + dx, cy + dy
                    if xx < 0 or xx >= g.nx or yy >= g.ny:
                        continue
                    c2 = yy * g.nx + xx
                    for r in range(start[c2], start[c2 + 1]):
                        j = members[r]
                        if not unseen(states[j], failed_taken_off):
                            o, t = pair_counts(P, i, j, footprint, touch)
                            overlapping += o
                            touching += t
    return overlapping, touching


@compiled
def crowding(P, new, commanded, dt, stall_run):
    """How the fleet moved this step against what Eq. 4 commanded: (sum over the robots that
    commanded a move of achieved / commanded speed, how many commanded one, how many of them
    achieved under ``STALLED_BELOW`` of it, the longest current stall in steps). ``stall_run[i]``
    (robot i's consecutive stalled steps) is updated in place."""
    ratio_sum = 0.0
    moving = 0
    stalled = 0
    longest = 0
    for i in range(P.shape[0]):
        if commanded[i] > 0.0:
            ratio = distance(P[i, 0], P[i, 1], new[i, 0], new[i, 1]) / (commanded[i] * dt)
            ratio_sum += ratio
            moving += 1
            if ratio < STALLED_BELOW:
                stalled += 1
                stall_run[i] += 1
            else:
                stall_run[i] = 0
        else:
            stall_run[i] = 0
        longest = max(longest, stall_run[i])
    return ratio_sum, moving, stalled, longest


@compiled
def coverage(P, states, belts, x0s, cell, nx, ny, r, reach, length, stamp, marks):
    """(covered, lower, idle): how many points of the measuring grid (cells ``cell`` wide, ``nx``
    across and ``ny`` up on each belt, their centres the points) lie within ``r`` of an s1 robot,
    how many s1 robots are in the lower half of the working area (``length`` long), and how many
    s1 robots there are (``model/coverage.py``). ``marks[key] == stamp`` marks a point counted
    already (``stamp``: new for every call, so ``marks`` needs no clearing)."""
    covered = 0
    lower = 0
    idle = 0
    r2 = r * r
    for q in range(P.shape[0]):
        if states[q] != State.COVER:
            continue
        idle += 1
        px, py, b = P[q, 0], P[q, 1], belts[q]
        x0 = x0s[b]
        ci = np.int64(math.floor((px - x0) / cell))
        cj = np.int64(math.floor(py / cell))
        for j in range(max(cj - reach, 0), min(cj + reach + 1, ny)):
            dy = (j + 0.5) * cell - py
            for i in range(max(ci - reach, 0), min(ci + reach + 1, nx)):
                dx = (x0 + (i + 0.5) * cell) - px
                if dx * dx + dy * dy <= r2:
                    key = (b * ny + j) * nx + i
                    if marks[key] != stamp:
                        marks[key] = stamp
                        covered += 1
        if py < length / 2:
            lower += 1
    return covered, lower, idle


@compiled
def central_costs(rxy, rbelt, ixy, ibelt, v_c, v_b, grasp):
    """``allocation.intercept_costs``, compiled."""
    return intercept_costs(rxy, rbelt, ixy, ibelt, v_c, v_b, grasp)


@compiled
def greedy(cost, robot_of, item_of):
    """``allocation.greedy_pairs``, compiled."""
    return greedy_pairs(cost, robot_of, item_of)


def search_grid(model, radius: float, enabled: bool) -> Grid:
    """The grid of neighbour search over ``model``'s floor: cells at least as wide as every
    interaction radius (``radius``, the largest), as a touching pair and as the reach of rigid
    contact (a diameter plus two steps)."""
    reach = model.footprint + 2 * model.motion.v_c * model.dt
    cell = float(max(radius, model.footprint * (1 + TOUCH_MARGIN), reach))
    (x0, x1), (y0, y1) = model.floor.dimensions
    nx = max(1, math.ceil((x1 - x0) / cell))
    ny = max(1, math.ceil((y1 - y0) / cell))
    return Grid(bool(enabled), cell, float(x0), float(y0), nx, ny)


class Kernel:
    """The kernels bound to one model's fixed tables: radii by state, walls, goals, constants."""

    def __init__(self, model, grid: bool | None = None):
        floor = model.floor
        self.radii = np.zeros((len(State) + 1, 2))  # row s: (robots, edges) radius in state s
        for state, pair in model.radii.items():
            self.radii[state] = pair
        self.walls, self.wall_start, self.goals = floor.walls, floor.wall_start, floor.goals
        self.obstacles, self.obstacle_start = floor.obstacles, floor.obstacle_start
        # None when every wall is a straight side along an axis (the paper's floor, pillars): the
        # kernels are compiled without the loops of other shapes (``forces.command``)
        self.shaped = None if (floor.walls[:, 6] == 0.0).all() and \
            (floor.obstacles[:, 6] == 0.0).all() else True
        self.bounds = floor.rect_bounds.reshape(len(floor.cells), len(ROBOT_AREAS), 4)
        self.n_belts = len(floor.cells)
        self.footprint = model.footprint
        self.touch = self.footprint * (1 + TOUCH_MARGIN)  # pairs closer than this touch
        self.dt = model.dt
        self.arrival_margin = model.contact_radius  # see forces.footprint_inside
        self.grid = model.p.n_robots >= GRID_FROM if grid is None else grid
        self.search = search_grid(model, float(self.radii.max()), self.grid)
        self.motion = model.motion
        self.failed_taken_off = model.p.failure_mode == "remove"
        # numba types a NamedTuple argument in Python, ~5 µs a call, a plain tuple in C: the
        # kernels get the constants as plain tuples and name them again (``Motion(*motion_k)``)
        self._motion, self._search = tuple(float(v) for v in self.motion), tuple(self.search)
        #: allowed[s, a]: a robot in state s may be in area a (``World.allowed_areas``)
        self.allowed = np.zeros((len(State) + 1, len(ROBOT_AREAS)), dtype=np.bool_)
        for s in State:
            for a in model.world.allowed_areas(s):
                if a in ROBOT_AREAS:
                    self.allowed[s, a] = True
        self._order = ShuffleOrder()
        self._outside = np.empty(0, dtype=np.int64)  # outputs, reused step by step
        self._new = self._vel = self._commanded = self._frame = np.empty((0, 2))
        # the belt's move a step and the top of the working area (``Conveyor.run``)
        self.belt_shift = model.belt_speed * model.dt
        self.top = model.world.rects[Area.WA].y1

    def perceive(self, robot_xy, robot_belt, item_xy, item_belt, r_ea, states, areas):
        return perceive(robot_xy, robot_belt, item_xy, item_belt, self.n_belts, r_ea, states,
                        areas, self.bounds, self.arrival_margin)

    def awake_in_order(self, rnd, awake) -> list[int]:
        """The rows with ``awake`` set, in the order ``mesa_adapter.shuffle_do_order(rnd, n)``
        gives (``mesa_adapter.ShuffleOrder``): ``rnd`` must serve nothing else (``model.random``
        serves only the robots' order)."""
        return self._order.awake_in_order(rnd, awake)

    def quiet_steps(self, model, first: int, limit: int, next_due: float, ratio_total: float):
        """``quiet_steps`` on ``model`` (its belt, frame, order, move, carried items, counts) from
        step ``first``, at most ``limit`` steps: (what, steps done, rows outside, ratio total, and
        the counts); with ``CONFINE`` ``moved`` gives the frame and the move of the last step."""
        n = model.p.n_robots
        if len(self._new) != n:
            self._allocate(n)
        belt_rows, item_belt, item_ids, item_engaged, carried_rows, carrier_rows = \
            model.conveyor.frame()
        words, at, order = self._order.ready(model.random, n, limit)
        what, done, at, n_out, *counts = quiet_steps(
            first, limit, model.p.steps_per_second, next_due, ratio_total,
            model.space.agent_positions, n, self.belt_shift, self.top, belt_rows, item_belt,
            item_ids, item_engaged, carried_rows, carrier_rows, model.p.n_eng_max,
            model.target_item, model.grasp_radius, self.n_belts, model.r_ea, model.state_codes,
            model.area_codes, model.belt_codes, model.target_x, model.heading, self.bounds,
            self.arrival_margin, words, at, order, self.walls, self.wall_start, self.obstacles,
            self.obstacle_start, self.shaped, self.goals, self.radii, self._motion, self._search,
            self.failed_taken_off, self.footprint, self.touch, self.dt, model.stats.stall_steps,
            self._frame, self._new, self._vel, self._commanded, self._outside)
        self._order.advance(at)
        return what, done, n_out, *counts

    def moved(self, n_out: int) -> tuple:
        """(frame, next positions, commanded speeds, rows outside their area) of the last step
        of ``quiet_steps`` that moved the fleet (``n_out``: its count of rows outside)."""
        return self._frame, self._new, self._commanded, self._outside[:n_out]

    def _allocate(self, n: int) -> None:
        self._new, self._outside = np.empty((n, 2)), np.empty(n, dtype=np.int64)
        self._vel, self._commanded, self._frame = np.empty((n, 2)), np.empty(n), np.empty((n, 2))

    def move(self, P, states, areas, belts, target_x, heading, step: int, stall_run):
        """(new, commanded, outside): the fleet's next positions, commanded speeds and the rows
        leaving their area at step ``step``, valid until the next call (the arrays are reused;
        the velocities are ``velocities``); ``heading``, the robots' heading errors, is updated;
        ``stall_run``: their stalls so far, in steps."""
        if len(self._new) != len(P):
            self._allocate(len(P))
        n_out = move(P, states, areas, belts, target_x, heading, step, stall_run, self.walls,
                     self.wall_start, self.obstacles, self.obstacle_start, self.shaped, self.bounds,
                     self.goals, self.radii, self._motion, self._search, self.failed_taken_off,
                     self._new, self._vel, self._commanded, self._outside)
        return self._new, self._commanded, self._outside[:n_out]

    @property
    def velocities(self) -> np.ndarray:
        """The (n, 2) velocities of the last ``move``, in model units per second."""
        return self._vel

    def actuate(self, V, states, heading, step) -> None:
        """``actuate``: ``V`` (commanded from outside) turned by each moving robot's heading
        error of step ``step``, in place (``heading`` updated)."""
        actuate(V, states, heading, step, self._motion)

    def contact_filter(self, P, V, states, areas, belts) -> np.ndarray:
        """``contact_filter``: the velocities achieved under rigid contact when the robots are
        commanded ``V`` (a robot in an area its state does not allow, or failed, kept within the
        whole navigation area)."""
        region = np.where(self.allowed[states, areas] & (states != int(State.FAILED)), states,
                          int(State.RETURN))
        out = np.empty_like(V)
        contact_filter(P, V, region, belts, self.obstacles, self.obstacle_start, self.shaped,
                       self._motion, self._search, out)
        return out

    def pairs(self, P, states=None) -> tuple[int, int]:
        """(overlapping, touching) robot pairs (``states``: the robots' states, to leave out the
        ones taken off the ceiling; None: every robot counts)."""
        if states is None:
            states = np.zeros(len(P), dtype=np.int64)
        over, touch = pairs(P, states, self.footprint, self.touch, self._search,
                            self.failed_taken_off)
        return int(over), int(touch)

    def crowding(self, P, new, commanded, stall_run):
        return crowding(P, new, commanded, self.dt, stall_run)

    def allocate(self, policy, robot_xy, robot_belt, item_xy, item_belt, v_c, v_b, grasp):
        """``allocation.allocate`` with the cost matrix (and the greedy matching) compiled."""
        cost = central_costs(robot_xy, robot_belt, item_xy, item_belt, v_c, v_b, grasp)
        return choose(policy, cost, greedy)
