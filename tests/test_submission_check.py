"""`hetcov robotarium check`: the paper's export passes; folders that break one of the
Robotarium's rules fail with that rule named."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from robotarium_shim.app import submission_check
from robotarium_shim.app.cli import main as cli
from robotarium_shim.app.submission_check import check_submission


def script(robots: str = "2", steps: int = 10, speed: float = 0.0, end: str = "r.call_at_scripts_end()",
           head: str = "") -> str:  # fmt: skip
    """A Robotarium script: two robots facing each other 0.6 m apart, driven at ``speed``."""
    return head + textwrap.dedent(
        f"""
        import numpy as np
        import rps.robotarium as robotarium

        poses = np.array([[-0.3, 0.3], [0.0, 0.0], [0.0, np.pi]])
        r = robotarium.Robotarium(number_of_robots={robots}, show_figure=False,
                                  initial_conditions=poses)
        for _ in range({steps}):
            r.get_poses()
            r.set_velocities(np.arange(2), np.array([[{speed}, {speed}], [0.0, 0.0]]))
            r.step()
        {end}
        """
    )


def folder(tmp_path: Path, files: dict[str, str]) -> Path:
    """A submission folder holding ``files`` (a name ending in / is a folder)."""
    out = tmp_path / "submission"
    out.mkdir(parents=True)
    for name, text in files.items():
        path = out / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return out


def test_the_paper_export_passes(paper_export, capsys):
    out, _ = paper_export
    assert cli(["robotarium", "check", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert not any(line.startswith("error:") for line in lines)
    assert "rps: No errors in your simulation! Acceptance of your experiment is likely!" in lines
    assert any("approximately" in line and line.startswith("rps: ") for line in lines)


@pytest.mark.slow  # real-time or heavy: moved to the slow tier to keep the fast one short
def test_the_paper_export_gets_the_real_verdicts_under_the_shim(paper_export):
    """Under the shim as each generation, the verdicts the real packages give the same
    folder: the PyPI classic rps and rps 2.x (run by hand: both say no errors and no
    warnings; the 2.x start-up drive from the chargers included)."""
    env = {"HETCOV_SHOW_FIGURE": "0", "HETCOV_REAL_TIME": "0"}
    report = check_submission(paper_export[0], simulator="shim", env=env, generation="both")
    assert report.ok, report.errors
    assert report.verdict[1] == (
        "No errors in your simulation! Acceptance of your experiment is likely!"
    )  # call_at_scripts_end()'s report
    assert report.verdict[2].startswith("Your simulation took approximately")  # debug()'s
    assert report.verdict[3] == (
        "No errors or warnings in your simulation!  Your script will run on the Robotarium!"
    )


def test_a_clean_script_passes_with_its_figure_and_helper_module(tmp_path):
    head = "from helper import SPEED\nimport helper\n"
    main = script(head=head).replace("show_figure=False", "show_figure=True")
    report = check_submission(folder(tmp_path, {"main.py": main, "helper.py": "SPEED = 0\n"}))
    assert report.ok, report.errors
    assert report.notes == []
    assert (
        report.verdict[-1]
        == "No errors in your simulation! Acceptance of your experiment is likely!"
    )


@pytest.mark.parametrize(
    ("files", "rule"),
    [
        ({"main.py": script(), "lib/util.py": ""}, "lib/: a folder; the Robotarium takes files only"),
        ({"main.py": script(), "config.json": "{}"}, "config.json: file type .json is not accepted"),
        ({"main.py": script(head="def solve():\n    import cvxpy.atoms\n")},
         "main.py: imports cvxpy, which the Robotarium does not have"),
        ({"main.py": script(head="from osqp import OSQP\n")},
         "main.py: imports osqp, which the Robotarium does not have"),
        ({"main.py": script(end="")}, "main.py: never calls call_at_scripts_end() (classic rps) or debug()"),
        ({"main.py": script(robots="N", head="N = 60")}, "asks for 60 robots; the Robotarium has 1 to 50"),
        ({"main.py": script(robots="60")}, "asks for 60 robots"),
        ({"main.py": script(), "helper.py": "from . import other\n"}, "helper.py:1: a relative import"),
        ({"main.py": script(), "json.py": ""}, "json.py: shadows the module json"),
        ({"run.py": script()}, "main.py: the main file is missing"),
    ],
)  # fmt: skip
def test_a_broken_rule_is_named(tmp_path, files, rule):
    report = check_submission(folder(tmp_path, files), run=False)
    assert any(rule in error for error in report.errors), report.errors


def test_a_collision_fails_with_rps_own_words(tmp_path, capsys):
    sub = folder(tmp_path, {"main.py": script(steps=200, speed=0.15)})
    assert cli(["robotarium", "check", str(sub)]) == 1
    lines = capsys.readouterr().out.splitlines()
    errors = [line for line in lines if line.startswith("error:")]
    assert len(errors) == 1 and "rps reports: Simulation had" in errors[0]
    assert "where robots collided" in errors[0]
    assert any(
        line.startswith("rps: Your simulation will take approximately 7 real") for line in lines
    )


def test_the_run_reports_what_static_rules_cannot_see(tmp_path):
    sub = folder(tmp_path, {"main.py": script(end="")})
    report = check_submission(sub)
    assert any("the run printed no rps verdict" in e for e in report.errors)
    sub = folder(tmp_path / "b", {"main.py": script(robots="int('60')")})
    report = check_submission(sub)
    assert any("robot count (int('60')) cannot be determined statically" in n for n in report.notes)
    assert any("the run failed (exit status 1): AssertionError" in e for e in report.errors)


def test_the_timeout_stops_the_run(tmp_path):
    sub = folder(tmp_path, {"main.py": "import time\ntime.sleep(30)\ndebug()\n"})
    report = check_submission(sub, timeout=0.5)
    assert report.errors == ["main.py: the run did not end within 0.5 s"]


def test_without_rps_the_shim_runs_it_and_says_so(tmp_path, monkeypatch):
    monkeypatch.setattr(submission_check, "rps_installed", lambda: False)
    report = check_submission(folder(tmp_path, {"main.py": script(steps=200, speed=0.15)}))
    assert "rps is not installed: the run used hetcov's shim instead" in report.notes
    assert any("robots collided" in e for e in report.errors)


def test_a_pycache_folder_is_a_note_and_a_missing_folder_a_usage_error(tmp_path, capsys):
    sub = folder(tmp_path, {"main.py": script(), "__pycache__/x.pyc": ""})
    report = check_submission(sub, run=False)
    assert report.ok and report.notes == [
        "__pycache__/: a folder Python wrote; leave it out of the upload"
    ]
    assert cli(["robotarium", "check", str(tmp_path / "nowhere")]) == 2
    assert "not a folder" in capsys.readouterr().err


@pytest.mark.parametrize("timeout", ["0", "-1", "nan", "soon"])
def test_a_bad_timeout_is_a_usage_error(tmp_path, capsys, timeout):
    with pytest.raises(SystemExit) as exc:
        cli(["robotarium", "check", str(tmp_path), "--timeout", timeout])
    assert exc.value.code == 2 and "--timeout: must be a" in capsys.readouterr().err


def test_a_robotarium_library_missing_here_is_a_note_not_a_broken_rule(tmp_path):
    """The Robotarium has cvxopt; a machine without it cannot run the folder, which says
    nothing about the submission."""
    from robotarium_shim.app.submission_check import run_submission

    (tmp_path / "main.py").write_text(
        "raise ModuleNotFoundError(\"No module named 'cvxopt'\")\n", encoding="utf-8"
    )
    report = run_submission(tmp_path, "main.py", simulator="shim", timeout=60)
    assert report.errors == []
    assert any("cvxopt (a Robotarium library) is not installed here" in n for n in report.notes)


def turning(end: str, robotarium_args: str = "show_figure=False") -> str:
    """Two robots driving at 0.2 m/s while turning at 3 rad/s: each wheel beyond 12.5 rad/s."""
    return textwrap.dedent(
        f"""
        import numpy as np
        import rps.robotarium as robotarium

        poses = np.array([[-0.5, 0.5], [0.0, 0.0], [0.0, np.pi]])
        r = robotarium.Robotarium(number_of_robots=2, initial_conditions=poses, {robotarium_args})
        for _ in range(10):
            r.get_poses()
            r.set_velocities(np.arange(2), np.array([[0.2, 0.2], [3.0, 3.0]]))
            r.step()
        {end}
        """
    )


def test_each_generation_judges_its_own_report():
    classic = [
        "##### DEBUG OUTPUT #####",
        "Your simulation will take approximately 1 real seconds when deployed on the Robotarium.",
        "Simulation had 10 iteration(s) where the actuator limits were exceeded.",
    ]
    errors, notes = submission_check.verdict_errors("main.py", classic)
    assert errors == [
        "main.py: classic rps reports: Simulation had 10 iteration(s) where the actuator "
        "limits were exceeded."
    ]
    assert notes == []
    warning = (
        "WARNING: 10 out of 10 (~100%) timesteps had velocity command(s) exceed actuator limits."
    )
    gen2 = [
        "Your simulation took approximately 0.33 real seconds to execute.",
        "No hard errors detected, your script will run on the Robotarium!",
        warning,
    ]
    errors, notes = submission_check.verdict_errors("main.py", gen2)
    assert errors == [] and notes == [f"main.py: rps 2.x warns (not an error there): {warning}"]
    failed = [
        gen2[0],
        "Errors detected, your script will NOT run on the Robotarium!",
        "Simulation had 3 time steps where robots were too close (potential collision).",
    ]
    errors, _ = submission_check.verdict_errors("main.py", failed)
    assert errors == [f"main.py: rps 2.x reports: {failed[2]}"]


def test_actuator_limits_fail_classic_and_only_warn_under_2x(tmp_path, capsys):
    """The same commands: the PyPI classic rps counts the iterations among its errors
    (exit 1); rps 2.x (the shim as 2.x) warns and says the script will run (exit 0)."""
    sub = folder(tmp_path / "classic", {"main.py": turning("r.call_at_scripts_end()")})
    assert cli(["robotarium", "check", str(sub)]) == 1
    out = capsys.readouterr().out
    assert (
        "error: main.py: classic rps reports: Simulation had 10 iteration(s) where the "
        "actuator limits were exceeded." in out
    )
    sub = folder(
        tmp_path / "gen2",
        {"main.py": turning("r.debug()", "skip_initialization=True, sim_in_real_time=False")},
    )
    assert cli(["robotarium", "check", str(sub)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert not any(line.startswith("error:") for line in lines)
    assert "note: rps 2.x is not on PyPI: the run used hetcov's shim as rps 2.x" in lines
    assert any(
        line.startswith("note: main.py: rps 2.x warns (not an error there): WARNING: 10 out of 10")
        for line in lines
    )
    assert "rps: No hard errors detected, your script will run on the Robotarium!" in lines


def test_no_run_promises_no_run(tmp_path, capsys):
    sub = folder(tmp_path, {"main.py": script(robots="int('2')")})
    assert cli(["robotarium", "check", "--no-run", str(sub)]) == 0
    out = capsys.readouterr().out
    assert "cannot be determined statically; only a run checks it (not run: --no-run)" in out
    assert "the run below" not in out
