"""Regenerate the figures and tables of README.md and docs/ from the current code.

    python docs/build.py [--quick] [--only PART ...] [--out DIR] [--list]

Each part runs the commands that make its numbers, rewrites the blocks it owns in the markdown
files and copies its figures into docs/. A block is the text between two markers::

    <!-- build:NAME -->
    ...written by this script...
    <!-- /build -->

so edit the code that makes a block, never the block. ``--list`` names each part's blocks and what
it costs here (2 cores). With ``--quick`` every part runs its short version and the rewritten
README and docs go to ``results/docs-quick/`` (or ``--out``), never over the committed ones: it
checks the build, its numbers are not the docs'. Each part's results folder is made afresh under
``results/build/`` (``results/build-quick/``), so nothing is resumed from an older code's runs.
A part that fails is reported at the end (exit status 1) and the others still run.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
BLOCK = re.compile(r"(<!-- build:(?P<name>[\w-]+) -->\n)(.*?)(<!-- /build -->)", re.DOTALL)


@dataclass
class Build:
    quick: bool
    out: Path        # where README.md and docs/ are rewritten
    results: Path    # the parts' results folders

    def fresh(self, name: str) -> Path:
        """An empty results folder for one command."""
        folder = self.results / name
        shutil.rmtree(folder, ignore_errors=True)
        folder.parent.mkdir(parents=True, exist_ok=True)
        return folder

    def figure(self, source: Path, name: str) -> None:
        shutil.copyfile(source, self.out / "docs" / name)


def run(*args, env=None) -> tuple[str, float]:
    """Run ``python ARGS`` in the checkout; its stdout and wall time (s). Raises if it fails."""
    print("$ python " + " ".join(str(a) for a in args), flush=True)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, *map(str, args)], cwd=ROOT, stdout=subprocess.PIPE,
                          text=True, env={**os.environ, **(env or {})})
    if done.returncode:
        raise RuntimeError(f"exit status {done.returncode}: {' '.join(map(str, args))}")
    return done.stdout, time.perf_counter() - start


def fleet(*args) -> float:
    """Run ``fleet ARGS`` (as ``python -m cli``); its wall time."""
    return run("-m", "cli", *args, "--no-progress")[1]


def minutes(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 90 else f"{seconds // 60:.0f} min {seconds % 60:.0f} s"


def section(markdown: str, heading: str) -> str:
    """The body of the ``## heading`` section of a markdown text (to the next ``## ``)."""
    match = re.search(rf"^## {re.escape(heading)}[^\n]*\n(.*?)(?=^## |\Z)", markdown, re.M | re.S)
    if not match:
        raise RuntimeError(f"no section '## {heading}'")
    return match.group(1).strip()


def first_table(markdown: str) -> str:
    """The first markdown table of a text."""
    lines = markdown.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")), len(lines))
    return "\n".join(lines[start:end])


def cost(runs: int, seconds: float, command: str) -> str:
    return f"`{command}`: {runs:,} runs, **{minutes(seconds)}** wall on {os.cpu_count()} cores."


# -- the parts ----------------------------------------------------------------------------------
def params(b: Build) -> dict:
    """The parameter table of docs/parameters.md, from ``model.parameters``."""
    from model.parameters import Parameters

    def number(v):
        return f"{v:,.0f}".replace(",", "") if float(v).is_integer() else f"{v:g}"

    def allowed(f) -> str:
        m, kind = f.metadata, type(f.default)
        if kind is bool:
            return "true / false"
        if m["choices"]:
            return " / ".join(f"`{c}`" for c in m["choices"])
        ends = [f"{'>' if m['lo_open'] else '≥'} {number(m['lo'])}" if m["lo"] is not None else "",
                f"{'<' if m['hi_open'] else '≤'} {number(m['hi'])}" if m["hi"] is not None else ""]
        return " and ".join(e for e in ends if e) + (" (whole number)" if kind is int else "")

    rows = ["| name | default | unit | allowed | source | meaning |", "|---|---|---|---|---|---|"]
    for f in fields(Parameters):
        default = str(f.default).lower() if isinstance(f.default, bool) else f.default
        rows.append(f"| `{f.name}` | {default} | {f.metadata['unit'] or '–'} | {allowed(f)} | "
                    f"{f.metadata['source']} | {f.metadata['doc']} |")
    return {"parameters-table": "\n".join(rows)}


