"""Running an experiment's runs in parallel into a resumable results folder.

Every run goes through ``run_one``, the one per-run function: it runs the model with Mesa's
``batch_run`` (one configuration, one explicit seed) and turns the model's ``DataCollector`` records
into one tidy row (and, on request, a time series). Executors only decide *where* ``run_one`` runs.

Results folder::

    DIR/experiment.json           the experiment (a resume must match it)
    DIR/parts/run-000042.json     one file per finished run, written atomically
    DIR/parts/series-000042.parquet
    DIR/parts/failed-000043.json  a run that raised: its parameters, seed and error
    DIR/runs.parquet, runs.csv    all runs, one row each, sorted by run_id, once the sweep completes
    DIR/failed.csv                the runs that failed (only when some did)
    DIR/series.parquet            the time series of all runs (with --series)

A sweep that is interrupted keeps every finished run; the same command resumes and runs only what is
missing (failed runs are tried again). Files are written to a temporary name and renamed, so a kill
never leaves half a file. A run that raises is recorded as failed and the sweep goes on.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import signal
import sys
import threading
import traceback
from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, wait
from pathlib import Path
from typing import Any

import pandas as pd
from mesa.batchrunner import batch_run
from tqdm.auto import tqdm

from batch.config import ConfigError
from batch.executors import make_executor
from batch.experiment import Experiment, RunSpec
from control import model_class
from model.files import atomic_write, atomic_write_text
from model.parameters import Parameters

#: final figures of a run, in the order of the columns of runs.parquet
METRICS = ["duration_s", "steps", "items_total", "items_collected", "items_lost",
           "items_in_flight", "items_on_belt", "items_carried", "lost_ratio",
           "overlap_pairs_mean", "overlap_pairs_max", "corridor_incursions",
           "contacts_mean", "contacts_max", "speed_ratio_mean", "stalled_share", "longest_stall_s",
           "coverage_mean", "s1_lower_share",
           "jams", "jams_dissolved", "jam_time_share", "jam_longest_s",  # (model/jams.py)
           "corridor_encounters", "lost_ratio_after_encounter",
           "robots_s1", "robots_s2", "robots_s3", "robots_s4",
           "robots_failed", "failures", "items_dropped",  # (failures, beyond the paper)
           "grip_misses", "tracks_lost"]  # (the closed loop)


class SweepInterrupted(Exception):
    def __init__(self, done: int, total: int, out: Path):
        super().__init__(f"interrupted after {done} of {total} runs; the finished runs are kept "
                         f"in {out}; run the same command again to resume")
        self.done, self.total = done, total


# -- the per-run function -------------------------------------------------------------------------
def run_one(spec: RunSpec) -> tuple[dict[str, Any], list[dict[str, Any]] | None]:
    """Run one configuration with one seed through Mesa's ``batch_run``; return (row, series)."""
    p = Parameters.from_dict(spec.params)
    n_steps = max(1, round(p.duration * p.steps_per_second))
    records = batch_run(running_ahead(model_class(p)), parameters=dict(spec.params),
                        rng=[spec.seed], number_processes=1, max_steps=n_steps,
                        data_collection_period=1 if spec.series else -1, display_progress=False)
    last = records[-1]
    row: dict[str, Any] = {"run_id": spec.run_id}
    for name in dict.fromkeys([*spec.swept, "n_robots", "corridor_rule"]):
        row[name] = getattr(p, name)
    if spec.point is not None:
        row["point"] = spec.point
    row["replicate"] = spec.replicate
    row["seed"] = spec.seed
    row["duration_s"] = float(last["time_s"])
    row["steps"] = int(last["Step"])
    for name in METRICS[2:]:
        row[name] = _plain(last[name])
    series = None
    if spec.series:
        series = [{"run_id": spec.run_id, "step": int(r["Step"]), "time_s": float(r["time_s"]),
                   **{v: _plain(r[v]) for v in spec.series}} for r in records]
    return row, series


