"""In-process tests of the MAVLink protocol state machine (vehicles/mavlink_vehicle.py).

The vehicle is driven with frames encoded by pymavlink and simulation time chosen
by the test, so timeouts are checked exactly without waiting on the wall clock.
"""

from __future__ import annotations

import ast
import math
import struct
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.mavlink_harness import (
    CUSTOM,
    POSITION_ONLY,
    VELOCITY_YAW,
    VELOCITY_YAW_RATE,
    Harness,
    ap_airborne,
    px4_airborne,
)
from vehicles.flight_modes import Autopilot, PX4Main, PX4Sub, boot_mode, px4_custom_mode
from vehicles.geo import HomeLocation
from vehicles.mavlink_telemetry import (
    TelemetryContext,
    build_stream_message,
    statustext_messages,
)
from vehicles.mavlink_vehicle import MavlinkVehicle, StreamRates, VehicleConfig
from vehicles.quadrotor import QuadrotorState

ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED = mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = mavlink2.MAV_RESULT_DENIED
UNSUPPORTED = mavlink2.MAV_RESULT_UNSUPPORTED
FAILED = mavlink2.MAV_RESULT_FAILED

# ---------------------------------------------------------------------- configuration


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"system_id": 0}, "system_id"),
        ({"system_id": 256}, "system_id"),
        ({"autopilot": "px4"}, "autopilot"),
        ({"params": {"NO_SUCH_PARAM": 1.0}}, "NO_SUCH_PARAM"),
        ({"params": {"GUID_TIMEOUT": -1.0}}, "GUID_TIMEOUT"),
        ({"takeoff_tolerance": 0.0}, "takeoff_tolerance"),
    ],
)
def test_config_rejects_bad_values(kwargs: dict, needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        VehicleConfig(**kwargs)


def test_stream_rates_reject_bad_values() -> None:
    with pytest.raises(ValueError, match="attitude"):
        StreamRates(attitude=-1.0)


# ---------------------------------------------------------------------- telemetry


@pytest.mark.parametrize(
    ("autopilot", "mav_autopilot", "boot_mode"),
    [
        (Autopilot.ARDUPILOT, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, 0),
        (Autopilot.PX4, mavlink2.MAV_AUTOPILOT_PX4, (4 << 16) | (3 << 24)),
    ],
)
def test_heartbeat_identifies_flavour_mode_and_arming(
    autopilot: Autopilot, mav_autopilot: int, boot_mode: int
) -> None:
    h = Harness(autopilot)
    h.run(1.0)
    heartbeat = h.last("HEARTBEAT")
    assert heartbeat.type == mavlink2.MAV_TYPE_QUADROTOR
    assert heartbeat.autopilot == mav_autopilot
    assert heartbeat.custom_mode == boot_mode
    assert heartbeat.base_mode & CUSTOM
    assert not heartbeat.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    assert heartbeat.system_status == mavlink2.MAV_STATE_STANDBY
    assert h.arm().result == ACCEPTED
    h.run(1.0)
    heartbeat = h.last("HEARTBEAT")
    assert heartbeat.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    assert heartbeat.system_status == mavlink2.MAV_STATE_ACTIVE


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_default_stream_rates(autopilot: Autopilot) -> None:
    h = Harness(autopilot)
    rates = StreamRates.for_autopilot(autopilot)
    messages = h.run(10.0)
    counts = {
        kind: sum(m.get_type() == kind for m in messages) for kind in ("HEARTBEAT", "ATTITUDE")
    }
    assert abs(counts["HEARTBEAT"] - 10 * rates.heartbeat) <= 1
    # The 20 Hz stepping here caps every stream at 20 Hz.
    assert abs(counts["ATTITUDE"] - 10 * min(rates.attitude, 20.0)) <= 1
    assert any(m.get_type() == "EXTENDED_SYS_STATE" for m in messages)
    assert any(m.get_type() == "SYS_STATUS" for m in messages)


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_sys_status_reports_a_healthy_geofence(autopilot: Autopilot) -> None:
    h = Harness(autopilot)
    h.run(2.0)
    status = h.last("SYS_STATUS")
    fence = mavlink2.MAV_SYS_STATUS_GEOFENCE
    assert status.onboard_control_sensors_present & fence
    assert not status.onboard_control_sensors_enabled & fence  # no fence enabled at boot
    assert status.onboard_control_sensors_health & fence  # MAVProxy: clear = "fence breach"
    context = TelemetryContext(
        autopilot=autopilot,
        time_s=2.0,
        state=QuadrotorState.on_ground(),
        mode=boot_mode(autopilot),
        armed=False,
        landed_state=mavlink2.MAV_LANDED_STATE_ON_GROUND,
        home=HomeLocation(),
        gravity=9.81,
        fence_breached=True,
    )
    breached = build_stream_message(mavlink2.MAVLINK_MSG_ID_SYS_STATUS, context)
    assert breached.onboard_control_sensors_present & fence
    assert not breached.onboard_control_sensors_health & fence
    others = status.onboard_control_sensors_health & ~fence
    assert breached.onboard_control_sensors_health == others


def test_set_message_interval_changes_disables_and_restores_a_stream() -> None:
    h = Harness(Autopilot.ARDUPILOT)
    attitude = mavlink2.MAVLINK_MSG_ID_ATTITUDE
    assert h.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, attitude, 200_000).result == ACCEPTED
    assert sum(m.get_type() == "ATTITUDE" for m in h.run(10.0)) in (49, 50, 51)
    replies = h.send(
        h.gcs.command_long_encode(
            1, 1, mavlink2.MAV_CMD_GET_MESSAGE_INTERVAL, 0, attitude, 0, 0, 0, 0, 0, 0
        )
    )
    interval = next(m for m in replies if m.get_type() == "MESSAGE_INTERVAL")
    assert (interval.message_id, interval.interval_us) == (attitude, 200_000)
    assert h.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, attitude, -1).result == ACCEPTED
    assert not any(m.get_type() == "ATTITUDE" for m in h.run(2.0))
    assert h.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, attitude, 0).result == ACCEPTED
    assert h.vehicle.stream_rate(attitude) == StreamRates().attitude
    unknown = mavlink2.MAVLINK_MSG_ID_RAW_IMU
    assert h.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, unknown, 100_000).result == FAILED


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_heartbeat_interval_is_not_negotiable(autopilot: Autopilot) -> None:
    h = Harness(autopilot)
    heartbeat = mavlink2.MAVLINK_MSG_ID_HEARTBEAT
    for interval in (-1, 0, 100_000, 5_000_000):
        ack = h.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, heartbeat, interval)
        assert ack.result == DENIED
    assert sum(m.get_type() == "HEARTBEAT" for m in h.run(10.0)) in (10, 11)
    replies = h.send(
        h.gcs.command_long_encode(
            1, 1, mavlink2.MAV_CMD_GET_MESSAGE_INTERVAL, 0, heartbeat, 0, 0, 0, 0, 0, 0
        )
    )
    interval = next(m for m in replies if m.get_type() == "MESSAGE_INTERVAL")
    assert (interval.message_id, interval.interval_us) == (heartbeat, 1_000_000)


