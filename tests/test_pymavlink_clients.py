"""pymavlink ground stations over real UDP against `hetcov sitl`: missions built with
pymavlink's own waypoint loader (mavwp) and flown, fences, MAVFTP's param.pck, position,
global and attitude targets, DO_REPOSITION and DO_ORBIT; ArduPilot copter, PX4 copter and
rover.  Real time (moderate speed-up): the slow tier.  The waits are bounds on completion."""

from __future__ import annotations

import math
import struct

import pytest

from tests.mavlink_gcs_client import GcsClient, mavlink
from tests.test_mavlink_status import decode_param_pck
from tests.test_sitl_udp import take_off, wait_height
from vehicles.flight_modes import Autopilot, PX4Main, PX4Sub
from vehicles.sitl import SitlFleet

pytestmark = pytest.mark.slow
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
SPEEDUP = 4.0


@pytest.fixture
def gcs():
    opened: list[GcsClient] = []

    def connect(fleet: SitlFleet) -> GcsClient:
        client = GcsClient(fleet.ports[1], 1)
        opened.append(client)
        client.connect()
        return client

    yield connect
    for client in opened:
        client.close()


def loader_of(home, points, ardupilot: bool):
    """A mavwp loader of (command, north, east, altitude, param1) items; ArduPilot's item 0
    (home) first when ``ardupilot``."""
    from pymavlink import mavwp  # after tests.mavlink_gcs_client chose MAVLink 2

    loader = mavwp.MAVWPLoader()

    def add(command, frame, lat, lon, alt, param1=0.0):
        loader.add(mavlink.MAVLink_mission_item_int_message(
            1, 1, loader.count(), frame, command, 0, 1, param1, 0, 0, 0,
            round(lat * 1e7), round(lon * 1e7), alt, 0))  # fmt: skip

    if ardupilot:
        add(mavlink.MAV_CMD_NAV_WAYPOINT, 0, home.latitude_deg, home.longitude_deg, home.altitude_m)
    for command, north, east, alt, param1 in points:
        lat, lon, _ = home.to_geodetic(north, east, 0.0)
        add(command, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, lat, lon, alt, param1)
    return loader


def upload(client: GcsClient, loader, mission_type: int = 0) -> int:
    """MISSION_COUNT, then each item the vehicle requests; returns the MISSION_ACK's result."""
    client.conn.mav.mission_count_send(1, 1, loader.count(), mission_type)
    while True:
        message = client.wait_types(("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"))
        if message.get_type() == "MISSION_ACK":
            return message.type
        item = loader.wp(message.seq)
        item.mission_type = mission_type
        client.conn.mav.send(item)


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_a_mavwp_mission_uploads_and_flies(autopilot: Autopilot, gcs) -> None:
    params = {"WPNAV_SPEED": 500} if autopilot is Autopilot.ARDUPILOT else {"NAV_ACC_RAD": 2.0}
    with SitlFleet(
        count=1, autopilot=autopilot, base_port=0, speedup=SPEEDUP, params=params
    ) as fleet:
        client = gcs(fleet)
        home = fleet.vehicle(1).config.home
        ardupilot = autopilot is Autopilot.ARDUPILOT
        points = [(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 5.0, 0), (mavlink.MAV_CMD_NAV_WAYPOINT, 20, 0, 5.0, 0),
                  (mavlink.MAV_CMD_NAV_LAND, 20, 0, 0, 0)]  # fmt: skip
        assert upload(client, loader_of(home, points, ardupilot)) == mavlink.MAV_MISSION_ACCEPTED
        client.conn.mav.mission_request_list_send(1, 1, 0)
        count = client.wait("MISSION_COUNT", 3.0)
        assert count.count == len(points) + ardupilot  # ArduPilot counts its home at 0
        if ardupilot:
            assert client.set_mode_ardupilot(4).result == ACCEPTED
            assert client.arm().result == ACCEPTED
            assert client.command(mavlink.MAV_CMD_MISSION_START).result == ACCEPTED
        else:
            assert client.set_mode_px4(PX4Main.AUTO, PX4Sub.MISSION).result == ACCEPTED
            assert client.arm().result == ACCEPTED
        reached = [client.wait("MISSION_ITEM_REACHED", 40.0).seq for _ in points]
        assert reached == list(range(ardupilot, len(points) + ardupilot))
        client.wait(
            "HEARTBEAT", 20.0, lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        )
        north = fleet.vehicle(1).snapshot().state.position_ned[0]
        assert north == pytest.approx(20.0, abs=2.0)


