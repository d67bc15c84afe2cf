"""Flight-mode tables of the two emulated autopilot flavours.

ArduPilot Copter puts its mode number straight into ``HEARTBEAT.custom_mode``.
PX4 packs a main mode into bits 16-23 and a sub mode into bits 24-31 (the
``px4_custom_mode`` union of PX4's ``px4_custom_mode.h``).  Each emulated mode is
described by a :class:`FlightMode` row that says how the emulator flies in it
(:class:`Behaviour`) and whether arming is allowed there; the numbers are the
real autopilots' numbers.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

__all__ = [
    "ARDUPILOT_MODES",
    "ARDUPILOT_MODE_NAMES",
    "Autopilot",
    "Behaviour",
    "FlightMode",
    "PX4_MODES",
    "PX4_SUB_POSCTL_ORBIT",
    "PX4Main",
    "PX4Sub",
    "ROVER_MODES",
    "ROVER_MODE_NAMES",
    "boot_mode",
    "find_ardupilot_mode",
    "find_px4_mode",
    "find_rover_mode",
    "mode_by_name",
    "rover_mode_by_name",
    "px4_custom_mode",
    "px4_decode",
]

# MAV_MODE_FLAG bits (MAVLink common.xml).
_CUSTOM = 1
_AUTO = 4
_GUIDED = 8
_STABILIZE = 16
_MANUAL = 64


class Autopilot(Enum):
    """Which real autopilot the emulator imitates."""

    ARDUPILOT = "ardupilot"
    PX4 = "px4"

    @property
    def mav_autopilot(self) -> int:
        """``MAV_AUTOPILOT`` value sent in HEARTBEAT."""
        return 3 if self is Autopilot.ARDUPILOT else 12


class Behaviour(Enum):
    """What the emulated vehicle does while in a mode."""

    HOLD = "hold"
    """Stop and hold position and altitude (also: manual modes with centred sticks)."""
    GUIDED = "guided"
    """ArduPilot GUIDED: takeoff command and velocity setpoints, GUID_TIMEOUT stop."""
    OFFBOARD = "offboard"
    """PX4 OFFBOARD: velocity setpoints, COM_OF_LOSS_T failsafe."""
    TAKEOFF = "takeoff"
    """PX4 AUTO.TAKEOFF: climb to MIS_TAKEOFF_ALT, then AUTO.LOITER."""
    LAND = "land"
    """Descend at the landing rate, touch down, disarm."""
    AUTO = "auto"
    """ArduPilot AUTO / PX4 AUTO.MISSION: fly the uploaded mission (vehicles/navigator.py)."""
    RTL = "rtl"
    """Climb to the return altitude, fly home, land."""
    ORBIT = "orbit"
    """PX4's orbit (MAV_CMD_DO_ORBIT): circle a point."""


@dataclass(frozen=True)
class FlightMode:
    """One emulated flight mode."""

    name: str
    custom_mode: int
    behaviour: Behaviour
    allows_arming: bool
    base_flags: int
    needs_manual_control: bool = False


class PX4Main:
    """PX4 main modes (``PX4_CUSTOM_MAIN_MODE_*``)."""

    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7


class PX4Sub:
    """PX4 AUTO sub modes (``PX4_CUSTOM_SUB_MODE_AUTO_*``)."""

    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6


PX4_SUB_POSCTL_ORBIT = 1
"""PX4_CUSTOM_SUB_MODE_POSCTL_ORBIT: POSCTL's sub mode while orbiting."""


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """Pack a PX4 main/sub mode pair into ``HEARTBEAT.custom_mode``."""
    if not 0 <= main_mode <= 255:
        raise ValueError(f"main_mode must be in 0..255, got {main_mode!r}")
    if not 0 <= sub_mode <= 255:
        raise ValueError(f"sub_mode must be in 0..255, got {sub_mode!r}")
    return (main_mode << 16) | (sub_mode << 24)


