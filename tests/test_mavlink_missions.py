"""The mission protocol, AUTO / MISSION flight, RTL and fences, in process (pymavlink frames,
simulated time): as ArduPilot's MissionItemProtocol / ModeAuto / AC_Fence and PX4's
mavlink_mission / navigator do them (vehicles/README_mavlink.md)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.mavlink_harness import (
    CUSTOM,
    Harness,
    ap_airborne,
    distance_to,
    download,
    mission_item,
    of_type,
    px4_airborne,
    upload,
)
from vehicles.flight_modes import Autopilot, PX4Main, PX4Sub
from vehicles.geo import HomeLocation

HOME = HomeLocation()
ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
MISSION = mavlink2.MAV_MISSION_TYPE_MISSION
FENCE = mavlink2.MAV_MISSION_TYPE_FENCE
RALLY = mavlink2.MAV_MISSION_TYPE_RALLY
TAKEOFF, WAYPOINT, LAND, RTL = (
    mavlink2.MAV_CMD_NAV_TAKEOFF,
    mavlink2.MAV_CMD_NAV_WAYPOINT,
    mavlink2.MAV_CMD_NAV_LAND,
    mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH,
)


def at(north: float, east: float) -> tuple[float, float]:
    """Latitude and longitude (deg) of a point ``north``/``east`` metres from home."""
    lat, lon, _ = HOME.to_geodetic(north, east, 0.0)
    return lat, lon


def waypoint(north: float, east: float, alt: float, command: int = WAYPOINT, **kw) -> dict:
    return mission_item(command, *at(north, east), alt, **kw)


def home_slot(autopilot: Autopilot) -> list[dict]:
    """ArduPilot's item 0 (home) that a GCS uploads first; PX4 has none."""
    return [waypoint(0.0, 0.0, 0.0)] if autopilot is Autopilot.ARDUPILOT else []


