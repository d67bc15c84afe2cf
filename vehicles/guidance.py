"""Guidance: what an autopilot's position controller makes of a target, one model step at a time.

A target is what the GCS (SET_POSITION_TARGET_*, SET_ATTITUDE_TARGET), a mission item,
RTL, DO_REPOSITION or DO_ORBIT asks for.  :func:`command_for` turns it, with the current
state, into a :class:`~vehicles.quadrotor.QuadrotorCommand` for the next step:

* :class:`Trajectory` is PX4's ``trajectory_setpoint``: position, velocity and
  acceleration per NED axis, NaN where an axis is not controlled (ArduPilot's
  ``ModeGuided`` targets are the same with whole groups set).  Horizontally a
  position is flown by a proportional loop (gain ``position_gain``, ArduPilot's
  PSC_NE_POS_P / PX4's MPC_XY_P are both about 1) plus the velocity as a feed-forward,
  the speed capped at ``Limits.speed`` and, near the target, at the speed from which
  ``Limits.accel`` still stops the vehicle there; a velocity alone is flown as it is; an
  acceleration alone is integrated into a velocity target (:class:`Guidance` keeps
  it).  Vertically a position is an altitude hold, a velocity a climb rate, an
  acceleration integrated likewise; nothing holds the altitude.
* :class:`AttitudeTarget` is SET_ATTITUDE_TARGET: a lean angle becomes the horizontal
  acceleration of that tilt (the quadrotor model's attitude loop), yaw an angle or a
  rate, and the thrust a climb rate (ArduPilot's mapping) or an acceleration (PX4's
  normalised thrust against the hover thrust).
* :class:`Orbit` is DO_ORBIT: a circle at a signed tangential speed (positive
  clockwise seen from above), with the radius held by a proportional correction.

Yaw: an angle, a rate, ``hold`` (keep the heading) or ``travel`` (turn to the horizontal
direction of motion while farther than ``FACE_TRAVEL_MIN_DISTANCE``, what missions and
goto do: ArduPilot WP_YAW_BEHAVIOR 2, PX4 MPC_YAW_MODE 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vehicles.quadrotor import QuadrotorCommand, QuadrotorState, VerticalMode, wrap_angle

__all__ = [
    "AttitudeTarget",
    "FACE_TRAVEL_MIN_DISTANCE",
    "Guidance",
    "Limits",
    "NAN3",
    "Orbit",
    "Target",
    "Trajectory",
    "command_for",
]

NAN = math.nan
NAN3 = (NAN, NAN, NAN)
FACE_TRAVEL_MIN_DISTANCE = 2.0
"""m: closer than this to a position target the heading is no longer turned to it."""


def _finite(values: tuple[float, ...]) -> bool:
    return any(math.isfinite(v) for v in values)


@dataclass(frozen=True)
class Trajectory:
    """Position (m), velocity (m/s), acceleration (m/s^2) targets in local NED, NaN where
    unused; ``yaw`` (rad) or ``yaw_rate`` (rad/s), NaN where unused; ``yaw_mode`` ``"set"``
    (use yaw / yaw_rate, hold when both are NaN) or ``"travel"``; ``time`` the simulation
    time it was received or made; ``speed`` a horizontal speed cap (m/s) of its own."""

    position: tuple[float, float, float] = NAN3
    velocity: tuple[float, float, float] = NAN3
    acceleration: tuple[float, float, float] = NAN3
    yaw: float = NAN
    yaw_rate: float = NAN
    time: float = 0.0
    yaw_mode: str = "set"
    speed: float | None = None

    @property
    def has_position(self) -> bool:
        return _finite(self.position)

    @property
    def has_velocity(self) -> bool:
        return _finite(self.velocity)

    @property
    def has_acceleration(self) -> bool:
        return _finite(self.acceleration)

    @property
    def empty(self) -> bool:
        """Nothing to fly (PX4 publishes no offboard signal for it)."""
        return not (self.has_position or self.has_velocity or self.has_acceleration)


@dataclass(frozen=True)
class AttitudeTarget:
    """Roll, pitch, yaw (rad; NaN: from the rates), body rates (rad/s; NaN: unused), and
    either ``climb_rate`` (m/s, ArduPilot) or ``thrust`` (0..1, PX4) for the vertical."""

    roll: float = NAN
    pitch: float = NAN
    yaw: float = NAN
    roll_rate: float = NAN
    pitch_rate: float = NAN
    yaw_rate: float = NAN
    climb_rate: float | None = None
    thrust: float | None = None
    time: float = 0.0


@dataclass(frozen=True)
class Orbit:
    """A circle about ``center`` (north, east, m), ``radius`` (m), tangential ``velocity``
    (m/s, positive clockwise), ``height`` (m above home), ``yaw_behaviour`` (ORBIT_YAW_*:
    0 front to centre, 1 hold the initial heading, 2 uncontrolled, 3 front tangent)."""

    center: tuple[float, float]
    radius: float
    velocity: float
    height: float
    yaw_behaviour: int = 0
    initial_yaw: float = 0.0


Target = Trajectory | AttitudeTarget | Orbit


@dataclass(frozen=True)
class Limits:
    """Horizontal speed (m/s) and deceleration (m/s^2) of position flight; gains; PX4's
    hover thrust (for SET_ATTITUDE_TARGET thrust); the climb rates of ArduPilot's thrust
    mapping."""

    speed: float = 5.0
    accel: float = 2.0
    position_gain: float = 1.0
    radius_gain: float = 1.0
    hover_thrust: float = 0.5
    gravity: float = 9.80665


class Guidance:
    """The integrators acceleration targets need (one per vehicle; :meth:`reset` on a new
    kind of target)."""

    def __init__(self) -> None:
        self._velocity: list[float] | None = None
        self._climb: float | None = None

    def reset(self) -> None:
        self._velocity = None
        self._climb = None

    def integrated_velocity(
        self, state: QuadrotorState, acceleration: tuple[float, float], dt: float
    ) -> tuple[float, float]:
        if self._velocity is None:
            self._velocity = [float(state.velocity_ned[0]), float(state.velocity_ned[1])]
        self._velocity[0] += acceleration[0] * dt
        self._velocity[1] += acceleration[1] * dt
        return self._velocity[0], self._velocity[1]

    def integrated_climb(self, state: QuadrotorState, up_accel: float, dt: float) -> float:
        if self._climb is None:
            self._climb = state.climb_rate
        self._climb += up_accel * dt
        return self._climb


def _or(value: float, default: float) -> float:
    return value if math.isfinite(value) else default


def _horizontal(
    target: Trajectory, state: QuadrotorState, limits: Limits, guidance: Guidance, dt: float
) -> tuple[float, float]:
    p = state.position_ned
    feed = (_or(target.velocity[0], 0.0), _or(target.velocity[1], 0.0))
    if _finite(target.position[:2]):
        error_n = _or(target.position[0], float(p[0])) - float(p[0])
        error_e = _or(target.position[1], float(p[1])) - float(p[1])
        distance = math.hypot(error_n, error_e)
        cap = target.speed if target.speed is not None else limits.speed
        speed = min(cap, limits.position_gain * distance, math.sqrt(2.0 * limits.accel * distance))
        if distance > 1e-9:
            return feed[0] + speed * error_n / distance, feed[1] + speed * error_e / distance
        return feed
    if _finite(target.velocity[:2]):
        return feed
    if _finite(target.acceleration[:2]):
        accel = (_or(target.acceleration[0], 0.0), _or(target.acceleration[1], 0.0))
        return guidance.integrated_velocity(state, accel, dt)
    return (0.0, 0.0)


def _vertical(
    target: Trajectory, state: QuadrotorState, hold_height: float, guidance: Guidance, dt: float
) -> dict:
    if math.isfinite(target.position[2]):
        return {"height": max(0.0, -target.position[2])}
    if math.isfinite(target.velocity[2]):
        if target.velocity[2] == 0.0:
            return {"height": hold_height}
        return {"vertical_mode": VerticalMode.CLIMB_RATE, "climb_rate": -target.velocity[2]}
    if math.isfinite(target.acceleration[2]):
        climb = guidance.integrated_climb(state, -target.acceleration[2], dt)
        return {"vertical_mode": VerticalMode.CLIMB_RATE, "climb_rate": climb}
    return {"height": hold_height}


def _yaw(target: Trajectory, state: QuadrotorState) -> dict:
    if target.yaw_mode == "travel" and _finite(target.position[:2]):
        error_n = _or(target.position[0], 0.0) - float(state.position_ned[0])
        error_e = _or(target.position[1], 0.0) - float(state.position_ned[1])
        if math.hypot(error_n, error_e) > FACE_TRAVEL_MIN_DISTANCE:
            return {"yaw": math.atan2(error_e, error_n)}
        return {"yaw": None, "yaw_rate": 0.0}
    if math.isfinite(target.yaw):
        return {"yaw": wrap_angle(target.yaw)}
    return {"yaw": None, "yaw_rate": _or(target.yaw_rate, 0.0)}


def _attitude_command(
    target: AttitudeTarget, state: QuadrotorState, limits: Limits, guidance: Guidance, dt: float
) -> QuadrotorCommand:
    roll, pitch = _or(target.roll, 0.0), _or(target.pitch, 0.0)
    g = limits.gravity
    forward, right = -g * math.tan(pitch), g * math.tan(roll) / math.cos(pitch)
    c, s = math.cos(state.yaw), math.sin(state.yaw)
    acceleration = (c * forward - s * right, s * forward + c * right)
    if math.isfinite(target.yaw):
        yaw: dict = {"yaw": wrap_angle(target.yaw)}
    else:
        yaw = {"yaw": None, "yaw_rate": _or(target.yaw_rate, 0.0)}
    if target.thrust is not None:  # PX4: collective thrust against the hover thrust
        tilt = math.cos(roll) * math.cos(pitch)
        up = g * (target.thrust * tilt / limits.hover_thrust - 1.0)
        climb = guidance.integrated_climb(state, up, dt)
    else:
        climb = target.climb_rate or 0.0
    return QuadrotorCommand(
        acceleration_ne=acceleration,
        vertical_mode=VerticalMode.CLIMB_RATE,
        climb_rate=climb,
        **yaw,
    )


def _orbit_command(target: Orbit, state: QuadrotorState, limits: Limits) -> QuadrotorCommand:
    rel_n = float(state.position_ned[0]) - target.center[0]
    rel_e = float(state.position_ned[1]) - target.center[1]
    distance = math.hypot(rel_n, rel_e)
    if distance < 1e-6:
        rel_n, rel_e, distance = 1.0, 0.0, 1.0
    out_n, out_e = rel_n / distance, rel_e / distance
    # Clockwise seen from above (NED): the tangent is the outward normal turned right.
    tan_n, tan_e = -out_e, out_n
    radial = limits.radius_gain * (target.radius - distance)
    velocity = (
        target.velocity * tan_n + radial * out_n,
        target.velocity * tan_e + radial * out_e,
    )
    turn = target.velocity / max(target.radius, 1e-6)  # rad/s about the centre, clockwise
    if target.yaw_behaviour == 0:
        yaw: dict = {"yaw": math.atan2(-out_e, -out_n), "yaw_rate": turn}
    elif target.yaw_behaviour == 1:
        yaw = {"yaw": target.initial_yaw}
    elif target.yaw_behaviour == 3:
        sign = 1.0 if target.velocity >= 0 else -1.0
        yaw = {"yaw": math.atan2(sign * tan_e, sign * tan_n), "yaw_rate": turn}
    else:
        yaw = {"yaw": None, "yaw_rate": 0.0}
    return QuadrotorCommand(velocity_ne=velocity, height=max(0.0, target.height), **yaw)


def command_for(
    target: Target,
    state: QuadrotorState,
    hold_height: float,
    limits: Limits,
    guidance: Guidance,
    dt: float,
) -> QuadrotorCommand:
    """The model command that flies ``target`` from ``state`` for one step of ``dt``
    (``hold_height``: the altitude held when the target leaves the vertical free)."""
    if isinstance(target, AttitudeTarget):
        return _attitude_command(target, state, limits, guidance, dt)
    if isinstance(target, Orbit):
        return _orbit_command(target, state, limits)
    velocity = _horizontal(target, state, limits, guidance, dt)
    return QuadrotorCommand(
        velocity_ne=velocity,
        **_vertical(target, state, hold_height, guidance, dt),
        **_yaw(target, state),
    )
