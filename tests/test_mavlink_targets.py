"""Position, velocity, acceleration and attitude targets, DO_REPOSITION, DO_ORBIT and
DO_CHANGE_SPEED, read as ArduPilot Copter (GCS_MAVLINK_Copter::handle_message_set_*) and
PX4 (MavlinkReceiver::handle_message_set_*) read them; in process, simulated time."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.mavlink_harness import (
    Harness,
    ap_airborne,
    distance_to,
    global_target,
    of_type,
    position_target,
    px4_airborne,
)
from vehicles.flight_modes import Autopilot, PX4Main
from vehicles.geo import HomeLocation
from vehicles.rover import RoverParams

ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
HOME = HomeLocation()
POSITION = 0x0DF8  # 3576: position only
POSITION_VELOCITY = 0x0DC0
ACCELERATION = 0x0C3F  # 3135: acceleration only
FORCE = 0x0E3F  # acceleration with FORCE_SET
LOCAL, OFFSET, BODY, BODY_OFFSET = (
    mavlink2.MAV_FRAME_LOCAL_NED,
    mavlink2.MAV_FRAME_LOCAL_OFFSET_NED,
    mavlink2.MAV_FRAME_BODY_NED,
    mavlink2.MAV_FRAME_BODY_OFFSET_NED,
)


def here(h: Harness) -> tuple[float, float, float]:
    p = h.vehicle.state.position_ned
    return float(p[0]), float(p[1]), float(p[2])


def offboard(h: Harness, setpoint) -> None:
    """PX4: stream ``setpoint`` (any kind counts as proof of life), then OFFBOARD."""
    h.run(0.5, setpoint)
    assert h.px4_mode(PX4Main.OFFBOARD).result == ACCEPTED


def airborne(autopilot: Autopilot, **config) -> Harness:
    return (
        ap_airborne(height=3.0, **config)
        if autopilot is Autopilot.ARDUPILOT
        else px4_airborne(**config)
    )


# ---------------------------------------------------------------------- local targets


@pytest.mark.slow  # a flight of tens of simulated seconds
@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_a_position_target_is_flown_to_and_held(autopilot: Autopilot) -> None:
    h = airborne(autopilot)
    target = position_target(h, POSITION, position=(12.0, -6.0, -5.0))
    if autopilot is Autopilot.PX4:
        offboard(h, target)
    h.run(15.0, target)
    assert distance_to(h, 12.0, -6.0) < 0.05
    assert h.vehicle.state.height == pytest.approx(5.0, abs=0.05)
    if autopilot is Autopilot.ARDUPILOT:  # no GUID_TIMEOUT for a position target
        h.run(5.0)
        assert distance_to(h, 12.0, -6.0) < 0.05 and h.vehicle.mode.name == "GUIDED"


def test_px4_position_stream_is_offboard_proof_of_life() -> None:
    """Position-only targets (3576) count: OFFBOARD is accepted and armed on them."""
    h = Harness(Autopilot.PX4)
    target = position_target(h, POSITION, position=(0.0, 0.0, -3.0))
    h.run(0.5, target)
    assert h.px4_mode(PX4Main.OFFBOARD).result == ACCEPTED
    assert h.arm().result == ACCEPTED
    h.run(6.0, target)
    assert h.vehicle.state.height == pytest.approx(3.0, abs=0.05)  # it lifted off to it
    h.run(2.0)  # the stream stops: offboard loss
    assert h.vehicle.mode.name == "AUTO.LOITER"


@pytest.mark.slow  # a flight of tens of simulated seconds
@pytest.mark.parametrize(
    ("frame", "expected"),
    [(OFFSET, (5.0, 2.0)), (BODY, (-2.0, 5.0)), (BODY_OFFSET, (-2.0, 5.0))],
)
def test_ardupilot_offset_and_body_frames_are_from_the_vehicle(frame: int, expected) -> None:
    h = ap_airborne(height=3.0)
    h.run(3.0, h.velocity(0.0, 0.0, mask=0x09C7, yaw=math.pi / 2))  # face east
    start = here(h)
    target = position_target(h, POSITION, frame, position=(5.0, 2.0, 0.0))()
    h.send(target)  # one message: an offset is taken from where the vehicle is now
    h.run(15.0)
    north, east = expected
    assert distance_to(h, start[0] + north, start[1] + east) < 0.05


@pytest.mark.slow  # a flight of tens of simulated seconds
def test_px4_reads_axes_one_by_one() -> None:
    """Position x/y with a climb rate on z: z position, vx, vy, accelerations and yaws
    ignored."""
    h = px4_airborne()
    mask = 0x0004 | 0x0008 | 0x0010 | 0x01C0 | 0x0C00
    target = position_target(h, mask, position=(8.0, 3.0, 0.0), velocity=(0.0, 0.0, -0.5))
    offboard(h, target)
    height = h.vehicle.state.height
    h.run(4.0, target)
    assert h.vehicle.state.climb_rate == pytest.approx(0.5, abs=0.01)
    assert h.vehicle.state.height == pytest.approx(height + 2.0, abs=0.3)
    h.run(10.0, target)
    assert distance_to(h, 8.0, 3.0) < 0.1


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_an_acceleration_target_is_integrated(autopilot: Autopilot) -> None:
    h = airborne(autopilot)
    target = position_target(h, ACCELERATION, accel=(0.5, 0.0, 0.0))
    if autopilot is Autopilot.PX4:
        offboard(h, target)
    h.run(4.0, target)
    speed = float(h.vehicle.state.velocity_ned[0])
    assert speed == pytest.approx(0.5 * (4.0 + (0.5 if autopilot is Autopilot.PX4 else 0)), rel=0.2)
    assert abs(float(h.vehicle.state.velocity_ned[1])) < 0.01


@pytest.mark.slow  # a flight of tens of simulated seconds
def test_position_with_velocity_feed_forward() -> None:
    h = ap_airborne(height=3.0)
    target = position_target(
        h, POSITION_VELOCITY, position=(20.0, 0.0, -3.0), velocity=(1.0, 0.0, 0.0)
    )
    h.run(30.0, target)
    # The target is a point; the velocity is added to the pull toward it, so the vehicle
    # settles where the pull cancels the feed-forward: 1 m/s / gain 1 beyond the point.
    assert float(h.vehicle.state.position_ned[0]) == pytest.approx(21.0, abs=0.1)


@pytest.mark.parametrize(
    ("mask", "frame"),
    [
        (POSITION, mavlink2.MAV_FRAME_GLOBAL),  # not a local frame
        (FORCE, LOCAL),  # a force
        (0x0FFF, LOCAL),  # nothing used
        (POSITION_VELOCITY, LOCAL),  # a combination ArduPilot flies
    ],
)
def test_ardupilot_stops_on_what_it_cannot_fly(mask: int, frame: int) -> None:
    h = ap_airborne(height=3.0)
    h.run(3.0, h.velocity(2.0, 0.0))
    replies = h.send(position_target(h, mask, frame, position=(50.0, 0.0, -3.0))())
    h.run(5.0)
    if mask == POSITION_VELOCITY:
        assert distance_to(h, 50.0, 0.0) < 40.0  # flown
        return
    assert math.hypot(*h.vehicle.state.velocity_ned[:2]) < 0.01  # ModeGuided::init(true)
    assert h.vehicle.counters.setpoints_ignored >= 1 and not h.texts(replies)


def test_px4_refuses_frames_and_forces_with_a_statustext() -> None:
    h = px4_airborne()
    replies = h.send(position_target(h, POSITION, OFFSET, position=(5.0, 0.0, -3.0))())
    text = "SET_POSITION_TARGET_LOCAL_NED coordinate frame 7 unsupported"
    assert "".join(h.texts(replies)) == text  # 61 characters: two STATUSTEXT chunks
    replies = h.send(position_target(h, FORCE, accel=(1.0, 0.0, 0.0))())
    assert "".join(h.texts(replies)) == "SET_POSITION_TARGET_LOCAL_NED force not supported"
    assert h.px4_mode(PX4Main.OFFBOARD).result == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED


def test_px4_body_frame_velocity_is_rotated_and_position_dropped() -> None:
    h = px4_airborne()
    face_east = position_target(h, 0x09C7, velocity=(0.0, 0.0, 0.0), yaw=math.pi / 2)
    offboard(h, face_east)
    h.run(3.0, face_east)
    forward = position_target(h, 0x0DC7, BODY, velocity=(1.5, 0.0, 0.0))
    h.run(4.0, forward)
    north, east, _ = h.vehicle.state.velocity_ned
    assert abs(north) < 0.02 and east == pytest.approx(1.5, abs=0.02)
    replies = h.send(position_target(h, POSITION, BODY, position=(5.0, 0.0, 0.0))())
    assert h.vehicle.counters.setpoints_ignored >= 1 and not h.texts(replies)


# ---------------------------------------------------------------------- global targets


@pytest.mark.slow  # a flight of tens of simulated seconds
@pytest.mark.parametrize("autopilot", list(Autopilot))
@pytest.mark.parametrize(
    "frame", [mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink2.MAV_FRAME_GLOBAL_INT]
)
def test_global_int_position_targets(autopilot: Autopilot, frame: int) -> None:
    h = airborne(autopilot)
    lat, lon, _ = HOME.to_geodetic(-15.0, 10.0, 0.0)
    alt = 6.0 if frame == mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT else HOME.altitude_m + 6.0
    target = global_target(h, POSITION, lat, lon, alt, frame)
    if autopilot is Autopilot.PX4:
        offboard(h, target)
    h.run(15.0, target)
    assert distance_to(h, -15.0, 10.0) < 0.05
    assert h.vehicle.state.height == pytest.approx(6.0, abs=0.05)


def test_global_int_velocity_target() -> None:
    h = ap_airborne(height=3.0)
    h.run(4.0, global_target(h, 0x0DC7, 0.0, 0.0, 0.0, velocity=(0.0, -1.0, 0.0)))
    assert float(h.vehicle.state.velocity_ned[1]) == pytest.approx(-1.0, abs=0.02)


# ---------------------------------------------------------------------- attitude


def attitude(h: Harness, roll: float, pitch: float, yaw: float, thrust: float, mask: int = 0x07):
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    q = [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
         cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]  # fmt: skip
    return lambda: h.gcs.set_attitude_target_encode(0, 1, 1, mask, q, 0.0, 0.0, 0.0, thrust)


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_an_attitude_target_tilts_the_vehicle_into_an_acceleration(autopilot: Autopilot) -> None:
    h = airborne(autopilot)
    pitch = math.radians(-5.0)  # nose down: forward (north, yaw 0)
    # ArduPilot reads thrust 0.5 as climb rate 0; PX4's thrust is the force: the hover
    # thrust (MPC_THR_HOVER 0.5) over the tilt's cosine holds the altitude.
    thrust = 0.5 if autopilot is Autopilot.ARDUPILOT else 0.5 / math.cos(pitch)
    target = attitude(h, 0.0, pitch, 0.0, thrust)
    if autopilot is Autopilot.PX4:
        offboard(h, target)
    v0 = float(h.vehicle.state.velocity_ned[0])
    h.run(2.0, target)
    accel = 9.80665 * math.tan(-pitch)
    gained = float(h.vehicle.state.velocity_ned[0]) - v0
    assert gained == pytest.approx(accel * 2.0, rel=0.15)  # the lag costs ~0.15 s
    roll, reported_pitch, _ = h.vehicle.state.attitude(9.80665)
    assert reported_pitch == pytest.approx(pitch, abs=0.01) and abs(roll) < 0.01
    assert abs(h.vehicle.state.climb_rate) < 0.01


def test_ardupilot_thrust_is_a_climb_rate_and_guid_timeout_levels() -> None:
    h = ap_airborne(height=3.0, params={"GUID_TIMEOUT": 1.0})
    h.run(2.0, attitude(h, math.radians(4.0), 0.0, 0.0, 0.8))
    assert h.vehicle.state.climb_rate == pytest.approx(0.3 * 2 * 2.5, abs=0.02)  # WPNAV_SPEED_UP
    assert float(h.vehicle.state.velocity_ned[1]) > 0.5  # roll right: east
    h.run(3.0)  # no more targets: level, hold the altitude
    roll, pitch, _ = h.vehicle.state.attitude(9.80665)
    assert abs(roll) < 0.01 and abs(pitch) < 0.01 and abs(h.vehicle.state.climb_rate) < 0.01


def test_ardupilot_attitude_checks() -> None:
    h = ap_airborne(height=3.0)
    h.run(3.0, h.velocity(2.0, 0.0))
    bad_q = lambda: h.gcs.set_attitude_target_encode(0, 1, 1, 0x07, [0.9, 0, 0, 0], 0, 0, 0, 0.5)  # noqa: E731
    h.send(bad_q())
    h.run(4.0)
    assert math.hypot(*h.vehicle.state.velocity_ned[:2]) < 0.01  # not unit: stop
    h.send(attitude(h, 0.1, 0.0, 0.0, 0.5, mask=0x07 | 0x40)())  # throttle ignored: stop
    assert h.vehicle.counters.setpoints_ignored >= 2


# ---------------------------------------------------------------------- commands


@pytest.mark.slow  # a flight of tens of simulated seconds
def test_px4_do_reposition_holds_at_the_point() -> None:
    """MAVSDK's goto_location: DO_REPOSITION as COMMAND_INT, AMSL, change-mode flag."""
    h = px4_airborne()
    lat, lon, alt = HOME.to_geodetic(30.0, -20.0, -10.0)
    frame = h.gcs.command_int_encode(
        1, 1, mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, math.nan,
        int(round(lat * 1e7)), int(round(lon * 1e7)), alt,
    ).pack(h.gcs)  # fmt: skip
    (ack,) = of_type(h.decode(h.vehicle.receive(frame, h.time)), "COMMAND_ACK")
    assert ack.result == ACCEPTED and h.vehicle.mode.name == "AUTO.LOITER"
    h.run(25.0)
    assert distance_to(h, 30.0, -20.0) < 0.1 and h.vehicle.state.height == pytest.approx(
        10.0, abs=0.1
    )
    # Faced the way it flew (yaw NaN).
    assert h.vehicle.state.yaw == pytest.approx(math.atan2(-20.0, 30.0), abs=0.05)


