"""The browser app end to end: `fleet app` on 127.0.0.1, driven by a real headless Chromium."""

import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from contextlib import contextmanager
from pathlib import Path

import pytest

FLEET = str(Path(sys.executable).parent / "fleet")
#: steps per Step click that app.py asks SolaraViz for
RENDER_INTERVAL = int(re.search(r"^RENDER_INTERVAL = (\d+)$",
                                (Path(__file__).parents[1] / "app.py").read_text(), re.M)[1])
LOCAL = ("http://127.0.0.1", "ws://127.0.0.1", "data:", "blob:", "about:")


SERVER_LOG: dict[str, Path] = {}


def server_tracebacks() -> list[str]:
    """The exceptions the app's server printed so far (a component that raised, a step that
    failed): each shows as a Traceback in its log."""
    text = SERVER_LOG["path"].read_text(errors="replace")
    return [line for line in text.splitlines() if "raised exception" in line or
            line.startswith(("Traceback", "ERROR"))]


@contextmanager
def serving(log: Path, *options: str, env: dict | None = None):
    """``fleet app`` on a free 127.0.0.1 port (with ``options``), its output in ``log``: yields
    its address once it serves, and stops it after."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([FLEET, "app", "--port", str(port), *options], stdout=log.open("w"),
                            stderr=subprocess.STDOUT, start_new_session=True,
                            env={**os.environ, **(env or {})})
    url = f"http://127.0.0.1:{port}/"
    deadline = time.time() + 90
    while True:
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                if r.status == 200:
                    break
        except OSError:
            pass
        if time.time() > deadline or proc.poll() is not None:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail("fleet app did not start serving")
        time.sleep(0.3)
    try:
        yield url
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


@pytest.fixture(scope="module")
def app_url(tmp_path_factory):
    SERVER_LOG["path"] = tmp_path_factory.mktemp("app") / "server.log"
    with serving(SERVER_LOG["path"]) as url:
        yield url


@pytest.fixture
def app(page, app_url):
    """The app's page, with every request beyond 127.0.0.1 refused and recorded."""
    page.external, page.errors = [], []

    def route(r):
        if r.request.url.startswith(LOCAL):
            r.continue_()
        else:
            page.external.append(r.request.url)
            r.abort()

    page.route("**/*", route)
    page.on("console", lambda m: page.errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: page.errors.append(str(e)))
    page.set_viewport_size({"width": 1400, "height": 1000})
    page.goto(app_url)
    page.get_by_role("button", name="Step").wait_for(timeout=60_000)
    page.get_by_text("Robots:").first.wait_for(timeout=60_000)
    return page


def readout(page, label):
    text = page.get_by_text(re.compile(f"^{label}:")).first.inner_text()
    return text.split(":", 1)[1].strip()


def sim_time(page):
    return float(readout(page, "Simulated time").split()[0])


def wait_for(fn, timeout=30):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if fn():
            return True
        time.sleep(0.2)
    return False


def test_loads_offline_without_errors_and_shows_the_fleet(app, output_path):
    assert readout(app, "Robots").startswith("16 (s1 16")
    assert readout(app, "Corridor rule") == "on"
    # the world view and the two plots, rendered images of real size
    widths = "() => [...document.images].map(i => i.naturalWidth).filter(w => w > 300).length"
    assert wait_for(lambda: app.evaluate(widths) >= 3)
    app.wait_for_timeout(1000)
    os.makedirs(output_path, exist_ok=True)
    app.screenshot(path=os.path.join(output_path, "app.png"), full_page=True)
    assert app.external == [], app.external
    assert app.errors == [], app.errors


def test_step_advances_time(app):
    assert sim_time(app) == 0.0
    step = app.get_by_role("button", name="Step")
    step.click()
    assert wait_for(lambda: sim_time(app) > 0)
    app.wait_for_timeout(500)
    first = sim_time(app)
    # the steps app.py asks for (SolaraViz's slider takes odd values only: 21, not 20)
    assert readout(app, "Simulated time").endswith(f"(step {RENDER_INTERVAL})")
    step.click()
    assert wait_for(lambda: sim_time(app) > first)
    app.wait_for_timeout(500)
    assert sim_time(app) == pytest.approx(2 * first)  # each Step advances the same amount


