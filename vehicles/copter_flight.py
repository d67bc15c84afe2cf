"""Flight logic of the emulated copters (a mixin of
:class:`~vehicles.mavlink_vehicle.MavlinkVehicle`): modes, arming, takeoff and landing,
the GUIDED / OFFBOARD targets and their timeouts, missions, RTL, orbit, the fence and the
failsafes, one model step at a time.  ``vehicles/README_mavlink.md`` describes the
behaviour and cites the firmware it follows.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicles.fence import Fence, FenceError, build_fence
from vehicles.flight_modes import (
    ARDUPILOT_MODE_NAMES,
    Behaviour,
    FlightMode,
    find_ardupilot_mode,
    find_px4_mode,
    mode_by_name,
    px4_decode,
)
from vehicles.guidance import AttitudeTarget, Limits, Trajectory, command_for
from vehicles.mavlink_mission import MissionItem
from vehicles.mavlink_telemetry import home_position
from vehicles.navigator import NavParams
from vehicles.quadrotor import QuadrotorCommand, VerticalMode

__all__ = ["CopterFlight", "LAND_FAST_ABOVE"]

_SEVERITY_CRITICAL = mavlink2.MAV_SEVERITY_CRITICAL
_SEVERITY_WARNING = mavlink2.MAV_SEVERITY_WARNING
_SEVERITY_INFO = mavlink2.MAV_SEVERITY_INFO
ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED = mavlink2.MAV_RESULT_TEMPORARILY_REJECTED

LAND_FAST_ABOVE = 10.0
"""m: landings descend at the descent limit above this height and at the landing rate
below (ArduPilot LAND_ALT_LOW 10 m; PX4 MPC_LAND_ALT1 10 m)."""

_FLOWN = (Behaviour.GUIDED, Behaviour.OFFBOARD, Behaviour.AUTO, Behaviour.RTL, Behaviour.ORBIT)


class CopterFlight:
    """Modes, arming and flying (state lives on the vehicle)."""

    # ------------------------------------------------------------------ parameters

    @property
    def _auto_mode_name(self) -> str:
        return "AUTO.MISSION" if self._is_px4 else "AUTO"

    def _mode_named(self, name: str) -> FlightMode:
        return mode_by_name(self._ap, name)

    def _nav_params(self) -> NavParams:
        get = self._params.get
        if self._is_px4:
            return NavParams(
                get("MPC_XY_CRUISE"), get("NAV_ACC_RAD"), get("NAV_MC_ALT_RAD"),
                get("RTL_RETURN_ALT"), get("RTL_DESCEND_ALT"), get("MIS_TAKEOFF_ALT"),
            )  # fmt: skip
        return NavParams(
            get("WPNAV_SPEED") / 100.0, get("WPNAV_RADIUS") / 100.0, get("WPNAV_RADIUS") / 100.0,
            get("RTL_ALT") / 100.0, get("RTL_ALT_FINAL") / 100.0,
        )  # fmt: skip

    def _limits(self) -> Limits:
        q = self.config.quadrotor
        speed = self._nav_params().speed
        if self._navigator.speed is not None:
            speed = self._navigator.speed
        hover = self._params.get("MPC_THR_HOVER") if self._is_px4 else 0.5
        return Limits(speed=speed, accel=0.5 * q.max_horizontal_accel, hover_thrust=hover,
                      gravity=q.gravity)  # fmt: skip

    # ------------------------------------------------------------------ step

    def _advance(self) -> None:
        behaviour = self._mode.behaviour
        if behaviour in (Behaviour.AUTO, Behaviour.RTL) and self._armed:
            self._run_navigator()
        command = self._control_command()
        was_landed = self._state.landed
        self._state = self._model.step(self._state, command)
        self._time += self._dt
        now = self._time
        if command.vertical_mode is VerticalMode.CLIMB_RATE:
            self._hold_height = self._state.height
        elif (
            command.vertical_mode is VerticalMode.ALTITUDE
            and command.armed
            and not self._state.landed
        ):
            self._hold_height = command.height  # a target's altitude is held after it
        if was_landed and not self._state.landed:
            self._taken_off_since_arming = True
            self._landed_since = None
        elif not was_landed and self._state.landed:
            self._on_touchdown(now)
        self._check_takeoff_complete()
        self._check_setpoint_timeout(now)
        self._check_failsafe_action(now)
        self._check_fence(now)
        self._check_auto_disarm(now)

    def _run_navigator(self) -> None:
        if self._mode.behaviour is Behaviour.RTL and self._nav_rtl_pending:
            self._navigator.start_rtl(self._state, self._nav_params())
            self._nav_rtl_pending = False
        out = self._navigator.step(self._state, self._time, self._nav_params())
        self._nav_target = out.target
        self._nav_landing = out.land
        for seq in out.reached:
            self._send(mavlink2.MAVLink_mission_item_reached_message(seq & 0xFFFF))
        for text in out.texts:
            self._text(_SEVERITY_INFO, text)
        if out.current_changed:
            self._missions[mavlink2.MAV_MISSION_TYPE_MISSION].current_seq = self._navigator.current
            self._send_now(mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT)

    def _flight_target(self) -> object | None:
        """What the current mode flies (None: hold)."""
        behaviour = self._mode.behaviour
        if behaviour in (Behaviour.GUIDED, Behaviour.OFFBOARD):
            target = self._target
            if (
                isinstance(target, Trajectory)
                and self._yaw_override is not None
                and not math.isfinite(target.yaw)
            ):
                target = Trajectory(target.position, target.velocity, target.acceleration,
                                    self._yaw_override, math.nan, target.time, "set", target.speed)  # fmt: skip
            return target
        if behaviour in (Behaviour.AUTO, Behaviour.RTL):
            return self._nav_target
        if behaviour is Behaviour.ORBIT:
            return self._orbit
        if behaviour is Behaviour.HOLD:
            return self._hold_target
        return None

    def _landing_command(self, target: object | None = None) -> QuadrotorCommand:
        yaw = self._state.yaw
        horizontal = {"velocity_ne": (0.0, 0.0)}
        if isinstance(target, Trajectory):
            flown = command_for(
                target, self._state, self._hold_height, self._limits(), self._guidance, self._dt
            )
            horizontal = {"velocity_ne": flown.velocity_ne}
        if self._state.height > LAND_FAST_ABOVE:
            rate = -self.config.quadrotor.max_descent_rate
            return QuadrotorCommand(
                vertical_mode=VerticalMode.CLIMB_RATE, climb_rate=rate, yaw=yaw, **horizontal
            )
        return QuadrotorCommand(vertical_mode=VerticalMode.LAND, yaw=yaw, **horizontal)

    def _control_command(self) -> QuadrotorCommand:
        yaw = self._state.yaw
        if not self._armed:
            return QuadrotorCommand(armed=False)
        if self._takeoff_height is not None:
            return QuadrotorCommand(height=self._takeoff_height, yaw=yaw)
        behaviour = self._mode.behaviour
        if behaviour is Behaviour.LAND:
            return self._landing_command()
        target = self._flight_target()
        if behaviour in (Behaviour.AUTO, Behaviour.RTL) and self._nav_landing:
            return self._landing_command(target)
        if target is None:
            if behaviour is Behaviour.GUIDED and self._yaw_override is not None:
                yaw = self._yaw_override  # CONDITION_YAW while holding
            return QuadrotorCommand(
                height=0.0 if self._state.landed else self._hold_height, yaw=yaw
            )
        command = command_for(
            target, self._state, self._hold_height, self._limits(), self._guidance, self._dt
        )
        if self._state.landed:
            # ArduPilot GUIDED needs NAV_TAKEOFF; AUTO takes off by its items, PX4
            # OFFBOARD when the target asks to go up.
            lifts = behaviour is Behaviour.AUTO or (
                self._is_px4 and behaviour is Behaviour.OFFBOARD
            )
            up = (command.vertical_mode is VerticalMode.ALTITUDE and command.height > 0.0) or (
                command.vertical_mode is VerticalMode.CLIMB_RATE and command.climb_rate > 0.0
            )
            if not (lifts and up):
                return QuadrotorCommand(height=0.0, yaw=yaw)
            return QuadrotorCommand(vertical_mode=command.vertical_mode, height=command.height,
                                    climb_rate=command.climb_rate, yaw=yaw)  # fmt: skip
        return command

    def _on_touchdown(self, now: float) -> None:
        self._landed_since = now
        self._hold_height = 0.0
        if self._nav_landing and self._mode.behaviour in (Behaviour.AUTO, Behaviour.RTL):
            self._run_navigator()  # the land item completes at touchdown, before a disarm
        if not self._is_px4:
            self._target = None

    def _check_takeoff_complete(self) -> None:
        target = self._takeoff_height
        if target is None or self._state.landed:
            return
        if self._state.height >= target - self.config.takeoff_tolerance:
            self._takeoff_height = None
            self._hold_height = target
            if self._is_px4:
                self._enter_mode(self._mode_named("AUTO.LOITER"))
                self._hold_height = target

    def _check_setpoint_timeout(self, now: float) -> None:
        if self._is_px4:
            if (
                self._mode.behaviour is Behaviour.OFFBOARD
                and self._armed
                and not self._offboard_signal_ok(now)
            ):
                self._start_offboard_failsafe(now)
            return
        target = self._target
        if target is None or now - target.time <= self._params.get("GUID_TIMEOUT"):
            return
        # ModeGuided: velocity and acceleration targets stop, an attitude target levels
        # and holds its climb rate at zero; a position target has no timeout.
        if isinstance(target, AttitudeTarget):
            self._target = AttitudeTarget(0.0, 0.0, self._state.yaw, climb_rate=0.0, time=math.inf)
        elif target.has_position and (target.has_velocity or target.has_acceleration):
            self._target = Trajectory(position=target.position, yaw=target.yaw, time=math.inf)
        elif not target.has_position:
            self._target = None
            self._hold_height = self._state.height

    def _start_offboard_failsafe(self, now: float) -> None:
        self._text(_SEVERITY_CRITICAL, "Failsafe: no offboard signal, holding")
        self._enter_mode(self._mode_named("AUTO.LOITER"))
        self._failsafe_action_at = now + self._params.get("COM_FAIL_ACT_T")

    def _check_failsafe_action(self, now: float) -> None:
        if self._failsafe_action_at is None or now + 1e-9 < self._failsafe_action_at:
            return
        self._failsafe_action_at = None
        if int(self._params.get("COM_OBL_RC_ACT")) == 4 and not self._state.landed:
            self._text(_SEVERITY_CRITICAL, "Failsafe: no offboard signal, landing")
            self._enter_mode(self._mode_named("AUTO.LAND"))

    def _check_auto_disarm(self, now: float) -> None:
        if not self._armed or not self._state.landed or self._takeoff_height is not None:
            return
        if self._landed_since is None:
            self._landed_since = now
        behaviour = self._mode.behaviour
        if self._is_px4:
            name = "COM_DISARM_LAND" if self._taken_off_since_arming else "COM_DISARM_PRFLT"
            reason = (
                "Disarmed by landing"
                if self._taken_off_since_arming
                else "Disarmed by auto preflight disarming"
            )
        elif behaviour is Behaviour.LAND or (self._nav_landing and self._taken_off_since_arming):
            self._disarm("Disarming motors")  # ArduPilot disarms at touchdown when landing
            return
        else:
            name, reason = "DISARM_DELAY", "Disarming motors"
        delay = self._params.get(name)
        if delay > 0.0 and now - self._landed_since + 1e-9 >= delay:
            self._disarm(reason)

    # ------------------------------------------------------------------ fence

    def _fence_changed(self) -> None:
        items = self._missions[mavlink2.MAV_MISSION_TYPE_FENCE].items
        try:
            self._fence = build_fence(items, self.config.home)
        except FenceError:
            self._fence = Fence()

    def _validate_fence(self, items: list[MissionItem]) -> str | None:
        try:
            build_fence(items, self.config.home)
        except FenceError as error:
            return str(error)
        return None

    def _fence_enabled(self) -> bool:
        if self._is_px4:
            return bool(self._fence.zones) and self._params.get("GF_ACTION") != 0
        return bool(self._params.get("FENCE_ENABLE"))

    def _fence_breached_now(self) -> bool:
        p = self._state.position_ned
        point = (float(p[0]), float(p[1]))
        if self._is_px4:
            return bool(self._fence.zones) and self._fence.breached_px4(point)
        if not self._params.get("FENCE_ENABLE"):
            return False
        kinds = int(self._params.get("FENCE_TYPE"))
        breach = bool(kinds & 1) and self._state.height > self._params.get("FENCE_ALT_MAX")
        breach |= bool(kinds & 2) and math.hypot(*point) > self._params.get("FENCE_RADIUS")
        breach |= bool(kinds & 4) and self._fence.breached_ardupilot(point)
        return breach

    def _check_fence(self, now: float) -> None:
        """ArduPilot ``Copter::fence_check`` (FENCE_ACTION), PX4 navigator geofence
        (GF_ACTION): act once per breach, while armed and flying."""
        breached = self._armed and not self._state.landed and self._fence_breached_now()
        if not breached:
            self._fence_breached = False
            return
        if self._fence_breached:
            return
        self._fence_breached = True
        if self._is_px4:
            action = int(self._params.get("GF_ACTION"))
            if action == 0:
                return
            self._text(_SEVERITY_CRITICAL, "Geofence breached")
            name = {2: "AUTO.LOITER", 3: "AUTO.RTL", 5: "AUTO.LAND"}.get(action)
        else:
            action = int(self._params.get("FENCE_ACTION"))
            self._text(_SEVERITY_CRITICAL, "Fence Breached")
            name = {0: None, 2: "LAND", 4: "BRAKE"}.get(action, "RTL")
        if name is not None:
            self._enter_mode(self._mode_named(name))

    # ------------------------------------------------------------------ arming, modes

    def _arm(self, now: float) -> None:
        self._armed = True
        self._landed_since = now
        self._taken_off_since_arming = False
        if self._mode.behaviour is Behaviour.TAKEOFF and self._takeoff_height is None:
            self._takeoff_height = self._params.get("MIS_TAKEOFF_ALT")
        self._text(
            _SEVERITY_INFO, "Arming motors" if not self._is_px4 else "Armed by external command"
        )
        if not self._is_px4:  # Copter sets home at arming (AP_AHRS::set_home broadcasts it)
            self._send(home_position(self._context()))

    def _disarm(self, reason: str) -> None:
        self._armed = False
        self._takeoff_height = None
        self._failsafe_action_at = None
        self._landed_since = None
        self._nav_landing = False
        if not self._is_px4:
            self._target = None
        self._text(_SEVERITY_INFO, reason)

    def _enter_mode(self, mode: FlightMode) -> None:
        """Switch mode (no checks); user-requested switches also end a failsafe hold."""
        if mode == self._mode:
            return
        previous = self._mode
        self._mode = mode
        self._failsafe_action_at = None
        self._hold_height = 0.0 if self._state.landed else self._state.height
        self._hold_target = None
        self._nav_landing = False
        self._nav_target = None
        self._guidance.reset()
        if mode.behaviour is not Behaviour.TAKEOFF and previous.behaviour in (
            Behaviour.TAKEOFF,
            Behaviour.GUIDED,
        ):
            self._takeoff_height = None
        if mode.behaviour is Behaviour.TAKEOFF:
            self._takeoff_height = self._takeoff_height or self._params.get("MIS_TAKEOFF_ALT")
        if mode.behaviour is Behaviour.GUIDED:
            self._target = None  # ArduPilot GUIDED starts by stopping at the current spot
            self._yaw_override = None
        if mode.behaviour is Behaviour.AUTO:
            if self._navigator.finished:
                self._navigator.restart()
            else:
                self._navigator.set_current(self._navigator.current)
        if mode.behaviour is Behaviour.RTL:
            self._nav_rtl_pending = True

    def _arming_problem(self, now: float) -> str | None:
        mode = self._mode
        if self._is_px4:
            if not mode.allows_arming:
                return f"Arming denied: {mode.name} prevents arming"
            if mode.needs_manual_control and not self.config.manual_control:
                return "Arming denied: no manual control input"
            if mode.behaviour is Behaviour.OFFBOARD and not self._offboard_signal_ok(now):
                return "Arming denied: no offboard signal"
            if mode.behaviour is Behaviour.AUTO and not self._navigator.valid:
                return "Arming denied: no valid mission"
            return None
        if not mode.allows_arming:
            return "Arm: Mode not armable"
        return None

    def _mode_refusal(self, mode: FlightMode, now: float) -> str | None:
        """Why the flavour refuses to enter ``mode`` now (None: it may)."""
        if self._is_px4:
            if mode.needs_manual_control and not self.config.manual_control:
                return f"Switching to {mode.name} denied: no manual control"
            if mode.behaviour is Behaviour.OFFBOARD and not self._offboard_signal_ok(now):
                return "Switching to Offboard denied: no offboard signal"
            if mode.behaviour is Behaviour.AUTO and not self._navigator.valid:
                return "Switching to Mission denied: no valid mission"
            return None
        if mode.behaviour is Behaviour.AUTO:  # ModeAuto::init
            if not self._navigator.valid:
                return "Mode change to AUTO failed: no mission"
            if self._armed and self._state.landed and not self._navigator.starts_with_takeoff():
                return "Auto: Missing Takeoff Cmd"
        return None

    def _request_mode(self, mode: FlightMode | None, label: str, now: float) -> int:
        """Apply the flavour's mode-change rules; returns a MAV_RESULT."""
        if mode is None:
            if self._is_px4:
                self._text(_SEVERITY_CRITICAL, f"Switching to {label} is not emulated")
            else:
                self._text(_SEVERITY_WARNING, f"Mode change to {label} failed: not emulated")
            return self._refused()
        if mode == self._mode:
            return ACCEPTED
        problem = self._mode_refusal(mode, now)
        if problem is not None:
            self._text(_SEVERITY_CRITICAL if self._is_px4 else _SEVERITY_WARNING, problem)
            return TEMPORARILY_REJECTED if self._is_px4 else self._refused()
        if self._is_px4 and mode.behaviour is Behaviour.TAKEOFF and not self._state.landed:
            self._takeoff_height = max(self._state.height, self._params.get("MIS_TAKEOFF_ALT"))
        self._enter_mode(mode)
        return ACCEPTED

    def _mode_from_request(self, base_mode: int, custom_mode: int) -> tuple[FlightMode | None, str]:
        if self._is_px4:
            main, sub = px4_decode(custom_mode)
            label = f"main mode {main} sub mode {sub}"
            return find_px4_mode(main, sub), label
        return find_ardupilot_mode(custom_mode), ARDUPILOT_MODE_NAMES.get(
            custom_mode, f"mode {custom_mode}"
        )

    def _set_mode(self, base_mode: int, custom_mode: int, now: float) -> int:
        if not base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            if self._is_px4:
                self._text(_SEVERITY_CRITICAL, "Unsupported base mode without custom mode")
                return TEMPORARILY_REJECTED
            return mavlink2.MAV_RESULT_DENIED
        mode, label = self._mode_from_request(base_mode, custom_mode)
        return self._request_mode(mode, label, now)

    # ------------------------------------------------------------------ targets

    def _set_guided_target(self, target: object, now: float) -> None:
        """A GUIDED / OFFBOARD target from the GCS (a new kind resets the integrators)."""
        if type(target) is not type(self._target):
            self._guidance.reset()
        if self._takeoff_height is not None and not self._is_px4:
            self._takeoff_height = None  # a target ends the guided takeoff (new sub-mode)
            self._hold_height = self._state.height
        self._target = target
        if isinstance(target, Trajectory) and math.isfinite(target.yaw):
            self._yaw_override = None

    def _hold_position(self, now: float) -> None:
        """ArduPilot ``ModeGuided::init(true)``: stop and hold where the vehicle is."""
        p = self._state.position_ned
        self._set_guided_target(
            Trajectory(position=(float(p[0]), float(p[1]), float(p[2])), time=now), now
        )

    def _set_mission_current(self, seq: int) -> bool:
        protocol = self._missions[mavlink2.MAV_MISSION_TYPE_MISSION]
        if seq == 0 and protocol.first_seq == 1:
            seq = 1  # ArduPilot: item 0 is home, flying resumes at 1
        if not self._navigator.set_current(seq):
            return False
        protocol.current_seq = seq
        self._send_now(mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT)
        return True

    def _mission_changed(self) -> None:
        protocol = self._missions[mavlink2.MAV_MISSION_TYPE_MISSION]
        self._navigator.load(protocol.items, protocol.first_seq)
        protocol.current_seq = self._navigator.current

    def _rally_changed(self) -> None:
        home = self.config.home
        points = []
        for item in self._missions[mavlink2.MAV_MISSION_TYPE_RALLY].items:
            north, east, _ = home.to_ned(item.latitude_deg, item.longitude_deg, home.altitude_m)
            points.append((north, east))
        self._navigator.rally = points
