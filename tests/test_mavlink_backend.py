"""The MAVLink backend over real loopback UDP against hetcov's vehicle emulator."""

import json
import threading
import time

import numpy as np
import pytest
from pymavlink import mavutil

from controllers.config import draw_priors
from controllers.tracker import CoverageTracker
from robotarium_shim.app.experiment import run_experiment
from robotarium_shim.app.scenario_io import load_scenario
from robotarium_shim.backends.mavlink import MavlinkBackend, VehicleSpec, VehicleURL
from robotarium_shim.backends.mavlink_link import LinkOptions, MavlinkError
from robotarium_shim.backends.sitl_launcher import EmulatorProcesses
from tests.paper_acceptance import assert_paper_acceptance
from vehicles.flight_modes import Autopilot
from vehicles.sitl import SitlFleet, SitlOptions

# lost_after must exceed the 1 s heartbeat period with room for jitter: at 1.0 a healthy
# vehicle whose heartbeat came 10 ms late was declared lost (about 1 run in 4).
FAST = LinkOptions(heartbeat_timeout=5.0, lost_after=1.5, takeoff_altitude=1.0)


def read_tlog(path):
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = []
    while (msg := log.recv_match()) is not None:
        out.append((msg.get_srcSystem(), msg.get_type()))
    return out


@pytest.mark.slow  # real-time or heavy: moved to the slow tier to keep the fast one short
@pytest.mark.parametrize("autopilot", [Autopilot.ARDUPILOT, Autopilot.PX4])
def test_three_vehicles_take_off_track_velocity_and_land(tmp_path, autopilot):
    with SitlFleet(SitlOptions(count=3, autopilot=autopilot, base_port=0)) as fleet:
        origins = [(-0.5, 0.2), (0.0, -0.3), (0.6, 0.4)]
        specs = [VehicleSpec(fleet.endpoint(s), origins[s - 1], s, f"robot{s}") for s in (1, 2, 3)]
        backend = MavlinkBackend(specs, log_dir=tmp_path, options=FAST)
        try:
            assert backend.autopilots() == (autopilot.value,) * 3
            assert backend.kinds() == ("holonomic",) * 3
            for s in (1, 2, 3):
                snap = fleet.vehicle(s).snapshot()
                assert snap.armed and -snap.state.position_ned[2] > 0.85  # airborne at ~1 m
            start = backend.poses()
            np.testing.assert_allclose(
                start[:2].T, origins, atol=0.05
            )  # arena frame = origin + (east, north)
            np.testing.assert_allclose(
                start[2], np.pi / 2, atol=0.05
            )  # yaw 0 (north) = heading pi/2
            command = np.array([[0.2, 0.0, -0.15], [0.0, 0.2, 0.1]])  # arena (vx east, vy north)

            def fly(steps):
                for _ in range(steps):
                    backend.poses()  # the front end's call order: poses, command, advance
                    backend.command(command)
                    backend.advance()
                return backend.poses()[:2], time.monotonic()

            fly(40)  # past the 0.35 s velocity lag
            (p0, t0), (p1, t1) = fly(1), fly(60)
            velocity = (p1 - p0) / (t1 - t0)
            np.testing.assert_allclose(velocity, command, atol=0.03)
            assert backend.lost() == ()
        finally:
            backend.close()
        for s in (1, 2, 3):
            assert (
                fleet.vehicle(s).snapshot().landed_state
                == mavutil.mavlink.MAV_LANDED_STATE_ON_GROUND
            )
    msgs = read_tlog(tmp_path / "mavlink-robot2.tlog")
    assert (255, "SET_POSITION_TARGET_LOCAL_NED") in msgs and (255, "COMMAND_LONG") in msgs  # out
    assert (2, "HEARTBEAT") in msgs and (2, "LOCAL_POSITION_NED") in msgs  # in


@pytest.mark.parametrize("autopilot", [Autopilot.ARDUPILOT, Autopilot.PX4])
def test_the_tlog_goes_on_until_the_vehicle_reports_disarmed(tmp_path, autopilot):
    """PX4 disarms COM_DISARM_LAND (2 s) after touchdown: the log must not stop at touchdown."""
    with SitlFleet(SitlOptions(count=1, autopilot=autopilot, base_port=0, speedup=4.0)) as fleet:
        spec = VehicleSpec(fleet.endpoint(1), (0.0, 0.0), 1, "solo")
        MavlinkBackend([spec], log_dir=tmp_path, options=FAST).close()
        assert not fleet.vehicle(1).snapshot().armed
    log = mavutil.mavlink_connection(str(tmp_path / "mavlink-solo.tlog"), dialect="ardupilotmega")
    heartbeats, texts = [], []
    while (msg := log.recv_match()) is not None:
        if msg.get_srcSystem() == 1 and msg.get_type() == "HEARTBEAT":
            heartbeats.append(bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED))
        elif msg.get_type() == "STATUSTEXT":
            texts.append(msg.text)
    assert True in heartbeats and heartbeats[-1] is False  # flown, and logged disarmed
    disarm = "Disarmed by landing" if autopilot is Autopilot.PX4 else "Disarming motors"
    assert disarm in texts


