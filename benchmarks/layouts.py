"""What a layout file costs a step, measured: prints a table (docs/layouts.md quotes it).

    python benchmarks/layouts.py [--repeats 5] [--steps 3000]

* the paper's cell from the parameters against the same cell from ``layouts/paper_upper.toml``
  at 34 robots (the same floor arrays: the step should cost the same);
* 100 robots on 7 belts (the scaled world) without obstacles against the same cells with 50
  obstacles (7 or 8 a cell, on a grid clear of the right side and of I): square pillars of
  0.08 L, discs of 0.08 L across, or triangles 0.08 L on a side (two of their sides slanted).

Whole runs (``FleetModel.run``) after a warm-up of 100 steps, the two settings alternating
within each seed; medians over the seeds. Nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from model.fleet import FleetModel  # noqa: E402
from model.layout import Cell, layout_text, paper_cells  # noqa: E402
from model.parameters import Parameters  # noqa: E402
from model.shapes import Disc, Polygon, Rect  # noqa: E402

WARMUP = 100


def us_per_step(steps: int, seed: int, **kw) -> float:
    m = FleetModel(rng=seed, duration=(WARMUP + steps) / 20, **kw)
    for _ in range(WARMUP):
        m.step()
    start = time.perf_counter()
    m.run()
    return (time.perf_counter() - start) / (m.steps - WARMUP) * 1e6


SHAPES = {
    "pillars": lambda x, y, s: Rect(x, x + s, y, y + s),
    "discs": lambda x, y, s: Disc(x + s / 2, y + s / 2, s / 2),
    "triangles": lambda x, y, s: Polygon(((x, y), (x + s, y), (x + s / 2, y + s * 0.866))),
}


def pillared(cells: list[Cell], total: int, kind: str = "pillars", side: float = 0.08
             ) -> list[Cell]:
    """``cells`` with ``total`` obstacles of one ``kind`` (``SHAPES``) spread over them, on a
    grid in each working area clear of its right side and of I."""
    out = []
    per = [total // len(cells) + (i < total % len(cells)) for i in range(len(cells))]
    for c, k in zip(cells, per, strict=True):
        w = c.working
        # (x up to 0.7 L: 0.18 L or more from I and the right side, where the corridor opens)
        spots = [(w.x0 + 0.08 + 0.18 * i, 0.08 + 0.2 * j) for j in range(5) for i in range(4)]
        blocks = tuple(SHAPES[kind](x, y, side) for x, y in spots[:k])
        assert len(blocks) == k, "not enough room for the pillars"
        out.append(Cell(**{**c.__dict__, "obstacles": blocks}))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=3000)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        plain = Path(tmp) / "scaled_7.toml"
        cells = paper_cells(Parameters(belts=7))
        plain.write_text(layout_text(cells, "scaled_7", "the scaled world of 7 belts"))
        blocked = {}
        for kind in SHAPES:
            blocked[kind] = Path(tmp) / f"scaled_7_{kind}.toml"
            blocked[kind].write_text(layout_text(pillared(cells, 50, kind), blocked[kind].stem,
                                                 f"with 50 {kind}"))
        rows = [("34 robots, the paper's cell: parameters / layouts/paper_upper.toml",
                 dict(n_robots=34), dict(n_robots=34,
                                         layout_file=str(ROOT / "layouts" / "paper_upper.toml"))),
                *((f"100 robots on 7 belts: no obstacles / 50 {kind}",
                   dict(n_robots=100, layout_file=str(plain)),
                   dict(n_robots=100, layout_file=str(path))) for kind, path in blocked.items())]
        print(f"whole runs of {args.steps} steps after {WARMUP} of warm-up, medians of "
              f"{args.repeats} seeds, alternating\n")
        print("| comparison | first µs/step | second µs/step | second / first |")
        print("|---|---:|---:|---:|")
        for _, first, second in rows:  # (the kernels compiled, or loaded, before any timing)
            us_per_step(20, 1, **first)
            us_per_step(20, 1, **second)
        for label, first, second in rows:
            a, b = [], []
            for seed in range(1, args.repeats + 1):
                a.append(us_per_step(args.steps, seed, **first))
                b.append(us_per_step(args.steps, seed, **second))
            ma, mb = statistics.median(a), statistics.median(b)
            ratio = statistics.median(y / x for x, y in zip(a, b, strict=True))
            print(f"| {label} | {ma:.1f} | {mb:.1f} | {ratio:.2f}× |", flush=True)


if __name__ == "__main__":
    main()
