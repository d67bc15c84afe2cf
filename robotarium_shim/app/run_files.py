"""The files a Robotarium run of a hetcov export leaves, and how they are read back.

The Robotarium returns what a script saved in its working folder as data files (``.npy``
or ``.mat``) and everything it printed as ``log.txt`` (Robotarium Python guide, public
2.x repository ``robotarium/robotarium_python_simulator``, ``Robotarium_Python_Guide.pdf``,
"Experiment Outputs": (e) Data Files, (f) Log Files).  The exported ``main.py`` leaves:

* ``hetcov_steps_000.npy``, ``hetcov_steps_001.npy``, ... (:func:`steps_file`): one
  record per step (a numpy structured array, no pickle) with the fields of
  :class:`~robotarium_shim.app.runlog.RunLog` plus ``run_id``, :data:`SEGMENT_STEPS`
  steps per file (one file for the paper's 1000 steps).  Every :data:`FLUSH_EVERY` steps
  and at the end the file of the current steps is rewritten through a temporary file and
  a rename, so the files always hold a whole prefix of the run: a run stopped early (time
  limit, exception, kill) returns every step up to its last save, and a kill during a
  write leaves the previous version (and at most a stray ``hetcov_steps_NNN.tmp.npy``,
  which is never read).  A save costs the same at step 27,000 as at step 100: only the
  current file (at most 1000 steps, about 1 MB) is written.
* :data:`META_FILE` ``hetcov_meta.npy``: one JSON text (a 0-d unicode array): the export
  version, the hetcov version, the run id, the scenario as exported and its hash, the
  seed, the rps generation, and at the end the state (``completed`` / ``failed``), the
  error and the poses after the last step.  Written at the start and at the end.
* on stdout (``log.txt``): a start line (:data:`START_MARK`, with the scenario hash, the
  seed, the versions and the run id), a progress line every :data:`PROGRESS_EVERY` steps,
  and a summary (RMSE, NEES, filter counts, step times, and a WARNING with the count of
  steps whose loop took more than the Robotarium's 0.033 s).

:func:`read_returned` reads such a folder back and refuses, with a message naming the
file, a missing or truncated file, files of two runs or two scenarios, and another
export version.  This module is copied into the export (``hetcov_run_files.py``): numpy
and the standard library only.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robotarium_shim.app.atomic import replacing
from robotarium_shim.app.metrics import compute_metrics, time_stats_ms
from robotarium_shim.app.runlog import RunLog

#: The layout of the files below; :func:`read_returned` reads this version only.
EXPORT_VERSION = 1
#: Steps between two saves of the steps (3.3 s on the Robotarium).
FLUSH_EVERY = 100
#: Steps per steps file (a multiple of FLUSH_EVERY).
SEGMENT_STEPS = 1000
#: Steps between two progress lines on stdout.
PROGRESS_EVERY = 100
STEPS_PATTERN = "hetcov_steps_*.npy"
META_FILE = "hetcov_meta.npy"
LOG_FILE = "log.txt"
#: The files ``hetcov robotarium results`` reads, as the Robotarium returns them.
RETURNED_FILES = ("hetcov_steps_000.npy (and _001, ... every 1000 steps)", META_FILE, LOG_FILE)
START_MARK = "hetcov start:"
SUMMARY_MARK = "hetcov summary:"
FORMAT = "hetcov robotarium run"
#: The Robotarium's period: a loop slower than this stretches the iteration (the guide,
#: "Communication Delays": "if your submitted code takes longer than 0.033 seconds to
#: execute a single loop this time delay will increase").
ROBOTARIUM_STEP = 0.033
_START_KEYS = ("export", "hetcov", "run", "scenario_hash", "seed", "steps", "robots", "targets",
               "rps", "flush_every")  # fmt: skip
_KEY_VALUE = re.compile(r"(\w+)=(\S+)")


class ReturnedDataError(ValueError):
    """The returned files cannot be read as one hetcov run (the message names the file)."""


def steps_file(index: int) -> str:
    """The name of the ``index``-th steps file (steps ``1000 index + 1`` onwards)."""
    return f"hetcov_steps_{index:03d}.npy"


def scenario_hash(mapping: dict) -> str:
    """SHA-256 of the scenario mapping as canonical JSON (sorted keys, no spaces)."""
    text = json.dumps(mapping, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def step_records(log: RunLog, run_id: int, start: int = 0, stop: int | None = None) -> np.ndarray:
    """Steps ``start`` to ``stop`` of the log as a structured array, one record per step,
    each with ``run_id``."""
    arrays = log.arrays(start, stop)
    dtype = [("run_id", "<i8")] + [(k, a.dtype.str, a.shape[1:]) for k, a in arrays.items()]
    records = np.zeros(len(arrays["cost"]), dtype=dtype)
    records["run_id"] = run_id
    for name, values in arrays.items():
        records[name] = values
    return records


def save_array(path: Path, array: np.ndarray) -> None:
    """``np.save`` through a temporary file and a rename (no pickle)."""
    with replacing(path) as tmp:
        np.save(tmp, array, allow_pickle=False)


def _line(*parts: object) -> None:
    print(*parts, flush=True)  # flushed: a killed run's log.txt keeps every line


class RunRecorder:
    """What the exported ``main.py`` saves and prints (see the module docstring).

    ``mapping`` is the scenario as exported (``hetcov_scenario.SCENARIO``), ``scenario``
    the validated one the run uses (priors drawn).
    """

    def __init__(
        self,
        folder: str | os.PathLike[str],
        mapping: dict,
        scenario,
        *,
        hetcov_version: str,
        generation: str,
        flush_every: int = FLUSH_EVERY,
        progress_every: int = PROGRESS_EVERY,
    ) -> None:
        self.folder = Path(folder)
        self.scenario = scenario
        self.log = RunLog()
        self.flush_every = int(flush_every)
        self.progress_every = int(progress_every)
        self.run_id = int.from_bytes(os.urandom(8), "little") >> 1
        self.saved = 0  # steps in the steps file
        self.meta = {
            "format": FORMAT,
            "export_version": EXPORT_VERSION,
            "hetcov_version": hetcov_version,
            "run_id": f"{self.run_id:016x}",
            "scenario_name": scenario.name,
            "scenario_hash": scenario_hash(mapping),
            "scenario": mapping,
            "seed": int(scenario.run.seed),
            "steps_requested": int(scenario.run.steps),
            "robots": int(scenario.n_robots),
            "targets": len(scenario.targets),
            "rps_generation": generation,
            "flush_every": self.flush_every,
            "python": sys.version.split()[0],
            "numpy": np.__version__,
            "state": "running",
        }

    def start(self) -> None:
        """Write the meta file and print the start line."""
        self._write_meta()
        m = self.meta
        values = (m["export_version"], m["hetcov_version"], m["run_id"], m["scenario_hash"],
                  m["seed"], m["steps_requested"], m["robots"], m["targets"],
                  m["rps_generation"], m["flush_every"])  # fmt: skip
        fields = " ".join(f"{k}={v}" for k, v in zip(_START_KEYS, values, strict=True))
        _line(f"{START_MARK} {fields} name={json.dumps(m['scenario_name'])}")

    def step_done(self, steps: int) -> None:
        """After ``step()`` of step ``steps`` (from 1): flush and print when it is time."""
        if steps % self.flush_every == 0:
            self.flush()
        if steps % self.progress_every == 0:
            slow = int(np.sum(np.asarray(self.log.loop_time) > ROBOTARIUM_STEP))
            t = time_stats_ms(self.log.step_time[-self.progress_every :])
            _line(
                f"hetcov step {steps}/{self.meta['steps_requested']}: {self.saved} steps saved, "
                f"cost {self.log.cost[-1]:.5g}, controller step median {t['median']:.1f} ms, "
                f"max {t['max']:.1f} ms (last {self.progress_every} steps), {slow} loops over "
                f"{ROBOTARIUM_STEP * 1e3:.0f} ms so far"
            )

    def flush(self) -> None:
        """Save the steps logged since the last save: rewrite their steps files."""
        k = len(self.log)
        if k == self.saved:
            return
        for index in range(self.saved // SEGMENT_STEPS, (k - 1) // SEGMENT_STEPS + 1):
            start = index * SEGMENT_STEPS
            records = step_records(self.log, self.run_id, start, min(k, start + SEGMENT_STEPS))
            save_array(self.folder / steps_file(index), records)
        self.saved = k

    def finish(
        self,
        error: str | None = None,
        final_poses: np.ndarray | None = None,
        final_points: np.ndarray | None = None,
        rejected_measurements: int | None = None,
    ) -> dict:
        """Flush, write the meta file's end state, print the summary; return the metrics
        (:func:`~robotarium_shim.app.metrics.compute_metrics`, error counts left to rps)."""
        self.flush()
        self.meta.update(
            state="failed" if error else "completed",
            error=error,
            steps_recorded=len(self.log),
            final_poses=None if final_poses is None else np.asarray(final_poses).tolist(),
            final_points=None if final_points is None else np.asarray(final_points).tolist(),
            rejected_measurements=rejected_measurements,
        )
        self._write_meta()
        metrics = compute_metrics(self.scenario, self.log, {}, self.meta["seed"], final_points)
        self._summary(metrics, error)
        return metrics

    def _write_meta(self) -> None:
        save_array(self.folder / META_FILE, np.array(json.dumps(self.meta)))

    def _summary(self, m: dict, error: str | None) -> None:
        state = f"stopped by {error}" if error else "completed"
        files = (self.saved - 1) // SEGMENT_STEPS + 1 if self.saved else 0
        _line(f"{SUMMARY_MARK} {state}: {m['steps']} of {self.meta['steps_requested']} steps "
              f"saved in {files} hetcov_steps_*.npy file(s) and {META_FILE} "
              f"(run {self.meta['run_id']})")  # fmt: skip
        _line(f"hetcov: final position RMSE per target (m): {_rounded(m['final_rmse'])}")
        _line(f"hetcov: position NEES per target (2 for a consistent filter): "
              f"{_rounded(m.get('nees', []))}")  # fmt: skip
        _line(f"hetcov: safety filter: {json.dumps(m['safety_filter'])}")
        for key, what in (("step_time_ms", "controller step time"),
                          ("loop_time_ms", "loop time between step() calls")):  # fmt: skip
            t = m.get(key)
            if t and t["median"] is not None:
                _line(f"hetcov: {what} (ms): median {t['median']:.1f}, p95 {t['p95']:.1f}, "
                      f"max {t['max']:.1f}")  # fmt: skip
        loop = np.asarray(self.log.loop_time)
        slow = int(np.sum(loop > ROBOTARIUM_STEP))
        if slow:
            _line(
                f"WARNING: {slow} of {loop.size} steps took longer than the Robotarium's "
                f"{ROBOTARIUM_STEP} s between step() calls (longest {loop.max() * 1e3:.1f} ms): "
                "each of them stretched its iteration on the Robotarium"
            )


def _rounded(values) -> list[float]:
    return [round(float(v), 4) for v in values]


# ---------------------------------------------------------------------- reading back


@dataclass(frozen=True)
class ReturnedRun:
    """A returned run read back: its meta data, its log (the steps it recorded) and the
    text of ``log.txt``."""

    folder: Path
    meta: dict
    log: RunLog
    log_text: str
    start: dict

    @property
    def completed(self) -> bool:
        """The run ended by itself after its last step (and closed its files)."""
        m = self.meta
        return m.get("state") == "completed" and len(self.log) == m["steps_requested"]

    @property
    def last_logged_step(self) -> int:
        """The last step a progress line of ``log.txt`` names (0 if none)."""
        steps = re.findall(r"hetcov step (\d+)/", self.log_text)
        return int(steps[-1]) if steps else 0


def _load(path: Path) -> np.ndarray:
    if not path.is_file():
        raise ReturnedDataError(
            f"{path}: missing (the Robotarium returns it with the run's data files; "
            f"download {', '.join(RETURNED_FILES)})"
        )
    try:
        return np.load(path, allow_pickle=False)
    except (ValueError, EOFError, OSError) as exc:
        raise ReturnedDataError(
            f"{path}: cannot be read as a .npy file without pickle (truncated, corrupt or not "
            f"hetcov's: {exc})"
        ) from None


def parse_start_line(text: str) -> dict | None:
    """The fields of the first start line in ``text`` (anywhere in a line), or None."""
    for line in text.splitlines():
        if START_MARK in line:
            fields = dict(_KEY_VALUE.findall(line.split(START_MARK, 1)[1]))
            return {k: fields.get(k) for k in _START_KEYS}
    return None


def read_meta(path: Path) -> dict:
    """The meta file's JSON, its export version and its own hash checked."""
    raw = _load(path)
    try:
        meta = json.loads(str(raw[()])) if raw.dtype.kind == "U" and raw.ndim == 0 else None
    except json.JSONDecodeError:
        meta = None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ReturnedDataError(f"{path}: not the meta file of a hetcov export's run")
    if meta.get("export_version") != EXPORT_VERSION:
        raise ReturnedDataError(
            f"{path}: written by export version {meta.get('export_version')} (hetcov "
            f"{meta.get('hetcov_version')}); this hetcov reads export version {EXPORT_VERSION}: "
            "use the hetcov that exported the submission"
        )
    if scenario_hash(meta.get("scenario")) != meta.get("scenario_hash"):
        raise ReturnedDataError(f"{path}: its scenario does not match its own hash (edited?)")
    return meta


