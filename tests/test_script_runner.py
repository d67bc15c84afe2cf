"""``hetcov robotarium run``: the rps alias, the runner, and the example scripts.

The example scripts in ``tests/robotarium_scripts`` run unchanged through the CLI;
the classic ones also run under the real PyPI rps (in a subprocess, no shim) and
must give the same poses at every step, or -- for the barrier script, whose
certificate is solved differently (see ROBOTARIUM.md) -- reach the same goals.
"""

import ast
import contextlib
import importlib
import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rps.robotarium as real_robotarium

from robotarium_shim.app.cli import main
from robotarium_shim.rps import defaults
from robotarium_shim.rps.rps_alias import RpsAlias, shim_module_name
from robotarium_shim.rps.script_runner import detect_generation, run_script

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / "tests" / "robotarium_scripts"
CLASSIC = ["classic_consensus", "classic_go_to_pose", "classic_barriers"]
GEN2 = ["gen2_go_to_pose", "gen2_formation"]


# ------------------------------------------------------------------ the alias


def test_alias_maps_rps_to_the_shim_and_restores_the_real_modules():
    before = {k: m for k, m in sys.modules.items() if k == "rps" or k.startswith("rps.")}
    assert sys.modules["rps.robotarium"] is real_robotarium
    finders = list(sys.meta_path)
    with RpsAlias():
        misc = importlib.import_module("rps.utilities.misc")
        assert misc is importlib.import_module("robotarium_shim.rps.utilities.misc")
        assert misc.__spec__.name == "robotarium_shim.rps.utilities.misc"
        assert importlib.import_module("rps").__name__ == "robotarium_shim.rps"
        abc = importlib.import_module("rps.robotarium_abc")
        assert (
            abc.ARobotarium
            is abc.RobotariumABC
            is importlib.import_module("rps.robotarium").Robotarium
        )
        from rps.utilities.barrier_certificates import create_uni_barrier_certificate  # noqa: F401

        with pytest.raises(ModuleNotFoundError, match="rps.utilities.sensors"):
            importlib.import_module("rps.utilities.sensors")
        with pytest.raises(RuntimeError, match="already installed"):
            RpsAlias().install()
    after = {k: m for k, m in sys.modules.items() if k == "rps" or k.startswith("rps.")}
    assert after == before
    assert sys.meta_path == finders


@pytest.mark.parametrize(
    ("name", "target"),
    [
        ("rps", "robotarium_shim.rps"),
        ("rps.robotarium", "robotarium_shim.rps.robotarium"),
        ("rps.utilities.graph", "robotarium_shim.rps.utilities.graph"),
        (
            "rps.utilities.barrier_certificates2",
            "robotarium_shim.rps.utilities.barrier_certificates2",
        ),
        ("rps.utilities.uni_ekf", None),
        ("rps.examples", None),
        ("rpsx", None),
    ],
)
def test_alias_table(name, target):
    assert shim_module_name(name) == target


@pytest.mark.parametrize(
    ("source", "generation"),
    [
        ("r = Robotarium()\nr.debug()\n", "2.x"),
        ("r.debug ()", "2.x"),
        ("r.call_at_scripts_end()\n", "classic"),
        ("# r.debug()\nr.call_at_scripts_end()", "classic"),
        ("", "classic"),
        # what the script uses, not only .debug(
        ("import rps.robotarium as rb\nr = rb.Robotarium(number_of_robots=2)\nv = r.MAX_LINEAR_VELOCITY\n", "2.x"),
        ("from rps.utilities.misc import create_at_position\n", "2.x"),
        ("import rps.utilities.graph as graph\nL = graph.cycle_GL(4)\n", "classic"),
        ("from rps.utilities.misc import *\nx = at_pose\n", "classic"),
        ("from rps.robotarium import Robotarium\nr = Robotarium(number_of_robots=2)\ngetattr(r, 'debug')()\n", "2.x"),
        ("import rps.robotarium as rb\nr = rb.Robotarium(number_of_robots=2, skip_initialization=True)\n", "2.x"),
        ("import rps.robotarium as rb\nr = rb.Robotarium(2, False)\n", "classic"),
        ("import rps.utilities.sensors\n", "2.x"),
        # written for either: guarded uses are no evidence
        ("import rps.robotarium as rb\nr = rb.Robotarium(number_of_robots=2)\n"
         "if hasattr(r, 'debug'):\n    r.debug()\nelse:\n    r.call_at_scripts_end()\n", "classic"),
        ("import rps.robotarium as rb\nr = rb.Robotarium(number_of_robots=2)\n"
         "try:\n    r.debug()\nexcept AttributeError:\n    r.call_at_scripts_end()\n", "classic"),
        ("import logging\nlogging.debug('a message')\nr.call_at_scripts_end()\n", "classic"),
        # names of both: ambiguous
        ("r.debug()\nr.call_at_scripts_end()\n", None),
    ],
)  # fmt: skip
def test_generation_is_detected_from_the_source(source, generation):
    found = detect_generation(source)
    assert found.generation == generation, found
    assert found.reason


