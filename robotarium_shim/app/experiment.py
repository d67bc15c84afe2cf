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
import signal
import threading
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers.config import Scenario
from controllers.tracker import CoverageTracker, zone_from_config
from robotarium_shim.app.atomic import replacing
from robotarium_shim.app.closed_loop import (
    ClosedLoop,
    initial_poses,
    robotarium_arena,
    sensing_state,
    world,
)
from robotarium_shim.app.progress import Progress
from robotarium_shim.app.scenario_io import write_scenario
from robotarium_shim.backends.registry import create_backend
from robotarium_shim.rps.robotarium import Robotarium

Array = NDArray[np.float64]


@dataclass
class RunLog:
    """Per-step records of a run (lists of arrays, stacked on save)."""

    poses: list[Array] = field(default_factory=list)
    points: list[Array] = field(default_factory=list)
    truth: list[Array] = field(default_factory=list)
    estimates: list[Array] = field(default_factory=list)
    covariances: list[Array] = field(default_factory=list)
    measured: list[NDArray[np.bool_]] = field(default_factory=list)
    cost: list[float] = field(default_factory=list)
    centroids: list[Array] = field(default_factory=list)
    u_nominal: list[Array] = field(default_factory=list)
    u_safe: list[Array] = field(default_factory=list)
    commands: list[Array] = field(default_factory=list)
    filter_status: list[str] = field(default_factory=list)
    zone_active: list[NDArray[np.bool_]] = field(default_factory=list)
    arena_active: list[NDArray[np.bool_]] = field(default_factory=list)
    pair_active: list[NDArray[np.bool_]] = field(default_factory=list)
    step_time: list[float] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.cost)

    def record(
        self, poses: Array, truth: Array, estimates, measurements, out_k, cost: float
    ) -> None:
        """Append one step: the poses it started from, the true target states, the filter's
        posteriors, who measured whom, what the controller produced (``StepOutput``) and
        the cost (17) (:func:`sensing_cost`)."""
        n = poses.shape[0]
        self.poses.append(poses)
        self.points.append(out_k.points)
        self.truth.append(truth)
        self.estimates.append(np.array([e.x for e in estimates]))
        self.covariances.append(np.array([e.P for e in estimates]))
        measured = np.zeros((len(estimates), n), dtype=bool)
        for m in measurements:
            measured[m.target, m.robot] = True
        self.measured.append(measured)
        self.cost.append(float(cost))
        self.centroids.append(out_k.coverage.centroids)
        self.u_nominal.append(out_k.u_nominal)
        self.u_safe.append(out_k.u_safe)
        self.commands.append(out_k.commands)
        self.filter_status.append(out_k.safety.status)
        active = out_k.safety.active
        none = np.zeros(n, dtype=bool)
        self.zone_active.append(none if active is None else active.zone)
        self.arena_active.append(none if active is None else active.arena)
        self.pair_active.append(none if active is None else active.pair)

    def arrays(self) -> dict[str, Array]:
        out: dict[str, Array] = {}
        for name, values in self.__dict__.items():
            if name == "filter_status":
                out[name] = np.array(values, dtype="U10")
            elif values:
                out[name] = np.asarray(values)
        return out


@dataclass(frozen=True)
class RunResult:
    """A run's metrics, its log, and the files it wrote into ``out_dir``."""

    metrics: dict
    log: RunLog
    out_dir: Path
    files: tuple[Path, ...] = ()
    write_errors: dict[str, str] = field(default_factory=dict)


