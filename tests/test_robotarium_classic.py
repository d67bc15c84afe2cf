"""The classic generation of ``robotarium_shim.rps.robotarium.Robotarium`` against the PyPI rps.

Same initial poses and command sequences must give the same poses (1e-9), the same
error counts and the same end-of-run report text; the constructor draws random
initial conditions from the same generator; bad arguments give clear errors.
"""

import contextlib
import io

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import rps.robotarium as rps_robotarium  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from rps.robotarium_abc import RobotariumABC  # noqa: E402

from robotarium_shim.rps import defaults  # noqa: E402
from robotarium_shim.rps.robotarium import CallOrderError, Robotarium  # noqa: E402
from tests.fake_clock import FakeClock  # noqa: E402


def reset_rps_errors():
    # classic rps keeps its counts in a mutable default argument shared by all instances
    RobotariumABC._validate.__defaults__[0].clear()


def run_both(poses0, commands, **kwargs):
    """Drive rps and the shim with the same commands; return both objects and reports."""
    reset_rps_errors()
    n = poses0.shape[1]
    theirs = rps_robotarium.Robotarium(
        number_of_robots=n,
        show_figure=False,
        sim_in_real_time=False,
        initial_conditions=poses0.copy(),
    )
    ours = Robotarium(
        number_of_robots=n,
        show_figure=False,
        sim_in_real_time=False,
        initial_conditions=poses0.copy(),
        **kwargs,
    )
    assert ours.generation == "classic"
    for dxu in commands:
        a = theirs.get_poses().copy()
        b = ours.get_poses()
        np.testing.assert_allclose(b, a, atol=1e-9, rtol=0)
        theirs.set_velocities(np.arange(n), dxu.copy())
        ours.set_velocities(np.arange(n), dxu.copy())
        theirs.step()
        ours.step()
    np.testing.assert_allclose(ours.get_poses(), theirs.get_poses(), atol=1e-9, rtol=0)
    reports = []
    for r in (theirs, ours):
        with contextlib.redirect_stdout(io.StringIO()) as out:
            r.call_at_scripts_end()
        reports.append(out.getvalue())
    return theirs, ours, reports


@st.composite
def runs(draw):
    n = draw(st.integers(1, 7))
    seed = draw(st.integers(0, 2**32 - 1))
    steps = draw(st.integers(0, 120))
    rng = np.random.default_rng(seed)
    poses0 = np.vstack(
        (rng.uniform(-1.7, 1.7, n), rng.uniform(-1.1, 1.1, n), rng.uniform(-np.pi, np.pi, n))
    )
    if n > 1 and draw(st.booleans()):
        poses0[:2, 1] = poses0[:2, 0] + rng.uniform(-0.1, 0.1, 2)  # start in a collision
    scale = draw(st.sampled_from([0.05, 0.2, 1.0]))
    commands = [
        np.vstack((rng.uniform(-scale, scale, n), rng.uniform(-20 * scale, 20 * scale, n)))
        for _ in range(steps)
    ]
    return poses0, commands


@settings(max_examples=40, deadline=None)
@given(runs())
def test_same_commands_give_the_same_poses_counts_and_report(run):
    poses0, commands = run
    theirs, ours, (report_rps, report_shim) = run_both(poses0, commands)
    expected = {k: theirs._errors.get(k, 0) for k in ("boundary", "collision", "actuator")}
    assert ours.errors == expected
    assert report_shim == report_rps
    assert ours.iterations == theirs._iterations == len(commands)