def test_get_message_interval_of_a_very_slow_stream_fits_its_int32() -> None:
    h = Harness(Autopilot.ARDUPILOT)
    attitude = mavlink2.MAVLINK_MSG_ID_ATTITUDE
    assert h.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, attitude, 1e30).result == ACCEPTED
    replies = h.send(
        h.gcs.command_long_encode(
            1, 1, mavlink2.MAV_CMD_GET_MESSAGE_INTERVAL, 0, attitude, 0, 0, 0, 0, 0, 0
        )
    )  # used to raise struct.error while packing, which killed the SITL thread
    assert [(m.get_type(), getattr(m, "interval_us", None)) for m in replies] == [
        ("COMMAND_ACK", None),
        ("MESSAGE_INTERVAL", 2**31 - 1),
    ]
    assert h.vehicle.counters.handler_errors == 0


def test_a_message_that_cannot_be_packed_is_dropped_not_raised() -> None:
    h = Harness(Autopilot.ARDUPILOT)
    h.run(0.1)
    # White box: no request makes such a message any more; the guard stays for the next bug.
    h.vehicle._send(mavlink2.MAVLink_message_interval_message(30, 2**40))  # out of int32
    assert h.decode(h.vehicle.step(0.2)) != []  # the streams still go out
    assert h.vehicle.counters.handler_errors == 1


