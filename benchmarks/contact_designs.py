"""Two designs of rigid robot-robot contact, measured side by side ("robots that cannot pass
through each other").

One command (by hand; nothing here asserts a number)::

    python benchmarks/contact_designs.py [--quick]

The scenario: a crowd pressing on one point
--------------------------------------------
Robots are discs of diameter D = 0.1 L in a box walled on all four sides: 1 x 2.5 L for up to 34
robots, scaled up (same aspect) for bigger fleets so that the density stays that of 34 robots in
1 x 2.5 L. They start at random positions (seeded, no footprint closer than 0.01 L to another or to
a wall). A quarter of them, drawn at random, are *parked*: they command zero velocity all run. The
others command v_c = 0.1 L/s straight at one goal point, centred one diameter above the middle of
the bottom wall. Steps are dt = 0.05 s (20 per second), long enough for the farthest robot to reach
the goal (at most ``MAX_STEPS``): the movers pile up into a jam around the goal, pressed against
the wall and against the parked robots in their way.

The designs
-----------
* **A (projection)**: the project's rigid contact (``agents/forces.py``): from the same frame of
  positions, each robot's displacement is the point nearest its commanded one that meets
  n.u <= max(gap, 0) / 2 for every neighbour and n.u <= gap for every wall (``add_robot_limit``,
  ``add_wall_limit``, ``closest_feasible``), compiled into a small numba loop here with a cell grid
  for the neighbours. Under *FleetModel* the secondary table times the project's own ``m.step()``
  (the paper's world, all its rules) with ``contact="rigid"`` against ``"none"``.
* **B (Chipmunk2D through pymunk)**, the way ARGoS's dynamics2d engine drives a foot-bot: a
  dynamic body (mass 1.6, friction 0.7, no elasticity) per robot, a kinematic *control body* whose
  velocity is set to the command, joined by a pivot joint and a gear joint with max_bias 0 and
  max_force 15 (ARGoS's FOOTBOT_MAX_FORCE / _TORQUE); walls are static segments (friction 1);
  ten ``space.step(dt / 10)`` per step (ARGoS's default 10 iterations). ``B velocity``: no
  joint, each body's velocity is overwritten with its command at the start of each step (a motor
  of unbounded force that lets go during the step's ten substeps). Chipmunk's collision slop is
  set to ``SLOP`` (its default, 0.1, would tolerate overlaps as deep as a whole diameter here).
  Commands are set and positions read with ``pymunk.batch`` (no per-body Python loop).

How to read the table
---------------------
* ``us/step``: wall time of one step (commands, contact, positions back), median of the repeats;
* ``max overlap``: the deepest that two footprints ever overlapped (D - distance, L), over the run.
  A's is rounding only (``forces.CONTACT_SLACK`` = 1e-12 L per limit and step), but nothing undoes
  it: in a jam that lasts it creeps up by ~1e-12 L per step (200 robots: ~1e-9 after 2000 steps);
* ``max wall pen.``: the deepest a footprint ever reached past a wall (L);
* ``parked moved``: the farthest any zero-command robot was ever from where it started (L):
  0 means no robot can push another; anything else is robots shoving parked ones aside;
* ``deterministic``: the repeats (same inputs, one process) and one more run in a fresh process
  all ended on the very same bits of every position.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numba  # noqa: E402
import numpy as np  # noqa: E402
import pymunk  # noqa: E402
import pymunk.batch as pb  # noqa: E402

import model.compiling  # noqa: E402,F401  (hands the rules of agents/ to numba, as the kernels do)
from agents.forces import CONTACT_SLACK, add_wall_limit, closest_feasible, robot_limits  # noqa: E402
from agents.state import State  # noqa: E402

D = 0.1  # footprint diameter, L
R = D / 2
V_C = 0.1  # commanded speed, L/s
DT = 0.05  # s per step
REACH = V_C * DT  # longest step, L
CELL = D + 2 * REACH  # grid cell: farther than this, two robots cannot touch within a step
PARKED_SHARE = 0.25
START_GAP = 0.01  # L of clearance between footprints (and walls) at the start
MAX_STEPS = 1500

# Chipmunk, ARGoS-like
MASS = 1.6
MAX_FORCE = 15.0
MAX_TORQUE = 15.0
SUBSTEPS = 10
SLOP = 1e-4  # L of overlap Chipmunk leaves uncorrected (0.1 % of D)

FULL = dict(sizes=[16, 34, 200, 1000], repeats=5, steps=None)
QUICK = dict(sizes=[16, 34, 200], repeats=3, steps=120)
DESIGNS = ["A projection", "B pivot (ARGoS)", "B velocity"]


# -- the scenario -------------------------------------------------------------------------------
def box(n):
    """Width and height of the walled box for n robots."""
    s = math.sqrt(max(n, 34) / 34)
    return 1.0 * s, 2.5 * s


def walls_of(w, h):
    """The four walls as forces' segments (x_min, x_max, y_min, y_max, n_x, n_y), n inward."""
    return np.array([[0, w, 0, 0, 0, 1], [0, w, h, h, 0, -1],
                     [0, 0, 0, h, 1, 0], [w, w, 0, h, -1, 0]], dtype=np.float64)


