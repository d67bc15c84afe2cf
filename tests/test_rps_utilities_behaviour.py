# The legacy global generators are what rps uses and what is under test here.
# ruff: noqa: NPY002
"""Behaviour of ``robotarium_shim.rps.utilities`` where no rps oracle applies.

Covers the rps 2.x additions (not installable here, so checked against their
specification and properties), every deliberate difference listed in
``robotarium_shim/rps/utilities/DIFFERENCES.md`` (the ``--improved`` mode, which this
module runs in), graph properties of the random
Laplacians, argument validation, and the rule that the shim never imports
``rps``.
"""

from __future__ import annotations

import contextlib
import io
import math
import random
import re
import subprocess
import sys
from collections import deque
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import rps.utilities.controllers as rps_controllers  # noqa: E402
import rps.utilities.graph as rps_graph  # noqa: E402
import rps.utilities.misc as rps_misc  # noqa: E402
import rps.utilities.transformations as rps_transformations  # noqa: E402
from hypothesis import assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402

from robotarium_shim.rps import defaults  # noqa: E402
from robotarium_shim.rps.utilities import controllers, graph, misc, transformations  # noqa: E402
from tests.test_rps_utilities_parity import matrices, poses_and_vectors  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _improved_mode():
    """The differences checked here are those of the ``--improved`` mode."""
    with defaults.using(improved=True):
        yield


TOL = {"rtol": 1e-12, "atol": 1e-12}
ROOT = Path(__file__).resolve().parents[1]


def wrap(angle):
    return np.arctan2(np.sin(angle), np.cos(angle))


# ------------------------------------------------------------------ transformations


@given(matrices(1, 8, -4.0, 4.0), st.floats(0.01, 5.0), st.floats(0.0, 5.0))
def test_zero_request_gives_zero_command(headings, gain, limit):
    # Difference: classic rps can answer a zero request with omega = +-2*limit
    # (atan2 of signed zeros), e.g. at heading -2.5.
    poses = np.vstack([np.zeros((2, headings.shape[1])), headings])
    zero = np.zeros((2, headings.shape[1]))
    for factory in (
        transformations.create_si_to_uni_dynamics,
        transformations.create_si_to_uni_dynamics_with_backwards_motion,
    ):
        dxu = factory(gain, limit)(zero, poses)
        np.testing.assert_array_equal(dxu, zero)


def test_classic_rps_zero_request_spins_but_shim_does_not():
    poses = np.array([[0.0], [0.0], [-2.5]])
    zero = np.zeros((2, 1))
    rps_dxu = rps_transformations.create_si_to_uni_dynamics()(zero, poses)
    assert abs(rps_dxu[1, 0]) == pytest.approx(2 * np.pi)
    np.testing.assert_array_equal(transformations.create_si_to_uni_dynamics()(zero, poses), zero)


@given(poses_and_vectors(), st.floats(0.01, 5.0), st.floats(0.0, 5.0))
def test_backwards_motion_turns_at_most_a_quarter_turn(data, gain, limit):
    poses, dxi = data
    backwards = transformations.create_si_to_uni_dynamics_with_backwards_motion(gain, limit)
    forwards = transformations.create_si_to_uni_dynamics(gain, limit)
    dxu = backwards(dxi, poses)
    plain = forwards(dxi, poses)
    assert np.all(np.abs(dxu[1]) <= limit * (1 + 1e-12))
    # Same linear speed as the forward map: the projection on the heading.
    np.testing.assert_allclose(dxu[0], plain[0], **TOL)
    heading = np.vstack([np.cos(poses[2]), np.sin(poses[2])])
    bearing = wrap(np.arctan2(dxi[1], dxi[0]) - poses[2])
    moving = np.any(dxi != 0, axis=0)
    ahead = moving & (np.abs(bearing) < np.pi / 2 - 1e-9)
    behind = moving & (np.abs(bearing) > np.pi / 2 + 1e-9)
    # Requests ahead of the robot: identical to the forward-only map.
    np.testing.assert_allclose(dxu[:, ahead], plain[:, ahead], **TOL)
    # Requests behind: drive backwards, steering the rear towards the request.
    assert np.all(dxu[0, behind] <= 0)
    rear = -heading[:, behind]
    rear_bearing = np.arctan2(
        rear[0] * dxi[1, behind] - rear[1] * dxi[0, behind],
        rear[0] * dxi[0, behind] + rear[1] * dxi[1, behind],
    )
    steering = dxu[1, behind] * rear_bearing
    assert np.all(steering >= -1e-12)


