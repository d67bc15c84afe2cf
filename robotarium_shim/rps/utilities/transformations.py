"""Maps between single-integrator and unicycle models (``rps.utilities.transformations``).

Conventions (shared with both Robotarium ``rps`` generations):

* unicycle poses / states are ``3xN`` arrays with columns ``[x; y; theta]``;
* single-integrator positions and velocities are ``2xN`` arrays ``[x; y]``;
* unicycle commands are ``2xN`` arrays ``[v; omega]`` (m/s, rad/s).

Every ``create_*`` function validates its parameters once and returns one or
two closures that validate their array arguments on each call and always
return new float64 arrays (inputs are never modified).

Names from the classic (PyPI) ``rps``: :func:`create_si_to_uni_dynamics`,
:func:`create_si_to_uni_dynamics_with_backwards_motion`,
:func:`create_si_to_uni_mapping`, :func:`create_uni_to_si_dynamics`.
Added by the 2.x ``rps``: :func:`create_uni_to_si_mapping`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from robotarium_shim.rps.parity import parity_generation
from robotarium_shim.rps.utilities._checks import FloatArray, as_matrix, as_real, same_columns

__all__ = [
    "np",
    "create_si_to_uni_dynamics",
    "create_si_to_uni_dynamics_with_backwards_motion",
    "create_si_to_uni_mapping",
    "create_uni_to_si_dynamics",
    "create_uni_to_si_mapping",
]

DynamicsMap = Callable[[ArrayLike, ArrayLike], FloatArray]
StateMap = Callable[[ArrayLike], FloatArray]

_HALF_PI = np.pi / 2


def _velocity_and_pose(
    func: str, dxi: ArrayLike, poses: ArrayLike, dxi_name: str = "dxi", poses_name: str = "poses"
) -> tuple[FloatArray, FloatArray]:
    velocities = as_matrix(func, dxi_name, dxi, rows=2, meaning="2xN velocity")
    states = as_matrix(func, poses_name, poses, rows=3, meaning="3xN [x; y; theta]")
    same_columns(func, (dxi_name, velocities), (poses_name, states))
    return velocities, states


def _heading_tracking(
    dxi: FloatArray, theta: FloatArray, gain: float, limit: float, allow_reverse: bool
) -> FloatArray:
    """Turn towards ``dxi`` while driving with its projection on the heading.

    The angular rate is ``limit * angle / (pi/2)`` where ``angle`` is the
    angle from the driving axis to ``dxi`` (measured against the scaled
    forward speed, as in rps).  With ``allow_reverse`` the driving axis is
    whichever end of the robot (front or back) is closer to ``dxi``, so the
    robot never turns more than a quarter turn and ``|omega| <= limit``.
    A zero velocity request gives a zero command.
    """
    cos_t = np.cos(theta)
    sin_t = np.sin(theta)
    if allow_reverse:
        bearing = np.arctan2(dxi[1], dxi[0]) - theta
        bearing = np.arctan2(np.sin(bearing), np.cos(bearing))
        direction = np.where((bearing > -_HALF_PI) & (bearing < _HALF_PI), 1.0, -1.0)
        cos_t = direction * cos_t
        sin_t = direction * sin_t
    else:
        direction = np.ones_like(theta)
    along = gain * (cos_t * dxi[0] + sin_t * dxi[1])
    across = -sin_t * dxi[0] + cos_t * dxi[1]
    dxu = np.empty((2, dxi.shape[1]), dtype=np.float64)
    dxu[0] = direction * along
    dxu[1] = limit * np.arctan2(across, along) / _HALF_PI
    idle = (dxi[0] == 0) & (dxi[1] == 0)
    dxu[:, idle] = 0.0
    return dxu


def _per_robot_2x(theta: FloatArray, vectors: FloatArray, matrix: Callable) -> FloatArray:
    """rps 2.x's robot-by-robot ``matrix(c, s) @ vector`` (its rounding order)."""
    out = np.zeros((2, vectors.shape[1]))
    for i in range(vectors.shape[1]):
        out[:, i] = matrix(np.cos(theta[i]), np.sin(theta[i])) @ vectors[:, i]
    return out


def _si_to_uni_2x(dxi: FloatArray, theta: FloatArray, distance: float) -> FloatArray:
    """rps 2.x's look-ahead map ``T R dxi`` with ``T = diag(1, 1/d)``, ``R`` world to body."""
    t = np.array([[1, 0], [0, 1 / distance]])
    return _per_robot_2x(theta, dxi, lambda c, s: t @ np.array([[c, s], [-s, c]]))


