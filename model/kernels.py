"""The per-step whole-fleet computations of the vectorised path, in two interchangeable backends.

Each step the model asks three questions about the whole fleet at once:

* ``perceive``: the vision frame (each robot's engageable items, nearest first, §2.2) and which
  robots have a decision to make this step (the others' ``Robot.step`` would do nothing);
* ``move``: each robot's resultant force (Eq. 1 + 2 -> Eq. 3 in s1, Eq. 6 in s2 with Eq. 5,
  Eq. 7 in s3, Eq. 8 in s4), its velocity (Eq. 4), its next position, and the rows whose next
  position leaves their area (the model then calls ``World.confine`` for those robots);
* ``overlaps``: how many robot pairs' footprints intersect.

``NumpyKernel`` states them with numpy on whole arrays (the functions of ``agents/forces.py``);
``NumbaKernel`` is the same arithmetic as compiled loops (numba, optional). Both add every force
term in the same order as the reference path (``Robot.plan_move``), so all three give the same
bits; ``tests/test_reference.py`` checks it. Choose with the environment variable
``FLEET_KERNEL=numpy|numba`` (default: numba when it is installed).

Neighbour search: all pairs for small fleets; a uniform cell grid (numba) or scipy's cKDTree
(numpy) from ``GRID_FROM`` robots on, where it starts paying off (``docs/performance.md``). The
neighbours of a robot are visited in ascending robot order either way, so the choice does not
change a bit.
"""

from __future__ import annotations

import math
import os

import numpy as np
from scipy.spatial import cKDTree

from agents import forces
from agents.forces import WALL_CONTACT
from agents.state import State
from model.world import Area

try:  # optional: the numpy backend gives the same numbers
    import numba
except ImportError:  # pragma: no cover - exercised by FLEET_KERNEL=numpy and installs without it
    numba = None

#: fleet size from which neighbour search uses a cell grid (numba) / k-d tree (numpy) instead of
#: all pairs: near where it starts paying off (``benchmarks/performance.py``, docs/performance.md)
GRID_FROM = {"numba": 250, "numpy": 100}


class KernelError(ValueError):
    """FLEET_KERNEL names no backend, or one that is not installed."""


class Tables:
    """What the kernels need that is fixed for a model: radii, walls, goals, constants."""

    def __init__(self, model, backend: str):
        self.floor = floor = model.floor
        self.r_state = np.array([model.r_perc, model.r_perc_ea, model.r_perc_ea, model.r_perc_ea])
        self.edge_r = np.asarray(model._edge_radius, dtype=float)
        self.walls = floor.wall_table
        self.combo_walls = floor.combo_walls
        self.rect_bounds = floor.rect_bounds
        self.U, self.I = floor.U, floor.I
        self.k_a, self.c_ua, self.c_ic = model.k_a, model.c_ua, model.c_ic
        self.v_c, self.dt = model.v_c, model.dt
        self.footprint = model.footprint
        # the grid: cells at least as wide as every interaction radius, over the floor
        self.cell = float(max(self.r_state.max(), self.footprint))
        (x0, x1), (y0, y1) = floor.dimensions
        self.gx0, self.gy0 = float(x0), float(y0)
        self.gnx = max(1, math.ceil((x1 - x0) / self.cell))
        self.gny = max(1, math.ceil((y1 - y0) / self.cell))
        self.grid = model.p.n_robots >= GRID_FROM[backend]
        # the same, packed for the compiled kernels (fewer arguments: numba's dispatch costs ~0.1 µs
        # per argument)
        self.consts = np.array([self.k_a, self.c_ua, self.c_ic, self.v_c, self.dt, self.cell,
                                self.gx0, self.gy0, *self.r_state, *self.edge_r])
        self.ints = np.array([self.grid, self.gnx, self.gny], dtype=np.int64)
        self.goals = np.concatenate([self.U, self.I], axis=1)  # (belts, 4): U then I


