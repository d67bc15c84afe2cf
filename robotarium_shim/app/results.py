"""`hetcov robotarium results DIR --out OUT`: a run the Robotarium returned, as ``hetcov run``
would have written it, and beside it the same scenario and seed in the local simulator.

DIR holds what the Robotarium returns for a run of a hetcov export: the data files
``hetcov_steps_000.npy`` (one per 1000 steps) and ``hetcov_meta.npy`` and the log
``log.txt``
(:mod:`robotarium_shim.app.run_files`).  OUT gets what ``hetcov run`` writes, from the same
functions (:func:`~robotarium_shim.app.metrics.compute_metrics`,
:func:`~robotarium_shim.app.experiment.save_run`,
:func:`~robotarium_shim.app.experiment.save_figures`): ``metrics.json``, ``trajectory.npz``,
``scenario.toml`` and the four figures; then ``sim/`` (the local run of the same scenario,
seed and controller: cvxopt's QP, the generation's base length, the returned run's first
poses, the generation's simulator maths), ``sim_vs_real.json`` and ``sim_vs_real.png``
(:mod:`robotarium_shim.app.sim_vs_real`), and with ``video`` ``run.mp4``.

The Robotarium's error counts (collisions, boundary, actuator) of both runs come from the
shim's ``Robotarium`` of the run's generation: the simulated run counts them as it steps,
the returned run is replayed through it (:class:`ReplayBackend`: its recorded poses and
commands), so that both are counted by the same rules.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controllers.config import Scenario, ScenarioError, draw_priors, scenario_from_mapping
from robotarium_shim.app.run_files import (
    META_FILE,
    SUMMARY_MARK,
    ReturnedDataError,
    ReturnedRun,
    read_returned,
    scenario_hash,
)
from robotarium_shim.app.runlog import RunLog
from robotarium_shim.backends.base import Array, Backend
from robotarium_shim.rps.generations import SPECS
from vehicles.targets import world_streams

#: The folder of OUT that holds the simulated run.
SIM_FOLDER = "sim"
COMPARISON_FILES = ("sim_vs_real.json", "sim_vs_real.png")


@dataclass(frozen=True)
class ResultsReport:
    """What :func:`robotarium_results` wrote and found."""

    metrics: dict
    comparison: dict
    files: tuple[Path, ...]
    write_errors: dict[str, str]


class ReplayBackend(Backend):
    """Plays back recorded poses ``(K+1, N, 3)``: ``advance()`` moves to the next one."""

    def __init__(self, poses: Array, time_step: float) -> None:
        self._poses = np.asarray(poses, dtype=np.float64)
        self._k = 0
        self.number_of_robots = self._poses.shape[1]
        self.time_step = float(time_step)

    def poses(self) -> Array:
        return self._poses[min(self._k, len(self._poses) - 1)].T.copy()

    def command(self, velocities: Array) -> None:
        pass

    def advance(self) -> None:
        self._k += 1


def robotarium_for(generation: str, scenario: Scenario, **kwargs):
    """The shim's ``Robotarium`` of ``generation``: placed on its initial conditions (2.x:
    no start-up drive), in the scenario's arena, not paced, no figure unless asked."""
    from robotarium_shim.rps.robotarium import Robotarium

    extra: dict = {"skip_initialization": True} if generation == "2.x" else {}
    bounds = scenario.arena.bounds
    if bounds != SPECS[generation].bounds:
        extra["arena"] = bounds
    return Robotarium(generation=generation, **extra, **kwargs)


def replayed_errors(
    generation: str, scenario: Scenario, log: RunLog, final_poses: Array | None
) -> tuple[dict, str]:
    """The Robotarium's error counts and end-of-run report for the recorded steps of ``log``
    (the shim's checks of ``generation`` on the recorded poses and commands)."""
    poses = np.asarray(log.poses)
    if final_poses is not None:
        poses = np.concatenate((poses, np.asarray(final_poses)[None]), axis=0)
    spec = SPECS[generation]
    backend = ReplayBackend(poses, spec.time_step)
    n = poses.shape[1]
    r = robotarium_for(generation, scenario, number_of_robots=n, show_figure=False,
                       sim_in_real_time=False, initial_conditions=poses[0].T,
                       backend=backend)  # fmt: skip
    for commands in log.commands:
        r.get_poses()
        r.set_velocities(np.arange(n), np.asarray(commands).T)
        r.step()
    return r.errors, r.report()


