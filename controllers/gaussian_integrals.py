"""Area integrals of Gaussian mixtures over cells, by Green's theorem (for (17), (22), (23)).

For a region ``S`` and ``dG/dx = g``, ``int_S g dA = oint_{dS} G dy`` (counter-clockwise).
For a bivariate normal ``N(mu, Sigma)`` the conditional law of ``x`` given ``y`` is
normal with mean ``mu_x + m(y)``, ``m(y) = beta (y - mu_y)``, ``beta = S_xy / S_yy``, and
standard deviation ``s = sqrt(S_xx - S_xy^2 / S_yy)``; with ``n_y`` the marginal pdf of
``y``, ``z = (x - mu_x - m)/s`` and ``Phi``/``phi`` the standard normal cdf/pdf, the
antiderivatives in ``x`` of ``g``, ``(x - mu_x) g`` and ``(x - mu_x)^2 g`` are (DESIGN.md)::

    G0 = n_y Phi(z)
    G1 = n_y (m Phi(z) - s phi(z))
    G2 = n_y ((m^2 + s^2) Phi(z) - s (x_c + m) phi(z))      (x_c = x - mu_x)

and the ``y``-moments follow from ``(y - mu_y) G0`` and ``(y - mu_y)^2 G0``.  Moments are
taken about each component's mean (better conditioned) and shifted afterwards.

Two variants of each antiderivative are evaluated (see :func:`green_values`):

* ``L``: measured from the arena's left edge, ``G(x,y) - G(xmin,y)``; the left edge
  then contributes nothing (DESIGN.md) and the top and bottom edges never do
  (``dy = 0``);
* ``R``: measured from the right edge, ``G(x,y) - G(xmax,y)``; the right edge
  contributes nothing.

Both give the same integral over a closed contour, but not the same rounding: ``G_L``
is of order ``n_y`` everywhere to the right of a component, so a cell far to the right
of it (its mass ~ 0) would get its mass as a difference of two ``O(n_y)`` boundary
terms, i.e. an absolute error ~ ``1e-16 n_y`` rather than a relative one.  ``G_R`` is
tiny there.  The caller picks, per cell and component, the variant whose boundary terms
are smallest in absolute value, so every cell's integrals carry a relative error
(this keeps the regularised centroids of near-empty cells, and their derivatives,
accurate to rounding).

The 1D integrals along the boundary pieces are by adaptive Gauss-Legendre quadrature
(:func:`integrate_pieces`): each piece is first split at the exact points where it
crosses the lines along which a component's integrand changes fast (its conditional
mean line ``x = mu_x + m(y)``, the line ``y = mu_y``, and the lines ``y = const`` through
the points where the conditional mean line meets the left and right edges), with
panels graded geometrically away from each crossing when the component is narrow
compared to the piece (near-singular covariances); then every panel is compared with
the sum over its two halves and halved until they agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr

from controllers.apollonius import crossing_parameters, curve_offsets
from controllers.density import GaussianMixture

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]
Domain = tuple[float, float, float, float]

_INV_SQRT_2PI = 1.0 / np.sqrt(2.0 * np.pi)
#: Gauss-Legendre nodes per panel.
GL_NODES = 16
_GL = np.polynomial.legendre.leggauss(GL_NODES)
#: Lines through a component's features are ``_BREAK_STEP`` of its widths apart, out to
#: ``_BREAK_SPAN`` widths (beyond, its factor is below ``exp(-_BREAK_SPAN^2 / 2)``).
_BREAK_STEP = 6.0
_BREAK_SPAN = 8.0
#: The left/right crossing lines matter only if they pass within this many sd of the mean.
_RELEVANT_SIGMAS = 9.0
#: Tail beyond which the left/right-edge terms of a component are dropped (Phi(-11.5) ~ 1e-30).
_EDGE_SKIP_SIGMAS = 11.5
#: Largest angle (radians) a panel may subtend on a circle.
_MAX_PANEL_ANGLE = 0.25 * np.pi
#: Kernel break points: ``foot * _KERNEL_FIRST * _KERNEL_RATIO^k`` either side of the foot point.
_KERNEL_FIRST = 2.0
_KERNEL_RATIO = 4.0
#: A panel is halved when its two highest Legendre coefficients exceed this fraction of the
#: scale of the cells it belongs to (a coarse check: it catches panels the construction
#: left clearly unresolved, e.g. the far tails bounding a nearly empty cell), and at most
#: this many times.
_CHECK_RTOL = 1e-4
_MAX_DEPTH = 40
#: Largest number of panels examined in one refinement round.
_MAX_REFINED = 20000


@dataclass(frozen=True)
class Components:
    """Per-component constants of a :class:`GaussianMixture` for the antiderivatives."""

    weight: Array  # (G,)
    mu: Array  # (G,2)
    sy: Array  # marginal std of y
    beta: Array  # S_xy / S_yy
    sc: Array  # conditional std of x given y
    norm_y: Array  # 1 / (sqrt(2 pi) sy)
    skip_left: NDArray[np.bool_]  # the left-edge terms are negligible (component far right of xmin)
    skip_right: NDArray[np.bool_]

    @property
    def size(self) -> int:
        return int(self.weight.size)


def components(mixture: GaussianMixture, domain: Domain) -> Components:
    """Constants of the mixture's components with positive weight (documented in the module)."""
    keep = mixture.weights > 0
    mu = mixture.means[keep]
    S = mixture.covariances[keep]
    sxx, sxy, syy = S[:, 0, 0], S[:, 0, 1], S[:, 1, 1]
    det = sxx * syy - sxy * sxy
    # det > 0 is guaranteed by GaussianMixture; guard rounding for condition numbers ~1e16.
    det = np.maximum(det, 1e-300)
    sy = np.sqrt(syy)
    sc = np.sqrt(det / syy)
    xmin, xmax = domain[0], domain[1]
    sx = np.sqrt(sxx)
    return Components(
        weight=mixture.weights[keep],
        mu=mu,
        sy=sy,
        beta=sxy / syy,
        sc=sc,
        norm_y=_INV_SQRT_2PI / sy,
        skip_left=(mu[:, 0] - xmin) > _EDGE_SKIP_SIGMAS * sx,
        skip_right=(xmax - mu[:, 0]) > _EDGE_SKIP_SIGMAS * sx,
    )


