"""The robots' virtual forces (§2): Eq. 1, 2, 4, 5, 7, 8 and the radius of Eq. 10, one function each.

Each function works on one robot (one pair of robots, one wall) in plain numbers and returns a force
(fx, fy) or a velocity. Both paths of the simulator call these same functions (``@compilable``):
the reference path from Python (``Robot.plan_move``), the fast path compiled into its whole-fleet
loop (``model/kernels.py``). A robot's step is two calls, in the one order both paths use, so that
they give the same run bit for bit: ``neighbour_forces`` sums Eq. 1 over the robots it perceives,
in ascending robot order (and, under rigid contact, gathers the limits they set); ``motion`` adds
the walls of its area (Eq. 2), then its state's own force (Eq. 5, 7 or 8), then Eq. 4. A robot that
``stays`` makes neither.

Lengths are in the model's units (multiples of L); see ``FleetModel`` for the constants per L.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from agents.compilable import compilable
from agents.state import State

#: Distance below which a wall is treated as touching: Eq. 2's 1/d would be infinite, so the
#: robot is pushed straight off the wall along the wall's inward normal with force 1/WALL_CONTACT.
WALL_CONTACT = 1e-9


class Motion(NamedTuple):
    """The constants of the robots' motion in one model (its units)."""

    k_a: float  #: spring constant of Eq. 5
    c_ua: float  #: attraction to U, Eq. 7
    c_ic: float  #: attraction to I, Eq. 8
    v_c: float  #: constant speed of Eq. 4
    dt: float  #: one step, in simulated seconds
    footprint: float  #: footprint diameter under rigid contact; 0: soft footprints (no contact)
    #: actuation noise (``heading_error``): how much of a robot's heading error is left after a
    #: step, how large each step's new part is (0: no noise, nothing drawn), and the run's key
    noise_decay: float = 0.0
    noise_kick: float = 0.0
    noise_key: float = 0.0
    #: ``stall_escape`` in steps (0: never): a robot stalled this long steps aside (``motion``)
    escape_steps: float = 0.0
    #: ``contact_compliance`` (0: none): the share of a blocked push that displaces the robot
    #: pushed (``push_from``)
    compliance: float = 0.0


@compilable
def distance(x0, y0, x1, y1):
    """||(x1, y1) - (x0, y0)||: how far a robot at (x0, y0) sees an item or robot at (x1, y1)."""
    dx = x1 - x0
    dy = y1 - y0
    return math.sqrt(dx * dx + dy * dy)


@compilable
def beyond(dx, dy, cutoff):
    """Whether (dx, dy) is certainly longer than ``cutoff``: its squared length exceeds that of
    a cutoff a billionth longer, so that ``distance`` (rounded) exceeds ``cutoff`` too and every
    test ``d <= cutoff`` fails as it would. A shortcut that changes no result."""
    far = cutoff * (1.0 + 1e-9)
    return dx * dx + dy * dy > far * far


@compilable
def add_repulsion(push_x, push_y, dx, dy, r):
    """Eq. 1, added to the first sum of Eq. 3 / Eq. 6: returns push + F_il, with
    F_il = (P_i - P_l) / ||P_i - P_l|| f(d_il, r) and f(d, r) = 1/d if d <= r, else 0.

    (dx, dy) = P_i - P_l. A robot beyond r adds nothing, nor one at d = 0 (the direction is
    undefined: a robot never pushes itself).
    """
    d = math.sqrt(dx * dx + dy * dy)
    if 0.0 < d <= r:
        weight = 1.0 / (d * d)  # f(d, r) / d
        return push_x + weight * dx, push_y + weight * dy
    return push_x, push_y


# -- failed robots (beyond the paper: parameters ``failure_rate``, ``failure_mode``) ----------
# A failed robot stays where it is and commands nothing, whatever the forces. The others still
# feel it (Eq. 1) and, under rigid contact, it blocks them, unless failed robots are taken off the
# ceiling (``failure_mode = "remove"``): then no robot sees it.
@compilable
def stays(state):
    """Whether a robot in ``state`` stays where it is this step, commanding nothing: a failed one."""
    return state == State.FAILED


@compilable
def unseen(state, failed_taken_off):
    """Whether the other robots neither feel nor meet a robot in ``state``: a failed one, when
    failed robots are taken off the ceiling."""
    return failed_taken_off and state == State.FAILED


