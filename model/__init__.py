"""The world: parameters, geometry of Fig. 2a, belt and spawning, stepping, data collection."""


def __getattr__(name):  # lazy, so that agents/ can import model.world without a cycle
    if name == "FleetModel":
        from model.fleet import FleetModel

        return FleetModel
    if name in ("Parameters", "ParameterError"):
        from model import parameters

        return getattr(parameters, name)
    raise AttributeError(name)
