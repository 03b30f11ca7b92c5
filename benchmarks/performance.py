"""Speed of the simulator, measured: prints the tables and writes docs/performance.md.

One command (by hand; CI runs ``--quick`` as a smoke test of the script)::

    python benchmarks/performance.py [--repeats 5] [--out docs/performance.md] [--no-reproduce]
                                     [--quick] [--against COMMIT]

* steps per second with soft footprints and under rigid contact (``contact``), 16 and 34 robots
  and the scaled world up to 10,000 robots;
* steps per second for 4, 16, 34, 100 robots in the paper's world and 100, 300, 1000 robots in the
  scaled world (``belts`` = robots / 16, the paper's 16-robot density), on the fast path (the
  compiled kernels) and the reference path, and their ratio, all in this one run;
* the allocation policies: steps per second under the paper's local rule, the greedy and the
  assignment allocator at 16 and 34 robots, and their cost against the paper's rule;
* where a step's time goes at 34 robots;
* all-pairs against grid neighbour search by fleet size (where the switch pays off);
* the peak memory of runs, and of the full ``fleet reproduce`` (its time on a clean clone is the
  README's);
* with ``--against COMMIT``, this code against that commit's (a worktree of it), the two
  alternating in one run: a step at 16 and 34 robots (a whole run, and one ``step()`` at a
  time), a whole run of 10,000 robots, where a step's time goes, ``fleet reproduce`` and a slice
  of the Morris design.

Figures are medians over ``--repeats`` seeds; the paths alternate within each repeat so that a
noisy machine affects them alike. Nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import collections
import datetime
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: the checkout measured: this one, or another one's (``--against`` runs this script there)
ROOT = Path(os.environ.get("PERFORMANCE_ROOT") or Path(__file__).resolve().parents[1])
sys.path.insert(0, str(ROOT))

from model import kernels  # noqa: E402
from model.fleet import FleetModel  # noqa: E402

WARMUP = 100  # steps before timing (items have arrived, robots are at work)

# (robots, belts, timed steps: fast, reference)
# (the paper's world holds up to 34 robots: random placement gives up at about 67 on one belt of
# the defaults' working area, 1 x 1.1 L; larger fleets are on the scaled world, 16 a belt)
FULL = [(4, 1, 4000, 1000), (16, 1, 4000, 800), (34, 1, 4000, 400), (100, 6, 2000, 150),
        (300, 19, 1000, 40), (1000, 62, 500, 10)]
QUICK = [(4, 1, 200, 50), (16, 1, 200, 50), (100, 6, 100, 10)]
CROSSOVER = [50, 100, 200, 300, 500, 1000]


# rigid contact against soft footprints (robots, belts, timed steps)
CONTACT = [(16, 1, 4000), (34, 1, 4000), (1000, 62, 300), (3000, 187, 100), (10000, 625, 40)]
CONTACT_QUICK = [(34, 1, 200), (1000, 62, 20)]

#: the paper's exact actuation: what the defaults' actuation noise is measured against, and what
#: both codes run in the comparison with another commit (``--against``), whose code may predate
#: the noise (then the same runs on both sides)
EXACT = {"motion_noise": 0.0}

#: the options beyond the paper that change how a jam can dissolve, (baseline, with it), at
#: (robots, timed steps): the defaults' actuation noise against none, the noise's own cost (the
#: same draws and turns, but too small to change what the fleet does), and compliant contact and
#: stepping aside, each on top of the defaults
OPTIONS = {"actuation noise, the defaults' (0.4 rad, 1 s) against none": (EXACT, {}),
           "actuation noise, its draws alone (1e-9 rad against none)":
               (EXACT, {"motion_noise": 1e-9}),
           "compliant contact (contact_compliance 0.25)": ({}, {"contact_compliance": 0.25}),
           "stepping aside (stall_escape 2 s)": ({}, {"stall_escape": 2.0})}
OPTIONS_SIZES, OPTIONS_QUICK = (34, 5900), (34, 200)

# allocation policies (robots, timed steps)
POLICIES = [(16, 4000), (34, 4000)]
POLICIES_QUICK = [(34, 200)]


def _model(n, belts, steps, seed, **kw):
    """A model of ``n`` robots on ``belts`` belts that runs ``steps`` steps after the warm-up, at
    the defaults but for ``kw`` (``grid``: force or forbid the grid neighbour search)."""
    grid = kw.pop("grid", None)
    m = FleetModel(rng=seed, n_robots=n, belts=belts, duration=(WARMUP + steps) / 20, **kw)
    if grid is not None:
        m.kernel = kernels.Kernel(m, grid=grid)
    return m


def rate(n, belts, steps, seed, **kw) -> float:
    """Steps per second of a run (``FleetModel.run``) after the warm-up."""
    m = _model(n, belts, steps, seed, **kw)
    for _ in range(WARMUP):
        m.step()
    start = time.perf_counter()
    m.run()
    return (m.steps - WARMUP) / (time.perf_counter() - start)


def paired(sizes, repeats, first: dict, second: dict, names: tuple[str, str]):
    """(robots, belts, median steps/s of ``first``, of ``second``) per size; ``sizes`` rows are
    (robots, belts, steps of first, steps of second); the two settings alternate within each seed
    so that a noisy machine affects them alike."""
    rows = []
    for n, belts, steps_a, steps_b in sizes:
        a, b = [], []
        for seed in range(repeats):
            a.append(rate(n, belts, steps_a, seed, **first))
            b.append(rate(n, belts, steps_b, seed, **second))
        rows.append((n, belts, statistics.median(a), statistics.median(b)))
        print(f"  {n} robots, {belts} belt(s): {names[0]} {rows[-1][2]:,.1f}, {names[1]} "
              f"{rows[-1][3]:,.1f} steps/s", flush=True)
    return rows


def step_table(sizes, repeats):
    """The fast path against the reference path, at the defaults."""
    return paired(sizes, repeats, {}, {"perception": "reference"}, ("fast", "reference"))


def contact_table(sizes, repeats):
    """Soft footprints against rigid contact on the fast path; ``sizes``: (robots, belts, steps)."""
    return paired([(n, b, s, s) for n, b, s in sizes], repeats, {"contact": "none"},
                  {"contact": "rigid"}, ("none", "rigid"))


def options_table(size, repeats):
    """{option: (median µs/step of its baseline, with the option)} at ``size`` = (robots, timed
    steps): each option and its baseline alternate within each seed (the same seeds for all)."""
    n, steps = size
    rows = {}
    for label, (baseline, option) in OPTIONS.items():
        base, mine = [], []
        for seed in range(repeats):
            base.append(1e6 / rate(n, 1, steps, seed, **baseline))
            mine.append(1e6 / rate(n, 1, steps, seed, **option))
        rows[label] = (statistics.median(base), statistics.median(mine))
        print(f"  {label}: {rows[label][0]:.1f} against {rows[label][1]:.1f} µs/step", flush=True)
    return rows


def policy_table(sizes, repeats):
    """(robots, {policy: median steps/s}) per size: the three policies alternate within each
    seed, so that a noisy machine affects them alike."""
    from agents.allocation import POLICIES as NAMES

    rows = []
    for n, steps in sizes:
        runs = {name: [] for name in NAMES}
        for seed in range(repeats):
            for name in NAMES:
                runs[name].append(rate(n, 1, steps, seed, policy=name))
        alloc = {name: statistics.median(allocator_us(n, steps, seed, name)
                                         for seed in range(repeats)) for name in NAMES[1:]}
        rows.append((n, {name: statistics.median(v) for name, v in runs.items()}, alloc))
        print(f"  {n} robots: " + ", ".join(f"{k} {v:,.1f}" for k, v in rows[-1][1].items())
              + " steps/s; allocator " + ", ".join(f"{k} {v:.1f}" for k, v in alloc.items())
              + " µs/step", flush=True)
    return rows


def allocator_us(n, steps, seed, policy) -> float:
    """µs per step spent choosing the items (``rules.allocate_free``) under a central policy."""
    from model import rules

    m = _model(n, 1, steps, seed, policy=policy)
    spent = [0.0]
    allocate = rules.allocate_free

    def timed(*args):
        t = time.perf_counter()
        allocate(*args)
        spent[0] += time.perf_counter() - t

    rules.allocate_free = timed
    try:
        m.run()
    finally:
        rules.allocate_free = allocate
    return spent[0] / m.steps * 1e6


#: the parts of a step that ``phases`` times: (label, the object that holds the call, its name)
PHASES = [
    ("quiet steps: belt, frame, order, Eq. 1-8 and Eq. 4, counts (one kernel call a stretch)",
     lambda m: m.kernel, "quiet_steps"),
    # (the one-step call of older commits, for ``--against``; this code has ``quiet_steps``)
    ("quiet step: belt, frame, order, Eq. 1-8 and Eq. 4, counts (one kernel call)",
     lambda m: m.kernel, "quiet_step"),
    ("belt: move items, arrivals, losses", lambda m: m.conveyor, "run"),
    ("perception frame (kernel)", lambda m: m.kernel, "perceive"),
    ("robot order (as shuffle_do)", lambda m: m.kernel, "awake_in_order"),
    ("motion: Eq. 1-8, Eq. 4 (kernel)", lambda m: m.kernel, "move"),
    ("confinement, carried items, crowding counts", lambda m: m, "apply_moves"),
    ("end of step: overlap count, coverage", lambda m: m.stats, "end_step"),
    ("DataCollector (every 20 steps)", lambda m: m.datacollector, "collect"),
]


def phases(n=34, steps=6000, seed=1, **kw):
    """Time per step in each phase (perf_counter around each call; adds ~1 µs per phase), at the
    defaults but for ``kw``."""
    from agents.robot import Robot

    m = FleetModel(rng=seed, n_robots=n, duration=steps / 20, **kw)
    spent = collections.Counter()
    clock = time.perf_counter

    def timed(name, fn):
        def wrapper(*a, **k):
            t = clock()
            out = fn(*a, **k)
            spent[name] += clock() - t
            return out
        return wrapper

    for label, owner, attr in PHASES:
        if hasattr(owner(m), attr):  # a phase the model does not have is left out, and said so
            setattr(owner(m), attr, timed(label, getattr(owner(m), attr)))
        else:
            print(f"  phases: the model has no {attr}, '{label}' not timed", flush=True,
                  file=sys.stderr)
    original = Robot.step
    Robot.step = timed("FSM: Robot.step of awake robots", original)
    try:
        start = clock()
        m.run()
        total = clock() - start
    finally:
        Robot.step = original
    per = {k: v / m.steps * 1e6 for k, v in spent.items()}
    per["Mesa's step machinery, the model's step body"] = total / m.steps * 1e6 - sum(per.values())
    return total / m.steps * 1e6, sorted(per.items(), key=lambda kv: -kv[1])


# -- against another checkout (``--against COMMIT``): the same measures there, side by side --------
STEP_CODE = r"""
import sys, time
sys.path.insert(0, {root!r})
from model.fleet import FleetModel
out = []
for seed in {seeds!r}:
    m = FleetModel(rng=seed, n_robots={n}, belts={belts}, duration=({warmup} + {steps}) / 20,
                   **{kw!r})
    for _ in range({warmup}):
        m.step()
    t = time.perf_counter()
    if {whole_run!r}:
        m.run()
    else:
        while m.running:
            m.step()
    out.append((time.perf_counter() - t) / {steps} * 1e6)
