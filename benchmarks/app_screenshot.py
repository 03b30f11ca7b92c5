"""The README's picture of the app (docs/app.png), taken as a user would get it.

``python benchmarks/app_screenshot.py [--out docs/app.png] [--rate 4] [--until 120]``
starts ``fleet app`` on a free 127.0.0.1 port, opens it in headless Chromium (``FLEET_CHROMIUM``,
else /usr/bin/chromium) at 1400 x 1000, sets the failure slider to ``--rate`` failures per
robot-hour (0-60; seed 1, every other control at its default), presses Reset, then Play until the
page shows ``--until`` simulated seconds, then Pause, and saves the 1400 x 1000 view (the page
scrolls inside it). Play's frames arrive as fast as the machine steps, so the time in the picture
is the first frame at or after ``--until``.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import sys
import time
from pathlib import Path

from playwright.sync_api import sync_playwright

sys.path.insert(0, str(Path(__file__).resolve().parent))
from app_load import CHROMIUM, open_session, sim_time, start_server  # noqa: E402


def set_failure_rate(page, rate: int) -> None:
    """The failure slider (steps of 1 per robot-hour, from 0) to ``rate``, then Reset."""
    slider = page.get_by_role("slider", name=re.compile("^Failures per robot-hour"))
    slider.focus()
    page.keyboard.press("Home")
    for _ in range(rate):
        page.keyboard.press("ArrowRight")
    page.wait_for_timeout(800)
    page.get_by_role("button", name="Reset").click()
    page.get_by_text(re.compile(rf"\({rate} per robot-hour")).first.wait_for(timeout=30_000)


def play_until(page, seconds: float, timeout: float = 300.0) -> float:
    """Play until the page shows ``seconds`` simulated seconds, Pause; the time it stopped at."""
    page.get_by_role("button", name="▶").click()
    deadline = time.time() + timeout
    while sim_time(page) < seconds:
        if time.time() > deadline:
            raise RuntimeError(f"the page did not reach {seconds} s of simulated time")
        page.wait_for_timeout(100)
    page.get_by_role("button", name="❚❚").click()
    page.wait_for_timeout(1500)  # the last frame and plots drawn
    return sim_time(page)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("docs/app.png"))
    ap.add_argument("--rate", type=int, default=4, help="failures per robot-hour (0-60)")
    ap.add_argument("--until", type=float, default=120.0, help="simulated seconds of Play")
    args = ap.parse_args()
    if not 0 <= args.rate <= 60:
        ap.error(f"--rate {args.rate}: the app's failure slider goes from 0 to 60 per robot-hour")
    proc, url, _ = start_server(None)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                                        args=["--no-sandbox", "--disable-gpu"])
            _, page = open_session(browser, url, 16)
            set_failure_rate(page, args.rate)
            stopped = play_until(page, args.until)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(args.out))
            robots = page.get_by_text(re.compile("^Robots:")).first.inner_text()
            print(f"{args.out}: {stopped:g} simulated s at {args.rate} failures per robot-hour; "
                  f"{robots}", flush=True)
            browser.close()
    finally:
        os.killpg(proc.pid, signal.SIGTERM)


if __name__ == "__main__":
    main()
