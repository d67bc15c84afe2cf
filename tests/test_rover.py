"""The rover emulator without sockets: the skid-steer model against an ODE solver, and the
ArduPilot Rover protocol state machine fed with real pymavlink frames."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav
from scipy.integrate import solve_ivp

from vehicles.mavlink_config import VehicleConfig
from vehicles.mavlink_rover import MavlinkRover
from vehicles.mavlink_setpoints import ROVER_VELOCITY_YAW_RATE_MASK
from vehicles.rover import RoverCommand, RoverModel, RoverParams, RoverState

ACCEPTED, FAILED = mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_FAILED


# ---------------------------------------------------------------- the model


def test_constant_command_follows_the_unicycle_ode():
    """From rest with a fast wheel response, the pose agrees with solve_ivp of the unicycle."""
    params = RoverParams(max_wheel_accel=1e6)
    model, state = RoverModel(params), RoverState(north=0.3, east=-0.2, yaw=0.4)
    speed, rate = 0.12, -1.1  # wheels at 11.1 and 3.9 rad/s: inside the limits
    for _ in range(300):
        state = model.step(state, RoverCommand(speed, rate))

    def f(t, x):
        return [speed * math.cos(x[2]), speed * math.sin(x[2]), rate]

    ref = solve_ivp(f, (0, 3.0), [0.3, -0.2, 0.4], rtol=1e-11, atol=1e-12).y[:, -1]
    assert state.north == pytest.approx(ref[0], abs=1e-9)
    assert state.east == pytest.approx(ref[1], abs=1e-9)
    assert math.remainder(state.yaw - ref[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert state.speed == pytest.approx(speed) and state.yaw_rate == pytest.approx(rate)


commands = st.tuples(st.floats(-1.0, 1.0), st.floats(-20.0, 20.0))


@settings(max_examples=60, deadline=None)
@given(st.lists(commands, min_size=1, max_size=40))
def test_wheels_stay_within_their_speed_and_acceleration_limits(sequence):
    params = RoverParams()
    model, state = RoverModel(params), RoverState()
    for speed, rate in sequence:
        new = model.step(state, RoverCommand(speed, rate))
        for before, after in ((state.left, new.left), (state.right, new.right)):
            assert abs(after) <= params.max_wheel_speed * (1 + 1e-12)
            assert abs(after - before) <= params.max_wheel_accel * params.dt * (1 + 1e-12)
        state = new


def test_a_saturated_command_keeps_its_curvature():
    params = RoverParams(max_wheel_accel=1e6)
    state = RoverModel(params).step(RoverState(), RoverCommand(0.5, 2.0))  # 2.5x the top speed
    assert max(abs(state.left), abs(state.right)) == pytest.approx(params.max_wheel_speed)
    assert state.yaw_rate / state.speed == pytest.approx(2.0 / 0.5)


def test_bad_parameters_name_the_field():
    with pytest.raises(ValueError, match="RoverParams.base_length"):
        RoverParams(base_length=0.0)
    with pytest.raises(ValueError, match="vehicle 'rover' is emulated in the ArduPilot flavour"):
        from vehicles.flight_modes import Autopilot

        VehicleConfig(vehicle="rover", autopilot=Autopilot.PX4)


# ---------------------------------------------------------------- the protocol


class Gcs:
    """Packs messages as a ground station (system 255) and decodes the rover's replies."""

    def __init__(self, **params: float) -> None:
        self.rover = MavlinkRover(VehicleConfig(vehicle="rover", params=params))
        self.packer = mav.MAVLink(None, srcSystem=255, srcComponent=190)
        self.time = 0.0
        self.texts: list[str] = []

    def _decode(self, frames: list[bytes]) -> list:
        out = []
        for frame in frames:
            parser = mav.MAVLink(None)
            out += parser.parse_buffer(frame) or []
        self.texts += [m.text for m in out if m.get_type() == "STATUSTEXT"]
        return out

    def send(self, message) -> list:
        return self._decode(self.rover.receive(message.pack(self.packer), self.time))

    def run(self, seconds: float) -> list:
        self.time += seconds
        return self._decode(self.rover.step(self.time))

    def command(self, command: int, *params: float) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        replies = self.send(mav.MAVLink_command_long_message(1, 1, command, 0, *p))
        return next(m.result for m in replies if m.get_type() == "COMMAND_ACK")

    def set_mode(self, number: int) -> int:
        return self.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)

    def drive(self, mask=ROVER_VELOCITY_YAW_RATE_MASK, frame=mav.MAV_FRAME_BODY_NED, **fields):
        values = {"x": 0, "y": 0, "z": 0, "vx": 0, "vy": 0, "vz": 0, "yaw": 0, "yaw_rate": 0}
        values.update(fields)
        message = mav.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, frame, mask, values["x"], values["y"], values["z"], values["vx"],
            values["vy"], values["vz"], 0, 0, 0, values["yaw"], values["yaw_rate"],
        )  # fmt: skip
        return self.send(message)

    def guided_and_armed(self) -> None:
        assert self.set_mode(15) == ACCEPTED
        assert self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED


