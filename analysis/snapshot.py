"""Draw the world of one model at one instant (Fig. 2b style): areas, robots by state, items,
engagement lines, the waypoint I and the barycentre U; a stalled robot (one that achieved under
10 % of its commanded speed in the last step: a crowd or a wall held it) has a thick rim.

Beyond the paper, a failed robot is drawn in grey: with ``failure_mode`` "stop" (it
stays where it halted, an obstacle) its footprint is solid grey with a dark cross over it; with
"remove" (taken off the ceiling) only a dashed grey outline marks where it was. The legend has a
"failed" entry when the model can fail (``failure_rate`` > 0) or a robot has failed, so that a run
without failures looks as Fig. 2b.

What is drawn is a ``WorldFrame``: the positions and states copied out of the model at one instant.
The drawing is in two parts, ``draw_static`` (areas, U and I, the legend, the axes) and
``draw_moving`` (robots, lines, items), so that the live app (``analysis/live.py``) draws the first
once and only the second for each frame; ``draw_world`` draws both."""

from __future__ import annotations

from dataclasses import dataclass

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.legend_handler import HandlerPatch
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Rectangle
from matplotlib.patches import Polygon as MplPolygon

from agents.state import FSM_STATES, Area, State
from analysis.figures import save_figure
from model.shapes import Disc, Polygon

STATE_COLOURS = {State.COVER: "#d62728", State.ENGAGE: "#ff7f0e", State.UNLOAD: "#2ca02c",
                 State.RETURN: "#9467bd", State.FAILED: "#7f7f7f"}
STATE_NAMES = {State.COVER: "s1 cover", State.ENGAGE: "s2 engage", State.UNLOAD: "s3 unload",
               State.RETURN: "s4 return", State.FAILED: "failed"}
#: a failed robot: "stop" (an obstacle) solid grey with a cross in FAILED_MARK; "remove" (off the
#: ceiling) a dashed outline in the grey of STATE_COLOURS[State.FAILED]
FAILED_MARK = "#222222"
FAILED_GID = {"stop": "failed-stop", "remove": "failed-remove"}  # the artists' gid, for tests
ITEM_STYLE = dict(s=9, color="#5bc0eb", edgecolor="#1f77b4", lw=0.3)
AREA_STYLE = {Area.ARRIVAL: ("#e8e8e8", "items arrival area"), Area.WA: ("#fdf6e3", "working area"),
              Area.IC: ("#dbe9f6", "inlet corridor"), Area.UA: ("#e3f3df", "unload area")}


@dataclass(frozen=True)
class WorldFrame:
    """What a picture of the world shows at one instant, copied out of the model: it can be drawn
    while the model steps on (the live app draws frames taken between steps)."""

    time: float
    n_robots: int
    corridor_rule: bool
    floor: object  # the world's geometry (it does not change during a run)
    radius: float  # of a robot's footprint
    removed: bool  # failed robots are taken off (failure_mode "remove") rather than left standing
    failed_legend: bool  # the legend has a "failed" entry (the model can fail, or a robot has)
    xy: np.ndarray  # (n, 2): each robot's position
    states: tuple  # each robot's State
    stalled: np.ndarray  # (n,): the robot achieved under 10 % of its commanded speed last step
    perception: np.ndarray  # (n,): the radius within which it feels other robots
    lines: tuple  # ((x, y), (x, y)) from each engaging robot to its item on the belt
    items: np.ndarray  # (m, 2): items on the belt and carried

    @classmethod
    def of(cls, model) -> WorldFrame:
        fleet = list(model.fleet)
        stall = model.stall_steps
        lines = tuple((tuple(r.position), tuple(r.item.position)) for r in fleet
                      if r.state is State.ENGAGE and r.item is not None and r.item.on_belt)
        items = [it.position for it in model.belt] + [it.position for it in model.carried]
        return cls(time=model.sim_time, n_robots=model.p.n_robots,
                   corridor_rule=model.p.corridor_rule, floor=model.floor,
                   radius=model.footprint / 2, removed=model.p.failure_mode == "remove",
                   failed_legend=model.p.failure_rate > 0 or model.state_counts[State.FAILED] > 0,
                   xy=np.array([r.position for r in fleet], dtype=float).reshape(-1, 2),
                   states=tuple(r.state for r in fleet),
                   stalled=np.array([stall[r.row] > 0 for r in fleet], dtype=bool),
                   perception=np.array([model.radii.get(r.state, (0.0,))[0] for r in fleet],
                                       dtype=float),
                   lines=lines, items=np.array(items, dtype=float).reshape(-1, 2))

    def title(self) -> str:
        return (f"t = {self.time:.1f} s, {self.n_robots} robots, "
                f"rule {'on' if self.corridor_rule else 'off'}")