def test_ardupilot_fence_upload_and_breach_over_udp(gcs) -> None:
    with SitlFleet(
        count=1, base_port=0, speedup=SPEEDUP, params={"FENCE_ENABLE": 1, "RTL_ALT": 300}
    ) as fleet:
        client = gcs(fleet)
        home = fleet.vehicle(1).config.home
        corners = [(mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, n, e, 0, 4.0)
                   for n, e in ((10, 10), (10, -10), (-10, -10), (-10, 10))]  # fmt: skip
        assert upload(client, loader_of(home, corners, False), 1) == mavlink.MAV_MISSION_ACCEPTED
        take_off(client, Autopilot.ARDUPILOT, 2.0)
        wait_height(client, 2.0)
        for _ in range(60):
            client.send_velocity(2.0, 0.0)
            client.pump(0.05)
            if fleet.vehicle(1).snapshot().mode == "RTL":
                break
        assert fleet.vehicle(1).snapshot().mode == "RTL"
        assert "Fence Breached" in client.texts


def ftp_request(
    client: GcsClient, seq: int, opcode: int, size: int = 0, offset: int = 0, data: bytes = b""
):
    payload = struct.pack("<HBBBBBBI", seq, 0, opcode, size, 0, 0, 0, offset) + data
    client.conn.mav.file_transfer_protocol_send(0, 1, 1, list(payload.ljust(251, b"\0")))
    reply = client.wait(
        "FILE_TRANSFER_PROTOCOL",
        3.0,
        lambda m: struct.unpack("<H", bytes(m.payload[:2]))[0] == seq + 1,
    )
    raw = bytes(reply.payload)
    _seq, _session, code, length, _req, _burst, _pad, ofs = struct.unpack("<HBBBBBBI", raw[:12])
    return code, ofs, raw[12 : 12 + length]


def test_mavftp_param_file_over_udp(gcs) -> None:
    with SitlFleet(count=1, base_port=0, speedup=SPEEDUP) as fleet:
        client = gcs(fleet)
        path = b"@PARAM/param.pck"
        code, _, size = ftp_request(client, 0, 4, len(path), 0, path)
        assert code == 128
        total, data, seq = struct.unpack("<I", size)[0], b"", 1
        while len(data) < total:
            code, offset, chunk = ftp_request(client, seq, 5, 239, len(data))
            assert code == 128 and offset == len(data)
            data += chunk
            seq += 1
        ftp_request(client, seq, 1)
        assert decode_param_pck(data)["SYSID_THISMAV"] == 1


def test_px4_targets_reposition_and_orbit_over_udp(gcs) -> None:
    with SitlFleet(count=1, autopilot=Autopilot.PX4, base_port=0, speedup=SPEEDUP) as fleet:
        client = gcs(fleet)
        home = fleet.vehicle(1).config.home
        client.wait("ESTIMATOR_STATUS", 5.0)
        client.wait("HOME_POSITION", 5.0)  # streamed
        for _ in range(10):  # a position stream is offboard proof of life
            client.conn.mav.set_position_target_local_ned_send(
                0, 1, 1, 1, 0x0DF8, 6, 4, -3, 0, 0, 0, 0, 0, 0, 0, 0
            )
            client.pump(0.05)
        assert client.set_mode_px4(PX4Main.OFFBOARD).result == ACCEPTED
        assert client.arm().result == ACCEPTED
        for _ in range(200):
            client.conn.mav.set_position_target_local_ned_send(
                0, 1, 1, 1, 0x0DF8, 6, 4, -3, 0, 0, 0, 0, 0, 0, 0, 0
            )
            client.pump(0.05)
            p = fleet.vehicle(1).snapshot().state.position_ned
            if math.dist(p, (6, 4, -3)) < 0.2:
                break
        assert math.dist(fleet.vehicle(1).snapshot().state.position_ned, (6, 4, -3)) < 0.2
        lat, lon, alt = home.to_geodetic(-10.0, 5.0, -5.0)
        client.conn.mav.command_int_send(1, 1, 0, mavlink.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, math.nan,
                                         round(lat * 1e7), round(lon * 1e7), alt)  # fmt: skip
        assert (
            client.wait(
                "COMMAND_ACK", 3.0, lambda m: m.command == mavlink.MAV_CMD_DO_REPOSITION
            ).result
            == ACCEPTED
        )
        client.wait("LOCAL_POSITION_NED", 30.0, lambda m: math.hypot(m.x + 10, m.y - 5) < 0.3)
        ack = client.command(mavlink.MAV_CMD_DO_ORBIT, 3.0, 1.0, 0, 0, lat, lon, math.nan)
        assert ack.result == ACCEPTED
        client.wait("HEARTBEAT", 5.0, lambda m: m.custom_mode == (3 << 16) | (1 << 24))
        client.pump(3.0)
        p = fleet.vehicle(1).snapshot().state.position_ned
        assert math.hypot(p[0] + 10.0, p[1] - 5.0) == pytest.approx(3.0, abs=0.5)  # about the point


