"""What a run records: the model variables its ``DataCollector`` collects every ``record_every``
steps (and at the last step), the per-agent trace (parameter ``trace``), and the trace as a table."""

from __future__ import annotations

from agents.state import State


def _state_count(state: State):
    def count(model) -> int:
        return model.state_counts[state]

    count.__name__ = f"robots_{state.label}"
    return count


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
