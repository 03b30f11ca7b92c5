"""The ``fleet`` command line.

``fleet run`` runs one simulation and prints a summary (``--json`` for one JSON object).
Bad input prints one line on stderr and exits with status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import sys
import time
from pathlib import Path

from batch.config import ConfigError, parse_assignments, read_parameter_file
from model import kernels
from model.parameters import ParameterError, Parameters

EXIT_USAGE = 2


class UsageError(Exception):
    """Bad input from the user: reported in one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line instead of argparse's usage block
        raise UsageError(f"{self.prog}: {message} (see '{self.prog} --help')")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="fleet", description="Simulator of a fleet of upside-down robots "
                     "picking items off a conveyor belt (Formigli et al.).")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run one simulation and print a summary",
                         description="Run one simulation and print a summary.")
    run.add_argument("--robots", type=int, metavar="N", help="number of robots (n_robots)")
    run.add_argument("--seed", type=int, metavar="S",
                     help="random seed, an integer >= 0 (default: a fresh one, printed)")
    run.add_argument("--duration", type=float, metavar="SECONDS", help="simulated run length")
    run.add_argument("--corridor-rule", action=argparse.BooleanOptionalAction, default=None,
                     help="forbid s3 robots the inlet corridor (default: on, as in §4)")
    run.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                     help="set any parameter (repeatable); see docs/parameters.md")
    run.add_argument("--config", metavar="FILE.toml", help="parameter file (TOML)")
    run.add_argument("--json", action="store_true", help="print one JSON object")
    run.add_argument("--trace", metavar="FILE", help="write the per-step agent table "
                     "(.parquet or .csv)")
    run.set_defaults(func=cmd_run)

    sweep = sub.add_parser("sweep", help="run a grid of configurations x replicates",
                           description="Run a grid of parameter combinations x replicates into a "
                           "resumable results folder (one row per run in runs.parquet/runs.csv).")
    sweep.add_argument("--config", metavar="FILE.toml", help="experiment file (see "
                       "experiments/paper_fig4.toml)")
    sweep.add_argument("--robots", metavar="SPEC", help="fleet sizes: 4:34:2 (stop included) "
                       "or 4,8,16")
    sweep.add_argument("--replicates", type=int, metavar="N", help="replicates per configuration")
    sweep.add_argument("--rule", choices=("on", "off", "both"), help="corridor rule")
    sweep.add_argument("--duration", type=float, metavar="SECONDS", help="simulated run length")
    sweep.add_argument("--seed", type=int, metavar="S", help="seed of replicate 0; replicate r "
                       "uses S + r (default 1)")
    sweep.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                       help="fix any other parameter (repeatable)")
    sweep.add_argument("--series", nargs="?", const=",".join(DEFAULT_SERIES), metavar="VARS",
                       help="also keep a time series of these model variables (comma list; "
                       "default: the item counts, lost_ratio, robots per state)")
    sweep.add_argument("--processes", type=int, metavar="N", help="parallel processes "
                       "(default: all cores)")
    sweep.add_argument("--scheduler", metavar="ADDRESS", help="run on Dask: 'local' (a "
                       "LocalCluster of --processes workers on this machine) or a running "
                       "scheduler's tcp://HOST:PORT (docs/distributed.md); default: local processes")
    sweep.add_argument("--out", metavar="DIR", help="results folder (default: the experiment "
                       "file's `out`, else results/NAME)")
    sweep.add_argument("--name", help="experiment name")
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar")
    sweep.set_defaults(func=cmd_sweep)

    report = sub.add_parser("report", help="figures and tables from a results folder",
                            description="Write summary.csv/.md, Fig. 4a/4b (boxplots) and Fig. 4c "
                            "(a congestion snapshot) into a results folder.")
    report.add_argument("folder", metavar="DIR")
    report.add_argument("--no-fig4c", action="store_true", help="skip the Fig. 4c replay")
    report.set_defaults(func=cmd_report)

    reproduce = sub.add_parser("reproduce", help="reproduce the paper's Fig. 4 (the main job)",
                               description="Run the paper's sweep (4..34 robots, 7 replicates, "
                               "rule off and on, 600 s) and write results, figures and tables.")
    reproduce.add_argument("--out", metavar="DIR", help="results folder (default "
                           "results/paper_fig4, or results/paper_fig4_quick with --quick)")
    reproduce.add_argument("--quick", action="store_true", help="a reduced sweep (4 sizes, 2 "
                           "replicates, 180 s) for a first look and the tests")
    reproduce.add_argument("--processes", type=int, metavar="N", help="parallel processes "
                           "(default: all cores)")
    reproduce.add_argument("--scheduler", metavar="ADDRESS", help="run on Dask: 'local' or "
                           "tcp://HOST:PORT (docs/distributed.md)")
    reproduce.add_argument("--no-progress", action="store_true", help="no progress bar")
    reproduce.set_defaults(func=cmd_reproduce)

    app = sub.add_parser("app", help="the live browser app (Solara)",
                         description="Serve the live browser app: watch, step and tune a fleet.")
    app.add_argument("--host", default="127.0.0.1", help="interface to listen on (default "
                     "127.0.0.1: this machine only)")
    app.add_argument("--port", type=int, default=8765, help="port (default 8765)")
    app.set_defaults(func=cmd_app)

    params = sub.add_parser("params", help="list every parameter with its default and unit",
                            description="List every parameter with its default, unit and meaning.")
    params.set_defaults(func=cmd_params)
    return parser


