"""The exact coverage quantities for Gaussian-mixture densities (``method="exact"``).

Masses (22), first moments, centroids (23) and the cost (17) are area integrals
over the exact cells of :mod:`controllers.cells`, turned into integrals along the
cells' boundary pieces by Green's theorem with the conditional-Gaussian
antiderivatives of :mod:`controllers.gaussian_integrals`.  The cost uses the second
moments: ``C_i = (|p_i|^2 m_i - 2 p_i . Q_i + int_S_i |q|^2 f) / w_i^2``, evaluated about
each component's mean, ``int |q - p_i|^2 f = int |q - mu|^2 f + 2 (mu - p_i) . int (q - mu) f
+ |mu - p_i|^2 m``, which avoids cancellation.

``dc_dp`` is (35)-(37) with the regularised centroid ``c_i = (Q_i + eps p_i)/(m_i + eps)``:
``dc_a/dp_b = (int_{dS_a} (q - c_a) f (dq_n/dp_b)^T ds + eps delta_ab I) / (m_a + eps)``,
the boundary integrals by Gauss-Legendre quadrature on each shared piece (the same
adaptive panels as the area integrals).  Writing the integrand with ``q - c_a``
(rather than ``dQ/dp - c dm/dp``) avoids cancellation when the centroid is far from
the origin.

Self-check and limits
---------------------
Each call checks its result before returning it (:func:`_self_check`, a few vectorised
operations):

* every cell's contour closes (:attr:`controllers.cells.CellGeometry.contour_gaps`, from
  the pieces' end points, to ``CLOSURE_RTOL`` of the arena's size), which catches a
  missing, extra or mis-cut boundary piece whatever the density there; and
* the masses (22) add up to the density's mass in the arena, ``M_D = sum_g w_g P_g(D)``,
  computed independently of the cells and of the quadrature by
  ``controllers.gaussian_integrals.Components.box_mass`` (the bivariate normal
  distribution function at the corners, by Owen's T function; exact to rounding for any
  correlation), to ``MASS_RTOL`` of the mixture's total mass.

When a check fails on cells from pruned candidates the cells are recomputed from all pairs;
if it still fails, :class:`CoverageNumericsError` is raised rather than a wrong answer
returned.

Weights: the cost of a cell carries the factor ``1/w_i^2``, and Green's theorem gets a
tiny cell's second moment as a difference of boundary terms of ordinary size, so the
absolute error of its cost is ~ ``eps (w_max / w_i)``-times the cost's scale;
``w_max / w_min`` is limited to ``MAX_WEIGHT_RATIO`` (see there).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix

from controllers.cells import CLOSURE_RTOL, CellGeometry, all_pairs_geometry, geometry_of_valid
from controllers.component_screening import needed_components
from controllers.density import GaussianMixture
from controllers.gaussian_integrals import (
    GREEN,
    Components,
    PieceIntegrals,
    Pieces,
    components,
    integrate_pieces,
)

Array = NDArray[np.float64]
Domain = tuple[float, float, float, float]

#: Largest ``max(weights) / min(weights)`` that ``method="exact"`` accepts.  A light robot's
#: cell is a disk of radius ~ ``(w_i / w_j) |p_i - p_j|``; its cost (17) carries ``1/w_i^2``
#: and its second moment comes from Green's theorem as a difference of boundary terms of
#: ordinary size, so the cost's error grows with the ratio: measured 1e-16 relative at
#: ratio 1e6, 1e-11 at 1e11, 2e-9 at 1e13, 1e-2 at 1e21, and a cost of the wrong sign
#: beyond (the masses stay right).  1e6 leaves ten digits to spare and is far beyond any
#: performance function f_pc of the paper (ratios of a few).
MAX_WEIGHT_RATIO = 1e6
#: Self-check tolerance (module docstring), relative to the mixture's total mass (the sum of
#: its weights).  The quadrature's own error in the sum of the masses stayed below 2e-9 of
#: it on 6000 random configurations with hard densities (standard deviations down to
#: 3 mm, needles with axis ratios to 1e-8, components just outside an edge): 1e-7 leaves a
#: factor 50, while the failures the check is for -- a boundary piece missing or counted
#: twice -- move the sum by a sizeable fraction of the density near that piece (robots
#: 1e-13 m apart, before the ties were written without cancellation: 0.5 of the total).
MASS_RTOL = 1e-7
#: From this many mixture components, components a cell provably does not need are skipped
#: (:mod:`controllers.component_screening`); the paper's two targets are integrated whole.
SCREEN_FROM = 3
#: Cells x pieces below which the incidence product is dense (above: sparse).
_DENSE_INCIDENCE = 20_000


class CoverageNumericsError(RuntimeError):
    """The exact coverage quantities failed their self-check, or came out non-finite."""


class ExactResult(NamedTuple):
    masses: Array
    first_moments: Array
    centroids: Array
    cost: float
    dc_dp: Array | None
    geometry: CellGeometry
    panels: int
    unconverged_panels: int
    previous_centroids: Array | None = None
    cell_costs: Array | None = None


def exact_coverage(
    p: Array,
    w: Array,
    d: Domain,
    mixture: GaussianMixture,
    mass_floor: float,
    jacobian: bool,
    geometry: CellGeometry | None = None,
    previous: GaussianMixture | None = None,
) -> ExactResult:
    """Coverage quantities on the exact cells (inputs already validated); with ``previous``,
    also the centroids of the same cells under that density (for dc/dt (38)).

    The masses are checked (module docstring); on failure with pruned candidates the cells
    are recomputed from all pairs, and if the check still fails
    :class:`CoverageNumericsError` is raised.
    """
    geo = geometry_of_valid(p, w, d) if geometry is None else geometry
    comp = components(mixture, d)
    out = _on_cells(p, w, d, mixture, comp, geo, mass_floor, jacobian, previous)
    if isinstance(out, str) and geo.pruned:
        geo = all_pairs_geometry(p, w, d)
        out = _on_cells(p, w, d, mixture, comp, geo, mass_floor, jacobian, previous)
    if isinstance(out, str):
        raise CoverageNumericsError(
            f"exact coverage self-check failed for {p.shape[0]} robots "
            f"(cells from {'all pairs' if not geo.pruned else 'pruned candidates'}): {out}"
        )
    return out


def _on_cells(
    p: Array,
    w: Array,
    d: Domain,
    mixture: GaussianMixture,
    comp: Components,
    geo: CellGeometry,
    mass_floor: float,
    jacobian: bool,
    previous: GaussianMixture | None = None,
) -> ExactResult | str:
    """:func:`exact_coverage` on the cells ``geo``, or what its self-check found wrong."""
    n = p.shape[0]
    # Pieces: the shared pieces, then the left and right edge pieces (the top and bottom
    # edges carry no "G dy"); an edge piece is the line q0 + s t, t = (0, +-1).
    na = geo.arc_s.shape[0]
    vert = (geo.edge_side & 1).nonzero()[0]  # sides 1 (right) and 3 (left)
    ne = vert.size
    es, ee = geo.edge_start[vert], geo.edge_end[vert]
    P = na + ne
    frame = np.zeros((P, 7))  # q0, t, n, kappa (Pieces)
    frame[:na, 0:2] = geo.arc_q0
    frame[:na, 2:4] = geo.arc_t
    frame[:na, 4:6] = geo.arc_n
    frame[:na, 6] = geo.arc_kappa
    frame[na:, 0:2] = es
    dy = ee[:, 1] - es[:, 1]
    frame[na:, 3] = np.sign(dy)
    lohi = np.zeros((P, 2))
    lohi[:na] = geo.arc_s
    lohi[na:, 1] = np.abs(dy)
    ends = np.empty((2, P, 2))
    ends[0, :na] = geo.arc_start
    ends[0, na:] = es
    ends[1, :na] = geo.arc_end
    ends[1, na:] = ee
    pieces = Pieces(frame=frame, lo=lohi[:, 0], hi=lohi[:, 1], ends=ends)
    plus = np.concatenate((geo.arc_outer, geo.edge_owner[vert]))
    minus = np.empty(P, dtype=np.int64)
    minus[:na] = geo.arc_inner
    minus[na:] = n
    dens = np.zeros(P, dtype=bool)
    if jacobian:
        dens[:na] = True
    # Absolute accuracy floor of the quadrature: a cell's centroid moves by at most
    # ~ (error / eps) times its distance to the robot, so 1e-12 eps is far below anything
    # visible; every cell heavier than that gets its integrals to near machine precision.
    atol = 1e-12 * min(mass_floor, 1e-2)
    G = comp.size
    prev_comp = None if previous is None else components(previous, d)
    # one integration for both densities when they pair up component by component
    paired = previous is not None and _pairs_with(mixture, previous)
    need = None
    if G >= SCREEN_FROM:
        need = needed_components(p, w, geo, mixture)[:, mixture.weights > 0]
        if paired:  # the cells need either density's components
            need |= needed_components(p, w, geo, previous)
        if need.all():
            need = None
    res_prev = None
    if need is None and paired:
        res, res_prev = _integrate_paired(pieces, plus, minus, n, dens, mixture, previous, d, atol)
    elif need is None:
        res = integrate_pieces(pieces, plus, minus, n, dens, comp, d, atol=atol)
    else:
        res, res_prev = _integrate_screened(
            pieces, plus, minus, dens, mixture, geo, d, atol, need, previous if paired else None
        )
    vals = _cell_values(res, plus, minus, n, need)
    masses, moments, cell_costs = _moments(vals, comp, p, w)
    cost = float(cell_costs.sum())
    problem = _self_check(masses, geo, comp, d)
    if problem is not None:
        return problem
    denom = masses + mass_floor
    centroids = (moments + mass_floor * p) / denom[:, None]
    previous_centroids = None
    if prev_comp is not None:
        if res_prev is None:  # not screened (or not pairable): the previous density alone
            none = np.zeros(P, dtype=bool)
            res_prev = integrate_pieces(pieces, plus, minus, n, none, prev_comp, d, atol=atol)
            vals_prev = _cell_values(res_prev, plus, minus, n, None)
        else:
            vals_prev = _cell_values(res_prev, plus, minus, n, need)
        m_prev, q_prev, _ = _moments(vals_prev, prev_comp, p, w)
        problem = _self_check(m_prev, geo, prev_comp, d)
        if problem is not None:
            return f"previous density: {problem}"
        previous_centroids = (q_prev + mass_floor * p) / (m_prev + mass_floor)[:, None]
    dc_dp = None
    if jacobian:
        dc_dp = _jacobian(p, w, geo, res, centroids, denom, mass_floor)
    return ExactResult(
        masses=masses,
        first_moments=moments,
        centroids=centroids,
        cost=cost,
        dc_dp=dc_dp,
        geometry=geo,
        panels=res.panels,
        unconverged_panels=res.unconverged,
        previous_centroids=previous_centroids,
        cell_costs=cell_costs,
    )


def _integrate_paired(
    pieces: Pieces,
    plus: NDArray[np.int64],
    minus: NDArray[np.int64],
    n: int,
    dens: NDArray[np.bool_],
    mixture: GaussianMixture,
    previous: GaussianMixture,
    d: Domain,
    atol: float,
) -> tuple[PieceIntegrals, PieceIntegrals]:
    """Both densities in one :func:`integrate_pieces` call (the unscreened path of
    :func:`_integrate_screened` with ``previous``): the previous components with weight 0 in
    the call, so the panels are refined for the current density and its density nodes are
    the current one's."""
    G = mixture.weights.size
    comp = _riding_along(mixture, previous, d)
    res = integrate_pieces(pieces, plus, minus, n, dens, comp, d, atol=atol)
    current = PieceIntegrals(
        res.green[:, :, :G], res.green_abs[:, :, :G], res.nodes, res.panels, res.unconverged
    )
    before = PieceIntegrals(
        res.green[:, :, G:], res.green_abs[:, :, G:], [], res.panels, res.unconverged
    )
    return current, before


