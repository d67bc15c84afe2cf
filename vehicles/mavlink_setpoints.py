"""Decoding of SET_POSITION_TARGET_LOCAL_NED, SET_POSITION_TARGET_GLOBAL_INT and
SET_ATTITUDE_TARGET into guidance targets, the way each firmware reads them.

ArduPilot Copter (``GCS_MAVLINK_Copter::handle_message_set_position_target_local_ned``,
``..._global_int`` and ``handle_message_set_attitude_target`` in
``ArduCopter/GCS_Mavlink.cpp``) reads the type mask by groups: a group is ignored when any
of its bits is set.  The combinations it flies are position (+ velocity + acceleration as
feed-forward), velocity (+ acceleration), acceleration alone, position alone; anything
else, an unsupported frame, a velocity that is NaN or above 1000 m/s, a force
(FORCE_SET with the acceleration used) stops the vehicle where it is
(``ModeGuided::init(true)``).  Positions in LOCAL_OFFSET_NED and the body frames are
offsets from where the vehicle is; the body frames rotate x/y (and make the yaw
relative) by the current heading.

PX4 (``MavlinkReceiver::handle_message_set_position_target_local_ned`` and friends in
``src/modules/mavlink/mavlink_receiver.cpp``) reads the mask per axis, fills ignored axes
with NaN (``trajectory_setpoint``) and counts any finite position, velocity or
acceleration, or any attitude or body-rate target, as an offboard setpoint: the proof of
life COM_OF_LOSS_T measures.  LOCAL_NED and BODY_NED (velocity and acceleration rotated
by the heading; a body-frame position is not supported) only; other frames, and a force,
are refused with a STATUSTEXT.

Rover: :func:`parse_rover_setpoint` (``Rover/GCS_Mavlink.cpp``, ``Rover/mode_guided.cpp``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicles.flight_modes import Autopilot
from vehicles.geo import HomeLocation
from vehicles.guidance import NAN3, AttitudeTarget, Target, Trajectory
from vehicles.quadrotor import wrap_angle

__all__ = [
    "Decoded",
    "ROVER_VELOCITY_YAW_RATE_MASK",
    "RoverSetpoint",
    "SetpointContext",
    "decode_attitude_target",
    "decode_global_int",
    "decode_local_ned",
    "global_altitude_down",
    "parse_rover_setpoint",
    "rover_ignores_acceleration",
    "rover_position_target",
]

NAN = math.nan
_POSITION = 0b111
_VELOCITY = 0b111 << 3
_ACCEL = 0b111 << 6
_FORCE = mavlink2.POSITION_TARGET_TYPEMASK_FORCE_SET
_MASK_YAW = mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE
_MASK_YAW_RATE = mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
_BODY_FRAMES = frozenset({mavlink2.MAV_FRAME_BODY_NED, mavlink2.MAV_FRAME_BODY_OFFSET_NED})
_OFFSET_FRAMES = _BODY_FRAMES | {mavlink2.MAV_FRAME_LOCAL_OFFSET_NED}
_ARDUPILOT_LOCAL_FRAMES = _OFFSET_FRAMES | {mavlink2.MAV_FRAME_LOCAL_NED}
_AMSL_FRAMES = frozenset({mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_FRAME_GLOBAL_INT})
_RELATIVE_FRAMES = frozenset(
    {mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
)
_TERRAIN_FRAMES = frozenset(
    {mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT, mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
)
_PX4_GLOBAL_FRAMES = frozenset(
    {
        mavlink2.MAV_FRAME_GLOBAL_INT,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)
_ATT_RATES = (
    mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE,
    mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE,
    mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
)
_ATT_THROTTLE = mavlink2.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
_ATT_ATTITUDE = mavlink2.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE


@dataclass(frozen=True)
class SetpointContext:
    """What decoding needs from the vehicle: flavour, position (local NED, m), heading
    (rad), home, the climb and descent speeds of ArduPilot's thrust mapping (m/s), and
    the simulation time of reception."""

    autopilot: Autopilot
    position: tuple[float, float, float]
    yaw: float
    home: HomeLocation
    time: float
    speed_up: float = 2.5
    speed_down: float = 1.5


@dataclass(frozen=True)
class Decoded:
    """The outcome: a ``target`` to fly; or ``stop`` (ArduPilot: hold where it is); or
    neither (ignored).  ``text``: a STATUSTEXT the firmware sends about it."""

    target: Target | None = None
    stop: bool = False
    text: str | None = None


_STOP = Decoded(stop=True)
_IGNORED = Decoded()


def _rotate(ctx: SetpointContext, x: float, y: float) -> tuple[float, float]:
    c, s = math.cos(ctx.yaw), math.sin(ctx.yaw)
    return c * x - s * y, s * x + c * y


def _yaw_fields(message: mavlink2.MAVLink_message) -> tuple[float, float]:
    mask = message.type_mask
    yaw = NAN if mask & _MASK_YAW else float(message.yaw)
    rate = NAN if mask & _MASK_YAW_RATE else float(message.yaw_rate)
    return yaw, rate


def _sane(values: tuple[float, ...]) -> bool:
    """ArduPilot's ``sane_vel_or_acc_vector``, and finite for positions."""
    return all(math.isfinite(v) and abs(v) <= 1000.0 for v in values)


