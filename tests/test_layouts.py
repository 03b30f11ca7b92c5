"""Layout files (model/layout.py, docs/layouts.md): the shipped paper layouts are the parameters'
cells bit for bit, a cell of its own is simulated with every invariant, and every bad file is one
line and exit 2 from the command line."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from model.fleet import FleetModel
from model.invariants import InvariantChecker
from model.parameters import ParameterError, Parameters
from model.world import Floor

ROOT = Path(__file__).parents[1]
LAYOUTS = ROOT / "layouts"
FLEET = str(Path(sys.executable).parent / "fleet")


def fleet(*args, cwd=ROOT):
    return subprocess.run([FLEET, *map(str, args)], capture_output=True, text=True, timeout=300,
                          cwd=cwd)


@pytest.mark.parametrize("name, layout", [("paper_upper", "upper_unload"),
                                          ("paper_lower", "lower_unload")])
def test_the_shipped_paper_layouts_are_the_parameters_cells_bit_for_bit(name, layout):
    mine = Floor(Parameters(layout_file=str(LAYOUTS / f"{name}.toml")))
    theirs = Floor(Parameters(layout=layout))
    for a in ("walls", "wall_start", "obstacles", "obstacle_start", "goals", "rect_bounds"):
        assert getattr(mine, a).tolist() == getattr(theirs, a).tolist(), a
    assert mine.dimensions == theirs.dimensions
    assert mine.cells[0].portals == theirs.cells[0].portals


def test_a_paper_layout_gives_the_sweep_of_the_parameters_byte_for_byte(tmp_path):
    """``fleet sweep --layout``: the runs.csv of the parameters' world, byte for byte."""
    config = ROOT / "experiments" / "paper_fig4_quick.toml"
    for out, extra in (("file", ["--layout", "layouts/paper_lower.toml"]),
                       ("params", ["--set", "layout=lower_unload"])):
        res = fleet("sweep", "--config", config, *extra, "--duration", "60", "--out",
                    tmp_path / out, "--no-progress")
        assert res.returncode == 0, res.stderr
    assert (tmp_path / "file" / "runs.csv").read_bytes() == \
        (tmp_path / "params" / "runs.csv").read_bytes()


def test_two_cells_of_their_own_are_simulated_with_every_invariant():
    """The mixed example: the second belt's unload area is low and its corridor wide; robots of
    each belt stay in their own cell and unload there, breaking no invariant at any step."""
    from agents.state import State

    m = FleetModel(rng=2, n_robots=20, duration=90,
                   layout_file=str(LAYOUTS / "two_cells_mixed.toml"))
    assert m.p.belts == 2
    m.checker = InvariantChecker()
    m.transition_log = []
    m.run()
    belt_of = {r.unique_id: int(m.belt_codes[r.row]) for r in m.fleet}
    unloaded = {belt_of[robot] for _, robot, old, new in m.transition_log
                if old is State.UNLOAD and new is State.RETURN}
    assert unloaded == {0, 1}  # robots of both belts delivered items in their own unload areas
    for r in m.fleet:
        (x0, x1), _ = m.floor.cells[belt_of[r.unique_id]].dimensions
        assert x0 - 1e-9 <= r.pos[0] <= x1 + 1e-9


def test_both_paths_give_the_same_run_on_a_layout_of_its_own():
    kw = dict(n_robots=12, duration=30, layout_file=str(LAYOUTS / "two_cells_mixed.toml"))
    fast, ref = FleetModel(rng=5, **kw), FleetModel(rng=5, perception="reference", **kw)
    fast.transition_log, ref.transition_log = [], []
    fast.run()
    ref.run()
    assert len(fast.transition_log) > 10 and fast.transition_log == ref.transition_log
    assert np.array_equal(fast.space.agent_positions, ref.space.agent_positions)