def test_request_data_stream_stops_and_restarts_a_group() -> None:
    h = Harness(Autopilot.ARDUPILOT)
    position = mavlink2.MAV_DATA_STREAM_POSITION
    h.send(h.gcs.request_data_stream_encode(1, 1, position, 0, 0))
    messages = h.run(2.0)
    assert not any(m.get_type() in ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT") for m in messages)
    assert any(m.get_type() == "ATTITUDE" for m in messages)
    h.send(h.gcs.request_data_stream_encode(1, 1, position, 5, 1))
    messages = h.run(4.0)
    assert sum(m.get_type() == "GLOBAL_POSITION_INT" for m in messages) in (19, 20, 21)


def test_stream_rates_are_per_link() -> None:
    vehicle = MavlinkVehicle(VehicleConfig(autopilot=Autopilot.PX4))
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    backend, mavproxy = ("127.0.0.1", 40001), ("127.0.0.1", 40002)
    local = mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    vehicle.open_link(backend)
    request = gcs.request_data_stream_encode(1, 1, mavlink2.MAV_DATA_STREAM_ALL, 4, 1)
    assert vehicle.receive_links(request.pack(gcs), 0.0, mavproxy) == {backend: [], mavproxy: []}
    assert vehicle.links == (backend, mavproxy)
    assert (
        vehicle.stream_rate(local, backend)
        == StreamRates.for_autopilot(Autopilot.PX4).local_position_ned
    )
    assert vehicle.stream_rate(local, mavproxy) == 4.0
    counts: dict[object, dict[str, int]] = {backend: {}, mavproxy: {}}
    parser = mavlink2.MAVLink(None)
    for tick in range(1, 1001):  # 10 s at 100 Hz
        for link, frames in vehicle.step_links(tick / 100.0).items():
            for frame in frames:
                for message in parser.parse_buffer(frame) or []:
                    kind = message.get_type()
                    counts[link][kind] = counts[link].get(kind, 0) + 1
    assert counts[backend]["LOCAL_POSITION_NED"] in (300, 301)
    assert counts[mavproxy]["LOCAL_POSITION_NED"] in (40, 41)
    assert counts[backend]["HEARTBEAT"] == counts[mavproxy]["HEARTBEAT"] == 11  # t = 0..10 s
    vehicle.close_link(mavproxy)
    assert vehicle.links == (backend,) and set(vehicle.step_links(10.5)) == {backend}


def test_each_link_numbers_its_frames() -> None:
    vehicle = MavlinkVehicle(VehicleConfig())
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    first, second = ("127.0.0.1", 40001), ("127.0.0.1", 40002)
    vehicle.open_link(first)
    request = gcs.request_data_stream_encode(1, 1, mavlink2.MAV_DATA_STREAM_ALL, 2, 1)
    vehicle.receive_links(request.pack(gcs), 0.0, second)
    seqs: dict[object, list[int]] = {first: [], second: []}
    parser = mavlink2.MAVLink(None)
    for tick in range(1, 501):
        for link, frames in vehicle.step_links(tick / 100.0).items():
            for frame in frames:
                seqs[link] += [m.get_seq() for m in parser.parse_buffer(frame) or []]
    for numbers in seqs.values():
        assert len(numbers) > 20
        assert numbers == [n % 256 for n in range(len(numbers))]  # no gap, no repeat


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_request_message_autopilot_version_and_home(autopilot: Autopilot) -> None:
    home = HomeLocation(-35.363261, 149.165230, 584.0)
    h = Harness(autopilot, home=home)
    replies = h.send(
        h.gcs.command_long_encode(
            1,
            1,
            mavlink2.MAV_CMD_REQUEST_MESSAGE,
            0,
            mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
            0,
            0,
            0,
            0,
            0,
            0,
        )
    )
    assert [m.get_type() for m in replies] == ["COMMAND_ACK", "AUTOPILOT_VERSION"]
    capabilities = replies[1].capabilities
    assert capabilities & mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert capabilities & mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    encoding = (
        mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        if autopilot is Autopilot.PX4
        else mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    )
    assert capabilities & encoding
    replies = h.send(
        h.gcs.command_long_encode(
            1,
            1,
            mavlink2.MAV_CMD_REQUEST_MESSAGE,
            0,
            mavlink2.MAVLINK_MSG_ID_HOME_POSITION,
            0,
            0,
            0,
            0,
            0,
            0,
        )
    )
    assert [m.get_type() for m in replies] == ["COMMAND_ACK", "HOME_POSITION"]
    assert replies[1].latitude == round(home.latitude_deg * 1e7)
    assert replies[1].longitude == round(home.longitude_deg * 1e7)
    assert replies[1].altitude == round(home.altitude_m * 1000)
    assert h.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 9999).result == FAILED


def test_global_position_follows_local_position() -> None:
    h = ap_airborne(height=4.0)
    h.run(5.0, h.velocity(2.0, -1.0))
    local, glob = h.last("LOCAL_POSITION_NED"), h.last("GLOBAL_POSITION_INT")
    home = h.vehicle.config.home
    north, east, down = home.to_ned(glob.lat / 1e7, glob.lon / 1e7, glob.alt / 1000.0)
    assert north == pytest.approx(local.x, abs=0.05)
    assert east == pytest.approx(local.y, abs=0.05)
    assert down == pytest.approx(local.z, abs=0.01)
    assert glob.relative_alt == pytest.approx(-local.z * 1000.0, abs=2)
    assert glob.vx == pytest.approx(local.vx * 100.0, abs=1)


def reassemble(messages: list[mavlink2.MAVLink_message]) -> list[str]:
    """Whole texts from STATUSTEXT messages, as a GCS joins chunks (id, chunk_seq)."""
    texts, pending = [], {}
    for m in messages:
        if m.get_type() != "STATUSTEXT":
            continue
        if m.id == 0:
            texts.append(m.text)
            continue
        chunks = pending.setdefault(m.id, [])
        assert m.chunk_seq == len(chunks)  # in order, none lost
        chunks.append(m.text)
        if len(m.text) < 50:
            texts.append("".join(pending.pop(m.id)))
    assert not pending  # every chunked text was terminated
    return texts


@pytest.mark.parametrize("length", [0, 1, 49, 50, 51, 99, 100, 101, 150, 12_799, 13_000])
def test_statustext_messages_carry_long_texts_whole(length: int) -> None:
    text = "".join(chr(ord("a") + i % 26) for i in range(length))
    messages = statustext_messages(mavlink2.MAV_SEVERITY_WARNING, text, 7)
    gcs, parser = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1), mavlink2.MAVLink(None)
    decoded = [parser.parse_char(m.pack(gcs)) for m in messages]
    assert reassemble(decoded) == [text[:12_799]]
    assert all(m.severity == mavlink2.MAV_SEVERITY_WARNING for m in decoded)
    if length <= 50:
        assert [(m.id, m.chunk_seq) for m in decoded] == [(0, 0)]
    else:
        assert {m.id for m in decoded} == {7}
        assert len(decoded) == min(length, 12_799) // 50 + 1  # an empty chunk ends 100, 150
    assert statustext_messages(0, "x" * 51, 1)[0].id == 1
    with pytest.raises(ValueError, match="text_id"):
        statustext_messages(0, "x" * 51, 0)


