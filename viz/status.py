"""The server's own account of itself (``fleet app --status FILE``): its open sessions, the models
alive in it with their steps, and its memory, written as JSON every 0.5 s. Models and sessions are
counted through weak references, so one counted is one really alive."""

from __future__ import annotations

import json
import logging
import threading
import time

from model.files import atomic_write_text
from viz.memory import rss_mb
from viz.session import LIVE_MODELS, LIVE_SESSIONS

log = logging.getLogger("fleet.app")


def status() -> dict:
    """What this server holds: live sessions and models, each model's steps, the memory."""
    models = list(LIVE_MODELS)
    return {"time": time.time(),
            "rss_mb": rss_mb(),
            "sessions": sum(not s.closed.is_set() for s in list(LIVE_SESSIONS)),
            "models": [{"id": id(m), "steps": m.steps,
                        "closed": m.session is not None and m.session.closed.is_set()}
                       for m in models]}


def write_status(path: str, every: float = 0.5) -> None:
    """Write ``status()`` as JSON to ``path`` every ``every`` s, for good."""
    failing = False
    while True:
        try:
            atomic_write_text(path, json.dumps(status()))
            failing = False
        except OSError as err:  # (a full disk, a folder removed: say so once, and go on trying)
            if not failing:
                log.warning("fleet app --status %s: cannot write it (%s)", path, err)
            failing = True
        time.sleep(every)


def write_status_in_background(path: str) -> None:
    """``write_status(path)`` in a thread of its own that does not keep the server alive."""
    threading.Thread(target=write_status, args=(path,), daemon=True,
                     name="fleet-app-status").start()
