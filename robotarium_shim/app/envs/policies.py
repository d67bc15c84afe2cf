"""Baseline policies over the environment's observations.

:class:`CoverageTrackerPolicy` is the paper's controller up to the nominal velocity (39):
from every robot's observation it takes the robots' points and the team filter's
posterior, covers the posterior density (16)-(37) and returns (39), through the same
:meth:`controllers.tracker.CoverageTracker.nominal` that ``hetcov run`` uses.  The
environment then puts these velocities through the safety filter (15) and the unicycle
mapping, as ``hetcov run`` does: run through the environment with the same scenario and
seed, it reproduces ``hetcov run``.  It is centralised (it needs every robot's
observation at once), as (39) is: a robot's velocity depends on its Voronoi neighbours'
centroids and their Jacobian blocks, and its neighbours may be out of its sensing range.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers.config import Scenario, draw_priors
from controllers.coverage import CoverageState, coverage_state
from controllers.density import GaussianMixture
from controllers.tracker import CoverageTracker
from robotarium_shim.app.envs.layout import ObservationLayout

Array = NDArray[np.float64]


class CoverageTrackerPolicy:
    """The paper's nominal velocity (39) as a policy: ``policy(observations) -> actions``.

    Args:
        scenario: the scenario (its weights f_pc(r), kappa, N_l, dc/dt and coverage method;
            the arena).
        layout: the observation layout.
        agents: the agents' names, in robot order.
        coverage: the coverage function (default: ``coverage_state``); give the
            environment's :class:`~robotarium_shim.app.envs.coverage_memo.CoverageMemo`
            (what :meth:`for_env` does) and the coverage the environment computed for the
            same observation is not computed again.

    The policy is stateful as (39) is: dc/dt (38) compares this step's posterior with the
    previous call's.  Call :meth:`reset` at the start of every episode.
    """

    def __init__(
        self,
        scenario: Scenario,
        layout: ObservationLayout,
        agents: Sequence[str],
        coverage: Callable[..., CoverageState] = coverage_state,
    ) -> None:
        if len(agents) != scenario.n_robots:
            raise ValueError(f"agents: {scenario.n_robots} robots, got {len(agents)} names")
        # The tracker's own Kalman filter never runs (the posterior is observed); its prior
        # is drawn only because the constructor asks for one.
        self.scenario = draw_priors(scenario, np.random.default_rng(0))
        self.layout = layout
        self._point = layout.slices()["point"]
        self.agents = tuple(agents)
        self._coverage = coverage
        # the memo hands back the density it last covered when the posterior is that one
        self._mixture = getattr(coverage, "mixture", GaussianMixture)
        self.reset()

    @classmethod
    def for_env(cls, env: Any) -> CoverageTrackerPolicy:
        """The policy for a :class:`~robotarium_shim.app.envs.tracking.TrackingParallelEnv`
        (or a wrapper of one, or the Gymnasium ``CentralisedTrackingEnv``: then give it
        ``env.split(obs)`` and step ``env.join(actions)``), sharing its coverage memo."""
        base = getattr(env.unwrapped, "parallel", env.unwrapped)
        return cls(base.scenario, base.layout, base.possible_agents, coverage=base.coverage_memo)

    def reset(self) -> None:
        """Forget the previous posterior (a new episode)."""
        self.tracker = CoverageTracker.from_scenario(self.scenario, coverage=self._coverage)

    def velocities(self, observations: Mapping[str, Array]) -> Array:
        """(39) ``(N,2)`` for every robot's observation (all of them are needed)."""
        missing = [a for a in self.agents if a not in observations]
        if missing:
            raise ValueError(
                f"observations: the paper's policy needs every robot's, missing {missing}"
            )
        obs = [np.asarray(observations[a], dtype=np.float64) for a in self.agents]
        if any(o.shape != (self.layout.size,) for o in obs):
            raise ValueError(f"observations must have {self.layout.size} entries each")
        points = np.array([o[self._point] for o in obs])
        density = self._mixture(*self.layout.position_marginals(obs[0]))
        _, u = self.tracker.nominal(points, density)
        return u

    def __call__(self, observations: Mapping[str, Array]) -> dict[str, Array]:
        u = self.velocities(observations)
        return {a: u[i].copy() for i, a in enumerate(self.agents)}


class RandomPolicy:
    """Uniform actions in each agent's action space (seeded)."""

    def __init__(self, env: Any, seed: int = 0) -> None:
        self.env = env
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        """Nothing to forget (for the same loop as :class:`CoverageTrackerPolicy`)."""

    def __call__(self, observations: Mapping[str, Array]) -> dict[str, Array]:
        out = {}
        for agent in observations:
            space = self.env.action_space(agent)
            out[agent] = self.rng.uniform(space.low, space.high)
        return out


@dataclass(frozen=True)
class Episode:
    """One episode's result: the team's return (the sum over robots and steps), the
    steps run, whether it terminated (else it was truncated), and the counts of the
    Robotarium's errors and of the filter's constraint violations (robot-steps)."""

    seed: int
    team_return: float
    steps: int
    terminated: bool
    robotarium_errors: dict[str, int]
    violations: dict[str, int]


def rollout(env: Any, policy: Any, seed: int | None = None) -> Episode:
    """Run one episode of the parallel ``env`` with ``policy`` (``reset()`` first, then
    ``policy(observations) -> actions`` every step) and return its :class:`Episode`."""
    observations, _ = env.reset(seed=seed)
    policy.reset()
    total, steps, terminated = 0.0, 0, False
    errors: dict[str, int] = {}
    violations: dict[str, int] = {}
    while env.agents:
        observations, rewards, terminations, _, infos = env.step(policy(observations))
        total += sum(rewards.values())
        steps += 1
        terminated = any(terminations.values())
        first = next(iter(infos.values()))
        for kind, count in first["robotarium_errors"].items():
            errors[kind] = errors.get(kind, 0) + count
        for info in infos.values():
            for kind, hit in info["violations"].items():
                violations[kind] = violations.get(kind, 0) + int(hit)
    return Episode(env.unwrapped.episode_seed, total, steps, terminated, errors, violations)
