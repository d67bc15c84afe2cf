"""Exact multiplicatively weighted Voronoi cells in the arena (eqs. (16), (30), Lemma 2).

The cell of robot ``i`` is ``S_i = {q in D : |q - p_i|/w_i <= |q - p_j|/w_j for all j}``
(16).  Its boundary consists of

* arcs of Apollonius circles (30) -- or straight bisector segments when two
  weights are equal -- shared with a neighbouring cell, and
* pieces of the arena's four edges.

:func:`cell_geometry` computes these pieces exactly: every pair curve (a
:mod:`controllers.apollonius` curve, well conditioned for every weight ratio,
including ``1 + 1e-12``) is cut at its exact intersections with the arena's
edge lines and with the tie curves of the other candidate robots (one
quadratic per cut, :func:`controllers.apollonius.crossing_parameters`); each
sub-arc between consecutive cuts belongs wholly to the shared boundary or not
at all, decided by a test at its midpoint.  The edges are split at the exact
points where shared boundaries meet them, and each edge segment belongs to
the robot weighted-nearest to its midpoint.  Nothing is sampled.

Cells may be empty (a robot outside the arena, or squeezed out of it),
non-convex or disconnected (a heavy robot's cell wraps around a light one's
disk); none of that needs special handling, the pieces simply come out that
way.  Robots may stand on an edge or outside the arena.  Two robots at the
same point raise ``ValueError``.

Candidate pruning (why it never misses a pair)
----------------------------------------------
Write ``psi_k(q) = |q - p_k|^2 / w_k^2`` and ``Psi(q) = min_k psi_k(q)``.
Cover the arena with closed rectangular blocks ``B``.  For every block let

    U_B = min_k  maxdist(p_k, B)^2 / w_k^2,

the smallest over robots of the weighted squared distance to the block's
farthest corner, and let the block's members be

    M_B = {i : mindist(p_i, B)^2 / w_i^2 <= U_B}.

*Lemma.*  If ``q`` is in ``B`` and in ``S_i`` then ``i`` is in ``M_B``.
*Proof.*  ``q in S_i`` means ``psi_i(q) = Psi(q)``; ``Psi(q) <= psi_k(q) <=
maxdist(p_k, B)^2/w_k^2`` for every ``k``, so ``Psi(q) <= U_B``; and
``mindist(p_i, B) <= |q - p_i|``.  Hence ``mindist(p_i,B)^2/w_i^2 <= psi_i(q) <=
U_B``.  QED.

*Refinement.*  A child block ``B' in B`` has ``M_B' in M_B``: ``U_B' <= U_B`` (the
robot attaining ``U_B`` is itself a member of ``B``, and is nearer to every point of
``B'``) and ``mindist(p_i, B') >= mindist(p_i, B)``.  So the blocks are built as a coarse
grid (members looked for among all robots) refined 2x2 three times, each child's
members looked for only among its parent's -- and a child's ``U`` may be computed over
the parent's members only, since any subset of robots gives an upper bound on ``Psi``.

Candidate pairs are the pairs that are members of a common (finest) block.  *Every
neighbour pair is a candidate*: a point ``q`` of the shared boundary of ``S_i`` and
``S_j`` lies in some block ``B``, and by the lemma ``i, j in M_B``.  The robots ``k`` whose
tie curves cut the curve of a candidate pair ``(i, j)`` are those sharing a block with
both.  That suffices: the shared boundary of ``i`` and ``j`` changes status only at points
where a third robot ``k`` ties, ``psi_k = psi_i = psi_j = Psi``; that point is in ``S_i,
S_j, S_k`` and in some block, so all three are members of it.  The midpoint test is exact
with the block lists: a point ``m`` of the pair's curve, in block ``B``, is on the shared
boundary iff ``i, j in M_B`` and no member ``k`` of ``B`` has ``psi_k(m) < psi_i(m)`` (the
owner of ``m`` is a member of ``B`` by the lemma; conversely both conditions are
necessary).  Edge segments are owned by the weighted-nearest member of their midpoint's
block, again exact by the lemma.  Comparisons use a relative slack of ``1e-9``, so
rounding can only add candidates.

Each block's members are the robots near it, so for robots spread over the arena the
member lists have bounded length and the candidate pairs, their cut lists and the
midpoint tests grow linearly with ``N`` (about 1.7 candidate pairs per true neighbour pair
at ``N = 200``); the only quadratic parts are ``N x N`` boolean tables, well under a
millisecond at ``N = 200``.

Warm start
----------
In closed loop the robots move a few millimetres a step, and the block members change little.
With slack ``Delta``, the members ``Pi_B = {i : max(mindist(p0_i, B) - Delta, 0)^2 / w_i^2 <=
min_k (maxdist(p0_k, B) + Delta)^2 / w_k^2}`` contain the members ``M_B(p)`` of *every*
placement ``p`` with ``|p_k - p0_k| <= Delta`` for all ``k``.  The distance from a point to B is
1-Lipschitz in the point, so ``mindist(p_i, B) >= mindist(p0_i, B) - Delta`` and
``maxdist(p_k, B) <= maxdist(p0_k, B) + Delta``; then a member of ``M_B(p)`` satisfies the
inequality of ``Pi_B``.  The hierarchy refines these pools exactly as it refines members.
:func:`geometry_of_valid` with ``warm`` keeps the pools (:class:`Candidates`, built at
``p0`` with ``Delta = WARM_SLACK`` of the finest blocks' shorter side) and, while every robot
is within ``Delta`` of ``p0`` (same team, weights and arena: :meth:`Candidates.covers`),
filters each step's exact members from them with one level of :func:`_members` instead of
four.  Those are the lists a fresh construction finds (the robot attaining ``U_B`` is a
member, so it is in the pool), so the cells are the same.  When a robot has moved farther,
the pools are built anew.  The candidate pairs are reused when the member lists did not
change.

Run-time check and fallback
---------------------------
In this formulation each shared piece enters two cells with opposite signs,
so the cells' areas (Green's theorem with ``g = 1``, ``A_i = oint (x - xmin) dy``)
add up to the arena's area by construction; :attr:`CellGeometry.area_error`
reports it anyway.  What detects a missed or mis-cut piece is that a cell's
contour is then no longer closed: :attr:`CellGeometry.contour_gaps` sums, per cell, the
changes of ``x``, ``y`` and ``(x - xmin)(y - ymin)`` over its pieces from their end
points (all three vanish for a closed contour; the last is the difference between
``A_i`` and the area computed the other way, ``A'_i = -oint (y - ymin) dx``, which is
:attr:`CellGeometry.closure_error`), and we require every robot strictly inside the
arena to own at least one piece (its cell contains a disk around it) and every edge
segment to have an owner.  When any check fails on pruned candidates the cells are
recomputed from all pairs (``fell_back``; that costs ``O(N^3)``: ~2 s at ``N = 100``,
~40 s at ``N = 200``, and has never been needed outside tests that break the pruning on
purpose).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from itertools import combinations
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from controllers.apollonius import crossing_parameters, curve_offsets, pair_frames

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]
Domain = tuple[float, float, float, float]

#: Below this many robots, all pairs are candidates (pruning would cost more than it saves).
PRUNE_MIN_ROBOTS = 12
#: Relative slack of the pruning comparisons (only ever adds candidates).
_PRUNE_SLACK = 1e-9
#: Relative tolerance of the midpoint ownership test.
_TIE_RTOL = 1e-12
#: Pairs are processed in chunks of about this many cut parameters.
_CHUNK = 1 << 18
#: Closure tolerance, relative to the arena's area.
CLOSURE_RTOL = 1e-9
_XYZ = np.arange(3)
#: Edge names, in counter-clockwise order; edge ``e`` runs from corner ``e`` to corner ``e+1``.
EDGE_NAMES = ("bottom", "right", "top", "left")

_GL8 = np.polynomial.legendre.leggauss(8)


def validate_inputs(
    positions: ArrayLike, weights: ArrayLike, domain: ArrayLike
) -> tuple[Array, Array, Domain]:
    """Check and convert the common inputs; raise ``ValueError`` naming the bad field."""
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 1:
        raise ValueError(f"positions must have shape (N,2) with N >= 1, got {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError(f"positions must be finite, got {p.tolist()}")
    w = np.asarray(weights, dtype=np.float64).ravel()
    if w.shape != (p.shape[0],):
        raise ValueError(f"weights must have shape ({p.shape[0]},), got {w.shape}")
    if not (np.isfinite(w).all() and (w > 0).all()):
        raise ValueError(f"weights must be positive and finite, got {w.tolist()}")
    if isinstance(domain, tuple) and len(domain) == 4:
        d = tuple(map(float, domain))
    else:
        d = tuple(float(v) for v in np.asarray(domain, dtype=np.float64).ravel())
    if len(d) != 4 or not (d[0] < d[1] and d[2] < d[3]) or not np.isfinite(d).all():
        raise ValueError(
            f"domain must be (xmin, xmax, ymin, ymax) with xmin<xmax, ymin<ymax, got {d}"
        )
    if p.shape[0] > 1:
        _check_separation(p, d)
    return p, w, d  # type: ignore[return-value]


#: Robots closer than ``MIN_SEPARATION_RTOL`` times their coordinates' magnitude
#: (``max(|x|, |y|)`` over the two robots and the arena's corners) are rejected.  Above it
#: the cells are exact to rounding: every tie between robots is evaluated without
#: cancellation (``psi_gap``, ``_tie_coefficients``); the tests hold the masses to 1e-9 of
#: the arena's mass just above the bound (and they stayed there down to separations of one
#: ulp when tried without it).  The bound is there because of
#: what the cells are used for: ``dc_dp`` grows like ``1 / separation`` (moving one of two
#: close robots turns their bisector), to ~1e12 at the bound, and below ~1e-15 the two
#: positions differ only in their last bits, so their shared boundary (through a midpoint
#: rounded to one ulp) is no longer resolved at all.
MIN_SEPARATION_RTOL = 1e-12
_DENSE_SEPARATION_MAX = 32


def _check_separation(p: Array, d: Domain) -> None:
    """Raise ``ValueError`` naming the first pair of robots closer than the minimum
    separation (``MIN_SEPARATION_RTOL``; the same point is the limit case)."""
    n = p.shape[0]
    dmag = max(abs(d[0]), abs(d[1]), abs(d[2]), abs(d[3]))
    # Screen with the largest bound (every pair's magnitude is at most the largest), then
    # test the few pairs it finds with their own.
    bound = MIN_SEPARATION_RTOL * max(float(np.abs(p).max()), dmag)
    if n <= _DENSE_SEPARATION_MAX:
        diff = p[:, None, :] - p[None, :, :]
        d2 = np.einsum("abi,abi->ab", diff, diff)
        # (Squares: a bound beyond 1e150 is infinite here; distances below 1e-154 square
        # to 0 and are found.)
        near = d2 <= (bound * bound if bound < 1e150 else np.inf)
        if np.count_nonzero(near) == n:
            return  # only the diagonal
        a_, b_ = np.nonzero(np.triu(near, 1))
        pairs = sorted(zip(a_.tolist(), b_.tolist(), strict=True))
    else:
        # Sort by x: a close pair is within the bound in x, so only the few robots within
        # it of each other need their distance.
        order = np.argsort(p[:, 0], kind="stable")
        xs = p[order, 0]
        reach = np.searchsorted(xs, xs + bound, side="right") - np.arange(n) - 1
        if not reach.any():
            return
        pairs = sorted(
            (min(order[s], order[t]), max(order[s], order[t]))
            for s in reach.nonzero()[0]
            for t in range(s + 1, s + 1 + int(reach[s]))
        )
    mag = np.maximum(np.abs(p).max(axis=1), dmag)  # each robot's coordinate magnitude
    for a, b in pairs:
        if float(np.hypot(*(p[a] - p[b]))) < MIN_SEPARATION_RTOL * max(mag[a], mag[b]):
            break
    else:
        return
    a, b = int(a), int(b)
    dab = float(np.hypot(*(p[a] - p[b])))
    if dab == 0.0:
        raise ValueError(f"robots {a} and {b} are at the same point {p[a].tolist()}")
    limit = MIN_SEPARATION_RTOL * max(mag[a], mag[b])
    raise ValueError(
        f"robots {a} and {b} are {dab:.3g} m apart, closer than the minimum separation "
        f"{limit:.3g} m (MIN_SEPARATION_RTOL = {MIN_SEPARATION_RTOL:g} times the coordinates' "
        f"magnitude {max(mag[a], mag[b]):.3g} m) that the cells support (dc_dp grows like "
        "1/distance, and two positions that close differ only in their last bits)"
    )


@dataclass(frozen=True)
class BoundaryPiece:
    """One piece of a cell's boundary, oriented counter-clockwise around the cell.

    Attributes:
        kind: ``"arc"`` (of an Apollonius circle) or ``"segment"`` (a bisector piece or
            an arena edge piece).
        start, end: ``(2,)`` end points in the cell's counter-clockwise order (equal for
            a full circle).
        neighbor: the robot on the other side, or ``-1`` on the arena's edge.
        edge: the arena edge (``"bottom"``, ``"right"``, ``"top"``, ``"left"``) or ``None``.
        center, radius: the circle of an arc (``None`` for segments).
        ccw: for an arc, whether going from ``start`` to ``end`` turns counter-clockwise
            around ``center`` (True for the lighter robot's side, which is inside the
            circle); ``None`` for segments.
        sweep: for an arc, the angle it subtends (radians, in ``(0, 2 pi]``); 0 for segments.
        length: arc length.
    """

    kind: str
    start: Array
    end: Array
    neighbor: int
    edge: str | None
    center: Array | None
    radius: float | None
    ccw: bool | None
    sweep: float
    length: float
    _q0: Array = field(repr=False, default_factory=lambda: np.zeros(2))
    _t: Array = field(repr=False, default_factory=lambda: np.zeros(2))
    _n: Array = field(repr=False, default_factory=lambda: np.zeros(2))
    _kappa: float = field(repr=False, default=0.0)
    _s: tuple[float, float] = field(repr=False, default=(0.0, 0.0))
    _reverse: bool = field(repr=False, default=False)

    def points(self, spacing: float = 0.004, min_points: int = 2) -> Array:
        """Points ``(K,2)`` along the piece from ``start`` to ``end`` (both included exactly)."""
        if not spacing > 0:
            raise ValueError(f"spacing must be positive, got {spacing!r}")
        s0, s1 = self._s
        k = max(min_points, int(np.ceil((s1 - s0) / spacing)) + 1)
        s = np.linspace(s0, s1, k)
        if self._reverse:
            s = s[::-1]
        A, B = curve_offsets(np.full(k, self._kappa), s)
        pts = self._q0 + A[:, None] * self._t + B[:, None] * self._n
        pts[0], pts[-1] = self.start, self.end
        return pts


@dataclass(frozen=True)
class CellGeometry:
    """The exact boundary pieces of every cell (see the module docstring).

    Shared pieces ("arcs"; straight when ``kappa == 0``) are stored once, as the
    parameter interval ``arc_s[k] = (s0, s1)`` of the pair curve ``q(s) = q0 + A(s) t
    + B(s) n`` of :mod:`controllers.apollonius`; increasing ``s`` runs counter-clockwise
    around the heavier (``arc_outer``) robot's cell and clockwise around the lighter
    (``arc_inner``) one's.  Edge pieces run counter-clockwise around their owner.

    Attributes:
        positions, weights, domain: the inputs.
        arc_inner, arc_outer: ``(A,)`` robots on the two sides of each shared piece.
        arc_q0, arc_t, arc_n: ``(A,2)`` the pair curve's frame; ``arc_kappa`` ``(A,)``
            its curvature; ``arc_s`` ``(A,2)`` the piece's parameter interval; ``arc_start``,
            ``arc_end`` ``(A,2)`` the points at ``s0`` and ``s1``.
        edge_owner: ``(E,)`` owner of each arena-edge piece; ``edge_side`` its edge
            (0 bottom, 1 right, 2 top, 3 left); ``edge_start``, ``edge_end`` ``(E,2)``.
        areas: ``(N,)`` cell areas by Green's theorem (``oint (x - xmin) dy``).
        closure_error: ``max_i |oint (x - xmin) dy - (-oint (y - ymin) dx)|`` (0 for
            closed contours, up to rounding).
        area_error: ``|sum_i areas_i - area(D)|``.
        pruned: whether the final pieces came from pruned candidates.
        fell_back: whether the pruned candidates failed the check and all pairs were used.
        candidate_pairs: number of candidate pairs examined.
        neighbors: pairs ``(i, j)``, ``i < j``, sharing a piece of positive length.
    """

    positions: Array
    weights: Array
    domain: Domain
    arc_inner: IntArray
    arc_outer: IntArray
    arc_q0: Array
    arc_t: Array
    arc_n: Array
    arc_kappa: Array
    arc_s: Array
    arc_start: Array
    arc_end: Array
    edge_owner: IntArray
    edge_side: IntArray
    edge_start: Array
    edge_end: Array
    pruned: bool
    fell_back: bool
    candidate_pairs: int
    neighbors: frozenset[tuple[int, int]]
    #: The candidates, when built for reuse (``warm``; :func:`geometry_of_valid`).
    candidates: Candidates | None = field(default=None, repr=False, compare=False)

    @property
    def n_robots(self) -> int:
        return int(self.positions.shape[0])

    @cached_property
    def _area_pair(self) -> tuple[Array, Array]:
        return _areas(self)

    @property
    def areas(self) -> Array:
        """``(N,)`` cell areas by Green's theorem, ``oint (x - xmin) dy``."""
        return self._area_pair[0]

    @property
    def closure_error(self) -> float:
        """``max_i |oint (x - xmin) dy + oint (y - ymin) dx|``: zero (to rounding) iff closed."""
        a, b = self._area_pair
        return float(np.max(np.abs(a - b), initial=0.0))

    @property
    def area_error(self) -> float:
        """``|sum_i areas_i - area(D)|``."""
        xmin, xmax, ymin, ymax = self.domain
        return float(abs(np.sum(self.areas) - (xmax - xmin) * (ymax - ymin)))

    @cached_property
    def contour_gaps(self) -> Array:
        """``(N,)`` per cell, how far its contour is from closing, from the pieces' end
        points alone: the largest of ``|oint du|``, ``|oint dv|`` and ``|oint d(u v)|`` with
        ``u = (x - xmin) / (xmax - xmin)``, ``v = (y - ymin) / (ymax - ymin)``.  All
        three vanish, up to rounding, for closed contours; a missing, extra or mis-cut
        piece leaves an end point unmatched.  (``oint d(u v)`` is :attr:`closure_error` over
        the arena's area, the integral of an exact differential: no quadrature needed.)"""
        xmin, xmax, ymin, ymax = self.domain
        n, na = self.n_robots, self.arc_inner.size
        # End points (start | end, piece, u/v) in arena units, u = (x - xmin) / (xmax - xmin)
        # and v = (y - ymin) / (ymax - ymin): shared pieces first, then edge pieces.
        m = na + self.edge_owner.size
        uv = np.concatenate((self.arc_start, self.edge_start, self.arc_end, self.edge_end))
        uv -= (xmin, ymin)
        uv *= (1.0 / (xmax - xmin), 1.0 / (ymax - ymin))
        uv = uv.reshape(2, m, 2)
        phi = np.empty((2, m, 3))
        phi[..., 0:2] = uv
        np.multiply(uv[..., 0], uv[..., 1], out=phi[..., 2])
        d = phi[1] - phi[0]  # (m, 3): the change of u, v and u v along each piece
        # Increasing s runs counter-clockwise around the outer robot's cell, clockwise
        # around the inner one's; edge pieces run counter-clockwise around their owner.
        cells = np.concatenate((self.arc_outer, self.edge_owner, self.arc_inner))
        vals = np.concatenate((d, -d[:na]))
        flat = (cells[:, None] * 3 + _XYZ).ravel()
        sums = np.bincount(flat, weights=vals.ravel(), minlength=3 * n).reshape(n, 3)
        return np.abs(sums).max(axis=1, initial=0.0)

    @property
    def arc_lengths(self) -> Array:
        return self.arc_s[:, 1] - self.arc_s[:, 0]

    def arc_points(self, k: int, s: ArrayLike) -> Array:
        """Points of shared piece ``k`` at parameters ``s`` (shape ``s.shape + (2,)``)."""
        s = np.asarray(s, dtype=np.float64)
        A, B = curve_offsets(np.full(s.shape, self.arc_kappa[k]), s)
        return self.arc_q0[k] + A[..., None] * self.arc_t[k] + B[..., None] * self.arc_n[k]

    def _arc_piece(self, k: int, for_inner: bool) -> BoundaryPiece:
        s0, s1 = (float(v) for v in self.arc_s[k])
        kap = float(self.arc_kappa[k])
        a, b = self.arc_points(k, np.array([s0, s1]))
        start, end = (b, a) if for_inner else (a, b)
        other = int(self.arc_outer[k] if for_inner else self.arc_inner[k])
        common = dict(
            start=start,
            end=end,
            neighbor=other,
            edge=None,
            length=s1 - s0,
            _q0=self.arc_q0[k],
            _t=self.arc_t[k],
            _n=self.arc_n[k],
            _kappa=kap,
            _s=(s0, s1),
            _reverse=for_inner,
        )
        if kap == 0.0:
            return BoundaryPiece(
                kind="segment", center=None, radius=None, ccw=None, sweep=0.0, **common
            )
        return BoundaryPiece(
            kind="arc",
            center=self.arc_q0[k] + self.arc_n[k] / kap,
            radius=1.0 / kap,
            ccw=for_inner,
            sweep=min(kap * (s1 - s0), 2.0 * np.pi),
            **common,
        )

    def _edge_piece(self, e: int) -> BoundaryPiece:
        a, b = self.edge_start[e], self.edge_end[e]
        d = b - a
        length = float(np.hypot(d[0], d[1]))
        return BoundaryPiece(
            kind="segment",
            start=a,
            end=b,
            neighbor=-1,
            edge=EDGE_NAMES[int(self.edge_side[e])],
            center=None,
            radius=None,
            ccw=None,
            sweep=0.0,
            length=length,
            _q0=a,
            _t=d / length,
            _n=np.zeros(2),
            _kappa=0.0,
            _s=(0.0, length),
        )

    def cell_boundary(self, i: int) -> list[BoundaryPiece]:
        """The pieces of cell ``i``'s boundary, each oriented counter-clockwise around the cell.

        The list is empty for an empty cell; a disconnected cell or one with holes
        has several closed loops among its pieces (in no particular order).
        """
        if not 0 <= i < self.n_robots:
            raise ValueError(f"i must be a robot index in [0, {self.n_robots}), got {i}")
        out = [self._arc_piece(int(k), True) for k in np.flatnonzero(self.arc_inner == i)]
        out += [self._arc_piece(int(k), False) for k in np.flatnonzero(self.arc_outer == i)]
        out += [self._edge_piece(int(e)) for e in np.flatnonzero(self.edge_owner == i)]
        return out

    def polylines(self, spacing: float = 0.004, edges: bool = False) -> list[Array]:
        """Polylines ``(K,2)`` of the shared boundaries (and the edge pieces if ``edges``)."""
        lines = [self._arc_piece(k, False).points(spacing) for k in range(self.arc_s.shape[0])]
        if edges:
            lines += [self._edge_piece(e).points(spacing) for e in range(self.edge_owner.size)]
        return lines


