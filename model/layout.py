"""The geometry of a cell, apart from the rules that use it.

A *cell* is one belt and what the robots serving it move in (Fig. 2a): the belt's arrival area and
working area, the unload area beside the working area, and the inlet corridor between them, with
the corridor's opening into the working area (its *mouth*) and the side by which it joins the
unload area. ``World`` (model/world.py) builds the portals, the walls of Eq. 2 and the goals U and
I of Eq. 7 and Eq. 8 from a cell; ``Floor`` puts cells side by side.

``paper_cell`` is the paper's cell for a parameter set (parameters ``layout``, k1..k4,
``corridor_length``, ``corridor_opening``, L); ``paper_cells`` the ``belts`` copies of it of the
scaled world. Every run so far is made of these cells.
"""

from __future__ import annotations

from dataclasses import dataclass

from model.parameters import Parameters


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


@dataclass(frozen=True)
class Cell:
    """One belt's cell, in model units (L scaled in): items move in +y over ``arrival`` then
    ``working``; ``unload`` and ``corridor`` lie beside the working area's right side, the
    corridor opening into the working area between y = ``mouth[0]`` and ``mouth[1]`` and into the
    unload area by its ``joins`` side ("top" or "bottom"). ``inlet`` is I of Eq. 8, the waypoint
    just inside the working area at the mouth; U of Eq. 7 is the unload area's centre."""

    arrival: Rect
    working: Rect
    unload: Rect
    corridor: Rect
    mouth: tuple[float, float]
    joins: str
    inlet: tuple[float, float]

    @property
    def belt(self) -> Rect:
        """The belt under the cell: the arrival area and the working area."""
        return Rect(self.working.x0, self.working.x1, self.arrival.y0, self.working.y1)

    @property
    def dimensions(self) -> list[list[float]]:
        """The cell's bounds: the belt and the unload area beside it."""
        return [[self.working.x0, self.unload.x1], [self.arrival.y0, self.working.y1]]


def paper_cell(params: Parameters, x0: float = 0.0) -> Cell:
    """The cell of Fig. 2a for ``params``, its working area's left side at x = ``x0``.

    ``upper_unload``: the unload area beside the top of the working area, the corridor hanging
    below it, its mouth at the corridor's lower end. ``lower_unload`` (Eq. 8's "I ... to the top
    of the inlet corridor"): the unload area beside the bottom, the corridor climbing the rest of
    the side to a mouth at the working area's top."""
    L = params.L
    k1, k2, k3, k4 = (params.k1 * L, params.k2 * L, params.k3 * L, params.k4 * L)
    opening = params.corridor_opening * L
    x1 = x0 + L  # the working area's right side
    if params.layout == "upper_unload":
        ua = (k1 - k3, k1)
        ic = (k1 - k3 - params.corridor_length * L, k1 - k3)
        mouth, joins = (ic[0], ic[0] + opening), "top"
    else:
        ua = (0.0, k3)
        ic = (k3, k1)
        mouth, joins = (k1 - opening, k1), "bottom"
    return Cell(arrival=Rect(x0, x1, -k2, 0.0), working=Rect(x0, x1, 0.0, k1),
                unload=Rect(x1, x1 + k3, *ua), corridor=Rect(x1, x1 + k4, *ic), mouth=mouth,
                joins=joins, inlet=(x1 - k4 / 2, (mouth[0] + mouth[1]) / 2))


def paper_cells(params: Parameters) -> list[Cell]:
    """The ``belts`` cells of the scaled world: copies of ``paper_cell`` side by side along x,
    each unload area's right side the next working area's left wall (pitch (1 + k3) L)."""
    pitch = (1.0 + params.k3) * params.L
    return [paper_cell(params, x0=b * pitch) for b in range(params.belts)]


def paper_bounds(params: Parameters) -> list[list[float]]:
    """The bounds of ``paper_cells``' floor: x from 0 to ``belts`` pitches, y over the belt."""
    pitch = (1.0 + params.k3) * params.L
    return [[0.0, params.belts * pitch], [-params.k2 * params.L, params.k1 * params.L]]


def bounds_of(cells: list[Cell]) -> list[list[float]]:
    """The smallest box holding every cell's bounds."""
    return [[min(c.dimensions[0][0] for c in cells), max(c.dimensions[0][1] for c in cells)],
            [min(c.dimensions[1][0] for c in cells), max(c.dimensions[1][1] for c in cells)]]
