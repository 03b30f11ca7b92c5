"""The live app's pictures (viz/live.py): each frame draws only what moves, and must be the
very pixels a whole draw of the same instant gives (the look of Fig. 2b kept)."""

import io
import struct
import zlib

import numpy as np
import pytest
from PIL import Image

from agents.state import State
from analysis.snapshot import WorldFrame
from model.fleet import FleetModel
from viz.live import LADDER, LiveSeries, LiveWorld, axis_top


def pixels(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGBA"))


def test_png_is_a_valid_png_of_the_canvas_pixels():
    world = LiveWorld()
    model = FleetModel(rng=1, duration=60.0)
    data = world.png(WorldFrame.of(model))
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", data[16:24])
    assert (width, height) == world.canvas.get_width_height(physical=True) == (486, 630)
    assert np.array_equal(pixels(data), np.asarray(world.canvas.buffer_rgba()))
    # every chunk's CRC is right (a decoder that ignores CRCs would not notice)
    k = 8
    while k < len(data):
        n = struct.unpack(">I", data[k:k + 4])[0]
        kind, body = data[k + 4:k + 8], data[k + 8:k + 8 + n]
        assert struct.unpack(">I", data[k + 8 + n:k + 12 + n])[0] == zlib.crc32(kind + body)
        k += 12 + n
    assert k == len(data)


@pytest.mark.parametrize("perception", [False, True])
def test_each_live_frame_of_the_world_is_the_whole_draw(perception):
    """Frames of a run (robots moving, engaging, items coming and going): the blitted frame is,
    pixel for pixel, what drawing the whole figure gives."""
    model = FleetModel(rng=3, duration=600.0)
    world = LiveWorld()
    compared = 0
    for k in range(8):
        for _ in range(150):
            model.step()
        frame = WorldFrame.of(model)
        fast = pixels(world.png(frame, perception))
        whole = pixels(world.full_png(frame, perception))
        assert np.array_equal(fast, whole), (k, int((fast != whole).any(axis=2).sum()))
        compared += 1
    assert compared == 8 and frame.lines and len(frame.items)  # there was something to draw


def test_a_first_failure_redraws_the_background_with_the_failed_legend():
    model = FleetModel(rng=1, failure_rate=60.0, duration=120.0)
    world = LiveWorld()
    world.png(WorldFrame.of(model))
    key = world._key
    while not model.state_counts[State.FAILED]:
        model.step()
    frame = WorldFrame.of(model)
    assert frame.failed_legend
    assert np.array_equal(pixels(world.png(frame)), pixels(world.full_png(frame)))
    assert world._key == key  # failure_rate > 0: the legend had the entry from the start
    world2 = LiveWorld()
    other = FleetModel(rng=1, duration=60.0)
    world2.png(WorldFrame.of(other))
    assert not world2._key[2]
    world2.png(frame)  # another model (a Reset) with a failed-robot legend: a new background
    assert world2._key[2]
    assert np.array_equal(pixels(world2.png(frame)), pixels(world2.full_png(frame)))


def test_a_live_frame_shows_the_frame_not_the_model_now():
    """A frame is a copy: stepping the model on does not change what it draws."""
    model = FleetModel(rng=2, duration=60.0)
    for _ in range(200):
        model.step()
    frame = WorldFrame.of(model)
    world = LiveWorld()
    before = pixels(world.png(frame))
    for _ in range(200):
        model.step()
    assert not np.array_equal(WorldFrame.of(model).xy, frame.xy)
    assert np.array_equal(pixels(world.png(frame)), before)


def test_each_live_frame_of_a_plot_is_the_whole_draw_and_its_axes_grow():
    plot = LiveSeries({"a": "tab:red", "b": "tab:blue"})
    t = np.arange(0.0, 300.0)
    a, b = 0.004 * np.sqrt(t), np.minimum(t / 100, 16.0)
    seen = []
    for n in (1, 30, 59, 61, 130, 300):
        values = {"a": a[:n], "b": b[:n]}
        fast = pixels(plot.png(t[:n], values))
        assert np.array_equal(fast, pixels(plot.full_png(t[:n], values))), n
        seen.append(plot._limits)
    # time: 60 s doubling to hold the last time; values: the ladder's value above the largest
    assert seen == [(60.0, 0.01), (60.0, 0.5), (60.0, 1.0), (60.0, 1.0), (240.0, 2.0),
                    (480.0, 5.0)]
    assert plot.ax.get_xlim() == (0.0, 480.0)
    plot.png(t[:10], {"a": a[:10], "b": b[:10]}, top=16)  # a fixed top (robots per state)
    assert plot._limits == (60.0, 16) and plot.ax.get_ylim() == pytest.approx((-0.48, 16.8))


def test_axis_top_climbs_the_ladder():
    assert LADDER == (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)
    assert [axis_top(v) for v in (0.0, 0.01, 0.0101, 0.03, 0.07, 0.5, 0.51, 1.0, 1.5, 7, 16, 33)] \
        == [0.01, 0.01, 0.02, 0.05, 0.1, 0.5, 1.0, 1.0, 2.0, 10.0, 20.0, 50.0]


def test_an_empty_frame_draws():
    plot = LiveSeries({"a": "k"})
    assert pixels(plot.png([], {"a": []})).shape == (351, 576, 4)
    model = FleetModel(rng=1, n_robots=1, duration=10.0)
    frame = WorldFrame.of(model)
    assert len(frame.items) == 0 and frame.lines == ()
    assert pixels(LiveWorld().png(frame)).shape == (630, 486, 4)
