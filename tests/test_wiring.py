"""The pieces both motion paths share: the robots around one robot (Eq. 1 and the limits of rigid
contact), the rule for failed robots, the emulation of Mesa's order, and the key of the kernels'
disk cache."""

import ast
import math
import random
from pathlib import Path

import numpy as np
import pytest
from mesa import Model
from mesa.time import Priority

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


# -- shortcuts that change no result ----------------------------------------------------------------
@pytest.mark.parametrize("seed", range(4))
def test_beyond_never_passes_over_a_distance_within_the_cutoff(seed):
    """``beyond`` is a shortcut before a square root: where it says 'farther', the rounded
    distance is farther too, even a few units in the last place from the cutoff."""
    rng = np.random.default_rng(seed)
    cutoffs = rng.uniform(1e-3, 10.0, 2000)
    angles = rng.uniform(0, 2 * np.pi, 2000)
    for c, a in zip(cutoffs, angles):
        for length in (c, np.nextafter(c, 2 * c), c * (1 + 1e-9), c * (1 + 2e-9), c * 1.01):
            dx, dy = length * np.cos(a), length * np.sin(a)
            if forces.beyond(dx, dy, c):
                assert forces.distance(0.0, 0.0, dx, dy) > c
    assert not forces.beyond(0.3, 0.4, 0.5) and forces.beyond(0.3, 0.4, 0.49)


def test_the_walls_are_what_they_were_without_the_shortcut():
    """Eq. 2 and the wall limits on a grid of points around a wall, against the formulas written
    out with the square root first (as they were before ``beyond``)."""
    wall = (0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0)  # the bottom edge, normal up

    def eq2(x, y, r):
        dx, dy = x - min(max(x, 0.0), 1.0), y - 0.0
        d = math.sqrt(dx * dx + dy * dy)
        touching = d < forces.WALL_CONTACT
        d = forces.WALL_CONTACT if touching else d
        if d > r:
            return 0.0, 0.0
        return (0.0 / d, 1.0 / d) if touching else (dx / d * (1.0 / d), dy / d * (1.0 / d))

    limits = np.empty((1, 3))
    for x in np.linspace(-0.3, 1.3, 33):
        for y in np.linspace(-0.01, 0.31, 33):
            for r in (0.1, 0.2):
                assert forces.edge_repulsion(x, y, wall, r) == eq2(x, y, r)
                dx, dy = min(max(x, 0.0), 1.0) - x, 0.0 - y
                d = math.sqrt(dx * dx + dy * dy)
                gap = max(d - D / 2, 0.0)
                m = forces.add_wall_limit(limits, 0, x, y, wall, D / 2, r / 20)
                assert m == (0 if gap >= r / 20 else 1)


# -- Mesa's step, lean ------------------------------------------------------------------------------
class Logged(Model):
    """A model whose step logs the time and schedules events, some due in the same step."""

    def __init__(self, rng=1):
        super().__init__(rng=rng)
        self.log = []

    def step(self):
        self.log.append(("step", self.steps, self.time))
        if self.steps % 3 == 0:
            self.schedule_event(self.note_now, at=self.time)  # due at once: runs in this step
        if self.steps % 4 == 0:
            self.schedule_event(self.note_later, after=0.5)  # due between steps
        if self.steps == 5:
            self.schedule_event(self.note_now, at=self.time, priority=Priority.HIGH)

    def note_now(self):
        self.log.append(("now", self.steps, self.time))

    def note_later(self):
        self.log.append(("later", self.steps, self.time))


def test_lean_step_is_mesas_step():
    mesa_way, lean = Logged(), Logged()
    for _ in range(13):
        mesa_way.step()
        mesa_adapter.lean_step(lean)
        for m in (mesa_way, lean):  # between steps: the time, and what is still pending
            m.log.append(("between", m.steps, m.time, len(m._event_list._events)))
    mesa_way.run_for(2.5)  # and Mesa's own advance goes on from where the lean steps left
    lean.run_for(2.5)
    assert lean.log == mesa_way.log and len(lean.log) > 13 + 4
    assert (lean.steps, lean.time) == (mesa_way.steps, mesa_way.time) == (15, 15.5)
    assert lean._default_schedule.execution_count == 15
    pending = [(e.time, e.priority) for e in sorted(lean._event_list._events)]
    assert pending == [(e.time, e.priority) for e in sorted(mesa_way._event_list._events)]


def test_a_lean_step_may_run_ahead_when_nothing_else_is_pending():
    """``lean_step``'s ``ahead`` runs after the step and may count more steps of its own: the
    time, the step's event and Mesa's count follow them; after a step that scheduled an event it
    is not called. Mesa's own step and ``run_for`` go on from there."""
    m = Logged()
    calls = []

    def ahead():
        calls.append(m.steps)
        mesa_adapter.count_steps_to(m, m.steps + 2)  # two more steps, run on their own

    mesa_adapter.lean_step(m, ahead=ahead)  # step 1 schedules nothing: 2 and 3 run ahead
    assert (m.steps, m.time, m._default_schedule.execution_count) == (3, 3.0, 3)
    assert [(e.time, e.priority) for e in m._event_list._events] == [(4.0, Priority.HIGH)]
    mesa_adapter.lean_step(m, ahead=ahead)  # step 4 schedules a note due at 4.5: no running ahead
    assert calls == [1] and (m.steps, m.time) == (4, 4.0)
    m.step()  # Mesa's: the note at 4.5, then step 5
    assert m.log[-3:] == [("later", 4, 4.5), ("step", 5, 5.0), ("now", 5, 5.0)]
    mesa_adapter.count_steps_to(m, 5)  # (no step ahead: nothing changes)
    m.run_for(2.5)
    assert (m.steps, m.time) == (7, 7.5) and m._default_schedule.execution_count == 7


def test_a_fleet_model_steps_leanly_and_counts_its_steps():
    from model.fleet import FleetModel

    m = FleetModel(rng=2, n_robots=4, duration=1)
    assert m.step.__func__.func is mesa_adapter.lean_step
    m.run()
    assert (m.steps, m.time, m.running) == (20, 20.0, False)
