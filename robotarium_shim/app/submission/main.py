"""hetcov on the Robotarium: the paper's coverage-based multi-target tracking controller.

Written by `hetcov export robotarium`; upload this folder's files, all of them flat, with
main.py as the main file: hetcov_scenario.py holds the scenario, the other hetcov_*.py
files the controller and its records.  It imports only rps, numpy, scipy, cvxopt and the
standard library -- the safety QP is solved with cvxopt -- and runs under both rps
generations (classic: `call_at_scripts_end()`, 2.x: `debug()`).  Five robots track two
virtual targets that this script simulates (coordinated turn with process noise, seeded);
each robot measures a target when its sensor point is within its sensing radius.

What it leaves for `hetcov robotarium results` (hetcov_run_files.py has the details):

* hetcov_steps_000.npy (and _001, ... for every further 1000 steps): every step's poses,
  sensor points, targets, estimates, covariances, measurements, cost, centroids,
  velocities, commands, safety filter status and active rows, and step times; saved every
  100 steps and at the end (temporary file, then rename), so a run stopped early still
  returns its steps up to the last save;
* hetcov_meta.npy: the scenario, its hash, the seed, the versions, how the run ended;
* on stdout (the Robotarium's log.txt): a start line, a line every 100 steps, a summary.

Locally: `HETCOV_SHOW_FIGURE=0 HETCOV_REAL_TIME=0 python main.py` under the PyPI
robotarium-python-simulator, or `hetcov robotarium check .`.
"""

import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import rps.robotarium as robotarium  # noqa: E402
from hetcov_config import draw_priors, scenario_from_mapping  # noqa: E402
from hetcov_interrupts import interrupt_signals  # noqa: E402
from hetcov_metrics import sensing_cost  # noqa: E402
from hetcov_run_files import RunRecorder  # noqa: E402
from hetcov_scenario import HETCOV_VERSION  # noqa: E402
from hetcov_scenario import SCENARIO as SCENARIO_MAPPING  # noqa: E402
from hetcov_targets import VirtualTargets, world_streams  # noqa: E402
from hetcov_tracker import CoverageTracker, measurement_model  # noqa: E402

SCENARIO = scenario_from_mapping(SCENARIO_MAPPING)
SHOW_FIGURE = os.environ.get("HETCOV_SHOW_FIGURE", "1") == "1"
REAL_TIME = os.environ.get("HETCOV_REAL_TIME", "1") == "1"


def platform_of(r):
    """The scenario's platform with the base length this rps generation uses."""
    base = getattr(r, "base_length", None) or getattr(type(r), "BASE_LENGTH", None)
    platform = SCENARIO.platform
    return platform if base is None else dataclasses.replace(platform, base_length=float(base))


def generation_of(r):
    """The rps generation running this script: hetcov's shim says so, else 2.x has debug()."""
    return getattr(r, "generation", None) or ("2.x" if hasattr(r, "debug") else "classic")


def main():
    n = SCENARIO.n_robots
    poses0 = np.array([robot.initial_pose for robot in SCENARIO.robots], dtype=float).T
    r = robotarium.Robotarium(
        number_of_robots=n,
        show_figure=SHOW_FIGURE,
        sim_in_real_time=REAL_TIME,
        initial_conditions=poses0,
    )
    recorder = RunRecorder(
        os.getcwd(), SCENARIO_MAPPING, SCENARIO, hetcov_version=HETCOV_VERSION,
        generation=generation_of(r),
    )  # fmt: skip
    recorder.start()
    target_rng, sensor_rng, prior_rng = world_streams(SCENARIO.run.seed)
    scenario = draw_priors(dataclasses.replace(SCENARIO, platform=platform_of(r)), prior_rng)
    controller = CoverageTracker.from_scenario(scenario, qp_solver="cvxopt")
    sensing = measurement_model(scenario)
    targets = VirtualTargets.from_scenario(scenario)
    log = recorder.log
    markers = None
    try:
        with interrupt_signals():  # a time limit's SIGTERM: what was logged is saved
            since_step = time.perf_counter()
            for k in range(scenario.run.steps):
                x = np.array(r.get_poses(), dtype=float)
                poses = x.T
                truth = targets.step(target_rng)
                points = controller.sensor_points(poses)
                measurements = targets.measure(sensor_rng, points, sensing)
                t0 = time.perf_counter()
                out = controller.step(poses, measurements)
                step_time = time.perf_counter() - t0
                r.set_velocities(np.arange(n), out.commands.T.copy())
                cost = sensing_cost(scenario, controller, out, ())
                log.record(poses, truth, controller.kalman.estimates, measurements, out, cost)
                log.step_time.append(step_time)
                if SHOW_FIGURE and getattr(r, "axes", None) is not None:
                    if markers is None:
                        (markers,) = r.axes.plot(truth[:, 0], truth[:, 1], "D", color="#e75480")
                    markers.set_data(truth[:, 0], truth[:, 1])
                log.loop_time.append(time.perf_counter() - since_step)
                r.step()
                since_step = time.perf_counter()
                recorder.step_done(k + 1)  # saves every 100 steps: counted in the next loop
            x_final = np.array(r.get_poses(), dtype=float)
    except BaseException as exc:
        recorder.finish(
            error=f"{type(exc).__name__}: {exc}",
            rejected_measurements=controller.kalman.rejected_measurements,
        )
        raise
    recorder.finish(
        final_poses=x_final.T,
        final_points=controller.sensor_points(x_final.T),
        rejected_measurements=controller.kalman.rejected_measurements,
    )
    if hasattr(r, "debug"):
        r.debug()
    else:
        r.call_at_scripts_end()


if __name__ == "__main__":
    main()