def scenario(n, seed=1):
    """(start positions (n, 2), parked mask, goal, w, h): random, non-overlapping."""
    w, h = box(n)
    rng = np.random.default_rng(seed)
    P = np.empty((n, 2))
    k = 0
    lo = R + START_GAP
    while k < n:
        p = rng.uniform((lo, lo), (w - lo, h - lo))
        if k == 0 or np.min(np.hypot(*(P[:k] - p).T)) >= D + START_GAP:
            P[k] = p
            k += 1
    parked = np.zeros(n, dtype=np.bool_)
    parked[rng.choice(n, size=round(PARKED_SHARE * n), replace=False)] = True
    return P, parked, np.array([w / 2, D]), w, h


def steps_for(n):
    w, h = box(n)
    return min(MAX_STEPS, math.ceil(1.1 * math.hypot(w / 2, h) / REACH))


@numba.njit(cache=False)
def commands(P, parked, goal, out):
    """Each robot's commanded velocity: v_c towards the goal, 0 if parked (or at the goal)."""
    for i in range(P.shape[0]):
        dx = goal[0] - P[i, 0]
        dy = goal[1] - P[i, 1]
        d = math.sqrt(dx * dx + dy * dy)
        if parked[i] or d == 0.0:
            out[i, 0] = 0.0
            out[i, 1] = 0.0
        else:
            out[i, 0] = V_C * dx / d
            out[i, 1] = V_C * dy / d


