"""``fleet control``, the controller as a bridge (docs/bridge.md), end to end in
subprocesses: frame lines in, command lines out; bad lines reported in one stderr line each and
skipped without changing the controller; ``fleet run --frames`` traces replayed to the run's own
commands; exit statuses; no traceback, no NaN."""

import json
import math
import signal
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from cli.control import Bridge
from cli.options import UsageError, writable_file
from control import model_class
from control.bridge import command_line, command_record, parse_line
from control.controller import FleetController, Frame
from model.parameters import Parameters

ROOT = Path(__file__).resolve().parents[1]
FLEET = str(Path(sys.executable).parent / "fleet")
EXAMPLE = ROOT / "docs" / "examples" / "frames.jsonl"


def control(*args, input=None):
    """``fleet control ARGS`` with ``input`` (str or bytes) on stdin."""
    text = not isinstance(input, bytes)
    return subprocess.run([FLEET, "control", *args], input=input, capture_output=True, text=text,
                          timeout=120)


def strict(line: str) -> dict:
    """A command line as strict JSON: NaN or Infinity anywhere fails the test."""
    def refuse(literal):
        raise AssertionError(f"{literal} in a command line: {line[:200]}")

    return json.loads(line, parse_constant=refuse)


def frame(t, robots=(), items=(), **extra) -> str:
    return json.dumps({"v": 1, "t": t, "robots": [{"id": i, "x": x, "y": y} for i, x, y in robots],
                       "items": [{"id": i, "x": x, "y": y} for i, x, y in items], **extra})


def good_frames() -> list[tuple]:
    """30 frames (20 per s) in which robots and items come and go: robot 1 engages item "a"
    below it, robot "r3" vanishes after frame 3 and is forgotten once unseen for
    track_timeout (1 s), robot 4 appears at frame 10, robot "far" is off the navigation area,
    item "b" appears at frame 5 and is unseen from frame 15."""
    frames = []
    for k in range(30):
        t = round(0.05 * k, 10)
        robots = [(1, 0.5, 0.5), (2, 0.2 + 0.002 * k, 0.8), (9, 0.8, 0.2)]
        if k < 3:
            robots.append(("r3", 0.8, 0.9))
        if k >= 10:
            robots.append((4, 0.1, 0.3))
        if k == 0:
            robots.append(("far", 3.0, 0.5))
        items = [("a", 0.52, 0.3 + 0.0025 * k)]
        if 5 <= k < 15:
            items.append(("b", 0.2, -0.4 + 0.0025 * k))
        frames.append((t, robots, items))
    return frames


#: bad lines, each with a fragment of its stderr line; ``T`` is replaced by a time after the last
#: good frame's, ``LAST`` by the last good frame's time, ``EARLIER`` by an earlier one
BAD = [
    ("this is not json", "not valid JSON"),
    ('{"v": 1, "t": T, "robots": [{"id": 1, "x": 0.5, "y": 0.5}]', "not valid JSON"),
    ('{"v": 1, "t": T, "robots": []}', 'no "items"'),
    ('{"v": 1, "t": T, "robots": [{"id": 1, "x": 0.5}], "items": []}', 'robots[0] has no "y"'),
    ('{"v": 1, "t": T, "robots": [{"id": 1, "x": NaN, "y": 0.5}], "items": []}',
     "robots[0].x = NaN: not a JSON number"),
    ('{"v": 1, "t": Infinity, "robots": [], "items": []}', "t = Infinity: not a JSON number"),
    ('{"v": 1, "t": T, "robots": [], "items": [{"id": "a", "x": 0.5, "y": 1e999}]}',
     "items[0].y is too large for a double"),
    ('{"v": 2, "t": T, "robots": [], "items": []}', "schema version v = 2 is not supported"),
    ('{"t": T, "robots": [], "items": []}', 'no "v"'),
    ('{"v": "1", "t": T, "robots": [], "items": []}', '"v" (the schema version) must be'),
    ('[1, 2, 3]', "must be a JSON object"),
    ('{"v": 1, "t": T, "robots": [{"id": 1.5, "x": 0.5, "y": 0.5}], "items": []}',
     "robots[0].id must be an integer or a string, got 1.5"),
    ('{"v": 1, "t": T, "robots": [{"id": 1, "x": "0.5", "y": 0.5}], "items": []}',
     "robots[0].x must be a number"),
    ('{"v": 1, "t": T, "robots": {"id": 1}, "items": []}', '"robots" must be a list'),
    ('{"v": 1, "t": true, "robots": [], "items": []}', "t must be a number, got a boolean"),
    ('{"v": 1, "t": T, "robots": [{"id": 1, "x": 0.9, "y": 0.9}, {"id": 1, "x": 0.1, "y": 0.1}],'
     ' "items": []}', "robot id 1 appears twice"),
    ('{"v": 1, "t": T, "robots": [], "items": [{"id": "a", "x": 0.5, "y": 0.4}, '
     '{"id": "a", "x": 0.6, "y": 0.4}]}', "item id 'a' appears twice"),
    ('{"v": 1, "t": LAST, "robots": [{"id": 1, "x": 0.9, "y": 0.9}], "items": []}',
     "is not after the last frame's"),
    ('{"v": 1, "t": EARLIER, "robots": [{"id": 1, "x": 0.9, "y": 0.9}], "items": []}',
     "is not after the last frame's"),
    ('{"v": 1, "t": 1e307, "robots": [], "items": []}', "too far after the last frame's"),
    ('{"v": 1, "setup": {"seed": 3}}', "a setup line must be the first line"),
    (b"\xff\xfe not utf-8", "not UTF-8 text"),
]