# ------------------------------------------------------------------ the runner

PROBE = """
import os, sys
import numpy as np
import rps.robotarium as robotarium
r = robotarium.Robotarium(number_of_robots=1, show_figure=True, sim_in_real_time=True,
                          initial_conditions=np.zeros((3, 1)))
seen = dict(cwd=os.getcwd(), path0=sys.path[0], argv=list(sys.argv), kind=type(r).__name__,
            generation=getattr(r, "generation", None), figure=r.show_figure,
            real_time=r.sim_in_real_time, name=__name__)
if "--fail" in sys.argv:
    raise KeyError("script failed")
if "--exit" in sys.argv:
    sys.exit(3)
r.call_at_scripts_end()
"""


def test_a_failing_script_shows_its_own_traceback(tmp_path):
    """As ``python script.py`` shows it: from the script's frame on, no hetcov or runpy
    frame, exit status 1."""
    script = tmp_path / "fails.py"
    script.write_text("def inner():\n    raise KeyError('nope')\n\ninner()\n")
    done = subprocess.run(
        [sys.executable, "-m", "robotarium_shim.app.cli", "robotarium", "run", str(script)],
        capture_output=True, text=True, cwd=tmp_path, timeout=120,
        env={**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"},
    )  # fmt: skip
    python = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path, timeout=60
    )
    assert done.returncode == 1 == python.returncode
    traceback_lines = done.stderr[done.stderr.index("Traceback") :]
    assert traceback_lines == python.stderr
    assert "runpy" not in done.stderr and "robotarium_shim" not in done.stderr


def test_runner_sets_up_and_restores_the_process(tmp_path):
    script = tmp_path / "probe.py"
    script.write_text(PROBE)
    cwd, path, argv = os.getcwd(), list(sys.path), list(sys.argv)
    with contextlib.redirect_stdout(io.StringIO()):
        g = run_script(script, ["a", "b"], no_figure=True, no_real_time=True)
    assert g["seen"] == {
        "cwd": str(tmp_path),
        "path0": str(tmp_path),
        "argv": [str(script), "a", "b"],
        "kind": "Robotarium",
        "generation": "classic",
        "figure": False,
        "real_time": False,
        "name": "__main__",
    }
    with pytest.raises(KeyError, match="script failed"):
        run_script(script, ["--fail"], no_figure=True)
    assert (os.getcwd(), sys.path, sys.argv) == (cwd, path, argv)
    assert sys.modules["rps.robotarium"] is real_robotarium
    assert defaults.current() == defaults.RobotariumDefaults()


def test_cli_exit_codes(tmp_path, capsys):
    script = tmp_path / "probe.py"
    script.write_text(PROBE)
    assert main(["robotarium", "run", "--no-figure", str(script)]) == 0
    assert "DEBUG OUTPUT" in capsys.readouterr().out
    assert main(["robotarium", "run", "--no-figure", str(script), "--exit"]) == 3
    assert main(["robotarium", "run", "--no-figure", str(script), "--fail"]) == 1
    assert "KeyError: 'script failed'" in capsys.readouterr().err
    assert main(["robotarium", "run", str(tmp_path / "missing.py")]) == 2
    assert "no such Robotarium script" in capsys.readouterr().err
    g = run_script(script, generation="2.x", backend="rps", no_figure=True)
    assert g["seen"]["kind"] == "RealRobotarium"


# ------------------------------------------------------------------ the example scripts

ALLOWED_IMPORTS = {"numpy", "os", "random", "math", "time"}
UTILITIES = """
create_unicycle_barrier_certificate_with_boundary create_uni_barrier_certificate_with_boundary
create_si_to_uni_mapping create_si_to_uni_dynamics create_si_to_uni_dynamics_with_backwards_motion
create_uni_to_si_dynamics generate_initial_conditions generate_initial_poses generate_random_poses
at_pose create_at_pose create_si_position_controller create_clf_unicycle_position_controller
create_uni_position_controller create_clf_unicycle_pose_controller
create_hybrid_unicycle_pose_controller create_pose_controller_clf create_pose_controller_hybrid
create_pose_parking_controller_clf create_pose_parking_controller_hybrid cycle_GL cycleGL lineGL
completeGL random_connectedGL randomGL topological_neighbors delta_disk_neighbors
""".split()


