import os
import subprocess
import sys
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


#: compiles every kernel into numba's cache: models that call each of them (the defaults, soft
#: footprints, both central policies, the closed loop, the invariant checker's contact geometry)
WARM_UP = """
from control.loop import ClosedLoopModel
from model.fleet import FleetModel
from model.invariants import InvariantChecker
for options in ({}, {"contact": "none"}, {"policy": "greedy"}, {"policy": "assignment"}):
    FleetModel(n_robots=8, duration=30, rng=1, **options).run()
ClosedLoopModel(n_robots=8, duration=1, rng=1).run()
checked = FleetModel(n_robots=8, duration=1, rng=1)
checked.checker = InvariantChecker()
checked.run()
"""


def pytest_configure(config):
    """On a clean clone numba's cache is empty, and every process of the suite that starts before
    it is filled (the workers, the command lines they start) would compile the kernels itself,
    some 15 s of CPU each: fill it once, before the workers start."""
    if hasattr(config, "workerinput") or os.environ.get("NUMBA_DISABLE_JIT") == "1":
        return
    from model.compiling import CACHE, numba
    if numba is None or CACHE is None or any(Path(CACHE).rglob("*.nbi")):
        return
    root = Path(__file__).resolve().parents[1]
    subprocess.run([sys.executable, "-c", WARM_UP], cwd=root, capture_output=True, timeout=600,
                   env={**os.environ, "PYTHONPATH": str(root)})  # (a failure shows in the tests)


#: the longest files first (seconds of their tests on a clean clone here, `--durations=0`): the
#: workers take whole files in this order (`--dist loadfile`), so the last file to start is a short
#: one and neither worker waits long for the other at the end; a hint only, every other file
#: follows in name order
LONGEST_FIRST = {"test_app_load.py": 110, "test_reference.py": 109, "test_app.py": 94,
                 "test_fuzz.py": 83, "test_distributed.py": 82, "test_sensitivity_runs.py": 60,
                 "test_cli.py": 55, "test_studies.py": 52, "test_reliability.py": 48,
                 "test_sweep.py": 41, "test_sensitivity.py": 40, "test_report.py": 40,
                 "test_architecture.py": 34, "test_noise.py": 28}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name not in WHOLE_SYSTEM and item.get_closest_marker("slow") is None:
            item.add_marker(pytest.mark.quick)
    items.sort(key=lambda item: -LONGEST_FIRST.get(item.path.name, 0))  # (stable: within a file
    # and among the others, the order stays)


@pytest.fixture
def quiet():
    """Parameters for hand-placed scenarios: no random arrivals during the test."""
    return dict(arrival_mean=1e6, arrival_sd=0.0)


#: The world the hand-computed numbers of the equation, world and state-machine tests are worked out
#: in: the soft-footprint defaults before the calibration with contact (k1 = 2.5, the corridor 0.15
#: wide, 0.7 long, its opening 0.35; Eq. 1 read literally; r_perc_ea as given), with robots that
#: drive exactly what they are commanded (no actuation noise). Those tests state rules of the
#: paper, which hold in any world; pinning one keeps their numbers by hand.
HAND_WORLD = dict(contact="none", k1=2.5, k4=0.15, corridor_length=0.7, corridor_opening=0.35,
                  cover_factor=1.0, r_perc_ea_mode="fixed", motion_noise=0.0)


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
