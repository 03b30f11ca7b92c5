"""The geometry of Fig. 2a: areas, walls per state, and confinement of each state's robots."""

import numpy as np
import pytest
from conftest import HAND_WORLD

from agents.state import FSM_STATES, Area, State
from model.fleet import FleetModel
from model.parameters import Parameters
from model.world import Floor, World, combo_index


@pytest.fixture
def world():
    return World(Parameters(**HAND_WORLD))


@pytest.fixture
def free():
    return World(Parameters(**HAND_WORLD, corridor_rule=False))


@pytest.mark.parametrize("point, area", [
    ((0.5, 1.0), Area.WA), ((1.25, 2.25), Area.UA), ((1.07, 1.5), Area.IC),
    ((0.5, -0.25), Area.ARRIVAL), ((1.3, 1.5), None), ((0.5, 2.6), None), ((-0.01, 1), None),
])
def test_area_of(world, point, area):
    assert world.area_of(*point) == area


def test_layout_follows_the_parameters():
    w = World(Parameters(k1=3.0, k3=0.6, k4=0.2, corridor_length=1.0, corridor_opening=0.4))
    ua, ic = w.rects[Area.UA], w.rects[Area.IC]
    assert (ua.x0, ua.x1, ua.y0, ua.y1) == (1.0, 1.6, 2.4, 3.0)
    assert (ic.x0, ic.x1) == (1.0, pytest.approx(1.2))
    assert (ic.y0, ic.y1) == (pytest.approx(1.4), 2.4)
    np.testing.assert_allclose(w.I, [0.9, 1.6])
    np.testing.assert_allclose(w.U, [1.3, 2.7])


def test_allowed_areas(world, free):
    assert world.allowed_areas(State.COVER) == {Area.WA}
    assert world.allowed_areas(State.ENGAGE) == {Area.WA}
    assert world.allowed_areas(State.UNLOAD) == {Area.WA, Area.UA}
    assert free.allowed_areas(State.UNLOAD) == {Area.WA, Area.UA, Area.IC}
    assert world.allowed_areas(State.RETURN) == {Area.WA, Area.UA, Area.IC}


def _segments(world, state, area):
    """The walls as (x_a, x_b, y_a, y_b, n_x, n_y): every one here is a straight side along an
    axis (shape 0)."""
    rows = world.walls_for(state, area)
    assert all(row[6] == 0.0 for row in rows)
    return sorted(tuple(round(v, 9) for v in row[:6]) for row in rows)


def test_s1_and_s2_feel_the_four_edges_of_the_working_area(world):
    expected = sorted([(0, 0, 0, 2.5, 1, 0), (1, 1, 0, 2.5, -1, 0),
                       (0, 1, 0, 0, 0, 1), (0, 1, 2.5, 2.5, 0, -1)])
    assert _segments(world, State.COVER, Area.WA) == expected
    assert _segments(world, State.ENGAGE, Area.WA) == expected


def test_s3_walls_with_and_without_the_corridor_rule(world, free):
    right = [s for s in _segments(world, State.UNLOAD, Area.WA) if s[0] == s[1] == 1]
    assert right == [(1, 1, 0, 2.0, -1, 0)]  # the opening is closed, x = 1 above 2.0 is open
    right = [s for s in _segments(free, State.UNLOAD, Area.WA) if s[0] == s[1] == 1]
    assert right == [(1, 1, 0, 1.3, -1, 0), (1, 1, 1.65, 2.0, -1, 0)]


def test_s4_walls_in_the_corridor(world):
    segs = _segments(world, State.RETURN, Area.IC)
    # left: the thin wall above the opening; right; bottom; the top is open into UA
    assert segs == sorted([(1, 1, 1.65, 2.0, 1, 0), (1.15, 1.15, 1.3, 2.0, -1, 0),
                           (1, 1.15, 1.3, 1.3, 0, 1)])


# -- confinement -----------------------------------------------------------------------------------
def test_s1_cannot_leave_the_working_area(world):
    assert world.confine(Area.WA, State.COVER, 0.998, 2.2, 1.003, 2.2) == (Area.WA, 1.0, 2.2)
    assert world.confine(Area.WA, State.COVER, 0.5, 0.002, 0.5, -0.003) == (Area.WA, 0.5, 0.0)
    assert world.confine(Area.WA, State.COVER, 0.5, 1.0, 0.503, 1.004) == (Area.WA, 0.503, 1.004)