print(*out)
"""

#: how ``step_us`` steps a model: a whole run (``FleetModel.run``: what ``fleet run``, the
#: sweeps and the studies do), or one ``step()`` at a time (the app, a notebook's loop)
MODES = {"run": True, "step": False}


def exact(root: Path) -> dict:
    """The parameters of ``EXACT`` that ``root``'s code has (none, in code older than the
    actuation noise, which then has the paper's exact actuation anyway)."""
    text = (root / "model" / "parameters.py").read_text(encoding="utf-8")
    return {k: v for k, v in EXACT.items() if f"    {k}: " in text}


def step_us(root: Path, n: int, seeds: list[int], steps: int, mode: str = "run", belts: int = 1,
            warmup: int = WARMUP) -> list[float]:
    """µs per step of ``root``'s code at ``n`` robots on ``belts`` belts (defaults but for
    ``exact``, one process), one per seed."""
    code = STEP_CODE.format(root=str(root), seeds=seeds, n=n, belts=belts, warmup=warmup,
                            steps=steps, whole_run=MODES[mode], kw=exact(root))
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True,
                         check=True)
    return [float(v) for v in out.stdout.split()]


def against_table(other: Path, sizes, seeds: int, rounds: int, steps: int, modes=MODES,
                  belts: int = 1, warmup: int = WARMUP):
    """(robots, mode, this code's µs/step, the other's, ratio) for each size and mode of
    ``modes``: the two checkouts alternate, ``rounds`` times, each round all ``seeds``; medians
    per seed, then over seeds."""
    rows = []
    for n in sizes:
        for mode in modes:
            times = {ROOT: [[] for _ in range(seeds)], other: [[] for _ in range(seeds)]}
            for r in range(rounds):
                for root in ((ROOT, other) if r % 2 == 0 else (other, ROOT)):
                    for i, us in enumerate(step_us(root, n, list(range(1, seeds + 1)), steps,
                                                   mode, belts, warmup)):
                        times[root][i].append(us)
            mine = [statistics.median(v) for v in times[ROOT]]
            theirs = [statistics.median(v) for v in times[other]]
            ratio = statistics.median(a / b for a, b in zip(mine, theirs))
            rows.append((n, mode, statistics.median(mine), statistics.median(theirs), ratio))
            print(f"  against {n} ({mode}): {rows[-1][2]:.1f} vs {rows[-1][3]:.1f} µs, "
                  f"{ratio:.3f}", flush=True)
    return rows


