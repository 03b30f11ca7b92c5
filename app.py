"""The fleet in the browser (Fig. 2b, live): ``fleet app`` or ``solara run app.py``.

Mesa's SolaraViz with our own components: the world drawn each render by ``analysis.snapshot``
(areas, robots at their footprint coloured by state, items, engagement lines, optional perception
circles), text read-outs, and plots of the lost ratio and of the robots per state over time.
Beyond the paper (issue 15), controls and a read-out line for the allocation policy, the arrival
process and robot failures (rate, mode, repair time); failed robots are drawn in grey.

Play steps the model in a thread of its own while the page draws it. Two ways that froze a page,
and what prevents them (``Turns``):

* a drawing that read the model halfway through a step (a DataCollector row half added: "Length of
  values (582) does not match length of index (581)") raised inside the render: steps and drawings
  take turns, every component reads the model in its own turn;
* Play ran ahead of the page: when the Play click's own render was still going on the session's
  websocket thread, reacton left each new frame to that thread, which kept rendering frame after
  frame and never got back to sending them (the page stayed at 0 s while the model ran on unseen;
  py-spy showed it). Play now steps on only when the page has drawn the last frame and no render
  pass is going on (``Turns.wait_for_page``), so every render pass ends and sends its frame.
"""

from __future__ import annotations

import threading
import time
from contextlib import contextmanager

import reacton.core
import solara
from matplotlib.figure import Figure
from mesa.visualization import Slider, SolaraViz
from mesa.visualization.utils import update_counter

from agents.state import State
from analysis.snapshot import STATE_COLOURS, draw_world
from model import mesa_adapter
from model.fleet import FleetModel
from model.parameters import ParameterError, Parameters

#: steps per render (and per Step click): 21 steps = 1.05 simulated s per frame, so that Play
#: runs faster than real time although each frame (matplotlib) takes a few hundred ms. Odd, as
#: SolaraViz's "Render Interval" slider takes odd values only (from 1 by 2): it showed 20 as 21.
RENDER_INTERVAL = 21
#: a row of the plots' data every 20 steps (1 simulated s)
RECORD_EVERY = 20
PLAY_INTERVAL_MS = 20
#: longest wait of Play for the page to draw a frame before it steps on anyway
FRAME_TIMEOUT_S = 2.0
#: how often Play looks whether a render pass has ended
RENDER_POLL_S = 0.005

show_perception = solara.reactive(False)


def parse_seed(text) -> tuple[int, str | None]:
    """The seed typed in the app: (seed, None), or (1, what is wrong and what is allowed)."""
    t = str(text).strip()
    if t.isascii() and t.isdigit():
        return int(t), None
    return 1, f"seed {str(text)!r} is not allowed: type a whole number >= 0 (running seed 1)"


class Turns:
    """Steps and drawings of one model, one at a time; a drawing that waits goes before the next
    step (a plain lock let the stepping thread, which takes it again within microseconds, starve
    the drawing); and a new frame waits until the page has drawn the last one."""

    def __init__(self):
        self._cond = threading.Condition()
        self._busy = False
        self._drawings_waiting = 0
        self._drawn = -1  # the last frame the page has drawn
        self._render_lock = None  # the page's render lock (reacton's), held during a render pass

    def frame_drawn(self, frame: int, render_lock) -> None:
        """The page drew ``frame`` in a render pass that holds ``render_lock``."""
        with self._cond:
            self._drawn = max(self._drawn, frame)
            self._render_lock = render_lock
            self._cond.notify_all()

    def wait_for_page(self, frame: int, timeout: float) -> None:
        """Until the page has drawn ``frame`` and its render pass has ended, or ``timeout`` s (a
        page that stopped drawing does not stop the model for good). Only looks at the render
        lock, never takes it: a render that found it taken would be left to us."""
        deadline = time.monotonic() + timeout
        with self._cond:
            self._cond.wait_for(lambda: self._drawn >= frame, timeout)
            lock = self._render_lock
        while lock is not None and lock.locked() and time.monotonic() < deadline:
            time.sleep(RENDER_POLL_S)

    @contextmanager
    def step(self):
        with self._cond:
            self._cond.wait_for(lambda: not self._busy and self._drawings_waiting == 0)
            self._busy = True
        try:
            yield
        finally:
            self._release()

    @contextmanager
    def drawing(self):
        with self._cond:
            self._drawings_waiting += 1
            self._cond.wait_for(lambda: not self._busy)
            self._drawings_waiting -= 1
            self._busy = True
        try:
            yield
        finally:
            self._release()

    def _release(self) -> None:
        with self._cond:
            self._busy = False
            self._cond.notify_all()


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
        self.turns = Turns()

    def step(self) -> None:
        # a frame is asked for by counting up update_counter (SolaraViz does it after each
        # "Render Interval" of steps, which the page can change): the page draws it first
        self.turns.wait_for_page(update_counter.value, FRAME_TIMEOUT_S)
        with self.turns.step():
            super().step()


