"""An in-process ground station for the emulator's tests: pymavlink frames in, simulated
time chosen by the test (timeouts are checked exactly, no wall clock)."""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest  # noqa: F401 - the airborne helpers use pytest.approx
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicles.flight_modes import Autopilot
from vehicles.mavlink_rover import make_vehicle
from vehicles.mavlink_vehicle import VehicleConfig

ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
VELOCITY_ONLY = 0b110111000111
VELOCITY_YAW = 0b100111000111
VELOCITY_YAW_RATE = 0b010111000111
POSITION_ONLY = 0b110111111000
CUSTOM = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


class Harness:
    """A ground station talking to one in-process vehicle on a simulated clock."""

    def __init__(self, autopilot: Autopilot, **config: object) -> None:
        self.vehicle = make_vehicle(VehicleConfig(autopilot=autopilot, **config))
        self.gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        self.time = 0.0
        self.received: list[mavlink2.MAVLink_message] = []

    def decode(self, frames: list[bytes]) -> list[mavlink2.MAVLink_message]:
        parser = mavlink2.MAVLink(None)
        messages = []
        for frame in frames:
            messages.extend(parser.parse_buffer(frame) or [])
        assert all(m.get_type() != "BAD_DATA" for m in messages)
        for message in messages:
            assert message.get_srcSystem() == self.vehicle.system_id
        self.received.extend(messages)
        return messages

    def send(self, message: mavlink2.MAVLink_message) -> list[mavlink2.MAVLink_message]:
        return self.decode(self.vehicle.receive(message.pack(self.gcs), self.time))

    def command(self, command: int, *params: float, target: int = 1) -> mavlink2.MAVLink_message:
        padded = list(params) + [0.0] * (7 - len(params))
        replies = self.send(self.gcs.command_long_encode(target, 1, command, 0, *padded))
        acks = [m for m in replies if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1, replies
        assert acks[0].command == command
        assert (acks[0].target_system, acks[0].target_component) == (255, 190)
        return acks[0]

    def texts(self, replies: list[mavlink2.MAVLink_message]) -> list[str]:
        return [m.text for m in replies if m.get_type() == "STATUSTEXT"]

    def run(
        self,
        duration: float,
        setpoint: Callable[[], mavlink2.MAVLink_message] | None = None,
        rate_hz: float = 20.0,
    ) -> list[mavlink2.MAVLink_message]:
        messages: list[mavlink2.MAVLink_message] = []
        end = self.time + duration
        while self.time < end - 1e-9:
            self.time = min(end, self.time + 1.0 / rate_hz)
            if setpoint is not None:
                messages.extend(self.send(setpoint()))
            messages.extend(self.decode(self.vehicle.step(self.time)))
        return messages

    def velocity(
        self, north: float, east: float, down: float = 0.0, mask: int = VELOCITY_ONLY, **kw: float
    ) -> Callable[[], mavlink2.MAVLink_message]:
        nan = math.nan
        yaw, yaw_rate = kw.get("yaw", nan), kw.get("yaw_rate", nan)
        frame = int(kw.get("frame", mavlink2.MAV_FRAME_LOCAL_NED))
        return lambda: self.gcs.set_position_target_local_ned_encode(
            0, 1, 1, frame, mask, nan, nan, nan, north, east, down, nan, nan, nan, yaw, yaw_rate
        )

    def ap_mode(self, number: int) -> mavlink2.MAVLink_message:
        return self.command(mavlink2.MAV_CMD_DO_SET_MODE, CUSTOM, number)

    def px4_mode(self, main: int, sub: int = 0) -> mavlink2.MAVLink_message:
        return self.command(mavlink2.MAV_CMD_DO_SET_MODE, CUSTOM, main, sub)

    def arm(self, arm: bool = True, force: bool = False) -> mavlink2.MAVLink_message:
        return self.command(
            mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0, 21196.0 if force else 0.0
        )

    def takeoff(self, altitude: float) -> mavlink2.MAVLink_message:
        return self.command(mavlink2.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, altitude)

    def last(self, kind: str) -> mavlink2.MAVLink_message:
        return next(m for m in reversed(self.received) if m.get_type() == kind)


def ap_airborne(height: float = 3.0, **config: object) -> Harness:
    h = Harness(Autopilot.ARDUPILOT, **config)
    h.run(0.5)
    assert h.ap_mode(4).result == ACCEPTED
    assert h.arm().result == ACCEPTED
    assert h.takeoff(height).result == ACCEPTED
    h.run(6.0)
    assert h.vehicle.state.height == pytest.approx(height, abs=0.1)
    return h


def px4_airborne(**config: object) -> Harness:
    h = Harness(Autopilot.PX4, **config)
    h.run(0.5)
    assert h.arm().result == ACCEPTED
    assert h.takeoff(math.nan).result == ACCEPTED
    h.run(6.0)
    assert h.vehicle.mode.name == "AUTO.LOITER"
    return h


def mission_item(
    command: int,
    lat: float = 0.0,
    lon: float = 0.0,
    alt: float = 0.0,
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
    frame: int = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
) -> dict:
    """The fields of one MISSION_ITEM_INT (``lat``/``lon`` in degrees)."""
    return {
        "command": command, "frame": frame, "params": params,
        "x": int(round(lat * 1e7)), "y": int(round(lon * 1e7)), "z": alt,
    }  # fmt: skip


def upload(
    h: Harness, items: list[dict], mission_type: int = mavlink2.MAV_MISSION_TYPE_MISSION
) -> tuple[int, list[mavlink2.MAVLink_message]]:
    """Upload ``items`` as a GCS does, answering the vehicle's requests; returns the
    MISSION_ACK's result and the requests seen."""
    replies = h.send(h.gcs.mission_count_encode(1, 1, len(items), mission_type))
    requests = []
    for _ in range(len(items) + 1):
        acks = [m for m in replies if m.get_type() == "MISSION_ACK"]
        if acks:
            return acks[-1].type, requests
        request = next(
            m for m in replies if m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT")
        )
        requests.append(request)
        fields = items[request.seq]
        replies = h.send(
            h.gcs.mission_item_int_encode(
                1, 1, request.seq, fields["frame"], fields["command"], 0, 1, *fields["params"],
                fields["x"], fields["y"], fields["z"], mission_type,
            )
        )  # fmt: skip
    raise AssertionError(f"no MISSION_ACK after {len(items)} items: {replies}")


def download(
    h: Harness, mission_type: int = mavlink2.MAV_MISSION_TYPE_MISSION
) -> list[mavlink2.MAVLink_message]:
    """MISSION_REQUEST_LIST, then every item with MISSION_REQUEST_INT."""
    (count,) = [m for m in h.send(h.gcs.mission_request_list_encode(1, 1, mission_type))
                if m.get_type() == "MISSION_COUNT"]  # fmt: skip
    items = []
    for seq in range(count.count):
        replies = h.send(h.gcs.mission_request_int_encode(1, 1, seq, mission_type))
        items += [m for m in replies if m.get_type() == "MISSION_ITEM_INT"]
    assert len(items) == count.count
    return items


def position_target(
    h: Harness,
    mask: int,
    frame: int = mavlink2.MAV_FRAME_LOCAL_NED,
    position: tuple[float, float, float] = (0.0, 0.0, 0.0),
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0),
    accel: tuple[float, float, float] = (0.0, 0.0, 0.0),
    yaw: float = 0.0,
    yaw_rate: float = 0.0,
) -> Callable[[], mavlink2.MAVLink_message]:
    """A SET_POSITION_TARGET_LOCAL_NED factory for :meth:`Harness.run`."""
    return lambda: h.gcs.set_position_target_local_ned_encode(
        0, 1, 1, frame, mask, *position, *velocity, *accel, yaw, yaw_rate
    )


def global_target(
    h: Harness,
    mask: int,
    lat: float,
    lon: float,
    alt: float,
    frame: int = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> Callable[[], mavlink2.MAVLink_message]:
    """A SET_POSITION_TARGET_GLOBAL_INT factory for :meth:`Harness.run`."""
    return lambda: h.gcs.set_position_target_global_int_encode(
        0, 1, 1, frame, mask, int(round(lat * 1e7)), int(round(lon * 1e7)), alt,
        *velocity, 0, 0, 0, 0, 0,
    )  # fmt: skip


def of_type(messages: list[mavlink2.MAVLink_message], kind: str) -> list[mavlink2.MAVLink_message]:
    return [m for m in messages if m.get_type() == kind]


def distance_to(h: Harness, north: float, east: float) -> float:
    p = h.vehicle.state.position_ned
    return math.hypot(float(p[0]) - north, float(p[1]) - east)
