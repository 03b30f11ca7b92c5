"""The world's picture (analysis/snapshot.py, Fig. 2b): what a reader of the figure relies on, checked
on the artists and pixels of real frames."""

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.colors import to_rgb  # noqa: E402
from PIL import Image  # noqa: E402

from agents.state import State  # noqa: E402
from analysis.snapshot import (  # noqa: E402
    AREA_STYLE,
    FAILED_GID,
    WorldFrame,
    draw_world,
    save_snapshot,
)
from model.fleet import FleetModel  # noqa: E402
from viz.live import LiveWorld  # noqa: E402


def test_the_title_says_the_time_the_fleet_and_the_rule():
    on = WorldFrame.of(FleetModel(rng=1, duration=60.0))
    off = WorldFrame.of(FleetModel(rng=1, n_robots=7, corridor_rule=False, duration=60.0))
    assert on.title() == "t = 0.0 s, 16 robots, rule on"
    assert off.title() == "t = 0.0 s, 7 robots, rule off"
    ax = draw_world(on)
    assert ax.get_title() == on.title()
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x (L)", "y (L), belt moves up")
    plt.close(ax.figure)


def test_each_area_has_its_colour():
    """The areas of Fig. 2a in their colours, under the fleet: a pixel near each area's lower
    left corner (no robot, item, mark or label there at t = 0 with one robot)."""
    model = FleetModel(rng=1, n_robots=1, duration=60.0)
    world = LiveWorld()
    image = np.asarray(Image.open(io.BytesIO(world.png(WorldFrame.of(model)))).convert("RGB"))
    cell = model.floor.cells[0]
    robot = model.fleet[0].position
    for area, (colour, _) in AREA_STYLE.items():
        r = cell.rects[area]
        point = (r.x0 + 0.03, r.y0 + 0.03)
        assert np.hypot(*(np.array(point) - robot)) > model.footprint
        x, y = world.ax.transData.transform(point)
        pixel = image[int(round(image.shape[0] - y)), int(round(x))]
        assert tuple(pixel) == tuple(round(255 * c) for c in to_rgb(colour)), area


def test_u_and_i_are_black_marks_at_their_points():
    model = FleetModel(rng=1, n_robots=1, duration=60.0)
    world = LiveWorld()
    image = np.asarray(Image.open(io.BytesIO(world.png(WorldFrame.of(model)))).convert("RGB"))
    cell = model.floor.cells[0]
    for point in (cell.U, cell.I):
        x, y = world.ax.transData.transform(point)
        row, col = int(round(image.shape[0] - y)), int(round(x))
        patch = image[row - 2:row + 3, col - 2:col + 3].astype(int)
        assert patch.sum(axis=2).min() < 150, point  # a dark pixel at the mark's centre


def test_a_failed_robot_s_cross_is_its_two_diagonals():
    model = FleetModel(rng=1, failure_rate=60.0, duration=60.0)
    while not model.state_counts[State.FAILED]:
        model.step()
    ax = draw_world(model)
    (cross,) = [c for c in ax.collections if isinstance(c, LineCollection)
                and c.get_gid() == FAILED_GID["stop"]]
    failed = [tuple(r.position) for r in model.fleet if r.state is State.FAILED]
    segments = cross.get_segments()
    d = model.footprint / 2 * 0.8 / 2 ** 0.5
    for k, (x, y) in enumerate(failed):
        a, b = segments[2 * k], segments[2 * k + 1]
        assert np.allclose(a, [(x - d, y - d), (x + d, y + d)])
        assert np.allclose(b, [(x - d, y + d), (x + d, y - d)])
    plt.close(ax.figure)


@pytest.mark.parametrize("suffix, start", [("png", b"\x89PNG"), ("svg", b"<?xml"), ("pdf", b"%PDF")])
def test_a_snapshot_is_written_in_the_format_its_name_says(tmp_path, suffix, start):
    path = tmp_path / f"world.{suffix}"
    save_snapshot(FleetModel(rng=1, duration=60.0), path)
    assert path.read_bytes().startswith(start)
    assert list(tmp_path.iterdir()) == [path]  # (no temporary file left beside it)
