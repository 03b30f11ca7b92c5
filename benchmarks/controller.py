"""How fast the controller answers a frame, and what ``fleet control`` sustains (run by hand).

``python benchmarks/controller.py [--quick] [--robots 34] [--seed 1]``:

(a) records the frames a closed-loop run of ``--robots`` robots gave its controller (ideal camera,
    300 simulated s: 6,000 frames; ``--quick``: 60 s) and times ``FleetController.tick`` on each,
    on a fresh controller with the run's seed (it takes the run's decisions), three passes pooled:
    median, 99th percentile and maximum in µs. Also the whole bridge's work per frame in-process
    (parse the line, tick, write the command line);
(b) throughput: frames per second through a ``fleet control`` subprocess whose stdin is fed the
    recorded trace as fast as it takes it (a thread writes, the main thread reads the answers):
    frames / wall time from the start of the process to its exit, startup included (nothing is
    subtracted); the median of 3 runs. The startup alone (an empty input) is shown beside it;
(c) paced: the trace at 100 frames/s (one line every 10 ms on a fixed schedule, after one warm-up
    frame) into one ``fleet control``: the time from writing a frame to reading its answer, and how
    many answers came later than the next frame was due;
(d) the closed loop's cost: µs per step of ``fleet run``'s model and of the closed loop at 16 and 34
    robots, 300 simulated s each (``--quick``: 60 s), seeds 1..5, the two alternating in this
    process; medians, and their ratio;

and prints a markdown table. Times are wall clock on whatever else the machine is doing.
"""

from __future__ import annotations

import argparse
import gc
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from control import model_class  # noqa: E402
from control.bridge import command_line, frame_line, frame_of, parse_line, setup_line  # noqa: E402
from control.controller import FleetController  # noqa: E402
from model.parameters import Parameters  # noqa: E402

FLEET = str(Path(sys.executable).parent / "fleet")


def fleet(robots: int, seconds: float, seed: int, closed_loop: bool):
    """The model of ``fleet run`` (``closed_loop``: the controller fed by the camera drives it)."""
    p = Parameters.from_dict({"n_robots": robots, "duration": seconds, "closed_loop": closed_loop})
    return model_class(p)(p, rng=seed)


def record(robots: int, seconds: float, seed: int):
    """A closed-loop run that keeps the frames its controller got (``model.frame_log``)."""
    model = fleet(robots, seconds, seed, closed_loop=True)
    model.frame_log = []
    model.run()
    return model


def tick_latency(model, passes: int) -> np.ndarray:
    """µs per ``tick`` over every recorded frame, ``passes`` times on a fresh controller."""
    times = []
    for _ in range(passes):
        controller = FleetController(model.p, seed=model.seed)
        for frame in model.frame_log:
            start = time.perf_counter_ns()
            controller.tick(frame)
            times.append(time.perf_counter_ns() - start)
    return np.array(times) / 1000.0


def bridge_latency(model, lines: list[str], passes: int) -> np.ndarray:
    """µs per frame line for what ``fleet control`` does with it: parse, tick, write the answer."""
    times = []
    for _ in range(passes):
        controller = FleetController(model.p, seed=model.seed)
        for line in lines:
            start = time.perf_counter_ns()
            _, content = parse_line(line)
            commands = controller.tick(frame_of(*content))
            command_line(controller, commands)
            times.append(time.perf_counter_ns() - start)
    return np.array(times) / 1000.0


def stats(us: np.ndarray) -> tuple[float, float, float, int]:
    """Median, p99, max and how many took over 1 ms."""
    return (float(np.median(us)), float(np.percentile(us, 99)), float(us.max()),
            int((us > 1000.0).sum()))


def _feed(proc: subprocess.Popen, data: bytes) -> None:
    try:
        proc.stdin.write(data)
        proc.stdin.close()
    except BrokenPipeError:
        pass