# ---------------------------------------------------------------------- the protocol


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_upload_then_download_gives_the_items_back(autopilot: Autopilot) -> None:
    h = Harness(autopilot)
    items = [
        waypoint(0, 0, 5.0, TAKEOFF),
        waypoint(20.0, 10.0, 6.0, params=(2.0, 0, 0, 0)),
        waypoint(20.0, -5.0, 4.0, LAND),
    ]
    result, requests = upload(h, home_slot(autopilot) + items)
    assert result == mavlink2.MAV_MISSION_ACCEPTED
    # ArduPilot requests with MISSION_REQUEST (MissionItemProtocol::queued_request_send),
    # PX4 with MISSION_REQUEST_INT.
    kind = "MISSION_REQUEST_INT" if autopilot is Autopilot.PX4 else "MISSION_REQUEST"
    assert {r.get_type() for r in requests} == {kind}
    assert [r.seq for r in requests] == list(range(len(items) + (autopilot is Autopilot.ARDUPILOT)))
    if autopilot is Autopilot.ARDUPILOT:
        assert "Flight plan received" in h.texts(h.received[-3:])
    got = download(h)
    first = 1 if autopilot is Autopilot.ARDUPILOT else 0
    assert len(got) == len(items) + first
    for sent, item in zip(items, got[first:], strict=True):
        assert (item.command, item.frame, item.x, item.y) == (
            sent["command"], sent["frame"], sent["x"], sent["y"],
        )  # fmt: skip
        assert item.z == pytest.approx(sent["z"]) and item.param1 == pytest.approx(
            sent["params"][0]
        )
    assert [i.seq for i in got] == list(range(len(got)))
    if autopilot is Autopilot.ARDUPILOT:  # seq 0 is the vehicle's home, AMSL
        assert (got[0].x, got[0].y) == (
            round(HOME.latitude_deg * 1e7),
            round(HOME.longitude_deg * 1e7),
        )
        assert (
            got[0].z == pytest.approx(HOME.altitude_m) and got[0].frame == mavlink2.MAV_FRAME_GLOBAL
        )
    # The float messages too (MISSION_REQUEST -> MISSION_ITEM, degrees).
    (item,) = of_type(h.send(h.gcs.mission_request_encode(1, 1, first + 1)), "MISSION_ITEM")
    assert item.x == pytest.approx(items[1]["x"] / 1e7, abs=1e-6)


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_transfer_errors_are_answered_as_the_firmware_does(autopilot: Autopilot) -> None:
    h = Harness(autopilot)
    h.send(h.gcs.mission_count_encode(1, 1, 2, MISSION))
    bad = h.gcs.mission_item_int_encode(1, 1, 1, 6, WAYPOINT, 0, 1, 0, 0, 0, 0, 0, 0, 10, MISSION)
    (ack,) = of_type(h.send(bad), "MISSION_ACK")  # item 1 before 0
    assert ack.type == mavlink2.MAV_MISSION_INVALID_SEQUENCE
    other = mavlink2.MAVLink(None, srcSystem=254, srcComponent=190)
    frame = other.mission_count_encode(1, 1, 3, MISSION).pack(other)
    (ack,) = of_type(h.decode(h.vehicle.receive(frame, h.time)), "MISSION_ACK")
    assert ack.type == mavlink2.MAV_MISSION_DENIED and ack.target_system == 254
    # A download during the upload is refused too.
    (ack,) = of_type(h.send(h.gcs.mission_request_list_encode(1, 1, MISSION)), "MISSION_ACK")
    assert ack.type == mavlink2.MAV_MISSION_DENIED
    # Unanswered: requests are repeated, then the upload is cancelled.
    retry, timeout = (0.25, 5.0) if autopilot is Autopilot.PX4 else (1.0, 8.0)
    messages = h.run(timeout - 0.2, rate_hz=100.0)
    requests = [m for m in messages if m.get_type().startswith("MISSION_REQUEST")]
    assert len(requests) == pytest.approx((timeout - 0.2) / retry, abs=2)
    assert all(r.seq == 0 for r in requests)
    messages = h.run(0.5)
    (ack,) = of_type(messages, "MISSION_ACK")
    assert ack.type == mavlink2.MAV_MISSION_OPERATION_CANCELLED
    # A sequence beyond the list.
    replies = h.send(h.gcs.mission_request_int_encode(1, 1, 9, MISSION))
    assert of_type(replies, "MISSION_ACK")[0].type == mavlink2.MAV_MISSION_ERROR


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_clear_all_and_the_upload_truncation(autopilot: Autopilot) -> None:
    h = Harness(autopilot)
    items = home_slot(autopilot) + [
        waypoint(0, 0, 5, TAKEOFF),
        waypoint(10, 0, 5),
        waypoint(10, 10, 5),
    ]
    assert upload(h, items)[0] == mavlink2.MAV_MISSION_ACCEPTED
    assert len(h.vehicle.mission_items()) == 3
    (ack,) = of_type(h.send(h.gcs.mission_clear_all_encode(1, 1, MISSION)), "MISSION_ACK")
    assert ack.type == mavlink2.MAV_MISSION_ACCEPTED and h.vehicle.mission_items() == []
    assert upload(h, items)[0] == mavlink2.MAV_MISSION_ACCEPTED
    # A shorter upload broken off after its first item: ArduPilot has already truncated and
    # written what came; PX4 keeps the old mission until an upload completes.
    h.send(h.gcs.mission_count_encode(1, 1, len(items) - 1, MISSION))
    h.run(10.0)
    kept = len(h.vehicle.mission_items())
    assert kept == (3 if autopilot is Autopilot.PX4 else 2)


def test_unsupported_items_and_frames_are_refused() -> None:
    h = Harness(Autopilot.PX4)
    result, _ = upload(h, [waypoint(5, 5, 5, frame=mavlink2.MAV_FRAME_LOCAL_NED)])
    assert result == mavlink2.MAV_MISSION_UNSUPPORTED_FRAME
    result, _ = upload(h, [waypoint(5, 5, 5)], FENCE)  # a waypoint is not a fence item
    assert result == mavlink2.MAV_MISSION_UNSUPPORTED


# ---------------------------------------------------------------------- AUTO / MISSION


def mission_current(messages) -> list[int]:
    """The MISSION_CURRENT sequence numbers in order of change (the 1 Hz stream repeats)."""
    seqs: list[int] = []
    for m in of_type(messages, "MISSION_CURRENT"):
        if not seqs or seqs[-1] != m.seq:
            seqs.append(m.seq)
    return seqs


