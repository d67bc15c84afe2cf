"""``coverage_state(method="exact")`` against oracles: a fine grid, ``scipy.integrate.dblquad``
over single cells, central finite differences of the centroids, and the degenerate cases
the issue names (robots at one point, on or outside the edge, empty / non-convex /
disconnected / nearly empty cells, near-singular covariances, (nearly) equal weights)."""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy import integrate

from controllers import coverage as coverage_module
from controllers.coverage import coverage_state
from controllers.density import GaussianMixture
from tests.coverage_helpers import rotated

D = (-1.6, 1.6, -1.0, 1.0)
XMIN, XMAX, YMIN, YMAX = D


def random_mixture(rng: np.random.Generator, g: int, smin: float, smax: float) -> GaussianMixture:
    means = np.column_stack((rng.uniform(-1.2, 1.2, g), rng.uniform(-0.7, 0.7, g)))
    covs = [rotated(*rng.uniform(smin, smax, 2), rng.uniform(0, np.pi)) for _ in range(g)]
    return GaussianMixture(means, np.array(covs), rng.uniform(0.5, 1.5, g))


def spread_points(rng: np.random.Generator, n: int, sep: float = 0.15) -> np.ndarray:
    pts: list[np.ndarray] = []
    while len(pts) < n:
        q = np.array([rng.uniform(XMIN, XMAX), rng.uniform(YMIN, YMAX)])
        if all(np.hypot(*(q - r)) >= sep for r in pts):
            pts.append(q)
    return np.array(pts)


def scalar_density(mix: GaussianMixture):
    """The mixture's density as a plain scalar function (an independent evaluation)."""
    comps = []
    for mu, S, wt in zip(mix.means, mix.covariances, mix.weights, strict=True):
        a, b, c = S[0, 0], S[0, 1], S[1, 1]
        det = a * c - b * b
        comps.append(
            (mu[0], mu[1], c / det, -b / det, a / det, wt / (2 * math.pi * math.sqrt(det)))
        )

    def f(x: float, y: float) -> float:
        total = 0.0
        for mx, my, ixx, ixy, iyy, k in comps:
            dx, dy = x - mx, y - my
            total += k * math.exp(-0.5 * (ixx * dx * dx + 2 * ixy * dx * dy + iyy * dy * dy))
        return total

    return f


def dblquad_moments(f, y0, y1, xlo, xhi, p=(0.0, 0.0)) -> np.ndarray:
    """``[int f, int x f, int y f, int |q - p|^2 f]`` over ``{y0<y<y1, xlo(y)<x<xhi(y)}``."""
    kernels = (
        lambda x, y: f(x, y),
        lambda x, y: x * f(x, y),
        lambda x, y: y * f(x, y),
        lambda x, y: ((x - p[0]) ** 2 + (y - p[1]) ** 2) * f(x, y),
    )
    out = []
    for k in kernels:
        val, _ = integrate.dblquad(k, y0, y1, xlo, xhi, epsabs=1e-13, epsrel=1e-12)
        out.append(val)
    return np.array(out)


def box_moments(f, p=(0.0, 0.0)) -> np.ndarray:
    return dblquad_moments(f, YMIN, YMAX, lambda y: XMIN, lambda y: XMAX, p)


def disk_limits(c, r):
    def lo(y):
        h = r * r - (y - c[1]) ** 2
        return c[0] - math.sqrt(max(h, 0.0))

    def hi(y):
        h = r * r - (y - c[1]) ** 2
        return c[0] + math.sqrt(max(h, 0.0))

    return c[1] - r, c[1] + r, lo, hi


def apollonius(p_light, p_heavy, w_light, w_heavy):
    """Centre and radius of the Apollonius circle (30)."""
    pl, ph = np.asarray(p_light, float), np.asarray(p_heavy, float)
    a, b = w_light**2, w_heavy**2
    center = (b * pl - a * ph) / (b - a)
    radius = w_light * w_heavy * np.linalg.norm(pl - ph) / (b - a)
    return center, float(radius)


def cell_values(state, i):
    return np.array([state.masses[i], *state.first_moments[i]])