def _uni_to_si_2x(dxu: FloatArray, theta: FloatArray, distance: float) -> FloatArray:
    """rps 2.x's inverse look-ahead map ``R T dxu`` with ``T = diag(1, d)``."""
    t = np.array([[1, 0], [0, distance]])
    return _per_robot_2x(theta, dxu, lambda c, s: np.array([[c, -s], [s, c]]) @ t)


def _rps_heading_tracking(
    dxi: FloatArray, theta: FloatArray, gain: float, limit: float, generation: str, reverse: bool
) -> FloatArray:
    """The turn-towards-the-request map as each rps generation computes it, quirks included.

    classic: ``w = limit atan2(across, gain along) / (pi/2)`` (the scaled speed in the
    atan2; a zero request gives ``atan2`` of signed zeros, up to ``2 limit``), and no
    reversing even under the ``_with_backwards_motion`` name.  2.x: ``atan2(across, along)``
    with the unscaled speed for the forward map; its backwards map reverses when the
    request is a quarter turn or more away and uses the scaled speed in the ``atan2``.
    """
    cos_t = np.cos(theta)
    sin_t = np.sin(theta)
    dxu = np.zeros((2, dxi.shape[1]), dtype=np.float64)
    if generation == "classic":
        dxu[0] = gain * (cos_t * dxi[0] + sin_t * dxi[1])
        dxu[1] = limit * np.arctan2(-sin_t * dxi[0] + cos_t * dxi[1], dxu[0]) / _HALF_PI
        return dxu
    if not reverse:
        for i in range(dxi.shape[1]):
            forward = np.array([cos_t[i], sin_t[i]])
            along = np.dot(forward, dxi[:, i])
            dxu[0, i] = gain * along
            across = np.dot(np.array([-sin_t[i], cos_t[i]]), dxi[:, i])
            dxu[1, i] = limit * np.arctan2(across, along) / _HALF_PI
        return dxu
    bearing = np.arctan2(dxi[1], dxi[0]) - theta
    bearing = np.arctan2(np.sin(bearing), np.cos(bearing))
    forward = (bearing > -_HALF_PI) & (bearing < _HALF_PI)
    heading = np.where(forward, theta, theta + np.pi)
    heading = np.arctan2(np.sin(heading), np.cos(heading))
    cos_h, sin_h = np.cos(heading), np.sin(heading)
    v = gain * (cos_h * dxi[0] + sin_h * dxi[1])
    dxu[1] = limit * np.arctan2(-sin_h * dxi[0] + cos_h * dxi[1], v) / _HALF_PI
    dxu[0] = np.where(forward, v, -v)
    return dxu


def create_si_to_uni_dynamics(
    linear_velocity_gain: float = 1, angular_velocity_limit: float = np.pi
) -> DynamicsMap:
    """Build a map from single-integrator velocities to unicycle commands.

    The robot drives with ``linear_velocity_gain`` times the component of the
    requested velocity along its heading, and turns at
    ``angular_velocity_limit * angle / (pi/2)``, where ``angle`` is the angle
    between its heading and the requested velocity.  Requests pointing behind
    the robot make it turn around (up to twice the limit); see
    :func:`create_si_to_uni_dynamics_with_backwards_motion` for reversing.

    Args:
        linear_velocity_gain: positive scale on the forward speed.
        angular_velocity_limit: non-negative angular rate (rad/s) reached at a
            quarter-turn heading error.

    Returns:
        ``si_to_uni_dyn(dxi, poses) -> dxu`` mapping a ``2xN`` velocity request
        and ``3xN`` poses to ``2xN`` commands ``[v; omega]``.
    """
    func = "create_si_to_uni_dynamics"
    gain = as_real(func, "linear_velocity_gain", linear_velocity_gain, positive=True)
    limit = as_real(func, "angular_velocity_limit", angular_velocity_limit, nonnegative=True)
    generation = parity_generation()

    def si_to_uni_dyn(dxi: ArrayLike, poses: ArrayLike) -> FloatArray:
        """Map ``2xN`` single-integrator velocities at ``3xN`` poses to ``[v; omega]``."""
        velocities, states = _velocity_and_pose("si_to_uni_dyn", dxi, poses)
        if generation is not None:
            return _rps_heading_tracking(velocities, states[2], gain, limit, generation, False)
        return _heading_tracking(velocities, states[2], gain, limit, allow_reverse=False)

    return si_to_uni_dyn