def phases_of(other: Path, steps: int):
    """``phases`` measured on the other checkout's code (this script, run there), with
    ``exact``."""
    env = {**os.environ, "PERFORMANCE_ROOT": str(other)}
    out = subprocess.run([sys.executable, __file__, "--phases-json", str(steps)], env=env,
                         capture_output=True, text=True, check=True)
    total, split = json.loads(out.stdout)
    return total, [tuple(row) for row in split]


def checkout_of(commit: str, into: str) -> Path:
    """A worktree of ``commit`` (of this repository) in the folder ``into``."""
    path = Path(into) / "against"
    subprocess.run(["git", "worktree", "add", "--detach", str(path), commit], cwd=ROOT, check=True,
                   capture_output=True)
    return path


def crossover(sizes, repeats):
    rows = []
    for n in sizes:
        belts = max(1, round(n / 16))
        steps = max(100, 40000 // n)
        out = [n, belts]
        for grid in (False, True):
            out.append(statistics.median(
                rate(n, belts, steps, seed, grid=grid) for seed in range(repeats)))
        rows.append(out)
        print(f"  crossover {n}: {', '.join(f'{v:,.0f}' for v in out[2:])}", flush=True)
    return rows


PEAK = ("print([int(l.split()[1]) for l in open('/proc/self/status') if l.startswith('VmHWM')]"
        "[0] / 1024)")


def peak_rss_mb(code: str) -> float:
    """Peak resident memory (MB, VmHWM: ru_maxrss would include the forking parent's) of a fresh
    Python process running ``code``."""
    script = f"import sys; sys.path.insert(0, {str(ROOT)!r})\n{code}\n{PEAK}"
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    return float(out.stdout.split()[-1])


def _tree_rss_mb(pid: int) -> float:
    """Resident memory (MB) of a process and all its descendants now (from /proc)."""
    total, todo = 0.0, [pid]
    while todo:
        p = todo.pop()
        try:
            status = Path(f"/proc/{p}/status").read_text()
            rss = next(line for line in status.splitlines() if line.startswith("VmRSS"))
            total += int(rss.split()[1]) / 1024
            for task in Path(f"/proc/{p}/task").iterdir():
                todo += [int(c) for c in (task / "children").read_text().split()]
        except (OSError, StopIteration, ValueError):
            pass  # the process ended meanwhile
    return total


def reproduce(root: Path = ROOT, same_runs: bool = False):
    """Wall time of ``fleet reproduce`` (of the code in ``root``) in a fresh process, and the peak
    resident memory of its whole process tree (sampled every 0.2 s); ``same_runs``: with
    ``exact`` (``--set``), for the comparison with another commit."""
    cmd = [sys.executable, "-m", "cli"]
    sets = [a for k, v in exact(root).items() for a in ("--set", f"{k}={v}")] if same_runs else []
    peak = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        proc = subprocess.Popen(cmd + ["reproduce", "--out", str(Path(tmp) / "fig4"), *sets],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=root)
        while proc.poll() is None:
            peak = max(peak, _tree_rss_mb(proc.pid))
            time.sleep(0.2)
        wall = time.perf_counter() - start
        if proc.returncode:
            raise SystemExit(f"fleet reproduce failed with status {proc.returncode}")
    return wall, peak


#: a slice of the shipped Morris design (``experiments/sensitivity_morris.toml``): one trajectory
#: and two seeds instead of 10 and 3 (23 points x 2 sizes x 2 rules x 2 seeds: 184 of its 2,880
#: runs, the same kinds of run, 300-900 s), run by ``fleet sensitivity`` on both cores
MORRIS_SLICE = {"samples": "1", "seeds": "[1, 2]"}
#: parameters of the shipped design left out of the slice on both sides, because the code that
#: ``--against`` compares with predates them (``SPEED_BASELINE`` in docs/build.py)
MORRIS_LEFT_OUT = {"motion_noise"}


def morris_slice(root: Path = ROOT) -> str:
    """``MORRIS_SLICE`` of the shipped Morris design, as a design file's text for the code in
    ``root``: ``MORRIS_LEFT_OUT`` left out, ``exact`` held."""
    lines = []
    for line in (ROOT / "experiments" / "sensitivity_morris.toml").read_text().splitlines():
        if line.startswith("["):  # (the sections after the header: the ranges, the quick one)
            lines.append(line)
            continue
        key = line.split("=")[0].strip()
        if key in MORRIS_LEFT_OUT:
            continue
        in_header = not any(x.startswith("[") for x in lines)
        lines.append(f"{key} = {MORRIS_SLICE[key]}" if in_header and key in MORRIS_SLICE else line)
    held = [f"{k} = {v!r}" for k, v in exact(root).items()]  # (the same runs on both sides)
    if held:
        if "[fixed]" in lines:
            at = lines.index("[fixed]") + 1
            lines[at:at] = held
        else:
            lines += ["[fixed]", *held]
    return "\n".join(lines) + "\n"


def morris(root: Path = ROOT) -> float:
    """Wall time of ``fleet sensitivity`` (the code in ``root``) on ``morris_slice``, in a fresh
    process."""
    with tempfile.TemporaryDirectory() as tmp:
        design = Path(tmp) / "morris_slice.toml"
        design.write_text(morris_slice(root))
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "cli", "sensitivity", "--config", str(design),
                        "--out", str(Path(tmp) / "out"), "--processes", "2", "--no-progress"],
                       cwd=root, check=True, capture_output=True)
        return time.perf_counter() - start