def mixed_stream():
    """Good frames with a bad line after each of the first len(BAD) frames (and a blank line):
    the bytes to send, the good frames and {line number: expected fragment} of the bad ones."""
    goods = good_frames()
    lines, expected = [], {}
    for k, (t, robots, items) in enumerate(goods):
        lines.append(frame(t, robots, items).encode())
        if 1 <= k <= len(BAD):
            bad, fragment = BAD[k - 1]
            if isinstance(bad, str):
                later = round(t + 0.01, 10)
                bad = (bad.replace("EARLIER", repr(goods[k - 1][0])).replace("LAST", repr(t))
                       .replace("T", repr(later))).encode()
            lines.append(bad)
            expected[len(lines)] = fragment
        if k == 2:
            lines.append(b"   ")  # blank: allowed, not an error (but a line)
    return b"\n".join(lines) + b"\n", goods, expected


@pytest.fixture(scope="module")
def mixed():
    """``fleet control`` fed the mixed stream: (its result, the good frames, the bad lines)."""
    data, goods, expected = mixed_stream()
    return control("--robots", "8", "--seed", "3", input=data), goods, expected


def test_bad_lines_get_one_stderr_line_each_and_change_nothing(mixed):
    out, goods, expected = mixed
    assert out.returncode == 1, out.stderr  # some lines were skipped
    errors = out.stderr.decode().splitlines()
    assert len(errors) == len(BAD) == len(expected)
    for line, (number, fragment) in zip(errors, expected.items()):
        assert line.startswith(f"fleet control: line {number}: "), line
        assert fragment in line, (line, fragment)
    assert "Traceback" not in out.stderr.decode()
    answers = [strict(line) for line in out.stdout.decode().splitlines()]
    assert [a["t"] for a in answers] == [t for t, _, _ in goods]  # every good frame, after bad ones
    # the same controller fed the good frames only gives the same answers: the bad lines changed
    # nothing (a bad frame that moved a robot, reset the time or forgot one would show)
    twin = FleetController(Parameters(n_robots=8), seed=3)
    for answer, (t, robots, items) in zip(answers, goods):
        line, problems = command_line(twin, twin.tick(Frame.of(t, robots, items)))
        assert not problems
        assert answer == json.loads(line)


