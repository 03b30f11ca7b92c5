"""``fleet control``: the fleet's controller as a bridge for other processes (issue 16).

A camera process writes one *frame* per control tick as a JSON line on ``fleet control``'s stdin;
``fleet control`` answers each good frame with one *command* line on stdout (every tracked robot's
velocity, state and item, the tick's events, the warnings), flushed at once, so that robot drivers
in any language can act on it. ``fleet control --replay TRACE`` reads the frame lines from a file
instead, e.g. the frames a closed-loop run gave its controller (``fleet run --frames TRACE``).

The lines follow schema v1, documented field by field in ``docs/bridge.md`` (``SCHEMA``). A line
that cannot be used (not JSON, a missing or mistyped field, NaN or infinity, another schema version,
a time not after the last frame's, an id twice) gets one line on stderr,
``fleet control: line N: <the problem>``, no command line, and the controller goes on with the next
line, as if that frame had not come. Exit status: 0 when every line was used, 1 when some were
skipped (or an answer was not finite and its robot told to stop instead), 2 for bad options or an
unusable setup line (nothing is read then), 130 on Ctrl-C (quietly). Never a traceback.
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from agents.state import State
from cli.commands import UsageError, parameter_values, writable_file
from model.errors import InputError

#: the schema's major version: a line with another ``v`` is refused (docs/bridge.md)
SCHEMA = 1
#: the seed of the order robots decide in when neither --seed nor a setup line gives one
DEFAULT_SEED = 1

#: the states as the command lines name them ("s1".."s4")
_LABELS = {state: state.label for state in State}

EXIT_OK, EXIT_SKIPPED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


class LineError(Exception):
    """A line that cannot be used; the message (one line) names the field and the problem."""


class SetupError(LineError):
    """A setup line that cannot be used: fatal if it is the first line (the commands would be
    another controller's)."""


class _Literal:
    """What ``json`` makes of the literals NaN, Infinity and -Infinity (not JSON: RFC 8259), so
    that the field they stand in is named in the error."""

    __slots__ = ("text",)

    def __init__(self, text: str):
        self.text = text


_decoder = json.JSONDecoder(parse_constant=_Literal)


# -- reading lines --------------------------------------------------------------------------------
def _kind(value) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"a boolean ({'true' if value else 'false'})"
    if isinstance(value, str):
        return f"a string ({json.dumps(value)[:40]})"
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, _Literal):
        return value.text
    return f"{value!r}"


def _number(value, where: str) -> float:
    """``value`` as a finite float (JSON ints and floats; not booleans, NaN or infinities)."""
    kind = type(value)
    if kind is float:
        if value - value == 0.0:  # finite (inf - inf and nan - nan are nan)
            return value
        raise LineError(f"{where} is too large for a double (it reads as {value!r}): must be a "
                        "finite number")
    if kind is int:
        try:
            return float(value)
        except OverflowError:
            raise LineError(f"{where} = {str(value)[:20]}... is too large for a double: must be a "
                            "finite number") from None
    if kind is _Literal:
        raise LineError(f"{where} = {value.text}: not a JSON number (NaN and Infinity are not "
                        "JSON); must be a finite number")
    raise LineError(f"{where} must be a number, got {_kind(value)}")


def _objects(record: dict, key: str, what: str) -> tuple[list, list]:
    """The ids and (x, y) positions of ``record[key]``: a list of {"id", "x", "y"} objects."""
    if key not in record:
        raise LineError(f'no "{key}" (a list of {what}s, {{"id": ..., "x": ..., "y": ...}}; '
                        "[] if none)")
    entries = record[key]
    if type(entries) is not list:
        raise LineError(f'"{key}" must be a list of {what}s, got {_kind(entries)}')
    ids, xy = [], []
    for entry in entries:
        try:  # the usual case first: an object of an int or str id and two finite floats
            ident, x, y = entry["id"], entry["x"], entry["y"]
        except (TypeError, KeyError):
            ident = x = y = None
        if ((type(ident) is int or type(ident) is str) and type(x) is float and type(y) is float
                and x - x == 0.0 and y - y == 0.0):
            ids.append(ident)
            xy.append((x, y))
        else:
            ident, x, y = _object(entry, f"{key}[{len(ids)}]")
            ids.append(ident)
            xy.append((x, y))
    return ids, xy