def test_s3_enters_the_unload_area_from_the_working_area(world):
    area, x, y = world.confine(Area.WA, State.UNLOAD, 0.998, 2.2, 1.003, 2.2)
    assert (area, x, y) == (Area.UA, 1.003, 2.2)


def test_s3_and_the_corridor_opening(world, free):
    # with the rule the opening is a wall for s3 ...
    assert world.confine(Area.WA, State.UNLOAD, 0.998, 1.5, 1.003, 1.5) == (Area.WA, 1.0, 1.5)
    # ... without it the robot enters the corridor
    assert free.confine(Area.WA, State.UNLOAD, 0.998, 1.5, 1.003, 1.5) == (Area.IC, 1.003, 1.5)
    # and goes on up into the unload area
    assert free.confine(Area.IC, State.UNLOAD, 1.05, 1.998, 1.05, 2.003) == (Area.UA, 1.05, 2.003)


def test_s4_goes_from_the_unload_area_down_the_corridor_into_the_working_area(world):
    assert world.confine(Area.UA, State.RETURN, 1.1, 2.002, 1.1, 1.997) == (Area.IC, 1.1, 1.997)
    assert world.confine(Area.IC, State.RETURN, 1.002, 1.5, 0.998, 1.5) == (Area.WA, 0.998, 1.5)


def test_s4_cannot_cut_across_walls(world):
    # UA -> WA directly across x = 1 is closed to s4
    assert world.confine(Area.UA, State.RETURN, 1.002, 2.2, 0.997, 2.2) == (Area.UA, 1.0, 2.2)
    # the thin wall between the corridor and the working area
    assert world.confine(Area.IC, State.RETURN, 1.002, 1.8, 0.997, 1.8) == (Area.IC, 1.0, 1.8)
    # the unload area's bottom beside the corridor
    assert world.confine(Area.UA, State.RETURN, 1.3, 2.002, 1.3, 1.997) == (Area.UA, 1.3, 2.0)


def test_a_robot_may_slide_along_a_wall_and_through_the_end_of_a_portal(world):
    # moving down-left onto the UA floor just right of the corridor (crossing at x = 1.1512):
    # it stops on the floor but keeps its sideways motion ...
    area, x, y = world.confine(Area.UA, State.RETURN, 1.152, 2.001, 1.148, 1.996)
    assert (area, y) == (Area.UA, 2.0) and x == pytest.approx(1.148)
    # ... and from there the next move drops into the corridor
    area, x, y = world.confine(Area.UA, State.RETURN, x, y, x - 0.003, y - 0.004)
    assert area is Area.IC and x == pytest.approx(1.145) and y == pytest.approx(1.996)


def test_a_move_past_a_corner_leaves_by_the_side_it_crosses_first(world):
    """Near the working area's top right corner (x = 1, y = 2.5) an s3 robot's move up and right
    crosses both sides; the first crossing decides (t = distance to the side / the move's
    component along its normal)."""
    # from 0.004 left of x = 1 and 0.001 below the top: the top first (t = 0.2 against 0.8), a
    # wall for s3, so it stops in the corner
    assert world.confine(Area.WA, State.UNLOAD, 0.996, 2.499, 1.001, 2.504) == (Area.WA, 1.0, 2.5)
    # from 0.001 left and 0.004 below: x = 1 first (t = 0.2), at y = 2.497, in the opening to
    # the unload area, so it enters it (and stays under its top)
    assert world.confine(Area.WA, State.UNLOAD, 0.999, 2.496, 1.004, 2.501) == (Area.UA, 1.004, 2.5)


def test_a_move_past_the_corridors_corner_leaves_by_the_side_it_crosses_first(world):
    """The same on a left side: an s4 robot near the corridor's corners (x = 1, y = 1.3 and
    y = 2); its openings are x = 1, y in 1.3-1.65 (into the working area) and its top."""
    # the bottom first (t = 0.2 against 0.8): a wall, it stops in the corner
    assert world.confine(Area.IC, State.RETURN, 1.004, 1.301, 0.999, 1.296) == (Area.IC, 1.0, 1.3)
    # x = 1 first, at y = 1.303, in the opening: it enters the working area
    assert world.confine(Area.IC, State.RETURN, 1.001, 1.304, 0.996, 1.299) == (Area.WA, 0.996,
                                                                                 1.299)
    # at the corridor's top left corner (x = 1, y = 2), where the top is its opening into the
    # unload area: an s4 robot moving up and left crosses the top first (t = 0.2 against
    # 0.8) and enters the unload area, stopped at its left wall
    assert world.confine(Area.IC, State.RETURN, 1.004, 1.999, 0.999, 2.004) == (Area.UA, 1.0, 2.004)


