"""The app's read-out: the lines of text that say where a model stands now."""

from __future__ import annotations

from agents.state import State
from model.jams import JAM_ROBOTS


def failures_line(model) -> str:
    """The read-out of what goes beyond the paper: the allocation policy, the arrival process, and
    the failures so far, repairs, robots failed now and carried items they dropped."""
    p = model.p
    repair = f"repair after {p.repair_time:g} s" if p.repair_time > 0 else "never repaired"
    return (f"Policy: {p.policy}; arrivals: {p.arrival_process}; failures: {model.failures} "
            f"({p.failure_rate:g} per robot-hour, {p.failure_mode}, {repair}), repairs: "
            f"{model.repairs}, failed now: {model.state_counts[State.FAILED]}, items dropped: "
            f"{model.items_dropped}")


def jam_line(model) -> str:
    """The read-out of jams (``model/jams.py``): the one holding now, if any, and the run's."""
    f = model.stats.jam_watch.summary(model)
    now = (f"{model.jam_robots} stalled robots locked together now" if model.jam_robots >= JAM_ROBOTS
           else "none now")
    noise = f"; heading noise {model.p.motion_noise:g} rad" if model.p.motion_noise > 0 else ""
    return (f"Jams: {now}; {f['jams']} so far ({f['jams_dissolved']} dissolved, longest "
            f"{f['jam_longest_s']:.0f} s); corridor encounters s3/s4: "
            f"{f['corridor_encounters']}{noise}")


def floor_line(model) -> str:
    """What the floor is: a layout file's name and cells, or the parameters' cell."""
    layout = model.p.floor_layout
    if layout is None:
        return f"Floor: the paper's cell ({model.p.layout}), {model.p.belts} belt(s)"
    obstacles = sum(len(c.obstacles) for c in layout.cells)
    return (f"Floor: layout {layout.name!r}, {len(layout.cells)} cell(s), {obstacles} "
            "obstacle(s)")


def readout_lines(model) -> tuple[str, ...]:
    """The read-out's lines for ``model`` now."""
    counts = ", ".join(f"{s.label} {model.state_counts[s]}" for s in State)
    return (
        f"Simulated time: {model.sim_time:.2f} s (step {model.steps})",
        f"Robots: {model.p.n_robots} ({counts})",
        f"Corridor rule: {'on' if model.p.corridor_rule else 'off'}",
        floor_line(model),
        f"Items: total {model.items_total}, collected {model.items_collected}, "
        f"lost {model.items_lost}, in flight {model.items_in_flight}",
        f"Lost ratio: {model.lost_ratio:.3f}",
        f"Overlapping robot pairs: {model.overlap_pairs} (contact: {model.p.contact})",
        f"Crowding: {model.contacts} pairs in contact, {model.stalled} robots stalled; "
        f"speed achieved / commanded {model.speed_ratio_mean:.3f}, longest stall "
        f"{model.longest_stall_s:.1f} s",
        jam_line(model),
        f"Idle fleet covers {100 * model.coverage:.0f}% of the working area",
        failures_line(model),
    )
