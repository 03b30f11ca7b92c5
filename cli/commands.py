"""What each ``fleet`` command does but ``control`` (the options are in ``cli.main``).

``fleet run`` runs one simulation and prints a summary (``--json`` for one JSON object); ``sweep``
runs an experiment into a resumable results folder; ``report`` and ``reproduce`` turn one into the
paper's tables and figures; ``sensitivity`` ranks the parameters that decide them; ``calibrate``
searches them for the paper's findings; ``study`` runs a study beyond the paper; ``app`` serves
the browser app; ``params`` lists the parameters.
``fleet control`` is in ``cli.control``.
"""

from __future__ import annotations

import json
import os
import secrets
import sys
import time
from pathlib import Path

from cli.options import (
    OWN_OPTIONS,
    UsageError,
    given_once,
    parse_assignments,
    resolve_parameters,
    with_layout,
    writable_file,
)
from model.parameters import Parameters


def cmd_run(args) -> int:
    """Run one simulation and print a summary."""
    from control import model_class  # imported here so that errors in options come fast
    from model.recording import trace_frame

    if args.seed is not None and args.seed < 0:
        raise UsageError(f"--seed {args.seed}: must be an integer >= 0")
    trace = _check_output(args.trace) if args.trace else None
    p = resolve_parameters(args.config, with_layout(args), n_robots=args.robots, duration=args.duration,
                           corridor_rule=args.corridor_rule)
    frames = None
    if args.frames:
        if not p.closed_loop:
            raise UsageError(f"--frames {args.frames}: only a closed loop has a controller to "
                             "record the frames of; add --set closed_loop=true")
        frames = writable_file("--frames", args.frames)
    if trace is not None:
        p = p.replace(trace=True, record_every=1)
    seed = args.seed if args.seed is not None else secrets.randbelow(2**32)
    started = time.perf_counter()
    model = model_class(p)(p, rng=seed)
    if frames is not None:
        model.frame_log = []
    summary = model.run()
    wall = time.perf_counter() - started
    if trace is not None:
        try:
            _write_trace(trace_frame(model), trace)
        except OSError as err:
            raise UsageError(f"--trace {trace}: could not write it ({err.strerror or err})") from None
    if frames is not None:
        n_frames = _write_frames(frames, model)
    if args.json:
        print(json.dumps({**summary, "parameters": p.to_dict()}, sort_keys=False))
    else:
        print(_human_summary(summary, wall, trace))
        if frames is not None:
            print(f"  {n_frames} frames written to {frames} (fleet control --replay {frames})")
    return 0


DEFAULT_SERIES = ("items_total", "items_collected", "items_lost", "items_in_flight", "lost_ratio",
                  "robots_s1", "robots_s2", "robots_s3", "robots_s4", "overlap_pairs")


def build_experiment(args):
    """The experiment of ``fleet sweep``: the --config file, then the options on top."""
    from batch.experiment import Experiment, parse_robots

    exp = Experiment.from_toml(args.config) if args.config else Experiment()
    assigned = parse_assignments(with_layout(args))
    given_once(assigned, {**OWN_OPTIONS, "corridor_rule": "--rule"}, n_robots=args.robots,
               duration=args.duration, corridor_rule=args.rule)
    if args.name:
        exp.name = args.name
    if args.robots is not None:
        exp.fixed.pop("n_robots", None)
        exp.sweep["n_robots"] = parse_robots(args.robots)
    if args.rule is not None:
        exp.fixed.pop("corridor_rule", None)
        exp.sweep["corridor_rule"] = {"on": [True], "off": [False], "both": [False, True]}[args.rule]
    for name, value in assigned.items():
        exp.sweep.pop(name, None)
        exp.fixed[name] = value
    if args.replicates is not None:
        exp.replicates = args.replicates
    if args.seed is not None:
        exp.seed = args.seed
    if args.duration is not None:
        exp.fixed.pop("duration", None)
        exp.duration = args.duration
    if args.series:
        exp.series = [v.strip() for v in args.series.split(",") if v.strip()]
    exp.check("fleet sweep")
    return exp


def _processes(value: int | None) -> int | None:
    if value is not None and value < 1:
        raise UsageError(f"--processes {value}: must be at least 1")
    return value