def running_ahead(cls):
    """``cls``'s models, built as ``batch_run`` builds them, with ``run_ahead`` set: the sweep
    reads only the records, so each ``step()`` may run the quiet steps after it (the same run)."""
    def build(**kwargs):
        model = cls(**kwargs)
        model.run_ahead = True
        return model

    return build


def run_safely(spec: RunSpec) -> dict[str, Any]:
    """``run_one`` on any executor: a run that raises comes back as a failure record (its error
    and a short traceback) instead of stopping the sweep."""
    try:
        row, series = run_one(spec)
    except Exception as err:
        return {"ok": False, "error": f"{type(err).__name__}: {err}",
                "traceback": traceback.format_exc(limit=6)}
    return {"ok": True, "row": row, "series": series}


def _plain(value):
    """numpy scalars to Python values (JSON-safe)."""
    return value.item() if hasattr(value, "item") else value


# -- the results folder ---------------------------------------------------------------------------
class ResultsFolder:
    def __init__(self, path: str | Path, experiment: Experiment):
        self.path = Path(path)
        self.parts = self.path / "parts"
        self.experiment = experiment

    def check(self) -> None:
        """That the folder is new, empty or holds this same experiment (creates nothing)."""
        if self.path.exists() and not self.path.is_dir():
            raise ConfigError(f"--out {self.path}: is a file, not a folder")
        meta = self.path / "experiment.json"
        if self.path.is_dir():
            if meta.exists():
                try:
                    stored = json.loads(meta.read_text(encoding="utf-8"))
                except (json.JSONDecodeError, UnicodeDecodeError):
                    raise ConfigError(f"{meta}: is not a valid experiment file (corrupt); "
                                      "use another --out folder") from None
                if stored != _canonical(self.experiment):
                    raise ConfigError(
                        f"--out {self.path}: holds results of a different experiment "
                        f"('{stored.get('name')}' with other settings); use another folder or "
                        "remove it to start again")
            elif any(p.name != ".lock" and not p.name.endswith(".tmp") for p in self.path.iterdir()):
                raise ConfigError(f"--out {self.path}: exists and is not a results folder (no "
                                  "experiment.json); give a new or empty folder")

    def prepare(self) -> None:
        """Create the folder, or check that an existing one holds this same experiment."""
        self.check()
        meta = self.path / "experiment.json"
        try:  # experiment.json first: a kill right after mkdir leaves an empty folder
            self.path.mkdir(parents=True, exist_ok=True)
            if not meta.exists():
                atomic_write_text(meta, json.dumps(_canonical(self.experiment), indent=2))
            self.parts.mkdir(exist_ok=True)
            self._lock()
        except OSError as err:
            raise ConfigError(f"--out {self.path}: cannot write there ({err.strerror})") from None
        # temporary files of writes a kill interrupted (never read; the rename did not happen)
        for stale in [*self.path.glob(".*.tmp"), *self.parts.glob(".*.tmp")]:
            stale.unlink(missing_ok=True)

    def _lock(self) -> None:
        """One sweep at a time per folder: an exclusive lock held until this process ends (the
        system drops it even if the process is killed)."""
        self._lock_file = open(self.path / ".lock", "a+")  # noqa: SIM115 (held while we run)
        try:
            fcntl.flock(self._lock_file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lock_file.close()
            raise ConfigError(f"--out {self.path}: another sweep is writing into this folder; "
                              "wait for it to finish or use another folder") from None

    def finished(self, specs: list[RunSpec]) -> set[int]:
        """run_ids whose results are already in the folder (checked against their specs)."""
        by_id = {s.run_id: s for s in specs}
        done = set()
        for f in sorted(self.parts.glob("run-*.json")):
            try:
                data = json.loads(f.read_text(encoding="utf-8"))
                run_id = int(data["row"]["run_id"])
                key = data["key"]
            except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError):
                raise ConfigError(f"{f}: is not a valid run result (corrupt); remove it to run "
                                  "that run again") from None
            spec = by_id.get(run_id)
            if spec is None or spec.key() != key:
                raise ConfigError(f"{f}: belongs to another experiment; use another --out folder")
            if spec.series and not self._series_file(run_id).exists():
                continue
            done.add(run_id)
        return done

    def save(self, spec: RunSpec, row: dict, series: list[dict] | None) -> None:
        if series is not None:
            atomic_write(self._series_file(spec.run_id),
                         lambda tmp: pd.DataFrame(series).to_parquet(tmp, index=False))
        atomic_write_text(self.parts / f"run-{spec.run_id:06d}.json",
                          json.dumps({"key": spec.key(), "row": row}))
        self._failed_file(spec.run_id).unlink(missing_ok=True)  # (it failed on an earlier try)

    def save_failure(self, spec: RunSpec, error: str, trace: str = "") -> None:
        """Record that ``spec`` raised: its parameters, seed and error (tried again on resume)."""
        atomic_write_text(self._failed_file(spec.run_id), json.dumps({
            "key": spec.key(), "run_id": spec.run_id, "replicate": spec.replicate,
            "seed": spec.seed, "params": spec.params, "error": error, "traceback": trace}))

    def failures(self, specs: list[RunSpec]) -> pd.DataFrame:
        """The failed runs of ``specs`` (run_id, replicate, seed, parameters, error)."""
        rows = []
        for spec in specs:
            f = self._failed_file(spec.run_id)
            if f.exists() and not (self.parts / f"run-{spec.run_id:06d}.json").exists():
                data = json.loads(f.read_text(encoding="utf-8"))
                rows.append({"run_id": spec.run_id, "replicate": spec.replicate, "seed": spec.seed,
                             "parameters": json.dumps(spec.params, sort_keys=True),
                             "error": data.get("error", "")})
        return pd.DataFrame(rows, columns=["run_id", "replicate", "seed", "parameters", "error"])

    def collect(self, specs: list[RunSpec]) -> pd.DataFrame:
        """Write runs.parquet / runs.csv (and series.parquet, failed.csv) from the parts; return the
        finished runs (the failed ones are in ``failures``)."""
        rows, ok = [], []
        for spec in specs:
            path = self.parts / f"run-{spec.run_id:06d}.json"
            if path.exists():
                rows.append(json.loads(path.read_text("utf-8"))["row"])
                ok.append(spec)
        failed = self.failures(specs)
        if len(failed):
            atomic_write(self.path / "failed.csv", lambda tmp: failed.to_csv(tmp, index=False))
        else:
            (self.path / "failed.csv").unlink(missing_ok=True)
        specs = ok
        if not rows:
            raise ConfigError(f"{self.path}: every run failed; the errors are in "
                              f"{self.path / 'failed.csv'}")
        runs = pd.DataFrame(rows).sort_values("run_id", kind="stable").reset_index(drop=True)
        if "lost_ratio_after_encounter" in runs:  # (empty for a run without an encounter)
            runs["lost_ratio_after_encounter"] = runs["lost_ratio_after_encounter"].astype(float)
        atomic_write(self.path / "runs.parquet", lambda tmp: runs.to_parquet(tmp, index=False))
        atomic_write(self.path / "runs.csv", lambda tmp: runs.to_csv(tmp, index=False))
        if specs and specs[0].series:
            series = pd.concat([pd.read_parquet(self._series_file(s.run_id)) for s in specs],
                               ignore_index=True)
            atomic_write(self.path / "series.parquet",
                         lambda tmp: series.to_parquet(tmp, index=False))
        return runs

    def _series_file(self, run_id: int) -> Path:
        return self.parts / f"series-{run_id:06d}.parquet"

    def _failed_file(self, run_id: int) -> Path:
        return self.parts / f"failed-{run_id:06d}.json"