def _riding_along(
    mixture: GaussianMixture, previous: GaussianMixture | None, d: Domain
) -> Components:
    """The components of ``mixture`` followed by those of ``previous`` with weight 0: in one
    :func:`integrate_pieces` call the previous components' integrals are computed on the
    panels refined for ``mixture`` alone, and the density nodes are ``mixture``'s (the
    previous density's weights are applied afterwards, in :func:`_moments`)."""
    if previous is None:
        return components(mixture, d)
    G = mixture.weights.size
    both = GaussianMixture(
        np.concatenate((mixture.means, previous.means)),
        np.concatenate((mixture.covariances, previous.covariances)),
        np.concatenate((mixture.weights, previous.weights)),
    )
    comp = components(both, d)
    return comp._replace(weight=np.concatenate((comp.weight[:G], np.zeros(G))))


def _component(mixture: GaussianMixture, k: int) -> GaussianMixture:
    """Component ``k`` of ``mixture`` alone."""
    return GaussianMixture(
        mixture.means[k : k + 1], mixture.covariances[k : k + 1], mixture.weights[k : k + 1]
    )


def _pairs_with(mixture: GaussianMixture, previous: GaussianMixture) -> bool:
    """Whether component g of ``previous`` can share component g's integration (the same
    number of components, all of positive weight: one target each, one step apart)."""
    return (
        previous.weights.size == mixture.weights.size
        and bool((mixture.weights > 0).all())
        and bool((previous.weights > 0).all())
    )