def compute_metrics(
    scenario: Scenario,
    log: RunLog,
    errors: dict[str, int],
    seed: int,
    final_points: Array | None = None,
) -> dict:
    """The run's metrics (see README, "Outputs")."""
    k = len(log)
    metrics: dict = {"scenario": scenario.name, "steps": k, "seed": seed}
    metrics["cost"] = [float(c) for c in log.cost]
    pts = np.asarray(log.points) if k else np.zeros((0, scenario.n_robots, 2))
    if final_points is not None:
        pts = np.concatenate((pts, final_points[None]), axis=0)
    n = scenario.n_robots
    if n > 1 and pts.shape[0]:
        i, j = np.triu_indices(n, k=1)
        d = np.linalg.norm(pts[:, i] - pts[:, j], axis=2)
        metrics["min_pairwise_distance"] = float(d.min())
    else:
        metrics["min_pairwise_distance"] = None
    margins = []
    for r_idx, robot in enumerate(scenario.robots):
        for zname in robot.zones:
            zone = zone_from_config(scenario.zone(zname))
            margins += [float(zone.barrier(p)[0].min()) for p in pts[:, r_idx]]
    metrics["min_zone_margin"] = min(margins) if margins else None
    metrics["collisions"] = int(errors.get("collision", 0))
    metrics["boundary_violations"] = int(errors.get("boundary", 0))
    metrics["actuator_limit_violations"] = int(errors.get("actuator", 0))
    within, rmse = [], []
    if k:
        truth = np.asarray(log.truth)
        est = np.asarray(log.estimates)
        cov = np.asarray(log.covariances)
        err = est[:, :, :2] - truth[:, :, :2]
        sig = np.sqrt(np.stack((cov[:, :, 0, 0], cov[:, :, 1, 1]), axis=-1))
        for n_t in range(truth.shape[1]):
            after = _after(k, NEES_FROM)
            e, s = np.abs(err[after, n_t]), sig[after, n_t]
            within.append(float(np.mean(e <= 2.0 * s)))
            last = err[-FINAL_STEPS:, n_t]
            rmse.append(float(np.sqrt(np.mean(np.sum(last * last, axis=1)))))
    metrics["within_2sigma"] = within
    metrics["final_rmse"] = rmse
    t = np.asarray(log.step_time) * 1e3
    metrics["step_time_ms"] = (
        {"median": float(np.median(t)), "p95": float(np.percentile(t, 95)), "max": float(t.max())}
        if t.size
        else {"median": None, "p95": None, "max": None}
    )
    statuses = np.asarray(log.filter_status)
    metrics["safety_filter"] = {
        s: int(np.sum(statuses == s)) for s in ("solved", "recovering", "relaxed", "braked")
    }
    metrics["final_cost"] = float(np.mean(log.cost[-FINAL_STEPS:])) if k else None
    if k:  # steps in which a barrier row binds / the filter changed a nominal velocity at all
        rows = (np.asarray(a).any(axis=1) for a in (log.zone_active, log.arena_active,
                                                     log.pair_active))  # fmt: skip
        metrics["safety_filter"]["barrier_steps"] = int(np.sum(np.logical_or.reduce(list(rows))))
        change = np.abs(np.asarray(log.u_safe) - np.asarray(log.u_nominal)).max(axis=(1, 2))
        metrics["safety_filter"]["changed_steps"] = int(np.sum(change > INTERVENTION_TOL))
    if k:
        measured = np.asarray(log.measured)
        metrics["measurement_steps"] = [
            int(np.sum(np.any(measured[:, n_t], axis=1))) for n_t in range(measured.shape[1])
        ]
        metrics.update(team_metrics(log, pts))
        metrics["nees"] = position_nees(log)
    return metrics


# Robot and team shares are taken after the first SHARE_FROM steps (the approach), the
# NEES after NEES_FROM (the prior's transient), as in the README's "Outputs".
SHARE_FROM = 200
NEES_FROM = 100
# final_rmse and final_cost are taken over the last FINAL_STEPS steps; the safety filter
# changed a step's velocities where it moved one by more than INTERVENTION_TOL (m/s), which
# includes the wheel limits; its barriers intervened where a zone, arena or pair row binds.
FINAL_STEPS = 200
INTERVENTION_TOL = 1e-6