def _run_sweep(exp, out: str, processes: int | None, progress: bool, scheduler: str | None = None):
    from concurrent.futures import BrokenExecutor

    from analysis.metrics import global_evaluation
    from batch.sweep import ResultsFolder, SweepInterrupted, run_experiment

    started = time.perf_counter()
    try:
        runs = run_experiment(exp, out, processes=processes, progress=progress, scheduler=scheduler)
    except SweepInterrupted as stop:
        print(f"fleet: {stop}", file=sys.stderr)
        raise SystemExit(130) from None
    except BrokenExecutor as err:
        raise UsageError(f"a worker process died ({err}); the finished runs are kept in {out}; "
                         "run the same command again to resume") from None
    wall = time.perf_counter() - started
    failed = ResultsFolder(out, exp).failures(exp.runs())
    if len(failed):
        print(f"fleet: {len(failed)} of {len(failed) + len(runs)} runs failed (first: run "
              f"{failed.run_id.iloc[0]}: {failed.error.iloc[0]}); their parameters and errors are "
              f"in {Path(out) / 'failed.csv'}; the same command tries them again", file=sys.stderr)
    by = [c for c in dict.fromkeys([*exp.varied, "n_robots", "corridor_rule"]) if c in runs.columns]
    return runs, global_evaluation(runs, by=by), wall


def cmd_sweep(args) -> int:
    """Run a grid of configurations x replicates into a resumable results folder.

    One row per run in runs.parquet and runs.csv; the same command resumes an interrupted sweep."""
    processes = _processes(args.processes)
    exp = build_experiment(args)
    out = args.out or exp.out or f"results/{exp.name}"
    runs, table, wall = _run_sweep(exp, out, processes, not args.no_progress, args.scheduler)
    from analysis.metrics import summary_markdown

    print(summary_markdown(table))
    print(f"{len(runs)} runs in {Path(out) / 'runs.parquet'} and runs.csv "
          f"({wall:.1f} s wall this time)")
    return 0


def _files_only() -> None:
    import matplotlib

    matplotlib.use("Agg")  # the CLI writes figures to files, never to a window


def cmd_report(args) -> int:
    """Write the tables and figures of a results folder.

    summary.csv/.md, Fig. 4a/4b (boxplots) and Fig. 4c (a congestion snapshot)."""
    _files_only()
    from analysis.report import write_report

    result = write_report(args.folder, fig4c=not args.no_fig4c)
    _print_report(result, Path(args.folder))
    return 0


def cmd_reproduce(args) -> int:
    """Reproduce the paper's Fig. 4 (the main job).

    Run the paper's sweep (4..34 robots, 7 replicates, rule off and on, 600 s) and write results,
    figures and tables."""
    from importlib.resources import files

    _files_only()
    from analysis.report import write_report
    from batch.experiment import Experiment

    processes = _processes(args.processes)
    name = "paper_fig4_quick" if args.quick else "paper_fig4"
    out = Path(args.out or f"results/{name}")
    exp = Experiment.from_toml(files("batch") / "experiments" / f"{name}.toml")
    assigned = parse_assignments(with_layout(args))
    for swept in ("n_robots", "corridor_rule"):
        if swept in assigned:
            raise UsageError(f"--set {swept}={assigned[swept]}: fleet reproduce sweeps {swept} as "
                             "the paper does; use fleet sweep --config "
                             "experiments/paper_fig4.toml to change it")
    exp.fixed.update(assigned)
    exp.check("fleet reproduce")
    runs, table, wall = _run_sweep(exp, str(out), processes, not args.no_progress, args.scheduler)
    command = "fleet reproduce" + (" --quick" if args.quick else "") + "".join(
        f" --set {item.strip()}" for item in args.set) + (
        f" --layout {args.layout}" if args.layout else "")
    result = write_report(out, command=command)
    _print_report(result, out)
    print(f"sweep: {len(runs)} runs, {wall:.1f} s wall this time")
    return 0


def _print_report(result: dict, folder: Path) -> None:
    from analysis.metrics import summary_markdown

    print(summary_markdown(result["table"]))
    for f in result["findings"]:
        print(f"finding {f.number}: {f.mark}: {f.evidence}")
    print(f"summary: {result['summary']}")
    print(f"table:   {folder / 'summary.csv'}, {folder / 'summary_table.md'}")
    print(f"figures: {', '.join(str(p) for p in result['figures'] if p.suffix == '.png')}"
          + (f", {folder / 'fig4c.png'}" if result["fig4c"] else ""))
    print(f"runs:    {folder / 'runs.parquet'}, {folder / 'runs.csv'}")


