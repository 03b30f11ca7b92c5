"""The studies, their questions and the columns that tell their configurations apart; the
thresholds of the fleet sizing. Plain data: the command line reads it without the analysis."""

from __future__ import annotations

from dataclasses import dataclass

#: the g_e thresholds of the fleet sizing: "nearly all items" (finding 2's 1 %) and a looser 5 %
THRESHOLDS = (0.01, 0.05)
#: the paper's fleet: where the policies and failures sentences read g_e (else the nearest size)
REFERENCE_FLEET = 16
#: the columns of a load of the policies study: the mean gap between items and its sd
LOAD = ("arrival_mean", "arrival_sd")


@dataclass(frozen=True)
class Study:
    name: str
    question: str
    #: what tells one configuration from another, fleet size included
    columns: tuple[str, ...]
    #: run columns averaged per configuration in the table, where the runs have them
    means: tuple[str, ...] = ()

    @property
    def groups(self) -> list[str]:
        """The columns of one curve against fleet size (a line of the figure, a sizing row)."""
        return [c for c in self.columns if c != "n_robots"]


STUDIES = {
    "policies": Study("policies", "Would smarter allocation save robots?",
                      ("arrival_mean", "arrival_sd", "policy", "n_robots")),
    "failures": Study("failures", "What if robots break?",
                      ("failure_mode", "n_robots", "failure_rate"),
                      ("failures", "items_dropped", "robots_failed")),
    "capacity": Study("capacity", "How many robots for my belt?",
                      ("arrival_mean", "belt_speed", "n_robots")),
    "camera": Study("camera", "What does a real camera cost?",
                    ("camera_noise", "grip_margin", "camera_latency", "camera_drop", "camera_every",
                     "n_robots"), ("grip_misses", "tracks_lost")),
}


def label(threshold: float) -> str:
    """The column suffix of a threshold: 0.01 -> '1pct'."""
    return f"{100 * threshold:g}pct"