@pytest.mark.slow  # a flight of tens of simulated seconds
def test_ardupilot_do_reposition_needs_guided_or_the_change_mode_flag() -> None:
    h = ap_airborne(height=3.0)
    h.ap_mode(5)  # LOITER
    lat, lon, _ = HOME.to_geodetic(10.0, 10.0, 0.0)
    params = (0, 0, 0, math.nan, lat, lon, 8.0)
    assert h.command(mavlink2.MAV_CMD_DO_REPOSITION, *params).result == mavlink2.MAV_RESULT_DENIED
    params = (0, 1, 0, math.nan, lat, lon, 8.0)
    assert h.command(mavlink2.MAV_CMD_DO_REPOSITION, *params).result == ACCEPTED
    assert h.vehicle.mode.name == "GUIDED"
    h.run(15.0)
    assert distance_to(h, 10.0, 10.0) < 0.1 and h.vehicle.state.height == pytest.approx(
        8.0, abs=0.1
    )


@pytest.mark.slow  # a flight of tens of simulated seconds
def test_px4_do_orbit_circles_at_the_radius_and_speed() -> None:
    h = px4_airborne()
    lat, lon, _ = HOME.to_geodetic(5.0, 0.0, 0.0)
    params = (4.0, 1.5, 0, 0, lat, lon, math.nan)
    assert h.command(mavlink2.MAV_CMD_DO_ORBIT, *params).result == ACCEPTED
    heartbeat = of_type(h.run(20.0), "HEARTBEAT")[-1]
    assert heartbeat.custom_mode == (3 << 16) | (1 << 24)  # POSCTL / orbit
    radii, speeds = [], []
    for _ in range(40):
        h.run(0.25)
        radii.append(distance_to(h, 5.0, 0.0))
        speeds.append(math.hypot(*h.vehicle.state.velocity_ned[:2]))
    assert max(abs(r - 4.0) for r in radii) < 0.4  # the velocity lag: a little outside
    assert sum(speeds) / len(speeds) == pytest.approx(1.5, rel=0.05)
    p = h.vehicle.state.position_ned
    bearing_to_centre = math.atan2(0.0 - float(p[1]), 5.0 - float(p[0]))
    assert math.remainder(h.vehicle.state.yaw - bearing_to_centre, 2 * math.pi) == pytest.approx(
        0.0, abs=0.1
    )
    on_ground = Harness(Autopilot.PX4)
    assert (
        on_ground.command(mavlink2.MAV_CMD_DO_ORBIT, *params).result
        == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
    )
    assert (
        Harness(Autopilot.ARDUPILOT).command(mavlink2.MAV_CMD_DO_ORBIT).result
        == mavlink2.MAV_RESULT_UNSUPPORTED
    )


