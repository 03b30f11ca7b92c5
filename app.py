"""The fleet in the browser (Fig. 2b, live): ``fleet app`` or ``solara run app.py``.

Mesa's SolaraViz with our own components: the world drawn by ``analysis.live`` (areas, robots at
their footprint coloured by state, items, engagement lines, optional perception circles), text
read-outs, and plots of the lost ratio and of the robots per state over time. Beyond the paper
(issue 15), controls and a read-out line for the allocation policy, the arrival process and robot
failures (rate, mode, repair time); failed robots are drawn in grey.

Each browser session has its own model, and a lab may open many at once on one server (issue 17;
docs/app.md). Play steps a session's model in a thread of its own and asks the page for a frame
after every Render Interval of steps; the page draws it in the same thread, or in the session's
websocket thread when that one is drawing already. Four rules keep that safe and fair:

* **A page draws a copy, never the live model.** After each step the model keeps a ``Frame``:
  the world's positions and states (``WorldFrame``), the read-out's lines and how many rows of
  collected data are complete. A drawing reads only that, so it never sees a step half done (a plot
  reading the DataCollector mid-row raised "Length of values (582) does not match length of index
  (581)"), and neither waits for the other.
* **Play does not step while the page draws.** When a render pass was going on in the websocket
  thread, reacton handed it every new frame; with Play asking for frames faster than they were
  drawn, that pass need not end, the page got no frames and the thread did not get back to the
  Pause click (a session stayed at "Simulated time: 0.00" while its model ran on). A 2 s time-out
  let Play step on anyway, and under load (frames of 4-5 s) every frame ran into it; there is
  none now: a step waits until no render pass of its page is going on (``Session.may_step``).
* **Drawing is cheap:** only what moves is drawn again for each frame (``analysis.live``), about
  15 ms for the world and 2 ms for each plot instead of about 200 and 70, so one session plays at
  11-17 times real time and six sessions share the machine without one starving.
* **A closed session lets go.** A page closed while playing used to leave its model playing on the
  server, a core's worth of work for no one, until Solara culled the session after its
  ``cull_timeout`` of 24 h. Now a model steps only while a page of its session is connected, and
  Solara culls a session 30 s after its last page went away (``CULL_TIMEOUT``, time enough to
  reconnect; the environment variable ``SOLARA_KERNEL_CULL_TIMEOUT`` overrides it). Then its model
  stops for good, and the memory is collected and given back to the system (``release_memory``).

An error while stepping stops the model and shows in red in the read-outs ("The model stopped:
...", also in the server's log); one while drawing shows in the card that failed, and the rest of
the page goes on.
"""

from __future__ import annotations

import ctypes
import gc
import json
import logging
import os
import threading
import time
import weakref
from dataclasses import dataclass

import reacton.core
import solara
import solara.server.settings
from mesa.visualization import Slider, SolaraViz
from mesa.visualization.utils import update_counter
from solara.server.kernel_context import PageStatus, get_current_context

from agents.state import State
from analysis.live import LiveSeries, LiveWorld
from analysis.snapshot import STATE_COLOURS, WorldFrame
from viz import solara_adapter
from model.files import atomic_write_text
from model.fleet import FleetModel
from model.parameters import ParameterError, Parameters

#: steps per render (and per Step click): 21 steps = 1.05 simulated s per frame. Odd, as
#: SolaraViz's "Render Interval" slider takes odd values only (from 1 by 2): it showed 20 as 21.
RENDER_INTERVAL = 21
#: a row of the plots' data every 20 steps (1 simulated s)
RECORD_EVERY = 20
#: Play's pause between frames (Mesa's "Play Interval" slider; it can slow Play down): 1 ms, as
#: a frame waits for the page's render pass anyway (20 ms cost a fifth of the frame rate)
PLAY_INTERVAL_MS = 1
#: how often a step waiting for its page's render pass to end looks again
RENDER_POLL_S = 0.002
#: how often a step of a session whose page went away looks whether it came back
UNWATCHED_POLL_S = 0.1
#: how long Solara keeps a session whose page went away (it may reconnect within this time)
CULL_TIMEOUT = "30s"

if "SOLARA_KERNEL_CULL_TIMEOUT" not in os.environ:
    solara.server.settings.kernel.cull_timeout = CULL_TIMEOUT

log = logging.getLogger("fleet.app")
show_perception = solara.reactive(False)
#: every model and session alive in this server (weak references: they do not keep one alive)
LIVE_MODELS: weakref.WeakSet = weakref.WeakSet()
LIVE_SESSIONS: weakref.WeakSet = weakref.WeakSet()


