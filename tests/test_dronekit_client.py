"""dronekit (PyPI ``dronekit2``, the maintained fork for Python 3.10+) drives the ArduPilot
emulator over UDP: wait_ready, is_armable (EKF_STATUS_REPORT), the home from the mission's
item 0, GUIDED takeoff, simple_goto (MISSION_ITEM with current = 2), RTL; and a rover."""

from __future__ import annotations

import math

import pytest

dronekit = pytest.importorskip("dronekit")

from dronekit import LocationGlobalRelative, VehicleMode  # noqa: E402

from tests.test_rover_udp import wait_for as until  # noqa: E402
from vehicles.sitl import SitlFleet  # noqa: E402

pytestmark = pytest.mark.slow


def test_dronekit_flies_a_copter_guided_goto_and_rtl() -> None:
    with SitlFleet(count=1, base_port=0, speedup=2.0, params={"RTL_ALT": 500}) as fleet:
        vehicle = dronekit.connect(
            f"udpout:127.0.0.1:{fleet.ports[1]}", wait_ready=True, timeout=30
        )
        try:
            assert vehicle.is_armable and vehicle.ekf_ok and vehicle.gps_0.fix_type == 3
            assert vehicle.mode.name == "STABILIZE"
            until(lambda: vehicle.version.major is not None, "AUTOPILOT_VERSION", 10)
            assert str(vehicle.version) == "APM:Copter-4.5.7"
            vehicle.commands.download()
            vehicle.commands.wait_ready(timeout=20)
            home = fleet.vehicle(1).config.home
            # MISSION_ITEM carries float32 degrees: about 4e-6 deg of resolution here
            assert vehicle.home_location.lat == pytest.approx(home.latitude_deg, abs=1e-5)
            vehicle.mode = VehicleMode("GUIDED")
            vehicle.armed = True
            until(lambda: vehicle.armed, "armed")
            vehicle.simple_takeoff(4)
            until(lambda: vehicle.location.global_relative_frame.alt > 3.8, "the climb")
            lat, lon, _ = home.to_geodetic(15.0, -10.0, 0.0)
            vehicle.simple_goto(LocationGlobalRelative(lat, lon, 4))

            def arrived() -> bool:
                p = fleet.vehicle(1).snapshot().state.position_ned
                return math.hypot(p[0] - 15.0, p[1] + 10.0) < 0.5

            until(arrived, "the goto")
            vehicle.mode = VehicleMode("RTL")
            until(lambda: not vehicle.armed, "the RTL's landing", 90)
            assert math.hypot(*fleet.vehicle(1).snapshot().state.position_ned[:2]) < 1.0
        finally:
            vehicle.close()


def test_dronekit_drives_a_rover_to_a_goto() -> None:
    with SitlFleet(
        count=1, base_port=0, vehicle="rover", speedup=3.0, params={"WP_RADIUS": 0.2}
    ) as fleet:
        vehicle = dronekit.connect(
            f"udpout:127.0.0.1:{fleet.ports[1]}", wait_ready=True, timeout=30
        )
        try:
            assert vehicle.is_armable and vehicle.mode.name == "MANUAL"
            vehicle.mode = VehicleMode("GUIDED")
            vehicle.armed = True
            until(lambda: vehicle.armed, "armed")
            lat, lon, _ = fleet.vehicle(1).config.home.to_geodetic(1.0, 1.0, 0.0)
            vehicle.simple_goto(LocationGlobalRelative(lat, lon, 0))

            def arrived() -> bool:
                s = fleet.vehicle(1).snapshot().state
                return math.hypot(s.north - 1.0, s.east - 1.0) <= 0.2 and s.speed == 0.0

            until(arrived, "the rover at its destination", 90)
        finally:
            vehicle.close()
