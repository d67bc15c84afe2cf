"""Parameter table of the MAVLink emulator, its on-the-wire encodings and the parameter
protocol (PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET answered with PARAM_VALUE).

Only parameters that change the emulator's behaviour exist (timeouts, failsafe
action, takeoff height, system id).  Names, units and defaults follow the real
autopilots unless a row says otherwise.  Values are kept as Python floats; integer
parameters are carried in ``PARAM_VALUE.param_value`` either C-cast (ArduPilot,
``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST``) or bytewise (PX4,
``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE``).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum, IntEnum

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicles.flight_modes import Autopilot

__all__ = [
    "ARDUPILOT_PARAMS",
    "PX4_PARAMS",
    "ROVER_PARAMS",
    "ParamEncoding",
    "ParamSpec",
    "ParamTable",
    "ParamType",
    "default_specs",
    "param_name",
]


class ParamType(IntEnum):
    """``MAV_PARAM_TYPE`` values used by the emulator."""

    UINT8 = 1
    INT8 = 2
    INT16 = 4
    INT32 = 6
    REAL32 = 9


class ParamEncoding(Enum):
    """How integer parameters travel in the float ``param_value`` field."""

    C_CAST = "c_cast"
    BYTEWISE = "bytewise"


_INT_FORMATS = {
    ParamType.UINT8: "<B",
    ParamType.INT8: "<b",
    ParamType.INT16: "<h",
    ParamType.INT32: "<i",
}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name (max 16 chars), default, type, inclusive range."""

    name: str
    default: float
    param_type: ParamType
    minimum: float
    maximum: float
    read_only: bool = False
    allowed: tuple[float, ...] | None = None
    """If set, the only accepted values (e.g. the implemented failsafe actions)."""
    description: str = ""

    def __post_init__(self) -> None:
        if not self.name or len(self.name) > 16 or not self.name.isascii():
            raise ValueError(f"ParamSpec.name must be 1..16 ASCII chars, got {self.name!r}")
        problem = self.check(self.default)
        if problem:
            raise ValueError(f"ParamSpec {self.name}: default {self.default!r}: {problem}")

    def check(self, value: float) -> str | None:
        """Why ``value`` is not acceptable, or ``None`` if it is."""
        if not isinstance(value, int | float) or not math.isfinite(value):
            return "not a finite number"
        if self.param_type is not ParamType.REAL32 and value != int(value):
            return "not an integer"
        if value < self.minimum or value > self.maximum:
            return f"outside {self.minimum:g}..{self.maximum:g}"
        if self.allowed is not None and value not in self.allowed:
            allowed = ", ".join(f"{a:g}" for a in self.allowed)
            return f"not one of the supported values {allowed}"
        return None


ARDUPILOT_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "GUID_TIMEOUT",
        3.0,
        ParamType.REAL32,
        0.1,
        5.0,
        description="s without a GUIDED velocity setpoint before the vehicle stops and holds",
    ),
    ParamSpec(
        "DISARM_DELAY",
        10.0,
        ParamType.INT8,
        0.0,
        127.0,
        description="s landed and armed before auto-disarm; 0 disables",
    ),
    ParamSpec(
        "SYSID_THISMAV",
        1.0,
        ParamType.INT16,
        1.0,
        255.0,
        read_only=True,
        description="MAVLink system id (set by the emulator configuration)",
    ),
    ParamSpec(
        "ARMING_CHECK",
        1.0,
        ParamType.INT32,
        0.0,
        float(2**24 - 1),  # a bitmask; larger integers are not exact in a C-cast float
        description="pre-arm checks bitmask, 1 = all, 0 = none (no sensor checks are emulated)",
    ),
    ParamSpec("WPNAV_SPEED", 1000.0, ParamType.REAL32, 20.0, 2000.0,
              description="cm/s, horizontal speed of AUTO, RTL and GUIDED position targets"),
    ParamSpec("WPNAV_RADIUS", 200.0, ParamType.REAL32, 5.0, 1000.0,
              description="cm, distance at which a waypoint counts as reached"),
    ParamSpec("WPNAV_SPEED_UP", 250.0, ParamType.REAL32, 10.0, 1000.0,
              description="cm/s, climb rate at full SET_ATTITUDE_TARGET thrust"),
    ParamSpec("WPNAV_SPEED_DN", 150.0, ParamType.REAL32, 10.0, 500.0,
              description="cm/s, descent rate at zero SET_ATTITUDE_TARGET thrust"),
    ParamSpec("RTL_ALT", 1500.0, ParamType.INT32, 200.0, 300000.0,
              description="cm above home RTL climbs to before returning (if lower)"),
    ParamSpec("RTL_ALT_FINAL", 0.0, ParamType.INT32, 0.0, 1000.0,
              description="cm above home RTL descends to at home; 0 lands"),
    ParamSpec("FENCE_ENABLE", 0.0, ParamType.INT8, 0.0, 1.0,
              description="1 enforces the fence (also MAV_CMD_DO_FENCE_ENABLE)"),
    ParamSpec("FENCE_TYPE", 7.0, ParamType.INT8, 0.0, 15.0,
              description="bitmask: 1 max altitude, 2 circle about home, 4 uploaded polygons and circles"),
    ParamSpec("FENCE_ACTION", 1.0, ParamType.INT8, 0.0, 5.0,
              description="on a breach: 0 report, 1 RTL or land, 2 land, 3 and 5 SmartRTL (as RTL) or land, 4 brake (hold) or land"),
    ParamSpec("FENCE_ALT_MAX", 100.0, ParamType.REAL32, 10.0, 1000.0,
              description="m above home of the maximum-altitude fence"),
    ParamSpec("FENCE_RADIUS", 300.0, ParamType.REAL32, 30.0, 10000.0,
              description="m, radius of the circular fence about home"),
)  # fmt: skip
"""Parameters of the ArduPilot flavour."""

