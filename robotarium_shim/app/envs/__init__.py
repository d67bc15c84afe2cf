"""The tracking task as reinforcement-learning environments (the ``envs`` extra).

- :mod:`~robotarium_shim.app.envs.tracking`: ``TrackingParallelEnv``, a PettingZoo
  ParallelEnv, one agent per robot (``parallel_env(**kwargs)``, ``env(**kwargs)`` for AEC);
- :mod:`~robotarium_shim.app.envs.gym_wrapper`: ``CentralisedTrackingEnv``, the same task
  as one Gymnasium agent with flattened spaces (registered as ``hetcov/Tracking-v0``);
- :mod:`~robotarium_shim.app.envs.policies`: ``CoverageTrackerPolicy``, the paper's
  controller as a policy over the observations, and ``RandomPolicy``;
- :mod:`~robotarium_shim.app.envs.layout`: the observation layout.

The environments step :class:`robotarium_shim.app.closed_loop.ClosedLoop`, the loop of
``hetcov run``.  Nothing here is imported by ``hetcov run``.
"""
