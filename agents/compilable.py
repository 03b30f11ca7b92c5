"""``@compilable``: one statement of a rule, for both paths of the simulator.

A function marked ``@compilable`` stays an ordinary Python function: the reference path
(``Robot.plan_move``, ``ReferencePerception``) and the tests call it as it is. The fast path's
compiled kernels (``model/kernels.py``) call the very same function, and numba compiles it into them
(``numba.extending.register_jitable``). So each equation and each guard of the state machine is
written once. Such a function takes plain numbers (floats, ints, the ``State`` and ``Area`` enums),
small sequences (a wall's six numbers), the ``Motion`` constants or numpy arrays (positions, a
buffer of limits), and uses ``math`` only.

Marking costs nothing until the kernels are built: numba (a third of a second to import) is
loaded only by ``model/compiling.py``, which then hands numba every function marked so far
(``register_marked``) and, from then on, each one as it is marked. So a command that never steps
a fast model (``fleet params``, the reference path) never imports numba. Without numba the marker
does nothing and the kernels run as plain Python, with the same results.
"""

from __future__ import annotations

from collections.abc import Callable

#: the functions marked before numba was given them (``register_marked`` empties it)
_marked: list[Callable] = []
#: numba's ``register_jitable`` once ``register_marked`` ran (None: numba not loaded yet)
_register: Callable | None = None


def compilable(fn: Callable) -> Callable:
    """Mark ``fn`` as compiled into the kernels that call it; ``fn`` itself is returned as it is."""
    if _register is None:
        _marked.append(fn)
    else:
        _register(fn)
    return fn


def register_marked(register_jitable: Callable) -> None:
    """Give numba (its ``register_jitable``) every function marked so far, and each one marked
    from now on (``model/compiling.py`` calls this before it compiles a kernel)."""
    global _register
    _register = register_jitable
    while _marked:
        register_jitable(_marked.pop(0))