def _object(entry, where: str) -> tuple:
    """(id, x, y) of one object, or the ``LineError`` that says what is wrong with it."""
    if type(entry) is not dict:
        raise LineError(f'{where} must be an object {{"id", "x", "y"}}, got {_kind(entry)}')
    for name in ("id", "x", "y"):
        if name not in entry:
            raise LineError(f'{where} has no "{name}"')
    ident = entry["id"]
    if type(ident) is not int and type(ident) is not str:
        raise LineError(f"{where}.id must be an integer or a string, got {_kind(ident)}")
    return ident, _number(entry["x"], f"{where}.x"), _number(entry["y"], f"{where}.y")


def parse_line(text: str):
    """One input line: ``("frame", (t, robot_ids, robot_xy, item_ids, item_xy))`` (ids and
    lists of (x, y)), or
    ``("setup", {"seed": ..., "parameters": {...}})``; raises ``LineError``."""
    try:
        record = _decoder.decode(text)
    except json.JSONDecodeError as err:
        raise LineError(f"not valid JSON ({err.msg} at column {err.colno})") from None
    except RecursionError:
        raise LineError("not usable JSON (nested too deeply)") from None
    if type(record) is not dict:
        raise LineError(f"a line must be a JSON object {{\"v\": {SCHEMA}, ...}}, got "
                        f"{_kind(record)}")
    if "v" not in record:
        raise LineError(f'no "v": every line gives its schema version, "v": {SCHEMA}')
    v = record["v"]
    if type(v) is not int:
        raise LineError(f'"v" (the schema version) must be the integer {SCHEMA}, got {_kind(v)}')
    if v != SCHEMA:
        raise LineError(f"schema version v = {v} is not supported: this fleet control reads "
                        f"v{SCHEMA} (docs/bridge.md)")
    if "setup" in record:
        return "setup", _setup(record["setup"])
    if "t" not in record:
        raise LineError('no "t" (the frame\'s time in seconds)')
    t = _number(record["t"], "t")
    return "frame", (t, *_objects(record, "robots", "robot"), *_objects(record, "items", "item"))


def _setup(setup) -> dict:
    if type(setup) is not dict:
        raise SetupError(f'"setup" must be an object {{"seed": ..., "parameters": {{...}}}}, got '
                        f"{_kind(setup)}")
    seed = setup.get("seed")
    if seed is not None and (type(seed) is not int or seed < 0):
        raise SetupError(f"setup.seed must be an integer >= 0, got {_kind(seed)}")
    parameters = setup.get("parameters", {})
    if type(parameters) is not dict:
        raise SetupError(f"setup.parameters must be an object, got {_kind(parameters)}")
    for name, value in parameters.items():
        if isinstance(value, _Literal) or (type(value) is float and not math.isfinite(value)):
            raise SetupError(f"setup.parameters.{name} = {_kind(value)}: must be finite")
    return {"seed": seed, "parameters": parameters}


# -- writing lines --------------------------------------------------------------------------------
_dumps = json.JSONEncoder(allow_nan=False).encode  # (a NaN would raise: none can get out)


def setup_line(parameters, seed: int) -> str:
    """The setup line of a trace: the controller's parameters and seed."""
    return _dumps({"v": SCHEMA, "setup": {"seed": int(seed), "parameters": parameters.to_dict()}})


def frame_line(frame) -> str:
    """A ``control.controller.Frame`` as a schema-v1 frame line."""
    robots = [{"id": i, "x": x, "y": y} for i, (x, y) in zip(frame.robot_ids, frame.robot_xy.tolist())]
    items = [{"id": i, "x": x, "y": y} for i, (x, y) in zip(frame.item_ids, frame.item_xy.tolist())]
    return _dumps({"v": SCHEMA, "t": float(frame.t), "robots": robots, "items": items})