def test_backwards_motion_reverses_straight_back():
    poses = np.array([[0.0], [0.0], [0.0]])
    request = np.array([[-0.1], [0.0]])
    dxu = transformations.create_si_to_uni_dynamics_with_backwards_motion()(request, poses)
    np.testing.assert_allclose(dxu, [[-0.1], [0.0]], **TOL)
    # The forward-only map (and classic rps under the backwards name) spins instead.
    forward = rps_transformations.create_si_to_uni_dynamics_with_backwards_motion()(request, poses)
    assert forward[0, 0] == pytest.approx(-0.1)
    assert abs(forward[1, 0]) == pytest.approx(2 * np.pi)


@given(poses_and_vectors(-0.5, 0.5), st.floats(0.005, 0.5))
def test_look_ahead_maps_are_inverse(data, distance):
    poses, dxi = data
    to_uni, to_si_states = transformations.create_si_to_uni_mapping(distance, None)
    to_si = transformations.create_uni_to_si_dynamics(distance)
    np.testing.assert_allclose(to_si(to_uni(dxi, poses), poses), dxi, rtol=1e-9, atol=1e-9)
    uni_to_si_dyn, si_to_uni_states = transformations.create_uni_to_si_mapping(distance)
    points = to_si_states(poses)
    np.testing.assert_allclose(si_to_uni_states(poses, points), poses[:2], **TOL)
    dxu = to_uni(dxi, poses)
    np.testing.assert_allclose(uni_to_si_dyn(dxu, poses), dxi, rtol=1e-9, atol=1e-9)


@given(poses_and_vectors(-0.5, 0.5), st.floats(0.005, 0.5), st.floats(0.0, 5.0))
def test_capped_look_ahead_map_respects_cap(data, distance, limit):
    poses, dxi = data
    dyn, _ = transformations.create_si_to_uni_mapping(distance, limit)
    assert np.all(np.abs(dyn(dxi, poses)[1]) <= limit)


def test_transformations_do_not_modify_inputs():
    poses = np.array([[0.1, 0.2], [0.3, 0.4], [0.5, -3.0]])
    dxi = np.array([[0.1, 0.0], [-0.2, 0.3]])
    before = (poses.copy(), dxi.copy())
    transformations.create_si_to_uni_dynamics()(dxi, poses)
    transformations.create_si_to_uni_dynamics_with_backwards_motion()(dxi, poses)
    dyn, states = transformations.create_si_to_uni_mapping()
    dyn(dxi, poses)
    states(poses)
    np.testing.assert_array_equal(poses, before[0])
    np.testing.assert_array_equal(dxi, before[1])


def test_transformations_accept_lists_and_return_float64():
    to_si = transformations.create_uni_to_si_dynamics()
    dxi = to_si([[1, 0], [0, 2]], [[0, 0], [0, 0], [0, np.pi / 2]])
    # Robot 0 drives along x; robot 1 only turns, moving its look-ahead point by -d*omega in x.
    np.testing.assert_allclose(dxi, [[1.0, -0.1], [0.0, 0.0]], atol=1e-12)
    assert dxi.dtype == np.float64


# ---------------------------------------------------------------------------- misc


def charger_slots(width: float, height: float) -> np.ndarray:
    """The 22 rps 2.x charger poses, in rps 2.x order (by x, bottom slot first)."""
    columns = []
    for x in np.linspace(-width / 2, width / 2, 11):
        columns.append([x, -height / 2, np.pi / 2])
        columns.append([x, height / 2, -np.pi / 2])
    return np.array(columns).T


@given(st.integers(0, 22), st.integers(0, 2**32 - 1), st.floats(0.5, 4.0), st.floats(0.2, 2.0))
def test_generate_initial_poses_draws_like_rps_2x(n, seed, width, height):
    random.seed(seed)
    poses = misc.generate_initial_poses(n, width, height)
    random.seed(seed)
    indices = random.sample(range(22), n)  # random.sample draws by position only
    np.testing.assert_allclose(poses, charger_slots(width, height)[:, indices], **TOL)
    assert poses.shape == (3, n) and poses.dtype == np.float64


