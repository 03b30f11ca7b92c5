"""Draw the world of one model at one instant (Fig. 2b style): areas, robots by state, items,
engagement lines, the waypoint I and the barycentre U; a stalled robot (one that achieved under
10 % of its commanded speed in the last step: a crowd or a wall held it) has a thick rim.

Beyond the paper (issue 15), a failed robot is drawn in grey: with ``failure_mode`` "stop" (it
stays where it halted, an obstacle) its footprint is solid grey with a dark cross over it; with
"remove" (taken off the ceiling) only a dashed grey outline marks where it was. The legend has a
"failed" entry when the model can fail (``failure_rate`` > 0) or a robot has failed, so that a run
without failures looks as Fig. 2b."""

from __future__ import annotations

import matplotlib.pyplot as plt
from matplotlib.collections import LineCollection
from matplotlib.legend_handler import HandlerPatch
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Rectangle

from agents.state import FSM_STATES, Area, State
from model.files import atomic_write

STATE_COLOURS = {State.COVER: "#d62728", State.ENGAGE: "#ff7f0e", State.UNLOAD: "#2ca02c",
                 State.RETURN: "#9467bd", State.FAILED: "#7f7f7f"}
STATE_NAMES = {State.COVER: "s1 cover", State.ENGAGE: "s2 engage", State.UNLOAD: "s3 unload",
               State.RETURN: "s4 return", State.FAILED: "failed"}
#: a failed robot: "stop" (an obstacle) solid grey with a cross in FAILED_MARK; "remove" (off the
#: ceiling) a dashed outline in the grey of STATE_COLOURS[State.FAILED]
FAILED_MARK = "#222222"
FAILED_GID = {"stop": "failed-stop", "remove": "failed-remove"}  # the artists' gid, for tests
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
    lines, crosses = [], []
    stalled = model.stall_steps > 0  # achieved under 10 % of the commanded speed last step
    removed = model.p.failure_mode == "remove"
    for robot in model.fleet:
        x, y = robot.position
        if robot.state is State.FAILED:  # (beyond the paper) it neither senses nor moves
            if removed:
                _removed_robot(ax, (x, y), radius)
            else:
                _stopped_robot(ax, (x, y), radius)
                d = radius * 0.8 / 2 ** 0.5  # the cross's arms end inside the footprint
                crosses += [[(x - d, y - d), (x + d, y + d)], [(x - d, y + d), (x + d, y - d)]]
            continue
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
    if crosses:
        ax.add_collection(LineCollection(crosses, colors=FAILED_MARK, linewidths=1.2, zorder=4.5,
                                         gid=FAILED_GID["stop"]))
    items = [it.position for it in model.belt] + [it.position for it in model.carried]
    if items:
        xs, ys = zip(*items)
        ax.scatter(xs, ys, s=9, color="#5bc0eb", edgecolor="#1f77b4", lw=0.3, zorder=5,
                   label="items")
    if legend:
        for state in FSM_STATES:
            ax.scatter([], [], s=40, color=STATE_COLOURS[state], edgecolor="k", lw=0.4,
                       label=STATE_NAMES[state])
        ax.scatter([], [], s=40, color="white", edgecolor="k", lw=1.8, label="stalled")
        handles, labels = ax.get_legend_handles_labels()
        if model.p.failure_rate > 0 or model.state_counts[State.FAILED]:
            handles.append(_failed_legend_handle(removed))
            labels.append(STATE_NAMES[State.FAILED] + (" (taken off)" if removed else
                                                       " (stays, an obstacle)"))
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7,
                  frameon=False, handler_map={Circle: HandlerPatch(patch_func=_ring_in_legend)})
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


def _stopped_robot(ax, xy, radius) -> None:
    """A failed robot that stays where it halted ("stop"): solid grey (its cross is drawn with
    the others')."""
    ax.add_patch(Circle(xy, radius, facecolor=STATE_COLOURS[State.FAILED], edgecolor=FAILED_MARK,
                        lw=0.8, zorder=4, gid=FAILED_GID["stop"]))


def _removed_robot(ax, xy, radius) -> None:
    """Where a failed robot was taken off the ceiling ("remove"): a dashed outline only."""
    ax.add_patch(Circle(xy, radius, fill=False, edgecolor=STATE_COLOURS[State.FAILED], ls="--",
                        lw=1.0, zorder=4, gid=FAILED_GID["remove"]))


def _failed_legend_handle(removed: bool):
    """The legend's "failed" marker: as the robot is drawn (a grey disc under a cross, or a
    dashed grey ring)."""
    grey = STATE_COLOURS[State.FAILED]
    if removed:  # (a marker's edge cannot be dashed: a ring patch, drawn by _ring_in_legend)
        return Circle((0, 0), 1, fill=False, edgecolor=grey, ls="--", lw=1.0)
    disc = Line2D([], [], ls="", marker="o", ms=7, mfc=grey, mec=FAILED_MARK, mew=0.8)
    cross = Line2D([], [], ls="", marker="x", ms=4.5, mec=FAILED_MARK, mew=1.2)
    return (disc, cross)


def _ring_in_legend(legend, orig_handle, xdescent, ydescent, width, height, fontsize):
    """A circle in the legend's handle box (matplotlib's default for a patch is a rectangle)."""
    return Circle((width / 2 - xdescent, height / 2 - ydescent), 0.45 * min(width, height))


def save_snapshot(model, path, **kwargs) -> None:
    ax = draw_world(model, **kwargs)
    fig = ax.figure
    fmt = str(path).rsplit(".", 1)[-1]
    atomic_write(path, lambda tmp: fig.savefig(tmp, format=fmt, bbox_inches="tight"))
    plt.close(fig)
