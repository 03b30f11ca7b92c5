"""Memory of a long run: one hour of simulated time at 34 robots, sampled every 5 simulated minutes.

    python benchmarks/memory_long_run.py [--robots 34] [--minutes 60]

Two runs: the default recording (the DataCollector keeps one row per simulated second, which is
data asked for) and recording only at the end (``record_every`` = the whole run). Python heap
(tracemalloc) and resident memory (VmRSS) per sample; growth after the first sample, and how much
of it the DataCollector holds. Nothing here asserts anything.
"""

from __future__ import annotations

import argparse
import sys
import tracemalloc
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from model.fleet import FleetModel  # noqa: E402
from viz.memory import rss_mb  # noqa: E402


def run(robots: int, minutes: int, record_every: int | None):
    steps = minutes * 60 * 20
    kw = {} if record_every is None else {"record_every": record_every}
    model = FleetModel(rng=1, n_robots=robots, duration=minutes * 60, **kw)
    model.step()  # compile / warm the kernels before the first sample
    tracemalloc.start(8)  # (frames enough to see an allocation made on behalf of the collector)
    rows, first, last = [], None, None
    every = 5 * 60 * 20
    while model.running:
        model.step()
        if model.steps % every == 0 or not model.running:
            snap = tracemalloc.take_snapshot()
            heap = sum(s.size for s in snap.statistics("filename"))
            collected = sum(s.size for s in snap.statistics("traceback")
                            if any(_collecting(f.filename) for f in s.traceback))
            rows.append((model.steps / 20 / 60, heap / 1024, collected / 1024, rss_mb(),
                         len(model.datacollector.model_vars["time_s"])))
            first = first or snap
            last = snap
    tracemalloc.stop()
    growth = sum(s.size_diff for s in last.compare_to(first, "filename")) / 1024
    return rows, growth, steps


def _collecting(filename: str) -> bool:
    """Whether a frame is the DataCollector's: Mesa's datacollection.py, or the adapter's
    ``collect`` (model/mesa_adapter.py), which fills the same tables."""
    return "datacollection" in filename or filename.endswith("mesa_adapter.py")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--robots", type=int, default=34)
    ap.add_argument("--minutes", type=int, default=60)
    args = ap.parse_args()
    for label, record_every in (("default recording (1 row per simulated s)", None),
                                ("recording only at the end", args.minutes * 60 * 20)):
        rows, growth, steps = run(args.robots, args.minutes, record_every)
        print(f"\n{args.robots} robots, {args.minutes} simulated min ({steps:,} steps), {label}")
        print("| sim min | Python heap KB | of it made by the DataCollector, KB | RSS MB | rows |")
        print("|---:|---:|---:|---:|---:|")
        for t, heap, coll, rss, n in rows:
            print(f"| {t:.0f} | {heap:,.0f} | {coll:,.0f} | {rss:.1f} | {n:,} |")
        span = rows[-1][0] - rows[0][0]
        print(f"heap growth from minute {rows[0][0]:.0f} to {rows[-1][0]:.0f}: {growth:,.0f} KB "
              f"({growth / span:,.1f} KB per simulated minute); made by the DataCollector "
              f"{rows[-1][2] - rows[0][2]:,.0f} KB of it")


if __name__ == "__main__":
    main()
