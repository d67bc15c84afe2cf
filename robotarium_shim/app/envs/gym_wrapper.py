"""``CentralisedTrackingEnv``: the task as one Gymnasium agent that moves every robot.

Flattened spaces over :class:`~robotarium_shim.app.envs.tracking.TrackingParallelEnv`:

- observation: every robot's observation, concatenated in robot order (``N * size``);
- action: every robot's point velocity, concatenated (``2N``), normalised to ``[-1, 1]``
  by each robot's point-speed limit (the parallel action Box's bound);
- reward: the sum of the robots' rewards (``-C`` of (17) plus the optional terms);
- terminated / truncated: as the robots' (they end together); ``info["agents"]`` holds the
  robots' infos.

Registered as ``hetcov/Tracking-v0``: ``gymnasium.make("hetcov/Tracking-v0", ...)`` once
this module is imported (or ``gymnasium.make("robotarium_shim.app.envs.gym_wrapper:
hetcov/Tracking-v0")``); the keyword arguments are the parallel environment's.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from robotarium_shim.app.envs.tracking import TrackingParallelEnv

Array = NDArray[np.float64]
ENV_ID = "hetcov/Tracking-v0"


class CentralisedTrackingEnv(gymnasium.Env):
    """The parallel environment with flattened spaces (module docstring).

    Args:
        render_mode: None, ``"rgb_array"`` or ``"human"``.
        **kwargs: the arguments of :class:`TrackingParallelEnv`.
    """

    metadata = TrackingParallelEnv.metadata

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        self.parallel = TrackingParallelEnv(render_mode=render_mode, **kwargs)
        self.render_mode = render_mode
        agents = self.parallel.possible_agents
        obs = [self.parallel.observation_space(a) for a in agents]
        self.observation_space = spaces.Box(
            np.concatenate([b.low for b in obs]), np.concatenate([b.high for b in obs]),
            dtype=np.float64,
        )  # fmt: skip
        self.speed = np.concatenate([self.parallel.action_space(a).high for a in agents])
        self.action_space = spaces.Box(-1.0, 1.0, (self.speed.size,), dtype=np.float64)

    def _flat(self, observations: dict[str, Array]) -> Array:
        return np.concatenate([observations[a] for a in self.parallel.possible_agents])

    def split(self, observation: Array) -> dict[str, Array]:
        """The robots' observations in a flat one (for a policy of the parallel form)."""
        size = self.parallel.layout.size
        flat = np.asarray(observation, dtype=np.float64)
        return {
            a: flat[i * size : (i + 1) * size] for i, a in enumerate(self.parallel.possible_agents)
        }

    def join(self, actions: dict[str, Array]) -> Array:
        """The flat, normalised action of the robots' velocities (m/s)."""
        u = np.concatenate(
            [np.asarray(actions[a], dtype=np.float64) for a in self.parallel.possible_agents]
        )
        return u / self.speed

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Array, dict[str, Any]]:
        super().reset(seed=seed)
        observations, infos = self.parallel.reset(seed=seed, options=options)
        return self._flat(observations), {"agents": infos}

    def step(self, action: Any) -> tuple[Array, float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        u = (a * self.speed).reshape(-1, 2)
        actions = {agent: u[i] for i, agent in enumerate(self.parallel.possible_agents)}
        observations, rewards, terms, truncs, infos = self.parallel.step(actions)
        terminated = any(terms.values())
        truncated = any(truncs.values()) and not terminated
        reward = float(sum(rewards.values()))
        return self._flat(observations), reward, terminated, truncated, {"agents": infos}

    def render(self) -> NDArray[np.uint8] | None:
        return self.parallel.render()

    def close(self) -> None:
        self.parallel.close()


if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point=f"{__name__}:CentralisedTrackingEnv")