def px4_decode(custom_mode: int) -> tuple[int, int]:
    """Split a PX4 ``custom_mode`` into ``(main_mode, sub_mode)``."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


_AP_BASE = _CUSTOM | _STABILIZE | _MANUAL
ARDUPILOT_MODES: tuple[FlightMode, ...] = (
    FlightMode("STABILIZE", 0, Behaviour.HOLD, True, _AP_BASE),
    FlightMode("ALT_HOLD", 2, Behaviour.HOLD, True, _AP_BASE),
    FlightMode("GUIDED", 4, Behaviour.GUIDED, True, _AP_BASE | _GUIDED),
    FlightMode("LOITER", 5, Behaviour.HOLD, True, _AP_BASE | _GUIDED),
    FlightMode("LAND", 9, Behaviour.LAND, False, _AP_BASE | _GUIDED),
    FlightMode("AUTO", 3, Behaviour.AUTO, False, _AP_BASE | _GUIDED),
    FlightMode("RTL", 6, Behaviour.RTL, False, _AP_BASE | _GUIDED),
    FlightMode("POSHOLD", 16, Behaviour.HOLD, True, _AP_BASE | _GUIDED),
    FlightMode("BRAKE", 17, Behaviour.HOLD, False, _AP_BASE | _GUIDED),
)
"""ArduPilot Copter modes the emulator flies (Copter mode numbers)."""

ARDUPILOT_MODE_NAMES: dict[int, str] = {
    0: "STABILIZE",
    1: "ACRO",
    2: "ALT_HOLD",
    3: "AUTO",
    4: "GUIDED",
    5: "LOITER",
    6: "RTL",
    7: "CIRCLE",
    9: "LAND",
    11: "DRIFT",
    13: "SPORT",
    14: "FLIP",
    15: "AUTOTUNE",
    16: "POSHOLD",
    17: "BRAKE",
    18: "THROW",
    19: "AVOID_ADSB",
    20: "GUIDED_NOGPS",
    21: "SMART_RTL",
    22: "FLOWHOLD",
    23: "FOLLOW",
    24: "ZIGZAG",
    25: "SYSTEMID",
    26: "AUTOROTATE",
    27: "AUTO_RTL",
    28: "TURTLE",
}
"""All ArduPilot Copter mode names by number, for messages about modes not emulated."""

_PX4_AUTO = _CUSTOM | _AUTO | _GUIDED | _STABILIZE
PX4_MODES: tuple[FlightMode, ...] = (
    FlightMode(
        "ALTCTL",
        px4_custom_mode(PX4Main.ALTCTL),
        Behaviour.HOLD,
        True,
        _CUSTOM | _MANUAL | _STABILIZE,
        needs_manual_control=True,
    ),
    FlightMode(
        "POSCTL",
        px4_custom_mode(PX4Main.POSCTL),
        Behaviour.HOLD,
        True,
        _CUSTOM | _MANUAL | _STABILIZE | _GUIDED,
        needs_manual_control=True,
    ),
    FlightMode(
        "AUTO.TAKEOFF",
        px4_custom_mode(PX4Main.AUTO, PX4Sub.TAKEOFF),
        Behaviour.TAKEOFF,
        True,
        _PX4_AUTO,
    ),
    FlightMode(
        "AUTO.LOITER", px4_custom_mode(PX4Main.AUTO, PX4Sub.LOITER), Behaviour.HOLD, True, _PX4_AUTO
    ),
    FlightMode(
        "AUTO.LAND", px4_custom_mode(PX4Main.AUTO, PX4Sub.LAND), Behaviour.LAND, False, _PX4_AUTO
    ),
    FlightMode("OFFBOARD", px4_custom_mode(PX4Main.OFFBOARD), Behaviour.OFFBOARD, True, _PX4_AUTO),
    FlightMode(
        "AUTO.MISSION",
        px4_custom_mode(PX4Main.AUTO, PX4Sub.MISSION),
        Behaviour.AUTO,
        True,
        _PX4_AUTO,
    ),
    FlightMode(
        "AUTO.RTL", px4_custom_mode(PX4Main.AUTO, PX4Sub.RTL), Behaviour.RTL, False, _PX4_AUTO
    ),
    FlightMode(
        "ORBIT",
        px4_custom_mode(PX4Main.POSCTL, PX4_SUB_POSCTL_ORBIT),
        Behaviour.ORBIT,
        False,
        _CUSTOM | _MANUAL | _STABILIZE | _GUIDED,
    ),
)
"""PX4 multicopter modes the emulator flies."""


_ROVER_MANUAL = _CUSTOM | _MANUAL
_ROVER_AUTO = _CUSTOM | _GUIDED | _AUTO
ROVER_MODES: tuple[FlightMode, ...] = (
    FlightMode("MANUAL", 0, Behaviour.HOLD, True, _ROVER_MANUAL),
    FlightMode("ACRO", 1, Behaviour.HOLD, True, _ROVER_MANUAL | _STABILIZE),
    FlightMode("STEERING", 3, Behaviour.HOLD, True, _ROVER_MANUAL | _STABILIZE),
    FlightMode("HOLD", 4, Behaviour.HOLD, True, _CUSTOM),
    FlightMode("LOITER", 5, Behaviour.HOLD, True, _ROVER_AUTO),
    FlightMode("AUTO", 10, Behaviour.AUTO, True, _ROVER_AUTO),
    FlightMode("RTL", 11, Behaviour.RTL, True, _ROVER_AUTO),
    FlightMode("GUIDED", 15, Behaviour.GUIDED, True, _ROVER_AUTO),
)
"""ArduPilot Rover modes the rover emulator drives (Rover mode numbers).  Without an RC
transmitter the manual modes (MANUAL, ACRO, STEERING) see centred sticks: they stop, as
HOLD and LOITER (already at its spot) do."""

ROVER_MODE_NAMES: dict[int, str] = {
    0: "MANUAL",
    1: "ACRO",
    3: "STEERING",
    4: "HOLD",
    5: "LOITER",
    6: "FOLLOW",
    7: "SIMPLE",
    8: "DOCK",
    9: "CIRCLE",
    10: "AUTO",
    11: "RTL",
    12: "SMART_RTL",
    15: "GUIDED",
    16: "INITIALISING",
}
"""All ArduPilot Rover mode names by number, for messages about modes not emulated."""


def find_rover_mode(number: int) -> FlightMode | None:
    """The emulated ArduPilot Rover mode with this mode number, if any."""
    return next((mode for mode in ROVER_MODES if mode.custom_mode == number), None)


def rover_mode_by_name(name: str) -> FlightMode:
    """An emulated Rover mode by name (``"GUIDED"``, ``"HOLD"``, ...)."""
    for mode in ROVER_MODES:
        if mode.name == name:
            return mode
    known = ", ".join(mode.name for mode in ROVER_MODES)
    raise ValueError(f"mode name {name!r} is not an emulated Rover mode ({known})")


def find_ardupilot_mode(number: int) -> FlightMode | None:
    """The emulated ArduPilot mode with this Copter mode number, if any."""
    for mode in ARDUPILOT_MODES:
        if mode.custom_mode == number:
            return mode
    return None


def find_px4_mode(main_mode: int, sub_mode: int) -> FlightMode | None:
    """The emulated PX4 mode for a main/sub pair (sub ignored outside AUTO), if any."""
    if main_mode != PX4Main.AUTO:
        sub_mode = 0
    wanted = px4_custom_mode(main_mode & 0xFF, sub_mode & 0xFF)
    for mode in PX4_MODES:
        if mode.custom_mode == wanted:
            return mode
    return None


def mode_by_name(autopilot: Autopilot, name: str) -> FlightMode:
    """Look a mode up by its name (e.g. ``"GUIDED"``, ``"AUTO.LOITER"``)."""
    table = ARDUPILOT_MODES if autopilot is Autopilot.ARDUPILOT else PX4_MODES
    for mode in table:
        if mode.name == name:
            return mode
    known = ", ".join(mode.name for mode in table)
    raise ValueError(f"mode name {name!r} is not an emulated {autopilot.value} mode ({known})")


def boot_mode(autopilot: Autopilot) -> FlightMode:
    """Mode after power-up: STABILIZE for ArduPilot, AUTO.LOITER (Hold) for PX4."""
    return mode_by_name(
        autopilot, "STABILIZE" if autopilot is Autopilot.ARDUPILOT else "AUTO.LOITER"
    )