def draw_world(model, ax=None, perception: bool = False, legend: bool = True, title: str | None = None):
    """Draw ``model`` (or a ``WorldFrame`` of it) on ``ax`` (a new figure if None); return the axes."""
    frame = model if isinstance(model, WorldFrame) else WorldFrame.of(model)
    if ax is None:
        _, ax = plt.subplots(figsize=(4.2, 6.4), dpi=120)
    draw_static(frame, ax, legend=legend)
    draw_moving(frame, ax, perception=perception)
    ax.set_title(title if title is not None else frame.title(), fontsize=9)
    return ax


def draw_static(frame: WorldFrame, ax, legend: bool = True) -> None:
    """What stays put: the areas, U and I, the legend, the axes."""
    for world in frame.floor.cells:  # one cell per belt (the paper's world has one)
        draw_cell(ax, world)
    if legend:
        ax.scatter([], [], **ITEM_STYLE, label="items")
        for state in FSM_STATES:
            ax.scatter([], [], s=40, color=STATE_COLOURS[state], edgecolor="k", lw=0.4,
                       label=STATE_NAMES[state])
        ax.scatter([], [], s=40, color="white", edgecolor="k", lw=1.8, label="stalled")
        handles, labels = ax.get_legend_handles_labels()
        if frame.failed_legend:
            handles.append(_failed_legend_handle(frame.removed))
            labels.append(STATE_NAMES[State.FAILED] + (" (taken off)" if frame.removed else
                                                       " (stays, an obstacle)"))
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7,
                  frameon=False, handler_map={Circle: HandlerPatch(patch_func=_ring_in_legend)})
    x0, x1 = frame.floor.dimensions[0]
    y0, y1 = frame.floor.dimensions[1]
    ax.set_xlim(x0 - 0.05, x1 + 0.05)
    ax.set_ylim(y0 - 0.05, y1 + 0.05)
    ax.set_aspect("equal")
    ax.set_xlabel("x (L)")
    ax.set_ylabel("y (L), belt moves up")


def draw_cell(ax, world) -> None:
    """One cell (``model.world.World``): its areas (labelled in the legend once, by the first
    cell), its obstacles, U and I."""
    for area, (colour, label) in AREA_STYLE.items():
        r = world.rects[area]
        ax.add_patch(Rectangle((r.x0, r.y0), r.x1 - r.x0, r.y1 - r.y0, facecolor=colour,
                               edgecolor="#555555", lw=0.8, zorder=0,
                               label=label if world.index == 0 else None))
    draw_obstacles(ax, world)
    ax.plot(*world.U, marker="+", color="k", ms=8, zorder=3)
    ax.annotate("U", world.U, xytext=(4, 4), textcoords="offset points", fontsize=8)
    ax.plot(*world.I, marker="x", color="k", ms=6, zorder=3)
    ax.annotate("I", world.I, xytext=(-10, 4), textcoords="offset points", fontsize=8)


#: how an obstacle of a layout file is drawn (beyond the paper)
OBSTACLE_STYLE = dict(facecolor="#7a7a7a", edgecolor="#333333", hatch="///", lw=0.8, zorder=1)