def reproduce(b: Build) -> dict:
    """``fleet reproduce``: Fig. 4a/4b/4c, the g_e table and the verdicts; the world picture."""
    folder = b.fresh("paper_fig4")
    fleet("reproduce", "--out", folder, *(["--quick"] if b.quick else []))  # (its time: README)
    summary = (folder / "summary.md").read_text(encoding="utf-8")
    b.figure(folder / "fig4ab.png", "fig4ab.png")
    b.figure(folder / "fig4c.png", "fig4c.png")
    world_picture(b.out / "docs" / "world.png")
    caption = next(line for line in summary.splitlines() if "Fig. 4c replays" in line)
    return {"fig4-table": (folder / "summary_table.md").read_text(encoding="utf-8").strip(),
            "fig4-findings": section(summary, "Findings of the paper"),
            "fig4c-caption": f"*{caption.lstrip('- ').rstrip('.')}.*"}


#: the paper's sweep with its own 7 replicates (seeds 1..7) and with 21 others (seeds 101..121)
PAPER_SEED_SETS = ((7, 1), (21, 101))


def on_paper_sweep(b: Build, folder: str, name: str, sets=()):
    """The paper's sweep (``experiments/paper_fig4.toml``, with ``--set`` arguments ``sets``) on
    each of ``PAPER_SEED_SETS`` into ``folder``_R: yields (seeds as text, runs, the findings, the
    findings held as text, their hold shares) per set."""
    from analysis.calibration import hold_shares
    from analysis.metrics import global_evaluation
    from analysis.report import check_findings, load_runs

    for replicates, seed in PAPER_SEED_SETS:
        out = b.fresh(f"{folder}_{replicates}")
        quick = ["--replicates", "1", "--duration", "60", "--robots", "4,16,24,30,32,34"] \
            if b.quick else ["--replicates", replicates]
        fleet("sweep", "--config", ROOT / "experiments" / "paper_fig4.toml", *sets, "--seed", seed,
              *quick, "--out", out, "--name", name)
        runs = load_runs(out)
        found = check_findings(global_evaluation(runs, by=["n_robots", "corridor_rule"]), runs)
        held = ", ".join(str(f.number) for f in found if f.holds) or "none"
        yield (f"{replicates} ({seed}..{seed + replicates - 1})", runs, found, held,
               hold_shares(runs))


def share_text(shares: dict) -> str:
    """p1 / p2 / p3 / p4 of ``hold_shares`` in per cent."""
    return " / ".join(f"{shares[f'p{k}']:.0%}" for k in range(1, 5))


def defaults_21(b: Build) -> dict:
    """The paper's sweep at the defaults with its 7 replicates (seeds 1..7, ``fleet reproduce``'s
    runs) and with 21 others (seeds 101..121), each finding's verdict and its share of bootstrap
    resamples of the replicates: do the verdicts rest on a few runs?"""
    lines = ["| replicates (seeds) | findings held | held in resamples (findings 1 / 2 / 3 / 4) | "
             "finding 3 (with the rule) | finding 4 |", "|---|---|---|---|---|"]
    for seeds, _runs, found, held, shares in on_paper_sweep(b, "paper_fig4", "paper_fig4"):
        lines.append(f"| {seeds} | {held} | {share_text(shares)} | {found[2].mark}: "
                     f"{found[2].evidence} | {found[3].mark}: {found[3].evidence} |")
    return {"fig4-findings-21": "\n".join(lines)}


def world_picture(path: Path) -> None:
    """16 robots after 150 s of ``fleet run --robots 16 --seed 1``, perception circles on."""
    import matplotlib

    matplotlib.use("Agg")
    from analysis.snapshot import save_snapshot
    from model.fleet import FleetModel

    model = FleetModel(rng=1, n_robots=16)
    for _ in range(150 * model.p.steps_per_second):
        model.step()
    save_snapshot(model, path, perception=True)


CALIBRATION = ROOT / "experiments" / "calibration"
#: the soft-footprint world the older candidates pin (the tests' HAND_WORLD)
SOFT_WORLD = dict(contact="none", k1=2.5, k4=0.15, corridor_length=0.7, corridor_opening=0.35,
                  cover_factor=1.0, r_perc_ea_mode="fixed")


