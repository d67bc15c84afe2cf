"""Error counting of both rps generations, one check per ``step()``.

Both count on the poses the step starts from and the commands it was given:

* classic (``RobotariumABC._validate``): +1 per robot outside the arena, +1 per pair
  of robots whose centres are at most ``robot_diameter`` (0.11 m) apart, +1 per step
  in which any wheel of the *thresholded* commands exceeds 12.5 rad/s (base 0.105 m);
* 2.x (``ARobotarium._validate``): +1 per step in which *any* robot is outside, +1 per
  pair whose collision centres (0.025 m ahead of the axle) are at most 0.135 m apart,
  +1 per step in which any wheel of the *raw* commands exceeds 12.5 rad/s (base 0.11 m);
  nothing is counted while the robots drive to their initial conditions.

The counts go into rps's own error dict (:func:`add_errors`: each generation's keys);
:func:`error_counts` reads them back as ``boundary``, ``collision`` and ``actuator``.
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


#: rps's own keys of its error dict (``Robotarium._errors``), per generation.
CLASSIC_KEYS = {"boundary": "boundary", "collision": "collision", "actuator": "actuator"}
CLASSIC_STRINGS = {
    "boundary": "iteration(s) robots were outside the boundaries.",
    "collision": "iteration(s) where robots collided.",
    "actuator": "iteration(s) where the actuator limits were exceeded.",
}
GEN2_KEYS = {
    "boundary": "robots_outside_boundaries",
    "collision": "robots_too_close",
    "actuator": "exceeded_actuator_limits",
}


def _outside(poses: Array, spec: GenerationSpec) -> NDArray[np.bool_]:
    x0, x1, y0, y1 = spec.bounds
    x, y = poses[0], poses[1]
    return (x < x0) | (x > x1) | (y < y0) | (y > y1)


def _close_pairs(poses: Array, spec: GenerationSpec) -> int:
    n = poses.shape[1]
    if n < 2:
        return 0
    offset = spec.collision_offset
    cx = poses[0] + offset * np.cos(poses[2])
    cy = poses[1] + offset * np.sin(poses[2])
    i, j = np.triu_indices(n, k=1)
    dx, dy = cx[i] - cx[j], cy[i] - cy[j]
    d = np.sqrt(dx * dx + dy * dy)
    return int(np.count_nonzero(d <= spec.collision_diameter))


def _over_limit(commands: Array, unicycle: NDArray[np.bool_], spec: GenerationSpec) -> bool:
    if not np.any(unicycle):
        return False
    wheels = wheel_speeds(commands[:, unicycle], spec)
    return bool(np.any(np.abs(wheels) > spec.max_wheel_velocity))


def step_errors(
    poses: Array, commands: Array, unicycle: NDArray[np.bool_], spec: GenerationSpec
) -> dict[str, int]:
    """The errors one step starting at ``poses`` with ``commands`` adds, by kind.

    classic: robots outside, pairs too close, 1 if a wheel is over its limit; 2.x: 1 if
    any robot is outside, pairs too close (offset centres), 1 if a wheel is over.
    """
    outside = int(np.count_nonzero(_outside(poses, spec)))
    if spec.name == "2.x":
        outside = int(outside > 0)
    return {
        "boundary": outside,
        "collision": _close_pairs(poses, spec),
        "actuator": int(_over_limit(commands, unicycle, spec)),
    }


def add_errors(errors: dict, new: dict[str, int], generation: str) -> dict:
    """Add ``new`` (by kind) into rps's error dict ``errors`` as that generation keeps it.

    classic (``RobotariumABC._validate``): keys ``boundary``/``collision``/``actuator``, and
    with the first count of a kind its ``<kind>_string``; 2.x (``ARobotarium._validate``):
    ``robots_outside_boundaries``/``robots_too_close``/``exceeded_actuator_limits``.  A
    kind appears once it has been counted.  Returns ``errors``.
    """
    keys = GEN2_KEYS if generation == "2.x" else CLASSIC_KEYS
    for kind in ("boundary", "collision", "actuator"):
        if new[kind] <= 0:
            continue
        key = keys[kind]
        if generation != "2.x" and key not in errors:
            errors[key] = 0
            errors[f"{key}_string"] = CLASSIC_STRINGS[kind]
        errors[key] = errors.get(key, 0) + new[kind]
    return errors


def error_counts(errors: dict, generation: str) -> dict[str, int]:
    """rps's error dict as ``{"boundary", "collision", "actuator"}`` counts."""
    keys = GEN2_KEYS if generation == "2.x" else CLASSIC_KEYS
    return {kind: int(errors.get(key, 0)) for kind, key in keys.items()}
