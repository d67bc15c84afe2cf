"""COMMAND_LONG / COMMAND_INT handlers of the emulated autopilots (a mixin of
:class:`~vehicles.mavlink_vehicle.MavlinkVehicle`).

Each handler takes the seven parameters (COMMAND_INT's ``x``, ``y``, ``z`` as 5-7) and
returns ``(MAV_RESULT, messages to send after the ACK)``.  The firmware functions each
one follows are named in its docstring; ``vehicles/README_mavlink.md`` has the table.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicles.flight_modes import Behaviour, mode_by_name
from vehicles.guidance import Orbit, Trajectory
from vehicles.mavlink_config import MAX_STREAM_RATE_HZ
from vehicles.mavlink_setpoints import global_altitude_down
from vehicles.mavlink_telemetry import (
    autopilot_version,
    banner_texts,
    build_stream_message,
    home_position,
    streamable,
)

__all__ = ["FORCE_MAGIC", "CommandHandlers", "Result"]

FORCE_MAGIC = 21196
"""``param2`` of MAV_CMD_COMPONENT_ARM_DISARM that forces (dis)arming."""

Result = tuple[int, list[mavlink2.MAVLink_message]]
_SEVERITY_CRITICAL = mavlink2.MAV_SEVERITY_CRITICAL
_SEVERITY_WARNING = mavlink2.MAV_SEVERITY_WARNING
_SEVERITY_INFO = mavlink2.MAV_SEVERITY_INFO
ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
DENIED = mavlink2.MAV_RESULT_DENIED
FAILED = mavlink2.MAV_RESULT_FAILED
UNSUPPORTED = mavlink2.MAV_RESULT_UNSUPPORTED
TEMPORARILY_REJECTED = mavlink2.MAV_RESULT_TEMPORARILY_REJECTED


class CommandHandlers:
    """The command table and its handlers (uses the vehicle's state; no state of its own)."""

    def _command_table(self) -> dict:
        table = {
            mavlink2.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm_disarm,
            mavlink2.MAV_CMD_NAV_TAKEOFF: self._cmd_takeoff,
            mavlink2.MAV_CMD_NAV_LAND: self._cmd_land,
            mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH: self._cmd_rtl,
            mavlink2.MAV_CMD_DO_SET_MODE: self._cmd_do_set_mode,
            mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_set_message_interval,
            mavlink2.MAV_CMD_GET_MESSAGE_INTERVAL: self._cmd_get_message_interval,
            mavlink2.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
            mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._cmd_request_capabilities,
            mavlink2.MAV_CMD_GET_HOME_POSITION: self._cmd_get_home_position,
            mavlink2.MAV_CMD_MISSION_START: self._cmd_mission_start,
            mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT: self._cmd_set_mission_current,
            mavlink2.MAV_CMD_DO_REPOSITION: self._cmd_reposition,
            mavlink2.MAV_CMD_DO_CHANGE_SPEED: self._cmd_change_speed,
        }
        if self._is_px4:
            table[mavlink2.MAV_CMD_DO_ORBIT] = self._cmd_orbit
        else:
            table[mavlink2.MAV_CMD_DO_SEND_BANNER] = self._cmd_send_banner
            table[mavlink2.MAV_CMD_DO_FENCE_ENABLE] = self._cmd_fence_enable
            table[mavlink2.MAV_CMD_CONDITION_YAW] = self._cmd_condition_yaw
            table[mavlink2.MAV_CMD_NAV_LOITER_UNLIM] = self._cmd_loiter_unlimited
        return table

    # ------------------------------------------------------------------ arming, modes

    def _cmd_arm_disarm(self, params: tuple[float, ...], now: float) -> Result:
        action, force_code = params[0], params[1]
        if not math.isfinite(action) or round(action) not in (0, 1):
            self._text(_SEVERITY_CRITICAL, f"Unsupported ARM_DISARM param: {action:.3f}")
            return UNSUPPORTED, []
        forced = math.isfinite(force_code) and round(force_code) == FORCE_MAGIC
        if round(action) == 1:
            if self._armed:
                return ACCEPTED, []
            problem = self._arming_problem(now)
            if problem is not None:
                self._text(_SEVERITY_CRITICAL, problem)
                return self._refused(), []
            self._arm(now)
            return ACCEPTED, []
        if not self._armed:
            return ACCEPTED, []
        if not self._state.landed and not forced:
            text = "Disarming denied: not landed" if self._is_px4 else "Disarm: vehicle is flying"
            self._text(_SEVERITY_CRITICAL, text)
            return self._refused(), []
        self._disarm("Disarmed by external command" if self._is_px4 else "Disarming motors")
        return ACCEPTED, []

    def _cmd_takeoff(self, params: tuple[float, ...], now: float) -> Result:
        """ArduPilot ``GCS_MAVLINK_Copter::handle_MAV_CMD_NAV_TAKEOFF`` (GUIDED only here),
        PX4 commander's VEHICLE_CMD_NAV_TAKEOFF (AUTO.TAKEOFF, AMSL altitude)."""
        altitude = params[6]
        if self._is_px4:
            minimum = self._params.get("MIS_TAKEOFF_ALT")
            height = altitude - self.config.home.altitude_m if math.isfinite(altitude) else minimum
            if height < minimum:
                if math.isfinite(altitude):
                    self._text(
                        _SEVERITY_WARNING, f"Using minimum takeoff altitude: {minimum:.2f} m"
                    )
                height = minimum
            if not self._state.landed and self._state.height >= height:
                self._text(_SEVERITY_WARNING, "Already higher than takeoff altitude")
                return self._request_mode(mode_by_name(self._ap, "AUTO.LOITER"), "Hold", now), []
            self._enter_mode(mode_by_name(self._ap, "AUTO.TAKEOFF"))
            self._takeoff_height = height
            return ACCEPTED, []
        problem = None
        if self._mode.behaviour is not Behaviour.GUIDED:
            problem = f"Takeoff refused: {self._mode.name} (use GUIDED)"
        elif not self._armed:
            problem = "Takeoff refused: not armed"
        elif not self._state.landed:
            problem = "Takeoff refused: already flying"
        elif not math.isfinite(altitude) or altitude <= 0.0:
            problem = "Takeoff refused: altitude must be > 0"
        if problem is not None:
            self._text(_SEVERITY_WARNING, problem)
            return FAILED, []
        self._target = None
        self._takeoff_height = float(altitude)
        return ACCEPTED, []

    def _cmd_land(self, params: tuple[float, ...], now: float) -> Result:
        if self._is_px4:
            self._text(_SEVERITY_INFO, "Landing at current position")
            return self._request_mode(mode_by_name(self._ap, "AUTO.LAND"), "Land", now), []
        return self._request_mode(mode_by_name(self._ap, "LAND"), "LAND", now), []

    def _cmd_rtl(self, params: tuple[float, ...], now: float) -> Result:
        """ArduPilot: set mode RTL (``handle_command_int_packet``); PX4: AUTO.RTL."""
        name = "AUTO.RTL" if self._is_px4 else "RTL"
        return self._request_mode(mode_by_name(self._ap, name), "RTL", now), []

    def _cmd_do_set_mode(self, params: tuple[float, ...], now: float) -> Result:
        base, custom, sub = params[0], params[1], params[2]
        if not all(math.isfinite(v) and 0.0 <= v < 2.0**32 for v in (base, custom)):
            return DENIED, []
        base_mode, number = int(base), int(custom)
        if self._is_px4:
            sub_mode = int(sub) if math.isfinite(sub) and 0.0 <= sub < 256.0 else 0
            if not 0 <= number < 256:
                return DENIED, []
            number = (number << 16) | (sub_mode << 24)
        return self._set_mode(base_mode, number, now), []

    # ------------------------------------------------------------------ messages

    def _cmd_set_message_interval(self, params: tuple[float, ...], now: float) -> Result:
        message_id, interval = params[0], params[1]
        if not (math.isfinite(message_id) and math.isfinite(interval)):
            return DENIED, []
        message_id = int(message_id)
        if message_id == mavlink2.MAVLINK_MSG_ID_HEARTBEAT:
            # Not negotiable (PX4 refuses too): one client must not silence the vehicle for all.
            return DENIED, []
        if message_id not in streamable(self._ap):
            return FAILED, []
        if interval < 0:
            rate = 0.0
        elif interval == 0:
            rate = self._default_rates.get(message_id, 0.0)
        else:
            rate = min(1e6 / interval, MAX_STREAM_RATE_HZ)
        streams = self._streams()
        streams.rates[message_id] = rate
        streams.next_due[message_id] = self._time
        return ACCEPTED, []

    def _cmd_get_message_interval(self, params: tuple[float, ...], now: float) -> Result:
        if not math.isfinite(params[0]):
            return DENIED, []
        message_id = int(params[0])
        if message_id not in streamable(self._ap):
            interval = 0
        else:
            rate = self._streams().rates.get(message_id, 0.0)
            # interval_us is an int32: a very slow stream reports the longest interval it holds
            interval = min(int(round(1e6 / rate)), 2**31 - 1) if rate > 0.0 else -1
        reply = mavlink2.MAVLink_message_interval_message(message_id & 0xFFFF, interval)
        return ACCEPTED, [reply]

    def _cmd_request_message(self, params: tuple[float, ...], now: float) -> Result:
        if not math.isfinite(params[0]):
            return DENIED, []
        message_id = int(params[0])
        if message_id == mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return ACCEPTED, [autopilot_version(self._ap, self.system_id)]
        if message_id in streamable(self._ap):
            return ACCEPTED, [build_stream_message(message_id, self._context())]
        return FAILED, []

    def _cmd_request_capabilities(self, params: tuple[float, ...], now: float) -> Result:
        return ACCEPTED, [autopilot_version(self._ap, self.system_id)]

    def _cmd_get_home_position(self, params: tuple[float, ...], now: float) -> Result:
        return ACCEPTED, [home_position(self._context())]

    def _cmd_send_banner(self, params: tuple[float, ...], now: float) -> Result:
        """ArduPilot ``GCS_MAVLINK::send_banner`` (Copter adds the frame)."""
        for text in banner_texts(self._ap, rover=self.config.vehicle == "rover"):
            self._text(_SEVERITY_INFO, text)
        return ACCEPTED, []

    # ------------------------------------------------------------------ missions

    def _cmd_mission_start(self, params: tuple[float, ...], now: float) -> Result:
        """ArduPilot ``handle_MAV_CMD_MISSION_START`` (first/last item must be 0, AUTO);
        PX4 starts AUTO.MISSION at item ``param1``."""
        first = params[0]
        if not self._is_px4:
            if params[0] != 0 or params[1] != 0:
                return DENIED, []
            result = self._request_mode(mode_by_name(self._ap, self._auto_mode_name), "AUTO", now)
            return (ACCEPTED if result == ACCEPTED else FAILED), []
        if math.isfinite(first) and first > 0 and not self._navigator.set_current(int(first)):
            return DENIED, []
        return self._request_mode(mode_by_name(self._ap, "AUTO.MISSION"), "Mission", now), []

    def _cmd_set_mission_current(self, params: tuple[float, ...], now: float) -> Result:
        seq = params[0]
        if not math.isfinite(seq) or not self._set_mission_current(int(seq)):
            return FAILED if not self._is_px4 else DENIED, []
        return ACCEPTED, []

    def _cmd_change_speed(self, params: tuple[float, ...], now: float) -> Result:
        """ArduPilot ``handle_MAV_CMD_DO_CHANGE_SPEED`` (speed > 0, ground or air speed
        sets the horizontal speed); PX4 takes ``param2`` -1 as "no change"."""
        kind, speed = params[0], params[1]
        if self._is_px4 and speed == -1:
            return ACCEPTED, []
        if not (math.isfinite(speed) and speed > 0):
            return DENIED, []
        if not math.isfinite(kind) or int(kind) not in (0, 1, 2, 3):
            return DENIED, []
        if int(kind) in (0, 1):
            self._navigator.speed = float(speed)
        return ACCEPTED, []

    # ------------------------------------------------------------------ position commands

    def _location(self, params: tuple[float, ...]) -> tuple[float, float, float] | None:
        """North, east, down of a command's latitude, longitude (``x``/``y``, NaN or 0:
        here) and altitude (``z``, NaN: the current one) in the command's frame."""
        p = self._state.position_ned
        x, y, z = params[4], params[5], params[6]
        north, east = float(p[0]), float(p[1])
        if math.isfinite(x) and math.isfinite(y) and (x != 0 or y != 0):
            lat, lon = (x / 1e7, y / 1e7) if self._command_frame is not None else (x, y)
            if not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
                return None
            north, east, _ = self.config.home.to_ned(lat, lon, 0.0)
        down = float(p[2])
        if math.isfinite(z):
            frame = self._command_frame
            if frame is None:  # COMMAND_LONG: PX4 reads AMSL, ArduPilot relative to home
                frame = (
                    mavlink2.MAV_FRAME_GLOBAL
                    if self._is_px4
                    else mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT
                )
            if self._is_px4:
                frame = mavlink2.MAV_FRAME_GLOBAL  # PX4 navigator: always AMSL
            down = global_altitude_down(frame, z, self.config.home)
            if down is None:
                return None
        return north, east, down

    def _cmd_reposition(self, params: tuple[float, ...], now: float) -> Result:
        """ArduPilot ``GCS_MAVLINK_Copter::handle_command_int_do_reposition`` (GUIDED, or
        any mode with MAV_DO_REPOSITION_FLAGS_CHANGE_MODE); PX4 navigator reposition: Hold
        at the point (``param1`` ground speed, ``param4`` yaw)."""
        change_mode = (
            math.isfinite(params[1])
            and int(params[1]) & mavlink2.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        )
        point = self._location(params)
        if point is None:
            return DENIED, []
        speed = params[0] if math.isfinite(params[0]) and params[0] > 0 else None
        yaw = params[3] if math.isfinite(params[3]) else math.nan
        target = Trajectory(position=point, yaw=yaw, time=now, speed=speed,
                            yaw_mode="set" if math.isfinite(yaw) else "travel")  # fmt: skip
        if self._is_px4:
            if not self._armed:
                return TEMPORARILY_REJECTED, []
            if self._mode.behaviour is not Behaviour.HOLD or self._mode.name != "AUTO.LOITER":
                result = self._request_mode(mode_by_name(self._ap, "AUTO.LOITER"), "Hold", now)
                if result != ACCEPTED:
                    return result, []
            self._hold_target = target
            return ACCEPTED, []
        if self._mode.behaviour is not Behaviour.GUIDED and not change_mode:
            return DENIED, []
        if self._mode.behaviour is not Behaviour.GUIDED:
            if self._request_mode(mode_by_name(self._ap, "GUIDED"), "GUIDED", now) != ACCEPTED:
                return FAILED, []
        self._set_guided_target(target, now)
        return ACCEPTED, []

    def _cmd_orbit(self, params: tuple[float, ...], now: float) -> Result:
        """PX4 commander's VEHICLE_CMD_DO_ORBIT: the ORBIT mode (POSCTL / orbit) about the
        point, radius ``param1`` (m), speed ``param2`` (m/s, positive clockwise; NaN: 1 m/s),
        yaw behaviour ``param3``."""
        if not self._armed or self._state.landed:
            self._text(_SEVERITY_CRITICAL, "Orbit denied: not flying")
            return TEMPORARILY_REJECTED, []
        radius = params[0] if math.isfinite(params[0]) and params[0] > 0 else 10.0
        velocity = params[1] if math.isfinite(params[1]) else 1.0
        behaviour = int(params[2]) if math.isfinite(params[2]) and 0 <= params[2] <= 4 else 0
        point = self._location(params)
        if point is None:
            return DENIED, []
        north, east, down = point
        if not (math.isfinite(params[4]) and math.isfinite(params[5])) or (
            params[4] == 0 and params[5] == 0
        ):
            # No centre given: circle the point ``radius`` ahead, passing through here.
            north += radius * math.cos(self._state.yaw)
            east += radius * math.sin(self._state.yaw)
        self._enter_mode(mode_by_name(self._ap, "ORBIT"))
        self._orbit = Orbit((north, east), radius, velocity, -down, behaviour, self._state.yaw)
        return ACCEPTED, []

    # ------------------------------------------------------------------ ArduPilot only

    def _cmd_fence_enable(self, params: tuple[float, ...], now: float) -> Result:
        """ArduPilot ``handle_command_do_fence_enable``: 0 off, 1 on."""
        if not math.isfinite(params[0]) or int(params[0]) not in (0, 1):
            return FAILED, []
        self._params.set("FENCE_ENABLE", float(int(params[0])))
        return ACCEPTED, []

    def _cmd_condition_yaw(self, params: tuple[float, ...], now: float) -> Result:
        """ArduPilot ``handle_MAV_CMD_CONDITION_YAW``: angle 0..360 deg, relative (param4 1,
        direction param3) or absolute; held by the GUIDED target."""
        angle, direction, relative = params[0], params[2], params[3]
        if not (math.isfinite(angle) and 0.0 <= angle <= 360.0 and relative in (0.0, 1.0)):
            return FAILED, []
        yaw = math.radians(angle)
        if relative == 1.0:
            yaw = self._state.yaw + (yaw if direction >= 0 else -yaw)
        self._yaw_override = yaw
        return ACCEPTED, []

    def _cmd_loiter_unlimited(self, params: tuple[float, ...], now: float) -> Result:
        result = self._request_mode(mode_by_name(self._ap, "LOITER"), "LOITER", now)
        return (ACCEPTED if result == ACCEPTED else FAILED), []