def _cell_values(
    res: PieceIntegrals,
    plus: NDArray[np.int64],
    minus: NDArray[np.int64],
    n: int,
    need: NDArray[np.bool_] | None,
) -> Array:
    """Per cell and component, mass and first and second moments about the component's mean
    ``(4, N, G)``, each from the better-conditioned variant (L or R), summed over the cell's
    pieces (a cell's partial sums of a component it does not need are dropped)."""
    P, _, G = res.green.shape
    cell = _by_cell(plus, minus, res.green.reshape(P, 8 * G), n, -1.0).reshape(n, 2, 4, G)
    absm = _by_cell(plus, minus, res.green_abs.reshape(P, 2 * G), n, 1.0).reshape(n, 2, G)
    if need is not None:
        cell *= need[:, None, None, :]
        absm *= need[:, None, :]
    use_r = absm[:, 1] < absm[:, 0]  # (N, G): the better-conditioned variant
    return np.where(use_r[:, None], cell[:, 1], cell[:, 0]).transpose(1, 0, 2)


def _moments(vals: Array, comp: Components, p: Array, w: Array) -> tuple[Array, Array, Array]:
    """Masses (22) ``(N,)``, first moments ``(N, 2)`` and each cell's term of the cost (17)
    ``(N,)`` from the per-component cell values of :func:`_cell_values`."""
    wg = comp.weight
    m0, qx, qy, m2 = vals[0], vals[1], vals[2], vals[3]  # (N, G), moments about mu
    masses = m0 @ wg
    mux, muy = comp.mu[:, 0], comp.mu[:, 1]
    moments = np.empty((p.shape[0], 2))
    moments[:, 0] = (m0 * mux + qx) @ wg
    moments[:, 1] = (m0 * muy + qy) @ wg
    dx = mux - p[:, 0, None]  # (N, G): mu - p_i
    dy = muy - p[:, 1, None]
    second = m2 + 2.0 * (dx * qx + dy * qy) + (dx * dx + dy * dy) * m0
    return masses, moments, (second @ wg) / (w * w)


