"""Which mixture components each cell needs, with a bound on what the others could add.

With many targets (M components) and many robots, most cells lie far out in the tails of
most components: a component whose mass in a cell is below ``SCREEN_RTOL`` (1e-20) times
the cell's own mass changes that cell's mass (22), centroid (23), cost share (17) and
Jacobian rows (35)-(36) by less than rounding.  :func:`needed_components` proves it per
(cell, component) with two bounds, and the exact integrals then skip those pairs
(:mod:`controllers.coverage_exact`):

* an **upper bound** on component g's mass in cell i: the cell lies in its bounding box
  ``B_i`` (from its boundary pieces: an arc's end points widened by its sagitta, or its
  whole circle when it turns by more than pi; clipped to the arena), and a Gaussian's
  mass in a convex set at Euclidean distance ``d`` from its mean is at most
  ``Phi(-d / sigma_max)`` (the half-plane bound; ``sigma_max^2`` the largest eigenvalue of
  its covariance), so ``U_ig = w_g Phi(-d(mu_g, B_i) / sigma_max,g)``; likewise its density
  on the cell's boundary is at most ``w_g N_g,max exp(-d^2 / (2 sigma_max^2))``;
* a **lower bound** on the cell's mass: the disk of radius ``rho_i = min_j |p_i - p_j| w_i /
  (w_i + w_j)``, ``j`` over the cell's neighbours, around the robot lies inside its cell (a
  boundary point q has ``|q - p_j| / w_j = |q - p_i| / w_i`` and ``|q - p_j| >= |p_i - p_j| -
  |q - p_i|``; :func:`_inscribed_radii` says why the neighbours suffice); for a robot inside
  the arena the quarter of it of radius ``min(rho_i, W/2, H/2)`` facing the arena's centre
  lies in the arena, and every component's density there is at least its value at
  Mahalanobis distance ``|p_i - mu_g|_M + rho / sigma_min,g``: ``L_i = max_g (area x
  that)``.

Component g is dropped from cell i only when ``U_ig (1 + D_i + D_i^2) <= SCREEN_RTOL L_i``
and ``(density bound) x (perimeter_i) (1 + D_i) <= SCREEN_RTOL L_i`` (``D_i`` the box's
diagonal, scaling the first and second moments and the Jacobian's ``q - c``); a cell whose
robot is outside the arena keeps every component.  All in logarithms, so the bounds hold in
the far tails where the masses themselves underflow.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.special import log_ndtr

from controllers.cells import CellGeometry
from controllers.density import GaussianMixture

Array = NDArray[np.float64]

#: Relative size below which a component's share of a cell is dropped.
SCREEN_RTOL = 1e-20


def _arc_boxes(geo: CellGeometry) -> tuple[Array, Array]:
    """Lower and upper corners ``(A, 2)`` of boxes holding each shared arc piece."""
    s0, s1 = geo.arc_s[:, 0], geo.arc_s[:, 1]
    kappa = geo.arc_kappa
    turn = kappa * np.abs(s1 - s0)
    lo = np.minimum(geo.arc_start, geo.arc_end)
    hi = np.maximum(geo.arc_start, geo.arc_end)
    with np.errstate(divide="ignore", invalid="ignore"):
        radius = np.where(kappa > 0, 1.0 / kappa, np.inf)
        sag = np.where(turn <= np.pi, 2.0 * radius * np.sin(0.25 * turn) ** 2, np.inf)
        sag = np.where(kappa > 0, sag, 0.0)  # a straight piece is its chord
    lo = lo - sag[:, None]
    hi = hi + sag[:, None]
    # turning by more than pi: the whole circle (centre q0 + n / kappa) bounds it
    big = ~np.isfinite(sag)
    if big.any():
        centre = geo.arc_q0[big] + geo.arc_n[big] * radius[big, None]
        lo[big] = centre - radius[big, None]
        hi[big] = centre + radius[big, None]
    return lo, hi


def _cell_boxes(geo: CellGeometry, n: int) -> tuple[Array, Array, Array, NDArray[np.bool_]]:
    """Per cell: box corners ``(n, 2)`` each, perimeter ``(n,)`` (sum of its pieces' lengths,
    arcs by parameter length) and whether it has any piece."""
    xmin, xmax, ymin, ymax = geo.domain
    alo, ahi = _arc_boxes(geo)
    alen = np.abs(geo.arc_s[:, 1] - geo.arc_s[:, 0])
    e0, e1 = geo.edge_start, geo.edge_end
    # Every piece once per cell it bounds: (cell, box lo, box hi, length), reduced by cell.
    cells = np.concatenate((geo.arc_inner, geo.arc_outer, geo.edge_owner))
    plo = np.concatenate((alo, alo, np.minimum(e0, e1)))
    phi = np.concatenate((ahi, ahi, np.maximum(e0, e1)))
    plen = np.concatenate((alen, alen, np.linalg.norm(e1 - e0, axis=1)))
    lo = np.full((n, 2), np.inf)
    hi = np.full((n, 2), -np.inf)
    if cells.size:
        order = np.argsort(cells, kind="stable")
        c = cells[order]
        start = np.flatnonzero(np.r_[True, c[1:] != c[:-1]])
        owner = c[start]
        lo[owner] = np.minimum.reduceat(plo[order], start, axis=0)
        hi[owner] = np.maximum.reduceat(phi[order], start, axis=0)
    perimeter = np.bincount(cells, weights=plen, minlength=n)
    has = np.isfinite(lo).all(axis=1)
    lo = np.clip(lo, [xmin, ymin], [xmax, ymax])
    hi = np.clip(hi, [xmin, ymin], [xmax, ymax])
    return lo, hi, perimeter, has


def _inscribed_radii(p: Array, w: Array, geo: CellGeometry) -> Array:
    """``rho_i = min_j |p_i - p_j| w_i / (w_i + w_j)`` over the robots ``j`` whose cells share
    a piece with cell ``i`` (``inf`` for a cell without one): the disk of that radius around
    ``p_i`` lies in cell i (module docstring).  The cell's neighbours suffice: the disk lies
    where i weighs no more than any neighbour (``|q - p_j| >= |p_i - p_j| - |q - p_i|``); if
    some other robot owned part of the disk (an open set of positive area, apart from the
    cell's part around ``p_i``), the boundary between the two parts inside the disk would be
    made of pieces of cell i's boundary of positive length, each shared with a neighbour
    that then weighs less than i beyond it -- inside the disk, a contradiction.  (The arena's
    edges are kept clear by the quarter disk.)"""
    a, b = geo.arc_inner, geo.arc_outer
    rho = np.full(p.shape[0], np.inf)
    if a.size:
        gap = p[a] - p[b]
        d = np.hypot(gap[:, 0], gap[:, 1]) / (w[a] + w[b])
        np.minimum.at(rho, np.concatenate((a, b)), np.concatenate((d * w[a], d * w[b])))
    return rho


def needed_components(
    positions: Array, weights: Array, geo: CellGeometry, mixture: GaussianMixture
) -> NDArray[np.bool_]:
    """``(N, G)``: whether cell i needs component g (module docstring); components with
    zero weight are never needed (they are dropped before integration too)."""
    p = np.asarray(positions, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    n = p.shape[0]
    keep = mixture.weights > 0
    wg = mixture.weights[keep]
    mu = mixture.means[keep]
    S = mixture.covariances[keep]
    G = wg.size
    lam = np.linalg.eigvalsh(S)  # (G, 2) ascending
    lam_min, lam_max = np.maximum(lam[:, 0], 1e-300), lam[:, 1]
    det = np.maximum(S[:, 0, 0] * S[:, 1, 1] - S[:, 0, 1] ** 2, 1e-300)
    log_peak = np.log(wg) - np.log(2.0 * np.pi) - 0.5 * np.log(det)  # log w_g N_g,max
    lo, hi, perimeter, has = _cell_boxes(geo, n)
    # Euclidean distance from each mean to each box (0 inside)
    gap = np.maximum(lo[:, None, :] - mu[None], 0.0) + np.maximum(mu[None] - hi[:, None, :], 0.0)
    dist = np.sqrt(np.einsum("ngk,ngk->ng", gap, gap))  # (n, G)
    z = dist / np.sqrt(lam_max)
    log_mass_ub = np.log(wg) + log_ndtr(-z)
    log_dens_ub = log_peak - 0.5 * z * z
    diag = np.linalg.norm(hi - lo, axis=1)
    # lower bound on each cell's mass: the quarter disk around its robot
    xmin, xmax, ymin, ymax = geo.domain
    rho = np.minimum(_inscribed_radii(p, w, geo), min(xmax - xmin, ymax - ymin) / 2.0)
    inside = (p[:, 0] >= xmin) & (p[:, 0] <= xmax) & (p[:, 1] >= ymin) & (p[:, 1] <= ymax)
    Sinv = np.linalg.inv(S)
    dm = p[:, None, :] - mu[None]
    maha = np.sqrt(np.maximum(np.einsum("ngk,gkl,ngl->ng", dm, Sinv, dm), 0.0))
    reach = maha + rho[:, None] / np.sqrt(lam_min)[None]
    with np.errstate(divide="ignore"):
        log_area = np.log(np.pi * rho * rho / 4.0)
    log_lb = np.max(log_peak[None] - 0.5 * reach * reach, axis=1) + log_area
    log_lb = np.where(inside & (rho > 0), log_lb, np.inf)  # no bound: keep everything
    budget = log_lb + np.log(SCREEN_RTOL)
    mass_ok = log_mass_ub + np.log1p(diag + diag * diag)[:, None] <= budget[:, None]
    with np.errstate(divide="ignore"):
        log_len = np.log(perimeter * (1.0 + diag))
    dens_ok = log_dens_ub + log_len[:, None] <= budget[:, None]
    need = ~(mass_ok & dens_ok)
    need[~has] = True
    if G != mixture.weights.size:  # report on the full component list
        full = np.zeros((n, mixture.weights.size), dtype=bool)
        full[:, keep] = need
        return full
    return need
