"""An independent MAVLink client, MAVSDK-Python (PyPI ``mavsdk`` 3.x: the asyncio gRPC API
that MAVSDK-Python's own examples use, with the ``mavsdk_server`` the wheel ships), flies
the emulator over UDP: arm, take off, offboard velocity and position, missions (plan and
raw), geofence, goto, orbit, RTL, land; ArduPilot copter, PX4 copter and rover.

MAVSDK keeps its own wall-clock timeouts (heartbeats, command and mission-item retries,
the offboard stream), so the emulator runs only moderately faster than real time.  The
waits below are generous bounds on completion, not timings.
"""

from __future__ import annotations

import asyncio
import math
import socket
import warnings

import pytest

with warnings.catch_warnings():  # 3.17 warns that the gRPC API moves to 'mavsdk-grpc'
    warnings.simplefilter("ignore", FutureWarning)
    pytest.importorskip("mavsdk")
    try:
        from mavsdk import System
        from mavsdk.action import OrbitYawBehavior
        from mavsdk.geofence import Circle, FenceType, GeofenceData, Point, Polygon
        from mavsdk.mission import MissionItem, MissionPlan
        from mavsdk.mission_raw import MissionItem as RawItem
        from mavsdk.offboard import PositionNedYaw, VelocityNedYaw
        from mavsdk.telemetry import FlightMode
    except ImportError:  # mavsdk>=4 is the native binding, another API
        pytest.skip("needs the gRPC MAVSDK-Python (mavsdk>=3.17,<4)", allow_module_level=True)

from vehicles.flight_modes import Autopilot  # noqa: E402
from vehicles.geo import HomeLocation  # noqa: E402
from vehicles.sitl import SitlFleet  # noqa: E402

pytestmark = pytest.mark.slow
HOME = HomeLocation()
NAN = math.nan