def _ardupilot_combination(
    ctx: SetpointContext,
    position: tuple[float, float, float] | None,
    velocity: tuple[float, float, float] | None,
    accel: tuple[float, float, float] | None,
    yaw: float,
    yaw_rate: float,
    accel_with_position: bool,
) -> Decoded:
    """ArduPilot's four accepted combinations; anything else stops."""
    if (
        yaw == yaw
        and not math.isfinite(yaw)
        or yaw_rate == yaw_rate
        and not math.isfinite(yaw_rate)
    ):
        return _STOP
    if position is not None and velocity is not None:
        feed = accel if (accel is not None and accel_with_position) else NAN3
    elif position is None and velocity is not None:
        feed = accel if accel is not None else NAN3
    elif position is None and velocity is None and accel is not None:
        feed = accel
    elif position is not None and velocity is None and accel is None:
        feed = NAN3
    else:
        return _STOP
    return Decoded(
        Trajectory(
            position=position or NAN3,
            velocity=velocity or NAN3,
            acceleration=feed,
            yaw=yaw,
            yaw_rate=yaw_rate,
            time=ctx.time,
        )
    )


def _ardupilot_local(message: mavlink2.MAVLink_message, ctx: SetpointContext) -> Decoded:
    frame = message.coordinate_frame
    if frame not in _ARDUPILOT_LOCAL_FRAMES:
        return _STOP
    mask = message.type_mask
    if mask & _FORCE and not mask & _ACCEL:
        return _STOP
    body = frame in _BODY_FRAMES
    groups = []
    for bits, names in ((_POSITION, ("x", "y", "z")), (_VELOCITY, ("vx", "vy", "vz")),
                        (_ACCEL, ("afx", "afy", "afz"))):  # fmt: skip
        if mask & bits:
            groups.append(None)
            continue
        x, y, z = (float(getattr(message, name)) for name in names)
        if not _sane((x, y, z)):
            return _STOP
        if body:
            x, y = _rotate(ctx, x, y)
        groups.append((x, y, z))
    position, velocity, accel = groups
    if position is not None and frame in _OFFSET_FRAMES:
        position = tuple(p + q for p, q in zip(position, ctx.position, strict=True))
    yaw, yaw_rate = _yaw_fields(message)
    if body and math.isfinite(yaw):
        yaw = wrap_angle(yaw + ctx.yaw)
    return _ardupilot_combination(ctx, position, velocity, accel, yaw, yaw_rate, True)


def _axes(mask: int, first_bit: int, values: tuple[float, float, float]) -> list[float]:
    return [NAN if mask & (1 << (first_bit + k)) else float(v) for k, v in enumerate(values)]


def _px4_result(
    ctx: SetpointContext,
    mask: int,
    position: list[float],
    velocity: list[float],
    accel: list[float],
    yaw: float,
    yaw_rate: float,
    name: str,
) -> Decoded:
    target = Trajectory(tuple(position), tuple(velocity), tuple(accel), yaw, yaw_rate, ctx.time)  # type: ignore[arg-type]
    if target.has_acceleration and mask & _FORCE:
        return Decoded(text=f"{name} force not supported")
    if target.empty:
        return _IGNORED
    return Decoded(target)