@pytest.mark.slow  # a flight of tens of simulated seconds
def test_ardupilot_auto_takes_off_flies_the_waypoints_and_lands() -> None:
    h = Harness(Autopilot.ARDUPILOT, params={"WPNAV_SPEED": 500.0})
    items = home_slot(Autopilot.ARDUPILOT) + [
        waypoint(0, 0, 6.0, TAKEOFF),
        waypoint(30.0, 0.0, 8.0),
        waypoint(30.0, 20.0, 8.0, params=(3.0, 0, 0, 0)),  # hold 3 s
        mission_item(LAND),  # latitude and longitude 0: land where it is
    ]
    assert upload(h, items)[0] == mavlink2.MAV_MISSION_ACCEPTED
    h.run(0.5)
    assert h.ap_mode(4).result == ACCEPTED and h.arm().result == ACCEPTED
    # MAV_CMD_MISSION_START with first/last item not 0 is DENIED (handle_MAV_CMD_MISSION_START).
    assert h.command(mavlink2.MAV_CMD_MISSION_START, 1, 0).result == mavlink2.MAV_RESULT_DENIED
    assert h.command(mavlink2.MAV_CMD_MISSION_START).result == ACCEPTED
    assert h.vehicle.mode.name == "AUTO"
    messages = h.run(60.0)
    reached = [m.seq for m in of_type(messages, "MISSION_ITEM_REACHED")]
    assert reached == [1, 2, 3, 4]
    assert mission_current(messages) == [1, 2, 3, 4, 5]  # 5: past the last item
    assert h.vehicle.state.landed and not h.vehicle.armed  # LAND disarms at touchdown
    assert distance_to(h, 30.0, 20.0) < 2.0
    # The waypoints were flown at their altitude: the peak is the 8 m of items 2 and 3.
    heights = [-m.z for m in of_type(messages, "LOCAL_POSITION_NED")]
    assert max(heights) == pytest.approx(8.0, abs=0.3)


def test_ardupilot_refuses_auto_without_a_mission_or_a_takeoff_on_the_ground() -> None:
    h = Harness(Autopilot.ARDUPILOT)
    assert h.ap_mode(3).result == mavlink2.MAV_RESULT_FAILED  # no mission
    assert upload(h, home_slot(Autopilot.ARDUPILOT) + [waypoint(10, 0, 5)])[0] == 0
    assert h.ap_mode(4).result == ACCEPTED and h.arm().result == ACCEPTED
    assert h.ap_mode(3).result == mavlink2.MAV_RESULT_FAILED  # armed, landed, no takeoff first
    assert "Auto: Missing Takeoff Cmd" in h.texts(h.received[-3:])
    assert h.ap_mode(4).result == ACCEPTED and h.arm(arm=False).result == ACCEPTED
    assert h.ap_mode(3).result == ACCEPTED  # disarmed: AUTO may be selected
    assert h.arm().result == mavlink2.MAV_RESULT_FAILED  # but not armed in (Mode not armable)


@pytest.mark.slow  # a flight of tens of simulated seconds
def test_px4_mission_from_the_ground_climbs_first_and_rtl_lands_at_home() -> None:
    """MAVSDK's mission example: waypoints only, RTL appended; arm, then MISSION mode."""
    h = Harness(Autopilot.PX4, params={"MPC_XY_CRUISE": 5.0, "RTL_RETURN_ALT": 12.0,
                                       "RTL_DESCEND_ALT": 5.0, "NAV_ACC_RAD": 2.0})  # fmt: skip
    items = [waypoint(25.0, 0.0, 10.0), waypoint(25.0, 25.0, 10.0), mission_item(RTL)]
    assert upload(h, items)[0] == mavlink2.MAV_MISSION_ACCEPTED
    assert h.px4_mode(PX4Main.AUTO, PX4Sub.MISSION).result == ACCEPTED
    assert h.arm().result == ACCEPTED
    messages = h.run(90.0)
    assert [m.seq for m in of_type(messages, "MISSION_ITEM_REACHED")][:2] == [0, 1]
    heights = [-m.z for m in of_type(messages, "LOCAL_POSITION_NED")]
    assert max(heights) == pytest.approx(12.0, abs=0.4)  # RTL climbed to RTL_RETURN_ALT
    assert h.vehicle.state.landed and distance_to(h, 0.0, 0.0) < 1.0
    h.run(3.0)
    assert not h.vehicle.armed  # COM_DISARM_LAND after touchdown
    state = of_type(h.run(2.0), "MISSION_CURRENT")[-1]
    assert state.total == 3 and state.mission_state == mavlink2.MISSION_STATE_COMPLETE


