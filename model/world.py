"""The simulated world of Fig. 2a: belt, working area, inlet corridor, unload area.

Two layouts (parameter ``layout``; units of L, items move in +y; defaults k1 = 2.5, k2 = k3 = 0.5,
k4 = 0.15). ``upper_unload``::

     y=k1 +---------+------+      WA  working area   [0, 1] x [0, k1]        (on the belt)
          |         |  UA  |      UA  unload area    [1, 1+k3] x [k1-k3, k1], barycentre U
    k1-k3 |         +--+---+      IC  inlet corridor [1, 1+k4] x [c0, k1-k3] (c0 = k1-k3-length)
          |   WA    |IC|          the wall x = 1 between WA and IC is open only at the corridor's
          |        I<  |            opening, y in [c0, c0 + opening]; I is just inside the WA there
       c0 |         +--+
        0 +---------+             arrival area [0, 1] x [-k2, 0]: items spawn at y = -k2
      -k2 +---------+

``lower_unload`` (Eq. 8's "I ... to the top of the inlet corridor"; the corridor's length follows
from k1 and k3)::

     y=k1 +---------+--+          UA  unload area    [1, 1+k3] x [0, k3]
          |        I<  |          IC  inlet corridor [1, 1+k4] x [k3, k1], open into the WA at
          |         +  |            its top, y in [k1 - opening, k1]; I just inside the WA there
          |   WA    |IC|
       k3 |         +--+---+
          |         |  UA  |
        0 +---------+------+

The navigation area NA = WA + IC + UA. Each robot is in one of the areas WA, UA, IC; it may only
cross from one to another through a *portal* open to its state (Fig. 2a and §2.3-2.4, §4):

* WA <-> UA across x = 1 beside the unload area: s3 only (a robot carrying an item reaches UA);
* WA <-> IC through the opening, and IC <-> UA: s4 always, s3 only without the corridor rule.

Every other side of an area is a wall. The walls bounding a robot's area give the edge forces of
Eq. 2; ``confine`` keeps each robot in the areas its state allows even where forces would push it
out (a move that would cross a wall slides along it instead).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.compilable import compilable
from agents.state import FSM_STATES, ROBOT_AREAS, Area, State
from model.layout import Cell, bounds_of, cells_of, paper_bounds, paper_cell, paper_cells
from model.parameters import Parameters
from model.shapes import WALL_COLUMNS

SIDES = ("left", "right", "bottom", "top")
_N_STATES, _N_AREAS = len(FSM_STATES), len(ROBOT_AREAS)


_INWARD = {"left": (1.0, 0.0), "right": (-1.0, 0.0), "bottom": (0.0, 1.0), "top": (0.0, -1.0)}


@dataclass(frozen=True)
class Portal:
    """An opening on one ``side`` of area ``src``, between ``lo`` and ``hi``, into area ``dst``."""

    src: Area
    side: str
    lo: float
    hi: float
    dst: Area
    states: frozenset[State]


class World:
    """The areas, portals and walls of one cell (``model/layout.py``: the paper's cell for
    ``params`` unless ``cell`` is given) under one parameter set's corridor rule and edge walls.
    ``x0`` shifts the paper's cell along x (``Floor`` puts several side by side); ``index`` is its
    belt number."""

    def __init__(self, params: Parameters, x0: float = 0.0, index: int = 0,
                 cell: Cell | None = None):
        cell = cell if cell is not None else paper_cell(params, x0)
        self.cell = cell
        self.index = index
        self.x0 = cell.working.x0
        self.corridor_rule = params.corridor_rule
        self.edge_walls = params.edge_walls
        X1 = cell.working.x1  # the working area's right side
        self.belt = cell.belt
        self.rects = {
            Area.WA: cell.working,
            Area.UA: cell.unload,
            Area.IC: cell.corridor,
            Area.ARRIVAL: cell.arrival,
        }
        mouth = cell.mouth
        ua = (cell.unload.y0, cell.unload.y1)
        ic_to_ua = cell.joins
        #: barycentre of the unload area (goal of Eq. 7)
        self.U = np.array(self.rects[Area.UA].centre)
        #: waypoint just inside the working area at the corridor's opening (goal of Eq. 8): in
        #: lower_unload at the top of the corridor, as Eq. 8 says
        self.I = np.array(cell.inlet)
        #: (U_x, U_y, I_x, I_y): the goals of Eq. 7 and Eq. 8 as ``forces.own_force`` takes them
        self.goals = (*self.U.tolist(), *self.I.tolist())
        #: the space's bounds: belt plus the unload area and corridor beside it
        self.dimensions = cell.dimensions

        corridor_users = frozenset({State.RETURN} | (set() if self.corridor_rule else {State.UNLOAD}))
        unload_users = frozenset({State.UNLOAD})
        ua_to_ic = {"top": "bottom", "bottom": "top"}[ic_to_ua]
        self.portals = (
            Portal(Area.WA, "right", *ua, Area.UA, unload_users),
            Portal(Area.UA, "left", *ua, Area.WA, unload_users),
            Portal(Area.WA, "right", *mouth, Area.IC, corridor_users),
            Portal(Area.IC, "left", *mouth, Area.WA, corridor_users),
            Portal(Area.IC, ic_to_ua, X1, cell.corridor.x1, Area.UA, corridor_users),
            Portal(Area.UA, ua_to_ic, X1, cell.corridor.x1, Area.IC, corridor_users),
        )
        self._allowed = {state: self._allowed_areas(state) for state in State}
        self._build_walls()

    # -- questions about places ----------------------------------------------------------------------
    @property
    def working_area(self) -> float:
        """Area of WA (used by Eq. 10)."""
        return self.rects[Area.WA].size

    def area_of(self, x: float, y: float) -> Area | None:
        """Which area a point is in (WA, then UA, IC, ARRIVAL on shared edges); None if outside."""
        for area in (Area.WA, Area.UA, Area.IC, Area.ARRIVAL):
            if self.rects[area].contains(x, y):
                return area
        return None

    def allowed_areas(self, state: State) -> frozenset[Area]:
        """The areas a robot in ``state`` may occupy."""
        return self._allowed[state]

    def _allowed_areas(self, state: State) -> frozenset[Area]:
        if state in (State.COVER, State.ENGAGE):
            return frozenset({Area.WA})
        if state is State.UNLOAD:
            return frozenset({Area.WA, Area.UA} | (set() if self.corridor_rule else {Area.IC}))
        if state is State.FAILED:  # (beyond the paper) wherever it failed; it never moves
            return frozenset(ROBOT_AREAS)
        return frozenset({Area.UA, Area.IC, Area.WA})  # s4: WA only on the way out (then s1)

    def walls_for(self, state: State, area: Area) -> list[list[float]]:
        """The wall segments (``model.shapes.WALL_COLUMNS``) bounding ``area`` for a
        robot in ``state`` (Eq. 2): its sides minus the openings its state may pass, in the order
        of ``wall_table`` (the order in which both paths add their forces)."""
        return self._walls[state, area]

    def obstacles_for(self, state: State) -> list[list[float]]:
        """Every wall of the region a robot in ``state`` may use (the areas it is allowed in):
        what a footprint may not cross under rigid contact, wherever in the region it is."""
        return self._region[state]

    # -- walls -----------------------------------------------------------------------------------
    def _open_intervals(self, area: Area, side: str, state: State) -> list[tuple[float, float]]:
        return [(p.lo, p.hi) for p in self.portals
                if p.src is area and p.side == side and state in p.states]

    def _build_walls(self) -> None:
        """All wall segments once (``wall_table``), and the walls bounding each (state, area)."""
        rows: dict[tuple, int] = {}
        members: dict[tuple, set[int]] = {}
        for state in FSM_STATES:
            for area in ROBOT_AREAS:
                rect = self.rects[area]
                members[state, area] = set()
                for side in SIDES:
                    axis, value, lo, hi = rect.side(side)
                    for a, b in _subtract(lo, hi, self._open_intervals(area, side, state)):
                        seg = (value, value, a, b) if axis == "x" else (a, b, value, value)
                        key = (*seg, *_INWARD[side], 0.0)
                        members[state, area].add(rows.setdefault(key, len(rows)))
        # the obstacles in the working area (a layout file's, ``model/shapes.py``): each side of
        # a rectangle or polygon, each disc, a wall of WA, its normal out of the obstacle, for
        # every state (after WA's own sides: without obstacles the walls are those of the
        # paper's cell, in their order)
        for o in self.cell.obstacles:
            for key in o.walls():
                for state in FSM_STATES:
                    members[state, Area.WA].add(rows.setdefault(key, len(rows)))
        # the region of each state: every wall of every area it may use, a segment shared by two
        # of them (both sides of a thin wall) once
        first_of: dict[tuple, int] = {}
        for key, row in rows.items():
            first_of.setdefault(key[:4], row)
        key_of = {row: key for key, row in rows.items()}
        region = {state: {first_of[key_of[row][:4]]
                          for a in self.allowed_areas(state) for row in members[state, a]}
                  for state in FSM_STATES}
        if self.edge_walls == "region":  # Eq. 2 from every segment of the region
            for state in FSM_STATES:
                for area in ROBOT_AREAS:
                    members[state, area] = region[state]
        self.wall_table = np.array(list(rows), dtype=float).reshape(-1, len(WALL_COLUMNS))
        self._walls = {combo: self.wall_table[sorted(idx)].tolist() for combo, idx in members.items()}
        self._region = {state: self.wall_table[sorted(idx)].tolist() for state, idx in region.items()}
        self.rect_bounds = np.array([[r.x0, r.x1, r.y0, r.y1] for a, r in self.rects.items()
                                     if a in ROBOT_AREAS])

    # -- motion ----------------------------------------------------------------------------------
    def confine(self, area: Area, state: State, x0: float, y0: float,
                x1: float, y1: float) -> tuple[Area, float, float]:
        """Where a robot in ``area`` and ``state`` moving from (x0, y0) towards (x1, y1) ends up.

        It stays in ``area`` if the target is inside; it passes into the next area if the move leaves
        through a portal open to its state; otherwise it stops at the wall (sliding along it).
        A robot in an area its state does not allow (only in a closed loop, where a camera's error
        can make the controller change its state there) may pass any opening into one it allows.
        """
        rect = self.rects[area]
        if rect.contains(x1, y1):
            return area, x1, y1
        # first side the segment leaves through (smallest crossing parameter t)
        dx, dy = x1 - x0, y1 - y0
        exits = []
        if x1 < rect.x0:
            exits.append(((rect.x0 - x0) / dx, "left"))
        if x1 > rect.x1:
            exits.append(((rect.x1 - x0) / dx, "right"))
        if y1 < rect.y0:
            exits.append(((rect.y0 - y0) / dy, "bottom"))
        if y1 > rect.y1:
            exits.append(((rect.y1 - y0) / dy, "top"))
        t, side = min(exits)
        along = y0 + t * dy if side in ("left", "right") else x0 + t * dx
        allowed = self._allowed[state]
        misplaced = area not in allowed
        for p in self.portals:
            if p.src is area and p.side == side and p.lo <= along <= p.hi and (
                    state in p.states or misplaced and p.dst in allowed):
                cx, cy = self.rects[p.dst].clip(x1, y1)
                return p.dst, cx, cy
        cx, cy = rect.clip(x1, y1)
        return area, cx, cy


class Floor:
    """The whole simulated floor: ``belts`` copies of Fig. 2a side by side along x (a scaled
    world for large fleets; one belt is the paper's world). Cell b spans x in [b w, (b + 1) w] with
    w = (1 + k3) L: its unload area's right side is the next working area's left wall. Robots
    stay in their own cell (walls all round), but Eq. 1 has no occlusion, so robots on either side
    of a shared wall still repel each other when within r_perc, as on one ceiling.

    Besides the cells, it holds what the compiled kernels need of them as arrays, for the whole
    fleet: the walls of every (belt, state, area) one block after another (``walls_for`` of each
    cell, in the order of ``combo_index``), the goals U and I of each belt, and the bounds of each
    belt's areas.
    """

    def __init__(self, params: Parameters, cells: list[Cell] | None = None):
        """The cells given, else those of the layout file (``layout_file``), else ``belts``
        copies of the paper's cell."""
        given = cells if cells is not None else cells_of(params)  # (a layout file's, or None)
        cells = given if given is not None else paper_cells(params)
        self.cells = [World(params, index=b, cell=c) for b, c in enumerate(cells)]
        # (the paper's floor keeps the bounds it always had, to the last bit)
        self.dimensions = bounds_of(cells) if given is not None else paper_bounds(params)
        self.goals = np.array([c.goals for c in self.cells])  # (belts, 4): U then I
        blocks = [c.walls_for(s, a) for c in self.cells for s in FSM_STATES for a in ROBOT_AREAS]
        self.walls = np.array([w for block in blocks for w in block],
                              dtype=float).reshape(-1, len(WALL_COLUMNS))
        #: the walls of combination k are walls[wall_start[k]:wall_start[k + 1]]
        self.wall_start = np.cumsum([0] + [len(block) for block in blocks], dtype=np.int64)
        #: the obstacles of (belt b, state s) are obstacles[obstacle_start[k]:...[k + 1]] with
        #: k = b * len(FSM_STATES) + s - 1 (``World.obstacles_for``)
        blocks = [c.obstacles_for(s) for c in self.cells for s in FSM_STATES]
        self.obstacles = np.array([w for block in blocks for w in block],
                                  dtype=float).reshape(-1, len(WALL_COLUMNS))
        self.obstacle_start = np.cumsum([0] + [len(block) for block in blocks], dtype=np.int64)
        self.rect_bounds = np.concatenate([c.rect_bounds for c in self.cells])  # (belts * 3, 4)

    @property
    def working_area(self) -> float:
        """Total area of the working areas (Eq. 10 with the whole fleet)."""
        return sum(c.working_area for c in self.cells)


@compilable
def combo_index(belt, state, area):
    """Where the walls of a robot of ``belt`` in ``state`` and ``area`` are in ``Floor.wall_start``."""
    return (belt * _N_STATES + state - 1) * _N_AREAS + area


def _subtract(lo: float, hi: float, holes: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The parts of [lo, hi] not covered by ``holes`` (segments of zero length dropped)."""
    parts = [(lo, hi)]
    for a, b in holes:
        nxt = []
        for s, e in parts:
            if b <= s or a >= e:
                nxt.append((s, e))
                continue
            if a > s:
                nxt.append((s, a))
            if b < e:
                nxt.append((b, e))
        parts = nxt
    return [(s, e) for s, e in parts if e - s > 1e-12]
