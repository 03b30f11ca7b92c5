"""Pictures for the live app, drawn fast: only what moves is drawn again for each frame.

A whole matplotlib draw takes about 200 ms for the world view and 70 ms for a plot, while the
model's 21 steps of a frame take about 1 ms (``python benchmarks/app_load.py --frame-costs``;
docs/app.md). So the pictures are kept between frames:

* ``LiveWorld`` draws the world's static parts (areas, U and I, the legend, the axes) once into
  a background, and for each frame puts the background back and draws the robots, items, lines and
  the title over it (matplotlib's blitting). It is the same drawing code as ``draw_world``
  (``analysis/snapshot.py``), so the frames look as Fig. 2b; they are the same pixels as a whole
  draw (tests/test_live.py).
* ``LiveSeries`` draws the axes of a time plot once and only the lines for each frame. Its time
  axis starts at 60 s and doubles when the run outgrows it, its value axis climbs a ladder of round
  values; only then is the background drawn again.

Both return the frame as PNG bytes (``png``).
"""

from __future__ import annotations

import struct
import zlib

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from analysis.snapshot import WorldFrame, draw_moving, draw_static


def png(canvas: FigureCanvasAgg, level: int = 1) -> bytes:
    """The canvas's pixels as PNG bytes: 8-bit RGBA rows without PNG's per-row filters, deflated
    at zlib level ``level``. Pillow's encoder tries a filter on every row and takes three times
    as long for a frame of the world; zlib also lets other threads run while it compresses."""
    rgba = np.asarray(canvas.buffer_rgba())
    h, w, _ = rgba.shape
    rows = np.empty((h, 1 + 4 * w), np.uint8)
    rows[:, 0] = 0  # filter type 0 (None) before each row
    rows[:, 1:] = rgba.reshape(h, 4 * w)
    header = struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0)  # 8 bits, RGBA, deflate, no interlace
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", header)
            + _chunk(b"IDAT", zlib.compress(rows.tobytes(), level)) + _chunk(b"IEND", b""))


def _chunk(kind: bytes, data: bytes) -> bytes:
    return (struct.pack(">I", len(data)) + kind + data
            + struct.pack(">I", zlib.crc32(kind + data)))


class Blitted:
    """A figure with one axes whose background is drawn once and kept; each frame draws only the
    moving artists (lowest zorder ``lowest``) and, as matplotlib draws by zorder, the static
    artists above them, which the background leaves out (drawn twice, their antialiased edges
    would darken)."""

    lowest = 2.0  # the lowest zorder of a moving artist (a line, a perception circle)

    def __init__(self, figsize, dpi):
        self.figure = Figure(figsize=figsize, dpi=dpi)
        self.canvas = FigureCanvasAgg(self.figure)
        self.ax = self.figure.subplots()
        self._background = None
        self._foreground = []

    def capture(self, moving=()) -> None:
        """Draw and keep the background: everything but ``moving``, the title and the static
        artists above ``lowest``."""
        ax = self.ax
        renderer = self.canvas.get_renderer()
        # (the moving artists are clipped to the axes: what lies outside, as the world's legend,
        # is never drawn over)
        self._foreground = [a for a in ax.get_children()
                            if a.get_zorder() > self.lowest and a.get_visible()
                            and a not in moving and a is not ax.patch and a is not ax.title
                            and a not in (ax.xaxis, ax.yaxis, ax._left_title, ax._right_title)
                            and a.get_window_extent(renderer).overlaps(ax.bbox)]
        self.canvas.draw()  # (a whole draw places the title, which a blit only draws)
        where = ax.title.get_position()
        hidden = [*self._foreground, *moving, ax.title]
        shown = [a.get_visible() for a in hidden]
        for a in hidden:
            a.set_visible(False)
        self.canvas.draw()
        for a, visible in zip(hidden, shown):
            a.set_visible(visible)
        ax.title.set_position(where)  # (a draw with the title hidden moved it off the figure)
        self._background = self.canvas.copy_from_bbox(self.figure.bbox)

    def blit(self, moving) -> bytes:
        """The kept background with ``moving``, the static artists above them and the title drawn
        over it, as PNG bytes (the same pixels as ``canvas.draw()``)."""
        self.canvas.restore_region(self._background)
        for artist in sorted([*self._foreground, *moving], key=lambda a: a.get_zorder()):
            self.ax.draw_artist(artist)
        if self.ax.title.get_text():
            self.ax.draw_artist(self.ax.title)
        return png(self.canvas)

    def whole(self) -> bytes:
        """The figure as it stands drawn whole, as PNG bytes (what ``blit`` must equal)."""
        self.canvas.draw()
        return png(self.canvas)


