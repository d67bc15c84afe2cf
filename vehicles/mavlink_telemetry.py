"""Builders of the telemetry messages the emulator sends.

Each function turns emulator state into one pymavlink message object (not yet
packed).  Units follow the MAVLink definitions: angles in radians except where
the message uses centidegrees, positions in metres (local) or degE7/mm (global),
velocities in m/s (local) or cm/s (global).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicles.flight_modes import Autopilot, FlightMode
from vehicles.geo import HomeLocation
from vehicles.quadrotor import QuadrotorState
from vehicles.rover import RoverState

__all__ = [
    "LandedState",
    "STATUSTEXT_CHUNK_LENGTH",
    "STREAMABLE",
    "StreamBuilder",
    "TelemetryContext",
    "autopilot_version",
    "banner_texts",
    "build_stream_message",
    "firmware_hash",
    "home_position",
    "statustext_messages",
    "streamable",
]

_SENSORS = (
    mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink2.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink2.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink2.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink2.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink2.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mavlink2.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | mavlink2.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mavlink2.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mavlink2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink2.MAV_SYS_STATUS_AHRS
    | mavlink2.MAV_SYS_STATUS_SENSOR_BATTERY
    | mavlink2.MAV_SYS_STATUS_PREARM_CHECK
    | mavlink2.MAV_SYS_STATUS_GEOFENCE
)
"""Sensors reported present, enabled and (unless a fence is breached) healthy.

The geofence bit must be there: a GCS such as MAVProxy reads a clear health bit
as "fence breach"; it is cleared while a fence is breached.
"""

_CAPABILITIES_COMMON = (
    mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    | mavlink2.MAV_PROTOCOL_CAPABILITY_FTP
    | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
)
"""Bits both firmware set (ArduPilot ``GCS_MAVLINK::capabilities`` with Copter's
``GCS_MAVLINK_Copter::capabilities``; PX4 ``MavlinkStreamAutopilotVersion``)."""
_CAPABILITIES = {
    # ArduPilot: parameters C-cast, flight termination; PX4: float missions and bytewise
    # parameters.
    Autopilot.ARDUPILOT: _CAPABILITIES_COMMON
    | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    | mavlink2.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION,
    Autopilot.PX4: _CAPABILITIES_COMMON
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
}

_VERSIONS = {
    # (major, minor, patch); FIRMWARE_VERSION_TYPE_OFFICIAL = 255.
    Autopilot.ARDUPILOT: (4, 5, 7),
    Autopilot.PX4: (1, 15, 4),
}


class LandedState:
    """``MAV_LANDED_STATE`` values."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


@dataclass(frozen=True)
class TelemetryContext:
    """Snapshot of everything the stream builders need."""

    autopilot: Autopilot
    time_s: float
    state: QuadrotorState | RoverState
    mode: FlightMode
    armed: bool
    landed_state: int
    home: HomeLocation
    gravity: float
    fence_breached: bool = False
    fence_enabled: bool = True
    """SYS_STATUS's geofence bits: always present, enabled as the fence is (ArduPilot
    ``AC_Fence::sys_status_enabled``: FENCE_ENABLE; PX4: a fence uploaded and GF_ACTION
    not 0), unhealthy while breached."""
    mav_type: int = mavlink2.MAV_TYPE_QUADROTOR
    """HEARTBEAT ``type``: QUADROTOR, or GROUND_ROVER for the rover."""
    mission_seq: int = 0
    mission_total: int = 0
    mission_state: int = mavlink2.MISSION_STATE_NO_MISSION
    mission_mode: int = 0
    """MISSION_CURRENT's fields: item flown, items in the mission, MISSION_STATE, 1 in
    AUTO / MISSION mode."""


def _time_boot_ms(time_s: float) -> int:
    return int(time_s * 1000.0) & 0xFFFFFFFF


def _clamp_int(value: float, low: int, high: int) -> int:
    return max(low, min(high, int(round(value))))


def _heading_cdeg(yaw: float) -> int:
    return int(round(math.degrees(yaw) * 100.0)) % 36000


