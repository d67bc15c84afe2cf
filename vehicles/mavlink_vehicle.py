"""MAVLink 2 autopilot emulator: the protocol state machine of one vehicle.

:class:`MavlinkVehicle` imitates the subset of ArduPilot Copter or PX4 that a
companion computer flying velocity setpoints relies on (see
``vehicles/README_mavlink.md`` for the full list and the deviations).  It does
no I/O: the caller feeds it received datagrams with :meth:`MavlinkVehicle.receive`
and advances simulation time with :meth:`MavlinkVehicle.step`; both return the
packed MAVLink 2 frames to send.  Time is simulation time in seconds, supplied by
the caller, so the machine is deterministic and can run faster than real time.

A vehicle may serve several ground stations at once, each on its own *link*
(any hashable id, e.g. the peer's UDP address): every link has its own stream
rates, so REQUEST_DATA_STREAM or SET_MESSAGE_INTERVAL from one client changes
only that client's feed, as on the real autopilots, which keep rates per
MAVLink channel.  Callers with one client use :meth:`MavlinkVehicle.receive` and
:meth:`MavlinkVehicle.step` (link :data:`DEFAULT_LINK`); callers with several use
:meth:`MavlinkVehicle.receive_links` and :meth:`MavlinkVehicle.step_links`, which
return the frames to send on each open link.  Replies and events (COMMAND_ACK,
PARAM_VALUE, STATUSTEXT, ...) go to every open link, streams only where due.

Malformed input never raises: every datagram is parsed with a fresh robust
parser (a datagram is treated as a frame boundary), bad frames are counted in
:attr:`MavlinkVehicle.counters`, and messages addressed to another system are
ignored.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Hashable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicles.flight_modes import (
    ARDUPILOT_MODE_NAMES,
    Autopilot,
    Behaviour,
    FlightMode,
    boot_mode,
    find_ardupilot_mode,
    find_px4_mode,
    mode_by_name,
    px4_decode,
)
from vehicles.mavlink_config import MAX_STREAM_RATE_HZ, StreamRates, VehicleConfig
from vehicles.mavlink_setpoints import VelocitySetpoint, parse_velocity_setpoint
from vehicles.mavlink_telemetry import (
    STREAMABLE,
    LandedState,
    TelemetryContext,
    autopilot_version,
    build_stream_message,
    home_position,
    statustext_messages,
)
from vehicles.quadrotor import QuadrotorCommand, QuadrotorModel, QuadrotorState, VerticalMode
from vehicles.rover import RoverState

__all__ = [
    "DEFAULT_LINK",
    "LinkCounters",
    "LinkId",
    "MavlinkVehicle",
    "StreamRates",
    "VehicleConfig",
    "VehicleSnapshot",
]

_log = logging.getLogger(__name__)

LinkId = Hashable
"""Identifier of one link (one ground station), e.g. its ``(host, port)``."""

DEFAULT_LINK: LinkId = "default"
"""The link of :meth:`MavlinkVehicle.receive` and :meth:`MavlinkVehicle.step`."""

FORCE_MAGIC = 21196
"""``param2`` of MAV_CMD_COMPONENT_ARM_DISARM that forces (dis)arming."""

_SEVERITY_CRITICAL = mavlink2.MAV_SEVERITY_CRITICAL
_SEVERITY_WARNING = mavlink2.MAV_SEVERITY_WARNING
_SEVERITY_INFO = mavlink2.MAV_SEVERITY_INFO

_DATA_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS: (
        mavlink2.MAVLINK_MSG_ID_SYS_STATUS,
        mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT,
        mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    ),
    mavlink2.MAV_DATA_STREAM_POSITION: (
        mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    ),
    mavlink2.MAV_DATA_STREAM_EXTRA1: (mavlink2.MAVLINK_MSG_ID_ATTITUDE,),
    mavlink2.MAV_DATA_STREAM_EXTRA2: (mavlink2.MAVLINK_MSG_ID_VFR_HUD,),
}
"""ArduPilot REQUEST_DATA_STREAM groups, restricted to the messages emulated."""

_MISSION_TYPES = frozenset(
    {
        mavlink2.MAV_MISSION_TYPE_MISSION,
        mavlink2.MAV_MISSION_TYPE_FENCE,
        mavlink2.MAV_MISSION_TYPE_RALLY,
    }
)
"""Mission item lists a GCS may download; the emulator's are always empty."""


@dataclass
class LinkCounters:
    """Statistics of what the vehicle received (mutable, for tests and logs)."""

    datagrams: int = 0
    messages: int = 0
    malformed: int = 0
    not_for_us: int = 0
    unhandled: int = 0
    setpoints_ignored: int = 0
    handler_errors: int = 0


