"""The geometry of a cell, apart from the rules that use it.

A *cell* is one belt and what the robots serving it move in (Fig. 2a): the belt's arrival area and
working area, the unload area beside the working area, and the inlet corridor between them, with
the corridor's opening into the working area (its *mouth*) and the side by which it joins the
unload area. ``World`` (model/world.py) builds the portals, the walls of Eq. 2 and the goals U and
I of Eq. 7 and Eq. 8 from a cell; ``Floor`` puts cells side by side.

``paper_cell`` is the paper's cell for a parameter set (parameters ``layout``, k1..k4,
``corridor_length``, ``corridor_opening``, L); ``paper_cells`` the ``belts`` copies of it of the
scaled world. A layout file (parameter ``layout_file``, ``read_layout``; docs/layouts.md) gives
cells of any size and place instead, one per belt; ``cells_of`` is the cells of a parameter set.
"""

from __future__ import annotations

import difflib
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from model.errors import InputError
from model.shapes import Disc, Obstacle, Polygon, Rect, overlap, toml_numbers

# (``params`` below is a ``model.parameters.Parameters``; the parameters import this module to
# check a layout file, so it does not import them)


@dataclass(frozen=True)
class Cell:
    """One belt's cell, in model units (L scaled in): items move in +y over ``arrival`` then
    ``working``; ``unload`` and ``corridor`` lie beside the working area's right side, the
    corridor opening into the working area between y = ``mouth[0]`` and ``mouth[1]`` and into the
    unload area by its ``joins`` side ("top" or "bottom"). ``inlet`` is I of Eq. 8, the waypoint
    just inside the working area at the mouth; U of Eq. 7 is the unload area's centre.
    ``obstacles`` (``model/shapes.py``: rectangles, discs, polygons) are places in the working
    area that no footprint enters (pillars, lamps, ducts: beyond the paper); their boundaries
    are walls of Eq. 2 and of rigid contact."""

    arrival: Rect
    working: Rect
    unload: Rect
    corridor: Rect
    mouth: tuple[float, float]
    joins: str
    inlet: tuple[float, float]
    obstacles: tuple[Obstacle, ...] = ()

    @property
    def belt(self) -> Rect:
        """The belt under the cell: the arrival area and the working area."""
        return Rect(self.working.x0, self.working.x1, self.arrival.y0, self.working.y1)

    @property
    def dimensions(self) -> list[list[float]]:
        """The cell's bounds: the belt and the unload area beside it."""
        return [[self.working.x0, self.unload.x1], [self.arrival.y0, self.working.y1]]


def paper_cell(params, x0: float = 0.0) -> Cell:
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


def paper_cells(params) -> list[Cell]:
    """The ``belts`` cells of the scaled world: copies of ``paper_cell`` side by side along x,
    each unload area's right side the next working area's left wall (pitch (1 + k3) L)."""
    pitch = (1.0 + params.k3) * params.L
    return [paper_cell(params, x0=b * pitch) for b in range(params.belts)]


def paper_bounds(params) -> list[list[float]]:
    """The bounds of ``paper_cells``' floor: x from 0 to ``belts`` pitches, y over the belt."""
    pitch = (1.0 + params.k3) * params.L
    return [[0.0, params.belts * pitch], [-params.k2 * params.L, params.k1 * params.L]]


def bounds_of(cells: list[Cell]) -> list[list[float]]:
    """The smallest box holding every cell's bounds."""
    return [[min(c.dimensions[0][0] for c in cells), max(c.dimensions[0][1] for c in cells)],
            [min(c.dimensions[1][0] for c in cells), max(c.dimensions[1][1] for c in cells)]]


# -- layout files (docs/layouts.md) ---------------------------------------------------------------
class LayoutError(InputError):
    """A layout file that cannot be read or describes no valid floor (one line, with the file)."""


#: the keys of a layout file and of each of its cells; a rectangle is [x0, x1, y0, y1] in the
#: file's units: L (the belt's width, the default) or metres (``units = "m"`` with the belt's
#: width in metres, ``belt_width``)
TOP_KEYS = ("name", "description", "units", "belt_width", "cell")
UNITS = ("L", "m")
RECTS = ("arrival", "working", "unload", "corridor")
CELL_KEYS = (*RECTS, "mouth", "joins", "inlet", "obstacles")
#: how far two edges that must meet may be apart (L), as written in a file
MEET = 1e-9
#: the layout files shipped with the package (``layouts/`` of a checkout)
SHIPPED = Path(__file__).parent / "layouts"


def shipped_layouts() -> list[str]:
    """The names of the shipped layout files (``SHIPPED / f"{name}.toml"``), sorted."""
    return sorted(p.stem for p in SHIPPED.glob("*.toml"))