def test_long_statustext_from_the_vehicle_is_not_cut() -> None:
    h = Harness(Autopilot.PX4)
    wire = struct.unpack("<f", struct.pack("<i", 3))[0]  # bytewise INT32 3: not supported
    replies = h.send(
        h.gcs.param_set_encode(1, 1, b"COM_OBL_RC_ACT", wire, mavlink2.MAV_PARAM_TYPE_INT32)
    )
    assert reassemble(replies) == [
        "Param COM_OBL_RC_ACT not set: not one of the supported values 4, 5"
    ]
    replies += h.send(
        h.gcs.param_set_encode(1, 1, b"COM_OBL_RC_ACT", wire, mavlink2.MAV_PARAM_TYPE_INT32)
    )
    first, second = (m for m in replies if m.get_type() == "STATUSTEXT" and m.chunk_seq == 0)
    assert first.id != second.id  # every chunked text has its own id


# ---------------------------------------------------------------------- commands in general


@pytest.mark.parametrize(
    "command",
    [mavlink2.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, mavlink2.MAV_CMD_DO_SET_ROI, 31999],
)
@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_unsupported_commands_are_acked_unsupported(autopilot: Autopilot, command: int) -> None:
    assert Harness(autopilot).command(command).result == UNSUPPORTED


def test_command_int_is_handled_like_command_long() -> None:
    h = Harness(Autopilot.ARDUPILOT)
    replies = h.send(
        h.gcs.command_int_encode(
            1,
            1,
            mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
            mavlink2.MAV_CMD_DO_SET_MODE,
            0,
            0,
            CUSTOM,
            4,
            0,
            0,
            0,
            0,
            0,
        )
    )
    assert [(m.get_type(), m.result) for m in replies] == [("COMMAND_ACK", ACCEPTED)]
    assert h.vehicle.mode.name == "GUIDED"
    replies = h.send(
        h.gcs.command_int_encode(1, 1, 0, mavlink2.MAV_CMD_DO_ORBIT, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    )
    assert replies[0].result == UNSUPPORTED


def test_messages_for_other_systems_are_ignored_but_broadcast_is_accepted() -> None:
    h = Harness(Autopilot.ARDUPILOT, system_id=3)
    assert (
        h.send(
            h.gcs.command_long_encode(
                1, 1, mavlink2.MAV_CMD_DO_SET_MODE, 0, CUSTOM, 4, 0, 0, 0, 0, 0
            )
        )
        == []
    )
    assert (
        h.send(
            h.gcs.command_long_encode(
                3, 7, mavlink2.MAV_CMD_DO_SET_MODE, 0, CUSTOM, 4, 0, 0, 0, 0, 0
            )
        )
        == []
    )
    assert h.send(h.gcs.set_mode_encode(2, CUSTOM, 4)) == []
    assert h.vehicle.mode.name == "STABILIZE"
    assert h.vehicle.counters.not_for_us == 3
    assert h.command(mavlink2.MAV_CMD_DO_SET_MODE, CUSTOM, 4, target=0).result == ACCEPTED
    assert h.vehicle.mode.name == "GUIDED"


def test_set_mode_message_is_acked_as_do_set_mode() -> None:
    h = Harness(Autopilot.PX4)
    replies = h.send(h.gcs.set_mode_encode(1, CUSTOM, px4_custom_mode(PX4Main.AUTO, PX4Sub.LAND)))
    assert [(m.get_type(), m.command, m.result) for m in replies] == [
        ("COMMAND_ACK", mavlink2.MAV_CMD_DO_SET_MODE, ACCEPTED)
    ]
    assert h.vehicle.mode.name == "AUTO.LAND"


def test_ping_and_timesync_are_answered() -> None:
    h = Harness(Autopilot.PX4)
    h.run(2.5)
    replies = h.send(h.gcs.ping_encode(123456, 42, 0, 0))
    assert [
        (m.get_type(), m.time_usec, m.seq, m.target_system, m.target_component) for m in replies
    ] == [("PING", 123456, 42, 255, 190)]
    assert h.send(h.gcs.ping_encode(1, 1, 255, 190)) == []  # someone's reply: ignored
    replies = h.send(h.gcs.timesync_encode(0, 777))
    assert replies[0].get_type() == "TIMESYNC"
    assert replies[0].ts1 == 777
    assert replies[0].tc1 == pytest.approx(2.5e9, rel=1e-6)
    assert h.send(h.gcs.timesync_encode(5, 777)) == []


def test_gcs_heartbeat_is_tracked() -> None:
    h = Harness(Autopilot.ARDUPILOT)
    assert h.vehicle.gcs_last_seen is None
    h.run(1.0)
    h.send(h.gcs.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0))
    assert h.vehicle.gcs_last_seen == pytest.approx(1.0)


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_mission_request_list_of_a_new_vehicle(autopilot: Autopilot) -> None:
    """Nothing stored: PX4 counts 0 items, ArduPilot 1, its home at seq 0 (AP_Mission)."""
    h = Harness(autopilot)
    for mission_type in (
        mavlink2.MAV_MISSION_TYPE_MISSION,
        mavlink2.MAV_MISSION_TYPE_FENCE,
        mavlink2.MAV_MISSION_TYPE_RALLY,
    ):
        replies = h.send(h.gcs.mission_request_list_encode(1, 1, mission_type))
        home = (
            autopilot is Autopilot.ARDUPILOT and mission_type == mavlink2.MAV_MISSION_TYPE_MISSION
        )
        assert [
            (m.get_type(), m.count, m.mission_type, m.target_system, m.target_component)
            for m in replies
        ] == [("MISSION_COUNT", int(home), mission_type, 255, 190)]
    replies = h.send(h.gcs.mission_request_list_encode(1, 1, mavlink2.MAV_MISSION_TYPE_ALL))
    assert [(m.get_type(), m.type) for m in replies] == [
        ("MISSION_ACK", mavlink2.MAV_MISSION_UNSUPPORTED)
    ]
    assert h.send(h.gcs.mission_request_list_encode(2, 1, 0)) == []  # another vehicle's
    assert h.vehicle.counters.not_for_us == 1