# -- the robots around one robot, the same on both paths --------------------------------------
@compilable
def neighbour_forces(x, y, xy, rows, count, states, failed_taken_off, r, footprint, reach, limits):
    """The robots around a robot at (x, y): Eq. 1 summed over those within r (the first sum of
    Eq. 3 / Eq. 6) and, under rigid contact (``footprint`` > 0), the limits they set
    (``add_robot_limit``) in ``limits``. Returns (push_x, push_y, how many limits).

    The others are at ``xy[rows[q]]`` in ``states[rows[q]]`` for q < ``count``, in ascending
    robot order (the robot itself may be among them: it adds nothing); the ``unseen`` add nothing.
    """
    push_x = 0.0
    push_y = 0.0
    n_limits = 0
    # a robot farther than both r and the reach of contact adds nothing to either: it is passed
    # over on its squared distance, without a square root (``beyond``)
    cutoff = max(r, footprint + 2.0 * reach) if footprint > 0.0 else r
    for q in range(count):
        j = rows[q]
        if not unseen(states[j], failed_taken_off):
            if beyond(x - xy[j, 0], y - xy[j, 1], cutoff):
                continue
            push_x, push_y = add_repulsion(push_x, push_y, x - xy[j, 0], y - xy[j, 1], r)
            if footprint > 0.0:
                n_limits = add_robot_limit(limits, n_limits, xy[j, 0] - x, xy[j, 1] - y,
                                           footprint, reach)
    return push_x, push_y, n_limits


# -- walls (Eq. 2) -----------------------------------------------------------------------------
# A wall is a row of the wall table (``model.shapes.WALL_COLUMNS``): a segment from (x_a, y_a) to
# (x_b, y_b) with its unit normal n into the free side, and its shape. Every side of an area (and
# of a rectangular obstacle) is a straight side along an axis (shape 0), stored low to high: its
# nearest point to a robot is the robot's position clamped to it. Obstacles beyond the paper add
# slanted sides (a polygon's) and discs; for those, ``shape_point`` finds the nearest point, a
# wall of one point that Eq. 2 and the contact limit then treat as any other. The loops over a
# table (``command``, ``achieve``, ``add_wall_limits``) take the straight sides in a loop of
# their own and the other shapes in a second, which the compiled kernels leave out when the
# floor has none (``shaped`` None): the paper's cell runs the code it ran before other shapes.
@compilable
def edge_repulsion(x, y, wall, r):
    """Eq. 2 for one straight wall: the force that keeps a robot at (x, y) off an edge of its
    area (or of an obstacle in it).

    Within r of the wall's nearest point, the force is f(d, r) = 1/d along the direction from
    that point to the robot: for the bottom edge of the working area (y = 0) exactly Eq. 2's
    [0, f(y_i, r)]. A robot touching the wall (d < WALL_CONTACT) is pushed along its normal n
    with 1 / WALL_CONTACT. (A slanted side or a disc: ``edge_repulsion`` of its ``shape_point``.)
    """
    dx = x - min(max(x, wall[0]), wall[1])
    dy = y - min(max(y, wall[2]), wall[3])
    if beyond(dx, dy, r):  # (d > r: no force; the same as below, without the square root)
        return 0.0, 0.0
    d = math.sqrt(dx * dx + dy * dy)
    touching = d < WALL_CONTACT
    if touching:
        d = WALL_CONTACT
    if d > r:
        return 0.0, 0.0
    magnitude = 1.0 / d  # f(d, r)
    if touching:
        return wall[4] * magnitude, wall[5] * magnitude
    return dx / d * magnitude, dy / d * magnitude


