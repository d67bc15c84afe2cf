"""Faults and bad inputs a user hits with `hetcov run`: nothing computed is lost, nothing is
silently wrong, every user error is one clear line."""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from controllers.config import ScenarioError, team_fit_warnings  # noqa: E402
from robotarium_shim.app import experiment, figures  # noqa: E402
from robotarium_shim.app.cli import main, solver_output_to_stderr  # noqa: E402
from robotarium_shim.app.experiment import OutputError, run_experiment  # noqa: E402
from robotarium_shim.app.scenario_io import load_scenario  # noqa: E402
from robotarium_shim.backends.sim import SimBackend  # noqa: E402
from robotarium_shim.rps.robotarium import Robotarium  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
HETCOV = [sys.executable, "-m", "robotarium_shim.app.cli"]


class ExitingBackend(SimBackend):
    """A backend that calls sys.exit during ``advance`` of step ``at``."""

    def __init__(self, *args, at, **kwargs):
        super().__init__(*args, **kwargs)
        self.at, self.count = at, 0

    def advance(self):
        self.count += 1
        if self.count == self.at:
            sys.exit(3)
        super().advance()


def factory_with(backend_type, **options):
    def factory(**kwargs):
        return Robotarium(backend=backend_type(kwargs["initial_conditions"], **options), **kwargs)

    return factory


def metrics_of(out: Path) -> dict:
    return json.loads((out / "metrics.json").read_text())


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_keep_what_was_logged(tmp_path, sig):
    out = tmp_path / "o"
    proc = subprocess.Popen([*HETCOV, "run", "--steps", "100000", "--quiet", "--out", str(out)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    deadline = time.monotonic() + 60
    while not (out / "scenario.toml").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(4.0)  # some steps (the issue's `sleep 4`)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    m = metrics_of(out)
    assert m["completed"] is False and m["error"] == f"interrupted ({sig.name})"
    assert 0 < m["steps"] < 100000
    assert np.load(out / "trajectory.npz")["cost"].shape == (m["steps"],)
    assert (out / "snapshots.png").exists()


def test_system_exit_in_a_backend_keeps_what_was_logged(tmp_path):
    result = run_experiment(load_scenario("paper"), tmp_path, steps=30, progress=False,
                            robotarium_factory=factory_with(ExitingBackend, at=8))  # fmt: skip
    m = metrics_of(tmp_path)
    assert m["completed"] is False and m["error"].startswith("SystemExit(3)")
    assert m["steps"] == 7
    arrays = np.load(tmp_path / "trajectory.npz")
    # every per-step array has one entry per logged step, the step time included
    assert {arrays[k].shape[0] for k in arrays.files} == {7}
    assert result.metrics["steps"] == 7


def test_a_full_disk_keeps_metrics_and_reports_what_was_not_written(tmp_path):
    out = tmp_path / "o"

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG)
        resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))

    run = subprocess.run([*HETCOV, "run", "--steps", "400", "--quiet", "--out", str(out)],
                         cwd=ROOT, capture_output=True, text=True, preexec_fn=limit, timeout=300)  # fmt: skip
    assert run.returncode == 1
    m = metrics_of(out)
    assert m["completed"] is True and "trajectory.npz" in m["write_errors"]
    assert "could not write" in run.stderr and "trajectory.npz" in run.stderr
    assert not (out / "trajectory.npz").exists()
    assert not list(out.glob("*.tmp*"))  # no truncated temporary file left behind
    assert "Traceback" not in run.stderr


def test_an_unwritable_output_folder_is_refused_before_the_first_step(tmp_path, monkeypatch):
    steps = []
    monkeypatch.setattr(experiment.CoverageTracker, "plan",
                        lambda self, *a, **k: steps.append(1))  # fmt: skip

    def refuse(self, data):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(Path, "write_bytes", refuse)
    with pytest.raises(OutputError, match="cannot write there"):
        run_experiment(load_scenario("paper"), tmp_path / "o", steps=5, progress=False)
    assert steps == []