def candidates() -> list[tuple[str, Path, list[str], str | None]]:
    """(name, experiment file, extra ``fleet sweep`` options, change) of every 7-replicate
    candidate; the soft world's own defaults are grasp05's file with the default grasp radius."""
    files = [p for p in sorted(CALIBRATION.glob("*.toml"))
             if not p.stem.startswith(("lhs_", "noise_", "search_"))]
    soft = ("soft_default", CALIBRATION / "grasp05.toml",
            ["--set", "grasp_radius=0.1", "--name", "cal_soft_default"], "(none)")
    return [soft] + [(p.stem, p, [], None) for p in files]


def calibration(b: Build) -> dict:
    """Every candidate file of experiments/calibration/ (7 replicates), and the three Latin
    hypercubes ranked by the findings they hold (skipped with --quick)."""
    from analysis.calibration import candidate_columns, rank
    from analysis.report import load_runs

    rows = {"contact": [], "soft": []}
    for name, path, options, change in candidates():
        fixed = tomllib.loads(path.read_text(encoding="utf-8"))["fixed"]
        # (the soft world's candidates change one of its parameters, e.g. k4: its footprints
        # and its long working area tell them)
        soft = fixed.get("contact") == "none" and fixed.get("k1") == SOFT_WORLD["k1"]
        folder = b.fresh(f"calibration/{name}")
        quick = ["--replicates", "1", "--duration", "60"] if b.quick else []
        fleet("sweep", "--config", path, "--out", folder, *options, *quick)
        change = change or describe(path, fixed)
        rows["soft" if soft else "contact"] += candidate_rows(name, change, load_runs(folder), rank)
    blocks = {f"calibration-{k}": CANDIDATE_HEADER + "\n".join(v) for k, v in rows.items()}
    lines = []
    for path in sorted(CALIBRATION.glob("lhs_*.toml")):
        if b.quick:
            lines.append(f"- `{path.name}`: skipped (--quick)")
            continue
        folder = b.fresh(f"calibration/{path.stem}")
        seconds = fleet("sweep", "--config", path, "--out", folder)
        runs = load_runs(folder)
        ranked = rank(runs, candidate_columns(runs))
        held = ranked.apply(lambda r: "{" + ",".join(str(i) for i in range(1, 5) if r[f"f{i}"])
                            + "}", axis=1).value_counts()
        lines.append(f"- `{path.name}`: {len(runs):,} runs in {minutes(seconds)}, {len(ranked)} "
                     "candidates; findings held: " + "; ".join(f"{k}: {v}" for k, v in held.items()))
    return {**blocks, "calibration-lhs": "\n".join(lines)}


def describe(path: Path, fixed: dict) -> str:
    """A candidate's change: its file's first line says it, else the parameters it fixes beyond
    the soft world's."""
    header = path.read_text(encoding="utf-8").splitlines()[0]
    if "): " in header:
        return header.split("): ", 1)[1]
    # (every candidate file holds motion_noise = 0, which the page says once)
    return ", ".join(f"{k} = {v}" for k, v in fixed.items()
                     if SOFT_WORLD.get(k, ...) != v and k != "motion_noise")


def noise(b: Build) -> dict:
    """The actuation-noise searches of experiments/calibration/noise_*.toml (grids and a Latin
    hypercube), each candidate ranked by the findings it holds (``noise_paper`` checks two of
    them on the paper's sweep)."""
    from analysis.calibration import candidate_columns, rank
    from analysis.report import load_runs

    lines = ["| file | setting | findings held | g_e 30 / 32 / 34 on (%) | range 30–32 off (%) | "
             "range 30–32 on (%) | range 14–24 off (%) | jam time 30–32 off / on (%) |",
             "|---|---|---|---:|---:|---:|---:|---:|"]
    for path in sorted(CALIBRATION.glob("noise_*.toml")):
        folder = b.fresh(f"calibration/{path.stem}")
        quick = ["--replicates", "2", "--duration", "60"] if b.quick else []
        seconds = fleet("sweep", "--config", path, "--out", folder, *quick)
        runs = load_runs(folder)
        by = candidate_columns(runs)
        ranked = rank(runs, by)
        if "motion_noise" in by and "point" not in runs:  # (a grid: in the order of its values)
            ranked = ranked.sort_values(by, kind="stable")
        for r in ranked.itertuples():
            setting = [getattr(r, c) for c in by]
            mine = runs[(runs[by] == setting).all(axis=1)]
            big = mine[mine["n_robots"].between(30, 32)]
            jam = [100 * big[big["corridor_rule"] == rule]["jam_time_share"].mean()
                   for rule in (False, True)]
            held = ", ".join(str(i) for i in range(1, 5) if getattr(r, f"f{i}")) or "none"
            lines.append(
                f"| `{path.name}` | " + ", ".join(f"{c} {v:.3g}" for c, v in zip(by, setting))
                + f" | {held} | " + " / ".join(f"{100 * g:.1f}" for g in (r.ge30_on, r.ge32_on, r.ge34_on))
                + f" | {100 * r.spread30_32_off:.1f} | {100 * r.spread30_32_on:.1f} | "
                f"{100 * r.spread14_24_off:.1f} | {jam[0]:.1f} / {jam[1]:.1f} |")
        lines.append(f"| `{path.name}` | {len(runs):,} runs in {minutes(seconds)} |  |  |  |  |  |  |")
    return {"calibration-noise": "\n".join(lines)}


