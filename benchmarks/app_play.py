"""How many simulated seconds 10 s of Play advance in the browser app (run by hand).

``python benchmarks/app_play.py [--seconds 10] [--robots 16] [--repeats 3]``: starts ``fleet app``
on a free 127.0.0.1 port, opens it in headless Chromium (/usr/bin/chromium), presses Play, waits,
presses Pause, reads the simulated time. Real time is 1 simulated second per second.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import socket
import statistics
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from playwright.sync_api import sync_playwright


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    fleet = str(Path(sys.executable).parent / "fleet")
    proc = subprocess.Popen([fleet, "app", "--port", str(port)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    url = f"http://127.0.0.1:{port}/"
    try:
        for _ in range(300):
            try:
                urllib.request.urlopen(url, timeout=2)
                break
            except OSError:
                time.sleep(0.3)
        results = []
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", headless=True,
                                        args=["--no-sandbox", "--disable-gpu"])
            for _ in range(args.repeats):
                page = browser.new_page(viewport={"width": 1400, "height": 1000})
                page.goto(url)
                page.get_by_role("button", name="Step").wait_for(timeout=60_000)
                page.get_by_role("button", name="▶").click()
                time.sleep(args.seconds)
                page.get_by_role("button", name="❚❚").click()
                time.sleep(1.5)
                text = page.get_by_text(re.compile("^Simulated time:")).first.inner_text()
                sim = float(text.split(":")[1].split()[0])
                results.append(sim)
                print(f"{args.seconds:g} s of Play -> {sim:.1f} simulated s", flush=True)
                page.close()
            browser.close()
        print(f"median: {statistics.median(results):.1f} simulated s in {args.seconds:g} s "
              f"({statistics.median(results) / args.seconds:.2f}x real time)")
    finally:
        os.killpg(proc.pid, signal.SIGTERM)


if __name__ == "__main__":
    main()
