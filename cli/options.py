"""What several commands read from the command line: parameter values (``--config``, ``--set
NAME=VALUE`` and the options of their own, such as ``--robots``) and output files checked before
a run. Bad input raises ``UsageError``: one line on stderr, exit status 2."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

from batch.config import read_parameter_file
from model.parameters import ParameterError, Parameters, unknown_name_message


class UsageError(Exception):
    """Bad input from the user: reported in one line, exit status 2."""


#: the parameters that have an option of their own besides --set
OWN_OPTIONS = {"n_robots": "--robots", "duration": "--duration", "corridor_rule": "--corridor-rule"}


def parse_assignments(items: list[str]) -> dict[str, Any]:
    """``--set`` options, ``["n_robots=20", "belt_speed=0.08"]``, as typed values (each value
    checked on its own; the whole set when the ``Parameters`` are built)."""
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise UsageError(f"--set {item!r}: expected NAME=VALUE, e.g. --set belt_speed=0.08")
        if name not in Parameters.names():
            raise UsageError(f"--set {item!r}: {unknown_name_message(name)}")
        try:
            value = Parameters.parse_value(name, text)
        except ParameterError as err:
            raise UsageError(f"--set {item!r}: {err}") from None
        if name in out and out[name] != value:
            raise UsageError(f"--set {name} given twice ({out[name]} and {value}): give it once")
        out[name] = value
    return out


def given_once(assigned: dict, options: dict[str, str] = OWN_OPTIONS, **flags) -> None:
    """A parameter given by its own option and by ``--set`` too is refused: which one was meant
    cannot be guessed (``--robots 16 --set n_robots=20``)."""
    for name, value in flags.items():
        if value is not None and name in assigned:
            option = options[name]
            if isinstance(value, bool):  # --corridor-rule / --no-corridor-rule
                option = option if value else "--no-" + option[2:]
            else:
                option = f"{option} {value}"
            raise UsageError(f"{option} and --set {name}={assigned[name]} both set {name}: "
                             "give it once")


def parameter_values(config: str | None, assignments: list[str], **flags) -> dict:
    """The values ``resolve_parameters`` puts over the defaults, unchecked."""
    values = read_parameter_file(config) if config else {}
    assigned = parse_assignments(assignments)
    given_once(assigned, **flags)
    values.update({k: v for k, v in flags.items() if v is not None})
    values.update(assigned)
    return values


def resolve_parameters(config: str | None, assignments: list[str], **flags) -> Parameters:
    """Defaults, then the config file, then the dedicated flags or ``--set`` (not both)."""
    return Parameters.from_dict(parameter_values(config, assignments, **flags))


def writable_file(option: str, name: str) -> Path:
    """The output file ``name`` of ``option``, checked before the run: not a folder, in a folder
    that exists and can be written in."""
    path = Path(name)
    if path.is_dir():
        raise UsageError(f"{option} {name}: is a folder; give a file name")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise UsageError(f"{option} {name}: folder {parent} does not exist")
    try:  # try for real (permissions alone do not tell, e.g. for root or a read-only mount)
        fd, probe = tempfile.mkstemp(dir=parent, prefix=".fleet-probe-", suffix=".tmp")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise UsageError(f"{option} {name}: cannot write in folder {parent} "
                         f"({err.strerror or err})") from None
    return path


def with_layout(args) -> list[str]:
    """``--set`` items with ``--layout FILE`` as ``layout_file=FILE`` (given once)."""
    items = list(args.set)
    if getattr(args, "layout", None) is None:
        return items
    for item in items:
        if item.partition("=")[0].strip() == "layout_file":
            raise UsageError(f"--layout {args.layout} and --set {item.strip()} both set "
                             "layout_file: give it once")
    return [*items, f"layout_file={args.layout}"]
