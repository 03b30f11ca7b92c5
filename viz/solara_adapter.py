"""The app's one reliance on SolaraViz's internals (written for Mesa 3.5.1).

SolaraViz takes no first grid layout from the caller: Mesa 3.5.1 builds it with the module
function ``solara_viz.make_initial_grid_layout``, which the app replaces. The model's own reliance
on Mesa's internals is ``model/mesa_adapter.py``, which also checks Mesa's version.
"""

from __future__ import annotations

from mesa.visualization import solara_viz

import model.mesa_adapter  # noqa: F401  (checks Mesa's version first)


def set_initial_grid_layout(layout) -> None:
    """Make SolaraViz place its component cards with ``layout(num_components)`` (a list of
    ``{"i", "x", "y", "w", "h", "moved"}``): Mesa 3.5.1's SolaraViz has no parameter for it."""
    solara_viz.make_initial_grid_layout = layout
