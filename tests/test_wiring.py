"""The pieces both motion paths share: the robots around one robot (Eq. 1 and the limits of rigid
contact), the rule for failed robots, the emulation of Mesa's order, and the key of the kernels'
disk cache."""

import ast
import random
from pathlib import Path

import numpy as np
import pytest

from agents import forces
from agents.state import State
from model import compiling, mesa_adapter

ROOT = Path(__file__).resolve().parents[1]
D = 0.1  # footprint diameter
REACH = 0.005  # v_c dt

XY = np.array([[0.5, 0.5], [0.55, 0.5], [0.5, 0.605], [0.2, 0.2], [0.46, 0.47], [0.5, 0.5]])
STATES = np.array([State.COVER, State.ENGAGE, State.FAILED, State.COVER, State.FAILED,
                   State.UNLOAD], dtype=np.int64)


def by_hand(x, y, rows, taken_off, r, footprint):
    """Eq. 1 and the robot limits, one neighbour at a time with the single-pair functions."""
    push = (0.0, 0.0)
    limits = np.empty((len(rows), 3))
    m = 0
    for j in rows:
        if taken_off and STATES[j] == State.FAILED:
            continue
        push = forces.add_repulsion(*push, x - XY[j, 0], y - XY[j, 1], r)
        if footprint > 0.0:
            m = forces.add_robot_limit(limits, m, XY[j, 0] - x, XY[j, 1] - y, footprint, REACH)
    return push, limits[:m]


@pytest.mark.parametrize("taken_off", [False, True])
@pytest.mark.parametrize("footprint", [0.0, D])
def test_the_neighbour_sum_is_eq1_and_the_limits_one_robot_at_a_time(taken_off, footprint):
    rows = np.arange(len(XY))  # robot 0 itself, and robot 5 at its very point, add nothing
    limits = np.empty((len(XY), 3))
    px, py, m = forces.neighbour_forces(0.5, 0.5, XY, rows, len(rows), STATES, taken_off, 0.3,
                                        footprint, REACH, limits)
    push, expected = by_hand(0.5, 0.5, rows, taken_off, 0.3, footprint)
    assert (px, py) == push and push != (0.0, 0.0)
    np.testing.assert_array_equal(limits[:m], expected)
    # under rigid contact robots 1, 2 and 4 are within reach; 2 and 4 have failed
    assert m == (0 if footprint == 0.0 else 1 if taken_off else 3)


def test_only_the_given_rows_count_in_their_order():
    limits = np.empty((6, 3))
    rows = np.array([4, 1, 3, 2])
    px, py, m = forces.neighbour_forces(0.5, 0.5, XY, rows, 2, STATES, False, 0.3, D, REACH,
                                        limits)
    push, expected = by_hand(0.5, 0.5, [4, 1], False, 0.3, D)
    assert (px, py) == push
    np.testing.assert_array_equal(limits[:m], expected)


def test_robot_limits_are_the_limits_of_the_neighbour_sum():
    rows = np.arange(len(XY))
    a, b = np.empty((6, 3)), np.empty((6, 3))
    m = forces.robot_limits(0.5, 0.5, XY, rows, 6, STATES, True, D, REACH, a)
    *_, n = forces.neighbour_forces(0.5, 0.5, XY, rows, 6, STATES, True, 0.3, D, REACH, b)
    assert m == n == 1
    np.testing.assert_array_equal(a[:m], b[:n])


def test_a_failed_robot_stays_and_is_unseen_only_when_taken_off():
    assert [s for s in State if forces.stays(s)] == [State.FAILED]
    assert [s for s in State if forces.unseen(s, True)] == [State.FAILED]
    assert not any(forces.unseen(s, False) for s in State)


@pytest.mark.parametrize("seed", range(3))
def test_the_compiled_shuffle_gives_the_order_of_shuffle_do(seed):
    ours, theirs = random.Random(seed), random.Random(seed)
    order = mesa_adapter.ShuffleOrder()
    awake = np.random.default_rng(seed)
    for n in [1, 2, 7, 34, 600, 3] * 4:  # long ones draw more words than are buffered
        mask = awake.random(n) < 0.6
        expected = mesa_adapter.shuffle_do_order(theirs, n)
        assert order.awake_in_order(ours, mask) == [i for i in expected if mask[i]]


def names_imported(path: Path, module: str) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return {alias.name for node in ast.walk(tree)
            if isinstance(node, ast.ImportFrom) and node.module == module for alias in node.names}


def test_the_cache_key_covers_every_file_compiled_into_the_kernels():
    model = ROOT / "model"
    compiling_files = {p.name for p in model.glob("*.py")
                       if names_imported(p, "model.compiling") & {"compiled", "inline"}}
    assert {"kernels.py", "mesa_adapter.py"} <= compiling_files
    # the kernels' own files, and every file of model/ they take a function from
    taken_from = {f"{name}.py" for name in ("world", "mesa_adapter", "compiling")
                  if names_imported(model / "kernels.py", f"model.{name}")}
    assert compiling_files | taken_from | {"compiling.py"} <= set(compiling.COMPILED_IN)
    for name in compiling.COMPILED_IN:
        assert (model / name).is_file()