@pytest.mark.slow  # a flight of tens of simulated seconds
@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_do_change_speed_caps_position_flight(autopilot: Autopilot) -> None:
    h = airborne(autopilot)
    assert h.command(mavlink2.MAV_CMD_DO_CHANGE_SPEED, 1, 0.0).result == mavlink2.MAV_RESULT_DENIED
    assert h.command(mavlink2.MAV_CMD_DO_CHANGE_SPEED, 1, 1.2, -1).result == ACCEPTED
    target = position_target(h, POSITION, position=(60.0, 0.0, -3.0))
    if autopilot is Autopilot.PX4:
        # PX4 applies DO_CHANGE_SPEED to its navigator (missions, reposition), not offboard.
        lat, lon, alt = HOME.to_geodetic(60.0, 0.0, -3.0)
        assert (
            h.command(mavlink2.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, lat, lon, alt).result
            == ACCEPTED
        )
        h.run(10.0)
    else:
        h.run(10.0, target)
    assert math.hypot(*h.vehicle.state.velocity_ned[:2]) == pytest.approx(1.2, abs=0.02)


def test_condition_yaw_turns_a_guided_copter() -> None:
    h = ap_airborne(height=3.0)
    assert h.command(mavlink2.MAV_CMD_CONDITION_YAW, 90.0, 30.0, 1, 0).result == ACCEPTED
    h.run(4.0)
    assert h.vehicle.state.yaw == pytest.approx(math.pi / 2, abs=0.01)
    assert h.command(mavlink2.MAV_CMD_CONDITION_YAW, 400.0).result == mavlink2.MAV_RESULT_FAILED


