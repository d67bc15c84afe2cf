"""Area integrals of Gaussian mixtures over cells, by Green's theorem (for (17), (22), (23)).

For a region ``S`` and ``dG/dx = g``, ``int_S g dA = oint_{dS} G dy`` (counter-clockwise).
For a bivariate normal ``N(mu, Sigma)`` the conditional law of ``x`` given ``y`` is
normal with mean ``mu_x + m(y)``, ``m(y) = beta (y - mu_y)``, ``beta = S_xy / S_yy``, and
standard deviation ``s = sqrt(S_xx - S_xy^2 / S_yy)``; with ``n_y`` the marginal pdf of
``y``, ``z = (x - mu_x - m)/s`` and ``Phi``/``phi`` the standard normal cdf/pdf, the
antiderivatives in ``x`` of ``g``, ``(x - mu_x) g`` and ``(x - mu_x)^2 g`` are (docs/maths.md)::

    G0 = n_y Phi(z)
    G1 = n_y (m Phi(z) - s phi(z))
    G2 = n_y ((m^2 + s^2) Phi(z) - s (x_c + m) phi(z))      (x_c = x - mu_x)

and the ``y``-moments follow from ``(y - mu_y) G0`` and ``(y - mu_y)^2 G0``.  Moments are
taken about each component's mean (better conditioned) and shifted afterwards.

Two variants of each antiderivative are evaluated (:func:`green_values`):

* ``L``: measured from the arena's left edge, ``G(x,y) - G(xmin,y)``; the left edge
  then contributes nothing (docs/maths.md) and the top and bottom edges never do
  (``dy = 0``);
* ``R``: measured from the right edge, ``G(x,y) - G(xmax,y)``; the right edge
  contributes nothing.

Both give the same integral over a closed contour, but not the same rounding: ``G_L``
is of order ``n_y`` everywhere to the right of a component, so a cell far to the right
of it (its mass ~ 0) would get its mass as a difference of ``O(n_y)`` boundary terms,
an absolute error ~ ``1e-16 n_y`` rather than a relative one.  ``G_R`` is tiny there.
The caller picks, per cell and component, the variant whose boundary terms are smaller
in absolute value, so every cell's integrals carry a relative error (this keeps the
regularised centroids of nearly empty cells, and their derivatives, accurate).

The 1D integrals along the boundary pieces (:func:`integrate_pieces`) are by
Gauss-Legendre quadrature on panels laid out in advance so that no factor of the
integrand changes much on any panel:

* each component's integrand is a product of Gaussian factors, each a function of one
  linear coordinate ``e . q`` -- ``n_y`` of ``y`` (width ``sd(y)``), ``Phi(z)`` of ``x - beta
  y`` (width ``s``), and, for components near the left/right edge, ``Phi(z0)``,
  ``Phi(zR)`` of ``y`` (width ``s/|beta|``).  Pieces are cut at their exact crossings with the
  lines ``e . q = c + k * step * width``, ``|k step| <= span``, so on every panel each factor
  changes by at most ``step`` of its own widths, whatever the covariance's condition
  number (a needle-like component with condition number 1e8 simply gets its lines close
  together near its axis);
* arcs are cut every ``pi/2`` of turn.  (The kernels of (35)-(36) need nothing more: on
  an Apollonius circle ``|(q - p_a)/w_a^2 - (q - p_b)/w_b^2| = |1/w_a^2 - 1/w_b^2| R`` is
  constant, and on a bisector too, so the kernels are linear in ``q``.)

With 16 nodes per panel (8 on panels where every factor changes by at most 2 widths, when
there are many panels) this gives ~1e-13 to 3e-11 relative accuracy, measured against a
reference with twelve times finer break lines and 24 nodes.  A safety net halves any panel
whose integrand's two highest Legendre coefficients are large compared with the cells it
bounds.
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr, owens_t

from controllers.apollonius import crossing_parameters
from controllers.density import GaussianMixture

Array = NDArray[np.float64]

# Rows per Gaussian component of a panel's value block: GREEN Green's-theorem integrals
# (mass, moments, for the L and R variants), then ABS absolute sums (L mass, R mass,
# density) that scale the error checks: GREEN_ROWS in all.
GREEN = 8
ABS = 3
GREEN_ROWS = GREEN + ABS
IntArray = NDArray[np.int64]
Domain = tuple[float, float, float, float]

_INV_SQRT_2PI = 1.0 / np.sqrt(2.0 * np.pi)
#: Gauss-Legendre nodes per panel.
GL_NODES = 16
#: With at least this many panels, the smooth ones get GL_NODES // 2 nodes (the saving pays
#: for the extra evaluation call): those over which every Gaussian factor changes by at most
#: _SMOOTH_WIDTHS of its widths and an arc turns by at most _SMOOTH_ANGLE.
_TIER_MIN_PANELS = 150
_SMOOTH_WIDTHS = 2.0
_SMOOTH_ANGLE = 0.125 * np.pi
#: Break lines are ``_BREAK_STEP`` widths apart, out to ``_BREAK_SPAN`` widths from the centre.
_BREAK_STEP = 6.0
_BREAK_SPAN = 8.0
#: The left/right-edge lines matter only if they pass within this many sd of the mean.
_RELEVANT_SIGMAS = 9.0
#: Beyond this many sd from an edge a component's edge terms are dropped (Phi(-11.5) ~ 1e-30).
_EDGE_SKIP_SIGMAS = 11.5
#: Largest angle (radians) a panel may subtend on a circle.
_MAX_PANEL_ANGLE = 0.25 * np.pi
#: Safety net: a panel is halved when its two highest Legendre coefficients exceed this
#: fraction of the scale of the cells it bounds (catching only panels the layout left
#: clearly unresolved), at most ``_MAX_DEPTH`` times and ``_MAX_REFINED`` panels a round.
_CHECK_RTOL = 1e-2
#: Rounding floor of the safety net's checks.
_EPS64 = 64.0 * float(np.finfo(np.float64).eps)
_MAX_DEPTH = 40
_MAX_REFINED = 20000


class Components(NamedTuple):
    """Per-component constants of a :class:`GaussianMixture` (see the module docstring).

    ``lines[g, f] = (ex, ey, c, om)`` describes break-line family ``f`` of component ``g``:
    the lines ``e . q = c + k step om`` (unit normal ``e``, width ``om``); a family that
    cannot matter has ``e = 0`` and ``om = inf`` (no crossings, never "changes").
    """

    weight: Array  # (G,)
    mu: Array  # (G,2)
    sy: Array  # marginal sd of y
    beta: Array  # S_xy / S_yy
    sc: Array  # conditional sd of x given y
    norm_y: Array  # 1 / (sqrt(2 pi) sy)
    left: NDArray[np.bool_]  # (G,) whether the component's left-edge terms are kept
    right: NDArray[np.bool_]  # (G,) whether its right-edge terms are kept
    lines: Array  # (G, 4, 4) break-line families (see above)
    box_mass: Array  # (G,) each component's probability of the domain (_box_masses)

    @property
    def size(self) -> int:
        return int(self.weight.size)


def components(mixture: GaussianMixture, domain: Domain) -> Components:
    """Constants of the mixture's components with positive weight."""
    weights = mixture.weights
    mu = mixture.means
    S = mixture.covariances
    if not (weights > 0).all():
        keep = weights > 0
        weights, mu, S = weights[keep], mu[keep], S[keep]
    sxx, sxy, syy = S[:, 0, 0], S[:, 0, 1], S[:, 1, 1]
    # det > 0 is guaranteed by GaussianMixture; guard rounding for condition numbers ~1e16.
    det = np.maximum(sxx * syy - sxy * sxy, 1e-300 * sxx * syy)
    sy = np.sqrt(syy)
    sc = np.sqrt(det / syy)
    beta = sxy / syy
    xmin, xmax = domain[0], domain[1]
    sx = np.sqrt(sxx)
    mux, muy = mu[:, 0], mu[:, 1]
    left = (mux - xmin) <= _EDGE_SKIP_SIGMAS * sx
    right = (xmax - mux) <= _EDGE_SKIP_SIGMAS * sx
    # Break-line families (module docstring): y = mu_y; the conditional mean line
    # x - beta y = mu_x - beta mu_y; for components near an edge, y = y_L and y = y_R where
    # that line meets the edge.  Rows: unit normal (ex, ey), offset c, width om.
    norm = np.sqrt(1.0 + beta * beta)
    G = mu.shape[0]
    rows = np.empty((4, 4, G))
    rows[0, 0], rows[0, 1], rows[0, 2], rows[0, 3] = 0.0, 1.0, muy, sy
    rows[1, 0], rows[1, 1] = 1.0 / norm, -beta / norm
    rows[1, 2], rows[1, 3] = (mux - beta * muy) / norm, sc / norm
    nz = np.abs(beta) > 1e-200  # (1/beta finite; a smaller slope puts the lines at infinity)
    safe = np.where(nz, beta, 1.0)
    # Rows 2 and 3 (the left and right edges) at once.
    ye = muy + (np.array(((xmin,), (xmax,))) - mux) / safe  # (2, G)
    rows[2:, 0], rows[2:, 1], rows[2:, 2], rows[2:, 3] = 0.0, 1.0, ye, sc / np.abs(safe)
    use = np.empty((4, G), dtype=bool)
    use[:2] = True
    use[2], use[3] = left, right
    use[2:] &= nz & (np.abs(ye - muy) < _RELEVANT_SIGMAS * sy)
    lines = rows.transpose(2, 0, 1).copy()  # (G, family, (ex, ey, c, om))
    lines[~use.T] = (0.0, 0.0, 0.0, np.inf)
    # Per coordinate (x, y), (3, 2, 1, G): the marginal sd, the regression coefficient on
    # the other coordinate (y on x, x on y) and the conditional sd (of y given x, of x
    # given y), for _box_masses.
    par = np.empty((3, 2, 1, G))
    par[0, 0, 0], par[0, 1, 0] = sx, sy
    par[1, 0, 0], par[1, 1, 0] = sxy / sxx, beta
    par[2, 0, 0], par[2, 1, 0] = np.sqrt(det / sxx), sc
    return Components(
        weight=weights,
        mu=mu,
        sy=sy,
        beta=beta,
        sc=sc,
        norm_y=_INV_SQRT_2PI / sy,
        left=left,
        right=right,
        lines=lines,
        box_mass=_box_masses(mu, par, domain),
    )