def cell_geometry(
    positions: ArrayLike, weights: ArrayLike, domain: ArrayLike, prune: bool | None = None
) -> CellGeometry:
    """Exact boundary pieces of the weighted Voronoi cells (16) of robots in the arena.

    Args:
        positions: ``(N,2)`` robot positions (anywhere in the plane, pairwise distinct).
        weights: ``(N,)`` positive weights ``f_pc(r_i)``.
        domain: ``(xmin, xmax, ymin, ymax)``.
        prune: use the complete candidate pruning of the module docstring (default:
            when ``N >= PRUNE_MIN_ROBOTS``); False examines all pairs.

    Raises:
        ValueError: bad shapes or values, or two robots at the same point.
    """
    p, w, d = validate_inputs(positions, weights, domain)
    return geometry_of_valid(p, w, d, prune)


def geometry_of_valid(
    p: Array,
    w: Array,
    d: Domain,
    prune: bool | None = None,
    warm: CellGeometry | bool = False,
) -> CellGeometry:
    """:func:`cell_geometry` for inputs already checked by :func:`validate_inputs`.

    ``warm``: the previous call's cells (or ``True`` on the first call): their candidates
    are reused while they provably cover these positions, and built anew with slack
    otherwise (module docstring, "Warm start"); the result is the same cells either way.
    """
    use_prune = p.shape[0] >= PRUNE_MIN_ROBOTS if prune is None else bool(prune)
    reuse: Candidates | bool | None = warm.candidates if isinstance(warm, CellGeometry) else warm
    if isinstance(warm, CellGeometry) and reuse is None:
        reuse = True
    geo = _build(p, w, d, use_prune, reuse)
    if use_prune and not _passes(geo):
        geo = all_pairs_geometry(p, w, d)
    return geo