PX4_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "COM_OF_LOSS_T",
        1.0,
        ParamType.REAL32,
        0.0,
        60.0,
        description="s without an offboard setpoint before the offboard-loss failsafe",
    ),
    ParamSpec(
        "COM_OBL_RC_ACT",
        4.0,
        ParamType.INT32,
        0.0,
        7.0,
        allowed=(4.0, 5.0),
        description="offboard-loss action after the hold delay: 4 Land, 5 Hold",
    ),
    ParamSpec(
        "COM_FAIL_ACT_T",
        5.0,
        ParamType.REAL32,
        0.0,
        25.0,
        description="s spent in Hold before a failsafe action is carried out",
    ),
    ParamSpec(
        "COM_DISARM_PRFLT",
        10.0,
        ParamType.REAL32,
        -1.0,
        20.0,
        description="s armed on the ground without taking off before auto-disarm; <=0 disables",
    ),
    ParamSpec(
        "COM_DISARM_LAND",
        2.0,
        ParamType.REAL32,
        -1.0,
        20.0,
        description="s after touchdown before auto-disarm; <=0 disables",
    ),
    ParamSpec(
        "MIS_TAKEOFF_ALT",
        2.5,
        ParamType.REAL32,
        0.0,
        80.0,
        description="m above home climbed to by AUTO.TAKEOFF",
    ),
    ParamSpec(
        "MAV_SYS_ID",
        1.0,
        ParamType.INT32,
        1.0,
        255.0,
        read_only=True,
        description="MAVLink system id (set by the emulator configuration)",
    ),
    ParamSpec("MPC_XY_CRUISE", 5.0, ParamType.REAL32, 0.1, 20.0,
              description="m/s, horizontal speed of missions, RTL and DO_REPOSITION"),
    ParamSpec("NAV_ACC_RAD", 10.0, ParamType.REAL32, 0.05, 200.0,
              description="m, horizontal distance at which a mission item counts as reached"),
    ParamSpec("NAV_MC_ALT_RAD", 0.8, ParamType.REAL32, 0.05, 200.0,
              description="m, vertical distance at which a mission item counts as reached"),
    ParamSpec("MPC_THR_HOVER", 0.5, ParamType.REAL32, 0.1, 0.8,
              description="hover thrust, the level SET_ATTITUDE_TARGET thrust is read against"),
    ParamSpec("RTL_RETURN_ALT", 60.0, ParamType.REAL32, 0.0, 150.0,
              description="m above home RTL climbs to before returning (if lower)"),
    ParamSpec("RTL_DESCEND_ALT", 30.0, ParamType.REAL32, 0.0, 100.0,
              description="m above home RTL descends to at home before landing"),
    ParamSpec("GF_ACTION", 2.0, ParamType.INT32, 0.0, 5.0, allowed=(0.0, 1.0, 2.0, 3.0, 5.0),
              description="on a geofence breach: 0 none, 1 warning, 2 Hold, 3 Return, 5 Land"),
)  # fmt: skip
"""Parameters of the PX4 flavour."""


ROVER_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "GUID_TIMEOUT",
        3.0,
        ParamType.REAL32,
        0.1,
        5.0,
        description="s without a GUIDED speed/turn target before the rover stops (the real "
        "Rover firmware has this fixed at 3 s; the emulator makes it settable)",
    ),
    ParamSpec(
        "WP_SPEED",
        2.0,
        ParamType.REAL32,
        0.0,
        100.0,
        description="m/s, cap on the speed of a GUIDED velocity target",
    ),
    ParamSpec(
        "SYSID_THISMAV",
        1.0,
        ParamType.INT16,
        1.0,
        255.0,
        read_only=True,
        description="MAVLink system id (set by the emulator configuration)",
    ),
    ParamSpec(
        "ARMING_CHECK",
        1.0,
        ParamType.INT32,
        0.0,
        float(2**24 - 1),
        description="pre-arm checks bitmask, 1 = all, 0 = none (no sensor checks are emulated)",
    ),
    ParamSpec(
        "WP_RADIUS",
        2.0,
        ParamType.REAL32,
        0.0,
        1000.0,
        description="m, distance at which a waypoint or a GUIDED position counts as reached",
    ),
    ParamSpec(
        "FRAME_CLASS",
        1.0,
        ParamType.INT8,
        1.0,
        1.0,
        read_only=True,
        description="1 = Rover (the only frame emulated)",
    ),
)
"""Parameters of the ArduPilot Rover flavour."""