def message_id(datagram: bytes) -> int | None:
    """Message id of a MAVLink 2 or 1 frame (None for anything else)."""
    if len(datagram) >= 10 and datagram[0] == 0xFD:
        return int.from_bytes(datagram[7:10], "little")
    if len(datagram) >= 6 and datagram[0] == 0xFE:
        return datagram[5]
    return None


def record_arrivals(vehicle, wanted: int) -> list[float]:
    """Wall-clock times at which the emulated ``vehicle`` receives messages with id ``wanted``."""
    arrivals: list[float] = []

    def tap(mav) -> None:
        receive_links = mav.receive_links

        def recording(datagram, now, link):
            if message_id(datagram) == wanted:
                arrivals.append(time.monotonic())
            return receive_links(datagram, now, link)

        mav.receive_links = recording

    vehicle.inspect(tap)
    return arrivals


def test_setpoints_arrive_at_the_documented_rate_next_to_a_busy_control_loop(tmp_path):
    """LinkOptions.setpoint_rate (20 Hz) as the vehicle receives it while another thread keeps
    the interpreter busy, as the controller does during a run (a sleep(period) after the work
    gave 18.4-18.7 Hz here; no load at all hides it: 19.9 Hz)."""
    setpoint = mavutil.mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED
    stop = threading.Event()

    def control_loop() -> None:  # pure Python: holds the GIL between switch intervals
        x = 0
        while not stop.is_set():
            for i in range(1000):
                x += i * i

    with SitlFleet(SitlOptions(count=1, base_port=0, speedup=4.0)) as fleet:
        arrivals = record_arrivals(fleet.vehicle(1), setpoint)
        backend = MavlinkBackend(
            [VehicleSpec(fleet.endpoint(1), (0.0, 0.0), 1)], log_dir=tmp_path, options=FAST
        )
        busy = threading.Thread(target=control_loop, daemon=True)
        try:
            busy.start()
            time.sleep(0.3)
            first = len(arrivals)
            time.sleep(2.0)
            window = np.array(arrivals[first:])
        finally:
            stop.set()
            busy.join()
            backend.close()
    rate = (len(window) - 1) / (window[-1] - window[0])
    assert rate == pytest.approx(FAST.setpoint_rate, rel=0.05)
    assert np.diff(window).max() < 0.1


@pytest.mark.slow  # real-time or heavy: moved to the slow tier to keep the fast one short
def test_a_lost_vehicle_is_reported_frozen_and_the_others_continue(tmp_path):
    with SitlFleet(SitlOptions(count=3, base_port=0)) as fleet:
        specs = [VehicleSpec(fleet.endpoint(s), (0.5 * s, 0.0), s) for s in (1, 2, 3)]
        backend = MavlinkBackend(specs, log_dir=tmp_path, options=FAST)
        try:
            fleet.kill(2)
            before = backend.poses()
            for _ in range(60):
                backend.poses()
                backend.command(np.array([[0.0, 0.2, 0.0], [0.2, 0.2, 0.2]]))
                backend.advance()
            assert backend.lost() == (1,)
            after = backend.poses()
            np.testing.assert_allclose(
                after[:, 1], before[:, 1], atol=0.02
            )  # held where it was last seen
            assert (
                after[1, 0] - before[1, 0] > 0.2 and after[1, 2] - before[1, 2] > 0.2
            )  # others fly on
        finally:
            backend.close()
        assert (
            fleet.vehicle(1).snapshot().landed_state == mavutil.mavlink.MAV_LANDED_STATE_ON_GROUND
        )


def test_no_vehicle_on_the_url_is_a_clear_error(tmp_path):
    with pytest.raises(MavlinkError, match="timed out after 1 s waiting for a HEARTBEAT"):
        MavlinkBackend([VehicleSpec("udpout:127.0.0.1:9", (0, 0))], log_dir=tmp_path,
                       options=LinkOptions(heartbeat_timeout=1.0))  # fmt: skip


def test_vehicle_url_with_origin():
    assert VehicleURL.parse("udpout:127.0.0.1:14540") == VehicleURL("udpout:127.0.0.1:14540")
    assert VehicleURL.parse("tcp:10.0.0.2:5760@0.5,-0.25") == VehicleURL(
        "tcp:10.0.0.2:5760", (0.5, -0.25)
    )
    with pytest.raises(ValueError, match="URL@X,Y"):
        VehicleURL.parse("udpout:x:1@north")


def test_inactive_robots_are_still_obstacles_and_out_of_the_coverage():
    scenario = draw_priors(load_scenario("paper"), np.random.default_rng(0))
    ctl = CoverageTracker.from_scenario(scenario)
    poses = np.array([r.initial_pose for r in scenario.robots])
    out = ctl.step(poses, [], inactive=[4])
    np.testing.assert_array_equal(out.commands[4], 0.0)
    assert out.coverage.masses[4] == 0.0 and out.coverage.masses[:4].sum() > 0
    assert all(4 not in pair for pair in out.coverage.neighbors)