@compilable
def shape_point(x, y, wall):
    """The point of a slanted side or a disc nearest to (x, y), as a wall of that one point whose
    normal is the direction a robot touching it is pushed along.

    A slanted side (shape ``SLANTED``, below 0): the robot's projection onto it, clamped to its
    ends, and the side's normal. A disc (shape > 0, its radius; x_a = x_b and y_a = y_b, its
    centre): the point of its rim towards the robot, and the direction from its centre to the
    robot (a robot on or inside the rim is at its surface: the point is the robot's own)."""
    if wall[6] < 0.0:  # a slanted side
        ex = wall[1] - wall[0]
        ey = wall[3] - wall[2]
        t = min(max(((x - wall[0]) * ex + (y - wall[2]) * ey) / (ex * ex + ey * ey), 0.0), 1.0)
        px = wall[0] + t * ex
        py = wall[2] + t * ey
        return (px, px, py, py, wall[4], wall[5], 0.0)
    cx = x - wall[0]  # a disc
    cy = y - wall[2]
    dc = math.sqrt(cx * cx + cy * cy)
    if dc <= 0.0:
        return (x, x, y, y, 1.0, 0.0, 0.0)
    if dc <= wall[6]:
        return (x, x, y, y, cx / dc, cy / dc, 0.0)
    s = wall[6] / dc
    px = wall[0] + cx * s
    py = wall[2] + cy * s
    return (px, px, py, py, cx / dc, cy / dc, 0.0)


@compilable
def spring(x, target_x, k_a):
    """Eq. 5: F_a,im = [k_a (x_m - x_i), 0], the pull of an s2 robot at x towards the x of its item."""
    return k_a * (target_x - x), 0.0


@compilable
def attraction(x, y, goal_x, goal_y, c):
    """Eq. 7 (goal U, c = c_ua) and Eq. 8 (goal I, c = c_ic): c (G - P_i) / ||G - P_i||.

    A robot exactly at its goal feels no pull."""
    dx = goal_x - x
    dy = goal_y - y
    norm = math.sqrt(dx * dx + dy * dy)
    if norm > 0.0:
        return c * dx / norm, c * dy / norm
    return 0.0, 0.0


@compilable
def velocity(rx, ry, v_c):
    """Eq. 4: v_i = R_i / ||R_i|| v_c (constant speed along the resultant), 0 where R_i = [0, 0]."""
    norm = math.sqrt(rx * rx + ry * ry)
    if norm > 0.0:
        return rx * v_c / norm, ry * v_c / norm
    return 0.0, 0.0


@compilable
def own_force(state, x, y, target_x, goals, k):
    """The term of R_i that a robot's state adds to the repulsions: none in s1 (Eq. 3), the spring
    towards its item in s2 (Eq. 5 in Eq. 6), the pull to U in s3 (Eq. 7, §2.3), the pull to I in
    s4 (Eq. 8, §2.4). ``goals`` = (U_x, U_y, I_x, I_y) of the robot's belt; ``k``: ``Motion``."""
    if state == State.ENGAGE:
        return spring(x, target_x, k.k_a)
    if state == State.UNLOAD:
        return attraction(x, y, goals[0], goals[1], k.c_ua)
    if state == State.RETURN:
        return attraction(x, y, goals[2], goals[3], k.c_ic)
    return 0.0, 0.0


# -- rigid contact (parameter ``contact = "rigid"``; beyond the paper, docs/model.md) -----------
# Eq. 4 gives the velocity a robot *commands*. Under rigid contact the robot achieves the velocity
# closest to it that keeps its footprint clear of every other footprint and every wall, all robots
# moving at once from the same frame. Each obstacle is one linear limit n . u <= b on the step's
# displacement u (n: unit vector from the robot towards the obstacle): a robot may close at most
# half the gap to another robot (the other closes at most the other half, so the pair never
# overlaps) and the whole gap to a wall. The nearest point of the feasible polygon to the commanded
# displacement is found exactly: a robot slides along a contact and stops head-on.

#: footprints closer than a diameter plus this share of one touch (a pushed pair, the touching
#: pairs counted by ``kernels.pairs``)
TOUCH_MARGIN = 0.05

#: slack of the limits, as a share of the footprint's diameter (1e-12 L at 0.1 L): a displacement may
#: exceed a limit by this much (rounding), and each limit is set this much tighter, so footprints
#: never creep into each other; relative, so that the model stays scale-free in L
CONTACT_SLACK = 1e-11


@compilable
def add_robot_limit(limits, m, dx, dy, diameter, reach):
    """Append the limit a robot at (dx, dy) from this one sets (if it can bind this step: the
    gap / 2 is below ``reach``, the longest step); returns the new count of limits."""
    d = math.sqrt(dx * dx + dy * dy)
    if d <= 0.0:  # itself (or a robot at the very same point: no direction to keep clear)
        return m
    half_gap = max(d - diameter, 0.0) / 2.0
    if half_gap >= reach:
        return m
    limits[m, 0] = dx / d
    limits[m, 1] = dy / d
    limits[m, 2] = half_gap - CONTACT_SLACK * diameter  # (``within_limits``' slack never adds up)
    return m + 1