def _canonical(experiment: Experiment) -> dict:
    """The experiment as stored: plain JSON values, the sweep in its order (it fixes run_ids)."""
    return json.loads(json.dumps(experiment.to_json()))


# -- running ----------------------------------------------------------------------------------------
def run_experiment(experiment: Experiment, out: str | Path, processes: int | None = None,
                   progress: bool = True, scheduler: str | None = None) -> pd.DataFrame:
    """Run every missing run of ``experiment`` into ``out`` and return the table of all runs.

    ``scheduler``: None for local processes (``processes`` of them, default all cores), "local"
    for a Dask LocalCluster, or a Dask scheduler's address. Failed runs are in ``failed.csv`` and
    ``ResultsFolder(out, experiment).failures(...)``.
    """
    folder = ResultsFolder(out, experiment)
    folder.check()
    specs = experiment.runs()
    todo = [s for s in specs if s.run_id not in folder.finished(specs)]
    # the executor before anything is created: a scheduler that does not answer leaves no folder
    executor = make_executor(scheduler, processes, len(todo)) if todo else None
    try:
        folder.prepare()
        done = folder.finished(specs)  # again, now that the folder is ours (locked)
    except BaseException:
        if executor is not None:
            executor.shutdown(wait=False, cancel_futures=True)
        raise
    todo = [s for s in specs if s.run_id not in done]
    with _interrupt_flag() as interrupted:
        return _run_todo(folder, experiment, specs, done, todo, executor, interrupted, progress)