def green_values(x: Array, y: Array, comp: Components, domain: Domain) -> tuple[Array, Array]:
    """Antiderivatives at points ``(x, y)`` ``(M,)`` for every component.

    Returns ``V`` of shape ``(2, 4, M, G)``: variant ``[L, R]`` and moment ``[G0, Gx, Gy,
    G2]`` with ``Gx``, ``Gy`` the antiderivatives of ``(x - mu_x) g`` and ``(y - mu_y) g``
    and ``G2`` that of ``|q - mu|^2 g``; and the component densities ``(M, G)``.
    """
    xmin, xmax = domain[0], domain[1]
    M, G = x.size, comp.size
    yc = y[:, None] - comp.mu[:, 1]
    u = yc / comp.sy
    ny = comp.norm_y * np.exp(-0.5 * u * u)
    mc = comp.beta * yc
    xm = x[:, None] - comp.mu[:, 0] + mc  # x_c + m
    sc = comp.sc
    z = (xm - 2.0 * mc) / sc
    phi = _INV_SQRT_2PI * np.exp(-0.5 * z * z)
    # One tail evaluation gives both Phi(z) and 1 - Phi(z) to full relative accuracy.
    tz = ndtr(-np.abs(z))
    neg = z < 0.0
    cdf = np.where(neg, tz, 1.0 - tz)
    ccdf = np.where(neg, 1.0 - tz, tz)
    m2s2 = mc * mc + sc * sc
    # Left/right edge terms (zero for components far from that edge).
    dL, m1L, m2L = cdf, mc * cdf - sc * phi, m2s2 * cdf - sc * xm * phi
    dR, m1R, m2R = ccdf, mc * ccdf + sc * phi, m2s2 * ccdf + sc * xm * phi
    for edge, skip in ((xmin, comp.skip_left), (xmax, comp.skip_right)):
        idx = np.flatnonzero(~skip)
        if idx.size == 0:
            continue
        e_m = edge - comp.mu[idx, 0] + mc[:, idx]  # edge_c + m
        ze = (e_m - 2.0 * mc[:, idx]) / sc[idx]
        phie = _INV_SQRT_2PI * np.exp(-0.5 * ze * ze)
        if edge == xmin:
            ce = ndtr(ze)
            dL = dL.copy() if dL is cdf else dL
            dL[:, idx] -= ce
            m1L[:, idx] -= mc[:, idx] * ce - sc[idx] * phie
            m2L[:, idx] -= m2s2[:, idx] * ce - sc[idx] * e_m * phie
        else:
            ce = ndtr(-ze)
            dR = dR.copy() if dR is ccdf else dR
            dR[:, idx] -= ce
            m1R[:, idx] -= mc[:, idx] * ce + sc[idx] * phie
            m2R[:, idx] -= m2s2[:, idx] * ce + sc[idx] * e_m * phie
    V = np.empty((2, 4, M, G))
    yc2 = yc * yc
    g0 = np.multiply(ny, dL, out=V[0, 0])
    np.multiply(ny, m1L, out=V[0, 1])
    np.multiply(yc, g0, out=V[0, 2])
    np.multiply(ny, m2L, out=V[0, 3])
    V[0, 3] += yc2 * g0
    g0 = np.multiply(-ny, dR, out=V[1, 0])
    np.multiply(-ny, m1R, out=V[1, 1])
    np.multiply(yc, g0, out=V[1, 2])
    np.multiply(-ny, m2R, out=V[1, 3])
    V[1, 3] += yc2 * g0
    return V, ny * phi / sc


