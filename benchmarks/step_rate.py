"""Steps per second of FleetModel at several fleet sizes (median of repeated runs).

Run by hand or from CI as a script: ``python benchmarks/step_rate.py [--repeats 5] [--steps 4000]``.
Prints a markdown table. Nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import statistics
import time

from model.fleet import FleetModel


def rate(n_robots: int, steps: int, seed: int, rule: bool = True) -> float:
    model = FleetModel(rng=seed, n_robots=n_robots, corridor_rule=rule, duration=steps / 20)
    start = time.perf_counter()
    while model.running:
        model.step()
    return model.steps / (time.perf_counter() - start)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--robots", default="4,16,34")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=4000)
    args = ap.parse_args()
    print("| robots | steps/s (median) | min | max | µs/step |")
    print("|---:|---:|---:|---:|---:|")
    for n in (int(v) for v in args.robots.split(",")):
        rates = [rate(n, args.steps, seed) for seed in range(args.repeats)]
        med = statistics.median(rates)
        print(f"| {n} | {med:,.0f} | {min(rates):,.0f} | {max(rates):,.0f} | {1e6 / med:.0f} |",
              flush=True)


if __name__ == "__main__":
    main()
