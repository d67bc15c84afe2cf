"""The paper scenario (robotarium_shim/scenarios/paper.toml) on the exact coverage method:
every acceptance line of issue 2 for seeds 0-3 (1000 steps, figures written)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from robotarium_shim.experiment import run_experiment  # noqa: E402
from robotarium_shim.scenario_io import load_scenario  # noqa: E402


def test_paper_scenario_uses_the_exact_method():
    assert load_scenario("paper").controller.coverage_method == "exact"


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_paper_scenario_exact(seed, tmp_path):
    scenario = load_scenario("paper")
    result = run_experiment(scenario, tmp_path, steps=1000, seed=seed, progress=False)
    m = result.metrics
    assert m["completed"], m.get("error")
    assert m["steps"] == 1000
    assert m["collisions"] == 0
    assert m["boundary_violations"] == 0
    assert m["actuator_limit_violations"] == 0
    assert m["min_pairwise_distance"] >= 0.58
    assert m["min_zone_margin"] >= -1e-3
    cost = np.asarray(m["cost"])
    assert cost[-200:].mean() < cost[:50].mean()
    assert min(m["within_2sigma"]) >= 0.85
    assert max(m["final_rmse"]) <= 0.05
    for name in ("cost.png", "estimation_error.png", "snapshots.png"):
        assert (tmp_path / name).stat().st_size > 0