def _integrate_screened(
    pieces: Pieces,
    plus: NDArray[np.int64],
    minus: NDArray[np.int64],
    dens: NDArray[np.bool_],
    mixture: GaussianMixture,
    geo: CellGeometry,
    d: Domain,
    atol: float,
    need: NDArray[np.bool_],
    previous: GaussianMixture | None = None,
) -> tuple[PieceIntegrals, PieceIntegrals | None]:
    """:func:`integrate_pieces` one component at a time, each on the pieces of the cells
    that need it (:func:`controllers.component_screening.needed_components`); a piece's side
    whose cell does not need the component counts for no cell (index ``n``), so its
    tolerance comes from the cell that does.  Density nodes carry per-side weights (0 or 1)
    for the Jacobian rows of the two cells.

    With ``previous`` (one component per component of ``mixture``), component g of both is
    integrated in the same call on the same panels: the previous one with weight 0 in the
    call, so that the panels are refined for the current density and the density nodes are
    the current one's (a step apart, the two differ by far less than the panels resolve)."""
    n, G = need.shape
    P = pieces.size
    width = 1 if previous is None else 2
    green = np.zeros((width, P, GREEN, G))
    green_abs = np.zeros((width, P, 2, G))
    need_ext = np.vstack((need, np.zeros((1, G), dtype=bool)))
    inner, outer = geo.arc_inner, geo.arc_outer
    keep = np.flatnonzero(mixture.weights > 0)
    nodes: list = []
    panels = unconverged = 0
    for g in range(G):
        use_plus, use_minus = need_ext[plus, g], need_ext[minus, g]
        idx = np.flatnonzero(use_plus | use_minus)
        if idx.size == 0:
            continue
        k = keep[g]
        before = None if previous is None else _component(previous, k)
        comp = _riding_along(_component(mixture, k), before, d)
        sub = Pieces(
            frame=pieces.frame[idx], lo=pieces.lo[idx], hi=pieces.hi[idx], ends=pieces.ends[:, idx]
        )
        res = integrate_pieces(
            sub,
            np.where(use_plus[idx], plus[idx], n),
            np.where(use_minus[idx], minus[idx], n),
            n,
            dens[idx],
            comp,
            d,
            atol=atol,
        )
        for j in range(width):
            green[j, idx, :, g] = res.green[:, :, j]
            green_abs[j, idx, :, g] = res.green_abs[:, :, j]
        for kk, q, fw in res.nodes:
            arcs = idx[kk]  # density pieces are shared arcs: inner side a, outer side b
            side = np.column_stack((need_ext[inner[arcs], g], need_ext[outer[arcs], g]))
            nodes.append((arcs, q, fw, side.astype(np.float64)))
        panels += res.panels
        unconverged += res.unconverged
    current = PieceIntegrals(green[0], green_abs[0], nodes, panels, unconverged)
    if previous is None:
        return current, None
    return current, PieceIntegrals(green[1], green_abs[1], [], panels, unconverged)


