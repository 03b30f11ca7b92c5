"""The app under a lab's load, in real headless Chromium: several sessions at once on one
``fleet app``, each in a browser context of its own (its own Solara session), and the server's own
account of its sessions and models from ``fleet app --status FILE``.

The server here culls a closed session after 3 s (``SOLARA_KERNEL_CULL_TIMEOUT``) instead of the
app's 30 s, so that releasing is seen within seconds; test_app_session.py checks the 30 s."""

import json
import re
import time
from collections import Counter

import pytest
from test_app import LOCAL, serving, wait_for

SERVER: dict = {}


@pytest.fixture(scope="module")
def url(tmp_path_factory):
    folder = tmp_path_factory.mktemp("app_load")
    SERVER["status"] = folder / "status.json"
    SERVER["log"] = folder / "server.log"
    with serving(SERVER["log"], "--status", str(SERVER["status"]),
                 env={"SOLARA_KERNEL_CULL_TIMEOUT": "3s"}) as address:
        yield address


def status() -> dict:
    """The server's sessions and models, as it wrote them last (every 0.5 s)."""
    return json.loads(SERVER["status"].read_text())


def fresh_status() -> dict:
    """A status written after this call."""
    now = time.time()
    assert wait_for(lambda: status()["time"] > now + 0.1, timeout=10)
    return status()


def open_models() -> list[dict]:
    return [m for m in status()["models"] if not m["closed"]]


def tracebacks() -> list[str]:
    text = SERVER["log"].read_text(errors="replace")
    return [line for line in text.splitlines() if line.startswith(("Traceback", "ERROR"))
            or "raised exception" in line or "could not be drawn" in line]


def open_sessions(browser, url, n: int) -> list:
    """n pages, each in a browser context of its own, with requests beyond 127.0.0.1 refused; all
    are asked for the app before any is waited for (as n users would), then each is loaded."""
    opened = []
    for _ in range(n):
        context = browser.new_context(viewport={"width": 1400, "height": 1000})
        page = context.new_page()
        page.errors = []
        page.route("**/*", lambda r: r.continue_() if r.request.url.startswith(LOCAL) else r.abort())
        page.on("pageerror", lambda e, page=page: page.errors.append(str(e)))
        page.goto(url, wait_until="commit")
        opened.append((context, page))
    for _, page in opened:
        page.get_by_role("button", name="Step").wait_for(timeout=120_000)
        page.get_by_text("Simulated time:").first.wait_for(timeout=120_000)
    return opened


def open_session(browser, url):
    """A page in a browser context of its own, loaded (``open_sessions``)."""
    return open_sessions(browser, url, 1)[0]


def shown(page) -> tuple[float, int]:
    """(simulated time, step) the page's read-out shows."""
    text = page.get_by_text(re.compile("^Simulated time:")).first.inner_text()
    m = re.match(r"Simulated time: ([\d.]+) s \(step (\d+)\)", text)
    return float(m[1]), int(m[2])


def settled(pages) -> list[int]:
    """The steps the pages show, once two reads 0.5 s apart agree (after a pause: the frames drawn
    before it are in)."""
    last = None
    for _ in range(20):
        now = [shown(p)[1] for p in pages]
        if now == last:
            break
        last = now
        time.sleep(0.5)
    return now


def play(page):
    page.get_by_role("button", name="▶").click()


def pause(page):
    page.get_by_role("button", name="❚❚").click()


@pytest.fixture
def sessions(browser, url):
    """Open sessions on demand; all are closed after the test."""
    opened = []

    def make(n):
        new = open_sessions(browser, url, n)
        opened.extend(new)
        return [page for _, page in new]

    yield make
    for context, _ in opened:
        context.close()


def test_six_sessions_playing_at_once_each_advance_and_show_their_own_model(sessions):
    """Each page moves on (none stays at 0 s while its model runs unseen), each gets a fair share
    of the machine, and what each page shows is the state of a model on the server: after Pause
    the pages' step counts are the server models' step counts, one for one."""
    pages = sessions(6)
    for page in pages:
        play(page)
    assert wait_for(lambda: all(shown(p)[0] > 0 for p in pages), timeout=30)  # all are playing
    start = [shown(p)[0] for p in pages]
    time.sleep(6)
    gained = [shown(p)[0] - s for p, s in zip(pages, start)]
    assert min(gained) > 0, gained
    assert min(gained) >= 0.4 * max(gained), gained  # a fair share: none left far behind
    for page in pages:
        pause(page)
    steps = settled(pages)
    assert min(steps) > 0
    assert Counter(steps) <= Counter(m["steps"] for m in fresh_status()["models"]), steps
    assert tracebacks() == []
    assert all(p.errors == [] for p in pages)


def test_pause_stops_the_model_on_the_server_not_only_the_page(sessions):
    (page,) = sessions(1)
    play(page)
    assert wait_for(lambda: shown(page)[0] >= 3.0, timeout=30)
    pause(page)
    time.sleep(1.5)
    _, step = shown(page)
    before = {m["id"]: m["steps"] for m in fresh_status()["models"]}
    assert step in before.values()
    time.sleep(3)
    assert {m["id"]: m["steps"] for m in fresh_status()["models"]} == before
    assert shown(page)[1] == step
    play(page)  # and Play goes on from there
    assert wait_for(lambda: shown(page)[1] > step, timeout=30)
    pause(page)


def test_a_bad_input_in_one_session_leaves_the_others_untouched(sessions):
    bad, *others = sessions(3)
    for page in others:
        play(page)
    time.sleep(3)
    before = [shown(p)[0] for p in others]
    seed = bad.get_by_label("Seed")
    seed.fill("not a seed")
    seed.press("Enter")
    bad.wait_for_timeout(600)
    bad.get_by_role("button", name="Reset").click()
    assert wait_for(lambda: bad.get_by_text(re.compile("^Input error:")).count() == 1)
    bad.get_by_role("button", name="Step").click()  # the bad session still runs (seed 1)
    assert wait_for(lambda: shown(bad)[1] > 0)
    time.sleep(4)
    after = [shown(p)[0] for p in others]
    assert all(a > b + 1.0 for a, b in zip(after, before)), (before, after)
    for page in others:
        assert page.get_by_text(re.compile("^Input error:")).count() == 0
        pause(page)
    assert tracebacks() == []


def test_closed_sessions_stop_and_are_released(browser, url):
    """Sessions closed (two of them while playing) stop stepping, and their models are collected
    soon after Solara culls them; the other sessions' models stay."""
    assert wait_for(lambda: fresh_status()["sessions"] == 0 and open_models() == [], timeout=60), \
        status()  # what the tests before left has gone
    kept = open_session(browser, url)
    opened = open_sessions(browser, url, 3)  # two playing, one stepped once
    for k, (_, page) in enumerate(opened):
        if k < 2:
            play(page)
        else:
            page.get_by_role("button", name="Step").click()
    assert wait_for(lambda: all(shown(p)[1] > 0 for _, p in opened), timeout=60)
    assert fresh_status()["sessions"] == 4
    for context, _ in opened:
        context.close()
    assert wait_for(lambda: fresh_status()["sessions"] == 1 and len(status()["models"]) == 1,
                    timeout=60), status()
    (model,) = status()["models"]
    assert not model["closed"]  # the session still open kept its model
    kept[1].get_by_role("button", name="Step").click()
    assert wait_for(lambda: shown(kept[1])[1] > 0)
    kept[0].close()
    assert wait_for(lambda: fresh_status()["sessions"] == 0 and status()["models"] == [],
                    timeout=60), status()
    assert tracebacks() == []