def cmd_sensitivity(args) -> int:
    """Rank the parameters that decide each finding: Morris screening or Sobol' indices (SALib).

    The design file names the method, the sampled parameters and their ranges, the fleet sizes,
    the rule, the seeds of each sample point's replicates, the sample size and the outputs
    (experiments/sensitivity_morris.toml). The runs go through the sweep machinery (resumable,
    local processes or Dask); indices.csv, sensitivity.png/.svg and summary.md are written beside
    runs.parquet. Exit status 1 if some indices could not be computed (failed runs)."""
    _files_only()
    from analysis.sensitivity import check_outputs, write_report
    from batch.sensitivity import prepare, read_design, write_design
    from batch.sweep import METRICS

    processes = _processes(args.processes)
    design = read_design(args.config, quick=args.quick)
    if args.layout:
        if "layout_file" in design.fixed or any(r.name == "layout_file" for r in design.ranges):
            raise UsageError(f"--layout {args.layout}: the design {args.config} sets layout_file "
                             "already; give it once")
        design.fixed["layout_file"] = args.layout
    check_outputs(design.outputs, METRICS, len(design.seeds))
    unit, exp = prepare(design)
    out = Path(args.out or design.out or f"results/{design.name}")
    runs, _, wall = _run_sweep(exp, str(out), processes, not args.no_progress, args.scheduler)
    write_design(design, unit, out)
    result = write_report(out)
    print(result["text"])
    print(f"indices: {out / 'indices.csv'}")
    print(f"figure:  {', '.join(str(p) for p in result['figures'])}")
    print(f"summary: {result['summary']}")
    print(f"runs:    {out / 'runs.parquet'} ({len(runs)} runs, {wall:.1f} s wall this time)")
    if not result["complete"]:
        print("fleet: some indices could not be computed (failed runs or an undefined output); "
              "see summary.md", file=sys.stderr)
        return 1
    return 0


def cmd_calibrate(args) -> int:
    """Search the open parameters for the paper's four findings: Latin hypercubes one after the
    other, each in the box where the one before came nearest (docs/calibration.md).

    The search file is an experiment file with an [lhs] box and a [search] table (rounds, keep,
    pad; experiments/calibration/search_crowding.toml). Each round is a resumable sweep in
    OUT/round-N; candidates.csv ranks the candidates of every round, search.md says what each
    round found. The same command resumes an interrupted search."""
    from batch.search import next_box, read_search

    processes = _processes(args.processes)
    search = read_search(args.config)  # (checked before the heavy imports)
    import pandas as pd

    from analysis.calibration import rank, search_order
    from model.files import atomic_write, atomic_write_text

    out = Path(args.out or search.experiment.out or f"results/{search.experiment.name}")
    box, names, rounds = search.box, list(search.box), []
    for r in range(1, search.rounds + 1):
        exp = search.round_experiment(r, box)
        runs, _, wall = _run_sweep(exp, str(out / f"round-{r}"), processes, not args.no_progress,
                                   args.scheduler)
        ranked = search_order(rank(runs, names, search.draws))
        ranked.insert(0, "round", r)
        rounds.append((box, ranked, len(runs), wall))
        best = ranked.iloc[0]
        print(f"round {r}: {len(runs)} runs ({wall:.1f} s wall this time); nearest: findings "
              f"{_held(best)}, shortfall {best['shortfall']:.3f}"
              + (f", all four in {best['p_all']:.0%} of resamples; " if search.draws else "; ")
              + ", ".join(f"{n} {best[n]:.3g}" for n in names))
        box = next_box(box, ranked.head(search.keep)[names].to_dict("records"), search.pad)
    every = search_order(pd.concat([ranked for _, ranked, _, _ in rounds], ignore_index=True))
    atomic_write(out / "candidates.csv", lambda tmp: every.to_csv(tmp, index=False))
    atomic_write_text(out / "search.md", _search_markdown(args.config, search, rounds, every))
    print(f"candidates: {out / 'candidates.csv'}")
    print(f"summary:    {out / 'search.md'}")
    return 0


