"""The shapes of a floor: rectangles (the areas of Fig. 2a, and obstacles), discs and polygons
(obstacles only, beyond the paper).

An *obstacle* is a place in a working area that no footprint enters: a pillar, a lamp, a duct.
Each shape gives what the rest of the model needs of it:

* ``walls()``: its boundary as rows of the wall table (``WALL_COLUMNS``), which Eq. 2 and rigid
  contact read (``agents.forces.edge_repulsion``): a rectangle's four sides, a polygon's
  sides, a disc's centre with its radius, each with its normal out of the shape;
* ``gap2(xs, ys)``: the squared distance of points from the shape (0 on or inside it), for
  placing robots clear of it and for the invariant checker;
* ``area``, ``distance(x, y)``, ``bbox()``, ``scaled(L)`` and the text of a layout file (``toml()``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: a wall is a row of seven numbers: a segment from (x_a, y_a) to (x_b, y_b), n its unit normal
#: into the free side, and its shape: 0 a straight side along an axis, stored with x_a <= x_b and
#: y_a <= y_b (its nearest point to a robot: a clamp); ``SLANTED`` a side at a slant, from one
#: corner to the next; above 0 a disc of that radius (the segment is its centre, x_a = x_b and
#: y_a = y_b). ``agents.forces.edge_repulsion`` reads them.
WALL_COLUMNS = ("x_a", "x_b", "y_a", "y_b", "n_x", "n_y", "shape")
SLANTED = -1.0


@dataclass(frozen=True)
class Rect:
    x0: float
    x1: float
    y0: float
    y1: float

    @property
    def size(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    @property
    def centre(self) -> tuple[float, float]:
        return ((self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2)

    def contains(self, x: float, y: float) -> bool:
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1

    def clip(self, x: float, y: float) -> tuple[float, float]:
        return min(max(x, self.x0), self.x1), min(max(y, self.y0), self.y1)

    def side(self, name: str) -> tuple[str, float, float, float]:
        """(axis held fixed, its value, lo, hi of the other coordinate) for one side."""
        return {
            "left": ("x", self.x0, self.y0, self.y1),
            "right": ("x", self.x1, self.y0, self.y1),
            "bottom": ("y", self.y0, self.x0, self.x1),
            "top": ("y", self.y1, self.x0, self.x1),
        }[name]

    # -- as an obstacle ----------------------------------------------------------------------
    @property
    def area(self) -> float:
        return self.size

    def walls(self) -> list[tuple[float, ...]]:
        """The four sides, left, right, bottom, top, each with its normal out of the rectangle."""
        return [(self.x0, self.x0, self.y0, self.y1, -1.0, 0.0, 0.0),
                (self.x1, self.x1, self.y0, self.y1, 1.0, 0.0, 0.0),
                (self.x0, self.x1, self.y0, self.y0, 0.0, -1.0, 0.0),
                (self.x0, self.x1, self.y1, self.y1, 0.0, 1.0, 0.0)]

    def gap2(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        gx = xs - np.clip(xs, self.x0, self.x1)
        gy = ys - np.clip(ys, self.y0, self.y1)
        return gx * gx + gy * gy

    def distance(self, x: float, y: float) -> float:
        return math.hypot(x - min(max(x, self.x0), self.x1), y - min(max(y, self.y0), self.y1))

    def bbox(self) -> Rect:
        return self

    def corners(self) -> list[tuple[float, float]]:
        return [(self.x0, self.y0), (self.x1, self.y0), (self.x1, self.y1), (self.x0, self.y1)]

    def scaled(self, L: float) -> Rect:
        return Rect(self.x0 * L, self.x1 * L, self.y0 * L, self.y1 * L)

    def toml(self) -> str:
        return toml_numbers((self.x0, self.x1, self.y0, self.y1))


@dataclass(frozen=True)
class Disc:
    """A round obstacle: centre (x, y), radius r."""

    x: float
    y: float
    r: float

    @property
    def area(self) -> float:
        return math.pi * self.r * self.r

    def walls(self) -> list[tuple[float, ...]]:
        # (its normal is the direction from the centre to the robot: ``agents.forces.shape_point``)
        return [(self.x, self.x, self.y, self.y, 0.0, 0.0, self.r)]

    def gap2(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        g = np.maximum(np.hypot(xs - self.x, ys - self.y) - self.r, 0.0)
        return g * g

    def distance(self, x: float, y: float) -> float:
        return max(math.hypot(x - self.x, y - self.y) - self.r, 0.0)

    def bbox(self) -> Rect:
        return Rect(self.x - self.r, self.x + self.r, self.y - self.r, self.y + self.r)

    def scaled(self, L: float) -> Disc:
        return Disc(self.x * L, self.y * L, self.r * L)

    def toml(self) -> str:
        return "{ disc = " + toml_numbers((self.x, self.y, self.r)) + " }"


@dataclass(frozen=True)
class Polygon:
    """A polygonal obstacle: its corners in order (either way round), a simple polygon (its
    sides do not cross), convex or not."""

    points: tuple[tuple[float, float], ...]

    @property
    def signed_area(self) -> float:
        """Positive when the corners go counter-clockwise (the shoelace formula)."""
        p = self.points
        return 0.5 * sum(p[i - 1][0] * p[i][1] - p[i][0] * p[i - 1][1] for i in range(len(p)))

    @property
    def area(self) -> float:
        return abs(self.signed_area)

    def sides(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        p = self.points
        return [(p[i], p[(i + 1) % len(p)]) for i in range(len(p))]

    def walls(self) -> list[tuple[float, ...]]:
        """Each side, from one corner to the next, its normal out of the polygon."""
        turn = 1.0 if self.signed_area > 0 else -1.0  # counter-clockwise: outward is right
        rows = []
        for (ax, ay), (bx, by) in self.sides():
            ex, ey = bx - ax, by - ay
            norm = math.hypot(ex, ey)
            nx, ny = turn * ey / norm, -turn * ex / norm
            if ax == bx or ay == by:  # (parallel to an axis: stored low to high, as a rectangle's)
                rows.append((min(ax, bx), max(ax, bx), min(ay, by), max(ay, by), nx, ny, 0.0))
            else:
                rows.append((ax, bx, ay, by, nx, ny, SLANTED))
        return rows

    def contains(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Whether each point is inside (even-odd rule)."""
        inside = np.zeros(np.shape(xs), dtype=bool)
        for (ax, ay), (bx, by) in self.sides():
            crosses = (ay > ys) != (by > ys)
            with np.errstate(divide="ignore", invalid="ignore"):
                at = ax + (ys - ay) * (bx - ax) / (by - ay)
            inside ^= crosses & (xs < at)
        return inside

    def gap2(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
        best = np.full(np.shape(xs), np.inf)
        for (ax, ay), (bx, by) in self.sides():
            best = np.minimum(best, _segment_gap2(xs, ys, ax, ay, bx, by))
        return np.where(self.contains(xs, ys), 0.0, best)

    def distance(self, x: float, y: float) -> float:
        return float(np.sqrt(self.gap2(np.array([x]), np.array([y]))[0]))

    def bbox(self) -> Rect:
        xs, ys = zip(*self.points)
        return Rect(min(xs), max(xs), min(ys), max(ys))

    def scaled(self, L: float) -> Polygon:
        return Polygon(tuple((x * L, y * L) for x, y in self.points))

    def toml(self) -> str:
        return "{ polygon = [" + ", ".join(toml_numbers(p) for p in self.points) + "] }"

    def problem(self) -> str | None:
        """Why this is not a simple polygon with an area, or None."""
        n = len(self.points)
        if n < 3:
            return "needs at least 3 corners"
        sides = self.sides()
        for i in range(n):
            for j in range(i + 1, n):
                if j == i + 1 or (i == 0 and j == n - 1):  # neighbours share a corner
                    continue
                if _segments_meet(*sides[i], *sides[j]):
                    return f"has sides {i + 1} and {j + 1} crossing (its corners must go round once)"
        if abs(self.signed_area) <= 1e-12:
            return "has no area"
        return None


Obstacle = Rect | Disc | Polygon


def obstacle_gap(a: Obstacle, b: Obstacle) -> float:
    """How far apart two obstacles are (0 if they touch or overlap)."""
    if isinstance(a, Disc) and isinstance(b, Disc):
        return max(math.hypot(a.x - b.x, a.y - b.y) - a.r - b.r, 0.0)
    if isinstance(a, Disc):
        a, b = b, a
    if isinstance(b, Disc):
        return max(a.distance(b.x, b.y) - b.r, 0.0)
    pa, pb = _as_polygon(a), _as_polygon(b)
    for p, q in ((pa, pb), (pb, pa)):  # a corner of one on or inside the other
        xs, ys = np.array(q.points).T
        if (p.gap2(xs, ys) == 0.0).any():
            return 0.0
    return min(math.sqrt(float(_segment_gap2(np.array([x]), np.array([y]), *s[0], *s[1])[0]))
               for p, q in ((pa, pb), (pb, pa)) for x, y in p.points for s in q.sides())


def overlap(a: Obstacle, b: Obstacle) -> bool:
    """Whether two obstacles share more than a boundary: rectangles that only touch side to side
    do not (one wall between them, as a pillar beside a pillar); any other pair that touches
    does."""
    if isinstance(a, Rect) and isinstance(b, Rect):
        return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1
    return obstacle_gap(a, b) == 0.0


def _as_polygon(o: Rect | Polygon) -> Polygon:
    return Polygon(tuple(o.corners())) if isinstance(o, Rect) else o


def _segment_gap2(xs, ys, ax, ay, bx, by):
    ex, ey = bx - ax, by - ay
    t = np.clip(((xs - ax) * ex + (ys - ay) * ey) / (ex * ex + ey * ey), 0.0, 1.0)
    gx, gy = xs - (ax + t * ex), ys - (ay + t * ey)
    return gx * gx + gy * gy


def _segments_meet(a, b, c, d) -> bool:
    """Whether segments ab and cd share a point."""
    def orient(p, q, r):
        v = (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
        return (v > 0) - (v < 0)

    def on(p, q, r):  # r on segment pq, given the three in a line
        return min(p[0], q[0]) <= r[0] <= max(p[0], q[0]) and min(p[1], q[1]) <= r[1] <= max(p[1], q[1])

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    if o1 != o2 and o3 != o4:
        return True
    return ((o1 == 0 and on(a, b, c)) or (o2 == 0 and on(a, b, d)) or (o3 == 0 and on(c, d, a))
            or (o4 == 0 and on(c, d, b)))


def toml_numbers(values) -> str:
    """``values`` as a TOML list, each to the last bit (``repr``): read back, the same numbers."""
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"
