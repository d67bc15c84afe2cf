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

from controllers.cells import CLOSURE_RTOL, CellGeometry, all_pairs_geometry, geometry_of_valid
from controllers.component_screening import needed_components
from controllers.density import GaussianMixture
from controllers.gaussian_integrals import (
    GREEN,
    JAC,
    Components,
    Pieces,
    TaskIntegrals,
    Tasks,
    components,
    integrate_tasks,
    scatter_cells,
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
    warm: CellGeometry | bool = False,
) -> ExactResult:
    """Coverage quantities on the exact cells (inputs already validated); with ``previous``,
    also the centroids of the same cells under that density (for dc/dt (38)); ``warm``: the
    previous call's cells, whose candidates are reused where they provably still hold
    (:func:`controllers.cells.geometry_of_valid`).

    The masses are checked (module docstring); on failure with pruned candidates the cells
    are recomputed from all pairs, and if the check still fails
    :class:`CoverageNumericsError` is raised.
    """
    geo = geometry_of_valid(p, w, d, warm=warm) if geometry is None else geometry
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
    pieces, plus, minus = _pieces(geo, n)
    P = pieces.size
    na = geo.arc_s.shape[0]
    dens = np.zeros(P, dtype=bool)
    origin = None
    if jacobian:
        dens[:na] = True
        # The Jacobian's moments are taken about each arc's inner robot (no cancellation:
        # the arc, that robot and both cells' centroids are a cell's size apart).
        origin = np.zeros((P, 2))
        origin[:na] = p[geo.arc_inner]
    # Absolute accuracy floor of the quadrature: a cell's centroid moves by at most
    # ~ (error / eps) times its distance to the robot, so 1e-12 eps is far below anything
    # visible; every cell heavier than that gets its integrals to near machine precision.
    atol = 1e-12 * min(mass_floor, 1e-2)
    G = comp.size
    prev_comp = None if previous is None else components(previous, d)
    # The previous density rides along in the same integration when it pairs up component
    # by component (one target each, one step apart): the panels are laid out for both and
    # refined for the current density.
    paired = previous is not None and _pairs_with(mixture, previous)
    need = None
    if G >= SCREEN_FROM:
        need = needed_components(p, w, geo, mixture)[:, mixture.weights > 0]
        if paired:  # the cells need either density's components
            need |= needed_components(p, w, geo, previous)
        if need.all():
            need = None
    tasks = _tasks(plus, minus, dens, n, G, need)
    ride = prev_comp if paired else None
    res = integrate_tasks(pieces, tasks, n, comp, d, atol, ride, origin)
    vals, vals_ride = _cell_values(tasks, res, n, G)
    masses, moments, cell_costs = _moments(vals, comp, p, w)
    cost = float(cell_costs.sum())
    problem = _self_check(masses, geo, comp, d)
    if problem is not None:
        return problem
    denom = masses + mass_floor
    centroids = (moments + mass_floor * p) / denom[:, None]
    previous_centroids = None
    if prev_comp is not None:
        if vals_ride is not None:
            vals_prev = vals_ride
        else:  # the previous density alone, on every piece
            Gp = prev_comp.size
            alone = _tasks(plus, minus, np.zeros(P, dtype=bool), n, Gp, None)
            vals_prev, _ = _cell_values(
                alone, integrate_tasks(pieces, alone, n, prev_comp, d, atol), n, Gp
            )
        m_prev, q_prev, _ = _moments(vals_prev, prev_comp, p, w)
        problem = _self_check(m_prev, geo, prev_comp, d)
        if problem is not None:
            return f"previous density: {problem}"
        previous_centroids = (q_prev + mass_floor * p) / (m_prev + mass_floor)[:, None]
    dc_dp = None
    if jacobian:
        dc_dp = _jacobian(p, w, geo, tasks, res.moments, centroids, denom, mass_floor)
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


def _pieces(geo: CellGeometry, n: int) -> tuple[Pieces, NDArray[np.int64], NDArray[np.int64]]:
    """The pieces to integrate along: the shared pieces, then the left and right edge pieces
    (the top and bottom edges carry no "G dy"; an edge piece is the line q0 + s t, t = (0,
    +-1)); and the cells each adds to (``plus``) and subtracts from (``minus``, ``n``: none)."""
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
    return pieces, plus, minus


def _tasks(
    plus: NDArray[np.int64],
    minus: NDArray[np.int64],
    dens: NDArray[np.bool_],
    n: int,
    G: int,
    need: NDArray[np.bool_] | None,
) -> Tasks:
    """What to integrate: every component on every piece (``need`` None: one task a piece,
    with all ``G`` components), or the (piece, component) pairs some cell on either side
    needs (:func:`controllers.component_screening.needed_components`; one task a pair), a
    side whose cell does not need the component counting for no cell (index ``n``), so that
    the task's tolerance comes from the cell that does and its integrals go to that cell
    only."""
    P = plus.size
    if need is None:
        tc = np.broadcast_to(np.arange(G), (P, G))
        return Tasks(np.arange(P), tc, plus, minus, dens, same=True)
    need_ext = np.vstack((need, np.zeros((1, G), dtype=bool)))
    up, um = need_ext[plus], need_ext[minus]  # (P, G)
    tp, tc = (up | um).nonzero()
    return Tasks(
        tp,
        tc[:, None],
        np.where(up[tp, tc], plus[tp], n),
        np.where(um[tp, tc], minus[tp], n),
        dens[tp],
    )


def _pairs_with(mixture: GaussianMixture, previous: GaussianMixture) -> bool:
    """Whether component g of ``previous`` can share component g's integration (the same
    number of components, all of positive weight: one target each, one step apart)."""
    return (
        previous.weights.size == mixture.weights.size
        and bool((mixture.weights > 0).all())
        and bool((previous.weights > 0).all())
    )