def test_px4_refuses_mission_mode_without_a_mission() -> None:
    h = Harness(Autopilot.PX4)
    assert (
        h.px4_mode(PX4Main.AUTO, PX4Sub.MISSION).result == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
    )


@pytest.mark.slow  # a flight of tens of simulated seconds
@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_set_current_and_do_change_speed(autopilot: Autopilot) -> None:
    params = {"WPNAV_SPEED": 800.0} if autopilot is Autopilot.ARDUPILOT else {"MPC_XY_CRUISE": 8.0}
    h = Harness(autopilot, params=params)
    items = home_slot(autopilot) + [
        waypoint(0, 0, 5.0, TAKEOFF),
        mission_item(mavlink2.MAV_CMD_DO_CHANGE_SPEED, params=(1.0, 2.0, -1.0, 0.0)),
        waypoint(60.0, 0.0, 5.0),
    ]
    assert upload(h, items)[0] == mavlink2.MAV_MISSION_ACCEPTED
    first = len(home_slot(autopilot))
    assert h.command(mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT, first + 7).result != ACCEPTED
    assert h.command(mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT, first).result == ACCEPTED
    if autopilot is Autopilot.ARDUPILOT:
        h.ap_mode(4)
        h.arm()
        assert h.ap_mode(3).result == ACCEPTED
    else:
        h.px4_mode(PX4Main.AUTO, PX4Sub.MISSION)
        h.arm()
    h.run(15.0)
    speed = math.hypot(*h.vehicle.state.velocity_ned[:2])
    assert speed == pytest.approx(2.0, abs=0.05)  # DO_CHANGE_SPEED's 2 m/s, not 8


# ---------------------------------------------------------------------- RTL