def parse_seed(text) -> tuple[int, str | None]:
    """The seed typed in the app: (seed, None), or (1, what is wrong and what is allowed)."""
    t = str(text).strip()
    if t.isascii() and t.isdigit():
        return int(t), None
    return 1, f"seed {str(text)!r} is not allowed: type a whole number >= 0 (running seed 1)"


def release_memory() -> None:
    """Collect what closed sessions left (their models sit in reference cycles) and hand the freed
    memory back to the system (glibc keeps freed memory for reuse unless trimmed)."""
    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc: the memory is reused, not returned
        pass


class Session:
    """One browser session's side of the app: the lock its page holds while it renders, its
    Solara kernel (whose pages may go away and come back), and whether the session has closed."""

    def __init__(self, kernel=None):
        self.render_lock = None
        # (a weak reference: a session's models must not keep Solara's kernel alive)
        self.kernel = weakref.ref(kernel) if kernel is not None else None
        self.model = None  # the page's model variable (a solara.Reactive), which Reset sets
        self.closed = threading.Event()
        LIVE_SESSIONS.add(self)

    def watched(self) -> bool:
        """Whether a page of this session is connected (Solara's ``page_status``). A page that
        went away may reconnect within ``CULL_TIMEOUT``; no one is watching until then."""
        if self.kernel is None:
            return True
        kernel = self.kernel()  # solara.server.kernel_context.VirtualKernelContext
        return kernel is not None and PageStatus.CONNECTED in list(kernel.page_status.values())

    def may_step(self) -> bool:
        """Wait until no render pass of this page is going on and a page is connected (only looks
        at the render lock, never takes it: a render that found it taken would be left to us);
        False once the session has closed."""
        while not self.closed.is_set():
            lock = self.render_lock
            if lock is not None and lock.locked():
                self.closed.wait(RENDER_POLL_S)
            elif not self.watched():  # (a page closed while playing used to play on unseen)
                self.closed.wait(UNWATCHED_POLL_S)
            else:
                return True
        return False

    def close(self) -> None:
        """The session ended: its model stops, its page's model variable lets go of it, and the
        memory is given back shortly after (once Solara has let go of the page's widgets)."""
        self.closed.set()
        if self.model is not None:
            # Solara 1.58's use_task (Mesa's Play) keeps each session's task, and so the model
            # variable its Play loop reads, in a list for the life of the process (solara PR
            # #1180 fixed it in a later release): the variable must not keep the model
            self.model.set(ENDED)
        threading.Timer(1.0, release_memory).start()


class Ended:
    """What a closed session's model variable holds: no model, and a Play loop that reads it
    stops (``running`` False)."""

    running = False
    steps = 0

    def step(self) -> None:
        pass


ENDED = Ended()


@dataclass(frozen=True)
class Frame:
    """What a page draws of a model: a copy taken between two steps."""

    world: WorldFrame
    readout: tuple[str, ...]
    rows: int  # rows of collected data complete at this instant

    @classmethod
    def of(cls, model) -> Frame:
        return cls(WorldFrame.of(model), readout_lines(model),
                   len(model.datacollector.model_vars["time_s"]))


class AppModel(FleetModel):
    """FleetModel with the app's controls: a text seed (SolaraViz passes it as typed) and the
    ``scenario`` that SolaraViz's Reset adds, which this model does not use.

    Bad input never breaks the page: a seed that is not a whole number >= 0, or a parameter the
    model refuses, runs the defaults instead and ``input_error`` says what was wrong (the read-outs
    show it in red)."""

    def __init__(self, seed="1", scenario=None, **params):
        value, error = parse_seed(seed)
        try:
            Parameters().replace(**params)
        except ParameterError as err:
            error = f"{err} (running the default fleet)" + (f"; {error}" if error else "")
            params = {k: v for k, v in params.items() if k in ("duration", "record_every")}
        super().__init__(rng=value, **params)
        self.input_error = error
        self.step_error = None  # what made a step fail (the model stops there)
        self.session = None  # the Session showing it (set when its page first draws it)
        self.frame = Frame.of(self)
        LIVE_MODELS.add(self)

    def step(self) -> None:
        session = self.session
        if session is not None and not session.may_step():
            self.running = False  # the session closed: Play's loop ends
            return
        if self.step_error:
            return
        try:
            super().step()
        except Exception as err:  # noqa: BLE001 (shown in the page and logged, not lost)
            # a step that failed leaves the model half stepped: it stops there, and says why
            log.exception("a step of the model failed")
            self.step_error = f"{type(err).__name__}: {err} (at step {self.steps}; Reset starts over)"
            self.running = False
            return
        self.frame = Frame.of(self)


