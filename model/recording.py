"""What a run reads out and records: the model's read-outs (``ReadOuts``: the items' counts of
Eq. 9 and the run's statistics, each kept by the part of the model that counts it), the model
variables its ``DataCollector`` collects every ``record_every`` steps (and at the last step), the
per-agent trace (parameter ``trace``), and the trace as a table."""

from __future__ import annotations

from agents.state import State


def _jam_figure(name: str):
    def figure(model):
        return model.stats.jam_watch.recorded(model)[name]

    figure.__name__ = name
    return figure


#: the jam and corridor-encounter figures of a run (``model.jams``)
JAM_FIGURES = ("jams", "jams_dissolved", "jam_time_share", "jam_longest_s", "corridor_encounters",
               "lost_ratio_after_encounter")


def _state_count(state: State):
    def count(model) -> int:
        return model.state_counts[state]

    count.__name__ = f"robots_{state.label}"
    return count


class _Of:
    """A figure that a part of the model keeps: ``model.<name>`` is ``model.<part>.<attr>``."""

    def __init__(self, part: str, attr: str | None = None):
        self.part, self.attr = part, attr

    def __set_name__(self, owner, name: str) -> None:
        self.attr = self.attr or name

    def __get__(self, model, owner=None):
        return self if model is None else getattr(getattr(model, self.part), self.attr)

    def __set__(self, model, value) -> None:  # (a scene set up by hand, e.g. in a test)
        setattr(getattr(model, self.part), self.attr, value)


class ReadOuts:
    """The read-outs of ``FleetModel``: the items' counts (Eq. 9) from its ``conveyor``, the run's
    statistics from its ``stats`` (``model.statistics.RunStatistics``), the failures from its
    ``failure_times``."""

    items_total = _Of("conveyor", "total")
    items_collected = _Of("conveyor", "collected")
    items_lost = _Of("conveyor", "lost")
    items_dropped = _Of("conveyor", "dropped")  # (beyond the paper: in items_lost)
    lost_ratio = _Of("conveyor")
    overlap_pairs, overlap_pairs_mean, overlap_pairs_max = (_Of("stats") for _ in range(3))
    contacts, contacts_mean, contacts_max = (_Of("stats") for _ in range(3))
    speed_ratio_mean, stalled, stalled_share = (_Of("stats") for _ in range(3))
    stall_steps, longest_stall_steps, longest_stall_s = (_Of("stats") for _ in range(3))
    coverage, coverage_mean, s1_lower_share = (_Of("stats") for _ in range(3))
    corridor_incursions, grip_misses, tracks_lost = (_Of("stats") for _ in range(3))
    jam_robots = _Of("stats")

    @property
    def sim_time(self) -> float:
        """Simulated seconds since the start."""
        return self.steps / self.p.steps_per_second

    @property
    def items_on_belt(self) -> int:
        return len(self.belt)

    @property
    def items_carried(self) -> int:
        return len(self.carried)

    @property
    def items_in_flight(self) -> int:
        """Items on the belt or carried by a robot."""
        return len(self.belt) + len(self.carried)

    @property
    def failures(self) -> int:
        """How many times a robot failed so far (beyond the paper)."""
        return self.failure_times.count if self.failure_times is not None else 0

    @property
    def repairs(self) -> int:
        return self.failure_times.repairs if self.failure_times is not None else 0


#: model variable -> FleetModel attribute (or function of the model)
MODEL_REPORTERS = {
    "time_s": "sim_time",
    "items_total": "items_total",
    "items_collected": "items_collected",
    "items_lost": "items_lost",
    "items_dropped": "items_dropped",
    "items_in_flight": "items_in_flight",
    "items_on_belt": "items_on_belt",
    "items_carried": "items_carried",
    "lost_ratio": "lost_ratio",
    "overlap_pairs": "overlap_pairs",
    "overlap_pairs_mean": "overlap_pairs_mean",
    "overlap_pairs_max": "overlap_pairs_max",
    "corridor_incursions": "corridor_incursions",
    "contacts": "contacts",
    "contacts_mean": "contacts_mean",
    "contacts_max": "contacts_max",
    "speed_ratio_mean": "speed_ratio_mean",
    "stalled_share": "stalled_share",
    "stalled": "stalled",
    "longest_stall_s": "longest_stall_s",
    "coverage": "coverage",
    "coverage_mean": "coverage_mean",
    "s1_lower_share": "s1_lower_share",
    "jam_robots": "jam_robots",  # stalled robots in the largest touching cluster (model/jams.py)
    **{name: _jam_figure(name) for name in JAM_FIGURES},
    **{f"robots_{s.label}": _state_count(s) for s in State},  # (robots_failed: beyond the paper)
    "failures": "failures",
    # the closed loop: grips that missed, robots the controller lost track of
    "grip_misses": "grip_misses",
    "tracks_lost": "tracks_lost",
}

#: per-agent variables of the trace (robots and items)
AGENT_REPORTERS = {"kind": "kind", "state": "state_name", "x": "x", "y": "y"}


def trace_frame(model):
    """The per-step agent table of a run with ``trace``: step, time_s, agent_id, kind, state, x, y."""
    df = model.datacollector.get_agent_vars_dataframe().reset_index()
    df = df.rename(columns={"Step": "step", "AgentID": "agent_id"})
    df["step"] = df["step"].astype("int64")
    df.insert(1, "time_s", df["step"] / model.p.steps_per_second)
    return df[["step", "time_s", "agent_id", "kind", "state", "x", "y"]]