def test_robots_and_items_come_and_go(mixed):
    out, goods, _ = mixed
    answers = [strict(line) for line in out.stdout.decode().splitlines()]
    assert len(answers) == len(goods) == 30
    events = [(k, e["kind"], e["robot"], e["item"], e["state"])
              for k, a in enumerate(answers) for e in a["events"]]
    tracks = {robot: (k, state) for k, kind, robot, _, state in events if kind == "track"}
    assert tracks == {1: (0, "s1"), 2: (0, "s1"), 9: (0, "s1"), "r3": (0, "s1"), 4: (10, "s1")}
    lost = [(k, robot) for k, kind, robot, _, _ in events if kind == "lost"]
    # "r3" last seen at frame 2: forgotten at the first frame more than track_timeout (1 s) later
    gone = next(k for k, (t, _, _) in enumerate(goods) if t - goods[2][0] > 1.0)
    assert lost == [(gone, "r3")] and 20 <= gone <= 23
    assert (0, "engage", 1, "a", None) in events
    ids = [[r["id"] for r in a["robots"]] for a in answers]
    assert ids[0] == [1, 2, 9, "r3"] and ids[10] == [1, 2, 9, "r3", 4] and ids[29] == [1, 2, 9, 4]
    assert all("far" not in i for i in ids)
    assert len(answers[0]["warnings"]) == 1 and "'far'" in answers[0]["warnings"][0]
    robot1 = [next(r for r in a["robots"] if r["id"] == 1) for a in answers]
    assert robot1[0]["state"] == "s2" and robot1[0]["item"] == "a"
    for a in answers:
        for r in a["robots"]:
            assert set(r) == {"id", "vx", "vy", "state", "item"}
            assert math.hypot(r["vx"], r["vy"]) <= 0.1 + 1e-12  # at most v_c (Table 1)
            assert r["state"] in ("s1", "s2", "s3", "s4")
            assert (r["item"] is None) == (r["state"] in ("s1", "s4"))


# -- fleet run --frames and --replay -----------------------------------------------------------------
#: a closed loop through an imperfect camera: robots and items missing from frames, noise, late
#: frames, and busy enough that items are engaged, gripped and unloaded in 60 s
RUN = dict(closed_loop=True, n_robots=6, duration=60.0, camera_noise=0.003, camera_drop=0.1,
           camera_latency=2, arrival_mean=2.0, arrival_sd=0.5)
