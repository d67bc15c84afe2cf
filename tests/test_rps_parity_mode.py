# The legacy global generators are what rps uses and what is under test here.
# ruff: noqa: NPY002
"""The default (parity) mode of the rps utilities against the real PyPI classic rps, and the
2.x behaviours it switches to for 2.x scripts.

The classic certificates must give what rps gives, loose cvxopt iterate and all (1e-9),
actuator limits exceeded included; the 2.x ones are checked against rps 2.x's recorded
example runs in ``tests/test_rps_examples_parity.py`` (slow tier).
"""

from __future__ import annotations

import contextlib
import io
import random
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import rps.utilities.barrier_certificates as rbc
import rps.utilities.transformations as rtr
from hypothesis import given, settings
from hypothesis import strategies as st

from robotarium_shim.rps import defaults
from robotarium_shim.rps.robotarium import Robotarium
from robotarium_shim.rps.utilities import barrier_certificates as sbc
from robotarium_shim.rps.utilities import controllers, transformations

ROOT = Path(__file__).resolve().parent.parent


@st.composite
def team(draw, n_min=2, n_max=6):
    """Poses of robots at least 0.2 m apart inside the arena, and nominal commands."""
    n = draw(st.integers(n_min, n_max))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    while True:
        xy = rng.uniform([-1.3, -0.8], [1.3, 0.8], size=(n, 2))
        gaps = np.linalg.norm(xy[:, None] - xy[None], axis=2) + np.eye(n)
        if gaps.min() > 0.2:
            break
    poses = np.vstack((xy.T, rng.uniform(-np.pi, np.pi, n)))
    return poses, rng.uniform(-0.3, 0.3, size=(2, n))


@settings(max_examples=25, deadline=None)
@given(team())
def test_classic_certificates_are_rps_own_loose_qp(data):
    poses, commands = data
    for name in (
        "create_single_integrator_barrier_certificate",
        "create_single_integrator_barrier_certificate_with_boundary",
    ):
        ours = getattr(sbc, name)()(commands.copy(), poses[:2])
        theirs = getattr(rbc, name)()(commands.copy(), poses[:2].copy())
        np.testing.assert_allclose(ours, theirs, atol=1e-9, rtol=0)
    for name in (
        "create_unicycle_barrier_certificate",
        "create_unicycle_barrier_certificate_with_boundary",
    ):
        ours = getattr(sbc, name)()(commands, poses)
        theirs = getattr(rbc, name)()(commands.copy(), poses.copy())
        np.testing.assert_allclose(ours, theirs, atol=1e-9, rtol=0)


def test_parity_certificates_exceed_the_wheels_as_rps_does_and_improved_ones_do_not():
    poses = np.array([[0.0, 0.3], [0.0, 0.0], [np.pi / 2, -np.pi / 2]])
    request = np.array([[0.2, 0.2], [4.0, -4.0]])  # fast turns: wheels beyond 12.5 rad/s

    def fastest_wheel(dxu):
        return np.max(
            np.abs(np.vstack((2 * dxu[0] - 0.105 * dxu[1], 2 * dxu[0] + 0.105 * dxu[1])) / 0.032)
        )

    parity = sbc.create_unicycle_barrier_certificate()(request, poses)
    assert fastest_wheel(parity) > 12.5
    with defaults.using(improved=True):
        improved = sbc.create_unicycle_barrier_certificate()(request, poses)
    assert fastest_wheel(improved) <= 12.5


def test_classic_and_2x_turn_maps():
    poses = np.array([[0.0, 0.0], [0.0, 0.0], [-2.5, 0.3]])
    zero = np.zeros((2, 2))
    # classic: atan2 of signed zeros, as rps computes it (2 * limit for this heading)
    ours = transformations.create_si_to_uni_dynamics()(zero, poses)
    np.testing.assert_array_equal(ours, rtr.create_si_to_uni_dynamics()(zero, poses))
    request = np.array([[0.1, -0.05], [0.2, 0.1]])
    gain = 0.6
    classic = transformations.create_si_to_uni_dynamics(gain)(request, poses)
    np.testing.assert_allclose(
        classic, rtr.create_si_to_uni_dynamics(gain)(request, poses), rtol=1e-12
    )
    mapping = transformations.create_si_to_uni_mapping()[0]
    np.testing.assert_allclose(np.abs(mapping(np.array([[0.0], [0.5]]), poses[:, :1]))[1], np.pi)
    with defaults.using(generation="2.x"):
        gen2 = transformations.create_si_to_uni_dynamics(gain)(request, poses)
        uncapped = transformations.create_si_to_uni_mapping()[0](
            np.array([[0.0], [0.5]]), np.zeros((3, 1))
        )
        step = controllers.create_si_position_controller()(
            np.zeros((2, 1)), np.array([[0.1], [0.0]])
        )
    theta = poses[2]
    along = np.cos(theta) * request[0] + np.sin(theta) * request[1]
    across = -np.sin(theta) * request[0] + np.cos(theta) * request[1]
    np.testing.assert_allclose(gen2[1], np.pi * np.arctan2(across, along) / (np.pi / 2))
    assert np.max(np.abs(gen2[1] - classic[1]) / np.abs(classic[1])) > 0.05  # 9% here
    assert uncapped[1, 0] == pytest.approx(10.0)  # 0.5 / 0.05, no pi cap in 2.x
    assert step[0, 0] == pytest.approx(0.08)  # 2.x gain 0.8


