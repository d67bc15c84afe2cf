"""MAVLink 2 emulator of an ArduPilot Rover (skid steering): the protocol state machine.

:class:`MavlinkRover` is :class:`~vehicles.mavlink_vehicle.MavlinkVehicle` with a rover's
flight logic: HEARTBEAT type MAV_TYPE_GROUND_ROVER, the Rover's mode numbers (MANUAL at
boot, ACRO, STEERING, HOLD, LOITER, GUIDED), arming in any of them and disarming at any
time (it is on the ground), no take-off or landing (MAV_CMD_NAV_TAKEOFF and NAV_LAND are
UNSUPPORTED, as on Rover), and GUIDED driven by SET_POSITION_TARGET_LOCAL_NED the way
Rover's GUIDED mode reads it (:func:`~vehicles.mavlink_setpoints.parse_rover_setpoint`):
forward speed plus turn rate, speed plus heading, or a velocity vector to steer along.
A GUIDED target older than GUID_TIMEOUT (3 s on the real Rover) stops the rover, with a
STATUSTEXT, and it stays in GUIDED.  Streams, parameters, commands and links are the
copter emulator's.  ``vehicles/README_mavlink.md`` lists what differs from the firmware.
"""

from __future__ import annotations

from dataclasses import replace

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicles.flight_modes import (
    ROVER_MODE_NAMES,
    Behaviour,
    FlightMode,
    find_rover_mode,
    rover_mode_by_name,
)
from vehicles.mavlink_config import VehicleConfig
from vehicles.mavlink_setpoints import (
    RoverSetpoint,
    parse_rover_setpoint,
    rover_ignores_acceleration,
)
from vehicles.mavlink_telemetry import LandedState, TelemetryContext
from vehicles.mavlink_vehicle import MavlinkVehicle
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
        for command in (mavlink2.MAV_CMD_NAV_TAKEOFF, mavlink2.MAV_CMD_NAV_LAND):
            del self._command_handlers[command]  # UNSUPPORTED, as on Rover

    @property
    def landed_state(self) -> int:
        """A ground vehicle is always on the ground."""
        return LandedState.ON_GROUND

    @property
    def setpoint(self) -> RoverSetpoint | None:
        """The GUIDED target being driven, if any."""
        return self._rover_setpoint

    def _context(self) -> TelemetryContext:
        return replace(super()._context(), mav_type=mavlink2.MAV_TYPE_GROUND_ROVER)

    def _mode_from_request(self, base_mode: int, custom_mode: int) -> tuple[FlightMode | None, str]:
        return find_rover_mode(custom_mode), ROVER_MODE_NAMES.get(
            custom_mode, f"mode {custom_mode}"
        )

    def _enter_mode(self, mode: FlightMode) -> None:
        if mode != self._mode:
            self._rover_setpoint = None  # GUIDED starts stopped; the other modes stop
        super()._enter_mode(mode)

    def _disarm(self, reason: str) -> None:
        self._rover_setpoint = None
        super()._disarm(reason)

    def _advance(self) -> None:
        self._state = self._rover_model.step(self._state, self._drive_command())  # type: ignore[arg-type]
        self._time += self._dt
        target = self._rover_setpoint
        timeout = self._params.get("GUID_TIMEOUT")
        if target is not None and self._time - target.time > timeout:
            self._rover_setpoint = None
            self._text(
                mavlink2.MAV_SEVERITY_WARNING, f"target not received for {timeout:g} s, stopping"
            )

    def _drive_command(self) -> RoverCommand:
        target = self._rover_setpoint
        if not self._armed or self._mode.behaviour is not Behaviour.GUIDED or target is None:
            return RoverCommand()  # stop: no target, or sticks centred in a manual mode
        return RoverCommand(target.speed, target.yaw_rate, target.heading)

    def _on_set_position_target_local_ned(
        self, message: mavlink2.MAVLink_message, now: float
    ) -> None:
        if not self._for_us(message.target_system, message.target_component):
            self.counters.not_for_us += 1
            return
        if self._mode.behaviour is not Behaviour.GUIDED:
            self.counters.setpoints_ignored += 1
            return
        if not rover_ignores_acceleration(message):
            self.counters.setpoints_ignored += 1
            self._text(
                mavlink2.MAV_SEVERITY_INFO,
                "Setpoint ignored: acceleration must be ignored",
            )
            return
        setpoint = parse_rover_setpoint(message, self._state.yaw, self._params.get("WP_SPEED"), now)
        if setpoint is None:
            self.counters.setpoints_ignored += 1
            return
        self._rover_setpoint = setpoint


def make_vehicle(config: VehicleConfig, start_time: float = 0.0) -> MavlinkVehicle:
    """The emulator of ``config.vehicle``: a :class:`MavlinkRover` or a copter."""
    if config.vehicle == "rover":
        return MavlinkRover(config, start_time)
    return MavlinkVehicle(config, start_time)