# ---------------------------------------------------------------------- parameters


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_param_list_read_and_set(autopilot: Autopilot) -> None:
    h = Harness(autopilot, system_id=7)
    values = h.send(h.gcs.param_request_list_encode(7, 1))
    names = [m.param_id for m in values]
    assert len(names) == values[0].param_count and [m.param_index for m in values] == list(
        range(len(names))
    )
    timeout_name = "GUID_TIMEOUT" if autopilot is Autopilot.ARDUPILOT else "COM_OF_LOSS_T"
    sysid_name = "SYSID_THISMAV" if autopilot is Autopilot.ARDUPILOT else "MAV_SYS_ID"
    assert timeout_name in names and sysid_name in names
    reply = h.send(h.gcs.param_request_read_encode(7, 1, timeout_name.encode(), -1))
    assert (
        reply[0].param_id == timeout_name and reply[0].param_type == mavlink2.MAV_PARAM_TYPE_REAL32
    )
    reply = h.send(
        h.gcs.param_set_encode(7, 1, timeout_name.encode(), 0.75, mavlink2.MAV_PARAM_TYPE_REAL32)
    )
    assert reply[-1].param_value == pytest.approx(0.75)
    assert h.vehicle.param(timeout_name) == pytest.approx(0.75)
    reply = h.send(
        h.gcs.param_set_encode(7, 1, timeout_name.encode(), -3.0, mavlink2.MAV_PARAM_TYPE_REAL32)
    )
    assert reply[-1].param_value == pytest.approx(0.75)
    assert "not set" in h.texts(reply)[0]
    index = names.index(sysid_name)
    reply = h.send(h.gcs.param_request_read_encode(7, 1, b"", index))
    sysid = reply[0]
    raw = struct.pack("<f", sysid.param_value)
    decoded = struct.unpack("<i" if autopilot is Autopilot.PX4 else "<f", raw)[0]
    assert decoded == 7
    reply = h.send(
        h.gcs.param_set_encode(7, 1, sysid_name.encode(), sysid.param_value + 1, sysid.param_type)
    )
    assert reply[-1].param_value == sysid.param_value  # read-only
    assert h.send(h.gcs.param_request_read_encode(7, 1, b"NO_SUCH_PARAM", -1)) == []


def test_ardupilot_arming_check_param_reads_and_sets() -> None:
    h = Harness(Autopilot.ARDUPILOT)
    names = [m.param_id for m in h.send(h.gcs.param_request_list_encode(1, 1))]
    assert "ARMING_CHECK" in names
    (value,) = h.send(h.gcs.param_request_read_encode(1, 1, b"ARMING_CHECK", -1))
    assert (value.param_id, value.param_value) == ("ARMING_CHECK", 1.0)  # all checks
    assert value.param_type == mavlink2.MAV_PARAM_TYPE_INT32
    assert value.param_index == names.index("ARMING_CHECK")
    reply = h.send(
        h.gcs.param_set_encode(1, 1, b"ARMING_CHECK", 0.0, mavlink2.MAV_PARAM_TYPE_INT32)
    )
    assert reply[-1].param_value == 0.0 and h.vehicle.param("ARMING_CHECK") == 0
    (value,) = h.send(h.gcs.param_request_read_encode(1, 1, b"", value.param_index))
    assert (value.param_id, value.param_value) == ("ARMING_CHECK", 0.0)
    reply = h.send(
        h.gcs.param_set_encode(1, 1, b"ARMING_CHECK", 1.5, mavlink2.MAV_PARAM_TYPE_INT32)
    )
    assert reply[-1].param_value == 0.0 and "not set" in h.texts(reply)[0]
    assert h.ap_mode(4).result == ACCEPTED and h.arm().result == ACCEPTED
    assert MavlinkVehicle(VehicleConfig(params={"ARMING_CHECK": 0})).param("ARMING_CHECK") == 0


def test_px4_integer_param_uses_bytewise_encoding() -> None:
    h = Harness(Autopilot.PX4)
    wire = struct.unpack("<f", struct.pack("<i", 5))[0]
    reply = h.send(
        h.gcs.param_set_encode(1, 1, b"COM_OBL_RC_ACT", wire, mavlink2.MAV_PARAM_TYPE_INT32)
    )
    assert reply[-1].param_type == mavlink2.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", reply[-1].param_value))[0] == 5
    assert h.vehicle.param("COM_OBL_RC_ACT") == 5


