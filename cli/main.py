"""The ``fleet`` command's options and its entry point (the console script ``fleet``)."""

from __future__ import annotations

import argparse
import inspect
import sys

from cli import commands, control
from cli.commands import DEFAULT_SERIES
from cli.options import UsageError
from model.errors import InputError, MesaVersionError

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line instead of argparse's usage block
        raise UsageError(f"{self.prog}: {message} (see '{self.prog} --help')")


def _command(sub, name: str, func):
    """The sub-command ``name`` done by ``func``: its docstring is the command's description and
    its first line the one-line help of ``fleet --help``."""
    doc = inspect.cleandoc(func.__doc__)
    parser = sub.add_parser(name, help=doc.splitlines()[0].rstrip("."), description=doc)
    parser.set_defaults(func=func)
    return parser


def _add_layout_option(p) -> None:
    p.add_argument("--layout", metavar="FILE", help="a layout file of cells (TOML, docs/layouts.md), "
                   "e.g. layouts/paper_upper.toml; the same as --set layout_file=FILE")


def _add_parameter_options(p, what: str) -> None:
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help=f"{what} any parameter (repeatable); see docs/parameters.md")
    _add_layout_option(p)
    p.add_argument("--duration", type=float, metavar="SECONDS", help="simulated run length")


def _add_runner_options(p) -> None:
    """Where and how the runs of a sweep run (``fleet sweep``, ``reproduce``, ``sensitivity``,
    ``study``)."""
    p.add_argument("--processes", type=int, metavar="N", help="parallel processes "
                   "(default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on Dask: 'local' (a LocalCluster "
                   "of --processes workers on this machine) or a running scheduler's "
                   "tcp://HOST:PORT (docs/distributed.md); default: local processes")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _run(sub) -> None:
    run = _command(sub, "run", commands.cmd_run)
    run.add_argument("--robots", type=int, metavar="N", help="number of robots (n_robots)")
    run.add_argument("--seed", type=int, metavar="S",
                     help="random seed, an integer >= 0 (default: a fresh one, printed)")
    run.add_argument("--corridor-rule", action=argparse.BooleanOptionalAction, default=None,
                     help="forbid s3 robots the inlet corridor (default: on, as in §4)")
    _add_parameter_options(run, "set")
    run.add_argument("--config", metavar="FILE.toml", help="parameter file (TOML)")
    run.add_argument("--json", action="store_true", help="print one JSON object")
    run.add_argument("--trace", metavar="FILE", help="write the per-step agent table "
                     "(.parquet or .csv)")
    run.add_argument("--frames", metavar="FILE", help="closed loop: write the frames the "
                     "controller got as JSON lines, for fleet control --replay (docs/bridge.md)")


def _sweep(sub) -> None:
    sweep = _command(sub, "sweep", commands.cmd_sweep)
    sweep.add_argument("--config", metavar="FILE.toml", help="experiment file (see "
                       "experiments/paper_fig4.toml)")
    sweep.add_argument("--robots", metavar="SPEC", help="fleet sizes: 4:34:2 (stop included) "
                       "or 4,8,16")
    sweep.add_argument("--replicates", type=int, metavar="N", help="replicates per configuration")
    sweep.add_argument("--rule", choices=("on", "off", "both"), help="corridor rule")
    sweep.add_argument("--seed", type=int, metavar="S", help="seed of replicate 0; replicate r "
                       "uses S + r (default 1)")
    _add_parameter_options(sweep, "fix")
    sweep.add_argument("--series", nargs="?", const=",".join(DEFAULT_SERIES), metavar="VARS",
                       help="also keep a time series of these model variables (comma list; "
                       "default: the item counts, lost_ratio, robots per state)")
    _add_runner_options(sweep)
    sweep.add_argument("--out", metavar="DIR", help="results folder (default: the experiment "
                       "file's `out`, else results/NAME)")
    sweep.add_argument("--name", help="experiment name")


def _report(sub) -> None:
    report = _command(sub, "report", commands.cmd_report)
    report.add_argument("folder", metavar="DIR")
    report.add_argument("--no-fig4c", action="store_true", help="skip the Fig. 4c replay")


def _reproduce(sub) -> None:
    reproduce = _command(sub, "reproduce", commands.cmd_reproduce)
    reproduce.add_argument("--out", metavar="DIR", help="results folder (default "
                           "results/paper_fig4, or results/paper_fig4_quick with --quick)")
    reproduce.add_argument("--quick", action="store_true", help="a reduced sweep (4 sizes, 2 "
                           "replicates, 180 s) for a first look and the tests")
    reproduce.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                           help="hold a parameter at another value in every run of the sweep "
                           "(repeatable; not n_robots or corridor_rule, which it sweeps), e.g. "
                           "--set motion_noise=0 for the paper's exact actuation")
    _add_layout_option(reproduce)
    _add_runner_options(reproduce)


