"""The bridge's line format, schema v1: frames in, commands out, as JSON lines.

A camera or tracker writes one *frame* line per control tick (``{"v": 1, "t": ..., "robots":
[{"id", "x", "y"}, ...], "items": [...]}``), optionally after one *setup* line (``{"v": 1,
"setup": {"seed": ..., "parameters": {...}}}``); the controller answers each good frame with one
*command* line (every tracked robot's velocity, state and item, the tick's events, the warnings).
``docs/bridge.md`` documents every field. ``parse_line`` reads a line, or raises ``LineError``
naming the field and the problem (not JSON, a missing or mistyped field, NaN or infinity, another
schema version); ``setup_line``, ``frame_line`` and ``command_line`` write them, strict JSON
(never a NaN). ``write_frames`` writes the trace of a closed-loop run, which ``fleet control
--replay`` reads back. ``fleet control`` (``cli/control.py``) runs the loop around these.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from agents.state import State
from model.files import atomic_write

#: the schema's major version: a line with another ``v`` is refused (docs/bridge.md)
SCHEMA = 1

#: the states as the command lines name them ("s1".."s4")
_LABELS = {state: state.label for state in State}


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


def frame_of(t, robot_ids, robot_xy, item_ids, item_xy):
    """The ``control.controller.Frame`` of a parsed frame line (``parse_line``'s content)."""
    from control.controller import Frame  # (here, not above: the controller loads Mesa)

    return Frame(t, robot_ids, np.array(robot_xy, dtype=float).reshape(-1, 2),
                 item_ids, np.array(item_xy, dtype=float).reshape(-1, 2))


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


def command_line(controller, commands) -> tuple[str, list[str]]:
    """``command_record`` as a schema-v1 command line."""
    record, problems = command_record(controller, commands)
    return _dumps(record), problems


# -- a closed-loop run's trace ----------------------------------------------------------------------
def write_frames(path: str | Path, model) -> int:
    """Write the setup line and the frames the closed loop's controller got (``model.frame_log``)
    to ``path``, atomically; returns the number of frames. Raises ``OSError`` if it cannot."""

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(setup_line(model.p, model.seed) + "\n")
            for frame in model.frame_log:
                fh.write(frame_line(frame) + "\n")

    atomic_write(path, write)
    return len(model.frame_log)