@dataclass(frozen=True)
class Pieces:
    """Boundary pieces to integrate along: ``q(s) = q0 + A(s) t + B(s) n``, ``s in [lo, hi]``."""

    q0: Array
    t: Array
    n: Array
    kappa: Array
    lo: Array
    hi: Array

    @property
    def size(self) -> int:
        return int(self.lo.size)


@dataclass(frozen=True)
class PieceIntegrals:
    """Result of :func:`integrate_pieces`.

    Attributes:
        green: ``(2, 4, P, G)`` integrals of ``V dy`` (see :func:`green_values`) per piece.
        green_abs: ``(2, P, G)`` integrals of ``|G0 dy|`` (the conditioning of each variant).
        node_piece, node_q, node_fw: the accepted panels on the pieces with ``density``:
            their piece ``(K,)``, nodes ``(K, GL_NODES, 2)`` and mixture density times the
            quadrature weight ``(K, GL_NODES)`` (for the boundary integrals (35)-(36)).
        panels: number of accepted panels; unconverged: panels that hit the depth limit.
    """

    green: Array
    green_abs: Array
    node_piece: IntArray
    node_q: Array
    node_fw: Array
    panels: int
    unconverged: int


def _eval_nodes(pieces: Pieces, pid: IntArray, s: Array) -> tuple[Array, Array, Array]:
    """Points and unit tangent components at parameters ``s`` ``(M,)`` of pieces ``pid``."""
    kap = pieces.kappa[pid]
    A, B = curve_offsets(kap, s)
    t, n = pieces.t[pid], pieces.n[pid]
    ks = kap * s
    c, sn = np.cos(ks), np.sin(ks)
    q = pieces.q0[pid] + A[:, None] * t + B[:, None] * n
    return q, c * t[:, 0] + sn * n[:, 0], c * t[:, 1] + sn * n[:, 1]


