"""One closed-loop control step, shared by ``hetcov run`` and the environments.

A step has the order of a Robotarium submission, cut in two where the controller's
nominal velocity (39) would enter the safety filter::

    sense():  x = r.get_poses()
              the targets move; the robots in range measure them (vehicles.targets)
              Kalman filter, density, coverage, dc/dt (38)        (CoverageTracker.plan)
    act(u):   u, or by default the plan's (39) -> CBF-QP (15) -> unicycle
                                                                  (CoverageTracker.actuate)
              r.set_velocities(ids, dxu); r.step()
              the step is recorded in the run's log

:func:`~robotarium_shim.app.experiment.run_experiment` calls ``sense()`` then ``act()``;
the environments (:mod:`robotarium_shim.app.envs`) call ``sense()`` for the observation and
``act(action)`` with the policy's velocities, so both run this one loop.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from controllers.config import Scenario, draw_priors
from controllers.coverage import CoverageState, coverage_state
from controllers.tracker import CoverageTracker, StepOutput, measurement_model
from controllers.tracking import Measurement
from robotarium_shim.app.metrics import sensing_state
from robotarium_shim.backends.base import BackendError
from robotarium_shim.rps.generations import CLASSIC
from vehicles.targets import VirtualTargets, world_streams

if TYPE_CHECKING:
    from controllers.tracker import Plan
    from robotarium_shim.app.runlog import RunLog
    from robotarium_shim.rps.robotarium import Robotarium

Array = NDArray[np.float64]


def world(
    scenario: Scenario, seed: int
) -> tuple[Scenario, np.random.Generator, np.random.Generator]:
    """The world of a run with ``seed``: ``scenario`` with its Kalman priors drawn, and the
    generators of the targets' motion and of the sensors' noise (``world_streams``)."""
    target_rng, sensor_rng, prior_rng = world_streams(seed)
    return draw_priors(scenario, prior_rng), target_rng, sensor_rng


def initial_poses(scenario: Scenario) -> Array:
    """The robots' initial poses, ``3xN`` as the Robotarium takes them."""
    return np.array([r.initial_pose for r in scenario.robots], dtype=np.float64).T


def robotarium_arena(scenario: Scenario) -> tuple[float, float, float, float] | None:
    """The ``arena`` argument of the Robotarium: None for the Robotarium's own, else the
    scenario's (the swarm scenarios), which the Robotarium then checks as it is."""
    return None if scenario.arena.bounds == CLASSIC.bounds else scenario.arena.bounds


@dataclass(frozen=True)
class Sensed:
    """The first half of step ``k``: what the robots and the targets are, and the plan.

    Attributes:
        k: the step's index (0 for the first).
        poses: ``(N,3)`` the poses the step starts from.
        truth: ``(M,4)`` the targets' true states after they moved.
        measurements: this step's measurements.
        lost: robots out of the loop (the backend lost them).
        plan: the controller's plan (posterior, coverage, dc/dt).
        sensing: the coverage at the scenario's weights (:func:`sensing_state`).
    """

    k: int
    poses: Array
    truth: Array
    measurements: list[Measurement]
    lost: tuple[int, ...]
    plan: Plan
    sensing: CoverageState
    plan_time: float  # seconds of the controller's part of sense() (in the step time)


class ClosedLoop:
    """The control loop of one run: a Robotarium, the controller, the targets and sensors.

    Args:
        scenario: the scenario, its priors drawn (:func:`world`).
        robotarium: the Robotarium object the robots move in.
        target_rng, sensor_rng: the targets' and the sensors' generators (:func:`world`).
        log: the run's log; every :meth:`act` records its step there.
        coverage: the controller's coverage function
            (:class:`~controllers.tracker.CoverageTracker`).
        qp_solver: the safety filter's QP back end (``CoverageTracker.from_scenario``).
    """

    def __init__(
        self,
        scenario: Scenario,
        robotarium: Robotarium,
        target_rng: np.random.Generator,
        sensor_rng: np.random.Generator,
        log: RunLog,
        coverage: Callable[..., CoverageState] = coverage_state,
        qp_solver: str = "auto",
    ) -> None:
        self.scenario = scenario
        self.robotarium = robotarium
        self.controller = CoverageTracker.from_scenario(
            scenario, drives=robotarium.backend.kinds(), qp_solver=qp_solver, coverage=coverage
        )
        self.targets = VirtualTargets.from_scenario(scenario)
        self.sensing = measurement_model(scenario)
        self.log = log
        self.steps_done = 0
        self.current: Sensed | None = None
        self._target_rng = target_rng
        self._sensor_rng = sensor_rng

    @property
    def n_robots(self) -> int:
        return self.scenario.n_robots

    def sense(self) -> Sensed:
        """Read the poses, move the targets, measure, and plan (the first half of a step)."""
        if self.current is not None:
            raise RuntimeError(f"step {self.steps_done}: sense() again before act()")
        r, n, k = self.robotarium, self.n_robots, self.steps_done
        poses = r.get_poses().T
        truth = self.targets.step(self._target_rng)
        points = self.controller.sensor_points(poses)
        measurements = self.targets.measure(self._sensor_rng, points, self.sensing)
        t0 = time.perf_counter()
        lost = tuple(r.backend.lost())
        if len(lost) == n:
            raise BackendError(f"step {k}: every robot's vehicle is lost ({n} of {n})")
        plan = self.controller.plan(poses, measurements, inactive=lost)
        plan_time = time.perf_counter() - t0
        state = sensing_state(self.scenario, self.controller, plan, lost)
        self.current = Sensed(k, poses, truth, measurements, lost, plan, state, plan_time)
        return self.current

    def act(self, u: ArrayLike | None = None, *, safety: bool = True) -> StepOutput:
        """Filter and map the velocities ``u`` ``(N,2)`` (default: the plan's (39)), step the
        Robotarium, and record the step (the second half)."""
        s = self.current
        if s is None:
            raise RuntimeError(f"step {self.steps_done}: act() before sense()")
        t0 = time.perf_counter()
        out = self.controller.actuate(s.plan, u, safety=safety)
        step_time = s.plan_time + (time.perf_counter() - t0)
        r = self.robotarium
        r.set_velocities(np.arange(self.n_robots), out.commands.T)
        r.step()
        self.current = None
        self.steps_done += 1
        cost = float(s.sensing.cost)
        self.log.record(
            s.poses, s.truth, self.controller.kalman.estimates, s.measurements, out, cost
        )
        self.log.step_time.append(step_time)  # every array of the log has one entry per step
        return out

    def final_points(self) -> Array:
        """The controlled points where the last step left the robots (reads the poses)."""
        return self.controller.sensor_points(self.robotarium.get_poses().T)
