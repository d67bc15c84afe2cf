# ruff: noqa: NPY002 - the global generators are what rps draws from
"""The 2.x generation of ``Robotarium`` against the rules of rps 2.x (GitHub, ``aeaacddf``).

rps 2.x is not on PyPI, so the oracle is a small model of its ``step`` written here
from its source's rules (validate on the raw commands, then saturate the wheels with
a 0.11 m base, then integrate), plus geometry with known answers for the sensors.
"""

import contextlib
import io
import random

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from robotarium_shim.backends.registry import BACKENDS, register_backend  # noqa: E402
from robotarium_shim.backends.sim import SimBackend  # noqa: E402
from robotarium_shim.rps import defaults  # noqa: E402
from robotarium_shim.rps.robotarium import Robotarium  # noqa: E402
from robotarium_shim.rps.utilities import misc  # noqa: E402
from tests.fake_clock import FakeClock  # noqa: E402

R, L, DT = 0.016, 0.11, 0.033
WMAX = 0.2 / R  # rps 2.x: MAX_WHEEL_VELOCITY = MAX_LINEAR_VELOCITY / WHEEL_RADIUS


def uni_to_diff(v):
    """rps 2.x ``ARobotarium._uni_to_diff``, in its rounding order: ``(1 / 2r) (2 v -+ l w)``.

    The order matters: a wheel clipped to the limit comes back from ``_diff_to_uni`` as a
    command whose wheel is the limit give or take one ulp, and that command persists in the
    columns the next step does not set.  ``(2 v - l w) / 2r`` rounds differently and
    miscounts the next step's actuator check (found by hypothesis: 19 against rps's 18)."""
    return np.vstack(((1 / (2 * R)) * (2 * v[0] - L * v[1]), (1 / (2 * R)) * (2 * v[0] + L * v[1])))


def diff_to_uni(wheels):
    """rps 2.x ``ARobotarium._diff_to_uni``: ``(r / 2) (wl + wr)``, ``(r / l) (wr - wl)``."""
    return np.vstack(((R / 2) * (wheels[0] + wheels[1]), (R / L) * (wheels[1] - wheels[0])))


class Reference2x:
    """rps 2.x's step as its source states it (skip_initialization=True): ``_validate`` on
    the raw commands, ``_threshold`` (``_uni_to_diff``, clip, ``_diff_to_uni``), integrate."""

    def __init__(self, poses):
        self.poses = poses.copy()
        self.v = np.zeros((2, poses.shape[1]))
        self.errors = {"boundary": 0, "collision": 0, "actuator": 0}

    def set(self, ids, v):
        self.v[:, ids] = v

    def step(self):
        p, n = self.poses, self.poses.shape[1]
        if np.any((p[0] < -1.6) | (p[0] > 1.6) | (p[1] < -1) | (p[1] > 1)):
            self.errors["boundary"] += 1
        c = p[:2] + 0.025 * np.vstack((np.cos(p[2]), np.sin(p[2])))
        for i in range(n - 1):
            for j in range(i + 1, n):
                if np.linalg.norm(c[:, i] - c[:, j]) <= 0.135:
                    self.errors["collision"] += 1
        wheels = uni_to_diff(self.v)
        if np.any(np.abs(wheels) > WMAX):
            self.errors["actuator"] += 1
        over = np.abs(wheels) > WMAX
        wheels[over] = WMAX * np.sign(wheels[over])
        self.v = diff_to_uni(wheels)
        p[0] += DT * self.v[0] * np.cos(p[2])
        p[1] += DT * self.v[0] * np.sin(p[2])
        p[2] = np.arctan2(np.sin(p[2] + DT * self.v[1]), np.cos(p[2] + DT * self.v[1]))


def gen2(n, poses, **kwargs):
    kwargs.setdefault("sim_in_real_time", False)
    return Robotarium(
        number_of_robots=n, initial_conditions=poses, skip_initialization=True, **kwargs
    )