def heartbeat(gcs: Gcs):
    return next(m for m in gcs.run(1.0) if m.get_type() == "HEARTBEAT")


def test_heartbeat_is_an_ardupilot_ground_rover_with_rover_mode_names():
    gcs = Gcs()
    hb = heartbeat(gcs)
    assert hb.type == mav.MAV_TYPE_GROUND_ROVER and hb.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert mavutil.mode_string_v10(hb) == "MANUAL"  # pymavlink's (MAVProxy's) Rover table
    for number, name in ((1, "ACRO"), (3, "STEERING"), (4, "HOLD"), (5, "LOITER"), (15, "GUIDED")):
        assert gcs.set_mode(number) == ACCEPTED
        assert mavutil.mode_string_v10(heartbeat(gcs)) == name
        assert gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED  # armable everywhere
        assert gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0) == ACCEPTED  # and on the ground


def test_modes_and_commands_a_rover_does_not_have_are_refused():
    gcs = Gcs()
    assert gcs.set_mode(10) == FAILED  # AUTO: not emulated
    assert any("AUTO" in text for text in gcs.texts)
    assert gcs.set_mode(99) == FAILED
    assert gcs.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0) == mav.MAV_RESULT_UNSUPPORTED
    assert gcs.command(mav.MAV_CMD_NAV_LAND) == mav.MAV_RESULT_UNSUPPORTED
    assert gcs.rover.mode.name == "MANUAL"


def test_speed_and_turn_rate_in_guided_as_the_rover_docs_describe():
    gcs = Gcs()
    gcs.guided_and_armed()
    for _ in range(100):  # 10 Hz for 10 s
        gcs.drive(vx=0.12, yaw_rate=0.6)
        gcs.run(0.1)
    state = gcs.rover.state
    assert state.speed == pytest.approx(0.12, rel=1e-6)
    assert state.yaw_rate == pytest.approx(0.6, rel=1e-6)
    speed = float(np.hypot(*state.velocity_ned[:2]))
    assert speed == pytest.approx(0.12, rel=1e-6)
    # NED: a positive yaw rate turns right (clockwise from above); the circle has r = v / w.
    assert math.hypot(state.north, state.east - 0.2) == pytest.approx(0.2, abs=0.002)


def test_reverse_heading_and_spin_targets():
    gcs = Gcs()
    gcs.guided_and_armed()
    gcs.drive(vx=-0.1, yaw_rate=0.0)  # with a yaw rate field, a negative vx reverses
    gcs.run(1.0)
    assert gcs.rover.state.speed == pytest.approx(-0.1) and gcs.rover.state.north < -0.09
    gcs.drive(mask=0x0DE7, frame=mav.MAV_FRAME_LOCAL_NED, vx=0.0, vy=0.15)  # velocity: east
    gcs.run(3.0)  # the emulator steers to a heading with a proportional turn rate
    assert gcs.rover.state.yaw == pytest.approx(math.pi / 2, abs=1e-3)
    assert gcs.rover.state.speed == pytest.approx(0.15)
    gcs.drive(mask=0x05FF, yaw_rate=-0.5)  # turn rate alone: a spin on the spot
    gcs.run(1.0)
    assert gcs.rover.state.speed == pytest.approx(0.0, abs=1e-12)
    assert gcs.rover.state.yaw_rate == pytest.approx(-0.5)


