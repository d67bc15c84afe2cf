"""Estimator and home messages, AUTOPILOT_VERSION, the banner and MAVFTP's parameter file,
in process: what dronekit (is_armable), MAVSDK (home, version) and MAVProxy (param.pck)
read from the firmware."""

from __future__ import annotations

import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.mavlink_harness import Harness, of_type
from vehicles.flight_modes import Autopilot
from vehicles.mavlink_ftp import pack_params
from vehicles.mavlink_params import ParamEncoding, ParamSpec, ParamTable, ParamType

ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
PRED_POS_HORIZ_ABS = mavlink2.EKF_PRED_POS_HORIZ_ABS


def test_ardupilot_streams_ekf_status_report_that_dronekit_reads_as_armable() -> None:
    h = Harness(Autopilot.ARDUPILOT)
    reports = of_type(h.run(3.0), "EKF_STATUS_REPORT")
    assert len(reports) == 4  # EXTRA3 at its default 1 Hz: t = 0, 1, 2, 3 s
    flags = reports[-1].flags
    # dronekit2's Vehicle.is_armable: EKF_PRED_POS_HORIZ_ABS; ekf_ok: POS_HORIZ_ABS, no
    # CONST_POS_MODE.
    assert flags & PRED_POS_HORIZ_ABS and flags & mavlink2.EKF_POS_HORIZ_ABS
    assert not flags & mavlink2.EKF_CONST_POS_MODE and not flags & mavlink2.EKF_UNINITIALIZED
    assert reports[-1].velocity_variance < 0.5  # below the EKF check's 0.8 threshold
    # REQUEST_DATA_STREAM EXTRA3 sets its rate, as for any group.
    h.send(h.gcs.request_data_stream_encode(1, 1, mavlink2.MAV_DATA_STREAM_EXTRA3, 4, 1))
    assert len(of_type(h.run(2.0), "EKF_STATUS_REPORT")) in (8, 9)


def test_px4_streams_estimator_status_not_ekf_status_report() -> None:
    h = Harness(Autopilot.PX4)
    messages = h.run(4.0)
    assert len(of_type(messages, "ESTIMATOR_STATUS")) == 3  # 0.5 Hz: t = 0, 2, 4 s
    assert not of_type(messages, "EKF_STATUS_REPORT")
    assert of_type(messages, "ESTIMATOR_STATUS")[-1].flags & mavlink2.ESTIMATOR_PRED_POS_HORIZ_ABS
    interval = mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
    assert (
        h.command(interval, mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 1e5).result
        == mavlink2.MAV_RESULT_FAILED
    )
    assert (
        h.command(interval, mavlink2.MAVLINK_MSG_ID_AHRS2, 1e5).result == mavlink2.MAV_RESULT_FAILED
    )


def test_ardupilot_ahrs2_by_message_interval() -> None:
    """SET_MESSAGE_INTERVAL for AHRS2 (MAVProxy's `set streamrate` path) is accepted."""
    h = Harness(Autopilot.ARDUPILOT)
    assert (
        h.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink2.MAVLINK_MSG_ID_AHRS2, 1e5).result
        == ACCEPTED
    )
    ahrs2 = of_type(h.run(2.0), "AHRS2")
    assert len(ahrs2) in (20, 21)
    home = h.vehicle.config.home
    assert ahrs2[-1].lat == round(home.latitude_deg * 1e7) and ahrs2[-1].altitude == pytest.approx(
        home.altitude_m
    )


def test_home_position_as_each_firmware_sends_it() -> None:
    """ArduPilot: when home is set (boot, arming; AP_AHRS::set_home), to every link; PX4:
    streamed at 0.5 Hz."""
    ap = Harness(Autopilot.ARDUPILOT)
    assert len(of_type(ap.run(5.0), "HOME_POSITION")) == 1  # at boot, not streamed
    ap.ap_mode(4)
    ap.arm()
    assert len(of_type(ap.received[-4:], "HOME_POSITION")) == 1  # set again at arming
    px4 = Harness(Autopilot.PX4)
    assert len(of_type(px4.run(10.0), "HOME_POSITION")) in (5, 6)


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_autopilot_version_capabilities_and_hash(autopilot: Autopilot) -> None:
    h = Harness(autopilot)
    (version,) = of_type(
        h.send(h.gcs.command_long_encode(1, 1, 520, 0, 1, 0, 0, 0, 0, 0, 0)), "AUTOPILOT_VERSION"
    )
    for bit in ("MISSION_INT", "MISSION_FENCE", "MISSION_RALLY", "FTP", "COMMAND_INT", "MAVLINK2",
                "SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED",
                "SET_POSITION_TARGET_GLOBAL_INT"):  # fmt: skip
        assert version.capabilities & getattr(mavlink2, f"MAV_PROTOCOL_CAPABILITY_{bit}"), bit
    custom = bytes(version.flight_custom_version)
    if autopilot is Autopilot.ARDUPILOT:  # the short hash's 8 hex characters, as ASCII
        assert len(custom) == 8 and all(chr(c) in "0123456789abcdef" for c in custom)
    else:  # the hash's first 8 bytes
        assert custom != bytes(8) and not custom.startswith(b"hetcov")
    assert version.flight_sw_version & 0xFF == 255  # FIRMWARE_VERSION_TYPE_OFFICIAL


