"""MAVLink 2 autopilot emulator: the protocol dispatcher of one vehicle.

:class:`MavlinkVehicle` imitates ArduPilot Copter or PX4 as a companion computer or a
ground station sees them (``vehicles/README_mavlink.md`` lists what is emulated and the
deviations).  It does no I/O: the caller feeds it received datagrams with
:meth:`MavlinkVehicle.receive` and advances simulation time with
:meth:`MavlinkVehicle.step`; both return the packed MAVLink 2 frames to send.  Time is
simulation time in seconds, supplied by the caller, so the machine is deterministic and
can run faster than real time.

Like ArduPilot's ``GCS_Common.cpp`` it dispatches, one protocol per module: commands
(:mod:`vehicles.mavlink_commands`), parameters (:mod:`vehicles.mavlink_params`), missions,
fences and rally points (:mod:`vehicles.mavlink_mission`), setpoints
(:mod:`vehicles.mavlink_setpoints`), FTP (:mod:`vehicles.mavlink_ftp`), signing
(:mod:`vehicles.mavlink_signing`), telemetry (:mod:`vehicles.mavlink_telemetry`); the
flight logic is :mod:`vehicles.copter_flight`.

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
ignored.  With a signing key, unsigned and wrongly signed messages are counted in
``counters.signing_rejected`` and dropped before any handler sees them.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Hashable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicles.copter_flight import CopterFlight
from vehicles.fence import Fence
from vehicles.flight_modes import Autopilot, Behaviour, FlightMode, boot_mode
from vehicles.guidance import Guidance, Orbit, Target, Trajectory
from vehicles.mavlink_commands import FORCE_MAGIC, CommandHandlers
from vehicles.mavlink_config import MAX_STREAM_RATE_HZ, StreamRates, VehicleConfig
from vehicles.mavlink_ftp import FtpServer
from vehicles.mavlink_mission import MissionItem, MissionItemProtocol
from vehicles.mavlink_setpoints import (
    SetpointContext,
    decode_attitude_target,
    decode_global_int,
    decode_local_ned,
    global_altitude_down,
)
from vehicles.mavlink_signing import Signing, SigningCounters
from vehicles.mavlink_telemetry import (
    LandedState,
    TelemetryContext,
    build_stream_message,
    home_position,
    statustext_messages,
    streamable,
)
from vehicles.navigator import Navigator
from vehicles.quadrotor import QuadrotorModel, QuadrotorState
from vehicles.rover import RoverState

__all__ = [
    "DEFAULT_LINK",
    "FORCE_MAGIC",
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

_DATA_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS: (
        mavlink2.MAVLINK_MSG_ID_SYS_STATUS,
        mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT,
        mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
        mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT,
    ),
    mavlink2.MAV_DATA_STREAM_POSITION: (
        mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    ),
    mavlink2.MAV_DATA_STREAM_EXTRA1: (
        mavlink2.MAVLINK_MSG_ID_ATTITUDE,
        mavlink2.MAVLINK_MSG_ID_AHRS2,
    ),
    mavlink2.MAV_DATA_STREAM_EXTRA2: (mavlink2.MAVLINK_MSG_ID_VFR_HUD,),
    mavlink2.MAV_DATA_STREAM_EXTRA3: (mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT,),
}
"""ArduPilot REQUEST_DATA_STREAM groups (Copter's ``STREAM_*_msgs``), restricted to the
messages emulated."""

_MISSION_TYPES = (
    mavlink2.MAV_MISSION_TYPE_MISSION,
    mavlink2.MAV_MISSION_TYPE_FENCE,
    mavlink2.MAV_MISSION_TYPE_RALLY,
)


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
    signing_rejected: int = 0
    """Messages dropped by signing: unsigned, wrongly signed or replayed."""


@dataclass
class _LinkStreams:
    """Stream rates (Hz), next due times (simulation s) and frame packer of one link."""

    rates: dict[int, float]
    next_due: dict[int, float]
    packer: mavlink2.MAVLink
    """Packs this link's frames: its ``seq`` is the link's MAVLink sequence number."""
    number: int = 0

    def pack(self, message: mavlink2.MAVLink_message, signing: Signing) -> bytes:
        """One frame of ``message`` with the link's next sequence number (signed if
        signing is on)."""
        signing.configure_packer(self.packer, self.number)
        frame = message.pack(self.packer)
        signing.after_send(self.packer)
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


class MavlinkVehicle(CommandHandlers, CopterFlight):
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
        self._target: Target | None = None
        self._hold_target: Trajectory | None = None
        self._orbit: Orbit | None = None
        self._yaw_override: float | None = None
        self._last_setpoint_time: float | None = None
        self._failsafe_action_at: float | None = None
        self._gcs_last_seen: float | None = None
        self._guidance = Guidance()
        self._navigator = Navigator(self._ap, config.home)
        self._nav_target: Trajectory | None = None
        self._nav_landing = False
        self._nav_rtl_pending = False
        self._fence = Fence()
        self._fence_breached = False
        self._command_frame: int | None = None
        self._signing = Signing()
        if config.signing_key is not None:
            self._signing.set_key(config.signing_key, 0)
        self._ftp = FtpServer(self._params, serve_params=self._ap is Autopilot.ARDUPILOT)
        self._default_rates = config.rates.by_message_id()
        self._links: dict[LinkId, _LinkStreams] = {}
        self._link: LinkId = DEFAULT_LINK  # the link of the datagram being handled
        self._outbox: list[mavlink2.MAVLink_message] = []
        self._text_id = 0
        self._home_announced = False
        home = self._home
        changed = {
            mavlink2.MAV_MISSION_TYPE_MISSION: self._mission_changed,
            mavlink2.MAV_MISSION_TYPE_FENCE: self._fence_changed,
            mavlink2.MAV_MISSION_TYPE_RALLY: self._rally_changed,
        }
        self._missions = {
            kind: MissionItemProtocol(
                kind, self._ap, self._send, self._text, home,
                validate=self._validate_fence if kind == mavlink2.MAV_MISSION_TYPE_FENCE else None,
                on_change=changed[kind],
            )
            for kind in _MISSION_TYPES
        }  # fmt: skip
        self._command_handlers = self._command_table()
        mission = self._on_mission_message
        self._message_handlers = {
            "HEARTBEAT": self._on_heartbeat,
            "SET_MODE": self._on_set_mode,
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_set_position_target,
            "SET_POSITION_TARGET_GLOBAL_INT": self._on_set_position_target,
            "SET_ATTITUDE_TARGET": self._on_set_position_target,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
            "PING": self._on_ping,
            "TIMESYNC": self._on_timesync,
            "REQUEST_DATA_STREAM": self._on_request_data_stream,
            "MISSION_REQUEST_LIST": mission,
            "MISSION_COUNT": mission,
            "MISSION_ITEM": mission,
            "MISSION_ITEM_INT": mission,
            "MISSION_REQUEST": mission,
            "MISSION_REQUEST_INT": mission,
            "MISSION_CLEAR_ALL": mission,
            "MISSION_SET_CURRENT": self._on_mission_set_current,
            "FILE_TRANSFER_PROTOCOL": self._on_file_transfer,
            "SETUP_SIGNING": self._on_setup_signing,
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
        if self._mode.behaviour is Behaviour.LAND or self._nav_landing:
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

    @property
    def signing_counters(self) -> SigningCounters:
        """What signing did with the messages received."""
        return self._signing.counters

    @property
    def signing_active(self) -> bool:
        """Whether a signing key is set."""
        return self._signing.active

    def set_unix_time(self, unix_seconds: float) -> None:
        """The wall clock, for the signing timestamp (ArduPilot takes it from GPS time)."""
        self._signing.set_unix_time(unix_seconds)

    def param(self, name: str) -> float:
        """Current value of parameter ``name`` (KeyError if it does not exist)."""
        return self._params.get(name)

    def mission_items(self, mission_type: int = mavlink2.MAV_MISSION_TYPE_MISSION) -> list:
        """The stored items of a mission type (ArduPilot's home not included)."""
        return list(self._missions[mission_type].items)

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
            self._links[link] = _LinkStreams(
                rates, dict.fromkeys(rates, self._time), packer, len(self._links)
            )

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
            if not self._signing.check(message):
                self.counters.signing_rejected += 1
                continue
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
                # The message's type only: a SETUP_SIGNING carries the key.
                _log.exception("vehicle %d: error handling a %s", self.system_id, kind)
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
        if not self._home_announced and not self._is_px4:
            # ArduPilot sets home at its first position fix and tells every link.
            self._home_announced = True
            self._send(home_position(self._context()))
        while self._time + self._dt <= now + 1e-9:
            self._advance()
        for protocol in self._missions.values():
            protocol.update(self._time)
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
            return streams.pack(message, self._signing)
        except Exception:  # e.g. a field outside its C type: must not take the vehicle down
            self.counters.handler_errors += 1
            _log.exception("vehicle %d: cannot pack a %s", self.system_id, message.get_type())
            return None

    def _streams(self) -> _LinkStreams:
        """Rates of the link whose datagram is being handled."""
        self.open_link(self._link)
        return self._links[self._link]

    def _send(self, message: mavlink2.MAVLink_message) -> None:
        self._outbox.append(message)

    def _send_now(self, message_id: int) -> None:
        """Send a streamable message now (an event: the mission's current item moved)."""
        self._send(build_stream_message(message_id, self._context()))

    def _text(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT; long texts go out whole, in chunks (see statustext_messages)."""
        self._text_id = self._text_id % 0xFFFF + 1  # opaque id of chunked texts: 1..65535
        self._outbox.extend(statustext_messages(severity, text, self._text_id))

    def _for_us(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.system_id):
            return False
        return target_component is None or target_component in (0, self.config.component_id)

    def _addressed(self, message: mavlink2.MAVLink_message, component: bool = True) -> bool:
        """Whether ``message`` targets this vehicle (counted in ``not_for_us`` if not)."""
        target_component = message.target_component if component else None
        if self._for_us(message.target_system, target_component):
            return True
        self.counters.not_for_us += 1
        return False

    def _home(self):
        return self.config.home

    def _mission_context(self) -> dict:
        protocol = self._missions[mavlink2.MAV_MISSION_TYPE_MISSION]
        total = len(protocol.items)
        if not total:
            state = mavlink2.MISSION_STATE_NO_MISSION
        elif self._navigator.finished:
            state = mavlink2.MISSION_STATE_COMPLETE
        elif self._mode.behaviour is Behaviour.AUTO:
            state = mavlink2.MISSION_STATE_ACTIVE
        else:
            state = mavlink2.MISSION_STATE_NOT_STARTED
        return {
            "mission_seq": self._navigator.current,
            "mission_total": total,
            "mission_state": state,
            "mission_mode": int(self._mode.behaviour is Behaviour.AUTO),
        }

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
            fence_breached=self._fence_breached,
            fence_enabled=self._fence_enabled(),
            **self._mission_context(),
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

    # ------------------------------------------------------------------ messages

    def _on_heartbeat(self, message: mavlink2.MAVLink_message, now: float) -> None:
        if message.type == mavlink2.MAV_TYPE_GCS:
            self._gcs_last_seen = now

    def _on_set_mode(self, message: mavlink2.MAVLink_message, now: float) -> None:
        if not self._addressed(message, component=False):
            return
        result = self._set_mode(message.base_mode, message.custom_mode, now)
        self._ack(message, mavlink2.MAV_CMD_DO_SET_MODE, result)

    def _ack(
        self, message: mavlink2.MAVLink_message, command: int, result: int, progress: int = 0
    ) -> None:
        self._send(
            mavlink2.MAVLink_command_ack_message(
                command, result, progress, 0, message.get_srcSystem(), message.get_srcComponent()
            )
        )

    def _on_command_long(self, message: mavlink2.MAVLink_message, now: float) -> None:
        m = message
        self._command(
            m, (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7), None, now
        )

    def _on_command_int(self, message: mavlink2.MAVLink_message, now: float) -> None:
        m = message
        params = (m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y), m.z)
        self._command(m, params, int(m.frame), now)

    def _command(
        self,
        message: mavlink2.MAVLink_message,
        params: tuple[float, ...],
        frame: int | None,
        now: float,
    ) -> None:
        if not self._addressed(message):
            return
        handler = self._command_handlers.get(message.command)
        after_ack: list[mavlink2.MAVLink_message] = []
        self._command_frame = frame
        if handler is None:
            result = mavlink2.MAV_RESULT_UNSUPPORTED
        else:
            result, after_ack = handler(params, now)
        self._ack(message, message.command, result)
        self._outbox.extend(after_ack)

    def _setpoint_context(self, now: float) -> SetpointContext:
        p = self._state.position_ned
        return SetpointContext(
            self._ap, (float(p[0]), float(p[1]), float(p[2])), self._state.yaw, self.config.home, now,
            self._params.get("WPNAV_SPEED_UP") / 100.0 if not self._is_px4 else 2.5,
            self._params.get("WPNAV_SPEED_DN") / 100.0 if not self._is_px4 else 1.5,
        )  # fmt: skip

    def _on_set_position_target(self, message: mavlink2.MAVLink_message, now: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT and SET_ATTITUDE_TARGET."""
        if not self._addressed(message):
            return
        decode = {
            "SET_POSITION_TARGET_LOCAL_NED": decode_local_ned,
            "SET_POSITION_TARGET_GLOBAL_INT": decode_global_int,
            "SET_ATTITUDE_TARGET": decode_attitude_target,
        }[message.get_type()]
        if not self._is_px4 and self._mode.behaviour is not Behaviour.GUIDED:
            self.counters.setpoints_ignored += 1  # ArduPilot: only GUIDED reads them
            return
        decoded = decode(message, self._setpoint_context(now))
        if decoded.text is not None:
            self._text(mavlink2.MAV_SEVERITY_CRITICAL, decoded.text)
        if decoded.stop:
            self.counters.setpoints_ignored += 1
            self._hold_position(now)
            return
        if decoded.target is None:
            self.counters.setpoints_ignored += 1
            return
        if self._is_px4:
            self._last_setpoint_time = now  # any setpoint is offboard proof of life
        self._set_guided_target(decoded.target, now)

    def _on_param_request_list(self, message: mavlink2.MAVLink_message, now: float) -> None:
        if self._addressed(message):
            self._outbox.extend(self._params.value_messages())

    def _on_param_request_read(self, message: mavlink2.MAVLink_message, now: float) -> None:
        if not self._addressed(message):
            return
        reply = self._params.read_request(message.param_id, message.param_index)
        if reply is not None:
            self._send(reply)

    def _on_param_set(self, message: mavlink2.MAVLink_message, now: float) -> None:
        if not self._addressed(message):
            return
        name, problem, reply = self._params.set_request(message.param_id, message.param_value)
        if problem is not None:
            self._text(mavlink2.MAV_SEVERITY_WARNING, f"Param {name} not set: {problem}")
        if reply is not None:
            self._send(reply)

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
        if not self._addressed(message):
            return
        stream = message.req_stream_id
        if stream == mavlink2.MAV_DATA_STREAM_ALL:
            ids = tuple(mid for group in _DATA_STREAM_GROUPS.values() for mid in group)
        else:
            ids = _DATA_STREAM_GROUPS.get(stream, ())
        ids = tuple(mid for mid in ids if mid in streamable(self._ap))
        rate = float(message.req_message_rate) if message.start_stop else 0.0
        streams = self._streams()
        for message_id in ids:
            streams.rates[message_id] = min(rate, MAX_STREAM_RATE_HZ)
            streams.next_due[message_id] = self._time

    def _on_mission_message(self, message: mavlink2.MAVLink_message, now: float) -> None:
        """The mission protocol of the message's ``mission_type`` (0 in a MAVLink 1 frame)."""
        if not self._addressed(message):
            return
        kind = message.get_type()
        protocol = self._missions.get(message.mission_type)
        if protocol is None:
            source = (message.get_srcSystem(), message.get_srcComponent())
            self._send(
                mavlink2.MAVLink_mission_ack_message(
                    *source, mavlink2.MAV_MISSION_UNSUPPORTED, message.mission_type
                )
            )
            return
        if (
            kind in ("MISSION_ITEM", "MISSION_ITEM_INT")
            and message.current in (2, 3)
            and not self._is_px4
        ):
            self._guided_mission_item(message, protocol)
        elif kind == "MISSION_REQUEST_LIST":
            protocol.handle_request_list(message)
        elif kind == "MISSION_COUNT":
            protocol.handle_count(message, now)
        elif kind in ("MISSION_ITEM", "MISSION_ITEM_INT"):
            protocol.handle_item(message, now)
        elif kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
            protocol.handle_request(message)
        elif kind == "MISSION_CLEAR_ALL":
            protocol.handle_clear_all(message)

    def _guided_mission_item(
        self, message: mavlink2.MAVLink_message, protocol: MissionItemProtocol
    ) -> None:
        """ArduPilot ``GCS_MAVLINK::handle_mission_item``: ``current`` 2 is a GUIDED
        destination (dronekit's ``simple_goto``, MAVProxy's ``guided``), 3 an altitude
        change; neither touches the stored mission.  Acked MISSION_ACK."""
        item = MissionItem.from_message(message)
        down = global_altitude_down(item.frame, item.z, self.config.home)
        ok = self._mode.behaviour is Behaviour.GUIDED and down is not None and math.isfinite(down)
        if ok:
            p = self._state.position_ned
            if message.current == 3:  # altitude only
                point = (float(p[0]), float(p[1]), down)
            else:
                north, east, _ = self.config.home.to_ned(item.latitude_deg, item.longitude_deg, 0.0)
                point = (north, east, down)
            self._set_guided_target(
                Trajectory(position=point, time=self._time, yaw_mode="travel"), self._time
            )
        result = mavlink2.MAV_MISSION_ACCEPTED if ok else mavlink2.MAV_MISSION_ERROR
        source = (message.get_srcSystem(), message.get_srcComponent())
        self._send(mavlink2.MAVLink_mission_ack_message(*source, result, protocol.mission_type))

    def _on_mission_set_current(self, message: mavlink2.MAVLink_message, now: float) -> None:
        if self._addressed(message) and not self._set_mission_current(int(message.seq)):
            self._text(mavlink2.MAV_SEVERITY_WARNING, f"Mission item {message.seq} does not exist")

    def _on_file_transfer(self, message: mavlink2.MAVLink_message, now: float) -> None:
        if message.target_network != 0 or not self._addressed(message):
            return
        for payload in self._ftp.handle(message):
            self._send(
                mavlink2.MAVLink_file_transfer_protocol_message(
                    0, message.get_srcSystem(), message.get_srcComponent(), list(payload)
                )
            )

    def _on_setup_signing(self, message: mavlink2.MAVLink_message, now: float) -> None:
        """ArduPilot ``handle_setup_signing``: store and use the key at once (the message
        got here signed with the current key, or signing was off)."""
        if not self._addressed(message):
            return
        self._signing.set_key(bytes(message.secret_key), int(message.initial_timestamp))