@pytest.mark.slow  # a flight of tens of simulated seconds
@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_rtl_climbs_returns_and_lands(autopilot: Autopilot) -> None:
    if autopilot is Autopilot.ARDUPILOT:
        h = ap_airborne(height=3.0, params={"RTL_ALT": 800})
        h.run(6.0, h.velocity(3.0, 2.0))
    else:
        h = px4_airborne(params={"RTL_RETURN_ALT": 8.0, "RTL_DESCEND_ALT": 4.0})
        h.run(0.5, h.velocity(3.0, 2.0))
        h.px4_mode(PX4Main.OFFBOARD)
        h.run(6.0, h.velocity(3.0, 2.0))
    assert distance_to(h, 0.0, 0.0) > 15.0
    assert h.command(mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == ACCEPTED
    assert h.vehicle.mode.name == ("RTL" if autopilot is Autopilot.ARDUPILOT else "AUTO.RTL")
    messages = h.run(60.0)
    heights = [-m.z for m in of_type(messages, "LOCAL_POSITION_NED")]
    assert max(heights) == pytest.approx(8.0, abs=0.3)
    assert h.vehicle.state.landed and distance_to(h, 0.0, 0.0) < 1.0
    assert (
        of_type(messages, "EXTENDED_SYS_STATE")[-1].landed_state
        == mavlink2.MAV_LANDED_STATE_ON_GROUND
    )


@pytest.mark.slow  # a flight of tens of simulated seconds
def test_rtl_goes_to_the_nearest_rally_point() -> None:
    h = ap_airborne(height=3.0, params={"RTL_ALT": 500})
    assert upload(h, [waypoint(40.0, 0.0, 0.0, mavlink2.MAV_CMD_NAV_RALLY_POINT)], RALLY)[0] == 0
    h.run(8.0, h.velocity(4.0, 0.0))
    assert h.ap_mode(6).result == ACCEPTED
    h.run(40.0)
    assert h.vehicle.state.landed and distance_to(h, 40.0, 0.0) < 1.0


# ---------------------------------------------------------------------- fences


def square(half: float, command: int) -> list[dict]:
    corners = [(half, half), (half, -half), (-half, -half), (-half, half)]
    return [mission_item(command, *at(n, e), params=(4.0, 0, 0, 0)) for n, e in corners]


@pytest.mark.slow  # a flight of tens of simulated seconds
def test_ardupilot_polygon_fence_breach_starts_rtl() -> None:
    h = ap_airborne(height=3.0, params={"RTL_ALT": 300})
    inclusion = mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    assert upload(h, square(15.0, inclusion), FENCE)[0] == mavlink2.MAV_MISSION_ACCEPTED
    h.run(8.0, h.velocity(3.0, 0.0))  # FENCE_ENABLE 0: nothing happens
    assert h.vehicle.mode.name == "GUIDED" and distance_to(h, 0, 0) > 15.0
    h.run(8.0, h.velocity(-3.0, 0.0))
    assert h.command(mavlink2.MAV_CMD_DO_FENCE_ENABLE, 1).result == ACCEPTED
    messages = h.run(8.0, h.velocity(3.0, 0.0))
    assert h.vehicle.mode.name == "RTL"  # FENCE_ACTION 1
    assert "Fence Breached" in h.texts(messages)
    status = [m for m in of_type(messages, "SYS_STATUS")]
    assert any(
        not m.onboard_control_sensors_health & mavlink2.MAV_SYS_STATUS_GEOFENCE for m in status
    )
    h.run(30.0)
    assert h.vehicle.state.landed and distance_to(h, 0, 0) < 1.0


@pytest.mark.slow  # a flight of tens of simulated seconds
def test_px4_exclusion_circle_breach_holds() -> None:
    h = px4_airborne()
    exclusion = mission_item(
        mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, *at(20.0, 0.0), params=(5.0, 0, 0, 0)
    )
    assert upload(h, [exclusion], FENCE)[0] == mavlink2.MAV_MISSION_ACCEPTED
    h.run(0.5, h.velocity(2.0, 0.0))
    assert h.px4_mode(PX4Main.OFFBOARD).result == ACCEPTED
    messages = h.run(12.0, h.velocity(2.0, 0.0))
    assert h.vehicle.mode.name == "AUTO.LOITER"  # GF_ACTION 2: Hold
    assert "Geofence breached" in h.texts(messages)
    north = float(h.vehicle.state.position_ned[0])
    assert 14.0 < north < 17.0  # stopped at the circle's edge (15 m), not through it


def test_inconsistent_fence_polygons_are_refused() -> None:
    h = Harness(Autopilot.ARDUPILOT)
    vertices = square(10.0, mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION)[:3]  # says 4
    assert upload(h, vertices, FENCE)[0] == mavlink2.MAV_MISSION_ERROR
    assert h.vehicle.mission_items(FENCE) == []
    circle = mission_item(
        mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, *at(0, 0), params=(-1.0, 0, 0, 0)
    )
    assert upload(h, [circle], FENCE)[0] == mavlink2.MAV_MISSION_ERROR


def test_inclusion_rules_differ_between_the_flavours() -> None:
    """Two overlapping inclusion circles: ArduPilot needs the vehicle in both, PX4 in one."""
    from vehicles.fence import build_fence
    from vehicles.mavlink_mission import MissionItem

    def circle(north: float) -> MissionItem:
        lat, lon = at(north, 0.0)
        return MissionItem(mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, params=(10.0, 0, 0, 0),
                           x=round(lat * 1e7), y=round(lon * 1e7))  # fmt: skip

    fence = build_fence([circle(0.0), circle(15.0)], HOME)
    assert not fence.breached_ardupilot((7.0, 0.0)) and not fence.breached_px4((7.0, 0.0))
    assert fence.breached_ardupilot((-5.0, 0.0)) and not fence.breached_px4((-5.0, 0.0))
    assert fence.breached_ardupilot((30.0, 0.0)) and fence.breached_px4((30.0, 0.0))


def test_set_mode_custom_flag_and_mission_start_on_px4() -> None:
    h = Harness(Autopilot.PX4)
    assert upload(h, [waypoint(10, 0, 5), waypoint(10, 10, 5)])[0] == 0
    assert h.command(mavlink2.MAV_CMD_MISSION_START, 1, 1).result == ACCEPTED
    assert h.vehicle.mode.name == "AUTO.MISSION"
    state = of_type(h.run(1.5), "MISSION_CURRENT")[-1]
    assert (state.seq, state.total) == (1, 2)
    assert (
        h.command(mavlink2.MAV_CMD_DO_SET_MODE, CUSTOM, PX4Main.AUTO, PX4Sub.LOITER).result
        == ACCEPTED
    )