def test_ardupilot_send_banner() -> None:
    h = Harness(Autopilot.ARDUPILOT)
    h.command(mavlink2.MAV_CMD_DO_SEND_BANNER)
    texts = h.texts(h.received)
    assert texts[0].startswith("ArduCopter V4.5.7 (") and texts[1] == "Frame: QUAD/X"
    assert (
        Harness(Autopilot.PX4).command(mavlink2.MAV_CMD_DO_SEND_BANNER).result
        == mavlink2.MAV_RESULT_UNSUPPORTED
    )


# ---------------------------------------------------------------------- MAVFTP


def decode_param_pck(data: bytes) -> dict[str, float]:
    """An independent reader of ArduPilot's param.pck (the format as AP_Filesystem_Param
    documents it): name -> value."""
    magic, count, total = struct.unpack("<HHH", data[:6])
    assert magic in (0x671B, 0x671C) and count == total
    sizes = {1: (1, "<b"), 2: (2, "<h"), 3: (4, "<i"), 4: (4, "<f")}
    out, k, last = {}, 6, b""
    while k < len(data):
        if data[k] == 0:
            k += 1
            continue
        start = k
        kind, lengths = data[k], data[k + 1]
        size, fmt = sizes[kind & 0x0F]
        stored, common = (lengths >> 4) + 1, lengths & 0x0F  # suffix length - 1, prefix
        name = last[:common] + data[k + 2 : k + 2 + stored]
        k += 2 + stored
        out[name.decode()] = struct.unpack(fmt, data[k : k + size])[0]
        k += size * (2 if magic == 0x671C and kind & 0x10 else 1)
        assert start // 256 == (k - 1) // 256, f"entry {name!r} crosses a 256-byte boundary"
        last = name
    assert len(out) == count
    return out


class Ftp:
    def __init__(self, h: Harness) -> None:
        self.h, self.seq = h, 0

    def op(self, opcode: int, size: int = 0, offset: int = 0, data: bytes = b"", session: int = 0):
        header = struct.pack("<HBBBBBBI", self.seq, session, opcode, size, 0, 0, 0, offset)
        self.seq += 1
        payload = list((header + data).ljust(251, b"\0"))
        replies = self.h.send(self.h.gcs.file_transfer_protocol_encode(0, 1, 1, payload))
        out = []
        for m in of_type(replies, "FILE_TRANSFER_PROTOCOL"):
            raw = bytes(m.payload)
            seq, sess, code, length, req, burst, _pad, ofs = struct.unpack("<HBBBBBBI", raw[:12])
            out.append((code, req, ofs, burst, raw[12 : 12 + length]))
        return out


def test_ardupilot_serves_param_pck_over_mavftp() -> None:
    h = Harness(Autopilot.ARDUPILOT, params={"FENCE_RADIUS": 150.0})
    ftp = Ftp(h)
    path = b"@PARAM/param.pck?withdefaults=1"
    ((code, req, _o, _b, size),) = ftp.op(4, len(path), 0, path)
    assert (code, req) == (128, 4)
    total = struct.unpack("<I", size)[0]
    data, offset = b"", 0
    while offset < total:
        replies = ftp.op(15, 239, offset)  # BurstReadFile
        for code, _req, ofs, _burst, chunk in replies:
            assert code == 128 and ofs == offset
            data += chunk
            offset += len(chunk)
    assert ftp.op(5, 239, total)[0][0:1] == (129,)  # reading past the end: NAK (EOF)
    assert ftp.op(5, 239, total)[0][4] == bytes([6])
    assert ftp.op(1)[0][0] == 128  # TerminateSession
    params = decode_param_pck(data)
    listed = {m.param_id: m.param_value for m in h.send(h.gcs.param_request_list_encode(1, 1))}
    assert params.keys() == listed.keys()
    for name, value in params.items():
        assert value == pytest.approx(listed[name], rel=1e-6), name
    assert params["FENCE_RADIUS"] == 150.0


def test_param_pck_entries_never_cross_a_256_byte_block_and_carry_defaults() -> None:
    specs = tuple(
        ParamSpec(f"P{k:02d}_LONG_NAME_{k % 7}", float(k), ParamType.INT32 if k % 2 else ParamType.REAL32,
                  -1e6, 1e6)
        for k in range(60)
    )  # fmt: skip
    table = ParamTable(specs, ParamEncoding.C_CAST, {"P03_LONG_NAME_3": 42.0})
    data = pack_params(table, with_defaults=True)
    assert len(data) > 1000
    values = decode_param_pck(data)  # asserts the block rule
    assert values["P03_LONG_NAME_3"] == 42 and values["P04_LONG_NAME_4"] == 4.0


def test_px4_has_no_param_file_so_the_download_falls_back_at_once() -> None:
    ftp = Ftp(Harness(Autopilot.PX4))
    path = b"@PARAM/param.pck"
    ((code, req, _o, _b, error),) = ftp.op(4, len(path), 0, path)
    assert (code, req, error) == (129, 4, bytes([10]))  # NAK FileNotFound
    assert ftp.op(99)[0][4] == bytes([7])  # UnknownCommand
