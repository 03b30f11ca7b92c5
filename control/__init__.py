"""The real fleet's control: the controller that drives camera-tracked robots with the paper's
state machine and forces (``controller.py``), the bridge's line schema that feeds it frames
(``bridge.py``), and the closed loop that couples it and a simulated camera (``camera.py``) to a
simulated world (``loop.py``)."""

from __future__ import annotations


def model_class(parameters):
    """The model class that runs ``parameters``: ``ClosedLoopModel`` when ``closed_loop`` is on
    (the controller, fed by the camera, decides for the robots), else ``FleetModel``."""
    from control.loop import ClosedLoopModel
    from model.fleet import FleetModel

    return ClosedLoopModel if parameters.closed_loop else FleetModel
