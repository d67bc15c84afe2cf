"""Issue 2's acceptance lines on a finished paper-scenario run, shared by every test that
runs the scenario end to end (sim grid, sim exact, mixed MAVLink team)."""

from __future__ import annotations

import numpy as np


def assert_paper_acceptance(m: dict, steps: int = 1000) -> None:
    """Assert every acceptance line of issue 2 on a run's ``metrics.json`` contents."""
    assert m["completed"], m.get("error")
    assert m["steps"] == steps
    assert m["collisions"] == 0
    assert m["boundary_violations"] == 0
    assert m["actuator_limit_violations"] == 0
    assert m["min_pairwise_distance"] >= 0.58
    assert m["min_zone_margin"] >= -1e-3
    cost = np.asarray(m["cost"])
    # The mean over the last 20% of the steps below the mean over the first 5%.
    assert cost[-steps // 5 :].mean() < cost[: steps // 20].mean()
    assert all(w >= 0.85 for w in m["within_2sigma"]), m["within_2sigma"]
    assert all(r <= 0.05 for r in m["final_rmse"]), m["final_rmse"]
