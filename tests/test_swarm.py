"""The swarm scenario family (controllers/swarm.py), the shipped `swarm` scenario, and the
Robotarium shim's `arena=` for arenas other than the Robotarium's."""

from __future__ import annotations

import json
import math
from importlib import resources

import numpy as np
import pytest

from controllers.config import scenario_from_mapping, team_fit_warnings
from controllers.swarm import LATTICE_SPACING, PAIR_DISTANCE, arena_size, swarm_mapping
from robotarium_shim.app.cli import main
from robotarium_shim.app.scenario_io import load_scenario, swarm_toml
from robotarium_shim.rps.robotarium import Robotarium


def test_the_shipped_swarm_scenario_is_the_generators_200_by_10():
    shipped = (resources.files("robotarium_shim.app") / "scenarios" / "swarm.toml").read_text()
    assert shipped == swarm_toml(200, 10, 0)
    sc = load_scenario("swarm")
    assert (sc.n_robots, sc.n_targets) == (200, 10)
    assert sum(r.kind == "ground" for r in sc.robots) == 100


@pytest.mark.parametrize(("n", "m"), [(5, 2), (50, 2), (200, 10), (500, 10)])
def test_a_swarm_fits_its_arena_and_starts_safe(n, m):
    sc = scenario_from_mapping(swarm_mapping(n, m, np.random.default_rng(3)))
    width, height = arena_size(n)
    assert (sc.arena.xmax - sc.arena.xmin, sc.arena.ymax - sc.arena.ymin) == (width, height)
    assert width >= 3.2 and height >= 2.0 and math.isclose(width / height, 1.5, rel_tol=0.06)
    assert team_fit_warnings(sc) == []
    poses = np.array([r.initial_pose for r in sc.robots])
    L = sc.platform.projection_distance
    pts = poses[:, :2] + L * np.column_stack((np.cos(poses[:, 2]), np.sin(poses[:, 2])))
    d = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    assert d.min() >= LATTICE_SPACING - 1e-3 > PAIR_DISTANCE  # the pair barrier holds at start
    margin = sc.safety.arena_margin
    assert np.all(np.abs(pts[:, 0]) <= width / 2 - margin)
    assert np.all(np.abs(pts[:, 1]) <= height / 2 - margin)
    for r, p in zip(sc.robots, pts, strict=True):  # ground robots start off every hill
        for name in r.zones:
            z = sc.zone(name)
            assert ((p[0] - z.center[0]) / z.a) ** 2 + ((p[1] - z.center[1]) / z.b) ** 2 > 1
    radii = np.array([r.sensing_radius for r in sc.robots])
    assert radii.min() >= 0.3 and radii.max() <= 0.9


@pytest.mark.parametrize("bad", [0, -3, 2.5, True])
def test_a_swarm_needs_positive_integer_counts(bad):
    with pytest.raises(ValueError, match="n_robots must be a positive integer"):
        swarm_mapping(bad, 2, np.random.default_rng(0))
    with pytest.raises(ValueError, match="n_targets must be a positive integer"):
        swarm_mapping(5, bad, np.random.default_rng(0))


def test_robots_and_targets_need_the_swarm_scenario(capsys, tmp_path):
    assert main(["run", "--robots", "30", "--out", str(tmp_path / "o")]) == 2
    assert "--scenario swarm" in capsys.readouterr().err


def test_scenario_command_writes_a_sibling(tmp_path):
    out = tmp_path / "s.toml"
    assert main(["scenario", "swarm", "--robots", "30", "--targets", "3", "--out", str(out)]) == 0
    sc = load_scenario(out)
    assert (sc.n_robots, sc.n_targets) == (30, 3)


def test_a_small_swarm_runs_with_legible_figures(tmp_path):
    """End to end through the local simulator and the large-team figures (30 robots)."""
    out = tmp_path / "run"
    code = main(["run", "--scenario", "swarm", "--robots", "30", "--targets", "3",
                 "--steps", "12", "--quiet", "--out", str(out)])  # fmt: skip
    assert code == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["completed"] and m["collisions"] == 0 and m["boundary_violations"] == 0
    for name in ("snapshots.png", "measurements.png", "cost.png", "estimation_error.png"):
        assert (out / name).stat().st_size > 10_000


def test_robotarium_arena_moves_the_boundary_check_and_lifts_the_robot_limit():
    poses = np.array([[2.5, -2.5], [1.5, 0.0], [0.0, 0.0]])
    r = Robotarium(2, show_figure=False, sim_in_real_time=False, initial_conditions=poses,
                   generation="classic", arena=(-3.0, 3.0, -2.0, 2.0))  # fmt: skip
    r.get_poses()
    r.step()
    assert r.errors["boundary"] == 0
    many = np.vstack((np.linspace(-2.8, 2.8, 60), np.zeros(60), np.zeros(60)))
    Robotarium(60, show_figure=False, sim_in_real_time=False, initial_conditions=many,
               generation="classic", arena=(-3.0, 3.0, -2.0, 2.0))  # fmt: skip
    with pytest.raises(ValueError, match="arena must be"):
        Robotarium(2, show_figure=False, initial_conditions=poses, arena=(1.0, 0.0, 0.0, 1.0))


@pytest.mark.slow
def test_the_swarm_tracks_ten_targets_with_two_hundred_robots_safely(tmp_path):
    """`hetcov run --scenario swarm --steps 300` (issue 14): no collision, no robot on a hill,
    every robot at work -- the barriers bind and the team moves onto the targets."""
    from robotarium_shim.app.experiment import run_experiment

    m = run_experiment(load_scenario("swarm"), tmp_path, steps=300, figures=False,
                       progress=False).metrics  # fmt: skip
    assert m["completed"]
    assert m["collisions"] == 0 and m["boundary_violations"] == 0
    assert m["min_zone_margin"] >= 0.0
    assert m["min_pairwise_distance"] > 0.11  # bodies never touch
    robots = m["per_robot"]
    travelled = np.array([r["distance_travelled"] for r in robots])
    assert np.median(travelled) > 0.2 and travelled.min() > 0.05
    assert sum(r["pair_active_steps"] > 0 for r in robots) > 100
    assert sum(r["zone_active_steps"] > 0 for r in robots) > 5  # ground robots held at a rim
    assert min(m["multi_robot_fraction"]) >= 0.9
    assert m["safety_filter"]["braked"] == 0
