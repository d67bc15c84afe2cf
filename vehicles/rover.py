"""Skid-steer (differential-drive) rover model for the MAVLink rover emulator.

The rover is a unicycle in a local NED frame (north, east, metres; yaw in radians,
clockwise from north seen from above, wrapped to ``(-pi, pi]``) driven by two wheels
``base_length`` apart.  A command is a forward speed ``v`` (m/s) and a yaw rate (rad/s,
NED: positive turns right).  Each control step:

* the command becomes wheel speeds (rad/s), ``left = (v + L r_yaw / 2) / r`` and
  ``right = (v - L r_yaw / 2) / r`` (NED yaw rate positive = right turn, so the left
  wheel runs faster); if either exceeds ``max_wheel_speed`` both are scaled by the
  same factor, which keeps the commanded curvature (the path) and slows down along it;
* each wheel speed then moves toward its target by at most ``max_wheel_accel * dt``
  (motor and traction limits);
* the pose is integrated exactly over the step for the wheel speeds held constant
  (an arc, or a straight line when the wheels turn alike).

A ground vehicle does not fly: the model has no height, and the emulator reports it
on the ground.  Everything here is pure and deterministic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vehicles.quadrotor import wrap_angle

__all__ = ["RoverCommand", "RoverModel", "RoverParams", "RoverState"]


def _positive(owner: str, name: str, value: float) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name} must be a number, got {value!r}") from None
    if not math.isfinite(number) or number <= 0.0:
        raise ValueError(f"{owner}.{name} must be a finite number > 0, got {value!r}")
    return number


@dataclass(frozen=True)
class RoverParams:
    """Geometry and limits of the rover (SI units; defaults: a GRITSbot-sized robot).

    ``max_wheel_speed`` defaults to the Robotarium's 0.2 m/s on a 16 mm wheel
    (12.5 rad/s); ``max_wheel_accel`` to 125 rad/s^2 (2 m/s^2 at the rim: from rest to
    full speed in 0.1 s).
    """

    dt: float = 0.01
    """Integration step (s)."""
    wheel_radius: float = 0.016
    base_length: float = 0.105
    """Distance between the wheels (m)."""
    max_wheel_speed: float = 12.5
    """Largest wheel speed (rad/s), either direction."""
    max_wheel_accel: float = 125.0
    """Largest change of a wheel's speed per second (rad/s^2)."""
    heading_gain: float = 4.0
    """Yaw rate per radian of heading error when a heading is commanded (1/s)."""

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for name in (
            "dt",
            "wheel_radius",
            "base_length",
            "max_wheel_speed",
            "max_wheel_accel",
            "heading_gain",
        ):
            object.__setattr__(self, name, _positive(owner, name, getattr(self, name)))
        if self.dt > 0.1:
            raise ValueError(f"{owner}.dt must be <= 0.1 s, got {self.dt!r}")

    @property
    def max_speed(self) -> float:
        """Largest forward speed, both wheels at ``max_wheel_speed`` (m/s)."""
        return self.max_wheel_speed * self.wheel_radius

    @property
    def max_yaw_rate(self) -> float:
        """Largest turn rate on the spot, the wheels at opposite full speed (rad/s)."""
        return 2.0 * self.max_speed / self.base_length

    def wheel_speeds(self, speed: float, yaw_rate: float) -> tuple[float, float]:
        """``(left, right)`` wheel speeds (rad/s) of a forward speed and NED yaw rate."""
        half = 0.5 * self.base_length * yaw_rate
        return (speed + half) / self.wheel_radius, (speed - half) / self.wheel_radius

    def body_rates(self, left: float, right: float) -> tuple[float, float]:
        """``(speed, yaw_rate)`` of wheel speeds (the inverse of :meth:`wheel_speeds`)."""
        r = self.wheel_radius
        return 0.5 * r * (left + right), r * (left - right) / self.base_length