def _held(row) -> str:
    """The findings a candidate's row holds ("1, 2"; its f1..f4 are True, False or undecided)."""
    marks = [row.get(f"f{k}") for k in (1, 2, 3, 4)]
    held = [str(k) for k, v in zip((1, 2, 3, 4), marks) if v is not None and v == v and bool(v)]
    return ", ".join(held) or "none"


def _search_markdown(config, search, rounds, every) -> str:
    """search.md: each round's box and its nearest candidates, then the nearest of all."""
    names = list(search.box)
    cols = ["held", "shortfall", "m1", "m2", "m3", "m4"]
    shares = ["p1", "p2", "p3", "p4", "p_all"] if search.draws else []
    lines = [f"# Calibration search `{config}`", "",
             f"{search.rounds} rounds of {search.experiment.lhs['points']} candidates; each round's "
             f"box spans its {search.keep} nearest candidates, widened by {search.pad:g} of its "
             "width on each side. Margins in lost-ratio units (> 0: the finding holds by that much; "
             "the shortfall sums the margins of the findings that fail)."
             + (f" p1..p4: the share of {search.draws} bootstrap resamples of a candidate's "
                "replicates in which each finding holds; p_all: all four at once (the order: "
                "p_all, then p1 + ... + p4)." if search.draws else ""), ""]
    for r, (box, ranked, n_runs, _) in enumerate(rounds, start=1):
        lines += [f"## Round {r}: {n_runs} runs", "",
                  "Box: " + "; ".join(f"{n} [{lo:.4g}, {hi:.4g}]" for n, (lo, hi) in box.items()),
                  "", "| " + " | ".join(names + ["findings"] + cols[1:] + shares) + " |",
                  "|" + "---:|" * (len(names) + len(cols) + len(shares))]
        for _, row in ranked.head(search.keep).iterrows():
            lines.append("| " + " | ".join(f"{row[n]:.4g}" for n in names) + f" | {_held(row)} | "
                         + " | ".join(f"{row[c]:.3f}" for c in cols[1:])
                         + "".join(f" | {row[c]:.2f}" for c in shares) + " |")
        lines.append("")
    best = every.iloc[0]
    lines += ["## Nearest candidate", "",
              f"Round {int(best['round'])}: " + ", ".join(f"{n} = {best[n]:.4g}" for n in names)
              + f"; findings held: {_held(best)}; shortfall {best['shortfall']:.3f}"
              + (f"; all four in {best['p_all']:.0%} of resamples" if search.draws else "")
              + ".", ""]
    return "\n".join(lines)


def cmd_study(args) -> int:
    """Run a study beyond the paper and answer its question (docs/studies.md).

    policies: would smarter allocation save robots? failures: what if robots break? capacity: how
    many robots for my belt? camera: what does a real camera cost (docs/controller.md)? Runs the
    shipped experiment file (experiments/studies/NAME.toml, or
    NAME_quick.toml with --quick) through the sweep machinery (resumable: the same command
    resumes; local processes or Dask) and writes summary.csv, fleet_sizing.csv (policies,
    capacity), the figure and summary.md beside runs.parquet."""
    from importlib.resources import files

    _files_only()
    from analysis.studies import study_of, write_study
    from batch.experiment import Experiment

    processes = _processes(args.processes)
    study_of(args.study)
    name = f"{args.study}_quick" if args.quick else args.study
    out = Path(args.out or f"results/study_{name}")
    exp = Experiment.from_toml(files("batch") / "experiments" / "studies" / f"{name}.toml")
    if args.layout:
        exp.fixed["layout_file"] = args.layout
        exp.check("fleet study")
    runs, _, wall = _run_sweep(exp, str(out), processes, not args.no_progress, args.scheduler)
    command = f"fleet study {args.study}" + (" --quick" if args.quick else "") + (
        f" --layout {args.layout}" if args.layout else "")
    result = write_study(args.study, out, command=command)
    print(result["answer"])
    print(f"summary: {result['summary']}")
    print(f"tables:  {', '.join(str(p) for p in result['files'])}")
    print(f"figure:  {', '.join(str(p) for p in result['figures'])}")
    print(f"runs:    {out / 'runs.parquet'} ({len(runs)} runs, {wall:.1f} s wall this time)")
    return 0