#: what a start-up row times, in a fresh process of the code in the measured tree
STARTUP = (("`fleet params`", ["-m", "cli", "params"]),
           ("`fleet run --duration 0.05`", ["-m", "cli", "run", "--duration", "0.05"]))
#: one process's start-up split: importing the model, building one (the kernels' cache) and a step
STARTUP_SPLIT = """
import json, sys, time
t0 = time.perf_counter()
import mesa
t1 = time.perf_counter()
from model.fleet import FleetModel
t2 = time.perf_counter()
# numba's own set-up at its first compiled call in a process (its typing and target registries),
# which the first kernel a model calls would otherwise pay
from numba.core.registry import cpu_target
cpu_target.target_context.refresh()
t3 = time.perf_counter()
m = FleetModel(rng=1)
t4 = time.perf_counter()
m.step()
t5 = time.perf_counter()
heavy = sorted({name.split(".")[0] for name in sys.modules} & set(sys.argv[1:]))
print(json.dumps({"mesa": t1 - t0, "model": t2 - t1, "numba": t3 - t2, "build": t4 - t3,
                  "step": t5 - t4, "loaded": heavy}))
"""


def startup(root: Path = ROOT, repeats: int = 5) -> dict:
    """Median whole-process wall times of the ``STARTUP`` commands of the code in ``root``, and
    the median split of one process's start-up (``STARTUP_SPLIT``), each repeated ``repeats``
    times after one warm-up run (the kernels' cache filled)."""
    def wall(cmd) -> float:
        start = time.perf_counter()
        subprocess.run([sys.executable, *cmd], cwd=root, capture_output=True, check=True)
        return time.perf_counter() - start

    out = {}
    for name, cmd in STARTUP:
        wall(cmd)
        out[name] = statistics.median(wall(cmd) for _ in range(repeats))
    splits = [json.loads(subprocess.run([sys.executable, "-c", STARTUP_SPLIT, *HEAVY], cwd=root,
                                        check=True, capture_output=True, text=True).stdout)
              for _ in range(repeats)]
    out["split"] = {k: statistics.median(s[k] for s in splits)
                    for k in ("mesa", "model", "numba", "build", "step")}
    out["loaded"] = splits[0]["loaded"]
    # which heavy packages `fleet params` imports (Python's own account, -X importtime)
    log = subprocess.run([sys.executable, "-X", "importtime", "-m", "cli", "params"], cwd=root,
                         check=True, capture_output=True, text=True).stderr
    imported = {line.split("|")[-1].strip().split(".")[0] for line in log.splitlines() if "|" in line}
    out["params_loaded"] = sorted(imported & set(HEAVY))
    return out


