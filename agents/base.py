"""What robots and items share: a place in Mesa's continuous space."""

from mesa.experimental.continuous_space import ContinuousSpaceAgent


class PlacedAgent(ContinuousSpaceAgent):
    """A continuous-space agent whose coordinates read as plain floats (for reporters, traces)."""

    kind = "agent"

    @property
    def x(self) -> float:
        return float(self.position[0])

    @property
    def y(self) -> float:
        return float(self.position[1])
