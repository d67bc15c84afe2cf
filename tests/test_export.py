"""`hetcov export robotarium`: a flat folder the Robotarium's upload form accepts, which runs
under the PyPI rps with only what the Robotarium provides, and reports a clean run."""

import ast
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from robotarium_shim.app.export import (
    ExportError,
    export_robotarium,
    flat_source,
    module_closure,
    python39_source,
    robotarium_source,
    scenario_source,
)
from robotarium_shim.app.scenario_io import load_scenario_with_source
from robotarium_shim.app.submission_check import ACCEPTED_EXTENSIONS
from tests.parity.record_return import runner

# Runs main.py as the Robotarium would, with an import hook that refuses everything the
# Robotarium does not have, and reports where the controller modules came from.
RUNNER = runner(
    """
    import json, hetcov_tracker, hetcov_scenario
    print("MODULES " + json.dumps([hetcov_tracker.__file__, hetcov_scenario.__file__]))
    """
)


def test_closure_has_the_controller_and_nothing_of_the_shim():
    mods = module_closure()
    assert (
        "controllers.tracker" in mods
        and "controllers.safety_filter" in mods
        and "vehicles.targets" in mods
    )
    assert "controllers.safety_filter_cvxpy" not in mods
    # of the shim only the run's records, metrics and files (shared with hetcov run)
    shim = {m for m in mods if m.startswith("robotarium_shim")}
    assert shim == {
        f"robotarium_shim.app.{m}"
        for m in ("atomic", "interrupts", "metrics", "run_files", "runlog")
    }


def test_sources_are_made_python39_compatible():
    assert python39_source("zip(a, b, strict=True)") == "zip(a, b)"
    assert python39_source("zip(a,\n    b,\n    strict=False,\n)") == "zip(a,\n    b,\n)"


def test_imports_are_rewritten_to_the_flat_names():
    text = "from controllers.cells import (\n    a,\n)\nimport numpy as np\nfrom vehicles.targets import b\n"
    assert flat_source(text) == (
        "from hetcov_cells import (\n    a,\n)\nimport numpy as np\nfrom hetcov_targets import b\n"
    )
    with pytest.raises(ExportError, match="x.py:1: only `from controllers.x import"):
        flat_source("import controllers.cells\n", "x.py")


def test_what_the_robotarium_lacks_is_stubbed_out():
    text = textwrap.dedent(
        """
        import numpy as np


        @staticmethod
        def fast():
            import osqp
            return osqp


        class Solver:
            def __init__(self):
                import cvxpy


        def fine():
            import scipy.sparse
            import hetcov_cells
        """
    )
    out = robotarium_source(text, {"hetcov_cells"})
    tree = ast.parse(out)
    names = [n.name for n in tree.body if not isinstance(n, ast.Import)]
    assert names == ["fast", "Solver", "fine"]
    namespace: dict = {}
    exec(compile(ast.Module([n for n in tree.body[:3]], []), "<stub>", "exec"), namespace)  # noqa: S102
    with pytest.raises(ImportError, match="fast needs osqp, which the Robotarium does not have"):
        namespace["fast"]()
    with pytest.raises(ImportError, match="Solver needs cvxpy"):
        namespace["Solver"]()
    assert "import scipy.sparse" in out and "@staticmethod" not in out
    with pytest.raises(
        ExportError, match="m.py:1: imports osqp, which the Robotarium does not have"
    ):
        robotarium_source("import osqp\n", set(), "m.py")


def test_the_scenario_module_holds_the_mapping_as_a_literal():
    _, mapping = load_scenario_with_source("paper")
    namespace: dict = {}
    exec(scenario_source(mapping, "paper"), namespace)  # noqa: S102
    assert namespace["SCENARIO"] == mapping
    with pytest.raises(ExportError, match="no Python literal"):
        scenario_source({"a": float("inf")}, "x")


def test_export_refuses_a_non_empty_folder(tmp_path):
    (tmp_path / "x").write_text("")
    with pytest.raises(FileExistsError, match="not empty"):
        export_robotarium("paper", tmp_path)


def test_exported_folder_is_flat_with_accepted_file_types_only(paper_export):
    out, files = paper_export
    assert sorted(files) == sorted(out.iterdir())
    assert all(f.is_file() and f.suffix in ACCEPTED_EXTENSIONS for f in files)
    names = {f.name for f in files}
    assert "main.py" in names and "hetcov_scenario.py" in names and "hetcov_tracker.py" in names
    assert all(n == "main.py" or n.startswith("hetcov_") for n in names)
    vermin = subprocess.run(
        [str(Path(sys.executable).parent / "vermin"), "-q", "--no-tips", "--violations", "-t=3.9-", str(out)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert vermin.returncode == 0, vermin.stdout + vermin.stderr


def test_exported_submission_runs_clean_under_pypi_rps_alone(paper_export, tmp_path):
    alone = tmp_path / "alone"
    alone.mkdir()
    for f in paper_export[1]:
        shutil.copy2(f, alone)
    env = dict(os.environ, HETCOV_SHOW_FIGURE="0", HETCOV_REAL_TIME="0", PYTHONPATH="")
    run = subprocess.run(
        [sys.executable, "-c", RUNNER],
        cwd=alone,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    assert "No errors in your simulation! Acceptance of your experiment is likely!" in run.stdout
    assert "Simulation had" not in run.stdout  # no boundary, collision or actuator lines
    modules = json.loads(run.stdout.split("MODULES ", 1)[1])
    assert all(str(alone) in path for path in modules)  # the copies, not hetcov's
    rmse = json.loads(run.stdout.split("final position RMSE per target (m):", 1)[1].splitlines()[0])
    assert all(e <= 0.05 for e in rmse)
    # its records, in the working folder, as the Robotarium returns them (no pickle)
    assert (
        run.stdout.startswith("hetcov start: export=") and "hetcov summary: completed" in run.stdout
    )
    steps = np.load(alone / "hetcov_steps_000.npy", allow_pickle=False)
    assert steps.shape == (1000,) and np.all(steps["run_id"] == steps["run_id"][0])
    assert np.load(alone / "hetcov_meta.npy", allow_pickle=False).dtype.kind == "U"


def test_cli_export_prints_the_files_and_checks_them(tmp_path, capsys, monkeypatch):
    from robotarium_shim.app import export
    from robotarium_shim.app.cli import main

    # the start-up estimate (three simulated 2.x drives) has its own tests
    monkeypatch.setattr(export, "startup_drive_steps", lambda scenario: [800, 1000])
    assert main(["export", "robotarium", "--out", str(tmp_path / "sub")]) == 0
    out = capsys.readouterr().out
    files = sorted((tmp_path / "sub").iterdir())
    size = sum(f.stat().st_size for f in files) / 1000
    assert f"wrote a Robotarium submission of {len(files)} files ({size:.1f} kB)" in out
    assert "rps: No errors in your simulation!" in out and "the Robotarium's rules are met" in out
    form = out.split("the Robotarium's experiment form:\n", 1)[1].splitlines()
    assert form[0] == "  number of robots: 5" and form[2] == "  main file: main.py"
    assert form[1].startswith("  estimated duration: 66 s (33 s for 1000 steps by the checking run")
    assert main(["export", "robotarium", "--out", str(tmp_path / "sub")]) == 2  # not empty any more
    assert main(["export", "robotarium", "--no-check", "--out", str(tmp_path / "b")]) == 0
    assert "checking it" not in capsys.readouterr().out