def throughput(trace: Path, frames: int) -> tuple[float, float]:
    """(frames/s, wall s) of one ``fleet control`` run fed the trace through its stdin."""
    data = trace.read_bytes()
    start = time.perf_counter()
    proc = subprocess.Popen([FLEET, "control"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    writer = threading.Thread(target=_feed, args=(proc, data))
    writer.start()
    answers = sum(1 for _ in proc.stdout)
    proc.wait()
    wall = time.perf_counter() - start
    writer.join()
    err = proc.stderr.read().decode()
    if proc.returncode != 0 or answers != frames:
        raise SystemExit(f"fleet control: exit {proc.returncode}, {answers} of {frames} answers; "
                         f"{err[:500]}")
    return frames / wall, wall


def startup() -> float:
    start = time.perf_counter()
    subprocess.run([FLEET, "control"], input=b"", capture_output=True, check=True)
    return time.perf_counter() - start


def paced(lines: list[str], rate: float) -> tuple[np.ndarray, int]:
    """Round-trip ms per frame at ``rate`` frames/s (after the setup line and one warm-up frame)
    and how many answers came after the next frame was due."""
    proc = subprocess.Popen([FLEET, "control"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL)  # (buffered: unbuffered reads byte by byte)
    arrived: list[float] = []

    def read() -> None:
        for _ in proc.stdout:
            arrived.append(time.perf_counter())

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    proc.stdin.write((lines[0] + "\n" + lines[1] + "\n").encode())  # setup and warm-up frame
    proc.stdin.flush()
    while not arrived:
        time.sleep(0.001)
    period = 1.0 / rate
    sent = []
    t0 = time.perf_counter() + period
    for k, line in enumerate(lines[2:]):
        due = t0 + k * period
        while (now := time.perf_counter()) < due:
            time.sleep(min(0.0005, due - now))
        sent.append(time.perf_counter())
        proc.stdin.write((line + "\n").encode())
        proc.stdin.flush()
    proc.stdin.close()
    proc.wait()
    reader.join(5)
    got = arrived[1:]
    if len(got) != len(sent) or proc.returncode != 0:
        raise SystemExit(f"paced: {len(got)} answers to {len(sent)} frames, exit {proc.returncode}")
    rtt = (np.array(got) - np.array(sent)) * 1000.0
    late = int(sum(1 for k, a in enumerate(got) if a > sent[k] + period))
    return rtt, late


def closed_loop_cost(robots: int, seconds: float, seeds: int = 5) -> tuple[float, float]:
    """Median µs per step of ``fleet run``'s model and of the closed loop (same seeds)."""
    spent = {False: [], True: []}
    for seed in range(1, seeds + 1):
        for loop in (False, True):
            model = fleet(robots, seconds, seed, closed_loop=loop)
            start = time.perf_counter()
            model.run()
            spent[loop].append((time.perf_counter() - start) / model.steps * 1e6)
    return statistics.median(spent[False]), statistics.median(spent[True])


def measure(robots: int, seed: int, quick: bool) -> dict:
    """Every measure of the module's docstring, printed as they come."""
    seconds, passes, paced_frames = (60.0, 1, 300) if quick else (300.0, 3, 1000)
    model = record(robots, seconds, seed)
    frames = len(model.frame_log)
    lines = [setup_line(model.p, model.seed)] + [frame_line(f) for f in model.frame_log]
    print(f"{frames} frames of a closed-loop run: {robots} robots, seed {seed}, "
          f"{seconds:g} simulated s", flush=True)
    gc.collect()
    tick = stats(tick_latency(model, passes))
    bridge = stats(bridge_latency(model, lines[1:], passes))
    print(f"tick: median {tick[0]:.0f} µs, p99 {tick[1]:.0f} µs, max {tick[2]:.0f} µs", flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        trace = Path(tmp) / "frames.jsonl"
        trace.write_text("\n".join(lines) + "\n", encoding="utf-8")
        runs = [throughput(trace, frames) for _ in range(3)]
        starts = [startup() for _ in range(3)]
    rate = statistics.median(r[0] for r in runs)
    print(f"throughput: {rate:,.0f} frames/s ({', '.join(f'{r[0]:,.0f}' for r in runs)})",
          flush=True)
    rtt, late = paced(lines[: paced_frames + 2], 100.0)
    return {"seconds": seconds, "passes": passes, "frames": frames, "tick": tick,
            "bridge": bridge, "rate": rate, "wall": statistics.median(r[1] for r in runs),
            "startup": statistics.median(starts), "rtt": rtt, "late": late,
            "cost": {n: closed_loop_cost(n, seconds) for n in (16, 34)}}


def print_tables(m: dict, robots: int, seed: int, quick: bool) -> None:
    tick, bridge, rtt, passes = m["tick"], m["bridge"], m["rtt"], m["passes"]
    n = m["frames"] * passes
    print()
    print(f"Controller and bridge at {robots} robots ({m['frames']} frames of a closed-loop run, "
          f"seed {seed}; `python benchmarks/controller.py{' --quick' if quick else ''}`)")
    print()
    print("| measure | median | p99 | max | over |")
    print("|---|---:|---:|---:|---|")
    print(f"| `FleetController.tick` | {tick[0]:.0f} µs | {tick[1]:.0f} µs | {tick[2]:.0f} µs | "
          f"{n} ticks ({passes} pass{'es' if passes > 1 else ''}), {tick[3]} over 1 ms |")
    print(f"| bridge per frame in-process (parse + tick + answer line) | {bridge[0]:.0f} µs | "
          f"{bridge[1]:.0f} µs | {bridge[2]:.0f} µs | {n} frames, {bridge[3]} over 1 ms |")
    print(f"| round trip through `fleet control` at 100 frames/s | {np.median(rtt):.2f} ms | "
          f"{np.percentile(rtt, 99):.2f} ms | {rtt.max():.2f} ms | {len(rtt)} frames, "
          f"{m['late']} answered after the next frame was due |")
    print()
    print("| throughput through `fleet control` (stdin to stdout, startup included) | frames/s |")
    print("|---|---:|")
    print(f"| median of 3 runs of {m['frames']} frames ({m['wall']:.2f} s wall each; startup "
          f"alone {m['startup']:.2f} s) | {m['rate']:,.0f} |")
    print()
    print(f"The closed loop's cost ({m['seconds']:g} simulated s per run, seeds 1..5, medians):")
    print()
    print("| robots | `fleet run` µs/step | closed loop µs/step | ratio |")
    print("|---:|---:|---:|---:|")
    for size, (plain, loop) in m["cost"].items():
        print(f"| {size} | {plain:.0f} | {loop:.0f} | {loop / plain:.2f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="60 simulated s, 1 pass, 300 paced frames")
    ap.add_argument("--robots", type=int, default=34)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    print_tables(measure(args.robots, args.seed, args.quick), args.robots, args.seed, args.quick)


if __name__ == "__main__":
    main()
