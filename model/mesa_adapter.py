"""The one place in the simulated world that relies on Mesa's internals (written for Mesa 3.5).

Everything else in the simulated world uses Mesa's public API. Three things need more than that,
and they are here:

* the row of each agent in ``ContinuousSpace.agent_positions``, which Mesa keeps in a private
  ``_agent_to_index``: the model reads the items' positions by row, all at once;
* the seed a ``Model`` was built with (private ``_seed``), which every run reports;
* the order in which ``AgentSet.shuffle_do`` calls its agents, so that the fast path can call
  only the robots with a decision to make, in exactly that order (the runs stay those of
  ``shuffle_do``): Mesa 3.5.1 shuffles the list of the set's agents with ``random.shuffle``.

(The app's one reliance on SolaraViz's internals is ``viz/solara_adapter.py``.)

Importing this module checks Mesa's version; on another one it raises ``MesaVersionError``, one
line that says what was found and what to do.
"""

from __future__ import annotations

import mesa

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


def shuffle_do_order(random, n: int) -> list[int]:
    """The order, as indices into a set of ``n`` agents, in which ``AgentSet.shuffle_do`` calls
    them when it draws from ``random`` (mesa/agentset.py: ``self.random.shuffle`` of the list of
    the agents' references). It depends only on ``n`` and the state of ``random``."""
    order = list(range(n))
    random.shuffle(order)
    return order