@compilable
def robot_limits(x, y, xy, rows, count, states, failed_taken_off, diameter, reach, limits):
    """Only the limits of ``neighbour_forces`` (no robot is within r = 0): those the robots given
    set on a robot at (x, y) into ``limits``; returns how many."""
    return neighbour_forces(x, y, xy, rows, count, states, failed_taken_off, 0.0, diameter, reach,
                            limits)[2]


@compilable
def add_wall_limit(limits, m, x, y, wall, radius, reach):
    """Append the limit one straight wall (``edge_repulsion``'s) sets on a footprint of
    ``radius`` centred at (x, y), if it can bind this step; returns the new count of limits. (A
    slanted side or a disc: ``add_wall_limit`` of its ``shape_point``.)"""
    dx = min(max(x, wall[0]), wall[1]) - x
    dy = min(max(y, wall[2]), wall[3]) - y
    if beyond(dx, dy, radius + reach):  # (the gap exceeds the reach, as below)
        return m
    d = math.sqrt(dx * dx + dy * dy)
    gap = max(d - radius, 0.0)
    if gap >= reach:
        return m
    if d < WALL_CONTACT:  # centre on the wall: keep it from going further out
        limits[m, 0] = -wall[4]
        limits[m, 1] = -wall[5]
    else:
        limits[m, 0] = dx / d
        limits[m, 1] = dy / d
    limits[m, 2] = gap - CONTACT_SLACK * 2.0 * radius
    return m + 1


@compilable
def add_wall_limits(limits, m, x, y, walls, lo, hi, radius, reach, shaped):
    """``add_wall_limit`` for walls ``lo`` to ``hi - 1`` of a table: the straight sides, in
    table order, then, unless ``shaped`` is None (as in ``command``), the other shapes; returns the
    new count of limits."""
    for q in range(lo, hi):
        w = wall_row(walls, q)
        if shaped is None or w[6] == 0.0:
            m = add_wall_limit(limits, m, x, y, w, radius, reach)
    if shaped is None:
        return m
    for q in range(lo, hi):
        w = wall_row(walls, q)
        if w[6] != 0.0:
            m = add_wall_limit(limits, m, x, y, shape_point(x, y, w), radius, reach)
    return m


@compilable
def within_limits(ux, uy, limits, m, slack):
    for q in range(m):
        if limits[q, 0] * ux + limits[q, 1] * uy > limits[q, 2] + slack:
            return False
    return True


@compilable
def closest_feasible(ux, uy, limits, m, slack):
    """The displacement nearest to (ux, uy) that meets every limit n . u <= b (b >= 0, so
    standing still always does): (ux, uy) itself, else its projection onto one limit's line
    (sliding), else a corner of two limits, else 0 (the first of equally near ones wins). A
    limit counts as met within ``slack``."""
    if within_limits(ux, uy, limits, m, slack):
        return ux, uy
    best_x = 0.0
    best_y = 0.0
    best = ux * ux + uy * uy
    for q in range(m):
        nx, ny, b = limits[q, 0], limits[q, 1], limits[q, 2]
        excess = nx * ux + ny * uy - b
        if excess > 0.0:
            px = ux - excess * nx
            py = uy - excess * ny
            far = (px - ux) * (px - ux) + (py - uy) * (py - uy)
            if far < best and within_limits(px, py, limits, m, slack):
                best_x, best_y, best = px, py, far
    for q in range(m):
        for s in range(q + 1, m):
            det = limits[q, 0] * limits[s, 1] - limits[q, 1] * limits[s, 0]
            if abs(det) > 1e-12:
                px = (limits[q, 2] * limits[s, 1] - limits[s, 2] * limits[q, 1]) / det
                py = (limits[q, 0] * limits[s, 2] - limits[s, 0] * limits[q, 2]) / det
                far = (px - ux) * (px - ux) + (py - uy) * (py - uy)
                if far < best and within_limits(px, py, limits, m, slack):
                    best_x, best_y, best = px, py, far
    return best_x, best_y


