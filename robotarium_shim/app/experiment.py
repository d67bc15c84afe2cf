"""Run a scenario as a Robotarium-style loop and record everything it does.

The loop has the shape of a Robotarium submission::

    r = Robotarium(number_of_robots=N, initial_conditions=poses0, ...)
    for k in range(steps):
        x = r.get_poses()
        ... targets move, robots in range measure, controller steps ...
        r.set_velocities(ids, dxu)
        r.step()
    r.call_at_scripts_end()

:func:`run_experiment` writes ``metrics.json``, ``trajectory.npz`` and the
figures into the output folder, also when the run fails halfway (then
``metrics.json`` says ``"completed": false`` and holds the error).
"""

from __future__ import annotations

import contextlib
import io
import json
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers.config import Scenario
from controllers.tracker import CoverageTracker  # noqa: F401 - experiment's name (tests patch it)
from robotarium_shim.app.atomic import replacing
from robotarium_shim.app.closed_loop import ClosedLoop, initial_poses, robotarium_arena, world
from robotarium_shim.app.interrupts import Interrupted, interrupt_signals
from robotarium_shim.app.metrics import (  # noqa: F401 - metric_windows, sensing_cost: experiment's names
    compute_metrics,
    metric_windows,
    sensing_cost,
)
from robotarium_shim.app.progress import Progress
from robotarium_shim.app.runlog import RunLog
from robotarium_shim.app.scenario_io import write_scenario
from robotarium_shim.backends.registry import create_backend
from robotarium_shim.rps.robotarium import Robotarium

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RunResult:
    """A run's metrics, its log, and the files it wrote into ``out_dir``."""

    metrics: dict
    log: RunLog
    out_dir: Path
    files: tuple[Path, ...] = ()
    write_errors: dict[str, str] = field(default_factory=dict)


