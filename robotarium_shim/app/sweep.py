"""``hetcov sweep``: every run of a spec as one Dask task, stored so that a rerun resumes.

The client (this process) submits one task per run that has no record yet. A worker runs
:func:`execute_run`: :func:`~robotarium_shim.app.experiment.run_experiment` in a scratch
folder of its own, figures off unless asked, and sends back the run's metrics and small
files. The client writes them into ``DIR/runs/<run_id>/`` and ``run.json`` last, so a run
with a ``run.json`` is finished (successfully or with its error), whatever happens later.
Workers need no shared file system. ``runs.parquet``, ``summary.csv`` and
``comparison.png`` are rebuilt from the run folders at the end (also after an interrupt).

A task that raises is recorded with its error; a worker lost mid-run has its task retried
by the scheduler (``distributed.scheduler.allowed-failures`` times, then recorded as
failed). Rerunning the same command skips every run that has a record
(``retry_failed``: except the failed ones).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robotarium_shim.app.atomic import replacing
from robotarium_shim.app.experiment import OutputError, interrupt_signals
from robotarium_shim.app.progress import Progress
from robotarium_shim.app.sweep_spec import RunTask, SweepSpec

RUN_RECORD = "run.json"
#: Files a worker sends back (with ``figures``, also its PNGs).
KEPT_FILES = ("metrics.json", "scenario.toml")


@dataclass(frozen=True)
class SweepReport:
    """What one ``hetcov sweep`` invocation did."""

    total: int
    skipped: int
    executed: int
    failed: int
    interrupted: bool
    out_dir: Path

    def as_dict(self) -> dict[str, Any]:
        fields = ("total", "skipped", "executed", "failed", "interrupted")
        return {k: getattr(self, k) for k in fields} | {"out": str(self.out_dir)}


def execute_run(task: RunTask, figures: bool = False) -> dict[str, Any]:
    """Run one task (on a worker) and return its record and files; never raises for a
    failing run: its error is in the record."""
    import matplotlib

    matplotlib.use("Agg")
    from robotarium_shim.app.experiment import run_experiment

    start = time.perf_counter()
    record: dict[str, Any] = {"worker": f"{socket.gethostname()}:{os.getpid()}"}
    files: dict[str, bytes] = {}
    with tempfile.TemporaryDirectory(prefix="hetcov-run-") as tmp:
        try:
            result = run_experiment(
                task.scenario, tmp, steps=task.steps, seed=task.seed, figures=figures,
                progress=False,
            )  # fmt: skip
            record["completed"] = bool(result.metrics["completed"])
            record["error"] = result.metrics.get("error")
            keep = [p for p in result.files if p.name in KEPT_FILES or p.suffix == ".png"]
            files = {p.name: p.read_bytes() for p in keep if p.is_file()}
        except Exception as exc:  # noqa: BLE001 - a failing run is a result of the sweep
            record["completed"] = False
            record["error"] = f"{type(exc).__name__}: {exc}"
            record["traceback"] = traceback.format_exc()
    record["seconds"] = time.perf_counter() - start
    return {"record": record, "files": files}


def finished_runs(out: Path, tasks: list[RunTask], retry_failed: bool = False) -> set[str]:
    """The ids of ``tasks`` that have a record in ``out/runs`` (a failed one only unless
    ``retry_failed``)."""
    done = set()
    for task in tasks:
        path = out / "runs" / task.run_id / RUN_RECORD
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if record.get("completed") or not retry_failed:
            done.add(task.run_id)
    return done


def store_result(out: Path, task: RunTask, result: dict[str, Any]) -> dict[str, Any]:
    """Write a run's files, then its ``run.json`` (last: it marks the run finished); files
    of an earlier attempt (``retry_failed``) that this one did not send are removed."""
    folder = out / "runs" / task.run_id
    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.iterdir():
        if old.is_file() and old.name not in result["files"]:
            old.unlink()
    for name, content in result["files"].items():
        with replacing(folder / name) as tmp:
            tmp.write_bytes(content)
    record = task.key_fields() | result["record"]
    with replacing(folder / RUN_RECORD) as tmp:
        tmp.write_text(json.dumps(record, indent=1, default=str) + "\n", encoding="utf-8")
    return record


def failure(exc: BaseException) -> dict[str, Any]:
    """The result of a task the cluster could not run (e.g. its workers kept dying)."""
    error = f"{type(exc).__name__}: {exc}"
    return {"record": {"completed": False, "error": error, "seconds": None}, "files": {}}


def local_cluster(workers: int):
    """A ``distributed.LocalCluster`` of ``workers`` single-threaded worker processes (a
    run is one Python thread), without a dashboard; the scheduler's own HTTP routes on a
    free loopback port (not 8787, which another cluster may hold)."""
    import logging

    from distributed import LocalCluster

    with _sigint_ignored():  # the worker processes inherit it: Ctrl-C is the client's alone
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
            silence_logs=logging.ERROR,
        )


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT ignored while processes are started (main thread only): a Ctrl-C in the
    terminal reaches the whole process group, and the client, not each worker, handles it
    (it stores what finished and closes the cluster)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    *,
    client=None,
    workers: int | None = None,
    scheduler: str | None = None,
    figures: bool = False,
    retry_failed: bool = False,
    progress: bool = True,
    on_result: Callable[[RunTask, dict[str, Any]], None] | None = None,
) -> SweepReport:
    """Run every task of ``spec`` that ``out_dir`` has no record of, on ``client`` (an
    existing ``distributed.Client``), the cluster at ``scheduler``, or a new local cluster
    of ``workers`` processes (default: the cores), then write ``runs.parquet``,
    ``summary.csv`` and ``comparison.png``.

    ``on_result(task, record)`` is called in the client after each run is stored.
    A Ctrl-C or SIGTERM stops the sweep after storing what finished
    (``report.interrupted``); the runs still going are run again by the next invocation.
    """
    from robotarium_shim.app.sweep_summary import write_outputs

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out}: exists and is not a folder")
    tasks = spec.tasks()  # a bad scenario or parameter fails here, before anything is written
    out.mkdir(parents=True, exist_ok=True)
    done = finished_runs(out, tasks, retry_failed)
    pending = [t for t in tasks if t.run_id not in done]
    counts = {"executed": 0, "failed": 0}
    interrupted = False
    if pending:
        try:
            with interrupt_signals(), _connect(client, scheduler, workers) as active:
                _execute(active, pending, out, figures, progress, on_result, counts)
        except KeyboardInterrupt:
            interrupted = True
    write_outputs(out, tasks)
    return SweepReport(
        len(tasks), len(done), counts["executed"], counts["failed"], interrupted, out
    )


class _connect:
    """The client to use: the caller's (left open), or a new one to ``scheduler`` or to a
    new local cluster (both closed on exit)."""

    def __init__(self, client, scheduler: str | None, workers: int | None) -> None:
        self.given, self.scheduler = client, scheduler
        self.workers = workers or default_workers()
        self.owned: list[Any] = []

    def __enter__(self):
        if self.given is not None:
            return self.given
        from distributed import Client

        if self.scheduler is not None:
            client = Client(self.scheduler)  # waits distributed.comm.timeouts.connect
        else:
            cluster = local_cluster(self.workers)
            self.owned.append(cluster)
            client = Client(cluster)
        self.owned.insert(0, client)
        return client

    def __exit__(self, *exc) -> None:
        for thing in self.owned:
            try:
                thing.close()
            except Exception:  # noqa: BLE001 - closing after an interrupt may time out
                pass


def _execute(client, pending, out, figures, progress, on_result, counts) -> None:
    """Submit ``pending`` and store each result as it arrives (``counts``: executed and
    failed so far, kept when interrupted)."""
    from distributed import as_completed

    by_key = {f"hetcov-run-{task.run_id}": task for task in pending}
    # only `running` holds the futures: a stored run's result is released by the cluster
    running = as_completed(
        client.submit(execute_run, task, figures, key=key, pure=False, priority=-k)
        for k, (key, task) in enumerate(by_key.items())
    )
    bar = Progress(len(pending), enabled=progress, label="runs")
    try:
        for future in running:
            task = by_key[future.key]
            try:
                result = future.result()
            except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: record and go on
                result = failure(exc)
            record = store_result(out, task, result)
            counts["executed"] += 1
            if not record["completed"]:
                counts["failed"] += 1
                gap = "\n" if bar.tty and progress else ""  # off the bar's line
                print(f"{gap}hetcov: run {task.run_id} failed: {record['error']}", file=sys.stderr)
            if on_result is not None:
                on_result(task, record)
            bar.update(counts["executed"])
    finally:
        bar.close()
        with contextlib.suppress(Exception):  # the cluster may be going down (Ctrl-C)
            client.cancel(list(running.futures))