@pytest.mark.slow
def test_ctrl_c_lands_every_vehicle_and_keeps_the_log(tmp_path, monkeypatch):
    with SitlFleet(SitlOptions(count=3, base_port=0)) as fleet:
        urls = [VehicleURL(fleet.endpoint(s)) for s in (1, 2, 3)]
        real_step = CoverageTracker.step
        calls = {"n": 0}

        def step(self, *a, **k):
            calls["n"] += 1
            if calls["n"] == 40:
                raise KeyboardInterrupt
            return real_step(self, *a, **k)

        monkeypatch.setattr(CoverageTracker, "step", step)
        m = run_experiment(load_scenario("paper"), tmp_path, steps=200, backend="mixed",
                           backend_options={"vehicles": urls, "link_options": FAST},
                           progress=False).metrics  # fmt: skip
        assert m["completed"] is False and "interrupted" in m["error"] and m["steps"] == 39
        for s in (1, 2, 3):
            assert (
                fleet.vehicle(s).snapshot().landed_state
                == mavutil.mavlink.MAV_LANDED_STATE_ON_GROUND
            )
    assert json.loads((tmp_path / "metrics.json").read_text())["steps"] == 39
    assert {p.name for p in tmp_path.glob("*.tlog")} == {
        "mavlink-robot3.tlog",
        "mavlink-robot4.tlog",
        "mavlink-robot5.tlog",
    }


@pytest.mark.slow
def test_killing_one_emulator_mid_run_the_run_continues(tmp_path):
    with EmulatorProcesses(3) as emulators:
        urls = [VehicleURL(emulators.url(k)) for k in (1, 2, 3)]
        killer = threading.Timer(12.0, emulators.kill, args=(2,))  # robot 4, after take-off
        killer.start()
        try:
            t0 = time.monotonic()
            m = run_experiment(load_scenario("paper"), tmp_path, steps=600, backend="mixed",
                               backend_options={"vehicles": urls}, progress=False).metrics  # fmt: skip
        finally:
            killer.cancel()
    assert time.monotonic() - t0 > 12.0
    assert m["completed"] is True and m["steps"] == 600
    assert m["lost_robots"] == [3]  # robot 4 (index 3)
    assert m["collisions"] == 0 and m["min_pairwise_distance"] >= 0.58
    for name in (
        "metrics.json",
        "trajectory.npz",
        "cost.png",
        "estimation_error.png",
        "snapshots.png",
    ):
        assert (tmp_path / name).exists()


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_mixed_team_meets_the_paper_acceptance(tmp_path, seed):
    """`hetcov run --backend mixed --steps 1000`: robots 3-5 flown through MAVLink (the
    paper-tuned scenario, which keeps issue 2's lines run by run)."""
    m = run_experiment(
        load_scenario("paper-tuned"), tmp_path, steps=1000, seed=seed, backend="mixed",
        progress=False,
    ).metrics  # fmt: skip
    assert_paper_acceptance(m)
    assert m["lost_robots"] == []
    assert len(list(tmp_path.glob("mavlink-robot*.tlog"))) == 3


@pytest.mark.slow  # real-time or heavy: moved to the slow tier to keep the fast one short
def test_a_robotarium_script_drives_a_mixed_team_by_name(tmp_path):
    """Robotarium(backend="mixed"): unicycle commands fly the quadrotor along a virtual heading."""
    from robotarium_shim.rps.robotarium import Robotarium

    with SitlFleet(SitlOptions(count=1, base_port=0)) as fleet:
        x0 = np.array([[-1.0, 0.5], [0.0, 0.0], [0.0, np.pi / 2]])
        r = Robotarium(number_of_robots=2, show_figure=False, sim_in_real_time=False, initial_conditions=x0,
                       backend="mixed", backend_options={"aerial": [1], "vehicles": [fleet.endpoint(1)],
                                                         "log_dir": str(tmp_path)})  # fmt: skip
        try:
            for _ in range(60):
                r.get_poses()
                r.set_velocities(np.arange(2), np.array([[0.1, 0.15], [0.0, 0.0]]))
                r.step()
            x = r.get_poses()
            assert x[0, 0] == pytest.approx(-1.0 + 60 * 0.033 * 0.1, abs=1e-9)  # the simulated one
            assert (
                x[1, 1] > 0.15 and abs(x[0, 1] - 0.5) < 0.03
            )  # the flown one moves north (heading pi/2)
            assert r.backend.kinds() == ("unicycle", "unicycle")
        finally:
            r.backend.close()
        assert (
            fleet.vehicle(1).snapshot().landed_state == mavutil.mavlink.MAV_LANDED_STATE_ON_GROUND
        )
