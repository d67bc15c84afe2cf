"""The MAVLink backend over real loopback UDP against hetcov's vehicle emulator."""

import json
import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil

from controllers.config import draw_priors
from controllers.tracker import CoverageTracker
from robotarium_shim.app.experiment import run_experiment
from robotarium_shim.app.scenario_io import load_scenario
from robotarium_shim.backends.mavlink import MavlinkBackend, VehicleSpec, VehicleURL
from robotarium_shim.backends.mavlink_link import LinkOptions, MavlinkError, StreamSchedule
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
                # The vehicles' own (simulated) time: a velocity per wall second would
                # measure how busy the machine is.
                return fleet.vehicle(2).snapshot().time_s

            fly(40)  # past the 0.35 s velocity lag
            t0 = fly(0)
            p0 = np.array([fleet.vehicle(s).snapshot().state.position_ned[:2] for s in (1, 2, 3)])
            t1 = fly(60)
            p1 = np.array([fleet.vehicle(s).snapshot().state.position_ned[:2] for s in (1, 2, 3)])
            velocity = ((p1 - p0) / (t1 - t0))[
                :, ::-1
            ].T  # NED (north, east) -> arena (east, north)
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


def run_schedule(rate: float, wake_late, duration: float) -> tuple[list[float], list[float]]:
    """Drive a StreamSchedule with a fake clock: the thread sleeps as it asks, then wakes
    ``wake_late(n)`` seconds late (a busy control loop holding the interpreter), and the
    sends take 2 ms.  Returns the times of the setpoints and heartbeats sent."""
    clock = 100.0
    schedule = StreamSchedule(rate, clock)
    setpoints, heartbeats = [], []
    n = 0
    while clock < 100.0 + duration:
        clock += schedule.wait(clock) + wake_late(n)
        n += 1
        setpoint, heartbeat = schedule.due(clock)
        if setpoint:
            setpoints.append(clock - 100.0)
        if heartbeat:
            heartbeats.append(clock - 100.0)
        clock += 0.002
    return setpoints, heartbeats


@settings(max_examples=40, deadline=None)
@given(
    lateness=st.lists(st.floats(0.0, 0.85), min_size=1, max_size=50),
    rate=st.sampled_from([10.0, 20.0, 50.0]),
)
def test_setpoints_keep_their_rate_next_to_a_busy_control_loop(lateness, rate) -> None:
    """LinkOptions.setpoint_rate as scheduled while every wake-up comes late by up to 85 % of
    a period (``lateness``: fractions of it): setpoint n goes out within the lateness of
    start + n / rate, so over 20 s the count is the rate's, nothing drifts and no period is
    lost (a sleep of one period after the work gave 18.7 Hz instead of 20 here)."""
    period = 1.0 / rate
    delays = [f * period for f in lateness]
    setpoints, heartbeats = run_schedule(rate, lambda n: delays[n % len(delays)], 20.0)
    late = max(delays) + 0.002
    assert len(setpoints) == pytest.approx(20.0 * rate, abs=1)
    for n, at in enumerate(setpoints):
        assert n * period - 1e-9 <= at <= n * period + late + 1e-9  # on the grid: no drift
    assert len(heartbeats) == pytest.approx(20.0, abs=1)


def test_a_stalled_stream_skips_the_missed_periods_instead_of_bursting() -> None:
    """Held up for 0.5 s (20 Hz: 10 periods), the stream resumes on its grid with one
    setpoint, not ten at once."""
    stall = {40: 0.5}
    setpoints, _ = run_schedule(20.0, lambda n: stall.get(n, 0.0), 5.0)
    gaps = np.diff(setpoints)
    assert max(gaps) == pytest.approx(0.55, abs=0.01)  # one gap, the stall
    assert min(gaps) == pytest.approx(0.05, abs=0.003)  # never two at once
    assert len(setpoints) == pytest.approx(5.0 * 20 - 10, abs=1)  # the stalled periods skipped
    assert all(abs(t / 0.05 - round(t / 0.05)) < 0.05 for t in setpoints)  # still on the grid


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
        real_plan = CoverageTracker.plan  # the first half of every step of the loop
        calls = {"n": 0}

        def plan(self, *a, **k):
            calls["n"] += 1
            if calls["n"] == 40:
                raise KeyboardInterrupt
            return real_plan(self, *a, **k)

        monkeypatch.setattr(CoverageTracker, "plan", plan)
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
        killed = threading.Event()

        def kill() -> None:
            emulators.kill(2)
            killed.set()

        killer = threading.Timer(12.0, kill)  # robot 4, after take-off
        killer.start()
        try:
            m = run_experiment(load_scenario("paper"), tmp_path, steps=600, backend="mixed",
                               backend_options={"vehicles": urls}, progress=False).metrics  # fmt: skip
            ended_after_the_kill = killed.is_set()
        finally:
            killer.cancel()
    assert ended_after_the_kill  # the vehicle died during the run, not after it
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