@st.composite
def runs(draw):
    n = draw(st.integers(1, 6))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    poses = np.vstack(
        (rng.uniform(-1.7, 1.7, n), rng.uniform(-1.1, 1.1, n), rng.uniform(-np.pi, np.pi, n))
    )
    steps = []
    for _ in range(draw(st.integers(0, 80))):
        ids = np.flatnonzero(rng.random(n) < 0.7)
        steps.append(
            (ids, np.vstack((rng.uniform(-0.4, 0.4, ids.size), rng.uniform(-8, 8, ids.size))))
        )
    return poses, steps


@settings(max_examples=40, deadline=None)
@given(runs())
def test_step_follows_the_2x_rules(run):
    poses, steps = run
    n = poses.shape[1]
    ours, ref = gen2(n, poses.copy()), Reference2x(poses)
    assert ours.generation == "2.x"
    for ids, v in steps:
        np.testing.assert_allclose(ours.get_poses(), ref.poses, atol=1e-12, rtol=0)
        ours.set_velocities(ids, v)
        ref.set(ids, v)
        ours.step()
        ref.step()
    np.testing.assert_allclose(ours.get_poses(), ref.poses, atol=1e-12, rtol=0)
    assert ours.errors == ref.errors
    # saturated commands persist in the columns a step did not set, as in rps 2.x
    np.testing.assert_allclose(ours.velocities, ref.v, atol=1e-12)


def test_a_clipped_command_that_persists_is_counted_as_rps_counts_it():
    """Commands clipped to the wheel limit persist into steps that do not set them; whether
    rps 2.x counts them again depends on the last ulp of its own rounding.  Many clipped
    commands, each followed by a step that leaves it in place, against the reference."""
    rng = np.random.default_rng(21)
    n = 6
    poses = np.vstack((np.linspace(-1.2, 1.2, n), np.zeros(n), rng.uniform(-np.pi, np.pi, n)))
    ours, ref = gen2(n, poses.copy()), Reference2x(poses)
    persisted_counts = 0
    for _ in range(400):
        v = np.vstack((rng.uniform(-0.4, 0.4, n), rng.uniform(-8, 8, n)))
        for ids in (np.arange(n), np.array([], dtype=int)):  # set all, then leave them
            ours.get_poses()
            ours.set_velocities(ids, v[:, ids])
            ref.set(ids, v[:, ids])
            before = ref.errors["actuator"]
            ours.step()
            ref.step()
            persisted_counts += ids.size == 0 and ref.errors["actuator"] > before
            assert ours.errors == ref.errors
    assert persisted_counts > 0  # the case exists: a clipped command counted again


def report(r):
    with contextlib.redirect_stdout(io.StringIO()) as out:
        r.debug()
    return out.getvalue()


def test_debug_reports_no_errors_warnings_and_errors():
    r = gen2(2, np.array([[-0.5, 0.5], [0.0, 0.0], [0.0, 0.0]]))
    for _ in range(10):
        r.get_poses()
        r.set_velocities(np.arange(2), np.zeros((2, 2)))
        r.step()
    text = report(r)
    assert text.startswith("Your simulation took approximately 0.33 real seconds to execute.\n")
    assert (
        "No errors or warnings in your simulation!  Your script will run on the Robotarium!" in text
    )

    r = gen2(1, np.zeros((3, 1)))
    for k in range(4):
        r.get_poses()
        r.set_velocities([0], np.array([[0.2], [5.0 if k < 3 else 0.0]]))
        r.step()
    text = report(r)
    assert "No hard errors detected, your script will run on the Robotarium!" in text
    assert (
        "WARNING: 3 out of 4 (~75%) timesteps had velocity command(s) exceed actuator limits."
        in text
    )

    r = gen2(2, np.array([[1.65, 1.7], [0.0, 0.05], [0.0, 0.0]]))
    r.get_poses()
    r.set_velocities(np.arange(2), np.zeros((2, 2)))
    r.step()
    text = report(r)
    assert "Errors detected, your script will NOT run on the Robotarium!" in text
    assert (
        "\t Simulation had 1 time steps where robots were too close (potential collision)." in text
    )
    assert "\t Simulation had 1 time steps where robots were outside boundaries." in text
    assert r.call_at_scripts_end.__doc__ and report(r) == text  # both names, same report


class Recording(SimBackend):
    starts: list = []

    def __init__(self, poses, time_step):
        Recording.starts.append(np.array(poses))
        super().__init__(poses, time_step)