def _feature_breaks(pieces: Pieces, comp: Components, domain: Domain) -> tuple[IntArray, Array]:
    """Break points ``(piece, s)``: exact crossings with the lines ``e . q = c + k step omega``.

    Per component, four families of lines along which its integrands change: ``y = mu_y``
    (the marginal ``n_y``; omega = sd of y), the conditional mean line ``x - beta y = ...``
    (``Phi(z)``; omega = conditional sd), and the horizontal lines through the points where
    the conditional mean line meets the left and right edges (``Phi(z0)``, ``Phi(zR)``;
    omega = conditional sd / |beta|).  Offsets ``k step`` run over ``|k step| <= 8``
    (beyond, the factor is below ``e^-32``); on each panel every Gaussian factor then
    changes by at most ``step`` of its own standard deviations, whatever the covariance's
    condition number.
    """
    G = comp.size
    xmin, xmax = domain[0], domain[1]
    mux, muy, beta, sc, sy = comp.mu[:, 0], comp.mu[:, 1], comp.beta, comp.sc, comp.sy
    with np.errstate(divide="ignore", invalid="ignore"):
        yL = muy + (xmin - mux) / beta
        yR = muy + (xmax - mux) / beta
        wLR = sc / np.abs(beta)
    ex = np.stack([np.zeros(G), np.ones(G), np.zeros(G), np.zeros(G)], axis=1)  # (G, 4)
    ey = np.stack([np.ones(G), -beta, np.ones(G), np.ones(G)], axis=1)
    cc = np.stack([muy, mux - beta * muy, yL, yR], axis=1)
    norm = np.hypot(ex, ey)
    om = np.stack([sy, sc, wLR, wLR], axis=1) / norm
    ex, ey, cc = ex / norm, ey / norm, cc / norm
    usable = np.isfinite(cc) & np.isfinite(om) & (om > 0)
    usable[:, 2] &= ~comp.skip_left & (np.abs(yL - muy) < _RELEVANT_SIGMAS * sy)
    usable[:, 3] &= ~comp.skip_right & (np.abs(yR - muy) < _RELEVANT_SIGMAS * sy)
    # Range of e . q over each piece (conservative): the chord end points widened by the
    # sagitta, or the whole circle for arcs of more than half a turn.
    s0, s1 = pieces.lo, pieces.hi
    kap = pieces.kappa
    ends = []
    for s in (s0, s1):
        A, B = curve_offsets(kap, s)
        ends.append(pieces.q0 + A[:, None] * pieces.t + B[:, None] * pieces.n)
    ang = kap * (s1 - s0)
    curved = kap > 0
    R = np.where(curved, 1.0 / np.where(curved, kap, 1.0), 0.0)
    half = np.minimum(0.5 * ang, 0.5 * np.pi)
    sag = 2.0 * R * np.sin(0.5 * half) ** 2
    big = ang > np.pi
    center = pieces.q0 + R[:, None] * pieces.n
    l0 = ends[0][:, None, None, 0] * ex + ends[0][:, None, None, 1] * ey  # (P, G, 4)
    l1 = ends[1][:, None, None, 0] * ex + ends[1][:, None, None, 1] * ey
    lc = center[:, None, None, 0] * ex + center[:, None, None, 1] * ey
    lmin = np.where(
        big[:, None, None], lc - R[:, None, None], np.minimum(l0, l1) - sag[:, None, None]
    )
    lmax = np.where(
        big[:, None, None], lc + R[:, None, None], np.maximum(l0, l1) + sag[:, None, None]
    )
    step = _BREAK_STEP
    kmax = int(np.floor(_BREAK_SPAN / step))
    # A piece over which the factor changes by less than one step needs no break.
    usable = usable[None] & (lmax - lmin > step * om[None])
    with np.errstate(invalid="ignore"):
        klo = np.ceil((lmin - cc) / (step * om))
        khi = np.floor((lmax - cc) / (step * om))
    klo = np.clip(np.where(usable, klo, kmax + 1), -kmax, kmax + 1).astype(np.int64)
    khi = np.clip(np.where(usable, khi, -kmax - 1), -kmax - 1, kmax).astype(np.int64)
    count = np.maximum(khi - klo + 1, 0)
    idx = np.flatnonzero(count)
    if idx.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    cnt = count.ravel()[idx]
    combo = np.repeat(idx, cnt)
    kk = (
        np.arange(combo.size)
        - np.repeat(np.cumsum(cnt) - cnt, cnt)
        + np.repeat(klo.ravel()[idx], cnt)
    )
    pi_, rest = np.divmod(combo, G * 4)
    gi, fi = np.divmod(rest, 4)
    e_x, e_y = ex[gi, fi], ey[gi, fi]
    value = cc[gi, fi] + kk * step * om[gi, fi]
    t, n, q0 = pieces.t[pi_], pieces.n[pi_], pieces.q0[pi_]
    roots = crossing_parameters(
        kap[pi_],
        np.zeros(pi_.size),
        e_x * t[:, 0] + e_y * t[:, 1],
        e_x * n[:, 0] + e_y * n[:, 1],
        e_x * q0[:, 0] + e_y * q0[:, 1] - value,
    )  # (M, 2)
    period = np.where(curved, 2.0 * np.pi * R, np.inf)[pi_][:, None]
    lo, hi = s0[pi_][:, None], s1[pi_][:, None]
    s = np.where(np.isfinite(period), lo + np.mod(roots - lo, period), roots)
    ok = np.isfinite(s) & (s > lo) & (s < hi)
    r, c = np.nonzero(ok)
    return pi_[r], s[r, c]