@dataclass(frozen=True)
class Layout:
    """A layout file: its name, what it describes, and its cells (in L, whatever the file's
    units); ``belt_width`` is the belt's width in metres if the file gave its lengths in
    metres, else None."""

    name: str
    description: str
    cells: list[Cell]
    belt_width: float | None = None

    def lengths(self) -> str:
        """How the file's lengths became L, for messages about them ("" if written in L)."""
        if self.belt_width is None:
            return ""
        return f" (its lengths in metres over its belt_width = {self.belt_width:g} m)"


def read_layout(path: str | Path) -> Layout:
    """A layout file, its cells in L as written (``check_cells`` checks them as a floor)."""
    path = Path(path)
    where = f"layout file {str(path)!r}"
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise LayoutError(f"{where}: not found") from None
    except (OSError, UnicodeDecodeError) as err:
        raise LayoutError(f"{where}: cannot be read ({err})") from None
    except tomllib.TOMLDecodeError as err:
        raise LayoutError(f"{where}: not valid TOML ({err})") from None
    _known(data, TOP_KEYS, where)
    if not isinstance(data.get("name"), str) or not data["name"]:
        raise LayoutError(f"{where}: needs a name = \"...\"")
    cells = data.get("cell")
    if not isinstance(cells, list) or not cells or not all(isinstance(c, dict) for c in cells):
        raise LayoutError(f"{where}: needs at least one [[cell]] table")
    if not isinstance(data.get("description", ""), str):
        raise LayoutError(f"{where}: description must be a text")
    units = data.get("units", "L")
    if units not in UNITS:
        raise LayoutError(f"{where}: units = {units!r} must be 'L' (the belt's width, the "
                          "default) or 'm' (metres, with belt_width = the belt's width in m)")
    width = None
    if units == "m":
        if "belt_width" not in data:
            raise LayoutError(f"{where}: units = 'm' needs belt_width = the belt's width in "
                              "metres (it is the unit L of the model)")
        width = data["belt_width"]
        if not (isinstance(width, (int, float)) and not isinstance(width, bool)
                and math.isfinite(width) and width > 0):
            raise LayoutError(f"{where}: belt_width = {width!r} must be a number above 0 (the "
                              "belt's width in metres)")
        width = float(width)
    elif "belt_width" in data:
        raise LayoutError(f"{where}: belt_width is only used with units = 'm' (lengths in "
                          "metres); lengths in L need none")
    read = [_cell(c, f"{where}, cell {i + 1}") for i, c in enumerate(cells)]
    return Layout(data["name"], data.get("description", ""),
                  read if width is None else scaled(read, 1.0 / width), width)