def test_play_advances_and_pause_stops(app):
    app.get_by_role("button", name="▶").click()
    assert wait_for(lambda: sim_time(app) >= 2.0, timeout=30), server_tracebacks()
    app.get_by_role("button", name="❚❚").click()
    app.wait_for_timeout(1500)
    stopped = sim_time(app)
    app.wait_for_timeout(2000)
    assert sim_time(app) == stopped > 2.0
    assert app.errors == [], app.errors


def test_play_advances_on_every_new_page(app, context, app_url):
    """Play on one page after another, each closed after use: the page must show the fleet
    moving every time (were the Play click's render pass never to end, a page would stay at 0 s
    while its model ran on unseen; viz/session.py)."""
    app.close()
    for k in range(4):
        page = context.new_page()
        page.set_viewport_size({"width": 1400, "height": 1000})
        page.goto(app_url)
        page.get_by_role("button", name="Step").wait_for(timeout=60_000)
        page.get_by_text("Simulated time:").first.wait_for(timeout=60_000)
        page.get_by_role("button", name="▶").click()
        assert wait_for(lambda p=page: sim_time(p) >= 2.0, timeout=20), (k, sim_time(page))
        page.get_by_role("button", name="❚❚").click()
        page.close()
    assert server_tracebacks() == []


def test_playing_and_drawing_together_raise_nothing_on_the_server(app):
    """Play steps the model in a thread while the page draws it; a drawing must never read a
    step half done (a plot that read the collected data mid-row would raise "Length of values
    (582) does not match length of index (581)")."""
    app.get_by_role("button", name="▶").click()
    assert wait_for(lambda: sim_time(app) >= 15.0, timeout=60)
    app.get_by_role("button", name="❚❚").click()
    assert server_tracebacks() == []


def test_robot_slider_and_reset_change_the_fleet(app):
    slider = app.get_by_role("slider").nth(2)  # after the play and render interval sliders
    slider.focus()
    for _ in range(4):
        app.keyboard.press("ArrowRight")
    app.wait_for_timeout(800)
    app.get_by_role("button", name="Reset").click()
    assert wait_for(lambda: readout(app, "Robots").startswith("20 (s1 20"))
    assert sim_time(app) == 0.0


def test_corridor_rule_checkbox_changes_the_model(app):
    box = app.get_by_role("checkbox", name=re.compile("corridor rule", re.I))
    assert box.get_attribute("aria-checked") == "true"
    app.get_by_text("Keep s3 robots out of the inlet corridor").click()  # the label, as a user
    assert wait_for(lambda: box.get_attribute("aria-checked") == "false")
    app.wait_for_timeout(800)
    app.get_by_role("button", name="Reset").click()
    assert wait_for(lambda: readout(app, "Corridor rule") == "off")
    assert app.errors == [], app.errors


def test_each_browser_session_has_its_own_model(app, context, app_url):
    app.get_by_role("button", name="Step").click()
    assert wait_for(lambda: sim_time(app) > 0)
    other = context.new_page()
    other.goto(app_url)
    other.get_by_text("Simulated time:").first.wait_for(timeout=60_000)
    assert sim_time(other) == 0.0 and sim_time(app) > 0


#: seeds a user may type that are not whole numbers >= 0
BAD_SEEDS = ["abc", "-3", "1.5", " ", "²"]


def test_a_bad_seed_is_a_clear_message_not_a_broken_page(app):
    """Each bad seed in turn, on one page: Reset shows what was wrong and what is allowed, keeps the
    model it has, the page still steps, and a good seed clears the message."""
    seed = app.get_by_label("Seed")
    for typed in BAD_SEEDS:
        seed.fill(typed)
        seed.press("Enter")
        app.wait_for_timeout(500)
        app.get_by_role("button", name="Reset").click()
        assert wait_for(lambda: app.get_by_text(re.compile("^Input error:")).count() == 1), typed
        message = readout(app, "Input error")
        assert "whole number >= 0" in message and "is not allowed" in message, (typed, message)
        assert readout(app, "Robots").startswith("16 (s1 16") and sim_time(app) == 0.0, typed
        app.get_by_role("button", name="Step").click()  # the page still works
        assert wait_for(lambda: sim_time(app) > 0), typed
        seed.fill("7")
        seed.press("Enter")
        app.wait_for_timeout(500)
        app.get_by_role("button", name="Reset").click()
        assert wait_for(lambda: app.get_by_text(re.compile("^Input error:")).count() == 0), typed
        assert wait_for(lambda: sim_time(app) == 0.0), typed  # (Reset with seed 7: a new model)
    assert app.errors == [], app.errors


