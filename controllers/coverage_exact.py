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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from controllers.cells import CellGeometry, cell_geometry
from controllers.density import GaussianMixture
from controllers.gaussian_integrals import (
    PieceIntegrals,
    Pieces,
    components,
    integrate_pieces,
)

Array = NDArray[np.float64]
Domain = tuple[float, float, float, float]


@dataclass(frozen=True)
class ExactResult:
    masses: Array
    first_moments: Array
    centroids: Array
    cost: float
    dc_dp: Array | None
    geometry: CellGeometry
    panels: int
    unconverged_panels: int


def exact_coverage(
    p: Array,
    w: Array,
    d: Domain,
    mixture: GaussianMixture,
    mass_floor: float,
    jacobian: bool,
    geometry: CellGeometry | None = None,
) -> ExactResult:
    """Coverage quantities on the exact cells (inputs already validated)."""
    n = p.shape[0]
    geo = cell_geometry(p, w, d) if geometry is None else geometry
    comp = components(mixture, d)
    # Pieces: the shared pieces, then the left and right edge pieces (the top and bottom
    # edges carry no "G dy").
    na = geo.arc_s.shape[0]
    vert = (geo.edge_side == 1) | (geo.edge_side == 3)
    es, ee = geo.edge_start[vert], geo.edge_end[vert]
    elen = np.abs(ee[:, 1] - es[:, 1])
    et = np.zeros_like(es)
    et[:, 1] = np.sign(ee[:, 1] - es[:, 1])
    pieces = Pieces(
        q0=np.concatenate((geo.arc_q0, es)),
        t=np.concatenate((geo.arc_t, et)),
        n=np.concatenate((geo.arc_n, np.zeros_like(es))),
        kappa=np.concatenate((geo.arc_kappa, np.zeros(elen.size))),
        lo=np.concatenate((geo.arc_s[:, 0], np.zeros(elen.size))),
        hi=np.concatenate((geo.arc_s[:, 1], elen)),
    )
    plus = np.concatenate((geo.arc_outer, geo.edge_owner[vert]))
    minus = np.concatenate((geo.arc_inner, np.full(elen.size, n)))
    dens = np.zeros(pieces.size, dtype=bool)
    if jacobian:
        dens[:na] = True
    # Distance from the lighter robot to its pair curve (the kernels' length scale).
    foot = np.concatenate(
        (np.hypot(*(geo.arc_q0 - p[geo.arc_inner]).T), np.full(elen.size, np.inf))
    )
    # Cells lighter than ~1e-3 eps need no relative accuracy: their centroids are p_i to
    # within m/eps.  All others get their integrals to relative accuracy ~1e-12.
    atol = 1e-15 * min(mass_floor, 1e-10)
    res = integrate_pieces(pieces, plus, minus, n, dens, foot, comp, d, atol=atol)
    G = comp.size
    # Per cell, component and variant: the signed sums and the absolute sums of its pieces.
    green = res.green.reshape(8, -1, G)  # (variant*moment, P, G)
    cell = np.zeros((8, n + 1, G))
    for arr, idx, sgn in ((cell, plus, 1.0), (cell, minus, -1.0)):
        np.add.at(arr, (slice(None), idx), sgn * green)
    absm = np.zeros((2, n + 1, G))
    np.add.at(absm, (slice(None), plus), res.green_abs)
    np.add.at(absm, (slice(None), minus), res.green_abs)
    use_r = absm[1, :n] < absm[0, :n]  # (N, G): the better-conditioned variant
    cell = cell.reshape(2, 4, n + 1, G)[:, :, :n]
    vals = np.where(use_r[None], cell[1], cell[0]).transpose(1, 2, 0)  # (N, G, 4)
    wg = comp.weight
    m0 = vals[..., 0]  # (N, G)
    qc = vals[..., 1:3]  # (N, G, 2)
    m2 = vals[..., 3]
    masses = m0 @ wg
    moments = np.einsum("g,ngc->nc", wg, m0[..., None] * comp.mu[None] + qc)
    dmu = comp.mu[None, :, :] - p[:, None, :]  # (N, G, 2)
    second = m2 + 2.0 * np.einsum("ngc,ngc->ng", dmu, qc) + np.einsum("ngc,ngc->ng", dmu, dmu) * m0
    cost = float(np.sum((second @ wg) / (w * w)))
    denom = masses + mass_floor
    centroids = (moments + mass_floor * p) / denom[:, None]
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
    )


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
    J = np.zeros((2 * n, 2 * n))
    if res.node_piece.size:
        k = res.node_piece  # (K,) panels
        a = geo.arc_inner[k]
        b = geo.arc_outer[k]
        q = res.node_q  # (K, m, 2)
        fw = res.node_fw  # (K, m)
        da = (q - p[a][:, None, :]) / (w[a] ** 2)[:, None, None]
        db = (q - p[b][:, None, :]) / (w[b] ** 2)[:, None, None]
        diff = da - db
        inv_g = 1.0 / np.sqrt(diff[..., 0] ** 2 + diff[..., 1] ** 2)
        ra = (q - c[a][:, None, :]) * (fw * inv_g / denom[a][:, None])[..., None]
        rb = (q - c[b][:, None, :]) * (fw * inv_g / denom[b][:, None])[..., None]
        # Per panel: int (q - c) f k^T, as (K, 2, 2) blocks.
        blocks = np.stack(
            (
                np.einsum("kmr,kmc->krc", ra, da),
                -np.einsum("kmr,kmc->krc", ra, db),
                np.einsum("kmr,kmc->krc", rb, db),
                -np.einsum("kmr,kmc->krc", rb, da),
            ),
            axis=1,
        )  # (K, 4, 2, 2)
        rows = np.stack((a, a, b, b), axis=1)  # cell
        cols = np.stack((a, b, b, a), axis=1)  # robot
        r2 = 2 * rows[:, :, None, None] + np.arange(2)[:, None]
        c2 = 2 * cols[:, :, None, None] + np.arange(2)[None, :]
        flat = (r2 * (2 * n) + c2).ravel()
        J += np.bincount(flat, weights=blocks.ravel(), minlength=4 * n * n).reshape(2 * n, 2 * n)
    idx = np.arange(2 * n)
    J[idx, idx] += np.repeat(eps / denom, 2)
    return J