class LiveWorld(Blitted):
    """The world view of Fig. 2b, one frame after another."""

    def __init__(self, figsize=(5.4, 7.0), dpi=90):
        super().__init__(figsize, dpi)
        self._key = None  # what the background shows
        self._moving = []

    def png(self, frame: WorldFrame, perception: bool = False) -> bytes:
        """The frame drawn over the kept background, as PNG bytes."""
        for artist in self._moving:
            artist.remove()
        self._moving = []
        key = (frame.floor, frame.removed, frame.failed_legend)
        if key != self._key:  # (a new model, or its first failure)
            self.ax.clear()
            draw_static(frame, self.ax)
            self.ax.set_title(frame.title(), fontsize=9)  # (the layout leaves room for it)
            self.figure.tight_layout()
            self.capture()
            self._key = key
        self._moving = draw_moving(frame, self.ax, perception=perception)
        self.ax.title.set_text(frame.title())
        return self.blit(self._moving)

    def full_png(self, frame: WorldFrame, perception: bool = False) -> bytes:
        """The same frame drawn whole (what ``png`` saves time on; for tests)."""
        self.png(frame, perception)
        return self.whole()


#: the value axis's tops: the smallest that holds every value is used
LADDER = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)


def axis_top(value: float, ladder=LADDER) -> float:
    """The smallest round value >= ``value``: 0.01, 0.02, 0.05, 0.1, ..., 1, 2, 5, 10, ..."""
    scale = 1.0
    while True:
        for top in ladder:
            if value <= top * scale:
                return top * scale
        scale *= 10


class LiveSeries(Blitted):
    """Model variables (name -> colour) against simulated time, one frame after another."""

    def __init__(self, measures: dict[str, str], xlabel="simulated time (s)", start=60.0,
                 figsize=(6.4, 3.9), dpi=90):  # (576 x 351 px: a plot's card holds it whole)
        super().__init__(figsize, dpi)
        self.measures = measures
        self.ax.set_xlabel(xlabel)
        self.lines = {name: self.ax.plot([], [], label=name, color=colour)[0]
                      for name, colour in measures.items()}
        # above the axes, where no line goes (one inside would be drawn again for each frame)
        self.ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=min(3, len(measures)),
                       fontsize=8, frameon=False)
        self.figure.tight_layout()
        self.start = start
        self._limits = None

    def limits(self, t: np.ndarray, values: dict[str, np.ndarray], top=None) -> tuple:
        """(x end, y top): the time axis doubles from ``start`` until it holds ``t``; the value
        axis is ``top`` if given, else the ladder's value above the largest value."""
        end = self.start
        last = float(t[-1]) if len(t) else 0.0
        while last > end:
            end *= 2
        if top is None:
            top = axis_top(max([float(np.max(v)) for v in values.values() if len(v)] + [0.0]))
        return end, top

    def png(self, t, values: dict, top=None) -> bytes:
        """The lines of ``values`` (name -> array over ``t``) as PNG bytes."""
        t = np.asarray(t, dtype=float)
        values = {name: np.asarray(values[name], dtype=float) for name in self.measures}
        limits = self.limits(t, values, top)
        for name, line in self.lines.items():
            line.set_data(t, values[name])
        if limits != self._limits:  # the run outgrew the axes: a new background
            self.ax.set_xlim(0, limits[0])
            self.ax.set_ylim(-0.03 * limits[1], 1.05 * limits[1])  # (a line at 0 stays seen)
            self.capture(list(self.lines.values()))
            self._limits = limits
        return self.blit(list(self.lines.values()))

    def full_png(self, t, values: dict, top=None) -> bytes:
        """The same frame drawn whole (for tests)."""
        self.png(t, values, top)
        return self.whole()
