"""A minimal pymavlink ground station used by the emulator's UDP tests.

It talks to one vehicle over ``udpout:`` with real pymavlink (``mavutil``) in
MAVLink 2, keeps the last message of each type from that vehicle, and collects
its STATUSTEXTs, reassembling chunked ones (``id``/``chunk_seq``) as a GCS does.
"""

from __future__ import annotations

import math
import os
import random
import socket
import time
from collections.abc import Callable

os.environ["MAVLINK20"] = "1"  # must be set before mavutil picks its dialect

from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink

CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
VELOCITY_ONLY = 0b110111000111
VELOCITY_YAW = 0b100111000111


def free_udp_port_block(count: int, attempts: int = 50) -> int:
    """A base port such that ``count`` consecutive UDP ports on loopback are free now."""
    rng = random.Random()
    for _ in range(attempts):
        base = rng.randrange(20000, 60000 - count)
        sockets = []
        try:
            for port in range(base, base + count):
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                sockets.append(sock)
                sock.bind(("127.0.0.1", port))
        except OSError:
            continue
        finally:
            for sock in sockets:
                sock.close()
        return base
    raise RuntimeError(f"no block of {count} free UDP ports found")


class GcsClient:
    """One pymavlink connection to one emulated vehicle."""

    def __init__(self, port: int, target_system: int = 1, host: str = "127.0.0.1") -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpout:{host}:{port}",
            source_system=255,
            source_component=190,
            dialect="ardupilotmega",
        )
        self.target = target_system
        self.last: dict[str, object] = {}
        self.texts: list[str] = []
        """Whole STATUSTEXT texts, in order of completion."""
        self._chunks: dict[int, dict[int, str]] = {}
        self.received = 0
        self._last_heartbeat = 0.0

    def close(self) -> None:
        self.conn.close()

    def heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        self._last_heartbeat = time.monotonic()

    def pump(self, duration: float = 0.0) -> list:
        """Receive for ``duration`` seconds (at least one non-blocking pass)."""
        end = time.monotonic() + duration
        messages = []
        while True:
            if time.monotonic() - self._last_heartbeat >= 1.0:
                self.heartbeat()
            remaining = end - time.monotonic()
            if remaining > 0:
                message = self.conn.recv_match(blocking=True, timeout=remaining)
            else:  # recv_match returns at once, unread, when given timeout=0
                message = self.conn.recv_match(blocking=False)
            if message is None:
                if remaining <= 0:
                    return messages
                continue
            if message.get_type() == "BAD_DATA" or message.get_srcSystem() != self.target:
                continue
            self.received += 1
            self.last[message.get_type()] = message
            if message.get_type() == "STATUSTEXT":
                self._on_statustext(message)
            messages.append(message)

    def _on_statustext(self, message) -> None:
        if message.id == 0:  # the only chunk
            self.texts.append(message.text)
            return
        chunks = self._chunks.setdefault(message.id, {})
        chunks[message.chunk_seq] = message.text
        if len(message.text) < 50:  # a NUL in the field: the last chunk
            del self._chunks[message.id]
            self.texts.append("".join(chunks[seq] for seq in sorted(chunks)))

    def wait(
        self, kind: str, timeout: float = 5.0, condition: Callable[[object], bool] | None = None
    ):
        """The next message of type ``kind`` (satisfying ``condition``); AssertionError if none."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for message in self.pump(min(0.05, max(0.0, end - time.monotonic()))):
                if message.get_type() == kind and (condition is None or condition(message)):
                    return message
        raise AssertionError(f"no {kind} from system {self.target} within {timeout} s")

    def wait_types(self, kinds: tuple[str, ...], timeout: float = 5.0):
        """The next message of any type in ``kinds``; AssertionError if none."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for message in self.pump(min(0.05, max(0.0, end - time.monotonic()))):
                if message.get_type() in kinds:
                    return message
        raise AssertionError(f"none of {kinds} from system {self.target} within {timeout} s")

    def connect(self, timeout: float = 5.0):
        """Greet the vehicle and wait for its heartbeat."""
        self.heartbeat()
        return self.wait("HEARTBEAT", timeout)

    def command(self, command: int, *params: float, timeout: float = 2.0):
        """Send COMMAND_LONG (retrying like a GCS would) and return its COMMAND_ACK."""
        padded = list(params) + [0.0] * (7 - len(params))
        for confirmation in range(3):
            self.conn.mav.command_long_send(self.target, 1, command, confirmation, *padded)
            try:
                return self.wait("COMMAND_ACK", timeout, lambda m: m.command == command)
            except AssertionError:
                continue
        raise AssertionError(f"no COMMAND_ACK for command {command} from system {self.target}")

    def arm(self, arm: bool = True):
        return self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0)

    def set_mode_ardupilot(self, number: int):
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, CUSTOM, number)

    def set_mode_px4(self, main: int, sub: int = 0):
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, CUSTOM, main, sub)

    def takeoff(self, altitude: float):
        return self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, altitude)

    def land(self):
        return self.command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan)

    def send_velocity(
        self, north: float, east: float, down: float = 0.0, yaw: float | None = None
    ) -> None:
        nan = math.nan
        mask = VELOCITY_ONLY if yaw is None else VELOCITY_YAW
        self.conn.mav.set_position_target_local_ned_send(
            0,
            self.target,
            1,
            mavlink.MAV_FRAME_LOCAL_NED,
            mask,
            nan,
            nan,
            nan,
            north,
            east,
            down,
            nan,
            nan,
            nan,
            nan if yaw is None else yaw,
            nan,
        )

    def param_set(self, name: str, value: float):
        self.conn.mav.param_set_send(
            self.target, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32
        )
        return self.wait("PARAM_VALUE", 3.0, lambda m: m.param_id == name)

    def position(self):
        """Last LOCAL_POSITION_NED received."""
        return self.last["LOCAL_POSITION_NED"]


def fly_all(
    clients: list[GcsClient],
    duration: float,
    setpoints: list[tuple[float, float, float]] | None = None,
    rate_hz: float = 20.0,
) -> None:
    """Stream velocity setpoints to every client for ``duration`` wall seconds."""
    period = 1.0 / rate_hz
    end = time.monotonic() + duration
    next_send = time.monotonic()
    while time.monotonic() < end:
        if setpoints is not None and time.monotonic() >= next_send:
            for client, setpoint in zip(clients, setpoints, strict=True):
                client.send_velocity(*setpoint)
            next_send += period
        for client in clients:
            client.pump(0.0)
        time.sleep(0.002)
