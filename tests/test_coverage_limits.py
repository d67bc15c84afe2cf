"""The exact coverage path's defined limits and self-checks (issue 12): robots very close
together, extreme weight ratios, the per-call self-check (contours close, masses add up
to the density's mass in the arena) with its fallback, and the last guard against
non-finite results.

Oracles: ``scipy.stats.multivariate_normal.cdf`` (Genz) for the density's mass in the
arena; the same configuration without one of two nearly coincident robots (their cells
together are that robot's cell, to within the area swept by moving the boundary by their
distance); and, for a robot with a tiny weight, the configuration without it (its cell is
inside an Apollonius disk whose radius bounds what it can change).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.stats import multivariate_normal

import controllers.coverage_exact as coverage_exact
from controllers import cells
from controllers.cells import MIN_SEPARATION_RTOL, cell_geometry
from controllers.coverage import CoverageNumericsError, coverage_state
from controllers.coverage_exact import MAX_WEIGHT_RATIO
from controllers.density import GaussianMixture
from controllers.gaussian_integrals import components
from tests.coverage_helpers import drop_candidate_pair, rotated

D = (-1.6, 1.6, -1.0, 1.0)
XMIN, XMAX, YMIN, YMAX = D


MIX2 = GaussianMixture(
    np.array([[0.2, 0.3], [-0.5, -0.4]]),
    np.array([rotated(0.15, 0.1, 0.4), rotated(0.2, 0.12, -0.9)]),
)


def genz_mass(mix: GaussianMixture, domain=D) -> float:
    """The mixture's mass in the rectangle by scipy's (Genz's) bivariate normal cdf."""
    x0, x1, y0, y1 = domain
    total = 0.0
    for mu, S, wt in zip(mix.means, mix.covariances, mix.weights, strict=True):
        mvn = multivariate_normal(mu, S, abseps=1e-14, releps=1e-14)

        def F(x, y, mvn=mvn):
            return mvn.cdf([x, y])

        total += wt * (F(x1, y1) - F(x0, y1) - F(x1, y0) + F(x0, y0))
    return total


def peak_density(mix: GaussianMixture) -> float:
    det = np.linalg.det(mix.covariances)
    return float(np.sum(mix.weights / (2 * math.pi * np.sqrt(det))))


GENZ_MIX2 = genz_mass(MIX2)


# --------------------------------------------------------------------------- rectangle mass


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-2.5, 2.5),
    st.floats(-1.5, 1.5),
    st.floats(math.log(0.01), math.log(2.0)),
    st.floats(-4.0, 0.0),
    st.floats(0.0, math.pi),
    st.sampled_from(["free", "on_left_edge", "on_corner"]),
)
def test_rectangle_mass_matches_genz(mx, my, log_sd, log_ratio, angle, where):
    """Owen's-T rectangle probability against scipy's Genz algorithm, down to axis ratios of
    1e-4 (condition number 1e8) and with the mean on an edge or a corner (h or k = 0)."""
    if where == "on_left_edge":
        mx = XMIN
    elif where == "on_corner":
        mx, my = XMAX, YMIN
    sd = math.exp(log_sd)
    mix = GaussianMixture(np.array([[mx, my]]), rotated(sd, sd * 10**log_ratio, angle)[None])
    mine = components(mix, D).box_mass
    assert mine.shape == (1,)
    assert abs(mine[0] - genz_mass(mix)) <= 1e-13


# --------------------------------------------------------------------------- close robots