MIX2 = GaussianMixture(
    np.array([[0.2, 0.3], [-0.5, -0.4]]),
    np.array([rotated(0.15, 0.1, 0.4), rotated(0.2, 0.12, -0.9)]),
)


# --------------------------------------------------------------------------- dblquad oracle


def test_disk_cell_and_its_complement_match_dblquad():
    """Two robots: the lighter one's cell is the Apollonius disk, the heavier one's the
    arena minus it (non-convex, with a hole)."""
    pl, ph, wl, wh = (0.3, 0.1), (0.9, -0.2), 3.0, 6.0
    c, r = apollonius(pl, ph, wl, wh)
    assert c[0] - r > XMIN and c[0] + r < XMAX and c[1] - r > YMIN and c[1] + r < YMAX
    st_ = coverage_state(np.array([pl, ph]), [wl, wh], D, MIX2, mass_floor=1e-12)
    f = scalar_density(MIX2)
    disk = dblquad_moments(f, *disk_limits(c, r), p=pl)
    box = box_moments(f, p=ph)
    rest = box - dblquad_moments(f, *disk_limits(c, r), p=ph)
    np.testing.assert_allclose(cell_values(st_, 0), disk[:3], rtol=0, atol=1e-9)
    np.testing.assert_allclose(cell_values(st_, 1), rest[:3], rtol=0, atol=1e-9)
    cost = disk[3] / wl**2 + rest[3] / wh**2
    assert abs(st_.cost - cost) <= 1e-9
    assert st_.geometry is not None and len(st_.geometry.cell_boundary(0)) == 1  # one full circle


def test_intersection_of_two_disks_matches_dblquad():
    """Three robots: the lightest one's cell is the intersection of its two Apollonius disks."""
    p = np.array([[0.0, 0.0], [0.7, 0.2], [-0.4, 0.6]])
    w = np.array([3.0, 5.0, 6.0])
    (c1, r1), (c2, r2) = apollonius(p[0], p[1], 3, 5), apollonius(p[0], p[2], 3, 6)
    st_ = coverage_state(p, w, D, MIX2)
    f = scalar_density(MIX2)
    y0, y1 = max(c1[1] - r1, c2[1] - r2, YMIN), min(c1[1] + r1, c2[1] + r2, YMAX)
    l1, h1 = disk_limits(c1, r1)[2:]
    l2, h2 = disk_limits(c2, r2)[2:]

    def lo(y):
        return max(l1(y), l2(y), XMIN)

    def hi(y):
        return max(lo(y), min(h1(y), h2(y), XMAX))

    # Split the y-range where the limits have kinks (the circles' intersections).
    dc = c2 - c1
    L = np.linalg.norm(dc)
    a = (r1 * r1 - r2 * r2 + L * L) / (2 * L)
    h = math.sqrt(r1 * r1 - a * a)
    mid = c1 + a * dc / L
    perp = np.array([-dc[1], dc[0]]) / L
    kinks = sorted(y for y in (mid[1] + h * perp[1], mid[1] - h * perp[1]) if y0 < y < y1)
    cuts = [y0, *kinks, y1]
    ref = sum(
        dblquad_moments(f, a_, b_, lo, hi) for a_, b_ in zip(cuts[:-1], cuts[1:], strict=True)
    )
    assert ref[0] > 0.05  # the cell holds real mass
    np.testing.assert_allclose(cell_values(st_, 0), ref[:3], rtol=0, atol=1e-9)