# ---------------------------------------------------------------------- rover


def rover() -> Harness:
    h = Harness(Autopilot.ARDUPILOT, vehicle="rover", rover=RoverParams(max_wheel_accel=1000.0))
    assert h.ap_mode(15).result == ACCEPTED and h.arm().result == ACCEPTED
    return h


@pytest.mark.slow  # a flight of tens of simulated seconds
@pytest.mark.parametrize(
    ("mask", "frame"), [(POSITION, LOCAL), (0x0DFC, LOCAL), (POSITION, OFFSET)]
)
def test_rover_guided_drives_to_a_position_and_stops(mask: int, frame: int) -> None:
    h = rover()
    messages = h.run(20.0, position_target(h, mask, frame, position=(1.5, 1.0, 0.0)), rate_hz=1.0)
    assert distance_to(h, 1.5, 1.0) <= 2.0  # WP_RADIUS
    h2 = Harness(Autopilot.ARDUPILOT, vehicle="rover", params={"WP_RADIUS": 0.05},
                 rover=RoverParams(max_wheel_accel=1000.0))  # fmt: skip
    h2.ap_mode(15)
    h2.arm()
    h2.send(position_target(h2, mask, frame, position=(1.5, 1.0, 0.0))())
    messages = h2.run(30.0)
    assert distance_to(h2, 1.5, 1.0) <= 0.06 and h2.vehicle.state.speed == 0.0
    assert "Reached destination" in h2.texts(messages)
    assert h2.vehicle.mode.name == "GUIDED"