def all_pairs_geometry(p: Array, w: Array, d: Domain) -> CellGeometry:
    """The cells from all pairs, marked ``fell_back`` (the fallback when a check of cells
    from pruned candidates fails; inputs already checked by :func:`validate_inputs`)."""
    return _replace(_build(p, w, d, False), fell_back=True)


def _replace(geo: CellGeometry, **kw: object) -> CellGeometry:
    values = {f: getattr(geo, f) for f in geo.__dataclass_fields__}
    values.update(kw)
    return CellGeometry(**values)  # type: ignore[arg-type]


def _passes(geo: CellGeometry) -> bool:
    if geo.edge_owner.size and geo.edge_owner.min() < 0:  # a block without members
        return False
    # (From the end points: the same test as closure_error without its quadrature, plus
    # dx and dy.  area_error holds by construction and is not tested.)
    if not geo.contour_gaps.max(initial=0.0) <= CLOSURE_RTOL:
        return False
    xmin, xmax, ymin, ymax = geo.domain
    p = geo.positions
    inside = (p[:, 0] > xmin) & (p[:, 0] < xmax) & (p[:, 1] > ymin) & (p[:, 1] < ymax)
    owned = np.zeros(p.shape[0], dtype=bool)
    owned[geo.arc_inner] = True
    owned[geo.arc_outer] = True
    owned[geo.edge_owner] = True
    return bool(np.all(owned[inside]))