@pytest.fixture
def recording_backend():
    register_backend("recording", Recording, replace=True)
    Recording.starts = []
    yield "recording"
    BACKENDS.pop("recording", None)


def test_robots_start_on_chargers_and_are_driven_to_the_initial_conditions(recording_backend):
    n = 4
    random.seed(8)
    chargers = misc.generate_initial_poses(n, width=3.2 - 0.11, height=2.0 - 0.11)
    np.random.seed(9)
    ic = misc.generate_random_poses(n, spacing=0.5, width=2.75, height=1.75)
    state = np.random.get_state()
    random.seed(8)
    np.random.seed(9)
    with contextlib.redirect_stdout(io.StringIO()) as out, defaults.using(improved=True):
        r = Robotarium(
            number_of_robots=n, sim_in_real_time=False, backend=recording_backend, generation="2.x"
        )
    np.testing.assert_allclose(Recording.starts[-1], chargers)
    np.testing.assert_allclose(r.initial_conditions, ic)
    # --improved: the start-up drew nothing from the script's generator
    assert all(
        np.array_equal(a, b) for a, b in zip(np.random.get_state()[1:2], state[1:2], strict=True)
    )
    x = r.get_poses()
    there, mask = misc.create_at_pose(position_error=0.05, rotation_error=0.2)(x, ic)
    assert there and mask.all()
    assert r.errors == {"boundary": 0, "collision": 0, "actuator": 0}
    assert r.iterations > 10 and r.initializing is False
    assert out.getvalue().splitlines() == [
        f"Initializing {n} robots to initial conditions...",
        "At initial conditions... Starting Experiment",
    ]
    r.set_velocities(np.arange(n), np.zeros((2, n)))
    r.step()  # the call-order state after the start-up allows the usual loop


def test_skip_initialization_and_large_teams():
    ic = np.vstack((np.linspace(-1.4, 1.4, 30), np.zeros(30), np.zeros(30)))
    r = gen2(30, ic)
    np.testing.assert_array_equal(r.get_poses(), ic)
    assert r.iterations == 0
    with pytest.raises(ValueError, match="'N' must be at most 22"):
        Robotarium(number_of_robots=30, initial_conditions=ic, generation="2.x")


def test_set_velocities_checks_ids():
    r = gen2(3, np.zeros((3, 3)))
    r.get_poses()
    with pytest.raises(ValueError, match="one column per id"):
        r.set_velocities([0, 1], np.zeros((2, 3)))
    with pytest.raises(ValueError, match="repeat"):
        r.set_velocities([0, 0], np.zeros((2, 2)))
    with pytest.raises(ValueError, match="ids must index robots 0..2"):
        r.set_velocities([5], np.zeros((2, 1)))


@pytest.mark.parametrize(
    ("obstacles", "error"),
    [(np.zeros((2, 2)), ValueError), ("wall", TypeError), (np.full((1, 2, 2), np.nan), ValueError)],
)
def test_bad_obstacles(obstacles, error):
    with pytest.raises(error, match="obstacles"):
        gen2(1, np.zeros((3, 1)), obstacles=obstacles)


def heading(theta):
    return np.array([np.cos(theta), np.sin(theta)])


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-1.0, 1.0),
    st.floats(-0.6, 0.6),
    st.floats(-np.pi, np.pi),
    st.floats(0.01, 1.5),
    st.booleans(),
)
def test_front_sensor_sees_a_wall_or_a_robot_at_its_distance(x, y, theta, gap, robot):
    pose = np.array([x, y, theta])
    sensor = pose[:2] + 0.06 * heading(theta)  # collider centre 0.01 ahead, sensor 0.05 ahead of it
    if robot:
        # the other robot's collider centre (0.01 ahead of its axle) sits gap + radius ahead
        centre = sensor + (gap + 0.055) * heading(theta)
        other = np.append(centre - 0.01 * heading(theta + np.pi / 2), theta + np.pi / 2)
        poses, obstacles = np.column_stack((pose, other)), None
    else:
        wall = sensor + gap * heading(theta)
        side = 3.0 * heading(theta + np.pi / 2)
        poses, obstacles = pose[:, None], np.array([[wall - side, wall + side]])
    with defaults.using(improved=True):  # exact readings
        r = gen2(poses.shape[1], poses, use_distance_sensors=True, obstacles=obstacles)
    assert np.all(np.isnan(r.get_distances()))
    r.get_poses()
    r.set_velocities(np.arange(poses.shape[1]), np.zeros((2, poses.shape[1])))
    r.step()
    d = r.get_distances()[3, 0]
    if gap < 1.2:
        assert d == pytest.approx(gap, abs=1e-9)
        np.testing.assert_allclose(
            r.get_distance_endpoints()[:, 3, 0], sensor + gap * heading(theta)
        )
    else:
        assert d == -1 and np.all(np.isnan(r.get_distance_endpoints()[:, 3, 0]))


