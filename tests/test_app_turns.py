"""How Play and the page take turns on one model (app.py's ``Turns``), without a browser.

The browser tests in test_app.py show the symptoms (a frozen page, a server traceback); these pin
the rules: a step and a drawing never overlap, a waiting drawing goes before the next step, and
Play steps on only when the page has drawn the last frame and its render pass has ended."""

import importlib.util
import threading
from pathlib import Path

import pytest

spec = importlib.util.spec_from_file_location("fleet_app", Path(__file__).parents[1] / "app.py")
app = importlib.util.module_from_spec(spec)
spec.loader.exec_module(app)


def started(fn):
    t = threading.Thread(target=fn, daemon=True)
    t.start()
    return t


def blocked(t, s=0.3):
    t.join(s)
    return t.is_alive()


def test_a_step_and_a_drawing_never_overlap_and_a_waiting_drawing_goes_first():
    turns, order = app.Turns(), []
    stepping = threading.Event()
    release = threading.Event()

    def first_step():
        with turns.step():
            stepping.set()
            release.wait(5)
            order.append("step 1")

    def drawing():
        with turns.drawing():
            order.append("drawing")

    def second_step():
        with turns.step():
            order.append("step 2")

    t1 = started(first_step)
    assert stepping.wait(5)
    t2 = started(drawing)
    assert blocked(t2)  # the step holds the model
    t3 = started(second_step)
    assert blocked(t3)
    release.set()
    for t in (t1, t2, t3):
        t.join(5)
    assert order == ["step 1", "drawing", "step 2"]


def test_play_waits_until_the_page_has_drawn_the_frame_asked_for():
    turns = app.Turns()
    turns.frame_drawn(3, threading.Lock())
    assert not blocked(started(lambda: turns.wait_for_page(3, timeout=5)))  # drawn already
    waiting = started(lambda: turns.wait_for_page(4, timeout=5))
    assert blocked(waiting)
    turns.frame_drawn(4, threading.Lock())
    assert not blocked(waiting, 2)


def test_play_waits_until_the_render_pass_that_drew_the_frame_has_ended():
    render_lock = threading.Lock()
    render_lock.acquire()  # a render pass is going on (on the page's websocket thread, say)
    turns = app.Turns()
    turns.frame_drawn(1, render_lock)
    waiting = started(lambda: turns.wait_for_page(1, timeout=5))
    assert blocked(waiting)
    render_lock.release()
    assert not blocked(waiting, 2)
    assert not render_lock.locked()  # Play only looked at the lock, it never took it


@pytest.mark.parametrize("held", [False, True])
def test_a_page_that_stopped_drawing_does_not_stop_play_for_good(held):
    render_lock = threading.Lock()
    turns = app.Turns()
    turns.frame_drawn(1, render_lock)
    if held:
        render_lock.acquire()
    waiting = started(lambda: turns.wait_for_page(1 if held else 2, timeout=0.5))
    assert not blocked(waiting, 5)