# -- actuation noise (parameter ``motion_noise``; beyond the paper, docs/model.md) ----------------
# A real robot does not drive exactly the heading it is commanded: wheels slip, the two motors
# differ, the floor is uneven. Each robot's achieved heading is its commanded one (Eq. 4) turned
# by a heading error e that wanders as an Ornstein-Uhlenbeck process: standard deviation sigma
# (``motion_noise``) at any moment, correlation time tau (``motion_noise_time``). Its exact update
# over a step, e' = a e + b z with a = exp(-dt / tau), b = sigma sqrt(1 - a^2), makes the process
# the same at every ``steps_per_second``; z is a standard normal number that depends only on the
# run's seed, the step and the robot's row (``standard_normal``), so both paths draw the same
# numbers in any order, a run stepped one step at a time draws what a run going ahead does, and
# two runs of one seed at different sigma share their draws, scaled.

_MASK32 = 0xFFFFFFFF


@compilable
def mix32(x):
    """A 32-bit integer hash (of 0 <= x < 2^32, into the same range): two rounds of xor-shift and
    multiply. Products stay below 2^59, so Python's integers and numba's int64 agree."""
    x = (((x >> 16) ^ x) * 0x45D9F3B) & _MASK32
    x = (((x >> 16) ^ x) * 0x45D9F3B) & _MASK32
    return (x >> 16) ^ x


@compilable
def standard_normal(key, step, row):
    """The standard normal number of robot ``row`` at step ``step`` of the run whose noise key is
    ``key`` (0 <= key < 2^32): two uniform numbers hashed from the three (``mix32``), then
    Box-Muller."""
    h = mix32((key ^ mix32(step & _MASK32)) & _MASK32)
    h = mix32((h ^ mix32((row * 0x9E3779B1) & _MASK32)) & _MASK32)
    u1 = (mix32(h ^ 0x68E31DA4) + 1.0) / 4294967296.0  # (0, 1]
    u2 = mix32(h ^ 0x1B56C4E9) / 4294967296.0  # [0, 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@compilable
def heading_error(e, step, row, k):
    """A robot's heading error (radians) after step ``step``, from ``e`` before it: the
    Ornstein-Uhlenbeck update a e + b z above (``k``: ``Motion``'s noise_decay a, noise_kick
    b, noise_key). Without noise (b = 0) it stays 0 and nothing is drawn."""
    if k.noise_kick == 0.0:
        return 0.0
    return k.noise_decay * e + k.noise_kick * standard_normal(int(k.noise_key), step, row)


@compilable
def turned(vx, vy, angle):
    """(vx, vy) turned by ``angle`` radians, counter-clockwise (its length kept)."""
    c = math.cos(angle)
    s = math.sin(angle)
    return vx * c - vy * s, vx * s + vy * c


@compilable
def steps_aside(stalled_steps, k):
    """Whether a robot stalled for ``stalled_steps`` steps in a row steps aside this step
    (``stall_escape``, an extension of the paper's controller; ``k``: ``Motion``)."""
    return k.escape_steps > 0.0 and stalled_steps >= k.escape_steps


@compilable
def wall_row(walls, q):
    """Wall ``q`` of a table of walls (rows of seven numbers, ``edge_repulsion``'s segment) as a
    tuple. (Compiled, a row handed on as an array view costs a reference count, taken and given
    back, at each wall of each robot of each step: on the fast path at 10,000 robots over a
    quarter of the fleet's move. Seven numbers cost nothing.)"""
    w = walls[q]
    return (w[0], w[1], w[2], w[3], w[4], w[5], w[6])


@compilable
def motion(state, x, y, push_x, push_y, walls, r_edge, target_x, goals, k, obstacles, limits, m,
           heading=0.0, aside=False, shaped=True):
    """One robot's step: R_i of Eq. 3 (s1) / Eq. 6 (s2) / §2.3-2.4 (s3, s4), Eq. 4, one step:
    the velocity it ``command``s, then the velocity it ``achieve``s of it under rigid contact.
    Returns (vx, vy, commanded speed: v_c or 0), (vx, vy) the velocity it achieves."""
    vx, vy, commanded = command(state, x, y, push_x, push_y, walls, r_edge, target_x, goals, k,
                                heading, aside, shaped)
    vx, vy = achieve(vx, vy, x, y, k, obstacles, limits, m, shaped)
    return vx, vy, commanded


