"""The local simulator: Robotarium kinematics and time step, no real time needed."""

from __future__ import annotations

import numpy as np

from robotarium_shim.backends.base import Array, Backend
from vehicles.differential_drive import integrate_unicycle


class SimBackend(Backend):
    """Unicycles integrated with the Robotarium's forward-Euler step.

    ``rps_order`` is the generation whose rounding order the step follows (the
    ``Robotarium`` sets it to its own).
    """

    rps_order = "classic"

    def __init__(self, initial_poses: Array, time_step: float = 0.033) -> None:
        poses = np.array(initial_poses, dtype=np.float64)
        if poses.ndim != 2 or poses.shape[0] != 3:
            raise ValueError(f"initial_poses must be 3xN, got {poses.shape}")
        self._poses = poses
        self._commands = np.zeros((2, poses.shape[1]))
        self.number_of_robots = poses.shape[1]
        self.time_step = float(time_step)

    def poses(self) -> Array:
        return self._poses.copy()

    def command(self, velocities: Array) -> None:
        self._commands = np.array(velocities, dtype=np.float64)

    def place(self, poses: Array) -> None:
        """Put the robots at ``poses`` (``3xN``): classic rps integrates the pose array a
        script may have changed in place, so the front end hands it back here."""
        self._poses = np.array(poses, dtype=np.float64)

    def advance(self) -> None:
        self._poses = integrate_unicycle(
            self._poses, self._commands, self.time_step, self.rps_order
        )
