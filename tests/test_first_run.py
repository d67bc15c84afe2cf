"""The frictions of a first run (issue 21): what a new user meets at the command line."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from robotarium_shim.app.cli import EXAMPLES, build_parser, main  # noqa: E402
from robotarium_shim.app.experiment import run_experiment  # noqa: E402
from robotarium_shim.app.figures import snapshot_figure  # noqa: E402
from robotarium_shim.app.scenario_io import builtin_scenarios, load_scenario, swarm_scenario  # noqa: E402
from robotarium_shim.app.sweep_summary import comparison_figure  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def usage_error(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


def test_a_mistyped_option_shows_its_commands_usage_and_the_option_meant(capsys):
    err = usage_error(["run", "--sed", "3"], capsys)
    assert err.startswith("usage: hetcov run ")
    assert "unrecognized arguments: --sed 3 (did you mean --seed?)" in err
    err = usage_error(["export", "robotarium", "--out", "x", "--no-chek"], capsys)
    assert err.startswith("usage: hetcov export robotarium ") and "did you mean --no-check?" in err


@pytest.mark.parametrize("value", ["0", "-5", "five", "2.5"])
def test_steps_that_are_not_a_positive_integer_get_one_message(capsys, value):
    err = usage_error(["run", "--steps", value], capsys)
    assert err.endswith(
        f"argument --steps: must be a positive integer (1, 2, 3, ...), got {value!r}\n"
    )


def parsers(parser: argparse.ArgumentParser, path: str = "hetcov"):
    """Every (sub)command's parser, with its command line."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from parsers(sub, f"{path} {name}")


def test_every_option_of_every_command_has_help_text():
    missing = [
        f"{path}: {action.option_strings or action.dest}"
        for path, parser in parsers(build_parser())
        for action in parser._actions
        if not isinstance(action, argparse._HelpAction | argparse._SubParsersAction)
        and not (action.help or "").strip()
    ]
    assert not missing


def test_the_scenario_option_lists_the_built_in_scenarios():
    helps = {
        path: next(a.help for a in p._actions if "--scenario" in a.option_strings)
        for path, p in parsers(build_parser())
        if any("--scenario" in a.option_strings for a in p._actions)
    }
    assert {"hetcov run", "hetcov export robotarium"} <= set(helps)
    for text in helps.values():
        assert all(name in text for name in builtin_scenarios()), text