def test_generate_initial_poses_rejects_more_than_22():
    with pytest.raises(ValueError, match=r"'N'.*22.*23"):
        misc.generate_initial_poses(23)


@st.composite
def feasible_spacing(draw):
    width = draw(st.floats(0.5, 3.5))
    height = draw(st.floats(0.5, 2.0))
    spacing = draw(st.floats(0.1, 0.6))
    capacity = math.floor(width * height / spacing**2)
    assume(capacity >= 4)
    n = draw(st.integers(1, min(12, capacity // 4)))
    return n, spacing, width, height


def reference_spaced_sampler(n, spacing, width, height):
    """The rps 2.x sampler's use of np.random, restated from its specification."""
    points: list[tuple[float, float]] = []
    for _ in range(10000):
        if len(points) == n:
            break
        x = (np.random.rand() - 0.5) * width
        y = (np.random.rand() - 0.5) * height
        if all(math.dist((x, y), p) >= spacing for p in points):
            points.append((x, y))
    return np.array(points).T


@settings(deadline=None)
@given(feasible_spacing(), st.integers(0, 2**32 - 1))
def test_generate_random_poses_spacing_bounds_and_rng_use(parameters, seed):
    n, spacing, width, height = parameters
    np.random.seed(seed)
    poses = misc.generate_random_poses(n, spacing, width, height)
    after = np.random.rand()
    assert poses.shape == (3, n)
    assert np.all(np.abs(poses[0]) <= width / 2) and np.all(np.abs(poses[1]) <= height / 2)
    assert np.all((poses[2] >= -np.pi) & (poses[2] < np.pi))
    for i in range(n):
        for j in range(i):
            assert np.linalg.norm(poses[:2, i] - poses[:2, j]) >= spacing
    np.random.seed(seed)
    expected_positions = reference_spaced_sampler(n, spacing, width, height)
    expected_headings = np.random.rand(n) * 2 * np.pi - np.pi
    np.testing.assert_allclose(poses[:2], expected_positions, **TOL)
    np.testing.assert_allclose(poses[2], expected_headings, **TOL)
    assert np.random.rand() == after  # nothing else was drawn


@settings(deadline=None)
@given(feasible_spacing(), st.integers(0, 2**32 - 1))
def test_generate_random_positions_matches_pose_positions(parameters, seed):
    np.random.seed(seed)
    positions = misc.generate_random_positions(*parameters)
    np.random.seed(seed)
    poses = misc.generate_random_poses(*parameters)
    np.testing.assert_array_equal(positions, poses[:2])


def test_generate_random_poses_reports_infeasible_and_failed_requests(monkeypatch):
    with pytest.raises(ValueError, match="N=5"):
        misc.generate_random_poses(5, spacing=1.0, width=2.0, height=2.0)
    monkeypatch.setattr(misc, "RANDOM_POSE_ATTEMPTS", 1)
    with pytest.raises(ValueError, match="placed only 1 of N=2"):
        misc.generate_random_positions(2, spacing=0.1)


@given(matrices(3, 6, -2.0, 2.0), matrices(2, 6, -0.05, 0.05), st.floats(0.0, 0.06))
def test_at_position_works_where_classic_rps_fails(states, offsets, tolerance):
    goals = states[:2] + offsets
    (indices,) = misc.at_position(states, goals, tolerance)
    distances = np.linalg.norm(states[:2] - goals, axis=0)
    np.testing.assert_array_equal(indices, np.flatnonzero(distances <= tolerance))
    done, mask = misc.create_at_position(tolerance)(states, goals)
    np.testing.assert_array_equal(np.flatnonzero(mask), indices)
    assert done == bool(np.all(mask))
    done2, mask2 = misc.create_at_position(tolerance)(states[:2], goals)
    np.testing.assert_array_equal(mask2, mask)
    assert done2 == done


def test_classic_rps_at_position_is_broken():
    with pytest.raises(NameError):
        rps_misc.at_position(np.zeros((3, 1)), np.zeros((2, 1)))
    assert misc.at_position(np.zeros((3, 1)), np.zeros((2, 1)))[0].tolist() == [0]


class _NewLike:
    """Duck-typed stand-in for an rps 2.x Robotarium (``._fig``, ``._axes_handle``, ...)."""

    BOUNDARIES = np.array([-1.6, 1.6, -1.0, 1.0])

    def __init__(self, width_in: float = 8.25, height_in: float = 5.25, dpi: float = 100) -> None:
        self._fig, self._axes_handle = plt.subplots(figsize=(width_in, height_in), dpi=dpi)
        self._axes_handle.set_xlim(-1.65, 1.65)
        self._axes_handle.set_ylim(-1.05, 1.05)


class _ClassicLike:
    def __init__(self, axes) -> None:
        self.axes = axes
        self.figure = axes.figure
        self.boundaries = [-1.6, -1.0, 3.2, 2.0]


@pytest.mark.parametrize(("height_in", "dpi", "meters"), [(5.25, 100, 0.1), (4.0, 72, 0.05)])
def test_font_size_2x_rule(height_in, dpi, meters):
    robotarium = _NewLike(height_in=height_in, dpi=dpi)
    try:
        expected = height_in * dpi * meters / 2.0  # figure height in px * meters / arena height
        assert misc.determine_font_size(robotarium, meters) == pytest.approx(expected, rel=1e-12)
        classic = _ClassicLike(robotarium._axes_handle)
        forced = misc.determine_font_size(classic, meters, convention="2.x")
        assert forced == pytest.approx(expected, rel=1e-12)
    finally:
        plt.close(robotarium._fig)


def test_marker_size_on_2x_instance_uses_the_classic_rule():
    robotarium = _NewLike()
    try:
        classic = _ClassicLike(robotarium._axes_handle)
        expected = rps_misc.determine_marker_size(classic, 0.2)
        assert misc.determine_marker_size(robotarium, 0.2) == pytest.approx(expected, rel=1e-12)
        font = rps_misc.determine_font_size(classic, 0.1)
        forced = misc.determine_font_size(robotarium, 0.1, convention="classic")
        assert forced == pytest.approx(font, rel=1e-12)
    finally:
        plt.close(robotarium._fig)


def test_plot_sizing_rejects_objects_without_axes():
    with pytest.raises(TypeError, match="robotarium_instance"):
        misc.determine_marker_size(object(), 0.1)
    with pytest.raises(TypeError, match="robotarium_instance"):
        misc.determine_font_size(object(), 0.1)
    with pytest.raises(ValueError, match="convention"):
        misc.determine_font_size(object(), 0.1, convention="matlab")


@given(arrays(np.float64, st.integers(0, 10), elements=st.floats(-10, 10)))
def test_rotation_matrix_stacks_planar_rotations(theta):
    rotations = misc.rotation_matrix(theta)
    assert rotations.shape == (3, 3, theta.size)
    for k in range(theta.size):
        r = rotations[:, :, k]
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(r @ [1.0, 0.0, 0.0], [np.cos(theta[k]), np.sin(theta[k]), 0.0])
    assert misc.rotation_matrix(0.5).shape == (3, 3, 1)


def test_unique_filename_appends_timestamp():
    name = misc.unique_filename("run")
    assert re.fullmatch(r"run_\d{4}_\d{2}_\d{2}_\d{2}_\d{2}_\d{2}\.npy", name)
    with pytest.raises(TypeError, match="file_name"):
        misc.unique_filename(3)


# --------------------------------------------------------------------- controllers


def test_clf_pose_controller_is_silent_and_finite_at_zero_alpha(capsys):
    states = np.array([[0.0, 0.5], [0.0, 0.0], [0.0, 0.0]])
    goals = np.array([[0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])  # alpha = 0 for both robots
    dxu = controllers.create_clf_unicycle_pose_controller()(states, goals)
    assert capsys.readouterr().out == ""
    np.testing.assert_allclose(dxu, [[0.0, 0.5], [0.0, 0.0]], **TOL)
    with contextlib.redirect_stdout(io.StringIO()) as printed, np.errstate(invalid="ignore"):
        rps_dxu = rps_controllers.create_clf_unicycle_pose_controller()(states, goals)
    assert printed.getvalue() != ""
    assert np.isnan(rps_dxu[1]).all()


@given(matrices(3, 6, -1.5, 1.5), matrices(3, 6, -1.5, 1.5), st.floats(0.5, 20.0))
def test_2x_clf_pose_controller_limits_wheel_speeds(states, goals, wheel_limit):
    unlimited = controllers.create_pose_controller_clf(wheel_velocity_limit=math.inf)(states, goals)
    dxu = controllers.create_pose_controller_clf(wheel_velocity_limit=wheel_limit)(states, goals)
    radius, axle = 0.016, 0.105
    wheels = np.vstack([(dxu[0] - dxu[1] * axle / 2), (dxu[0] + dxu[1] * axle / 2)]) / radius
    assert np.all(np.abs(wheels) <= wheel_limit * (1 + 1e-12))
    # Scaling keeps each command's direction.
    cross = dxu[0] * unlimited[1] - dxu[1] * unlimited[0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-9)
    assert np.all(dxu[0] * unlimited[0] >= 0) and np.all(dxu[1] * unlimited[1] >= 0)


def test_hybrid_classic_keeps_phase_in_caller_array():
    controller = controllers.create_hybrid_unicycle_pose_controller()
    goal = np.array([[0.0], [0.0], [1.0]])
    near = np.array([[0.02], [0.0], [0.0]])  # within position_error - position_epsilon
    drifted = np.array([[0.04], [0.0], [0.0]])  # between the two thresholds
    # Without a state array every call restarts in the approach phase (as classic rps).
    assert controller(near, goal)[0, 0] == 0.0 and controller(near, goal)[1, 0] > 0
    assert controller(drifted, goal)[0, 0] != 0.0
    state = np.ones((1, 1))
    assert controller(near, goal, state)[1, 0] == pytest.approx(2.0)
    assert state[0, 0] == 0  # now rotating on the spot, updated in place
    rotating = controller(drifted, goal, state)
    np.testing.assert_allclose(rotating, [[0.0], [2.0]], **TOL)  # hysteresis: keeps turning
    # Pushed beyond position_error while rotating: one more turn, then approach again.
    far = np.array([[0.5], [0.0], [0.0]])
    np.testing.assert_allclose(controller(far, goal, state), [[0.0], [2.0]], **TOL)
    assert state[0, 0] == 1
    assert controller(far, goal, state)[0, 0] != 0.0


def test_hybrid_classic_with_state_does_not_crash_like_rps():
    goal = np.array([[0.0, 1.0], [0.0, 0.0], [1.0, 0.0]])
    states = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    with pytest.raises(NameError):
        rps_controllers.create_hybrid_unicycle_pose_controller()(states, goal, np.ones((1, 2)))
    dxu = controllers.create_hybrid_unicycle_pose_controller()(states, goal, np.ones((1, 2)))
    assert dxu.shape == (2, 2)
    with pytest.raises(ValueError, match="input_approach_state"):
        controllers.create_hybrid_unicycle_pose_controller()(states, goal, np.ones(3))


def test_hybrid_classic_rotate_branch_updates_one_robot_only():
    # With a negative position_epsilon classic rps reaches its `approach_state = 1`
    # line, rebinding the whole state to an int; the next robot then fails.
    args = {"position_error": 0.05, "position_epsilon": -0.01}
    goals = np.array([[0.0, 1.0], [0.0, 0.0], [1.0, 0.0]])
    states = np.array([[0.055, 0.0], [0.0, 0.0], [0.0, 0.0]])
    with pytest.raises(TypeError):
        rps_controllers.create_hybrid_unicycle_pose_controller(**args)(states, goals)
    state = np.ones(2)
    dxu = controllers.create_hybrid_unicycle_pose_controller(**args)(states, goals, state)
    np.testing.assert_allclose(dxu[:, 0], [0.0, 2.0], **TOL)
    assert dxu[0, 1] > 0
    assert state.tolist() == [1.0, 1.0]


def test_2x_hybrid_remembers_phase_between_calls():
    controller = controllers.create_pose_controller_hybrid()
    goal = np.array([[0.0], [0.0], [1.0]])
    near = np.array([[0.015], [0.0], [0.0]])  # < position_error - position_epsilon = 0.02
    drifted = np.array([[0.025], [0.0], [0.0]])  # between 0.02 and 0.03
    first = controller(near, goal)
    np.testing.assert_allclose(first, [[0.0], [2.0]], **TOL)
    np.testing.assert_allclose(controller(drifted, goal), [[0.0], [2.0]], **TOL)
    fresh = controllers.create_pose_controller_hybrid()
    assert fresh(drifted, goal)[0, 0] != 0  # a new controller approaches instead
    # Changing the number of robots resets the memory.
    two = controller(np.hstack([drifted, drifted]), np.hstack([goal, goal]))
    assert np.all(two[0] != 0)


def test_2x_hybrid_with_explicit_state_returns_it_updated():
    controller = controllers.create_pose_controller_hybrid()
    goal = np.array([[0.0, 1.0], [0.0, 0.0], [1.0, 0.0]])
    states = np.array([[0.015, 0.0], [0.0, 0.0], [0.0, 0.0]])
    state = np.ones(2)
    dxu, returned = controller(states, goal, state)
    assert returned is state
    assert state.tolist() == [0.0, 1.0]
    assert dxu[0, 0] == 0.0 and dxu[0, 1] > 0
    listed = [1, 1]
    controller(states, goal, listed)
    assert listed == [0, 1]


@given(matrices(3, 5, -1.0, 1.0), matrices(3, 5, -0.08, 0.08))
def test_2x_parking_controllers_stop_parked_robots(states, offsets):
    goals = states + offsets
    # From the rounded goals, not the offsets: ties at the tolerance must agree.
    distance = np.linalg.norm(states[:2] - goals[:2], axis=0)
    rotation = np.abs(wrap(states[2] - goals[2]))
    parked = (distance < 0.05) & (rotation < 0.2)
    clf = controllers.create_pose_parking_controller_clf()(states, goals)
    base = controllers.create_pose_controller_clf()(states, goals)
    np.testing.assert_array_equal(clf[:, parked], 0.0)
    np.testing.assert_allclose(clf[:, ~parked], base[:, ~parked], **TOL)
    hybrid = controllers.create_pose_parking_controller_hybrid()(states, goals)
    hybrid_base = controllers.create_pose_controller_hybrid(position_error=0.05, rotation_error=0.2)
    expected = hybrid_base(states, goals)
    np.testing.assert_array_equal(hybrid[:, parked], 0.0)
    np.testing.assert_allclose(hybrid[:, ~parked], expected[:, ~parked], **TOL)


def test_misc_star_import_exports_functions_np_and_plt_like_classic_rps():
    namespace: dict[str, object] = {}
    exec("from robotarium_shim.rps.utilities.misc import *", namespace)
    assert {"generate_initial_conditions", "at_pose", "create_at_pose", "np"} <= set(namespace)
    assert namespace["plt"] is plt  # classic rps's misc leaks pyplot, and scripts use it
    assert "random" not in namespace
    rps_namespace: dict[str, object] = {}
    exec("from rps.utilities.misc import *", rps_namespace)
    assert rps_namespace["plt"] is plt


def test_controllers_module_reexports_transformations_like_rps():
    namespace: dict[str, object] = {}
    exec("from robotarium_shim.rps.utilities.controllers import *", namespace)
    for name in ("create_si_to_uni_dynamics", "create_si_to_uni_mapping", "np"):
        assert name in namespace
    rps_namespace: dict[str, object] = {}
    exec("from rps.utilities.controllers import *", rps_namespace)
    classic_public = {n for n in rps_namespace if n.startswith("create_")}
    assert classic_public <= set(namespace)


# --------------------------------------------------------------------------- graphs


def is_laplacian(laplacian: np.ndarray) -> bool:
    off_diagonal = laplacian[~np.eye(laplacian.shape[0], dtype=bool)]
    return (
        laplacian.dtype == np.float64
        and np.array_equal(laplacian, laplacian.T)
        and np.all(laplacian.sum(axis=1) == 0)
        and np.all(np.isin(off_diagonal, (0.0, -1.0)))
    )


def edge_count(laplacian: np.ndarray) -> int:
    return int(-np.triu(laplacian, 1).sum())


def is_connected(laplacian: np.ndarray) -> bool:
    seen = {0}
    queue = deque([0])
    while queue:
        node = queue.popleft()
        for other in np.flatnonzero(laplacian[node]):
            if other not in seen:
                seen.add(int(other))
                queue.append(int(other))
    return len(seen) == laplacian.shape[0]


@given(st.integers(1, 30), st.integers(0, 500), st.integers(0, 2**32 - 1))
def test_random_connected_laplacian_properties(v, e, seed):
    np.random.seed(seed)
    laplacian = graph.random_connectedGL(v, e)
    assert laplacian.shape == (v, v) and is_laplacian(laplacian)
    assert is_connected(laplacian)
    free = v * (v - 1) // 2 - (v - 1)
    assert edge_count(laplacian) == v - 1 + min(e, free)


@given(st.integers(1, 30), st.integers(0, 500), st.integers(0, 2**32 - 1))
def test_random_laplacian_properties(v, e, seed):
    np.random.seed(seed)
    laplacian = graph.randomGL(v, e)
    assert laplacian.shape == (v, v) and is_laplacian(laplacian)
    assert edge_count(laplacian) == min(e, v * (v - 1) // 2)


@given(st.integers(1, 40))
def test_deterministic_laplacians_properties(n):
    cycle, line, complete = graph.cycle_GL(n), graph.lineGL(n), graph.completeGL(n)
    for laplacian in (cycle, line, complete):
        assert is_laplacian(laplacian) and is_connected(laplacian)
    assert edge_count(line) == n - 1
    assert edge_count(cycle) == (n if n >= 3 else n - 1)
    assert edge_count(complete) == n * (n - 1) // 2
    np.testing.assert_array_equal(graph.cycleGL(n), cycle)


def test_small_cycle_and_line_are_valid_unlike_classic_rps():
    assert graph.cycle_GL(1).tolist() == [[0.0]]
    assert graph.cycle_GL(2).tolist() == [[1.0, -1.0], [-1.0, 1.0]]
    assert graph.lineGL(1).tolist() == [[0.0]]
    assert rps_graph.cycle_GL(1).tolist() == [[-1.0]]
    assert rps_graph.cycle_GL(2).sum(axis=1).tolist() == [1.0, 1.0]
    assert rps_graph.lineGL(1).tolist() == [[1.0]]


def test_topological_neighbors_leaves_laplacian_intact():
    laplacian = graph.completeGL(4)
    before = laplacian.copy()
    assert graph.topological_neighbors(laplacian, 2).tolist() == [0, 1, 3]
    np.testing.assert_array_equal(laplacian, before)
    classic = before.copy()
    rps_graph.topological_neighbors(classic, 2)
    assert classic[2, 2] == 0  # classic rps zeroes the caller's diagonal entry


def test_random_graphs_reject_negative_edge_counts():
    # Classic randomGL silently turns e = -1 into "all edges but one".
    assert edge_count(rps_graph.randomGL(5, -1)) == 9
    with pytest.raises(ValueError, match=r"'e'.*-1"):
        graph.randomGL(5, -1)
    with pytest.raises(ValueError, match=r"'e'.*-1"):
        graph.random_connectedGL(5, -1)


# ----------------------------------------------------------------------- validation


VALIDATION_CASES = [
    (lambda: transformations.create_si_to_uni_dynamics(0), ValueError, "linear_velocity_gain", "0"),
    (lambda: transformations.create_si_to_uni_dynamics(1, "fast"), TypeError, "angular", "fast"),
    (lambda: transformations.create_si_to_uni_mapping(0.05, -1), ValueError, "angular", "-1"),
    (lambda: transformations.create_si_to_uni_mapping(-0.1), ValueError, "projection", "-0.1"),
    (lambda: transformations.create_uni_to_si_dynamics(math.nan), ValueError, "projection", "NaN"),
    (
        lambda: transformations.create_si_to_uni_mapping()[1](np.zeros((2, 3))),
        ValueError,
        "poses",
        "(2, 3)",
    ),
    (
        lambda: transformations.create_si_to_uni_dynamics()(np.zeros((3, 2)), np.zeros((3, 2))),
        ValueError,
        "dxi",
        "(3, 2)",
    ),
    (
        lambda: transformations.create_si_to_uni_dynamics()(np.zeros((2, 2)), np.zeros((3, 3))),
        ValueError,
        "poses",
        "(3, 3)",
    ),
    (
        lambda: transformations.create_uni_to_si_dynamics()(np.zeros(2), np.zeros((3, 1))),
        ValueError,
        "dxu",
        "(2,)",
    ),
    (
        lambda: transformations.create_si_to_uni_dynamics()([["a", "b"]], np.zeros((3, 1))),
        TypeError,
        "dxi",
        "'a'",
    ),
    (
        lambda: transformations.create_si_to_uni_dynamics()(
            np.zeros((2, 1)) * 1j, np.zeros((3, 1))
        ),
        TypeError,
        "dxi",
        "complex",
    ),
    (lambda: misc.generate_initial_conditions(0), ValueError, "'N'", "0"),
    (lambda: misc.generate_initial_conditions(2.5), TypeError, "'N'", "2.5"),
    (lambda: misc.generate_initial_conditions(True), TypeError, "'N'", "True"),
    (lambda: misc.generate_initial_conditions(3, spacing=0), ValueError, "spacing", "0"),
    (lambda: misc.generate_initial_conditions(50, 0.5, 1, 1), ValueError, "N=50", "0.5"),
    (lambda: misc.generate_random_poses(2, width=-1), ValueError, "width", "-1"),
    (lambda: misc.at_pose(np.zeros((3, 2)), np.zeros((3, 3))), ValueError, "poses", "(3, 3)"),
    (lambda: misc.at_position(np.zeros((3, 2)), np.zeros((3, 2))), ValueError, "points", "(3, 2)"),
    (lambda: misc.create_at_pose(rotation_error="x"), TypeError, "rotation_error", "'x'"),
    (lambda: misc.determine_marker_size(object(), -1), ValueError, "marker_size", "-1"),
    (lambda: controllers.create_si_position_controller(-1), ValueError, "x_velocity_gain", "-1"),
    (
        lambda: controllers.create_si_position_controller()(np.zeros((2, 2)), np.zeros((2, 1))),
        ValueError,
        "positions",
        "(2, 1)",
    ),
    (
        lambda: controllers.create_clf_unicycle_position_controller(angular_velocity_gain=-3),
        ValueError,
        "angular_velocity_gain",
        "-3",
    ),
    (
        lambda: controllers.create_clf_unicycle_pose_controller(approach_angle_gain=math.inf),
        ValueError,
        "approach_angle_gain",
        "inf",
    ),
    (
        lambda: controllers.create_hybrid_unicycle_pose_controller(rotation_error=-0.1),
        ValueError,
        "rotation_error",
        "-0.1",
    ),
    (
        lambda: controllers.create_pose_controller_hybrid()(
            np.zeros((3, 1)), np.zeros((3, 1)), "state"
        ),
        TypeError,
        "in_approach_state",
        "'state'",
    ),
    (
        lambda: controllers.create_pose_controller_clf(wheel_radius=0),
        ValueError,
        "wheel_radius",
        "0",
    ),
    (lambda: graph.cycle_GL(0), ValueError, "'N'", "0"),
    (lambda: graph.cycleGL(np.float64(3)), TypeError, "'n'", "3.0"),
    (lambda: graph.lineGL("4"), TypeError, "'N'", "'4'"),
    (lambda: graph.random_connectedGL(0, 1), ValueError, "'v'", "0"),
    (lambda: graph.topological_neighbors(np.zeros((3, 3)), 3), ValueError, "agent", "3"),
    (lambda: graph.topological_neighbors(np.zeros((2, 3)), 0), ValueError, "'L'", "(2, 3)"),
    (lambda: graph.delta_disk_neighbors(np.zeros((3, 2)), 0, -0.5), ValueError, "delta", "-0.5"),
    (lambda: graph.delta_disk_neighbors(np.zeros((3, 2)), 2, 0.5), ValueError, "agent", "2"),
    (lambda: graph.delta_disk_neighbors(np.zeros((1, 2)), 0, 0.5), ValueError, "poses", "(1, 2)"),
]


@pytest.mark.parametrize(("call", "error", "argument", "value"), VALIDATION_CASES)
def test_invalid_arguments_raise_named_errors(call, error, argument, value):
    with pytest.raises(error) as caught:
        call()
    message = str(caught.value)
    assert argument in message
    assert value in message


def test_numpy_integer_and_float_scalars_are_accepted():
    np.random.seed(1)
    assert misc.generate_initial_conditions(np.int64(3), np.float64(0.3)).shape == (3, 3)
    assert graph.completeGL(np.int32(3)).shape == (3, 3)
    assert graph.topological_neighbors(graph.lineGL(3), np.int64(1)).tolist() == [0, 2]
    with pytest.raises(AssertionError):
        rps_misc.generate_initial_conditions(np.int64(3))


def test_shim_never_imports_rps():
    code = (
        "import sys\n"
        "import robotarium_shim.rps.utilities.transformations\n"
        "import robotarium_shim.rps.utilities.misc\n"
        "import robotarium_shim.rps.utilities.controllers\n"
        "import robotarium_shim.rps.utilities.graph\n"
        "bad = sorted(m for m in sys.modules if m == 'rps' or m.startswith('rps.'))\n"
        "assert not bad, bad\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stderr
