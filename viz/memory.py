"""The server process's memory: how much it holds now, and handing back what closed sessions
freed."""

from __future__ import annotations

import ctypes
import gc


def rss_mb() -> float:
    """This process's resident memory now, in MB (0 where /proc is missing)."""
    try:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:")) / 1024
    except (OSError, StopIteration):
        return 0.0


def release_memory() -> None:
    """Collect what closed sessions left (their models sit in reference cycles) and hand the freed
    memory back to the system (glibc keeps freed memory for reuse unless trimmed)."""
    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc: the memory is reused, not returned
        pass