@pytest.mark.slow  # a flight of tens of simulated seconds
def test_a_mavlink_run_reports_its_progress_on_stderr(tmp_path, capfd) -> None:
    """Connecting, arming, taking off and landing each say so in a short stderr line (about
    20 s of silence before); without progress, nothing."""
    from robotarium_shim.backends.mavlink import flown_backend

    poses = np.array([[0.0], [0.0], [np.pi / 2]])
    with SitlFleet(SitlOptions(count=1, base_port=0, speedup=4.0)) as fleet:
        for progress in (True, False):
            backend = flown_backend(poses, 0.033, [0], [fleet.endpoint(1)], log_dir=tmp_path,
                                    link_options=FAST, unicycle_commands=False,
                                    progress=progress)  # fmt: skip
            started = capfd.readouterr().err
            backend.close()
            landed = capfd.readouterr().err
            if not progress:
                assert started == landed == ""
                continue
            lines = started.splitlines()
            assert all(line.startswith("hetcov: mavlink: ") for line in lines)
            assert "connecting to 1 vehicle" in lines[0] and "1 vehicle ready" in lines[-1]
            assert any("ArduPilot copter" in line for line in lines)
            assert any("arming and taking off to 1 m" in line for line in lines)
            assert any("airborne at" in line for line in lines)
            assert "landing" in landed and "landed and disarmed" in landed


@pytest.mark.slow  # a flight of tens of simulated seconds
def test_the_emulators_say_when_they_start_and_are_ready() -> None:
    lines: list[str] = []
    with EmulatorProcesses(1, report=lines.append):
        pass
    assert lines == ["starting 1 MAVLink emulator", "1 emulator ready"]


@pytest.mark.parametrize("progress", [True, False])
def test_run_experiment_hands_its_progress_flag_to_the_mavlink_backends(
    tmp_path, monkeypatch, progress
):
    """`hetcov run --quiet` (progress=False) silences the MAVLink start-up and landing lines."""
    import robotarium_shim.app.experiment as experiment

    seen = {}

    def fake_backend(name, poses, time_step, **options):
        seen.update(options)
        raise RuntimeError("stop here")

    monkeypatch.setattr(experiment, "create_backend", fake_backend)
    with pytest.raises(RuntimeError, match="stop here"):
        run_experiment(
            load_scenario("paper"), tmp_path, steps=2, backend="mixed", progress=progress
        )
    assert seen["progress"] is progress


def test_every_sitl_option_has_help_text() -> None:
    import argparse

    from vehicles.sitl import build_parser

    missing = [
        action.option_strings[0]
        for action in build_parser()._actions
        if not action.help or action.help == argparse.SUPPRESS
    ]
    assert missing == []


@pytest.mark.slow
def test_a_signed_mixed_team_flies_as_before_and_the_key_stays_out_of_the_logs(tmp_path) -> None:
    """`hetcov run --backend mixed --signing-key FILE`: the emulators boot with the key, the
    bridge signs; the paper's acceptance holds; no tlog holds the key."""
    key_file = tmp_path / "signing.key"
    key_file.write_text("a passphrase for the team\n")
    out = tmp_path / "run"
    m = run_experiment(load_scenario("paper-tuned"), out, steps=1000, seed=0, backend="mixed",
                       backend_options={"signing_key": key_file}, progress=False).metrics  # fmt: skip
    assert_paper_acceptance(m)
    assert m["lost_robots"] == []
    from vehicles.mavlink_signing import load_key

    key = load_key(key_file)
    tlogs = list(out.glob("mavlink-robot*.tlog"))
    assert len(tlogs) == 3
    for tlog in tlogs:
        data = tlog.read_bytes()
        assert key not in data and b"a passphrase" not in data
        frames = [msg for _, msg in read_tlog(tlog)]
        assert "SETUP_SIGNING" not in frames
    assert key.hex() not in (out / "metrics.json").read_text()