# ---------------------------------------------------------------------- ArduPilot behaviour


def test_ardupilot_guided_flight_tracks_velocity_and_holds_after_guid_timeout() -> None:
    h = ap_airborne(height=3.0, params={"GUID_TIMEOUT": 1.0})
    assert h.vehicle.mode.name == "GUIDED"
    h.run(4.0, h.velocity(1.5, -0.5))
    v = h.last("LOCAL_POSITION_NED")
    assert (v.vx, v.vy) == (pytest.approx(1.5, abs=0.02), pytest.approx(-0.5, abs=0.02))
    assert -v.z == pytest.approx(3.0, abs=0.05)
    assert h.last("EXTENDED_SYS_STATE").landed_state == mavlink2.MAV_LANDED_STATE_IN_AIR
    # Setpoints stop: keeps flying for GUID_TIMEOUT, then stops and holds, still GUIDED.
    h.run(0.8)
    assert math.hypot(*h.vehicle.state.velocity_ned[:2]) > 1.4
    h.run(3.0)
    assert math.hypot(*h.vehicle.state.velocity_ned[:2]) < 0.02
    assert h.vehicle.mode.name == "GUIDED" and h.vehicle.armed
    assert h.vehicle.state.height == pytest.approx(3.0, abs=0.05)


def test_ardupilot_land_disarms_at_touchdown() -> None:
    h = ap_airborne(height=2.0)
    assert h.command(mavlink2.MAV_CMD_NAV_LAND).result == ACCEPTED
    assert h.vehicle.mode.name == "LAND"
    h.run(1.0)
    assert h.last("EXTENDED_SYS_STATE").landed_state == mavlink2.MAV_LANDED_STATE_LANDING
    h.run(6.0)
    assert h.vehicle.state.landed and not h.vehicle.armed


def test_ardupilot_vertical_velocity_and_yaw_setpoints() -> None:
    h = ap_airborne(height=3.0)
    h.run(2.0, h.velocity(0.0, 0.0, -1.0, mask=VELOCITY_YAW, yaw=1.0))
    assert h.vehicle.state.climb_rate == pytest.approx(1.0, abs=0.01)
    assert h.vehicle.state.yaw == pytest.approx(1.0, abs=0.01)
    h.run(2.0, h.velocity(0.0, 0.0, 0.0, mask=VELOCITY_YAW_RATE, yaw_rate=-0.3))
    assert h.vehicle.state.yaw_rate == pytest.approx(-0.3)
    height = h.vehicle.state.height
    h.run(1.0, h.velocity(0.0, 0.0, 0.0))
    assert h.vehicle.state.height == pytest.approx(height, abs=0.05)


def test_ardupilot_body_frame_velocity_is_rotated_by_yaw() -> None:
    h = ap_airborne(height=3.0)
    h.run(3.0, h.velocity(0.0, 0.0, mask=VELOCITY_YAW, yaw=math.pi / 2))
    h.run(3.0, h.velocity(1.0, 0.0, frame=mavlink2.MAV_FRAME_BODY_NED))
    north, east, _ = h.vehicle.state.velocity_ned
    assert abs(north) < 0.02 and east == pytest.approx(1.0, abs=0.02)


def test_ardupilot_ignores_setpoints_outside_guided_and_unsupported_masks() -> None:
    h = ap_airborne(height=3.0)
    assert h.ap_mode(5).result == ACCEPTED  # LOITER
    h.run(2.0, h.velocity(2.0, 0.0))
    assert math.hypot(*h.vehicle.state.velocity_ned[:2]) < 1e-6
    assert h.vehicle.counters.setpoints_ignored >= 40
    assert h.ap_mode(4).result == ACCEPTED
    h.run(2.0, h.velocity(2.0, 0.0, mask=POSITION_ONLY))
    assert math.hypot(*h.vehicle.state.velocity_ned[:2]) < 1e-6
    nan_used = h.velocity(math.nan, 0.0)
    h.run(1.0, nan_used)
    assert math.hypot(*h.vehicle.state.velocity_ned[:2]) < 1e-6


def test_ardupilot_refusals() -> None:
    h = Harness(Autopilot.ARDUPILOT)
    h.run(0.5)

    def ack_texts(_: object) -> list[str]:
        return h.texts(h.received[-3:])

    assert h.takeoff(3.0).result == FAILED  # STABILIZE, disarmed
    assert any("Takeoff refused" in t for t in ack_texts(None))
    assert h.ap_mode(4).result == ACCEPTED
    assert h.takeoff(3.0).result == FAILED  # GUIDED but not armed
    assert any("not armed" in t for t in ack_texts(None))
    assert h.ap_mode(3).result == FAILED  # AUTO exists but is not emulated
    assert any("AUTO" in t for t in ack_texts(None))
    assert h.ap_mode(99).result == FAILED
    assert h.command(mavlink2.MAV_CMD_DO_SET_MODE, 0, 4).result == DENIED  # no custom flag
    assert h.ap_mode(9).result == ACCEPTED  # LAND
    assert h.arm().result == FAILED
    assert any("Mode not armable" in t for t in ack_texts(None))
    assert not h.vehicle.armed
    assert h.ap_mode(4).result == ACCEPTED
    assert h.arm().result == ACCEPTED
    assert h.takeoff(0.0).result == FAILED
    assert h.takeoff(2.0).result == ACCEPTED
    h.run(0.5)
    assert h.takeoff(2.0).result == FAILED  # already flying
    assert h.arm(arm=False).result == FAILED  # flying
    assert h.vehicle.armed
    assert h.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 2.0).result == UNSUPPORTED
    assert h.arm(arm=False, force=True).result == ACCEPTED
    h.run(3.0)
    assert h.vehicle.state.landed and not h.vehicle.armed