def returned_scenario(returned: ReturnedRun) -> Scenario:
    """The returned run's scenario as it ran: the generation's base length, priors drawn
    from the run's seed (as ``main.py`` drew them)."""
    meta = returned.meta
    try:
        scenario = scenario_from_mapping(meta["scenario"])
    except ScenarioError as exc:
        raise ReturnedDataError(f"{returned.folder / META_FILE}: its scenario: {exc}") from None
    if meta.get("rps_generation") not in SPECS:
        raise ReturnedDataError(
            f"{returned.folder / META_FILE}: unknown rps generation {meta.get('rps_generation')!r}"
        )
    if scenario.n_robots != meta["robots"] or len(scenario.targets) != meta["targets"]:
        raise ReturnedDataError(f"{returned.folder / META_FILE}: its scenario does not match it")
    base = SPECS[meta["rps_generation"]].base_length
    platform = dataclasses.replace(scenario.platform, base_length=base)
    prior_rng = world_streams(int(meta["seed"]))[2]
    return draw_priors(dataclasses.replace(scenario, platform=platform), prior_rng)


def check_scenario(returned: ReturnedRun, expected: str | os.PathLike[str]) -> None:
    """Refuse a returned run of another scenario than ``expected`` (a built-in name or a
    TOML file), by the hash of the mapping."""
    from robotarium_shim.app.scenario_io import load_scenario_with_source

    _, mapping = load_scenario_with_source(expected)
    if scenario_hash(mapping) != returned.meta["scenario_hash"]:
        raise ReturnedDataError(
            f"{returned.folder / META_FILE}: from scenario {returned.meta['scenario_name']!r} "
            f"(hash {returned.meta['scenario_hash'][:12]}), not {expected} (hash "
            f"{scenario_hash(mapping)[:12]})"
        )


def returned_metrics(returned: ReturnedRun, scenario: Scenario) -> dict:
    """``metrics.json`` of the returned run: ``hetcov run``'s keys, the same function."""
    from robotarium_shim.app.metrics import compute_metrics

    meta, log = returned.meta, returned.log
    final_poses = meta.get("final_poses")
    final_points = meta.get("final_points")
    errors, _ = replayed_errors(meta["rps_generation"], scenario, log, final_poses)
    metrics = compute_metrics(scenario, log, errors, int(meta["seed"]), final_points)
    metrics["completed"] = returned.completed
    metrics["requested_steps"] = meta["steps_requested"]
    if not returned.completed:
        metrics["error"] = (
            f"the run stopped early: its data end at step {len(log)} of "
            f"{meta['steps_requested']} (log.txt's last progress line: step "
            f"{returned.last_logged_step}; state {meta.get('state')!r}"
            + (f", {meta['error']}" if meta.get("error") else "")
            + ")"
        )
    metrics["robotarium_report"] = _rps_report(returned.log_text)
    metrics["lost_robots"] = []
    metrics["rejected_measurements"] = meta.get("rejected_measurements")
    metrics["returned"] = {
        k: meta.get(k)
        for k in (
            "run_id",
            "rps_generation",
            "hetcov_version",
            "export_version",
            "scenario_hash",
            "python",
            "numpy",
            "state",
        )  # fmt: skip
    }
    metrics["returned"]["last_logged_step"] = returned.last_logged_step
    return metrics


def _rps_report(log_text: str) -> str:
    """What rps printed after the submission's summary (its end-of-run report)."""
    lines = log_text.splitlines()
    ends = [i for i, line in enumerate(lines) if SUMMARY_MARK in line]
    if not ends:
        return ""
    tail = [line for line in lines[ends[-1] + 1 :] if not line.startswith(("hetcov", "WARNING"))]
    return "\n".join(tail).strip() + ("\n" if tail else "")


