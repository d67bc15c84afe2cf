"""MAVLink 2 signing as ArduPilot does it (GCS_Signing.cpp), in process: a client without the
key, or with a wrong one, cannot arm, change mode or move the vehicle, and its messages are
counted as rejected; the key never shows in a repr, a log or an error."""

from __future__ import annotations

import hashlib
import logging
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.mavlink_fuzz import MessageFuzzer
from tests.mavlink_harness import Harness, of_type
from vehicles.flight_modes import Autopilot
from vehicles.mavlink_signing import EPOCH_2015, load_key, signing_timestamp
from vehicles.mavlink_vehicle import VehicleConfig

KEY = hashlib.sha256(b"hetcov test key").digest()
NOW = EPOCH_2015 + 12 * 365 * 86400.0  # a Unix time in 2027


def signed(h: Harness, key: bytes = KEY, link_id: int = 3, timestamp: float = NOW) -> Harness:
    """Make the harness's GCS sign what it sends (pymavlink's own signing)."""
    h.gcs.signing.secret_key = key
    h.gcs.signing.sign_outgoing = True
    h.gcs.signing.link_id = link_id
    h.gcs.signing.timestamp = signing_timestamp(timestamp)
    return h


def keyed(autopilot: Autopilot = Autopilot.ARDUPILOT) -> Harness:
    h = Harness(autopilot, signing_key=KEY)
    h.vehicle.set_unix_time(NOW)
    return h


def try_to_fly(h: Harness) -> list:
    """What an attacker sends: mode, arm, takeoff, a velocity; returns the replies."""
    replies = []
    for message in (
        h.gcs.command_long_encode(1, 1, mavlink2.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0),
        h.gcs.set_mode_encode(1, 1, 4),
        h.gcs.command_long_encode(
            1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0
        ),
        h.gcs.command_long_encode(1, 1, mavlink2.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 5),
        h.velocity(1.0, 0.0)(),
    ):
        replies += h.send(message)
    return replies


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_without_the_key_nothing_happens_and_is_counted(autopilot: Autopilot) -> None:
    h = keyed(autopilot)
    replies = try_to_fly(h)
    assert not of_type(replies, "COMMAND_ACK")
    assert h.vehicle.mode.name == (
        "STABILIZE" if autopilot is Autopilot.ARDUPILOT else "AUTO.LOITER"
    )
    assert not h.vehicle.armed
    assert h.vehicle.counters.signing_rejected == 5
    assert h.vehicle.signing_counters.rejected_unsigned == 5


def test_a_wrong_key_is_rejected_too() -> None:
    h = signed(keyed(), key=hashlib.sha256(b"not the key").digest())
    assert not of_type(try_to_fly(h), "COMMAND_ACK") and not h.vehicle.armed
    assert h.vehicle.signing_counters.rejected_bad_signature == 5


def test_with_the_key_the_vehicle_flies_and_signs_its_replies() -> None:
    h = signed(keyed())
    assert h.ap_mode(4).result == mavlink2.MAV_RESULT_ACCEPTED
    assert h.arm().result == mavlink2.MAV_RESULT_ACCEPTED
    assert h.takeoff(2.0).result == mavlink2.MAV_RESULT_ACCEPTED
    frames = h.vehicle.step(3.0)
    assert frames and all(frame[2] & mavlink2.MAVLINK_IFLAG_SIGNED for frame in frames)
    checker = mavlink2.MAVLink(None)
    checker.signing.secret_key = KEY
    checker.signing.timestamp = signing_timestamp(NOW)
    messages = []
    for frame in frames:
        messages += checker.parse_buffer(frame) or []  # raises on a bad signature
    assert checker.signing.goodsig_count == len(frames) and messages
    assert h.vehicle.signing_counters.accepted == 3


def test_replayed_and_stale_frames_are_rejected() -> None:
    h = signed(keyed())
    frame = h.gcs.command_long_encode(
        1, 1, mavlink2.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0
    ).pack(h.gcs)
    assert of_type(h.decode(h.vehicle.receive(frame, 0.0)), "COMMAND_ACK")
    assert not h.decode(h.vehicle.receive(frame, 0.1))  # the same signature again
    assert h.vehicle.signing_counters.rejected_replay == 1
    late = signed(Harness(Autopilot.ARDUPILOT), link_id=9, timestamp=NOW - 120.0)
    old = late.gcs.command_long_encode(
        1, 1, mavlink2.MAV_CMD_DO_SET_MODE, 0, 1, 5, 0, 0, 0, 0, 0
    ).pack(late.gcs)
    assert not h.decode(h.vehicle.receive(old, 0.2))  # a new stream two minutes old
    assert h.vehicle.signing_counters.rejected_replay == 2 and h.vehicle.mode.name == "GUIDED"