def test_2x_sensors_draw_rps_noise_from_the_global_stream():
    def run(improved):
        np.random.seed(3)
        random.seed(3)
        with defaults.using(improved=improved):
            r = Robotarium(
                number_of_robots=2,
                initial_conditions=np.array([[0.0, 0.5], [0.0, 0.0], [0.0, 0.0]]),
                skip_initialization=True,
                sim_in_real_time=False,
            )
        r.get_poses()
        r.set_velocities(np.arange(2), np.array([[0.1, 0.1], [0.0, 0.5]]))
        r.step()
        return r.get_gyros(), np.random.rand()

    noisy, after_noisy = run(False)
    exact, after_exact = run(True)
    assert np.all(noisy != exact) and np.allclose(noisy, exact, atol=0.02)
    assert after_noisy != after_exact  # per step rps draws 2N + 3N + 3N + 3N + N numbers
    np.random.seed(3)
    random.seed(3)
    random.sample(range(22), 2)  # what the constructor draws: the charger slots
    np.random.randn(2, 2)  # encoders
    np.random.randn(3, 2)  # accelerometer
    np.testing.assert_allclose(
        noisy[:, 0] - exact[:, 0], [0.001663, 0.001216, 0.002372] * np.random.randn(3, 2)[:, 0]
    )


def _cli_run(script, cwd):
    return subprocess.run(
        [sys.executable, "-m", "robotarium_shim.app.cli", "robotarium", "run", str(script)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env={"PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin"},
        timeout=120,
    )


def test_rps_examples_private_helpers_and_star_imports(tmp_path):
    """Each generation's names, as its rps has them: 2.x's private ``_solve_qp`` and
    ``rps.examples``; classic's ``plt`` leaking through ``from rps.utilities.misc import *``;
    a 2.x-only name in a classic script fails as it fails in classic rps."""
    helper = tmp_path / "examples" / "state" / "helper.py"
    helper.parent.mkdir(parents=True)
    helper.write_text("VALUE = 42\n")
    script = tmp_path / "examples" / "state" / "run.py"
    script.write_text(
        textwrap.dedent(
            """
            from rps.examples.state.helper import VALUE
            from rps.utilities.barrier_certificates import _solve_qp
            from rps.utilities.misc import *
            v = _solve_qp(1, np.array([[0.3], [0.0]]), np.array([[1.0, 0.0]]), np.array([0.1]))
            print(VALUE, round(float(v[0, 0]), 2), "plt" in dir())
            """
        )
    )
    done = _cli_run(script, tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["42", "0.1", "False"]
    assert "as rps 2.x: it uses rps.utilities.barrier_certificates._solve_qp" in done.stderr
    classic = tmp_path / "classic.py"
    classic.write_text("from rps.utilities.misc import *\nprint(plt.__name__, at_pose.__name__)\n")
    done = _cli_run(classic, tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["matplotlib.pyplot", "at_pose"]
    mixed = tmp_path / "mixed.py"
    mixed.write_text(
        "from rps.utilities.misc import at_pose\n"
        "from rps.utilities.barrier_certificates import create_si_barrier_certificate\n"
    )
    done = _cli_run(mixed, tmp_path)
    assert done.returncode == 2
    assert "choose one with --generation classic or --generation 2.x" in done.stderr
    forced = subprocess.run(
        [sys.executable, "-m", "robotarium_shim.app.cli", "robotarium", "run",
         "--generation", "classic", str(mixed)],
        capture_output=True, text=True, cwd=tmp_path,
        env={"PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin"}, timeout=120,
    )  # fmt: skip
    assert forced.returncode == 1
    assert "ImportError: cannot import name 'create_si_barrier_certificate'" in forced.stderr


def test_2x_start_up_drive_reaches_the_initial_conditions_with_rps_draws():
    np.random.seed(5)
    random.seed(5)
    with contextlib.redirect_stdout(io.StringIO()):
        r = Robotarium(number_of_robots=4, sim_in_real_time=False, generation="2.x")
    x = r.get_poses()
    error = np.linalg.norm(x[:2] - r.initial_poses[:2], axis=0)
    assert np.all(error <= 0.05) and 10 < r.iterations < 3000