def simulated_twin(returned: ReturnedRun, scenario: Scenario, out: Path, progress: bool):
    """The same scenario, seed and controller in the local simulator of the returned run's
    generation, from the returned run's first poses, for as many steps as it has."""
    from robotarium_shim.app.experiment import run_experiment

    first = np.asarray(returned.log.poses[0], dtype=np.float64)
    robots = tuple(
        dataclasses.replace(robot, initial_pose=tuple(float(v) for v in first[i]))
        for i, robot in enumerate(scenario.robots)
    )
    generation = returned.meta["rps_generation"]

    def factory(**kwargs):
        return robotarium_for(generation, scenario, backend="sim", **kwargs)

    return run_experiment(
        dataclasses.replace(scenario, robots=robots), out, steps=len(returned.log),
        seed=int(returned.meta["seed"]), figures=False, progress=progress,
        robotarium_factory=factory, qp_solver="cvxopt",
    )  # fmt: skip


def _write_comparison(
    out: Path, scenario: Scenario, real: RunLog, sim: RunLog, comparison: dict,
    failed: dict[str, str],
) -> list[Path]:  # fmt: skip
    """``sim_vs_real.json`` and ``.png``; what failed goes into ``failed``."""
    from robotarium_shim.app.experiment import write_atomically
    from robotarium_shim.app.sim_vs_real import write_comparison_figure

    json_path, png = (out / name for name in COMPARISON_FILES)
    written = []
    try:
        write_atomically(json_path, json.dumps(comparison, indent=1) + "\n")
        written.append(json_path)
    except OSError as exc:
        failed[json_path.name] = str(exc)
    try:
        write_comparison_figure(png, scenario, real.arrays(), sim.arrays(), comparison)
        written.append(png)
    except OSError as exc:
        failed[png.name] = str(exc)
    return written


def robotarium_results(
    folder: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    scenario: str | os.PathLike[str] | None = None,
    video: bool = False,
    progress: bool = True,
) -> ResultsReport:
    """Write the returned run in ``folder`` as ``hetcov run`` would, and its comparison
    with the simulated run, into ``out_dir`` (see the module docstring).

    Raises:
        ReturnedDataError: bad input (nothing is written then).
        OutputError: ``out_dir`` cannot be written.
    """
    from robotarium_shim.app.experiment import prepare_output, save_figures, save_run
    from robotarium_shim.app.scenario_io import write_scenario
    from robotarium_shim.app.sim_vs_real import compare_runs

    returned = read_returned(folder)
    if scenario is not None:
        check_scenario(returned, scenario)
    run_scenario = returned_scenario(returned)
    if not len(returned.log):
        raise ReturnedDataError(f"{returned.folder}: the returned files hold no step")
    metrics = returned_metrics(returned, run_scenario)
    out = Path(out_dir)
    prepare_output(out)
    for name in COMPARISON_FILES:
        (out / name).unlink(missing_ok=True)
    write_scenario(out / "scenario.toml", run_scenario, steps=metrics["requested_steps"],
                   seed=metrics["seed"])  # fmt: skip
    log = returned.log
    written, failed = save_run(out, log, metrics)
    fig_written, fig_failed = save_figures(out, run_scenario, log)
    written += fig_written
    failed |= fig_failed
    comparison: dict = {}
    try:
        sim = simulated_twin(returned, run_scenario, out / SIM_FOLDER, progress)
    except Exception as exc:  # noqa: BLE001 - the returned run's outputs stay written
        failed[SIM_FOLDER] = f"the simulated run could not start: {type(exc).__name__}: {exc}"
        sim = None
    if sim is not None and not len(sim.log):
        failed[SIM_FOLDER] = f"the simulated run logged no step: {sim.metrics.get('error')}"
    elif sim is not None:
        comparison = compare_runs(
            log, metrics, sim.log, sim.metrics, generation=returned.meta["rps_generation"],
            scenario_poses=np.array([r.initial_pose for r in run_scenario.robots]),
        )  # fmt: skip
        written += _write_comparison(out, run_scenario, log, sim.log, comparison, failed)
    if video:
        from robotarium_shim.app.video import VIDEO_FILE, write_video

        try:
            write_video(out / VIDEO_FILE, run_scenario, log.arrays(), progress=progress)
            written.append(out / VIDEO_FILE)
        except OSError as exc:
            failed[VIDEO_FILE] = str(exc)
    return ResultsReport(metrics, comparison, (out / "scenario.toml", *written), failed)