def draw_obstacles(ax, world, label: bool = True) -> None:
    """The obstacles of ``world``'s cell (a layout file's), labelled once."""
    for k, o in enumerate(world.cell.obstacles):
        name = "obstacle" if label and world.index == 0 and k == 0 else None
        if isinstance(o, Disc):
            ax.add_patch(Circle((o.x, o.y), o.r, **OBSTACLE_STYLE, label=name))
        elif isinstance(o, Polygon):
            ax.add_patch(MplPolygon(o.points, closed=True, **OBSTACLE_STYLE, label=name))
        else:
            ax.add_patch(Rectangle((o.x0, o.y0), o.x1 - o.x0, o.y1 - o.y0, **OBSTACLE_STYLE,
                                   label=name))


def draw_moving(frame: WorldFrame, ax, perception: bool = False) -> list:
    """What moves: robots at their footprint coloured by state (a thick rim when stalled, grey
    when failed), perception circles on request, engagement lines and items. Returns the artists
    added (the live view removes them before drawing the next frame)."""
    radius = frame.radius
    added, crosses = [], []
    for (x, y), state, still, r in zip(frame.xy, frame.states, frame.stalled, frame.perception):
        if state is State.FAILED:  # (beyond the paper) it neither senses nor moves
            if frame.removed:
                added.append(_removed_robot(ax, (x, y), radius))
            else:
                added.append(_stopped_robot(ax, (x, y), radius))
                d = radius * 0.8 / 2 ** 0.5  # the cross's arms end inside the footprint
                crosses += [[(x - d, y - d), (x + d, y + d)], [(x - d, y + d), (x + d, y - d)]]
            continue
        added.append(_add(ax, Circle((x, y), radius, facecolor=STATE_COLOURS[state],
                                     edgecolor="k", lw=1.8 if still else 0.4, alpha=0.9,
                                     zorder=4)))
        if perception:  # the radius within which it feels other robots
            added.append(_add(ax, Circle((x, y), r, fill=False, ls=":", lw=0.5,
                                         color="#555555", zorder=2)))
    if frame.lines:
        added.append(ax.add_collection(LineCollection(frame.lines, colors="#1f77b4",
                                                      linewidths=1.0, zorder=3)))
    if crosses:
        added.append(ax.add_collection(LineCollection(crosses, colors=FAILED_MARK, linewidths=1.2,
                                                      zorder=4.5, gid=FAILED_GID["stop"])))
    if len(frame.items):
        added.append(ax.scatter(frame.items[:, 0], frame.items[:, 1], **ITEM_STYLE, zorder=5))
    return added


def _add(ax, patch):
    """Add a moving patch to ``ax`` (clipped to it): as ``add_patch`` does, without widening the
    data limits (the axes' limits are fixed; working them out took a tenth of a live frame)."""
    return ax.add_artist(patch)


def _stopped_robot(ax, xy, radius) -> None:
    """A failed robot that stays where it halted ("stop"): solid grey (its cross is drawn with
    the others')."""
    return _add(ax, Circle(xy, radius, facecolor=STATE_COLOURS[State.FAILED],
                           edgecolor=FAILED_MARK, lw=0.8, zorder=4, gid=FAILED_GID["stop"]))


def _removed_robot(ax, xy, radius) -> None:
    """Where a failed robot was taken off the ceiling ("remove"): a dashed outline only."""
    return _add(ax, Circle(xy, radius, fill=False, edgecolor=STATE_COLOURS[State.FAILED],
                           ls="--", lw=1.0, zorder=4, gid=FAILED_GID["remove"]))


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
    """Draw ``model`` (``draw_world``'s options) into ``path``, in the format its suffix names."""
    fig = draw_world(model, **kwargs).figure
    save_figure(fig, path, (str(path).rsplit(".", 1)[-1],), tight_layout=False)