# --------------------------------------------------------------------------- candidates


# --------------------------------------------------------------------------- candidates

#: Coarse blocks per robot, and the number of 2x2 refinements of every block.
_COARSE_PER_ROBOT = 1.0 / 8.0
_REFINE_LEVELS = 3
#: Slack of warm-startable candidates, as a fraction of the finest blocks' shorter side.
WARM_SLACK = 0.5


class _Blocks(NamedTuple):
    """Block cover of the arena: a ``nbx x nby`` grid, block ``b = iy * nbx + ix``, and each
    block's members (ascending, padded with -1 at the end)."""

    nbx: int
    nby: int
    hx: float
    hy: float
    cand: IntArray  # (nb, C)
    cx: Array  # (nb, C) members' coordinates (0 for padding)
    cy: Array
    ciw: Array  # (nb, C) 1 / w^2 (0 for padding)
    cpen: Array  # (nb, C) 0, or inf for padding
    member: NDArray[np.bool_]  # (nb, N + 1) membership table (column N: padding)
    #: Rounding of ``q - p`` at the coordinates' magnitude, ``16 eps max|coordinate|``
    #: (:func:`_near_tie`; set by :func:`_build`).
    tie_round: float = 0.0
    #: Whether two candidate robots are closer than ``_CLOSE_RTOL`` of that magnitude: only
    #: then can a plain comparison of ``psi`` values be off by more than ``_TIE_RTOL``, and
    #: only then are near ties re-decided without cancellation (set by :func:`_build`).
    close: bool = True


def _blocks(
    nbx: int, nby: int, hx: float, hy: float, cand: IntArray, p: Array, w: Array
) -> _Blocks:
    valid = cand >= 0
    c0 = np.where(valid, cand, 0)
    member = np.zeros((cand.shape[0], p.shape[0] + 1), dtype=bool)
    member[np.arange(cand.shape[0])[:, None], np.where(valid, cand, p.shape[0])] = True
    return _Blocks(
        nbx,
        nby,
        hx,
        hy,
        cand,
        np.where(valid, p[c0, 0], 0.0),
        np.where(valid, p[c0, 1], 0.0),
        np.where(valid, 1.0 / (w[c0] * w[c0]), 0.0),
        np.where(valid, 0.0, np.inf),
        member,
    )


def _one_block(n: int, d: Domain, p: Array, w: Array) -> _Blocks:
    member = np.ones((1, n + 1), dtype=bool)
    return _Blocks(
        1,
        1,
        d[1] - d[0],
        d[3] - d[2],
        np.arange(n)[None, :],
        p[None, :, 0],
        p[None, :, 1],
        (1.0 / (w * w))[None, :],
        np.zeros((1, n)),
        member,
    )


def _members(
    p: Array,
    w: Array,
    x0: Array,
    y0: Array,
    hx: float,
    hy: float,
    pool: IntArray,
    slack: float = 0.0,
) -> IntArray:
    """Members ``M_B`` (module docstring) of blocks with lower-left corners ``(x0, y0)``,
    looked for among ``pool`` ``(nb, C)`` (-1 padded).  Every robot not in the pool is
    known not to be a member, and the pool's bound ``U_B`` is a valid upper bound on ``Psi``.

    With ``slack`` ``Delta > 0``: the members of the blocks for every placement of the robots
    within ``Delta`` of ``p`` (a superset of ``M_B``; see "Warm start" in the module
    docstring): ``max(mindist - Delta, 0)^2 / w_i^2 <= min_k (maxdist + Delta)^2 / w_k^2``."""
    valid = pool >= 0
    k = np.where(valid, pool, 0)
    inv = 1.0 / (w * w)
    dxl = x0[:, None] - p[k, 0]
    dyl = y0[:, None] - p[k, 1]
    dxh = dxl + hx
    dyh = dyl + hy
    nx = np.maximum(np.maximum(dxl, -dxh), 0.0)
    ny = np.maximum(np.maximum(dyl, -dyh), 0.0)
    fx = np.maximum(np.abs(dxl), np.abs(dxh))
    fy = np.maximum(np.abs(dyl), np.abs(dyh))
    ik = inv[k]
    if slack > 0.0:
        nd = np.maximum(np.hypot(nx, ny) - slack, 0.0)
        fd = np.hypot(fx, fy) + slack
        near = nd * nd * ik
        far = np.where(valid, fd * fd * ik, np.inf)
    else:
        near = (nx * nx + ny * ny) * ik
        far = np.where(valid, (fx * fx + fy * fy) * ik, np.inf)
    bound = far.min(axis=1, keepdims=True) * (1.0 + _PRUNE_SLACK)
    mem = valid & (near <= bound)
    width = int(mem.sum(axis=1).max(initial=0))
    order = np.argsort(~mem, axis=1, kind="stable")[:, :width]
    out = np.take_along_axis(pool, order, axis=1)
    out[~np.take_along_axis(mem, order, axis=1)] = -1
    return out


def _coarse_grid(n: int, d: Domain) -> tuple[int, int]:
    """Blocks of the coarse grid along x and y (``_COARSE_PER_ROBOT`` blocks per robot)."""
    lx, ly = d[1] - d[0], d[3] - d[2]
    h = np.sqrt(lx * ly / max(1.0, n * _COARSE_PER_ROBOT))
    return max(1, int(np.ceil(lx / h))), max(1, int(np.ceil(ly / h)))


def warm_slack(n: int, d: Domain) -> float:
    """The slack ``Delta`` of warm-startable candidates (module docstring, "Warm start"):
    ``WARM_SLACK`` of the finest blocks' shorter side."""
    nbx, nby = _coarse_grid(n, d)
    scale = 2.0**_REFINE_LEVELS
    return WARM_SLACK * min((d[1] - d[0]) / (nbx * scale), (d[3] - d[2]) / (nby * scale))