def _by_cell(
    plus: NDArray[np.int64], minus: NDArray[np.int64], values: Array, n: int, sign: float
) -> Array:
    """Per cell, the sum of its pieces' ``values`` ``(P, C)``: ``+values`` for the cell a
    piece adds to (``plus``) and ``sign * values`` for the one it subtracts from (``minus``;
    index ``n`` is "no cell" and dropped) -- the signed (``sign = -1``) or absolute
    (``sign = +1``) incidence matrix times ``values``, as a sparse product."""
    P = values.shape[0]
    if (n + 1) * P <= _DENSE_INCIDENCE:  # small teams: a dense product is cheaper to set up
        dense = np.zeros((n + 1, P))
        cols = np.arange(P)
        dense[plus, cols] = 1.0
        dense[minus, cols] = sign
        return dense[:n] @ values
    inc = csr_matrix(
        (
            np.concatenate((np.ones(P), np.full(P, sign))),
            (np.concatenate((plus, minus)), np.concatenate((np.arange(P), np.arange(P)))),
        ),
        shape=(n + 1, P),
    )
    return np.asarray(inc[:n] @ values)


def _self_check(masses: Array, geo: CellGeometry, comp: Components, d: Domain) -> str | None:
    """The self-check of the module docstring: ``None``, or what is wrong."""
    gaps = geo.contour_gaps
    if not (gaps <= CLOSURE_RTOL).all():
        i = int(np.flatnonzero(~(gaps <= CLOSURE_RTOL))[0])
        return (
            f"cell {i}'s boundary does not close (gap {gaps[i]:.3g} of the arena's size, "
            f"tolerance {CLOSURE_RTOL:g})"
        )
    wg = comp.weight
    domain_mass = float(comp.box_mass @ wg)
    tol = MASS_RTOL * float(wg.sum())
    total = float(masses.sum())
    if not abs(total - domain_mass) <= tol:
        return (
            f"the cell masses add up to {total:.17g}, but the density's mass in the arena is "
            f"{domain_mass:.17g} (difference {abs(total - domain_mass):.3g}, tolerance {tol:.3g})"
        )
    return None