@dataclass(frozen=True)
class RoverCommand:
    """Forward speed (m/s) and, either, a NED yaw rate (rad/s) or a heading to steer to
    (rad, ``None``: follow ``yaw_rate``)."""

    speed: float = 0.0
    yaw_rate: float = 0.0
    heading: float | None = None

    def __post_init__(self) -> None:
        values = (self.speed, self.yaw_rate) + (() if self.heading is None else (self.heading,))
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"RoverCommand fields must be finite, got {self!r}")


@dataclass(frozen=True)
class RoverState:
    """Pose and wheel speeds.  Offers what the telemetry builders read from a vehicle
    state (``position_ned``, ``velocity_ned``, ``yaw``, ``yaw_rate``, ``height``,
    ``climb_rate``, ``landed``, :meth:`attitude`)."""

    north: float = 0.0
    east: float = 0.0
    yaw: float = 0.0
    left: float = 0.0
    """Left wheel speed (rad/s)."""
    right: float = 0.0
    speed: float = 0.0
    """Forward speed (m/s), from the wheel speeds."""
    yaw_rate: float = 0.0
    """NED yaw rate (rad/s), from the wheel speeds."""

    landed = True
    height = 0.0
    climb_rate = 0.0

    def __post_init__(self) -> None:
        for name in ("north", "east", "yaw", "left", "right", "speed", "yaw_rate"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"RoverState.{name} must be finite, got {getattr(self, name)!r}")
        object.__setattr__(self, "yaw", wrap_angle(self.yaw))

    @property
    def position_ned(self) -> np.ndarray:
        return np.array([self.north, self.east, 0.0])

    @property
    def velocity_ned(self) -> np.ndarray:
        return np.array([self.speed * math.cos(self.yaw), self.speed * math.sin(self.yaw), 0.0])

    def attitude(self, gravity: float = 9.80665) -> tuple[float, float, float]:
        """Roll, pitch, yaw (rad): level ground."""
        return 0.0, 0.0, self.yaw


class RoverModel:
    """Integrates :class:`RoverState` under :class:`RoverCommand` (see the module docstring)."""

    def __init__(self, params: RoverParams | None = None) -> None:
        self.params = params or RoverParams()

    def target_wheels(self, state: RoverState, command: RoverCommand) -> tuple[float, float]:
        """The wheel speeds the command asks for, scaled into ``max_wheel_speed``."""
        p = self.params
        yaw_rate = command.yaw_rate
        if command.heading is not None:
            error = wrap_angle(command.heading - state.yaw)
            yaw_rate = max(-p.max_yaw_rate, min(p.max_yaw_rate, p.heading_gain * error))
        left, right = p.wheel_speeds(command.speed, yaw_rate)
        largest = max(abs(left), abs(right))
        if largest > p.max_wheel_speed:
            scale = p.max_wheel_speed / largest
            left, right = left * scale, right * scale
        return left, right

    def step(self, state: RoverState, command: RoverCommand) -> RoverState:
        """The state one ``dt`` later."""
        p = self.params
        step = p.max_wheel_accel * p.dt
        want_left, want_right = self.target_wheels(state, command)
        left = state.left + max(-step, min(step, want_left - state.left))
        right = state.right + max(-step, min(step, want_right - state.right))
        speed, yaw_rate = p.body_rates(left, right)
        turn = yaw_rate * p.dt
        if abs(turn) < 1e-9:  # straight (the arc's limit), exact to O(turn^2)
            distance = speed * p.dt
            heading = state.yaw + 0.5 * turn
            north = state.north + distance * math.cos(heading)
            east = state.east + distance * math.sin(heading)
        else:
            radius = speed / yaw_rate
            yaw1 = state.yaw + turn
            north = state.north + radius * (math.sin(yaw1) - math.sin(state.yaw))
            east = state.east - radius * (math.cos(yaw1) - math.cos(state.yaw))
        return RoverState(north, east, state.yaw + turn, left, right, speed, yaw_rate)