def create_si_to_uni_dynamics_with_backwards_motion(
    linear_velocity_gain: float = 1, angular_velocity_limit: float = np.pi
) -> DynamicsMap:
    """Like :func:`create_si_to_uni_dynamics`, but the robot may drive backwards.

    When the requested velocity points more than a quarter turn away from the
    heading, the robot reverses (negative ``v``) and steers its rear towards
    the request instead of turning around; ``|omega|`` then never exceeds
    ``angular_velocity_limit``.  The linear speed is the same as in the
    forward-only map (the projection of the request on the heading).

    This is the behaviour described by rps and implemented by rps 2.x; the
    classic PyPI rps returns the forward-only map under this name.

    Args:
        linear_velocity_gain: positive scale on the linear speed.
        angular_velocity_limit: non-negative angular rate (rad/s) reached at a
            quarter-turn error of the driving axis.

    Returns:
        ``si_to_uni_dyn(dxi, poses) -> dxu`` (``2xN``, ``3xN`` -> ``2xN``).
    """
    func = "create_si_to_uni_dynamics_with_backwards_motion"
    gain = as_real(func, "linear_velocity_gain", linear_velocity_gain, positive=True)
    limit = as_real(func, "angular_velocity_limit", angular_velocity_limit, nonnegative=True)
    generation = parity_generation()

    def si_to_uni_dyn(dxi: ArrayLike, poses: ArrayLike) -> FloatArray:
        """Map ``2xN`` velocities at ``3xN`` poses to ``[v; omega]``, reversing if shorter."""
        velocities, states = _velocity_and_pose("si_to_uni_dyn", dxi, poses)
        if generation is not None:
            return _rps_heading_tracking(velocities, states[2], gain, limit, generation, True)
        return _heading_tracking(velocities, states[2], gain, limit, allow_reverse=True)

    return si_to_uni_dyn


_DEFAULT_CAP = object()


def create_si_to_uni_mapping(
    projection_distance: float = 0.05,
    angular_velocity_limit: float | None = _DEFAULT_CAP,  # type: ignore[assignment]
) -> tuple[DynamicsMap, StateMap]:
    """Build the near-identity ("look-ahead point") diffeomorphism pair.

    A virtual point is placed ``projection_distance`` ahead of each unicycle;
    that point behaves as a single integrator.

    Args:
        projection_distance: positive look-ahead distance (m).
        angular_velocity_limit: non-negative cap on ``|omega|`` applied by the
            dynamics map, or ``None`` for no cap.  Not given: ``pi`` (classic rps), but
            no cap when a 2.x script runs in parity mode (the 2.x map has no cap and no
            such argument).

    Returns:
        ``(si_to_uni_dyn, uni_to_si_states)`` where
        ``si_to_uni_dyn(dxi, poses) -> dxu`` turns ``2xN`` velocities of the
        look-ahead points into ``2xN`` commands, and
        ``uni_to_si_states(poses) -> xi`` gives the ``2xN`` look-ahead points
        of ``3xN`` poses.
    """
    func = "create_si_to_uni_mapping"
    distance = as_real(func, "projection_distance", projection_distance, positive=True)
    rps_2x = parity_generation() == "2.x"
    if angular_velocity_limit is _DEFAULT_CAP:
        angular_velocity_limit = None if rps_2x else np.pi
    if angular_velocity_limit is None:
        limit = None
    else:
        limit = as_real(func, "angular_velocity_limit", angular_velocity_limit, nonnegative=True)

    def si_to_uni_dyn(dxi: ArrayLike, poses: ArrayLike) -> FloatArray:
        """Map ``2xN`` look-ahead-point velocities at ``3xN`` poses to ``[v; omega]``."""
        velocities, states = _velocity_and_pose("si_to_uni_dyn", dxi, poses)
        if rps_2x and limit is None:
            return _si_to_uni_2x(velocities, states[2], distance)
        cos_t = np.cos(states[2])
        sin_t = np.sin(states[2])
        dxu = np.empty((2, velocities.shape[1]), dtype=np.float64)
        dxu[0] = cos_t * velocities[0] + sin_t * velocities[1]
        dxu[1] = (1 / distance) * (-sin_t * velocities[0] + cos_t * velocities[1])
        if limit is not None:
            dxu[1] = np.clip(dxu[1], -limit, limit)
        return dxu

    def uni_to_si_states(poses: ArrayLike) -> FloatArray:
        """Return the ``2xN`` look-ahead points of ``3xN`` unicycle poses."""
        states = as_matrix("uni_to_si_states", "poses", poses, rows=3, meaning="3xN [x; y; theta]")
        points = np.empty((2, states.shape[1]), dtype=np.float64)
        points[0] = states[0] + distance * np.cos(states[2])
        points[1] = states[1] + distance * np.sin(states[2])
        return points

    return si_to_uni_dyn, uni_to_si_states