def test_the_kernel_reports_exactly_the_rows_whose_move_leaves_their_area():
    """``move``'s bounds check agrees with ``Rect.contains`` of each robot's area, on every belt."""
    m = FleetModel(rng=0, n_robots=60, belts=3, duration=1, **HAND_WORLD)
    rng = np.random.default_rng(0)
    for _ in range(20):
        P = rng.uniform([-0.2, -0.6], [4.7, 2.7], size=(60, 2))
        areas = rng.integers(0, 3, 60)
        states = rng.integers(1, 5, 60)
        new, _, outside = m.kernel.move(P, states, areas, m.belt_codes, m.target_x, m.heading,
                                        m.steps, m.stall_steps)
        expected = [i for i in range(60)
                    if not m.floor.cells[m.belt_codes[i]].rects[Area(areas[i])].contains(*new[i])]
        assert outside.tolist() == expected


def test_floor_puts_belts_side_by_side_each_a_shifted_copy_of_fig_2a():
    one, three = Floor(Parameters(**HAND_WORLD)), Floor(Parameters(**HAND_WORLD, belts=3))
    assert three.dimensions == [[0.0, 4.5], [-0.5, 2.5]]
    assert three.working_area == pytest.approx(3 * one.working_area)
    for b, cell in enumerate(three.cells):
        assert cell.index == b and cell.x0 == pytest.approx(1.5 * b)
        np.testing.assert_allclose(cell.U, one.cells[0].U + [1.5 * b, 0])
        np.testing.assert_allclose(cell.I, one.cells[0].I + [1.5 * b, 0])
        shifted = one.cells[0].wall_table + [1.5 * b, 1.5 * b, 0, 0, 0, 0, 0]
        np.testing.assert_allclose(cell.wall_table, shifted)
        # the kernel's block of walls for a robot of this belt in s3 is this belt's, in order
        for state in FSM_STATES:
            for area in (Area.WA, Area.UA, Area.IC):
                k = combo_index(b, state, area)
                block = three.walls[three.wall_start[k]:three.wall_start[k + 1]]
                assert block.tolist() == cell.walls_for(state, area)


def test_a_floor_of_given_cells_is_built_from_their_geometry_alone():
    """``Floor(p, cells)`` (model/layout.py): the paper's cells given explicitly build the floor
    of the parameters exactly; two cells of different sizes each keep their own areas, goals and
    walls, and the floor's bounds hold both."""
    from model.layout import paper_cell, paper_cells

    p = Parameters(**HAND_WORLD, belts=2)
    own, given = Floor(p), Floor(p, paper_cells(p))
    for a, b in zip(own.cells, given.cells, strict=True):
        assert a.goals == b.goals and a.wall_table.tolist() == b.wall_table.tolist()
        assert a.rects == b.rects and a.portals == b.portals
    assert own.walls.tolist() == given.walls.tolist()
    assert own.obstacles.tolist() == given.obstacles.tolist()
    small = paper_cell(Parameters(**HAND_WORLD))
    big = paper_cell(Parameters(k1=3.0, k3=0.6, k4=0.2, corridor_length=1.0, corridor_opening=0.4),
                     x0=2.0)
    floor = Floor(p, [small, big])
    assert floor.dimensions == [[0.0, 3.6], [-0.5, 3.0]]
    assert floor.cells[1].rects[Area.WA] == big.working and floor.cells[1].x0 == 2.0
    assert floor.cells[1].U.tolist() == [3.3, 2.7]  # the centre of [3, 3.6] x [2.4, 3]
    assert floor.cells[1].I.tolist() == pytest.approx([2.9, 1.6])  # in the mouth [1.4, 1.8], 0.1 inside WA
    assert floor.working_area == pytest.approx(2.5 + 3.0)
    # the walls of the second cell's corridor for s4: its right side, its bottom, and its left
    # side but the mouth (its top opens into the unload area)
    ic = [[round(v, 9) for v in w] for w in floor.cells[1].walls_for(State.RETURN, Area.IC)]
    assert ic == [[3.2, 3.2, 1.4, 2.4, -1.0, 0.0, 0.0], [3.0, 3.2, 1.4, 1.4, 0.0, 1.0, 0.0],
                  [3.0, 3.0, 1.8, 2.4, 1.0, 0.0, 0.0]]
