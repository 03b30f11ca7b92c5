"""Where a sweep's runs run. The sweep talks to one interface, ``concurrent.futures.Executor``
(``submit`` -> a ``concurrent.futures.Future``, ``shutdown``), whichever engine is behind it:

* ``Inline`` — in this process, one run after another (``--processes 1``);
* local processes — ``ProcessPoolExecutor`` with spawned workers (the default);
* Dask distributed — ``--scheduler local`` starts a ``LocalCluster`` on this machine (127.0.0.1);
  ``--scheduler tcp://HOST:PORT`` connects to a running scheduler (``docs/distributed.md``). Tasks
  are submitted with ``pure=False``: Dask would otherwise treat two calls with equal arguments as
  one (each run's spec also carries its run_id and seed, so none are equal anyway).

Every engine runs the same per-run function, ``batch.sweep.run_safely``.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import re
import signal
import socket
import threading
import warnings
from concurrent.futures import Executor, Future, ProcessPoolExecutor

from batch.config import ConfigError


class Inline(Executor):
    """Runs each submitted call at once, in this process."""

    description = "this process"

    def submit(self, fn, /, *args, **kwargs) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as err:  # KeyboardInterrupt must stop the sweep, not one run
            if not isinstance(err, Exception):
                raise
            future.set_exception(err)
        return future


class DaskExecutor(Executor):
    """A Dask ``Client``'s executor, with the client (and a ``LocalCluster``) it owns."""

    def __init__(self, scheduler: str, processes: int | None):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise ConfigError(f"--scheduler {scheduler}: Dask is not installed; "
                              "pip install 'upside-down-fleet[dask]'") from None
        self.cluster = None
        if scheduler == "local":
            workers = processes or os.cpu_count() or 1
            # the worker processes inherit an ignored SIGINT: Ctrl-C (sent to the whole process
            # group) stops the sweep here, once, instead of a traceback from every worker
            with _sigint_ignored(), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # (Dask's start-up notices are not ours to show)
                self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                            processes=True, host="127.0.0.1",
                                            dashboard_address="127.0.0.1:0",
                                            silence_logs=logging.CRITICAL)
            self.client = Client(self.cluster)
        else:
            if not re.fullmatch(r"(tcp|tls)://\S+:\d+", scheduler):
                raise ConfigError(f"--scheduler {scheduler!r}: expected 'local' or the scheduler's "
                                  "address, tcp://HOST:PORT")
            refused = _refused(scheduler)
            if refused:
                raise ConfigError(f"--scheduler {scheduler}: cannot reach a Dask scheduler there "
                                  f"({refused})")
            try:
                self.client = Client(scheduler, timeout="15s")
            except (OSError, TimeoutError, ValueError) as err:
                raise ConfigError(f"--scheduler {scheduler}: cannot reach a Dask scheduler there "
                                  f"({type(err).__name__}: {err})") from None
        self.description = (f"Dask LocalCluster of {len(self.cluster.workers)} workers"
                            if self.cluster else f"Dask scheduler {scheduler}")
        self._executor = self.client.get_executor(pure=False)

    def submit(self, fn, /, *args, **kwargs) -> Future:
        return self._executor.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        try:
            self._executor.shutdown(wait=wait and not cancel_futures)
        finally:
            self.client.close()
            if self.cluster is not None:
                self.cluster.close()


def _refused(scheduler: str) -> str | None:
    """Why nothing can answer at the scheduler's address at once (its host unknown, or the
    connection refused: no process listens there), else None. Dask's own connect retries for
    15 s, which is right for a scheduler still starting on a reachable host or one slow to
    answer, not for an address where nothing listens."""
    host, _, port = scheduler.split("://", 1)[1].rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=2.0):
            return None
    except socket.gaierror as err:
        return f"unknown host {host!r}: {err.strerror}"
    except ConnectionRefusedError:
        return f"nothing listens at {host}:{port}, the connection was refused"
    except OSError:  # (a timeout, an unreachable network: Dask's own connect says more)
        return None


@contextlib.contextmanager
def _sigint_ignored():
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        yield
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)


class LocalProcesses(ProcessPoolExecutor):
    """``workers`` spawned worker processes on this machine."""

    def __init__(self, workers: int):
        super().__init__(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
        self.description = f"{workers} local processes"


def make_executor(scheduler: str | None, processes: int | None, runs: int) -> Executor:
    """The executor for ``runs`` runs: Dask if ``scheduler`` is given, else local processes."""
    if scheduler:
        return DaskExecutor(scheduler, processes)
    processes = processes or os.cpu_count() or 1
    if processes == 1 or runs <= 1:
        return Inline()
    return LocalProcesses(min(processes, runs))