def _cell_values(tasks: Tasks, res: TaskIntegrals, n: int, G: int) -> tuple[Array, Array | None]:
    """Per cell and component, mass and first and second moments about the component's mean
    ``(4, N, G)``, each from the better-conditioned variant (L or R), summed over the cell's
    tasks (a task's side whose cell does not need its component counts for no cell); the
    same for the riding-along components, if any (else None).  One scatter for all."""
    parts = [res.green, res.green_abs]
    if res.ride:
        parts += [res.ride_green, res.ride_abs]
    vals = np.concatenate(parts, axis=1)  # (T, 10 or 20, C)
    sign = np.ones(vals.shape[1])
    sign[:GREEN] = -1.0  # the Green's-theorem integrals are signed, the absolute sums not
    sign[GREEN + 2 : 2 * GREEN + 2] = -1.0
    cell = scatter_cells(tasks, vals, vals * sign[: vals.shape[1], None], n, G)[:n]

    def pick(at: int) -> Array:
        green = cell[:, :, at : at + GREEN].reshape(n, G, 2, 4)
        absm = cell[:, :, at + GREEN : at + GREEN + 2]
        use_r = absm[:, :, 1] < absm[:, :, 0]  # (N, G): the better-conditioned variant
        return np.where(use_r[:, :, None], green[:, :, 1], green[:, :, 0]).transpose(2, 0, 1)

    return pick(0), (pick(GREEN + 2) if res.ride else None)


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
    tasks: Tasks,
    mom: Array,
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

    ``g`` is constant along each piece: ``(q - p_a)/w_a^2 - (q - p_b)/w_b^2 = (1/w_a^2 -
    1/w_b^2)(q - centre)`` on an Apollonius circle (30) of that centre, and ``(p_b -
    p_a)/w^2`` on a bisector.  So every integrand is a quadratic polynomial in ``q`` times
    ``f ds``, and each piece's integrals follow from the moments of ``f ds`` along it
    (``mom``, about the inner robot ``p_a``, from the same quadrature as the masses): with
    ``q' = q - p_a``, ``int f (q - c_r)(q - p_s)^T = S2 - u S1^T - S1 v^T + S0 u v^T``,
    ``u = c_r - p_a``, ``v = p_s - p_a``.  A row's moments count only the components its
    cell needs (:func:`controllers.component_screening.needed_components`).
    """
    n = p.shape[0]
    na = geo.arc_inner.size
    J = np.zeros(4 * n * n)
    if na:
        # Per arc, the moments seen by its inner (a) and outer (b) cell.
        arc = tasks.piece
        on = (arc < na) & tasks.density
        M = np.empty((2, na, JAC))
        for side, used in enumerate((tasks.minus != n, tasks.plus != n)):
            sel = on & used
            flat = (arc[sel][:, None] * JAC + np.arange(JAC)).ravel()
            M[side] = np.bincount(flat, mom[sel].ravel(), minlength=na * JAC).reshape(na, JAC)
        a, b = geo.arc_inner, geo.arc_outer
        iw2 = 1.0 / (w * w)
        # g = |(1/w_a^2 - 1/w_b^2)(q0 - p_a) + (p_b - p_a)/w_b^2| at the curve's q0, written
        # without cancellation for robots close together or weights nearly equal.
        dinv = (w[b] - w[a]) * (w[b] + w[a]) * iw2[a] * iw2[b]
        pa = p[a]
        gap = p[b] - pa
        diff = dinv[:, None] * (geo.arc_q0 - pa) + gap * iw2[b][:, None]
        ginv = 1.0 / np.hypot(diff[:, 0], diff[:, 1])
        S0 = M[..., 0]  # (2, A)
        S1 = M[..., 1:3]  # (2, A, 2)
        S2 = np.empty((2, na, 2, 2))
        S2[..., 0, 0] = M[..., 3]
        S2[..., 0, 1] = S2[..., 1, 0] = M[..., 4]
        S2[..., 1, 1] = M[..., 5]
        u = np.stack((c[a] - pa, c[b] - pa))  # (2, A, 2): row robots' centroids about p_a
        v = np.stack((np.zeros_like(gap), gap))  # (2, A, 2): column robots about p_a
        # T[r, s] = S2_r - u_r S1_r^T - S1_r v_s^T + S0_r u_r v_s^T, (r, s, A, 2, 2)
        us1 = u[:, :, :, None] * S1[:, :, None, :]
        s1v = S1[:, None, :, :, None] * v[None, :, :, None, :]
        uv = (S0[..., None] * u)[:, None, :, :, None] * v[None, :, :, None, :]
        T = (S2 - us1)[:, None] - s1v + uv
        rob = np.stack((a, b))  # (2, A)
        # X_rs = T_rs / (g denom_r w_s^2), with the signs of (35)-(36): + on (a, a) and
        # (b, b), - on (a, b) and (b, a).
        scale = ginv / denom[rob]  # (2, A): per row robot
        X = T * (scale[:, None, :, None, None] * iw2[rob][None, :, :, None, None])
        X[0, 1] *= -1.0
        X[1, 0] *= -1.0
        row = 2 * rob[:, None, :, None, None] + _XY[:, None]  # (r, 1, A, 2, 1)
        col = 2 * rob[None, :, :, None, None] + _XY[None, :]  # (1, s, A, 1, 2)
        flat = row * (2 * n) + col
        J += np.bincount(flat.ravel(), weights=X.ravel(), minlength=4 * n * n)
    J[:: 2 * n + 1] += (eps / denom).repeat(2)
    return J.reshape(2 * n, 2 * n)


_XY = np.arange(2)
