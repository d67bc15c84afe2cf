"""The paper scenario (robotarium_shim/scenarios/paper.toml) on the exact coverage method:
every acceptance line of issue 2 for seeds 0-3 (1000 steps, figures written)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import pytest  # noqa: E402

from robotarium_shim.experiment import run_experiment  # noqa: E402
from robotarium_shim.scenario_io import load_scenario  # noqa: E402
from tests.paper_acceptance import assert_paper_acceptance  # noqa: E402


def test_paper_scenario_uses_the_exact_method():
    assert load_scenario("paper").controller.coverage_method == "exact"


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_paper_scenario_exact(seed, tmp_path):
    scenario = load_scenario("paper")
    result = run_experiment(scenario, tmp_path, steps=1000, seed=seed, progress=False)
    assert_paper_acceptance(result.metrics)
    for name in ("cost.png", "estimation_error.png", "snapshots.png"):
        assert (tmp_path / name).stat().st_size > 0