def test_equal_weight_polygon_cell_touching_edges_matches_dblquad():
    """Equal weights: the middle robot's cell is the strip between two bisectors, cut by the
    top and bottom edges (pieces of the arena's edges are part of its boundary)."""
    p = np.array([[-0.8, 0.1], [0.1, -0.1], [0.9, 0.2]])
    w = np.full(3, 7.0)
    st_ = coverage_state(p, w, D, MIX2)
    f = scalar_density(MIX2)
    # Bisector of a and b: (p_b - p_a) . q <= (|p_b|^2 - |p_a|^2) / 2 on a's side.
    n1, k1 = p[0] - p[1], (p[0] @ p[0] - p[1] @ p[1]) / 2  # middle's side: n1 . q <= k1
    n2, k2 = p[2] - p[1], (p[2] @ p[2] - p[1] @ p[1]) / 2

    def lo(y):
        return (k1 - n1[1] * y) / n1[0]  # n1[0] < 0: x >= ...

    def hi(y):
        return (k2 - n2[1] * y) / n2[0]  # n2[0] > 0: x <= ...

    ref = dblquad_moments(f, YMIN, YMAX, lo, hi)
    np.testing.assert_allclose(cell_values(st_, 1), ref[:3], rtol=0, atol=1e-9)
    edges = {bp.edge for bp in st_.geometry.cell_boundary(1)}
    assert edges == {None, "top", "bottom"}


def test_disconnected_cell_matches_dblquad():
    """A heavy robot outside the arena whose cell is cut in two by a light robot's disk
    spanning the arena's height: the arena minus the disk, in two parts."""
    pl, ph, wl, wh = (-0.2, 0.0), (-3.4, 0.0), 3.0, 9.0
    c, r = apollonius(pl, ph, wl, wh)
    assert r > 1.0 and c[0] - r > XMIN and c[0] + r < XMAX  # spans the height, not the width
    st_ = coverage_state(np.array([pl, ph]), [wl, wh], D, MIX2)
    f = scalar_density(MIX2)

    def lo(y):
        return c[0] - math.sqrt(r * r - (y - c[1]) ** 2)

    def hi(y):
        return c[0] + math.sqrt(r * r - (y - c[1]) ** 2)

    disk = dblquad_moments(f, YMIN, YMAX, lo, hi)
    rest = box_moments(f) - disk
    np.testing.assert_allclose(cell_values(st_, 0), disk[:3], rtol=0, atol=1e-9)
    np.testing.assert_allclose(cell_values(st_, 1), rest[:3], rtol=0, atol=1e-9)
    # Two separate loops: each part of the heavy cell is bounded by one arc and edge pieces.
    pieces = st_.geometry.cell_boundary(1)
    assert sum(bp.kind == "arc" for bp in pieces) == 2


# --------------------------------------------------------------------------- grid oracle


@pytest.mark.parametrize("seed", [0, 1])
def test_matches_one_millimetre_grid(seed):
    rng = np.random.default_rng(100 + seed)
    p = spread_points(rng, 5)
    w = 10 * rng.uniform(0.3, 0.9, 5)
    mix = random_mixture(rng, 2, 0.2, 0.35)
    ex = coverage_state(p, w, D, mix)
    gr = coverage_state(p, w, D, mix, method="grid", resolution=0.001, jacobian=False)
    np.testing.assert_allclose(ex.masses, gr.masses, rtol=1e-3, atol=1e-9)
    assert np.abs(ex.centroids - gr.centroids).max() <= 1e-3
    assert abs(ex.cost - gr.cost) <= 1e-3 * gr.cost


def test_grid_converges_to_exact():
    rng = np.random.default_rng(7)
    p = spread_points(rng, 6)
    w = 10 * rng.uniform(0.3, 0.9, 6)
    mix = random_mixture(rng, 2, 0.1, 0.3)
    ex = coverage_state(p, w, D, mix)
    errors = []
    for h in (0.016, 0.008, 0.004, 0.002):
        gr = coverage_state(p, w, D, mix, method="grid", resolution=h, jacobian=False)
        errors.append(
            np.abs(gr.masses - ex.masses).sum() + np.abs(gr.centroids - ex.centroids).sum()
        )
    assert all(b < a for a, b in zip(errors, errors[1:], strict=False))
    assert errors[-1] < errors[0] / 6.0


# --------------------------------------------------------------------------- dc/dp


