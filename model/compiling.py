"""How the fast path's kernels are compiled: ``compiled`` for a kernel, ``inline`` for a helper
compiled into the kernels that call it, and the disk cache of what numba compiled.

numba keys its cache on the text of the file that defines a function only ("changes in symbols
defined in another file are not recognized", numba's notes on caching), but the kernels compile
in the rules of ``agents/`` (``@compilable``). So they are cached in a folder named after a hash of
every source file compiled into them: editing a rule compiles the kernels anew instead of running
stale ones.

Without numba, or with ``NUMBA_DISABLE_JIT=1``, both markers leave the functions as they are and
the kernels run as plain Python, with the same results.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import time
from pathlib import Path

import agents
from agents.compilable import register_marked

try:  # a dependency; without it the kernels run as plain Python
    import numba
    from numba.extending import register_jitable
except ImportError:  # pragma: no cover
    numba = None

#: the files of ``model/`` compiled into the kernels: this one, the kernels, the emulation of Mesa's
#: order (``mesa_adapter``) and the wall tables' index (``world.combo_index``); every file of
#: ``agents/`` (the rules) is compiled in as well; and the invariant checker's contact geometry
#: (``invariants.footprint_faults``), cached with them
COMPILED_IN = ("compiling.py", "kernels.py", "mesa_adapter.py", "world.py", "invariants.py")


def sources_hash() -> str:
    """A hash of every source file compiled into the kernels: ``COMPILED_IN`` and ``agents/*.py``."""
    here = Path(__file__).parent
    h = hashlib.sha256()
    for path in [*(here / name for name in COMPILED_IN),
                 *sorted(Path(agents.__file__).parent.glob("*.py"))]:
        h.update(path.read_bytes())
    return h.hexdigest()


def cache_folder() -> str | None:
    """Where numba caches the compiled kernels on disk, or None (then each process compiles them
    once, a few seconds).

    The folder, named after ``sources_hash()``, lies under ``$NUMBA_CACHE_DIR`` if set, else
    beside this file, else in the user's cache; folders of other versions older than a day are
    removed.
    """
    name = f"kernels-{sources_hash()[:16]}"
    bases = [Path(__file__).parent / "__pycache__",
             Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "upside-down-fleet"]
    if os.environ.get("NUMBA_CACHE_DIR"):
        bases.insert(0, Path(os.environ["NUMBA_CACHE_DIR"]) / "upside-down-fleet")
    for base in bases:
        folder = base / name
        try:
            folder.mkdir(parents=True, exist_ok=True)
            tempfile.TemporaryFile(dir=folder).close()
        except OSError:
            continue
        for old in base.glob("kernels-*"):
            if old != folder and time.time() - old.stat().st_mtime > 86400:
                shutil.rmtree(old, ignore_errors=True)
        return str(folder)
    return None


if numba is not None:
    inline = register_jitable
    register_marked(register_jitable)  # every rule of ``agents/`` marked ``@compilable``
    #: the folder of this version's compiled kernels (None: not cached)
    CACHE = cache_folder()

    def compiled(fn):
        """``fn`` compiled by numba, cached in ``CACHE``. Strict IEEE arithmetic (no fastmath),
        so the bits are those of Python's floats on the reference path."""
        saved = numba.config.CACHE_DIR  # numba's locator reads it when the function is wrapped
        numba.config.CACHE_DIR = CACHE or ""
        try:
            return numba.njit(cache=CACHE is not None, nogil=True)(fn)
        finally:
            numba.config.CACHE_DIR = saved
else:  # pragma: no cover
    CACHE = None

    def inline(fn):
        return fn

    def compiled(fn):
        return fn