def test_radio_status_passes_unsigned() -> None:
    """ArduPilot's accept_unsigned_callback: RADIO_STATUS and RADIO from SiK radios."""
    h = keyed()
    h.send(h.gcs.radio_status_encode(200, 190, 100, 10, 5, 0, 0))
    assert h.vehicle.signing_counters.unsigned_accepted == 1
    assert h.vehicle.counters.signing_rejected == 0


def test_setup_signing_sets_changes_and_clears_the_key() -> None:
    h = Harness(Autopilot.ARDUPILOT)  # no key: anyone may set one
    h.vehicle.set_unix_time(NOW)
    h.send(h.gcs.setup_signing_encode(1, 1, list(KEY), signing_timestamp(NOW)))
    assert h.vehicle.signing_active
    assert not of_type(try_to_fly(h), "COMMAND_ACK")  # now unsigned is refused
    other = hashlib.sha256(b"second key").digest()
    signed(h)
    h.send(h.gcs.setup_signing_encode(1, 1, list(other), signing_timestamp(NOW)))  # signed: ok
    assert not of_type(try_to_fly(signed(h)), "COMMAND_ACK")  # the old key no longer works
    signed(h, key=other, link_id=4)
    assert h.ap_mode(4).result == mavlink2.MAV_RESULT_ACCEPTED
    h.send(h.gcs.setup_signing_encode(1, 1, [0] * 32, 0))  # zeros: signing off
    assert not h.vehicle.signing_active


def test_the_key_never_shows(caplog, tmp_path) -> None:
    config = VehicleConfig(signing_key=KEY)
    assert KEY.hex() not in repr(config) and str(KEY) not in repr(config)
    with pytest.raises(ValueError) as error:
        VehicleConfig(signing_key=KEY[:31])
    assert KEY[:31].hex() not in str(error.value)
    key_file = tmp_path / "key.txt"
    key_file.write_text("  correct horse battery staple\n")
    assert load_key(key_file) == hashlib.sha256(b"correct horse battery staple").digest()
    key_file.write_text(KEY.hex())
    assert load_key(key_file) == KEY
    key_file.write_text("")
    with pytest.raises(ValueError, match="is empty"):
        load_key(key_file)
    with pytest.raises(ValueError, match="missing"):
        load_key(tmp_path / "missing")
    # A handler error is logged by message type only (a SETUP_SIGNING carries the key).
    h = Harness(Autopilot.ARDUPILOT)
    h.vehicle._message_handlers["SETUP_SIGNING"] = lambda message, now: 1 / 0
    with caplog.at_level(logging.ERROR):
        h.send(h.gcs.setup_signing_encode(1, 1, list(KEY), 1))
    assert "SETUP_SIGNING" in caplog.text
    assert str(list(KEY)) not in caplog.text and KEY.hex() not in caplog.text
    assert str(KEY[0]) + ", " + str(KEY[1]) not in caplog.text


def test_fuzz_against_a_signed_vehicle_moves_nothing() -> None:
    """Random well-framed messages of every handled type, unsigned or signed with a wrong
    key: none reaches a handler, the vehicle stays disarmed in its boot mode."""
    rng = np.random.default_rng(20261218)
    h = keyed()
    fuzzer = MessageFuzzer(rng, h.vehicle.handled_message_types, h.vehicle.handled_commands,
                           h.vehicle.config.make_param_table().names)  # fmt: skip
    wrong = hashlib.sha256(b"wrong").digest()
    for k in range(1500):
        if k % 2:
            fuzzer.packer.signing.secret_key = wrong
            fuzzer.packer.signing.sign_outgoing = True
            fuzzer.packer.signing.timestamp = signing_timestamp(NOW) + k
        else:
            fuzzer.packer.signing.sign_outgoing = False
        h.vehicle.receive(fuzzer.frame(), k * 0.01)
        h.vehicle.step(k * 0.01)
    counters = h.vehicle.counters
    assert counters.signing_rejected == counters.messages > 1200
    assert counters.handler_errors == 0 and not h.vehicle.armed
    assert h.vehicle.mode.name == "STABILIZE" and math.isclose(h.vehicle.state.height, 0.0)