def resolve_parameters(config: str | None, assignments: list[str], **flags) -> Parameters:
    """Defaults, then the config file, then the dedicated flags, then ``--set`` (last wins)."""
    values = read_parameter_file(config) if config else {}
    values.update({k: v for k, v in flags.items() if v is not None})
    values.update(parse_assignments(assignments))
    return Parameters.from_dict(values)


def cmd_run(args) -> int:
    from model.fleet import FleetModel  # imported here so that errors in options come fast

    if args.seed is not None and args.seed < 0:
        raise UsageError(f"--seed {args.seed}: must be an integer >= 0")
    trace = _check_output(args.trace) if args.trace else None
    p = resolve_parameters(args.config, args.set, n_robots=args.robots, duration=args.duration,
                           corridor_rule=args.corridor_rule)
    if trace is not None:
        p = p.replace(trace=True, record_every=1)
    seed = args.seed if args.seed is not None else secrets.randbelow(2**32)
    started = time.perf_counter()
    model = FleetModel(p, rng=seed)
    summary = model.run()
    wall = time.perf_counter() - started
    if trace is not None:
        try:
            _write_trace(model, trace)
        except OSError as err:
            raise UsageError(f"--trace {trace}: could not write it ({err.strerror or err})") from None
    if args.json:
        print(json.dumps({**summary, "parameters": p.to_dict()}, sort_keys=False))
    else:
        print(_human_summary(summary, wall, trace))
    return 0


DEFAULT_SERIES = ("items_total", "items_collected", "items_lost", "items_in_flight", "lost_ratio",
                  "robots_s1", "robots_s2", "robots_s3", "robots_s4", "overlap_pairs")


def build_experiment(args):
    """The experiment of ``fleet sweep``: the --config file, then the options on top."""
    from batch.experiment import Experiment, parse_robots

    exp = Experiment.from_toml(args.config) if args.config else Experiment()
    if args.name:
        exp.name = args.name
    if args.robots is not None:
        exp.fixed.pop("n_robots", None)
        exp.sweep["n_robots"] = parse_robots(args.robots)
    if args.rule is not None:
        exp.fixed.pop("corridor_rule", None)
        exp.sweep["corridor_rule"] = {"on": [True], "off": [False], "both": [False, True]}[args.rule]
    for name, value in parse_assignments(args.set).items():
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
    _files_only()
    from analysis.report import write_report

    result = write_report(args.folder, fig4c=not args.no_fig4c)
    _print_report(result, Path(args.folder))
    return 0


