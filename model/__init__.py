"""The world: parameters, geometry of Fig. 2a, belt and spawning, stepping, data collection."""