#: noise settings of the searches checked on the paper's own sweep (experiments/paper_fig4.toml)
#: (sigma, tau) of the noise_paper part: the paper's exact actuation, a neighbour of the
#: defaults, and the defaults
NOISE_ON_PAPER_SWEEP = ((0.0, 1.0), (0.35, 2.0), (0.4, 1.0))


def noise_paper(b: Build) -> dict:
    """The four findings at each of ``NOISE_ON_PAPER_SWEEP`` on the paper's sweep, with its 7
    replicates (seeds 1..7) and with 21 others (seeds 101..121), and how often each finding
    holds in bootstrap resamples of the replicates."""
    lines = ["| motion_noise (rad) | motion_noise_time (s) | replicates (seeds) | findings held | "
             "held in resamples (findings 1 / 2 / 3 / 4) | "
             "finding 3 (with the rule) | finding 4 | rule off at 30–32: s3 corridor entries, "
             "encounters per run |", "|---:|---:|---|---|---|---|---|---|"]
    for sigma, tau in NOISE_ON_PAPER_SWEEP:
        sets = ["--set", f"motion_noise={sigma}", "--set", f"motion_noise_time={tau}"]
        for seeds, runs, found, held, shares in on_paper_sweep(
                b, f"calibration/noise_paper_{sigma:g}_{tau:g}", f"noise_paper_{sigma:g}_{tau:g}",
                sets):
            big = runs[~runs["corridor_rule"] & runs["n_robots"].between(30, 32)]
            lines.append(
                f"| {sigma:g} | {f'{tau:g}' if sigma else '–'} | {seeds} | {held} | {share_text(shares)} | "
                f"{found[2].mark}: {found[2].evidence} | {found[3].mark}: {found[3].evidence} | "
                f"{big['corridor_incursions'].mean():.1f}, {big['corridor_encounters'].mean():.1f} |")
    return {"calibration-noise-paper": "\n".join(lines)}


#: the calibration searches of ``fleet calibrate`` (successive Latin hypercubes): the default layout,
#: and the literal layout of Fig. 2a
SEARCH_FILE = CALIBRATION / "search_crowding.toml"
SEARCH_LOWER_FILE = CALIBRATION / "search_lower.toml"


def search(b: Build) -> dict:
    """``fleet calibrate`` on experiments/calibration/search_crowding.toml: each round's box and
    nearest candidates; then the nearest of all on the paper's own sweep, with its 7 replicates
    and with 21 others."""
    return {"calibration-search": calibrate(b, SEARCH_FILE, "search")}


def search_lower(b: Build) -> dict:
    """The same for experiments/calibration/search_lower.toml (layout lower_unload)."""
    return {"calibration-search-lower": calibrate(b, SEARCH_LOWER_FILE, "search_lower")}