def _jacobian(
    p: Array,
    w: Array,
    geo: CellGeometry,
    res: PieceIntegrals,
    c: Array,
    denom: Array,
    eps: float,
) -> Array:
    """(35)-(37) for the regularised centroids, ``(2N, 2N)`` with block ``(i,j) = dc_i/dp_j``.

    On the shared boundary of cells ``a`` and ``b`` the boundary moves along its normal at
    ``k_a . dp_a - k_b . dp_b`` with ``k = (q - p)/(w^2 g)``, ``g = |(q-p_a)/w_a^2 -
    (q-p_b)/w_b^2|`` (Lemma 1 with (31)); hence ``dc_a/dp_a += int (q - c_a) f k_a^T ds /
    (m_a + eps)``, ``dc_a/dp_b -= int (q - c_a) f k_b^T ds / (m_a + eps)`` and symmetrically
    for ``b`` -- (35) and (36); blocks of non-neighbours stay zero, (37).
    """
    n = p.shape[0]
    iw2 = 1.0 / (w * w)
    # Robots' positions and centroids side by side: pc[0] = p, pc[1] = c.
    pc = np.empty((2, n, 2))
    pc[0] = p
    pc[1] = c
    ab_all = np.empty((geo.arc_inner.size, 2), dtype=np.int64)
    ab_all[:, 0] = geo.arc_inner
    ab_all[:, 1] = geo.arc_outer
    wa, wb = w[geo.arc_inner], w[geo.arc_outer]
    dinv = ((wb - wa) * (wb + wa) * iw2[geo.arc_inner] * iw2[geo.arc_outer])[:, None]
    gap_b = (p[geo.arc_outer] - p[geo.arc_inner]) * iw2[geo.arc_outer][:, None]
    flat, vals = [], []
    for batch in res.nodes:  # one batch per quadrature rule: panels k, nodes (K, 2, m)
        k, q, fw = batch[:3]
        ab = ab_all[k]  # (K, 2): robots a, b of each panel
        K, m = q.shape[0], q.shape[2]
        # With the nodes along the last axis: Y[0] = [q - p_a, q - p_b] and Y[1] = [q - c_a,
        # q - c_b], each (K, 2, 2, m) (panel, robot a/b, coordinate, node).
        Y = q[None, :, None] - pc.take(ab, axis=1)[..., None]
        # Kernels [d_a | d_b], d = (q - p)/w^2, and weights [(q - c_a) s_a | (q - c_b) s_b].
        ker = Y[0] * iw2[ab][:, :, None, None]
        # d_a - d_b = (1/w_a^2 - 1/w_b^2)(q - p_a) + (p_b - p_a)/w_b^2: no cancellation for
        # robots close together (the plain difference loses log10(|q - p| / |p_b - p_a|)
        # digits, and is 0 for equal weights and robots one ulp apart).
        diff = dinv[k][:, :, None] * Y[0][:, 0] + gap_b[k][:, :, None]
        fg = fw / np.sqrt(diff[:, 0] ** 2 + diff[:, 1] ** 2)  # f ds / g
        lhs = Y[1] * (fg[:, None, :] / denom[ab][:, :, None])[:, :, None, :]
        if len(batch) > 3:  # screened: only the rows of the cells that need the component
            lhs *= batch[3][:, :, None, None]
        # X[:, r, c] = int lhs_r ker_c; the blocks (a,a), (a,b), (b,a), (b,b) with signs.
        X = lhs.reshape(K, 4, m) @ ker.reshape(K, 4, m).transpose(0, 2, 1)
        X *= _SIGNS
        idx = ab.repeat(2, axis=1)
        idx *= 2
        idx += _OFFSETS
        flat.append((idx[:, :, None] * (2 * n) + idx[:, None, :]).ravel())
        vals.append(X.ravel())
    # Summed in panel order (as np.add.at would), over all rules at once.
    if len(flat) == 1:
        J = np.bincount(flat[0], weights=vals[0], minlength=4 * n * n)
    elif flat:
        J = np.bincount(np.concatenate(flat), weights=np.concatenate(vals), minlength=4 * n * n)
    else:
        J = np.zeros(4 * n * n)
    J[:: 2 * n + 1] += (eps / denom).repeat(2)
    return J.reshape(2 * n, 2 * n)


_SIGNS = np.array([[1.0, 1.0, -1.0, -1.0]] * 2 + [[-1.0, -1.0, 1.0, 1.0]] * 2)
_OFFSETS = np.array([0, 1, 0, 1])
