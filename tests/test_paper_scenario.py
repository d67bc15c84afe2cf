"""The shipped scenarios end to end on the exact coverage method.

``paper`` (the faithful Section V scenario): issue 10's team lines on every seed and the
filter's calibration pooled over seeds 0-7.  ``paper-tuned`` (the earlier, tuned variant):
issue 2's acceptance lines run by run on seeds 0-3.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import tomllib  # noqa: E402

import pytest  # noqa: E402

from controllers.config import scenario_from_mapping  # noqa: E402
from robotarium_shim.app.experiment import run_experiment  # noqa: E402
from robotarium_shim.app.scenario_io import load_scenario  # noqa: E402
from tests.paper_acceptance import (  # noqa: E402
    assert_honest_uncertainty,
    assert_paper_acceptance,
    assert_team_at_work,
)

FIGURES = ("cost.png", "estimation_error.png", "snapshots.png", "measurements.png")


def test_shipped_scenarios_use_the_exact_method():
    for name in ("paper", "paper-tuned"):
        assert load_scenario(name).controller.coverage_method == "exact"


def test_paper_scenario_starts_honestly():
    """Issue 10's rules: every robot 0.5 m or more from every target, the prior drawn from
    itself (no prior_mean) with position std >= 0.1 m, the paper's constants."""
    import numpy as np

    s = load_scenario("paper")
    for t in s.targets:
        assert t.prior_mean is None and min(t.prior_std[:2]) >= 0.1
        for r in s.robots:
            assert np.hypot(*np.subtract(r.initial_pose[:2], t.initial_state[:2])) >= 0.5
    assert [r.sensing_radius for r in s.robots] == [0.5, 0.6, 0.7, 0.8, 0.9]
    assert [r.noise_eta for r in s.robots] == [0.5, 0.6, 0.7, 0.8, 0.9]
    assert s.controller.neumann_terms == 1 and s.controller.weight_gain == 10.0
    assert s.controller.mass_floor <= 1e-200
    assert (s.safety.pair_distance, s.safety.pair_gain) == (0.6, 100.0)
    hill = s.zone("hill")
    assert (hill.a, hill.b, hill.gain, hill.class_k) == (0.7, 0.4, 500.0, "cubic")
    assert all((t.turn_rate, t.noise_psd) == (-2.0, 3e-2) for t in s.targets)


def run(tmp_path, name: str, seed: int, figures: bool = False) -> dict:
    out = tmp_path / f"{name}-{seed}"
    m = run_experiment(load_scenario(name), out, steps=1000, seed=seed, figures=figures,
                       progress=False).metrics  # fmt: skip
    # the folder repeats the run: its scenario.toml holds the drawn prior, steps and seed
    written = scenario_from_mapping(tomllib.loads((out / "scenario.toml").read_text()))
    assert written.run.seed == seed and all(t.prior_mean is not None for t in written.targets)
    return m


@pytest.mark.xdist_group("paper-seed0")
def test_paper_team_at_work_on_the_documented_seed(paper_seed0):
    assert_team_at_work(paper_seed0.metrics)
    for name in FIGURES:
        assert (paper_seed0.out_dir / name).stat().st_size > 0
    written = scenario_from_mapping(
        tomllib.loads((paper_seed0.out_dir / "scenario.toml").read_text())
    )
    assert written.run.seed == 0 and all(t.prior_mean is not None for t in written.targets)


def test_paper_team_at_work(tmp_path):
    assert_team_at_work(run(tmp_path, "paper", 1))


def test_the_written_scenario_repeats_the_run(tmp_path):
    a = run_experiment(load_scenario("paper"), tmp_path / "a", steps=60, seed=5,
                       figures=False, progress=False).metrics  # fmt: skip
    again = run_experiment(load_scenario(str(tmp_path / "a" / "scenario.toml")), tmp_path / "b",
                           figures=False, progress=False).metrics  # fmt: skip
    assert again["seed"] == 5 and again["steps"] == 60
    assert again["cost"] == a["cost"] and again["nees"] == a["nees"]


@pytest.mark.slow
def test_paper_scenario_seeds_0_to_7(tmp_path):
    runs = [run(tmp_path, "paper", seed) for seed in range(8)]
    for m in runs:
        assert_team_at_work(m)
    assert_honest_uncertainty(runs)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_paper_tuned_scenario_keeps_issue_2_acceptance(tmp_path, seed):
    assert_paper_acceptance(run(tmp_path, "paper-tuned", seed, figures=True))