# -- beyond the paper: the controls of the allocation policy, the arrivals and failures ---------

def choose(page, label, option):
    """Pick ``option`` in the Select labelled ``label`` (a Vuetify menu), as a user would."""
    page.locator(".v-input", has_text=label).locator(".v-input__slot").click()
    page.get_by_role("option", name=option, exact=True).click()


def beyond_line(page) -> dict[str, str]:
    """The read-out line of policy, arrivals and failures, as {"policy": "greedy", ...}."""
    text = page.get_by_text(re.compile("^Policy:")).first.inner_text()
    return dict(re.findall(r"(policy|arrivals|failures|repairs|failed now|items dropped): (\w+)",
                           text.lower()))


#: how many pixels of the world view have the failed robots' grey (drawn opaque, so exact)
GREY_PIXELS = """() => {
    const img = [...document.images].find(i => i.naturalHeight > i.naturalWidth && i.naturalWidth > 300);
    const c = document.createElement("canvas");
    c.width = img.naturalWidth; c.height = img.naturalHeight;
    const g = c.getContext("2d");
    g.drawImage(img, 0, 0);
    const d = g.getImageData(0, 0, c.width, c.height).data;
    let n = 0;
    for (let k = 0; k < d.length; k += 4) n += d[k] === 127 && d[k + 1] === 127 && d[k + 2] === 127;
    return n;
}"""


def test_policy_and_arrival_selects_reach_the_model(app):
    assert beyond_line(app) == {"policy": "paper", "arrivals": "normal", "failures": "0",
                            "repairs": "0", "failed now": "0", "items dropped": "0"}
    choose(app, "Item allocation", "greedy")
    choose(app, "Arrivals (normal", "poisson")
    app.wait_for_timeout(800)
    app.get_by_role("button", name="Reset").click()
    assert wait_for(lambda: beyond_line(app)["policy"] == "greedy")
    assert beyond_line(app)["arrivals"] == "poisson"
    app.get_by_role("button", name="Step").click()  # the central allocator runs in the page
    assert wait_for(lambda: sim_time(app) > 0)
    assert server_tracebacks() == [] and app.errors == [], app.errors


def test_the_floor_picker_runs_a_shipped_layout_file(app):
    """Pick a shipped layout in the Floor select and Reset: the read-outs name it, the world view
    is drawn again (a lamp and a duct in it: another picture) and the fleet steps on it."""
    assert readout(app, "Floor") == "the paper's cell (upper_unload), 1 belt(s)"
    before = app.evaluate(WORLD_SRC)
    choose(app, "Floor (a layout file", "ceiling_fixtures")
    app.wait_for_timeout(800)
    app.get_by_role("button", name="Reset").click()
    assert wait_for(lambda: readout(app, "Floor") == "layout 'ceiling_fixtures', 1 cell(s), "
                                                     "2 obstacle(s)")
    assert wait_for(lambda: app.evaluate(WORLD_SRC) != before)
    app.get_by_role("button", name="Step").click()
    assert wait_for(lambda: sim_time(app) > 0)
    assert server_tracebacks() == [] and app.errors == [], app.errors


#: the world view's picture (the tall image), as its data URL
WORLD_SRC = """() => [...document.images].find(i => i.naturalHeight > i.naturalWidth
                                                 && i.naturalWidth > 300).src"""