def run_experiment(
    scenario: Scenario,
    out_dir: str | Path,
    *,
    steps: int | None = None,
    seed: int | None = None,
    show: bool = False,
    figures: bool = True,
    progress: bool = True,
    backend: str = "sim",
    backend_options: Mapping[str, Any] | None = None,
    robotarium_factory: Callable[..., Robotarium] | None = None,
    qp_solver: str = "auto",
) -> RunResult:
    """Run ``scenario`` and write its outputs into ``out_dir``.

    Args:
        scenario: the validated scenario.
        out_dir: output folder (created).
        steps: number of control steps (default: the scenario's).
        seed: seed of every random draw (default: the scenario's).
        show: draw a live matplotlib view instead of running headless.
        figures: write the figures at the end.
        progress: print a progress bar on stderr.
        backend: a backend name of :mod:`robotarium_shim.backends.registry`: ``"sim"``
            (default), ``"mavlink"`` (every robot flown) or ``"mixed"`` (the scenario's
            aerial robots flown, the ground robots simulated).
        backend_options: the backend's options (for the MAVLink ones: ``vehicles``,
            ``autopilot``, ``link_options`` or ``takeoff_altitude``); the output folder is
            their ``log_dir`` and ``mixed`` flies the scenario's aerial robots unless
            ``aerial`` says otherwise.
        robotarium_factory: builds the Robotarium object (overrides ``backend``).
        qp_solver: the safety filter's QP back end (:meth:`CoverageTracker.from_scenario`;
            ``"cvxopt"`` is the exported submission's).
    """
    out = Path(out_dir)
    steps = scenario.run.steps if steps is None else int(steps)
    seed = scenario.run.seed if seed is None else int(seed)
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    prepare_output(out)

    scenario, target_rng, sensor_rng = world(scenario, seed)
    write_scenario(out / "scenario.toml", scenario, steps=steps, seed=seed)
    n = scenario.n_robots
    poses0 = initial_poses(scenario)
    chosen = None
    if robotarium_factory is None:
        options = experiment_backend_options(scenario, backend, out, backend_options)
        if backend in ("mavlink", "mixed"):
            options.setdefault("progress", progress)  # start-up and landing lines on stderr
        chosen = create_backend(backend, poses0, scenario.platform.time_step, **options)

        def robotarium_factory(**kwargs):
            return Robotarium(backend=chosen, arena=robotarium_arena(scenario), **kwargs)

    try:
        r = robotarium_factory(
            number_of_robots=n, show_figure=show, sim_in_real_time=False, initial_conditions=poses0
        )
    except BaseException:
        if chosen is not None:
            chosen.close()  # lands what it flew and stops the emulators it started
        raise
    log = RunLog()
    try:
        loop = ClosedLoop(scenario, r, target_rng, sensor_rng, log, qp_solver=qp_solver)
        controller = loop.controller
        live = None
        if show:
            from robotarium_shim.app.figures import LiveView

            live = LiveView(r.axes, scenario, controller)
    except BaseException:
        r.backend.close()  # nothing ran yet: release what the backend holds
        raise

    error: str | None = None
    bar = Progress(steps, enabled=progress)
    final_points = None
    try:
        with interrupt_signals():
            for k in range(steps):
                sensed = loop.sense()
                out_k = loop.act()
                if live is not None:
                    live.update(k, sensed.poses, out_k, sensed.truth, sensed.measurements)
                bar.update(k + 1)
            final_points = loop.final_points()
            with contextlib.redirect_stdout(io.StringIO()) as report:
                r.call_at_scripts_end()
            robotarium_report = report.getvalue()
    except KeyboardInterrupt as exc:
        error = f"interrupted ({exc.args[0] if isinstance(exc, Interrupted) else 'Ctrl-C'})"
        robotarium_report = ""
    except SystemExit as exc:
        error = f"SystemExit({exc.code!r}) raised during the run"
        robotarium_report = traceback.format_exc()
    except Exception as exc:  # noqa: BLE001 - a failed run still writes what it logged
        error = f"{type(exc).__name__}: {exc}"
        robotarium_report = traceback.format_exc()
    finally:
        bar.close()
        with contextlib.suppress(Exception):
            r.backend.close()

    metrics = compute_metrics(scenario, log, r.errors, seed, final_points)
    metrics["completed"] = error is None
    metrics["requested_steps"] = steps
    if error is not None:
        metrics["error"] = error
    metrics["robotarium_report"] = robotarium_report
    metrics["lost_robots"] = list(r.backend.lost())
    metrics["rejected_measurements"] = int(controller.kalman.rejected_measurements)
    written, failed = save_run(out, log, metrics)
    if figures and len(log):
        fig_written, fig_failed = save_figures(out, scenario, log)
        written += fig_written
        failed |= fig_failed
    if failed:  # say so in the (small, already written) metrics too
        metrics["write_errors"] = failed
        with contextlib.suppress(OSError):
            write_atomically(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    return RunResult(metrics, log, out, (out / "scenario.toml", *written), failed)


def experiment_backend_options(
    scenario: Scenario, backend: str, out: Path, options: Mapping[str, Any] | None
) -> dict[str, Any]:
    """The options a run gives its backend: the user's, plus, for the MAVLink backends,
    tlogs into the output folder, holonomic commands (the controller drives aerial robots
    as holonomic points), the emulated rovers' wheels from the scenario's platform and,
    for ``mavlink``, the scenario's ground robots as rovers and its aerial robots as
    copters; for ``mixed``, the scenario's aerial robots flown."""
    opts = dict(options or {})
    if backend in ("mavlink", "mixed"):
        opts.setdefault("log_dir", str(out))
        opts.setdefault("unicycle_commands", False)
        # The emulated rovers get the platform's wheels; the QP knows no acceleration limit,
        # so theirs lets a wheel reverse from full speed within one control period.
        p = scenario.platform
        opts.setdefault("rover", {"wheel_radius": p.wheel_radius, "base_length": p.base_length,
                                  "max_wheel_speed": p.max_wheel_velocity,
                                  "max_wheel_accel": 2 * p.max_wheel_velocity / p.time_step})  # fmt: skip
    if backend == "mavlink" and opts.get("vehicle_kinds") is None:
        opts["vehicle_kinds"] = [
            "rover" if r.kind == "ground" else "copter" for r in scenario.robots
        ]
    if backend == "mixed":
        aerial = [i for i, r in enumerate(scenario.robots) if r.kind == "aerial"]
        if not aerial and "aerial" not in opts:
            raise ValueError("backend 'mixed': the scenario has no aerial robots to fly")
        opts.setdefault("aerial", aerial)
    return opts


#: The files a run writes into its output folder (figures: robotarium_shim.app.figures).
RUN_FILES = ("scenario.toml", "metrics.json", "trajectory.npz")


class OutputError(ValueError):
    """The output folder cannot be used (not a folder, not writable)."""


def prepare_output(out: Path) -> None:
    """Create ``out``, check that files can be written there (before the first step), and
    remove what an earlier run left there under this run's file names, so that a failed run
    never leaves old figures beside new metrics.

    Raises:
        OutputError: ``out`` is a file, or cannot be created or written.
    """
    from robotarium_shim.app.figures import FIGURES
    from robotarium_shim.app.video import VIDEO_FILE

    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".hetcov-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"--out {out}: cannot write there ({exc.strerror or exc})") from None
    for name in (*RUN_FILES, *(name for name, _ in FIGURES), VIDEO_FILE):
        (out / name).unlink(missing_ok=True)


def write_atomically(path: Path, text: str | None = None, arrays: dict | None = None) -> None:
    """Write ``text`` (or ``arrays`` as a compressed npz) to ``path`` through a temporary
    file: ``path`` holds either the old or the whole new content, and no partial file is
    left behind when the write fails."""
    with replacing(path) as tmp:
        if arrays is not None:
            np.savez_compressed(tmp, **arrays)
        else:
            tmp.write_text(text or "", encoding="utf-8")


def save_run(out: Path, log: RunLog, metrics: dict) -> tuple[list[Path], dict[str, str]]:
    """Write ``metrics.json`` (first: it is small) and ``trajectory.npz``, each atomically.

    Returns the files written and, by file name, why the others could not be written.
    """
    written: list[Path] = []
    failed: dict[str, str] = {}
    jobs = [("metrics.json", {"text": json.dumps(metrics, indent=2) + "\n"})]
    arrays = log.arrays()
    if arrays:
        jobs.append(("trajectory.npz", {"arrays": arrays}))
    for name, content in jobs:
        try:
            write_atomically(out / name, **content)
            written.append(out / name)
        except OSError as exc:
            failed[name] = str(exc)
    return written, failed


def save_figures(out: Path, scenario: Scenario, log: RunLog) -> tuple[list[Path], dict[str, str]]:
    """Draw the figures one by one; a write error skips that figure, a Ctrl-C (or SIGTERM)
    skips the rest.  Returns the figures written and why the others were not."""
    from robotarium_shim.app.figures import FIGURES

    arrays = log.arrays()
    written: list[Path] = []
    failed: dict[str, str] = {}
    with interrupt_signals():
        for k, (name, write) in enumerate(FIGURES):
            try:
                write(out / name, scenario, arrays)
                written.append(out / name)
            except OSError as exc:
                failed[name] = str(exc)
            except KeyboardInterrupt:
                for skipped, _ in FIGURES[k:]:
                    failed[skipped] = "skipped: interrupted while drawing the figures"
                break
    return written, failed
