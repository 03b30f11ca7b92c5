"""A picture of a floor's cells like Fig. 2a (``fleet layout draw``): every area, U and I, and the
portals, each drawn on the side it opens with the states that may cross it."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt

from agents.state import Area, State
from analysis.figures import save_figure
from analysis.snapshot import STATE_COLOURS, draw_cell

#: what each area is called on the picture
AREA_NAMES = {Area.ARRIVAL: "arrival", Area.WA: "WA", Area.UA: "UA", Area.IC: "IC"}


def draw_layout(floor, title: str, ax=None):
    """Draw ``floor`` (``model.world.Floor``) on ``ax`` (a new figure if None); return the axes."""
    if ax is None:
        (x0, x1), (y0, y1) = floor.dimensions
        width = 3.2 + 4.0 * (x1 - x0) / max(y1 - y0, 1e-9)
        _, ax = plt.subplots(figsize=(min(width, 16.0), 6.4), dpi=120)
    for world in floor.cells:
        draw_cell(ax, world)  # (the areas, obstacles, U and I as in every snapshot)
        for area, r in world.rects.items():
            name = AREA_NAMES[area] + (f" {world.index + 1}" if len(floor.cells) > 1 else "")
            ax.annotate(name, (r.x0, r.y1), xytext=(3, -10), textcoords="offset points",
                        fontsize=7, color="#333333")
        for k, o in enumerate(world.cell.obstacles, start=1):
            box = o.bbox()
            ax.annotate(f"O{k}", (box.x0, box.y1), xytext=(2, 2), textcoords="offset points",
                        fontsize=7)
        drawn = set()
        for p in world.portals:  # (each opening is listed from both sides: drawn once)
            axis, value, _, _ = world.rects[p.src].side(p.side)
            key = (axis, round(value, 9), round(p.lo, 9), round(p.hi, 9))
            if key in drawn:
                continue
            drawn.add(key)
            xs, ys = ((value, value), (p.lo, p.hi)) if axis == "x" else ((p.lo, p.hi), (value, value))
            colour = STATE_COLOURS[State.UNLOAD] if p.states == {State.UNLOAD} else \
                STATE_COLOURS[State.RETURN]
            ax.plot(xs, ys, color=colour, lw=3.5, solid_capstyle="butt", zorder=2)
    ax.plot([], [], color=STATE_COLOURS[State.UNLOAD], lw=3.5, label="portal: s3 only")
    ax.plot([], [], color=STATE_COLOURS[State.RETURN], lw=3.5,
            label="portal: s4" + ("" if floor.cells[0].corridor_rule else " and s3"))
    (x0, x1), (y0, y1) = floor.dimensions
    pad = 0.05 * max(x1 - x0, y1 - y0)
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(y0 - pad, y1 + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (L)")
    ax.set_ylabel("y (L), belt moves up")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7, frameon=False)
    ax.set_title(title, fontsize=9)
    return ax


def save_layout(floor, title: str, path) -> Path:
    """``draw_layout`` into the file ``path`` (its suffix, .png, .svg or .pdf, the format)."""
    ax = draw_layout(floor, title)
    return save_figure(ax.figure, Path(path), formats=(Path(path).suffix.lstrip("."),))[0]
