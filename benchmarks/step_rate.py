"""Steps per second of FleetModel by fleet size, vectorised path against the reference path.

Run by hand or from CI as a script::

    python benchmarks/step_rate.py [--robots 4,16,34,100] [--repeats 5] [--steps 4000]
                                   [--reference-steps 1000]

Each size runs ``--repeats`` seeds on each path, alternating the two, and reports medians and the
ratio of the medians, all measured in the same run. Nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import statistics
import time

from model.fleet import FleetModel


def rate(n_robots: int, steps: int, seed: int, perception: str) -> float:
    model = FleetModel(rng=seed, n_robots=n_robots, duration=steps / 20, perception=perception)
    start = time.perf_counter()
    while model.running:
        model.step()
    return model.steps / (time.perf_counter() - start)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--robots", default="4,16,34,100")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=4000, help="steps per vectorised run")
    ap.add_argument("--reference-steps", type=int, default=1000, help="steps per reference run")
    args = ap.parse_args()
    print("| robots | vectorised steps/s | µs/step | reference steps/s | µs/step | ratio |")
    print("|---:|---:|---:|---:|---:|---:|")
    for n in (int(v) for v in args.robots.split(",")):
        fast, ref = [], []
        for seed in range(args.repeats):
            fast.append(rate(n, args.steps, seed, "vectorised"))
            ref.append(rate(n, args.reference_steps, seed, "reference"))
        f, r = statistics.median(fast), statistics.median(ref)
        print(f"| {n} | {f:,.0f} | {1e6 / f:.0f} | {r:,.0f} | {1e6 / r:.0f} | {f / r:.1f}× |",
              flush=True)


if __name__ == "__main__":
    main()
