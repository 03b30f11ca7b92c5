"""``@compilable``: one statement of a rule, for both paths of the simulator.

A function marked ``@compilable`` stays an ordinary Python function: the reference path
(``Robot.plan_move``, ``ReferencePerception``) and the tests call it as it is. The fast path's
compiled kernels (``model/kernels.py``) call the very same function, and numba compiles it into them
(``numba.extending.register_jitable``). So each equation and each guard of the state machine is
written once. Such a function takes plain numbers (floats, ints, the ``State`` and ``Area`` enums),
small sequences (a wall's six numbers), the ``Motion`` constants or numpy arrays (positions, a
buffer of limits), and uses ``math`` only.

Without numba the marker does nothing and the kernels run as plain Python, with the same results.
"""

try:
    from numba.extending import register_jitable as compilable
except ImportError:  # pragma: no cover - numba is a dependency; this keeps the rules importable

    def compilable(fn):
        return fn
