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