def read_returned(folder: str | os.PathLike[str]) -> ReturnedRun:
    """Read the files of a returned run from ``folder`` (see the module docstring).

    Raises:
        ReturnedDataError: a file is missing, unreadable or truncated, from another
            export version, or from another run or scenario than the others.
    """
    root = Path(folder)
    if not root.is_dir():
        raise ReturnedDataError(f"{root}: not a folder")
    log_path = root / LOG_FILE
    if not log_path.is_file():
        raise ReturnedDataError(
            f"{log_path}: missing (the Robotarium's log file of the run: what main.py printed)"
        )
    log_text = log_path.read_text(encoding="utf-8", errors="replace")
    start = parse_start_line(log_text)
    if start is None:
        raise ReturnedDataError(
            f"{log_path}: no '{START_MARK}' line: not the log of a run of a hetcov export"
        )
    meta_path = root / META_FILE
    meta = read_meta(meta_path)
    if start["export"] != str(EXPORT_VERSION):
        raise ReturnedDataError(
            f"{log_path}: written by export version {start['export']}; this hetcov reads "
            f"export version {EXPORT_VERSION}"
        )
    for key, meta_key in (("scenario_hash", "scenario_hash"), ("run", "run_id")):
        if start[key] != meta[meta_key]:
            what = "scenario" if key == "scenario_hash" else "run"
            raise ReturnedDataError(
                f"{log_path}: its start line names {what} {start[key]}, {meta_path.name} "
                f"{meta[meta_key]}: the files are from two different {what}s"
            )
    records = _read_steps(root, meta)
    saved = meta.get("steps_recorded")
    if saved is not None and records.size < saved:
        raise ReturnedDataError(
            f"{root / steps_file(records.size // SEGMENT_STEPS)}: missing: {META_FILE} says the "
            f"run saved {saved} steps, the steps files hold {records.size}"
        )
    log = RunLog.from_arrays(records)
    return ReturnedRun(root, meta, log, log_text, start)


