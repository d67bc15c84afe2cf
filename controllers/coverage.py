"""Weighted Voronoi coverage: cells (16), cost (17), masses (22), centroids (23), dc/dp (35)-(37).

:func:`coverage_state` is the public entry point and dispatches on ``method``:

* ``"exact"`` (the default for a :class:`~controllers.density.GaussianMixture`):
  exact cell boundaries (:mod:`controllers.cells`), area integrals by Green's
  theorem with the conditional-Gaussian antiderivatives
  (:mod:`controllers.gaussian_integrals`), boundary integrals (35)-(36) by
  adaptive Gauss-Legendre quadrature on each shared piece
  (:mod:`controllers.coverage_exact`).  No grid anywhere.
* ``"grid"`` (the default for any other density callable, and the test oracle):
  described next.

``method="grid"`` is the reference method: area integrals by the midpoint rule on a cell-centred raster
of spacing ``resolution``, and the boundary integrals (35)-(36) by the midpoint
rule along the exact Apollonius curves (clipped to the arena exactly), keeping
the samples where the pair is the weighted-nearest.  It works for any density
callable.

Defined limits (both methods): robots closer together than
``controllers.cells.MIN_SEPARATION_RTOL`` (1e-12) times their coordinates' magnitude raise
``ValueError`` naming both robots and their distance (the same point is the limit case);
above it the exact cells are exact to rounding.  ``method="exact"`` also rejects weight
ratios ``max/min`` above ``controllers.coverage_exact.MAX_WEIGHT_RATIO`` (1e6), checks its
masses against the density's mass in the arena on every call (falling back to all
candidate pairs, then raising :class:`CoverageNumericsError`), and no method returns a
non-finite value: a NaN or inf anywhere in the result raises
:class:`CoverageNumericsError` naming the field.

Small masses: the centroid is regularised as
``c_i = (int_S_i q f + eps p_i) / (m_i + eps)`` with ``eps = mass_floor``, so a
cell with (numerically) no mass has its centroid at its robot, never NaN; for
``m_i >> eps`` this is (23) to relative accuracy ``eps / m_i``.  ``dc_dp`` is the
exact derivative of the regularised centroid.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from controllers.apollonius import PairCurve, box_intervals, pair_curve
from controllers.cells import CellGeometry, validate_inputs
from controllers.coverage_exact import MAX_WEIGHT_RATIO, CoverageNumericsError, exact_coverage
from controllers.density import GaussianMixture

Array = NDArray[np.float64]
Density = Callable[[Array], Array]
Domain = tuple[float, float, float, float]

DEFAULT_MASS_FLOOR = 1e-300
_GRID_CHUNK = 1 << 19


@dataclass(frozen=True)
class CoverageState:
    """Coverage quantities of one configuration.

    Attributes:
        masses: ``(N,)`` cell masses m_i, eq. (22).
        first_moments: ``(N,2)`` integrals of ``q f`` over each cell.
        centroids: ``(N,2)`` centres of mass c_i, eq. (23) (regularised, see module doc).
        cost: the locational cost C, eq. (17).
        dc_dp: ``(2N,2N)`` Jacobian; block ``(i,j)`` is ``dc_i/dp_j``, eqs. (35)-(37)
            (None when computed with ``jacobian=False``).
        neighbors: pairs ``(i,j)``, ``i < j``, whose cells share a boundary of positive length
            (None when computed with ``jacobian=False``).
        method: the integration method used.
        geometry: the exact cell boundary pieces (``method="exact"``; None for the grid).
        previous_centroids: ``(N,2)`` centroids of the same cells under the ``previous``
            density, when one was given (for dc/dt (38)); else None.
        cell_costs: ``(N,)`` each cell's term of (17),
            ``int_{S_i} |p_i - q|^2 / f_pc(r_i)^2 f(q) dq``: robot ``i``'s share of ``cost``
            (which is their sum).
    """

    masses: Array
    first_moments: Array
    centroids: Array
    cost: float
    dc_dp: Array | None
    neighbors: frozenset[tuple[int, int]] | None
    method: str
    geometry: CellGeometry | None = None
    previous_centroids: Array | None = None
    cell_costs: Array | None = None


def coverage_state(
    positions: ArrayLike,
    weights: ArrayLike,
    domain: ArrayLike,
    density: Density,
    method: str | None = None,
    resolution: float = 0.01,
    boundary_spacing: float | None = None,
    mass_floor: float = DEFAULT_MASS_FLOOR,
    jacobian: bool = True,
    previous: Density | None = None,
    warm_start: CellGeometry | bool = False,
) -> CoverageState:
    """Coverage state of robots at ``positions`` with weights ``f_pc(r_i)``.

    Args:
        positions: ``(N,2)`` robot positions (they may lie outside ``domain``).
        weights: ``(N,)`` positive weights ``f_pc(r_i)``; equal weights give the
            ordinary Voronoi diagram.
        domain: ``(xmin, xmax, ymin, ymax)`` of the arena D.
        density: callable mapping ``(K,2)`` points to ``(K,)`` density values.
        method: ``"exact"`` or ``"grid"``; default ``"exact"`` when ``density`` is a
            :class:`~controllers.density.GaussianMixture`, else ``"grid"``.
            ``"exact"`` requires a GaussianMixture.
        resolution: grid spacing (m) for ``method="grid"`` (ignored by ``"exact"``).
        boundary_spacing: sample spacing (m) along boundaries for dc/dp with
            ``method="grid"`` (default ``resolution / 4``; ignored by ``"exact"``).
        mass_floor: regulariser ``eps`` of the centroids (see module doc).
        jacobian: compute ``dc_dp`` and ``neighbors`` (False: both None, for callers
            that need only the centroids, such as dc/dt).
        previous: another density (the previous step's), whose centroids on these same
            cells are returned as ``previous_centroids`` -- what dc/dt (38) needs -- from the
            same cell construction and, for many components, the same panels
            (:mod:`controllers.coverage_exact`).  With ``method="exact"`` it must be a
            GaussianMixture.
        warm_start: ``method="exact"``: the previous call's ``geometry`` (or ``True`` on the
            first of a sequence of calls): the cells' candidate neighbours are reused while
            they provably cover the robots' new positions (:mod:`controllers.cells`, "Warm
            start"), with the same cells as a fresh construction (ignored by ``"grid"``).

    Raises:
        ValueError: bad shapes or values, naming the field; in particular two robots
            closer than ``MIN_SEPARATION_RTOL = 1e-12`` times their coordinates' magnitude
            (``max(|x|, |y|)`` over the two robots and the arena's corners: 1.6e-12 m in
            the paper's arena), naming both robots and their distance -- below it
            ``dc_dp``, which grows like 1/distance, passes ~1e12, and from ~1e-15 on the
            two robots' shared boundary is no longer resolved; above it the cells are
            exact to rounding.  With
            ``method="exact"``, weights whose ratio ``max/min`` exceeds
            ``MAX_WEIGHT_RATIO = 1e6`` (the cost of a light robot's tiny cell loses digits
            in proportion to the ratio; see :mod:`controllers.coverage_exact`).
        CoverageNumericsError: ``method="exact"``: the cell masses do not add up to the
            density's mass in the arena (or a cell's contour does not close) even on
            cells from all candidate pairs; any method: a non-finite value in the
            result (the message names the field).
    """
    p, w, d = validate_inputs(positions, weights, domain)
    if method is None:
        method = "exact" if isinstance(density, GaussianMixture) else "grid"
    if method not in ("grid", "exact"):
        raise ValueError(f"method must be 'grid' or 'exact', got {method!r}")
    if not mass_floor > 0:
        raise ValueError(f"mass_floor must be positive, got {mass_floor!r}")
    if method == "exact":
        if not isinstance(density, GaussianMixture):
            raise ValueError(
                f"density must be a GaussianMixture for method='exact', got {type(density).__name__}"
            )
        ratio = float(w.max() / w.min())
        if not ratio <= MAX_WEIGHT_RATIO:
            raise ValueError(
                f"weights: ratio max/min {ratio:.3g} exceeds {MAX_WEIGHT_RATIO:g}, the largest "
                "method='exact' supports (a light robot's tiny cell would get a cost with "
                "no correct digits)"
            )
        if previous is not None and not isinstance(previous, GaussianMixture):
            raise ValueError(
                "previous must be a GaussianMixture for method='exact', got "
                f"{type(previous).__name__}"
            )
        ex = exact_coverage(
            p, w, d, density, float(mass_floor), jacobian, previous=previous, warm=warm_start
        )
        return _finite(
            CoverageState(
                masses=ex.masses,
                first_moments=ex.first_moments,
                centroids=ex.centroids,
                cost=ex.cost,
                dc_dp=ex.dc_dp,
                neighbors=ex.geometry.neighbors if jacobian else None,
                method=method,
                geometry=ex.geometry,
                previous_centroids=ex.previous_centroids,
                cell_costs=ex.cell_costs,
            )
        )
    if not (np.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be positive, got {resolution!r}")
    spacing = resolution / 4.0 if boundary_spacing is None else float(boundary_spacing)
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"boundary_spacing must be positive, got {boundary_spacing!r}")

    with np.errstate(all="ignore"):  # anything non-finite is reported by _finite
        masses, moments, cost, cells = grid_integrals(p, w, d, density, resolution)
        before = None
        if previous is not None:
            m_prev, q_prev, _, _ = grid_integrals(p, w, d, previous, resolution)
            before = (q_prev + mass_floor * p) / (m_prev + mass_floor)[:, None]
        if not jacobian:
            centroids = (moments + mass_floor * p) / (masses + mass_floor)[:, None]
            return _finite(
                CoverageState(
                    masses, moments, centroids, cost, None, None, method, None, before, cells
                )
            )
        dm_dp, dQ_dp, neighbors = sampled_boundary_derivatives(p, w, d, density, spacing)
        centroids, dc_dp = regularised_centroids(p, masses, moments, dm_dp, dQ_dp, mass_floor)
    return _finite(
        CoverageState(
            masses=masses,
            first_moments=moments,
            centroids=centroids,
            cost=cost,
            dc_dp=dc_dp,
            neighbors=neighbors,
            method=method,
            previous_centroids=before,
            cell_costs=cells,
        )
    )


_CHECKED_FIELDS = (
    "masses",
    "first_moments",
    "centroids",
    "cost",
    "dc_dp",
    "previous_centroids",
    "cell_costs",
)


def _finite(state: CoverageState) -> CoverageState:
    """``state``, or :class:`CoverageNumericsError` naming each field with a NaN or inf
    (the last guard: a non-finite value is never returned)."""
    # One sum per field is finite unless some entry is (or the sum overflows, ~1e308);
    # only then look closer.
    total = state.masses.sum() + state.first_moments.sum() + state.centroids.sum() + state.cost
    if state.dc_dp is not None:
        total += state.dc_dp.sum()
    if state.previous_centroids is not None:
        total += state.previous_centroids.sum()
    if np.isfinite(total):
        return state
    bad = []
    for name in _CHECKED_FIELDS:
        value = getattr(state, name)
        if value is None:
            continue
        a = np.asarray(value, dtype=np.float64)
        ok = np.isfinite(a)
        if not ok.all():
            k = int(a.size - np.count_nonzero(ok))
            first = np.unravel_index(int(np.argmin(ok.ravel())), a.shape) if a.ndim else ()
            at = tuple(map(int, first))
            bad.append(f"{name} ({k} of {a.size} entries, first {float(a[first])!r} at {at})")
    if bad:
        raise CoverageNumericsError(
            f"coverage_state(method={state.method!r}) produced non-finite values: " + "; ".join(bad)
        )
    return state


def weighted_sq_distances(points: Array, positions: Array, weights: Array) -> Array:
    """``||q - p_k||^2 / w_k^2`` for every point and robot, shape ``(K, N)``."""
    diff = points[:, None, :] - positions[None, :, :]
    return np.einsum("kni,kni->kn", diff, diff) / (weights * weights)


def cell_owner(points: ArrayLike, positions: ArrayLike, weights: ArrayLike) -> NDArray[np.int64]:
    """Index of the cell (16) each ``(K,2)`` point belongs to (ties go to the lower index)."""
    q = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    p = np.asarray(positions, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    return np.argmin(weighted_sq_distances(q, p, w), axis=1)


def grid_points(domain: Domain, resolution: float) -> tuple[Array, Array, float]:
    """Cell centres of a raster over ``domain``: x (nx,), y (ny,) and the cell area."""
    xmin, xmax, ymin, ymax = domain
    nx = max(1, int(np.ceil((xmax - xmin) / resolution - 1e-9)))
    ny = max(1, int(np.ceil((ymax - ymin) / resolution - 1e-9)))
    hx, hy = (xmax - xmin) / nx, (ymax - ymin) / ny
    xs = xmin + (np.arange(nx) + 0.5) * hx
    ys = ymin + (np.arange(ny) + 0.5) * hy
    return xs, ys, hx * hy


def grid_integrals(
    p: Array, w: Array, domain: Domain, density: Density, resolution: float
) -> tuple[Array, Array, float, Array]:
    """Masses (22), first moments, cost (17) and each cell's term of it by the midpoint rule
    on a raster."""
    xs, ys, area = grid_points(domain, resolution)
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    pts = np.column_stack((X.ravel(), Y.ravel()))
    n = p.shape[0]
    masses = np.zeros(n)
    moments = np.zeros((n, 2))
    cost = 0.0
    cells = np.zeros(n)
    for start in range(0, pts.shape[0], _GRID_CHUNK):
        q = pts[start : start + _GRID_CHUNK]
        f = np.asarray(density(q), dtype=np.float64) * area
        d2 = weighted_sq_distances(q, p, w)
        owner = np.argmin(d2, axis=1)
        masses += np.bincount(owner, weights=f, minlength=n)
        moments[:, 0] += np.bincount(owner, weights=f * q[:, 0], minlength=n)
        moments[:, 1] += np.bincount(owner, weights=f * q[:, 1], minlength=n)
        terms = f * d2[np.arange(q.shape[0]), owner]
        cost += float(np.sum(terms))
        cells += np.bincount(owner, weights=terms, minlength=n)
    return masses, moments, cost, cells


def boundary_factors(
    q: Array, p_a: Array, p_b: Array, w_a: float, w_b: float
) -> tuple[Array, Array]:
    """``a_a = (q-p_a)/(w_a^2 g)`` and ``a_b = (q-p_b)/(w_b^2 g)``, ``g = ||(q-p_a)/w_a^2 - (q-p_b)/w_b^2||``.

    These are the kernels of (35)-(36): the normal speed of the boundary per unit
    motion of ``p_a`` (resp. ``p_b``).
    """
    da = (q - p_a) / (w_a * w_a)
    db = (q - p_b) / (w_b * w_b)
    g = np.linalg.norm(da - db, axis=-1)[..., None]
    return da / g, db / g


def accumulate_pair_derivatives(
    dm_dp: Array,
    dQ_dp: Array,
    a: int,
    b: int,
    q: Array,
    fds: Array,
    p: Array,
    w: Array,
) -> None:
    """Add one shared boundary's contribution to dm/dp ``(N,N,2)`` and dQ/dp ``(N,N,2,2)``.

    ``q`` are quadrature points on the boundary of cells ``a`` and ``b`` and ``fds``
    the density times the quadrature weights (arc length).  Implements (35)-(36)
    in the form ``dm_a/dp_a += int f a_a^T``, ``dm_a/dp_b -= int f a_b^T`` and
    symmetrically for cell ``b``; the same with ``q f`` for the first moments.
    """
    ka, kb = boundary_factors(q, p[a], p[b], w[a], w[b])
    fa = fds @ ka  # (2,)
    fb = fds @ kb
    qfa = (q * fds[:, None]).T @ ka  # (2,2): int q f a_a^T
    qfb = (q * fds[:, None]).T @ kb
    dm_dp[a, a] += fa
    dm_dp[a, b] -= fb
    dm_dp[b, b] += fb
    dm_dp[b, a] -= fa
    dQ_dp[a, a] += qfa
    dQ_dp[a, b] -= qfb
    dQ_dp[b, b] += qfb
    dQ_dp[b, a] -= qfa


def shared_boundary_samples(
    p: Array, w: Array, domain: Domain, spacing: float
) -> Iterator[tuple[int, int, Array, Array, NDArray[np.bool_]]]:
    """Midpoint samples along every pair's curve inside D.

    Yields ``(i, j, q, ds, shared)`` per curve piece inside D: sample points ``(K,2)``,
    their arc-length weights ``(K,)``, and whether each lies on the shared boundary
    of cells ``i`` and ``j`` (no other robot strictly weighted-nearer).
    """
    n = p.shape[0]
    screen = _OwnerRaster(p, w, domain) if n > _SCREEN_MIN_ROBOTS else None
    for i in range(n - 1):
        for j in range(i + 1, n):
            curve = pair_curve(p[i], p[j], w[i], w[j], i, j)
            for s_lo, s_hi in box_intervals(curve, domain):
                q, ds = _midpoints(curve, s_lo, s_hi, spacing)
                if n == 2:
                    shared = np.ones(q.shape[0], dtype=bool)
                elif screen is None:
                    shared = _no_nearer_robot(q, p, w, i, j, np.arange(n))
                else:
                    shared = screen.no_nearer_robot(q, p, w, i, j)
                yield i, j, q, ds, shared


#: Below this many robots the screen's raster costs more than it saves (results are the
#: same either way).
_SCREEN_MIN_ROBOTS = 10
_SCREEN_RESOLUTION = 1.0 / 128.0  # of the arena's longer side
#: A robot is "strictly nearer" than the pair when its psi is below the pair's tie level
#: by more than this relative slack (the pair's own psi agree only up to rounding).
_TIE_SLACK = 1.0 - 1e-12


def _tie_level(q: Array, p: Array, w: Array, i: int, j: int) -> Array:
    """The pair's weighted squared distance at points ``q`` of its curve (mean of the two)."""
    d2_pair = weighted_sq_distances(q, p[[i, j]], w[[i, j]])
    return 0.5 * (d2_pair[:, 0] + d2_pair[:, 1])