def _kernel_breaks(pieces: Pieces, foot: Array) -> tuple[IntArray, Array]:
    """Break points graded geometrically around ``s = 0`` at the scale ``foot`` (the
    distance from the lighter robot to its curve), where the kernels of (35)-(36) change
    fastest: ``0, +-first foot, +-first ratio foot, ...``."""
    sel = np.flatnonzero(np.isfinite(foot) & (foot > 0))
    if sel.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    reach = np.maximum(np.abs(pieces.lo[sel]), np.abs(pieces.hi[sel])) / foot[sel]
    with np.errstate(divide="ignore"):
        lv = np.log(np.maximum(reach / _KERNEL_FIRST, 1.0)) / np.log(_KERNEL_RATIO)
    levels = np.where(reach > _KERNEL_FIRST, np.ceil(lv).astype(np.int64) + 1, 0)
    levels = np.minimum(levels, 60)
    cnt = 2 * levels + 1
    pid = np.repeat(sel, cnt)
    k = np.arange(pid.size) - np.repeat(np.cumsum(cnt) - cnt - levels, cnt)  # -levels..levels
    mag = _KERNEL_FIRST * _KERNEL_RATIO ** (np.abs(k) - 1.0)
    s = np.where(k == 0, 0.0, np.sign(k) * np.repeat(foot[sel], cnt) * mag)
    ok = (s > pieces.lo[pid]) & (s < pieces.hi[pid])
    return pid[ok], s[ok]


def _initial_panels(
    pieces: Pieces, comp: Components, domain: Domain, foot: Array
) -> tuple[IntArray, Array, Array]:
    """Panels ``(piece, a, b)``: pieces cut at the feature and kernel break points and at
    angle steps of ``_MAX_PANEL_ANGLE``."""
    P = pieces.size
    length = pieces.hi - pieces.lo
    nang = np.maximum(1, np.ceil(pieces.kappa * length / _MAX_PANEL_ANGLE)).astype(np.int64)
    base = np.repeat(np.arange(P), nang + 1)
    k = np.arange(base.size) - np.repeat(np.cumsum(nang + 1) - (nang + 1), nang + 1)
    sb = pieces.lo[base] + length[base] * (k / nang[base])
    endk = k == nang[base]
    sb[endk] = pieces.hi[base][endk]
    fp, fs = _feature_breaks(pieces, comp, domain)
    kp, ks = _kernel_breaks(pieces, foot)
    pid = np.concatenate((base, fp, kp))
    s = np.concatenate((sb, fs, ks))
    order = np.lexsort((s, pid))
    pid, s = pid[order], s[order]
    same = (pid[1:] == pid[:-1]) & (s[1:] > s[:-1])
    return pid[:-1][same], s[:-1][same], s[1:][same]