def _look_ahead_velocity(dxu: FloatArray, theta: FloatArray, distance: float) -> FloatArray:
    cos_t = np.cos(theta)
    sin_t = np.sin(theta)
    dxi = np.empty((2, dxu.shape[1]), dtype=np.float64)
    dxi[0] = cos_t * dxu[0] - distance * sin_t * dxu[1]
    dxi[1] = sin_t * dxu[0] + distance * cos_t * dxu[1]
    return dxi


def create_uni_to_si_dynamics(projection_distance: float = 0.05) -> DynamicsMap:
    """Build the map from unicycle commands to the velocity of the look-ahead point.

    Args:
        projection_distance: positive look-ahead distance (m).

    Returns:
        ``uni_to_si_dyn(dxu, poses) -> dxi`` (``2xN``, ``3xN`` -> ``2xN``), the
        inverse of the (uncapped) dynamics map of :func:`create_si_to_uni_mapping`.
    """
    func = "create_uni_to_si_dynamics"
    distance = as_real(func, "projection_distance", projection_distance, positive=True)

    def uni_to_si_dyn(dxu: ArrayLike, poses: ArrayLike) -> FloatArray:
        """Map ``2xN`` commands ``[v; omega]`` at ``3xN`` poses to look-ahead velocities."""
        commands, states = _velocity_and_pose("uni_to_si_dyn", dxu, poses, dxi_name="dxu")
        return _look_ahead_velocity(commands, states[2], distance)

    return uni_to_si_dyn


def create_uni_to_si_mapping(projection_distance: float = 0.05) -> tuple[DynamicsMap, Callable]:
    """Build the unicycle-to-single-integrator pair of rps 2.x.

    Args:
        projection_distance: positive look-ahead distance (m).

    Returns:
        ``(uni_to_si_dyn, si_to_uni_states)`` where
        ``uni_to_si_dyn(dxu, states) -> dxi`` is as in
        :func:`create_uni_to_si_dynamics`, and
        ``si_to_uni_states(uni_states, si_states) -> positions`` recovers the
        ``2xN`` unicycle positions from ``2xN`` look-ahead points, using the
        headings of the ``3xN`` ``uni_states``.
    """
    func = "create_uni_to_si_mapping"
    distance = as_real(func, "projection_distance", projection_distance, positive=True)
    rps_2x = parity_generation() == "2.x"  # a 2.x-only name: its rounding in parity mode

    def uni_to_si_dyn(dxu: ArrayLike, states: ArrayLike) -> FloatArray:
        """Map ``2xN`` commands ``[v; omega]`` at ``3xN`` states to look-ahead velocities."""
        commands, poses = _velocity_and_pose(
            "uni_to_si_dyn", dxu, states, dxi_name="dxu", poses_name="states"
        )
        if rps_2x:
            return _uni_to_si_2x(commands, poses[2], distance)
        return _look_ahead_velocity(commands, poses[2], distance)

    def si_to_uni_states(uni_states: ArrayLike, si_states: ArrayLike) -> FloatArray:
        """Return the ``2xN`` unicycle positions behind ``2xN`` look-ahead points."""
        name = "si_to_uni_states"
        poses = as_matrix(name, "uni_states", uni_states, rows=3, meaning="3xN [x; y; theta]")
        points = as_matrix(name, "si_states", si_states, rows=2, meaning="2xN [x; y]")
        same_columns(name, ("uni_states", poses), ("si_states", points))
        positions = np.empty_like(points)
        positions[0] = points[0] - distance * np.cos(poses[2])
        positions[1] = points[1] - distance * np.sin(poses[2])
        return positions

    return uni_to_si_dyn, si_to_uni_states
