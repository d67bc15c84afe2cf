"""One MAVLink vehicle, as the companion computer of a team sees it (pymavlink, real sockets).

:class:`VehicleLink` connects to an ArduPilot or PX4 vehicle (or hetcov's emulator), tells
which autopilot and which kind of vehicle it is from its HEARTBEAT, runs the mode / arm /
take-off sequence of that autopilot, and from then on streams velocity setpoints
(SET_POSITION_TARGET_LOCAL_NED) from its own thread, so that a slow control step never
starves the autopilot.  A multirotor gets velocity-only setpoints in MAV_FRAME_LOCAL_NED.
An ArduPilot Rover (HEARTBEAT type MAV_TYPE_GROUND_ROVER) is put in GUIDED and armed, and
gets forward speed plus turn rate (MAV_FRAME_BODY_NED, ``vx`` the signed speed, type mask
0x05E7, as Rover's GUIDED mode documents).  Each new command is also sent at once, and a
command older than ``command_stale_after`` is streamed as zero velocity.  A receive thread keeps the latest LOCAL_POSITION_NED,
ATTITUDE, HEARTBEAT and EXTENDED_SYS_STATE.  Every message in and out is written to a
``.tlog`` (8-byte big-endian microsecond timestamp, then the raw frame), the format
MAVProxy and QGroundControl read.
"""

from __future__ import annotations

import math
import os
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from robotarium_shim.backends.base import BackendError  # noqa: E402

mavlink = mavutil.mavlink

ARDUPILOT = "ardupilot"
PX4 = "px4"
COPTER_GUIDED, COPTER_LAND = 4, 9
ROVER_HOLD, ROVER_GUIDED = 4, 15
PX4_MAIN_OFFBOARD = 6
VELOCITY_ONLY_MASK = 0b0000_1101_1100_0111  # ignore position, acceleration, yaw, yaw rate
SPEED_YAW_RATE_MASK = 0b0000_0101_1110_0111  # Rover: use vx, vy and yaw rate, ignore the rest


class MavlinkError(BackendError):
    """A vehicle did not answer, refused a step of the start-up sequence, or timed out."""


@dataclass(frozen=True)
class LinkOptions:
    """Timing and flight options of a MAVLink vehicle (s, m, Hz)."""

    heartbeat_timeout: float = 10.0  # waiting for the first HEARTBEAT
    command_timeout: float = 5.0  # waiting for a COMMAND_ACK
    takeoff_altitude: float = 1.0
    takeoff_timeout: float = 30.0
    land_timeout: float = 30.0
    disarm_timeout: float = 5.0  # after touchdown, for the vehicle to report disarmed
    setpoint_rate: float = 20.0  # velocity setpoints per second (>= 10)
    lost_after: float = 2.0  # a vehicle whose last HEARTBEAT is older is lost
    # The stream sends zero velocity (a copter holds, a rover stops) while the latest
    # command is older than this: a stalled control loop does not leave a stale velocity on.
    command_stale_after: float = 0.25
    # A vehicle is lost once its heartbeat has been older than lost_after at checks this far
    # apart: a check made while the receive thread was held up (a starved process still has
    # the heartbeat in its socket) does not count.
    lost_confirm: float = 0.5
    altitude_gain: float = 1.0  # vertical speed per metre of altitude error
    max_climb: float = 0.5
    # MAVLink 2 signing: every frame sent is signed with this 32-byte key, and what the
    # vehicle sends unsigned or wrongly signed is dropped (never shown in a repr).
    signing_key: bytes | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        for name in ("heartbeat_timeout", "command_timeout", "takeoff_altitude", "takeoff_timeout",
                     "land_timeout", "disarm_timeout", "lost_after", "altitude_gain",
                     "max_climb", "command_stale_after", "lost_confirm"):  # fmt: skip
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"LinkOptions.{name} must be positive, got {value!r}")
        key = self.signing_key
        if key is not None and (not isinstance(key, bytes) or len(key) != 32):
            raise ValueError("LinkOptions.signing_key must be 32 bytes (the key is not shown)")
        if not self.setpoint_rate >= 10:
            raise ValueError(
                f"LinkOptions.setpoint_rate must be at least 10 Hz, got {self.setpoint_rate!r}"
            )