def integrate_pieces(
    pieces: Pieces,
    plus: IntArray,
    minus: IntArray,
    n_cells: int,
    density_pieces: NDArray[np.bool_],
    foot: Array,
    comp: Components,
    domain: Domain,
    atol: float,
    rtol: float = _CHECK_RTOL,
) -> PieceIntegrals:
    """Integrals of ``V dy`` (:func:`green_values`) along the pieces, and the density at
    the final nodes of ``density_pieces``.

    ``plus``/``minus`` are the cells each piece adds to / subtracts from (``n_cells`` for
    none).  Panels come from :func:`_initial_panels`, each with ``GL_NODES``-point
    Gauss-Legendre.  As a safety net a panel is halved when the size of its integrand's two
    highest Legendre coefficients (per component and variant, weighted by the component's
    weight) exceeds ``max(atol, rtol * scale, rounding)``, ``scale`` being the smaller of its
    two cells' sums of absolute boundary terms (of the better variant, over components; for
    the density, of the density integrals).  Accuracy is thus relative to each cell.
    """
    P, G = pieces.size, comp.size
    if P == 0 or G == 0:
        return PieceIntegrals(
            np.zeros((2, 4, P, G)),
            np.zeros((2, P, G)),
            np.zeros(0, np.int64),
            np.zeros((0, GL_NODES, 2)),
            np.zeros((0, GL_NODES)),
            0,
            0,
        )
    pid, a, b = _initial_panels(pieces, comp, domain, foot)
    vals, absum, tail, nodes = _panel_values(pieces, density_pieces, comp, domain, pid, a, b)
    # Each cell's scale: its sum of |boundary terms| (better variant per component, weighted
    # sum over components), and likewise for the density integrals.  A piece's variant-v
    # integral of component g must be accurate relative to the cells that will use it.
    wg = comp.weight
    cell_abs = np.zeros((n_cells + 1, 3 * G))
    np.add.at(cell_abs, plus[pid], absum)
    np.add.at(cell_abs, minus[pid], absum)
    absL, absR = cell_abs[:, :G], cell_abs[:, G : 2 * G]
    use_r = absR < absL
    mass_scale = np.minimum(absL, absR) @ wg
    dens_scale = cell_abs[:, 2 * G :] @ wg
    mass_scale[n_cells] = np.inf
    dens_scale[n_cells] = np.inf
    inf = np.inf
    need = []
    for v in (False, True):
        sp = np.where(use_r[plus] == v, mass_scale[plus, None], inf)
        sm = np.where(use_r[minus] == v, mass_scale[minus, None], inf)
        need.append(np.minimum(sp, sm))
    need.append(np.repeat(np.minimum(dens_scale[plus], dens_scale[minus])[:, None], G, axis=1))
    piece_tol = np.maximum(atol, rtol * np.concatenate(need, axis=1))  # (P, 3G)
    wq = np.concatenate((wg, wg, wg))
    eps64 = 64.0 * np.finfo(np.float64).eps
    acc_pid, acc_vals, acc_abs, acc_nodes = [], [], [], []
    unconverged = 0
    budget = max(_MAX_REFINED, 4 * pid.size)
    for depth in range(_MAX_DEPTH + 1):
        done = np.all(tail * wq <= np.maximum(piece_tol[pid], eps64 * absum * wq), axis=1)
        if depth == _MAX_DEPTH or 2 * np.sum(~done) > budget:
            unconverged = int(np.sum(~done))
            done[:] = True
        acc_pid.append(pid[done])
        acc_vals.append(vals[done])
        acc_abs.append(absum[done, : 2 * G])
        sel = done & density_pieces[pid]
        acc_nodes.append((pid[sel], nodes[0][sel], nodes[1][sel]))
        if np.all(done):
            break
        pid, a, b = pid[~done], a[~done], b[~done]
        mid = 0.5 * (a + b)
        pid = np.concatenate((pid, pid))
        a, b = np.concatenate((a, mid)), np.concatenate((mid, b))
        vals, absum, tail, nodes = _panel_values(pieces, density_pieces, comp, domain, pid, a, b)
    pid = np.concatenate(acc_pid)
    order = np.argsort(pid, kind="stable")
    pid = pid[order]
    vals = np.concatenate(acc_vals)[order]
    absv = np.concatenate(acc_abs)[order]
    first = np.flatnonzero(np.r_[True, pid[1:] != pid[:-1]])
    green = np.zeros((P, 8 * G))
    green[pid[first]] = np.add.reduceat(vals, first, axis=0)
    gabs = np.zeros((P, 2 * G))
    gabs[pid[first]] = np.add.reduceat(absv, first, axis=0)
    return PieceIntegrals(
        green=green.reshape(P, 2, 4, G).transpose(1, 2, 0, 3),
        green_abs=gabs.reshape(P, 2, G).transpose(1, 0, 2),
        node_piece=np.concatenate([x[0] for x in acc_nodes]),
        node_q=np.concatenate([x[1] for x in acc_nodes]),
        node_fw=np.concatenate([x[2] for x in acc_nodes]),
        panels=int(pid.size),
        unconverged=unconverged,
    )