def _sensitivity(sub) -> None:
    sens = _command(sub, "sensitivity", commands.cmd_sensitivity)
    sens.add_argument("--config", metavar="FILE.toml", required=True, help="sensitivity design "
                      "(see experiments/sensitivity_morris.toml)")
    sens.add_argument("--quick", action="store_true", help="the design's [quick] version (a "
                      "small sample and short runs, for a first look and CI)")
    sens.add_argument("--out", metavar="DIR", help="results folder (default: the file's `out`, "
                      "else results/NAME)")
    _add_runner_options(sens)
    _add_layout_option(sens)


def _calibrate(sub) -> None:
    cal = _command(sub, "calibrate", commands.cmd_calibrate)
    cal.add_argument("--config", metavar="FILE.toml", required=True, help="search file (see "
                     "experiments/calibration/search_crowding.toml)")
    cal.add_argument("--out", metavar="DIR", help="results folder (default: the file's `out`, "
                     "else results/NAME)")
    _add_runner_options(cal)


def _study(sub) -> None:
    from analysis.studies import STUDY_NAMES  # the studies' registry (it imports no pandas)

    study = _command(sub, "study", commands.cmd_study)
    study.add_argument("study", choices=STUDY_NAMES, metavar="NAME",
                       help="the study: " + ", ".join(STUDY_NAMES))
    study.add_argument("--out", metavar="DIR", help="results folder (default results/study_NAME, "
                       "or results/study_NAME_quick with --quick)")
    study.add_argument("--quick", action="store_true", help="a reduced study (few sizes, 2 "
                       "replicates, 120 s) for a first look and the tests")
    _add_runner_options(study)
    _add_layout_option(study)


def _app(sub) -> None:
    app = _command(sub, "app", commands.cmd_app)
    app.add_argument("--host", default="127.0.0.1", help="interface to listen on (default "
                     "127.0.0.1: this machine only)")
    app.add_argument("--port", type=int, default=8765, help="port (default 8765)")
    app.add_argument("--status", metavar="FILE", help="write the server's sessions, models "
                     "(steps) and memory to FILE as JSON every 0.5 s (docs/app.md)")


def _control(sub) -> None:
    ctl = _command(sub, "control", control.cmd_control)
    ctl.add_argument("--replay", metavar="TRACE", help="read the frame lines from this file "
                     "(e.g. from fleet run --frames) instead of stdin")
    ctl.add_argument("--seed", type=int, metavar="S", help="seed of the order robots decide in, "
                     "an integer >= 0 (default: the trace's setup line, else 1)")
    ctl.add_argument("--robots", type=int, metavar="N", help="fleet size n_robots (Eq. 10)")
    ctl.add_argument("--corridor-rule", action=argparse.BooleanOptionalAction, default=None,
                     help="forbid s3 robots the inlet corridor (default: on, as in §4)")
    ctl.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                     help="set any parameter (repeatable; over the setup line's); see "
                     "docs/parameters.md")
    ctl.add_argument("--config", metavar="FILE.toml", help="parameter file (TOML)")
    _add_layout_option(ctl)


def _params(sub) -> None:
    _command(sub, "params", commands.cmd_params)


def _layout(sub) -> None:
    layout = _command(sub, "layout", commands.cmd_layout)
    layout.add_argument("action", choices=("check", "draw", "write"), help="check: whether FILE "
                        "makes a floor the simulator runs; draw: a picture of it like Fig. 2a; "
                        "write: FILE, the floor the parameters (--set) build, e.g. --set belts=4")
    layout.add_argument("file", metavar="FILE", help="a layout file (TOML, docs/layouts.md)")
    layout.add_argument("--robots", type=int, metavar="N", help="check: also whether N robots "
                        "fit (default: the parameters' 16)")
    layout.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="check and draw with another parameter (repeatable), e.g. "
                        "--set corridor_rule=false")
    layout.add_argument("--out", metavar="FILE", help="draw: the picture (.png, .svg or .pdf; "
                        "default FILE's name with .png, in the current folder)")


#: the sub-commands, in the order of ``fleet --help``
COMMANDS = (_run, _sweep, _report, _reproduce, _sensitivity, _calibrate, _study, _app, _control,
            _layout, _params)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="fleet", description="Simulator of a fleet of upside-down robots "
                     "picking items off a conveyor belt (Formigli et al.).")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return args.func(args)
    except (UsageError, InputError, MesaVersionError) as err:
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