@st.composite
def near_coincident(draw):
    """Other robots anywhere, plus a pair at distance 10^-16 .. 10^-6 in a random
    direction, with equal weights or a random spread (ratios 1 + 1e-12 .. 30)."""
    seed = draw(st.integers(0, 2**31))
    rng = np.random.default_rng(seed)
    n_others = draw(st.integers(1, 14))
    others = np.column_stack((rng.uniform(XMIN, XMAX, n_others), rng.uniform(YMIN, YMAX, n_others)))
    base = np.array([rng.uniform(XMIN + 0.05, XMAX - 0.05), rng.uniform(YMIN + 0.05, YMAX - 0.05)])
    dist = 10.0 ** draw(st.floats(-16.0, -6.0))
    angle = rng.uniform(0, 2 * math.pi)
    partner = base + dist * np.array([math.cos(angle), math.sin(angle)])
    p = np.vstack((others, base, partner))
    w = rng.uniform(3.0, 9.0, n_others + 2)
    spread = draw(st.sampled_from(["equal", "tiny", "random"]))
    if spread == "equal":
        w[-1] = w[-2]
    elif spread == "tiny":
        w[-1] = w[-2] * (1.0 + 10.0 ** rng.uniform(-12, -6))
    # (else: independent weights)
    return p, w, spread


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(near_coincident())
def test_near_coincident_robots_mass_adds_up_or_documented_error(config):
    """Issue 12: robots 1e-16 .. 1e-12 m apart used to give a total mass of 3 or 4 where the
    arena holds 2.  Now: below MIN_SEPARATION_RTOL times the coordinates' magnitude, the
    documented ValueError naming both robots and their distance; above it, the masses add
    up to the density's mass in the arena (Genz) to 1e-9, the contours close, and every
    output is finite."""
    p, w, _ = config
    n = p.shape[0]
    a, b = n - 2, n - 1
    dist = float(np.hypot(*(p[a] - p[b])))
    limit = MIN_SEPARATION_RTOL * max(np.abs(p[[a, b]]).max(), *map(abs, D))
    if dist < limit:
        match = f"robots {a} and {b} are (at the same point|{dist:.3g} m apart)"
        with pytest.raises(ValueError, match=match):
            coverage_state(p, w, D, MIX2)
        return
    st_ = coverage_state(p, w, D, MIX2)
    assert abs(st_.masses.sum() - GENZ_MIX2) <= 1e-9 * GENZ_MIX2
    # Contours close to rounding, up to the midpoint test's relative slack (_TIE_RTOL =
    # 1e-12 of the terms): the two robots' ties cut a third pair's curve ~their distance
    # apart, and a sub-arc that short next to a tie may go either way (hypothesis found
    # 1.5e-12 of the arena at 1e-11 m).  The run-time check allows 1e-9.
    assert st_.geometry.contour_gaps.max() <= 1e-10
    assert np.isfinite(st_.dc_dp).all() and np.isfinite(st_.centroids).all()
    assert np.isfinite(st_.cost) and st_.cost > 0


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(near_coincident().filter(lambda c: c[2] == "equal"))
def test_two_equal_robots_close_together_split_the_cell_of_one(config):
    """Equal weights: the two close robots' cells together are the cell one of them would
    have alone, and nobody else's cell changes -- up to the area swept when the boundary
    moves by their distance (so to ~1e-9 at the smallest distances)."""
    p, w, _ = config
    dist = float(np.hypot(*(p[-2] - p[-1])))
    if dist < MIN_SEPARATION_RTOL * max(np.abs(p[-2:]).max(), *map(abs, D)):
        return
    both = coverage_state(p, w, D, MIX2, jacobian=False)
    alone = coverage_state(p[:-1], w[:-1], D, MIX2, jacobian=False)
    tol = 1e-11 + 20.0 * peak_density(MIX2) * dist
    merged = both.masses.copy()
    merged[-2] += merged[-1]
    np.testing.assert_allclose(merged[:-1], alone.masses, rtol=0, atol=tol)
    np.testing.assert_allclose(
        both.first_moments[:-2], alone.first_moments[:-1], rtol=0, atol=tol * 2
    )


