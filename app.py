"""The fleet in the browser (Fig. 2b, live): ``fleet app`` or ``solara run app.py``.

Mesa's SolaraViz with our own components: the world view (areas, robots at their footprint coloured
by state, items, engagement lines, optional perception circles), text read-outs, and plots of the
lost ratio and of the robots per state over time. Beyond the paper, controls and a read-out line
for the allocation policy, the arrival process and robot failures (rate, mode, repair time); failed
robots are drawn in grey.

Each browser session has its own model, and many may be open at once on one server (docs/app.md).
A page draws the ``Frame`` its model copied after its last step; a step waits while its page
renders, and only while a page of its session is connected (``viz/session.py`` says why). The
pictures are kept between frames and only what moves is drawn again (``viz/live.py``). An error
while stepping stops the model and shows in red in the read-outs ("The model stopped: ...", also
in the server's log); one while drawing shows in the card that failed, and the rest of the page
goes on.
"""

from __future__ import annotations

import logging
import os

import reacton.core
import solara
from mesa.visualization import Slider, SolaraViz
from mesa.visualization.utils import update_counter
from solara.server.kernel_context import get_current_context

from agents.state import State
from analysis.snapshot import STATE_COLOURS
from model.fleet import FleetModel
from model.layout import SHIPPED, shipped_layouts
from model.parameters import ParameterError, Parameters
from viz import solara_adapter
from viz.live import LiveSeries, LiveWorld
from viz.session import LIVE_MODELS, Frame, Session, cull_closed_sessions
from viz.status import write_status_in_background

#: steps per render (and per Step click): 21 steps = 1.05 simulated s per frame. Odd, as
#: SolaraViz's "Render Interval" slider takes odd values only (from 1 by 2)
RENDER_INTERVAL = 21
#: a row of the plots' data every 20 steps (1 simulated s)
RECORD_EVERY = 20
#: Play's pause between frames (Mesa's "Play Interval" slider; it can slow Play down): 1 ms, as
#: a frame waits for the page's render pass anyway (20 ms cost a fifth of the frame rate)
PLAY_INTERVAL_MS = 1

log = logging.getLogger("fleet.app")
show_perception = solara.reactive(False)
cull_closed_sessions()
if os.environ.get("FLEET_APP_STATUS"):  # fleet app --status FILE
    write_status_in_background(os.environ["FLEET_APP_STATUS"])


def parse_seed(text) -> tuple[int, str | None]:
    """The seed typed in the app: (seed, None), or (1, what is wrong and what is allowed)."""
    t = str(text).strip()
    if t.isascii() and t.isdigit():
        return int(t), None
    return 1, f"seed {str(text)!r} is not allowed: type a whole number >= 0 (running seed 1)"


#: the floor picker's first choice: no layout file, the cell the parameters build (Fig. 2a)
PAPER_FLOOR = "the paper's cell (parameters)"


class AppModel(FleetModel):
    """FleetModel with the app's controls: a text seed (SolaraViz passes it as typed), the
    ``floor`` (``PAPER_FLOOR`` or the name of a shipped layout file, ``layouts/NAME.toml``) and
    the ``scenario`` that SolaraViz's Reset adds, which this model does not use.

    Bad input never breaks the page: a seed that is not a whole number >= 0, or a parameter the
    model refuses, runs the defaults instead and ``input_error`` says what was wrong (the read-outs
    show it in red)."""

    def __init__(self, seed="1", scenario=None, floor=PAPER_FLOOR, **params):
        value, error = parse_seed(seed)
        if floor != PAPER_FLOOR:
            params["layout_file"] = str(SHIPPED / f"{floor}.toml")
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
    # the floor: the paper's cell, or a shipped layout file (docs/layouts.md; beyond the paper)
    "floor": {"type": "Select", "value": PAPER_FLOOR, "values": [PAPER_FLOOR, *shipped_layouts()],
              "label": "Floor (a layout file of layouts/, docs/layouts.md)"},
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
    # actuation noise (beyond the paper): 0 is the paper's exact actuation, where jams never part
    "motion_noise": Slider("Heading noise of the wheels (rad; 0: exact, as in the paper)",
                           DEFAULTS.motion_noise, 0.0, 1.0, 0.05),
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
    cards = [dict(x=0, y=0, w=6, h=25), dict(x=6, y=0, w=6, h=9), dict(x=6, y=9, w=6, h=8),
             dict(x=6, y=17, w=6, h=8)]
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