def _px4_local(message: mavlink2.MAVLink_message, ctx: SetpointContext) -> Decoded:
    mask, frame = message.type_mask, message.coordinate_frame
    velocity = _axes(mask, 3, (message.vx, message.vy, message.vz))
    accel = _axes(mask, 6, (message.afx, message.afy, message.afz))
    if frame == mavlink2.MAV_FRAME_LOCAL_NED:
        position = _axes(mask, 0, (message.x, message.y, message.z))
    elif frame == mavlink2.MAV_FRAME_BODY_NED:
        position = list(NAN3)
        for vector, group in ((velocity, _VELOCITY), (accel, _ACCEL)):
            if mask & group == group:
                continue
            body = [0.0 if math.isnan(v) else v for v in vector]
            vector[0], vector[1] = _rotate(ctx, body[0], body[1])
            vector[2] = body[2]
    else:
        return Decoded(text=f"SET_POSITION_TARGET_LOCAL_NED coordinate frame {frame} unsupported")
    yaw, yaw_rate = _yaw_fields(message)
    return _px4_result(
        ctx, mask, position, velocity, accel, yaw, yaw_rate, "SET_POSITION_TARGET_LOCAL_NED"
    )


def decode_local_ned(message: mavlink2.MAVLink_message, ctx: SetpointContext) -> Decoded:
    """A SET_POSITION_TARGET_LOCAL_NED as the flavour's GUIDED / OFFBOARD mode reads it."""
    if ctx.autopilot is Autopilot.PX4:
        return _px4_local(message, ctx)
    return _ardupilot_local(message, ctx)


def global_altitude_down(frame: int, altitude: float, home: HomeLocation) -> float | None:
    """Local down (m, from home) of an altitude in a global frame: AMSL, relative to home,
    or above terrain (the terrain is flat at home's altitude); ``None`` for other frames."""
    if frame in _AMSL_FRAMES:
        return home.altitude_m - altitude
    if frame in _RELATIVE_FRAMES or frame in _TERRAIN_FRAMES:
        return -altitude
    return None


def _global_position(
    message: mavlink2.MAVLink_message, ctx: SetpointContext
) -> tuple[float, float, float] | None:
    lat, lon = message.lat_int, message.lon_int
    if not (abs(lat) <= 900_000_000 and abs(lon) <= 1_800_000_000):
        return None
    down = global_altitude_down(message.coordinate_frame, float(message.alt), ctx.home)
    if down is None or not math.isfinite(down):
        return None
    north, east, _ = ctx.home.to_ned(lat / 1e7, lon / 1e7, ctx.home.altitude_m)
    return north, east, down


def decode_global_int(message: mavlink2.MAVLink_message, ctx: SetpointContext) -> Decoded:
    """A SET_POSITION_TARGET_GLOBAL_INT: latitude and longitude in degE7, altitude in the
    message's frame (metres)."""
    mask = message.type_mask
    if ctx.autopilot is Autopilot.PX4:
        position = list(NAN3)
        if mask & _POSITION != _POSITION:
            if message.coordinate_frame not in _PX4_GLOBAL_FRAMES:
                frame = message.coordinate_frame
                return Decoded(
                    text=f"SET_POSITION_TARGET_GLOBAL_INT invalid coordinate frame {frame}"
                )
            point = _global_position(message, ctx)
            if point is None:
                return _IGNORED
            position = list(point)
        velocity = _axes(mask, 3, (message.vx, message.vy, message.vz))
        accel = _axes(mask, 6, (message.afx, message.afy, message.afz))
        yaw, yaw_rate = _yaw_fields(message)
        return _px4_result(
            ctx, mask, position, velocity, accel, yaw, yaw_rate, "SET_POSITION_TARGET_GLOBAL_INT"
        )
    if mask & _FORCE and not mask & _ACCEL:
        return _STOP
    position = velocity = accel = None
    if not mask & _POSITION:
        position = _global_position(message, ctx)
        if position is None:
            return _STOP
    if not mask & _VELOCITY:
        velocity = (float(message.vx), float(message.vy), float(message.vz))
        if not _sane(velocity):
            return _STOP
    if not mask & _ACCEL:
        accel = (float(message.afx), float(message.afy), float(message.afz))
        if not _sane(accel):
            return _STOP
    yaw, yaw_rate = _yaw_fields(message)
    return _ardupilot_combination(ctx, position, velocity, accel, yaw, yaw_rate, False)