def command_record(controller, commands) -> tuple[dict, list[str]]:
    """The command line's record of one tick's ``Commands`` and the problems found in it: a
    velocity that is not finite is replaced by (0, 0), the robot told to stop, with a warning."""
    problems = []
    velocity = commands.velocity
    if not np.isfinite(velocity).all():
        velocity = velocity.copy()
        for k in np.flatnonzero(~np.isfinite(velocity).all(axis=1)).tolist():
            vx, vy = velocity[k].tolist()
            problems.append(f"robot {commands.ids[k]!r}: the controller's velocity ({vx}, {vy}) "
                            "is not finite: told to stop (0, 0)")
            velocity[k] = 0.0
    tracked = controller.robots
    robots = []
    for rid, (vx, vy), state in zip(commands.ids, velocity.tolist(), commands.states):
        robot = tracked.get(rid)
        item = None if robot is None or robot.item is None else robot.item.unique_id
        robots.append({"id": rid, "vx": vx, "vy": vy, "state": _LABELS[state], "item": item})
    events = [{"kind": e.kind, "robot": e.robot, "item": e.item,
               "state": None if e.state is None else _LABELS[e.state]} for e in commands.events]
    record = {"v": SCHEMA, "t": commands.t, "robots": robots, "events": events,
              "warnings": [*commands.warnings, *problems]}
    return record, problems


def frame_of(frame_class, t, robot_ids, robot_xy, item_ids, item_xy):
    """The ``control.controller.Frame`` of a parsed frame line."""
    return frame_class(t, robot_ids, np.array(robot_xy, dtype=float).reshape(-1, 2),
                       item_ids, np.array(item_xy, dtype=float).reshape(-1, 2))


def command_line(controller, commands) -> tuple[str, list[str]]:
    record, problems = command_record(controller, commands)
    return _dumps(record), problems


# -- fleet run --frames ----------------------------------------------------------------------------
def check_frames_output(name: str) -> Path:
    """The file of ``fleet run --frames``, checked before the run (a folder that exists and can be
    written in)."""
    return writable_file("--frames", name)


def write_frames(path: Path, model) -> int:
    """Write the setup line and the frames the closed loop's controller got (``model.frame_log``)
    to ``path``; returns the number of frames."""
    from model.files import atomic_write

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(setup_line(model.p, model.seed) + "\n")
            for frame in model.frame_log:
                fh.write(frame_line(frame) + "\n")

    try:
        atomic_write(path, write)
    except OSError as err:
        raise UsageError(f"--frames {path}: could not write it ({err.strerror or err})") from None
    return len(model.frame_log)