def _no_nearer_robot(
    q: Array,
    p: Array,
    w: Array,
    i: int,
    j: int,
    others: NDArray[np.int64],
    own: Array | None = None,
) -> NDArray[np.bool_]:
    """True where no robot in ``others`` (besides ``i``, ``j``) is strictly weighted-nearer
    than the pair (``own``: the pair's :func:`_tie_level` at ``q``, if already known)."""
    others = others[(others != i) & (others != j)]
    if own is None:
        own = _tie_level(q, p, w, i, j)
    d2 = weighted_sq_distances(q, p[others], w[others])
    return np.all(d2 >= own[:, None] * _TIE_SLACK, axis=1)


class _OwnerRaster:
    """Screens samples against the owner of the raster cell they fall in before the full test.

    A sample rejected by that one robot would also be rejected by the full test over
    all robots (it is one of them), so the result is identical to testing every
    robot; the screen only removes, cheaply, the samples that lie inside a third cell.
    """

    def __init__(self, p: Array, w: Array, domain: Domain) -> None:
        xs, ys, _ = grid_points(
            domain, _SCREEN_RESOLUTION * max(domain[1] - domain[0], domain[3] - domain[2])
        )
        X, Y = np.meshgrid(xs, ys, indexing="xy")
        self._owner = cell_owner(np.column_stack((X.ravel(), Y.ravel())), p, w).reshape(X.shape)
        self._origin = np.array([domain[0], domain[2]])
        self._step = np.array(
            [(domain[1] - domain[0]) / xs.size, (domain[3] - domain[2]) / ys.size]
        )
        self._all = np.arange(p.shape[0])

    def no_nearer_robot(self, q: Array, p: Array, w: Array, i: int, j: int) -> NDArray[np.bool_]:
        ny, nx = self._owner.shape
        idx = np.floor((q - self._origin) / self._step).astype(np.int64)
        k = self._owner[np.clip(idx[:, 1], 0, ny - 1), np.clip(idx[:, 0], 0, nx - 1)]
        own = _tie_level(q, p, w, i, j)
        diff = q - p[k]
        d2_k = np.einsum("ki,ki->k", diff, diff) / (w[k] ** 2)
        shared = ~((d2_k < own * _TIE_SLACK) & (k != i) & (k != j))
        if np.any(shared):
            shared[shared] = _no_nearer_robot(q[shared], p, w, i, j, self._all, own=own[shared])
        return shared