def _euler(q: list[float]) -> tuple[float, float, float]:
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def decode_attitude_target(message: mavlink2.MAVLink_message, ctx: SetpointContext) -> Decoded:
    """A SET_ATTITUDE_TARGET: quaternion ``q`` (w, x, y, z), body rates, ``thrust``."""
    mask = message.type_mask
    q = [float(v) for v in message.q]
    rates = [
        float(message.body_roll_rate),
        float(message.body_pitch_rate),
        float(message.body_yaw_rate),
    ]
    ignore_rates = [bool(mask & bit) for bit in _ATT_RATES]
    use_attitude = not mask & _ATT_ATTITUDE
    if ctx.autopilot is Autopilot.PX4:
        values = q + rates + [float(message.thrust)]
        body_rates = not ignore_rates[0] and not ignore_rates[1]
        if not all(math.isfinite(v) for v in values) or not (use_attitude or body_rates):
            return _IGNORED
        roll, pitch, yaw = _euler(q) if use_attitude else (NAN, NAN, NAN)
        thrust = None if mask & _ATT_THROTTLE else float(message.thrust)
        return Decoded(
            AttitudeTarget(
                roll, pitch, yaw, *[NAN if ig else r for ig, r in zip(ignore_rates, rates, strict=True)],
                thrust=0.0 if thrust is None else thrust, time=ctx.time,
            )
        )  # fmt: skip
    if mask & _ATT_THROTTLE:
        return _STOP
    roll = pitch = yaw = NAN
    if use_attitude:
        if (
            not all(math.isfinite(v) for v in q)
            or abs(math.sqrt(sum(v * v for v in q)) - 1.0) > 1e-3
        ):
            return _STOP
        roll, pitch, yaw = _euler(q)
    if any(ignore_rates) and not all(ignore_rates):
        return _STOP
    if not ignore_rates[0] and not all(math.isfinite(r) for r in rates):
        return _STOP
    thrust = min(max(float(message.thrust), 0.0), 1.0) if math.isfinite(message.thrust) else 0.5
    if thrust > 0.5:
        climb = (thrust - 0.5) * 2.0 * ctx.speed_up
    elif thrust < 0.5:
        climb = -(0.5 - thrust) * 2.0 * ctx.speed_down
    else:
        climb = 0.0
    used = NAN3 if ignore_rates[0] else tuple(rates)
    return Decoded(AttitudeTarget(roll, pitch, yaw, *used, climb_rate=climb, time=ctx.time))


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


def rover_position_target(
    message: mavlink2.MAVLink_message, ctx: SetpointContext
) -> tuple[float, float] | None:
    """The destination (north, east) of a SET_POSITION_TARGET_LOCAL_NED or _GLOBAL_INT
    whose position Rover uses (``GCS_MAVLINK_Rover::handle_set_position_target_*``: the
    position is used unless both its x and y bits are set), else ``None``.  LOCAL_NED is
    from home, LOCAL_OFFSET_NED from the rover, the body frames rotated by its heading."""
    mask = message.type_mask
    if mask & _ROVER_POSITION == _ROVER_POSITION:
        return None
    if message.get_type() == "SET_POSITION_TARGET_GLOBAL_INT":
        lat, lon = message.lat_int, message.lon_int
        if not (abs(lat) <= 900_000_000 and abs(lon) <= 1_800_000_000):
            return None
        north, east, _ = ctx.home.to_ned(lat / 1e7, lon / 1e7, ctx.home.altitude_m)
        return north, east
    x, y = float(message.x), float(message.y)
    if not (math.isfinite(x) and math.isfinite(y)):
        return None
    frame = message.coordinate_frame
    if frame in _BODY_FRAMES:
        x, y = _rotate(ctx, x, y)
    if frame in _OFFSET_FRAMES:
        return ctx.position[0] + x, ctx.position[1] + y
    return x, y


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
    if frame not in _ROVER_FRAMES or mask & _ROVER_POSITION != _ROVER_POSITION:
        return None  # a position target: rover_position_target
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
