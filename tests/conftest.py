import os

import pytest
from hypothesis import HealthCheck, settings

# HYPOTHESIS_PROFILE=long for the fuzz run by hand; "ci" (default) keeps CI quick.
settings.register_profile("ci", max_examples=12, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("long", max_examples=300, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture
def quiet():
    """Parameters for hand-placed scenarios: no random arrivals during the test."""
    return dict(arrival_mean=1e6, arrival_sd=0.0)


#: The world the hand-computed numbers of the equation, world and state-machine tests are worked out
#: in: the soft-footprint defaults before the calibration with contact (k1 = 2.5, the corridor 0.15
#: wide, 0.7 long, its opening 0.35; Eq. 1 read literally; r_perc_ea as given). Those tests state
#: rules of the paper, which hold in any world; pinning one keeps their numbers by hand.
HAND_WORLD = dict(contact="none", k1=2.5, k4=0.15, corridor_length=0.7, corridor_opening=0.35,
                  cover_factor=1.0, r_perc_ea_mode="fixed")