#: the packages whose import costs a command a noticeable part of a second
HEAVY = ("solara", "SALib", "dask", "distributed", "matplotlib", "seaborn", "scipy", "pandas",
         "networkx", "numba")


def _fmt(v, digits=0):
    return "–" if v != v else f"{v:,.{digits}f}"


def measure(args) -> dict:
    """Every table's figures, in one run (``--quick``: a few short runs)."""
    quick = args.quick
    repeats = 1 if quick else args.repeats
    out = {}
    print("steps per second ...", flush=True)
    out["table"] = step_table(QUICK if quick else FULL, repeats)
    print("contact ...", flush=True)
    out["contact"] = contact_table(CONTACT_QUICK if quick else CONTACT, repeats)
    print("options beyond the paper ...", flush=True)
    out["options"] = options_table(OPTIONS_QUICK if quick else OPTIONS_SIZES, repeats)
    print("policies ...", flush=True)
    out["policies"] = policy_table(POLICIES_QUICK if quick else POLICIES, repeats)
    print("phases ...", flush=True)
    out["total"], out["split"] = phases(steps=400 if quick else 6000)
    print("crossover ...", flush=True)
    out["cross"] = crossover([50, 300] if quick else CROSSOVER, 1 if quick else 3)
    print("memory ...", flush=True)
    out["secs_1000"] = 5 if quick else 60
    out["mem"] = (peak_rss_mb("import model.fleet"),
                  peak_rss_mb("from model.fleet import FleetModel\n"
                              "FleetModel(rng=1, n_robots=16, duration=600).run()"),
                  peak_rss_mb("from model.fleet import FleetModel\n"
                              f"FleetModel(rng=1, n_robots=1000, belts=62, duration="
                              f"{out['secs_1000']}).run()"))
    print("start-up ...", flush=True)
    out["startup"] = startup(repeats=2 if quick else 5)
    out["repro"] = None
    if not (quick or args.no_reproduce):
        print("fleet reproduce ...", flush=True)
        out["repro"] = reproduce()
    out["against"] = None
    if args.against:
        print(f"against {args.against} ...", flush=True)
        with tempfile.TemporaryDirectory() as tmp:
            other = checkout_of(args.against, tmp)
            try:
                out["against"] = against(args, other)
            finally:
                subprocess.run(["git", "worktree", "remove", "--force", str(other)], cwd=ROOT,
                               capture_output=True)
    return out


def against(args, other: Path) -> dict:
    """This code against ``other``'s: steps at 16 and 34 robots, where a step's time goes, and
    ``fleet reproduce`` (each timed in turn, this code's first)."""
    quick = args.quick
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, cwd=other).stdout.strip()
    steps = 300 if quick else 3000
    r = {"commit": commit,
         "steps": against_table(other, AGAINST_SIZES, 2 if quick else 7, 1 if quick else 3, steps),
         "phases": phases_of(other, 400 if quick else 6000),
         "phases_now": phases(steps=400 if quick else 6000, **exact(ROOT)), "repro": None}
    print("  10,000 robots ...", flush=True)
    big = r["big"] = BIG_QUICK if quick else BIG
    r["steps"] += against_table(other, [big["robots"]], big["seeds"], big["rounds"], big["steps"],
                                modes=["run"], belts=big["belts"], warmup=big["warmup"])
    r["morris"] = None
    if not (quick or args.no_reproduce):
        mine, theirs = reproduce(ROOT, same_runs=True)[0], reproduce(other, same_runs=True)[0]
        r["repro"] = (mine, theirs)
        print("  the Morris slice ...", flush=True)
        r["morris"] = (morris(ROOT), morris(other))
    return r


