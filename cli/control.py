"""``fleet control``: the fleet's controller as a bridge for other processes.

A camera process writes one *frame* per control tick as a JSON line on ``fleet control``'s stdin;
``fleet control`` answers each good frame with one *command* line on stdout (every tracked robot's
velocity, state and item, the tick's events, the warnings), flushed at once, so that robot drivers
in any language can act on it. ``fleet control --replay TRACE`` reads the frame lines from a file
instead, e.g. the frames a closed-loop run gave its controller (``fleet run --frames TRACE``).

The lines follow schema v1 (``control.bridge``, documented field by field in ``docs/bridge.md``).
A line that cannot be used (not JSON, a missing or mistyped field, NaN or infinity, another schema
version, a time not after the last frame's, an id twice) gets one line on stderr,
``fleet control: line N: <the problem>``, no command line, and the controller goes on with the next
line, as if that frame had not come. Exit status: 0 when every line was used, 1 when some were
skipped (or an answer was not finite and its robot told to stop instead), 2 for bad options or an
unusable setup line (nothing is read then), 130 on Ctrl-C (quietly). Never a traceback.
"""

from __future__ import annotations

import os
import sys

from cli.options import UsageError, parameter_values, with_layout
from control.bridge import LineError, SetupError, command_line, frame_of, parse_line
from model.errors import InputError

#: the seed of the order robots decide in when neither --seed nor a setup line gives one
DEFAULT_SEED = 1

EXIT_OK, EXIT_SKIPPED, EXIT_INTERRUPTED = 0, 1, 130


class Bridge:
    """The loop of ``fleet control``: lines in, command lines out (``feed``), errors to ``err``."""

    def __init__(self, base: dict, seed: int | None, out, err):
        from control.controller import FrameError  # (here: the controller loads Mesa)

        self._frame_error = FrameError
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
            kind, content = "setup", None
        except LineError as err:
            self._error(str(err))
            if self.controller is None:  # (a setup line may no longer come)
                self.controller = self._controller(None)
            return
        if kind == "setup":
            self._setup(content)
        else:
            self._answer(content)

    def _setup(self, setup: dict | None) -> None:
        """A setup line: the controller's parameters and seed, if it is the first line."""
        if self.controller is not None:
            self._error("a setup line must be the first line; ignored")
            return
        try:
            self.controller = self._controller(setup)
        except InputError as err:  # (a bad parameter: fatal, as above)
            raise UsageError(f"fleet control: line {self.lines}: setup: {err}") from None

    def _answer(self, frame: tuple) -> None:
        """A frame line: one tick of the controller, and its command line on ``out``."""
        if self.controller is None:
            self.controller = self._controller(None)
        try:
            commands = self.controller.tick(frame_of(*frame))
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

    values = parameter_values(args.config, with_layout(args), n_robots=args.robots,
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