session_context = solara.create_context(None)


def guarded(what: str, draw) -> None:
    """Draw a card's content; an error shows in the card (and the server's log), not silently,
    and the rest of the page goes on."""
    try:
        draw()
    except Exception as err:  # noqa: BLE001 (any failure of a drawing is shown, not raised)
        log.exception("the %s could not be drawn", what)
        solara.Error(f"The {what} could not be drawn: {type(err).__name__}: {err}. The model goes "
                     "on; press Step or Play to draw it again.")


def shown(model):
    """The frame of ``model`` to draw, and the model tied to this page's session."""
    session = solara.use_context(session_context)
    if session is not None and model.session is not session:
        model.session = session
    return model.frame


@solara.component
def WorldView(model):
    update_counter.get()
    frame = shown(model)
    world = solara.use_memo(LiveWorld, [])  # one per page, kept across frames and Resets
    solara.Checkbox(label="Show perception circles (r_perc in s1, r_perc_ea otherwise)",
                    value=show_perception)
    guarded("world view", lambda: solara.Image(world.png(frame.world, show_perception.value)))


def failures_line(model) -> str:
    """The read-out of issue 15's features (beyond the paper): the allocation policy, the arrival
    process, and the failures so far, repairs, robots failed now and carried items they dropped."""
    p = model.p
    repair = f"repair after {p.repair_time:g} s" if p.repair_time > 0 else "never repaired"
    return (f"Policy: {p.policy}; arrivals: {p.arrival_process}; failures: {model.failures} "
            f"({p.failure_rate:g} per robot-hour, {p.failure_mode}, {repair}), repairs: "
            f"{model.repairs}, failed now: {model.state_counts[State.FAILED]}, items dropped: "
            f"{model.items_dropped}")


def readout_lines(model) -> tuple[str, ...]:
    """The read-out's lines for ``model`` now."""
    counts = ", ".join(f"{s.label} {model.state_counts[s]}" for s in State)
    return (
        f"Simulated time: {model.sim_time:.2f} s (step {model.steps})",
        f"Robots: {model.p.n_robots} ({counts})",
        f"Corridor rule: {'on' if model.p.corridor_rule else 'off'}",
        f"Items: total {model.items_total}, collected {model.items_collected}, "
        f"lost {model.items_lost}, in flight {model.items_in_flight}",
        f"Lost ratio: {model.lost_ratio:.3f}",
        f"Overlapping robot pairs: {model.overlap_pairs} (contact: {model.p.contact})",
        f"Crowding: {model.contacts} pairs in contact, {model.stalled} robots stalled; "
        f"speed achieved / commanded {model.speed_ratio_mean:.3f}, longest stall "
        f"{model.longest_stall_s:.1f} s",
        f"Idle fleet covers {100 * model.coverage:.0f}% of the working area",
        failures_line(model),
    )


@solara.component
def Readout(model):
    update_counter.get()
    frame = shown(model)
    with solara.Column(gap="2px", classes=["fleet-readout"]):
        for label, error in (("Input error", model.input_error),
                             ("The model stopped", model.step_error)):
            if error:
                solara.Text(f"{label}: {error}", style={"color": "#b00020", "font-weight": "bold"})
        for line in frame.readout:
            solara.Text(line)


@solara.component
def SeriesPlot(model, measure: dict[str, str], top=None):
    """Model variables (name -> colour) against simulated time: the rows of collected data that
    were complete when the frame was taken (the DataCollector only appends)."""
    update_counter.get()
    frame = shown(model)
    plot = solara.use_memo(lambda: LiveSeries(measure), [])

    def draw():
        data = model.datacollector.model_vars
        values = {name: data[name][:frame.rows] for name in measure}
        solara.Image(plot.png(data["time_s"][:frame.rows], values, top))

    guarded("plot", draw)


@solara.component
def LostPlot(model):
    SeriesPlot(model, {"lost_ratio": "tab:red"})


@solara.component
def StatePlot(model):
    SeriesPlot(model, {f"robots_{s.label}": STATE_COLOURS[s] for s in State}, model.p.n_robots)


DEFAULTS = Parameters()  # the sliders start at the model's defaults