def _legendre_tail_weights(k: int) -> Array:
    """Rows ``j = k-1, k-2``: ``(2j+1)/2 P_j(x_m)``, so that ``sum_m row_m w_m f_m`` is
    the ``j``-th Legendre coefficient of the interpolant of ``f`` at the nodes ``x_m``."""
    x = _GL[0]
    rows = []
    for j in (k - 1, k - 2):
        c = np.zeros(j + 1)
        c[j] = 1.0
        rows.append(0.5 * (2 * j + 1) * np.polynomial.legendre.legval(x, c))
    return np.array(rows)


_TAIL = _legendre_tail_weights(GL_NODES)


def _panel_values(
    pieces: Pieces,
    density_pieces: NDArray[np.bool_],
    comp: Components,
    domain: Domain,
    pid: IntArray,
    a: Array,
    b: Array,
) -> tuple[Array, Array, Array, tuple[Array, Array]]:
    """Gauss-Legendre values of panels ``(piece, a, b)``: integrals ``(m, 8 G)`` (variant,
    moment, component); absolute sums and error estimates ``(m, 3 G)`` of the checked
    quantities (L and R masses and densities per component); and the nodes ``(m, k, 2)``
    with the mixture density times the weight ``(m, k)``."""
    xg, wg = _GL
    m = pid.size
    k = xg.size
    half = 0.5 * (b - a)
    s = (0.5 * (a + b))[:, None] + half[:, None] * xg[None, :]
    npid = np.repeat(pid, k)
    q, _, ty = _eval_nodes(pieces, npid, s.ravel())
    w = (half[:, None] * wg[None, :]).ravel()
    V, f = green_values(q[:, 0], q[:, 1], comp, domain)
    G = comp.size
    V *= (w * ty)[:, None]
    vals = V.reshape(8, m, k, G).sum(axis=2).transpose(1, 0, 2).reshape(m, 8 * G)
    fw = f * np.where(density_pieces[npid], w, 0.0)[:, None]  # (m k, G)
    chk = np.concatenate((V[:, 0].transpose(1, 0, 2).reshape(m * k, 2 * G), fw), axis=1)
    chk = chk.reshape(m, k, 3 * G)
    absum = np.abs(chk).sum(axis=1)
    coef = np.abs(np.einsum("jm,imc->ijc", _TAIL, chk))  # (m, 2, 3G), includes w_m half
    tail = 2.0 * (coef[:, 0] + coef[:, 1])
    mix_fw = (f @ comp.weight) * w
    return vals, absum, tail, (q.reshape(m, k, 2), mix_fw.reshape(m, k))
