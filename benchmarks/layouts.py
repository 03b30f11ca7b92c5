"""What a layout file costs a step, measured: prints a table (docs/layouts.md quotes it).

    python benchmarks/layouts.py [--repeats 5] [--steps 3000]

* the paper's cell from the parameters against the same cell from ``layouts/paper_upper.toml``
  at 34 robots (the same floor arrays: the step should cost the same);
* 100 robots on 7 belts (the scaled world) without obstacles against the same cells with 50
  pillars (7 or 8 a cell, 0.08 L square, on a grid clear of the right side and of I).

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
from model.layout import Cell, Rect, layout_text, paper_cells  # noqa: E402
from model.parameters import Parameters  # noqa: E402

WARMUP = 100


def us_per_step(steps: int, seed: int, **kw) -> float:
    m = FleetModel(rng=seed, duration=(WARMUP + steps) / 20, **kw)
    for _ in range(WARMUP):
        m.step()
    start = time.perf_counter()
    m.run()
    return (time.perf_counter() - start) / (m.steps - WARMUP) * 1e6


def pillared(cells: list[Cell], total: int, side: float = 0.08) -> list[Cell]:
    """``cells`` with ``total`` square pillars spread over them, on a grid in each working area
    clear of its right side and of I."""
    out = []
    per = [total // len(cells) + (i < total % len(cells)) for i in range(len(cells))]
    for c, k in zip(cells, per, strict=True):
        w = c.working
        # (x up to 0.7 L: 0.18 L or more from I and the right side, where the corridor opens)
        spots = [(w.x0 + 0.08 + 0.18 * i, 0.08 + 0.2 * j) for j in range(5) for i in range(4)]
        blocks = tuple(Rect(x, x + side, y, y + side) for x, y in spots[:k])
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
        pillars = Path(tmp) / "scaled_7_pillars.toml"
        with_pillars = pillared(cells, 50)
        pillars.write_text(layout_text(with_pillars, "scaled_7_pillars", "with 50 pillars"))
        rows = [("34 robots, the paper's cell: parameters / layouts/paper_upper.toml",
                 dict(n_robots=34), dict(n_robots=34,
                                         layout_file=str(ROOT / "layouts" / "paper_upper.toml"))),
                ("100 robots on 7 belts: no obstacles / 50 pillars",
                 dict(n_robots=100, layout_file=str(plain)),
                 dict(n_robots=100, layout_file=str(pillars)))]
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
