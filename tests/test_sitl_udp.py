"""End-to-end tests of the emulator over real loopback UDP with pymavlink on both ends.

Simulation runs faster than the wall clock (``SPEEDUP``); durations passed to
the client helpers are wall seconds.  Ports are ephemeral or checked free, so
the suite can run next to others.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.mavlink_fuzz import MessageFuzzer
from tests.mavlink_gcs_client import GcsClient, fly_all, free_udp_port_block, mavlink
from vehicles.flight_modes import Autopilot, PX4Main, PX4Sub, px4_custom_mode
from vehicles.mavlink_config import StreamRates
from vehicles.sitl import SitlFleet, SitlOptions, main, port_for

SPEEDUP = 8.0
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
REPO_ROOT = Path(__file__).resolve().parents[1]


def px4_mode(main_mode: int, sub_mode: int = 0) -> int:
    return px4_custom_mode(main_mode, sub_mode)


@pytest.fixture
def clients():
    opened: list[GcsClient] = []

    def open_client(port: int, system_id: int) -> GcsClient:
        client = GcsClient(port, system_id)
        opened.append(client)
        return client

    yield open_client
    for client in opened:
        client.close()


def take_off(client: GcsClient, autopilot: Autopilot, height: float) -> None:
    if autopilot is Autopilot.ARDUPILOT:
        assert client.set_mode_ardupilot(4).result == ACCEPTED
        assert client.arm().result == ACCEPTED
        assert client.takeoff(height).result == ACCEPTED
    else:
        assert client.param_set("MIS_TAKEOFF_ALT", height).param_value == pytest.approx(height)
        assert client.arm().result == ACCEPTED
        assert client.takeoff(math.nan).result == ACCEPTED


def start_velocity_control(group: list[GcsClient], autopilot: Autopilot, setpoints) -> None:
    """Switch every vehicle to velocity control; PX4 needs the setpoint stream first."""
    if autopilot is Autopilot.ARDUPILOT:
        return
    fly_all(group, 0.3, setpoints)
    for client in group:
        for other, setpoint in zip(group, setpoints, strict=True):
            other.send_velocity(*setpoint)  # keep every stream alive while switching
        assert client.set_mode_px4(PX4Main.OFFBOARD).result == ACCEPTED


def wait_height(client: GcsClient, height: float, timeout: float = 6.0) -> None:
    client.wait("LOCAL_POSITION_NED", timeout, lambda m: abs(-m.z - height) < 0.15)


def assert_velocity(client: GcsClient, north: float, east: float, tolerance: float = 0.05) -> None:
    position = client.position()
    assert position.vx == pytest.approx(north, abs=tolerance)
    assert position.vy == pytest.approx(east, abs=tolerance)


def land_and_wait_disarm(client: GcsClient, timeout: float = 8.0) -> None:
    assert client.land().result == ACCEPTED
    client.wait(
        "EXTENDED_SYS_STATE",
        timeout,
        lambda m: m.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND,
    )
    client.wait(
        "HEARTBEAT", timeout, lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    )


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_connect_arm_takeoff_track_velocity_land(autopilot: Autopilot, clients) -> None:
    with SitlFleet(count=1, autopilot=autopilot, base_port=0, speedup=SPEEDUP) as fleet:
        client = clients(fleet.ports[1], 1)
        heartbeat = client.connect()
        expected = 3 if autopilot is Autopilot.ARDUPILOT else 12
        assert (heartbeat.type, heartbeat.autopilot) == (2, expected)
        assert heartbeat.get_srcSystem() == 1 and heartbeat.get_srcComponent() == 1
        take_off(client, autopilot, 2.5)
        client.wait(
            "EXTENDED_SYS_STATE", 3.0, lambda m: m.landed_state == mavlink.MAV_LANDED_STATE_TAKEOFF
        )
        wait_height(client, 2.5)
        setpoint = (1.2, -0.6, 0.0)
        start_velocity_control([client], autopilot, [setpoint])
        fly_all([client], 1.5, [setpoint])
        assert_velocity(client, 1.2, -0.6)
        assert -client.position().z == pytest.approx(2.5, abs=0.15)
        assert client.last["EXTENDED_SYS_STATE"].landed_state == mavlink.MAV_LANDED_STATE_IN_AIR
        land_and_wait_disarm(client)
        assert fleet.vehicle(1).counters().handler_errors == 0


@pytest.mark.slow  # real-time or heavy: moved to the slow tier to keep the fast one short
@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_three_vehicles_fly_independently(autopilot: Autopilot, clients) -> None:
    base = free_udp_port_block(3)
    options = SitlOptions(count=3, autopilot=autopilot, base_port=base, speedup=SPEEDUP)
    with SitlFleet(options) as fleet:
        assert fleet.ports == {1: base, 2: base + 1, 3: base + 2}
        group = [clients(port_for(base, sid), sid) for sid in (1, 2, 3)]
        for sid, client in zip((1, 2, 3), group, strict=True):
            assert client.connect().get_srcSystem() == sid
        # Spawn points are spaced along east: same latitude, increasing longitude.
        spawn = [client.wait("GLOBAL_POSITION_INT") for client in group]
        assert len({m.lat for m in spawn}) == 1
        assert spawn[0].lon < spawn[1].lon < spawn[2].lon
        for client in group:
            take_off(client, autopilot, 2.0)
        for client in group:
            wait_height(client, 2.0)
        setpoints = [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (-0.7, -0.7, 0.0)]
        start_velocity_control(group, autopilot, setpoints)
        fly_all(group, 1.5, setpoints)
        for client, (north, east, _) in zip(group, setpoints, strict=True):
            assert_velocity(client, north, east)
        for client in group:
            land_and_wait_disarm(client)


def test_ardupilot_holds_after_guid_timeout(clients) -> None:
    with SitlFleet(count=1, base_port=0, speedup=SPEEDUP, params={"GUID_TIMEOUT": 0.5}) as fleet:
        client = clients(fleet.ports[1], 1)
        client.connect()
        take_off(client, Autopilot.ARDUPILOT, 2.0)
        wait_height(client, 2.0)
        fly_all([client], 1.0, [(2.0, 0.0, 0.0)])
        assert_velocity(client, 2.0, 0.0)
        # Stop streaming: after GUID_TIMEOUT (0.5 s simulated) the vehicle brakes and holds.
        client.wait("LOCAL_POSITION_NED", 2.0, lambda m: math.hypot(m.vx, m.vy) < 0.02)
        client.pump(0.3)
        assert math.hypot(client.position().vx, client.position().vy) < 0.02
        heartbeat = client.wait("HEARTBEAT")
        assert heartbeat.custom_mode == 4 and heartbeat.base_mode & 128  # GUIDED, armed


def test_px4_offboard_loss_holds_then_lands(clients) -> None:
    # Timeouts are simulated seconds: at SPEEDUP 8 a 20 Hz wall-clock stream arrives
    # every 0.4 simulated s, so COM_OF_LOSS_T must stay well above that.
    params = {"COM_OF_LOSS_T": 1.0, "COM_FAIL_ACT_T": 1.0}
    with SitlFleet(
        count=1, autopilot=Autopilot.PX4, base_port=0, speedup=SPEEDUP, params=params
    ) as fleet:
        client = clients(fleet.ports[1], 1)
        client.connect()
        take_off(client, Autopilot.PX4, 2.0)
        wait_height(client, 2.0)
        start_velocity_control([client], Autopilot.PX4, [(1.0, 0.0, 0.0)])
        fly_all([client], 1.0, [(1.0, 0.0, 0.0)])
        assert client.last["HEARTBEAT"].custom_mode == px4_mode(PX4Main.OFFBOARD)
        # Hold comes first, then (COM_FAIL_ACT_T later: checked on simulated time in
        # tests/test_mavlink_vehicle.py) the landing.
        client.wait(
            "HEARTBEAT", 5.0, lambda m: m.custom_mode == px4_mode(PX4Main.AUTO, PX4Sub.LOITER)
        )
        assert any("Failsafe" in text for text in client.texts)
        client.wait(
            "HEARTBEAT", 5.0, lambda m: m.custom_mode == px4_mode(PX4Main.AUTO, PX4Sub.LAND)
        )
        client.wait(
            "EXTENDED_SYS_STATE",
            8.0,
            lambda m: m.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND,
        )


def test_mode_and_arm_refusals(clients) -> None:
    with (
        SitlFleet(count=1, base_port=0, speedup=SPEEDUP) as ap_fleet,
        SitlFleet(count=1, autopilot=Autopilot.PX4, base_port=0, speedup=SPEEDUP) as px4_fleet,
    ):
        ap = clients(ap_fleet.ports[1], 1)
        ap.connect()
        assert ap.set_mode_ardupilot(9).result == ACCEPTED  # LAND
        assert ap.arm().result == mavlink.MAV_RESULT_FAILED
        ap.pump(0.2)
        assert any("Mode not armable" in text for text in ap.texts)
        assert ap.set_mode_ardupilot(3).result == mavlink.MAV_RESULT_FAILED  # AUTO: no mission
        assert ap.set_mode_ardupilot(26).result == mavlink.MAV_RESULT_FAILED  # not emulated
        assert ap.set_mode_ardupilot(4).result == ACCEPTED
        assert ap.takeoff(2.0).result == mavlink.MAV_RESULT_FAILED  # not armed
        px4 = clients(px4_fleet.ports[1], 1)
        px4.connect()
        assert px4.arm().result == ACCEPTED
        result = px4.set_mode_px4(PX4Main.OFFBOARD).result
        assert result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        px4.pump(0.2)
        assert any("Offboard" in text for text in px4.texts)
        assert px4.set_mode_px4(PX4Main.POSCTL).result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        assert px4.set_mode_px4(PX4Main.AUTO, PX4Sub.MISSION).result == (
            mavlink.MAV_RESULT_TEMPORARILY_REJECTED  # no valid mission
        )
        assert px4.command(mavlink.MAV_CMD_DO_SET_ROI).result == mavlink.MAV_RESULT_UNSUPPORTED


def wait_heartbeats(client: GcsClient, count: int) -> None:
    """``count`` more HEARTBEATs arrive (each within a generous wall-clock bound: the rate
    itself is checked on simulated time in tests/test_mavlink_vehicle.py)."""
    for _ in range(count):
        client.wait("HEARTBEAT", 5.0)


def test_heartbeat_interval_is_refused_and_every_client_keeps_its_heartbeat(clients) -> None:
    with SitlFleet(count=1, base_port=0, speedup=SPEEDUP) as fleet:
        first = clients(fleet.ports[1], 1)
        first.connect()
        heartbeat = mavlink.MAVLINK_MSG_ID_HEARTBEAT
        for interval in (-1, 0, 100_000):
            ack = first.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, heartbeat, interval)
            assert ack.result == mavlink.MAV_RESULT_DENIED
        wait_heartbeats(first, 3)
        second = clients(fleet.ports[1], 1)
        assert second.connect(timeout=1.0).get_srcSystem() == 1  # a newcomer is greeted
        wait_heartbeats(second, 3)
        wait_heartbeats(first, 1)


def message_interval(client: GcsClient, message_id: int) -> int:
    """The interval (us) the vehicle streams ``message_id`` at on this client's link (the
    reply goes to every client, like all replies: ask one client at a time)."""
    client.pump(0.3)  # replies go to every client: drop those to earlier requests
    for _ in range(3):  # the reply follows the COMMAND_ACK; UDP may drop either
        client.conn.mav.command_long_send(
            1, 1, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, 0, message_id, 0, 0, 0, 0, 0, 0
        )
        try:
            reply = client.wait("MESSAGE_INTERVAL", 2.0, lambda m: m.message_id == message_id)
        except AssertionError:
            continue
        return reply.interval_us
    raise AssertionError(f"no MESSAGE_INTERVAL for message {message_id}")


def test_stream_rates_are_per_client(clients) -> None:
    """A second GCS asking for 4 Hz streams leaves the first one's feed alone: the rates are
    kept per address (GET_MESSAGE_INTERVAL on each link says so), and both get their streams.
    The counts per simulated second are checked in process (test_stream_rates_are_per_link)."""
    with SitlFleet(count=1, base_port=0, speedup=SPEEDUP) as fleet:
        backend = clients(fleet.ports[1], 1)
        backend.connect()
        local = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
        ack = backend.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, local, 1e6 / 30)
        assert ack.result == ACCEPTED
        mavproxy = clients(fleet.ports[1], 1)
        mavproxy.connect()
        mavproxy.conn.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_ALL, 4, 1)
        mavproxy.wait("LOCAL_POSITION_NED", 5.0)
        backend.wait("LOCAL_POSITION_NED", 5.0)
        assert message_interval(backend, local) == 33_333
        assert message_interval(mavproxy, local) == 250_000
        global_position = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
        assert message_interval(mavproxy, global_position) == 250_000
        default = StreamRates().global_position_int
        assert message_interval(backend, global_position) == round(1e6 / default)


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_sys_status_geofence_bit_over_udp(autopilot: Autopilot, clients) -> None:
    with SitlFleet(count=1, autopilot=autopilot, base_port=0, speedup=SPEEDUP) as fleet:
        client = clients(fleet.ports[1], 1)
        client.connect()
        status = client.wait("SYS_STATUS", 2.0)
        fence = mavlink.MAV_SYS_STATUS_GEOFENCE
        for bits in ("present", "health"):  # MAVProxy reads a clear health bit as a breach
            assert getattr(status, f"onboard_control_sensors_{bits}") & fence, bits
        assert not status.onboard_control_sensors_enabled & fence  # nothing enabled at boot
        if autopilot is Autopilot.ARDUPILOT:  # FENCE_ENABLE by command
            assert client.command(mavlink.MAV_CMD_DO_FENCE_ENABLE, 1).result == ACCEPTED
            client.wait("SYS_STATUS", 3.0, lambda m: m.onboard_control_sensors_enabled & fence)


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_mission_fence_and_rally_downloads_of_a_new_vehicle(autopilot: Autopilot, clients) -> None:
    with SitlFleet(count=1, autopilot=autopilot, base_port=0, speedup=SPEEDUP) as fleet:
        client = clients(fleet.ports[1], 1)
        client.connect()
        for mission_type in (
            mavlink.MAV_MISSION_TYPE_MISSION,
            mavlink.MAV_MISSION_TYPE_FENCE,
            mavlink.MAV_MISSION_TYPE_RALLY,
        ):
            client.conn.mav.mission_request_list_send(1, 1, mission_type)
            count = client.wait("MISSION_COUNT", 2.0, lambda m, t=mission_type: m.mission_type == t)
            home = (
                autopilot is Autopilot.ARDUPILOT
                and mission_type == mavlink.MAV_MISSION_TYPE_MISSION
            )
            assert (count.count, count.target_system, count.target_component) == (
                int(home),
                255,
                190,
            )


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_long_statustext_arrives_whole_in_chunks(autopilot: Autopilot, clients) -> None:
    with SitlFleet(count=1, autopilot=autopilot, base_port=0, speedup=SPEEDUP) as fleet:
        client = clients(fleet.ports[1], 1)
        client.connect()
        action = struct.unpack("<f", struct.pack("<f", 1e20))[0]  # as it travels (float32)
        ack = client.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, action)
        assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED
        client.pump(0.2)
        expected = f"Unsupported ARM_DISARM param: {action:.3f}"
        assert len(expected) > 50
        assert expected in client.texts


def test_ardupilot_arming_check_param_over_udp(clients) -> None:
    with SitlFleet(count=1, base_port=0, speedup=SPEEDUP) as fleet:
        client = clients(fleet.ports[1], 1)
        client.connect()
        client.conn.mav.param_request_read_send(1, 1, b"ARMING_CHECK", -1)
        value = client.wait("PARAM_VALUE", 2.0, lambda m: m.param_id == "ARMING_CHECK")
        assert (value.param_value, value.param_type) == (1.0, mavlink.MAV_PARAM_TYPE_INT32)
        assert client.param_set("ARMING_CHECK", 0).param_value == 0.0
        assert fleet.vehicle(1).inspect(lambda vehicle: vehicle.param("ARMING_CHECK")) == 0


def test_malformed_packet_fuzz_does_not_stop_the_vehicle(clients) -> None:
    rng = np.random.default_rng(20261213)
    with SitlFleet(count=1, base_port=0, speedup=SPEEDUP) as fleet:
        client = clients(fleet.ports[1], 1)
        client.connect()
        good = client.conn.mav.command_long_encode(
            1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0
        ).pack(client.conn.mav)
        wrong_target = client.conn.mav.command_long_encode(
            9, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 9, 0, 0, 0, 0, 0
        ).pack(client.conn.mav)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            target = ("127.0.0.1", fleet.ports[1])
            for _ in range(300):
                kind = rng.integers(0, 5)
                if kind == 0:
                    payload = rng.bytes(int(rng.integers(0, 400)))
                elif kind == 1:  # truncated frame
                    payload = good[: int(rng.integers(1, len(good)))]
                elif kind == 2:  # wrong CRC
                    corrupted = bytearray(good)
                    corrupted[-1 - int(rng.integers(0, 2))] ^= 0xFF
                    payload = bytes(corrupted)
                elif kind == 3:  # MAVLink-looking garbage: valid magic, random header and body
                    payload = b"\xfd" + rng.bytes(int(rng.integers(5, 280)))
                else:  # flipped byte inside the payload
                    corrupted = bytearray(good)
                    corrupted[int(rng.integers(10, len(good) - 2))] ^= 0x5A
                    payload = bytes(corrupted)
                sock.sendto(payload, target)
                sock.sendto(wrong_target, target)
                time.sleep(0.001)  # pace, so the kernel buffer does not drop the flood
        finally:
            sock.close()
        client.pump(0.3)
        assert client.wait("HEARTBEAT").custom_mode == 0  # neither LAND nor GUIDED took effect
        counters = fleet.vehicle(1).counters()
        assert counters.malformed > 50
        assert counters.not_for_us >= 150  # UDP may still drop some of the 300
        assert counters.handler_errors == 0
        assert fleet.vehicle(1).running
        assert client.set_mode_ardupilot(4).result == ACCEPTED
        client.conn.mav.ping_send(int(time.time() * 1e6), 7, 0, 0)
        assert client.wait("PING", 2.0, lambda m: m.seq == 7).target_system == 255


def test_a_datagram_whose_handling_fails_does_not_stop_the_vehicle(clients) -> None:
    with SitlFleet(count=1, base_port=0, speedup=SPEEDUP) as fleet:
        vehicle = fleet.vehicle(1)

        def inject_failure(mav) -> None:
            receive_links = mav.receive_links

            def failing(datagram, now, link):
                if datagram == b"boom":
                    raise RuntimeError("injected failure")
                return receive_links(datagram, now, link)

            mav.receive_links = failing

        vehicle.inspect(inject_failure)
        client = clients(fleet.ports[1], 1)
        client.connect()
        client.conn.write(b"boom")
        client.pump(0.2)
        assert vehicle.running and vehicle.receive_errors == 1
        client.pump(0.2)  # drain, then the vehicle must still talk
        assert client.wait("HEARTBEAT", 1.0).get_srcSystem() == 1


def send_paced(client: GcsClient, vehicle, datagrams: list[bytes], window: int = 48) -> None:
    """Send ``datagrams`` from ``client``'s socket without overrunning the vehicle's receive
    buffer: at most ``window`` of them unprocessed at any time (read from its counters)."""
    sock, target = client.conn.port, client.conn.destination_addr
    assert target[0] == "127.0.0.1"
    start = vehicle.counters().datagrams
    for sent, datagram in enumerate(datagrams, start=1):
        sock.sendto(datagram, target)
        if sent % window == 0 or sent == len(datagrams):
            deadline = time.monotonic() + 5.0
            behind = window if sent < len(datagrams) else 0
            while vehicle.counters().datagrams - start < sent - behind:
                assert time.monotonic() < deadline, "the vehicle stopped reading its socket"
                time.sleep(0.0005)


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_fuzz_random_datagrams_and_messages_then_heartbeat_and_arm(
    autopilot: Autopilot, clients
) -> None:
    """10,000 hostile datagrams and 10,000 random well-framed messages of the handled
    types, from the GCS's own address (so random rate requests hit its own feed); then
    a HEARTBEAT within 1.5 s, and arming is accepted once an armable mode is set."""
    rng = np.random.default_rng(20261215 + (autopilot is Autopilot.PX4))
    with SitlFleet(count=1, autopilot=autopilot, base_port=0) as fleet:  # real time
        vehicle = fleet.vehicle(1)
        client = clients(fleet.ports[1], 1)
        client.connect()
        # SETUP_SIGNING with a random key would lock this unsigned client out (as on
        # ArduPilot): the signing fuzz test covers it.
        kinds = vehicle.inspect(lambda v: v.handled_message_types) - {"SETUP_SIGNING"}
        commands = vehicle.inspect(lambda v: v.handled_commands)
        names = vehicle.inspect(lambda v: v.config.make_param_table().names)
        fuzzer = MessageFuzzer(rng, kinds, commands, names)
        datagrams = [fuzzer.garbage() for _ in range(10_000)]
        datagrams += [fuzzer.frame() for _ in range(10_000)]
        order = rng.permutation(len(datagrams))
        before = vehicle.counters()
        send_paced(client, vehicle, [datagrams[k] for k in order])
        after = vehicle.counters()
        assert after.datagrams - before.datagrams == 20_000  # none lost on the way
        assert after.messages - before.messages >= 10_000
        assert after.malformed - before.malformed > 2_000
        assert after.handler_errors == 0 and vehicle.running
        assert vehicle.step_errors == 0 and vehicle.receive_errors == 0
        client.pump(0.0)  # drop the replies to the fuzz, stale ACKs among them
        client.wait("HEARTBEAT", 1.5)
        if autopilot is Autopilot.ARDUPILOT:
            assert client.set_mode_ardupilot(4).result == ACCEPTED  # GUIDED
        else:
            assert client.set_mode_px4(PX4Main.AUTO, PX4Sub.LOITER).result == ACCEPTED
        assert client.arm().result == ACCEPTED


def test_link_cut_and_vehicle_kill(clients) -> None:
    params = {"COM_OF_LOSS_T": 1.0, "COM_FAIL_ACT_T": 20.0}
    with SitlFleet(
        count=2, autopilot=Autopilot.PX4, base_port=0, speedup=SPEEDUP, params=params
    ) as fleet:
        one, two = clients(fleet.ports[1], 1), clients(fleet.ports[2], 2)
        one.connect()
        two.connect()
        take_off(one, Autopilot.PX4, 2.0)
        wait_height(one, 2.0)
        start_velocity_control([one], Autopilot.PX4, [(0.5, 0.0, 0.0)])
        fly_all([one], 0.5, [(0.5, 0.0, 0.0)])
        fleet.set_link(1, False)
        one.pump(0.2)  # drain what was in flight
        count = one.received
        fly_all([one], 0.5, [(0.5, 0.0, 0.0)])  # setpoints are lost on the cut link
        assert one.received == count
        assert fleet.vehicle(1).snapshot().mode == "AUTO.LOITER"  # offboard-loss failsafe
        assert not fleet.vehicle(1).snapshot().state.landed
        fleet.set_link(1, True)
        one.wait("HEARTBEAT", 2.0)
        fleet.kill(2)
        assert not fleet.vehicle(2).running
        two.pump(0.2)
        count = two.received
        two.pump(0.6)
        assert two.received == count
        one.wait("HEARTBEAT", 2.0)  # the other vehicle is unaffected


def test_push_mode_sends_to_a_listening_gcs() -> None:
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(3.0)
    try:
        gcs_port = listener.getsockname()[1]
        with SitlFleet(count=1, base_port=0, speedup=SPEEDUP, gcs_port=gcs_port):
            data, _ = listener.recvfrom(1024)
        assert data[0] == 0xFD  # a MAVLink 2 frame arrived without the GCS speaking first
    finally:
        listener.close()


def test_cli_subprocess_serves_vehicles_and_stops_on_sigterm(clients) -> None:
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT))
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "vehicles.sitl",
            "--count",
            "2",
            "--autopilot",
            "px4",
            "--base-port",
            "0",
            "--speedup",
            str(SPEEDUP),
            "--param",
            "COM_OF_LOSS_T=0.5",
        ],
        cwd=REPO_ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        ready = json.loads(process.stdout.readline())
        assert ready["event"] == "ready" and ready["autopilot"] == "px4"
        assert [v["system_id"] for v in ready["vehicles"]] == [1, 2]
        vehicle = ready["vehicles"][1]
        client = clients(vehicle["port"], 2)
        assert client.connect().autopilot == 12
        reply = client.param_set("COM_OF_LOSS_T", 0.5)
        assert reply.param_value == pytest.approx(0.5)
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=10) == 0
        assert json.loads(process.stdout.readline())["event"] == "stopped"
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        process.stdout.close()
        process.stderr.close()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--count", "0"], "count"),
        (["--param", "NO_SUCH=1"], "NO_SUCH"),
        (["--param", "GUID_TIMEOUT=abc"], "GUID_TIMEOUT"),
        (["--speedup", "-1"], "speedup"),
        (["--autopilot", "betaflight"], "autopilot"),
    ],
)
def test_cli_rejects_bad_arguments(argv: list[str], needle: str, capsys) -> None:
    assert main(argv) == 2
    assert needle in capsys.readouterr().err


def test_cli_reports_a_busy_port(capsys) -> None:
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("127.0.0.1", 0))
    try:
        port = blocker.getsockname()[1]
        assert main(["--base-port", str(port), "--duration", "0.1"]) == 1
        assert str(port) in capsys.readouterr().err
    finally:
        blocker.close()


def test_cli_runs_for_a_duration_and_exits_cleanly(capsys) -> None:
    assert main(["--count", "2", "--base-port", "0", "--duration", "0.2"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [line["event"] for line in lines] == ["ready", "stopped"]
    assert len(lines[0]["vehicles"]) == 2


def test_signing_over_udp_keeps_out_clients_without_the_key(clients) -> None:
    """`hetcov sitl --signing-key`: pymavlink with the key arms and flies; without it, or with
    a wrong one, nothing is acknowledged, the vehicle does not move, and the vehicle counts
    every message as rejected."""
    key = hashlib.sha256(b"udp signing test").digest()
    with SitlFleet(count=1, base_port=0, speedup=SPEEDUP, signing_key=key) as fleet:
        for wrong in (None, hashlib.sha256(b"a wrong key").digest()):
            intruder = clients(fleet.ports[1], 1)
            if wrong is not None:
                intruder.conn.setup_signing(wrong, sign_outgoing=True)
            intruder.heartbeat()
            for _ in range(3):
                intruder.conn.mav.command_long_send(
                    1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0
                )
                intruder.conn.mav.command_long_send(
                    1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0
                )
            with pytest.raises(AssertionError, match="no COMMAND_ACK"):
                intruder.wait("COMMAND_ACK", 1.0)
        snapshot = fleet.vehicle(1).snapshot()
        assert not snapshot.armed and snapshot.mode == "STABILIZE"
        assert fleet.vehicle(1).counters().signing_rejected >= 14
        owner = clients(fleet.ports[1], 1)
        owner.conn.setup_signing(key, sign_outgoing=True)
        assert owner.connect().get_srcSystem() == 1
        take_off(owner, Autopilot.ARDUPILOT, 2.0)
        wait_height(owner, 2.0)
        assert owner.conn.mav.signing.goodsig_count > 0 and owner.conn.mav.signing.badsig_count == 0
        land_and_wait_disarm(owner)