#: the fleet sizes of the side-by-side table (``--against``), and its large scaled world
#: (robots, belts: 16 a belt), a whole run only
AGAINST_SIZES = (16, 34)
BIG = {"robots": 10000, "belts": 625, "seeds": 3, "rounds": 2, "warmup": 10, "steps": 40}
BIG_QUICK = {**BIG, "seeds": 1, "rounds": 1, "warmup": 2, "steps": 3}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=str(ROOT / "docs" / "performance.md"))
    ap.add_argument("--no-reproduce", action="store_true", help="skip `fleet reproduce`")
    ap.add_argument("--quick", action="store_true", help="a few short runs (a smoke test)")
    ap.add_argument("--against", metavar="COMMIT",
                    help="also measure that commit's code (a worktree of it), side by side")
    ap.add_argument("--phases-json", type=int, metavar="STEPS", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.phases_json:  # (``--against``: this script run on the other checkout's code)
        print(json.dumps(phases(steps=args.phases_json, **exact(ROOT))))
        return
    started = time.perf_counter()
    results = measure(args)
    text = render(args, results, time.perf_counter() - started)
    Path(args.out).write_text(text, encoding="utf-8")
    print(text)
    print(f"written to {args.out}")


def render(args, r: dict, elapsed: float) -> str:
    """docs/performance.md: every section, each from this run's figures."""
    sections = [header(args, elapsed), steps_section(r["table"]), contact_section(r["contact"]),
                options_section(r["options"], OPTIONS_QUICK if args.quick else OPTIONS_SIZES),
                policies_section(r["policies"]), phases_section(r["total"], r["split"]),
                crossover_section(r["cross"], 1 if args.quick else 3),
                startup_section(r["startup"], 2 if args.quick else 5),
                memory_section(r["mem"], r["secs_1000"], r["repro"]), CONTROLLER]
    if r["against"]:
        sections.insert(1, against_section(args, r["against"], *r["against"]["phases_now"]))
    return "\n\n".join(s.strip("\n") for s in sections) + "\n"


def header(args, elapsed: float) -> str:
    import mesa
    import numpy
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=ROOT).stdout.strip() or "unknown"
    info = Path("/proc/cpuinfo")
    cpu = next((line.split(":", 1)[1].strip() for line in info.read_text().splitlines()
                if line.startswith("model name")), platform.processor()) if info.exists() \
        else platform.processor()
    versions = (f"Python {platform.python_version()}, numpy {numpy.__version__}, mesa {mesa.__version__}, "
                f"numba {kernels.numba.__version__ if kernels.numba else 'not installed'}")
    flags = " --quick" if args.quick else f" --repeats {args.repeats}"
    flags += " --no-reproduce" if args.no_reproduce and not args.quick else ""
    return "\n".join([
        "# Performance", "",
        f"Written by `python benchmarks/performance.py{flags}` on {datetime.date.today()} (commit "
        f"{commit}, {os.cpu_count()} cores, {cpu}; {versions}; {elapsed / 60:.1f} min); every "
        "section below comes from that one run (`python docs/build.py --only performance`). "
        f"Medians of {1 if args.quick else args.repeats} seeds per row, the settings compared "
        f"alternating within each seed, timed after a {WARMUP}-step warm-up. The machine is noisy: "
        "compare figures of one run."])


def steps_section(table) -> str:
    L = ["## Steps per second: fast path and reference path", "",
         "The **fast path** is `perception=\"vectorised\"`: the compiled kernels of `model/kernels.py` "
         "(numba) ask each question once per step for the whole fleet; the **reference** path "
         "(`perception=\"reference\"`) is the plain Mesa way, each robot asking the continuous space "
         "for its neighbours (`get_neighbors_in_radius`) and summing its own forces in Python. Both "
         "call the same functions of `agents/` for every equation and guard and give the same run bit "
         "for bit (`tests/test_reference.py`). Paper world: one belt (Fig. 2a, at most 288 robots); "
         "scaled world: `belts` copies of it side by side with 16 robots per belt.", "",
         "| robots | world | fast steps/s | µs/step | µs per robot-step | reference steps/s "
         "| fast / reference |",
         "|---:|---|---:|---:|---:|---:|---:|"]
    for n, belts, f, ref in table:
        world = "paper (1 belt)" if belts == 1 else f"scaled ({belts} belts)"
        L.append(f"| {n} | {world} | {_fmt(f)} | {_fmt(1e6 / f, 1)} | {_fmt(1e6 / f / n, 2)} | "
                 f"{_fmt(ref)} | {_fmt(f / ref, 1)}× |")
    by = {(n, b): f for n, b, f, _ in table}
    if (100, 6) in by and (1000, 62) in by:
        growth = (1e6 / by[(1000, 62)] / 1000) / (1e6 / by[(100, 6)] / 100)
        L += ["", f"Per-robot cost in the scaled world grows by {growth:.2f}× from 100 to 1000 robots "
              f"({1e6 / by[(100, 6)] / 100:.2f} → {1e6 / by[(1000, 62)] / 1000:.2f} µs per robot-step); "
              f"1000 robots run {by[(1000, 62)]:,.0f} steps/s, "
              f"{by[(1000, 62)] / 20:.0f}× real time at 20 steps per simulated second."]
    return "\n".join(L)


def contact_section(contact) -> str:
    L = ["## Rigid contact against soft footprints", "",
         "`contact=\"rigid\"` adds, for every robot, the limits its neighbours within reach and "
         "the walls of its region set, and the nearest feasible displacement (`agents/forces.py`, "
         "compiled into the same `move` kernel). Steps per second of the fast path, both settings "
         "alternating within each seed; scaled world from 1000 robots (16 per belt). Under rigid "
         "contact at the defaults the fleet may jam, so a step's work differs too: this is the "
         "cost of the model as it runs, not of the projection alone.", "",
         "| robots | belts | none steps/s | rigid steps/s | rigid / none | rigid × real time |",
         "|---:|---:|---:|---:|---:|---:|"]
    L += [f"| {n} | {b} | {_fmt(a, 1)} | {_fmt(r, 1)} | {r / a:.2f} | {r / 20:.1f}× |"
          for n, b, a, r in contact]
    return "\n".join(L)


def options_section(options, size) -> str:
    n, steps = size
    L = ["## Options beyond the paper", "",
         f"What each way a jam can dissolve costs a step at {n} robots (`docs/model.md`): whole "
         f"runs of {(WARMUP + steps) / 20:.0f} simulated s, timed after the warm-up, the option and "
         "its baseline alternating within each seed. The defaults' actuation noise is measured "
         "against none (`motion_noise = 0`, the paper's exact actuation), once as it is and once "
         "at 1e-9 rad, which draws and turns the same but changes nothing the fleet does: the "
         "cost of the noise itself. Compliant contact and stepping aside are measured on top of "
         "the defaults. An option changes what the fleet does too (fewer robots stalled, jams "
         "that part), so this is the cost of the model as it runs.", "",
         "| option | baseline µs/step | with it µs/step | with it / baseline |",
         "|---|---:|---:|---:|"]
    L += [f"| {label} | {a:.1f} | {b:.1f} | {b / a:.2f}× |" for label, (a, b) in options.items()]
    return "\n".join(L)