@dataclass
class VehicleState:
    """What the latest telemetry says (local NED, metres, radians)."""

    north: float = 0.0
    east: float = 0.0
    down: float = 0.0
    yaw: float = 0.0
    heartbeat_at: float = -math.inf
    autopilot: str | None = None
    custom_mode: int = 0
    armed: bool = False
    landed_state: int = 0
    position_seen: bool = False
    acks: dict[int, int] = field(default_factory=dict)
    mav_type: int | None = None  # HEARTBEAT type: MAV_TYPE_GROUND_ROVER, QUADROTOR, ...

    @property
    def rover(self) -> bool:
        """Whether the vehicle is a ground rover (driven by speed and turn rate)."""
        return self.mav_type == mavlink.MAV_TYPE_GROUND_ROVER


class TlogWriter:
    """Appends timestamped raw frames to a ``.tlog`` file (thread-safe)."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(path, "ab")  # noqa: SIM115 - closed in close()
        self._lock = threading.Lock()

    def write(self, frame: bytes) -> None:
        with self._lock:
            if not self._file.closed:
                self._file.write(struct.pack(">Q", int(time.time() * 1e6)) + frame)

    def close(self) -> None:
        with self._lock:
            self._file.close()


def _next_deadline(deadline: float, period: float, now: float) -> float:
    """The first ``deadline + k * period`` (k >= 1) not before ``now``: missed periods are skipped."""
    deadline += period
    if deadline < now:
        deadline += math.ceil((now - deadline) / period) * period
    return deadline


class StreamSchedule:
    """When the setpoint stream and the 1 Hz GCS heartbeat are due (times in seconds of any
    monotonic clock, so a test can drive it with a fake one).

    A deadline schedule: setpoint ``n`` is due at ``start + n * period`` however long the
    sends and the wake-ups took (waiting a whole period after the work stretched every
    period by them: 18.7 Hz instead of 20 next to a busy control loop).  Periods missed
    entirely, when the thread was held up for longer than a period, are skipped rather
    than sent in a burst: one setpoint per wake-up at most.
    """

    def __init__(self, rate: float, start: float) -> None:
        self.period = 1.0 / rate
        self.next_setpoint = start
        self.next_heartbeat = start

    def wait(self, now: float) -> float:
        """Seconds to sleep before the next setpoint is due (0: it is)."""
        return max(0.0, self.next_setpoint - now)

    def due(self, now: float) -> tuple[bool, bool]:
        """Whether a setpoint and a heartbeat are due at ``now``; advances the schedule."""
        setpoint = now >= self.next_setpoint
        if setpoint:
            self.next_setpoint = _next_deadline(self.next_setpoint, self.period, now)
        heartbeat = now >= self.next_heartbeat
        if heartbeat:
            self.next_heartbeat = _next_deadline(self.next_heartbeat, 1.0, now)
        return setpoint, heartbeat


class VehicleLink:
    """A connected vehicle.  ``url`` is a pymavlink connection string
    (``udpout:HOST:PORT``, ``udpin:HOST:PORT``, ``tcp:HOST:PORT``)."""

    def __init__(
        self,
        url: str,
        system_id: int | None,
        tlog: Path,
        options: LinkOptions,
        report: Callable[[str], None] | None = None,
        name: str | None = None,
    ) -> None:
        """``report`` is told a short line at each stage (connected, armed, airborne,
        landed), prefixed with ``name`` (default: the URL)."""
        self.url = url
        self._report = report or (lambda line: None)
        self.name = name or url
        self.options = options
        self.target_system = system_id
        self.state = VehicleState()
        self._tlog = TlogWriter(tlog)
        self._send_lock = threading.Lock()
        self._state_lock = threading.Lock()
        self._stop = threading.Event()
        self._velocity_ned = (0.0, 0.0, 0.0)
        self._drive = (0.0, 0.0)  # rover: forward speed (m/s), NED yaw rate (rad/s)
        self._commanded_at = math.inf  # monotonic time of the latest command (inf: none yet)
        self._streaming = False
        self._target_down = -options.takeoff_altitude
        try:
            self.conn = mavutil.mavlink_connection(
                url, source_system=255, source_component=190, dialect="ardupilotmega"
            )
        except OSError as exc:
            self._tlog.close()
            raise MavlinkError(f"{url}: cannot open the connection: {exc}") from exc
        if options.signing_key is not None:
            self.conn.setup_signing(options.signing_key, sign_outgoing=True)
        self._rx = threading.Thread(
            target=self._receive_loop, name=f"mavlink-rx {url}", daemon=True
        )
        self._tx = threading.Thread(target=self._stream_loop, name=f"mavlink-tx {url}", daemon=True)
        self._rx.start()
        self._tx.start()

    # ------------------------------------------------------------------ plumbing

    def send(self, msg) -> None:
        with self._send_lock:
            buf = msg.pack(self.conn.mav)
            try:
                self.conn.write(buf)
            except OSError:
                return  # the vehicle's socket is gone; lost-vehicle detection reports it
            self._tlog.write(buf)

    def _receive_loop(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.05)
            except (OSError, ValueError):
                time.sleep(0.05)
                continue
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            self._tlog.write(msg.get_msgbuf())
            self._on_message(msg)

    def _on_message(self, msg) -> None:
        src = msg.get_srcSystem()
        if self.target_system is not None and src != self.target_system:
            return
        kind = msg.get_type()
        with self._state_lock:
            s = self.state
            if kind == "HEARTBEAT" and msg.type != mavlink.MAV_TYPE_GCS:
                if self.target_system is None:
                    self.target_system = src
                s.heartbeat_at = time.monotonic()
                s.autopilot = PX4 if msg.autopilot == mavlink.MAV_AUTOPILOT_PX4 else ARDUPILOT
                s.custom_mode = msg.custom_mode
                s.mav_type = msg.type
                s.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            elif kind == "LOCAL_POSITION_NED":
                s.north, s.east, s.down = msg.x, msg.y, msg.z
                s.position_seen = True
            elif kind == "ATTITUDE":
                s.yaw = msg.yaw
            elif kind == "EXTENDED_SYS_STATE":
                s.landed_state = msg.landed_state
            elif kind == "COMMAND_ACK":
                s.acks[msg.command] = msg.result

    def _stream_loop(self) -> None:
        """GCS HEARTBEAT at 1 Hz and, while streaming, setpoints at ``setpoint_rate``, on
        the :class:`StreamSchedule` of the monotonic clock."""
        schedule = StreamSchedule(self.options.setpoint_rate, time.monotonic())
        while not self._stop.wait(schedule.wait(time.monotonic())):
            now = time.monotonic()
            setpoint, heartbeat = schedule.due(now)
            if heartbeat:
                self.send(
                    self.conn.mav.heartbeat_encode(
                        mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
                    )
                )
            if setpoint and self._streaming:
                self._send_setpoint(
                    stop=now - self._commanded_at > self.options.command_stale_after
                )

    def _send_setpoint(self, stop: bool = False) -> None:
        """One setpoint of the latest command (``stop``: zero velocity): speed and turn rate
        for a rover, a horizontal velocity with altitude hold for a multirotor."""
        if self.target_system is None:
            return
        with self._state_lock:
            rover, down = self.state.rover, self.state.down
        if rover:
            speed, yaw_rate = (0.0, 0.0) if stop else self._drive
            self.send(self.conn.mav.set_position_target_local_ned_encode(
                0, self.target_system, 1, mavlink.MAV_FRAME_BODY_NED, SPEED_YAW_RATE_MASK,
                0, 0, 0, speed, 0, 0, 0, 0, 0, 0, yaw_rate,
            ))  # fmt: skip
            return
        vn, ve, vd = (0.0, 0.0, 0.0) if stop else self._velocity_ned
        o = self.options
        vd = max(-o.max_climb, min(o.max_climb, vd + o.altitude_gain * (self._target_down - down)))
        self.send(self.conn.mav.set_position_target_local_ned_encode(
            0, self.target_system, 1, mavlink.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY_MASK,
            0, 0, 0, vn, ve, vd, 0, 0, 0, 0, 0,
        ))  # fmt: skip

    def snapshot(self) -> VehicleState:
        with self._state_lock:
            s = self.state
            return VehicleState(s.north, s.east, s.down, s.yaw, s.heartbeat_at, s.autopilot,
                                s.custom_mode, s.armed, s.landed_state, s.position_seen, dict(s.acks),
                                s.mav_type)  # fmt: skip

    def heartbeat_age(self) -> float:
        return time.monotonic() - self.snapshot().heartbeat_at

    def set_velocity(self, north: float, east: float) -> None:
        """A multirotor's horizontal velocity (m/s, NED), altitude held: sent now (once
        streaming) and streamed."""
        self._velocity_ned = (float(north), float(east), 0.0)
        self._commanded_at = time.monotonic()
        if self._streaming:
            self._send_setpoint()

    def set_drive(self, speed: float, turn_rate: float) -> None:
        """A rover's forward speed (m/s, negative reverses) and turn rate (rad/s,
        counter-clockwise positive, as the arena's heading): sent now and streamed."""
        self._drive = (float(speed), -float(turn_rate))  # NED yaw rate is clockwise
        self._commanded_at = time.monotonic()
        if self._streaming:
            self._send_setpoint()

    def hold(self) -> None:
        """Zero velocity from now on: a multirotor holds, a rover stops."""
        self._velocity_ned, self._drive = (0.0, 0.0, 0.0), (0.0, 0.0)
        self._commanded_at = time.monotonic()
        if self._streaming:
            self._send_setpoint()

    # ------------------------------------------------------------------ sequences

    def _wait(self, condition, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition(self.snapshot()):
                return
            time.sleep(0.02)
        raise MavlinkError(f"{self.url}: timed out after {timeout:g} s waiting for {what}")

    def command(self, command: int, *params: float, accept_in_progress: bool = False) -> None:
        """Send COMMAND_LONG and wait for its ACK; raise unless ACCEPTED."""
        p = list(params) + [0.0] * (7 - len(params))
        with self._state_lock:
            self.state.acks.pop(command, None)
        self.send(self.conn.mav.command_long_encode(self.target_system, 1, command, 0, *p))
        self._wait(
            lambda s: command in s.acks,
            self.options.command_timeout,
            f"COMMAND_ACK of command {command}",
        )
        result = self.snapshot().acks[command]
        ok = result == mavlink.MAV_RESULT_ACCEPTED or (
            accept_in_progress and result == mavlink.MAV_RESULT_IN_PROGRESS
        )
        if not ok:
            raise MavlinkError(f"{self.url}: command {command} refused with MAV_RESULT {result}")

    def connect(self) -> None:
        """Wait for the vehicle's HEARTBEAT and ask for the telemetry the backend needs."""
        self._wait(lambda s: s.autopilot is not None, self.options.heartbeat_timeout, "a HEARTBEAT")
        pose_rate = 50 if self.snapshot().rover else 30  # a rover's heading turns fast
        for message_id, rate in ((mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, pose_rate),
                                 (mavlink.MAVLINK_MSG_ID_ATTITUDE, pose_rate),
                                 (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 5)):  # fmt: skip
            self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, message_id, 1e6 / rate)
        self._wait(lambda s: s.position_seen, self.options.command_timeout, "LOCAL_POSITION_NED")
        s = self.snapshot()
        kind = "rover" if s.rover else "copter"
        self._report(
            f"{self.name}: connected, {'PX4' if s.autopilot == PX4 else 'ArduPilot'} {kind}"
        )

    def start(self) -> None:
        """Get ready to move: a rover is put in GUIDED and armed (:meth:`start_driving`), a
        multirotor takes off (:meth:`take_off`)."""
        if self.snapshot().rover:
            self.start_driving()
        else:
            self.take_off()

    def finish(self) -> None:
        """Stop for good: a rover is held and disarmed (:meth:`park`), a multirotor lands."""
        if self.snapshot().rover:
            self.park()
        else:
            self.land()

    def start_driving(self) -> None:
        """ArduPilot Rover: GUIDED, arm, then stream zero speed and turn rate."""
        if self.snapshot().autopilot == PX4:
            raise MavlinkError(f"{self.url}: PX4 rovers are not supported (ArduPilot Rover is)")
        self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                     ROVER_GUIDED)  # fmt: skip
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        self._drive = (0.0, 0.0)
        self._streaming = True
        self._report(f"{self.name}: armed in GUIDED")

    def park(self) -> None:
        """Stop streaming, switch to HOLD (the rover brakes) and disarm; best effort."""
        self._streaming = False
        if self.target_system is None:
            return
        try:
            self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                         ROVER_HOLD)  # fmt: skip
            self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
            self._wait(lambda s: not s.armed, self.options.disarm_timeout, "the disarm")
            self._report(f"{self.name}: parked and disarmed")
        except MavlinkError:
            pass  # the rover's own setpoint timeout stops it

    def take_off(self) -> None:
        """Mode, arm and climb to ``takeoff_altitude``, the way the detected autopilot wants it."""
        alt = self.options.takeoff_altitude
        self._report(f"{self.name}: arming and taking off to {alt:g} m")
        if self.snapshot().autopilot == PX4:
            # PX4 accepts OFFBOARD only while setpoints stream: stream zero velocity first.
            self.set_velocity(0.0, 0.0)
            self._target_down = self.snapshot().down
            self._streaming = True
            time.sleep(1.2)
            self.command(
                mavlink.MAV_CMD_DO_SET_MODE,
                mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                PX4_MAIN_OFFBOARD,
            )
            self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            self._target_down = -alt  # the stream's altitude hold climbs
        else:
            self.command(
                mavlink.MAV_CMD_DO_SET_MODE,
                mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                COPTER_GUIDED,
            )
            self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, alt)
        self._wait(
            lambda s: -s.down >= 0.9 * alt, self.options.takeoff_timeout, f"the climb to {alt:g} m"
        )
        self._target_down = -alt
        self.set_velocity(0.0, 0.0)
        self._streaming = True
        self._report(f"{self.name}: airborne at {-self.snapshot().down:.1f} m")

    def land(self) -> None:
        """Stop streaming, command a landing, wait for the ground and then for the disarm.

        Best effort, bounded by ``land_timeout`` and ``disarm_timeout``.  Waiting for
        the disarm keeps it in the tlog: PX4 disarms COM_DISARM_LAND (2 s) after
        touchdown, and the log is closed right after this returns.
        """
        self._streaming = False
        if self.target_system is None:
            return
        self._report(f"{self.name}: landing")
        try:
            self.command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, 0)
        except MavlinkError:
            if self.snapshot().autopilot == ARDUPILOT:  # try the mode instead
                self.send(
                    self.conn.mav.set_mode_encode(
                        self.target_system, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, COPTER_LAND
                    )
                )
        try:
            self._wait(lambda s: s.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND or not s.armed,
                       self.options.land_timeout, "touchdown")  # fmt: skip
        except MavlinkError:
            return  # still flying: no disarm to wait for
        try:
            self._wait(lambda s: not s.armed, self.options.disarm_timeout, "the disarm")
            self._report(f"{self.name}: landed and disarmed")
        except MavlinkError:
            self._report(f"{self.name}: landed (still armed)")

    def close(self) -> None:
        self._stop.set()
        for thread in (self._rx, self._tx):
            if thread.is_alive() and thread is not threading.current_thread():
                thread.join(timeout=1.0)
        try:
            self.conn.close()
        except OSError:
            pass
        self._tlog.close()