def test_show_without_a_display_says_so_and_runs_headless(tmp_path):
    env = {
        k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MPLBACKEND")
    }
    done = subprocess.run(
        [sys.executable, "-m", "robotarium_shim.app.cli", "run", "--show", "--steps", "3",
         "--out", str(tmp_path / "out"), "--quiet"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "--show needs a display" in done.stderr and "running headless" in done.stderr
    assert (tmp_path / "out" / "snapshots.png").stat().st_size > 0


def test_the_export_refuses_a_team_the_robotarium_cannot_run(tmp_path, capsys):
    out = tmp_path / "sub"
    assert main(["export", "robotarium", "--scenario", "swarm", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "200 robots; the Robotarium runs 1 to 50" in err and "exceeds the Robotarium's" in err
    assert not out.exists()  # nothing written
    assert (
        main(["export", "robotarium", "--scenario", "swarm", "--out", str(out), "--no-check"]) == 0
    )
    err = capsys.readouterr().err
    assert "warning: the scenario has 200 robots" in err and (out / "main.py").is_file()


def two_step_arrays(scenario, tmp_path) -> dict:
    result = run_experiment(scenario, tmp_path / scenario.name, steps=2, figures=False,
                            progress=False)  # fmt: skip
    return {k: np.asarray(v) for k, v in result.log.arrays().items()}


@pytest.mark.parametrize("robots", [5, 20, 30])
def test_the_snapshot_caption_fits_inside_the_figure(tmp_path, robots):
    """The caption lies inside the figure and clear of every panel (a 20-robot swarm's list
    of robot ids ran past both edges)."""
    scenario = load_scenario("paper") if robots == 5 else swarm_scenario(robots, 2)
    fig = snapshot_figure(scenario, two_step_arrays(scenario, tmp_path))
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig._suptitle.get_window_extent(renderer)
    assert 0 <= box.x0 and box.x1 <= fig.bbox.x1 and 0 <= box.y0 and box.y1 <= fig.bbox.y1
    for ax in fig.axes:
        assert not box.overlaps(ax.get_window_extent(renderer))
        assert not box.overlaps(ax.title.get_window_extent(renderer))
    matplotlib.pyplot.close(fig)


@pytest.mark.parametrize(("steps", "final", "nees"), [
    (1000, "last 200 steps", "after step 100"), (8, "all 8 steps", "all 8 steps"),
])  # fmt: skip
def test_comparison_titles_name_the_steps_each_metric_was_taken_over(steps, final, nees):
    rows = [{"completed": True, "steps": steps, "scenario": "paper", "variant": v, "seed": 0,
             "final_rmse.mean": 0.04, "nees.mean": 2.0, "within_2sigma.mean": 0.95,
             "final_cost": 3e-3, "safety_filter.barrier_steps": 5, "min_pairwise_distance": 0.61}
            for v in ("paper", "lloyd")]  # fmt: skip
    fig = comparison_figure(rows)
    titles = [ax.get_title() for ax in fig.axes]
    assert f"final RMSE (m), {final}" in titles
    assert f"cost (17), mean of the {final}" in titles
    assert any(t.startswith(f"position NEES, {nees}") for t in titles)
    matplotlib.pyplot.close(fig)


def test_ready_to_run_examples_are_written_and_the_classic_one_runs_clean(tmp_path, capsys):
    out = tmp_path / "examples"
    assert main(["robotarium", "examples", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(EXAMPLES)
    assert main(["robotarium", "examples", "--out", str(out)]) == 2  # not over a full folder
    capsys.readouterr()
    done = subprocess.run(
        [sys.executable, "-m", "robotarium_shim.app.cli", "robotarium", "run",
         str(out / "consensus_classic.py"), "--no-figure", "--no-real-time"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "No errors in your simulation!" in done.stdout


@pytest.mark.slow
def test_the_examples_run_clean_under_the_shim_and_the_real_classic_rps(tmp_path):
    out = tmp_path / "examples"
    assert main(["robotarium", "examples", "--out", str(out)]) == 0
    done = subprocess.run(
        [sys.executable, "-m", "robotarium_shim.app.cli", "robotarium", "run",
         str(out / "poses_on_a_circle_2x.py"), "--no-figure", "--no-real-time"],
        cwd=tmp_path, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    # from about 1 start in 8 two robots block each other under the barrier and the script
    # says so (its docstring); either way the run ends clean
    assert ("every robot at its place on the circle" in done.stdout
            or "not every robot reached its place within 3000 iterations" in done.stdout)  # fmt: skip
    assert "No errors or warnings in your simulation!" in done.stdout
    checked = subprocess.run(
        [sys.executable, "-m", "robotarium_shim.app.cli", "robotarium", "check", str(out),
         "--main", "consensus_classic.py", "--simulator", "rps"],
        cwd=tmp_path, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert checked.returncode == 0, checked.stdout + checked.stderr
    assert "rps: No errors in your simulation!" in checked.stdout


SEEDED = """import numpy as np
np.random.seed({seed})  # classic's generate_initial_conditions draws from np.random
with open({script!r}) as source:
    exec(compile(source.read(), {script!r}, "exec"))
"""


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(12))
def test_the_classic_example_is_clean_from_any_start(tmp_path, seed):
    """The starts differ on every run (unseeded, as on the Robotarium); the example must be
    clean from each: seeds 2 and 10 collided for 300 steps with the earlier version of the
    script, which drove the axle centres under a barrier made for points."""
    out = tmp_path / "examples"
    assert main(["robotarium", "examples", "--out", str(out)]) == 0
    wrapper = out / f"seeded_{seed}.py"  # beside the example, as a submission's main file
    wrapper.write_text(SEEDED.format(seed=seed, script="consensus_classic.py"))
    shim = subprocess.run(
        [sys.executable, "-m", "robotarium_shim.app.cli", "robotarium", "run", str(wrapper),
         "--generation", "classic", "--no-figure", "--no-real-time"],
        cwd=out, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert shim.returncode == 0, shim.stderr
    assert "No errors in your simulation!" in shim.stdout, shim.stdout
    if seed % 4 == 0:  # the real classic rps on a third of the starts, as `check` runs it
        checked = subprocess.run(
            [sys.executable, "-m", "robotarium_shim.app.cli", "robotarium", "check", str(out),
             "--main", wrapper.name, "--simulator", "rps"],
            cwd=tmp_path, capture_output=True, text=True, timeout=600,
        )  # fmt: skip
        # (its static rules fail the wrapper, which calls call_at_scripts_end() through exec)
        assert "rps: No errors in your simulation!" in checked.stdout, checked.stdout