def _box_masses(mu: Array, par: Array, domain: Domain) -> Array:
    """Each component's probability of the rectangle ``domain``, ``(G,)`` (unweighted);
    ``par`` as built by :func:`components`.

    By the bivariate normal distribution function at the four corners, each from Owen's
    T function (Owen 1956): with ``h = (x - mu_x)/s_x``, ``k = (y - mu_y)/s_y`` and
    correlation ``rho``, ``F(x, y) = (Phi(h) + Phi(k))/2 - T(h, a_h) - T(k, a_k) - beta``,
    ``a_h = (k - rho h)/(h sqrt(1 - rho^2))``, ``a_k = (h - rho k)/(k sqrt(1 - rho^2))``,
    ``beta = 1/2`` if ``h k < 0``, else 0.  In ``P = F(x1, y1) - F(x0, y1) - F(x1, y0) +
    F(x0, y0)`` the ``Phi`` terms cancel exactly, so only the T's and the beta's are
    formed.  ``h a_h`` and ``k a_k`` are the conditional z-scores of ``y`` given ``x`` and
    of ``x`` given ``y``, written with the conditional standard deviations so that nothing
    cancels for near-singular covariances.  Exact up to rounding (absolute error a few
    ulps).  No quadrature and no cell geometry: the self-check of
    :mod:`controllers.coverage_exact` compares the cells' masses with it.
    """
    # The corners (x0, y0), (x1, y0), (x0, y1), (x1, y1) minus the mean, (2, 4, G).
    Z = _corner_offsets(domain) - mu.T[:, None, :]
    # F is continuous across h = 0 and k = 0 (where the terms are not): step off zero, in
    # Z so that the a's (which use both coordinates) see the same point.
    zero = Z == 0.0
    if zero.any():
        Z[zero] = (_TINY * np.broadcast_to(par[0], Z.shape))[zero]
    hk = Z / par[0]
    a = (Z[::-1] - par[1] * Z) / (par[2] * hk)  # a_h, a_k (the conditional z over h, k)
    F = owens_t(hk, a).sum(axis=0)  # minus F without its Phi terms and beta
    F[hk[0] * hk[1] < 0.0] += 0.5
    return (F[2] - F[3]) + (F[1] - F[0])