# -- fleet control ---------------------------------------------------------------------------------
class Bridge:
    """The loop of ``fleet control``: lines in, command lines out (``feed``), errors to ``err``."""

    def __init__(self, base: dict, seed: int | None, out, err):
        from control.controller import Frame, FrameError

        self._frame, self._frame_error = Frame, FrameError
        self.base = base  # the command line's parameter values (--config, --robots, --set)
        self.seed = seed  # --seed, or None
        self.out, self.err = out, err
        self.controller = None
        self.lines = 0  # lines read
        self.answered = 0
        self.skipped = 0
        self.stopped = 0  # answers with a robot told to stop (its velocity was not finite)

    def _controller(self, setup: dict | None):
        from control.controller import FleetController
        from model.parameters import Parameters

        values = dict(setup["parameters"]) if setup else {}
        values.update(self.base)
        seed = self.seed
        if seed is None:
            seed = setup["seed"] if setup and setup["seed"] is not None else DEFAULT_SEED
        return FleetController(Parameters.from_dict(values), seed=seed)

    def _error(self, message: str) -> None:
        self.skipped += 1
        self.err.write(f"fleet control: line {self.lines}: {message}".replace("\n", " ") + "\n")
        self.err.flush()

    def feed(self, raw: bytes) -> None:
        """One input line (bytes, with or without its newline)."""
        self.lines += 1
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as err:
            self._error(f"not UTF-8 text (byte {err.start + 1})")
            return
        if not text.strip():
            return  # blank lines are allowed
        try:
            kind, content = parse_line(text)
        except SetupError as err:
            if self.controller is None:  # (fatal: the commands would be another controller's)
                raise UsageError(f"fleet control: line {self.lines}: {err}") from None
            kind = "setup"
        except LineError as err:
            self._error(str(err))
            if self.controller is None:  # (a setup line may no longer come)
                self.controller = self._controller(None)
            return
        if kind == "setup":
            if self.controller is not None:
                self._error("a setup line must be the first line; ignored")
                return
            try:
                self.controller = self._controller(content)
            except InputError as err:  # (a bad parameter: fatal, as above)
                raise UsageError(f"fleet control: line {self.lines}: setup: {err}") from None
            return
        if self.controller is None:
            self.controller = self._controller(None)
        try:
            commands = self.controller.tick(frame_of(self._frame, *content))
        except self._frame_error as err:
            self._error(str(err))
            return
        except Exception as err:  # a bug: reported in one line, and the bridge goes on
            self._error(f"the controller failed on this frame ({type(err).__name__}: {err}); "
                        "skipped (a bug: please report it with the trace)")
            return
        line, problems = command_line(self.controller, commands)
        self.out.write(line + "\n")
        self.out.flush()
        self.answered += 1
        if problems:
            self.stopped += 1
            for problem in problems:
                self.err.write(f"fleet control: line {self.lines}: {problem}\n")
            self.err.flush()

    def status(self) -> int:
        return EXIT_SKIPPED if self.skipped or self.stopped else EXIT_OK


def command_line_values(args) -> dict:
    """The parameter values of the command line: --config, then --robots / --corridor-rule or
    --set (not both), checked now (bad values exit 2 before any line is read)."""
    from model.parameters import Parameters

    values = parameter_values(args.config, args.set, n_robots=args.robots,
                              corridor_rule=args.corridor_rule)
    Parameters.from_dict(values)  # raises ParameterError (exit 2) on a bad value
    return values


def _open_replay(name: str):
    try:
        return open(name, "rb")
    except FileNotFoundError:
        raise UsageError(f"--replay {name}: not found") from None
    except IsADirectoryError:
        raise UsageError(f"--replay {name}: is a folder, not a file of frame lines") from None
    except OSError as err:
        raise UsageError(f"--replay {name}: cannot be read ({err.strerror or err})") from None


def cmd_control(args) -> int:
    """Run the controller as a bridge: frames as JSON lines in, commands as JSON lines out.

    Reads one frame per line (schema v1: {"v": 1, "t": ..., "robots": [{"id", "x", "y"}, ...],
    "items": [...]}) from stdin, or from a file with --replay, and writes one command line per good
    frame ({"v": 1, "t": ..., "robots": [{"id", "vx", "vy", "state", "item"}, ...], "events": [...],
    "warnings": [...]}) to stdout, flushed. A bad line gets one line on stderr and is skipped.
    Exit status 0 if every line was used, 1 if some were skipped, 2 for bad options
    (docs/bridge.md)."""
    if args.seed is not None and args.seed < 0:
        raise UsageError(f"--seed {args.seed}: must be an integer >= 0")
    base = command_line_values(args)
    source = _open_replay(args.replay) if args.replay else sys.stdin.buffer
    bridge = Bridge(base, args.seed, sys.stdout, sys.stderr)
    try:
        with source:
            for raw in source:
                bridge.feed(raw)
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader went away: stop as at the end of the input
        try:  # (and keep Python from complaining when it flushes stdout at exit)
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except OSError:
            pass
    return bridge.status()
