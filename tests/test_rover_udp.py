"""The rover emulator over real loopback UDP: pymavlink driving it as ArduPilot documents
GUIDED control for Rover, the fuzz harness, the CLI, and the MAVLink backend
driving rovers next to copters (the acceptance runs of the paper scenario are slow)."""

from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
import pytest

from robotarium_shim.app.experiment import run_experiment
from robotarium_shim.app.scenario_io import load_scenario
from robotarium_shim.backends.mavlink import MavlinkBackend, VehicleSpec, VehicleURL
from robotarium_shim.backends.mavlink_link import LinkOptions
from robotarium_shim.backends.sitl_launcher import EmulatorProcesses
from tests.mavlink_fuzz import MessageFuzzer
from tests.mavlink_gcs_client import GcsClient, mavlink
from tests.paper_acceptance import assert_team_at_work
from tests.test_sitl_udp import send_paced
from vehicles.rover import RoverParams
from vehicles.sitl import SitlFleet, SitlOptions
from vehicles.sitl import main as sitl_main

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
GUIDED, HOLD = 15, 4
SPEED_AND_TURN_RATE = 0b0101_1110_0111  # 0x05E7: use vx, vy and yaw rate; ignore the rest


def rover_fleet(**options) -> SitlFleet:
    return SitlFleet(SitlOptions(count=1, base_port=0, vehicle="rover", **options))


@pytest.fixture
def client():
    opened: list[GcsClient] = []

    def connect(port: int) -> GcsClient:
        gcs = GcsClient(port, 1)
        opened.append(gcs)
        gcs.connect()
        return gcs

    yield connect
    for gcs in opened:
        gcs.close()


def test_pymavlink_drives_speed_and_turn_rate_and_the_rover_stops_after_guid_timeout(client):
    """As ArduPilot's "Rover Commands in Guided Mode" describes it: GUIDED, arm, then
    SET_POSITION_TARGET_LOCAL_NED with the velocity-and-yaw-rate type mask at 10 Hz."""
    timeout = 1.0
    with rover_fleet(params={"GUID_TIMEOUT": timeout}) as fleet:
        gcs = client(fleet.ports[1])
        assert gcs.last["HEARTBEAT"].type == mavlink.MAV_TYPE_GROUND_ROVER
        assert gcs.set_mode_ardupilot(GUIDED).result == ACCEPTED
        assert gcs.arm().result == ACCEPTED
        speed, rate = 0.15, 0.8
        samples = []
        end = time.monotonic() + 2.5
        while time.monotonic() < end:
            gcs.conn.mav.set_position_target_local_ned_send(
                0, 1, 1, mavlink.MAV_FRAME_BODY_NED, SPEED_AND_TURN_RATE,
                0, 0, 0, speed, 0, 0, 0, 0, 0, 0, rate,
            )  # fmt: skip
            for m in gcs.pump(0.1):
                if m.get_type() == "LOCAL_POSITION_NED":
                    samples.append((m.time_boot_ms, m.x, m.y, math.hypot(m.vx, m.vy)))
                elif m.get_type() == "ATTITUDE":
                    samples.append((m.time_boot_ms, None, m.yaw, m.yawspeed))
        steady = [s for s in samples if s[0] > samples[0][0] + 1000]  # after 1 s
        speeds = [s[3] for s in steady if s[1] is not None]
        rates = [s[3] for s in steady if s[1] is None]
        assert np.mean(speeds) == pytest.approx(speed, rel=0.05)
        assert np.mean(rates) == pytest.approx(rate, rel=0.05)
        # the positions themselves: the arc walked in the last second at the speed
        track = [(t, x, y) for t, x, y, _ in steady if x is not None]
        walked = sum(math.dist(a[1:], b[1:]) for a, b in zip(track, track[1:], strict=False))
        assert walked / ((track[-1][0] - track[0][0]) / 1000) == pytest.approx(speed, rel=0.05)
        # setpoints stop: the rover stands still again
        # (GUID_TIMEOUT itself is checked on simulated time in tests/test_rover.py)
        gcs.wait("LOCAL_POSITION_NED", timeout + 5.0, lambda m: math.hypot(m.vx, m.vy) < 1e-6)
        assert any("stopping" in text for text in gcs.texts)
        snap = fleet.vehicle(1).snapshot()
        assert snap.mode == "GUIDED" and snap.armed


def test_fuzz_the_rover_then_heartbeat_and_arm(client):
    """The copter emulator's robustness bar: 10,000 hostile datagrams and 10,000 random
    well-framed messages of the handled types, then a HEARTBEAT and an accepted arm."""
    rng = np.random.default_rng(20261217)
    with rover_fleet() as fleet:
        vehicle = fleet.vehicle(1)
        gcs = client(fleet.ports[1])
        # SETUP_SIGNING with a random key would lock this unsigned client out (as on
        # ArduPilot): the signing fuzz test covers it.
        kinds = vehicle.inspect(lambda v: v.handled_message_types) - {"SETUP_SIGNING"}
        commands = vehicle.inspect(lambda v: v.handled_commands)
        names = vehicle.inspect(lambda v: v.config.make_param_table().names)
        fuzzer = MessageFuzzer(rng, kinds, commands, names)
        datagrams = [fuzzer.garbage() for _ in range(10_000)]
        datagrams += [fuzzer.frame() for _ in range(10_000)]
        before = vehicle.counters()
        send_paced(gcs, vehicle, [datagrams[k] for k in rng.permutation(len(datagrams))])
        after = vehicle.counters()
        assert after.datagrams - before.datagrams == 20_000
        assert after.messages - before.messages >= 10_000
        assert after.handler_errors == 0 and vehicle.running
        assert vehicle.step_errors == 0 and vehicle.receive_errors == 0
        gcs.pump(0.0)
        assert gcs.wait("HEARTBEAT", 1.5).type == mavlink.MAV_TYPE_GROUND_ROVER
        assert gcs.set_mode_ardupilot(GUIDED).result == ACCEPTED
        assert gcs.arm().result == ACCEPTED