def test_ardupilot_auto_disarm_after_disarm_delay() -> None:
    h = Harness(Autopilot.ARDUPILOT, params={"DISARM_DELAY": 2})
    h.ap_mode(4)
    assert h.arm().result == ACCEPTED
    h.run(1.9)
    assert h.vehicle.armed
    h.run(0.2)
    assert not h.vehicle.armed
    h.send(h.gcs.param_set_encode(1, 1, b"DISARM_DELAY", 0.0, mavlink2.MAV_PARAM_TYPE_INT8))
    assert h.arm().result == ACCEPTED
    h.run(15.0)
    assert h.vehicle.armed  # 0 disables auto-disarm


def test_ardupilot_velocity_setpoint_ends_guided_takeoff() -> None:
    h = Harness(Autopilot.ARDUPILOT)
    h.ap_mode(4)
    h.arm()
    assert h.takeoff(10.0).result == ACCEPTED
    h.run(1.0)
    assert h.vehicle.landed_state == mavlink2.MAV_LANDED_STATE_TAKEOFF
    h.run(2.0, h.velocity(1.0, 0.0))
    height = h.vehicle.state.height
    assert height < 6.0
    h.run(2.0, h.velocity(1.0, 0.0))
    assert h.vehicle.state.height == pytest.approx(height, abs=0.3)
    assert h.vehicle.landed_state == mavlink2.MAV_LANDED_STATE_IN_AIR


# ---------------------------------------------------------------------- PX4 behaviour


def test_px4_takeoff_uses_mis_takeoff_alt_or_amsl_altitude() -> None:
    h = px4_airborne(params={"MIS_TAKEOFF_ALT": 3.0})
    assert h.vehicle.state.height == pytest.approx(3.0, abs=0.1)
    home = HomeLocation(47.0, 8.0, 400.0)
    h = Harness(Autopilot.PX4, home=home)
    h.arm()
    assert h.takeoff(405.0).result == ACCEPTED
    assert h.vehicle.mode.name == "AUTO.TAKEOFF"
    h.run(1.0)
    assert h.last("EXTENDED_SYS_STATE").landed_state == mavlink2.MAV_LANDED_STATE_TAKEOFF
    h.run(8.0)
    assert h.vehicle.mode.name == "AUTO.LOITER"
    assert h.vehicle.state.height == pytest.approx(5.0, abs=0.1)


def test_px4_offboard_requires_setpoint_stream() -> None:
    h = px4_airborne()
    replies = h.send(
        h.gcs.command_long_encode(
            1, 1, mavlink2.MAV_CMD_DO_SET_MODE, 0, CUSTOM, PX4Main.OFFBOARD, 0, 0, 0, 0, 0
        )
    )
    assert replies[-1].result == TEMPORARILY_REJECTED
    assert any("Offboard" in t for t in h.texts(replies))
    assert h.vehicle.mode.name == "AUTO.LOITER"
    h.run(0.5, h.velocity(1.0, 0.0))
    assert h.px4_mode(PX4Main.OFFBOARD).result == ACCEPTED
    h.run(4.0, h.velocity(1.0, 0.5))
    v = h.last("LOCAL_POSITION_NED")
    assert (v.vx, v.vy) == (pytest.approx(1.0, abs=0.02), pytest.approx(0.5, abs=0.02))
    # A stale stream does not count: wait longer than COM_OF_LOSS_T in Hold, then try again.
    assert h.px4_mode(PX4Main.AUTO, PX4Sub.LOITER).result == ACCEPTED
    h.run(1.5)
    assert h.px4_mode(PX4Main.OFFBOARD).result == TEMPORARILY_REJECTED


def test_px4_offboard_loss_holds_then_lands() -> None:
    h = px4_airborne(params={"COM_OF_LOSS_T": 0.5, "COM_FAIL_ACT_T": 2.0})
    h.run(0.5, h.velocity(2.0, 0.0))
    assert h.px4_mode(PX4Main.OFFBOARD).result == ACCEPTED
    h.run(3.0, h.velocity(2.0, 0.0))
    assert h.vehicle.mode.name == "OFFBOARD"
    messages = h.run(0.45)
    assert h.vehicle.mode.name == "OFFBOARD"
    messages += h.run(0.2)
    assert h.vehicle.mode.name == "AUTO.LOITER"
    assert any("Failsafe" in t for t in h.texts(messages))
    h.run(1.5)
    assert h.vehicle.mode.name == "AUTO.LOITER"
    assert math.hypot(*h.vehicle.state.velocity_ned[:2]) < 0.05  # stopped, holding
    h.run(0.5)
    assert h.vehicle.mode.name == "AUTO.LAND"
    h.run(8.0)
    assert h.vehicle.state.landed
    h.run(2.5)  # COM_DISARM_LAND = 2 s
    assert not h.vehicle.armed


