"""Geometry of multiplicatively weighted Voronoi boundaries (Lemma 2, eq. (30)).

The boundary between robots ``i`` and ``j`` with weights ``w_i <= w_j`` is the
Apollonius circle (30), or the perpendicular bisector when ``w_i = w_j``.  We
represent both by one curve that is well conditioned for every weight ratio,
including ratios ``1 + 1e-12`` where the circle's centre and radius blow up:

* ``q0`` -- the point dividing ``p_i p_j`` in the ratio ``w_i : w_j`` (always on
  the curve),
* ``n`` -- the unit vector from ``p_j`` to ``p_i`` (the normal at ``q0``, pointing
  into the lighter robot's cell),
* ``t`` -- ``n`` rotated by +90 degrees (the tangent at ``q0``),
* ``kappa = (w_j^2 - w_i^2) / (w_i w_j |p_i - p_j|) >= 0`` -- the curvature.

Points are parametrised by the signed arc length ``s`` from ``q0``::

    q(s) = q0 + t sin(kappa s)/kappa + n (1 - cos(kappa s))/kappa

which is the circle of centre ``q0 + n/kappa`` and radius ``1/kappa``, and the
line ``q0 + t s`` when ``kappa = 0``.  The lighter robot's cell is the side where
``phi(q) = kappa |q - q0|^2 / 2 - n . (q - q0) < 0`` (inside the circle).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PairCurve:
    """The boundary curve between robots ``inner`` (lighter or equal) and ``outer``."""

    inner: int
    outer: int
    q0: Array
    n: Array
    t: Array
    kappa: float

    @property
    def is_line(self) -> bool:
        return self.kappa == 0.0

    @property
    def period(self) -> float:
        """Arc length of the whole curve (``inf`` for a line)."""
        return np.inf if self.is_line else 2.0 * np.pi / self.kappa

    @property
    def center(self) -> Array:
        return self.q0 + self.n / self.kappa

    @property
    def radius(self) -> float:
        return 1.0 / self.kappa

    def points(self, s: NDArray[np.float64]) -> Array:
        """Points ``q(s)``, shape ``s.shape + (2,)``."""
        s = np.asarray(s, dtype=np.float64)
        ks = self.kappa * s
        along = s * np.sinc(ks / np.pi)  # sin(ks)/kappa
        across = s * np.sin(0.5 * ks) * np.sinc(ks / (2.0 * np.pi))  # (1-cos ks)/kappa
        return self.q0 + along[..., None] * self.t + across[..., None] * self.n

    def tangents(self, s: NDArray[np.float64]) -> Array:
        """Unit tangents ``dq/ds``, shape ``s.shape + (2,)``."""
        ks = self.kappa * np.asarray(s, dtype=np.float64)
        return np.cos(ks)[..., None] * self.t + np.sin(ks)[..., None] * self.n

    def arclength_of(self, q: Array) -> Array:
        """Arc-length parameter of points ``q`` (assumed on the curve), in ``[-period/2, period/2)``."""
        u = np.asarray(q, dtype=np.float64) - self.q0
        tu = u @ self.t
        if self.is_line:
            return tu
        nu = u @ self.n
        return np.arctan2(self.kappa * tu, 1.0 - self.kappa * nu) / self.kappa

    def phi(self, q: Array) -> Array:
        """Signed implicit function; negative in the inner robot's cell."""
        u = np.asarray(q, dtype=np.float64) - self.q0
        return 0.5 * self.kappa * np.einsum("...k,...k->...", u, u) - u @ self.n

    def cross_axis(self, axis: int, value: float) -> Array:
        """Arc-length parameters where the curve meets the line ``q[axis] = value`` (0, 1 or 2 of them)."""
        # Write q = q0 + u with u[axis] = d; solve (kappa/2)|u|^2 - n.u = 0 for the other coordinate y.
        other = 1 - axis
        d = value - self.q0[axis]
        a = 0.5 * self.kappa
        b = -self.n[other]
        c = 0.5 * self.kappa * d * d - self.n[axis] * d
        ys = _quadratic_roots(a, b, c)
        if ys.size == 0:
            return ys
        u = np.empty((ys.size, 2))
        u[:, axis] = d
        u[:, other] = ys
        return self.arclength_of(self.q0 + u)


