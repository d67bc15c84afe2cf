"""Go-to-point and go-to-pose controllers (``rps.utilities.controllers``).

Names from the classic (PyPI) ``rps``: :func:`create_si_position_controller`,
:func:`create_clf_unicycle_position_controller`,
:func:`create_clf_unicycle_pose_controller`,
:func:`create_hybrid_unicycle_pose_controller`.  Added by the 2.x ``rps``:
:func:`create_uni_position_controller`, :func:`create_pose_controller_clf`,
:func:`create_pose_controller_hybrid`,
:func:`create_pose_parking_controller_clf`,
:func:`create_pose_parking_controller_hybrid`.

Where a name exists in both generations the classic defaults are kept.  Like
rps, this module re-exports the transformation functions, so
``from ...controllers import *`` also provides them.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from robotarium_shim.rps.parity import parity_generation
from robotarium_shim.rps.utilities._checks import (
    FloatArray,
    as_matrix,
    as_real,
    describe,
    same_columns,
)
from robotarium_shim.rps.utilities.transformations import (
    create_si_to_uni_dynamics,
    create_si_to_uni_dynamics_with_backwards_motion,
    create_si_to_uni_mapping,
    create_uni_to_si_dynamics,
    create_uni_to_si_mapping,
)

__all__ = [
    "np",
    "create_si_position_controller",
    "create_clf_unicycle_position_controller",
    "create_clf_unicycle_pose_controller",
    "create_hybrid_unicycle_pose_controller",
    "create_uni_position_controller",
    "create_pose_controller_clf",
    "create_pose_controller_hybrid",
    "create_pose_parking_controller_clf",
    "create_pose_parking_controller_hybrid",
    "create_si_to_uni_dynamics",
    "create_si_to_uni_dynamics_with_backwards_motion",
    "create_si_to_uni_mapping",
    "create_uni_to_si_dynamics",
    "create_uni_to_si_mapping",
]

Controller = Callable[[ArrayLike, ArrayLike], FloatArray]


def _wrap(angle: Any) -> Any:
    """Wrap angles to ``[-pi, pi]`` the way rps does (``atan2(sin, cos)``)."""
    return np.arctan2(np.sin(angle), np.cos(angle))


def _unicycle_inputs(
    func: str, states: ArrayLike, goals: ArrayLike, goal_rows: int, goals_name: str
) -> tuple[FloatArray, FloatArray]:
    current = as_matrix(func, "states", states, rows=3, meaning="3xN [x; y; theta]")
    meaning = "2xN [x; y]" if goal_rows == 2 else "3xN [x; y; theta]"
    goal = as_matrix(func, goals_name, goals, rows=goal_rows, meaning=meaning)
    same_columns(func, ("states", current), (goals_name, goal))
    return current, goal


# ----------------------------------------------------------------- point control


def _si_gains(
    func: str, x_velocity_gain: Any, y_velocity_gain: Any, velocity_magnitude_limit: Any
) -> tuple[float, float, float]:
    return (
        as_real(func, "x_velocity_gain", x_velocity_gain, positive=True),
        as_real(func, "y_velocity_gain", y_velocity_gain, positive=True),
        as_real(func, "velocity_magnitude_limit", velocity_magnitude_limit, nonnegative=True),
    )


def _proportional_si(
    xi: FloatArray, goal: FloatArray, gain_x: float, gain_y: float, limit: float
) -> FloatArray:
    dxi = np.empty_like(xi)
    dxi[0] = gain_x * (goal[0] - xi[0])
    dxi[1] = gain_y * (goal[1] - xi[1])
    norms = np.linalg.norm(dxi, axis=0)
    too_fast = norms > limit
    if np.any(too_fast):
        dxi[:, too_fast] *= limit / norms[too_fast]
    return dxi


def create_si_position_controller(
    x_velocity_gain: float | None = None,
    y_velocity_gain: float | None = None,
    velocity_magnitude_limit: float = 0.15,
) -> Controller:
    """Build a proportional go-to-point controller for single integrators.

    The command is ``diag(x_velocity_gain, y_velocity_gain) @ (goal - xi)``,
    scaled down per robot to a norm of at most ``velocity_magnitude_limit``.

    Args:
        x_velocity_gain: positive gain on the ``x`` error; not given: 0.8 when a 2.x
            script runs in parity mode (rps 2.x), else 1 (classic rps).
        y_velocity_gain: positive gain on the ``y`` error (default as ``x_velocity_gain``).
        velocity_magnitude_limit: non-negative bound on each command's norm (m/s).

    Returns:
        ``si_position_controller(xi, positions) -> dxi`` for ``2xN`` arrays.
    """
    rps_2x = parity_generation() == "2.x"
    default_gain = 0.8 if rps_2x else 1.0
    gains = _si_gains(
        "create_si_position_controller",
        default_gain if x_velocity_gain is None else x_velocity_gain,
        default_gain if y_velocity_gain is None else y_velocity_gain,
        velocity_magnitude_limit,
    )

    def si_position_controller(xi: ArrayLike, positions: ArrayLike) -> FloatArray:
        """Return ``2xN`` velocities driving ``2xN`` points ``xi`` to ``positions``."""
        func = "si_position_controller"
        current = as_matrix(func, "xi", xi, rows=2, meaning="2xN [x; y]")
        goal = as_matrix(func, "positions", positions, rows=2, meaning="2xN [x; y]")
        same_columns(func, ("xi", current), ("positions", goal))
        if rps_2x:  # rps 2.x's rounding: diag(gains) @ error, then limit * dx / |dx|
            dx = np.diag(gains[:2]) @ (goal - current)
            norms = np.linalg.norm(dx, axis=0)
            fast = norms > gains[2]
            dx[:, fast] = gains[2] * dx[:, fast] / norms[fast]
            return dx
        return _proportional_si(current, goal, *gains)

    return si_position_controller


def create_uni_position_controller(
    x_velocity_gain: float = 0.8,
    y_velocity_gain: float = 0.8,
    velocity_magnitude_limit: float = 0.15,
    projection_distance: float = 0.03,
) -> Controller:
    """Build a unicycle go-to-point controller through a look-ahead point (rps 2.x).

    The point ``projection_distance`` ahead of each robot is driven with the
    single-integrator controller, and its velocity is mapped back with the
    uncapped dynamics map of :func:`create_si_to_uni_mapping`.

    Returns:
        ``position_controller_uni(states, poses) -> dxu`` for ``3xN`` states,
        ``2xN`` goal positions, ``2xN`` commands ``[v; omega]``.
    """
    func = "create_uni_position_controller"
    gains = _si_gains(func, x_velocity_gain, y_velocity_gain, velocity_magnitude_limit)
    si_to_uni_dyn, uni_to_si_states = create_si_to_uni_mapping(
        projection_distance=projection_distance, angular_velocity_limit=None
    )

    def position_controller_uni(states: ArrayLike, poses: ArrayLike) -> FloatArray:
        """Return ``2xN`` commands driving ``3xN`` unicycles to ``2xN`` points."""
        current, goal = _unicycle_inputs("position_controller_uni", states, poses, 2, "poses")
        dxi = _proportional_si(uni_to_si_states(current), goal, *gains)
        return si_to_uni_dyn(dxi, current)

    return position_controller_uni


def create_clf_unicycle_position_controller(
    linear_velocity_gain: float = 0.8, angular_velocity_gain: float = 3
) -> Controller:
    """Build a Lyapunov-based go-to-point controller for unicycles (classic rps).

    With ``d`` the distance to the goal and ``phi`` the bearing of the goal
    relative to the heading: ``v = k_v d cos(phi)``, ``omega = k_w d sin(phi)``.

    Args:
        linear_velocity_gain: non-negative ``k_v``.
        angular_velocity_gain: non-negative ``k_w``.

    Returns:
        ``position_uni_clf_controller(states, positions) -> dxu`` for ``3xN``
        states, ``2xN`` goal positions and ``2xN`` commands.
    """
    func = "create_clf_unicycle_position_controller"
    k_v = as_real(func, "linear_velocity_gain", linear_velocity_gain, nonnegative=True)
    k_w = as_real(func, "angular_velocity_gain", angular_velocity_gain, nonnegative=True)

    def position_uni_clf_controller(states: ArrayLike, positions: ArrayLike) -> FloatArray:
        """Return ``2xN`` commands driving ``3xN`` unicycles to ``2xN`` positions."""
        current, goal = _unicycle_inputs(
            "position_uni_clf_controller", states, positions, 2, "positions"
        )
        error = goal - current[:2]
        bearing = np.arctan2(error[1], error[0]) - current[2]
        distance = np.linalg.norm(error, axis=0)
        dxu = np.empty((2, current.shape[1]), dtype=np.float64)
        dxu[0] = k_v * distance * np.cos(bearing)
        dxu[1] = k_w * distance * np.sin(bearing)
        return dxu

    return position_uni_clf_controller


# ------------------------------------------------------------------ pose control


def _clf_pose_commands(
    current: FloatArray,
    goal: FloatArray,
    gamma: float,
    k: float,
    h: float,
    small_alpha: float,
) -> FloatArray:
    """Polar-coordinate CLF pose law (Aicardi et al.) used by both rps generations.

    ``e`` is the distance to the goal, ``theta`` the bearing of the goal in
    the goal frame and ``alpha`` the bearing relative to the robot heading:
    ``v = gamma e cos(alpha)``,
    ``omega = k alpha + gamma cos(alpha) sinc(alpha) (alpha + h theta)``.
    ``sin(alpha)/alpha`` is replaced by 1 when ``|alpha| <= small_alpha``.
    """
    goal_heading = -goal[2]
    cos_g = np.cos(goal_heading)
    sin_g = np.sin(goal_heading)
    dx = goal[0] - current[0]
    dy = goal[1] - current[1]
    local_x = cos_g * dx + -sin_g * dy
    local_y = sin_g * dx + cos_g * dy
    e = np.sqrt(local_x * local_x + local_y * local_y)
    theta = np.arctan2(local_y, local_x)
    alpha = _wrap(theta - (current[2] - goal[2]))
    cos_a = np.cos(alpha)
    sin_a = np.sin(alpha)
    near_zero = np.abs(alpha) <= small_alpha
    sinc = np.divide(sin_a, alpha, out=np.ones_like(alpha), where=~near_zero)
    dxu = np.empty((2, current.shape[1]), dtype=np.float64)
    dxu[0] = gamma * e * cos_a
    dxu[1] = k * alpha + gamma * (cos_a * sinc) * (alpha + h * theta)
    return dxu


def create_clf_unicycle_pose_controller(
    approach_angle_gain: float = 1, desired_angle_gain: float = 2.7, rotation_error_gain: float = 1
) -> Controller:
    """Build a Lyapunov-based go-to-pose controller for unicycles (classic rps).

    See :func:`_clf_pose_commands` for the law; ``gamma``, ``k`` and ``h`` are
    the three gains below.  Unlike classic rps nothing is printed and a zero
    ``alpha`` gives a finite command.

    Args:
        approach_angle_gain: ``gamma``, shapes the approach.
        desired_angle_gain: ``k``, gain on the bearing error.
        rotation_error_gain: ``h``, weight of the final-heading error.

    Returns:
        ``pose_uni_clf_controller(states, poses) -> dxu`` for ``3xN`` arrays.
    """
    func = "create_clf_unicycle_pose_controller"
    gamma = as_real(func, "approach_angle_gain", approach_angle_gain, allow_inf=False)
    k = as_real(func, "desired_angle_gain", desired_angle_gain, allow_inf=False)
    h = as_real(func, "rotation_error_gain", rotation_error_gain, allow_inf=False)

    def pose_uni_clf_controller(states: ArrayLike, poses: ArrayLike) -> FloatArray:
        """Return ``2xN`` commands driving ``3xN`` unicycles to ``3xN`` poses."""
        current, goal = _unicycle_inputs("pose_uni_clf_controller", states, poses, 3, "poses")
        return _clf_pose_commands(current, goal, gamma, k, h, small_alpha=0.0)

    return pose_uni_clf_controller


def create_pose_controller_clf(
    approach_angle_gain: float = 1,
    desired_angle_gain: float = 2.7,
    rotation_error_gain: float = 1,
    wheel_velocity_limit: float = 10.0,
    wheel_radius: float = 0.016,
    base_length: float = 0.105,
) -> Controller:
    """Build the CLF go-to-pose controller of rps 2.x, with wheel-speed scaling.

    Same law as :func:`create_clf_unicycle_pose_controller` (``sin(a)/a`` is
    taken as 1 for ``|a| < 1e-6``); each robot's command is then scaled down,
    keeping its direction, so that neither differential-drive wheel turns
    faster than ``wheel_velocity_limit`` (rad/s).

    Returns:
        ``controller_clf(states, poses) -> dxu`` for ``3xN`` arrays.
    """
    func = "create_pose_controller_clf"
    gamma = as_real(func, "approach_angle_gain", approach_angle_gain, allow_inf=False)
    k = as_real(func, "desired_angle_gain", desired_angle_gain, allow_inf=False)
    h = as_real(func, "rotation_error_gain", rotation_error_gain, allow_inf=False)
    wheel_limit = as_real(func, "wheel_velocity_limit", wheel_velocity_limit, nonnegative=True)
    radius = as_real(func, "wheel_radius", wheel_radius, positive=True, allow_inf=False)
    axle = as_real(func, "base_length", base_length, positive=True, allow_inf=False)

    rps_order = parity_generation() is not None

    def controller_clf(states: ArrayLike, poses: ArrayLike) -> FloatArray:
        """Return ``2xN`` wheel-limited commands driving ``3xN`` unicycles to ``3xN`` poses."""
        current, goal = _unicycle_inputs("controller_clf", states, poses, 3, "poses")
        if rps_order:
            return _clf_in_rps_order(current, goal, gamma, k, h, wheel_limit, radius, axle)
        dxu = _clf_pose_commands(current, goal, gamma, k, h, small_alpha=np.nextafter(1e-6, 0))
        left = (dxu[0] - dxu[1] * axle / 2) / radius
        right = (dxu[0] + dxu[1] * axle / 2) / radius
        fastest = np.maximum(np.abs(left), np.abs(right))
        too_fast = fastest > wheel_limit
        dxu[:, too_fast] *= wheel_limit / fastest[too_fast]
        return dxu

    return controller_clf


def _clf_in_rps_order(
    current: FloatArray,
    goal: FloatArray,
    gamma: float,
    k: float,
    h: float,
    wheel_limit: float,
    radius: float,
    axle: float,
) -> FloatArray:
    """The law of :func:`_clf_pose_commands` with rps 2.x's wheel scaling, evaluated robot by
    robot in rps 2.x's order of floating-point operations (rotation and wheel maps as 2x2
    matrix products).  Robots that keep circling their goal make long runs of this
    controller chaotic, so parity needs the same rounding, not just the same formula."""
    to_wheels = np.linalg.inv(np.array([[radius / 2, radius / 2], [-radius / axle, radius / axle]]))
    dxu = np.zeros((2, current.shape[1]))
    for i in range(current.shape[1]):
        heading = goal[2, i]
        c, s = np.cos(-heading), np.sin(-heading)
        local = np.array([[c, -s], [s, c]]) @ (goal[:2, i] - current[:2, i])
        distance = np.linalg.norm(local)
        bearing = np.arctan2(local[1], local[0])
        alpha = _wrap(bearing - (current[2, i] - heading))
        cos_a, sin_a = np.cos(alpha), np.sin(alpha)
        dxu[0, i] = gamma * distance * cos_a
        sinc = 1.0 if np.abs(alpha) < 1e-6 else sin_a / alpha
        dxu[1, i] = k * alpha + gamma * (cos_a * sinc) * (alpha + h * bearing)
        fastest = np.max(np.abs(to_wheels @ dxu[:, i]))
        if fastest > wheel_limit:
            dxu[:, i] = dxu[:, i] * (wheel_limit / fastest)
    return dxu


def _check_approach_state(func: str, name: str, value: Any, count: int) -> Any:
    """Return a writable per-robot view of a caller-owned approach state.

    ``None`` and empty arrays mean "not given" (classic rps passes an empty
    array by default) and give ``None``.  Numpy arrays of any shape with one
    entry per robot are viewed flat (updates reach the caller's array); lists
    of the right length are used as they are.
    """
    if value is None:
        return None
    if isinstance(value, list):
        if len(value) != count:
            raise ValueError(
                f"{func}: argument '{name}' must have one entry per robot ({count}), "
                f"got a list of length {len(value)}"
            )
        return value
    if not isinstance(value, np.ndarray):
        raise TypeError(
            f"{func}: argument '{name}' must be a numpy array or list (it is updated "
            f"in place), got {describe(value)}"
        )
    if value.size == 0:
        return None
    if value.size != count:
        raise ValueError(
            f"{func}: argument '{name}' must have one entry per robot ({count}), "
            f"got {describe(value)}"
        )
    flat = value.reshape(-1)
    if not np.shares_memory(flat, value):
        raise ValueError(
            f"{func}: argument '{name}' must be contiguous so it can be updated in place, "
            f"got {describe(value)}"
        )
    return flat


def _hybrid_commands(
    current: FloatArray,
    goal: FloatArray,
    approach: Any,
    si_to_uni_dyn: Callable[[ArrayLike, ArrayLike], FloatArray],
    speed_limit: float,
    position_error: float,
    position_epsilon: float,
    rotation_error: float,
    turn_gain: float,
) -> FloatArray:
    """Drive straight to the goal, then turn on the spot (shared hybrid law).

    A robot in the approach phase (``approach[i]`` true) farther than
    ``position_error - position_epsilon`` heads for the goal at up to
    ``speed_limit``; otherwise, if its heading is off by more than
    ``rotation_error``, it turns with ``omega = turn_gain * error`` and leaves
    the approach phase unless it is farther than ``position_error``; otherwise
    it stops.  ``approach`` is updated in place.
    """
    count = current.shape[1]
    dxu = np.zeros((2, count), dtype=np.float64)
    for i in range(count):
        heading_error = _wrap(goal[2, i] - current[2, i])
        offset = goal[:2, [i]] - current[:2, [i]]
        distance = np.linalg.norm(offset)
        if approach[i] and distance > position_error - position_epsilon:
            if distance > speed_limit:
                offset = speed_limit * offset / distance
            dxu[:, [i]] = si_to_uni_dyn(offset, current[:, [i]])
        elif np.abs(heading_error) > rotation_error:
            approach[i] = 1 if distance > position_error else 0
            dxu[1, i] = turn_gain * heading_error
    return dxu


def _hybrid_parameters(
    func: str,
    velocity_magnitude_limit: Any,
    position_error: Any,
    position_epsilon: Any,
    rotation_error: Any,
) -> tuple[float, float, float, float]:
    return (
        as_real(func, "velocity_magnitude_limit", velocity_magnitude_limit, nonnegative=True),
        as_real(func, "position_error", position_error, nonnegative=True),
        as_real(func, "position_epsilon", position_epsilon),
        as_real(func, "rotation_error", rotation_error, nonnegative=True),
    )


def create_hybrid_unicycle_pose_controller(
    linear_velocity_gain: float = 1,
    angular_velocity_gain: float = 2,
    velocity_magnitude_limit: float = 0.15,
    angular_velocity_limit: float = np.pi,
    position_error: float = 0.05,
    position_epsilon: float = 0.02,
    rotation_error: float = 0.05,
) -> Callable[..., FloatArray]:
    """Build the two-phase (drive, then turn) go-to-pose controller of classic rps.

    Straight-line approach through :func:`create_si_to_uni_dynamics` (with
    ``linear_velocity_gain`` and ``angular_velocity_limit``), then rotation on
    the spot with ``omega = angular_velocity_gain * heading_error``.

    Like classic rps, every call starts all robots in the approach phase
    unless ``input_approach_state`` (a numpy array with one entry per robot)
    is passed; that array is then used and updated in place, which gives the
    phase memory (hysteresis) the rps code intended.

    Returns:
        ``pose_uni_hybrid_controller(states, poses, input_approach_state=None) -> dxu``
        for ``3xN`` arrays.
    """
    func = "create_hybrid_unicycle_pose_controller"
    turn_gain = as_real(func, "angular_velocity_gain", angular_velocity_gain)
    limits = _hybrid_parameters(
        func, velocity_magnitude_limit, position_error, position_epsilon, rotation_error
    )
    si_to_uni_dyn = create_si_to_uni_dynamics(
        linear_velocity_gain=linear_velocity_gain, angular_velocity_limit=angular_velocity_limit
    )

    def pose_uni_hybrid_controller(
        states: ArrayLike, poses: ArrayLike, input_approach_state: np.ndarray | None = None
    ) -> FloatArray:
        """Return ``2xN`` commands driving ``3xN`` unicycles to ``3xN`` poses."""
        name = "pose_uni_hybrid_controller"
        current, goal = _unicycle_inputs(name, states, poses, 3, "poses")
        count = current.shape[1]
        approach = _check_approach_state(name, "input_approach_state", input_approach_state, count)
        if approach is None:
            approach = np.ones(count)
        return _hybrid_commands(current, goal, approach, si_to_uni_dyn, *limits, turn_gain)

    return pose_uni_hybrid_controller


def create_pose_controller_hybrid(
    linear_velocity_gain: float = 0.8,
    angular_velocity_limit: float = np.pi,
    velocity_magnitude_limit: float = 0.15,
    position_error: float = 0.03,
    position_epsilon: float = 0.01,
    rotation_error: float = 0.05,
) -> Callable[..., Any]:
    """Build the two-phase go-to-pose controller of rps 2.x (remembers its phase).

    Same law as :func:`create_hybrid_unicycle_pose_controller` with a turning
    gain of 2.  The approach phase of each robot is kept between calls inside
    the controller (reset to "approaching" whenever the number of robots
    changes).  Passing ``in_approach_state`` (numpy array, one entry per
    robot) uses that array instead, updates it in place and returns
    ``(dxu, in_approach_state)``.

    Returns:
        ``controller_hybrid(states, poses, in_approach_state=None)`` returning
        ``dxu`` (``2xN``), or ``(dxu, approach_state)`` when a state is passed.
    """
    func = "create_pose_controller_hybrid"
    limits = _hybrid_parameters(
        func, velocity_magnitude_limit, position_error, position_epsilon, rotation_error
    )
    si_to_uni_dyn = create_si_to_uni_dynamics(
        linear_velocity_gain=linear_velocity_gain, angular_velocity_limit=angular_velocity_limit
    )
    memory: dict[str, np.ndarray] = {"approach": np.ones(0)}

    def controller_hybrid(
        states: ArrayLike, poses: ArrayLike, in_approach_state: np.ndarray | None = None
    ) -> Any:
        """Return commands for ``3xN`` unicycles and ``3xN`` goal poses."""
        name = "controller_hybrid"
        current, goal = _unicycle_inputs(name, states, poses, 3, "poses")
        count = current.shape[1]
        if in_approach_state is not None:
            approach = _check_approach_state(name, "in_approach_state", in_approach_state, count)
            if approach is None:
                raise ValueError(
                    f"{name}: argument 'in_approach_state' must have one entry per robot "
                    f"({count}), got {describe(in_approach_state)}"
                )
            dxu = _hybrid_commands(current, goal, approach, si_to_uni_dyn, *limits, 2.0)
            return dxu, in_approach_state
        if memory["approach"].shape[0] != count:
            memory["approach"] = np.ones(count)
        return _hybrid_commands(current, goal, memory["approach"], si_to_uni_dyn, *limits, 2.0)

    return controller_hybrid


def _converged(
    current: FloatArray, goal: FloatArray, position_error: float, rotation_error: float
) -> np.ndarray:
    distance = np.linalg.norm(current[:2] - goal[:2], axis=0)
    rotation = np.abs(_wrap(current[2] - goal[2]))
    return (distance < position_error) & (rotation < rotation_error)


def create_pose_parking_controller_clf(
    approach_angle_gain: float = 1,
    desired_angle_gain: float = 2.7,
    rotation_error_gain: float = 1,
    wheel_velocity_limit: float = 10.0,
    wheel_radius: float = 0.016,
    base_length: float = 0.105,
    position_error: float = 0.05,
    rotation_error: float = 0.2,
) -> Controller:
    """:func:`create_pose_controller_clf` that stops robots already parked (rps 2.x).

    A robot closer than ``position_error`` with a heading error below
    ``rotation_error`` (both strict) gets a zero command.

    Returns:
        ``controller_clf_parking(states, poses) -> dxu`` for ``3xN`` arrays.
    """
    func = "create_pose_parking_controller_clf"
    tol_p = as_real(func, "position_error", position_error, nonnegative=True)
    tol_r = as_real(func, "rotation_error", rotation_error, nonnegative=True)
    clf = create_pose_controller_clf(
        approach_angle_gain=approach_angle_gain,
        desired_angle_gain=desired_angle_gain,
        rotation_error_gain=rotation_error_gain,
        wheel_velocity_limit=wheel_velocity_limit,
        wheel_radius=wheel_radius,
        base_length=base_length,
    )

    def controller_clf_parking(states: ArrayLike, poses: ArrayLike) -> FloatArray:
        """Return ``2xN`` commands, zero for robots already at their ``3xN`` poses."""
        current, goal = _unicycle_inputs("controller_clf_parking", states, poses, 3, "poses")
        dxu = clf(current, goal)
        dxu[:, _converged(current, goal, tol_p, tol_r)] = 0.0
        return dxu

    return controller_clf_parking


def create_pose_parking_controller_hybrid(
    linear_velocity_gain: float = 0.8,
    angular_velocity_limit: float = np.pi,
    velocity_magnitude_limit: float = 0.15,
    position_error: float = 0.05,
    position_epsilon: float = 0.01,
    rotation_error: float = 0.2,
) -> Controller:
    """:func:`create_pose_controller_hybrid` that stops robots already parked (rps 2.x).

    Returns:
        ``controller_hybrid_parking(states, poses) -> dxu`` for ``3xN`` arrays.
    """
    hybrid = create_pose_controller_hybrid(
        linear_velocity_gain=linear_velocity_gain,
        angular_velocity_limit=angular_velocity_limit,
        velocity_magnitude_limit=velocity_magnitude_limit,
        position_error=position_error,
        position_epsilon=position_epsilon,
        rotation_error=rotation_error,
    )
    tol_p = float(position_error)
    tol_r = float(rotation_error)

    def controller_hybrid_parking(states: ArrayLike, poses: ArrayLike) -> FloatArray:
        """Return ``2xN`` commands, zero for robots already at their ``3xN`` poses."""
        current, goal = _unicycle_inputs("controller_hybrid_parking", states, poses, 3, "poses")
        dxu = hybrid(current, goal)
        dxu[:, _converged(current, goal, tol_p, tol_r)] = 0.0
        return dxu

    return controller_hybrid_parking