def calibrate(b: Build, search_file: Path, name: str) -> str:
    """``fleet calibrate`` on ``search_file`` into results/.../calibration/NAME, and its nearest
    candidate on the paper's sweep (the candidate's parameters and the file's [fixed] ones)."""
    from analysis.calibration import DRAWS
    from batch.search import read_search

    config = search_file
    if b.quick:  # (a small search of the same file: 2 rounds of 3 points, 1 replicate, 60 s)
        text = search_file.read_text(encoding="utf-8")
        text = re.sub(r"(?m)^replicates = .*$", "replicates = 1", text)
        text = re.sub(r"(?m)^duration = .*$", "duration = 60", text)
        text = re.sub(r"(?m)^points = .*$", "points = 3", text)
        text = re.sub(r"(?m)^rounds = .*$", "rounds = 2", text)
        text = re.sub(r"(?m)^keep = .*$", "keep = 2", text)
        config = b.results / f"{name}_quick.toml"
        config.parent.mkdir(parents=True, exist_ok=True)
        config.write_text(text, encoding="utf-8")
    folder = b.fresh(f"calibration/{name}")
    seconds = fleet("calibrate", "--config", config, "--out", folder)
    report = (folder / "search.md").read_text(encoding="utf-8").split("\n", 2)[2].strip()
    report = report.replace("## ", "#### ")
    every = pd.read_csv(folder / "candidates.csv")
    searched = read_search(search_file)
    names = list(searched.box)
    best = every.iloc[0]
    lines = [f"`fleet calibrate --config experiments/calibration/{search_file.name}`: "
             f"{sum(1 for _ in folder.glob('round-*'))} rounds in {minutes(seconds)}.", "", report,
             "", "The nearest candidate on the paper's sweep (`experiments/paper_fig4.toml`):", "",
             f"| replicates (seeds) | findings held | all four in resamples (of {DRAWS}) | "
             "finding 3 (with the rule) | finding 4 |",
             "|---|---|---:|---|---|"]
    fixed = {k: v for k, v in searched.experiment.fixed.items()}
    sets = [x for n in names for x in ("--set", f"{n}={float(best[n]):.4g}")] + [
        x for k, v in fixed.items() for x in ("--set", f"{k}={v}")]
    for seeds, _runs, found, held, shares in on_paper_sweep(
            b, f"calibration/{name}_paper", "search_paper", sets):
        lines.append(f"| {seeds} | {held} | {shares['p_all']:.0%} | {found[2].mark}: "
                     f"{found[2].evidence} | {found[3].mark}: {found[3].evidence} |")
    return "\n".join(lines)


CANDIDATE_HEADER = ("| candidate | change | rule | 4 | 16 | 24 | 30 | 32 | 34 | range 30–32 | "
                    "s3 corridor entries 30–32 | findings held |\n"
                    "|---|---|:---:|---:|---:|---:|---:|---:|---:|---:|---:|---|\n")


def candidate_rows(name: str, change: str, runs: pd.DataFrame, rank) -> list[str]:
    """Two rows (rule off, on) of one candidate: g_e (%) by fleet size, the lost ratio's range
    and the s3 corridor entries at 30-32 robots, the findings it holds."""
    held = rank(runs, []).iloc[0]
    findings = ", ".join(str(i) for i in range(1, 5) if held[f"f{i}"])
    out = []
    for rule in (False, True):
        part = runs[runs["corridor_rule"] == rule]
        ge = part.groupby("n_robots")["lost_ratio"].mean() * 100
        big = part[part["n_robots"].between(30, 32)]
        cells = " | ".join(f"{ge.get(n, float('nan')):.2f}" for n in (4, 16, 24, 30, 32, 34))
        spread = 100 * (big["lost_ratio"].max() - big["lost_ratio"].min())
        first = (f"`{name}`", change, findings) if not rule else ("", "", "")
        out.append(f"| {first[0]} | {first[1]} | {'on' if rule else 'off'} | {cells} | "
                   f"{spread:.2f} | {big['corridor_incursions'].mean():.1f} | {first[2]} |")
    return out


STUDIES = ("policies", "failures", "capacity", "camera")


def studies(b: Build) -> dict:
    """``fleet study NAME`` for each study: its answer, tables and figure."""
    blocks = {}
    for name in STUDIES:
        folder = b.fresh(f"study_{name}")
        seconds = fleet("study", name, "--out", folder, *(["--quick"] if b.quick else []))
        summary = (folder / "summary.md").read_text(encoding="utf-8")
        answer = section(summary, "Answer")
        blocks[f"study-{name}-answer"] = answer
        blocks[f"study-{name}-headline"] = answer.split("\n\n")[0]
        blocks[f"study-{name}-cost"] = cost(len(pd.read_parquet(folder / "runs.parquet")), seconds,
                                            f"fleet study {name}" + (" --quick" if b.quick else ""))
        if name in ("policies", "capacity"):
            blocks[f"study-{name}-sizing"] = section(summary, "Smallest fleets")
        if name == "camera":
            blocks["study-camera-table"] = section(summary, "g_e per configuration")
        b.figure(folder / f"study_{name}.png", f"study_{name}.png")
    return blocks