def app_command(host: str, port: int, status: str | None = None) -> tuple[list[str], dict[str, str]]:
    """The ``solara run`` command line and environment of ``fleet app`` (offline, no telemetry)."""
    import importlib.util

    spec = importlib.util.find_spec("app")
    if spec is None or spec.origin is None:
        raise UsageError("fleet app: app.py is not installed (pip install -e . in the checkout)")
    solara = Path(sys.executable).parent / "solara"
    cmd = [str(solara), "run", spec.origin, "--host", host, "--port", str(port), "--no-open",
           "--production", "--no-check-version"]
    env = {**os.environ, "SOLARA_TELEMETRY_MIXPANEL_ENABLE": "False", "MPLBACKEND": "Agg"}
    if status:
        env["FLEET_APP_STATUS"] = str(Path(status).resolve())
    return cmd, env


def cmd_app(args) -> int:
    """Serve the live browser app (Solara): watch, step and tune a fleet."""
    import socket
    import subprocess

    if not 0 < args.port < 65536:
        raise UsageError(f"--port {args.port}: must be between 1 and 65535")
    if args.status:
        folder = Path(args.status).resolve().parent
        if not folder.is_dir() or not os.access(folder, os.W_OK):
            raise UsageError(f"--status {args.status}: cannot write there ({folder} is not a "
                             "writable folder)")
        if Path(args.status).is_dir():
            raise UsageError(f"--status {args.status}: is a folder; give a file name in it")
    try:
        with socket.create_server((args.host, args.port)):
            pass
    except OSError as err:
        raise UsageError(f"--host {args.host} --port {args.port}: cannot listen there "
                         f"({err.strerror or err}); choose another port or host") from None
    cmd, env = app_command(args.host, args.port, args.status)
    print(f"fleet app: serving on http://{args.host}:{args.port}/ (Ctrl-C to stop)", flush=True)
    try:
        return subprocess.call(cmd, env=env)
    except KeyboardInterrupt:
        return 0


def cmd_params(args) -> int:
    """List every parameter with its default, unit and meaning."""
    from dataclasses import fields

    for f in fields(Parameters):
        m = f.metadata
        unit = f" {m['unit']}" if m["unit"] else ""
        print(f"{f.name:20s} {f.default!s:>8}{unit:8s} {m['doc']}  [{m['source']}]")
    return 0


def cmd_layout(args) -> int:
    """Check or draw a layout file: the cells a line engineer's floor is made of.

    check: whether the file makes a floor the simulator runs (one line on what is wrong, exit 2);
    draw: a picture of it like Fig. 2a, every area, U, I and portal labelled."""
    from model.layout import layout_text, paper_cells

    assigned = parse_assignments(args.set)
    if "layout_file" in assigned:
        raise UsageError("--set layout_file: the layout is FILE; give it once")
    if args.action == "write":
        out = Path(args.file)
        if out.suffix != ".toml" or out.exists():
            raise UsageError(f"{args.file}: give a new file ending in .toml (it is not "
                             "overwritten)")
        p = Parameters.from_dict(assigned)
        if p.L != 1.0:
            raise UsageError(f"--set L={p.L:g}: a layout file is in units of L; write it at L = 1")
        out = writable_file("FILE", str(out))
        sets = " ".join(f"--set {item.strip()}" for item in args.set)
        text = layout_text(paper_cells(p), out.stem, "the paper's cell as the parameters build "
                           f"it ({sets or 'the defaults'}), {p.belts} belt(s)")
        out.write_text(f"# Written by: fleet layout write {args.file} {sets}\n" + text,
                       encoding="utf-8")
        print(f"layout: {out} ({p.belts} cell(s))")
        return 0
    if args.robots is not None:
        given_once(assigned, n_robots=args.robots)
        assigned["n_robots"] = args.robots
    p = Parameters.from_dict({**assigned, "layout_file": args.file})  # (checks the floor)
    from model.world import Floor

    floor = Floor(p)
    name = p.floor_layout.name
    if args.action == "check":
        cells = p.floor_layout.cells
        area = sum(c.working.size for c in cells)
        blocked = sum(o.area for c in cells for o in c.obstacles)
        free = f" ({blocked:.3g} L² of it under obstacles)" if blocked else ""
        width = p.floor_layout.belt_width
        metres = "" if width is None else f" = {area * width * width:.4g} m² (L = {width:g} m)"
        print(f"{args.file}: layout {name!r}, {len(cells)} cell(s), working areas {area:g} L² in "
              f"all{metres}{free}; n_robots = {p.n_robots} fit; ok")
        return 0
    _files_only()
    from analysis.layout_drawing import save_layout

    out = Path(args.out) if args.out else Path(Path(args.file).stem + ".png")
    if out.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise UsageError(f"--out {args.out}: must end in .png, .svg or .pdf")
    out = writable_file("--out", str(out))
    rule = "on" if p.corridor_rule else "off"
    path = save_layout(floor, f"layout {name!r}: {len(floor.cells)} cell(s), corridor rule {rule}",
                       out)
    print(f"picture: {path}")
    return 0