@compilable
def command(state, x, y, push_x, push_y, walls, r_edge, target_x, goals, k, heading=0.0,
            aside=False, shaped=True):
    """The velocity a robot commands: R_i of Eq. 3 (s1) / Eq. 6 (s2) / §2.3-2.4 (s3, s4) and
    Eq. 4.

    (push_x, push_y) is the sum of Eq. 1 over the robots it perceives; ``walls`` are the edges of
    its area in its state (``World.walls_for``), each adding Eq. 2 within ``r_edge``; then the
    state's ``own_force``. The robot commands v_c along R_i for ``k.dt`` seconds. With actuation
    noise, the robot drives its commanded velocity turned by its ``heading`` error
    (``heading_error``), before contact: a robot blocked head-on may slide off. A robot stepping
    ``aside`` (``steps_aside``) commands Eq. 4's velocity turned 90 degrees to its right: of a
    head-on pair, each passes on its own right. ``shaped``: None if every wall is a straight side
    along an axis (the loop of other shapes is left out). Returns (vx, vy, commanded speed: v_c
    or 0).
    """
    ex = 0.0
    ey = 0.0
    # Eq. 2 of each wall: the straight sides, in table order, then, unless ``shaped`` is None (no
    # wall of the floor is of another shape: the compiled kernels leave that loop out), the
    # others. (Written out here and in ``achieve``: compiled, the loops in a function of their
    # own cost the paper's cell 1.03x the instructions of the fleet's move; written out, 1.007x.)
    for q in range(len(walls)):
        w = wall_row(walls, q)
        if shaped is None or w[6] == 0.0:
            fx, fy = edge_repulsion(x, y, w, r_edge)
            ex += fx
            ey += fy
    if shaped is not None:
        for q in range(len(walls)):
            w = wall_row(walls, q)
            if w[6] != 0.0:
                fx, fy = edge_repulsion(x, y, shape_point(x, y, w), r_edge)
                ex += fx
                ey += fy
    rx = push_x + ex
    ry = push_y + ey
    ox, oy = own_force(state, x, y, target_x, goals, k)
    vx, vy = velocity(rx + ox, ry + oy, k.v_c)
    commanded = k.v_c if (vx != 0.0 or vy != 0.0) else 0.0
    if aside:
        vx, vy = vy, -vx
    if heading != 0.0:
        vx, vy = turned(vx, vy, heading)
    return vx, vy, commanded


@compilable
def achieve(vx, vy, x, y, k, obstacles, limits, m, shaped=True):
    """The velocity a robot at (x, y) commanded (vx, vy) achieves. Under rigid contact
    (``k.footprint`` > 0) ``limits[:m]`` holds the limits the other robots set
    (``neighbour_forces`` gathers them); those of the walls its footprint may not cross
    (``obstacles``: every wall of the region its state may use, ``World.obstacles_for``) are
    added here (``limits[:returned count]``), and the robot achieves ``closest_feasible``. With
    soft footprints, the command itself. (``shaped``: as ``command``'s.)"""
    if k.footprint > 0.0:
        reach = k.v_c * k.dt
        radius = k.footprint / 2.0
        for q in range(len(obstacles)):  # (``add_wall_limits``, written out as in ``command``)
            w = wall_row(obstacles, q)
            if shaped is None or w[6] == 0.0:
                m = add_wall_limit(limits, m, x, y, w, radius, reach)
        if shaped is not None:
            for q in range(len(obstacles)):
                w = wall_row(obstacles, q)
                if w[6] != 0.0:
                    m = add_wall_limit(limits, m, x, y, shape_point(x, y, w), radius, reach)
        ux, uy = closest_feasible(vx * k.dt, vy * k.dt, limits, m, CONTACT_SLACK * k.footprint)
        vx = ux / k.dt
        vy = uy / k.dt
    return vx, vy