def metric_windows(steps: int) -> dict[str, str]:
    """The steps each windowed metric of a ``steps``-step run is taken over, in words:
    ``final`` (final_rmse, final_cost), ``nees`` (nees, within_2sigma) and ``shares``
    (measuring_fraction, multi_robot_fraction)."""

    def after(start: int) -> str:
        return f"after step {start}" if steps > start else f"all {steps} steps"

    final = f"last {FINAL_STEPS} steps" if steps > FINAL_STEPS else f"all {steps} steps"
    return {"final": final, "nees": after(NEES_FROM), "shares": after(SHARE_FROM)}


def sensing_cost(scenario: Scenario, controller: CoverageTracker, out_k, lost) -> float:
    """The cost (17) of this step with the scenario's weights f_pc(r): the controller's own
    cost, or, when it partitions with other weights (the ``homogeneous`` variant), (17)
    evaluated at its points under its posterior, so that costs compare across variants
    (:func:`~robotarium_shim.app.closed_loop.sensing_state`)."""
    return float(sensing_state(scenario, controller, out_k, lost).cost)


def _after(k: int, start: int) -> slice:
    """Steps after ``start``, or all of them for a run too short to have any."""
    return slice(start, None) if k > start else slice(0, None)


def team_metrics(log: RunLog, points: Array) -> dict:
    """``per_robot`` (path length of the controlled point, measuring share, steps with an
    active zone / arena / pair row) and ``multi_robot_fraction`` per target."""
    k = len(log)
    measured = np.asarray(log.measured)  # (K, M, N)
    later = measured[_after(k, SHARE_FROM)]
    path = np.linalg.norm(np.diff(points, axis=0), axis=2).sum(axis=0)
    zone, arena, pair = (
        np.asarray(a) for a in (log.zone_active, log.arena_active, log.pair_active)
    )
    per_robot = [
        {
            "robot": i + 1,
            "distance_travelled": float(path[i]),
            "measuring_fraction": float(np.mean(np.any(later[:, :, i], axis=1))),
            "zone_active_steps": int(zone[:, i].sum()),
            "arena_active_steps": int(arena[:, i].sum()),
            "pair_active_steps": int(pair[:, i].sum()),
        }
        for i in range(measured.shape[2])
    ]
    multi = [float(np.mean(later[:, n].sum(axis=1) >= 2)) for n in range(measured.shape[1])]
    return {"per_robot": per_robot, "multi_robot_fraction": multi}


def position_nees(log: RunLog) -> list[float]:
    """Mean position NEES per target, ``e^T P[:2,:2]^-1 e`` (expectation 2 for a consistent
    filter), over the steps after ``NEES_FROM``."""
    k = len(log)
    err = (np.asarray(log.estimates) - np.asarray(log.truth))[_after(k, NEES_FROM), :, :2]
    cov = np.asarray(log.covariances)[_after(k, NEES_FROM), :, :2, :2]
    nees = np.einsum("kni,kni->kn", err, np.linalg.solve(cov, err[..., None])[..., 0])
    return [float(v) for v in nees.mean(axis=0)]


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
        loop = ClosedLoop(scenario, r, target_rng, sensor_rng, log)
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


class Interrupted(KeyboardInterrupt):
    """SIGTERM or SIGHUP during a run: handled like Ctrl-C (what was logged is written)."""


@contextlib.contextmanager
def interrupt_signals():
    """Turn SIGTERM and SIGHUP into :class:`Interrupted` while a run steps (main thread only;
    elsewhere the signals keep their handlers)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise Interrupted(signal.Signals(signum).name)

    wanted = [getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name)]
    previous = {sig: signal.signal(sig, handler) for sig in wanted}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def prepare_output(out: Path) -> None:
    """Create ``out``, check that files can be written there (before the first step), and
    remove what an earlier run left there under this run's file names, so that a failed run
    never leaves old figures beside new metrics.

    Raises:
        OutputError: ``out`` is a file, or cannot be created or written.
    """
    from robotarium_shim.app.figures import FIGURES

    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".hetcov-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"--out {out}: cannot write there ({exc.strerror or exc})") from None
    for name in (*RUN_FILES, *(name for name, _ in FIGURES)):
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