def _heartbeat(ctx: TelemetryContext) -> mavlink2.MAVLink_message:
    base_mode = ctx.mode.base_flags | (mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if ctx.armed else 0)
    status = mavlink2.MAV_STATE_ACTIVE if ctx.armed else mavlink2.MAV_STATE_STANDBY
    return mavlink2.MAVLink_heartbeat_message(
        ctx.mav_type,
        ctx.autopilot.mav_autopilot,
        base_mode,
        ctx.mode.custom_mode,
        status,
        3,
    )


def _sys_status(ctx: TelemetryContext) -> mavlink2.MAVLink_message:
    fence = mavlink2.MAV_SYS_STATUS_GEOFENCE
    health = _SENSORS & ~fence if ctx.fence_breached else _SENSORS
    enabled = _SENSORS if ctx.fence_enabled else _SENSORS & ~fence
    return mavlink2.MAVLink_sys_status_message(
        _SENSORS,
        enabled,
        health,
        250,
        16_200,
        1_000 if ctx.armed else 100,
        100,
        0,
        0,
        0,
        0,
        0,
        0,
    )


def _extended_sys_state(ctx: TelemetryContext) -> mavlink2.MAVLink_message:
    return mavlink2.MAVLink_extended_sys_state_message(
        mavlink2.MAV_VTOL_STATE_UNDEFINED, ctx.landed_state
    )


def _attitude(ctx: TelemetryContext) -> mavlink2.MAVLink_message:
    roll, pitch, yaw = ctx.state.attitude(ctx.gravity)
    return mavlink2.MAVLink_attitude_message(
        _time_boot_ms(ctx.time_s), roll, pitch, yaw, 0.0, 0.0, ctx.state.yaw_rate
    )


def _local_position_ned(ctx: TelemetryContext) -> mavlink2.MAVLink_message:
    p, v = ctx.state.position_ned, ctx.state.velocity_ned
    return mavlink2.MAVLink_local_position_ned_message(
        _time_boot_ms(ctx.time_s),
        float(p[0]),
        float(p[1]),
        float(p[2]),
        float(v[0]),
        float(v[1]),
        float(v[2]),
    )


def _global_position_int(ctx: TelemetryContext) -> mavlink2.MAVLink_message:
    p, v = ctx.state.position_ned, ctx.state.velocity_ned
    lat, lon, alt = ctx.home.to_geodetic(float(p[0]), float(p[1]), float(p[2]))
    return mavlink2.MAVLink_global_position_int_message(
        _time_boot_ms(ctx.time_s),
        int(round(lat * 1e7)),
        int(round(lon * 1e7)),
        int(round(alt * 1000.0)),
        int(round(-float(p[2]) * 1000.0)),
        _clamp_int(v[0] * 100.0, -32768, 32767),
        _clamp_int(v[1] * 100.0, -32768, 32767),
        _clamp_int(v[2] * 100.0, -32768, 32767),
        _heading_cdeg(ctx.state.yaw),
    )


def _gps_raw_int(ctx: TelemetryContext) -> mavlink2.MAVLink_message:
    p, v = ctx.state.position_ned, ctx.state.velocity_ned
    lat, lon, alt = ctx.home.to_geodetic(float(p[0]), float(p[1]), float(p[2]))
    speed = math.hypot(float(v[0]), float(v[1]))
    course = math.atan2(float(v[1]), float(v[0])) if speed > 0.1 else ctx.state.yaw
    return mavlink2.MAVLink_gps_raw_int_message(
        int(ctx.time_s * 1e6),
        mavlink2.GPS_FIX_TYPE_3D_FIX,
        int(round(lat * 1e7)),
        int(round(lon * 1e7)),
        int(round(alt * 1000.0)),
        80,
        120,
        _clamp_int(speed * 100.0, 0, 65534),
        _heading_cdeg(course),
        14,
    )


def _vfr_hud(ctx: TelemetryContext) -> mavlink2.MAVLink_message:
    v = ctx.state.velocity_ned
    speed = math.hypot(float(v[0]), float(v[1]))
    heading = int(round(math.degrees(ctx.state.yaw))) % 360
    throttle = 0 if ctx.state.landed or not ctx.armed else 50
    altitude = ctx.home.altitude_m + ctx.state.height
    return mavlink2.MAVLink_vfr_hud_message(
        speed, speed, heading, throttle, altitude, ctx.state.climb_rate
    )