def test_out_an_existing_file_is_one_clear_line(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("x")
    assert main(["run", "--steps", "3", "--quiet", "--out", str(target)]) == 2
    err = capsys.readouterr().err
    assert err.strip() == f"hetcov: --out {target}: exists and is not a folder"


def test_a_second_ctrl_c_while_drawing_skips_the_remaining_figures(tmp_path, monkeypatch):
    calls = []

    def interrupted(path, scenario, arrays):
        calls.append(path.name)
        raise KeyboardInterrupt

    names = [name for name, _ in figures.FIGURES]
    monkeypatch.setattr(figures, "FIGURES", (figures.FIGURES[0], (names[1], interrupted),
                                             *figures.FIGURES[2:]))  # fmt: skip
    result = run_experiment(load_scenario("paper"), tmp_path, steps=10, progress=False)
    assert (tmp_path / names[0]).exists()
    assert set(result.write_errors) == set(names[1:])
    assert metrics_of(tmp_path)["write_errors"] == result.write_errors
    assert (tmp_path / "metrics.json").exists() and (tmp_path / "trajectory.npz").exists()


def test_a_run_failing_at_step_0_leaves_no_old_figures(tmp_path, capsys):
    for name in ("snapshots.png", "cost.png", "metrics.json", "trajectory.npz"):
        (tmp_path / name).write_bytes(b"old")

    class Broken(SimBackend):
        def advance(self):
            raise ConnectionError("no robots")

    run_experiment(load_scenario("paper"), tmp_path, steps=5, progress=False,
                   robotarium_factory=factory_with(Broken))  # fmt: skip
    assert not (tmp_path / "snapshots.png").exists() and not (tmp_path / "cost.png").exists()
    assert metrics_of(tmp_path)["steps"] == 0


def test_cli_lists_only_the_files_it_wrote(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(figures, "FIGURES", ())
    assert main(["run", "--steps", "4", "--quiet", "--out", str(tmp_path)]) == 0
    line = [s for s in capsys.readouterr().out.splitlines() if s.startswith("wrote into")][0]
    assert line.endswith("scenario.toml, metrics.json, trajectory.npz")


def test_non_utf8_and_unreadable_scenarios_are_scenario_errors(tmp_path, capsys):
    bad = tmp_path / "latin1.toml"
    bad.write_bytes('[meta]\nname = "caf\xe9"\n'.encode("latin-1"))
    with pytest.raises(ScenarioError, match="not UTF-8"):
        load_scenario(bad)
    assert main(["run", "--scenario", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "Traceback" not in capsys.readouterr().err
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(folder)


def test_seed_and_steps_errors_name_the_option(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", "--seed", "-1"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "argument --seed: must be a non-negative integer (0, 1, 2, ...), got '-1'" in err
    with pytest.raises(SystemExit):
        main(["run", "--steps", "0"])
    err = capsys.readouterr().err
    assert "argument --steps: must be a positive integer (1, 2, 3, ...), got '0'" in err


def test_coincident_initial_positions_name_the_robots_as_the_file_numbers_them(tmp_path):
    text = (ROOT / "robotarium_shim/app/scenarios/paper.toml").read_text()
    text = text.replace("initial_pose = [0.0, -0.85, 0.0]", "initial_pose = [-1.4, -0.8, 0.3]")
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=r"robots\[0\] and robots\[2\] \(robots 1 and 3\)"):
        load_scenario(path)


def test_a_team_that_cannot_fit_is_warned_about(tmp_path, capsys):
    text = (ROOT / "robotarium_shim/app/scenarios/paper.toml").read_text()
    block = text[text.index("[[robots]]") : text.index("# (paper) coordinated turn")]
    robots = []
    for k in range(30):
        x, y = -1.4 + 0.2 * (k % 15), -0.8 + 1.4 * (k // 15)
        robots.append(f'[[robots]]\nkind = "aerial"\nsensing_radius = 0.7\nnoise_eta = 0.7\n'
                      f"initial_pose = [{x:.2f}, {y:.2f}, 0.0]\n")  # fmt: skip
    path = tmp_path / "crowd.toml"
    path.write_text(text.replace(block, "\n".join(robots) + "\n"))
    scenario = load_scenario(path)
    assert (
        team_fit_warnings(scenario)
        and "30 robots cannot keep 0.6 m apart" in team_fit_warnings(scenario)[0]
    )
    assert team_fit_warnings(load_scenario("paper")) == []
    main(["run", "--scenario", str(path), "--steps", "5", "--quiet", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert "warning: 30 robots cannot keep 0.6 m apart" in err
    assert "safety filter found no safe solution" in err


def test_native_output_during_a_run_goes_to_stderr(capfd):
    with solver_output_to_stderr():
        os.write(1, b"Polishing not needed\n")
    print("summary")
    out, err = capfd.readouterr()
    assert out == "summary\n" and "Polishing not needed" in err


def test_a_non_finite_sensor_sample_is_skipped_and_counted_in_the_metrics(tmp_path, monkeypatch):
    from vehicles.targets import VirtualTargets

    real_measure = VirtualTargets.measure
    calls = {"n": 0}

    def measure(self, rng, sensors, model):
        out = real_measure(self, rng, sensors, model)
        if out and calls["n"] == 0:  # the first sample anybody takes
            calls["n"] += 1
            out[0] = type(out[0])(out[0].target, out[0].robot, out[0].z * np.nan, out[0].distance)
        return out

    monkeypatch.setattr(VirtualTargets, "measure", measure)
    m = run_experiment(load_scenario("paper"), tmp_path, steps=300, progress=False,
                       figures=False).metrics  # fmt: skip
    assert m["completed"] and m["rejected_measurements"] == 1
    assert all(np.isfinite(m["nees"]))