def awake_mask(states, areas, any_engageable):
    """Robots whose ``Robot.step`` can make a transition this step (the others' does nothing):
    s1 with an engageable item, every s2, s3 in the unload area, s4 back in the working area."""
    return ((states == State.ENGAGE) | ((states == State.COVER) & any_engageable)
            | ((states == State.UNLOAD) & (areas == Area.UA))
            | ((states == State.RETURN) & (areas == Area.WA)))


class NumpyKernel:
    name = "numpy"

    def __init__(self, tables: Tables):
        self.t = tables
        self._geometry = None  # (positions, dx, dy, dist) of the last all-pairs overlap count

    def _pair_geometry(self, P):
        """``forces.pair_geometry(P)``, reused when the robots have not moved since the overlap
        count (the end of a step is where the next one starts)."""
        g = self._geometry
        if g is not None and np.array_equal(g[0], P):
            return g[1:]
        dx, dy, dist = forces.pair_geometry(P)
        self._geometry = (P.copy(), dx, dy, dist)
        return dx, dy, dist

    def awake_in_order(self, rnd, awake) -> list[int]:
        """The rows with ``awake`` set, in the random order Mesa's ``AgentSet.shuffle_do`` would
        call them: ``rnd.shuffle`` of the fleet (its draws depend only on the fleet's size)."""
        order = list(range(len(awake)))
        rnd.shuffle(order)
        return [i for i in order if awake[i]]

    def perceive(self, robot_xy, robot_belt, item_xy, item_belt, r_ea, states, areas):
        """(start, cols, awake): each robot's engageable item columns, nearest first (ties by
        column), as ``cols[start[i]:start[i + 1]]``, and ``awake_mask``."""
        n, m = len(robot_xy), len(item_xy)
        if m:
            delta = item_xy[None, :, :] - robot_xy[:, None, :]
            dist = np.sqrt(delta[..., 0] ** 2 + delta[..., 1] ** 2)
            # condition 1 of §2.2 (within r_ea), the item still below the robot, on its belt
            eligible = ((dist <= r_ea) & (item_xy[None, :, 1] < robot_xy[:, None, 1])
                        & (item_belt[None, :] == robot_belt[:, None]))
            i, k = np.nonzero(eligible)
            order = np.lexsort((k, dist[i, k], i))
            cols = k[order]
            counts = np.bincount(i, minlength=n)
        else:
            cols = np.zeros(0, dtype=np.int64)
            counts = np.zeros(n, dtype=np.int64)
        start = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(counts, out=start[1:])
        return start, cols, awake_mask(states, areas, counts > 0)

    def _pairs(self, P, radius):
        """Perceived pairs (i, l), i-major and l ascending, with x_i - x_l, y_i - y_l, d."""
        if not self.t.grid:
            dx, dy, dist = self._pair_geometry(P)
            i, j = np.nonzero((dist <= radius[:, None]) & (dist > 0))
            return i, dx[i, j], dy[i, j], dist[i, j]
        half = cKDTree(P).query_pairs(float(radius.max()), output_type="ndarray")
        i = np.concatenate([half[:, 0], half[:, 1]])
        j = np.concatenate([half[:, 1], half[:, 0]])
        order = np.lexsort((j, i))
        i, j = i[order], j[order]
        dx, dy = P[i, 0] - P[j, 0], P[i, 1] - P[j, 1]
        d = np.sqrt(dx * dx + dy * dy)
        keep = (d <= radius[i]) & (d > 0)
        return i[keep], dx[keep], dy[keep], d[keep]

    def move(self, P, states, areas, belts, target_x):
        t = self.t
        n = len(P)
        R = forces.repulsion_of_pairs(*self._pairs(P, t.r_state[states - 1]), n)  # Eq. 1
        rows = t.combo_walls[t.floor.combos(belts, states, areas)]
        R += forces.edge_repulsion(P, t.walls, rows, t.edge_r[states - 1])  # Eq. 2
        engaged = np.flatnonzero(states == State.ENGAGE)
        if engaged.size:  # Eq. 5
            R[engaged] += forces.spring_force(P[engaged, 0], target_x[engaged], t.k_a)
        goal_rows = np.flatnonzero(states >= State.UNLOAD)
        if goal_rows.size:  # Eq. 7 towards U in s3, Eq. 8 towards I in s4
            returning = (states[goal_rows] == State.RETURN)[:, None]
            b = belts[goal_rows]
            goals = np.where(returning, t.I[b], t.U[b])
            c = np.where(returning, t.c_ic, t.c_ua)
            R[goal_rows] += forces.goal_attraction(P[goal_rows], goals, c)
        new = P + forces.velocity(R, t.v_c) * t.dt  # Eq. 4
        return new, np.flatnonzero(~t.floor.inside(belts, areas, new))

    def overlaps(self, P) -> int:
        f = self.t.footprint
        if not self.t.grid:
            _, _, dist = self._pair_geometry(P)
            return int((np.count_nonzero(dist < f) - len(P)) // 2)
        half = cKDTree(P).query_pairs(f, output_type="ndarray")
        dx = P[half[:, 0], 0] - P[half[:, 1], 0]
        dy = P[half[:, 0], 1] - P[half[:, 1], 1]
        return int(np.count_nonzero(np.sqrt(dx * dx + dy * dy) < f))


if numba is not None:
    def _jit(fn):
        """Compile ``fn`` (strict IEEE arithmetic: no fastmath, so the bits match numpy's),
        caching the machine code on disk (next to this file, or numba's user cache)."""
        try:
            return numba.njit(cache=True, nogil=True)(fn)
        except RuntimeError:  # no writable cache location: compile once per process instead
            return numba.njit(nogil=True)(fn)

    @_jit
    def _nb_perceive(rxy, rbelt, ixy, ibelt, n_belts, r_ea, states, areas):
        n = rxy.shape[0]
        bstart, bitems = _nb_buckets(ibelt, n_belts)  # the items of each belt, in column order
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
                dx = ixy[k, 0] - rxy[i, 0]
                dy = ixy[k, 1] - rxy[i, 1]
                d = np.sqrt(dx * dx + dy * dy)
                if d <= r_ea and ixy[k, 1] < rxy[i, 1]:
                    if count == cols.shape[0]:
                        cols = np.concatenate((cols, np.empty(count, dtype=np.int64)))
                        dists = np.concatenate((dists, np.empty(count)))
                    # insertion: nearest first, ties by column (k ascending within a belt)
                    p = count
                    while p > first and (dists[p - 1] > d or (dists[p - 1] == d and cols[p - 1] > k)):
                        cols[p] = cols[p - 1]
                        dists[p] = dists[p - 1]
                        p -= 1
                    cols[p] = k
                    dists[p] = d
                    count += 1
            start[i + 1] = count
            s = states[i]
            awake[i] = (s == 2 or (s == 1 and count > first) or (s == 3 and areas[i] == 1)
                        or (s == 4 and areas[i] == 0))
        return start, cols[:count].copy(), awake

    @_jit
    def _nb_awake_in_order(words, at, awake):
        """CPython's ``random.shuffle`` of [0, n) from its stream of 32-bit words, then the awake
        rows in that order. Returns (rows, next word) or (rows, -1) if the words ran out."""
        n = awake.shape[0]
        order = np.arange(n)
        for i in range(n - 1, 0, -1):  # Random.shuffle: j = _randbelow(i + 1), swap
            m = i + 1
            k = 0
            while (m >> k) != 0:  # k = m.bit_length()
                k += 1
            while True:  # _randbelow_with_getrandbits: getrandbits(k) until below m
                if at >= words.shape[0]:
                    return order[:0], -1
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
        return order[:count], at

    @_jit
    def _nb_buckets(keys, n_buckets):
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

    @_jit
    def _nb_grid(P, cell, gx0, gy0, gnx, gny):
        """Cell of each robot and the robots of each cell (ascending), by counting sort."""
        n = P.shape[0]
        cid = np.empty(n, dtype=np.int64)
        for i in range(n):
            cx = min(max(int((P[i, 0] - gx0) / cell), 0), gnx - 1)
            cy = min(max(int((P[i, 1] - gy0) / cell), 0), gny - 1)
            cid[i] = cy * gnx + cx
        start, members = _nb_buckets(cid, gnx * gny)
        return cid, start, members

    @_jit
    def _nb_candidates(i, cid, start, members, gnx, gny, buf):
        """Robots in the 3 x 3 cells around robot i (itself included), ascending, into buf."""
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

    @_jit
    def _nb_move(P, states, areas, belts, target_x, walls, combo_walls, rect_bounds, goals,
                 consts, ints):
        k_a, c_ua, c_ic, v_c, dt = consts[0], consts[1], consts[2], consts[3], consts[4]
        cell, gx0, gy0 = consts[5], consts[6], consts[7]
        r_state, edge_r = consts[8:12], consts[12:16]
        grid, gnx, gny = ints[0] != 0, ints[1], ints[2]
        n = P.shape[0]
        new = np.empty((n, 2))
        outside = np.empty(n, dtype=np.int64)
        n_out = 0
        buf = np.arange(n)
        m = n
        cid, start, members = buf, buf, buf  # (typed; replaced when the grid is used)
        if grid:
            cid, start, members = _nb_grid(P, cell, gx0, gy0, gnx, gny)
        for i in range(n):
            x, y = P[i, 0], P[i, 1]
            s = states[i]
            r = r_state[s - 1]
            if grid:
                m = _nb_candidates(i, cid, start, members, gnx, gny, buf)
            fx = 0.0
            fy = 0.0
            for q in range(m):  # Eq. 1, neighbours in ascending order
                j = buf[q]
                dx = x - P[j, 0]
                dy = y - P[j, 1]
                d = np.sqrt(dx * dx + dy * dy)
                if d <= r and d > 0:
                    w = 1.0 / (d * d)
                    fx += w * dx
                    fy += w * dy
            ex = 0.0
            ey = 0.0
            re = edge_r[s - 1]
            combo = (belts[i] * 4 + s - 1) * 3 + areas[i]
            for q in range(combo_walls.shape[1]):  # Eq. 2, walls in table order
                k = combo_walls[combo, q]
                if k < 0:
                    break
                wx = x - min(max(x, walls[k, 0]), walls[k, 1])
                wy = y - min(max(y, walls[k, 2]), walls[k, 3])
                d = np.sqrt(wx * wx + wy * wy)
                touching = d < WALL_CONTACT
                if touching:
                    d = WALL_CONTACT
                if d <= re:
                    if touching:
                        ux, uy = walls[k, 4], walls[k, 5]
                    else:
                        ux, uy = wx / d, wy / d
                    mag = 1.0 / d
                    ex += ux * mag
                    ey += uy * mag
            rx = fx + ex
            ry = fy + ey
            if s == 2:  # Eq. 5
                rx = rx + k_a * (target_x[i] - x)
                ry = ry + 0.0
            elif s >= 3:  # Eq. 7 towards U, Eq. 8 towards I
                b = belts[i]
                if s == 4:
                    gx, gy, c = goals[b, 2], goals[b, 3], c_ic
                else:
                    gx, gy, c = goals[b, 0], goals[b, 1], c_ua
                dx, dy = gx - x, gy - y
                norm = np.sqrt(dx * dx + dy * dy)
                if norm > 0:
                    rx = rx + c * dx / norm
                    ry = ry + c * dy / norm
                else:
                    rx = rx + 0.0
                    ry = ry + 0.0
            norm = np.sqrt(rx * rx + ry * ry)  # Eq. 4
            vx = vy = 0.0
            if norm > 0:
                vx = rx * v_c / norm
                vy = ry * v_c / norm
            nx = x + vx * dt
            ny = y + vy * dt
            new[i, 0] = nx
            new[i, 1] = ny
            bd = rect_bounds[belts[i] * 3 + areas[i]]
            if not (bd[0] <= nx <= bd[1] and bd[2] <= ny <= bd[3]):
                outside[n_out] = i
                n_out += 1
        return new, outside[:n_out]

    @_jit
    def _nb_overlaps(P, f, consts, ints):
        cell, gx0, gy0 = consts[5], consts[6], consts[7]
        grid, gnx, gny = ints[0] != 0, ints[1], ints[2]
        n = P.shape[0]
        buf = np.arange(n)
        m = n
        cid, start, members = buf, buf, buf
        if grid:
            cid, start, members = _nb_grid(P, cell, gx0, gy0, gnx, gny)
        count = 0
        for i in range(n):
            if grid:
                m = _nb_candidates(i, cid, start, members, gnx, gny, buf)
            for q in range(m):
                j = buf[q]
                if j > i:
                    dx = P[i, 0] - P[j, 0]
                    dy = P[i, 1] - P[j, 1]
                    if np.sqrt(dx * dx + dy * dy) < f:
                        count += 1
        return count


class NumbaKernel:
    name = "numba"

    def __init__(self, tables: Tables):
        if numba is None:
            raise KernelError("the numba kernels need numba (pip install numba)")
        self.t = tables
        self._words = np.zeros(0, dtype=np.uint32)  # model.random's next 32-bit words
        self._at = 0

    def awake_in_order(self, rnd, awake) -> list[int]:
        """As ``NumpyKernel.awake_in_order`` (the same permutations, bit for bit), drawing
        ``rnd``'s 32-bit words in blocks: ``rnd`` must serve nothing else (``model.random``
        serves only the robots' order)."""
        while True:
            if len(self._words) - self._at < 4 * len(awake) + 64:
                self._refill(rnd, 8 * len(awake) + 1024)
            rows, at = _nb_awake_in_order(self._words, self._at, awake)
            if at >= 0:
                self._at = at
                return rows.tolist()
            self._refill(rnd, 2 * len(self._words))  # (a long run of rejections: retry with more)

    def _refill(self, rnd, count: int) -> None:
        # getrandbits(32 k) is k successive 32-bit words, the first the least significant
        fresh = np.frombuffer(rnd.getrandbits(32 * count).to_bytes(4 * count, "little"), dtype="<u4")
        self._words = np.concatenate([self._words[self._at:], fresh])
        self._at = 0

    def perceive(self, robot_xy, robot_belt, item_xy, item_belt, r_ea, states, areas):
        return _nb_perceive(robot_xy, robot_belt, item_xy, item_belt, len(self.t.U), r_ea,
                            states, areas)

    def move(self, P, states, areas, belts, target_x):
        t = self.t
        return _nb_move(P, states, areas, belts, target_x, t.walls, t.combo_walls, t.rect_bounds,
                        t.goals, t.consts, t.ints)

    def overlaps(self, P) -> int:
        t = self.t
        return int(_nb_overlaps(P, t.footprint, t.consts, t.ints))


BACKENDS = {"numpy": NumpyKernel, "numba": NumbaKernel}


def default_backend() -> str:
    """``FLEET_KERNEL`` if set, else numba when installed, else numpy."""
    name = os.environ.get("FLEET_KERNEL", "").strip().lower()
    if name:
        if name not in BACKENDS:
            raise KernelError(f"FLEET_KERNEL={name!r}: allowed values are numba, numpy")
        if name == "numba" and numba is None:
            raise KernelError("FLEET_KERNEL=numba: numba is not installed (pip install numba), "
                              "or use FLEET_KERNEL=numpy")
        return name
    return "numba" if numba is not None else "numpy"


def make_kernel(model, backend: str | None = None):
    """The kernels for ``model``: ``backend`` 'numba' or 'numpy', or ``default_backend()``."""
    backend = backend or default_backend()
    return BACKENDS[backend](Tables(model, backend))