GOOD = """name = "t"
[[cell]]
arrival = [0.0, 1.0, -0.5, 0.0]
working = [0.0, 1.0, 0.0, 1.1]
unload = [1.0, 1.5, 0.6, 1.1]
corridor = [1.0, 1.24, 0.2, 0.6]
mouth = [0.2, 0.38]
joins = "top"
"""
SECOND = GOOD.split("[[cell]]")[1]
TALLER = """[[cell]]
arrival = [1.5, 2.5, -0.5, 0.0]
working = [1.5, 2.5, 0.0, 1.2]
unload = [2.5, 3.0, 0.7, 1.2]
corridor = [2.5, 2.74, 0.3, 0.7]
mouth = [0.3, 0.48]
joins = "top"
"""


@pytest.mark.parametrize("text, message", [
    (GOOD.replace("joins", "join"), "unknown key 'join'; did you mean 'joins'?"),
    (GOOD.replace('name = "t"', 'nmae = "t"'), "unknown key 'nmae'; did you mean 'name'?"),
    (GOOD.replace("mouth = [0.2, 0.38]\n", ""), "cell 1: needs 'mouth'"),
    (GOOD.replace("[1.0, 1.24, 0.2, 0.6]", "[1.0, 1.24, 0.2, 0.55]"),
     "the corridor does not connect: its top must meet the unload area"),
    (GOOD.replace("[1.0, 1.24, 0.2, 0.6]", "[1.0, 1.05, 0.2, 0.6]"),
     "the corridor is 0.05 L across, narrower than a footprint"),
    (GOOD.replace("mouth = [0.2, 0.38]", "mouth = [0.2, 0.25]"),
     "the mouth is 0.05 L across, narrower than a footprint"),
    (GOOD.replace("mouth = [0.2, 0.38]", "mouth = [0.1, 0.3]"), "must lie along the corridor's"),
    (GOOD.replace("[1.0, 1.5, 0.6, 1.1]", "[1.1, 1.5, 0.6, 1.1]"),
     "the unload area must start at the working area's right side"),
    (GOOD.replace("arrival = [0.0, 1.0, -0.5, 0.0]", "arrival = [0.0, 1.0, -0.5, -0.1]"),
     "the arrival area must lie right under the working area"),
    (GOOD.replace("working = [0.0, 1.0, 0.0, 1.1]", "working = [1.0, 0.0, 0.0, 1.1]"),
     "working = [1.0, 0.0, 0.0, 1.1] must have x0 < x1"),
    (GOOD.replace("[0.2, 0.38]", "[0.2, nan]"), "mouth [y0, y1] must be 2 finite numbers"),
    (GOOD.replace('"top"', '"left"'), "joins = 'left' must be 'top'"),
    (GOOD + "[[cell]]" + SECOND, "cells 1 and 2 overlap"),
    (GOOD + TALLER,
     "every belt must have the first one's length"),
    (GOOD.replace("[0.0, 1.0, -0.5, 0.0]", "[0.0, 1.2, -0.5, 0.0]").replace(
        "[0.0, 1.0, 0.0, 1.1]", "[0.0, 1.2, 0.0, 1.1]").replace("[1.0, 1.5", "[1.2, 1.7").replace(
        "[1.0, 1.24", "[1.2, 1.44"), "the working area is 1.2 L wide; it must be 1 L"),
    (GOOD.replace("[0.0, 1.0, -0.5, 0.0]", "[0.0, 1.0, -0.4, 0.1]").replace(
        "[0.0, 1.0, 0.0, 1.1]", "[0.0, 1.0, 0.1, 1.1]"), "the working area must start at y = 0"),
    ('name = "t"\n', "needs at least one [[cell]] table"),
    ("name = \n", "not valid TOML"),
])
def test_a_bad_layout_file_is_one_line_and_exit_2(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    res = fleet("layout", "check", path)
    assert res.returncode == 2, res.stdout
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in res.stderr, res.stderr


@pytest.mark.parametrize("args, message", [
    (["layout", "check", "/nonexistent/l.toml"], "not found"),
    (["layout", "check", "layouts/paper_upper.toml", "--robots", "500"], "cannot fit without"),
    (["run", "--layout", "layouts/two_cells_mixed.toml", "--set", "belts=3"],
     "belts = 3: layout file 'layouts/two_cells_mixed.toml' has 2 cell(s)"),
    (["run", "--layout", "layouts/paper_upper.toml", "--set", "layout_file=x.toml"],
     "both set layout_file: give it once"),
    (["layout", "draw", "layouts/paper_upper.toml", "--out", "p.gif"], "must end in .png"),
    (["run", "--layout", "layouts/paper_upper.toml", "--set", "k1=1.3"],
     "k1 = 1.3: layout file 'layouts/paper_upper.toml' gives the cells, so k1 is not used"),
    (["sensitivity", "--config", "experiments/sensitivity_morris.toml", "--quick", "--layout",
      "layouts/paper_upper.toml"], "layout file 'layouts/paper_upper.toml' gives the cells"),
    (["control", "--layout", "/nonexistent/l.toml"], "layout file '/nonexistent/l.toml': not found"),
    (["study", "failures", "--quick", "--layout", "/nonexistent/l.toml"], "not found"),
    (["run", "--layout", "layouts/paper_upper.toml", "--set", "belt_speed=15"],
     "arrival area (0.5 L in layout file 'layouts/paper_upper.toml') in one step"),
])
def test_bad_uses_of_a_layout_are_one_line_and_exit_2(args, message):
    res = fleet(*args)
    assert res.returncode == 2 and message in res.stderr and "Traceback" not in res.stderr, \
        res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_layout_check_and_draw(tmp_path):
    res = fleet("layout", "check", "layouts/two_cells_mixed.toml", "--robots", "32")
    assert res.returncode == 0 and "2 cell(s), working areas 2.2 L² in all; n_robots = 32 fit; ok" \
        in res.stdout, res.stderr
    out = tmp_path / "mixed.png"
    res = fleet("layout", "draw", "layouts/two_cells_mixed.toml", "--out", out)
    assert res.returncode == 0, res.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000


def test_a_layout_file_error_is_a_parameter_error_naming_the_file(tmp_path):
    path = tmp_path / "l.toml"
    path.write_text(GOOD.replace("joins", "sides"))
    with pytest.raises(ParameterError, match=f"layout file '{path}', cell 1: unknown key 'sides'"):
        Parameters(layout_file=str(path))


def test_a_study_runs_on_a_layout_and_says_so(tmp_path):
    out = tmp_path / "study"
    res = fleet("study", "failures", "--quick", "--layout", "layouts/two_cells_mixed.toml", "--out",
                out, "--no-progress")
    assert res.returncode == 0, res.stderr
    assert "fleet study failures --quick --layout layouts/two_cells_mixed.toml" in \
        (out / "summary.md").read_text()
    assert (out / "experiment.json").read_text().count("two_cells_mixed.toml") >= 1


# -- obstacles --------------------------------------------------------------------------------
PILLARS = LAYOUTS / "pillars.toml"


def test_an_obstacle_repels_a_hand_placed_robot_by_eq_2_from_its_nearest_side():
    """A robot 0.05 L left of a pillar [0.4, 0.6] x [0.4, 0.6], far (> r_edge = 0.1 L) from every
    other wall: Eq. 2 gives f = 1/d = 20 along the pillar side's outward normal, (-20, 0). One
    0.05 L from the pillar's corner (0.4, 0.4), diagonally, is 0.05 L from both sides that meet
    there: each adds its own Eq. 2 term, 20 along the diagonal (as two walls do at a corner of
    the working area), 40 in all: (-40 / sqrt 2, -40 / sqrt 2)."""
    from agents.forces import edge_repulsion
    from agents.state import Area, State
    from model.layout import Rect, paper_cell
    from model.world import World

    p = Parameters()
    base = paper_cell(p)
    cell = type(base)(**{**base.__dict__, "obstacles": (Rect(0.4, 0.6, 0.4, 0.6),)})
    world = World(p, cell=cell)
    walls = world.walls_for(State.COVER, Area.WA)
    assert len(walls) == len(World(p).walls_for(State.COVER, Area.WA)) + 4

    def force(x, y):
        fx = fy = 0.0
        for w in walls:
            dx, dy = edge_repulsion(x, y, w, p.r_edge_nav)
            fx, fy = fx + dx, fy + dy
        return fx, fy

    assert force(0.35, 0.5) == pytest.approx((-20.0, 0.0))
    s = 0.05 / 2 ** 0.5
    assert force(0.4 - s, 0.4 - s) == pytest.approx((-40 * 2 ** -0.5, -40 * 2 ** -0.5))
    assert force(0.5, 0.25) == pytest.approx((0.0, 0.0))  # 0.15 L below it: out of reach
    # every state may be in WA, and under rigid contact every state's region holds the pillar
    for state in (State.COVER, State.ENGAGE, State.UNLOAD, State.RETURN):
        assert [0.4, 0.4, 0.4, 0.6, -1.0, 0.0, 0.0] in world.walls_for(state, Area.WA)
        assert [0.4, 0.4, 0.4, 0.6, -1.0, 0.0, 0.0] in world.obstacles_for(state)


@pytest.mark.parametrize("name, seed", [("pillars", 4), ("ceiling_fixtures", 5)])
def test_no_footprint_enters_an_obstacle_and_both_paths_agree(name, seed):
    """A crowded fleet among the pillars, or the lamp (a disc) and the duct (a polygon): the
    invariant checker (no footprint on an obstacle, and every other invariant) at every step, on
    both paths, which give the same run."""
    kw = dict(n_robots=24, duration=60, layout_file=str(LAYOUTS / f"{name}.toml"))
    fast, ref = FleetModel(rng=seed, **kw), FleetModel(rng=seed, perception="reference", **kw)
    for m in (fast, ref):
        m.checker = InvariantChecker()
        m.transition_log = []
        m.run()
    assert fast.transition_log == ref.transition_log and len(fast.transition_log) > 10
    assert np.array_equal(fast.space.agent_positions, ref.space.agent_positions)


def test_the_checker_sees_a_robot_on_an_obstacle():
    m = FleetModel(rng=1, n_robots=4, duration=5, layout_file=str(PILLARS))
    assert InvariantChecker(m).problems(m) == []
    m.space.agent_positions[0] = (0.27, 0.42)  # inside the first pillar [0.2, 0.35] x [0.35, 0.5]
    assert "robot row 0 overlaps obstacle 1 of belt 0" in InvariantChecker(m).problems(m)


@pytest.mark.parametrize("obstacles, message", [
    ("[[0.2, 0.95, 0.4, 0.5]]", "obstacle 1 must lie in the working area, at least a footprint"),
    ("[[0.2, 0.3, 1.0, 1.2]]", "must lie in the working area"),
    ("[[0.6, 0.85, 0.25, 0.35]]", "obstacle 1 covers I of Eq. 8"),
    ("[[0.2, 0.4, 0.4, 0.6], [0.3, 0.5, 0.5, 0.7]]", "obstacles 1 and 2 overlap"),
    ("[[0.2, 0.1, 0.4, 0.6]]", "obstacle 1 = [0.2, 0.1, 0.4, 0.6] must have x0 < x1"),
    ("[0.2, 0.4, 0.4, 0.6]", "obstacle 1 [x0, x1, y0, y1] must be 4 finite numbers"),
    ("[{ disc = [0.5, 0.5, 0.0] }]", "obstacle 1's radius must be above 0, got 0"),
    ("[{ disc = [0.5, 0.5] }]", "obstacle 1's disc [x, y, r] must be 3 finite numbers"),
    ("[{ disk = [0.5, 0.5, 0.1] }]", "obstacle 1 = {'disk': [0.5, 0.5, 0.1]} must be { disc ="),
    ("[{ polygon = [[0.2, 0.2], [0.4, 0.2]] }]", "must be a list of at least 3 corners"),
    ("[{ polygon = [[0.2, 0.2], [0.4, 0.2], [0.6, 0.2]] }]", "obstacle 1's polygon has no area"),
    ("[{ polygon = [[0.2, 0.2], [0.4, 0.4], [0.4, 0.2], [0.2, 0.4]] }]",
     "obstacle 1's polygon has sides 1 and 3 crossing"),
    ("[{ polygon = [[0.2, 0.2], [0.4, 0.2], [0.3, nan]] }]",
     "a corner of obstacle 1 [x, y] must be 2 finite numbers"),
    ("[{ polygon = [[0.2, 0.2], [0.95, 0.2], [0.3, 0.5]] }]", "obstacle 1 must lie in the working"),
    ("[{ disc = [0.8, 0.3, 0.05] }]", "obstacle 1 covers I of Eq. 8"),
    ("[{ disc = [0.4, 0.5, 0.1] }, { polygon = [[0.45, 0.5], [0.7, 0.5], [0.6, 0.7]] }]",
     "obstacles 1 and 2 overlap"),
    ("[{ disc = [0.3, 0.5, 0.1] }, { disc = [0.5, 0.5, 0.1] }]", "obstacles 1 and 2 overlap"),
    ("[[0.2, 0.4, 0.4, 0.6], { polygon = [[0.4, 0.5], [0.6, 0.5], [0.5, 0.7]] }]",
     "obstacles 1 and 2 overlap"),
])
def test_a_bad_obstacle_is_one_line_and_exit_2(tmp_path, obstacles, message):
    path = tmp_path / "bad.toml"
    path.write_text(GOOD + f"obstacles = {obstacles}\n")
    res = fleet("layout", "check", path)
    assert res.returncode == 2 and message in res.stderr and "Traceback" not in res.stderr, \
        res.stderr


FIXTURES = LAYOUTS / "ceiling_fixtures.toml"  # a lamp (disc) and a slanted duct (polygon)


def _fixture_walls():
    from agents.state import Area, State
    from model.world import World

    p = Parameters(layout_file=str(FIXTURES))
    return p, World(p, cell=p.floor_layout.cells[0]).walls_for(State.COVER, Area.WA)


def _eq2(walls, x, y, r):
    """The sum of Eq. 2 over ``walls``: each straight side as it is, each other shape by its
    nearest point (``shape_point``)."""
    from agents.forces import edge_repulsion, shape_point

    fx = fy = 0.0
    for w in walls:
        dx, dy = edge_repulsion(x, y, w if w[6] == 0.0 else shape_point(x, y, w), r)
        fx, fy = fx + dx, fy + dy
    return fx, fy


def test_a_disc_repels_a_hand_placed_robot_by_eq_2_from_its_rim():
    """The lamp is a disc of radius 0.08 L at (0.3, 0.75). A robot 0.05 L left of its rim, at
    (0.17, 0.75), far (> r = 0.1 L) from every other wall: f = 1/d = 20 straight away from the
    centre, (-20, 0). One 0.05 L out along the diagonal: 20 along (1, 1) / sqrt 2. One 0.11 L
    out: beyond r, no force."""
    p, walls = _fixture_walls()
    assert [0.3, 0.3, 0.75, 0.75, 0.0, 0.0, 0.08] in walls
    r = p.r_edge_nav
    assert _eq2(walls, 0.17, 0.75, r) == pytest.approx((-20.0, 0.0))
    s = 0.13 / 2 ** 0.5
    assert _eq2(walls, 0.3 + s, 0.75 + s, r) == pytest.approx((20 * 2 ** -0.5, 20 * 2 ** -0.5))
    assert _eq2(walls, 0.3, 0.75 - 0.19, r) == (0.0, 0.0)


def test_a_slanted_side_repels_along_its_normal_by_eq_2():
    """The duct's side from (0.6, 0.3) to (0.75, 0.6) runs along (1, 2) / sqrt 5; its outward
    normal is (2, -1) / sqrt 5. A robot 0.05 L out from the side's midpoint (0.675, 0.45) feels
    f = 20 along that normal. One 0.05 L beyond the corner (0.75, 0.6), along the side's
    direction, is 0.05 L from that corner of both sides that meet there: each pushes it with 20
    straight on, away from the corner, 40 in all."""
    p, walls = _fixture_walls()
    n = np.array([2.0, -1.0]) / 5 ** 0.5
    e = np.array([1.0, 2.0]) / 5 ** 0.5
    assert any(np.allclose(w, [0.6, 0.75, 0.3, 0.6, *n, -1.0]) for w in walls)  # SLANTED
    x, y = np.array([0.675, 0.45]) + 0.05 * n
    assert _eq2(walls, x, y, p.r_edge_nav) == pytest.approx(tuple(20 * n))
    x, y = np.array([0.75, 0.6]) + 0.05 * e
    assert _eq2(walls, x, y, p.r_edge_nav) == pytest.approx(tuple(40 * e))
    # on the side itself (touching): pushed out along its normal with 1 / WALL_CONTACT
    from agents.forces import WALL_CONTACT

    assert _eq2(walls, 0.675, 0.45, p.r_edge_nav) == pytest.approx(tuple(n / WALL_CONTACT))


def test_a_robot_commands_straight_away_from_a_disc_and_a_slanted_side():
    """Through ``command``, the loops over the walls both paths run: an s1 robot (no force of its
    own, Eq. 3) beside the lamp or the duct, far from every other wall, commands v_c (Eq. 4)
    along Eq. 2 alone: straight away from the disc's centre, along the side's normal."""
    from agents.forces import Motion, command
    from agents.state import State

    p, walls = _fixture_walls()
    k = Motion(k_a=0.0, c_ua=0.0, c_ic=0.0, v_c=0.1, dt=0.05, footprint=0.1)
    s, n = 0.13 / 2 ** 0.5, np.array([2.0, -1.0]) / 5 ** 0.5
    for (x, y), away in [((0.17, 0.75), (-1.0, 0.0)), ((0.3 + s, 0.75 + s), (2 ** -0.5, 2 ** -0.5)),
                         (tuple(np.array([0.675, 0.45]) + 0.05 * n), tuple(n))]:
        vx, vy, speed = command(State.COVER, x, y, 0.0, 0.0, walls, p.r_edge_nav, 0.0,
                                (0.0, 0.0, 0.0, 0.0), k)
        assert (vx, vy) == pytest.approx((0.1 * away[0], 0.1 * away[1])) and speed == 0.1


def test_rigid_contact_keeps_a_footprint_off_a_disc():
    """A footprint of radius 0.05 L whose centre is 0.07 L from the lamp's rim, right of it: the
    limit points at the centre of the disc, (-1, 0), and lets it close the 0.02 L gap (less the
    contact slack); one with its centre inside the rim, left of the disc's centre, may not go
    further in (+x)."""
    from agents.forces import CONTACT_SLACK, add_wall_limits

    disc = [(0.3, 0.3, 0.75, 0.75, 0.0, 0.0, 0.08)]
    limits = np.zeros((2, 3))
    m = add_wall_limits(limits, 0, 0.3 + 0.08 + 0.07, 0.75, disc, 0, 1, 0.05, 0.05, True)
    assert m == 1
    assert limits[0] == pytest.approx([-1.0, 0.0, 0.02 - CONTACT_SLACK * 0.1])
    out_of_reach = 0.3 + 0.08 + 0.11
    assert add_wall_limits(limits, 0, out_of_reach, 0.75, disc, 0, 1, 0.05, 0.05, True) == 0
    m = add_wall_limits(limits, 1, 0.25, 0.75, disc, 0, 1, 0.05, 0.05, True)
    assert m == 2 and limits[1, :2] == pytest.approx([1.0, 0.0]) and limits[1, 2] < 0


@pytest.mark.parametrize("at, k", [((0.3, 0.8), 1), ((0.3, 0.87), 1), ((0.6, 0.45), 2),
                                   ((0.76, 0.58), 2), ((0.3, 0.89), None), ((0.8, 0.5), None)])
def test_the_checker_sees_a_robot_on_a_disc_or_a_polygon(at, k):
    """A footprint (radius 0.05 L) centred on an obstacle, or outside it less than 0.05 L away
    ((0.3, 0.87) is 0.04 L above the lamp's rim, (0.76, 0.58) 0.02 L right of the duct's slanted
    side), overlaps it; one 0.06 L away does not."""
    m = FleetModel(rng=1, n_robots=4, duration=5, layout_file=str(FIXTURES))
    assert InvariantChecker(m).problems(m) == []
    m.space.agent_positions[0] = at
    problems = [p for p in InvariantChecker(m).problems(m) if "obstacle" in p]
    assert problems == ([f"robot row 0 overlaps obstacle {k} of belt 0"] if k else [])


def test_discs_and_polygons_round_trip_through_a_written_layout(tmp_path):
    from model.layout import layout_text, read_layout

    cells = read_layout(FIXTURES).cells
    path = tmp_path / "again.toml"
    path.write_text(layout_text(cells, "again", "the same"))
    assert read_layout(path).cells == cells


def test_a_layout_in_metres_is_read_in_belt_widths():
    """``units = "m"``: every length over ``belt_width``. pillars_metres.toml is pillars.toml on
    a 0.5 m belt: the same cells to the last bit (so the same runs); the check says the area in
    m² too, and a problem of the floor names the unit it was found in."""
    from model.layout import read_layout

    metres = read_layout(LAYOUTS / "pillars_metres.toml")
    assert metres.cells == read_layout(PILLARS).cells and metres.belt_width == 0.5
    res = fleet("layout", "check", LAYOUTS / "pillars_metres.toml")
    assert res.returncode == 0 and "1.1 L² in all = 0.275 m² (L = 0.5 m)" in res.stdout, res.stderr


METRES = GOOD.replace('name = "t"', 'name = "t"\nunits = "m"\nbelt_width = 0.6')


@pytest.mark.parametrize("text, message", [
    (GOOD.replace('name = "t"', 'name = "t"\nunits = "ft"'), "units = 'ft' must be 'L'"),
    (GOOD.replace('name = "t"', 'name = "t"\nunits = "m"'), "units = 'm' needs belt_width"),
    (METRES.replace("belt_width = 0.6", "belt_width = 0"), "belt_width = 0 must be a number above"),
    (METRES.replace("belt_width = 0.6", 'belt_width = "wide"'), "must be a number above 0"),
    (GOOD.replace('name = "t"', 'name = "t"\nbelt_width = 0.6'), "belt_width is only used with"),
    (METRES.replace("belt_widht", "x").replace("belt_width", "belt_widht"),
     "unknown key 'belt_widht'; did you mean 'belt_width'?"),
    # in metres on a 0.6 m belt, the paper's cell in L is a working area 1/0.6 belts wide
    (METRES, "(its lengths in metres over its belt_width = 0.6 m), cell 1: the working area is "
             "1.66667 L wide; it must be 1 L"),
])
def test_bad_units_are_one_line_and_exit_2(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    res = fleet("layout", "check", path)
    assert res.returncode == 2 and message in res.stderr and "Traceback" not in res.stderr, \
        res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_obstacles_need_rigid_contact():
    with pytest.raises(ParameterError, match="has obstacles, which only rigid contact keeps"):
        Parameters(layout_file=str(PILLARS), contact="none")


def test_the_scaled_world_written_as_a_layout_gives_its_sweep_byte_for_byte(tmp_path):
    """``fleet layout write FILE --set belts=4``: the scaled world of four belts as a layout
    file, to the last bit; a sweep on it is the ``belts = 4`` sweep, byte for byte."""
    layout = tmp_path / "scaled_4.toml"
    res = fleet("layout", "write", layout, "--set", "belts=4")
    assert res.returncode == 0 and "4 cell(s)" in res.stdout, res.stderr
    assert fleet("layout", "check", layout, "--robots", "64").returncode == 0
    common = ["--robots", "32,64", "--replicates", "2", "--duration", "40", "--rule", "both",
              "--no-progress"]
    for out, extra in (("file", ["--layout", layout]), ("params", ["--set", "belts=4"])):
        res = fleet("sweep", *common, *extra, "--out", tmp_path / out)
        assert res.returncode == 0, res.stderr
    assert (tmp_path / "file" / "runs.csv").read_bytes() == \
        (tmp_path / "params" / "runs.csv").read_bytes()
    res = fleet("layout", "write", layout)  # (an existing file is not overwritten)
    assert res.returncode == 2 and "give a new file ending in .toml" in res.stderr


# -- invariants on layouts drawn at random ------------------------------------------------------
from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@st.composite
def cells(draw):
    """A valid cell of the paper's topology: the unload area high or low, a corridor of any
    width and length between it and the working area's other end, a mouth along the corridor,
    and up to three obstacles (rectangles, discs or triangles with a slanted side) clear of the
    working area's right side, of I and of one another."""
    from model.shapes import Disc, Polygon, Rect, overlap

    top = draw(st.sampled_from([0.9, 1.1, 1.4]))
    ua_h = draw(st.floats(0.2, 0.45 * top))
    ua_w = draw(st.floats(0.25, 0.6))
    ic_w = draw(st.floats(0.12, min(ua_w, 0.3)))
    ic_len = draw(st.floats(0.15, top - ua_h))
    high = draw(st.booleans())
    if high:
        ua, ic, joins = (top - ua_h, top), (top - ua_h - ic_len, top - ua_h), "top"
    else:
        ua, ic, joins = (0.0, ua_h), (ua_h, ua_h + ic_len), "bottom"
    opening = draw(st.floats(0.12, ic_len))
    m0 = ic[0] + draw(st.floats(0.0, 1.0)) * max(ic_len - opening, 0.0)
    mouth = (m0, min(m0 + opening, ic[1]))
    inlet = (1.0 - ic_w / 2, (mouth[0] + mouth[1]) / 2)
    shapes = []
    for _ in range(draw(st.integers(0, 3))):
        x0, y0 = draw(st.floats(0.0, 0.6)), draw(st.floats(0.0, top - 0.15))
        o = draw(st.sampled_from([
            Rect(x0, x0 + 0.12, y0, y0 + 0.12), Disc(x0 + 0.06, y0 + 0.06, 0.06),
            Polygon(((x0, y0), (x0 + 0.12, y0), (x0 + 0.06, y0 + 0.12)))]))
        if o.distance(*inlet) >= 0.15 and not any(overlap(o, q) for q in shapes):
            shapes.append(o)
    return dict(working=[0.0, 1.0, 0.0, top], arrival=[0.0, 1.0, -0.5, 0.0],
                unload=[1.0, 1.0 + ua_w, *ua], corridor=[1.0, 1.0 + ic_w, *ic], mouth=list(mouth),
                joins=joins, obstacles=shapes)


def toml_of(cell: dict) -> str:
    lines = ['name = "drawn"', "[[cell]]"]
    for key, value in cell.items():
        if key == "obstacles":
            lines.append("obstacles = [" + ", ".join(o.toml() for o in value) + "]")
        else:
            lines.append(f'{key} = "{value}"' if isinstance(value, str) else f"{key} = {value!r}")
    return "\n".join(lines) + "\n"


@given(cell=cells(), n=st.integers(2, 14), seed=st.integers(0, 2**16), rule=st.booleans())
def test_every_invariant_holds_on_a_layout_drawn_at_random(tmp_path_factory, cell, n, seed, rule):
    path = tmp_path_factory.mktemp("drawn") / "layout.toml"
    path.write_text(toml_of(cell))
    m = FleetModel(rng=seed, n_robots=n, duration=25, corridor_rule=rule, layout_file=str(path))
    m.checker = InvariantChecker()  # (raises at the first step that breaks one)
    m.run()
    assert m.steps == 500
