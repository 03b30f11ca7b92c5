"""Draw the world of one model at one instant (Fig. 2b style): areas, robots by state, items,
engagement lines, the waypoint I and the barycentre U; a stalled robot (one that achieved under
10 % of its commanded speed in the last step: a crowd or a wall held it) has a thick rim."""

from __future__ import annotations

import matplotlib.pyplot as plt
from matplotlib.collections import LineCollection
from matplotlib.patches import Circle, Rectangle

from agents.state import Area, State
from model.files import atomic_write

STATE_COLOURS = {State.COVER: "#d62728", State.ENGAGE: "#ff7f0e", State.UNLOAD: "#2ca02c",
                 State.RETURN: "#9467bd", State.FAILED: "#7f7f7f"}
STATE_NAMES = {State.COVER: "s1 cover", State.ENGAGE: "s2 engage", State.UNLOAD: "s3 unload",
               State.RETURN: "s4 return", State.FAILED: "failed"}
AREA_STYLE = {Area.ARRIVAL: ("#e8e8e8", "items arrival area"), Area.WA: ("#fdf6e3", "working area"),
              Area.IC: ("#dbe9f6", "inlet corridor"), Area.UA: ("#e3f3df", "unload area")}


def draw_world(model, ax=None, perception: bool = False, legend: bool = True, title: str | None = None):
    """Draw ``model`` on ``ax`` (a new figure if None) and return the axes."""
    if ax is None:
        _, ax = plt.subplots(figsize=(4.2, 6.4), dpi=120)
    for world in model.floor.cells:  # one cell per belt (the paper's world has one)
        for area, (colour, label) in AREA_STYLE.items():
            r = world.rects[area]
            ax.add_patch(Rectangle((r.x0, r.y0), r.x1 - r.x0, r.y1 - r.y0, facecolor=colour,
                                   edgecolor="#555555", lw=0.8, zorder=0,
                                   label=label if world.index == 0 else None))
        ax.plot(*world.U, marker="+", color="k", ms=8, zorder=3)
        ax.annotate("U", world.U, xytext=(4, 4), textcoords="offset points", fontsize=8)
        ax.plot(*world.I, marker="x", color="k", ms=6, zorder=3)
        ax.annotate("I", world.I, xytext=(-10, 4), textcoords="offset points", fontsize=8)

    radius = model.footprint / 2
    lines = []
    stalled = model.stall_steps > 0  # achieved under 10 % of the commanded speed last step
    for robot in model.fleet:
        x, y = robot.position
        still = bool(stalled[robot.row])
        ax.add_patch(Circle((x, y), radius, facecolor=STATE_COLOURS[robot.state], edgecolor="k",
                            lw=1.8 if still else 0.4, alpha=0.9, zorder=4))
        if perception:
            r = model.radii[robot.state][0]  # the radius within which it feels other robots
            ax.add_patch(Circle((x, y), r, fill=False, ls=":", lw=0.5, color="#555555", zorder=2))
        if robot.state is State.ENGAGE and robot.item is not None and robot.item.on_belt:
            lines.append([(x, y), tuple(robot.item.position)])
    if lines:
        ax.add_collection(LineCollection(lines, colors="#1f77b4", linewidths=1.0, zorder=3))
    items = [it.position for it in model.belt] + [it.position for it in model.carried]
    if items:
        xs, ys = zip(*items)
        ax.scatter(xs, ys, s=9, color="#5bc0eb", edgecolor="#1f77b4", lw=0.3, zorder=5,
                   label="items")
    if legend:
        for state in State:
            ax.scatter([], [], s=40, color=STATE_COLOURS[state], edgecolor="k", lw=0.4,
                       label=STATE_NAMES[state])
        ax.scatter([], [], s=40, color="white", edgecolor="k", lw=1.8, label="stalled")
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7, frameon=False)
    x0, x1 = model.floor.dimensions[0]
    y0, y1 = model.floor.dimensions[1]
    ax.set_xlim(x0 - 0.05, x1 + 0.05)
    ax.set_ylim(y0 - 0.05, y1 + 0.05)
    ax.set_aspect("equal")
    ax.set_xlabel("x (L)")
    ax.set_ylabel("y (L), belt moves up")
    ax.set_title(title if title is not None else
                 f"t = {model.sim_time:.1f} s, {model.p.n_robots} robots, "
                 f"rule {'on' if model.p.corridor_rule else 'off'}", fontsize=9)
    return ax


def save_snapshot(model, path, **kwargs) -> None:
    ax = draw_world(model, **kwargs)
    fig = ax.figure
    fmt = str(path).rsplit(".", 1)[-1]
    atomic_write(path, lambda tmp: fig.savefig(tmp, format=fmt, bbox_inches="tight"))
    plt.close(fig)
