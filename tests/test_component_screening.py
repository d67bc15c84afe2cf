"""Component screening (controllers/component_screening.py): the bounds hold, and the screened
exact integrals are the unscreened ones, on many-target mixtures."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import controllers.coverage_exact as coverage_exact
from controllers.component_screening import SCREEN_RTOL, needed_components
from controllers.coverage import coverage_state
from controllers.density import GaussianMixture
from tests.coverage_helpers import rotated

D = (-3.0, 3.0, -2.0, 2.0)


def team_and_targets(seed: int, n: int, g: int, smax: float):
    rng = np.random.default_rng(seed)
    pts: list[np.ndarray] = []
    while len(pts) < n:
        q = rng.uniform([-2.9, -1.9], [2.9, 1.9])
        if all(np.hypot(*(q - r)) >= 0.15 for r in pts):
            pts.append(q)
    w = 10 * rng.uniform(0.3, 0.9, n)
    means = rng.uniform([-2.8, -1.8], [2.8, 1.8], (g, 2))
    covs = np.array([rotated(*rng.uniform(0.02, smax, 2), rng.uniform(0, np.pi)) for _ in range(g)])
    return np.array(pts), w, GaussianMixture(means, covs, rng.uniform(0.5, 1.5, g))


def per_component_masses(p, w, mix):
    """Each component's mass in each cell, integrated alone (one component: no screening)."""
    cols = []
    for k in range(mix.weights.size):
        one = GaussianMixture(
            mix.means[k : k + 1], mix.covariances[k : k + 1], mix.weights[k : k + 1]
        )
        cols.append(coverage_state(p, w, D, one, jacobian=False).masses)
    return np.column_stack(cols)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31), st.integers(5, 40), st.integers(3, 8), st.floats(0.05, 0.4))
def test_a_dropped_component_holds_less_than_the_bound_of_its_cell(seed, n, g, smax):
    p, w, mix = team_and_targets(seed, n, g, smax)
    full = coverage_state(p, w, D, mix)
    need = needed_components(p, w, full.geometry, mix)
    assert need.shape == (n, g)
    each = per_component_masses(p, w, mix)
    dropped = np.where(need, 0.0, each).max(axis=1)
    assert np.all(dropped <= SCREEN_RTOL * each.sum(axis=1))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_screened_integrals_equal_the_unscreened_ones(seed, monkeypatch):
    p, w, mix = team_and_targets(seed, 60, 10, 0.1)
    screened = coverage_state(p, w, D, mix)
    need = needed_components(p, w, screened.geometry, mix)
    assert need.mean() < 0.5  # it does skip most (cell, component) pairs here
    monkeypatch.setattr(coverage_exact, "SCREEN_FROM", 10**9)
    whole = coverage_state(p, w, D, mix)
    # What differs is the quadrature's panel layout (other components' break lines no longer
    # split a cell's panels), not the dropped mass (< 1e-20 of each cell): both agree to the
    # panels' accuracy, ~1e-8 of a cell's own mass even at 1e-40.
    np.testing.assert_allclose(screened.masses, whole.masses, rtol=1e-6, atol=1e-300)
    np.testing.assert_allclose(screened.centroids, whole.centroids, rtol=0, atol=1e-8)
    assert abs(screened.cost - whole.cost) <= 1e-10 * whole.cost
    # dc/dp: the boundary quadrature on one component's panels is good to ~3e-6 of the
    # Jacobian's size (the finite-difference oracle's own bound is 1e-5, as in
    # test_coverage_exact.test_dc_dp_matches_central_differences, which runs this path too)
    scale = np.abs(whole.dc_dp).max()
    np.testing.assert_allclose(screened.dc_dp, whole.dc_dp, rtol=0, atol=1e-5 * scale)


def test_screened_integrals_match_a_fine_grid():
    p, w, mix = team_and_targets(5, 30, 6, 0.3)
    ex = coverage_state(p, w, D, mix)
    assert not needed_components(p, w, ex.geometry, mix).all()
    gr = coverage_state(p, w, D, mix, method="grid", resolution=0.002, jacobian=False)
    heavy = gr.masses > 1e-3 * gr.masses.max()
    np.testing.assert_allclose(ex.masses[heavy], gr.masses[heavy], rtol=2e-2)
    assert np.abs(ex.centroids[heavy] - gr.centroids[heavy]).max() <= 2e-3
    assert abs(ex.cost - gr.cost) <= 2e-3 * gr.cost


def test_a_robot_outside_the_arena_keeps_every_component():
    p, w, mix = team_and_targets(3, 10, 4, 0.1)
    p[0] = [3.5, 0.0]
    geo = coverage_state(p, w, D, mix).geometry
    assert needed_components(p, w, geo, mix)[0].all()


@pytest.mark.parametrize(("n", "g"), [(8, 2), (60, 10)])
def test_previous_centroids_are_the_previous_densitys_centroids(n, g):
    """``previous=`` (dc/dt (38)): the previous density's centroids on this step's cells, as a
    separate call computes them, to the panels' accuracy: both densities share one
    integration on panels refined for the current one (and, screened, its components'
    break lines), and the current centroids move by as little."""
    p, w, mix = team_and_targets(11, n, g, 0.1)
    rng = np.random.default_rng(4)
    prev = GaussianMixture(
        mix.means + rng.normal(scale=2e-3, size=mix.means.shape),
        mix.covariances * rng.uniform(0.98, 1.0, (g, 1, 1)),
        mix.weights,
    )
    both = coverage_state(p, w, D, mix, previous=prev)
    alone = coverage_state(p, w, D, prev, jacobian=False)
    current = coverage_state(p, w, D, mix)
    np.testing.assert_allclose(both.previous_centroids, alone.centroids, rtol=0, atol=1e-7)
    np.testing.assert_allclose(both.centroids, current.centroids, rtol=0, atol=1e-7)
    np.testing.assert_allclose(
        both.dc_dp, current.dc_dp, rtol=0, atol=1e-5 * np.abs(current.dc_dp).max()
    )
    grid = coverage_state(p, w, D, mix, previous=prev, method="grid", resolution=0.02)
    grid_alone = coverage_state(p, w, D, prev, method="grid", resolution=0.02, jacobian=False)
    np.testing.assert_array_equal(grid.previous_centroids, grid_alone.centroids)