def _corner_offsets(domain: Domain) -> Array:
    xmin, xmax, ymin, ymax = domain
    return np.array(((xmin, xmax, xmin, xmax), (ymin, ymin, ymax, ymax)))[:, :, None]


_TINY = 1e-150  # (1 / _TINY times a z-score stays finite)


def green_values(
    x: Array,
    y: Array,
    comp: Components,
    g: IntArray,
    domain: Domain,
    weight: Array | None = None,
    out: Array | None = None,
) -> tuple[Array, Array]:
    """Antiderivatives at the nodes ``(x, y)`` ``(k, m)`` of ``m`` panels, panel ``j`` taking
    the components ``g[:, j]`` of ``comp`` (``g`` ``(C, m)``; or ``(C,)``: the same components
    on every panel).

    Returns ``V`` of shape ``(8, C, k, m)``: index ``4 v + j`` holds variant ``v`` (0 = L,
    1 = R) of moment ``j``: the antiderivatives in ``x`` of the component's density ``f``,
    ``(x - mu_x) f``, ``(y - mu_y) f`` and ``|q - mu|^2 f``, times ``weight`` ``(k, m)`` if
    given (written to ``out`` if given); and the densities ``f`` ``(C, k, m)`` (unweighted).
    """
    k, m = x.shape
    C = g.shape[0]
    # (C, 1, m): per panel, broadcast over its nodes; (C, 1, 1): the same on every panel
    gg = g[:, None, :] if g.ndim == 2 else g[:, None, None]
    mux, muy = comp.mu[gg, 0], comp.mu[gg, 1]
    yc = y - muy  # (C, k, m)
    u = yc / comp.sy[gg]
    ny = np.exp(-0.5 * u * u)
    ny *= comp.norm_y[gg]
    mc = comp.beta[gg] * yc
    xm = x - mux
    xm += mc  # x_c + m
    sc = comp.sc[gg]
    z = (xm - 2.0 * mc) / sc
    phi = np.exp(-0.5 * z * z)
    phi *= _INV_SQRT_2PI
    # One tail evaluation t = Phi(-|z|) gives both Phi(z) and 1 - Phi(z) to full relative
    # accuracy: Phi(z) = t where z < 0 and t + (1 - 2t) elsewhere, and the other way round.
    t = ndtr(-np.abs(z))
    tg = t + (1.0 - 2.0 * t)
    neg = z < 0.0
    cdf = np.where(neg, t, tg)
    ccdf = np.where(neg, tg, t)
    m2s2 = mc * mc + sc * sc
    sphi = sc * phi
    xs = xm * sphi
    # L: int_{-inf}^x, R: int_x^{inf}; then minus the part beyond the arena's edge.
    m1L = mc * cdf - sphi
    m2L = m2s2 * cdf - xs
    m1R = mc * ccdf + sphi
    m2R = m2s2 * ccdf + xs
    left, right = comp.left[g], comp.right[g]
    if left.any():
        _edge_terms(mux, sc, left, domain[0], mc, m2s2, cdf, m1L, m2L, -1.0)
    if right.any():
        _edge_terms(mux, sc, right, domain[1], mc, m2s2, ccdf, m1R, m2R, 1.0)
    f = ny * phi / sc
    if weight is not None:
        ny *= weight
    V = np.empty((8, C, k, m)) if out is None else out
    yc2 = yc * yc
    g0 = np.multiply(ny, cdf, out=V[0])
    np.multiply(ny, m1L, out=V[1])
    np.multiply(yc, g0, out=V[2])
    np.multiply(ny, m2L, out=V[3])
    V[3] += yc2 * g0
    np.negative(ny, out=ny)
    g0 = np.multiply(ny, ccdf, out=V[4])
    np.multiply(ny, m1R, out=V[5])
    np.multiply(yc, g0, out=V[6])
    np.multiply(ny, m2R, out=V[7])
    V[7] += yc2 * g0
    return V, f


def _edge_terms(
    mux: Array,
    sc: Array,
    sel: NDArray[np.bool_],
    edge: float,
    mc: Array,
    m2s2: Array,
    d0: Array,
    d1: Array,
    d2: Array,
    sign: float,
) -> None:
    """Subtract, in place, the conditional moments beyond ``edge`` for the (component, panel)
    pairs ``sel`` ``(C, m)`` of the ``(C, k, m)`` arrays (``mux``, ``sc`` ``(C, 1, m)``; or
    ``sel`` ``(C,)``: whole components, ``mux``, ``sc`` ``(C, 1, 1)``): ``sign = -1`` for the
    left edge (the part left of it), ``+1`` for the right edge (the part right of it)."""
    if sel.all():
        ci: slice | IntArray = slice(None)
        pj: slice | IntArray = slice(None)
        mck, sck, mx, m2 = mc, sc, mux, m2s2
    elif sel.ndim == 1:  # whole components
        ci = pj = sel.nonzero()[0]
        mck, sck, mx, m2 = mc[ci], sc[ci], mux[ci], m2s2[ci]
    else:
        ci, pj = sel.nonzero()
        mck = mc[ci, :, pj]  # (L, k)
        sck, mx, m2 = sc[ci, :, pj], mux[ci, :, pj], m2s2[ci, :, pj]
    e_m = (edge - mx) + mck
    ze = (e_m - 2.0 * mck) / sck
    sphie = np.exp(-0.5 * ze * ze)
    sphie *= sck * _INV_SQRT_2PI
    ce = ndtr(-sign * ze)
    if isinstance(ci, slice) or sel.ndim == 1:
        d0[ci] -= ce
        d1[ci] -= mck * ce + sign * sphie
        d2[ci] -= m2 * ce + sign * e_m * sphie
        return
    d0[ci, :, pj] -= ce
    d1[ci, :, pj] -= mck * ce + sign * sphie
    d2[ci, :, pj] -= m2 * ce + sign * e_m * sphie


