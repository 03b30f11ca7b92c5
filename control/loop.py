"""The closed loop: a simulated world run as a real fleet is run."""

from __future__ import annotations

from model.fleet import FleetModel


class ClosedLoopModel(FleetModel):
    """A ``FleetModel`` whose robots a ``FleetController`` drives from a camera's frames."""