def _make_blocks(p: Array, w: Array, d: Domain, slack: float = 0.0) -> _Blocks:
    """Hierarchical block cover: a coarse grid whose members are found among all robots,
    then ``_REFINE_LEVELS`` 2x2 refinements, each child's members found among its parent's
    (exact: a child's members are members of its parent, see the module docstring; with
    ``slack``, the members for every placement of the robots within ``slack`` of ``p``)."""
    xmin, xmax, ymin, ymax = d
    n = p.shape[0]
    nbx, nby = _coarse_grid(n, d)
    hx, hy = (xmax - xmin) / nbx, (ymax - ymin) / nby
    b = np.arange(nbx * nby)
    pool = np.broadcast_to(np.arange(n), (b.size, n))
    x0, y0 = xmin + hx * (b % nbx), ymin + hy * (b // nbx)
    cand = _members(p, w, x0, y0, hx, hy, pool, slack)
    for _ in range(_REFINE_LEVELS):
        nbx2, nby2 = 2 * nbx, 2 * nby
        hx, hy = 0.5 * hx, 0.5 * hy
        b = np.arange(nbx2 * nby2)
        ix, iy = b % nbx2, b // nbx2
        parent = (iy // 2) * nbx + ix // 2
        cand = _members(p, w, xmin + hx * ix, ymin + hy * iy, hx, hy, cand[parent], slack)
        nbx, nby = nbx2, nby2
    return _blocks(nbx, nby, hx, hy, cand, p, w)


class Candidates(NamedTuple):
    """Candidate structure of a pruned cell construction, reusable by the next one while
    every robot stays within ``slack`` of ``anchor`` (module docstring, "Warm start"):
    the finest blocks' pools (their members for every placement of the robots within
    ``slack`` of ``anchor``), the exact members, candidate pairs ``(I, J)`` and each pair's
    cutting robots found from them."""

    pool: _Blocks
    cand: IntArray
    I: IntArray
    J: IntArray
    klist: IntArray
    anchor: Array  # (N, 2) the positions the pools were computed for
    weights: Array
    domain: Domain
    slack: float

    def covers(self, p: Array, w: Array, d: Domain) -> bool:
        """Whether these candidates are complete for robots at ``p`` with weights ``w``
        in ``d``: the same team and arena, and every robot within ``slack`` of its anchor."""
        if p.shape != self.anchor.shape or d != self.domain or not np.array_equal(w, self.weights):
            return False
        moved = p - self.anchor
        return bool((np.einsum("ij,ij->i", moved, moved) <= self.slack * self.slack).all())


def _block_of(blocks: _Blocks, q: Array, d: Domain) -> IntArray:
    if blocks.nbx == 1 and blocks.nby == 1:
        return np.zeros(q.shape[0], dtype=np.int64)
    ix = np.clip(((q[:, 0] - d[0]) / blocks.hx).astype(np.int64), 0, blocks.nbx - 1)
    iy = np.clip(((q[:, 1] - d[2]) / blocks.hy).astype(np.int64), 0, blocks.nby - 1)
    return iy * blocks.nbx + ix


@lru_cache(maxsize=64)
def _combinations(c: int, r: int) -> tuple[IntArray, ...]:
    rows = np.array(list(combinations(range(c), r)), dtype=np.int64).reshape(-1, r)
    return tuple(rows[:, k] for k in range(r))


@lru_cache(maxsize=64)
def _pairs_all(n: int) -> tuple[IntArray, IntArray, IntArray]:
    """All pairs ``i < j`` and, per pair, all other robots (cached; read-only)."""
    I, J = np.triu_indices(n, k=1)
    if n <= 2:
        K = np.zeros((I.size, 0), dtype=np.int64)
    else:
        others = np.broadcast_to(np.arange(n), (I.size, n))
        keep = (others != I[:, None]) & (others != J[:, None])
        K = others[keep].reshape(I.size, n - 2)
    for a in (I, J, K):
        a.flags.writeable = False
    return I, J, K


def _unique_rows(a: IntArray) -> IntArray:
    """The distinct rows of ``a`` (in lexicographic order)."""
    if a.shape[0] < 2:
        return a
    s = a[np.lexsort(a.T[::-1])]
    keep = np.ones(s.shape[0], dtype=bool)
    keep[1:] = (s[1:] != s[:-1]).any(axis=1)
    return s[keep]


def _pairs_from_blocks(n: int, cand: IntArray) -> tuple[IntArray, IntArray, IntArray]:
    """Candidate pairs (members of a common block) and, per pair, the robots sharing a block
    with both (the only ones whose ties can end the pair's shared boundary)."""
    c = cand.shape[1]
    if c < 2:
        e = np.zeros(0, dtype=np.int64)
        return e, e, np.zeros((0, 0), dtype=np.int64)
    cand = _unique_rows(cand)  # neighbouring blocks often share their member list
    ia, ib = _combinations(c, 2)
    A, B = cand[:, ia], cand[:, ib]
    ok = B >= 0  # rows are ascending with -1 padding last, so A >= 0 too
    adj = np.zeros((n, n), dtype=bool)
    adj[A[ok], B[ok]] = True
    I, J = adj.nonzero()  # row-major: sorted pairs, I < J
    if c < 3:
        return I, J, np.zeros((I.size, 0), dtype=np.int64)
    index = np.zeros((n, n), dtype=np.int64)
    index[I, J] = np.arange(I.size)
    ta, tb, tc = _combinations(c, 3)
    X, Y, Z = cand[:, ta], cand[:, tb], cand[:, tc]
    ok = Z >= 0
    x, y, z = X[ok], Y[ok], Z[ok]
    mark = np.zeros((I.size, n), dtype=bool)
    mark[index[x, y], z] = True
    mark[index[x, z], y] = True
    mark[index[y, z], x] = True
    rows, cols = mark.nonzero()
    counts = np.bincount(rows, minlength=I.size)
    starts = np.cumsum(counts) - counts
    klist = np.full((I.size, int(counts.max(initial=0))), -1, dtype=np.int64)
    klist[rows, np.arange(rows.size) - starts[rows]] = cols
    return I, J, klist


# --------------------------------------------------------------------------- construction


def _columns(a: Array, b: Array) -> Array:
    out = np.empty((a.size, 2))
    out[:, 0] = a
    out[:, 1] = b
    return out


def _psi(q: Array, p: Array, w: Array) -> Array:
    """``|q - p|^2 / w^2`` elementwise over matching leading shapes."""
    dx = q[..., 0] - p[..., 0]
    dy = q[..., 1] - p[..., 1]
    return (dx * dx + dy * dy) / (w * w)


#: A tie psi_in = psi_k on the pair (in, out)'s curve is written against the outer robot
#: when ``|p_k - p_out|^2`` is below this fraction of ``|p_k - p_in|^2`` (only then does the
#: choice matter for the digits).
_REF_SWITCH = 1e-4


def _tie_coefficients(
    w_r: Array, w_k: Array, dx: Array, dy: Array, ex: Array, ey: Array
) -> tuple[Array, Array, Array, Array]:
    """``psi_r(q0 + u) - psi_k(q0 + u) = A2 |u|^2 + bx u_x + by u_y + C`` from ``d = q0 - p_r``
    and ``e = p_k - p_r``: ``A2 = a_r - a_k``, ``b = 2 (A2 d + a_k e)``, ``C = A2 |d|^2 +
    a_k e . (2 d - e)`` (``a = 1/w^2``), since ``q0 - p_k = d - e``.  Every term carries
    the factor ``A2`` or ``e``, so nothing cancels when ``p_k`` is close to ``p_r`` (the
    plain ``a_r |d|^2 - a_k |d - e|^2`` loses ``log10(|d| / |e|)`` digits per term)."""
    ar = 1.0 / (w_r * w_r)
    ak = 1.0 / (w_k * w_k)
    a2 = (w_k - w_r) * (w_k + w_r) * ar * ak  # no cancellation for w_k ~ w_r
    bx = 2.0 * (a2 * dx + ak * ex)
    by = 2.0 * (a2 * dy + ak * ey)
    c0 = a2 * (dx * dx + dy * dy) + ak * (ex * (2.0 * dx - ex) + ey * (2.0 * dy - ey))
    return a2, bx, by, c0


def _build(
    p: Array, w: Array, d: Domain, prune: bool, warm: Candidates | bool | None = None
) -> CellGeometry:
    """The cells from pruned candidates (``prune``) or all pairs; ``warm`` (pruned only):
    reuse these candidates when they cover ``p`` (:meth:`Candidates.covers`), else build
    new ones with slack so that the next call can (``True``: build them with slack)."""
    n = p.shape[0]
    xmin, xmax, ymin, ymax = d
    candidates = None
    if prune and warm:
        if isinstance(warm, Candidates) and warm.covers(p, w, d):
            pool = warm.pool
        else:
            pool = _make_blocks(p, w, d, warm_slack(n, d))
            warm = None
        # The exact members from the pools: the same lists as _make_blocks(p, w, d) (the
        # robot attaining U_B is a member, so it is in the pool), at one level's cost.
        nb = pool.cand.shape[0]
        b = np.arange(nb)
        x0, y0 = xmin + pool.hx * (b % pool.nbx), ymin + pool.hy * (b // pool.nbx)
        cand = _members(p, w, x0, y0, pool.hx, pool.hy, pool.cand)
        blocks = _blocks(pool.nbx, pool.nby, pool.hx, pool.hy, cand, p, w)
        if isinstance(warm, Candidates) and np.array_equal(cand, warm.cand):
            I, J, klist = warm.I, warm.J, warm.klist  # the same members: the same pairs
        else:
            I, J, klist = _pairs_from_blocks(n, cand)
        anchor = warm.anchor if isinstance(warm, Candidates) else p.copy()
        slack = warm_slack(n, d)
        candidates = Candidates(pool, cand, I, J, klist, anchor, w.copy(), d, slack)
    elif prune:
        blocks = _make_blocks(p, w, d)
        I, J, klist = _pairs_from_blocks(n, blocks.cand)
    else:
        blocks = _one_block(n, d, p, w)
        I, J, klist = _pairs_all(n)
    scale = max(float(np.abs(p).max()), abs(xmin), abs(xmax), abs(ymin), abs(ymax))
    if I.size:
        gap = p.take(I, axis=0) - p.take(J, axis=0)
        close = bool(np.hypot(gap[:, 0], gap[:, 1]).min() < _CLOSE_RTOL * scale)
    else:
        close = False
    blocks = blocks._replace(tie_round=16.0 * _EPS * scale, close=close)
    npairs = I.size
    inner, outer, frame = pair_frames(p, w, I, J)
    # The per-pair work is independent; chunk it so that the all-pairs fallback for many
    # robots stays within memory.
    step = max(1, _CHUNK // (2 * (4 + klist.shape[1])))
    parts = [
        _pair_pieces(p, w, d, blocks, klist, inner, outer, frame, lo, min(lo + step, npairs))
        for lo in range(0, max(npairs, 1), step)
    ]
    if len(parts) == 1:
        rows, ilo, ihi = parts[0]
    else:
        rows = np.concatenate([x[0] for x in parts])
        ilo = np.concatenate([x[1] for x in parts])
        ihi = np.concatenate([x[2] for x in parts])
    afr = frame.take(rows, axis=0)  # the shared pieces' curves (packed as in pair_frames)
    arc_q0, arc_t, arc_n, arc_k = afr[:, 0:2], afr[:, 2:4], afr[:, 4:6], afr[:, 6]
    arc_s = _columns(ilo, ihi)
    # End points (2, A, 2): at s0, then at s1.
    A_, B_ = curve_offsets(arc_k, arc_s.T)
    ends = arc_q0 + A_[..., None] * arc_t + B_[..., None] * arc_n
    edge_owner, edge_side, edge_start, edge_end = _edge_pieces(p, w, d, blocks, ends.reshape(-1, 2))
    a_in, a_out = inner[rows], outer[rows]
    nb_pairs = frozenset(
        zip(np.minimum(a_in, a_out).tolist(), np.maximum(a_in, a_out).tolist(), strict=True)
    )
    return CellGeometry(
        positions=p,
        weights=w,
        domain=d,
        arc_inner=a_in,
        arc_outer=a_out,
        arc_q0=arc_q0,
        arc_t=arc_t,
        arc_n=arc_n,
        arc_kappa=arc_k,
        arc_s=arc_s,
        arc_start=ends[0],
        arc_end=ends[1],
        edge_owner=edge_owner,
        edge_side=edge_side,
        edge_start=edge_start,
        edge_end=edge_end,
        pruned=prune,
        fell_back=False,
        candidate_pairs=int(npairs),
        neighbors=nb_pairs,
        candidates=candidates,
    )


def _pair_pieces(
    p: Array,
    w: Array,
    d: Domain,
    blocks: _Blocks,
    klist_all: IntArray,
    inner_all: IntArray,
    outer_all: IntArray,
    frame_all: Array,
    first: int,
    stop: int,
) -> tuple[IntArray, Array, Array]:
    """Shared pieces of the pair curves ``first:stop`` (frames packed as in
    :func:`controllers.apollonius.pair_frames`): (pair index, s0, s1)."""
    xmin, xmax, ymin, ymax = d
    sl = slice(first, stop)
    klist, inner, outer, frame = klist_all[sl], inner_all[sl], outer_all[sl], frame_all[sl]
    q0, tan, nrm, kappa = frame[:, 0:2], frame[:, 2:4], frame[:, 4:6], frame[:, 6]
    npairs = stop - first
    # Constraint functions in each curve's frame, F(u) = A2 |u|^2 + Ba a + Bb b + C:
    # the edge lines x = xmin, x = xmax, y = ymin, y = ymax, then the ties psi_in = psi_k.
    kk = klist.shape[1]
    A2 = np.zeros((npairs, 4 + kk))
    Ba = np.empty((npairs, 4 + kk))
    Bb = np.empty((npairs, 4 + kk))
    C = np.empty((npairs, 4 + kk))
    Ba[:, :4] = tan.repeat(2, axis=1)  # columns x, x, y, y
    Bb[:, :4] = nrm.repeat(2, axis=1)
    C[:, :4] = q0.repeat(2, axis=1) - np.array(d)
    if kk:
        padded = klist.min() < 0
        if padded:
            valid_k = klist >= 0
            ks = np.where(valid_k, klist, 0)
        else:
            ks = klist
        w_k = w[ks]
        pk = p.take(ks, axis=0)  # (npairs, kk, 2)
        # The tie psi_r = psi_k with r the inner robot, written with e = p_k - p_r and
        # d = q0 - p_r (_tie_coefficients): no cancellation when p_k is very close to p_r.
        # Where p_k is far closer to the outer robot, the tie is taken against that one
        # instead (psi_in = psi_out on the curve, so the roots are the same); that can only
        # happen among close robots (blocks.close: else all candidates are 1e-2 of the
        # coordinates' magnitude apart, and the two distances within ~1e3 of each other).
        pin = p.take(inner, axis=0)
        e = pk - pin[:, None, :]
        dix = (q0[:, 0] - pin[:, 0])[:, None]
        diy = (q0[:, 1] - pin[:, 1])[:, None]
        a2, bx, by, c0 = _tie_coefficients(w[inner][:, None], w_k, dix, diy, e[..., 0], e[..., 1])
        if blocks.close:
            pout = p.take(outer, axis=0)
            f = pk - pout[:, None, :]
            near_out = np.einsum("pki,pki->pk", f, f) < _REF_SWITCH * np.einsum("pki,pki->pk", e, e)
            if near_out.any():
                r, c = near_out.nonzero()
                a2[r, c], bx[r, c], by[r, c], c0[r, c] = _tie_coefficients(
                    w[outer[r]],
                    w_k[r, c],
                    q0[r, 0] - pout[r, 0],
                    q0[r, 1] - pout[r, 1],
                    f[r, c, 0],
                    f[r, c, 1],
                )
        A2[:, 4:] = a2
        if padded:
            A2[:, 4:][~valid_k] = np.nan
        Ba[:, 4:] = bx * tan[:, 0, None] + by * tan[:, 1, None]
        Bb[:, 4:] = bx * nrm[:, 0, None] + by * nrm[:, 1, None]
        C[:, 4:] = c0
    cuts = crossing_parameters(kappa[:, None], A2, Ba, Bb, C).reshape(npairs, 2 * (4 + kk))

    S = np.sort(cuts, axis=1)  # NaN last
    nfin = np.isfinite(S).sum(axis=1)
    curved = kappa > 0.0
    period = np.where(curved, 2.0 * np.pi / np.where(curved, kappa, 1.0), np.inf)
    # Candidate intervals: consecutive cuts, plus a circle's wrap-around (last column).
    ncut = S.shape[1]
    lo = np.empty((npairs, ncut))
    hi = np.empty((npairs, ncut))
    lo[:, :-1] = S[:, :-1]
    hi[:, :-1] = S[:, 1:]
    lo[:, -1] = S[np.arange(npairs), np.maximum(nfin - 1, 0)]
    hi[:, -1] = S[:, 0] + period
    full = (nfin == 0) & curved  # a circle no line cuts: the whole circle
    if full.any():
        lo[full, -1] = -0.5 * period[full]
        hi[full, -1] = 0.5 * period[full]
    ok = np.arange(1, ncut + 1) < nfin[:, None]
    ok[:, -1] = curved
    ok &= hi > lo  # (comparisons with NaN raise no floating-point warning)
    flat = ok.ravel().nonzero()[0]
    rows, cols_ = np.divmod(flat, ncut)
    ilo, ihi = lo.ravel()[flat], hi.ravel()[flat]
    fr = frame.take(rows, axis=0)
    A_, B_ = curve_offsets(fr[:, 6], 0.5 * (ilo + ihi))
    qm = fr[:, 0:2] + A_[:, None] * fr[:, 2:4] + B_[:, None] * fr[:, 4:6]
    margin = 1e-12 * max(xmax - xmin, ymax - ymin)
    inbox = (
        (qm[:, 0] > xmin + margin)
        & (qm[:, 0] < xmax - margin)
        & (qm[:, 1] > ymin + margin)
        & (qm[:, 1] < ymax - margin)
    )
    sel = inbox.nonzero()[0]
    rs = rows[sel]
    sel = sel[_on_boundary(qm.take(sel, axis=0), inner[rs], outer[rs], p, w, blocks, d, _TIE_RTOL)]
    rows, cols_, ilo, ihi = rows[sel], cols_[sel], ilo[sel], ihi[sel]
    rows, ilo, ihi = _merge_runs(rows, cols_, ilo, ihi, S[:, 0], period, ncut)
    return rows + first, ilo, ihi


def _on_boundary(
    q: Array,
    i: IntArray,
    j: IntArray,
    p: Array,
    w: Array,
    blocks: _Blocks,
    d: Domain,
    rtol: float,
) -> NDArray[np.bool_]:
    """Whether points ``q`` of the curves of pairs ``(i, j)`` lie on their shared boundary:
    both are members of ``q``'s block and no other member is strictly nearer (exact by the
    pruning lemma: the robot owning ``q`` is a member of ``q``'s block).  ``i`` and ``j``
    themselves are left out of the comparison: they tie on their curve only up to rounding,
    which for a tiny cell far from the origin is far above ``rtol``.

    Points where some member's ``psi`` is within rounding of the pair's (:func:`_near_tie`)
    are decided again by :func:`_no_member_nearer`, which compares without cancellation
    (robots very close together tie to within ``rtol`` almost everywhere)."""
    psi_raw = _psi(q, p[i], w[i])
    psi_i = psi_raw * (1.0 - rtol)
    rows = np.arange(q.shape[0])
    if blocks.nbx == 1 and blocks.nby == 1:
        psi = _block_psi(blocks, None, q)
        psi[rows, i] = np.inf
        psi[rows, j] = np.inf
        mn = psi.min(axis=1)
        keep = mn >= psi_i
        if not blocks.close:
            return keep
        near = _near_tie(mn, psi_raw, w[i], blocks.tie_round)
        if near.any():
            cand = np.broadcast_to(np.arange(p.shape[0]), (int(near.sum()), p.shape[0]))
            keep[near] = _no_member_nearer(q[near], i[near], j[near], cand, p, w, rtol)
        return keep
    b = _block_of(blocks, q, d)
    ok = blocks.member[b, i] & blocks.member[b, j]
    psi = _block_psi(blocks, b, q)
    cand = blocks.cand[b]
    psi[(cand == i[:, None]) | (cand == j[:, None])] = np.inf
    mn = psi.min(axis=1)
    keep = mn >= psi_i
    if blocks.close:
        near = _near_tie(mn, psi_raw, w[i], blocks.tie_round)
        if near.any():
            keep[near] = _no_member_nearer(q[near], i[near], j[near], cand[near], p, w, rtol)
    return ok & keep


#: Robots closer than this fraction of the coordinates' magnitude count as close (see
#: ``_Blocks.close``): plain ``psi`` values then agree to ~``eps / _CLOSE_RTOL``, far inside
#: ``_TIE_RTOL``, for every other pair.
_CLOSE_RTOL = 1e-2
#: Relative gap between two robots' ``psi`` below which the plain comparison of
#: :func:`_psi` values is checked by the cancellation-free one (far above rounding for
#: robots at ordinary distances; only robots very close together ever get this near).
_NEAR_TIE_RTOL = 1e-9
_EPS = float(np.finfo(np.float64).eps)


def _near_tie(other: Array, own: Array, w_own: Array, tie_round: float) -> Array:
    """Where ``other`` (the smallest competing ``psi``) is within rounding of ``own`` (the
    ``psi`` of a robot of weight ``w_own``): a relative ``_NEAR_TIE_RTOL``, plus the rounding
    of ``q - p`` at the coordinates' magnitude, ``tie_round |q - p| / w^2``."""
    band = _NEAR_TIE_RTOL * own + tie_round * np.sqrt(own) / w_own
    return (other <= own + band) & (other >= own - band)


def psi_gap(q: Array, p: Array, w: Array, k: IntArray, r: IntArray) -> tuple[Array, Array]:
    """``psi_k(q) - psi_r(q)`` without cancellation, and the size of its terms.

    With ``u = q - p_r``, ``v = q - p_k``, ``e = p_k - p_r`` and ``a = 1/w^2``:
    ``psi_k - psi_r = (a_k - a_r) |u|^2 - a_k e . (u + v)``, each term carrying the factor
    ``a_k - a_r`` (computed as ``(w_r - w_k)(w_r + w_k) a_r a_k``) or ``e``, so its rounding
    error is a few ulps of ``size = |a_k - a_r| |u|^2 + a_k |e| (|u| + |v|)`` however close
    ``p_k`` is to ``p_r`` (the plain difference of the two ``psi`` loses ``log10(|u| / |e|)``
    digits).  ``k`` and ``r`` index robots and broadcast against ``q.shape[:-1]``.
    """
    pr, pk = p[r], p[k]
    wr, wk = w[r], w[k]
    ar, ak = 1.0 / (wr * wr), 1.0 / (wk * wk)
    da = (wr - wk) * (wr + wk) * ar * ak  # a_k - a_r
    ux, uy = q[..., 0] - pr[..., 0], q[..., 1] - pr[..., 1]
    vx, vy = q[..., 0] - pk[..., 0], q[..., 1] - pk[..., 1]
    ex, ey = pk[..., 0] - pr[..., 0], pk[..., 1] - pr[..., 1]
    u2 = ux * ux + uy * uy
    gap = da * u2 - ak * (ex * (ux + vx) + ey * (uy + vy))
    size = np.abs(da) * u2 + ak * np.hypot(ex, ey) * (np.sqrt(u2) + np.hypot(vx, vy))
    return gap, size


def _no_member_nearer(
    q: Array, i: IntArray, j: IntArray, cand: IntArray, p: Array, w: Array, rtol: float
) -> NDArray[np.bool_]:
    """:func:`_on_boundary`'s test by :func:`psi_gap`: no member ``k`` of ``cand`` (``(K, C)``,
    -1 padded; ``i`` and ``j`` skipped) has ``psi_k < psi_r`` by more than ``rtol`` of the
    difference's terms (plus their rounding), ``r`` being whichever of ``i``, ``j`` is nearer
    to ``p_k`` (the two tie on the pair's curve, and the nearer one keeps the most digits)."""
    ii, jj = i[:, None], j[:, None]
    valid = (cand >= 0) & (cand != ii) & (cand != jj)
    k = np.where(cand >= 0, cand, 0)
    e_i = p[k] - p[ii]
    e_j = p[k] - p[jj]
    r = np.where((e_j * e_j).sum(axis=-1) < (e_i * e_i).sum(axis=-1), jj, ii)
    gap, size = psi_gap(q[:, None, :], p, w, k, r)
    return np.all(~valid | (gap >= -(rtol + 8.0 * _EPS) * size), axis=1)


def _block_psi(blocks: _Blocks, b: IntArray | None, q: Array) -> Array:
    """``psi`` of each point's block members ``(K, C)`` (``inf`` for padding); ``b = None``
    for the single block."""
    if b is None:
        dx = q[:, 0, None] - blocks.cx[0]
        dy = q[:, 1, None] - blocks.cy[0]
        return (dx * dx + dy * dy) * blocks.ciw[0]
    dx = q[:, 0, None] - blocks.cx[b]
    dy = q[:, 1, None] - blocks.cy[b]
    return (dx * dx + dy * dy) * blocks.ciw[b] + blocks.cpen[b]


def _merge_runs(
    rows: IntArray, cols: IntArray, lo: Array, hi: Array, first_cut: Array, period: Array, ncut: int
) -> tuple[IntArray, Array, Array]:
    """Merge kept intervals of one curve that touch (including across a circle's wrap-around)."""
    if rows.size == 0:
        return rows, lo, hi
    # brk[i]: a run starts at interval i (brk[size]: the end sentinel).
    brk = np.ones(rows.size + 1, dtype=bool)
    brk[1:-1] = (rows[1:] != rows[:-1]) | (lo[1:] != hi[:-1])
    start, end = brk[:-1], brk[1:]
    wrap = cols == ncut - 1
    if start.all():  # nothing to merge within a curve's runs
        if not wrap.any():
            return rows, lo, hi
        r_rows, r_lo, r_hi, r_wrap = rows, lo, hi, wrap
    else:
        r_rows, r_lo, r_hi, r_wrap = rows[start], lo[start], hi[end], wrap[end]
    # A circle whose last run ends with the wrap interval and whose first run starts at
    # the first cut: join them into one run.
    newrow = np.ones(r_rows.size + 1, dtype=bool)
    newrow[1:-1] = r_rows[1:] != r_rows[:-1]
    fr = newrow[:-1].nonzero()[0]  # first and last run of each curve
    lr = newrow[1:].nonzero()[0]
    join = (fr != lr) & r_wrap[lr] & (r_lo[fr] == first_cut[r_rows[fr]])
    if join.any():
        f, l = fr[join], lr[join]
        r_lo, r_hi = r_lo.copy(), r_hi.copy()  # (the inputs stay as they are)
        r_lo[f] = r_lo[l]
        r_hi[f] = r_hi[f] + period[r_rows[f]]
        keep = np.ones(r_rows.size, dtype=bool)
        keep[l] = False
        r_rows, r_lo, r_hi = r_rows[keep], r_lo[keep], r_hi[keep]
    return r_rows, r_lo, r_hi


_EDGES = np.arange(4)
_EDGE_DIR = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])


def _corners(d: Domain) -> tuple[Array, Array]:
    xmin, xmax, ymin, ymax = d
    corners = np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]])
    lengths = np.array([xmax - xmin, ymax - ymin, xmax - xmin, ymax - ymin])
    return corners, lengths