# -- compliant contact (parameter ``contact_compliance``; beyond the paper, docs/model.md) ----
# A robot hangs by its magnets: a neighbour that pushes it harder than its adhesion holds slides
# it along the ceiling. Under rigid contact a robot blocked by a touching neighbour has an
# *excess*: the part of its commanded step it could not make (commanded minus achieved
# displacement). Of a touching pair, each presses towards the other with its excess along the
# line between them; the harder presser displaces the other by ``compliance`` times the
# difference, as far as the other's own contact limits allow (``yields``). Equal pushes head-on
# cancel: a symmetric standstill stays, a robot pressed from behind by a crowd does not.
@compilable
def push_from(x, y, ex, ey, xy, excess, rows, count, states, touch, compliance):
    """The displacement the touching neighbours push onto a robot at (x, y) whose excess is
    (ex, ey): over the others at ``xy[rows[q]]`` (q < ``count``, ascending; the robot itself may
    be among them) closer than ``touch``, each with its excess ``excess[rows[q]]``, the sum of
    ``compliance`` (e_other - e_own) along the line from the other to this robot where the
    other presses harder, e_other and e_own each one's excess towards the other (at least 0).
    Others that ``stays`` do not push (and a robot that stays is not asked: it is not pushed)."""
    px = 0.0
    py = 0.0
    for q in range(count):
        j = rows[q]
        if stays(states[j]):
            continue
        dx = x - xy[j, 0]
        dy = y - xy[j, 1]
        if beyond(dx, dy, touch):
            continue
        d = math.sqrt(dx * dx + dy * dy)
        if d <= 0.0 or d >= touch:
            continue
        nx = dx / d  # from the other towards this robot
        ny = dy / d
        e_other = max(0.0, excess[j, 0] * nx + excess[j, 1] * ny)
        e_own = max(0.0, -(ex * nx + ey * ny))
        net = compliance * (e_other - e_own)
        if net > 0.0:
            px += net * nx
            py += net * ny
    return px, py


@compilable
def contact_limits(x, y, xy, rows, count, states, failed_taken_off, k, obstacles, limits,
                   shaped=True):
    """The limits of rigid contact on a robot at (x, y) (those ``achieve`` meets: the robots
    given, as ``robot_limits``, then the walls of ``obstacles``) into ``limits``; returns how
    many."""
    reach = k.v_c * k.dt
    m = robot_limits(x, y, xy, rows, count, states, failed_taken_off, k.footprint, reach, limits)
    return add_wall_limits(limits, m, x, y, obstacles, 0, len(obstacles), k.footprint / 2.0,
                           reach, shaped)


@compilable
def yields(ux, uy, px, py, k, limits, m):
    """The displacement of a robot that would make (ux, uy) and is pushed by (px, py): their sum,
    no longer than one step at v_c (the reach every contact limit assumes of every robot), then
    the closest to it that meets its contact limits ``limits[:m]`` (those of ``achieve``)."""
    wx = ux + px
    wy = uy + py
    reach = k.v_c * k.dt
    length = math.sqrt(wx * wx + wy * wy)
    if length > reach:
        wx = wx * (reach / length)
        wy = wy * (reach / length)
    return closest_feasible(wx, wy, limits, m, CONTACT_SLACK * k.footprint)


@compilable
def footprint_inside(x, y, x0, x1, y0, y1, radius):
    """Whether a footprint of ``radius`` centred at (x, y) lies in the rectangle (a robot has
    *reached* an area, §2.3-2.4; with soft footprints, radius 0: its centre is in it)."""
    return x0 + radius <= x <= x1 - radius and y0 + radius <= y <= y1 - radius


def perception_radius(working_area: float, n_robots: int) -> float:
    """Eq. 10: OPA = WA / n_robots and r_perc = sqrt(OPA / pi)."""
    return math.sqrt(working_area / n_robots / math.pi)


def radii_by_state(r_perc: float, r_perc_ea: float, r_edge_nav: float,
                   cover_factor: float = 1.0) -> dict[State, tuple]:
    """For each state, the radius within which a robot feels other robots (Eq. 1) and the edges of
    its area (Eq. 2): r_perc for both in s1 (§2.1; the robots within ``cover_factor`` r_perc, 1
    being the literal reading); the reduced r_perc_ea for both in s2 (Eq. 6); in s3 (§2.3: "the
    same size as in state s2") and s4, r_perc_ea for robots and ``r_edge_nav`` for the edges of the
    navigation area."""
    return {State.COVER: (cover_factor * r_perc, r_perc), State.ENGAGE: (r_perc_ea, r_perc_ea),
            State.UNLOAD: (r_perc_ea, r_edge_nav), State.RETURN: (r_perc_ea, r_edge_nav)}