def test_no_distances_without_the_sensors():
    r = gen2(1, np.zeros((3, 1)), obstacles=np.array([[[0.2, -1.0], [0.2, 1.0]]]))
    r.get_poses()
    r.set_velocities([0], np.zeros((2, 1)))
    r.step()
    assert r.get_distances().shape == (7, 1) and np.all(np.isnan(r.get_distances()))


def test_imu_encoders_compass_and_magnetometer():
    with defaults.using(improved=True):  # exact readings
        r = gen2(1, np.array([[0.0], [0.0], [0.3]]))
    v, w = 0.1, 1.5
    for _ in range(3):
        r.get_poses()
        r.set_velocities([0], np.array([[v], [w]]))
        r.step()
    theta = r.get_poses()[2, 0]
    ix, iy = 0.0594 - 0.00319, 0.0344628 - 0.0475
    np.testing.assert_allclose(r.get_accelerations()[:, 0], [-w * w * ix, -w * w * iy, -9.81])
    np.testing.assert_allclose(r.get_gyros()[:, 0], [0, 0, w])
    assert r.get_orientations()[0] == pytest.approx(np.degrees(theta) % 360)
    np.testing.assert_allclose(
        r.get_magnetic_fields()[:, 0], [6.0712 * np.cos(theta), -6.0712 * np.sin(theta), -39.8594]
    )
    per_step = np.round(
        np.array([2 * v - L * w, 2 * v + L * w]) / (2 * R) * DT * 28 * 100.37 / (2 * np.pi)
    )
    np.testing.assert_array_equal(r.get_encoders()[:, 0], 3 * per_step)
    assert r.get_encoders().dtype == np.int32
    r.set_velocities([0], np.array([[0.0], [w]]))  # stop driving: linear deceleration
    r.step()
    assert r.get_accelerations()[0, 0] == pytest.approx(-v / DT - w * w * ix)


def test_gen2_attributes_pacing_and_figure(monkeypatch):
    import robotarium_shim.rps.robotarium as module
    from robotarium_shim.rps.utilities.misc import determine_font_size

    clock = FakeClock()
    monkeypatch.setattr(module, "time", clock)
    r = gen2(2, np.zeros((3, 2)), sim_in_real_time=True)
    r.get_poses()
    r.set_velocities(np.arange(2), np.zeros((2, 2)))
    clock.advance(0.005)
    r.step()
    assert clock.sleeps == [pytest.approx(0.028)]  # 2.x paces without a figure too
    r.get_poses()
    r.set_velocities(np.arange(2), np.zeros((2, 2)))
    clock.advance(0.050)  # a slow step: no wait, and the next period starts now
    r.step()
    assert len(clock.sleeps) == 1
    assert r.BASE_LENGTH == 0.11 and r.COLLISION_DIAMETER == 0.135 and not hasattr(r, "boundaries")
    assert r._fig is None and r.robot_colormap().name == "tab20"
    obstacles = np.array([[[0.0, -0.5], [0.0, 0.5]]])
    f = gen2(
        2, np.zeros((3, 2)), show_figure=True, obstacles=obstacles, show_arena_boundaries=False
    )
    assert f._axes_handle is f.axes and f._fig is f.figure
    assert len(f.axes.patches) == 2  # robots only, no arena
    fig_h = f._fig.get_size_inches()[1] * f._fig.dpi
    assert determine_font_size(f, 0.1) == pytest.approx(fig_h * 0.1 / 2.0)
    matplotlib.pyplot.close("all")