def sampled_boundary_derivatives(
    p: Array, w: Array, domain: Domain, density: Density, spacing: float
) -> tuple[Array, Array, frozenset[tuple[int, int]]]:
    """Boundary integrals (35)-(36) by the midpoint rule along the shared boundaries in D.

    Returns dm/dp ``(N,N,2)``, dQ/dp ``(N,N,2,2)`` (index ``[cell, robot]``) and the
    neighbour pairs.
    """
    n = p.shape[0]
    dm_dp = np.zeros((n, n, 2))
    dQ_dp = np.zeros((n, n, 2, 2))
    neighbors: set[tuple[int, int]] = set()
    for i, j, q, ds, shared in shared_boundary_samples(p, w, domain, spacing):
        if not np.any(shared):
            continue
        q, ds = q[shared], ds[shared]
        neighbors.add((i, j))
        fds = np.asarray(density(q), dtype=np.float64) * ds
        accumulate_pair_derivatives(dm_dp, dQ_dp, i, j, q, fds, p, w)
    return dm_dp, dQ_dp, frozenset(neighbors)


def _midpoints(curve: PairCurve, s_lo: float, s_hi: float, spacing: float) -> tuple[Array, Array]:
    m = max(1, int(np.ceil((s_hi - s_lo) / spacing)))
    h = (s_hi - s_lo) / m
    s = s_lo + (np.arange(m) + 0.5) * h
    return curve.points(s), np.full(m, h)


def regularised_centroids(
    p: Array, masses: Array, moments: Array, dm_dp: Array, dQ_dp: Array, mass_floor: float
) -> tuple[Array, Array]:
    """Centroids ``(Q_i + eps p_i)/(m_i + eps)`` and their Jacobian ``(2N,2N)``.

    ``dc_i/dp_k = (dQ_i/dp_k - c_i dm_i/dp_k + eps delta_ik I) / (m_i + eps)``,
    which is (35)-(37) for ``eps = 0``.
    """
    n = p.shape[0]
    denom = masses + mass_floor
    c = (moments + mass_floor * p) / denom[:, None]
    J = dQ_dp - c[:, None, :, None] * dm_dp[:, :, None, :]
    J[np.arange(n), np.arange(n)] += mass_floor * np.eye(2)
    J /= denom[:, None, None, None]
    return c, J.transpose(0, 2, 1, 3).reshape(2 * n, 2 * n)