def test_a_high_failure_rate_fails_robots_the_page_shows(app):
    rate = app.get_by_role("slider", name=re.compile("^Failures per robot-hour"))
    rate.focus()
    app.keyboard.press("End")  # the slider's maximum
    assert wait_for(lambda: rate.get_attribute("aria-valuenow") == "60")
    seed = app.get_by_label("Seed")
    seed.fill("3")  # its first robot fails at 2.8 s, the second at 4.5 s
    seed.press("Enter")
    app.wait_for_timeout(800)
    app.get_by_role("button", name="Reset").click()
    assert wait_for(lambda: "60 per robot-hour" in readout(app, "Policy"))
    assert wait_for(lambda: app.evaluate(GREY_PIXELS) > 0)  # the legend's "failed" entry
    grey_before = app.evaluate(GREY_PIXELS)
    app.get_by_role("button", name="▶").click()
    assert wait_for(lambda: int(beyond_line(app)["failures"]) > 0, timeout=30), server_tracebacks()
    app.get_by_role("button", name="❚❚").click()
    app.wait_for_timeout(1000)
    failed = int(beyond_line(app)["failed now"])
    assert failed > 0 and f"failed {failed})" in readout(app, "Robots")
    # the failed robots' grey footprints (about 50 opaque grey pixels each) are in the world view
    assert wait_for(lambda: app.evaluate(GREY_PIXELS) > grey_before + 25 * failed)
    assert server_tracebacks() == [] and app.errors == [], app.errors


def test_the_heading_noise_slider_sets_the_model_s_actuation_noise(app):
    """The defaults' noise is on the page; the slider at 0 and Reset give the paper's exact
    actuation (the read-out says no noise)."""
    assert wait_for(lambda: "heading noise 0.4 rad" in readout(app, "Jams"))
    noise = app.get_by_role("slider", name=re.compile("^Heading noise of the wheels"))
    noise.focus()
    app.keyboard.press("Home")  # the slider's minimum
    assert wait_for(lambda: noise.get_attribute("aria-valuenow") == "0")
    app.wait_for_timeout(800)
    app.get_by_role("button", name="Reset").click()
    assert wait_for(lambda: "heading noise" not in readout(app, "Jams"))
    app.get_by_role("button", name="Step").click()
    assert wait_for(lambda: sim_time(app) > 0)
    assert server_tracebacks() == [] and app.errors == [], app.errors


@pytest.mark.parametrize("mode", ["stop", "remove"])
def test_draw_world_shows_a_failed_robot_in_the_failed_style(mode):
    """In process (no browser): a failed robot is a grey disc with a dark cross ("stop": still
    an obstacle) or only a dashed grey outline ("remove": off the ceiling), and has a legend entry;
    a run without failures keeps the legend of Fig. 2b."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.colors import to_rgba
    from matplotlib.patches import Circle

    from agents.state import State
    from analysis.snapshot import FAILED_GID, STATE_COLOURS, draw_world
    from model.fleet import FleetModel

    model = FleetModel(rng=1, failure_rate=60.0, failure_mode=mode, duration=60.0)
    for _ in range(20 * 60):  # seed 1: the first robot fails at 5.1 s
        if model.state_counts[State.FAILED]:
            break
        model.step()
    failed = [r for r in model.fleet if r.state is State.FAILED]
    ax = draw_world(model, perception=True)  # (a failed robot has no perception circle)
    try:
        footprints = [p for p in ax.patches if isinstance(p, Circle)
                      and p.get_radius() == pytest.approx(model.footprint / 2)]
        marked = [p for p in footprints if p.get_gid() == FAILED_GID[mode]]
        assert sorted(tuple(p.center) for p in marked) == sorted(tuple(r.position) for r in failed)
        assert len(footprints) == model.p.n_robots  # and no other footprint for them
        grey = to_rgba(STATE_COLOURS[State.FAILED])
        crosses = [c for c in ax.collections if isinstance(c, LineCollection)
                   and c.get_gid() == FAILED_GID["stop"]]
        for p in marked:
            if mode == "stop":
                assert p.get_fill() and p.get_facecolor() == grey
            else:
                assert not p.get_fill() and p.get_linestyle() == "--"
                assert p.get_edgecolor() == grey
        assert len(crosses) == (mode == "stop")
        if crosses:
            assert len(crosses[0].get_segments()) == 2 * len(failed)
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert ("failed (stays, an obstacle)" if mode == "stop" else "failed (taken off)") in labels
    finally:
        plt.close(ax.figure)
    ax = draw_world(FleetModel(rng=1, duration=60.0))
    assert not any(t.get_text().startswith("failed") for t in ax.get_legend().get_texts())
    plt.close(ax.figure)