_ESTIMATOR_OK = (
    mavlink2.EKF_ATTITUDE
    | mavlink2.EKF_VELOCITY_HORIZ
    | mavlink2.EKF_VELOCITY_VERT
    | mavlink2.EKF_POS_HORIZ_REL
    | mavlink2.EKF_POS_HORIZ_ABS
    | mavlink2.EKF_POS_VERT_ABS
    | mavlink2.EKF_PRED_POS_HORIZ_REL
    | mavlink2.EKF_PRED_POS_HORIZ_ABS
)
"""An estimator with GPS, converged: the flags EKF3 sets (``NavEKF3_core::send_status_report``)
and PX4's ESTIMATOR_STATUS uses with the same bit values (ESTIMATOR_ATTITUDE ...)."""


def _ekf_status_report(ctx: TelemetryContext) -> mavlink2.MAVLink_message:
    """EKF_STATUS_REPORT: the flags dronekit's ``is_armable`` reads (PRED_POS_HORIZ_ABS),
    variances of a healthy filter (a fraction of the 0.5 warning level)."""
    return mavlink2.MAVLink_ekf_status_report_message(
        _ESTIMATOR_OK, 0.02, 0.02, 0.02, 0.02, 0.0, 0.0
    )


def _estimator_status(ctx: TelemetryContext) -> mavlink2.MAVLink_message:
    return mavlink2.MAVLink_estimator_status_message(
        int(ctx.time_s * 1e6), _ESTIMATOR_OK, 0.05, 0.05, 0.05, 0.05, 0.0, 0.0, 0.8, 1.2
    )


def _ahrs2(ctx: TelemetryContext) -> mavlink2.MAVLink_message:
    """AHRS2 (ArduPilot's second attitude estimate): attitude and position, as DCM sees it."""
    roll, pitch, yaw = ctx.state.attitude(ctx.gravity)
    p = ctx.state.position_ned
    lat, lon, alt = ctx.home.to_geodetic(float(p[0]), float(p[1]), float(p[2]))
    return mavlink2.MAVLink_ahrs2_message(
        roll, pitch, yaw, alt, int(round(lat * 1e7)), int(round(lon * 1e7))
    )


def _mission_current(ctx: TelemetryContext) -> mavlink2.MAVLink_message:
    return mavlink2.MAVLink_mission_current_message(
        ctx.mission_seq & 0xFFFF, ctx.mission_total & 0xFFFF, ctx.mission_state, ctx.mission_mode
    )


def home_position(ctx: TelemetryContext) -> mavlink2.MAVLink_message:
    """HOME_POSITION: home is the local NED origin."""
    return mavlink2.MAVLink_home_position_message(
        int(round(ctx.home.latitude_deg * 1e7)),
        int(round(ctx.home.longitude_deg * 1e7)),
        int(round(ctx.home.altitude_m * 1000.0)),
        0.0,
        0.0,
        0.0,
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
        int(ctx.time_s * 1e6),
    )


def firmware_hash(autopilot: Autopilot) -> bytes:
    """The 8 bytes standing for the firmware's git hash: not a real commit, but stable
    (the SHA-1 of "hetcov <flavour> <version>")."""
    major, minor, patch = _VERSIONS[autopilot]
    return hashlib.sha1(f"hetcov {autopilot.value} {major}.{minor}.{patch}".encode()).digest()[:8]


def autopilot_version(autopilot: Autopilot, system_id: int) -> mavlink2.MAVLink_message:
    """AUTOPILOT_VERSION with the flavour's capability bits and version.

    ``flight_custom_version`` carries the git hash as each firmware does: ArduPilot the 8
    ASCII characters of its short hash (``AP_FWVersion::fw_hash_str``), PX4 the hash's
    first 16 hex digits as a little-endian integer (``px4_firmware_version_binary``), which
    MAVSDK prints back as those digits.
    """
    major, minor, patch = _VERSIONS[autopilot]
    version = (major << 24) | (minor << 16) | (patch << 8) | 255
    digest = firmware_hash(autopilot)
    if autopilot is Autopilot.ARDUPILOT:
        custom = list(digest.hex()[:8].encode())
    else:  # px4_firmware_version_binary(): the hash's 16 hex digits as a little-endian uint64
        custom = list(int(digest.hex(), 16).to_bytes(8, "little"))
    return mavlink2.MAVLink_autopilot_version_message(
        _CAPABILITIES[autopilot],
        version,
        0,
        0,
        0,
        custom,
        [0] * 8,
        [0] * 8,
        0,
        0,
        0x4845_5443_4F56_0000 | system_id,
    )


