"""Differential-drive (unicycle) kinematics as the Robotarium integrates them."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def integrate_unicycle(poses: ArrayLike, vw: ArrayLike, dt: float, order: str = "classic") -> Array:
    """One forward-Euler step of the unicycle, exactly as the Robotarium simulator does it.

    Args:
        poses: ``(3,N)`` poses ``[x; y; theta]`` (the Robotarium's layout).
        vw: ``(2,N)`` commands ``[v; w]``.
        dt: time step (s).
        order: the rounding order of an rps generation: ``"classic"`` computes
            ``(dt cos(theta)) v``, ``"2.x"`` ``(dt v) cos(theta)``, so that long runs stay
            bit for bit on the simulator they imitate.

    Returns:
        New ``(3,N)`` poses with the heading wrapped to ``(-pi, pi]``.
    """
    x = np.array(poses, dtype=np.float64)
    u = np.asarray(vw, dtype=np.float64)
    if order == "2.x":
        travel = dt * u[0]
        x[0] = x[0] + travel * np.cos(x[2])
        x[1] = x[1] + travel * np.sin(x[2])
    else:
        x[0] = x[0] + dt * np.cos(x[2]) * u[0]
        x[1] = x[1] + dt * np.sin(x[2]) * u[0]
    x[2] = x[2] + dt * u[1]
    x[2] = np.arctan2(np.sin(x[2]), np.cos(x[2]))
    return x
