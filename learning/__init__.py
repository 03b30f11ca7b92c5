"""Learning on the closed loop: ``env.FleetEnv``, a PettingZoo environment whose agents correct the
controller's commands (needs the ``learning`` extra: PettingZoo and Gymnasium)."""
