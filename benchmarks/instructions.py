"""Instructions per kernel call and per step, counted by valgrind's callgrind (run by hand).

Seconds on a shared machine vary by tens of percent from one minute to the next; instruction
counts do not (the same code, inputs and environment give the same count). This script counts
them for this checkout and, with ``--against REV``, for another commit checked out beside it
(``git worktree``), the two under valgrind side by side, and prints the table and the ratios::

    python benchmarks/instructions.py [--against REV] [--robots 34] [--belts 1] [--calls 1000]
                                      [--out FILE.md]

Each count is for the fleet state after 400 steps of seed 1 (the same state on every commit that
gives the same run), per call of each whole-fleet kernel and per ``FleetModel.step``
(``docs/build.py`` puts the tables of this checkout into docs/instructions.md). The counts
include a small fixed cost of switching the counter on and off (a subprocess call), spread over
``--calls``. Needs ``valgrind`` (Debian's package).
"""

from __future__ import annotations

import argparse
import datetime
import os
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# run inside valgrind with the counter off; it switches the counter on around each measured loop
PROBE = r'''
import os, subprocess, sys
import numpy as np
from model.fleet import FleetModel
n, belts, calls = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
m = FleetModel(rng=1, n_robots=n, belts=belts, duration=1000)
for _ in range(400):
    m.step()
k = m.kernel
P = m.space.agent_positions[:n].copy()
items = m.belt
item_xy = m.space.agent_positions[n:n + len(items)].copy()
item_belt = np.array([it.belt for it in items], dtype=np.int64)
awake = np.ones(n, dtype=bool)
pairs = (lambda: k.pairs(P)) if hasattr(k, "pairs") else (lambda: k.overlaps(P))  # (older commits)
# (the heading errors, the step and the stalls: not in older commits' move)
noise = (m.heading, m.steps, m.stall_steps) if hasattr(m, "heading") else ()
measured = [
    ("perception frame (perceive)", lambda: k.perceive(P, m.belt_codes, item_xy, item_belt,
                                                         m.r_ea, m.state_codes, m.area_codes)),
    ("robot order (awake_in_order)", lambda: k.awake_in_order(m.random, awake)),
    ("motion (move)", lambda: k.move(P, m.state_codes, m.area_codes, m.belt_codes, m.target_x,
                                     *noise)),
    ("overlap and contact count (pairs)", pairs),
    ("one whole step (FleetModel.step)", m.step),
]
for _, fn in measured:
    fn()  # compiled (or loaded from the cache) before counting
pid = str(os.getpid())
for i, (name, fn) in enumerate(measured):
    subprocess.run(["callgrind_control", "-i", "on", pid], capture_output=True)
    for _ in range(calls):
        fn()
    subprocess.run(["callgrind_control", "-d", f"call{i}", pid], capture_output=True)
    subprocess.run(["callgrind_control", "-i", "off", pid], capture_output=True)
print("\n".join(name for name, _ in measured))
'''


def count(tree: Path, robots: int, belts: int, calls: int, work: Path) -> dict[str, float]:
    """Instructions per call of each measured function, for the code in ``tree``."""
    out = work / "callgrind.out"
    probe = work / "probe.py"
    probe.write_text(PROBE)
    env = {**os.environ, "PYTHONPATH": str(tree)}
    # compile the kernels (or load them) natively first: under valgrind that takes minutes
    subprocess.run([sys.executable, str(probe), str(robots), str(belts), "1"], cwd=tree, env=env,
                   capture_output=True, check=True)
    run = subprocess.run(["valgrind", "--tool=callgrind", "--instr-atstart=no",
                          f"--callgrind-out-file={out}", sys.executable, str(probe), str(robots),
                          str(belts), str(calls)], cwd=tree, env=env, capture_output=True,
                         text=True)
    if run.returncode:
        raise SystemExit(f"valgrind failed in {tree}:\n{run.stderr[-2000:]}")
    names = run.stdout.split("\n")
    counts = {}
    for i, name in enumerate(n for n in names if n.strip()):
        total = next(line for line in Path(f"{out}.{i + 1}").read_text().splitlines()
                     if line.startswith("totals:"))
        counts[name] = int(total.split()[1]) / calls
    return counts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--against", metavar="REV", help="another commit to count beside this checkout")
    ap.add_argument("--robots", type=int, default=34)
    ap.add_argument("--belts", type=int, default=1)
    ap.add_argument("--calls", type=int, default=1000)
    ap.add_argument("--out", help="also write the table to this markdown file")
    args = ap.parse_args()
    if shutil.which("valgrind") is None:
        raise SystemExit("valgrind is not installed (apt-get install valgrind)")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        trees = {"this checkout": ROOT}
        if args.against:
            other = tmp / "other"
            subprocess.run(["git", "worktree", "add", "--detach", "-q", str(other), args.against],
                           cwd=ROOT, check=True)
            trees = {args.against: other, **trees}
        try:
            jobs = {}
            with ThreadPoolExecutor(len(trees)) as pool:  # the two counts side by side
                for label, tree in trees.items():
                    work = tmp / label.replace(" ", "_")
                    work.mkdir()
                    jobs[label] = pool.submit(count, tree, args.robots, args.belts, args.calls,
                                              work)
            results = {label: job.result() for label, job in jobs.items()}
        finally:
            if args.against:
                subprocess.run(["git", "worktree", "remove", "--force", str(tmp / "other")],
                               cwd=ROOT, check=False)
    text = table(results, args)
    print(text)
    if args.out:
        Path(args.out).write_text(text, encoding="utf-8")


def table(results: dict[str, dict[str, float]], args) -> str:
    """The counts as a markdown table, with their ratio when two trees were counted."""
    labels = list(results)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=ROOT).stdout.strip()
    lines = [f"Instructions per call, {args.robots} robots on {args.belts} belt(s), counted by "
             f"callgrind (`python benchmarks/instructions.py"
             f"{f' --against {args.against}' if args.against else ''}` on {datetime.date.today()}, "
             f"this checkout at {commit}).", "",
             "| call | " + " | ".join(labels) + (" | ratio |" if len(labels) == 2 else " |"),
             "|---|" + "---:|" * (len(labels) + (len(labels) == 2))]
    for name in results[labels[-1]]:
        values = [results[label][name] for label in labels]
        row = f"| {name} | " + " | ".join(f"{v:,.0f}" for v in values) + " |"
        if len(labels) == 2:
            row += f" {values[1] / values[0]:.3f} |"
        lines.append(row)
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
