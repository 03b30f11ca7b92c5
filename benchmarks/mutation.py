"""Mutation testing by hand: how many planted bugs do the fast tests catch, per module?

    python benchmarks/mutation.py                          # every group (GROUPS): all mutants
    python benchmarks/mutation.py --sample 40 --seed 1     # 40 mutants per module group, seeded
    python benchmarks/mutation.py --modules agents/forces.py agents/state.py --sample 0
    python benchmarks/mutation.py --list                   # only count the mutants

Needs mutmut 3.x (the ``dev`` extra pins mutmut==3.8.1: the script uses its internals). mutmut makes the
mutants: its own operators (``mutmut.mutation.file_mutation``: numbers, comparisons, ``and``/``or``,
arithmetic, strings, ``break``/``continue``, call arguments, ...), applied to the code inside
functions and methods, as ``mutmut run`` does. What this script does differently from ``mutmut run``:

* it writes each mutant into the source file of a copy of the tree and runs pytest on it there
  (like mutmut 2.x did), instead of mutmut 3's trampolines. The trampolines dispatch on an
  environment variable at every call, which numba cannot compile; and the rules of ``agents/`` are
  compiled into the kernels of ``model/kernels.py`` (``@compilable``), so with trampolines either
  numba is off (``NUMBA_DISABLE_JIT=1``: the model tests take ~150 s instead of ~30 s, per mutant)
  or the rules and kernels cannot be mutated at all;
* it also mutates decorated functions: mutmut 3 skips every decorated function, which here are
  exactly the ``@compilable`` rules and the ``@inline``/``@compiled`` kernels. The decorator itself is
  never mutated.

Each mutant in ``agents/`` or in a file of ``model/`` compiled into the kernels
(``model.compiling.COMPILED_IN``) changes the hash that keys the kernels' disk cache, so the
kernels compile anew for it (~7 s). A mutant is *killed* when pytest fails (``-x``: at the first
failing test), *timeout* when the run takes longer than
``--timeout-factor`` times the clean run (+30 s; an infinite loop planted by a mutant), *survived*
when every test passes. The tests run per module group are in ``TESTS`` (fast unit-level files only,
fastest first; not the browser, Dask, CLI or sweep tests).

How long: about 10-20 s per killed mutant and 25-45 s per surviving one on 2 busy cores, so the
full set (thousands of mutants: ``--list``) takes about a day, and ``--sample 14`` of four groups
about a quarter of an hour. That is why it is not in CI: run it by hand after changing rules or
tests, and read the survivors (docs/testing.md; ``--score FILE`` writes the table it shows). One
mutant runs at a time (``--jobs`` to run more in parallel).

Exit status 0 whatever the score (it is a measurement, not a gate); 2 if the clean tests fail.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: module groups and the test files run against their mutants, fastest first
GROUPS = {
    "agents": ["agents"],
    "model": ["model"],
    "analysis/metrics.py": ["analysis/metrics.py"],
    "analysis/report.py": ["analysis/report.py"],
    "sensitivity": ["batch/sensitivity.py", "analysis/sensitivity.py"],
    "beyond": ["agents/allocation.py", "model/failures.py"],  # allocation policies, failures
    "studies": ["analysis/studies"],  # fleet study's tables and answers
    # the controller of a real fleet, its camera, the state machine they share
    "controller": ["control/controller.py", "control/camera.py", "agents/machine.py"],
    "live": ["viz/live.py", "analysis/snapshot.py"],  # the app's pictures
}
_MODEL_TESTS = ["tests/test_forces.py", "tests/test_wiring.py", "tests/test_contact.py",
                "tests/test_parameters.py", "tests/test_world.py", "tests/test_fsm.py",
                "tests/test_compiled_equations.py", "tests/test_model.py", "tests/test_reference.py",
                "tests/test_tables.py", "tests/test_noise.py", "tests/test_jams.py",
                "tests/test_compliance.py",
                # (the checker on a robot that fails; the adapter refusing another Mesa)
                "tests/test_failures.py::test_a_stopped_robot_never_moves_never_engages_and_is_counted",
                "tests/test_architecture.py::test_another_mesa_release_is_refused_in_one_line"]
# (tests/test_report.py, 50 s, renders every figure: too slow to run per mutant)
_ANALYSIS_TESTS = ["tests/test_tables.py", "tests/test_findings.py", "tests/test_report_order.py"]
TESTS = {"agents": _MODEL_TESTS, "model": _MODEL_TESTS,
         "analysis/metrics.py": _ANALYSIS_TESTS, "analysis/report.py": _ANALYSIS_TESTS,
         # (the command end to end, tests/test_sensitivity.py, takes minutes: not per mutant)
         "sensitivity": ["tests/test_sensitivity_indices.py"],
         "beyond": ["tests/test_policies.py", "tests/test_failures.py"],
         # (hand-made tables first; the quick studies end to end run only for a mutant they pass)
         "studies": ["tests/test_studies.py"],
         "controller": ["tests/test_controller.py", "tests/test_fsm.py", "tests/test_failures.py"],
         # (the in-process test of draw_world; test_app.py's browser tests take minutes)
         "live": ["tests/test_live.py", "tests/test_snapshot.py",
                  "tests/test_app.py::test_draw_world_shows_a_failed_robot_in_the_failed_style"]}

IGNORE = shutil.ignore_patterns(".git", ".venv", "venv", "mutants", "__pycache__", ".pytest_cache",
                                ".hypothesis", "*.egg-info", "node_modules", "runs", "results")


@dataclass
class Mutant:
    group: str
    path: str          # relative to the tree
    line: int          # line of the mutated node in the original file
    function: str      # Class.method or function
    index: int         # n-th mutant of that file
    before: str        # the changed lines, original
    after: str         # the changed lines, mutated
    code: str = field(repr=False, default="")
    status: str = ""   # killed / survived / timeout / error
    seconds: float = 0.0
    failed_test: str = ""

    @property
    def name(self) -> str:
        return f"{self.path}:{self.line} {self.function} #{self.index}"


def _source_files(spec: str) -> list[Path]:
    p = ROOT / spec
    files = sorted(p.rglob("*.py")) if p.is_dir() else [p]
    return [f for f in files if f.name != "__init__.py" or f.stat().st_size > 100]


def make_mutants(group: str, rel: str) -> list[Mutant]:
    """Every mutant mutmut 3 would make in ``rel``, decorated functions included, each as the whole
    mutated source text."""
    import libcst as cst
    from libcst.metadata import MetadataWrapper, PositionProvider
    from mutmut.mutation import file_mutation as fm

    class Visitor(fm.MutationVisitor):
        def _skip_node_and_children(self, node):
            if isinstance(node, cst.FunctionDef) and node.decorators:
                # judge it as if undecorated: mutmut skips decorated functions because of its
                # trampolines, which are not used here. Decorator nodes stay unmutated.
                return super()._skip_node_and_children(node.with_changes(decorators=()))
            return super()._skip_node_and_children(node)

    code = (ROOT / rel).read_text()
    wrapper = MetadataWrapper(cst.parse_module(code))
    ignored = fm.get_ignored_lines(rel, code, wrapper, set())
    visitor = Visitor(fm.mutation_operators, ignored, None)
    module = wrapper.visit(visitor)
    positions = wrapper.resolve(PositionProvider)
    out = []
    for m in visitor.mutations:
        func = m.contained_by_top_level_function
        if not isinstance(func, cst.FunctionDef):
            continue  # module- and class-level code runs at import; mutmut 3 does not mutate it
        pos = positions.get(m.original_node)
        name = func.name.value
        for cls in module.body:  # methods: Class.method
            if isinstance(cls, cst.ClassDef) and isinstance(cls.body, cst.IndentedBlock) \
                    and any(s is func for s in cls.body.body):
                name = f"{cls.name.value}.{name}"
        mutant = Mutant(group, rel, pos.start.line if pos else 0, name, len(out), "", "")
        mutant._make = (module, m.original_node, m.mutated_node, code)
        out.append(mutant)
    return out


def materialize(m: Mutant) -> None:
    """The mutated source text of ``m`` and the lines it changes (done for the mutants run only)."""
    module, node, mutated, code = m._make
    m.code = module.deep_replace(node, mutated).code
    old, new = code.splitlines(), m.code.splitlines()
    i = 0
    while i < min(len(old), len(new)) and old[i] == new[i]:
        i += 1
    j = 0
    while j < min(len(old), len(new)) - i and old[-1 - j] == new[-1 - j]:
        j += 1
    m.before = " / ".join(x.strip() for x in old[i:len(old) - j])[:200]
    m.after = " / ".join(x.strip() for x in new[i:len(new) - j])[:200]


def _pytest(tree: Path, tests: list[str], timeout: float | None) -> tuple[str, float, str]:
    env = dict(os.environ, PYTHONPATH=str(tree), PYTHONDONTWRITEBYTECODE="1")
    env.pop("NUMBA_DISABLE_JIT", None)
    env.pop("NUMBA_CACHE_DIR", None)  # the kernels cache beside model/kernels.py of the copy
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "--no-header",
           "-o", "addopts=", *tests]
    t = time.perf_counter()
    try:
        r = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t, ""
    secs = time.perf_counter() - t
    if r.returncode == 0:
        return "survived", secs, ""
    failed = next((ln.split(" ", 1)[1].split(" - ")[0] for ln in r.stdout.splitlines()
                   if ln.startswith(("FAILED ", "ERROR "))), r.stdout.strip().splitlines()[-1:] or [""])
    return ("killed" if r.returncode == 1 else f"killed (exit {r.returncode})"), secs, str(failed)


def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return 0.0, 1.0
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def group_of(path: str) -> str | None:
    """The group a source file or folder belongs to: the group that names it, else the one whose
    folder holds it (None: no group)."""
    return next((g for g, dirs in GROUPS.items() if path in dirs), None) or next(
        (g for g, dirs in GROUPS.items() if any(path.startswith(d + "/") for d in dirs)), None)


def choose_files(modules: list[str]) -> dict[str, list[str]]:
    """The source files of each requested group: a group's name gives its files, a file or folder
    inside a group gives itself (a file named by a group, agents/allocation.py: "beyond", goes to
    that group before its folder's)."""
    chosen: dict[str, list[str]] = {}
    specs = [s.rstrip("/") for s in modules]
    specs = [d for s in specs for d in (GROUPS[s] if s in GROUPS else [s])]
    for spec in specs:
        group = group_of(spec)
        if group is None:
            sys.exit(f"unknown module {spec!r}; choose within {list(GROUPS)}")
        for f in _source_files(spec):
            rel = str(f.relative_to(ROOT))
            own = next((g for g, dirs in GROUPS.items() if rel in dirs), group)
            chosen.setdefault(own, [])
            if rel not in chosen[own]:
                chosen[own].append(rel)
    return chosen


def collect_mutants(chosen: dict[str, list[str]]) -> dict[str, list[Mutant]]:
    """Every mutant of the chosen files, by group, but in files mutmut's configuration
    (``[tool.mutmut]`` in pyproject.toml: do_not_mutate, do_not_mutate_patterns) leaves alone."""
    from mutmut import configuration as mcfg
    here = os.getcwd()
    os.chdir(ROOT)
    try:
        mcfg._guess_source_paths = lambda: ["model", "agents", "analysis", "batch", "control",
                                            "viz"]
        cfg = mcfg.config()
    finally:
        os.chdir(here)
    mutants: dict[str, list[Mutant]] = {}
    for group, files in chosen.items():
        mutants[group] = []
        for rel in files:
            if not cfg.should_mutate(rel):
                print(f"  {rel}: not mutated (do_not_mutate)")
                continue
            ms = make_mutants(group, rel)
            print(f"  {rel}: {len(ms)} mutants")
            mutants[group] += ms
    return mutants


def sample(mutants: dict[str, list[Mutant]], size: int, seed: int) -> list[Mutant]:
    """``size`` mutants of each group (0: all), seeded; only those that change the source."""
    rng = random.Random(seed)
    todo: list[Mutant] = []
    for ms in mutants.values():
        n = min(size, len(ms)) if size else len(ms)
        pick = sorted(rng.sample(range(len(ms)), n)) if size else range(n)
        todo += [ms[i] for i in pick]
    for m in todo:
        materialize(m)
    return [m for m in todo if m.code != m._make[3]]


def copy_trees(work: Path, jobs: int) -> list[Path]:
    """One copy of the checkout per job, each importing its own packages."""
    trees = []
    for j in range(max(1, jobs)):
        tree = work / f"tree{j}"
        shutil.copytree(ROOT, tree, ignore=IGNORE)
        trees.append(tree)
    check = subprocess.run([sys.executable, "-c", "import agents, model; print(agents.__file__)"],
                           cwd=trees[0], env=dict(os.environ, PYTHONPATH=str(trees[0])),
                           capture_output=True, text=True).stdout.strip()
    if not check.startswith(str(trees[0])):
        sys.exit(f"the copy's packages are not the ones imported ({check}); is the project installed "
                 "non-editable? Run from a source checkout.")
    return trees


def clean_runs(tree: Path, groups) -> dict[str, float] | None:
    """The seconds of each group's tests on the unmutated copy (their time sets the timeout);
    None if they fail."""
    baseline: dict[str, float] = {}
    clean: dict[str, float] = {}
    for group in groups:
        key = " ".join(TESTS[group])
        if key not in clean:
            status, secs, failed = _pytest(tree, TESTS[group], None)
            if status != "survived":
                print(f"clean tests fail for {group} ({failed}); fix them first")
                return None
            print(f"clean run of the tests for {group}: {secs:.0f} s")
            clean[key] = secs
        baseline[group] = clean[key]
    return baseline


def run_all(todo: list[Mutant], trees: list[Path], baseline: dict[str, float],
            timeout_factor: float) -> list[Mutant]:
    """Each mutant written into a free copy, its group's tests run there, the file restored."""
    free = list(trees)
    lock = threading.Lock()
    done = [0]

    def run(m: Mutant) -> Mutant:
        with lock:
            tree = free.pop()
        target = tree / m.path
        original = target.read_text()
        try:
            target.write_text(m.code)
            m.status, m.seconds, m.failed_test = _pytest(
                tree, TESTS[m.group], timeout_factor * baseline[m.group] + 30)
        finally:
            target.write_text(original)
            with lock:
                free.append(tree)
                done[0] += 1
                print(f"[{done[0]}/{len(todo)}] {m.status:9s} {m.seconds:5.1f}s  {m.name}: "
                      f"{m.before!r} -> {m.after!r}", flush=True)
        return m

    with ThreadPoolExecutor(len(trees)) as pool:
        return list(pool.map(run, todo))


#: the score table's columns (markdown), one row per group
SCORE_HEADER = ["| group | mutants | run | killed | survived | timeout | killed share | 95% interval "
                "(Wilson) |", "| --- | ---: | ---: | ---: | ---: | ---: | ---: | --- |"]


def score(mutants: dict[str, list[Mutant]], results: list[Mutant]) -> list[tuple]:
    """(group, mutants, run, killed, survived, timeout, caught, low, high) per group; a mutant
    that hangs the tests is caught too (mutmut counts it apart)."""
    rows = []
    for group, ms in mutants.items():
        rs = [m for m in results if m.group == group]
        k = sum(m.status.startswith("killed") for m in rs)
        s = sum(m.status == "survived" for m in rs)
        t = sum(m.status == "timeout" for m in rs)
        rows.append((group, len(ms), len(rs), k, s, t, k + t, *_wilson(k + t, len(rs))))
    return rows


def report(rows: list[tuple], results: list[Mutant], header: str, score_file: Path | None) -> None:
    """Print the score and the survivors; with ``score_file``, write them there as JSON (the
    markdown rows of the table and the survivors' lines, for docs/build.py)."""
    print(f"\n{header}:")
    print(f"{'group':24s} {'mutants':>8s} {'run':>5s} {'killed':>7s} {'survived':>9s} {'timeout':>8s}"
          f" {'killed share':>13s}  95% interval")
    markdown = []
    for group, n, run, k, s, t, caught, lo, hi in rows:
        share = f"{caught}/{run} = {caught / run:.0%}" if run else "-"
        print(f"{group:24s} {n:8d} {run:5d} {k:7d} {s:9d} {t:8d} {share:>13s}  {lo:.0%}-{hi:.0%}")
        markdown.append(f"| {group} | {n:,} | {run} | {k} | {s} | {t} | "
                        f"{caught / run:.0%} | {lo:.0%}–{hi:.0%} |" if run else
                        f"| {group} | {n:,} | 0 | 0 | 0 | 0 | – | – |")
    print("\nsurvivors:")
    for m in results:
        if m.status == "survived":
            print(f"  {m.name}: {m.before!r} -> {m.after!r}")
    survivors = [f"`{m.path}`, `{m.function}`: `{m.before}` → `{m.after}`" for m in results
                 if m.status == "survived"]
    if score_file:
        score_file.parent.mkdir(parents=True, exist_ok=True)  # (a fresh results folder)
        score_file.write_text(json.dumps({"header": SCORE_HEADER, "rows": markdown,
                                          "survivors": survivors}, indent=1), encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--modules", nargs="+", default=list(GROUPS),
                    help=f"groups ({', '.join(GROUPS)}) or files in them")
    ap.add_argument("--sample", type=int, default=0, help="mutants per group, seeded random sample (0: all)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=1, help="mutants run at once (each in its own copy)")
    ap.add_argument("--timeout-factor", type=float, default=3.0)
    ap.add_argument("--list", action="store_true", help="count the mutants per file and stop")
    ap.add_argument("--json", type=Path, help="write every mutant's result here")
    ap.add_argument("--score", type=Path, help="write the score's markdown rows and the survivors "
                    "here (JSON, for docs/build.py)")
    args = ap.parse_args(argv)

    try:
        import mutmut
    except ImportError:
        sys.exit("needs mutmut 3.x: pip install mutmut==3.8.1")
    version = getattr(mutmut, "__version__", "?")
    print(f"mutmut {version}; tree {ROOT}")
    mutants = collect_mutants(choose_files(args.modules))
    if args.list:
        print(f"total {sum(map(len, mutants.values()))}")
        return 0
    todo = sample(mutants, args.sample, args.seed)
    work = Path(tempfile.mkdtemp(prefix="fleet-mutation-"))
    try:
        trees = copy_trees(work, args.jobs)
        started = time.perf_counter()
        baseline = clean_runs(trees[0], mutants)
        if baseline is None:
            return 2
        results = run_all(todo, trees, baseline, args.timeout_factor)
        elapsed = time.perf_counter() - started
    finally:
        shutil.rmtree(work, ignore_errors=True)
    report(score(mutants, results), results,
           f"mutation score (mutmut {version} operators, seed {args.seed}, sample "
           f"{args.sample or 'all'} per group), {elapsed / 60:.1f} min", args.score)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps([{k: v for k, v in asdict(m).items() if k != "code"}
                                         for m in results], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
