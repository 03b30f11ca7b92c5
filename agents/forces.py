"""The robots' virtual forces: Eq. 1-8 and 10 of the paper, vectorised over robots.

Positions are (n, 2) arrays of (x, y). Each function is the plain statement of one equation, so a
test can check it on hand-placed robots; the model calls them once per step for the whole fleet.
"""

from __future__ import annotations

import math

import numpy as np

#: Distance below which a wall is treated as touching: Eq. 2's 1/d would be infinite, so the
#: robot is pushed straight off the wall along the wall's inward normal with force 1/WALL_CONTACT.
WALL_CONTACT = 1e-9


def f_repulsion(d, r):
    """The scalar f(d, r) of Eq. 1: 1/d if d <= r, else 0 (and 0 at d = 0, where it is undefined)."""
    d = np.asarray(d, dtype=float)
    return np.divide(1.0, d, out=np.zeros_like(d), where=(d <= r) & (d > 0))


def perception_radius(working_area: float, n_robots: int) -> float:
    """Eq. 10: OPA = WA / n_robots and r_perc = sqrt(OPA / pi)."""
    return math.sqrt(working_area / n_robots / math.pi)


def pair_geometry(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Differences x_i - x_l and y_i - y_l, and distances d_il, between all robots ((n, n) each)."""
    x, y = positions[:, 0], positions[:, 1]
    dx = x[:, None] - x[None, :]
    dy = y[:, None] - y[None, :]
    return dx, dy, np.sqrt(dx * dx + dy * dy)


def robot_repulsion(dx: np.ndarray, dy: np.ndarray, dist: np.ndarray, radius) -> np.ndarray:
    """Eq. 1 summed over the perceived robots (first sum of Eq. 3 and Eq. 6).

    F_il = (P_i - P_l) / ||P_i - P_l|| * f(d_il, r), for every robot l within radius r of robot i.
    ``radius`` is a scalar or one radius per robot i (r_perc in s1, r_perc_ea otherwise).
    Returns the (n, 2) sum over l of F_il, added in ascending l (``np.bincount`` adds in input
    order), so that a robot summing its neighbours one by one gets the same bits.
    """
    r = np.asarray(radius, dtype=float)
    if r.ndim == 1:
        r = r[:, None]
    i, j = np.nonzero((dist <= r) & (dist > 0))
    return repulsion_of_pairs(i, dx[i, j], dy[i, j], dist[i, j], len(dist))


def repulsion_of_pairs(i: np.ndarray, dx: np.ndarray, dy: np.ndarray, d: np.ndarray,
                       n: int) -> np.ndarray:
    """Eq. 1 for a list of perceived pairs (robot i[k] perceives a robot at x_i - x_l = dx[k],
    y_i - y_l = dy[k], distance d[k]), summed per robot in the order given."""
    weight = 1.0 / (d * d)  # f(d) / d
    return _sum_per_robot(i, weight * dx, weight * dy, n)


def edge_repulsion(positions: np.ndarray, walls: np.ndarray, rows: np.ndarray, radius) -> np.ndarray:
    """Eq. 2 for axis-aligned wall segments (second sum of Eq. 3 and Eq. 6).

    ``walls`` is a (w, 6) array of segments ``x_min, x_max, y_min, y_max, n_x, n_y`` (n = the unit
    normal pointing into the area the wall bounds); ``rows`` (n, k) lists for each robot the walls
    bounding its area, ascending, padded with -1; ``radius`` is one scalar or one radius per robot.
    For a robot at distance d <= r from a wall the force is f(d, r) = 1/d along the direction from
    the wall's nearest point to the robot: for the bottom edge of the working area (y = 0) that is
    exactly [0, f(y_i, r)] of Eq. 2. A robot touching a wall (d < WALL_CONTACT) is pushed along
    the wall's normal instead. Each robot's walls are added in the order of ``rows``.
    """
    rows = np.asarray(rows)
    valid = rows >= 0
    W = walls[np.where(valid, rows, 0)]  # (n, k, 6)
    x, y = positions[:, 0:1], positions[:, 1:2]
    dx = x - np.minimum(np.maximum(x, W[..., 0]), W[..., 1])  # to the nearest point of each wall
    dy = y - np.minimum(np.maximum(y, W[..., 2]), W[..., 3])
    d = np.sqrt(dx * dx + dy * dy)
    r = np.asarray(radius, dtype=float)
    if r.ndim == 1:
        r = r[:, None]
    touching = d < WALL_CONTACT
    d = np.where(touching, WALL_CONTACT, d)
    i, w = np.nonzero(valid & (d <= r))  # robot-major, walls in the order of rows
    dd = d[i, w]
    ux = np.where(touching[i, w], W[i, w, 4], dx[i, w] / dd)
    uy = np.where(touching[i, w], W[i, w, 5], dy[i, w] / dd)
    magnitude = 1.0 / dd
    return _sum_per_robot(i, ux * magnitude, uy * magnitude, len(positions))


def _sum_per_robot(i: np.ndarray, fx: np.ndarray, fy: np.ndarray, n: int) -> np.ndarray:
    """(n, 2) sums of the contributions of rows ``i``, each robot's added in the given order."""
    out = np.zeros((n, 2))
    if i.size:
        out[:, 0] = np.bincount(i, fx, n)
        out[:, 1] = np.bincount(i, fy, n)
    return out


def spring_force(robot_x, item_x, k_a: float) -> np.ndarray:
    """Eq. 5: F_a,im = [k_a (x_m - x_i), 0], the pull of a robot towards its engaged item."""
    fx = k_a * (np.asarray(item_x, dtype=float) - np.asarray(robot_x, dtype=float))
    return np.stack([fx, np.zeros_like(fx)], axis=-1)


def goal_attraction(positions: np.ndarray, goal, c) -> np.ndarray:
    """Eq. 7 (goal U, c = c_ua) and Eq. 8 (goal I, c = c_ic): c (G - P_i) / ||G - P_i||.

    ``goal`` is one point (2,) or one goal per robot (n, 2), ``c`` one constant or one per robot
    (n, 1); a robot exactly at its goal feels 0.
    """
    delta = np.asarray(goal, dtype=float) - positions
    norm = np.sqrt(delta[..., 0] ** 2 + delta[..., 1] ** 2)[..., None]
    return np.divide(c * delta, norm, out=np.zeros_like(delta), where=norm > 0)


def velocity(resultant: np.ndarray, v_c: float) -> np.ndarray:
    """Eq. 4: v_i = R_i / ||R_i|| v_c, and 0 where R_i = [0, 0]."""
    norm = np.sqrt(resultant[..., 0] ** 2 + resultant[..., 1] ** 2)[..., None]
    return np.divide(resultant * v_c, norm, out=np.zeros_like(resultant), where=norm > 0)