def sensitivity(b: Build) -> dict:
    """``fleet sensitivity``: the Morris screening of every open parameter, then the Sobol'
    indices of the six highest."""
    blocks = {}
    for method in ("morris", "sobol"):
        folder = b.fresh(f"sensitivity_{method}")
        seconds = fleet("sensitivity", "--config", f"experiments/sensitivity_{method}.toml",
                        "--out", folder, *(["--quick"] if b.quick else []))
        summary = (folder / "summary.md").read_text(encoding="utf-8")
        runs = pd.read_parquet(folder / "runs.parquet")
        blocks[f"{method}-cost"] = cost(len(runs), seconds, f"fleet sensitivity --config "
                                        f"experiments/sensitivity_{method}.toml"
                                        + (" --quick" if b.quick else ""))
        blocks[f"{method}-ranking"] = first_table(summary)
        b.figure(folder / "sensitivity.png", f"sensitivity_{method}.png")
        if method == "morris":
            blocks["morris-ge"] = section(summary, "g_e")
            blocks["morris-findings"] = findings_across(runs)
    return blocks


def findings_across(runs: pd.DataFrame) -> str:
    """How often the paper's findings 2-4 hold across the Morris sample's points."""
    by = runs.groupby(["point", "n_robots", "corridor_rule"])["lost_ratio"]
    ge, spread = by.mean().unstack(["n_robots", "corridor_rule"]), (by.max() - by.min()).unstack(
        ["n_robots", "corridor_rule"])
    n = len(ge)

    def share(mask) -> str:
        return f"{int(mask.sum())} of {n} ({mask.mean():.0%})"

    ok16 = ge[(16, True)] <= 0.01
    worse = ge[(32, True)] - ge[(16, True)]
    tamed = spread[(32, False)] - spread[(32, True)]
    return "\n".join([
        f"- Finding 2, g_e(16) ≤ 1 % with the rule: {share(ok16)} sample points; the median point "
        f"loses {100 * ge[(16, True)].median():.1f} % at 16 robots.",
        f"- Finding 3, 32 robots lose over 5 points more than 16 with the rule: {share(worse > 0.05)}"
        f" (over 5 points less: {share(worse < -0.05)}); where 16 robots succeed, 32 lose over "
        f"5 %: {int((ge[(32, True)][ok16] > 0.05).sum())} of {int(ok16.sum())}.",
        f"- Finding 4, the rule narrows the spread at 32 robots by over 5 points: {share(tamed > 0.05)}"
        f" (widens it by over 5: {share(tamed < -0.05)})."])


#: the code before the compiled quiet steps: docs/performance.md measures this code against it
SPEED_BASELINE = "c5d08e4"


def performance(b: Build) -> dict:
    """benchmarks/performance.py writes docs/performance.md; the README quotes its headline rows."""
    page = b.out / "docs" / "performance.md"
    run("benchmarks/performance.py",
        *(["--quick"] if b.quick else ["--repeats", "5", "--against", SPEED_BASELINE]),
        "--out", page)
    rows = [line.split("|")[1:-1] for line in page.read_text(encoding="utf-8").splitlines()
            if re.match(r"\| \d+ \| (paper|scaled)", line)]
    wanted = {("16", "paper (1 belt)"), ("34", "paper (1 belt)"), ("100", "scaled (6 belts)"),
              ("1000", "scaled (62 belts)")}
    table = ["| robots | world | fast path steps/s | µs/step | reference steps/s | fast / reference |",
             "|---:|---|---:|---:|---:|---:|"]
    table += [f"| {r[0].strip()} | {r[1].strip()} | {r[2].strip()} | {r[3].strip()} | {r[5].strip()} "
              f"| {r[6].strip()} |" for r in rows if (r[0].strip(), r[1].strip()) in wanted]
    return {"speed-table": "\n".join(table)}