def test_each_counter_and_its_report_line_is_exercised():
    poses0 = np.array([[1.55, 0.0, 0.05], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    commands = [np.array([[0.2, 0.0, 0.2], [0.0, 0.0, 5.0]])] * 30
    theirs, ours, (report_rps, report_shim) = run_both(poses0, commands)
    assert all(v > 0 for v in ours.errors.values())
    assert report_shim == report_rps
    assert "outside the boundaries" in report_shim and "collided" in report_shim


def test_random_initial_conditions_come_from_the_same_draws():
    np.random.seed(4)  # noqa: NPY002 - the generator rps draws from
    theirs = rps_robotarium.Robotarium(number_of_robots=7, show_figure=False)
    np.random.seed(4)  # noqa: NPY002 - the generator rps draws from
    ours = Robotarium(number_of_robots=7, show_figure=False)
    np.testing.assert_array_equal(ours.get_poses(), theirs.get_poses())


def test_thresholds_without_touching_the_callers_array():
    r = Robotarium(number_of_robots=2, show_figure=False, initial_conditions=np.zeros((3, 2)))
    r.get_poses()
    dxu = np.array([[1.0, -1.0], [10.0, -0.5]])
    r.set_velocities(np.arange(2), dxu)
    np.testing.assert_array_equal(dxu, [[1.0, -1.0], [10.0, -0.5]])  # rps clips in place
    np.testing.assert_allclose(r.velocities, [[0.2, -0.2], [r.max_angular_velocity, -0.5]])


@pytest.mark.parametrize("generation", ["classic", "2.x"])
def test_an_empty_team_and_a_positional_call(generation):
    r = Robotarium(0, False, False, np.array([]), generation=generation)
    assert r.get_poses().shape == (3, 0)
    r.set_velocities(np.arange(0), np.zeros((2, 0)))
    r.step()
    assert r.errors == {"boundary": 0, "collision": 0, "actuator": 0}


def test_get_poses_returns_a_copy():
    r = Robotarium(number_of_robots=1, show_figure=False, initial_conditions=np.zeros((3, 1)))
    x = r.get_poses()
    x[:] = 5.0
    r.set_velocities([0], np.array([[0.1], [0.0]]))
    r.step()
    np.testing.assert_allclose(r.get_poses()[:, 0], [0.1 * 0.033, 0.0, 0.0])


def test_call_order_errors_are_also_assertion_errors():
    r = Robotarium(number_of_robots=1, show_figure=False, initial_conditions=np.zeros((3, 1)))
    with pytest.raises(AssertionError, match="get_poses"):
        r.step()
    r.get_poses()
    with pytest.raises(CallOrderError, match="once per call"):
        r.get_poses()


@pytest.mark.parametrize(
    ("kwargs", "error", "text"),
    [
        ({"number_of_robots": 2.0}, TypeError, "number_of_robots"),
        ({"number_of_robots": True}, TypeError, "number_of_robots"),
        ({"number_of_robots": 51}, ValueError, "between 0 and 50, got 51"),
        ({"number_of_robots": -1}, ValueError, "got -1"),
        ({"number_of_robots": 2, "show_figure": 1}, TypeError, "show_figure"),
        ({"number_of_robots": 2, "sim_in_real_time": "no"}, TypeError, "sim_in_real_time"),
        ({"number_of_robots": 2, "initial_conditions": np.zeros((3, 3))}, ValueError, "3x2"),
        ({"number_of_robots": 2, "initial_conditions": "abc"}, TypeError, "initial_conditions"),
        ({"number_of_robots": 2, "generation": "3.0"}, ValueError, "generation"),
        ({"number_of_robots": 2, "backend": 7}, TypeError, "backend"),
        ({"number_of_robots": 2, "backend": "nope"}, ValueError, "unknown backend 'nope'"),
    ],
)
def test_bad_constructor_arguments(kwargs, error, text):
    kwargs.setdefault("show_figure", False)
    with pytest.raises(error, match=text):
        Robotarium(**kwargs)


def test_bad_velocities_are_refused():
    r = Robotarium(number_of_robots=2, show_figure=False, initial_conditions=np.zeros((3, 2)))
    r.get_poses()
    with pytest.raises(ValueError, match="2x2"):
        r.set_velocities(np.arange(2), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="finite"):
        r.set_velocities(np.arange(2), np.array([[np.nan, 0.0], [0.0, 0.0]]))
    with pytest.raises(TypeError, match="velocities"):
        r.set_velocities(np.arange(2), "fast")


def test_generation_choice():
    ic = np.zeros((3, 1))
    assert Robotarium(number_of_robots=1, show_figure=False).generation == "classic"
    kw = {"number_of_robots": 1, "initial_conditions": ic}
    assert Robotarium(**kw, skip_initialization=True).generation == "2.x"
    assert Robotarium(**kw, show_obstacles=False, skip_initialization=True).generation == "2.x"
    assert Robotarium(**kw, generation="classic", skip_initialization=True).generation == "classic"
    with defaults.using(generation="2.x"):
        assert Robotarium(**kw, skip_initialization=True).generation == "2.x"
        assert Robotarium(**kw, generation="classic").generation == "classic"
    r = Robotarium(**kw, show_figure=False)
    assert r.boundaries == [-1.6, -1, 3.2, 2] and r.base_length == 0.105
    assert r.BASE_LENGTH == 0.105 and list(r.BOUNDARIES) == [-1.6, 1.6, -1.0, 1.0]


def test_figure_draws_robots_and_pacing_waits(monkeypatch):
    import robotarium_shim.rps.robotarium as module

    clock = FakeClock()
    monkeypatch.setattr(module, "time", clock)
    r = Robotarium(number_of_robots=3, show_figure=True, sim_in_real_time=True)
    assert r.axes is not None and r.figure is not None
    assert len(r.axes.patches) == 1 + 3  # arena + robots
    x = r.get_poses()
    r.set_velocities(np.arange(3), np.zeros((2, 3)))
    clock.advance(0.010)  # the script's work since the last frame
    r.step()
    assert clock.sleeps == [pytest.approx(0.023)]  # paced to one 0.033 s period
    centres = [p.xy for p in r._figure._chassis]
    np.testing.assert_allclose(np.array(centres).T, x[:2])
    with defaults.using(force_no_figure=True, force_no_real_time=True):
        quiet = Robotarium(number_of_robots=1, show_figure=True)
    assert quiet.axes is None and quiet.sim_in_real_time is False
    matplotlib.pyplot.close("all")


def test_no_pacing_without_a_figure_in_classic(monkeypatch):
    import robotarium_shim.rps.robotarium as module

    clock = FakeClock()
    monkeypatch.setattr(module, "time", clock)
    r = Robotarium(number_of_robots=1, show_figure=False, sim_in_real_time=True)
    for _ in range(3):
        r.get_poses()
        r.set_velocities([0], np.zeros((2, 1)))
        r.step()
    assert clock.sleeps == []  # classic paces only when it draws
