"""MAVLink 2 emulator of an ArduPilot Rover (skid steering): the protocol state machine.

:class:`MavlinkRover` is :class:`~vehicles.mavlink_vehicle.MavlinkVehicle` with a rover's
flight logic: HEARTBEAT type MAV_TYPE_GROUND_ROVER, the Rover's mode numbers (MANUAL at
boot, ACRO, STEERING, HOLD, LOITER, AUTO, RTL, GUIDED), arming in any of them and disarming
at any time (it is on the ground), no take-off or landing (MAV_CMD_NAV_TAKEOFF and NAV_LAND
are UNSUPPORTED, as on Rover), and GUIDED driven by SET_POSITION_TARGET_LOCAL_NED and
_GLOBAL_INT the way Rover's GUIDED mode reads them
(:func:`~vehicles.mavlink_setpoints.parse_rover_setpoint`,
:func:`~vehicles.mavlink_setpoints.rover_position_target`): forward speed plus turn rate,
speed plus heading, a velocity vector to steer along, or a destination to drive to
(``ModeGuided::set_desired_location``: at WP_SPEED, turning on the spot first when it
points more than 60 degrees away, WP_PIVOT_ANGLE; stopped within WP_RADIUS).  A speed or
heading target older than GUID_TIMEOUT (3 s on the real Rover) stops the rover, with a
STATUSTEXT, and it stays in GUIDED; a destination does not time out.  AUTO drives the
uploaded mission's waypoints (``Rover/mode_auto.cpp``), RTL drives home.  Streams,
parameters, commands, missions and links are the copter emulator's.
``vehicles/README_mavlink.md`` lists what differs from the firmware.
"""

from __future__ import annotations

import math
from dataclasses import replace

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicles.flight_modes import (
    ROVER_MODE_NAMES,
    Behaviour,
    FlightMode,
    find_rover_mode,
    rover_mode_by_name,
)
from vehicles.guidance import Trajectory
from vehicles.mavlink_config import VehicleConfig
from vehicles.mavlink_setpoints import (
    RoverSetpoint,
    SetpointContext,
    parse_rover_setpoint,
    rover_ignores_acceleration,
    rover_position_target,
)
from vehicles.mavlink_telemetry import LandedState, TelemetryContext
from vehicles.mavlink_vehicle import MavlinkVehicle
from vehicles.navigator import NavParams
from vehicles.quadrotor import wrap_angle
from vehicles.rover import RoverCommand, RoverModel, RoverState

__all__ = ["MavlinkRover", "make_vehicle"]


