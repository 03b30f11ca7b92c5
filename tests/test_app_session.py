"""How Play, the page and a session's end work together on one model (app.py, viz/session.py),
without a browser.

The browser tests (test_app.py, test_app_load.py) watch the pages; these pin the rules: a page
draws a copy taken between steps; a step waits while its page's render pass goes on (looking at the
lock, never taking it) and stops once its session has closed; a closed session's model is
collected."""

import gc
import importlib.util
import sys
import threading
import time
from pathlib import Path

from model.fleet import FleetModel
from viz.session import CULL_TIMEOUT, ENDED, LIVE_MODELS, LIVE_SESSIONS, Session
from viz.status import status

spec = importlib.util.spec_from_file_location("fleet_app", Path(__file__).parents[1] / "app.py")
app = importlib.util.module_from_spec(spec)
sys.modules["fleet_app"] = app
spec.loader.exec_module(app)


def started(fn):
    t = threading.Thread(target=fn, daemon=True)
    t.start()
    return t


def blocked(t, s=0.3):
    t.join(s)
    return t.is_alive()


def steps_done(model) -> int:
    """The steps the model has made, as its last frame's read-out says."""
    return int(model.frame.readout[0].split("step ")[1].rstrip(")"))


def test_a_step_waits_while_its_page_renders_and_never_takes_the_render_lock():
    session = Session()
    session.render_lock = threading.Lock()
    session.render_lock.acquire()  # a render pass is going on (on the websocket thread, say)
    model = app.AppModel(duration=60.0)
    model.session = session
    stepping = started(model.step)
    # (Mesa counts the step before it calls ours: the frame says what was stepped)
    assert blocked(stepping) and steps_done(model) == 0
    session.render_lock.release()
    assert not blocked(stepping, 5) and steps_done(model) == 1
    assert not session.render_lock.locked()  # only looked at it


def test_a_step_of_a_closed_session_does_not_step_and_ends_play():
    session = Session()
    session.render_lock = threading.Lock()
    session.render_lock.acquire()  # the page was rendering when the session ended
    model = app.AppModel(duration=60.0)
    model.session = session
    waiting = started(model.step)
    assert blocked(waiting)
    session.close()  # wakes the waiting step at once
    assert not blocked(waiting, 1)
    assert steps_done(model) == 0 and model.running is False  # Play's loop sees running False
    model.step()
    assert steps_done(model) == 0


def test_a_model_not_yet_shown_steps():
    model = app.AppModel(duration=60.0)
    assert model.session is None
    for _ in range(3):
        model.step()
    assert model.steps == 3 and model.frame.readout[0] == "Simulated time: 0.15 s (step 3)"


def test_every_frame_read_while_the_model_steps_is_consistent():
    """A thread plays while this one reads frames as a page would: every frame's read-out, world
    and rows of collected data belong to one instant (the plots read data[name][:rows], which the
    DataCollector only appends to); none raises."""
    model = app.AppModel(duration=600.0, record_every=1)  # a row each step: the race at its widest
    done = threading.Event()

    def play():
        for _ in range(3000):
            model.step()
        done.set()

    started(play)
    read = 0
    while not done.is_set() or read < 50:
        frame = model.frame
        steps = int(frame.readout[0].split("step ")[1].rstrip(")"))  # (steps_done, one frame)
        assert frame.world.time == steps / 20
        data = model.datacollector.model_vars
        columns = {name: data[name][:frame.rows] for name in data}
        assert {len(c) for c in columns.values()} == {frame.rows}
        assert frame.rows == steps + 1  # a row at the start and after each step
        assert columns["time_s"][-1] == frame.world.time
        read += 1
    assert read > 50 and model.steps == 3000


class Variable:
    """Stands in for the page's model variable (a solara.Reactive), which Solara 1.58 keeps for
    the life of the process through Play's task."""

    def __init__(self, value):
        self.value = value

    def set(self, value):
        self.value = value


def test_a_closed_session_lets_its_model_be_collected():
    gc.collect()
    before = len(LIVE_MODELS)
    sessions = [Session() for _ in range(3)]
    models = [app.AppModel(duration=60.0) for _ in sessions]
    for session, model in zip(sessions, models):
        model.session = session
        session.model = Variable(model)  # (kept alive below, as Solara keeps it)
        model.self_reference = model  # a reference cycle, as a page's widgets make
        model.step()
    assert len(LIVE_MODELS) == before + 3
    del models, model
    for s in sessions:
        s.close()
    deadline = time.time() + 10
    while len(LIVE_MODELS) > before and time.time() < deadline:
        time.sleep(0.1)  # release_memory runs 1 s after the close, in a timer thread
    assert len(LIVE_MODELS) == before
    assert all(s.model.value is ENDED for s in sessions)
    assert status()["sessions"] == sum(not s.closed.is_set() for s in LIVE_SESSIONS)


def test_solara_keeps_a_closed_session_for_30_s_not_24_h():
    import solara.server.settings

    assert CULL_TIMEOUT == "30s"
    if "SOLARA_KERNEL_CULL_TIMEOUT" not in __import__("os").environ:
        assert solara.server.settings.kernel.cull_timeout == "30s"


def test_a_drawing_that_fails_shows_in_its_card_and_the_log(caplog, monkeypatch):
    shown = []
    monkeypatch.setattr(app.solara, "Error", shown.append)  # (outside a render: record it)
    app.guarded("plot", lambda: 1 / 0)
    assert shown and shown[0].startswith("The plot could not be drawn: ZeroDivisionError")
    assert "the plot could not be drawn" in caplog.text


def test_a_step_that_fails_stops_the_model_and_says_why(monkeypatch, caplog):
    model = app.AppModel(duration=60.0)
    model.step()
    calls = []

    def broken(self):
        calls.append(self.steps)
        raise RuntimeError("a planted failure")

    monkeypatch.setattr(FleetModel, "step", broken)
    model.step()
    assert model.running is False
    assert model.step_error == "RuntimeError: a planted failure (at step 2; Reset starts over)"
    assert "a step of the model failed" in caplog.text
    assert model.frame.readout[0] == "Simulated time: 0.05 s (step 1)"  # the last whole step
    model.step()  # (Step pressed again) does not run a half-stepped model on
    assert calls == [2]