def _edge_pieces(
    p: Array, w: Array, d: Domain, blocks: _Blocks, ends: Array
) -> tuple[IntArray, IntArray, Array, Array]:
    """Split the four edges at the end points of shared pieces that lie on them (the only
    places where ownership along an edge can change: there a shared boundary leaves the
    arena) and give each segment to the weighted-nearest robot of its midpoint (merging
    equal neighbours).  ``ends`` are the shared pieces' end points, ``(2A, 2)``."""
    corners, elen = _corners(d)
    tol = 1e-10 * max(elen[0], elen[1])
    rel = ends[:, None, :] - corners[None, :, :]  # (2A, 4, 2)
    # Distance to each edge line (inward normals) and coordinate along it.
    off = rel[..., 0] * _EDGE_DIR[:, 1] - rel[..., 1] * _EDGE_DIR[:, 0]
    u = rel[..., 0] * _EDGE_DIR[:, 0] + rel[..., 1] * _EDGE_DIR[:, 1]
    r, e = ((np.abs(off) <= tol) & (u > 0.0) & (u < elen)).nonzero()
    u = np.concatenate((u[r, e], np.zeros(4), elen))
    e = np.concatenate((e, _EDGES, _EDGES))
    order = np.lexsort((u, e))
    u, e = u[order], e[order]
    same = (e[1:] == e[:-1]) & (u[1:] > u[:-1])
    u0, u1, e = u[:-1][same], u[1:][same], e[:-1][same]
    dirs = _EDGE_DIR.take(e, axis=0)
    ce = corners.take(e, axis=0)
    start = ce + u0[:, None] * dirs
    end = ce + u1[:, None] * dirs
    owner = _owner(0.5 * (start + end), p, w, blocks, d)
    # brk[i]: segment i starts a run of one owner on one edge (brk[size]: the sentinel).
    brk = np.ones(e.size + 1, dtype=bool)
    brk[1:-1] = (e[1:] != e[:-1]) | (owner[1:] != owner[:-1])
    first, last = brk[:-1], brk[1:]
    return owner[first], e[first], start.compress(first, axis=0), end.compress(last, axis=0)