@pytest.mark.parametrize(("dist", "h_rel", "rtol"), [(1e-6, 1e-4, 1e-6), (1e-9, 1e-3, 1e-4)])
def test_dc_dp_of_close_robots_matches_central_differences(dist, h_rel, rtol):
    """Robots close together: dc/dp is large (~ 1/distance: moving one of them turns their
    bisector) and still right, with the boundary kernels evaluated without cancellation.
    (The differences need steps well below the distance and lose digits to rounding there:
    at 1e-9 m they agree with themselves to ~1e-5 at best.)"""
    rng = np.random.default_rng(4)
    others = np.array([[-1.0, 0.5], [0.9, -0.3], [0.8, 0.6]])
    base = np.array([0.1, -0.2])
    p = np.vstack((others, base, base + dist * np.array([0.6, 0.8])))
    w = np.concatenate((rng.uniform(4, 8, 3), [6.0, 6.0]))
    J = coverage_state(p, w, D, MIX2).dc_dp
    h = dist * h_rel
    fd = np.empty_like(J)
    for k in range(p.shape[0]):
        for c in range(2):
            e = np.zeros_like(p)
            e[k, c] = h
            up = coverage_state(p + e, w, D, MIX2, jacobian=False).centroids
            dn = coverage_state(p - e, w, D, MIX2, jacobian=False).centroids
            fd[:, 2 * k + c] = ((up - dn) / (2 * h)).ravel()
    assert np.abs(J).max() > 1e-4 / dist  # large, as it should be
    assert np.abs(J - fd).max() <= rtol * np.abs(J).max()


def test_separation_limit_names_both_robots_and_their_distance():
    p = np.array([[0.5, 0.5], [-0.3, 0.2], [0.5, 0.5 + 1e-13]])
    for method in ("exact", "grid"):
        with pytest.raises(ValueError, match=r"robots 0 and 2 are 1e-13 m apart, closer than"):
            coverage_state(p, [3.0, 4.0, 3.0], D, MIX2, method=method)
    with pytest.raises(ValueError, match=r"robots 0 and 2 are 1e-13 m apart"):
        cell_geometry(p, [3.0, 4.0, 3.0], D)
    # Issue 12's example: 1e-300 m apart (dc_dp came out inf, with only RuntimeWarnings).
    with pytest.raises(ValueError, match=r"robots 0 and 1 are 1e-300 m apart"):
        coverage_state([[0.0, 0.0], [1e-300, 0.0]], [3.0, 3.0], D, MIX2)
    # Just above the limit: fine.
    q = np.array([[0.5, 0.5], [-0.3, 0.2], [0.5, 0.5 + 2e-12]])
    st_ = coverage_state(q, [3.0, 4.0, 3.0], D, MIX2)
    assert abs(st_.masses.sum() - GENZ_MIX2) <= 1e-9


def test_separation_limit_with_many_robots_uses_the_sorted_search():
    rng = np.random.default_rng(0)
    p = rng.uniform((XMIN, YMIN), (XMAX, YMAX), (60, 2))
    p[47] = p[12] + np.array([0.0, 3e-13])
    with pytest.raises(ValueError, match=r"robots 12 and 47 are 3e-13 m apart"):
        coverage_state(p, np.full(60, 5.0), D, MIX2)
    p[47] = p[12] + np.array([4e-12, 0.0])  # above the limit
    st_ = coverage_state(p, np.full(60, 5.0), D, MIX2, jacobian=False)
    assert abs(st_.masses.sum() - GENZ_MIX2) <= 1e-9


# --------------------------------------------------------------------------- weights