def policies_section(policies) -> str:
    L = ["## Allocation policies", "",
         "`policy=\"paper\"` is the local rule of §2.2; `greedy` and `assignment` are the central "
         "allocators of `agents/allocation.py`: each step the intercept times of every free robot "
         "for every free item (one compiled call), then the greedy matching (compiled) or "
         "`scipy.optimize.linear_sum_assignment`. Fast path, paper world; the three policies "
         "alternate within each seed. A policy also changes what the fleet does (how many robots "
         "are engaged, carrying, jammed), so this is the cost of the model as it runs.", "",
         "| robots | paper steps/s | greedy steps/s | assignment steps/s | greedy cost / paper's "
         "| assignment cost / paper's | greedy allocator µs/step | assignment allocator µs/step |",
         "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    L += [f"| {n} | {_fmt(r['paper'], 1)} | {_fmt(r['greedy'], 1)} | {_fmt(r['assignment'], 1)} | "
          f"{r['paper'] / r['greedy']:.2f}× | {r['paper'] / r['assignment']:.2f}× | "
          f"{a['greedy']:.1f} | {a['assignment']:.1f} |" for n, r, a in policies]
    L += ["", "The allocator's own time (a timer around `rules.allocate_free`, the same seeds) is "
          "what a central policy adds to a step; the rest of the difference is the fleet doing "
          "other things."]
    return "\n".join(L)


def against_section(args, a: dict, total, split) -> str:
    L = [f"## Against commit {a['commit']}", "",
         f"`--against {args.against}`: the same measures on that commit's code (a worktree of it), "
         "the two alternating in one run; each row the median over the seeds of each seed's "
         "median over the rounds. Defaults but for the paper's exact actuation "
         "(`motion_noise = 0`, where the code has the parameter), so that both codes run the same "
         "runs; one process, the fast path.", "",
         "Two ways to step: a whole run (`FleetModel.run`, what `fleet run`, the sweeps and the "
         "studies do; quiet steps run ahead between the records) and one `step()` at a time "
         "(the app, a notebook's loop).", "",
         "| robots | stepped | this code µs/step | its µs/step | this / it |",
         "|---:|---|---:|---:|---:|"]
    L += [f"| {n:,} | {'a whole run' if mode == 'run' else 'one step() at a time'} | {mine:,.1f} | "
          f"{theirs:,.1f} | {ratio:.2f}× |" for n, mode, mine, theirs, ratio in a["steps"]]
    big = a.get("big")
    if big:
        _, _, mine, theirs, _ = next(row for row in a["steps"] if row[0] == big["robots"])
        L += ["", f"{big['robots']:,} robots are the scaled world of {big['belts']} belts "
              f"({big['robots'] // big['belts']} a belt), a whole run only: {big['warmup']} steps "
              f"of warm-up, {big['steps']} timed, {big['seeds']} seeds, {big['rounds']} rounds; "
              f"{1e6 / mine:.0f} steps/s against {1e6 / theirs:.0f} ({theirs / mine:.2f}× the "
              "steps per second)."]
    if a["repro"]:
        mine, theirs = a["repro"]
        L += ["", f"`fleet reproduce` (the whole command): {mine:.0f} s against {theirs:.0f} s "
              f"({mine / theirs:.2f}×)."]
    if a.get("morris"):
        mine, theirs = a["morris"]
        L += ["", f"The Morris design (`fleet sensitivity`, both cores) on a slice of the shipped "
              f"one, one trajectory and two seeds, without its actuation noise (184 of its 2,880 runs, "
              f"300-900 s each): "
              f"{mine:.0f} s against {theirs:.0f} s ({mine / theirs:.2f}×)."]
    theirs_total, theirs_split = a["phases"]
    before = dict(theirs_split)
    L += ["", f"Where a step's time goes at 34 robots (`phases()`, below): {total:.1f} µs now, "
          f"{theirs_total:.1f} µs there.", "", "| phase | now µs/step | there µs/step |",
          "|---|---:|---:|"]
    names = [name for name, _ in split] + [name for name, _ in theirs_split
                                           if name not in dict(split)]
    now = dict(split)
    L += [f"| {name} | {_fmt(now.get(name, float('nan')), 1)} | "
          f"{_fmt(before.get(name, float('nan')), 1)} |" for name in names]
    return "\n".join(L)


def phases_section(total, split) -> str:
    L = ["## Where a step's time goes (fast path, 34 robots, paper world)", "",
         f"{total:.1f} µs per step in all (`phases()` in the script: a timer around each phase, "
         "which adds about 1 µs per phase).", "", "| phase | µs per step |", "|---|---:|"]
    L += [f"| {name} | {us:.1f} |" for name, us in split]
    return "\n".join(L) + "\n\n" + FAST