def _known(table: dict, keys: tuple[str, ...], where: str) -> None:
    for key in table:
        if key not in keys:
            near = difflib.get_close_matches(key, keys, n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise LayoutError(f"{where}: unknown key {key!r}{hint} (known: {', '.join(keys)})")


def _numbers(value, n: int, what: str, where: str) -> tuple[float, ...]:
    if (not isinstance(value, list) or len(value) != n
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
            or not all(math.isfinite(v) for v in value)):
        raise LayoutError(f"{where}: {what} must be {n} finite numbers, got {value!r}")
    return tuple(float(v) for v in value)


def _cell(table: dict, where: str) -> Cell:
    _known(table, CELL_KEYS, where)
    for key in (*RECTS, "mouth", "joins"):
        if key not in table:
            raise LayoutError(f"{where}: needs {key!r}")
    rects = {}
    for key in RECTS:
        x0, x1, y0, y1 = _numbers(table[key], 4, f"{key} [x0, x1, y0, y1]", where)
        if not (x0 < x1 and y0 < y1):
            raise LayoutError(f"{where}: {key} = {table[key]!r} must have x0 < x1 and y0 < y1")
        rects[key] = Rect(x0, x1, y0, y1)
    mouth = _numbers(table["mouth"], 2, "mouth [y0, y1]", where)
    if table["joins"] not in ("top", "bottom"):
        raise LayoutError(f"{where}: joins = {table['joins']!r} must be 'top' (the corridor's top "
                          "opens into the unload area) or 'bottom'")
    if "inlet" in table:
        inlet = _numbers(table["inlet"], 2, "inlet [x, y]", where)
    else:  # I of Eq. 8: half a corridor's width inside the working area, mid-mouth
        width = rects["corridor"].x1 - rects["corridor"].x0
        inlet = (rects["working"].x1 - width / 2, (mouth[0] + mouth[1]) / 2)
    obstacles = table.get("obstacles", [])
    if not isinstance(obstacles, list):
        raise LayoutError(f"{where}: obstacles must be a list, each a rectangle [x0, x1, y0, y1], "
                          "{ disc = [x, y, r] } or { polygon = [[x, y], ...] }")
    blocks = [_obstacle(value, k, where) for k, value in enumerate(obstacles, start=1)]
    return Cell(mouth=(mouth[0], mouth[1]), joins=table["joins"], inlet=inlet,
                obstacles=tuple(blocks), **rects)


def _obstacle(value, k: int, where: str) -> Obstacle:
    """Obstacle ``k`` of a cell: a rectangle, a disc or a polygon (in L)."""
    it = f"obstacle {k}"
    if isinstance(value, dict):
        if len(value) != 1 or next(iter(value)) not in ("disc", "polygon"):
            raise LayoutError(f"{where}: {it} = {value!r} must be {{ disc = [x, y, r] }} or "
                              "{ polygon = [[x, y], ...] } (or a rectangle [x0, x1, y0, y1])")
        if "disc" in value:
            x, y, r = _numbers(value["disc"], 3, f"{it}'s disc [x, y, r]", where)
            if r <= 0:
                raise LayoutError(f"{where}: {it}'s radius must be above 0, got {r:g}")
            return Disc(x, y, r)
        corners = value["polygon"]
        if not isinstance(corners, list) or len(corners) < 3:
            raise LayoutError(f"{where}: {it}'s polygon must be a list of at least 3 corners "
                              "[x, y]")
        shape = Polygon(tuple(_numbers(c, 2, f"a corner of {it} [x, y]", where) for c in corners))
        if (problem := shape.problem()) is not None:
            raise LayoutError(f"{where}: {it}'s polygon {problem}")
        return shape
    x0, x1, y0, y1 = _numbers(value, 4, f"{it} [x0, x1, y0, y1]", where)
    if not (x0 < x1 and y0 < y1):
        raise LayoutError(f"{where}: {it} = {value!r} must have x0 < x1 and y0 < y1")
    return Rect(x0, x1, y0, y1)


def check_cells(cells: list[Cell], footprint: float, where: str) -> None:
    """Raise ``LayoutError`` unless ``cells`` (in L) make a floor this simulator runs: each cell of
    the paper's topology (the belt's arrival area under its working area; the unload area and the
    corridor beside the working area's right side, the corridor joining the unload area; passages
    at least a footprint wide), the cells apart from one another, their working areas alike."""
    for i, c in enumerate(cells):
        at = f"{where}, cell {i + 1}"
        w, a, u, ic = c.working, c.arrival, c.unload, c.corridor
        if abs(a.x0 - w.x0) > MEET or abs(a.x1 - w.x1) > MEET or abs(a.y1 - w.y0) > MEET:
            raise LayoutError(f"{at}: the arrival area must lie right under the working area "
                              f"(the same x0, x1 = {w.x0:g}, {w.x1:g} and y1 = the working "
                              f"area's y0 = {w.y0:g})")
        for name, r in (("unload area", u), ("corridor", ic)):
            if abs(r.x0 - w.x1) > MEET:
                raise LayoutError(f"{at}: the {name} must start at the working area's right side "
                                  f"(x0 = {w.x1:g}), not at x0 = {r.x0:g}")
            if r.y0 < w.y0 - MEET or r.y1 > w.y1 + MEET:
                raise LayoutError(f"{at}: the {name} must lie beside the working area, within "
                                  f"y {w.y0:g}..{w.y1:g}")
        meets = ic.y1 - u.y0 if c.joins == "top" else u.y1 - ic.y0
        if abs(meets) > MEET:
            edge = "top" if c.joins == "top" else "bottom"
            raise LayoutError(f"{at}: the corridor does not connect: its {edge} must meet the "
                              f"unload area (joins = {c.joins!r})")
        if ic.x1 > u.x1 + MEET:
            raise LayoutError(f"{at}: the corridor (to x = {ic.x1:g}) must not be wider than the "
                              f"unload area (to x = {u.x1:g})")
        if not (ic.y0 - MEET <= c.mouth[0] < c.mouth[1] <= ic.y1 + MEET):
            raise LayoutError(f"{at}: the mouth {list(c.mouth)} must lie along the corridor's "
                              f"side, within y {ic.y0:g}..{ic.y1:g}")
        for name, size in (("the corridor", ic.x1 - ic.x0), ("the mouth", c.mouth[1] - c.mouth[0]),
                           ("the working area", min(w.x1 - w.x0, w.y1 - w.y0)),
                           ("the unload area", min(u.x1 - u.x0, u.y1 - u.y0))):
            if size < footprint:
                raise LayoutError(f"{at}: {name} is {size:g} L across, narrower than a footprint "
                                  f"(footprint_diameter = {footprint:g} L)")
        if not (w.contains(*c.inlet) or abs(c.inlet[0] - w.x1) <= MEET):
            raise LayoutError(f"{at}: inlet {list(c.inlet)} (I of Eq. 8) must lie in the working "
                              "area")
        for k, o in enumerate(c.obstacles, start=1):
            # inside the working area, a footprint's width clear of its right side (the mouth and
            # the way into the unload area stay open) and of I; apart from the other obstacles
            box = o.bbox()
            if not (w.x0 - MEET <= box.x0 and box.x1 <= w.x1 - footprint + MEET
                    and w.y0 - MEET <= box.y0 and box.y1 <= w.y1 + MEET):
                raise LayoutError(f"{at}: obstacle {k} must lie in the working area, at least a "
                                  f"footprint ({footprint:g} L) from its right side (x <= "
                                  f"{w.x1 - footprint:g}), where the corridor and the unload area "
                                  "open")
            if o.distance(*c.inlet) < footprint:
                raise LayoutError(f"{at}: obstacle {k} covers I of Eq. 8 (inlet {list(c.inlet)}): "
                                  "keep it a footprint away")
            for j, other in enumerate(c.obstacles[:k - 1], start=1):
                if overlap(o, other):
                    raise LayoutError(f"{at}: obstacles {j} and {k} overlap; make them one")
    first = cells[0]
    for i, c in enumerate(cells, start=1):
        # (the belt's width is the unit L; the belts run side by side, entering their working
        # areas at y = 0, and the conveyor and the coverage read-out take them as alike)
        if abs((c.working.x1 - c.working.x0) - 1.0) > MEET:
            raise LayoutError(f"{where}, cell {i}: the working area is {c.working.x1 - c.working.x0:g}"
                              " L wide; it must be 1 L, the belt's width (lengths are in L)")
        if abs(c.working.y0) > MEET:
            raise LayoutError(f"{where}, cell {i}: the working area must start at y = 0, where "
                              f"the belt enters it (not at y = {c.working.y0:g})")
        if (abs(c.working.y1 - first.working.y1) > MEET
                or abs(c.arrival.y0 - first.arrival.y0) > MEET):
            raise LayoutError(f"{where}, cell {i}: every belt must have the first one's length "
                              f"(arrival from y = {first.arrival.y0:g}, working area to y = "
                              f"{first.working.y1:g}): the belts carry their items alike")
    boxes = sorted((c.dimensions[0][0], c.dimensions[0][1], i + 1) for i, c in enumerate(cells))
    for (a0, a1, i), (b0, b1, j) in zip(boxes, boxes[1:]):
        if b0 < a1 - MEET:
            raise LayoutError(f"{where}: cells {i} and {j} overlap (x {a0:g}..{a1:g} and "
                              f"{b0:g}..{b1:g}); put them side by side")


def scaled(cells: list[Cell], L: float) -> list[Cell]:
    """``cells`` (in L) in model units."""
    if L == 1.0:
        return list(cells)

    def s(r: Rect) -> Rect:
        return r.scaled(L)

    return [Cell(arrival=s(c.arrival), working=s(c.working), unload=s(c.unload),
                 corridor=s(c.corridor), mouth=(c.mouth[0] * L, c.mouth[1] * L), joins=c.joins,
                 inlet=(c.inlet[0] * L, c.inlet[1] * L),
                 obstacles=tuple(o.scaled(L) for o in c.obstacles)) for c in cells]


def cells_of(params) -> list[Cell] | None:
    """The cells of a layout file (``layout_file``) in model units, as the parameters read and
    checked them (``floor_layout``); None for the paper's."""
    if params.floor_layout is None:
        return None
    return scaled(params.floor_layout.cells, params.L)


def layout_text(cells: list[Cell], name: str, description: str) -> str:
    """A layout file of ``cells`` (in L), every number written to the last bit (``repr``), so
    that reading it back gives the same cells exactly (``fleet layout write``)."""
    lines = [f"name = {json.dumps(name)}", f"description = {json.dumps(description)}"]
    for c in cells:
        lines += ["", "[[cell]]", f"arrival = {c.arrival.toml()}", f"working = {c.working.toml()}",
                  f"unload = {c.unload.toml()}", f"corridor = {c.corridor.toml()}",
                  f"mouth = {toml_numbers(c.mouth)}", f'joins = "{c.joins}"',
                  f"inlet = {toml_numbers(c.inlet)}"]
        if c.obstacles:
            lines.append("obstacles = [" + ", ".join(o.toml() for o in c.obstacles) + "]")
    return "\n".join(lines) + "\n"