def banner_texts(autopilot: Autopilot, rover: bool = False) -> list[str]:
    """What MAV_CMD_DO_SEND_BANNER sends (ArduPilot ``GCS_MAVLINK::send_banner`` and
    Copter's frame line): the firmware string, then the frame."""
    major, minor, patch = _VERSIONS[autopilot]
    name = "ArduRover" if rover else "ArduCopter"
    texts = [f"{name} V{major}.{minor}.{patch} ({firmware_hash(autopilot).hex()[:8]})"]
    return texts if rover else [*texts, "Frame: QUAD/X"]


StreamBuilder = Callable[[TelemetryContext], mavlink2.MAVLink_message]

STREAMABLE: dict[int, StreamBuilder] = {
    mavlink2.MAVLINK_MSG_ID_HEARTBEAT: _heartbeat,
    mavlink2.MAVLINK_MSG_ID_SYS_STATUS: _sys_status,
    mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT: _gps_raw_int,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE: _attitude,
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: _local_position_ned,
    mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: _global_position_int,
    mavlink2.MAVLINK_MSG_ID_VFR_HUD: _vfr_hud,
    mavlink2.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: _extended_sys_state,
    mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT: _mission_current,
    mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT: _ekf_status_report,
    mavlink2.MAVLINK_MSG_ID_AHRS2: _ahrs2,
    mavlink2.MAVLINK_MSG_ID_ESTIMATOR_STATUS: _estimator_status,
}
"""Message id -> builder for every message that can be streamed or requested."""

_ARDUPILOT_ONLY = frozenset(
    {mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT, mavlink2.MAVLINK_MSG_ID_AHRS2}
)
_PX4_ONLY = frozenset({mavlink2.MAVLINK_MSG_ID_ESTIMATOR_STATUS})


def streamable(autopilot: Autopilot) -> frozenset[int]:
    """The message ids the flavour streams or sends on request (EKF_STATUS_REPORT and
    AHRS2 are ArduPilot's, ESTIMATOR_STATUS is PX4's)."""
    other = _PX4_ONLY if autopilot is Autopilot.ARDUPILOT else _ARDUPILOT_ONLY
    return frozenset(STREAMABLE) - other


def build_stream_message(message_id: int, ctx: TelemetryContext) -> mavlink2.MAVLink_message:
    """Build the streamable message ``message_id`` (KeyError if not streamable)."""
    return STREAMABLE[message_id](ctx)


STATUSTEXT_CHUNK_LENGTH = 50
"""Characters in one STATUSTEXT ``text`` field."""

_MAX_STATUSTEXT = 256 * STATUSTEXT_CHUNK_LENGTH - 1
"""Longest text that fits the 256 chunks ``chunk_seq`` can number (last one not full)."""


def statustext_messages(severity: int, text: str, text_id: int) -> list[mavlink2.MAVLink_message]:
    """STATUSTEXT messages that carry ``text`` whole (non-ASCII characters become ``?``).

    Up to 50 characters: one message with ``id`` 0 ("the only chunk").  Longer
    texts are cut into 50-character chunks sharing ``id = text_id`` (1..65535)
    with ``chunk_seq`` 0, 1, ... (MAVLink 2 extension fields).  The receiver
    knows a text is complete when a chunk holds fewer than 50 characters (a NUL
    terminator), so a text that fills its last chunk exactly is followed by an
    empty chunk.  Texts beyond 256 chunks are cut.
    """
    raw = text.encode("ascii", "replace")
    size = STATUSTEXT_CHUNK_LENGTH
    if len(raw) <= size:
        return [mavlink2.MAVLink_statustext_message(severity, raw, 0, 0)]
    if not 1 <= text_id <= 0xFFFF:
        raise ValueError(f"text_id of a chunked STATUSTEXT must be in 1..65535, got {text_id!r}")
    raw = raw[:_MAX_STATUSTEXT]
    # Starts up to len(raw) inclusive: a text filling its chunks gets an empty last one.
    chunks = [raw[start : start + size] for start in range(0, len(raw) + 1, size)]
    return [
        mavlink2.MAVLink_statustext_message(severity, chunk, text_id, seq)
        for seq, chunk in enumerate(chunks)
    ]