def test_px4_offboard_loss_with_hold_action_stays_in_hold() -> None:
    h = px4_airborne(params={"COM_OF_LOSS_T": 0.5, "COM_FAIL_ACT_T": 0.5, "COM_OBL_RC_ACT": 5})
    h.run(0.5, h.velocity(0.0, 1.0))
    assert h.px4_mode(PX4Main.OFFBOARD).result == ACCEPTED
    h.run(1.0, h.velocity(0.0, 1.0))
    h.run(5.0)
    assert h.vehicle.mode.name == "AUTO.LOITER" and not h.vehicle.state.landed


def test_px4_user_mode_change_cancels_pending_failsafe_action() -> None:
    h = px4_airborne(params={"COM_OF_LOSS_T": 0.5, "COM_FAIL_ACT_T": 2.0})
    h.run(0.5, h.velocity(1.0, 0.0))
    h.px4_mode(PX4Main.OFFBOARD)
    h.run(1.0, h.velocity(1.0, 0.0))
    h.run(1.0)
    assert h.vehicle.mode.name == "AUTO.LOITER"
    h.run(0.5, h.velocity(0.0, 0.0))
    assert h.px4_mode(PX4Main.OFFBOARD).result == ACCEPTED
    h.run(3.0, h.velocity(0.0, 0.0))
    assert h.vehicle.mode.name == "OFFBOARD"


def test_px4_refusals() -> None:
    h = Harness(Autopilot.PX4)
    assert h.px4_mode(PX4Main.POSCTL).result == TEMPORARILY_REJECTED  # no RC
    assert h.px4_mode(PX4Main.AUTO, PX4Sub.MISSION).result == TEMPORARILY_REJECTED  # not emulated
    assert h.px4_mode(PX4Main.AUTO, PX4Sub.LAND).result == ACCEPTED
    assert h.arm().result == TEMPORARILY_REJECTED
    assert any("Arming denied" in t for t in h.texts(h.received[-3:]))
    assert h.px4_mode(PX4Main.AUTO, PX4Sub.LOITER).result == ACCEPTED
    assert h.arm().result == ACCEPTED
    assert h.takeoff(math.nan).result == ACCEPTED
    h.run(1.0)
    assert h.arm(arm=False).result == TEMPORARILY_REJECTED
    assert any("not landed" in t for t in h.texts(h.received[-3:]))
    with_rc = Harness(Autopilot.PX4, manual_control=True)
    assert with_rc.px4_mode(PX4Main.POSCTL).result == ACCEPTED


def test_px4_auto_disarm_preflight() -> None:
    h = Harness(Autopilot.PX4, params={"COM_DISARM_PRFLT": 3.0})
    assert h.arm().result == ACCEPTED
    h.run(2.9)
    assert h.vehicle.armed
    messages = h.run(0.2)
    assert not h.vehicle.armed
    assert any("preflight" in t for t in h.texts(messages))


def test_px4_offboard_climb_setpoint_lifts_off() -> None:
    h = Harness(Autopilot.PX4)
    h.run(0.5, h.velocity(0.0, 0.0, -1.0))
    assert h.px4_mode(PX4Main.OFFBOARD).result == ACCEPTED
    assert h.arm().result == ACCEPTED
    h.run(2.0, h.velocity(0.0, 0.0, -1.0))
    assert not h.vehicle.state.landed and h.vehicle.state.climb_rate == pytest.approx(1.0, abs=0.01)


# ---------------------------------------------------------------------- robustness


@settings(max_examples=60, deadline=None)
@given(data=st.lists(st.binary(min_size=0, max_size=300), min_size=1, max_size=10))
def test_random_bytes_never_raise_and_vehicle_keeps_answering(data: list[bytes]) -> None:
    h = Harness(Autopilot.PX4)
    for chunk in data:
        h.decode(h.vehicle.receive(chunk, h.time))
    assert h.vehicle.counters.handler_errors == 0
    assert h.arm().result == ACCEPTED


def test_corrupted_frames_are_counted_and_ignored() -> None:
    h = Harness(Autopilot.ARDUPILOT)
    frame = bytearray(
        h.gcs.command_long_encode(
            1, 1, mavlink2.MAV_CMD_DO_SET_MODE, 0, CUSTOM, 4, 0, 0, 0, 0, 0
        ).pack(h.gcs)
    )
    bad_crc = bytes(frame[:-2]) + bytes([frame[-2] ^ 0xFF, frame[-1]])
    truncated = bytes(frame[: len(frame) // 2])
    assert h.vehicle.receive(bad_crc, 0.0) == []
    assert h.vehicle.receive(truncated, 0.0) == []
    assert h.vehicle.mode.name == "STABILIZE"
    assert h.vehicle.counters.malformed >= 1
    assert h.vehicle.receive(bytes(frame), 0.0)  # an intact copy still works
    assert h.vehicle.mode.name == "GUIDED"


def test_vehicles_package_never_imports_robotarium_shim() -> None:
    package = Path(__file__).resolve().parents[1] / "vehicles"
    offenders = []
    for path in sorted(package.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            offenders += [
                f"{path.name}: {n}" for n in names if n.split(".")[0] == "robotarium_shim"
            ]
    assert offenders == []