def instructions(b: Build) -> dict:
    """benchmarks/instructions.py (valgrind's callgrind): instructions per kernel call and step."""
    sizes = [("16", "1", "1000"), ("34", "1", "1000"), ("1000", "62", "50")]
    blocks = {}
    for robots, belts, calls in sizes[:1] if b.quick else sizes:
        text, _ = run("benchmarks/instructions.py", "--robots", robots, "--belts", belts,
                      "--calls", "20" if b.quick else calls)
        blocks[f"instructions-{robots}"] = text.strip()
    return blocks


def controller(b: Build) -> dict:
    """benchmarks/controller.py: the controller's and the bridge's speed, the closed loop's cost."""
    text, _ = run("benchmarks/controller.py", *(["--quick"] if b.quick else []))
    return {"controller-speed": text[text.index("Controller and bridge at"):].strip()}


def app(b: Build) -> dict:
    """benchmarks/app_load.py and app_screenshot.py: the app under load, and its picture."""
    quick = ["--seconds", "3", "--sessions", "2", "--cycles", "3"] if b.quick else []
    text, _ = run("benchmarks/app_load.py", *quick)
    run("benchmarks/app_screenshot.py", "--out", b.out / "docs" / "app.png")
    return {"app-load": "\n".join(f"- {line}" for line in text.splitlines() if line.strip())}


def contact(b: Build) -> dict:
    """benchmarks/contact_designs.py: the two designs of rigid contact (needs pymunk)."""
    text, _ = run("benchmarks/contact_designs.py", *(["--quick"] if b.quick else []))
    return {"contact-designs": text[text.index("| design"):].strip()}


def memory(b: Build) -> dict:
    """benchmarks/memory_long_run.py: memory over a simulated hour at 34 robots."""
    text, _ = run("benchmarks/memory_long_run.py", *(["--minutes", "10"] if b.quick else []))
    text = re.sub(r"\n(\| sim min)", r"\n\n\1", text)  # a blank line around each table
    return {"memory-long-run": re.sub(r"(\|)\n(heap growth)", r"\1\n\n\2", text).strip()}


FRESH_FUZZ = ("import json, sys; sys.path.insert(0, 'tests'); import conftest, test_fuzz; "
              "print(json.dumps(test_fuzz.reach_table()))")


def fuzz(b: Build) -> dict:
    """The fuzz batches' reach (tests/test_fuzz.py): the CI batch and a batch of 400."""
    rows = []
    for batch in (10,) if b.quick else (100, 400):
        text, _ = run("-c", FRESH_FUZZ, env={"FUZZ_BATCH": str(batch), "PYTHONPATH": str(ROOT)})
        for kind, shares in json.loads(text.strip().splitlines()[-1]).items():
            n = shares.pop("n")
            shares.pop("failed", None)  # the paper's machine only
            if not rows:
                rows = ["| runs | n | " + " | ".join(k.replace("->", "→") for k in shares) + " |",
                        "|---|---:|" + "---:|" * len(shares)]
            rows.append(f"| {kind}, `FUZZ_BATCH={batch}` | {n} | "
                        + " | ".join(f"{v:.0%}" for v in shares.values()) + " |")
    return {"fuzz-reach": "\n".join(rows)}


#: the mutation groups of docs/testing.md and their seeded samples
MUTATION = {"agents model analysis/metrics.py analysis/report.py": 14, "sensitivity": 30,
            "beyond": 30, "studies": 20, "controller": 24, "live": 24}


def mutation_group(survivor: str) -> str:
    """The group of a survivor's file (``group_of`` of benchmarks/mutation.py). A run of some groups
    also samples the files in them that other groups own (agents/machine.py is the controller's):
    each group's row and survivors are taken from the run that names it."""
    import importlib.util

    tool = sys.modules.get("mutation_tool")
    if tool is None:
        spec = importlib.util.spec_from_file_location("mutation_tool",
                                                      ROOT / "benchmarks" / "mutation.py")
        tool = sys.modules["mutation_tool"] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(tool)
    return tool.group_of(survivor.split("`")[1])