def _quadratic_roots(a: float, b: float, c: float) -> Array:
    """Real roots of ``a y^2 + b y + c = 0``, stable for ``a -> 0`` (then the linear root)."""
    if a == 0.0:
        return np.array([]) if b == 0.0 else np.array([-c / b])
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return np.array([])
    sq = np.sqrt(disc)
    qq = -0.5 * (b + (sq if b >= 0.0 else -sq))
    roots = []
    if qq != 0.0:
        roots.append(c / qq)
    roots.append(qq / a)
    return np.array(roots)


def pair_curve(p_i: Array, p_j: Array, w_i: float, w_j: float, i: int = 0, j: int = 1) -> PairCurve:
    """Boundary between robots ``i`` and ``j`` at ``p_i``, ``p_j`` with weights ``w_i``, ``w_j``.

    The returned curve's ``inner`` robot is the lighter one (``i`` on a tie).
    Raises ``ValueError`` if the two robots stand at the same point.
    """
    p_i = np.asarray(p_i, dtype=np.float64)
    p_j = np.asarray(p_j, dtype=np.float64)
    if w_j < w_i:
        p_i, p_j, w_i, w_j, i, j = p_j, p_i, w_j, w_i, j, i
    d = p_i - p_j
    dist = float(np.hypot(d[0], d[1]))
    if dist == 0.0:
        raise ValueError(f"robots {i} and {j} are at the same point {p_i.tolist()}")
    n = d / dist
    t = np.array([-n[1], n[0]])
    q0 = (w_j * p_i + w_i * p_j) / (w_i + w_j)
    kappa = (w_j - w_i) * (w_j + w_i) / (w_i * w_j * dist)
    return PairCurve(inner=i, outer=j, q0=q0, n=n, t=t, kappa=float(kappa))


def box_intervals(
    curve: PairCurve, domain: tuple[float, float, float, float]
) -> list[tuple[float, float]]:
    """Arc-length intervals ``[s0, s1]`` of ``curve`` that lie inside the box ``domain``.

    Breakpoints are the exact curve-edge intersections; an interval is kept when
    its midpoint is inside the box.  For a circle, the parameter window is
    ``[-period/2, period/2)`` and an interval may wrap past ``period/2`` (then
    ``s1 > period/2``).
    """
    xmin, xmax, ymin, ymax = domain
    cuts = [curve.cross_axis(0, xmin), curve.cross_axis(0, xmax)]
    cuts += [curve.cross_axis(1, ymin), curve.cross_axis(1, ymax)]
    s = np.concatenate(cuts)
    if curve.is_line:
        # A line inside the box crosses its edges at least twice.
        edges = np.sort(s)
    else:
        half = 0.5 * curve.period
        s = np.sort(np.mod(s + half, curve.period) - half)
        if s.size == 0:
            mid = curve.points(np.array([0.0]))[0]
            inside = xmin <= mid[0] <= xmax and ymin <= mid[1] <= ymax
            return [(-half, half)] if inside else []
        edges = np.concatenate((s, [s[0] + curve.period]))
    out: list[tuple[float, float]] = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if b - a <= 0.0 or not np.isfinite(a) or not np.isfinite(b):
            continue
        m = curve.points(np.array([0.5 * (a + b)]))[0]
        if xmin <= m[0] <= xmax and ymin <= m[1] <= ymax:
            out.append((float(a), float(b)))
    return _merge_touching(out, curve)


def _merge_touching(
    intervals: list[tuple[float, float]], curve: PairCurve
) -> list[tuple[float, float]]:
    """Merge intervals that share an endpoint (a curve touching a corner or an edge)."""
    if not intervals:
        return intervals
    merged = [intervals[0]]
    for a, b in intervals[1:]:
        if abs(a - merged[-1][1]) <= 1e-12 * max(1.0, abs(a)):
            merged[-1] = (merged[-1][0], b)
        else:
            merged.append((a, b))
    if not curve.is_line and len(merged) > 1:
        first, last = merged[0], merged[-1]
        if abs(last[1] - (first[0] + curve.period)) <= 1e-12 * curve.period:
            merged = [(last[0], first[1] + curve.period)] + merged[1:-1]
    return merged


# --- Vectorised counterparts (used by the exact cell geometry, controllers/cells.py) -----------