@contextlib.contextmanager
def _interrupt_flag():
    """Ctrl-C (SIGINT) during a sweep, remembered: the handler raises KeyboardInterrupt as usual
    and also sets the flag, so that an interrupt a library swallows (Dask's client runs code in the
    main thread, inside its own handlers) still stops the sweep at the next check. A signal may also
    reach another thread first; the checks poll, so it is acted on within a second."""
    flag = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum, frame):
        flag.set()
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)


def _run_todo(folder, experiment, specs, done, todo, executor, interrupted, progress):
    bar = tqdm(total=len(specs), initial=len(done), unit="run", desc=experiment.name,
               disable=not progress, file=sys.stderr, dynamic_ncols=True)
    try:
        if todo:
            bar.set_postfix_str(executor.description, refresh=True)
            try:
                pending = {}
                for spec in todo:
                    future = executor.submit(run_safely, spec)
                    if future.done():  # run at once (Inline, --processes 1): saved at once, so
                        _record(folder, spec, future)  # that Ctrl-C in a later run keeps it
                        bar.update()
                    else:
                        pending[future] = spec
                    if interrupted.is_set():
                        raise KeyboardInterrupt
                while pending:
                    if interrupted.is_set():
                        raise KeyboardInterrupt
                    ready, _ = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
                    for future in ready:
                        spec = pending.pop(future)
                        _record(folder, spec, future)
                        bar.update()
            except BaseException:
                executor.shutdown(wait=False, cancel_futures=True)
                raise
            executor.shutdown()
        elif executor is not None:  # another sweep finished them while we started
            executor.shutdown()
        if interrupted.is_set():  # (pressed while the last runs came in or the engine closed)
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        bar.close()
        # counted in the folder: an interrupt may land between a run's file and its count
        raise SweepInterrupted(len(folder.finished(specs)), len(specs), folder.path) from None
    bar.close()
    return folder.collect(specs)


def _record(folder: ResultsFolder, spec: RunSpec, future) -> None:
    """Save one finished run, or its failure (also when the engine itself lost it: a Dask task
    whose workers kept dying comes back as KilledWorker)."""
    try:
        result = future.result()
    except BrokenExecutor:
        raise  # the local pool itself broke (a worker process was killed): stop, resume later
    except Exception as err:
        folder.save_failure(spec, f"{type(err).__name__}: {err}")
        return
    if result["ok"]:
        folder.save(spec, result["row"], result["series"])
    else:
        folder.save_failure(spec, result["error"], result["traceback"])