def _owner(q: Array, p: Array, w: Array, blocks: _Blocks, d: Domain) -> IntArray:
    """Weighted-nearest robot of each point (exact by the pruning lemma; near ties decided
    without cancellation by :func:`psi_gap`, lower index first on an exact tie)."""
    single = blocks.nbx == 1 and blocks.nby == 1
    if single:
        psi = _block_psi(blocks, None, q)
        k = psi.argmin(axis=1)
    else:
        b = _block_of(blocks, q, d)
        psi = _block_psi(blocks, b, q)
        k = blocks.cand[b, psi.argmin(axis=1)]
    if not blocks.close or psi.shape[1] < 2:
        return k
    two = np.partition(psi, 1, axis=1)
    best, second = two[:, 0], two[:, 1]
    near = second <= best + _NEAR_TIE_RTOL * best + blocks.tie_round * np.sqrt(best) / w[k]
    near &= best < np.inf  # (a block without members: left to the caller's check)
    if near.any():
        cand = np.broadcast_to(np.arange(p.shape[0]), psi.shape) if single else blocks.cand[b]
        k[near] = _nearest_by_gaps(q[near], cand[near], k[near], p, w)
    return k


def _nearest_by_gaps(q: Array, cand: IntArray, start: IntArray, p: Array, w: Array) -> IntArray:
    """The weighted-nearest of the robots ``cand`` (``(K, C)``, -1 padded) to each point,
    by pairwise :func:`psi_gap` comparisons starting from ``start``."""
    best = start.copy()
    for c in range(cand.shape[1]):
        k = cand[:, c]
        test = (k >= 0) & (k != best)
        if not test.any():
            continue
        kt, bt = k[test], best[test]
        gap, _ = psi_gap(q[test], p, w, kt, bt)
        switch = (gap < 0.0) | ((gap == 0.0) & (kt < bt))
        best[test.nonzero()[0][switch]] = kt[switch]
    return best