model_params = {
    "n_robots": Slider("Number of robots", DEFAULTS.n_robots, 1, 60, 1),
    "corridor_rule": {"type": "Checkbox", "value": DEFAULTS.corridor_rule,
                      "label": "Keep s3 robots out of the inlet corridor (corridor rule, §4)"},
    "contact": {"type": "Select", "value": DEFAULTS.contact, "values": ["none", "rigid"],
                "label": "Contact between footprints"},
    "policy": {"type": "Select", "value": DEFAULTS.policy,
               "values": ["paper", "greedy", "assignment"],
               "label": "Item allocation (paper: local, §2.2; others: central)"},
    "arrival_process": {"type": "Select", "value": DEFAULTS.arrival_process,
                        "values": ["normal", "poisson"],
                        "label": "Arrivals (normal: Table 1, μ and σ; poisson: mean μ)"},
    "arrival_mean": Slider("Mean time between items μ (s)", DEFAULTS.arrival_mean, 0.5, 10.0, 0.5),
    "arrival_sd": Slider("Spread of the time between items σ (s)", DEFAULTS.arrival_sd, 0.0, 5.0,
                         0.5),
    "belt_speed": Slider("Belt speed (L/s)", DEFAULTS.belt_speed, 0.01, 0.2, 0.01),
    "v_max": Slider("Robot speed v_c (L/s)", DEFAULTS.v_max, 0.02, 0.3, 0.01),
    "r_ea": Slider("Engaging radius r_ea (L)", DEFAULTS.r_ea, 0.1, 0.6, 0.05),
    # failures (beyond the paper): up to 60 per robot-hour, so that 16 robots fail within seconds
    "failure_rate": Slider("Failures per robot-hour (0: none)", DEFAULTS.failure_rate, 0.0, 60.0,
                           1.0),
    "failure_mode": {"type": "Select", "value": DEFAULTS.failure_mode, "values": ["stop", "remove"],
                     "label": "Failed robot (stop: an obstacle; remove: taken off)"},
    "repair_time": Slider("Repair time (s; 0: never repaired)", DEFAULTS.repair_time, 0.0, 120.0,
                          5.0),
    "seed": {"type": "InputText", "value": "1", "label": "Seed"},
    "duration": 3600.0,
    "record_every": RECORD_EVERY,
}

def _layout(num_components):
    """A tall card for the world view, the read-outs and the two plots in a column beside it
    (Mesa 3.5.1's SolaraViz takes no layout argument; this replaces its default grid)."""
    cards = [dict(x=0, y=0, w=6, h=24), dict(x=6, y=0, w=6, h=8), dict(x=6, y=8, w=6, h=8),
             dict(x=6, y=16, w=6, h=8)]  # (the read-outs' card holds the line of issue 15)
    return [{"i": i, "moved": False, **cards[i % len(cards)]} for i in range(num_components)]


solara_adapter.set_initial_grid_layout(_layout)

@solara.component
def Page():
    """One model per browser session (a model made at import would be shared by every visitor)."""
    first = solara.use_memo(lambda: AppModel(seed="1", duration=3600.0,
                                             record_every=RECORD_EVERY), [])
    model = solara.use_reactive(first)  # (SolaraViz's Reset puts a new model in it)
    session = solara.use_memo(lambda: Session(get_current_context()), [])
    session.render_lock = reacton.core.get_render_context().thread_lock
    session.model = model
    solara.use_effect(lambda: session.close, [])  # (runs when the session's page is closed)
    session_context.provide(session)
    return SolaraViz(model, components=[WorldView, Readout, LostPlot, StatePlot],
                     model_params=model_params, name="Upside-down robot fleet",
                     play_interval=PLAY_INTERVAL_MS, render_interval=RENDER_INTERVAL)


def rss_mb() -> float:
    """This process's resident memory now, in MB (0 where /proc is missing)."""
    try:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:")) / 1024
    except (OSError, StopIteration):
        return 0.0


def status() -> dict:
    """What this server holds: live sessions and models, each model's steps, the memory."""
    models = list(LIVE_MODELS)
    return {"time": time.time(),
            "rss_mb": rss_mb(),
            "sessions": sum(not s.closed.is_set() for s in list(LIVE_SESSIONS)),
            "models": [{"id": id(m), "steps": m.steps,
                        "closed": m.session is not None and m.session.closed.is_set()}
                       for m in models]}


def write_status(path: str, every: float = 0.5) -> None:
    """Write ``status()`` as JSON to ``path`` every ``every`` s (``fleet app --status FILE``)."""
    failing = False
    while True:
        try:
            atomic_write_text(path, json.dumps(status()))
            failing = False
        except OSError as err:  # (a full disk, a folder removed: say so once, and go on trying)
            if not failing:
                log.warning("fleet app --status %s: cannot write it (%s)", path, err)
            failing = True
        time.sleep(every)


if os.environ.get("FLEET_APP_STATUS"):
    threading.Thread(target=write_status, args=(os.environ["FLEET_APP_STATUS"],), daemon=True,
                     name="fleet-app-status").start()