def test_ardupilot_attitude_and_global_targets_over_udp(gcs) -> None:
    with SitlFleet(count=1, base_port=0, speedup=SPEEDUP) as fleet:
        client = gcs(fleet)
        home = fleet.vehicle(1).config.home
        assert client.wait("EKF_STATUS_REPORT", 5.0).flags & mavlink.EKF_PRED_POS_HORIZ_ABS
        take_off(client, Autopilot.ARDUPILOT, 3.0)
        wait_height(client, 3.0)
        lat, lon, _ = home.to_geodetic(8.0, -6.0, 0.0)
        for _ in range(200):
            client.conn.mav.set_position_target_global_int_send(0, 1, 1, 6, 0x0DF8, round(lat * 1e7), round(lon * 1e7),
                                                                4.0, 0, 0, 0, 0, 0, 0, 0, 0)  # fmt: skip
            client.pump(0.05)
            p = fleet.vehicle(1).snapshot().state.position_ned
            if math.dist(p, (8, -6, -4)) < 0.2:
                break
        assert math.dist(fleet.vehicle(1).snapshot().state.position_ned, (8, -6, -4)) < 0.2
        pitch = math.radians(-6.0)
        q = [math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0]
        for _ in range(20):
            client.conn.mav.set_attitude_target_send(0, 1, 1, 0x07, q, 0, 0, 0, 0.5)
            client.pump(0.05)
        assert fleet.vehicle(1).snapshot().state.velocity_ned[0] > 1.0  # tilted forward: north


def test_rover_position_targets_and_mission_over_udp(gcs) -> None:
    with SitlFleet(
        count=1, base_port=0, vehicle="rover", speedup=SPEEDUP, params={"WP_RADIUS": 0.1}
    ) as fleet:
        client = gcs(fleet)
        home = fleet.vehicle(1).config.home
        assert client.set_mode_ardupilot(15).result == ACCEPTED and client.arm().result == ACCEPTED
        client.conn.mav.set_position_target_local_ned_send(
            0, 1, 1, 1, 0x0DFC, 1.0, 0.5, 0, 0, 0, 0, 0, 0, 0, 0, 0
        )
        client.wait("STATUSTEXT", 60.0, lambda m: "Reached destination" in m.text)
        s = fleet.vehicle(1).snapshot().state
        assert math.hypot(s.north - 1.0, s.east - 0.5) <= 0.1
        points = [
            (mavlink.MAV_CMD_NAV_WAYPOINT, 1.0, 1.5, 0, 0),
            (mavlink.MAV_CMD_NAV_WAYPOINT, 0.0, 1.5, 0, 0),
        ]
        assert upload(client, loader_of(home, points, True)) == mavlink.MAV_MISSION_ACCEPTED
        assert client.set_mode_ardupilot(10).result == ACCEPTED
        assert [client.wait("MISSION_ITEM_REACHED", 60.0).seq for _ in points] == [1, 2]
