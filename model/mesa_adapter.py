"""The one place in the simulated world that relies on Mesa's internals (written for Mesa 3.5).

Everything else in the simulated world uses Mesa's public API. Three things need more than that,
and they are here:

* the row of each agent in ``ContinuousSpace.agent_positions``, which Mesa keeps in a private
  ``_agent_to_index``: the model reads the items' positions by row, all at once;
* the seed a ``Model`` was built with (private ``_seed``), which every run reports;
* the order in which ``AgentSet.shuffle_do`` calls its agents, so that the fast path can call
  only the robots with a decision to make, in exactly that order (the runs stay those of
  ``shuffle_do``): Mesa 3.5.1 shuffles the list of the set's agents with ``random.shuffle``,
  which ``ShuffleOrder`` emulates, compiled, from the same random words.

* ``DataCollector.collect``: Mesa 3.5 deep-copies every model variable it collects; ``collect``
  collects the same values the same way, without copying the ones that are plain numbers;

* ``Model.step`` itself: Mesa 3.5 runs every step as an event of its event list, which costs a
  run as much as a small fleet's compiled step; ``lean_step`` does the same for the usual case
  (the step's own event the only one pending) without building a new event object each step.

(The app's one reliance on SolaraViz's internals is ``viz/solara_adapter.py``.)

Importing this module checks Mesa's version; on another one it raises ``MesaVersionError``, one
line that says what was found and what to do.
"""

from __future__ import annotations

import heapq
import types
from copy import deepcopy
from functools import partial

import mesa
import numpy as np
from mesa.time.events import Event

from model.compiling import compiled
from model.errors import MesaVersionError

#: the Mesa release (major, minor) this adapter was written for and checked against
WRITTEN_FOR = (3, 5)


def check_version(version: str) -> None:
    """Raise ``MesaVersionError`` unless ``version`` is a Mesa 3.5.x release."""
    try:
        found = tuple(int(part) for part in version.split(".")[:2])
    except ValueError:
        found = None
    if found != WRITTEN_FOR:
        wanted = ".".join(map(str, WRITTEN_FOR))
        raise MesaVersionError(
            f"Mesa {version} is installed, but this simulator's Mesa adapter (model/mesa_adapter.py) "
            f"was written for Mesa {wanted}.x, whose internals it relies on; install "
            f"'mesa>={wanted},<{WRITTEN_FOR[0]}.{WRITTEN_FOR[1] + 1}' or update the adapter")


check_version(mesa.__version__)


def rows(space, agents) -> list[int]:
    """The rows of ``agents`` in ``space.agent_positions`` (they change when an agent is removed)."""
    index = space._agent_to_index
    return [index[agent] for agent in agents]


def seed(model) -> int:
    """The seed ``model`` was built with: the integer ``rng`` given, or the one Mesa drew."""
    return model._seed


def lean_step(model, ahead=None) -> None:
    """``model.step()`` with Mesa 3.5's meaning (``Model._wrapped_step``: advance the time by 1,
    running every event due by then, the step's own first).

    When the only pending event is the step's own, due at time + 1 (a plain ``Model``: nothing
    else scheduled), this runs it the way ``EventGenerator._execute_and_reschedule`` does (the
    model's ``_do_step``: ``steps`` + 1, its ``step``), then puts the same event object back for
    the next step with a new id (Mesa builds a new one: the same time, priority and order), and
    runs any event the step scheduled that is due by then; otherwise it is Mesa's own step.

    ``ahead`` (on that usual path only, when the step scheduled nothing): called after the step,
    it may run the steps that follow on its own, counting each with ``count_steps_to``; the
    step's event is then put back for the step after them, as if each had been stepped.
    """
    generator = model._default_schedule
    event = generator._current_event
    queue = model._event_list._events
    until = model.time + 1
    fn = generator.function() if generator._active and not generator._paused else None
    if (fn is None or len(queue) != 1 or queue[0] is not event or event._canceled
            or event.time != until or event.function_args or event.function_kwargs
            or generator.schedule.count is not None or generator.schedule.end is not None
            or callable(generator.schedule.interval)):
        model._wrapped_step()
        return
    queue.pop()
    model.time = until
    fn()
    generator._execution_count += 1
    if ahead is not None and not queue:
        before = model.steps
        ahead()
        generator._execution_count += model.steps - before
        until = model.time
    event.time = model.time + generator.schedule.interval
    event.unique_id = next(Event._ids)
    heapq.heappush(queue, event)
    while len(queue) > 1:  # the step scheduled events: the ones due by ``until`` run now
        due = model._event_list.pop_event()
        if due.time > until:
            model._event_list.add_event(due)
            break
        model.time = due.time
        due.execute()
    model.time = until


#: values a model variable may hold that need no copy: they never change
PLAIN = (int, float, bool, str, type(None), np.integer, np.floating, np.bool_)


