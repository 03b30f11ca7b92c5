"""The shapes of a floor (model/shapes.py) on hand-computed cases: each shape's distance from a
point, whether it holds a point, its walls with their outward normals, its area, and how far
apart two obstacles are."""

import math

import numpy as np
import pytest

from model.shapes import SLANTED, Disc, Polygon, Rect, obstacle_gap, overlap

# an L-shaped duct (not convex), corners counter-clockwise: the 0.4 x 0.2 foot along y = 0..0.2
# and the 0.2 x 0.4 leg along x = 0..0.2
ELL = Polygon(((0.0, 0.0), (0.4, 0.0), (0.4, 0.2), (0.2, 0.2), (0.2, 0.6), (0.0, 0.6)))


def test_a_disc_is_as_far_from_a_point_as_its_rim():
    d = Disc(0.5, 0.5, 0.1)
    assert d.distance(0.5, 0.8) == pytest.approx(0.2)
    assert d.distance(0.55, 0.5) == 0.0  # inside
    assert d.gap2(np.array([0.5, 0.8]), np.array([0.2, 0.5])) == pytest.approx([0.04, 0.04])
    assert d.area == pytest.approx(math.pi * 0.01)
    assert d.bbox() == Rect(0.4, 0.6, 0.4, 0.6)


def test_a_polygon_holds_the_points_inside_it_even_where_it_is_not_convex():
    xs = np.array([0.1, 0.3, 0.1, 0.3, 0.5, -0.1])
    ys = np.array([0.1, 0.1, 0.5, 0.5, 0.1, 0.3])
    assert ELL.contains(xs, ys).tolist() == [True, True, True, False, False, False]
    # (0.3, 0.5) lies in the notch: 0.1 L from the leg's right side x = 0.2, and 0.3 L above
    # the foot; (0.5, 0.1) is 0.1 L right of the foot; (-0.1, 0.3) 0.1 L left of the leg
    assert ELL.gap2(xs, ys) == pytest.approx([0.0, 0.0, 0.0, 0.01, 0.01, 0.01])
    assert ELL.distance(0.5, 0.5) == pytest.approx(0.3)  # nearest: the leg's side, (0.2, 0.5)
    assert ELL.distance(0.5, 0.3) == pytest.approx(math.hypot(0.1, 0.1))  # the corner (0.4, 0.2)
    assert ELL.area == pytest.approx(0.4 * 0.2 + 0.2 * 0.4)


@pytest.mark.parametrize("points", [ELL.points, ELL.points[::-1]])
def test_a_polygons_walls_face_out_whichever_way_its_corners_go(points):
    walls = Polygon(points).walls()
    # each side's normal points away from the polygon: a point just out along it is outside
    for xa, xb, ya, yb, nx, ny, shape in walls:
        mx, my = (xa + xb) / 2 + 1e-3 * nx, (ya + yb) / 2 + 1e-3 * ny
        assert not ELL.contains(np.array([mx]), np.array([my]))[0] and shape == 0.0  # (all along an axis)
    # the foot's right side, x = 0.4 for y 0..0.2: stored low to high, its normal +x
    assert (0.4, 0.4, 0.0, 0.2, 1.0, 0.0, 0.0) in walls
    assert len(walls) == 6


def test_a_slanted_side_is_stored_from_corner_to_corner_with_its_unit_normal():
    tri = Polygon(((0.0, 0.0), (0.4, 0.0), (0.0, 0.2)))
    slanted = tri.walls()[1]
    assert slanted[:4] == (0.4, 0.0, 0.0, 0.2) and slanted[6] == SLANTED
    assert slanted[4:6] == pytest.approx((0.2 / math.hypot(0.4, 0.2), 0.4 / math.hypot(0.4, 0.2)))


@pytest.mark.parametrize("a, b, gap", [
    (Disc(0.4, 0.5, 0.1), Rect(0.55, 0.7, 0.4, 0.6), 0.05),
    (Disc(0.4, 0.5, 0.1), Disc(0.7, 0.5, 0.1), 0.1),
    (Disc(0.4, 0.3, 0.05), ELL, 0.05),  # the foot's top y = 0.2 is 0.1 L below the centre
    (ELL, Rect(0.3, 0.5, 0.35, 0.5), 0.1),  # the notch: the rectangle's left side to the leg
    (ELL, Rect(0.25, 0.5, 0.25, 0.5), 0.05),  # its corner (0.25, 0.25) above the foot's top
    (ELL, Rect(0.45, 0.6, 0.25, 0.5), math.hypot(0.05, 0.05)),  # corner to corner (0.4, 0.2)
    (Polygon(((0.0, 0.0), (0.4, 0.0), (0.0, 0.4))), Rect(0.3, 0.5, 0.3, 0.5), 0.2 / math.sqrt(2)),
])
def test_how_far_apart_two_obstacles_are(a, b, gap):
    assert obstacle_gap(a, b) == pytest.approx(gap)
    assert obstacle_gap(b, a) == pytest.approx(gap)
    assert not overlap(a, b)


@pytest.mark.parametrize("a, b", [
    (Disc(0.4, 0.5, 0.1), Rect(0.45, 0.7, 0.4, 0.6)),
    (Disc(0.4, 0.5, 0.1), Disc(0.55, 0.5, 0.1)),
    (Disc(0.1, 0.4, 0.05), ELL),  # its centre on the leg
    (ELL, Rect(0.1, 0.3, 0.1, 0.3)),  # a corner of each inside the other
    (ELL, Polygon(((0.1, 0.3), (0.5, 0.3), (0.3, 0.5)))),  # sides cross, no corner inside
])
def test_obstacles_that_share_more_than_a_point_overlap(a, b):
    assert overlap(a, b) and overlap(b, a)


def test_rectangles_side_to_side_do_not_overlap_but_other_shapes_touching_do():
    assert not overlap(Rect(0.0, 0.2, 0.0, 0.2), Rect(0.2, 0.4, 0.0, 0.2))
    assert overlap(Disc(0.3, 0.1, 0.1), Rect(0.0, 0.2, 0.0, 0.2))


def test_a_polygon_that_is_not_simple_says_why():
    assert Polygon(((0.0, 0.0), (0.1, 0.0))).problem() == "needs at least 3 corners"
    assert Polygon(((0.0, 0.0), (0.1, 0.0), (0.2, 0.0))).problem() == "has no area"
    bowtie = Polygon(((0.0, 0.0), (0.2, 0.2), (0.2, 0.0), (0.0, 0.2)))
    assert bowtie.problem().startswith("has sides 1 and 3 crossing")
    assert ELL.problem() is None
