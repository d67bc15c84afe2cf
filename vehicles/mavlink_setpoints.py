"""Decoding of SET_POSITION_TARGET_LOCAL_NED into velocity setpoints.

Only velocity targets are flown by the emulator: the position bits of
``type_mask`` must all be set (ignored), the velocity bits all clear (used) and
the acceleration bits all set (ignored).  Yaw comes from ``yaw`` when its ignore
bit is clear, else from ``yaw_rate`` when that bit is clear, else the heading is
held.  Fields that the mask ignores may hold anything, including NaN; a NaN or
infinity in a used field rejects the setpoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicles.flight_modes import Autopilot

__all__ = [
    "ROVER_VELOCITY_YAW_RATE_MASK",
    "RoverSetpoint",
    "VelocitySetpoint",
    "parse_rover_setpoint",
    "parse_velocity_setpoint",
    "rover_ignores_acceleration",
    "supported_frames",
]

_MASK_POSITION = 0b111
_MASK_VELOCITY = 0b111 << 3
_MASK_ACCEL = 0b111 << 6
_MASK_YAW = mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE
_MASK_YAW_RATE = mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
_BODY_FRAMES = frozenset({mavlink2.MAV_FRAME_BODY_NED, mavlink2.MAV_FRAME_BODY_OFFSET_NED})


@dataclass(frozen=True)
class VelocitySetpoint:
    """A decoded velocity target in the local NED frame.

    ``climb_rate`` is positive up (``-vz``); ``yaw`` (rad) is ``None`` when the
    heading is to be held or turned at ``yaw_rate`` (rad/s); ``time`` is the
    simulation time of reception.
    """

    velocity_ne: tuple[float, float]
    climb_rate: float
    yaw: float | None
    yaw_rate: float
    time: float


def supported_frames(autopilot: Autopilot) -> frozenset[int]:
    """``MAV_FRAME`` values accepted for velocity setpoints by a flavour."""
    frames = {mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_BODY_NED}
    if autopilot is Autopilot.ARDUPILOT:
        frames |= {mavlink2.MAV_FRAME_LOCAL_OFFSET_NED, mavlink2.MAV_FRAME_BODY_OFFSET_NED}
    return frozenset(frames)


def parse_velocity_setpoint(
    message: mavlink2.MAVLink_message, autopilot: Autopilot, current_yaw: float, now: float
) -> VelocitySetpoint | None:
    """Decode a SET_POSITION_TARGET_LOCAL_NED, or ``None`` if it is not a usable
    velocity target.  Body frames are rotated into NED by ``current_yaw``."""
    mask = message.type_mask
    if (
        mask & _MASK_POSITION != _MASK_POSITION
        or mask & _MASK_VELOCITY
        or mask & _MASK_ACCEL != _MASK_ACCEL
    ):
        return None
    frame = message.coordinate_frame
    if frame not in supported_frames(autopilot):
        return None
    vx, vy, vz = message.vx, message.vy, message.vz
    if not all(math.isfinite(v) for v in (vx, vy, vz)):
        return None
    if frame in _BODY_FRAMES:
        cos_yaw, sin_yaw = math.cos(current_yaw), math.sin(current_yaw)
        vx, vy = cos_yaw * vx - sin_yaw * vy, sin_yaw * vx + cos_yaw * vy
    yaw: float | None = None
    yaw_rate = 0.0
    if not mask & _MASK_YAW:
        if not math.isfinite(message.yaw):
            return None
        yaw = float(message.yaw)
    elif not mask & _MASK_YAW_RATE:
        if not math.isfinite(message.yaw_rate):
            return None
        yaw_rate = float(message.yaw_rate)
    return VelocitySetpoint((float(vx), float(vy)), -float(vz), yaw, yaw_rate, now)


# ArduPilot Rover reads only the x and y bits of each group (Rover/defines.h): a bit set
# ignores the field; the yaw and yaw-rate bits are 10 and 11 as everywhere.
_ROVER_POSITION = 0b11
_ROVER_VELOCITY = 0b11 << 3
_ROVER_ACCEL = 0b11 << 6
_ROVER_FRAMES = frozenset(
    {
        mavlink2.MAV_FRAME_LOCAL_NED,
        mavlink2.MAV_FRAME_LOCAL_OFFSET_NED,
        mavlink2.MAV_FRAME_BODY_NED,
        mavlink2.MAV_FRAME_BODY_OFFSET_NED,
    }
)

ROVER_VELOCITY_YAW_RATE_MASK = 0b0101_1110_0111
"""``type_mask`` for forward speed plus turn rate (0x05E7): position, z, acceleration and
yaw ignored; velocity and yaw rate used (ArduPilot's Rover guided-mode commands)."""


@dataclass(frozen=True)
class RoverSetpoint:
    """A Rover GUIDED target: signed forward ``speed`` (m/s) and either a NED ``yaw_rate``
    (rad/s, positive turns right) or a ``heading`` (rad, from north) to steer to."""

    speed: float
    yaw_rate: float
    heading: float | None
    time: float


def rover_ignores_acceleration(message: mavlink2.MAVLink_message) -> bool:
    """Whether a SET_POSITION_TARGET_LOCAL_NED leaves the acceleration out, as Rover requires
    (it refuses the message otherwise)."""
    return message.type_mask & _ROVER_ACCEL != 0


def parse_rover_setpoint(
    message: mavlink2.MAVLink_message, current_yaw: float, max_speed: float, now: float
) -> RoverSetpoint | None:
    """Decode a SET_POSITION_TARGET_LOCAL_NED the way ArduPilot Rover's GUIDED mode does,
    or ``None`` when it asks for nothing the emulator drives (positions, bad frames, NaN
    in a used field, nothing used).

    The velocity's length, capped at ``max_speed`` (Rover's WP_SPEED), is the speed; its
    direction is the heading (rotated by the current yaw in the body frames).  With a yaw
    or yaw rate as well, the speed is signed by ``vx`` (reversing) and the turn comes from
    the yaw or yaw rate; with neither, the rover steers to the velocity's direction.  A
    yaw or yaw rate alone turns on the spot.
    """
    mask = message.type_mask
    frame = message.coordinate_frame
    if frame not in _ROVER_FRAMES or not mask & _ROVER_POSITION:
        return None  # position targets are not emulated
    use_velocity = not mask & _ROVER_VELOCITY
    use_yaw = not mask & _MASK_YAW
    use_rate = not mask & _MASK_YAW_RATE
    used = [message.vx, message.vy] if use_velocity else []
    used += [message.yaw] if use_yaw else []
    used += [message.yaw_rate] if use_rate else []
    if not used or (use_yaw and use_rate) or not all(math.isfinite(v) for v in used):
        return None  # Rover acts on none of these (both yaw and yaw rate: no case matches)
    body = frame in _BODY_FRAMES
    speed, heading = 0.0, None
    if use_velocity:
        speed = min(math.hypot(message.vx, message.vy), max_speed)
        heading = math.atan2(message.vy, message.vx) + (current_yaw if body else 0.0)
        if (use_yaw or use_rate) and message.vx < 0.0:
            speed = -speed
    if use_yaw:
        heading = float(message.yaw) + (current_yaw if body else 0.0)
    if use_rate and not use_yaw:
        return RoverSetpoint(speed, float(message.yaw_rate), None, now)
    return RoverSetpoint(speed, 0.0, heading, now)
