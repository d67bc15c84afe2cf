"""``TrackingParallelEnv``: the paper's task as a PettingZoo ParallelEnv, one agent per robot.

The environment steps :class:`~robotarium_shim.app.closed_loop.ClosedLoop`, the loop of
``hetcov run``: the same Robotarium simulator, world streams, targets, sensors, Kalman
filter, coverage, safety filter and unicycle mapping.  An action takes the place of the
controller's nominal velocity (39), where it would enter the safety filter (15).

- **Agents**: ``robot_1`` ... ``robot_N``, in the scenario's order.
- **Observation**: :mod:`robotarium_shim.app.envs.layout` (own pose, point, type, sensing
  radius; the team filter's estimates and covariances; neighbours within the sensing
  radius as relative positions).
- **Action**: the velocity (m/s) of the robot's point ahead of the axle, in a Box of the
  platform's point-speed limit.  With the filter on, the filter's wheel-limit rows bring
  any finite velocity within what the wheels can do, exactly as they do with (39) in
  ``hetcov run`` (whose (39) velocities often exceed the box: the Box is what a policy
  needs to explore, not a clip the environment applies).  With ``safety_filter=False`` the
  action goes to the unicycle mapping as it is, and the Robotarium clips and counts it.
- **Reward** of robot i after a step: ``-C_i`` (its cell's term of the cost (17) at the
  step's new points under the new posterior, so the team's rewards add up to ``-C``),
  ``- tracking_weight * e`` (e: the targets' mean position error of the posterior, m),
  ``- violation_penalty * v_i`` (v_i: how many of the filter's constraint kinds -- zone,
  arena, pair, wheel limits -- robot i violates), ``- error_penalty * E`` (E: the
  collisions and boundary violations the Robotarium counted in the step).
- **Termination**: with ``on_error="terminate"`` (default) every agent terminates in the
  step in which the Robotarium counts a collision or a boundary violation; with
  ``"penalty"`` the episode goes on (the penalty applies in both).  The Robotarium counts
  a step's errors on the poses the step starts from (rps's ``_validate`` in ``step()``),
  so poses that collide are counted, and end the episode, in the step that starts from
  them: one step after the action that led there.
- **Truncation**: after ``max_steps`` steps (default: the scenario's).
- **Seeds**: ``reset(seed=s)`` runs the world of ``hetcov run --seed s``; ``reset()``
  without a seed runs the seed after the previous episode's (the first: the constructor's).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from controllers.barrier_functions import RectangleKeepIn
from controllers.config import Scenario, with_variant
from controllers.safety_filter import _group as group_robots  # the filter's own grouping
from robotarium_shim.app.closed_loop import (
    ClosedLoop,
    Sensed,
    initial_poses,
    robotarium_arena,
    world,
)
from robotarium_shim.app.envs.coverage_memo import CoverageMemo
from robotarium_shim.app.envs.layout import ObservationLayout, kind_codes, observe, pairwise
from robotarium_shim.app.runlog import RunLog
from robotarium_shim.app.scenario_io import load_scenario
from robotarium_shim.backends.registry import create_backend
from robotarium_shim.rps.robotarium import Robotarium

Array = NDArray[np.float64]

ON_ERROR = ("terminate", "penalty")
#: The Robotarium's error kinds that end an episode or are penalised.
FATAL = ("collision", "boundary")
ERROR_KINDS = ("collision", "boundary", "actuator")
VIOLATIONS = ("zone", "arena", "pair", "limits")
#: A limit row counts as violated beyond this relative excess (the filter's solutions sit
#: on their rows to rounding).
LIMIT_RTOL = 1e-9


def _non_negative(name: str, value: object) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number >= 0, got {value!r}") from None
    if not (np.isfinite(v) and v >= 0):
        raise ValueError(f"{name} must be a number >= 0, got {value!r}")
    return v


def _count(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


class TrackingParallelEnv(ParallelEnv):
    """Heterogeneous multi-robot multi-target tracking (module docstring).

    Args:
        scenario: a built-in scenario name, a TOML file, or a :class:`Scenario`.
        seed: the first episode's seed (default: the scenario's).
        render_mode: None, ``"rgb_array"`` or ``"human"``.
        max_steps: steps before truncation (default: the scenario's).
        variant: a controller variant (``hetcov run --variant``), applied to the scenario.
        safety_filter: put actions through the CBF-QP (15) (default True).
        on_error: ``"terminate"`` or ``"penalty"`` on a collision or boundary violation.
        error_penalty: reward subtracted from every robot per such error (default 10, more
            than the paper policy's whole-episode cost: ending an episode early must not pay).
        violation_penalty: reward subtracted per violated constraint kind (default 0).
        tracking_weight: weight of the tracking-error term (default 0).
        max_neighbours: neighbour slots in the observation (default: ``min(N - 1, 10)``).
    """

    metadata = {
        "name": "hetcov_tracking_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 30,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: str | Path | Scenario = "paper",
        seed: int | None = None,
        *,
        render_mode: str | None = None,
        max_steps: int | None = None,
        variant: str | None = None,
        safety_filter: bool = True,
        on_error: str = "terminate",
        error_penalty: float = 10.0,
        violation_penalty: float = 0.0,
        tracking_weight: float = 0.0,
        max_neighbours: int | None = None,
    ) -> None:
        sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        if variant is not None:
            sc = with_variant(sc, variant)
        self.scenario = sc
        n = sc.n_robots
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None, 'human' or 'rgb_array', got {render_mode!r}"
            )
        if on_error not in ON_ERROR:
            raise ValueError(f"on_error must be 'terminate' or 'penalty', got {on_error!r}")
        if not isinstance(safety_filter, bool | np.bool_):
            raise ValueError(f"safety_filter must be True or False, got {safety_filter!r}")
        self.render_mode = render_mode
        self.max_steps = sc.run.steps if max_steps is None else _count("max_steps", max_steps, 1)
        self.safety_filter = bool(safety_filter)
        self.on_error = on_error
        self.error_penalty = _non_negative("error_penalty", error_penalty)
        self.violation_penalty = _non_negative("violation_penalty", violation_penalty)
        self.tracking_weight = _non_negative("tracking_weight", tracking_weight)
        k = (
            min(n - 1, 10)
            if max_neighbours is None
            else _count("max_neighbours", max_neighbours, 0)
        )
        self.layout = ObservationLayout(len(sc.targets), k)
        self._next_seed = sc.run.seed if seed is None else _count("seed", seed, 0)
        self.possible_agents = [f"robot_{i + 1}" for i in range(n)]
        self.agents: list[str] = []
        #: shared with :meth:`CoverageTrackerPolicy.for_env` (the coverage is computed once)
        self.coverage_memo = CoverageMemo()
        self.loop: ClosedLoop | None = None
        self.episode_seed: int | None = None
        self._renderer = None
        self._start(self._next_seed)  # the spaces come from the loop's own filter
        limits = self.loop.controller.safety.limits
        radii = [r.sensing_radius for r in sc.robots]
        low, high = self.layout.bounds(radii)
        self._observation_spaces = {
            a: spaces.Box(low, high, dtype=np.float64) for a in self.possible_agents
        }
        self._action_spaces = {
            a: spaces.Box(-limits[i].max_speed, limits[i].max_speed, (2,), dtype=np.float64)
            for i, a in enumerate(self.possible_agents)
        }
        safety = self.loop.controller.safety
        self._zone_groups = [  # each zone, its robots and its column of VIOLATIONS
            (
                zone,
                robots,
                VIOLATIONS.index("arena" if isinstance(zone, RectangleKeepIn) else "zone"),
            )
            for zone, robots in group_robots(
                [(z, i) for i, zones in enumerate(safety.zones) for z in zones]
            )
        ]
        self._limit_groups = group_robots([(lim, i) for i, lim in enumerate(safety.limits)])
        self._kinds = kind_codes([r.kind for r in sc.robots])
        self._radii = np.array(radii, dtype=np.float64)

    # ------------------------------------------------------------------ spaces

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_spaces[agent]

    # ------------------------------------------------------------------ episode

    def _start(self, seed: int) -> None:
        """A new loop: the world of ``seed``, a fresh simulator, an empty log."""
        if self.loop is not None:
            self.loop.robotarium.backend.close()
        scenario, target_rng, sensor_rng = world(self.scenario, seed)
        poses0 = initial_poses(scenario)
        backend = create_backend("sim", poses0, scenario.platform.time_step)
        r = Robotarium(
            number_of_robots=scenario.n_robots, show_figure=False, sim_in_real_time=False,
            initial_conditions=poses0, backend=backend, arena=robotarium_arena(scenario),
        )  # fmt: skip
        self.log = RunLog()
        self.loop = ClosedLoop(
            scenario, r, target_rng, sensor_rng, self.log, coverage=self.coverage_memo
        )
        self.episode_seed = seed

    def reset(
        self, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[dict[str, Array], dict[str, dict]]:
        """Start an episode: ``seed`` (default: the one after the previous episode's).
        ``options`` are accepted and not used."""
        seed = self._next_seed if seed is None else _count("seed", seed, 0)
        self._start(seed)
        self._next_seed = seed + 1
        self.agents = list(self.possible_agents)
        sensed = self.loop.sense()
        x, P = self._posterior()
        pairs = pairwise(sensed.plan.points)
        obs = self._observe(sensed, x, P, pairs)
        self._errors = self.loop.robotarium.errors
        zero = dict.fromkeys(ERROR_KINDS, 0)
        flags = self._violations(sensed, pairs, None)
        infos = self._infos(sensed, flags, _tracking_error(x, sensed.truth), zero, "")
        return obs, infos

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Apply every robot's point velocity for one control period (module docstring)."""
        loop = self.loop
        if not self.agents or loop is None or loop.current is None:
            raise RuntimeError("step() with no episode running: call reset() first")
        u = self._velocities(actions)
        poses = loop.current.poses
        before = self._errors
        out = loop.act(u, safety=self.safety_filter)
        after = self._errors = loop.robotarium.errors
        errors = {kind: after.get(kind, 0) - before.get(kind, 0) for kind in ERROR_KINDS}
        # with the filter on, its rows hold by construction (SafetyFilter._enforce_limits)
        limit_flags = None if self.safety_filter else self._limit_violations(out.u_safe, poses)
        sensed = loop.sense()
        pairs = pairwise(sensed.plan.points)
        flags = self._violations(sensed, pairs, limit_flags)
        fatal = sum(errors[kind] for kind in FATAL)
        share = sensed.sensing.cell_costs
        if share is None:
            raise RuntimeError("the coverage returned no cell_costs: cannot share the cost (17)")
        x, P = self._posterior()
        error = _tracking_error(x, sensed.truth)
        rewards_arr = -share - (self.tracking_weight * error + self.error_penalty * fatal)
        if self.violation_penalty:
            rewards_arr = rewards_arr - self.violation_penalty * flags.sum(axis=1)
        terminated = self.on_error == "terminate" and fatal > 0
        truncated = loop.steps_done >= self.max_steps and not terminated
        agents = self.agents
        obs = self._observe(sensed, x, P, pairs)
        index = {a: i for i, a in enumerate(self.possible_agents)}
        rewards = {a: float(rewards_arr[index[a]]) for a in agents}
        terminations = dict.fromkeys(agents, bool(terminated))
        truncations = dict.fromkeys(agents, bool(truncated))
        infos = self._infos(sensed, flags, error, errors, out.safety.status)
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def _velocities(self, actions: Mapping[str, Any]) -> Array:
        """The actions as ``(N,2)``, or ValueError naming the agent and the value."""
        if not isinstance(actions, Mapping):
            raise ValueError(f"actions must be a dict of agent -> velocity, got {actions!r}")
        unknown = sorted(set(actions) - set(self.possible_agents))
        missing = [a for a in self.agents if a not in actions]
        if unknown or missing:
            raise ValueError(
                f"actions: need one per agent {self.agents}; missing {missing}, unknown {unknown}"
            )
        try:
            u = np.array([actions[a] for a in self.possible_agents], dtype=np.float64)
            if u.shape == (len(self.possible_agents), 2) and np.isfinite(u).all():
                return u
        except (TypeError, ValueError):
            pass  # find the agent at fault
        u = np.zeros((len(self.possible_agents), 2))
        for i, agent in enumerate(self.possible_agents):
            try:
                a = np.asarray(actions[agent], dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(
                    f"action of {agent}: not a velocity, got {actions[agent]!r}"
                ) from None
            if a.shape != (2,) or not np.all(np.isfinite(a)):
                raise ValueError(
                    f"action of {agent}: must be 2 finite numbers (m/s), got {actions[agent]!r}"
                )
            u[i] = a
        return u

    # ------------------------------------------------------------------ observation, reward

    def _posterior(self) -> tuple[Array, Array]:
        """The team filter's posterior means ``(M,4)`` and covariances ``(M,4,4)``."""
        est = self.loop.controller.kalman.estimates
        return np.array([e.x for e in est]), np.array([e.P for e in est])

    def _observe(self, sensed: Sensed, x: Array, P: Array, pairs) -> dict[str, Array]:
        obs = observe(
            self.layout, sensed.poses, sensed.plan.points, self._kinds, self._radii, x, P, pairs
        )
        return {a: obs[i] for i, a in enumerate(self.possible_agents)}

    def _violations(
        self, sensed: Sensed, pairs: tuple[Array, Array], limits: NDArray[np.bool_] | None
    ) -> NDArray[np.bool_]:
        """``(N, 4)`` flags (``VIOLATIONS``): each robot's point outside its safe zone
        (h < 0 of a zone row), outside the arena's keep-in rows, closer than the pair
        distance D to another robot, and its last velocity beyond its limit rows."""
        p = sensed.plan.points
        n = p.shape[0]
        flags = np.zeros((n, len(VIOLATIONS)), dtype=bool)
        for zone, robots, column in self._zone_groups:
            everyone = robots.size == n
            h = zone.barrier_many(p if everyone else p[robots])[0]
            if everyone:
                flags[:, column] |= h.min(axis=1) < 0
            else:
                flags[robots, column] |= h.min(axis=1) < 0
        if n > 1:
            flags[:, 2] = pairs[1].min(axis=1) < self.loop.controller.safety.pair.distance
        if limits is not None:
            flags[:, 3] = limits
        return flags

    def _limit_violations(self, u: Array, poses: Array) -> NDArray[np.bool_]:
        """Robots whose velocity ``u`` (what reached the unicycle mapping) breaks a row
        ``|G u| <= b`` of their limits (the filter's own rows: wheels and turn rate)."""
        out = np.zeros(u.shape[0], dtype=bool)
        for lim, robots in self._limit_groups:
            G, b = lim.rows_many(poses[robots])
            rows = np.abs(np.einsum("kri,ki->kr", G, u[robots]))
            out[robots] = np.any(rows > b * (1.0 + LIMIT_RTOL), axis=1)
        return out

    def _infos(
        self, sensed: Sensed, flags, error: float, errors: dict[str, int], status: str
    ) -> dict:
        share = sensed.sensing.cell_costs
        return {
            a: {
                "step": sensed.k,
                "cost_share": float(share[i]) if share is not None else float("nan"),
                "tracking_error": error,
                "violations": {v: bool(flags[i, j]) for j, v in enumerate(VIOLATIONS)},
                "robotarium_errors": dict(errors),
                "filter_status": status,
            }
            for i, a in enumerate(self.possible_agents)
        }

    # ------------------------------------------------------------------ render, close

    def _frame_arrays(self) -> tuple[dict[str, NDArray], int]:
        """The log's arrays with the current (observed) step appended, and its index."""
        s = self.loop.current
        x, P = self._posterior()
        measured = np.zeros((x.shape[0], self.scenario.n_robots), dtype=bool)
        for m in s.measurements:
            measured[m.target, m.robot] = True
        now = {
            "poses": s.poses, "points": s.plan.points, "truth": s.truth, "estimates": x,
            "covariances": P, "measured": measured,
        }  # fmt: skip
        log = self.log
        arrays = {name: np.asarray([*getattr(log, name), value]) for name, value in now.items()}
        return arrays, len(log)

    def render(self) -> NDArray[np.uint8] | None:
        """The current step as a snapshot panel: pixels ``(H, W, 3)`` for ``rgb_array``,
        a window for ``human``; None (with a warning) without a render mode."""
        if self.render_mode is None:
            import warnings

            warnings.warn("render() without a render_mode: pass render_mode=...", stacklevel=2)
            return None
        if self.loop is None or self.loop.current is None:
            raise RuntimeError("render() with no episode running: call reset() first")
        if self._renderer is None:
            from robotarium_shim.app.envs.render import SnapshotRenderer

            self._renderer = SnapshotRenderer(
                self.render_mode, self.loop.scenario, self.metadata["render_fps"]
            )
        arrays, k = self._frame_arrays()
        return self._renderer.draw(arrays, k)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self.loop is not None:
            self.loop.robotarium.backend.close()


def _tracking_error(estimates: Array, truth: Array) -> float:
    """The targets' mean position error (m) of the posterior means ``(M,4)``."""
    e = estimates[:, :2] - truth[:, :2]
    return float(np.sqrt(e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1]).sum()) / e.shape[0]


def parallel_env(**kwargs: Any) -> TrackingParallelEnv:
    """The ParallelEnv (PettingZoo's constructor convention); arguments as the class's."""
    return TrackingParallelEnv(**kwargs)


def env(**kwargs: Any):
    """The same task as a PettingZoo AEC environment (``parallel_to_aec``)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(**kwargs))
