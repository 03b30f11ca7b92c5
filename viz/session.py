"""A browser session's side of the app: how Play, the page and the session's end share one model.

Play (Mesa's SolaraViz) steps a session's model in a thread of its own and asks the page for a
frame after every Render Interval of steps; the page draws it in that thread, or in the session's
websocket thread when that one is rendering already. Four rules keep that safe and fair:

* **A page draws a copy, never the live model.** After each step the model keeps a ``Frame``:
  the world's positions and states (``WorldFrame``), the read-out's lines and how many rows of
  collected data are complete. A drawing reads only that, so it never sees a step half done, and
  neither waits for the other.
* **Play does not step while its page renders.** Reacton hands a render pass that is going on in
  the websocket thread every new frame: were Play to step on, asking for frames faster than they
  are drawn, that pass need not end, the page would get none and the thread would not get back to
  a Pause click. So a step waits, with no time-out, until no render pass of its page is going on
  (``Session.may_step``).
* **A model steps only while someone watches:** while a page of its session is connected.
* **A closed session lets go.** Solara keeps a session whose last page went away for its
  ``cull_timeout``, so that the page may reconnect: 24 h by default, 30 s in the app
  (``CULL_TIMEOUT``; the environment variable ``SOLARA_KERNEL_CULL_TIMEOUT`` overrides it). Once
  Solara culls the session, its model stops for good, and the memory is collected and given back
  to the system (``release_memory``).
"""

from __future__ import annotations

import os
import threading
import weakref
from dataclasses import dataclass

import solara.server.settings
from solara.server.kernel_context import PageStatus

from analysis.snapshot import WorldFrame
from viz.memory import release_memory
from viz.readout import readout_lines

#: how often a step waiting for its page's render pass to end looks again
RENDER_POLL_S = 0.002
#: how often a step of a session whose page went away looks whether it came back
UNWATCHED_POLL_S = 0.1
#: how long Solara keeps a session whose page went away (it may reconnect within this time)
CULL_TIMEOUT = "30s"

#: every model and session alive in this server (weak references: they do not keep one alive)
LIVE_MODELS: weakref.WeakSet = weakref.WeakSet()
LIVE_SESSIONS: weakref.WeakSet = weakref.WeakSet()


def cull_closed_sessions() -> None:
    """Make Solara cull a session ``CULL_TIMEOUT`` after its last page went away, unless the
    environment variable ``SOLARA_KERNEL_CULL_TIMEOUT`` says otherwise."""
    if "SOLARA_KERNEL_CULL_TIMEOUT" not in os.environ:
        solara.server.settings.kernel.cull_timeout = CULL_TIMEOUT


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


class Ended:
    """What a closed session's model variable holds: no model, and a Play loop that reads it
    stops (``running`` False)."""

    running = False
    steps = 0

    def step(self) -> None:
        pass


ENDED = Ended()


class Session:
    """One browser session: the lock its page holds while it renders, its Solara kernel (whose
    pages may go away and come back), and whether the session has closed."""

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
            elif not self.watched():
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
            # #1180 fixes it in a later release): the variable must not keep the model
            self.model.set(ENDED)
        threading.Timer(1.0, release_memory).start()