def cmd_reproduce(args) -> int:
    from importlib.resources import files

    _files_only()
    from analysis.report import write_report
    from batch.experiment import Experiment

    processes = _processes(args.processes)
    name = "paper_fig4_quick" if args.quick else "paper_fig4"
    out = Path(args.out or f"results/{name}")
    exp = Experiment.from_toml(files("batch") / "experiments" / f"{name}.toml")
    runs, table, wall = _run_sweep(exp, str(out), processes, not args.no_progress, args.scheduler)
    command = "fleet reproduce" + (" --quick" if args.quick else "")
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


def app_command(host: str, port: int) -> tuple[list[str], dict[str, str]]:
    """The ``solara run`` command line and environment of ``fleet app`` (offline, no telemetry)."""
    import importlib.util

    spec = importlib.util.find_spec("app")
    if spec is None or spec.origin is None:
        raise UsageError("fleet app: app.py is not installed (pip install -e . in the checkout)")
    solara = Path(sys.executable).parent / "solara"
    cmd = [str(solara), "run", spec.origin, "--host", host, "--port", str(port), "--no-open",
           "--production", "--no-check-version"]
    env = {**os.environ, "SOLARA_TELEMETRY_MIXPANEL_ENABLE": "False", "MPLBACKEND": "Agg"}
    return cmd, env


def cmd_app(args) -> int:
    import socket
    import subprocess

    if not 0 < args.port < 65536:
        raise UsageError(f"--port {args.port}: must be between 1 and 65535")
    try:
        with socket.create_server((args.host, args.port)):
            pass
    except OSError as err:
        raise UsageError(f"--host {args.host} --port {args.port}: cannot listen there "
                         f"({err.strerror or err}); choose another port or host") from None
    cmd, env = app_command(args.host, args.port)
    print(f"fleet app: serving on http://{args.host}:{args.port}/ (Ctrl-C to stop)", flush=True)
    try:
        return subprocess.call(cmd, env=env)
    except KeyboardInterrupt:
        return 0


def cmd_params(args) -> int:
    from dataclasses import fields

    for f in fields(Parameters):
        m = f.metadata
        unit = f" {m['unit']}" if m["unit"] else ""
        print(f"{f.name:20s} {f.default!s:>8}{unit:8s} {m['doc']}  [{m['source']}]")
    return 0


def _check_output(name: str) -> Path:
    path = Path(name)
    if path.suffix.lower() not in (".parquet", ".csv"):
        raise UsageError(f"--trace {name}: the file name must end in .parquet or .csv")
    if path.is_dir():
        raise UsageError(f"--trace {name}: is a folder; give a file name")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise UsageError(f"--trace {name}: folder {parent} does not exist")
    try:  # try for real (permissions alone do not tell, e.g. for root or a read-only mount)
        import tempfile

        fd, probe = tempfile.mkstemp(dir=parent, prefix=".fleet-probe-", suffix=".tmp")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise UsageError(f"--trace {name}: cannot write in folder {parent} "
                         f"({err.strerror or err})") from None
    return path


def trace_frame(model):
    """The per-step agent table: step, time_s, agent_id, kind, state, x, y."""
    df = model.datacollector.get_agent_vars_dataframe().reset_index()
    df = df.rename(columns={"Step": "step", "AgentID": "agent_id"})
    df["step"] = df["step"].astype("int64")
    df.insert(1, "time_s", df["step"] / model.p.steps_per_second)
    return df[["step", "time_s", "agent_id", "kind", "state", "x", "y"]]


def _write_trace(model, path: Path) -> None:
    from batch.files import atomic_write

    df = trace_frame(model)
    if path.suffix.lower() == ".csv":
        atomic_write(path, lambda tmp: df.to_csv(tmp, index=False))
    else:
        atomic_write(path, lambda tmp: df.to_parquet(tmp, index=False))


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
        f"max {s['overlap_pairs_max']}",
        f"  r_perc (Eq. 10) {s['r_perc']:.4f} L, r_perc_ea {s['r_perc_ea']:.4f} L",
    ]
    if trace is not None:
        lines.append(f"  trace written to {trace}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        kernels.default_backend()  # a bad FLEET_KERNEL fails here, not inside every run
        return args.func(args)
    except (UsageError, ParameterError, ConfigError, kernels.KernelError) as err:
        print(f"fleet: error: {err}" if not str(err).startswith("fleet") else f"{err}",
              file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("fleet: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