def collect(collector, model) -> None:
    """``collector.collect(model)`` (Mesa 3.5's ``DataCollector.collect``: each model variable
    appended to ``model_vars``, the time to ``_collection_steps``), without the deep copy of a
    value that is a plain number; Mesa's own where it validates its reporters (the first time)
    or collects agents too."""
    if not collector._validated or collector.agent_reporters or collector.agenttype_reporters:
        collector.collect(model)
        return
    collector._collection_steps.append(model.time)
    for var, reporter in collector.model_reporters.items():  # (the order of Mesa's cases)
        if isinstance(reporter, types.LambdaType | partial):
            value = reporter(model)
        elif isinstance(reporter, str):
            value = getattr(model, reporter, None)
        elif isinstance(reporter, list):
            value = reporter[0](*reporter[1])
        else:
            value = reporter()
        collector.model_vars[var].append(value if isinstance(value, PLAIN) else deepcopy(value))


def count_steps_to(model, step: int) -> None:
    """The model ran on its own (``lean_step``'s ``ahead``) to the end of step ``step``: Mesa's
    counts follow (``steps``, and ``time``, one a step, which the ``DataCollector`` records)."""
    if step > model.steps:
        model.time += step - model.steps
        model.steps = step


def shuffle_do_order(random, n: int) -> list[int]:
    """The order, as indices into a set of ``n`` agents, in which ``AgentSet.shuffle_do`` calls
    them when it draws from ``random`` (mesa/agentset.py: ``self.random.shuffle`` of the list of
    the agents' references). It depends only on ``n`` and the state of ``random``."""
    order = list(range(n))
    random.shuffle(order)
    return order


# -- the same order for the fast path, compiled ----------------------------------------------------
# CPython's Random.shuffle of [0, n) swaps item i with item j = _randbelow(i + 1), for i from
# n - 1 down to 1; _randbelow(m) draws getrandbits(k), k = m.bit_length(), until the draw is
# below m; and getrandbits(k <= 32) is the top k bits of the generator's next 32-bit word. So
# from the generator's stream of 32-bit words the whole shuffle can be replayed in compiled code.
@compiled
def shuffled_awake(words, at, awake, order):
    """CPython's ``random.shuffle`` of [0, n) from its stream of 32-bit words ``words[at:]``, then
    the awake rows in that order, into ``order[:count]``. Returns (count, next word), or (0, -1)
    if the words ran out."""
    n = awake.shape[0]
    for i in range(n):
        order[i] = i
    for i in range(n - 1, 0, -1):  # Random.shuffle: j = _randbelow(i + 1), swap
        m = i + 1
        k = 0
        while (m >> k) != 0:  # k = m.bit_length()
            k += 1
        while True:  # _randbelow_with_getrandbits: getrandbits(k) until below m
            if at >= words.shape[0]:
                return 0, -1
            r = np.int64(words[at] >> np.uint32(32 - k))
            at += 1
            if r < m:
                break
        order[i], order[r] = order[r], order[i]
    count = 0
    for q in range(n):
        if awake[order[q]]:
            order[count] = order[q]
            count += 1
    return count, at


class ShuffleOrder:
    """``shuffle_do_order`` for the agents that are awake, drawn from one ``random.Random``'s
    32-bit words in blocks (the same permutations, bit for bit). The ``random`` must serve
    nothing else: the words drawn ahead are its next draws."""

    def __init__(self):
        self._words = np.zeros(0, dtype=np.uint32)  # the generator's next 32-bit words
        self._at = 0
        self._order = np.empty(0, dtype=np.int64)  # reused call by call

    def awake_in_order(self, random, awake) -> list[int]:
        """The indices with ``awake`` set, in the order ``shuffle_do_order(random, len(awake))``
        gives."""
        while True:
            self.ready(random, len(awake))
            count, at = shuffled_awake(self._words, self._at, awake, self._order)
            if at >= 0:
                self._at = at
                return self._order[:count].tolist()
            self._refill(random, 2 * len(self._words))  # (a long run of rejections: more words)

    def ready(self, random, n: int, shuffles: int = 1) -> tuple:
        """(words, next word, order buffer) for ``shuffles`` shuffles of ``n``, with the words
        that they usually take drawn ahead; a compiled caller of ``shuffled_awake`` then tells
        ``advance`` where it stopped."""
        if len(self._order) != n:
            self._order = np.empty(n, dtype=np.int64)
        if len(self._words) - self._at < shuffles * (4 * n + 64):
            self._refill(random, max(8 * n + 1024, shuffles * (4 * n + 64)))
        return self._words, self._at, self._order

    def advance(self, at: int) -> None:
        """The words before ``at`` are used."""
        self._at = at

    def _refill(self, random, count: int) -> None:
        # getrandbits(32 k) is k successive 32-bit words, the first the least significant
        fresh = np.frombuffer(random.getrandbits(32 * count).to_bytes(4 * count, "little"),
                              dtype="<u4")
        self._words = np.concatenate([self._words[self._at:], fresh])
        self._at = 0