@st.composite
def configurations(draw):
    n = draw(st.integers(2, 12))
    seed = draw(st.integers(0, 2**31))
    rng = np.random.default_rng(seed)
    p = np.column_stack((rng.uniform(XMIN, XMAX, n), rng.uniform(YMIN, YMAX, n)))
    d = np.hypot(*(p[:, None] - p[None]).transpose(2, 0, 1))
    assume(np.all(d[np.triu_indices(n, 1)] > 0.05))
    w = 10 * rng.uniform(0.3, 0.9, n)
    if draw(st.booleans()):
        w[: n // 2] = w[0]  # some equal weights (bisectors)
    g = draw(st.integers(1, 3))
    means = np.column_stack((rng.uniform(-1.3, 1.3, g), rng.uniform(-0.8, 0.8, g)))
    covs = [
        rotated(*np.exp(rng.uniform(np.log(0.08), np.log(0.5), 2)), rng.uniform(0, np.pi))
        for _ in range(g)
    ]
    return p, w, GaussianMixture(means, np.array(covs))


def central_differences(p, w, mix, h):
    """Central differences of the exact centroids: column ``2k + c`` is d c / d p[k, c]."""
    n = p.shape[0]
    fd = np.empty((2 * n, 2 * n))
    for k in range(n):
        for c in range(2):
            e = np.zeros_like(p)
            e[k, c] = h
            up = coverage_state(p + e, w, D, mix, jacobian=False).centroids
            dn = coverage_state(p - e, w, D, mix, jacobian=False).centroids
            fd[:, 2 * k + c] = ((up - dn) / (2 * h)).ravel()
    return fd


def assert_dc_dp_matches_central_differences(p, w, mix):
    """The exact dc/dp against central differences (h = 1e-6) of the exact centroids.

    The differences carry the centroids' own rounding noise divided by 2h, and that noise
    is not uniform: a cell's mass is a sum of contour terms of the order of the mixture's
    mass, so a cell holding 1e-10 of it has a centroid good to only ~1e-6 m, and its row of
    differences is noise (hypothesis found rows off by 3.6 at h = 1e-6 that agree to 2% at
    1e-4 and keep worsening as h shrinks, while every well-massed row agreed to 1e-6).
    The noise is measured, not guessed: central differences at 1e-12, where the true change
    is below 1e-12 m, are the noise alone; each row's tolerance adds that noise scaled to h.
    """
    J = coverage_state(p, w, D, mix).dc_dp
    assert np.isfinite(J).all()
    h, tiny = 1e-6, 1e-12
    fd = central_differences(p, w, mix, h)
    noise = np.abs(central_differences(p, w, mix, tiny) * (2 * tiny)).max(axis=1)  # metres
    # Relative to the Jacobian's size, plus each row's rounding noise seen through 2h
    # (three times the measured spread), plus a floor for |dc/dp| ~ 1e-9 (every cell's
    # density far from its boundary; a case hypothesis has found).
    tolerance = 1e-5 * np.abs(J).max() + 3 * noise[:, None] / (2 * h) + 1e-9
    assert np.all(np.abs(J - fd) <= tolerance), np.abs(J - fd).max()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(configurations())
def test_dc_dp_matches_central_differences(config):
    assert_dc_dp_matches_central_differences(*config)


def _jacobian_off_by_a_thousandth(*args, **kwargs):
    out = coverage_module.coverage_state(*args, **kwargs)  # the real one, not this module's
    return out if out.dc_dp is None else dataclasses.replace(out, dc_dp=out.dc_dp * 1.001)


def test_dc_dp_of_cells_with_almost_no_mass_matches_within_their_rounding_noise():
    """Two configurations hypothesis found (cells holding 3e-10 and 1e-13 of the mass, whose
    rows of differences are noise at h = 1e-6); and the same check rejects a Jacobian off
    by 0.1% in its well-massed rows."""
    for n, seed, g in ((4, 1877609093, 1), (6, 213483750, 2)):
        rng = np.random.default_rng(seed)
        p = np.column_stack((rng.uniform(XMIN, XMAX, n), rng.uniform(YMIN, YMAX, n)))
        w = 10 * rng.uniform(0.3, 0.9, n)
        means = np.column_stack((rng.uniform(-1.3, 1.3, g), rng.uniform(-0.8, 0.8, g)))
        covs = [
            rotated(*np.exp(rng.uniform(np.log(0.08), np.log(0.5), 2)), rng.uniform(0, np.pi))
            for _ in range(g)
        ]
        mix = GaussianMixture(means, np.array(covs))
        masses = coverage_state(p, w, D, mix).masses
        assert masses.min() < 1e-9 * masses.sum()  # the case: a cell with almost no mass
        assert_dc_dp_matches_central_differences(p, w, mix)
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(sys.modules[__name__], "coverage_state", _jacobian_off_by_a_thousandth)
            with pytest.raises(AssertionError):
                assert_dc_dp_matches_central_differences(p, w, mix)


def test_dc_dp_blocks_vanish_for_non_neighbours():
    rng = np.random.default_rng(3)
    p = spread_points(rng, 15, 0.3)
    w = 10 * rng.uniform(0.3, 0.9, 15)
    st_ = coverage_state(p, w, D, random_mixture(rng, 2, 0.1, 0.4))
    blocks = st_.dc_dp.reshape(15, 2, 15, 2)
    for i in range(15):
        for j in range(15):
            linked = i == j or (min(i, j), max(i, j)) in st_.neighbors
            assert linked or not blocks[i, :, j, :].any()  # (37)


# --------------------------------------------------------------------------- degenerate cases


def test_two_robots_at_one_point_raise():
    with pytest.raises(ValueError, match="robots 0 and 2 are at the same point"):
        coverage_state([[0.1, 0.2], [0.5, 0.5], [0.1, 0.2]], [3, 4, 5], D, MIX2)


def test_exact_needs_a_gaussian_mixture_and_is_its_default():
    p, w = [[0.1, 0.2], [0.5, 0.5]], [3.0, 4.0]
    assert coverage_state(p, w, D, MIX2).method == "exact"
    assert coverage_state(p, w, D, lambda q: np.ones(len(q))).method == "grid"
    with pytest.raises(ValueError, match="density must be a GaussianMixture"):
        coverage_state(p, w, D, lambda q: np.ones(len(q)), method="exact")
    with pytest.raises(ValueError, match="method must be 'grid' or 'exact', got 'fast'"):
        coverage_state(p, w, D, MIX2, method="fast")


def test_robots_on_the_edge_and_outside():
    """Robots may stand on an edge or outside: cells still partition the arena; a robot
    whose cell misses the arena gets mass 0, its own position as centroid, and dc/dp = I."""
    p = np.array([[XMAX, 0.0], [0.0, YMIN], [-0.5, 0.3], [8.0, 5.0], [-2.0, 0.2]])
    w = np.array([5.0, 6.0, 7.0, 3.0, 4.0])
    st_ = coverage_state(p, w, D, MIX2)
    box = box_moments(scalar_density(MIX2))
    assert abs(st_.masses.sum() - box[0]) <= 1e-10
    np.testing.assert_allclose(st_.first_moments.sum(axis=0), box[1:3], atol=1e-10)
    assert st_.geometry.cell_boundary(3) == [] and st_.masses[3] == 0.0
    np.testing.assert_array_equal(st_.centroids[3], p[3])
    np.testing.assert_allclose(st_.dc_dp[6:8, 6:8], np.eye(2))
    assert np.isfinite(st_.dc_dp).all()
    # Areas by Green's theorem add up to the arena's.
    assert abs(st_.geometry.areas.sum() - 6.4) <= 1e-12
    gr = coverage_state(p, w, D, MIX2, method="grid", resolution=0.002, jacobian=False)
    np.testing.assert_allclose(st_.masses, gr.masses, atol=2e-4)


@pytest.mark.slow  # real-time or heavy: moved to the slow tier to keep the fast one short
def test_nearly_empty_cell_has_a_defined_centroid():
    """Mass -> 0: no NaN or inf; the regularised centroid (Q + eps p)/(m + eps) tends to p."""
    mix = GaussianMixture(np.array([[-1.2, -0.7]]), np.array([rotated(0.02, 0.03, 0.3)]))
    p = np.array([[-1.1, -0.6], [1.5, 0.9], [1.2, 0.95], [0.0, 0.0]])
    w = np.array([5.0, 3.0, 4.0, 6.0])
    st_ = coverage_state(p, w, D, mix)
    assert np.isfinite(st_.masses).all() and np.isfinite(st_.centroids).all()
    assert np.isfinite(st_.dc_dp).all() and np.isfinite(st_.cost)
    assert st_.masses[1] < 1e-100 and st_.masses[1] >= 0.0
    np.testing.assert_allclose(st_.centroids[1], p[1], atol=1e-12)
    np.testing.assert_allclose(st_.dc_dp[2:4, 2:4], np.eye(2), atol=1e-9)
    # A moderately light cell: relative accuracy is kept (against the grid's error scale).
    ref = coverage_state(p, w, D, mix, method="grid", resolution=0.0005, jacobian=False)
    assert abs(st_.masses[0] - ref.masses[0]) <= 1e-3 * ref.masses[0]


@pytest.mark.parametrize("angle", [0.0, 0.5, np.pi / 2, 2.2])
def test_near_singular_covariance(angle):
    """Condition number 1e8 (sd 0.2 along a needle, 2e-5 across it): the masses stay finite,
    non-negative and sum to the arena's mass, and tend to the needle's line limit (the 1D
    Gaussian along its axis, split where the axis crosses the cells) within 1e-4."""
    S = rotated(0.2, 0.2e-4, angle)
    assert 0.99e8 < np.linalg.cond(S) < 1.01e8
    mu = np.array([0.1, 0.05])
    mix = GaussianMixture(mu[None], S[None])
    rng = np.random.default_rng(5)
    p = spread_points(rng, 9, 0.3)
    w = 10 * rng.uniform(0.3, 0.9, 9)
    st_ = coverage_state(p, w, D, mix)
    assert np.isfinite(st_.masses).all() and np.isfinite(st_.dc_dp).all()
    assert st_.masses.min() >= -1e-15
    # Line limit: sample the axis finely and give each sample to its weighted-nearest robot.
    v = np.linspace(-2.0, 2.0, 800_001)
    e = np.array([math.cos(angle), math.sin(angle)])
    q = mu + v[:, None] * e
    inside = (q[:, 0] > XMIN) & (q[:, 0] < XMAX) & (q[:, 1] > YMIN) & (q[:, 1] < YMAX)
    dens = np.exp(-0.5 * (v / 0.2) ** 2) / (0.2 * math.sqrt(2 * math.pi)) * inside * (v[1] - v[0])
    d2 = ((q[:, None, :] - p[None]) ** 2).sum(-1) / w**2
    owner = d2.argmin(axis=1)
    line_mass = np.bincount(owner, weights=dens, minlength=9)
    assert abs(st_.masses.sum() - line_mass.sum()) <= 1e-6
    np.testing.assert_allclose(st_.masses, line_mass, atol=1e-4)


def test_equal_and_nearly_equal_weights_agree():
    """Weights equal (bisectors) or in ratio 1 + 1e-12 (circles of radius ~1e12): same cells."""
    rng = np.random.default_rng(11)
    p = spread_points(rng, 7, 0.25)
    mix = random_mixture(rng, 2, 0.1, 0.3)
    w_eq = np.full(7, 6.0)
    w_near = w_eq * (1.0 + 1e-12 * np.arange(7))
    a = coverage_state(p, w_eq, D, mix)
    b = coverage_state(p, w_near, D, mix)
    np.testing.assert_allclose(b.masses, a.masses, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(b.centroids, a.centroids, atol=1e-9)
    np.testing.assert_allclose(b.dc_dp, a.dc_dp, atol=1e-7)
    assert a.neighbors == b.neighbors
    assert (a.geometry.arc_kappa == 0).all() and (b.geometry.arc_kappa > 0).any()
    gr = coverage_state(p, w_eq, D, mix, method="grid", resolution=0.002, jacobian=False)
    np.testing.assert_allclose(a.masses, gr.masses, atol=2e-4)