class Pieces(NamedTuple):
    """Boundary pieces to integrate along: ``q(s) = q0 + A(s) t + B(s) n``, ``s in [lo, hi]``
    (see :func:`controllers.apollonius.curve_offsets`).

    The frames are packed into one array (one gather per set of panels): ``frame[:, 0:2]``
    is ``q0``, ``frame[:, 2:4]`` is ``t``, ``frame[:, 4:6]`` is ``n`` and ``frame[:, 6]`` is
    the curvature; ``ends[0]`` and ``ends[1]`` are the points ``q(lo)`` and ``q(hi)``."""

    frame: Array  # (P, 7)
    lo: Array
    hi: Array
    ends: Array  # (2, P, 2)

    @property
    def size(self) -> int:
        return int(self.lo.size)

    @property
    def q0(self) -> Array:
        return self.frame[:, 0:2]

    @property
    def t(self) -> Array:
        return self.frame[:, 2:4]

    @property
    def n(self) -> Array:
        return self.frame[:, 4:6]

    @property
    def kappa(self) -> Array:
        return self.frame[:, 6]

    @property
    def start(self) -> Array:
        return self.ends[0]

    @property
    def end(self) -> Array:
        return self.ends[1]


class Tasks(NamedTuple):
    """What to integrate: task ``t`` is the components ``comp[t]`` (``(T, C)``: one each when
    screened, all ``G`` of them on every piece otherwise) along piece ``piece[t]``, added to
    cell ``plus[t]`` and subtracted from cell ``minus[t]`` (``n_cells``: no cell -- a side
    whose cell does not need the component), with the density's moments for the Jacobian
    where ``density[t]``.  Screened, only the (piece, component) pairs some cell needs are
    tasks, so one integration covers every component without evaluating any component
    where no cell needs it."""

    piece: IntArray
    comp: IntArray  # (T, C)
    plus: IntArray
    minus: IntArray
    density: NDArray[np.bool_]
    #: Whether every task holds the same components (all of them, in order).
    same: bool = False

    @property
    def size(self) -> int:
        return int(self.piece.size)


#: Rows of a task's (and a panel's) values: the ``GREEN`` integrals of its component, the
#: ``ABS`` absolute sums (L mass, R mass, density) that scale the error checks; with a
#: riding-along component, its ``GREEN`` integrals and L and R absolute sums; with the
#: Jacobian, the ``JAC`` moments of the density along the piece (``sum f ds`` and its first
#: and second moments about the task's origin: 1, x, y, x^2, x y, y^2).
JAC = 6
_RIDE = GREEN + 2


class TaskIntegrals(NamedTuple):
    """Result of :func:`integrate_tasks`: ``values`` ``(T, rows)`` per task (rows as above,
    each per component of the task, ``(row, c)`` flattened; the Jacobian's moments summed
    over the task's components), the number of accepted panels, and the panels left by the
    safety net's limits (``unconverged``; 0 in every case we have seen)."""

    values: Array
    C: int
    ride: bool
    jac: bool
    panels: int
    unconverged: int

    def _rows(self, start: int, stop: int) -> Array:
        C = self.C
        return self.values[:, start * C : stop * C].reshape(-1, stop - start, C)

    @property
    def green(self) -> Array:
        """``(T, 8, C)``: the integrals of ``V dy`` (:func:`green_values`)."""
        return self._rows(0, GREEN)

    @property
    def green_abs(self) -> Array:
        """``(T, 2, C)``: the integrals of ``|G0 dy|`` of the L and R variants."""
        return self._rows(GREEN, GREEN + 2)

    @property
    def ride_green(self) -> Array | None:
        return self._rows(GREEN_ROWS, GREEN_ROWS + GREEN) if self.ride else None

    @property
    def ride_abs(self) -> Array | None:
        return self._rows(GREEN_ROWS + GREEN, GREEN_ROWS + _RIDE) if self.ride else None

    @property
    def moments(self) -> Array | None:
        """``(T, 6)``: ``sum w_g f ds`` and its moments about the origin (:func:`integrate_tasks`)."""
        return self.values[:, -JAC:] if self.jac else None


def _task_lines(comp: Components, ride: Components | None, g: IntArray) -> Array:
    """The break-line families of each task's components ``g`` ``(T, C)`` (and of their
    riding-along partners), ``(T, F, 4)``."""
    both = comp.lines if ride is None else np.concatenate((comp.lines, ride.lines), axis=1)
    T, C = g.shape
    lines = both.take(g.ravel(), axis=0).reshape(T, C * both.shape[1], 4)
    used = np.isfinite(lines[..., 3]).any(axis=0)  # (families that matter for some task)
    return lines if used.all() else lines[:, used]