def mutation(b: Build) -> dict:
    """benchmarks/mutation.py: the killed share of a seeded sample of each group's mutants."""
    groups = {"analysis/metrics.py": 2} if b.quick else MUTATION
    rows, survivors = [], []
    for modules, sample in groups.items():
        table = b.results / "mutation.json"
        run("benchmarks/mutation.py", "--modules", *modules.split(), "--sample", sample,
            "--seed", "1", "--jobs", os.cpu_count() or 1, "--score", table)
        score = json.loads(table.read_text(encoding="utf-8"))
        rows += [r for r in score["rows"] if r.split("|")[1].strip() in modules.split()]
        survivors += [s for s in score["survivors"] if mutation_group(s) in modules.split()]
    header = score["header"]
    return {"mutation-scores": "\n".join(header + rows),
            "mutation-survivors": "\n".join(f"- {s}" for s in survivors) or "- none"}


PARTS = {"params": (params, "instant"), "reproduce": (reproduce, "1-2 min; --quick 40 s"),
         "defaults_21": (defaults_21, "3 min; --quick 40 s"),
         "studies": (studies, "15 min; --quick 3 min"),
         "sensitivity": (sensitivity, "25 min; --quick 5 min"),
         "calibration": (calibration, "22 min; --quick 3 min"),
         "noise": (noise, "27 min; --quick 1 min"),
         "noise_paper": (noise_paper, "4 min; --quick 30 s"),
         "search": (search, "45 min; --quick 2 min"),
         "search_lower": (search_lower, "45 min; --quick 2 min"),
         "performance": (performance, "20 min; --quick 1 min"),
         "instructions": (instructions, "15 min, needs valgrind; --quick 5 min"),
         "controller": (controller, "2 min; --quick 30 s"),
         "app": (app, "7 min, needs Chromium; --quick 4 min"),
         "contact": (contact, "3 min, needs pymunk; --quick 30 s"),
         "memory": (memory, "4 min; --quick 1 min"), "fuzz": (fuzz, "7 min; --quick 20 s"),
         "mutation": (mutation, "2 hours, needs mutmut; --quick 2 min")}


# -- writing the blocks ---------------------------------------------------------------------------
def pages(out: Path) -> list[Path]:
    return [out / "README.md", *sorted((out / "docs").glob("*.md"))]


def rewrite(out: Path, blocks: dict[str, str]) -> None:
    """Put each block's new text between its markers, in every page that has it."""
    found = set()
    for page in pages(out):
        text = page.read_text(encoding="utf-8")

        def new(match):
            name = match.group("name")
            if name not in blocks:
                return match.group(0)
            found.add(name)
            return f"{match.group(1)}{blocks[name].rstrip()}\n{match.group(4)}"

        changed = BLOCK.sub(new, text)
        if changed != text:
            page.write_text(changed, encoding="utf-8")
    missing = sorted(set(blocks) - found)
    if missing:
        raise RuntimeError(f"no page has the block(s) {', '.join(missing)}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="the short version of every part")
    ap.add_argument("--only", nargs="+", choices=PARTS, metavar="PART", help="only these parts")
    ap.add_argument("--out", type=Path, help="where to write README.md and docs/ (default: the "
                    "checkout; with --quick results/docs-quick)")
    ap.add_argument("--list", action="store_true", help="name the parts and their blocks")
    args = ap.parse_args(argv)
    if args.list:
        for name, (part, time_) in PARTS.items():
            print(f"{name:13s} {time_:40s} {part.__doc__.splitlines()[0]}")
        return 0
    out = args.out or (ROOT / "results" / "docs-quick" if args.quick else ROOT)
    if out != ROOT:
        (out / "docs").mkdir(parents=True, exist_ok=True)
        shutil.copyfile(ROOT / "README.md", out / "README.md")
        for page in (ROOT / "docs").glob("*.md"):
            shutil.copyfile(page, out / "docs" / page.name)
    b = Build(args.quick, out, ROOT / "results" / ("build-quick" if args.quick else "build"))
    failed = []
    for name in args.only or PARTS:
        started = time.perf_counter()
        print(f"== {name}", flush=True)
        try:
            rewrite(out, PARTS[name][0](b))
        except Exception as err:  # one part's failure leaves the others to run
            print(f"{name}: failed: {err}", file=sys.stderr)
            failed.append(name)
            continue
        print(f"== {name}: done in {minutes(time.perf_counter() - started)}", flush=True)
    print(f"written into {out}" + (f"; failed: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