def pair_curve_arrays(
    p: Array, w: Array, first: NDArray[np.int64], second: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64], Array, Array, Array, Array]:
    """:func:`pair_curve` for many pairs at once.

    Returns ``inner, outer, q0 (P,2), n (P,2), t (P,2), kappa (P,)`` with the same
    conventions (``inner`` is the lighter robot, ``first`` on a tie).  The caller
    guarantees distinct positions.
    """
    inner, outer, frame = pair_frames(p, w, first, second)
    return inner, outer, frame[:, 0:2], frame[:, 4:6], frame[:, 2:4], frame[:, 6]


def pair_frames(
    p: Array, w: Array, first: NDArray[np.int64], second: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64], Array]:
    """:func:`pair_curve_arrays` with the curves packed into one array: ``inner, outer,
    frame (P, 7)`` with ``frame[:, 0:2] = q0``, ``frame[:, 2:4] = t``, ``frame[:, 4:6] = n``
    and ``frame[:, 6] = kappa``."""
    swap = w[second] < w[first]
    inner = np.where(swap, second, first)
    outer = np.where(swap, first, second)
    p_in, p_out = p.take(inner, axis=0), p.take(outer, axis=0)
    w_in, w_out = w[inner], w[outer]
    d = p_in - p_out
    dist = np.hypot(d[:, 0], d[:, 1])
    frame = np.empty((inner.size, 7))
    n = np.divide(d, dist[:, None], out=frame[:, 4:6])
    frame[:, 2] = -n[:, 1]
    frame[:, 3] = n[:, 0]
    np.divide(
        w_out[:, None] * p_in + w_in[:, None] * p_out, (w_in + w_out)[:, None], out=frame[:, 0:2]
    )
    frame[:, 6] = (w_out - w_in) * (w_out + w_in) / (w_in * w_out * dist)
    return inner, outer, frame


def curve_offsets(kappa: Array, s: Array) -> tuple[Array, Array]:
    """``A = sin(kappa s)/kappa`` and ``B = (1 - cos(kappa s))/kappa`` (``s`` and ``0`` for a line).

    ``q(s) = q0 + A t + B n``; both are evaluated without cancellation for small ``kappa s``.
    """
    curved = kappa > 0.0
    safe = np.where(curved, kappa, 1.0)
    ks = kappa * s
    A = np.where(curved, np.sin(ks) / safe, s)
    half = np.sin(0.5 * ks)
    B = np.where(curved, 2.0 * half * half / safe, 0.0)
    return A, B


def crossing_parameters(kappa: Array, A2: Array | float, Ba: Array, Bb: Array, C: Array) -> Array:
    """Arc-length parameters where a curve meets the zero set of ``F(u) = A2 |u|^2 + Ba a + Bb b + C``.

    ``u = q - q0 = a t + b n`` is the offset in the curve's frame.  On the curve,
    with ``T = tan(kappa s / 2)`` and ``tau = 2 T / kappa`` (``tau = s`` for a line),
    ``a = tau/(1+T^2)``, ``b = (kappa tau^2/2)/(1+T^2)`` and ``|u|^2 = tau^2/(1+T^2)``,
    so ``(1+T^2) F = (A2 + Bb kappa/2 + C kappa^2/4) tau^2 + Ba tau + C``: one quadratic,
    well conditioned for every curvature including 0 and 1e-13.  Returns ``(..., 2)``
    parameters in ``(-pi/kappa, pi/kappa]`` (NaN where there is no root).
    """
    qa = A2 + 0.5 * Bb * kappa + 0.25 * C * kappa * kappa
    qb = Ba
    qc = C
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        disc = qb * qb - 4.0 * qa * qc
        sq = np.sqrt(disc)  # NaN where there is no real root
        qq = -0.5 * (qb + np.copysign(sq, qb))
        tau = np.empty(qq.shape + (2,))
        np.divide(qq, qa, out=tau[..., 0])
        np.divide(qc, qq, out=tau[..., 1])
        k = kappa[..., None]
        x = 0.5 * k * tau
        # (Where k = 0, x is 0 -- then s = tau -- or NaN, and s is NaN either way.)
        s = np.where(x == 0.0, tau, 2.0 * np.arctan(x) / k)
    # A line has no point at infinity; a double root is reported twice (a tangency).
    s[~np.isfinite(s)] = np.nan
    return s