def test_weight_ratio_beyond_the_limit_is_rejected_naming_the_field():
    """Issue 12: weights spanning 1e-30 .. 9 gave costs of 1.7e6, -2.8e76 and NaN."""
    rng = np.random.default_rng(0)
    p = rng.uniform((-1.5, -0.9), (1.5, 0.9), (6, 2))
    for low in (1e-30, 1e-10, 9.0 / MAX_WEIGHT_RATIO / 1.01):
        w = np.array([low, 3, 5, 7, 9, 4])
        with pytest.raises(ValueError, match=r"weights: ratio max/min .* exceeds 1e\+06"):
            coverage_state(p, w, D, MIX2)
    # The grid method has no such limit (it has no cancellation to fear).
    gr = coverage_state(p, [1e-30, 3, 5, 7, 9, 4], D, MIX2, method="grid", resolution=0.02)
    assert np.isfinite(gr.cost)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31), st.floats(3.0, math.log10(MAX_WEIGHT_RATIO) - 1e-9))
def test_light_robot_up_to_the_weight_limit_gets_a_correct_cost(seed, log_ratio):
    """A robot lighter than the heaviest by up to MAX_WEIGHT_RATIO: its cell lies in its
    Apollonius disk with any heavier robot j, of radius rho = w_i w_j d / (w_j^2 - w_i^2).
    Removing it changes the masses by at most the disk's mass and the cost by at most the
    disk's mass times max psi_j over the disk -- so the cost must agree with the cost
    without it to 1e-9 (it used to go wrong by 1e76)."""
    rng = np.random.default_rng(seed)
    p = rng.uniform((-1.5, -0.9), (1.5, 0.9), (6, 2))
    w = rng.uniform(3.0, 9.0, 6)
    w[0] = w.max() / 10**log_ratio
    full = coverage_state(p, w, D, MIX2)
    rest = coverage_state(p[1:], w[1:], D, MIX2)
    d = np.hypot(*(p[1:] - p[0]).T)
    rho = w[0] * w[1:] * d / (w[1:] ** 2 - w[0] ** 2)
    j = int(np.argmin(rho))
    disk_mass = math.pi * rho[j] ** 2 * peak_density(MIX2)
    cost_bound = disk_mass * (d[j] + 2 * rho[j]) ** 2 / w[1 + j] ** 2
    assert 0.0 <= full.masses[0] <= disk_mass * (1 + 1e-9) + 1e-15
    np.testing.assert_allclose(full.masses[1:], rest.masses, rtol=0, atol=disk_mass + 1e-13)
    assert abs(full.cost - rest.cost) <= 1e-9 * rest.cost + cost_bound
    assert np.isfinite(full.dc_dp).all()


# --------------------------------------------------------------------------- self-check


def _drop_one_piece(monkeypatch, k: int = 0) -> None:
    """Make the cell construction lose its k-th shared piece (a broken geometry)."""
    original = cells._build

    def lossy(p, w, d, prune, *warm):
        geo = original(p, w, d, prune, *warm)
        keep = np.arange(geo.arc_inner.size) != k
        fields = ("arc_inner", "arc_outer", "arc_q0", "arc_t", "arc_n", "arc_kappa", "arc_s")
        fields += ("arc_start", "arc_end")
        return cells._replace(geo, **{f: getattr(geo, f)[keep] for f in fields})

    monkeypatch.setattr(cells, "_build", lossy)


def test_contour_gaps_are_zero_for_exact_cells_and_flag_a_missing_piece(monkeypatch):
    rng = np.random.default_rng(3)
    p = rng.uniform((XMIN, YMIN), (XMAX, YMAX), (9, 2))
    w = rng.uniform(3, 9, 9)
    geo = cell_geometry(p, w, D)
    assert geo.contour_gaps.shape == (9,) and geo.contour_gaps.max() <= 1e-13
    # The area-closure measure is the third of them (an exact differential).
    assert geo.closure_error <= 6.4 * 1e-13
    _drop_one_piece(monkeypatch)
    broken = cell_geometry(p, w, D)
    i, j = geo.arc_inner[0], geo.arc_outer[0]
    assert broken.contour_gaps[i] > 1e-3 and broken.contour_gaps[j] > 1e-3