@pytest.mark.slow  # a flight of tens of simulated seconds
def test_rover_global_int_destination() -> None:
    h = Harness(Autopilot.ARDUPILOT, vehicle="rover", params={"WP_RADIUS": 0.05})
    h.ap_mode(15)
    h.arm()
    lat, lon, _ = HOME.to_geodetic(-1.0, 0.5, 0.0)
    h.send(global_target(h, POSITION, lat, lon, 0.0)())
    h.run(40.0)
    assert distance_to(h, -1.0, 0.5) <= 0.06


@pytest.mark.slow  # a flight of tens of simulated seconds
def test_rover_auto_drives_the_mission() -> None:
    from tests.mavlink_harness import mission_item, upload

    h = Harness(Autopilot.ARDUPILOT, vehicle="rover", params={"WP_RADIUS": 0.1})
    points = [(2.0, 0.0), (2.0, 2.0), (0.0, 2.0)]
    items = [mission_item(16, *HOME.to_geodetic(0, 0, 0)[:2])]
    items += [mission_item(16, *HOME.to_geodetic(n, e, 0)[:2]) for n, e in points]
    assert upload(h, items)[0] == mavlink2.MAV_MISSION_ACCEPTED
    assert h.ap_mode(10).result == ACCEPTED and h.arm().result == ACCEPTED
    messages = h.run(80.0)
    assert [m.seq for m in of_type(messages, "MISSION_ITEM_REACHED")] == [1, 2, 3]
    assert distance_to(h, 0.0, 2.0) <= 0.1 and h.vehicle.state.speed == 0.0
    assert h.ap_mode(11).result == ACCEPTED  # RTL drives home
    h.run(40.0)
    assert distance_to(h, 0.0, 0.0) <= 0.1
    empty = Harness(Autopilot.ARDUPILOT, vehicle="rover")
    assert empty.ap_mode(10).result == mavlink2.MAV_RESULT_FAILED
    assert "No Mission. Can't set AUTO." in empty.texts(empty.received)