#: why the fast path is fast (not measured by this run; each was measured when it was made)
FAST = """What makes it fast:

* most steps are compiled whole (`kernels.quiet_step`): a step in which no item arrives or is
  lost, no robot fails and no robot makes a transition (`agents.state.makes_transition`, from the
  same guards the state machine calls) runs the belt, the vision frame, the order's random words,
  Eq. 1-8 and Eq. 4, the carried items and the counts in the kernel, and leaves out every robot's
  `step`, which would do nothing; any other step is Python's, as before (`tests/test_reference.py`
  compares the two step by step);
* a whole run goes through each stretch of quiet steps in one call (`kernels.quiet_steps`, from
  `FleetModel.run` and in the sweeps' models: `run_ahead`): up to the next step that records,
  measures coverage or is due an arrival, a failure or a repair, so the kernel call's price (its
  forty-odd arguments) and Mesa's step are paid once a stretch, not once a step; Mesa's counts
  follow through the adapter (`lean_step`'s `ahead`, `count_steps_to`), and the run is the same
  as stepping one step at a time (`tests/test_reference.py`);
* the `DataCollector` collects its numbers without Mesa's deep copy of each (`mesa_adapter.collect`);
* Mesa's step without a new event object each step (`mesa_adapter.lean_step`: the same times,
  steps and events as `Model.step`);
* a robot farther than every interaction radius is passed over on its squared distance, without a
  square root (`forces.beyond`, exact at the cutoff), in the neighbour sum, the walls and the pairs;
* one compiled call per phase instead of many small numpy calls (numpy's per-call overhead of 1-2 µs
  on small arrays would dominate), and the quiet step's arguments kept from step to step;
* the rules are compiled into the kernels from `agents/` (numba's `register_jitable`), not called:
  a kernel is one loop over the fleet with no call per robot or pair;
* `move` and the robot order write into arrays the kernel object keeps instead of returning new
  ones: numba hands each returned array to Python through a Python call (`docs/instructions.md`);
* the robots' random order is exactly the permutation Mesa's `shuffle_do` draws from `model.random`
  (same 32-bit words, same rejection sampling), computed in the kernel from words drawn in blocks,
  so the runs are those of `shuffle_do`, bit for bit;
* the perception frame lists each robot's engageable items per belt (sparse), not a robots × items
  matrix; distances are measured when a robot asks.

What remains: Eq. 1-8 for every robot (`move`, most of a quiet step), the steps Python decides
(arrivals, transitions, failures), and, stepping one `step()` at a time, the kernel call itself
(gathering and passing some forty arguments, about 8 µs here) and Mesa's step every step."""


def crossover_section(cross, repeats: int) -> str:
    L = ["## Neighbour search: all pairs against a grid", "",
         f"Scaled world, 16 robots per belt; steps/s (medians of {repeats}). The grid is uniform, "
         "its cells as wide as the largest interaction radius; neighbours are visited in ascending "
         "robot order either way, so the results are the same bits.", "",
         "| robots | belts | all pairs | grid |", "|---:|---:|---:|---:|"]
    L += [f"| {r[0]} | {r[1]} | " + " | ".join(_fmt(v) for v in r[2:]) + " |" for r in cross]
    L += ["", f"The model switches to the grid from `model.kernels.GRID_FROM` = {kernels.GRID_FROM} "
          "robots, near where the grid starts to win in this table."]
    return "\n".join(L)


def startup_section(st: dict, repeats: int) -> str:
    split = st["split"]
    L = ["## Start-up", "",
         f"Whole processes of this checkout's code (`python -m cli ...`), the median of {repeats} after "
         "one warm-up run (the kernels' cache filled):", "",
         "| command | wall s |", "|---|---:|"]
    L += [f"| {name} | {st[name]:.2f} |" for name, _ in STARTUP]
    L += ["", "One process's start-up, split (median of the same number of processes):", "",
          "| part | s |", "|---|---:|",
          f"| `import mesa` (Mesa 3.5's package imports its discrete spaces, scipy, networkx, pandas) "
          f"| {split['mesa']:.2f} |",
          f"| then `import model.fleet` (numba, the kernels' module) | {split['model']:.2f} |",
          f"| then numba's own set-up at its first compiled call (its typing and target "
          f"registries, once a process, whichever compiled function is called first) "
          f"| {split['numba']:.2f} |",
          f"| then building a model at the defaults (its kernels loaded from numba's cache) "
          f"| {split['build']:.3f} |",
          f"| its first step | {split['step']:.3f} |", "",
          f"Of the heavy packages ({', '.join(HEAVY)}), that process had loaded "
          f"{', '.join(st['loaded']) or 'none'}, and not "
          f"{', '.join(sorted(set(HEAVY) - set(st['loaded'])))}; "
          f"`fleet params` imports {', '.join(st['params_loaded']) or 'none of them'}."]
    return "\n".join(L)


def memory_section(mem, secs_1000, repro) -> str:
    L = ["## Peak memory", "", "Peak resident set (VmHWM) of a fresh Python process:", "",
         "| what | peak MB |", "|---|---:|",
         f"| importing the model (Python, numpy, scipy, Mesa, numba) | {mem[0]:.0f} |",
         f"| one 600 s run, 16 robots | {mem[1]:.0f} |",
         f"| one {secs_1000} s run, 1000 robots on 62 belts | {mem[2]:.0f} |"]
    if repro is not None:
        L += [f"| `fleet reproduce`, all its processes together (sampled) | {repro[1]:.0f} |", "",
              "How long `fleet reproduce` takes on a clean clone of this machine is in the README "
              "(\"Two commands on a fresh machine\")."]
    return "\n".join(L)


CONTROLLER = """## The controller and the closed loop

The controller's tick, the bridge's answer per frame, what `fleet control` sustains and what the
closed loop costs against `fleet run` are measured by `python benchmarks/controller.py`:
`docs/controller.md`, "Speed"."""


if __name__ == "__main__":
    main()