def _sum_by(index: IntArray, values: Array, n: int) -> Array:
    """``out[k] = sum(values[index == k])``, float64 even when empty."""
    return np.bincount(index, weights=values, minlength=n).astype(np.float64, copy=False)


def _areas(geo: CellGeometry) -> tuple[Array, Array]:
    """Each cell's area twice: ``oint (x - xmin) dy`` and ``-oint (y - ymin) dx``."""
    n = geo.n_robots
    xmin, xmax, ymin, ymax = geo.domain
    lo, hi, kappa = geo.arc_s[:, 0], geo.arc_s[:, 1], geo.arc_kappa
    # Gauss-Legendre (8 nodes) on panels subtending at most pi/4: exact to rounding for
    # these trigonometric integrands (lines: polynomials of degree 1).
    npan = np.maximum(1, np.ceil(kappa * (hi - lo) / (0.25 * np.pi))).astype(np.int64)
    arc = np.repeat(np.arange(lo.size), npan)
    k = np.arange(arc.size) - np.repeat(np.cumsum(npan) - npan, npan)
    h = (hi - lo)[arc] / npan[arc]
    x8, w8 = _GL8
    s = (lo[arc] + k * h)[:, None] + 0.5 * h[:, None] * (x8 + 1.0)
    kap = kappa[arc][:, None]
    A, B = curve_offsets(kap, s)
    t, nn, qq = geo.arc_t[arc][:, None, :], geo.arc_n[arc][:, None, :], geo.arc_q0[arc][:, None, :]
    x = qq[..., 0] + A * t[..., 0] + B * nn[..., 0]
    y = qq[..., 1] + A * t[..., 1] + B * nn[..., 1]
    c, sn = np.cos(kap * s), np.sin(kap * s)
    dx = c * t[..., 0] + sn * nn[..., 0]
    dy = c * t[..., 1] + sn * nn[..., 1]
    wq = 0.5 * h[:, None] * w8
    i1 = _sum_by(arc, np.sum(wq * (x - xmin) * dy, axis=1), lo.size)
    i2 = _sum_by(arc, -np.sum(wq * (y - ymin) * dx, axis=1), lo.size)
    areas = _sum_by(geo.arc_outer, i1, n) - _sum_by(geo.arc_inner, i1, n)
    areas2 = _sum_by(geo.arc_outer, i2, n) - _sum_by(geo.arc_inner, i2, n)
    seg = geo.edge_end - geo.edge_start
    right = geo.edge_side == 1
    top = geo.edge_side == 2
    areas += _sum_by(geo.edge_owner[right], (xmax - xmin) * seg[right, 1], n)
    areas2 += _sum_by(geo.edge_owner[top], -(ymax - ymin) * seg[top, 0], n)
    return areas, areas2
