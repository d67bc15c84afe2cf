"""Error counting of both rps generations, one check per ``step()``.

Both count on the poses the step starts from and the commands it was given:

* classic (``RobotariumABC._validate``): +1 per robot outside the arena, +1 per pair
  of robots whose centres are at most ``robot_diameter`` (0.11 m) apart, +1 per step
  in which any wheel of the *thresholded* commands exceeds 12.5 rad/s (base 0.105 m);
* 2.x (``ARobotarium._validate``): +1 per step in which *any* robot is outside, +1 per
  pair whose collision centres (0.025 m ahead of the axle) are at most 0.135 m apart,
  +1 per step in which any wheel of the *raw* commands exceeds 12.5 rad/s (base 0.11 m);
  nothing is counted while the robots drive to their initial conditions.

Counts are kept under the names ``boundary``, ``collision`` and ``actuator`` for both.
Only differential-drive columns enter the actuator check.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from robotarium_shim.rps.generations import GenerationSpec

Array = NDArray[np.float64]


def wheel_speeds(commands: Array, spec: GenerationSpec) -> Array:
    """Left and right wheel speeds (rad/s), ``2xN``, of ``2xN`` commands ``[v; w]``."""
    r, L = spec.wheel_radius, spec.base_length
    v, w = commands[0], commands[1]
    # rps's own rounding order (both generations): (1 / 2r) (2 v -+ L w)
    return np.vstack(((1 / (2 * r)) * (2 * v - L * w), (1 / (2 * r)) * (2 * v + L * w)))


def saturate_wheels(commands: Array, spec: GenerationSpec, unicycle: NDArray[np.bool_]) -> Array:
    """2.x ``_threshold``: clip each wheel of the unicycle columns to the wheel limit."""
    out = np.array(commands, dtype=np.float64)
    if np.any(unicycle):
        wheels = np.clip(
            wheel_speeds(out[:, unicycle], spec), -spec.max_wheel_velocity, spec.max_wheel_velocity
        )
        r, L = spec.wheel_radius, spec.base_length
        out[0, unicycle] = r / 2.0 * (wheels[0] + wheels[1])
        out[1, unicycle] = r / L * (wheels[1] - wheels[0])
    return out


class ErrorCounter:
    """Classic rps error counts (per robot, per pair, per step)."""

    def __init__(self, spec: GenerationSpec) -> None:
        self.spec = spec
        self.counts = {"boundary": 0, "collision": 0, "actuator": 0}

    def _outside(self, poses: Array) -> NDArray[np.bool_]:
        x0, x1, y0, y1 = self.spec.bounds
        x, y = poses[0], poses[1]
        return (x < x0) | (x > x1) | (y < y0) | (y > y1)

    def _close_pairs(self, poses: Array) -> int:
        n = poses.shape[1]
        if n < 2:
            return 0
        offset = self.spec.collision_offset
        cx = poses[0] + offset * np.cos(poses[2])
        cy = poses[1] + offset * np.sin(poses[2])
        i, j = np.triu_indices(n, k=1)
        dx, dy = cx[i] - cx[j], cy[i] - cy[j]
        d = np.sqrt(dx * dx + dy * dy)
        return int(np.count_nonzero(d <= self.spec.collision_diameter))

    def _over_limit(self, commands: Array, unicycle: NDArray[np.bool_]) -> bool:
        if not np.any(unicycle):
            return False
        wheels = wheel_speeds(commands[:, unicycle], self.spec)
        return bool(np.any(np.abs(wheels) > self.spec.max_wheel_velocity))

    def check(self, poses: Array, commands: Array, unicycle: NDArray[np.bool_]) -> None:
        """Count the errors of one step starting at ``poses`` with ``commands``."""
        self.counts["boundary"] += int(np.count_nonzero(self._outside(poses)))
        self.counts["collision"] += self._close_pairs(poses)
        self.counts["actuator"] += int(self._over_limit(commands, unicycle))


class Gen2ErrorCounter(ErrorCounter):
    """rps 2.x error counts (boundary once per step, offset collision centres)."""

    def check(self, poses: Array, commands: Array, unicycle: NDArray[np.bool_]) -> None:
        self.counts["boundary"] += int(bool(np.any(self._outside(poses))))
        self.counts["collision"] += self._close_pairs(poses)
        self.counts["actuator"] += int(self._over_limit(commands, unicycle))


def error_counter(spec: GenerationSpec) -> ErrorCounter:
    """The counter of ``spec``'s generation."""
    return Gen2ErrorCounter(spec) if spec.name == "2.x" else ErrorCounter(spec)