def test_cli_starts_a_rover_and_refuses_a_px4_rover(capsys):
    assert sitl_main(["--vehicle", "rover", "--autopilot", "px4"]) == 2
    assert "ArduPilot flavour only" in capsys.readouterr().err
    assert sitl_main(["--vehicle", "rover", "--base-length", "-1"]) == 2
    assert "base_length" in capsys.readouterr().err
    assert sitl_main(["--vehicle", "rover", "--base-port", "0", "--duration", "0.3"]) == 0
    ready = json.loads(capsys.readouterr().out.splitlines()[0])
    assert ready["vehicle"] == "rover" and ready["event"] == "ready"


def test_the_backend_drives_a_rover_with_v_and_w_and_parks_it(tmp_path):
    params = RoverParams(max_wheel_accel=1000.0)
    with rover_fleet(rover=params, initial_yaw=math.pi / 2) as fleet:  # heading east
        spec = VehicleSpec(fleet.endpoint(1), (0.5, -0.25), 1, "robot1")
        backend = MavlinkBackend([spec], log_dir=tmp_path, options=LinkOptions(lost_after=1.5))
        try:
            assert backend.kinds() == ("unicycle",)
            start = backend.poses()[:, 0]
            np.testing.assert_allclose(start, [0.5, -0.25, 0.0], atol=1e-6)
            v, w = 0.1, 0.5
            steps = 45
            for _ in range(steps):
                backend.poses()  # the front end's call order: poses, command, advance
                backend.command(np.array([[v], [w]]))
                backend.advance()
            pose = backend.poses()[:, 0]
            # a left turn (counter-clockwise) on a circle of radius v / w about (0.5, -0.05)
            assert math.dist(pose[:2], (0.5, -0.25 + v / w)) == pytest.approx(v / w, abs=0.01)
            assert 0.5 * steps * 0.033 * w < pose[2] < 1.5 * steps * 0.033 * w
            assert fleet.vehicle(1).snapshot().mode == "GUIDED"
        finally:
            backend.close()
        snap = fleet.vehicle(1).snapshot()
        assert snap.mode == "HOLD" and not snap.armed  # parked
    assert (tmp_path / "mavlink-robot1.tlog").stat().st_size > 0


def wait_for(predicate, what: str, timeout: float = 5.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_paper_scenario_on_two_rovers_and_three_copters(tmp_path, seed):
    """`hetcov run --backend mavlink --steps 1000 --seed S`: the emulators started by the
    command, ground robots 1-2 as rovers, aerial robots 3-5 as copters (about 45 s each;
    seeds 0-3 measured in the README)."""
    m = run_experiment(load_scenario("paper"), tmp_path, steps=1000, seed=seed,
                       backend="mavlink", progress=False).metrics  # fmt: skip
    assert_team_at_work(m)
    assert m["lost_robots"] == []
    assert sorted(p.name for p in tmp_path.glob("*.tlog")) == [
        f"mavlink-robot{k}.tlog" for k in range(1, 6)
    ]


@pytest.mark.slow
def test_a_rover_killed_mid_run_is_a_frozen_obstacle_and_reported(tmp_path):
    scenario = load_scenario("paper")
    headings = [r.initial_pose[2] for r in scenario.robots]
    kinds = ["rover", "rover", "copter", "copter", "copter"]
    with EmulatorProcesses(5, kinds=kinds, headings=headings) as emulators:
        urls = [VehicleURL(emulators.url(k)) for k in range(1, 6)]
        killer = threading.Timer(10.0, emulators.kill, args=(2,))  # robot 2, a rover
        killer.start()
        try:
            m = run_experiment(scenario, tmp_path, steps=450, backend="mavlink",
                               backend_options={"vehicles": urls}, progress=False).metrics  # fmt: skip
        finally:
            killer.cancel()
    assert m["completed"] is True and m["steps"] == 450
    assert m["lost_robots"] == [1]
    assert m["collisions"] == 0 and m["min_pairwise_distance"] >= 0.58
    trajectory = np.load(tmp_path / "trajectory.npz")
    held = trajectory["poses"][-50:, 1]  # robot 2's last poses: where it was last seen
    assert np.ptp(held, axis=0).max() == 0.0
    assert (trajectory["commands"][-50:, 1] == 0.0).all()


def test_a_command_computed_from_stale_poses_is_not_driven(tmp_path):
    """A control step that took longer than LinkOptions.command_stale_after: the rover holds."""
    options = LinkOptions(lost_after=1.5, command_stale_after=0.2)
    with rover_fleet(rover=RoverParams(max_wheel_accel=1000.0)) as fleet:
        spec = VehicleSpec(fleet.endpoint(1), (0.0, 0.0), 1, "robot1")
        backend = MavlinkBackend([spec], log_dir=tmp_path, options=options)
        try:
            backend.poses()
            backend.command(np.array([[0.1], [0.0]]))
            backend.advance()
            wait_for(lambda: fleet.vehicle(1).snapshot().state.speed > 0.09, "the rover driving")
            backend.poses()
            time.sleep(0.3)  # a slow control step; meanwhile the stream stops the rover
            wait_for(lambda: fleet.vehicle(1).snapshot().state.speed == 0.0, "the rover stopped")
            backend.command(np.array([[0.1], [0.0]]))  # computed from the poses 0.3 s ago
            time.sleep(0.15)  # within command_stale_after of the command: it would drive it
            assert fleet.vehicle(1).snapshot().state.speed == 0.0
            backend.advance()
        finally:
            backend.close()