SEED = 5


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """(trace file, the closed-loop run's Commands in order, its command lines) of one run:
    the trace from ``fleet run --frames`` in a subprocess, the commands from the same run here."""
    trace = tmp_path_factory.mktemp("control") / "frames.jsonl"
    sets = [f"--set={k}={str(v).lower() if isinstance(v, bool) else v}" for k, v in RUN.items()]
    out = subprocess.run([FLEET, "run", *sets, "--seed", str(SEED), "--frames", str(trace)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    p = Parameters(**RUN)
    model = model_class(p)(p, rng=SEED)
    commands, lines = [], []
    tick = model.controller.tick

    def recording_tick(frame):
        answer = tick(frame)
        commands.append(answer)
        lines.append(command_line(model.controller, answer)[0])
        return answer

    model.controller.tick = recording_tick
    model.run()
    return trace, commands, lines


def test_replay_gives_the_closed_loop_run_s_commands_exactly(recorded):
    trace, commands, lines = recorded
    out = control("--replay", str(trace))
    assert out.returncode == 0 and out.stderr == ""
    replayed = out.stdout.splitlines()
    assert len(replayed) == len(commands) == len(trace.read_text().splitlines()) - 1
    assert replayed == lines
    for answer, c in zip(map(strict, replayed), commands):  # and the numbers themselves
        assert answer["t"] == c.t and [r["id"] for r in answer["robots"]] == c.ids
        assert [(r["vx"], r["vy"]) for r in answer["robots"]] == [tuple(v) for v in c.velocity.tolist()]
        assert [r["state"] for r in answer["robots"]] == [s.label for s in c.states]
        assert [(e["kind"], e["robot"], e["item"]) for e in answer["events"]] == [
            (e.kind, e.robot, e.item) for e in c.events]
    kinds = Counter(e.kind for c in commands for e in c.events)
    assert kinds["grip"] >= 3 and kinds["unload"] >= 3  # a trace where things happen
    seen = [len(c.ids) for c in commands]
    frames = [strict(line) for line in trace.read_text().splitlines()[1:]]
    assert any(len(f["robots"]) < RUN["n_robots"] for f in frames)  # the camera dropped robots
    assert max(seen) == RUN["n_robots"]
    # through stdin, as a camera process sends them, the same answers
    piped = control(input=trace.read_text())
    assert piped.returncode == 0 and piped.stdout.splitlines() == lines


def test_the_setup_line_sets_the_controller_and_the_command_line_overrides_it(recorded):
    trace, _, lines = recorded
    text = trace.read_text().splitlines()
    setup, frames = text[0], text[1:]
    assert parse_line(setup)[1]["seed"] == SEED

    own, err, _ = feed(text[:401])
    assert not err and own == lines[:400]
    # without the setup line, the same options on the command line give the same answers
    given, _, _ = feed(frames[:400], base=dict(RUN), seed=SEED)
    assert given == own
    # the command line wins over the setup line: another fleet size (Eq. 10) answers otherwise
    other, _, b = feed(text[:401], base={"n_robots": 20})
    assert b.controller.p.n_robots == 20 and b.controller.p.camera_noise == RUN["camera_noise"]
    assert other != own
    # a setup line the controller cannot use is fatal: its commands would be another's
    with pytest.raises(UsageError, match="line 1: setup: n_robots = -3"):
        feed(['{"v": 1, "setup": {"parameters": {"n_robots": -3}}}'])


class _Sink:
    def __init__(self, into):
        self.into = into

    def write(self, text):
        self.into.append(text)

    def flush(self):
        pass


def test_in_metres_with_L_set_the_commands_are_in_metres_per_second(recorded):
    """docs/bridge.md: --set L=<belt width in m> and frames in metres give velocities in m/s,
    the same states and events (the model is scale-free in L)."""
    trace, commands, _ = recorded
    L_m = 0.6
    setup, *frames = trace.read_text().splitlines()
    p = Parameters.from_dict({**parse_line(setup)[1]["parameters"], "L": L_m})
    metric = FleetController(p, seed=SEED)
    for line, c in zip(frames, commands):
        _, (t, rid, rxy, iid, ixy) = parse_line(line)
        m = metric.tick(Frame(t, rid, np.array(rxy).reshape(-1, 2) * L_m, iid,
                              np.array(ixy).reshape(-1, 2) * L_m))
        assert m.ids == c.ids and m.states == c.states and m.events == c.events
        assert np.allclose(m.velocity, c.velocity * L_m, rtol=0, atol=1e-12)


def test_a_broken_pipe_ends_the_bridge_quietly(recorded):
    trace, _, _ = recorded
    proc = subprocess.Popen([FLEET, "control", "--replay", str(trace)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.readline()
    proc.stdout.close()  # the driver went away (the answers are far more than a pipe holds)
    assert proc.wait(timeout=120) == 0
    assert proc.stderr.read() == b""


def feed(lines, base=None, seed=None):
    """``fleet control``'s loop in this process: (stdout lines, stderr lines, the Bridge)."""
    out, err = [], []
    bridge = Bridge(base or {}, seed, _Sink(out), _Sink(err))
    for line in lines:
        bridge.feed(line.encode())
    return "".join(out).splitlines(), "".join(err).splitlines(), bridge


def test_the_shipped_example_trace_replays_cleanly():
    lines = EXAMPLE.read_text().splitlines()
    kind, setup = parse_line(lines[0])
    assert kind == "setup" and setup["parameters"]["n_robots"] == 4
    assert setup["parameters"]["closed_loop"] is True
    out, err, bridge = feed(lines)
    assert err == [] and bridge.status() == 0
    answers = [strict(line) for line in out]
    assert len(answers) == len(lines) - 1 == 40
    assert [a["t"] for a in answers] == [json.loads(line)["t"] for line in lines[1:]]
    assert any(a["robots"] for a in answers) and any(json.loads(line)["items"] for line in lines[1:])


def test_the_example_of_the_docs_is_what_the_bridge_answers():
    """docs/bridge.md shows a frame line and its command line: they must be the real answer."""
    text = (ROOT / "docs" / "bridge.md").read_text()
    block = text.split("<!-- example -->")[1].split("```")[1].splitlines()
    frame_line, command = [line for line in block[1:] if line.strip()]
    out, err, _ = feed([frame_line], base={"n_robots": 16})
    assert err == [] and len(out) == 1
    assert strict(out[0]) == json.loads(command)


def test_a_velocity_that_is_not_finite_becomes_a_stop_with_a_warning():
    controller = FleetController(Parameters(n_robots=4), seed=1)
    commands = controller.tick(Frame.of(0.0, [(1, 0.5, 0.5), (2, 0.2, 0.3)], [("a", 0.5, 0.3)]))
    commands.velocity[1] = (math.nan, 0.1)
    record, problems = command_record(controller, commands)
    assert [(r["vx"], r["vy"]) for r in record["robots"]][1] == (0.0, 0.0)
    assert record["robots"][0]["vx"] == commands.velocity[0, 0]
    assert len(problems) == 1 and "robot 2" in problems[0] and problems[0] in record["warnings"]
    strict(command_line(controller, commands)[0])


# -- exit statuses ------------------------------------------------------------------------------------
@pytest.mark.parametrize(("args", "stdin", "message"), [
    (["--replay", "no/such/trace.jsonl"], "", "not found"),
    (["--replay", str(ROOT / "docs")], "", "is a folder"),
    (["--seed", "-1"], "", "--seed -1: must be an integer >= 0"),
    (["--set", "no_such=1"], "", "unknown parameter 'no_such'"),
    (["--set", "n_robots=0"], "", "n_robots"),
    (["--robots", "4", "--set", "n_robots=5"], "", "give it once"),
    (["--config", "no/such.toml"], "", "not found"),
    (["--frobnicate"], "", "unrecognized arguments"),
    ([], '{"v": 1, "setup": {"parameters": {"L": NaN}}}\n', "line 1: setup.parameters.L = NaN"),
])
def test_bad_options_exit_2_in_one_line(args, stdin, message):
    out = control(*args, input=stdin)
    assert out.returncode == 2
    assert message in out.stderr and len(out.stderr.splitlines()) == 1, out.stderr
    assert "Traceback" not in out.stderr and out.stdout == ""


def test_fleet_run_frames_refuses_what_it_cannot_write(tmp_path):
    out = subprocess.run([FLEET, "run", "--duration", "1", "--frames", "f.jsonl"],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert out.returncode == 2 and "add --set closed_loop=true" in out.stderr, out.stderr
    assert "Traceback" not in out.stderr and not (tmp_path / "f.jsonl").exists()
    with pytest.raises(UsageError, match="does not exist"):
        writable_file("--frames", str(tmp_path / "no" / "f.jsonl"))
    with pytest.raises(UsageError, match="is a folder"):
        writable_file("--frames", str(tmp_path))


def _foreground():
    """In the child before it starts: SIGINT's default action, as in a terminal's foreground job.
    A process started with SIGINT ignored keeps it ignored (Python too), and a suite launched in
    the background (``nohup ... &``) hands every child an ignored SIGINT."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_exits_quietly():
    proc = subprocess.Popen([FLEET, "control"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_foreground)
    proc.stdin.write(frame(0.0, [(1, 0.5, 0.5)]) + "\n")
    proc.stdin.flush()
    assert strict(proc.stdout.readline())["t"] == 0.0  # answered at once, before the input ends
    proc.send_signal(signal.SIGINT)  # while it waits for the next frame
    try:
        status = proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        where = _threads(proc.pid)
        proc.kill()
        pytest.fail(f"fleet control did not exit within 60 s of SIGINT; its threads: {where}")
    assert status == 130
    assert proc.stderr.read() == ""


def _threads(pid: int) -> str:
    """What each thread of process ``pid`` waits in, and the process's signal masks (Linux)."""
    base = Path(f"/proc/{pid}")
    try:
        masks = [line for line in (base / "status").read_text().splitlines()
                 if line.startswith(("SigPnd", "ShdPnd", "SigBlk", "SigIgn", "SigCgt"))]
        tasks = [f"{(t / 'comm').read_text().strip()} in {(t / 'wchan').read_text() or '?'}"
                 for t in sorted((base / "task").iterdir())]
    except OSError as err:
        return f"unreadable ({err})"
    return "; ".join(tasks + masks)