@solara.component
def WorldView(model):
    frame = update_counter.get()
    solara.Checkbox(label="Show perception circles (r_perc in s1, r_perc_ea otherwise)",
                    value=show_perception)
    fig = Figure(figsize=(5.4, 7.0), dpi=90)
    ax = fig.subplots()
    with model.turns.drawing():
        draw_world(model, ax, perception=show_perception.value)
        model.turns.frame_drawn(frame, reacton.core.get_render_context().thread_lock)
    fig.tight_layout()
    solara.FigureMatplotlib(fig, format="png")


def failures_line(model) -> str:
    """The read-out of issue 15's features (beyond the paper): the allocation policy, the arrival
    process, and the failures so far, repairs, robots failed now and carried items they dropped."""
    p = model.p
    repair = f"repair after {p.repair_time:g} s" if p.repair_time > 0 else "never repaired"
    return (f"Policy: {p.policy}; arrivals: {p.arrival_process}; failures: {model.failures} "
            f"({p.failure_rate:g} per robot-hour, {p.failure_mode}, {repair}), repairs: "
            f"{model.repairs}, failed now: {model.state_counts[State.FAILED]}, items dropped: "
            f"{model.items_dropped}")


@solara.component
def Readout(model):
    update_counter.get()
    with model.turns.drawing():
        counts = ", ".join(f"{s.label} {model.state_counts[s]}" for s in State)
        lines = [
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
        ]
    with solara.Column(gap="2px", classes=["fleet-readout"]):
        if getattr(model, "input_error", None):
            solara.Text(f"Input error: {model.input_error}",
                        style={"color": "#b00020", "font-weight": "bold"})
        for line in lines:
            solara.Text(line)


@solara.component
def SeriesPlot(model, measure: dict[str, str]):
    """Model variables (name -> colour) against simulated time, from a copy of the collected
    data taken in a drawing's turn (Mesa's own plot component reads it unguarded)."""
    update_counter.get()
    with model.turns.drawing():
        df = model.datacollector.get_model_vars_dataframe()
    fig = Figure()
    ax = fig.subplots()
    for name, colour in measure.items():
        ax.plot(df["time_s"], df[name], label=name, color=colour)
    ax.legend(loc="best")
    ax.set_xlabel("simulated time (s)")
    solara.FigureMatplotlib(fig, format="png", bbox_inches="tight")


@solara.component
def LostPlot(model):
    SeriesPlot(model, {"lost_ratio": "tab:red"})


@solara.component
def StatePlot(model):
    SeriesPlot(model, {f"robots_{s.label}": STATE_COLOURS[s] for s in State})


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


mesa_adapter.set_initial_grid_layout(_layout)

@solara.component
def Page():
    """One model per browser session (a model made at import would be shared by every visitor)."""
    model = solara.use_memo(lambda: AppModel(seed="1", duration=3600.0,
                                             record_every=RECORD_EVERY), [])
    return SolaraViz(model, components=[WorldView, Readout, LostPlot, StatePlot],
                     model_params=model_params, name="Upside-down robot fleet",
                     play_interval=PLAY_INTERVAL_MS, render_interval=RENDER_INTERVAL)