def default_specs(autopilot: Autopilot, rover: bool = False) -> tuple[ParamSpec, ...]:
    """The parameter rows of an autopilot flavour (``rover``: ArduPilot Rover's)."""
    if rover:
        return ROVER_PARAMS
    return ARDUPILOT_PARAMS if autopilot is Autopilot.ARDUPILOT else PX4_PARAMS


class ParamTable:
    """Ordered parameter values with range checks and wire encoding."""

    def __init__(
        self,
        specs: tuple[ParamSpec, ...],
        encoding: ParamEncoding,
        overrides: Mapping[str, float] | None = None,
    ) -> None:
        self._specs = {spec.name: spec for spec in specs}
        self._order = [spec.name for spec in specs]
        self._values = {spec.name: float(spec.default) for spec in specs}
        self.encoding = encoding
        for name, value in (overrides or {}).items():
            spec = self._specs.get(name)
            if spec is None:
                raise ValueError(f"unknown parameter {name!r} (known: {', '.join(self._order)})")
            problem = spec.check(value)
            if problem:
                raise ValueError(f"parameter {name}={value!r}: {problem}")
            self._values[name] = float(value)

    def __len__(self) -> int:
        return len(self._order)

    def __contains__(self, name: object) -> bool:
        return name in self._specs

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names in index order."""
        return tuple(self._order)

    def spec(self, name: str) -> ParamSpec:
        """The row describing ``name``."""
        return self._specs[name]

    def index(self, name: str) -> int:
        """Index of ``name`` in PARAM_VALUE numbering."""
        return self._order.index(name)

    def name_at(self, index: int) -> str | None:
        """Name at ``index``, or ``None`` when out of range."""
        return self._order[index] if 0 <= index < len(self._order) else None

    def get(self, name: str) -> float:
        """Current value of ``name``."""
        return self._values[name]

    def set(self, name: str, value: float, *, internal: bool = False) -> str | None:
        """Set ``name``; returns why the value was refused, or ``None`` on success.

        ``internal`` allows writing read-only rows (used for values the emulator
        owns, such as the system id).
        """
        spec = self._specs.get(name)
        if spec is None:
            return "unknown parameter"
        if spec.read_only and not internal:
            return "read-only"
        problem = spec.check(value)
        if problem:
            return problem
        self._values[name] = float(value)
        return None

    # ------------------------------------------------------------------ protocol

    def value_message(self, name: str) -> mavlink2.MAVLink_message:
        """PARAM_VALUE of ``name``."""
        return mavlink2.MAVLink_param_value_message(
            name.encode("ascii"),
            self.encode(name),
            int(self.spec(name).param_type),
            len(self),
            self.index(name),
        )

    def value_messages(self) -> list[mavlink2.MAVLink_message]:
        """PARAM_VALUE of every parameter (the answer to PARAM_REQUEST_LIST)."""
        return [self.value_message(name) for name in self._order]

    def read_request(self, param_id: str | bytes, index: int) -> mavlink2.MAVLink_message | None:
        """PARAM_VALUE answering PARAM_REQUEST_READ (by index when >= 0); None if unknown."""
        name = self.name_at(index) if index >= 0 else param_name(param_id)
        return self.value_message(name) if name is not None and name in self else None

    def set_request(
        self, param_id: str | bytes, wire_value: float
    ) -> tuple[str, str | None, mavlink2.MAVLink_message | None]:
        """PARAM_SET: (name, why it was refused or None, the PARAM_VALUE to send, None when
        the name is unknown: the real autopilots do not answer then)."""
        name = param_name(param_id)
        if name not in self:
            return name, None, None
        problem = self.set(name, self.decode(name, wire_value))
        return name, problem, self.value_message(name)

    def encode(self, name: str) -> float:
        """The float to put in ``PARAM_VALUE.param_value`` for ``name``."""
        spec = self._specs[name]
        value = self._values[name]
        if spec.param_type is ParamType.REAL32 or self.encoding is ParamEncoding.C_CAST:
            return value
        raw = struct.pack(_INT_FORMATS[spec.param_type], int(value)).ljust(4, b"\0")
        return struct.unpack("<f", raw)[0]

    def decode(self, name: str, wire_value: float) -> float:
        """The value a PARAM_SET for ``name`` carrying ``wire_value`` asks for."""
        spec = self._specs[name]
        if spec.param_type is ParamType.REAL32 or self.encoding is ParamEncoding.C_CAST:
            return float(wire_value)
        raw = struct.pack("<f", wire_value)
        size = struct.calcsize(_INT_FORMATS[spec.param_type])
        return float(struct.unpack(_INT_FORMATS[spec.param_type], raw[:size])[0])


def param_name(raw: str | bytes) -> str:
    """A ``param_id`` field as a name (up to the first NUL)."""
    if isinstance(raw, bytes):
        raw = raw.split(b"\0", 1)[0].decode("ascii", errors="replace")
    return raw.split("\0", 1)[0]
