"""The closed-loop step shared by ``hetcov run`` and the environments, the controller's
seam (plan / actuate), and each robot's share of the cost (17)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import dblquad

from controllers.config import draw_priors
from controllers.coverage import coverage_state
from controllers.density import GaussianMixture
from controllers.tracker import CoverageTracker, measurement_model
from robotarium_shim.app.scenario_io import load_scenario
from vehicles.targets import VirtualTargets, world_streams

D = (-1.6, 1.6, -1.0, 1.0)
MIX = GaussianMixture(
    np.array([[0.2, 0.3], [-0.5, -0.4]]),
    np.array([[[0.03, 0.01], [0.01, 0.02]], [[0.04, -0.015], [-0.015, 0.025]]]),
)


def test_each_cells_cost_matches_dblquad_and_they_add_up_to_17():
    """Equal weights: the cells are the half-planes either side of x = 0.1, so each robot's
    term of (17) is a rectangle's integral of |p - q|^2 f(q) / w^2 (scipy dblquad)."""
    p = np.array([[-0.4, 0.2], [0.6, 0.2]])
    w = np.array([5.0, 5.0])
    st = coverage_state(p, w, D, MIX)

    def term(i, x0, x1):
        def f(y, x):
            q = np.array([[x, y]])
            return float(MIX(q)[0]) * ((x - p[i, 0]) ** 2 + (y - p[i, 1]) ** 2)

        return dblquad(f, x0, x1, D[2], D[3], epsabs=1e-12, epsrel=1e-10)[0] / w[i] ** 2

    expected = [term(0, D[0], 0.1), term(1, 0.1, D[1])]
    np.testing.assert_allclose(st.cell_costs, expected, rtol=1e-8, atol=1e-12)
    assert math.isclose(st.cell_costs.sum(), st.cost, rel_tol=1e-14)


@pytest.mark.parametrize("method", ["exact", "grid"])
def test_cell_costs_agree_between_methods_and_sum_to_the_cost(method):
    rng = np.random.default_rng(7)
    p = rng.uniform([-1.4, -0.8], [1.4, 0.8], size=(5, 2))
    w = 10 * rng.uniform(0.5, 0.9, 5)
    st = coverage_state(p, w, D, MIX, method=method, resolution=0.002)
    assert st.cell_costs.shape == (5,) and np.all(st.cell_costs >= 0)
    assert math.isclose(st.cell_costs.sum(), st.cost, rel_tol=1e-12)
    other = coverage_state(p, w, D, MIX, method="grid" if method == "exact" else "exact",
                           resolution=0.002, jacobian=False)  # fmt: skip
    np.testing.assert_allclose(st.cell_costs, other.cell_costs, rtol=5e-3, atol=1e-9)


def _paper_step_inputs(seed=2):
    scenario = draw_priors(load_scenario("paper"), world_streams(seed)[2])
    tracker = CoverageTracker.from_scenario(scenario)
    targets = VirtualTargets.from_scenario(scenario)
    target_rng, sensor_rng, _ = world_streams(seed)
    targets.step(target_rng)
    poses = np.array([r.initial_pose for r in scenario.robots])
    ms = targets.measure(sensor_rng, tracker.sensor_points(poses), measurement_model(scenario))
    return scenario, tracker, poses, ms


def test_plan_then_actuate_is_step_and_a_given_velocity_goes_through_the_same_filter():
    scenario, a, poses, ms = _paper_step_inputs()
    b = CoverageTracker.from_scenario(scenario)
    whole = a.step(poses, ms)
    plan = b.plan(poses, ms)
    split = b.actuate(plan)
    for name in ("commands", "points", "u_nominal", "u_safe"):
        np.testing.assert_array_equal(getattr(whole, name), getattr(split, name))
    # another velocity in place of (39): the filter's own answer for it, then the mapping
    u = np.tile([0.3, -0.2], (scenario.n_robots, 1))
    out = b.actuate(plan, u)
    c = CoverageTracker.from_scenario(scenario)
    ref = c.safety.filter(plan.points, u, plan.poses)
    np.testing.assert_allclose(out.u_safe, ref.u, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(out.u_nominal, u)
    v = out.commands[:, 0]
    w = out.commands[:, 1]
    th = poses[:, 2]
    l = scenario.platform.projection_distance
    back = np.column_stack(
        (v * np.cos(th) - l * w * np.sin(th), v * np.sin(th) + l * w * np.cos(th))
    )
    np.testing.assert_allclose(back, out.u_safe, atol=1e-12)  # the unicycle map's inverse


def test_actuate_without_the_filter_passes_the_velocity_and_holds_frozen_robots():
    scenario, tracker, poses, ms = _paper_step_inputs()
    plan = tracker.plan(poses, ms, inactive=[2])
    u = np.full((scenario.n_robots, 2), 0.5)
    out = tracker.actuate(plan, u, safety=False)
    assert out.safety.status == "off"
    expected = u.copy()
    expected[2] = 0.0
    np.testing.assert_array_equal(out.u_safe, expected)
    assert plan.coverage.cell_costs[2] == 0.0 and plan.coverage.cell_costs.sum() > 0
    with pytest.raises(ValueError, match=r"velocities must be \(5,2\)"):
        tracker.actuate(plan, np.zeros(5))


def test_the_coverage_memo_answers_only_a_call_with_equal_arguments():
    from robotarium_shim.app.envs.coverage_memo import CoverageMemo

    memo = CoverageMemo()
    p = np.array([[-0.4, 0.2], [0.6, 0.1], [0.0, -0.5]])
    w = np.array([5.0, 6.0, 7.0])
    first = memo(p, w, D, MIX, previous=None, method="exact")
    ref = coverage_state(p, w, D, MIX, previous=None, method="exact")
    np.testing.assert_array_equal(first.centroids, ref.centroids)
    assert memo(p.copy(), w.copy(), D, GaussianMixture(MIX.means.copy(), MIX.covariances.copy()),
                previous=None, method="exact") is first  # fmt: skip
    assert (memo.hits, memo.misses) == (1, 1)
    p[0, 0] += 1e-15  # the caller's buffer changes: the memo kept its own copy
    moved = memo(p, w, D, MIX, previous=None, method="exact")
    assert moved is not first and memo.misses == 2
    other = memo(p, w, D, MIX, previous=MIX, method="exact")  # another dc/dt reference
    assert other is not moved and other.previous_centroids is not None and memo.misses == 3
    # the density last covered, handed back for equal means and covariances (else a new one)
    assert memo.mixture(MIX.means.copy(), MIX.covariances.copy()) is MIX
    fresh = memo.mixture(MIX.means + 0.1, MIX.covariances)
    assert fresh is not MIX and np.array_equal(fresh.means, MIX.means + 0.1)


def test_an_unwritable_output_folder_is_refused_before_the_first_plan(tmp_path, monkeypatch):
    """hetcov run's loop plans through CoverageTracker.plan (ClosedLoop.sense), not step."""
    from pathlib import Path

    from robotarium_shim.app.experiment import OutputError, run_experiment

    plans = []
    monkeypatch.setattr(CoverageTracker, "plan", lambda self, *a, **k: plans.append(1))

    def refuse(self, data):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(Path, "write_bytes", refuse)
    with pytest.raises(OutputError, match="cannot write there"):
        run_experiment(load_scenario("paper"), tmp_path / "o", steps=5, progress=False)
    assert plans == []