def test_example_scripts_use_only_what_the_robotarium_has_and_cover_every_utility():
    called = set()
    for path in SCRIPTS.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom):
                names = (
                    [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module]
                )
                for name in names:
                    assert name.split(".")[0] in ALLOWED_IMPORTS | {"rps"}, (path.name, name)
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
                called.add(node.func.id)
    assert set(UTILITIES) <= called, sorted(set(UTILITIES) - called)


@pytest.fixture(scope="module")
def real_rps_traces(tmp_path_factory):
    """Each classic script under the real PyPI rps, no shim, in parallel subprocesses."""
    out = tmp_path_factory.mktemp("real")
    env = {**os.environ, "MPLBACKEND": "Agg"}
    env.pop("PYTHONPATH", None)  # the real rps only
    jobs = {}
    for name in CLASSIC:
        env_i = {**env, "HETCOV_SCRIPT_TRACE": str(out / f"{name}.npy")}
        jobs[name] = subprocess.Popen(
            [sys.executable, str(SCRIPTS / f"{name}.py")],
            cwd=out,
            env=env_i,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
    results = {}
    for name, job in jobs.items():
        stdout, stderr = job.communicate(timeout=300)
        assert job.returncode == 0, stderr
        results[name] = (np.load(out / f"{name}.npy"), stdout)
    return results


def run_cli(name, tmp_path, *options, env_name="HETCOV_SCRIPT_TRACE", suffix=".npy"):
    target = tmp_path / f"{name}{suffix}"
    os.environ[env_name] = str(target)
    try:
        with contextlib.redirect_stdout(io.StringIO()) as out:
            code = main(["robotarium", "run", *options, str(SCRIPTS / f"{name}.py")])
    finally:
        del os.environ[env_name]
    assert code == 0
    return np.load(target), out.getvalue()


def report_of(stdout):
    return [
        line for line in stdout[stdout.index("##### DEBUG OUTPUT") :].splitlines() if line.strip()
    ]


@pytest.mark.parametrize("name", ["classic_consensus", "classic_go_to_pose"])
def test_classic_scripts_give_the_same_poses_as_the_real_rps(name, real_rps_traces, tmp_path):
    theirs, their_out = real_rps_traces[name]
    ours, our_out = run_cli(name, tmp_path)
    assert ours.shape == theirs.shape
    np.testing.assert_allclose(ours, theirs, atol=1e-9, rtol=0)
    assert report_of(our_out) == report_of(their_out)  # same error counts, same text


def test_consensus_under_the_rps_backend_is_the_real_rps_run(real_rps_traces, tmp_path):
    theirs, _ = real_rps_traces["classic_consensus"]
    ours, _ = run_cli("classic_consensus", tmp_path, "--backend", "rps")
    np.testing.assert_array_equal(ours, theirs)


def test_barrier_script_in_parity_mode_is_the_real_rps_run(real_rps_traces, tmp_path):
    """By default the certificate is rps's own QP with rps's loose cvxopt settings: the
    same path and the same report (actuator warnings included) as the real rps."""
    theirs, their_out = real_rps_traces["classic_barriers"]
    ours, our_out = run_cli("classic_barriers", tmp_path)
    np.testing.assert_allclose(ours, theirs, atol=1e-6, rtol=0)
    assert report_of(our_out) == report_of(their_out)
    assert "actuator limits were exceeded" in our_out


def test_barrier_script_reaches_the_same_goals_as_the_real_rps(real_rps_traces, tmp_path):
    """``--improved``: the certificate binds while the robots pass each other, and the
    shim's exact QP with wheel rows and rps's loose cvxopt solve give different commands
    there, so the paths differ; the end points do not: both runs reach the goals (5 cm)
    safely."""
    theirs, _ = real_rps_traces["classic_barriers"]
    ours, our_out = run_cli("classic_barriers", tmp_path, "--improved")
    goals = np.array([[1.0, -1.0, 0.2, -0.25], [-0.05, 0.05, 0.7, -0.7]])
    for trace in (ours, theirs):
        assert np.max(np.linalg.norm(trace[-1, :2] - goals, axis=0)) < 0.05
        gaps = [
            np.linalg.norm(trace[:, :2, i] - trace[:, :2, j], axis=1).min()
            for i in range(4)
            for j in range(i + 1, 4)
        ]
        assert min(gaps) > 0.15
    np.testing.assert_allclose(ours[-1, :2], theirs[-1, :2], atol=0.1)
    assert "No errors in your simulation!" in our_out  # the wheel rows: no actuator errors


def test_gen2_go_to_pose_script(tmp_path):
    result, out = run_cli(
        "gen2_go_to_pose",
        tmp_path,
        "--no-real-time",
        "--improved",
        env_name="HETCOV_SCRIPT_RESULT",
        suffix=".npz",
    )
    assert "Initializing 4 robots to initial conditions..." in out
    assert (
        "No errors or warnings in your simulation!  Your script will run on the Robotarium!" in out
    )
    x, chargers = result["poses"], result["chargers"]
    assert np.max(np.linalg.norm(x[:2] - chargers[:2], axis=0)) < 0.05
    assert result["seen"].all()
    d = result["distances"]
    assert d.shape == (7, 4) and np.all((d == -1) | ((d >= 0) & (d < 1.2)))
    assert result["encoders"].dtype == np.int32 and np.any(result["encoders"] != 0)


def test_gen2_formation_script_in_a_subprocess(tmp_path):
    target = tmp_path / "formation.npz"
    env = {**os.environ, "HETCOV_SCRIPT_RESULT": str(target), "MPLBACKEND": "Agg"}
    env["PYTHONPATH"] = str(ROOT)
    done = subprocess.run(
        [sys.executable, "-m", "robotarium_shim.app.cli", "robotarium", "run", "--no-real-time",
         "--improved", str(SCRIPTS / "gen2_formation.py")],
        env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "at the final poses: True" in done.stdout
    assert "No errors or warnings in your simulation!" in done.stdout
    result = np.load(target)
    np.testing.assert_allclose(result["poses"][:2], result["final"][:2], atol=0.05)


# the other own scripts run against their recorded results in tests/test_rps_own_parity.py
OWN_CLASSIC = [
    ROOT / "tests" / "parity" / "own" / "classic" / f"{name}.py"
    for name in ("several_objects", "live_poses")
]


@pytest.mark.parametrize("script", OWN_CLASSIC, ids=[p.name for p in OWN_CLASSIC])
def test_own_classic_scripts_print_what_the_pypi_rps_prints(script, tmp_path):
    """Live oracle, the installed PyPI classic rps: the same output line for line -- the
    shared error dict of several objects, ``r._errors`` read by the script, the live pose
    array and the in-place clipping, one report per end-of-run call."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    env.pop("PYTHONPATH", None)
    real = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path, env=env,
        timeout=120,
    )  # fmt: skip
    assert real.returncode == 0, real.stderr
    ours = subprocess.run(
        [sys.executable, "-m", "robotarium_shim.app.cli", "robotarium", "run", "--no-real-time",
         str(script)],
        capture_output=True, text=True, cwd=tmp_path, env={**env, "PYTHONPATH": str(ROOT)},
        timeout=120,
    )  # fmt: skip
    assert ours.returncode == 0, ours.stderr
    assert ours.stdout == real.stdout
    assert "as rps classic" in ours.stderr


REPORTS_ITS_SETTINGS = """
import json, sys
import rps.robotarium as robotarium
r = robotarium.Robotarium(number_of_robots=2, show_figure=True, sim_in_real_time=True)
print(json.dumps({"argv": sys.argv[1:], "real_time": r.sim_in_real_time,
                  "figure": r.show_figure}))
"""


@pytest.mark.parametrize(("after", "real_time", "figure", "argv"), [
    (["--no-figure", "--no-real-time"], False, False, []),  # as the README writes it
    (["--no-real-time", "--", "--my-flag", "3"], False, True, ["--my-flag", "3"]),
    (["7", "--no-figure"], True, False, ["7"]),
    (["--", "--no-figure"], True, True, ["--no-figure"]),  # after --: the script's
])  # fmt: skip
def test_hetcov_options_after_the_script_are_hetcovs(tmp_path, capsys, after, real_time,
                                                     figure, argv):  # fmt: skip
    script = tmp_path / "settings.py"
    script.write_text(REPORTS_ITS_SETTINGS)
    assert main(["robotarium", "run", str(script), *after]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report == {"argv": argv, "real_time": real_time, "figure": figure}


def test_an_option_close_to_hetcovs_goes_to_the_script_with_a_warning(tmp_path, capsys):
    script = tmp_path / "settings.py"
    script.write_text(REPORTS_ITS_SETTINGS)
    assert main(["robotarium", "run", str(script), "--no-figre", "--no-real-time"]) == 0
    captured = capsys.readouterr()
    report = json.loads(captured.out.strip().splitlines()[-1])
    assert report == {"argv": ["--no-figre"], "real_time": False, "figure": True}
    assert "passing --no-figre to the script" in captured.err
    assert "did you mean --no-figure?" in captured.err
    assert main(["robotarium", "run", str(script), "--my-flag"]) == 0  # nothing like hetcov's
    assert "passing" not in capsys.readouterr().err