@dataclass
class _LinkStreams:
    """Stream rates (Hz), next due times (simulation s) and frame packer of one link."""

    rates: dict[int, float]
    next_due: dict[int, float]
    packer: mavlink2.MAVLink
    """Packs this link's frames: its ``seq`` is the link's MAVLink sequence number."""

    def pack(self, message: mavlink2.MAVLink_message) -> bytes:
        """One frame of ``message`` with the link's next sequence number."""
        frame = message.pack(self.packer)
        self.packer.seq = (self.packer.seq + 1) % 256  # pymavlink counts in send(), unused here
        return frame


@dataclass(frozen=True)
class VehicleSnapshot:
    """Immutable copy of the observable vehicle state at one instant."""

    system_id: int
    time_s: float
    state: QuadrotorState | RoverState
    mode: str
    custom_mode: int
    armed: bool
    landed_state: int
    gcs_last_seen: float | None


class MavlinkVehicle:
    """One emulated autopilot (protocol + flight logic + quadrotor model)."""

    def __init__(self, config: VehicleConfig, start_time: float = 0.0) -> None:
        self.config = config
        self.counters = LinkCounters()
        self._ap = config.autopilot
        self._params = config.make_param_table()
        self._model = QuadrotorModel(config.quadrotor)
        self._dt = config.quadrotor.dt
        self._state = QuadrotorState.on_ground(yaw=config.initial_yaw)
        self._time = float(start_time)
        self._boot_time = float(start_time)
        self._mode: FlightMode = boot_mode(self._ap)
        self._armed = False
        self._landed_since: float | None = None
        self._taken_off_since_arming = False
        self._takeoff_height: float | None = None
        self._hold_height = 0.0
        self._setpoint: VelocitySetpoint | None = None
        self._last_setpoint_time: float | None = None
        self._failsafe_action_at: float | None = None
        self._gcs_last_seen: float | None = None
        self._default_rates = config.rates.by_message_id()
        self._links: dict[LinkId, _LinkStreams] = {}
        self._link: LinkId = DEFAULT_LINK  # the link of the datagram being handled
        self._outbox: list[mavlink2.MAVLink_message] = []
        self._text_id = 0
        self._command_handlers = {
            mavlink2.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm_disarm,
            mavlink2.MAV_CMD_NAV_TAKEOFF: self._cmd_takeoff,
            mavlink2.MAV_CMD_NAV_LAND: self._cmd_land,
            mavlink2.MAV_CMD_DO_SET_MODE: self._cmd_do_set_mode,
            mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_set_message_interval,
            mavlink2.MAV_CMD_GET_MESSAGE_INTERVAL: self._cmd_get_message_interval,
            mavlink2.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
            mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._cmd_request_capabilities,
            mavlink2.MAV_CMD_GET_HOME_POSITION: self._cmd_get_home_position,
        }
        self._message_handlers = {
            "HEARTBEAT": self._on_heartbeat,
            "SET_MODE": self._on_set_mode,
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_set_position_target_local_ned,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
            "PING": self._on_ping,
            "TIMESYNC": self._on_timesync,
            "REQUEST_DATA_STREAM": self._on_request_data_stream,
            "MISSION_REQUEST_LIST": self._on_mission_request_list,
        }

    # ------------------------------------------------------------------ queries

    @property
    def system_id(self) -> int:
        """MAVLink system id of this vehicle."""
        return self.config.system_id

    @property
    def autopilot(self) -> Autopilot:
        """Emulated autopilot flavour."""
        return self._ap

    @property
    def time(self) -> float:
        """Simulation time (s) up to which the model has been integrated."""
        return self._time

    @property
    def state(self) -> QuadrotorState:
        """Current kinematic state (local NED relative to home)."""
        return self._state

    @property
    def mode(self) -> FlightMode:
        """Current flight mode."""
        return self._mode

    @property
    def armed(self) -> bool:
        """Whether the motors are armed."""
        return self._armed

    @property
    def landed_state(self) -> int:
        """``MAV_LANDED_STATE`` as reported in EXTENDED_SYS_STATE."""
        if self._state.landed:
            return LandedState.ON_GROUND
        if self._takeoff_height is not None:
            return LandedState.TAKEOFF
        if self._mode.behaviour is Behaviour.LAND:
            return LandedState.LANDING
        return LandedState.IN_AIR

    @property
    def gcs_last_seen(self) -> float | None:
        """Simulation time of the last GCS HEARTBEAT, if any."""
        return self._gcs_last_seen

    @property
    def handled_message_types(self) -> frozenset[str]:
        """Names of the received messages acted upon (all others are counted and ignored)."""
        return frozenset(self._message_handlers)

    @property
    def handled_commands(self) -> frozenset[int]:
        """MAV_CMD ids with a handler (all others are acked UNSUPPORTED)."""
        return frozenset(self._command_handlers)

    def param(self, name: str) -> float:
        """Current value of parameter ``name`` (KeyError if it does not exist)."""
        return self._params.get(name)

    @property
    def links(self) -> tuple[LinkId, ...]:
        """The open links, in the order they were opened."""
        return tuple(self._links)

    def open_link(self, link: LinkId) -> None:
        """Start serving ``link`` with the default rates, every stream due now (idempotent)."""
        if link not in self._links:
            rates = dict(self._default_rates)
            packer = mavlink2.MAVLink(
                None, srcSystem=self.config.system_id, srcComponent=self.config.component_id
            )
            self._links[link] = _LinkStreams(rates, dict.fromkeys(rates, self._time), packer)

    def close_link(self, link: LinkId) -> None:
        """Stop serving ``link`` and forget its rates (no-op if it is not open)."""
        self._links.pop(link, None)

    def stream_rate(self, message_id: int, link: LinkId = DEFAULT_LINK) -> float:
        """Stream rate of ``message_id`` on ``link`` in Hz (0 if not streamed).

        A link that is not open reports the default rates it would start with.
        """
        streams = self._links.get(link)
        rates = streams.rates if streams is not None else self._default_rates
        return rates.get(message_id, 0.0)

    def schedule_now(self, message_id: int, link: LinkId = DEFAULT_LINK) -> None:
        """Make the stream ``message_id`` due on ``link`` at the next step (if it is streamed)."""
        streams = self._links.get(link)
        if streams is not None and message_id in streams.next_due:
            streams.next_due[message_id] = self._time

    def snapshot(self) -> VehicleSnapshot:
        """Immutable copy of the observable state."""
        return VehicleSnapshot(
            system_id=self.system_id,
            time_s=self._time,
            state=self._state,
            mode=self._mode.name,
            custom_mode=self._mode.custom_mode,
            armed=self._armed,
            landed_state=self.landed_state,
            gcs_last_seen=self._gcs_last_seen,
        )

    # ------------------------------------------------------------------ I/O

    def receive(self, datagram: bytes, now: float) -> list[bytes]:
        """Handle one datagram received at simulation time ``now``; returns the replies.

        Single-client form of :meth:`receive_links` on :data:`DEFAULT_LINK`.
        """
        return self.receive_links(datagram, now, DEFAULT_LINK).get(DEFAULT_LINK, [])

    def receive_links(self, datagram: bytes, now: float, link: LinkId) -> dict[LinkId, list[bytes]]:
        """Handle one datagram that arrived on ``link`` (opened if new) at time ``now``.

        Returns the replies to send, by open link.  Rate requests in the datagram
        apply to ``link`` only.
        """
        self.open_link(link)
        self._link = link
        self.counters.datagrams += 1
        parser = mavlink2.MAVLink(None)
        parser.robust_parsing = True
        try:
            messages = parser.parse_buffer(bytes(datagram)) or []
        except Exception:  # pymavlink raises assorted errors on hostile input
            self.counters.malformed += 1
            return self._flush()
        for message in messages:
            kind = message.get_type()
            if kind == "BAD_DATA":
                self.counters.malformed += 1
                continue
            if kind.startswith("UNKNOWN"):  # id outside the dialect: CRC cannot be checked
                self.counters.unhandled += 1
                continue
            self.counters.messages += 1
            if message.get_srcSystem() == self.system_id:
                self.counters.not_for_us += 1
                continue
            handler = self._message_handlers.get(kind)
            if handler is None:
                self.counters.unhandled += 1
                continue
            try:
                handler(message, now)
            except Exception:
                self.counters.handler_errors += 1
                _log.exception("vehicle %d: error handling %s", self.system_id, message)
        return self._flush()

    def step(self, now: float) -> list[bytes]:
        """Integrate up to simulation time ``now``; returns the events and streams due.

        Single-client form of :meth:`step_links` on :data:`DEFAULT_LINK` (opened if
        needed).
        """
        self.open_link(DEFAULT_LINK)
        return self.step_links(now).get(DEFAULT_LINK, [])

    def step_links(self, now: float) -> dict[LinkId, list[bytes]]:
        """Integrate up to simulation time ``now``; returns the frames to send, by open link.

        Every link gets the events of the step (STATUSTEXT) and the streams due
        at its own rates.
        """
        while self._time + self._dt <= now + 1e-9:
            self._advance()
        frames = self._flush()
        context: TelemetryContext | None = None
        built: dict[int, mavlink2.MAVLink_message] = {}  # one message per id, however many links
        for link, streams in self._links.items():
            for message_id in self._due_streams(streams):
                message = built.get(message_id)
                if message is None:
                    context = context or self._context()
                    message = built[message_id] = build_stream_message(message_id, context)
                frame = self._packed(streams, message)
                if frame is not None:
                    frames[link].append(frame)
        return frames

    # ------------------------------------------------------------------ helpers

    def _flush(self) -> dict[LinkId, list[bytes]]:
        """Pack the outbox for every open link and empty it."""
        messages = self._outbox
        self._outbox = []
        frames: dict[LinkId, list[bytes]] = {}
        for link, streams in self._links.items():
            packed = (self._packed(streams, message) for message in messages)
            frames[link] = [frame for frame in packed if frame is not None]
        return frames

    def _packed(self, streams: _LinkStreams, message: mavlink2.MAVLink_message) -> bytes | None:
        """``message`` packed for one link, or ``None`` (counted, logged) if it cannot be."""
        try:
            return streams.pack(message)
        except Exception:  # e.g. a field outside its C type: must not take the vehicle down
            self.counters.handler_errors += 1
            _log.exception("vehicle %d: cannot pack %s", self.system_id, message)
            return None

    def _streams(self) -> _LinkStreams:
        """Rates of the link whose datagram is being handled."""
        self.open_link(self._link)
        return self._links[self._link]

    def _send(self, message: mavlink2.MAVLink_message) -> None:
        self._outbox.append(message)

    def _text(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT; long texts go out whole, in chunks (see statustext_messages)."""
        self._text_id = self._text_id % 0xFFFF + 1  # opaque id of chunked texts: 1..65535
        self._outbox.extend(statustext_messages(severity, text, self._text_id))

    def _for_us(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.system_id):
            return False
        return target_component is None or target_component in (0, self.config.component_id)

    def _context(self) -> TelemetryContext:
        return TelemetryContext(
            autopilot=self._ap,
            time_s=self._time - self._boot_time,
            state=self._state,
            mode=self._mode,
            armed=self._armed,
            landed_state=self.landed_state,
            home=self.config.home,
            gravity=self.config.quadrotor.gravity,
        )

    def _due_streams(self, streams: _LinkStreams) -> list[int]:
        """Ids of the streams due on one link now; advances their schedule."""
        due_ids = []
        for message_id, rate in streams.rates.items():
            if rate <= 0.0:
                continue
            due = streams.next_due[message_id]
            if self._time + 1e-9 < due:
                continue
            due_ids.append(message_id)
            period = 1.0 / rate
            due += period
            streams.next_due[message_id] = due if due > self._time else self._time + period
        return due_ids

    @property
    def _is_px4(self) -> bool:
        return self._ap is Autopilot.PX4

    def _refused(self) -> int:
        """Result code the flavour uses for a command it refuses right now."""
        return (
            mavlink2.MAV_RESULT_TEMPORARILY_REJECTED if self._is_px4 else mavlink2.MAV_RESULT_FAILED
        )

    def _offboard_signal_ok(self, now: float) -> bool:
        last = self._last_setpoint_time
        return last is not None and now - last <= self._params.get("COM_OF_LOSS_T")

    # ------------------------------------------------------------------ flight logic

    def _advance(self) -> None:
        command = self._control_command()
        was_landed = self._state.landed
        self._state = self._model.step(self._state, command)
        self._time += self._dt
        now = self._time
        if command.vertical_mode is VerticalMode.CLIMB_RATE:
            self._hold_height = self._state.height
        if was_landed and not self._state.landed:
            self._taken_off_since_arming = True
            self._landed_since = None
        elif not was_landed and self._state.landed:
            self._on_touchdown(now)
        self._check_takeoff_complete()
        self._check_setpoint_timeout(now)
        self._check_failsafe_action(now)
        self._check_auto_disarm(now)

    def _control_command(self) -> QuadrotorCommand:
        yaw = self._state.yaw
        if not self._armed:
            return QuadrotorCommand(armed=False)
        if self._takeoff_height is not None:
            return QuadrotorCommand(height=self._takeoff_height, yaw=yaw)
        behaviour = self._mode.behaviour
        if behaviour is Behaviour.LAND:
            return QuadrotorCommand(vertical_mode=VerticalMode.LAND, yaw=yaw)
        setpoint = self._setpoint if behaviour in (Behaviour.GUIDED, Behaviour.OFFBOARD) else None
        if self._state.landed:
            # ArduPilot needs NAV_TAKEOFF; PX4 offboard may lift off with a climb setpoint.
            if setpoint is not None and self._is_px4 and setpoint.climb_rate > 0.0:
                return QuadrotorCommand(
                    vertical_mode=VerticalMode.CLIMB_RATE, climb_rate=setpoint.climb_rate
                )
            return QuadrotorCommand(height=0.0, yaw=yaw)
        if setpoint is None:
            return QuadrotorCommand(height=self._hold_height, yaw=yaw)
        if setpoint.climb_rate != 0.0:
            vertical = {"vertical_mode": VerticalMode.CLIMB_RATE, "climb_rate": setpoint.climb_rate}
        else:
            vertical = {"height": self._hold_height}
        return QuadrotorCommand(
            velocity_ne=setpoint.velocity_ne,
            yaw=setpoint.yaw,
            yaw_rate=setpoint.yaw_rate,
            **vertical,
        )

    def _on_touchdown(self, now: float) -> None:
        self._landed_since = now
        self._hold_height = 0.0
        if not self._is_px4:
            self._setpoint = None

    def _check_takeoff_complete(self) -> None:
        target = self._takeoff_height
        if target is None or self._state.landed:
            return
        if self._state.height >= target - self.config.takeoff_tolerance:
            self._takeoff_height = None
            self._hold_height = target
            if self._is_px4:
                self._enter_mode(mode_by_name(self._ap, "AUTO.LOITER"))
                self._hold_height = target

    def _check_setpoint_timeout(self, now: float) -> None:
        setpoint = self._setpoint
        if self._is_px4:
            if (
                self._mode.behaviour is Behaviour.OFFBOARD
                and self._armed
                and not self._offboard_signal_ok(now)
            ):
                self._start_offboard_failsafe(now)
            return
        if setpoint is not None and now - setpoint.time > self._params.get("GUID_TIMEOUT"):
            self._setpoint = None
            self._hold_height = self._state.height

    def _start_offboard_failsafe(self, now: float) -> None:
        self._text(_SEVERITY_CRITICAL, "Failsafe: no offboard signal, holding")
        self._enter_mode(mode_by_name(self._ap, "AUTO.LOITER"))
        self._failsafe_action_at = now + self._params.get("COM_FAIL_ACT_T")

    def _check_failsafe_action(self, now: float) -> None:
        if self._failsafe_action_at is None or now + 1e-9 < self._failsafe_action_at:
            return
        self._failsafe_action_at = None
        if int(self._params.get("COM_OBL_RC_ACT")) == 4 and not self._state.landed:
            self._text(_SEVERITY_CRITICAL, "Failsafe: no offboard signal, landing")
            self._enter_mode(mode_by_name(self._ap, "AUTO.LAND"))

    def _check_auto_disarm(self, now: float) -> None:
        if not self._armed or not self._state.landed or self._takeoff_height is not None:
            return
        if self._landed_since is None:
            self._landed_since = now
        if self._is_px4:
            name = "COM_DISARM_LAND" if self._taken_off_since_arming else "COM_DISARM_PRFLT"
            reason = (
                "Disarmed by landing"
                if self._taken_off_since_arming
                else "Disarmed by auto preflight disarming"
            )
        elif self._mode.behaviour is Behaviour.LAND:
            self._disarm("Disarming motors")  # ArduPilot LAND disarms at touchdown
            return
        else:
            name, reason = "DISARM_DELAY", "Disarming motors"
        delay = self._params.get(name)
        if delay > 0.0 and now - self._landed_since + 1e-9 >= delay:
            self._disarm(reason)

    def _arm(self, now: float) -> None:
        self._armed = True
        self._landed_since = now
        self._taken_off_since_arming = False
        if self._mode.behaviour is Behaviour.TAKEOFF and self._takeoff_height is None:
            self._takeoff_height = self._params.get("MIS_TAKEOFF_ALT")
        self._text(
            _SEVERITY_INFO, "Arming motors" if not self._is_px4 else "Armed by external command"
        )

    def _disarm(self, reason: str) -> None:
        self._armed = False
        self._takeoff_height = None
        self._failsafe_action_at = None
        self._landed_since = None
        if not self._is_px4:
            self._setpoint = None
        self._text(_SEVERITY_INFO, reason)

    def _enter_mode(self, mode: FlightMode) -> None:
        """Switch mode (no checks); user-requested switches also end a failsafe hold."""
        if mode == self._mode:
            return
        previous = self._mode
        self._mode = mode
        self._failsafe_action_at = None
        self._hold_height = 0.0 if self._state.landed else self._state.height
        if mode.behaviour is not Behaviour.TAKEOFF and previous.behaviour in (
            Behaviour.TAKEOFF,
            Behaviour.GUIDED,
        ):
            self._takeoff_height = None
        if mode.behaviour is Behaviour.TAKEOFF:
            self._takeoff_height = self._takeoff_height or self._params.get("MIS_TAKEOFF_ALT")
        if mode.behaviour is Behaviour.GUIDED:
            self._setpoint = None  # ArduPilot GUIDED starts by stopping at the current spot

    def _arming_problem(self, now: float) -> str | None:
        mode = self._mode
        if self._is_px4:
            if not mode.allows_arming:
                return f"Arming denied: {mode.name} prevents arming"
            if mode.needs_manual_control and not self.config.manual_control:
                return "Arming denied: no manual control input"
            if mode.behaviour is Behaviour.OFFBOARD and not self._offboard_signal_ok(now):
                return "Arming denied: no offboard signal"
            return None
        if not mode.allows_arming:
            return "Arm: Mode not armable"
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
            return mavlink2.MAV_RESULT_ACCEPTED
        if self._is_px4:
            if mode.needs_manual_control and not self.config.manual_control:
                self._text(
                    _SEVERITY_CRITICAL, f"Switching to {mode.name} denied: no manual control"
                )
                return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
            if mode.behaviour is Behaviour.OFFBOARD and not self._offboard_signal_ok(now):
                self._text(_SEVERITY_CRITICAL, "Switching to Offboard denied: no offboard signal")
                return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
            if mode.behaviour is Behaviour.TAKEOFF and not self._state.landed:
                self._takeoff_height = max(self._state.height, self._params.get("MIS_TAKEOFF_ALT"))
        self._enter_mode(mode)
        return mavlink2.MAV_RESULT_ACCEPTED

    def _mode_from_request(self, base_mode: int, custom_mode: int) -> tuple[FlightMode | None, str]:
        if self._is_px4:
            main, sub = px4_decode(custom_mode)
            label = f"main mode {main} sub mode {sub}"
            return find_px4_mode(main, sub), label
        return find_ardupilot_mode(custom_mode), ARDUPILOT_MODE_NAMES.get(
            custom_mode, f"mode {custom_mode}"
        )

    # ------------------------------------------------------------------ messages

    def _on_heartbeat(self, message: mavlink2.MAVLink_message, now: float) -> None:
        if message.type == mavlink2.MAV_TYPE_GCS:
            self._gcs_last_seen = now

    def _on_set_mode(self, message: mavlink2.MAVLink_message, now: float) -> None:
        if not self._for_us(message.target_system):
            self.counters.not_for_us += 1
            return
        result = self._set_mode(message.base_mode, message.custom_mode, now)
        self._ack(message, mavlink2.MAV_CMD_DO_SET_MODE, result)

    def _set_mode(self, base_mode: int, custom_mode: int, now: float) -> int:
        if not base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            if self._is_px4:
                self._text(_SEVERITY_CRITICAL, "Unsupported base mode without custom mode")
                return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
            return mavlink2.MAV_RESULT_DENIED
        mode, label = self._mode_from_request(base_mode, custom_mode)
        return self._request_mode(mode, label, now)

    def _ack(
        self, message: mavlink2.MAVLink_message, command: int, result: int, progress: int = 0
    ) -> None:
        self._send(
            mavlink2.MAVLink_command_ack_message(
                command,
                result,
                progress,
                0,
                message.get_srcSystem(),
                message.get_srcComponent(),
            )
        )

    def _on_command_long(self, message: mavlink2.MAVLink_message, now: float) -> None:
        params = (
            message.param1,
            message.param2,
            message.param3,
            message.param4,
            message.param5,
            message.param6,
            message.param7,
        )
        self._command(message, params, now)

    def _on_command_int(self, message: mavlink2.MAVLink_message, now: float) -> None:
        params = (
            message.param1,
            message.param2,
            message.param3,
            message.param4,
            float(message.x),
            float(message.y),
            message.z,
        )
        self._command(message, params, now)

    def _command(
        self, message: mavlink2.MAVLink_message, params: tuple[float, ...], now: float
    ) -> None:
        if not self._for_us(message.target_system, message.target_component):
            self.counters.not_for_us += 1
            return
        handler = self._command_handlers.get(message.command)
        after_ack: list[mavlink2.MAVLink_message] = []
        if handler is None:
            result = mavlink2.MAV_RESULT_UNSUPPORTED
        else:
            result, after_ack = handler(params, now)
        self._ack(message, message.command, result)
        self._outbox.extend(after_ack)

    # Command handlers return (MAV_RESULT, messages to send after the ACK).

    def _cmd_arm_disarm(
        self, params: tuple[float, ...], now: float
    ) -> tuple[int, list[mavlink2.MAVLink_message]]:
        action, force_code = params[0], params[1]
        if not math.isfinite(action) or round(action) not in (0, 1):
            self._text(_SEVERITY_CRITICAL, f"Unsupported ARM_DISARM param: {action:.3f}")
            return mavlink2.MAV_RESULT_UNSUPPORTED, []
        forced = math.isfinite(force_code) and round(force_code) == FORCE_MAGIC
        if round(action) == 1:
            if self._armed:
                return mavlink2.MAV_RESULT_ACCEPTED, []
            problem = self._arming_problem(now)
            if problem is not None:
                self._text(_SEVERITY_CRITICAL, problem)
                return self._refused(), []
            self._arm(now)
            return mavlink2.MAV_RESULT_ACCEPTED, []
        if not self._armed:
            return mavlink2.MAV_RESULT_ACCEPTED, []
        if not self._state.landed and not forced:
            text = "Disarming denied: not landed" if self._is_px4 else "Disarm: vehicle is flying"
            self._text(_SEVERITY_CRITICAL, text)
            return self._refused(), []
        self._disarm("Disarmed by external command" if self._is_px4 else "Disarming motors")
        return mavlink2.MAV_RESULT_ACCEPTED, []

    def _cmd_takeoff(
        self, params: tuple[float, ...], now: float
    ) -> tuple[int, list[mavlink2.MAVLink_message]]:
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
            return mavlink2.MAV_RESULT_ACCEPTED, []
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
            return mavlink2.MAV_RESULT_FAILED, []
        self._setpoint = None
        self._takeoff_height = float(altitude)
        return mavlink2.MAV_RESULT_ACCEPTED, []

    def _cmd_land(
        self, params: tuple[float, ...], now: float
    ) -> tuple[int, list[mavlink2.MAVLink_message]]:
        if self._is_px4:
            self._text(_SEVERITY_INFO, "Landing at current position")
            return self._request_mode(mode_by_name(self._ap, "AUTO.LAND"), "Land", now), []
        return self._request_mode(mode_by_name(self._ap, "LAND"), "LAND", now), []

    def _cmd_do_set_mode(
        self, params: tuple[float, ...], now: float
    ) -> tuple[int, list[mavlink2.MAVLink_message]]:
        base, custom, sub = params[0], params[1], params[2]
        if not all(math.isfinite(v) and 0.0 <= v < 2.0**32 for v in (base, custom)):
            return mavlink2.MAV_RESULT_DENIED, []
        base_mode, number = int(base), int(custom)
        if self._is_px4:
            sub_mode = int(sub) if math.isfinite(sub) and 0.0 <= sub < 256.0 else 0
            if not 0 <= number < 256:
                return mavlink2.MAV_RESULT_DENIED, []
            number = (number << 16) | (sub_mode << 24)
        return self._set_mode(base_mode, number, now), []

    def _cmd_set_message_interval(
        self, params: tuple[float, ...], now: float
    ) -> tuple[int, list[mavlink2.MAVLink_message]]:
        message_id, interval = params[0], params[1]
        if not (math.isfinite(message_id) and math.isfinite(interval)):
            return mavlink2.MAV_RESULT_DENIED, []
        message_id = int(message_id)
        if message_id == mavlink2.MAVLINK_MSG_ID_HEARTBEAT:
            # Not negotiable (PX4 refuses too): one client must not silence the vehicle for all.
            return mavlink2.MAV_RESULT_DENIED, []
        if message_id not in STREAMABLE:
            return mavlink2.MAV_RESULT_FAILED, []
        if interval < 0:
            rate = 0.0
        elif interval == 0:
            rate = self._default_rates.get(message_id, 0.0)
        else:
            rate = min(1e6 / interval, MAX_STREAM_RATE_HZ)
        streams = self._streams()
        streams.rates[message_id] = rate
        streams.next_due[message_id] = self._time
        return mavlink2.MAV_RESULT_ACCEPTED, []

    def _cmd_get_message_interval(
        self, params: tuple[float, ...], now: float
    ) -> tuple[int, list[mavlink2.MAVLink_message]]:
        if not math.isfinite(params[0]):
            return mavlink2.MAV_RESULT_DENIED, []
        message_id = int(params[0])
        if message_id not in STREAMABLE:
            interval = 0
        else:
            rate = self._streams().rates.get(message_id, 0.0)
            # interval_us is an int32: a very slow stream reports the longest interval it holds
            interval = min(int(round(1e6 / rate)), 2**31 - 1) if rate > 0.0 else -1
        reply = mavlink2.MAVLink_message_interval_message(message_id & 0xFFFF, interval)
        return mavlink2.MAV_RESULT_ACCEPTED, [reply]

    def _cmd_request_message(
        self, params: tuple[float, ...], now: float
    ) -> tuple[int, list[mavlink2.MAVLink_message]]:
        if not math.isfinite(params[0]):
            return mavlink2.MAV_RESULT_DENIED, []
        message_id = int(params[0])
        if message_id == mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return mavlink2.MAV_RESULT_ACCEPTED, [autopilot_version(self._ap, self.system_id)]
        if message_id in STREAMABLE:
            return mavlink2.MAV_RESULT_ACCEPTED, [build_stream_message(message_id, self._context())]
        return mavlink2.MAV_RESULT_FAILED, []

    def _cmd_request_capabilities(
        self, params: tuple[float, ...], now: float
    ) -> tuple[int, list[mavlink2.MAVLink_message]]:
        return mavlink2.MAV_RESULT_ACCEPTED, [autopilot_version(self._ap, self.system_id)]

    def _cmd_get_home_position(
        self, params: tuple[float, ...], now: float
    ) -> tuple[int, list[mavlink2.MAVLink_message]]:
        return mavlink2.MAV_RESULT_ACCEPTED, [home_position(self._context())]

    def _on_set_position_target_local_ned(
        self, message: mavlink2.MAVLink_message, now: float
    ) -> None:
        if not self._for_us(message.target_system, message.target_component):
            self.counters.not_for_us += 1
            return
        setpoint = parse_velocity_setpoint(message, self._ap, self._state.yaw, now)
        if setpoint is None:
            self.counters.setpoints_ignored += 1
            return
        if self._is_px4:
            self._last_setpoint_time = now
            self._setpoint = setpoint
            return
        if self._mode.behaviour is not Behaviour.GUIDED:
            self.counters.setpoints_ignored += 1
            return
        if self._takeoff_height is not None:  # a velocity target ends the guided takeoff
            self._takeoff_height = None
            self._hold_height = self._state.height
        self._setpoint = setpoint

    def _param_value(self, name: str) -> mavlink2.MAVLink_message:
        return mavlink2.MAVLink_param_value_message(
            name.encode("ascii"),
            self._params.encode(name),
            int(self._params.spec(name).param_type),
            len(self._params),
            self._params.index(name),
        )

    @staticmethod
    def _param_name(raw: str | bytes) -> str:
        if isinstance(raw, bytes):
            raw = raw.split(b"\0", 1)[0].decode("ascii", errors="replace")
        return raw.split("\0", 1)[0]

    def _on_param_request_list(self, message: mavlink2.MAVLink_message, now: float) -> None:
        if not self._for_us(message.target_system, message.target_component):
            self.counters.not_for_us += 1
            return
        for name in self._params.names:
            self._send(self._param_value(name))

    def _on_param_request_read(self, message: mavlink2.MAVLink_message, now: float) -> None:
        if not self._for_us(message.target_system, message.target_component):
            self.counters.not_for_us += 1
            return
        if message.param_index >= 0:
            name = self._params.name_at(message.param_index)
        else:
            name = self._param_name(message.param_id)
        if name is not None and name in self._params:
            self._send(self._param_value(name))

    def _on_param_set(self, message: mavlink2.MAVLink_message, now: float) -> None:
        if not self._for_us(message.target_system, message.target_component):
            self.counters.not_for_us += 1
            return
        name = self._param_name(message.param_id)
        if name not in self._params:
            return
        value = self._params.decode(name, message.param_value)
        problem = self._params.set(name, value)
        if problem is not None:
            self._text(_SEVERITY_WARNING, f"Param {name} not set: {problem}")
        self._send(self._param_value(name))

    def _on_ping(self, message: mavlink2.MAVLink_message, now: float) -> None:
        if message.target_system != 0 or message.target_component != 0:
            return  # a reply to someone's ping, not a request
        self._send(
            mavlink2.MAVLink_ping_message(
                message.time_usec, message.seq, message.get_srcSystem(), message.get_srcComponent()
            )
        )

    def _on_timesync(self, message: mavlink2.MAVLink_message, now: float) -> None:
        if message.tc1 != 0:
            return
        now_ns = int(round((now - self._boot_time) * 1e9))
        self._send(mavlink2.MAVLink_timesync_message(now_ns, message.ts1))

    def _on_request_data_stream(self, message: mavlink2.MAVLink_message, now: float) -> None:
        if not self._for_us(message.target_system, message.target_component):
            self.counters.not_for_us += 1
            return
        stream = message.req_stream_id
        if stream == mavlink2.MAV_DATA_STREAM_ALL:
            ids = tuple(mid for group in _DATA_STREAM_GROUPS.values() for mid in group)
        else:
            ids = _DATA_STREAM_GROUPS.get(stream, ())
        rate = float(message.req_message_rate) if message.start_stop else 0.0
        streams = self._streams()
        for message_id in ids:
            streams.rates[message_id] = min(rate, MAX_STREAM_RATE_HZ)
            streams.next_due[message_id] = self._time

    def _on_mission_request_list(self, message: mavlink2.MAVLink_message, now: float) -> None:
        if not self._for_us(message.target_system, message.target_component):
            self.counters.not_for_us += 1
            return
        mission_type = message.mission_type  # 0 (mission) in a MAVLink 1 frame
        source = (message.get_srcSystem(), message.get_srcComponent())
        if mission_type in _MISSION_TYPES:
            # Nothing stored: the download ends here, the GCS need not request items.
            self._send(mavlink2.MAVLink_mission_count_message(*source, 0, mission_type))
        else:
            self._send(
                mavlink2.MAVLink_mission_ack_message(
                    *source, mavlink2.MAV_MISSION_UNSUPPORTED, mission_type
                )
            )