def _feature_breaks(pieces: Pieces, tp: IntArray, lines: Array) -> tuple[IntArray, Array]:
    """Crossings ``(task, s)`` of each task's piece ``tp`` with its break lines (module
    docstring)."""
    T, F = lines.shape[:2]
    E, c0, om = lines[..., :2], lines[..., 2], lines[..., 3]
    # Range of e . q over each piece (conservative): the chord's end points widened by
    # the sagitta, or the whole circle for arcs of more than half a turn.
    fr = pieces.frame.take(tp, axis=0)
    ends = pieces.ends[:, tp]  # (2, T, 2)
    l01 = ends[..., 0, None] * E[..., 0] + ends[..., 1, None] * E[..., 1]  # (2, T, F)
    lmin, lmax = np.minimum(l01[0], l01[1]), np.maximum(l01[0], l01[1])
    kap = fr[:, 6]
    curved = kap > 0
    R = np.divide(1.0, kap, out=np.zeros(T), where=curved)[:, None]  # 0 for lines
    ang = kap * (pieces.hi[tp] - pieces.lo[tp])
    sag = (2.0 * np.sin(0.25 * np.minimum(ang, np.pi)) ** 2)[:, None] * R
    lmin -= sag
    lmax += sag
    big = ang > np.pi
    if big.any():
        Rb = R[big]
        fb = fr[big]
        cen = fb[:, 0:2] + Rb * fb[:, 4:6]
        Eb = E[big]
        lc = cen[:, 0, None] * Eb[..., 0] + cen[:, 1, None] * Eb[..., 1]
        lmin[big] = lc - Rb
        lmax[big] = lc + Rb
    step = _BREAK_STEP * om  # inf for the families that cannot matter: no crossings
    kmax = int(_BREAK_SPAN // _BREAK_STEP)
    with np.errstate(invalid="ignore"):
        klo = np.maximum(np.ceil((lmin - c0) / step), -kmax)
        khi = np.minimum(np.floor((lmax - c0) / step), kmax)
    # A piece over which every factor changes by less than one step needs no break.
    count = np.where(lmax - lmin > step, np.maximum(khi - klo + 1.0, 0.0), 0.0).astype(np.int64)
    count = count.ravel()
    idx = count.nonzero()[0]
    if idx.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    cnt = count[idx]
    combo = idx.repeat(cnt)
    kk = np.arange(combo.size) - (cnt.cumsum() - cnt).repeat(cnt)
    kk = kk + klo.ravel()[idx].repeat(cnt)
    ti, li = np.divmod(combo, F)
    # e . q0, e . t, e . n for every (task, line) combination.
    e = E[ti, li]  # (M, 2)
    f3 = fr[ti, :6].reshape(-1, 3, 2)
    eq, et, en = (f3[:, :, 0] * e[:, 0, None] + f3[:, :, 1] * e[:, 1, None]).T
    kp = kap[ti]
    roots = crossing_parameters(kp, 0.0, et, en, eq - (c0[ti, li] + kk * step[ti, li]))  # (M, 2)
    p_ = tp[ti]
    lo, hi = pieces.lo[p_, None], pieces.hi[p_, None]
    curved = kp[:, None] > 0
    per = 2.0 * np.pi / np.where(curved, kp[:, None], 1.0)
    s = np.where(curved, lo + np.mod(roots - lo, per), roots)
    r, c = ((s > lo) & (s < hi)).nonzero()
    return ti[r], s[r, c]


def _initial_panels(pieces: Pieces, tp: IntArray, lines: Array) -> tuple[IntArray, Array, Array]:
    """Panels ``(task, a, b)``: each task's piece cut at its break lines and every
    ``_MAX_PANEL_ANGLE`` of turn."""
    T = tp.size
    lo, hi = pieces.lo[tp], pieces.hi[tp]
    length = hi - lo
    nang = np.ceil(pieces.kappa[tp] * length / _MAX_PANEL_ANGLE).astype(np.int64)
    more = (nang > 1).nonzero()[0]
    tid = [np.arange(T), np.arange(T)]
    s = [lo, hi]
    if more.size:
        cnt = nang[more] - 1
        ap = more.repeat(cnt)
        j = np.arange(ap.size) - (cnt.cumsum() - cnt).repeat(cnt) + 1
        tid.append(ap)
        s.append(lo[ap] + length[ap] * (j / nang[ap]))
    ft, fs = _feature_breaks(pieces, tp, lines)
    tid = np.concatenate(tid + [ft])
    s = np.concatenate(s + [fs])
    order = np.lexsort((s, tid))
    tid, s = tid[order], s[order]
    same = (tid[1:] == tid[:-1]) & (s[1:] > s[:-1])
    return tid[:-1][same], s[:-1][same], s[1:][same]


class PanelEval(NamedTuple):
    """One rule's panels and their values: ``k`` nodes per panel, the panels' tasks and
    parameter intervals ``[a, b]``, the node sums ``vals`` ``(rows, m)`` and the Legendre
    ``tail`` estimates ``(ABS, m)`` of the checked quantities."""

    k: int
    tid: IntArray
    a: Array
    b: Array
    vals: Array
    tail: Array


def integrate_tasks(
    pieces: Pieces,
    tasks: Tasks,
    n_cells: int,
    comp: Components,
    domain: Domain,
    atol: float,
    ride: Components | None = None,
    origin: Array | None = None,
    rtol: float = _CHECK_RTOL,
) -> TaskIntegrals:
    """Integrals of ``V dy`` (:func:`green_values`) of each task's component along its piece,
    in one pass over all tasks (:class:`Tasks`).

    ``ride``: components (one per component of ``comp``) integrated on the same panels as
    their partners, for dc/dt (38): the panels are laid out for both (their break lines) and
    refined for ``comp`` alone.  ``origin`` ``(P, 2)``: with it, the tasks with ``density``
    also get the moments of ``w_g f ds`` about their piece's origin (the Jacobian's
    integrals (35)-(36), :func:`controllers.coverage_exact._jacobian`).  A task's panels are
    cut at the break lines of all its components: with every component on every piece
    (without screening), a cell deep in one component's tail is then also resolved where
    another component's lines cross it.

    Panels come from :func:`_initial_panels`, with ``GL_NODES`` nodes each -- or, when there
    are many panels, ``GL_NODES // 2`` on those over which every Gaussian factor changes by
    at most ``_SMOOTH_WIDTHS`` of its widths and an arc turns by at most ``_SMOOTH_ANGLE``.
    Safety net: a panel is halved when its integrand's two highest Legendre coefficients
    (per variant, times the component's weight) exceed ``max(atol, rtol * scale,
    rounding)``, ``scale`` being the smallest scale (sum of absolute boundary terms of the
    variant it uses; for the density, of the density integrals) among the cells that use the
    value: over all the cell's components when a task holds them all, else of the task's
    component alone (screened, each component is held to its own scale in the cell).
    """
    T, C = tasks.comp.shape
    rows = _rows(C, ride is not None, origin is not None)
    ride_, jac = ride is not None, origin is not None
    if T == 0:
        return TaskIntegrals(np.zeros((0, rows)), C, ride_, jac, 0, 0)
    G = comp.size
    shared = C > 1
    lines = _task_lines(comp, ride, tasks.comp)
    both = comp if ride is None else _with_ride(comp, ride)
    tid, a, b = _initial_panels(pieces, tasks.piece, lines)
    if tid.size >= _TIER_MIN_PANELS:
        smooth = _smooth_panels(pieces, tasks.piece, lines, tid, a, b)
        groups = [
            (k, tid[sel], a[sel], b[sel])
            for k, sel in ((GL_NODES // 2, smooth), (GL_NODES, ~smooth))
            if sel.any()
        ]
    else:
        groups = [(GL_NODES, tid, a, b)]

    def evaluate(k: int, tg: IntArray, ag: Array, bg: Array) -> PanelEval:
        vals, tail = _panel_values(pieces, tasks, both, ride, origin, domain, tg, ag, bg, k)
        return PanelEval(k, tg, ag, bg, vals, tail)

    evals = [evaluate(*grp) for grp in groups]
    eps64 = _EPS64
    wt = comp.weight[tasks.comp]  # (T, C) each task's components' weights
    cab = slice(GREEN * C, GREEN_ROWS * C)  # the rows of the absolute sums
    if len(evals) == 1:
        tid_all, vals_all, tail_all = evals[0].tid, evals[0].vals, evals[0].tail
    else:
        tid_all = np.concatenate([e.tid for e in evals])
        vals_all = np.concatenate([e.vals for e in evals], axis=1)
        tail_all = np.concatenate([e.tail for e in evals], axis=1)
    # Per task: its integrals and absolute sums (the integrals are the result if no panel is
    # refined).  A cell's scale (below) is at least the weighted absolute sum of any one
    # task it uses, so panels whose tails are below rtol times their task's pass whatever
    # the cells; when all do (the usual case), the cells' scales are not needed.
    task_sums = _sum_by_piece(tid_all, vals_all, T)  # (T, rows)
    sums = task_sums[:, cab].reshape(T, ABS, C)  # the absolute sums
    wr = np.tile(wt.T, (ABS, 1))  # (3C, T): each checked row's weight
    wp = wr.take(tid_all, axis=1)
    tail_w = tail_all * wp
    floor = np.maximum(eps64 * vals_all[cab] * wp, atol)
    own = (sums * wt[:, None, :]).reshape(T, ABS * C).T  # (3C, T)
    if (tail_w <= np.maximum(rtol * own.take(tid_all, axis=1), floor)).all():
        return TaskIntegrals(task_sums, C, ride_, jac, tid_all.size, 0)
    # Cells' scales from the first evaluation: per cell, component and quantity.
    cell_abs = scatter_cells(tasks, sums, sums, n_cells, G)  # (cells + 1, G, 3)
    absL, absR = cell_abs[:, :, 0], cell_abs[:, :, 1]
    use_r = absR < absL
    wg = comp.weight
    mass_scale = np.minimum(absL, absR) * wg  # (cells + 1, G)
    dens_scale = cell_abs[:, :, 2] * wg
    if shared:  # the cell's scale: over all its components
        mass_scale = mass_scale.sum(axis=1, keepdims=True)
        dens_scale = dens_scale.sum(axis=1, keepdims=True)
    mass_scale[n_cells] = dens_scale[n_cells] = np.inf
    # Per cell and checked quantity (L mass, R mass, density) and component: its scale if
    # the cell uses that variant (inf otherwise); a task takes the smaller of its two cells'.
    cell_tol = np.empty((n_cells + 1, G, 3))
    cell_tol[:, :, 0] = np.where(use_r, np.inf, mass_scale)
    cell_tol[:, :, 1] = np.where(use_r, mass_scale, np.inf)
    cell_tol[:, :, 2] = dens_scale
    pl, mi = tasks.plus[:, None], tasks.minus[:, None]
    tol = np.minimum(cell_tol[pl, tasks.comp], cell_tol[mi, tasks.comp])  # (T, C, 3)
    task_tol = np.maximum(atol, rtol * tol.transpose(2, 1, 0).reshape(ABS * C, T))  # (3C, T)
    budget = max(_MAX_REFINED, 4 * tid.size)
    acc: list[tuple[IntArray, Array]] = []
    unconverged = 0
    for depth in range(_MAX_DEPTH + 1):
        refine: list[PanelEval] = []
        for k, tg, ag, bg, vals, tail in evals:
            if depth == 0 and len(evals) == 1:  # the weighted tails and floors from above
                tw, ew = tail_w, floor
            else:
                w_ = wr.take(tg, axis=1)
                tw = tail * w_
                ew = np.maximum(eps64 * vals[cab] * w_, atol)
            done = (tw <= np.maximum(task_tol.take(tg, axis=1), ew)).all(axis=0)
            if done.all():
                acc.append((tg, vals))
                continue
            bad = ~done
            acc.append((tg[done], vals[:, done]))
            refine.append(PanelEval(k, tg[bad], ag[bad], bg[bad], vals[:, bad], tail[:, bad]))
        if not refine:
            break
        if depth == _MAX_DEPTH or sum(2 * r.tid.size for r in refine) > budget:
            # Limits reached: keep these panels' values as they are, and say so.
            unconverged = sum(r.tid.size for r in refine)
            acc += [(r.tid, r.vals) for r in refine]
            break
        # Every refined panel is halved, and the halves get GL_NODES nodes whatever rule the
        # panel had: one evaluation a round.
        ra = np.concatenate([r.a for r in refine])
        rb = np.concatenate([r.b for r in refine])
        rt = np.concatenate([r.tid for r in refine])
        mid = 0.5 * (ra + rb)
        tg2 = np.concatenate((rt, rt))
        evals = [evaluate(GL_NODES, tg2, np.concatenate((ra, mid)), np.concatenate((mid, rb)))]
    tid_acc = np.concatenate([x[0] for x in acc])
    vals_acc = np.concatenate([x[1] for x in acc], axis=1)
    return TaskIntegrals(
        _sum_by_piece(tid_acc, vals_acc, T), C, ride_, jac, tid_acc.size, unconverged
    )


def _with_ride(comp: Components, ride: Components) -> Components:
    """``comp``'s components followed by ``ride``'s, for one evaluation of both (the weights
    and lines of the riding-along ones are not used from here)."""
    return Components(*(np.concatenate((x, y)) for x, y in zip(comp, ride, strict=True)))


def _rows(C: int, ride: bool, jac: bool) -> int:
    """Rows of a task's values (:class:`TaskIntegrals`) with ``C`` components a task."""
    return (GREEN_ROWS + (_RIDE if ride else 0)) * C + (JAC if jac else 0)


def scatter_cells(tasks: Tasks, on_plus: Array, on_minus: Array, n_cells: int, G: int) -> Array:
    """Per cell (and "no cell", index ``n_cells``) and component, the sum of its tasks'
    ``on_plus`` ``(T, R, C)`` (R quantities for each of the task's C components) where it is
    the ``plus`` cell and of ``on_minus`` where it is the ``minus`` one: ``(n_cells + 1, G, R)``."""
    T, R, C = on_plus.shape
    cells = np.concatenate((tasks.plus, tasks.minus))[:, None] * G
    cell = (cells + np.concatenate((tasks.comp, tasks.comp))).ravel()  # (2 T C,)
    flat = (cell[:, None] * R + np.arange(R)).ravel()
    vals = np.concatenate((on_plus, on_minus)).transpose(0, 2, 1).ravel()
    out = np.bincount(flat, weights=vals, minlength=(n_cells + 1) * G * R)
    return out.reshape(n_cells + 1, G, R)


def _smooth_panels(
    pieces: Pieces, tp: IntArray, lines: Array, tid: IntArray, a: Array, b: Array
) -> NDArray[np.bool_]:
    """Panels over which every break-line coordinate ``e . q`` of their task changes by at
    most ``_SMOOTH_WIDTHS`` of its width (the chord's change widened by the sagitta) and an
    arc turns by at most ``_SMOOTH_ANGLE``."""
    pid = tp[tid]
    fr = pieces.frame.take(pid, axis=0)
    kap = fr[:, 6]
    ang = kap * (b - a)
    t, n, q0 = fr[:, 2:4], fr[:, 4:6], fr[:, 0:2]
    ends = []
    for s in (a, b):
        ks = kap * s
        sk, hk = np.sin(ks), 0.5 * ks
        sh = np.sin(hk)
        nz = ks != 0.0
        A = s * np.divide(sk, ks, out=np.ones_like(ks), where=nz)
        B = s * sh * np.divide(sh, hk, out=np.ones_like(ks), where=nz)
        ends.append(q0 + A[:, None] * t + B[:, None] * n)
    ln = lines.take(tid, axis=0)  # (m, F, 4)
    de = ends[1] - ends[0]
    chord = np.abs(de[:, 0, None] * ln[..., 0] + de[:, 1, None] * ln[..., 1])
    R = np.divide(1.0, kap, out=np.zeros_like(kap), where=kap > 0)
    sag = 2.0 * R * np.sin(0.25 * np.minimum(ang, np.pi)) ** 2
    change = chord + 2.0 * sag[:, None]
    return (ang <= _SMOOTH_ANGLE) & (change <= _SMOOTH_WIDTHS * ln[..., 3]).all(axis=1)


def _sum_by_piece(pid: IntArray, values: Array, P: int) -> Array:
    """``out[p] = values[:, pid == p].sum(axis=1)``: ``(P, C)`` (C-contiguous) from
    ``values (C, m)``, accumulated in panel order (as ``np.add.at`` would)."""
    C = values.shape[0]
    flat = pid[:, None] * C + np.arange(C)
    return np.bincount(flat.ravel(), weights=values.T.ravel(), minlength=P * C).reshape(P, C)


def _rule(k: int) -> tuple[Array, Array, Array]:
    """Gauss-Legendre nodes and weights on [-1, 1], and the rows ``j = k-1, k-2`` of
    ``(2j+1)/2 P_j(x_m)`` (so that ``sum_m row_m w_m f_m`` is the ``j``-th Legendre
    coefficient of the interpolant of ``f`` at the nodes)."""
    x, w = np.polynomial.legendre.leggauss(k)
    rows = []
    for j in (k - 1, k - 2):
        c = np.zeros(j + 1)
        c[j] = 1.0
        rows.append(0.5 * (2 * j + 1) * np.polynomial.legendre.legval(x, c))
    return x, w, np.array(rows)


_RULES = {k: _rule(k) for k in (GL_NODES, GL_NODES // 2)}


def _panel_values(
    pieces: Pieces,
    tasks: Tasks,
    comp: Components,
    ride: Components | None,
    origin: Array | None,
    domain: Domain,
    tid: IntArray,
    a: Array,
    b: Array,
    k: int = GL_NODES,
) -> tuple[Array, Array]:
    """``k``-node Gauss-Legendre values of panels ``(task, a, b)``: ``(rows, m)`` (the rows
    of :class:`TaskIntegrals`), and the error estimates ``(ABS, m)`` of the checked
    quantities (L and R masses, density).

    The nodes are laid out node-major, ``(k, m)``, so that the sums over each panel's nodes
    run over whole contiguous rows (:func:`_node_sum`); the panels go in chunks of
    ``_CHUNK_NODES`` nodes, so that each of the evaluation's many temporary arrays stays in
    the processor's cache (2-2.5x faster than one pass over every panel at 200 robots)."""
    C = tasks.comp.shape[1]
    nrow = _rows(C, ride is not None, origin is not None)
    m = tid.size
    chunk = max(1, _CHUNK_NODES // (k * C))
    if m <= chunk:
        return _panel_chunk(pieces, tasks, comp, ride, origin, domain, tid, a, b, k, nrow)
    vals = np.empty((nrow, m))
    tail = np.empty((ABS * C, m))
    for s in range(0, m, chunk):
        sl = slice(s, s + chunk)
        vals[:, sl], tail[:, sl] = _panel_chunk(
            pieces, tasks, comp, ride, origin, domain, tid[sl], a[sl], b[sl], k, nrow
        )
    return vals, tail


#: Node evaluations (nodes times components) per chunk (:func:`_panel_values`): 8192
#: float64, 64 kB per array.
_CHUNK_NODES = 8192


def _panel_chunk(
    pieces: Pieces,
    tasks: Tasks,
    comp: Components,
    ride: Components | None,
    origin: Array | None,
    domain: Domain,
    tid: IntArray,
    a: Array,
    b: Array,
    k: int,
    nrow: int,
) -> tuple[Array, Array]:
    """:func:`_panel_values` on one chunk of panels.  With ``ride``, ``comp`` holds the
    current components followed by their riding-along partners (:func:`_with_ride`), so one
    evaluation serves both."""
    xg, wgl, tail_rows = _RULES[k]
    m = tid.size
    pid = tasks.piece.take(tid)
    g = tasks.comp[0] if tasks.same else tasks.comp.take(tid, axis=0).T  # (C,) or (C, m)
    C = g.shape[0]
    C2 = C if ride is None else 2 * C
    if ride is not None:
        g = np.concatenate((g, g + ride.size))
    half = 0.5 * (b - a)
    s = 0.5 * (a + b) + half * xg[:, None]  # (k, m)
    # q(s) = q0 + A t + B n with A = s sinc(ks), B = s sin(ks/2) sinc(ks/2) (k s = kappa s),
    # and the tangent's y-component cos(ks) t_y + sin(ks) n_y; one sine serves both.
    fr = pieces.frame.take(pid, axis=0).T.copy()  # (7, m), rows contiguous
    ks = fr[6] * s
    sk = np.sin(ks)
    hk = 0.5 * ks
    sh = np.sin(hk)
    nz = ks != 0.0
    A = np.divide(sk, ks, out=np.ones((k, m)), where=nz)
    A *= s
    B = np.divide(sh, hk, out=np.ones((k, m)), where=nz)
    B *= sh
    B *= s
    qx = fr[0] + A * fr[2] + B * fr[4]
    qy = fr[1] + A * fr[3] + B * fr[5]
    ty = (1.0 - 2.0 * sh * sh) * fr[3] + sk * fr[5]  # cos = 1 - 2 sin^2
    w = half * wgl[:, None]  # (k, m)
    # Every node value to be summed, in one array: the Green's-theorem values of all
    # components, the checked absolute values, the riding-along components' absolute
    # values, the Jacobian's moments (then summed over the nodes at once, and reordered).
    nv = GREEN * C2 + ABS * C + (2 * C if ride is not None else 0)
    S = np.empty((nv + (JAC if origin is not None else 0), k, m))
    V = S[: GREEN * C2].reshape(GREEN, C2, k, m)
    _, f = green_values(qx, qy, comp, g, domain, weight=w * ty, out=V)
    chk = np.empty((ABS, C, k, m))
    chk[0] = V[0, :C]
    chk[1] = V[4, :C]
    np.multiply(f[:C], w * tasks.density[tid], out=chk[2])
    chk = chk.reshape(ABS * C, k, m)
    row = GREEN * C2
    np.abs(chk, out=S[row : row + ABS * C])
    coef = np.abs(tail_rows @ chk)  # (3C, 2, m); includes w_m and the half length
    tail = 2.0 * (coef[:, 0] + coef[:, 1])
    if ride is not None:
        row += ABS * C
        np.abs(V[0, C:], out=S[row : row + C])
        np.abs(V[4, C:], out=S[row + C : row + 2 * C])
    if origin is not None:
        # w_g f ds summed over the task's components, on the density tasks (0 elsewhere)
        mom = S[nv:]
        fw = mom[0]
        wg = comp.weight[g[:C]]
        spec = "ckm,c->km" if tasks.same else "ckm,cm->km"
        np.einsum(spec, chk[2 * C :].reshape(C, k, m), wg, out=fw)
        o = origin.take(pid, axis=0)
        dx = qx - o[:, 0]
        dy = qy - o[:, 1]
        np.multiply(fw, dx, out=mom[1])
        np.multiply(fw, dy, out=mom[2])
        np.multiply(mom[1], dx, out=mom[3])
        np.multiply(mom[1], dy, out=mom[4])
        np.multiply(mom[2], dy, out=mom[5])
    vals = _node_sum(S).take(_row_order(C, ride is not None, origin is not None), axis=0)
    return vals, tail


@lru_cache(maxsize=64)
def _row_order(C: int, ride: bool, jac: bool) -> IntArray:
    """Rows of :func:`_panel_chunk`'s node sums in the order of :class:`TaskIntegrals`."""
    C2 = 2 * C if ride else C
    j, c = np.divmod(np.arange(GREEN * C), C)
    order = [j * C2 + c]  # the current components' Green's-theorem values
    base = GREEN * C2
    order.append(base + np.arange(ABS * C))  # their absolute sums
    if ride:
        order.append(j * C2 + C + c)  # the riding-along components'
        order.append(base + ABS * C + np.arange(2 * C))
    if jac:
        order.append(base + (ABS + (2 if ride else 0)) * C + np.arange(JAC))
    out = np.concatenate(order)
    out.flags.writeable = False
    return out


def _node_sum(v: Array) -> Array:
    """``v (C, k, m)`` summed over its nodes (axis 1) in the order of numpy's pairwise sum
    along a contiguous axis (for ``k`` = 8 and 16: ``((v0 + v1) + (v2 + v3)) + ((v4 + v5) +
    (v6 + v7))`` with ``v_j + v_{j+8}`` first), so the result is the same as summing the
    panel-major layout, but over whole rows."""
    if v.shape[1] == 16:
        v = v[:, :8] + v[:, 8:]
    elif v.shape[1] != 8:
        return np.ascontiguousarray(v.transpose(0, 2, 1)).sum(axis=2)
    v = v[:, 0::2] + v[:, 1::2]
    v = v[:, 0::2] + v[:, 1::2]
    return v[:, 0] + v[:, 1]