def free_port() -> int:
    """A free TCP port for this test's own mavsdk_server (parallel-safe)."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def at(north: float, east: float) -> tuple[float, float]:
    lat, lon, _ = HOME.to_geodetic(north, east, 0.0)
    return lat, lon


async def connected(fleet: SitlFleet) -> System:
    drone = System(port=free_port())
    await drone.connect(system_address=f"udpout://127.0.0.1:{fleet.ports[1]}")
    async for state in drone.core.connection_state():
        if state.is_connected:
            return drone
    raise AssertionError("no connection")


async def first(stream, predicate=lambda value: True, timeout: float = 60.0):
    async def scan():
        async for value in stream:
            if predicate(value):
                return value

    return await asyncio.wait_for(scan(), timeout)


def run(coroutine, timeout: float = 150.0):
    return asyncio.run(asyncio.wait_for(coroutine, timeout))


def plan_item(north: float, east: float, alt: float, speed: float = 5.0) -> MissionItem:
    lat, lon = at(north, east)
    return MissionItem(lat, lon, alt, speed, True, NAN, NAN, MissionItem.CameraAction.NONE,
                       NAN, NAN, NAN, NAN, NAN, MissionItem.VehicleAction.NONE)  # fmt: skip


def raw_item(seq: int, command: int, north: float = 0.0, east: float = 0.0, alt: float = 0.0,
             frame: int = 6) -> RawItem:  # fmt: skip
    """A MISSION_ITEM_INT (frame 6: GLOBAL_RELATIVE_ALT_INT) at ``north``/``east`` of home."""
    lat, lon = at(north, east)
    return RawItem(seq, frame, command, int(seq == 0), 1, 0, 0, 0, NAN, round(lat * 1e7),
                   round(lon * 1e7), alt, 0)  # fmt: skip


async def take_off(drone: System, altitude: float = 3.0) -> None:
    await drone.action.set_takeoff_altitude(altitude)
    await first(drone.telemetry.health(), lambda h: h.is_armable)
    await drone.action.arm()
    await drone.action.takeoff()
    await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > altitude - 0.3)


# ---------------------------------------------------------------------- PX4


def test_px4_offboard_position_ned_and_velocity() -> None:
    async def body():
        with SitlFleet(count=1, autopilot=Autopilot.PX4, base_port=0, speedup=2.0) as fleet:
            drone = await connected(fleet)
            await first(drone.telemetry.health(), lambda h: h.is_armable)
            await drone.action.arm()
            await drone.offboard.set_position_ned(PositionNedYaw(0.0, 0.0, 0.0, 0.0))
            await drone.offboard.start()  # a position stream is offboard proof of life
            await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.OFFBOARD)
            await drone.offboard.set_position_ned(PositionNedYaw(5.0, -3.0, -4.0, 90.0))

            def near(p) -> bool:
                pos = p.position
                return (
                    abs(pos.north_m - 5) < 0.2
                    and abs(pos.east_m + 3) < 0.2
                    and abs(pos.down_m + 4) < 0.2
                )

            await first(drone.telemetry.position_velocity_ned(), near)
            await first(drone.telemetry.attitude_euler(), lambda a: abs(a.yaw_deg - 90) < 3)
            await drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 1.0, 0.0, 90.0))
            await first(drone.telemetry.velocity_ned(), lambda v: abs(v.east_m_s - 1.0) < 0.05)
            await drone.offboard.stop()
            await drone.action.land()
            await first(drone.telemetry.armed(), lambda armed: not armed)
            assert fleet.vehicle(1).counters().handler_errors == 0

    run(body())


def test_px4_mission_plan_upload_download_fly_and_return() -> None:
    params = {"RTL_RETURN_ALT": 12.0, "RTL_DESCEND_ALT": 6.0}

    async def body():
        with SitlFleet(
            count=1, autopilot=Autopilot.PX4, base_port=0, speedup=3.0, params=params
        ) as fleet:
            drone = await connected(fleet)
            plan = MissionPlan([plan_item(20.0, 0.0, 8.0), plan_item(20.0, 15.0, 8.0)])
            await drone.mission.set_return_to_launch_after_mission(True)
            await drone.mission.upload_mission(plan)
            back = await drone.mission.download_mission()
            assert len(back.mission_items) == 2
            assert back.mission_items[1].latitude_deg == pytest.approx(
                plan.mission_items[1].latitude_deg, abs=1e-7
            )
            await first(drone.telemetry.health(), lambda h: h.is_armable)
            await drone.action.arm()
            await drone.mission.start_mission()
            await first(drone.mission.mission_progress(), lambda p: p.current == p.total == 2, 90)
            assert await drone.mission.is_mission_finished()
            await first(drone.telemetry.in_air(), lambda flying: not flying, 90)
            snap = fleet.vehicle(1).snapshot()
            assert math.hypot(*snap.state.position_ned[:2]) < 1.0  # RTL brought it home
            await drone.mission.clear_mission()
            assert fleet.vehicle(1).inspect(lambda v: v.mission_items()) == []

    run(body())


def test_px4_mission_raw_and_geofence_upload() -> None:
    async def body():
        with SitlFleet(count=1, autopilot=Autopilot.PX4, base_port=0, speedup=2.0) as fleet:
            drone = await connected(fleet)
            items = [
                raw_item(0, 16, 10.0, 0.0, 5.0),
                raw_item(1, 16, 10.0, 10.0, 5.0),
                raw_item(2, 20, 0, 0, 0),
            ]
            await drone.mission_raw.upload_mission(items)
            back = await drone.mission_raw.download_mission()
            assert [(i.seq, i.command, i.x, i.y) for i in back] == [
                (i.seq, i.command, i.x, i.y) for i in items
            ]
            corners = [Point(*at(n, e)) for n, e in ((50, 50), (50, -50), (-50, -50), (-50, 50))]
            fence = GeofenceData([Polygon(corners, FenceType.INCLUSION)],
                                 [Circle(Point(*at(20, 20)), 5.0, FenceType.EXCLUSION)])  # fmt: skip
            await drone.geofence.upload_geofence(fence)
            stored = fleet.vehicle(1).inspect(lambda v: v.mission_items(1))
            assert [i.command for i in stored] == [5001] * 4 + [5004]
            await drone.geofence.clear_geofence()
            assert fleet.vehicle(1).inspect(lambda v: v.mission_items(1)) == []

    run(body())


def test_px4_goto_and_orbit() -> None:
    async def body():
        with SitlFleet(count=1, autopilot=Autopilot.PX4, base_port=0, speedup=2.0) as fleet:
            drone = await connected(fleet)
            home = await first(drone.telemetry.home())  # streamed by PX4 at 0.5 Hz
            await take_off(drone)
            lat, lon = at(25.0, -10.0)
            await drone.action.goto_location(lat, lon, home.absolute_altitude_m + 6.0, 0.0)
            await first(drone.telemetry.position_velocity_ned(),
                        lambda p: math.hypot(p.position.north_m - 25, p.position.east_m + 10) < 0.5)  # fmt: skip
            lat, lon = at(25.0, -4.0)
            await drone.action.do_orbit(
                4.0, 1.5, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER, lat, lon, NAN
            )
            await asyncio.sleep(8.0)
            snap = fleet.vehicle(1).snapshot()
            assert snap.mode == "ORBIT"
            radius = math.hypot(snap.state.position_ned[0] - 25.0, snap.state.position_ned[1] + 4.0)
            assert radius == pytest.approx(4.0, abs=0.5)
            await drone.action.return_to_launch()
            await first(drone.telemetry.in_air(), lambda flying: not flying, 120)

    run(body())


# ---------------------------------------------------------------------- ArduPilot


def test_ardupilot_mission_raw_with_home_at_zero_flies_in_auto() -> None:
    async def body():
        with SitlFleet(count=1, base_port=0, speedup=3.0, params={"WPNAV_SPEED": 500}) as fleet:
            drone = await connected(fleet)
            items = [raw_item(0, 16, 0, 0, 0, frame=0), raw_item(1, 22, 0, 0, 5.0),
                     raw_item(2, 16, 15.0, 0.0, 5.0), raw_item(3, 21, 15.0, 0.0, 0.0)]  # fmt: skip
            await drone.mission_raw.upload_mission(items)
            back = await drone.mission_raw.download_mission()
            assert [i.command for i in back] == [16, 22, 16, 21]
            assert back[0].x == round(HOME.latitude_deg * 1e7)  # item 0 is home
            await first(drone.telemetry.health(), lambda h: h.is_armable)
            await drone.action.arm()
            await drone.mission_raw.start_mission()
            await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.MISSION)
            await first(drone.telemetry.in_air(), lambda flying: flying)
            await first(drone.telemetry.armed(), lambda armed: not armed, 90)  # landed: disarmed
            north = fleet.vehicle(1).snapshot().state.position_ned[0]
            assert north == pytest.approx(15.0, abs=1.0)

    run(body())


def test_ardupilot_offboard_velocity_goto_and_rtl() -> None:
    async def body():
        with SitlFleet(count=1, base_port=0, speedup=2.0, params={"RTL_ALT": 500}) as fleet:
            drone = await connected(fleet)
            # ArduPilot sends HOME_POSITION when home is set (boot, arming: AP_AHRS::set_home),
            # not as a stream; MAVSDK asks once, so a later subscription sees the next one.
            home_task = asyncio.ensure_future(first(drone.telemetry.home(), timeout=30))
            await asyncio.sleep(0.5)
            await take_off(drone, 3.0)
            home = await home_task
            await drone.offboard.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0))
            await drone.offboard.start()
            await first(drone.telemetry.velocity_ned(), lambda v: abs(v.north_m_s - 1.0) < 0.05)
            await drone.offboard.stop()
            lat, lon = at(-10.0, 10.0)
            await drone.action.goto_location(lat, lon, home.absolute_altitude_m + 4.0, 0.0)
            await first(drone.telemetry.position_velocity_ned(),
                        lambda p: math.hypot(p.position.north_m + 10, p.position.east_m - 10) < 0.5)  # fmt: skip
            await drone.action.return_to_launch()
            await first(drone.telemetry.armed(), lambda armed: not armed, 90)
            assert math.hypot(*fleet.vehicle(1).snapshot().state.position_ned[:2]) < 1.0

    run(body())


# ---------------------------------------------------------------------- rover


def test_rover_mission_raw_drives_in_auto() -> None:
    async def body():
        with SitlFleet(
            count=1, base_port=0, vehicle="rover", speedup=3.0, params={"WP_RADIUS": 0.2}
        ) as fleet:
            drone = await connected(fleet)
            items = [
                raw_item(0, 16, 0, 0, 0, frame=0),
                raw_item(1, 16, 1.5, 0.0),
                raw_item(2, 16, 1.5, 1.5),
            ]
            await drone.mission_raw.upload_mission(items)
            await drone.action.arm()
            await drone.mission_raw.start_mission()
            await first(drone.mission_raw.mission_progress(), lambda p: p.current == p.total, 90)
            snap = fleet.vehicle(1).snapshot()
            assert math.hypot(snap.state.north - 1.5, snap.state.east - 1.5) < 0.25

    run(body())


def test_rover_is_seen_as_a_rover_in_its_modes() -> None:
    async def body():
        with SitlFleet(count=1, base_port=0, vehicle="rover") as fleet:
            drone = await connected(fleet)
            await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.MANUAL)
            await drone.action.hold()
            await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.HOLD)

    run(body())