def _read_steps(root: Path, meta: dict) -> np.ndarray:
    """The records of the steps files, checked and joined."""
    names = sorted(p.name for p in root.glob(STEPS_PATTERN) if ".tmp." not in p.name)
    if not names:
        raise ReturnedDataError(
            f"{root / steps_file(0)}: missing: the run saved no step (it stopped before its "
            f"first save at step {meta['flush_every']}), or the file was not downloaded"
        )
    parts = []
    for index, name in enumerate(names):
        path = root / name
        if name != steps_file(index):
            raise ReturnedDataError(f"{root / steps_file(index)}: missing (there is {name})")
        records = _checked_records(_load(path), meta, path)
        if index < len(names) - 1 and records.size != SEGMENT_STEPS:
            raise ReturnedDataError(
                f"{path}: {records.size} steps, not {SEGMENT_STEPS}, yet {names[index + 1]} follows"
            )
        parts.append(records)
    try:
        records = np.concatenate(parts)
    except (TypeError, ValueError):
        raise ReturnedDataError(
            f"{root / names[-1]}: its fields differ from {names[0]}'s"
        ) from None
    if records.size > meta["steps_requested"]:
        raise ReturnedDataError(
            f"{root / names[-1]}: {records.size} steps in all, more than the "
            f"{meta['steps_requested']} the run asked for"
        )
    return records


def _checked_records(records: np.ndarray, meta: dict, path: Path) -> np.ndarray:
    names = records.dtype.names or ()
    expected = {"run_id", "poses", "points", "truth", "estimates", "covariances", "measured",
                "cost", "filter_status", "step_time"}  # fmt: skip
    if records.ndim != 1 or not expected <= set(names):
        raise ReturnedDataError(f"{path}: not a steps file of export version {EXPORT_VERSION}")
    if records.size and not np.all(records["run_id"] == int(meta["run_id"], 16)):
        raise ReturnedDataError(
            f"{path}: holds steps of another run than {META_FILE} (run {meta['run_id']})"
        )
    n, m = meta["robots"], meta["targets"]
    for name, shape in {"poses": (n, 3), "points": (n, 2), "measured": (m, n)}.items():
        if records.dtype[name].shape != shape:
            raise ReturnedDataError(
                f"{path}: {name} has shape {records.dtype[name].shape} per step, the scenario "
                f"of {META_FILE} needs {shape}"
            )
    return records
