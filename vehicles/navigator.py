"""AUTO / MISSION mode and RTL of a copter: the uploaded items flown one after the other.

:class:`Navigator` keeps the mission's progress and, each model step, says what to fly
(a :class:`~vehicles.guidance.Trajectory`), or that the vehicle is to land.  It is what
ArduPilot's ``ModeAuto`` with ``AP_Mission`` (``ArduCopter/mode_auto.cpp``) and PX4's
navigator ``Mission`` / ``RTL`` (``src/modules/navigator/mission.cpp``, ``rtl.cpp``) do,
for the commands a companion computer's mission uses:

* MAV_CMD_NAV_TAKEOFF: climb where the vehicle is to the item's altitude.
* MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LOITER_TIME: fly to the item's position (latitude and
  longitude 0 mean "here"), heading along the track, then wait ``param1`` seconds.  An
  item is reached within the acceptance radius (ArduPilot WPNAV_RADIUS 2 m; PX4
  NAV_ACC_RAD 10 m horizontally and NAV_MC_ALT_RAD 0.8 m vertically).
* MAV_CMD_NAV_LAND: fly to the position (0, 0: here) and land; the mission ends on the
  ground.
* MAV_CMD_NAV_RETURN_TO_LAUNCH: the RTL below.
* MAV_CMD_DO_CHANGE_SPEED: the horizontal speed of what follows (``param2`` > 0).
* Other DO_ and CONDITION_ commands are passed over (counted as done at once).

Reaching a navigation item is reported as MISSION_ITEM_REACHED, moving on as a new
MISSION_CURRENT.  After the last item the vehicle holds where it is (ArduPilot
``ModeAuto::exit_mission``, PX4 "Mission finished, loitering").  PX4 starting a mission
on the ground whose first item is not a takeoff climbs first to the higher of
MIS_TAKEOFF_ALT and the first item's altitude (``Mission::do_need_vertical_takeoff``).

RTL: climb to the return altitude if lower (ArduPilot RTL_ALT, PX4 RTL_RETURN_ALT), fly
to the nearest of home and the rally points at that altitude, descend (ArduPilot to
RTL_ALT_FINAL, 0 = land; PX4 to RTL_DESCEND_ALT) and land.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicles.flight_modes import Autopilot
from vehicles.geo import HomeLocation
from vehicles.guidance import NAN, Trajectory
from vehicles.mavlink_mission import MissionItem
from vehicles.mavlink_setpoints import global_altitude_down
from vehicles.quadrotor import QuadrotorState

__all__ = ["NavOutput", "Navigator", "NavParams"]

_NAV_TAKEOFF = mavlink2.MAV_CMD_NAV_TAKEOFF
_NAV_WAYPOINT = mavlink2.MAV_CMD_NAV_WAYPOINT
_NAV_LOITER_TIME = mavlink2.MAV_CMD_NAV_LOITER_TIME
_NAV_LAND = mavlink2.MAV_CMD_NAV_LAND
_NAV_RTL = mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH
_DO_CHANGE_SPEED = mavlink2.MAV_CMD_DO_CHANGE_SPEED
_NAV_COMMANDS = frozenset({_NAV_TAKEOFF, _NAV_WAYPOINT, _NAV_LOITER_TIME, _NAV_LAND, _NAV_RTL})


@dataclass(frozen=True)
class NavParams:
    """Speeds and radii of the flavour (m, m/s): see the module docstring."""

    speed: float
    acceptance_radius: float
    altitude_radius: float
    rtl_altitude: float
    rtl_final_altitude: float
    takeoff_altitude: float = 2.5


@dataclass
class NavOutput:
    """What to fly now: a ``target``, or ``land`` (at the vehicle's position); the items
    ``reached`` and whether ``current`` moved this step; texts to send."""

    target: Trajectory | None = None
    land: bool = False
    reached: list[int] = field(default_factory=list)
    current_changed: bool = False
    texts: list[str] = field(default_factory=list)


@dataclass
class _Leg:
    """The item being flown."""

    kind: str  # "takeoff", "goto", "land", "rtl-climb", "rtl-return", "rtl-descend", "hold"
    position: tuple[float, float, float]
    seq: int | None
    hold_time: float = 0.0
    arrived_at: float | None = None


class Navigator:
    """Mission progress and RTL of one vehicle (see the module docstring)."""

    def __init__(self, autopilot: Autopilot, home: HomeLocation) -> None:
        self._ap = autopilot
        self._home = home
        self._items: list[MissionItem] = []
        self._first_seq = 0
        self.current = 0
        """Sequence number of the item being flown."""
        self.finished = False
        self._leg: _Leg | None = None
        self.speed: float | None = None
        """DO_CHANGE_SPEED's horizontal speed (m/s), if any."""
        self.rally: list[tuple[float, float]] = []

    # ------------------------------------------------------------------ setup

    def load(self, items: list[MissionItem], first_seq: int) -> None:
        """A new mission (``first_seq``: the number of ``items[0]``)."""
        self._items = list(items)
        self._first_seq = first_seq
        self.current = first_seq
        self.finished = False
        self._leg = None

    @property
    def count(self) -> int:
        return len(self._items)

    @property
    def valid(self) -> bool:
        return bool(self._items)

    def starts_with_takeoff(self) -> bool:
        return bool(self._items) and self._items[0].command == _NAV_TAKEOFF

    def set_current(self, seq: int) -> bool:
        """Fly item ``seq`` next (False if there is no such item)."""
        if not self._first_seq <= seq < self._first_seq + len(self._items):
            return False
        self.current = seq
        self.finished = False
        self._leg = None
        return True

    def restart(self) -> None:
        self.set_current(self._first_seq) if self._items else None

    def start_rtl(self, state: QuadrotorState, params: NavParams) -> None:
        """Begin the RTL sequence from ``state`` (also used by a mission's RTL item)."""
        self._leg = _Leg("rtl-climb", self._rtl_climb_point(state, params), None)

    def hold_here(self, state: QuadrotorState) -> None:
        p = state.position_ned
        self._leg = _Leg("hold", (float(p[0]), float(p[1]), float(p[2])), None)

    # ------------------------------------------------------------------ geometry

    def _item_position(
        self, item: MissionItem, state: QuadrotorState
    ) -> tuple[float, float, float]:
        p = state.position_ned
        north, east = float(p[0]), float(p[1])
        if item.x != 0 or item.y != 0:
            north, east, _ = self._home.to_ned(item.latitude_deg, item.longitude_deg, 0.0)
        down = global_altitude_down(item.frame, item.z, self._home)
        if down is None or not math.isfinite(down):
            down = float(p[2])
        return north, east, down

    def _rtl_destination(self, state: QuadrotorState) -> tuple[float, float]:
        here = (float(state.position_ned[0]), float(state.position_ned[1]))
        return min([(0.0, 0.0), *self.rally], key=lambda point: math.dist(point, here))

    def _rtl_climb_point(
        self, state: QuadrotorState, params: NavParams
    ) -> tuple[float, float, float]:
        p = state.position_ned
        down = min(float(p[2]), -params.rtl_altitude)
        return float(p[0]), float(p[1]), down

    # ------------------------------------------------------------------ stepping

    def _item(self, seq: int) -> MissionItem | None:
        index = seq - self._first_seq
        return self._items[index] if 0 <= index < len(self._items) else None

    def _start_item(self, state: QuadrotorState, params: NavParams, out: NavOutput) -> None:
        """Make the leg of item ``current``, passing over DO commands (DO_CHANGE_SPEED acts)."""
        while True:
            item = self._item(self.current)
            if item is None:
                self.finished = True
                self.hold_here(state)
                out.texts.append(
                    "Mission complete"
                    if self._ap is Autopilot.ARDUPILOT
                    else "Mission finished, loitering"
                )
                return
            if item.command in _NAV_COMMANDS:
                break
            if item.command == _DO_CHANGE_SPEED and item.params[1] > 0:
                self.speed = item.params[1]
            self.current += 1
            out.current_changed = True
        position = self._item_position(item, state)
        if item.command == _NAV_TAKEOFF:
            p = state.position_ned
            self._leg = _Leg("takeoff", (float(p[0]), float(p[1]), position[2]), self.current)
        elif item.command == _NAV_LAND:
            self._leg = _Leg(
                "land-approach",
                (position[0], position[1], float(state.position_ned[2])),
                self.current,
            )
        elif item.command == _NAV_RTL:
            self._leg = _Leg("rtl-climb", self._rtl_climb_point(state, params), self.current)
        else:
            hold = item.params[0] if math.isfinite(item.params[0]) and item.params[0] > 0 else 0.0
            self._leg = _Leg("goto", position, self.current, hold)
        if (
            state.landed
            and self._ap is Autopilot.PX4
            and item.command not in (_NAV_TAKEOFF, _NAV_LAND)
        ):
            # PX4 inserts a vertical takeoff before the first position item.
            height = max(params.takeoff_altitude, -position[2])
            p = state.position_ned
            self._leg = _Leg("takeoff-then", (float(p[0]), float(p[1]), -height), None)

    def _next(self, out: NavOutput) -> None:
        self.current += 1
        out.current_changed = True
        self._leg = None

    def _arrived(
        self, leg: _Leg, state: QuadrotorState, params: NavParams, vertical_only: bool = False
    ) -> bool:
        p = state.position_ned
        horizontal = math.hypot(leg.position[0] - float(p[0]), leg.position[1] - float(p[1]))
        vertical = abs(leg.position[2] - float(p[2]))
        if vertical_only:
            return vertical <= params.altitude_radius
        return horizontal <= params.acceptance_radius and vertical <= params.altitude_radius

    def step(self, state: QuadrotorState, now: float, params: NavParams) -> NavOutput:
        """What to fly for the next model step (and the events of this one)."""
        out = NavOutput()
        if self._leg is None and not self.finished:
            self._start_item(state, params, out)
        leg = self._leg
        if leg is None:
            return out
        speed = self.speed if self.speed is not None else params.speed
        kind = leg.kind
        if kind == "hold":
            out.target = Trajectory(position=leg.position, time=now)
            return out
        if kind in ("takeoff", "takeoff-then"):
            out.target = Trajectory(position=leg.position, time=now)
            if not state.landed and self._arrived(leg, state, params, vertical_only=True):
                if kind == "takeoff":
                    out.reached.append(self.current)
                    self._next(out)
                else:
                    self._leg = None
                    item = self._item(self.current)
                    if item is not None:
                        self._leg = _Leg(
                            "goto", self._item_position(item, state), self.current,
                            max(0.0, item.params[0]) if math.isfinite(item.params[0]) else 0.0,
                        )  # fmt: skip
            return out
        if kind == "goto":
            out.target = Trajectory(position=leg.position, time=now, yaw_mode="travel", speed=speed)
            if leg.arrived_at is None and self._arrived(leg, state, params):
                leg.arrived_at = now
                out.reached.append(self.current)
            if leg.arrived_at is not None and now - leg.arrived_at + 1e-9 >= leg.hold_time:
                self._next(out)
            return out
        if kind == "land-approach":
            out.target = Trajectory(position=leg.position, time=now, yaw_mode="travel", speed=speed)
            if self._arrived(leg, state, params):
                self._leg = _Leg("land", leg.position, leg.seq)
            return out
        if kind == "rtl-climb":
            out.target = Trajectory(position=leg.position, time=now)
            if self._arrived(leg, state, params, vertical_only=True):
                north, east = self._rtl_destination(state)
                self._leg = _Leg("rtl-return", (north, east, leg.position[2]), leg.seq)
            return out
        if kind == "rtl-return":
            out.target = Trajectory(position=leg.position, time=now, yaw_mode="travel", speed=speed)
            if self._arrived(leg, state, params):
                final = params.rtl_final_altitude
                if final > 0 and final < -leg.position[2]:
                    self._leg = _Leg(
                        "rtl-descend", (leg.position[0], leg.position[1], -final), leg.seq
                    )
                else:
                    self._leg = _Leg("land", leg.position, leg.seq)
            return out
        if kind == "rtl-descend":
            out.target = Trajectory(position=leg.position, time=now)
            if self._arrived(leg, state, params, vertical_only=True):
                self._leg = _Leg("land", leg.position, leg.seq)
            return out
        # "land": the vehicle lands; touchdown ends the item (and the mission).
        out.land = True
        out.target = Trajectory(position=(leg.position[0], leg.position[1], NAN), time=now)
        if state.landed:
            if leg.seq is not None:
                out.reached.append(leg.seq)
                self.current = leg.seq + 1
                out.current_changed = True
            self.finished = True
            self.hold_here(state)
        return out