class MavlinkRover(MavlinkVehicle):
    """One emulated ArduPilot Rover (protocol + driving logic + :class:`RoverModel`)."""

    def __init__(self, config: VehicleConfig, start_time: float = 0.0) -> None:
        if config.vehicle != "rover":
            raise ValueError(
                f"MavlinkRover needs VehicleConfig.vehicle 'rover', got {config.vehicle!r}"
            )
        super().__init__(config, start_time)
        self._rover_model = RoverModel(config.rover)
        self._dt = config.rover.dt
        self._state = RoverState(yaw=config.initial_yaw)  # type: ignore[assignment]
        self._mode = rover_mode_by_name("MANUAL")
        self._rover_setpoint: RoverSetpoint | None = None
        self._destination: tuple[float, float] | None = None
        for command in (mavlink2.MAV_CMD_NAV_TAKEOFF, mavlink2.MAV_CMD_NAV_LAND):
            del self._command_handlers[command]  # UNSUPPORTED, as on Rover
        # No rover fence is emulated (and no FENCE_* parameters): the command is refused.
        del self._command_handlers[mavlink2.MAV_CMD_DO_FENCE_ENABLE]

    @property
    def landed_state(self) -> int:
        """A ground vehicle is always on the ground."""
        return LandedState.ON_GROUND

    @property
    def setpoint(self) -> RoverSetpoint | None:
        """The GUIDED speed / heading target being driven, if any."""
        return self._rover_setpoint

    @property
    def destination(self) -> tuple[float, float] | None:
        """The GUIDED destination (north, east, m) being driven to, if any."""
        return self._destination

    def _context(self) -> TelemetryContext:
        return replace(super()._context(), mav_type=mavlink2.MAV_TYPE_GROUND_ROVER)

    def _fence_enabled(self) -> bool:
        return False

    def _mode_named(self, name: str) -> FlightMode:
        return rover_mode_by_name(name)

    def _mode_from_request(self, base_mode: int, custom_mode: int) -> tuple[FlightMode | None, str]:
        return find_rover_mode(custom_mode), ROVER_MODE_NAMES.get(
            custom_mode, f"mode {custom_mode}"
        )

    def _mode_refusal(self, mode: FlightMode, now: float) -> str | None:
        if mode.behaviour is Behaviour.AUTO and not self._navigator.valid:
            return "No Mission. Can't set AUTO."  # Rover ModeAuto::_enter
        return None

    def _nav_params(self) -> NavParams:
        radius = self._params.get("WP_RADIUS")
        speed = self._params.get("WP_SPEED")
        return NavParams(speed, max(radius, 0.05), math.inf, 0.0, 0.0)

    def _enter_mode(self, mode: FlightMode) -> None:
        if mode != self._mode:
            self._rover_setpoint = None  # GUIDED starts stopped; the other modes stop
            self._destination = None
        super()._enter_mode(mode)

    def _disarm(self, reason: str) -> None:
        self._rover_setpoint = None
        self._destination = None
        super()._disarm(reason)

    def _advance(self) -> None:
        if self._mode.behaviour in (Behaviour.AUTO, Behaviour.RTL) and self._armed:
            self._run_navigator()
        self._state = self._rover_model.step(self._state, self._drive_command())  # type: ignore[arg-type]
        self._time += self._dt
        target = self._rover_setpoint
        timeout = self._params.get("GUID_TIMEOUT")
        if target is not None and self._time - target.time > timeout:
            self._rover_setpoint = None
            self._text(
                mavlink2.MAV_SEVERITY_WARNING, f"target not received for {timeout:g} s, stopping"
            )
        if self._destination is not None and self._distance_to(
            self._destination
        ) <= self._params.get("WP_RADIUS"):
            self._destination = None
            self._text(mavlink2.MAV_SEVERITY_INFO, "Reached destination")

    def _distance_to(self, point: tuple[float, float]) -> float:
        return math.hypot(point[0] - self._state.north, point[1] - self._state.east)

    def _drive_to(self, point: tuple[float, float], speed: float) -> RoverCommand:
        """AR_WPNav in short: head for the point, pivot first beyond WP_PIVOT_ANGLE (60 deg),
        slow down within the last metre."""
        bearing = math.atan2(point[1] - self._state.east, point[0] - self._state.north)
        error = abs(wrap_angle(bearing - self._state.yaw))
        if error > math.radians(60.0):
            return RoverCommand(0.0, 0.0, bearing)
        distance = self._distance_to(point)
        return RoverCommand(min(speed, distance) * math.cos(error), 0.0, bearing)

    def _drive_command(self) -> RoverCommand:
        if not self._armed:
            return RoverCommand()
        behaviour = self._mode.behaviour
        speed = self._navigator.speed or self._params.get("WP_SPEED")
        if behaviour in (Behaviour.AUTO, Behaviour.RTL):
            target = self._nav_target
            if target is None or self._nav_landing or not target.has_position:
                return RoverCommand()
            point = (target.position[0], target.position[1])
            if self._distance_to(point) <= self._params.get("WP_RADIUS"):
                return RoverCommand()
            return self._drive_to(point, target.speed or speed)
        if behaviour is not Behaviour.GUIDED:
            return RoverCommand()  # stop: sticks centred in a manual mode, HOLD, LOITER
        if self._destination is not None:
            return self._drive_to(self._destination, speed)
        target = self._rover_setpoint
        if target is None:
            return RoverCommand()
        return RoverCommand(target.speed, target.yaw_rate, target.heading)

    def _set_guided_target(self, target: object, now: float) -> None:
        if isinstance(target, Trajectory) and target.has_position:  # DO_REPOSITION
            self._destination = (target.position[0], target.position[1])
            self._rover_setpoint = None

    def _hold_position(self, now: float) -> None:
        self._destination = None
        self._rover_setpoint = None

    def _on_set_position_target(self, message: mavlink2.MAVLink_message, now: float) -> None:
        if not self._addressed(message):
            return
        kind = message.get_type()
        if kind == "SET_ATTITUDE_TARGET" or self._mode.behaviour is not Behaviour.GUIDED:
            self.counters.setpoints_ignored += 1
            return
        if not rover_ignores_acceleration(message):
            self.counters.setpoints_ignored += 1
            self._text(mavlink2.MAV_SEVERITY_INFO, "Setpoint ignored: acceleration must be ignored")
            return
        destination = rover_position_target(message, self._setpoint_context(now))
        if destination is not None:
            self._destination = destination
            self._rover_setpoint = None
            return
        if kind != "SET_POSITION_TARGET_LOCAL_NED":
            self.counters.setpoints_ignored += 1
            return
        setpoint = parse_rover_setpoint(message, self._state.yaw, self._params.get("WP_SPEED"), now)
        if setpoint is None:
            self.counters.setpoints_ignored += 1
            return
        self._destination = None
        self._rover_setpoint = setpoint

    def _setpoint_context(self, now: float) -> SetpointContext:
        return SetpointContext(
            self._ap,
            (self._state.north, self._state.east, 0.0),
            self._state.yaw,
            self.config.home,
            now,
        )


def make_vehicle(config: VehicleConfig, start_time: float = 0.0) -> MavlinkVehicle:
    """The emulator of ``config.vehicle``: a :class:`MavlinkRover` or a copter."""
    if config.vehicle == "rover":
        return MavlinkRover(config, start_time)
    return MavlinkVehicle(config, start_time)