@pytest.mark.parametrize(
    ("mode", "mask", "fields", "text"),
    [
        (4, ROVER_VELOCITY_YAW_RATE_MASK, {"vx": 0.1}, None),  # HOLD: not GUIDED
        (15, 0x0427, {"vx": 0.1}, "acceleration must be ignored"),
        (15, 0x01E7, {"vx": 0.1, "yaw_rate": 1.0}, None),  # yaw and yaw rate: Rover does neither
        (15, ROVER_VELOCITY_YAW_RATE_MASK, {"vx": math.nan}, None),
    ],
)
def test_setpoints_the_rover_does_not_drive(mode, mask, fields, text):
    gcs = Gcs()
    assert gcs.set_mode(mode) == ACCEPTED
    assert gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    gcs.drive(mask=mask, **fields)
    gcs.run(1.0)
    assert gcs.rover.setpoint is None and gcs.rover.state.speed == 0.0
    assert gcs.rover.counters.setpoints_ignored == 1 and gcs.rover.counters.handler_errors == 0
    if text is not None:
        assert any(text in t for t in gcs.texts)


@pytest.mark.parametrize("timeout", [0.5, 3.0])
def test_guid_timeout_stops_the_rover_and_it_stays_guided(timeout):
    gcs = Gcs(GUID_TIMEOUT=timeout)
    gcs.guided_and_armed()
    for _ in range(20):
        gcs.drive(vx=0.15, yaw_rate=0.3)
        gcs.run(0.05)
    last = gcs.time - 0.05  # the time of the last setpoint
    moving_until = None
    while gcs.time < last + timeout + 1.0:
        gcs.run(0.01)
        if gcs.rover.state.speed != 0.0 or gcs.rover.state.yaw_rate != 0.0:
            moving_until = gcs.time
    assert last + timeout - 0.02 <= moving_until <= last + timeout + 0.5
    assert gcs.rover.mode.name == "GUIDED" and gcs.rover.armed
    assert any("stopping" in text for text in gcs.texts)


def test_disarm_and_leaving_guided_stop_the_rover():
    gcs = Gcs()
    gcs.guided_and_armed()
    gcs.drive(vx=0.15, yaw_rate=0.0)
    gcs.run(0.5)
    assert gcs.set_mode(4) == ACCEPTED  # HOLD
    gcs.run(0.5)
    assert gcs.rover.state.speed == 0.0 and gcs.rover.setpoint is None
    assert gcs.set_mode(15) == ACCEPTED
    gcs.drive(vx=0.15, yaw_rate=0.0)
    gcs.run(0.5)
    assert gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0) == ACCEPTED
    gcs.run(0.5)
    assert gcs.rover.state.speed == 0.0 and not gcs.rover.armed


# ---------------------------------------------------------------- what a run asks for


def test_a_mavlink_run_drives_the_ground_robots_as_rovers_with_the_scenarios_wheels(tmp_path):
    from robotarium_shim.app.experiment import experiment_backend_options
    from robotarium_shim.app.scenario_io import load_scenario

    scenario = load_scenario("paper")
    opts = experiment_backend_options(scenario, "mavlink", tmp_path, {})
    assert opts["vehicle_kinds"] == ["rover", "rover", "copter", "copter", "copter"]
    p = scenario.platform
    wheels = RoverParams(**opts["rover"])  # what the emulated rovers are built with
    assert (wheels.wheel_radius, wheels.base_length) == (p.wheel_radius, p.base_length)
    assert wheels.max_speed == pytest.approx(p.max_linear_velocity)  # the QP's wheel rows
    given = experiment_backend_options(
        scenario, "mavlink", tmp_path, {"vehicle_kinds": ["copter"] * 5}
    )
    assert given["vehicle_kinds"] == ["copter"] * 5


def test_cli_vehicles_option_is_checked(capsys):
    from robotarium_shim.app.cli import main

    with pytest.raises(SystemExit):
        main(["run", "--backend", "mavlink", "--vehicles", "rover,tank"])
    assert "expected rover or copter" in capsys.readouterr().err
    assert main(["run", "--vehicles", "rover,rover,copter,copter,copter"]) == 2
    assert "--backend mavlink or mixed" in capsys.readouterr().err
