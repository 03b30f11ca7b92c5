"""The browser app under a lab's load (run by hand; the figures of docs/app.md come from it).

``python benchmarks/app_load.py [--robots 16] [--seconds 20] [--sessions 6] [--cycles 20]``
starts ``fleet app`` on a free 127.0.0.1 port and drives it with headless Chromium
(/usr/bin/chromium), each session in a browser context of its own (its own Solara kernel):

0. **Where a frame's time goes** (in this process, no server): median milliseconds of the model's
   21 steps of a frame, of a whole matplotlib draw of the world and of a plot (a new figure,
   ``tight_layout``, ``savefig``), and of the live pictures (``viz.live``) that the app draws
   instead, at 16 robots after 100 simulated s.
1. **Play, one session:** press Play, and read the simulated time on the page 3 s later and
   ``--seconds`` after that: simulated seconds per wall second, as the page shows them.
2. **Play, several sessions at once:** ``--sessions`` pages press Play together; each one's rate
   over the same window, then Pause on every page and the time read again 2 s later (it must not
   move); the server's memory before they opened, once open, and after Play, per session.
3. **Memory:** ``--cycles`` sessions opened one after another, each pressing Step and closed
   again; the server's resident memory (RSS, from /proc) after the first, after the last, and
   every 5 s for 60 s after the last closed.

``--checkout DIR`` serves another checkout's app.py instead (e.g. ``git worktree add /tmp/old
REV``), with this environment's packages, to compare two versions on the same machine.

4. **A page closed while playing:** two sessions press Play and are closed; the server's CPU time
   (from /proc) per wall second over four windows of 15 s after (about 0: nothing plays on).

Nothing is asserted here (the tests in tests/test_app_load.py check the behaviour); the machine is
noisy, so run it on a quiet one and quote medians.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

from playwright.sync_api import sync_playwright

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # (part 0 imports the project)

CHROMIUM = os.environ.get("FLEET_CHROMIUM", "/usr/bin/chromium")


def process_tree(pid: int) -> list[int]:
    """``pid`` and its descendants (``fleet app`` runs Solara as a child), from /proc."""
    found, todo = [], [pid]
    while todo:
        p = todo.pop()
        found.append(p)
        try:
            for task in Path(f"/proc/{p}/task").iterdir():
                todo += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return found


def _sum(read, pid: int) -> float:
    """``read(p)`` summed over the process tree of ``pid`` (a process that just ended counts 0)."""
    total = 0.0
    for p in process_tree(pid):
        try:
            total += read(p)
        except (OSError, TypeError, IndexError):
            pass
    return total


def rss_mb(pid: int) -> float:
    """Resident memory of ``pid`` and its descendants, MB."""
    return _sum(lambda p: int(re.search(r"^VmRSS:\s+(\d+) kB", Path(f"/proc/{p}/status")
                                        .read_text(), re.M)[1]) / 1024, pid)


def cpu_s(pid: int) -> float:
    """CPU time (user + system) of ``pid`` and its descendants so far, s."""
    def read(p):
        fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    return _sum(read, pid)


def sim_time(page) -> float:
    text = page.get_by_text(re.compile("^Simulated time:")).first.inner_text()
    return float(text.split(":")[1].split()[0])


def open_session(browser, url, robots: int):
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    page = context.new_page()
    page.goto(url)
    page.get_by_role("button", name="Step").wait_for(timeout=120_000)
    page.get_by_text("Simulated time:").first.wait_for(timeout=120_000)
    if robots != 16:
        slider = page.get_by_role("slider", name=re.compile("^Number of robots"))
        slider.focus()
        key = "ArrowRight" if robots > 16 else "ArrowLeft"
        for _ in range(abs(robots - 16)):
            page.keyboard.press(key)
        page.wait_for_timeout(800)
        page.get_by_role("button", name="Reset").click()
        page.get_by_text(re.compile(rf"^Robots: {robots} ")).first.wait_for(timeout=30_000)
    return context, page


def play_rates(pages, seconds: float) -> list[float]:
    """Press Play on every page, then each page's simulated seconds per wall second over the same
    ``seconds`` (from 3 s after the last Play)."""
    for page in pages:
        page.get_by_role("button", name="▶").click()
    time.sleep(3.0)
    start = [(time.monotonic(), sim_time(p)) for p in pages]
    time.sleep(seconds)
    end = [(time.monotonic(), sim_time(p)) for p in pages]
    return [(s1 - s0) / (t1 - t0) for (t0, s0), (t1, s1) in zip(start, end)]


def pause_all(pages) -> list[float]:
    """Pause every page; the simulated time each one still moved in the 2 s after (0 = paused)."""
    for page in pages:
        page.get_by_role("button", name="❚❚").click()
    time.sleep(1.5)
    before = [sim_time(p) for p in pages]
    time.sleep(2.0)
    return [sim_time(p) - b for p, b in zip(pages, before)]


def frame_costs(robots: int, repeats: int = 25) -> None:
    """Part 0: the cost of one frame's parts, in ms (medians of ``repeats``)."""
    import io

    from matplotlib.figure import Figure

    from analysis.snapshot import WorldFrame, draw_world
    from model.fleet import FleetModel
    from viz.live import LiveSeries, LiveWorld, png

    model = FleetModel(rng=1, n_robots=robots, duration=3600.0, record_every=20)
    for _ in range(2000):
        model.step()
    data = model.datacollector.model_vars

    def whole_world():
        fig = Figure(figsize=(5.4, 7.0), dpi=90)
        draw_world(model, fig.subplots())
        fig.tight_layout()
        fig.savefig(io.BytesIO(), format="png")

    def whole_plot():
        fig = Figure()
        ax = fig.subplots()
        ax.plot(data["time_s"], data["lost_ratio"], label="lost_ratio", color="tab:red")
        ax.legend(loc="best")
        ax.set_xlabel("simulated time (s)")
        fig.savefig(io.BytesIO(), format="png", bbox_inches="tight")

    def pillow_png(canvas):
        from PIL import Image

        w, h = canvas.get_width_height(physical=True)
        image = Image.frombuffer("RGBA", (w, h), canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
        image.save(io.BytesIO(), format="png", compress_level=1)

    world, plot = LiveWorld(), LiveSeries({"lost_ratio": "tab:red"})
    frame = WorldFrame.of(model)
    parts = {
        "21 model steps": lambda: [model.step() for _ in range(21)],
        "21 frames taken (WorldFrame.of)": lambda: [WorldFrame.of(model) for _ in range(21)],
        "world, whole draw": whole_world,
        "world, live (LiveWorld.png)": lambda: world.png(frame),
        "plot, whole draw": whole_plot,
        "plot, live (LiveSeries.png)": lambda: plot.png(data["time_s"], {"lost_ratio":
                                                                         data["lost_ratio"]}),
        "PNG encoding of the world (png)": lambda: png(world.canvas),
        "PNG encoding of the world by Pillow (level 1)": lambda: pillow_png(world.canvas),
    }
    for name, fn in parts.items():
        fn()
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        print(f"frame part: {name}: {1000 * statistics.median(times):.1f} ms", flush=True)


def start_server(checkout: str | None):
    """``fleet app`` (or Solara on another checkout's app.py) on a free port of 127.0.0.1, once it
    answers: the process, its URL and the status file of its models (None for a checkout)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    bin_dir = Path(sys.executable).parent
    log = open(os.environ.get("APP_LOAD_LOG", os.devnull), "w")
    if checkout:  # as fleet app runs Solara, on the other checkout's modules
        root = str(Path(checkout).resolve())
        cmd = [str(bin_dir / "solara"), "run", f"{root}/app.py", "--host", "127.0.0.1", "--port",
               str(port), "--no-open", "--production", "--no-check-version"]
        env = {**os.environ, "PYTHONPATH": root, "SOLARA_TELEMETRY_MIXPANEL_ENABLE": "False",
               "MPLBACKEND": "Agg"}
        proc = subprocess.Popen(cmd, stdout=log, stderr=log, start_new_session=True, env=env,
                                cwd=root)
        status = None
    else:
        status = Path(tempfile.mkdtemp()) / "status.json"  # the server's own count of its models
        proc = subprocess.Popen([str(bin_dir / "fleet"), "app", "--port", str(port), "--status",
                                 str(status)], stdout=log, stderr=log, start_new_session=True)
    url = f"http://127.0.0.1:{port}/"
    try:
        for _ in range(300):
            try:
                urllib.request.urlopen(url, timeout=2)
                break
            except OSError:
                time.sleep(0.3)
    except BaseException:  # (interrupted while it starts: stop it)
        os.killpg(proc.pid, signal.SIGTERM)
        raise
    return proc, url, status


def one_session(browser, url, robots: int, seconds: float) -> None:
    """1. One session's Play rate, and how far it moves after Pause."""
    context, page = open_session(browser, url, robots)
    (rate,) = play_rates([page], seconds)
    (moved,) = pause_all([page])
    print(f"1 session, {robots} robots: {rate:.2f} simulated s per wall s "
          f"(after Pause it moved {moved:.2f} s)", flush=True)
    context.close()


def several_sessions(browser, url, proc, robots: int, seconds: float, n: int) -> None:
    """2. n sessions playing at once: their rates and the server's memory per session."""
    time.sleep(2)
    before = rss_mb(proc.pid)
    sessions = [open_session(browser, url, robots) for _ in range(n)]
    pages = [pg for _, pg in sessions]
    time.sleep(2)
    opened = rss_mb(proc.pid)
    rates = play_rates(pages, seconds)
    played = rss_mb(proc.pid)
    moved = pause_all(pages)
    print(f"{n} sessions at once: " + ", ".join(f"{r:.2f}" for r in rates)
          + f" simulated s per wall s (median {statistics.median(rates):.2f}, min "
          f"{min(rates):.2f}, sum {sum(rates):.2f}); after Pause they moved "
          + ", ".join(f"{m:.2f}" for m in moved), flush=True)
    print(f"memory per open session: {(opened - before) / n:.1f} MB opened, "
          f"{(played - before) / n:.1f} MB after {seconds:g} s of Play "
          f"(RSS {before:.0f} -> {opened:.0f} -> {played:.0f} MB)", flush=True)
    for context, _ in sessions:
        context.close()


def session_cycles(browser, url, proc, status, cycles: int) -> None:
    """3. Memory: sessions opened, stepped and closed one after another, then a minute idle."""
    time.sleep(5)
    after = []
    for _ in range(cycles):
        context, page = open_session(browser, url, 16)
        page.get_by_role("button", name="Step").click()
        page.wait_for_function("() => !document.body.innerText.includes('Simulated time: 0.00')")
        context.close()
        after.append(rss_mb(proc.pid))
    print(f"RSS after each of {cycles} sessions opened and closed: "
          + ", ".join(f"{m:.0f}" for m in after) + " MB", flush=True)
    trail = []
    for _ in range(12):
        time.sleep(5)
        trail.append(rss_mb(proc.pid))
    print("RSS every 5 s after the last closed: " + ", ".join(f"{m:.0f}" for m in trail)
          + " MB", flush=True)
    if status is not None:
        models = json.loads(status.read_text())["models"]
        print(f"models alive on the server 60 s after the last closed: {len(models)}")
    print(f"memory: after the first session {after[0]:.0f} MB, after the last "
          f"{after[-1]:.0f} MB ({(after[-1] - after[0]) / max(1, cycles - 1):.1f} MB "
          f"per session), 60 s later {trail[-1]:.0f} MB ({trail[-1] - after[0]:+.0f} MB "
          f"from after the first)", flush=True)


def closed_while_playing(browser, url, proc) -> None:
    """4. The server's CPU after two pages were closed while playing (their loops must stop)."""
    for _ in range(2):
        context, page = open_session(browser, url, 16)
        page.get_by_role("button", name="▶").click()
        time.sleep(3)
        context.close()
    windows = []
    for _ in range(4):
        c0, t0 = cpu_s(proc.pid), time.monotonic()
        time.sleep(15)
        windows.append((cpu_s(proc.pid) - c0) / (time.monotonic() - t0))
    print("server CPU after 2 pages were closed while playing, per 15 s window: "
          + ", ".join(f"{w:.2f}" for w in windows) + " CPU-s per s", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", type=int, default=16)
    ap.add_argument("--seconds", type=float, default=20.0, help="wall seconds of Play measured")
    ap.add_argument("--sessions", type=int, default=6, help="sessions playing at once")
    ap.add_argument("--cycles", type=int, default=20, help="sessions opened and closed in turn")
    ap.add_argument("--checkout", metavar="DIR", help="serve DIR/app.py (another version)")
    ap.add_argument("--frame-costs", action="store_true", help="part 0 only (no server)")
    args = ap.parse_args()
    if not args.checkout:
        frame_costs(args.robots)
    if args.frame_costs:
        return
    proc, url, status = start_server(args.checkout)
    try:
        print(f"server up: RSS {rss_mb(proc.pid):.0f} MB", flush=True)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                                        args=["--no-sandbox", "--disable-gpu"])
            one_session(browser, url, args.robots, args.seconds)
            several_sessions(browser, url, proc, args.robots, args.seconds, args.sessions)
            session_cycles(browser, url, proc, status, args.cycles)
            closed_while_playing(browser, url, proc)
            browser.close()
    finally:
        os.killpg(proc.pid, signal.SIGTERM)


if __name__ == "__main__":
    main()
