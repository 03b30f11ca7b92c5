import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

# HYPOTHESIS_PROFILE=long for the fuzz run by hand; "ci" (default) keeps CI quick.
settings.register_profile("ci", max_examples=12, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("long", max_examples=300, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


#: the files about the whole system: the command line and sweeps in subprocesses, kills and
#: interrupts, the browser, Dask clusters, notebooks, the long fuzz batches. ``pytest -m quick``
#: (the edit-run loop) leaves them out, and the tests marked ``slow``; CI runs everything
WHOLE_SYSTEM = {"test_app.py", "test_app_load.py", "test_app_session.py", "test_cli.py",
                "test_control.py", "test_distributed.py", "test_fuzz.py", "test_reliability.py",
                "test_report.py", "test_sensitivity_runs.py", "test_studies.py", "test_sweep.py"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name not in WHOLE_SYSTEM and item.get_closest_marker("slow") is None:
            item.add_marker(pytest.mark.quick)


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


#: the Chromium the browser tests drive (Debian's; Playwright's own download is not reachable)
CHROMIUM = os.environ.get("FLEET_CHROMIUM", "/usr/bin/chromium")


@pytest.fixture(scope="session")
def browser_type_launch_args(browser_type_launch_args):
    """pytest-playwright's browser: Debian's Chromium, headless (test_app.py, test_app_load.py)."""
    if not Path(CHROMIUM).exists():
        pytest.fail(f"no Chromium at {CHROMIUM}: apt-get install chromium (CI does), or set "
                    "FLEET_CHROMIUM")
    return {**browser_type_launch_args, "executable_path": CHROMIUM, "headless": True,
            "args": ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                     "--disable-component-update", "--disable-sync", "--no-first-run"]}