@numba.njit(cache=False)
def grid(P, w, h):
    """Counting sort of the robots into cells of CELL: members[start[c]:start[c + 1]]."""
    nx = int(w / CELL) + 1
    ny = int(h / CELL) + 1
    n = P.shape[0]
    cx = np.empty(n, dtype=np.int64)
    cy = np.empty(n, dtype=np.int64)
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    for i in range(n):
        cx[i] = min(max(int(P[i, 0] / CELL), 0), nx - 1)
        cy[i] = min(max(int(P[i, 1] / CELL), 0), ny - 1)
        start[cy[i] * nx + cx[i] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    members = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cy[i] * nx + cx[i]
        members[fill[c]] = i
        fill[c] += 1
    return nx, ny, cx, cy, start, members


# -- design A: the project's projection ---------------------------------------------------------
@numba.njit(cache=False)
def step_a(P, V, walls, w, h, limits, new, rows, states):
    """One step of design A for every robot, all from the frame P; returns nothing (into new).
    The robots in the 3 x 3 cells around a robot set their limits through the project's own loop
    (``robot_limits``), in cell order."""
    nx, ny, cx, cy, start, members = grid(P, w, h)
    for i in range(P.shape[0]):
        x = P[i, 0]
        y = P[i, 1]
        count = 0
        for gy in range(max(cy[i] - 1, 0), min(cy[i] + 2, ny)):
            for gx in range(max(cx[i] - 1, 0), min(cx[i] + 2, nx)):
                c = gy * nx + gx
                for q in range(start[c], start[c + 1]):
                    if members[q] != i:
                        rows[count] = members[q]
                        count += 1
        m = robot_limits(x, y, P, rows, count, states, False, D, REACH, limits)
        for k in range(walls.shape[0]):
            m = add_wall_limit(limits, m, x, y, walls[k], R, REACH)
        ux, uy = closest_feasible(V[i, 0] * DT, V[i, 1] * DT, limits, m, CONTACT_SLACK * D)
        new[i, 0] = x + ux
        new[i, 1] = y + uy


class Projection:
    def __init__(self, P0, w, h):
        self.P = P0.copy()
        self.new = np.empty_like(P0)
        self.walls = walls_of(w, h)
        self.w, self.h = w, h
        self.limits = np.empty((P0.shape[0] + 4, 3))
        self.rows = np.empty(P0.shape[0], dtype=np.int64)  # one robot's neighbours
        # every robot in s1, none taken off the ceiling (none unseen)
        self.states = np.full(P0.shape[0], int(State.COVER), dtype=np.int64)

    def step(self, V):
        step_a(self.P, V, self.walls, self.w, self.h, self.limits, self.new, self.rows,
               self.states)
        self.P, self.new = self.new, self.P
        return self.P


# -- design B: Chipmunk2D -------------------------------------------------------------------------
class Chipmunk:
    """pymunk space of the fleet; ``pivot``: ARGoS's control body and joints, else velocities."""

    def __init__(self, P0, w, h, pivot):
        self.pivot = pivot
        self.space = space = pymunk.Space()
        space.collision_slop = SLOP
        for a, b in [((0, 0), (w, 0)), ((w, 0), (w, h)), ((w, h), (0, h)), ((0, h), (0, 0))]:
            seg = pymunk.Segment(space.static_body, a, b, 0.0)
            seg.friction, seg.elasticity = 1.0, 0.0
            space.add(seg)
        self.robots = []
        self.controls = []
        for x, y in P0:
            body = pymunk.Body(MASS, pymunk.moment_for_circle(MASS, 0.0, R))
            body.position = float(x), float(y)
            shape = pymunk.Circle(body, R)
            shape.friction, shape.elasticity = 0.7, 0.0
            space.add(body, shape)
            self.robots.append(body)
            if pivot:
                control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
                control.position = body.position
                linear = pymunk.PivotJoint(body, control, (0, 0), (0, 0))
                angular = pymunk.GearJoint(body, control, 0.0, 1.0)
                linear.max_bias, linear.max_force = 0.0, MAX_FORCE
                angular.max_bias, angular.max_force = 0.0, MAX_TORQUE
                space.add(control, linear, angular)
                self.controls.append(control)
        # rows of the batch records (native body order) of the robots and their control bodies
        self.fields = pb.BodyFields.BODY_ID | pb.BodyFields.POSITION | pb.BodyFields.VELOCITY
        layout = pb.get_body_layout(self.fields)
        self.stride = layout.float_stride
        self.at_p = layout[pb.BodyFields.POSITION][0]
        self.at_v = layout[pb.BodyFields.VELOCITY][0]
        self.buf = pb.Buffer()
        pb.get_space_bodies(space, self.fields, self.buf)
        ids = np.frombuffer(self.buf.int_buf(), dtype=np.uintp)
        row = {int(i): r for r, i in enumerate(ids)}
        self.rows = np.array([row[b.id] for b in self.robots])
        self.ctrl_rows = np.array([row[b.id] for b in (self.controls if pivot else self.robots)])
        self.out = pb.Buffer()
        self.vfields = pb.BodyFields.VELOCITY

    def _records(self):
        self.buf.clear()
        pb.get_space_bodies(self.space, self.fields, self.buf)
        return np.frombuffer(self.buf.float_buf(), dtype=np.float64).reshape(-1, self.stride)

    def _set_velocities(self, V):
        rec = self._records()
        vel = rec[:, self.at_v:self.at_v + 2].copy()
        vel[self.ctrl_rows] = V
        self.out.set_float_buf(vel)  # VELOCITY only: 2 floats per body
        pb.set_space_bodies(self.space, self.vfields, self.out)

    def step(self, V):
        self._set_velocities(V)  # of the control bodies (pivot), else of the robots themselves
        for _ in range(SUBSTEPS):
            self.space.step(DT / SUBSTEPS)
        rec = self._records()
        return rec[self.rows, self.at_p:self.at_p + 2]


def make(design, P0, w, h):
    if design == "A projection":
        return Projection(P0, w, h)
    return Chipmunk(P0, w, h, pivot=design.startswith("B pivot"))


# -- fidelity ---------------------------------------------------------------------------------------
@numba.njit(cache=False)
def fidelity(P, P0, parked, w, h):
    """(deepest overlap of two footprints, deepest wall penetration, farthest parked robot)."""
    nx, ny, cx, cy, start, members = grid(P, w, h)
    overlap = 0.0
    wall = 0.0
    moved = 0.0
    for i in range(P.shape[0]):
        x = P[i, 0]
        y = P[i, 1]
        wall = max(wall, R - x, x + R - w, R - y, y + R - h)
        if parked[i]:
            moved = max(moved, math.sqrt((x - P0[i, 0]) ** 2 + (y - P0[i, 1]) ** 2))
        for gy in range(max(cy[i] - 1, 0), min(cy[i] + 2, ny)):
            for gx in range(max(cx[i] - 1, 0), min(cx[i] + 2, nx)):
                c = gy * nx + gx
                for q in range(start[c], start[c + 1]):
                    j = members[q]
                    if j > i:
                        d = math.sqrt((P[j, 0] - x) ** 2 + (P[j, 1] - y) ** 2)
                        overlap = max(overlap, D - d)
    return overlap, wall, moved


def run(design, n, steps, measure=True):
    """One run: (seconds per step, overlap, wall penetration, parked moved, final positions)."""
    P0, parked, goal, w, h = scenario(n)
    sim = make(design, P0, w, h)
    P = P0.copy()
    V = np.zeros_like(P0)
    worst = np.zeros(3)
    spent = 0.0
    for _ in range(steps):
        t = time.perf_counter()
        commands(P, parked, goal, V)
        P = sim.step(V)
        spent += time.perf_counter() - t
        if measure:
            worst = np.maximum(worst, fidelity(P, P0, parked, w, h))
    return spent / steps, *worst, np.ascontiguousarray(P)


def digest(P):
    return hashlib.sha256(np.ascontiguousarray(P, dtype=np.float64).tobytes()).hexdigest()


def in_fresh_process(design, n, steps):
    out = subprocess.run([sys.executable, __file__, "--child", design, str(n), str(steps)],
                         capture_output=True, text=True, check=True)
    return out.stdout.strip().splitlines()[-1]


def fleet_model_table(sizes, repeats, steps):
    """µs per FleetModel.step(), contact "rigid" against "none" (the paper's world, its rules)."""
    from model.fleet import FleetModel
    rows = []
    for n in sizes:
        belts = max(1, math.ceil(n / 16)) if n > 34 else 1
        per = {}
        for contact in ("none", "rigid"):
            times = []
            for _ in range(repeats):
                m = FleetModel(rng=1, n_robots=n, belts=belts, contact=contact,
                               corridor_rule=False)
                for _ in range(20):  # warm-up (and numba's first call)
                    m.step()
                t = time.perf_counter()
                for _ in range(steps):
                    m.step()
                times.append((time.perf_counter() - t) / steps)
            per[contact] = statistics.median(times) * 1e6
        rows.append((n, belts, per["none"], per["rigid"]))
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small version (< 1 min)")
    ap.add_argument("--child", nargs=3, metavar=("DESIGN", "N", "STEPS"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(digest(run(a.child[0], int(a.child[1]), int(a.child[2]), measure=False)[-1]))
        return
    cfg = QUICK if a.quick else FULL
    print(f"pymunk {pymunk.version} (Chipmunk {pymunk.chipmunk_version}), numba {numba.__version__}"
          f", numpy {np.__version__}, Python {platform.python_version()}, {platform.machine()}, "
          f"{os.cpu_count()} CPUs")
    run("A projection", 8, 2)  # compile the numba loops before any timing
    print()
    print(f"| design | robots | box (L) | steps | us/step (median of {cfg['repeats']}) | "
          "max overlap (L) | max wall pen. (L) | parked moved, max (L) | deterministic |")
    print("|---|---:|---|---:|---:|---:|---:|---:|---|")
    for n in cfg["sizes"]:
        steps = cfg["steps"] or steps_for(n)
        w, h = box(n)
        for design in DESIGNS:
            results = [run(design, n, steps) for _ in range(cfg["repeats"])]
            same = all(np.array_equal(r[-1], results[0][-1]) for r in results)
            same = same and in_fresh_process(design, n, steps) == digest(results[0][-1])
            us = statistics.median(r[0] for r in results) * 1e6
            ov, wp, mv = (max(r[k] for r in results) for k in (1, 2, 3))
            print(f"| {design} | {n} | {w:.2f} x {h:.2f} | {steps} | {us:,.0f} | {ov:.3g} | "
                  f"{wp:.3g} | {mv:.3g} | {'yes' if same else 'no'} |", flush=True)
    print()
    fm_steps = 100 if a.quick else 400
    print(f"FleetModel.step() in the project (paper's world, corridor_rule=False), us per step, "
          f"median of {cfg['repeats']} x {fm_steps} steps:")
    print()
    print("| robots | belts | contact=none | contact=rigid | rigid / none |")
    print("|---:|---:|---:|---:|---:|")
    for n, belts, none, rigid in fleet_model_table(cfg["sizes"], cfg["repeats"], fm_steps):
        print(f"| {n} | {belts} | {none:,.0f} | {rigid:,.0f} | {rigid / none:.2f} |", flush=True)


if __name__ == "__main__":
    main()