def _check_output(name: str) -> Path:
    if Path(name).suffix.lower() not in (".parquet", ".csv"):
        raise UsageError(f"--trace {name}: the file name must end in .parquet or .csv")
    return writable_file("--trace", name)


def _write_trace(df, path: Path) -> None:
    from model.files import atomic_write

    if path.suffix.lower() == ".csv":
        atomic_write(path, lambda tmp: df.to_csv(tmp, index=False))
    else:
        atomic_write(path, lambda tmp: df.to_parquet(tmp, index=False))


def _write_frames(path: Path, model) -> int:
    """``fleet run --frames``: the frames the closed loop's controller got, as a trace for
    ``fleet control --replay``; returns how many."""
    from control.bridge import write_frames

    try:
        return write_frames(path, model)
    except OSError as err:
        raise UsageError(f"--frames {path}: could not write it ({err.strerror or err})") from None


def _human_summary(s: dict, wall: float, trace: Path | None) -> str:
    pct = 100 * s["lost_ratio"]
    states = ", ".join(f"{k} {v}" for k, v in s["robots_by_state"].items())
    lines = [
        f"{s['n_robots']} robots, corridor rule {'on' if s['corridor_rule'] else 'off'}, "
        f"seed {s['seed']}: {s['duration_s']:g} s simulated in {s['steps']} steps "
        f"({wall:.1f} s wall, {s['steps'] / wall:,.0f} steps/s)",
        f"  items: {s['items_total']} arrived, {s['items_collected']} collected, "
        f"{s['items_lost']} lost, {s['items_in_flight']} in flight "
        f"({s['items_on_belt']} on the belt, {s['items_carried']} carried)",
        f"  lost ratio: {s['lost_ratio']:.4f} ({pct:.1f}% of the items whose fate is decided)",
        f"  robots by state at the end: {states}",
        f"  overlapping robot pairs: mean {s['overlap_pairs_mean']:.3f}, "
        f"max {s['overlap_pairs_max']} (contact: {s['contact']})",
        f"  crowding: {s['contacts_mean']:.2f} pairs in contact on average (max "
        f"{s['contacts_max']}); speed achieved / commanded {s['speed_ratio_mean']:.3f}; "
        f"{100 * s['stalled_share']:.1f}% of moves stalled, longest stall {s['longest_stall_s']:.1f} s",
        f"  idle fleet: covers {100 * s['coverage_mean']:.0f}% of the working area on average; "
        f"{100 * s['s1_lower_share']:.0f}% of s1 robots in its lower half (uniform: 50%)",
        f"  r_perc (Eq. 10) {s['r_perc']:.4f} L, r_perc_ea {s['r_perc_ea']:.4f} L",
    ]
    if s["policy"] != "paper" or s["failures"] or s["repairs"]:  # (beyond the paper)
        lines.append(f"  allocation: {s['policy']}; failures {s['failures']}, repairs "
                     f"{s['repairs']}, robots failed at the end {s['robots_by_state']['failed']}, "
                     f"carried items dropped by failures {s['items_dropped']}")
    if s["closed_loop"]:  # (the controller fed by a camera, docs/controller.md)
        lines.append(f"  closed loop: grips missed {s['grip_misses']}, robots lost from view "
                     f"{s['tracks_lost']}")
    if trace is not None:
        lines.append(f"  trace written to {trace}")
    return "\n".join(lines)

