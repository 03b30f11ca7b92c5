"""The fast path: what is the same for every robot in a step, computed once for the whole fleet.

Each step the model asks the fleet four questions, each answered by one compiled call:

* ``perceive``: the vision frame: the items each robot ``may_engage`` (nearest first, §2.2), and
  which robots ``has_decision`` this step (the others' ``Robot.step`` would do nothing);
* ``awake_in_order``: those robots in the order Mesa's ``shuffle_do`` would call the fleet;
* ``move``: each robot's next position under the forces of its state (``forces.motion``: Eq. 1-8
  and Eq. 4), and the rows whose move leaves their area (the model then calls ``World.confine``);
* ``pairs``: how many robot pairs' footprints intersect, and how many touch;
* ``crowding``: how fast the fleet moved against what Eq. 4 commanded (stalls);
* ``allocate``: under a central policy (issue 15), the item each free robot engages
  (``agents/allocation.py``);
* ``contact_filter``: in the closed loop (issue 16), under rigid contact, what the robots achieve
  of the velocities a controller commanded.

No equation and no guard is written here. The loops call the very functions of ``agents/`` that
the reference path calls (``@compilable``), which numba compiles into them, so both paths give
the same run bit for bit (``tests/test_reference.py``). Without numba, or with
``NUMBA_DISABLE_JIT=1``, the same loops run as plain Python: the same results, much slower.

Neighbour search: all pairs below ``GRID_FROM`` robots, from there a uniform grid of cells as wide
as the largest interaction radius. A robot's neighbours are visited in ascending order either way,
so the switch changes no bit (``docs/performance.md`` has the crossover).
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

import agents
from agents import forces
from agents.allocation import choose, greedy_pairs, intercept_costs
from agents.forces import Motion, add_repulsion, add_robot_limit, distance, footprint_inside, motion
from agents.state import FSM_STATES, ROBOT_AREAS, State, has_decision, may_engage
from model import world
from model.world import combo_index

try:  # a dependency; without it the kernels run as plain Python
    import numba
    from numba.extending import register_jitable
except ImportError:  # pragma: no cover
    numba = None

N_STATES = len(FSM_STATES)
#: a failed robot (beyond the paper, issue 15): it never moves
FAILED = int(State.FAILED)

#: a robot-step achieving under this share of its commanded speed is *stalled*
STALLED_BELOW = 0.1
#: footprints closer than a diameter by more than this overlap (rounding of the contact limits
#: aside, ``forces.CONTACT_SLACK``); within a diameter plus ``TOUCH_MARGIN`` of one they touch
CONTACT_TOLERANCE = 1e-9
TOUCH_MARGIN = 0.05  # of the footprint diameter

#: fleet size from which neighbour search uses a cell grid instead of all pairs: near where it
#: starts paying off (``benchmarks/performance.py``, docs/performance.md)
GRID_FROM = 250


def _sources_hash() -> str:
    """A hash of every source file the kernels compile in: this one, ``agents/*.py`` (the rules)
    and ``model/world.py`` (``combo_index``)."""
    h = hashlib.sha256()
    for path in [Path(__file__), *sorted(Path(agents.__file__).parent.glob("*.py")),
                 Path(world.__file__)]:
        h.update(path.read_bytes())
    return h.hexdigest()


def _cache_folder() -> str | None:
    """Where numba caches the compiled kernels on disk, or None (then each process compiles them
    once, a few seconds).

    numba keys its cache on the text of the file that defines a function only ("changes in
    symbols defined in another file are not recognized", numba's notes on caching), but the
    kernels compile in the rules of ``agents/``. So they are cached in a folder named after the
    hash of all those files: editing a rule compiles the kernels anew instead of running stale
    ones. The folder lies under ``$NUMBA_CACHE_DIR`` if set, else beside this file, else in the
    user's cache; folders of other versions older than a day are removed.
    """
    name = f"kernels-{_sources_hash()[:16]}"
    bases = [Path(__file__).parent / "__pycache__",
             Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "upside-down-fleet"]
    if os.environ.get("NUMBA_CACHE_DIR"):
        bases.insert(0, Path(os.environ["NUMBA_CACHE_DIR"]) / "upside-down-fleet")
    for base in bases:
        folder = base / name
        try:
            folder.mkdir(parents=True, exist_ok=True)
            tempfile.TemporaryFile(dir=folder).close()
        except OSError:
            continue
        for old in base.glob("kernels-*"):
            if old != folder and time.time() - old.stat().st_mtime > 86400:
                shutil.rmtree(old, ignore_errors=True)
        return str(folder)
    return None


if numba is not None:
    inline = register_jitable  # a helper compiled into the kernels that call it
    _CACHE = _cache_folder()

    def compiled(fn):
        """``fn`` compiled by numba, cached in ``_cache_folder()``. Strict IEEE arithmetic (no
        fastmath), so the bits are those of Python's floats on the reference path."""
        saved = numba.config.CACHE_DIR  # numba's locator reads it when the function is wrapped
        numba.config.CACHE_DIR = _CACHE or ""
        try:
            return numba.njit(cache=_CACHE is not None, nogil=True)(fn)
        finally:
            numba.config.CACHE_DIR = saved
else:  # pragma: no cover

    def inline(fn):
        return fn

    def compiled(fn):
        return fn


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
def grid_cells(P, cell, gx0, gy0, gnx, gny):
    """Cell of each robot and the robots of each cell (ascending)."""
    n = P.shape[0]
    cid = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx = min(max(int((P[i, 0] - gx0) / cell), 0), gnx - 1)
        cy = min(max(int((P[i, 1] - gy0) / cell), 0), gny - 1)
        cid[i] = cy * gnx + cx
    start, members = buckets(cid, gnx * gny)
    return cid, start, members


@inline
def candidates(i, cid, start, members, gnx, gny, buf):
    """The robots in the 3 x 3 cells around robot i (itself included), ascending, into buf."""
    cx, cy = cid[i] % gnx, cid[i] // gnx
    m = 0
    for yy in range(max(cy - 1, 0), min(cy + 2, gny)):
        for xx in range(max(cx - 1, 0), min(cx + 2, gnx)):
            c = yy * gnx + xx
            for q in range(start[c], start[c + 1]):
                buf[m] = members[q]
                m += 1
    buf[:m].sort()
    return m


@inline
def neighbour_search(P, consts, ints):
    """(grid?, cid, start, members, buf): the all-pairs candidates are buf = 0..n-1 itself."""
    buf = np.arange(P.shape[0])
    if ints[0] != 0:
        cid, start, members = grid_cells(P, consts[6], consts[7], consts[8], ints[1], ints[2])
        return True, cid, start, members, buf
    return False, buf, buf, buf, buf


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


@compiled
def shuffled_awake(words, at, awake, order):
    """CPython's ``random.shuffle`` of [0, n) from its stream of 32-bit words ``words[at:]``, then
    the awake rows in that order, into ``order[:count]``. Returns (count, next word), or (0, -1)
    if the words ran out."""
    n = awake.shape[0]
    for i in range(n):
        order[i] = i
    for i in range(n - 1, 0, -1):  # Random.shuffle: j = _randbelow(i + 1), swap
        m = i + 1
        k = 0
        while (m >> k) != 0:  # k = m.bit_length()
            k += 1
        while True:  # _randbelow_with_getrandbits: getrandbits(k) until below m
            if at >= words.shape[0]:
                return 0, -1
            r = np.int64(words[at] >> np.uint32(32 - k))
            at += 1
            if r < m:
                break
        order[i], order[r] = order[r], order[i]
    count = 0
    for q in range(n):
        if awake[order[q]]:
            order[count] = order[q]
            count += 1
    return count, at


@compiled
def move(P, states, areas, belts, target_x, walls, wall_start, obstacles, obstacle_start, bounds,
         goals, radii, consts, ints, new, vel, commanded, outside):
    """Each robot's velocity (``forces.motion`` after Eq. 1 summed over the robots it perceives,
    in ascending order, and under rigid contact the limits the robots within reach set, in the
    same order) into ``vel``, its next position (one step at that velocity) into ``new``, its
    commanded speed into ``commanded``, and the rows
    whose new position leaves their area into ``outside``; returns how many rows left. (Output
    arrays given, not returned: numba boxes each returned array through a Python call.)

    A failed robot stays where it is and commands nothing; the others still feel it (Eq. 1) and,
    under rigid contact, it blocks them, unless failed robots are taken off (``ints[3]``)."""
    k = Motion(consts[0], consts[1], consts[2], consts[3], consts[4], consts[5])
    reach = k.v_c * k.dt
    limits = np.empty((P.shape[0] + obstacles.shape[0] if k.footprint > 0.0 else 0, 3))
    grid, cid, start, members, buf = neighbour_search(P, consts, ints)
    n = P.shape[0]
    n_out = 0
    m = n
    hidden = ints[3] != 0
    for i in range(n):
        x, y, s, b, a = P[i, 0], P[i, 1], states[i], belts[i], areas[i]
        if s == FAILED:
            new[i, 0] = x
            new[i, 1] = y
            vel[i, 0] = 0.0
            vel[i, 1] = 0.0
            commanded[i] = 0.0
            continue
        r = radii[s, 0]
        if grid:
            m = candidates(i, cid, start, members, ints[1], ints[2], buf)
        push_x = 0.0
        push_y = 0.0
        n_limits = 0
        for q in range(m):
            j = buf[q]
            if hidden and states[j] == FAILED:
                continue
            push_x, push_y = add_repulsion(push_x, push_y, x - P[j, 0], y - P[j, 1], r)
            if k.footprint > 0.0:
                n_limits = add_robot_limit(limits, n_limits, P[j, 0] - x, P[j, 1] - y,
                                           k.footprint, reach)
        c = combo_index(b, s, a)
        g = (goals[b, 0], goals[b, 1], goals[b, 2], goals[b, 3])  # (a tuple: no array view)
        o = b * N_STATES + s - 1
        vx, vy, speed = motion(s, x, y, push_x, push_y, walls[wall_start[c]:wall_start[c + 1]],
                               radii[s, 1], target_x[i], g, k,
                               obstacles[obstacle_start[o]:obstacle_start[o + 1]], limits, n_limits)
        nx = x + vx * k.dt
        ny = y + vy * k.dt
        vel[i, 0] = vx
        vel[i, 1] = vy
        new[i, 0] = nx
        new[i, 1] = ny
        commanded[i] = speed
        x0, x1, y0, y1 = bounds[b, a, 0], bounds[b, a, 1], bounds[b, a, 2], bounds[b, a, 3]
        if not (x0 <= nx <= x1 and y0 <= ny <= y1):
            outside[n_out] = i
            n_out += 1
    return n_out


@compiled
def contact_filter(P, V, region_state, belts, obstacles, obstacle_start, consts, ints, out):
    """Under rigid contact, the velocities robots at ``P`` achieve when commanded ``V`` from
    outside (the closed loop: a controller's commands, computed from a camera's frame) into
    ``out``: each the closest to its command that keeps its footprint clear of the others and of
    the walls of the region of ``region_state`` (the limits of ``forces.motion``, from the true
    positions). A command that keeps clear is achieved as it is, bit for bit."""
    k = Motion(consts[0], consts[1], consts[2], consts[3], consts[4], consts[5])
    reach = k.v_c * k.dt
    slack = forces.CONTACT_SLACK * k.footprint
    limits = np.empty((P.shape[0] + obstacles.shape[0], 3))
    grid, cid, start, members, buf = neighbour_search(P, consts, ints)
    m = P.shape[0]
    for i in range(P.shape[0]):
        vx, vy = V[i, 0], V[i, 1]
        out[i, 0] = vx
        out[i, 1] = vy
        if vx == 0.0 and vy == 0.0:  # standing still always keeps clear
            continue
        if grid:
            m = candidates(i, cid, start, members, ints[1], ints[2], buf)
        n_limits = 0
        for q in range(m):
            j = buf[q]
            n_limits = add_robot_limit(limits, n_limits, P[j, 0] - P[i, 0], P[j, 1] - P[i, 1],
                                       k.footprint, reach)
        o = belts[i] * N_STATES + region_state[i] - 1
        for wall in obstacles[obstacle_start[o]:obstacle_start[o + 1]]:
            n_limits = forces.add_wall_limit(limits, n_limits, P[i, 0], P[i, 1], wall,
                                             k.footprint / 2.0, reach)
        ux = vx * k.dt
        uy = vy * k.dt
        if not forces.within_limits(ux, uy, limits, n_limits, slack):
            ux, uy = forces.closest_feasible(ux, uy, limits, n_limits, slack)
            out[i, 0] = ux / k.dt
            out[i, 1] = uy / k.dt


@compiled
def pairs(P, states, footprint, touch, consts, ints):
    """(overlapping, touching): how many robot pairs are closer than one footprint diameter, and
    closer than ``touch`` (a diameter and a little: footprints in contact); robots taken off the
    ceiling (failed, ``ints[3]``) are in no pair."""
    grid, cid, start, members, buf = neighbour_search(P, consts, ints)
    hidden = ints[3] != 0
    m = P.shape[0]
    overlapping = 0
    touching = 0
    for i in range(P.shape[0]):
        if hidden and states[i] == FAILED:
            continue
        if grid:
            m = candidates(i, cid, start, members, ints[1], ints[2], buf)
        for q in range(m):
            j = buf[q]
            if j > i and not (hidden and states[j] == FAILED):
                d = distance(P[i, 0], P[i, 1], P[j, 0], P[j, 1])
                if d < footprint - CONTACT_TOLERANCE:
                    overlapping += 1
                if d < touch:
                    touching += 1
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
def central_costs(rxy, rbelt, ixy, ibelt, v_c, v_b, grasp):
    """``allocation.intercept_costs``, compiled."""
    return intercept_costs(rxy, rbelt, ixy, ibelt, v_c, v_b, grasp)


@compiled
def greedy(cost, robot_of, item_of):
    """``allocation.greedy_pairs``, compiled."""
    return greedy_pairs(cost, robot_of, item_of)


class Kernel:
    """The kernels bound to one model's fixed tables: radii by state, walls, goals, constants."""

    def __init__(self, model, grid: bool | None = None):
        floor = model.floor
        self.radii = np.zeros((len(State) + 1, 2))  # row s: (robots, edges) radius in state s
        for state, pair in model.radii.items():
            self.radii[state] = pair
        self.walls, self.wall_start, self.goals = floor.walls, floor.wall_start, floor.goals
        self.obstacles, self.obstacle_start = floor.obstacles, floor.obstacle_start
        self.bounds = floor.rect_bounds.reshape(len(floor.cells), len(ROBOT_AREAS), 4)
        self.n_belts = len(floor.cells)
        self.footprint = model.footprint
        self.dt = model.dt
        self.arrival_margin = model.contact_radius  # see forces.footprint_inside
        self.grid = model.p.n_robots >= GRID_FROM if grid is None else grid
        # the grid: cells at least as wide as every interaction radius, over the floor
        # (and as wide as the reach of rigid contact: a diameter plus two steps)
        reach = model.footprint + 2 * model.motion.v_c * model.dt
        cell = float(max(self.radii.max(), self.footprint * (1 + TOUCH_MARGIN), reach))
        (x0, x1), (y0, y1) = floor.dimensions
        gnx = max(1, math.ceil((x1 - x0) / cell))
        gny = max(1, math.ceil((y1 - y0) / cell))
        # packed in two arrays: numba's dispatch costs ~0.1 µs per argument
        self.consts = np.array([*model.motion, cell, float(x0), float(y0)])
        # (ints[3]: failed robots are taken off the ceiling, failure_mode "remove")
        self.ints = np.array([self.grid, gnx, gny, model.p.failure_mode == "remove"],
                             dtype=np.int64)
        #: allowed[s, a]: a robot in state s may be in area a (``World.allowed_areas``)
        self.allowed = np.zeros((len(State) + 1, len(ROBOT_AREAS)), dtype=np.bool_)
        for s in State:
            for a in model.world.allowed_areas(s):
                if a in ROBOT_AREAS:
                    self.allowed[s, a] = True
        self._words = np.zeros(0, dtype=np.uint32)  # model.random's next 32-bit words
        self._at = 0
        self._order = self._outside = np.empty(0, dtype=np.int64)  # outputs, reused step by step
        self._new = self._vel = self._commanded = np.empty((0, 2))

    def perceive(self, robot_xy, robot_belt, item_xy, item_belt, r_ea, states, areas):
        return perceive(robot_xy, robot_belt, item_xy, item_belt, self.n_belts, r_ea, states,
                        areas, self.bounds, self.arrival_margin)

    def awake_in_order(self, rnd, awake) -> list[int]:
        """The rows with ``awake`` set, in the order ``mesa_adapter.shuffle_do_order(rnd, n)``
        gives (the same permutations, bit for bit), drawing ``rnd``'s 32-bit words in blocks:
        ``rnd`` must serve nothing else (``model.random`` serves only the robots' order)."""
        if len(self._order) != len(awake):
            self._order = np.empty(len(awake), dtype=np.int64)
        while True:
            if len(self._words) - self._at < 4 * len(awake) + 64:
                self._refill(rnd, 8 * len(awake) + 1024)
            count, at = shuffled_awake(self._words, self._at, awake, self._order)
            if at >= 0:
                self._at = at
                return self._order[:count].tolist()
            self._refill(rnd, 2 * len(self._words))  # (a long run of rejections: retry with more)

    def _refill(self, rnd, count: int) -> None:
        # getrandbits(32 k) is k successive 32-bit words, the first the least significant
        fresh = np.frombuffer(rnd.getrandbits(32 * count).to_bytes(4 * count, "little"), dtype="<u4")
        self._words = np.concatenate([self._words[self._at:], fresh])
        self._at = 0

    def move(self, P, states, areas, belts, target_x):
        """(new, commanded, outside): the fleet's next positions, commanded speeds and the rows
        leaving their area, valid until the next call (the arrays are reused; the velocities
        are ``velocities``)."""
        if len(self._new) != len(P):
            self._new, self._outside = np.empty((len(P), 2)), np.empty(len(P), dtype=np.int64)
            self._vel, self._commanded = np.empty((len(P), 2)), np.empty(len(P))
        n_out = move(P, states, areas, belts, target_x, self.walls, self.wall_start, self.obstacles,
                     self.obstacle_start, self.bounds, self.goals, self.radii, self.consts, self.ints,
                     self._new, self._vel, self._commanded, self._outside)
        return self._new, self._commanded, self._outside[:n_out]

    @property
    def velocities(self) -> np.ndarray:
        """The (n, 2) velocities of the last ``move``, in model units per second."""
        return self._vel

    def contact_filter(self, P, V, states, areas, belts) -> np.ndarray:
        """``contact_filter``: the velocities achieved under rigid contact when the robots are
        commanded ``V`` (a robot in an area its state does not allow, or failed, kept within the
        whole navigation area)."""
        region = np.where(self.allowed[states, areas] & (states != FAILED), states,
                          int(State.RETURN))
        out = np.empty_like(V)
        contact_filter(P, V, region, belts, self.obstacles, self.obstacle_start, self.consts,
                       self.ints, out)
        return out

    def pairs(self, P, states=None) -> tuple[int, int]:
        """(overlapping, touching) robot pairs (``states``: the robots' states, to leave out the
        ones taken off the ceiling; None: every robot counts)."""
        if states is None:
            states = np.zeros(len(P), dtype=np.int64)
        over, touch = pairs(P, states, self.footprint, self.footprint * (1 + TOUCH_MARGIN),
                            self.consts, self.ints)
        return int(over), int(touch)

    def crowding(self, P, new, commanded, stall_run):
        return crowding(P, new, commanded, self.dt, stall_run)

    def allocate(self, policy, robot_xy, robot_belt, item_xy, item_belt, v_c, v_b, grasp):
        """``allocation.allocate`` with the cost matrix (and the greedy matching) compiled."""
        cost = central_costs(robot_xy, robot_belt, item_xy, item_belt, v_c, v_b, grasp)
        return choose(policy, cost, greedy)
