"""Static configuration of an emulated MAVLink vehicle (frozen dataclasses)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicles.flight_modes import Autopilot
from vehicles.geo import HomeLocation
from vehicles.mavlink_params import ParamEncoding, ParamTable, default_specs
from vehicles.quadrotor import QuadrotorParams
from vehicles.rover import RoverParams

__all__ = ["MAX_STREAM_RATE_HZ", "VEHICLE_KINDS", "StreamRates", "VehicleConfig"]

VEHICLE_KINDS = ("copter", "rover")
"""What an emulated vehicle is: a quadrotor or a skid-steer ground rover."""

MAX_STREAM_RATE_HZ = 200.0
"""Highest stream rate accepted anywhere (simulation Hz)."""


@dataclass(frozen=True)
class StreamRates:
    """Default stream rates in Hz of simulation time (0 disables a stream)."""

    heartbeat: float = 1.0
    sys_status: float = 1.0
    extended_sys_state: float = 2.0
    attitude: float = 20.0
    local_position_ned: float = 20.0
    global_position_int: float = 20.0
    gps_raw_int: float = 1.0
    vfr_hud: float = 4.0
    home_position: float = 0.0
    mission_current: float = 1.0
    ekf_status_report: float = 1.0
    ahrs2: float = 4.0
    estimator_status: float = 0.0

    def __post_init__(self) -> None:
        for spec in fields(self):
            value = getattr(self, spec.name)
            if (
                not isinstance(value, int | float)
                or not math.isfinite(value)
                or not 0.0 <= value <= MAX_STREAM_RATE_HZ
            ):
                raise ValueError(
                    f"StreamRates.{spec.name} must be in 0..{MAX_STREAM_RATE_HZ:g} Hz, "
                    f"got {value!r}"
                )
            object.__setattr__(self, spec.name, float(value))

    @classmethod
    def for_autopilot(cls, autopilot: Autopilot) -> StreamRates:
        """Rates resembling the flavour's defaults on a companion-computer link: ArduPilot's
        EKF_STATUS_REPORT (stream EXTRA3) and AHRS2 (EXTRA1), PX4's ESTIMATOR_STATUS and
        HOME_POSITION at 0.5 Hz (``Mavlink::configure_streams_to_default``); ArduPilot
        sends HOME_POSITION when home is set (``AP_AHRS::set_home``), not as a stream."""
        if autopilot is Autopilot.PX4:
            return cls(
                sys_status=2.0,
                extended_sys_state=5.0,
                attitude=50.0,
                local_position_ned=30.0,
                global_position_int=30.0,
                gps_raw_int=2.0,
                home_position=0.5,
                ekf_status_report=0.0,
                ahrs2=0.0,
                estimator_status=0.5,
            )
        return cls()

    def by_message_id(self) -> dict[int, float]:
        """Rates keyed by MAVLink message id."""
        return {
            mavlink2.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            mavlink2.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            mavlink2.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            mavlink2.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            mavlink2.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
            mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT: self.ekf_status_report,
            mavlink2.MAVLINK_MSG_ID_AHRS2: self.ahrs2,
            mavlink2.MAVLINK_MSG_ID_ESTIMATOR_STATUS: self.estimator_status,
        }


@dataclass(frozen=True)
class VehicleConfig:
    """Static configuration of one emulated vehicle.

    ``params`` overrides the flavour's parameter defaults (names as in
    :mod:`vehicles.mavlink_params`); it may be given as a mapping and is stored
    as a sorted tuple of pairs.  ``home`` is the local NED origin.
    ``manual_control`` says whether an RC/joystick is present (PX4 only allows
    POSCTL/ALTCTL with one).
    """

    system_id: int = 1
    autopilot: Autopilot = Autopilot.ARDUPILOT
    component_id: int = 1
    home: HomeLocation = field(default_factory=HomeLocation)
    initial_yaw: float = 0.0
    quadrotor: QuadrotorParams = field(default_factory=QuadrotorParams)
    stream_rates: StreamRates | None = None
    params: Mapping[str, float] | tuple[tuple[str, float], ...] = ()
    manual_control: bool = False
    takeoff_tolerance: float = 0.1
    vehicle: str = "copter"
    rover: RoverParams = field(default_factory=RoverParams)
    signing_key: bytes | None = field(default=None, repr=False)
    """MAVLink 2 signing key (32 bytes) the vehicle boots with, as ArduPilot keeps one in
    its storage; ``None``: unsigned until a SETUP_SIGNING.  Never shown in a repr."""

    def __post_init__(self) -> None:
        key = self.signing_key
        if key is not None and (not isinstance(key, bytes) or len(key) != 32):
            raise ValueError("VehicleConfig.signing_key must be 32 bytes (the key is not shown)")
        if self.vehicle not in VEHICLE_KINDS:
            raise ValueError(
                f"VehicleConfig.vehicle must be one of {VEHICLE_KINDS}, got {self.vehicle!r}"
            )
        if self.vehicle == "rover" and self.autopilot is not Autopilot.ARDUPILOT:
            raise ValueError(
                "VehicleConfig.vehicle 'rover' is emulated in the ArduPilot flavour only, "
                f"got autopilot {self.autopilot.value!r}"
            )
        if not isinstance(self.rover, RoverParams):
            raise ValueError(f"VehicleConfig.rover must be RoverParams, got {self.rover!r}")
        for name in ("system_id", "component_id"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= 255:
                raise ValueError(f"VehicleConfig.{name} must be an int in 1..255, got {value!r}")
        if not isinstance(self.autopilot, Autopilot):
            raise ValueError(
                f"VehicleConfig.autopilot must be an Autopilot, got {self.autopilot!r}"
            )
        if not isinstance(self.home, HomeLocation):
            raise ValueError(f"VehicleConfig.home must be a HomeLocation, got {self.home!r}")
        if not isinstance(self.quadrotor, QuadrotorParams):
            raise ValueError(
                f"VehicleConfig.quadrotor must be QuadrotorParams, got {self.quadrotor!r}"
            )
        if self.stream_rates is not None and not isinstance(self.stream_rates, StreamRates):
            raise ValueError(
                f"VehicleConfig.stream_rates must be StreamRates or None, got {self.stream_rates!r}"
            )
        if not isinstance(self.initial_yaw, int | float) or not math.isfinite(self.initial_yaw):
            raise ValueError(f"VehicleConfig.initial_yaw must be finite, got {self.initial_yaw!r}")
        tolerance = self.takeoff_tolerance
        if not isinstance(tolerance, int | float) or not 0.0 < tolerance <= 5.0:
            raise ValueError(
                f"VehicleConfig.takeoff_tolerance must be in (0, 5], got {tolerance!r}"
            )
        pairs = self.params.items() if isinstance(self.params, Mapping) else self.params
        try:
            items = tuple(sorted((str(name), value) for name, value in pairs))
        except (TypeError, ValueError):
            raise ValueError(
                f"VehicleConfig.params must map names to numbers, got {self.params!r}"
            ) from None
        object.__setattr__(self, "params", items)
        # Fails with a message naming the parameter if a name or value is bad.
        self.make_param_table()

    def make_param_table(self) -> ParamTable:
        """A fresh parameter table with this configuration's overrides applied."""
        encoding = (
            ParamEncoding.C_CAST
            if self.autopilot is Autopilot.ARDUPILOT
            else ParamEncoding.BYTEWISE
        )
        specs = default_specs(self.autopilot, rover=self.vehicle == "rover")
        table = ParamTable(specs, encoding, dict(self.params))
        sysid_name = "SYSID_THISMAV" if self.autopilot is Autopilot.ARDUPILOT else "MAV_SYS_ID"
        table.set(sysid_name, float(self.system_id), internal=True)
        return table

    @property
    def rates(self) -> StreamRates:
        """The stream rates in effect (explicit or the flavour's defaults)."""
        return self.stream_rates or StreamRates.for_autopilot(self.autopilot)
