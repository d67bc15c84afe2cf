"""Quadrotor model for horizontal velocity tracking with altitude hold.

The vehicle is a point mass in a local NED frame (north, east, down, metres;
``down = 0`` is the ground at home) plus a yaw angle (radians, clockwise from
north seen from above, wrapped to ``(-pi, pi]``).  It is the abstraction an
autopilot's velocity controller presents to a companion computer, not a rigid
body simulation:

* horizontal velocity follows the commanded velocity through a first-order lag
  (time constant ``velocity_time_constant``), discretised exactly (zero-order
  hold) with :func:`control.c2d`; the commanded speed is clipped to
  ``max_horizontal_speed`` and the per-step velocity change to
  ``max_horizontal_accel * dt``;
* vertically, a first-order climb-rate lag is driven either directly (climb-rate
  mode), by a constant descent (land mode), or by an altitude-hold state feedback
  whose gain comes from :func:`control.dlqr` on the discretised vertical loop; the
  climb-rate command is always clipped to ``[-max_descent_rate, max_climb_rate]``;
* yaw follows a target angle (proportional, rate limited) or a yaw-rate command;
* instead of a velocity, the horizontal axes may be given an acceleration, the
  attitude loop's input: the tilt it needs (``atan(a / g)``) is clipped to
  ``max_tilt`` and the acceleration reaches it through a first-order lag
  (``attitude_time_constant``), the velocity integrating it up to
  ``max_horizontal_speed``;
* the vehicle starts landed; it lifts off only when armed and asked to climb,
  touches down when it reaches the ground while not climbing, and falls under
  gravity if disarmed in the air.

Everything here is pure: :meth:`QuadrotorModel.step` maps a state and a command
to a new state and touches nothing else.  No randomness is used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import control
import numpy as np

__all__ = [
    "QuadrotorCommand",
    "QuadrotorModel",
    "QuadrotorParams",
    "QuadrotorState",
    "VerticalMode",
    "wrap_angle",
]


def wrap_angle(angle: float) -> float:
    """Wrap an angle in radians to ``(-pi, pi]``."""
    wrapped = math.remainder(angle, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def _check_finite(owner: str, name: str, value: float) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name} must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"{owner}.{name} must be finite, got {value!r}")
    return number


def _check_positive(owner: str, name: str, value: float) -> float:
    number = _check_finite(owner, name, value)
    if number <= 0.0:
        raise ValueError(f"{owner}.{name} must be > 0, got {value!r}")
    return number


@dataclass(frozen=True)
class QuadrotorParams:
    """Physical and control parameters of :class:`QuadrotorModel` (SI units)."""

    dt: float = 0.01
    """Integration step in seconds."""
    velocity_time_constant: float = 0.35
    """Time constant of the horizontal velocity lag (s)."""
    max_horizontal_speed: float = 8.0
    """Commanded horizontal speeds are clipped to this norm (m/s)."""
    max_horizontal_accel: float = 4.0
    """Bound on the norm of the horizontal acceleration (m/s^2)."""
    vertical_time_constant: float = 0.25
    """Time constant of the climb-rate lag (s)."""
    max_climb_rate: float = 2.5
    """Largest upward speed that is ever commanded (m/s)."""
    max_descent_rate: float = 1.5
    """Largest downward speed that is ever commanded (m/s)."""
    land_descent_rate: float = 0.5
    """Descent speed while landing (m/s); must not exceed ``max_descent_rate``."""
    max_yaw_rate: float = math.radians(90.0)
    """Bound on the yaw rate (rad/s)."""
    yaw_time_constant: float = 0.4
    """Time constant of the yaw-angle tracking (s)."""
    altitude_error_weight: float = 4.0
    """LQR state weight on the altitude error (1/m^2)."""
    climb_rate_weight: float = 0.25
    """LQR state weight on the climb rate (s^2/m^2)."""
    climb_command_weight: float = 1.0
    """LQR input weight on the climb-rate command (s^2/m^2)."""
    max_tilt: float = math.radians(30.0)
    """Largest lean angle of the attitude loop (rad; ArduPilot ANGLE_MAX 30 deg)."""
    attitude_time_constant: float = 0.15
    """Time constant of the tilt (horizontal acceleration) response (s)."""
    touchdown_height: float = 0.02
    """Height (m) at or below which a vehicle that is not climbing is on the ground."""
    gravity: float = 9.80665
    """Gravitational acceleration (m/s^2), used for free fall and tilt angles."""

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for name in (
            "dt",
            "velocity_time_constant",
            "max_horizontal_speed",
            "max_horizontal_accel",
            "vertical_time_constant",
            "max_climb_rate",
            "max_descent_rate",
            "land_descent_rate",
            "max_yaw_rate",
            "yaw_time_constant",
            "max_tilt",
            "attitude_time_constant",
            "altitude_error_weight",
            "climb_command_weight",
            "touchdown_height",
            "gravity",
        ):
            object.__setattr__(self, name, _check_positive(owner, name, getattr(self, name)))
        weight = _check_finite(owner, "climb_rate_weight", self.climb_rate_weight)
        if weight < 0.0:
            raise ValueError(f"{owner}.climb_rate_weight must be >= 0, got {weight!r}")
        object.__setattr__(self, "climb_rate_weight", weight)
        if self.dt > 0.1:
            raise ValueError(f"{owner}.dt must be <= 0.1 s, got {self.dt!r}")
        if self.max_tilt >= math.radians(80.0):
            raise ValueError(f"{owner}.max_tilt must be < 80 deg, got {self.max_tilt!r} rad")
        if self.land_descent_rate > self.max_descent_rate:
            raise ValueError(
                f"{owner}.land_descent_rate must be <= max_descent_rate "
                f"({self.max_descent_rate!r}), got {self.land_descent_rate!r}"
            )


def _frozen_vector(owner: str, name: str, value: object, size: int) -> np.ndarray:
    array = np.array(value, dtype=np.float64).reshape(-1)
    if array.shape != (size,):
        raise ValueError(f"{owner}.{name} must have {size} elements, got {value!r}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{owner}.{name} must be finite, got {value!r}")
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class QuadrotorState:
    """Kinematic state in the local NED frame (arrays are read-only copies)."""

    position_ned: np.ndarray
    velocity_ned: np.ndarray
    acceleration_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw: float = 0.0
    yaw_rate: float = 0.0
    landed: bool = True

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for name in ("position_ned", "velocity_ned", "acceleration_ned"):
            object.__setattr__(self, name, _frozen_vector(owner, name, getattr(self, name), 3))
        yaw = _check_finite(owner, "yaw", self.yaw)
        object.__setattr__(self, "yaw", wrap_angle(yaw))
        object.__setattr__(self, "yaw_rate", _check_finite(owner, "yaw_rate", self.yaw_rate))
        object.__setattr__(self, "landed", bool(self.landed))

    @classmethod
    def on_ground(cls, north: float = 0.0, east: float = 0.0, yaw: float = 0.0) -> QuadrotorState:
        """A landed, motionless vehicle at ground level."""
        return cls(
            position_ned=np.array([north, east, 0.0]),
            velocity_ned=np.zeros(3),
            yaw=yaw,
            landed=True,
        )

    @property
    def height(self) -> float:
        """Height above the ground (m, positive up)."""
        return 0.0 - float(self.position_ned[2])

    @property
    def climb_rate(self) -> float:
        """Vertical speed (m/s, positive up)."""
        return 0.0 - float(self.velocity_ned[2])

    def attitude(self, gravity: float = 9.80665) -> tuple[float, float, float]:
        """Roll, pitch and yaw (rad) of a multirotor producing this acceleration.

        The thrust vector must cancel gravity and produce the horizontal
        acceleration, so the tilt follows from the acceleration in the body-yaw
        frame: pitching nose-down (negative pitch) accelerates forward, rolling
        right (positive roll) accelerates to the right.
        """
        cos_yaw, sin_yaw = math.cos(self.yaw), math.sin(self.yaw)
        accel_n, accel_e = float(self.acceleration_ned[0]), float(self.acceleration_ned[1])
        forward = cos_yaw * accel_n + sin_yaw * accel_e
        right = -sin_yaw * accel_n + cos_yaw * accel_e
        vertical = gravity - float(self.acceleration_ned[2])
        pitch = math.atan2(-forward, vertical)
        roll = math.atan2(right * math.cos(pitch), vertical)
        return roll, pitch, self.yaw


class VerticalMode(Enum):
    """How :class:`QuadrotorCommand` drives the vertical axis."""

    ALTITUDE = "altitude"
    """Hold ``QuadrotorCommand.height`` (m above ground)."""
    CLIMB_RATE = "climb_rate"
    """Follow ``QuadrotorCommand.climb_rate`` (m/s, positive up)."""
    LAND = "land"
    """Descend at ``QuadrotorParams.land_descent_rate`` until touchdown."""


@dataclass(frozen=True)
class QuadrotorCommand:
    """Setpoint for one model step.

    ``yaw`` (rad) is a target heading, ``yaw_rate`` then its rate of change (a
    feed-forward); when ``yaw`` is ``None`` the vehicle turns at ``yaw_rate`` (rad/s, zero
    holds the heading).  ``acceleration_ne`` (m/s^2),
    when given, replaces ``velocity_ne``: the attitude loop tilts for it.
    ``armed`` False stops the motors: on the ground the vehicle stays put, in the
    air it falls.
    """

    velocity_ne: tuple[float, float] = (0.0, 0.0)
    vertical_mode: VerticalMode = VerticalMode.ALTITUDE
    height: float = 0.0
    climb_rate: float = 0.0
    yaw: float | None = None
    yaw_rate: float = 0.0
    armed: bool = True
    acceleration_ne: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        owner = type(self).__name__
        if self.acceleration_ne is not None:
            try:
                a_n, a_e = self.acceleration_ne
            except (TypeError, ValueError):
                raise ValueError(
                    f"{owner}.acceleration_ne must be a pair (north, east), "
                    f"got {self.acceleration_ne!r}"
                ) from None
            object.__setattr__(
                self,
                "acceleration_ne",
                (
                    _check_finite(owner, "acceleration_ne[0]", a_n),
                    _check_finite(owner, "acceleration_ne[1]", a_e),
                ),
            )
        try:
            north, east = self.velocity_ne
        except (TypeError, ValueError):
            raise ValueError(
                f"{owner}.velocity_ne must be a pair (north, east), got {self.velocity_ne!r}"
            ) from None
        object.__setattr__(
            self,
            "velocity_ne",
            (
                _check_finite(owner, "velocity_ne[0]", north),
                _check_finite(owner, "velocity_ne[1]", east),
            ),
        )
        if not isinstance(self.vertical_mode, VerticalMode):
            raise ValueError(
                f"{owner}.vertical_mode must be a VerticalMode, got {self.vertical_mode!r}"
            )
        height = _check_finite(owner, "height", self.height)
        if height < 0.0:
            raise ValueError(f"{owner}.height must be >= 0, got {self.height!r}")
        object.__setattr__(self, "height", height)
        object.__setattr__(self, "climb_rate", _check_finite(owner, "climb_rate", self.climb_rate))
        if self.yaw is not None:
            object.__setattr__(self, "yaw", _check_finite(owner, "yaw", self.yaw))
        object.__setattr__(self, "yaw_rate", _check_finite(owner, "yaw_rate", self.yaw_rate))
        object.__setattr__(self, "armed", bool(self.armed))


class QuadrotorModel:
    """Discrete-time quadrotor model; see the module docstring for the dynamics."""

    def __init__(self, params: QuadrotorParams | None = None) -> None:
        self.params = params if params is not None else QuadrotorParams()
        p = self.params
        tau = p.velocity_time_constant
        horizontal = control.c2d(control.ss([[-1.0 / tau]], [[1.0 / tau]], [[1.0]], [[0.0]]), p.dt)
        self._vel_decay = float(horizontal.A[0, 0])
        self._vel_gain = float(horizontal.B[0, 0])
        self._tilt_gain = 1.0 - math.exp(-p.dt / p.attitude_time_constant)

        tau_z = p.vertical_time_constant
        vertical = control.c2d(
            control.ss(
                [[0.0, 1.0], [0.0, -1.0 / tau_z]],
                [[0.0], [1.0 / tau_z]],
                np.eye(2),
                np.zeros((2, 1)),
            ),
            p.dt,
        )
        self._vert_a = np.asarray(vertical.A, dtype=np.float64)
        self._vert_b = np.asarray(vertical.B, dtype=np.float64).reshape(2)
        gain, _, _ = control.dlqr(
            self._vert_a,
            self._vert_b.reshape(2, 1),
            np.diag([p.altitude_error_weight, p.climb_rate_weight]),
            np.array([[p.climb_command_weight]]),
        )
        self._altitude_gain = np.asarray(gain, dtype=np.float64).reshape(2)
        self._altitude_gain.setflags(write=False)

    @property
    def altitude_gain(self) -> np.ndarray:
        """State-feedback gain ``K`` of the altitude hold: ``u = -K @ [h - h_ref, dh/dt]``."""
        return self._altitude_gain

    @property
    def velocity_pole(self) -> float:
        """Discrete pole ``exp(-dt / tau)`` of the horizontal velocity lag."""
        return self._vel_decay

    def step(self, state: QuadrotorState, command: QuadrotorCommand) -> QuadrotorState:
        """Advance ``state`` by one step of ``params.dt`` under ``command``."""
        p = self.params
        if state.landed:
            wants_up = command.armed and (
                (command.vertical_mode is VerticalMode.ALTITUDE and command.height > 0.0)
                or (command.vertical_mode is VerticalMode.CLIMB_RATE and command.climb_rate > 0.0)
            )
            if not wants_up:
                return QuadrotorState(
                    position_ned=np.array([state.position_ned[0], state.position_ned[1], 0.0]),
                    velocity_ned=np.zeros(3),
                    yaw=state.yaw,
                    landed=True,
                )
        if not command.armed:
            return self._free_fall(state)

        if command.acceleration_ne is not None:
            velocity_h = self._tilted_velocity(state, command.acceleration_ne)
        else:
            velocity_h = self._horizontal_velocity(state.velocity_ned[:2], command.velocity_ne)
        height, climb = self._vertical(state, command)
        position_h = state.position_ned[:2] + 0.5 * (state.velocity_ned[:2] + velocity_h) * p.dt
        yaw_rate = self._yaw_rate(state.yaw, command)
        yaw = wrap_angle(state.yaw + yaw_rate * p.dt)

        velocity = np.array([velocity_h[0], velocity_h[1], -climb])
        acceleration = (velocity - state.velocity_ned) / p.dt
        if height <= p.touchdown_height and climb <= 0.0:
            return QuadrotorState(
                position_ned=np.array([position_h[0], position_h[1], 0.0]),
                velocity_ned=np.zeros(3),
                yaw=yaw,
                landed=True,
            )
        return QuadrotorState(
            position_ned=np.array([position_h[0], position_h[1], -height]),
            velocity_ned=velocity,
            acceleration_ned=acceleration,
            yaw=yaw,
            yaw_rate=yaw_rate,
            landed=False,
        )

    def _horizontal_velocity(
        self, velocity: np.ndarray, command: tuple[float, float]
    ) -> np.ndarray:
        p = self.params
        target = np.array(command, dtype=np.float64)
        speed = float(np.hypot(target[0], target[1]))
        if speed > p.max_horizontal_speed:
            target *= p.max_horizontal_speed / speed
        unconstrained = self._vel_decay * velocity + self._vel_gain * target
        change = unconstrained - velocity
        max_change = p.max_horizontal_accel * p.dt
        change_norm = float(np.hypot(change[0], change[1]))
        if change_norm > max_change:
            change *= max_change / change_norm
        return velocity + change

    def _tilted_velocity(self, state: QuadrotorState, command: tuple[float, float]) -> np.ndarray:
        """The attitude loop: acceleration toward the commanded one (tilt clipped), integrated."""
        p = self.params
        target = np.array(command, dtype=np.float64)
        limit = p.gravity * math.tan(p.max_tilt)
        norm = float(np.hypot(target[0], target[1]))
        if norm > limit:
            target *= limit / norm
        accel = state.acceleration_ned[:2] + self._tilt_gain * (target - state.acceleration_ned[:2])
        velocity = state.velocity_ned[:2] + accel * p.dt
        speed = float(np.hypot(velocity[0], velocity[1]))
        if speed > p.max_horizontal_speed:
            velocity *= p.max_horizontal_speed / speed
        return velocity

    def _vertical(self, state: QuadrotorState, command: QuadrotorCommand) -> tuple[float, float]:
        p = self.params
        height, climb = state.height, state.climb_rate
        if command.vertical_mode is VerticalMode.ALTITUDE:
            error = np.array([height - command.height, climb])
            climb_command = -float(self._altitude_gain @ error)
        elif command.vertical_mode is VerticalMode.CLIMB_RATE:
            climb_command = command.climb_rate
        else:
            climb_command = -p.land_descent_rate
        climb_command = min(max(climb_command, -p.max_descent_rate), p.max_climb_rate)
        vertical = self._vert_a @ np.array([height, climb]) + self._vert_b * climb_command
        return float(vertical[0]), float(vertical[1])

    def _yaw_rate(self, yaw: float, command: QuadrotorCommand) -> float:
        p = self.params
        if command.yaw is not None:
            rate = wrap_angle(command.yaw - yaw) / p.yaw_time_constant + command.yaw_rate
        else:
            rate = command.yaw_rate
        return min(max(rate, -p.max_yaw_rate), p.max_yaw_rate)

    def _free_fall(self, state: QuadrotorState) -> QuadrotorState:
        p = self.params
        velocity = state.velocity_ned.copy()
        velocity[2] += p.gravity * p.dt
        position = state.position_ned + 0.5 * (state.velocity_ned + velocity) * p.dt
        if position[2] >= 0.0:
            return QuadrotorState(
                position_ned=np.array([position[0], position[1], 0.0]),
                velocity_ned=np.zeros(3),
                yaw=state.yaw,
                landed=True,
            )
        return QuadrotorState(
            position_ned=position,
            velocity_ned=velocity,
            acceleration_ned=np.array([0.0, 0.0, p.gravity]),
            yaw=state.yaw,
            landed=False,
        )