def test_self_check_raises_when_all_pairs_are_broken_too(monkeypatch):
    """A boundary piece missing from the cells (here on purpose, for every construction):
    the exact path raises CoverageNumericsError instead of returning wrong masses."""
    rng = np.random.default_rng(3)
    p = rng.uniform((XMIN, YMIN), (XMAX, YMAX), (9, 2))
    w = rng.uniform(3, 9, 9)
    _drop_one_piece(monkeypatch)
    with pytest.raises(CoverageNumericsError, match=r"boundary does not close"):
        coverage_state(p, w, D, MIX2)


def test_self_check_falls_back_to_all_pairs(monkeypatch):
    """Pruned candidates that lose a neighbour pair, with the geometry's own check switched
    off: the exact path's self-check notices, recomputes from all pairs and returns the
    right answer (marked fell_back)."""
    rng = np.random.default_rng(4)
    p = rng.uniform((XMIN, YMIN), (XMAX, YMAX), (30, 2))
    w = rng.uniform(3, 9, 30)
    good = coverage_state(p, w, D, MIX2)
    victim = sorted(good.neighbors)[7]
    drop_candidate_pair(monkeypatch, victim)
    monkeypatch.setattr(cells, "_passes", lambda geo: True)
    st_ = coverage_state(p, w, D, MIX2)
    assert st_.geometry.fell_back and not st_.geometry.pruned
    np.testing.assert_allclose(st_.masses, good.masses, rtol=0, atol=1e-13)
    assert st_.neighbors == good.neighbors


def test_self_check_compares_the_masses_with_the_density_mass_in_the_arena(monkeypatch):
    """The masses' sum is checked against an independent rectangle mass: a wrong one (here
    faked) is reported with both numbers."""
    p, w = [[0.1, 0.2], [0.5, 0.5], [-0.7, -0.1]], [3.0, 4.0, 5.0]
    real = coverage_exact.components

    def wrong(mix, d):
        comp = real(mix, d)
        return comp._replace(box_mass=comp.box_mass * 1.5)

    monkeypatch.setattr(coverage_exact, "components", wrong)
    with pytest.raises(CoverageNumericsError, match=r"the cell masses add up to 1\.9"):
        coverage_state(p, w, D, MIX2)


# --------------------------------------------------------------------------- final guard


def test_non_finite_results_are_never_returned(monkeypatch):
    """Whatever goes wrong inside, a NaN or inf is reported, naming the field."""
    p, w = [[0.1, 0.2], [0.5, 0.5]], [3.0, 4.0]
    nan_density = lambda q: np.full(len(q), np.nan)  # noqa: E731
    with pytest.raises(CoverageNumericsError, match=r"non-finite values: masses \(2 of 2"):
        coverage_state(p, w, D, nan_density, method="grid", resolution=0.05)
    real = coverage_exact._jacobian

    def broken(*args):
        J = real(*args)
        J[1, 2] = np.inf
        return J

    monkeypatch.setattr(coverage_exact, "_jacobian", broken)
    with pytest.raises(
        CoverageNumericsError, match=r"dc_dp \(1 of 16 entries, first inf at \(1, 2\)\)"
    ):
        coverage_state(p, w, D, MIX2)
    assert np.isfinite(coverage_state(p, w, D, MIX2, jacobian=False).centroids).all()


def test_robot_at_huge_coordinates_raises_instead_of_returning_nan():
    """|q - p|^2 overflows for a robot at 1e160 (its cell is empty, and inf * 0 is NaN): a
    clear error, not a NaN cost.  (The grid never forms that product and is fine.)"""
    p = [[0.1, 0.2], [1e160, 0.0]]
    with pytest.warns(RuntimeWarning), pytest.raises(CoverageNumericsError, match=r"cost"):
        coverage_state(p, [3.0, 4.0], D, MIX2)
    gr = coverage_state(p, [3.0, 4.0], D, MIX2, method="grid", resolution=0.05)
    assert np.isfinite(gr.cost) and gr.masses[1] == 0.0
