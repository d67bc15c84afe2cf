"""The CBF-QP safety filter (15), solved with OSQP.

For single-integrator points (``f = 0``, ``g = I`` as in Sec. V) the QP is::

    min_u ||u - u_nom||^2
    s.t.  grad h_A(p_i) . u_i + alpha(h_A(p_i)) >= 0     every zone row of every robot (11)
          2 (p_i - p_j) . (u_i - u_j) + beta(h_B) >= 0   every pair within the cutoff (8), (12)
          |G_i u_i| <= b_i                               kinematic limits (wheel speeds, or speed)

Zones are composable (see :mod:`controllers.barrier_functions`): each robot
carries a tuple of them.  The kinematic rows make the wheel limits part of the
same QP, so what reaches the wheels satisfies the barrier rows and the limits
at once (scaling each robot's velocity separately afterwards could break a pair
row; docs/maths.md, "Sampled-data barrier rows").

The problem is set up once and re-used: every call updates the matrix values
and bounds in place and OSQP warm-starts from the previous solution.  Pairs
enter through a sparsity pattern that covers every pair within the cutoff plus
a hysteresis band; rows of pattern pairs beyond the cutoff are switched off
through their bounds, and the problem is set up again only when a pair within
the cutoff is not in the pattern.

When the QP is infeasible or the solver fails, a slack-relaxed QP (barrier rows
soft with a heavy quadratic penalty, limits hard) is solved instead, and if
that fails too the robots brake (``u = 0``, which meets every limit).  Each call
reports which of the three happened and the filter counts them.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from controllers.barrier_functions import (
    ClassK,
    DiskKeepOut,
    EllipseKeepOut,
    Limits,
    PairBarrier,
    PolygonKeepOut,
    RectangleKeepIn,
    SpeedLimit,
    UnicycleLimits,
    Zone,
)
from controllers.qp_solvers import QPResult, make_pattern_solver, resolve_solver
from controllers.unicycle import TIME_STEP, projection_points, si_to_uni, uni_to_si

__all__ = [
    "ClassK",
    "DiskKeepOut",
    "EllipseKeepOut",
    "ActiveRows",
    "Certificate",
    "FilterResult",
    "Limits",
    "PairBarrier",
    "PolygonKeepOut",
    "RectangleKeepIn",
    "SafetyFilter",
    "SpeedLimit",
    "UnicycleLimits",
    "Zone",
    "unicycle_barrier_certificate",
]

Array = NDArray[np.float64]

_KDTREE_FROM = 40
#: From this many robots an OSQP filter keeps only the pairs within ``near`` in its QP (the
#: working set, grown by constraint generation); OSQP's iterations grow with the rows.  A
#: PIQP filter keeps every pair within the cutoff: its iterations barely grow with the rows,
#: and one solve a step is cheaper than re-solving after a missed pair (measured on 200
#: robots: 7.7 ms median a call with all pairs, 14.6 ms with the working set).
_WORKING_SET_FROM = 100
_MAX_ROUNDS = 4
_NO_SLACK = 1e-9
_TINY = 1e-12
# A violated row never asks for more than this fraction of the speed the limits allow in
# its direction, so each row stays satisfiable on its own while the robots recover.
_RECOVERY = 0.8
# A row counts as active (binding) at the solution when it holds with equality this closely.
ACTIVE_TOL = 1e-6


@dataclass(frozen=True)
class FilterResult:
    """Outcome of one filter call: safe velocities ``(N,2)`` and how they were found.

    ``status``: ``solved`` (the QP, in the safe set), ``recovering`` (the QP, but some
    barrier is already violated: its rows ask for the way back), ``relaxed`` (the QP was
    infeasible; barrier rows were softened) or ``braked`` (no solution: ``u = 0``); ``off``
    when no filter ran (:meth:`controllers.tracker.CoverageTracker.actuate` with
    ``safety=False``).
    """

    u: Array
    status: Literal["solved", "recovering", "relaxed", "braked", "off"]
    solver_status: str
    max_slack: float = 0.0
    active: ActiveRows | None = None


@dataclass(frozen=True)
class ActiveRows:
    """Which robots have a barrier row active at the solution (the row holds with equality
    within ``ACTIVE_TOL``, in m/s of the normalised row), by kind of row ``(N,)``:
    ``zone`` (safe-operation zones (6): keep-out zones such as the hill), ``arena`` (the
    keep-in rectangle) and ``pair`` (collision avoidance (8) with any other robot)."""

    zone: NDArray[np.bool_]
    arena: NDArray[np.bool_]
    pair: NDArray[np.bool_]


@dataclass
class _Pattern:
    """Sparsity pattern of one QP: COO coordinates, their CSC order, and the solvers."""

    pairs: NDArray[np.int64]  # (P, 2) pairs with a row
    keys: NDArray[np.int64]  # sorted i * n + j of those pairs
    rows: NDArray[np.int64]
    cols: NDArray[np.int64]
    n_rows: int
    n_barrier: int
    hard: object | None = None  # a qp_solvers pattern solver
    soft: object | None = None


class SafetyFilter:
    """CBF-QP (15) for ``N`` points with per-robot zones and kinematic limits.

    Args:
        zones: for each robot, a tuple of zones it must respect (the same zone
            object may be shared by many robots; rows are built per shared zone).
        limits: for each robot, its kinematic limits.
        pair: the pairwise barrier (safe distance, class-K, cutoff).
        eps: OSQP absolute and relative tolerance when polishing does not succeed (the
            solver first runs to 1e-3 and polishes, which is exact when it succeeds).
        solver: ``"osqp"`` (default), ``"piqp"`` (large teams: see
            :mod:`controllers.qp_solvers`), ``"auto"`` (OSQP below ``PIQP_FROM`` = 50 robots,
            PIQP from there on) or ``"cvxopt"`` (for environments without OSQP, such as the
            Robotarium's; dense, for small teams).
        relax_weight: penalty on the squared slacks of the relaxed problem, whose cost is
            ``|u - u_nom|^2 + relax_weight |s|^2`` (rows are normalised, so a slack is a
            velocity in m/s).
        hysteresis: extra distance (m) beyond the cutoff kept in the sparsity pattern.
        dt: the control period (s), or None for the paper's continuous-time rows.
            With a period each row's class-K term is clamped for sampling,
            ``alpha_dt(h) = min(alpha(h), (h - |grad h| delta) / dt)``, where ``delta``
            bounds how far a robot's point can end up from ``p + dt u`` in one period
            (:meth:`Limits.drift`; a pair row adds both robots').  Every barrier here is
            convex in the point, so ``h(p + dt u + e) >= h + dt grad h . u - |grad h||e|``,
            and the row keeps ``h >= 0`` at the next step for every drift ``|e| <= delta``.
            Without the clamp, a gain with ``alpha'(h) dt > 1`` (e.g. a linear gain above
            30 at 0.033 s) overshoots the boundary by up to ``(alpha'(h) dt - 1) h`` per
            step, and a unicycle's turning drifts its point across by up to ``delta``.
    """

    def __init__(
        self,
        zones: Sequence[Sequence[Zone]],
        limits: Sequence[Limits],
        pair: PairBarrier,
        eps: float = 1e-5,
        relax_weight: float = 1e4,
        hysteresis: float = 0.05,
        dt: float | None = None,
        solver: str = "osqp",
    ) -> None:
        if solver not in ("osqp", "piqp", "cvxopt", "auto"):
            raise ValueError(f"solver must be 'osqp', 'piqp', 'cvxopt' or 'auto', got {solver!r}")
        self.solver = resolve_solver(solver, len(zones))
        self._working_set = len(zones) >= _WORKING_SET_FROM and self.solver == "osqp"
        if dt is not None and not dt > 0:
            raise ValueError(f"dt must be positive or None, got {dt!r}")
        self.dt = None if dt is None else float(dt)
        if len(zones) != len(limits):
            raise ValueError(
                f"need zones and limits for every robot: {len(zones)} vs {len(limits)}"
            )
        if len(zones) < 1:
            raise ValueError("need at least one robot")
        self.n = len(zones)
        self.zones = [tuple(z) for z in zones]
        self.limits = list(limits)
        self.pair = pair
        self.eps = float(eps)
        self.relax_weight = float(relax_weight)
        self.hysteresis = float(hysteresis)
        self.max_speeds = np.array([lim.max_speed for lim in self.limits])
        self.drifts = np.array([lim.drift(self.dt) if self.dt else 0.0 for lim in self.limits])
        if pair.cutoff == "auto":
            self.cutoff: float | None = pair.implied_cutoff(
                float(self.max_speeds.max()), self.dt, float(self.drifts.max())
            )
        else:
            self.cutoff = pair.cutoff  # type: ignore[assignment]
        self._zone_groups = _group([(z, i) for i, zs in enumerate(self.zones) for z in zs])
        self._limit_groups = _group([(lim, i) for i, lim in enumerate(self.limits)])
        self._fixed = self._fixed_structure()
        self._pattern: _Pattern | None = None
        self._pinned = np.zeros(0, dtype=np.int64)
        # working-set radius for large teams: pairs that could bind within a few steps
        self.near = self.pair.distance + max(
            0.05, 6.0 * float(self.max_speeds.max()) * (self.dt or TIME_STEP)
        )
        self.counts = {"solved": 0, "recovering": 0, "relaxed": 0, "braked": 0}
        self.setups = 0

    # ---- structure ------------------------------------------------------------------

    def _fixed_structure(self) -> dict:
        """Row/column coordinates of the zone rows and the limit rows (fixed for the filter)."""
        zr, zc, r = [], [], 0
        row_robot, row_keep_in = [], []
        for zone, robots in self._zone_groups:
            k = zone.n_rows
            row_robot.append(np.repeat(robots, k))
            row_keep_in.append(np.full(robots.size * k, isinstance(zone, RectangleKeepIn)))
            base = r + np.arange(robots.size)[:, None] * k + np.arange(k)[None, :]  # (R, k)
            zr.append(np.repeat(base.ravel(), 2))
            zc.append(
                np.stack((2 * robots, 2 * robots + 1), axis=-1)[:, None, :].repeat(k, 1).ravel()
            )
            r += robots.size * k
        n_zone = r
        lr, lc, r = [], [], 0
        for lim, robots in self._limit_groups:
            k = lim.n_rows
            base = r + np.arange(robots.size)[:, None] * k + np.arange(k)[None, :]
            lr.append(np.repeat(base.ravel(), 2))
            lc.append(
                np.stack((2 * robots, 2 * robots + 1), axis=-1)[:, None, :].repeat(k, 1).ravel()
            )
            r += robots.size * k
        cat = lambda xs: np.concatenate(xs) if xs else np.zeros(0, dtype=np.int64)  # noqa: E731
        return {
            "zone_rows": cat(zr),
            "zone_cols": cat(zc),
            "zone_row_robot": cat(row_robot),
            "zone_row_keep_in": np.concatenate(row_keep_in) if row_keep_in else np.zeros(0, bool),
            "n_zone": n_zone,
            "limit_rows": cat(lr),
            "limit_cols": cat(lc),
            "n_limit": r,
        }

    def pairs_within(self, points: Array, radius: float | None) -> NDArray[np.int64]:
        """Index pairs ``(i < j)`` closer than ``radius`` (all pairs for ``None``), sorted."""
        n = self.n
        if n < 2:
            return np.zeros((0, 2), dtype=np.int64)
        if radius is None or n < _KDTREE_FROM:
            i, j = np.triu_indices(n, k=1)
            if radius is not None:
                d2 = np.sum((points[i] - points[j]) ** 2, axis=1)
                keep = d2 <= radius * radius
                i, j = i[keep], j[keep]
            return np.column_stack((i, j)).astype(np.int64)
        pairs = cKDTree(points).query_pairs(radius, output_type="ndarray").astype(np.int64)
        pairs.sort(axis=1)
        return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]

    def active_pairs(self, points: ArrayLike) -> tuple[tuple[int, int], ...]:
        """Pairs constrained this step (within the cutoff)."""
        pairs = self.pairs_within(np.asarray(points, dtype=np.float64), self.cutoff)
        return tuple(map(tuple, pairs.tolist()))

    def _make_pattern(self, pairs: NDArray[np.int64]) -> _Pattern:
        f = self._fixed
        n_zone, P = f["n_zone"], pairs.shape[0]
        pr = np.repeat(n_zone + np.arange(P), 4)
        pc = np.column_stack(
            (2 * pairs[:, 0], 2 * pairs[:, 0] + 1, 2 * pairs[:, 1], 2 * pairs[:, 1] + 1)
        )
        n_barrier = n_zone + P
        rows = np.concatenate((f["zone_rows"], pr, n_barrier + f["limit_rows"])).astype(np.int64)
        cols = np.concatenate((f["zone_cols"], pc.ravel(), f["limit_cols"])).astype(np.int64)
        keys = np.sort(self._keys(pairs)) if pairs.size else np.zeros(0, dtype=np.int64)
        return _Pattern(
            pairs=pairs,
            keys=keys,
            rows=rows,
            cols=cols,
            n_rows=n_barrier + f["n_limit"],
            n_barrier=n_barrier,
        )

    def _pattern_for(self, points: Array, candidates: NDArray[np.int64]) -> _Pattern:
        """A pattern holding every *required* pair: all candidates for small teams; for large
        teams the working set -- candidates closer than ``near`` plus the pinned ones (pairs
        an earlier solution would have violated).  Re-used while it still holds them."""
        if not self._working_set or self.cutoff is None:
            required = candidates
        else:
            d2 = np.sum((points[candidates[:, 0]] - points[candidates[:, 1]]) ** 2, axis=1)
            keys = self._keys(candidates)
            keep = (d2 <= self.near**2) | np.isin(keys, self._pinned)
            required = candidates[keep]
            self._pinned = np.intersect1d(self._pinned, keys)  # forget pairs that left the cutoff
        pat = self._pattern
        if pat is not None and np.all(np.isin(self._keys(required), pat.keys)):
            return pat
        if self.cutoff is None:
            extra = required
        else:
            band = self.near if self._working_set else self.cutoff
            extra = self.pairs_within(points, band + self.hysteresis)
        pairs = np.unique(np.vstack((required, extra)), axis=0) if required.size else extra
        self._pattern = self._make_pattern(pairs)
        return self._pattern

    def _keys(self, pairs: NDArray[np.int64]) -> NDArray[np.int64]:
        return pairs[:, 0] * self.n + pairs[:, 1]

    def _pair_rows(self, points: Array, pairs: NDArray[np.int64]) -> tuple[Array, Array, bool]:
        """Normalised pair rows: unit vectors ``(P,2)`` with ``unit . (u_i - u_j) >= low``."""
        i, j = pairs[:, 0], pairs[:, 1]
        diff = points[i] - points[j]
        d2 = np.einsum("ki,ki->k", diff, diff)
        d = np.sqrt(d2)
        unit = diff / np.maximum(d, _TINY)[:, None]
        margin = 2.0 * d * (self.drifts[i] + self.drifts[j])
        low = -self.class_k_term(self.pair.beta, d2 - self.pair.distance**2, margin) / np.maximum(
            2.0 * d, _TINY
        )
        low = np.minimum(low, _RECOVERY * (self.max_speeds[i] + self.max_speeds[j]))
        if self.cutoff is not None:
            low = np.where(d2 <= self.cutoff**2, low, -np.inf)
        return unit, low, bool(np.any(d < self.pair.distance))

    def _outside_violations(
        self, points: Array, u: Array, candidates: NDArray[np.int64], pat: _Pattern
    ):
        """Candidate pairs left out of the pattern whose rows ``u`` violates."""
        if not self._working_set or candidates.size == 0:
            return candidates[:0]
        out = candidates[~np.isin(self._keys(candidates), pat.keys)]
        if out.size == 0:
            return out
        unit, low, _ = self._pair_rows(points, out)
        lhs = np.einsum("ki,ki->k", unit, u[out[:, 0]] - u[out[:, 1]])
        return out[lhs < low - 1e-9]

    # ---- values ---------------------------------------------------------------------

    def _values(
        self, pat: _Pattern, points: Array, poses: Array, frozen: NDArray[np.bool_]
    ) -> tuple[Array, Array, Array, bool]:
        """Matrix values (in COO order) and bounds for the current state.

        Barrier rows are divided by their gradient's norm (pair rows by ``2 |p_i - p_j|``),
        which leaves the feasible set unchanged and keeps OSQP well conditioned.  A row
        of a violated barrier asks for at most ``_RECOVERY`` times the speed available
        in its direction (inside the safe set rows ask for nothing, so this only shapes
        how robots that start in an unsafe state leave it).
        """
        vals, lo, hi = [], [], []
        violated = False
        for zone, robots in self._zone_groups:
            h, g = zone.barrier_many(points[robots])
            violated |= bool(np.any(h < 0))
            gnorm = np.linalg.norm(g, axis=-1)
            scale = 1.0 / np.maximum(gnorm, _TINY)
            vals.append((g * scale[..., None]).reshape(-1))
            margin = gnorm * self.drifts[robots][:, None]
            low = -self.class_k_term(zone.alpha, h, margin) * scale
            low = np.minimum(low, _RECOVERY * self.max_speeds[robots][:, None])
            low[frozen[robots]] = -np.inf
            lo.append(low.reshape(-1))
        if pat.pairs.size:
            unit, low, v = self._pair_rows(points, pat.pairs)
            violated |= v
            vals.append(np.column_stack((unit, -unit)).ravel())
            lo.append(low)
        n_barrier = pat.n_barrier
        hi.append(np.full(n_barrier, np.inf))
        for lim, robots in self._limit_groups:
            G, b = lim.rows_many(poses[robots])
            vals.append(np.ascontiguousarray(G).reshape(-1))
            bound = np.where(frozen[robots][:, None], 0.0, b[None, :]).reshape(-1)
            lo.append(-bound)
            hi.append(bound)
        return np.concatenate(vals), np.concatenate(lo), np.concatenate(hi), violated

    def class_k_term(self, alpha: ClassK, h: ArrayLike, margin: ArrayLike) -> Array:
        """The row's class-K term: ``alpha(h)``, clamped to ``(h - margin) / dt`` when the
        filter knows its period (``margin`` = gradient norm times the drift bound)."""
        h = np.asarray(h, dtype=np.float64)
        a = alpha(h)
        if self.dt is None:
            return a
        return np.minimum(a, (h - np.asarray(margin, dtype=np.float64)) / self.dt)

    # ---- solver management ----------------------------------------------------------

    def _solve_hard(self, pat: _Pattern, vals, lo, hi, q) -> QPResult:
        nv = 2 * self.n
        if pat.hard is None:
            pat.hard = make_pattern_solver(
                self.solver, pat.rows, pat.cols, nv, np.full(nv, 2.0), self.eps
            )
            self.setups += 1
        return pat.hard.solve(vals, lo, hi, q)

    def _solve_soft(self, pat: _Pattern, vals, lo, hi, q) -> QPResult:
        """Barrier rows get slacks ``s >= 0``: ``a.u + s >= l``; limits stay hard."""
        nv, nb = 2 * self.n, pat.n_barrier
        sidx = np.arange(nb)
        vals2 = np.concatenate((vals, np.ones(nb), np.ones(nb)))
        lo2 = np.concatenate((lo, np.zeros(nb)))
        hi2 = np.concatenate((hi, np.full(nb, np.inf)))
        q2 = np.concatenate((q, np.zeros(nb)))
        if pat.soft is None:
            rows2 = np.concatenate((pat.rows, sidx, pat.n_rows + sidx))
            cols2 = np.concatenate((pat.cols, nv + sidx, nv + sidx))
            P2 = np.concatenate((np.full(nv, 2.0), np.full(nb, 2.0 * self.relax_weight)))
            pat.soft = make_pattern_solver(self.solver, rows2, cols2, nv + nb, P2, self.eps)
            self.setups += 1
        return pat.soft.solve(vals2, lo2, hi2, q2)

    # ---- public API -----------------------------------------------------------------

    def filter(
        self, points: ArrayLike, u_nom: ArrayLike, poses: ArrayLike, frozen: ArrayLike | None = None
    ) -> FilterResult:
        """Minimally modify ``u_nom`` ``(N,2)`` so that every constraint holds.

        Args:
            points: ``(N,2)`` controlled points (ahead of the axle for ground robots).
            u_nom: ``(N,2)`` nominal point velocities (non-finite entries count as 0).
            poses: ``(N,3)`` poses (the headings enter the wheel-limit rows).
            frozen: optional ``(N,)`` mask of robots that cannot move (e.g. lost contact):
                their velocity is held at zero, their zone rows are dropped, and the others
                keep their pair rows with them -- a fixed obstacle.
        """
        p = np.asarray(points, dtype=np.float64)
        u0 = np.asarray(u_nom, dtype=np.float64)
        X = np.asarray(poses, dtype=np.float64)
        if p.shape != (self.n, 2) or u0.shape != (self.n, 2) or X.shape != (self.n, 3):
            raise ValueError(
                f"expected points ({self.n},2), u_nom ({self.n},2), poses ({self.n},3); "
                f"got {p.shape}, {u0.shape}, {X.shape}"
            )
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(X))):
            self.counts["braked"] += 1
            return FilterResult(np.zeros((self.n, 2)), "braked", "non-finite state")
        u0 = np.where(np.isfinite(u0), u0, 0.0)
        still = np.zeros(self.n, dtype=bool) if frozen is None else np.asarray(frozen, dtype=bool)
        if still.shape != (self.n,):
            raise ValueError(f"frozen must be a mask of {self.n} robots, got shape {still.shape}")
        u0[still] = 0.0
        candidates = self.pairs_within(p, self.cutoff)
        for _ in range(_MAX_ROUNDS):
            pat = self._pattern_for(p, candidates)
            result = self._solve_pattern(pat, p, u0, X, still)
            if result.status in ("relaxed", "braked"):
                break
            missed = self._outside_violations(p, result.u, candidates, pat)
            if missed.size == 0:
                break
            # constraint generation: a left-out pair would be violated; add it and re-solve
            self._pinned = np.union1d(self._pinned, self._keys(missed))
        else:
            self._pinned = self._keys(candidates)
            pat = self._pattern_for(p, candidates)
            result = self._solve_pattern(pat, p, u0, X, still)
        self.counts[result.status] += 1
        return result

    def _solve_pattern(
        self, pat: _Pattern, p: Array, u0: Array, X: Array, frozen: NDArray[np.bool_]
    ) -> FilterResult:
        vals, lo, hi, violated = self._values(pat, p, X, frozen)
        ok_status = "recovering" if violated else "solved"

        # Fast path: the nominal input already satisfies every row, so it is the optimum.
        A_u0 = _row_values(pat, vals, u0)
        if np.all(A_u0 >= lo) and np.all(A_u0 <= hi):
            return FilterResult(
                u0.copy(), ok_status, "nominal feasible", 0.0, self._active(pat, lo, A_u0)
            )

        q = -2.0 * u0.ravel()
        res = self._solve_hard(pat, vals, lo, hi, q)
        if res.solved:
            u = self._enforce_limits(res.x.reshape(self.n, 2), X, frozen)
            active = self._active(pat, lo, _row_values(pat, vals, u))
            return FilterResult(u, ok_status, res.status, 0.0, active)

        res2 = self._solve_soft(pat, vals, lo, hi, q)
        if (res2.solved or res2.inaccurate) and res2.x is not None:
            nv = 2 * self.n
            slack = float(np.max(res2.x[nv:], initial=0.0))
            u = self._enforce_limits(res2.x[:nv].reshape(self.n, 2), X, frozen)
            active = self._active(pat, lo, _row_values(pat, vals, u))
            if slack <= _NO_SLACK:  # no row relaxed: it solves the hard QP the solver stalled on
                return FilterResult(
                    u, ok_status, f"{res.status}; solved with zero slack", 0.0, active
                )
            return FilterResult(u, "relaxed", res.status, slack, active)
        return FilterResult(np.zeros((self.n, 2)), "braked", res.status)

    def _active(self, pat: _Pattern, lo: Array, rows_u: Array) -> ActiveRows:
        """The robots whose zone, arena or pair rows hold with equality, given every row's
        value ``A u`` at the solution (:func:`_row_values`)."""
        nb = pat.n_barrier
        tight = np.isfinite(lo[:nb]) & (np.abs(rows_u[:nb] - lo[:nb]) <= ACTIVE_TOL)
        f = self._fixed
        n_zone = f["n_zone"]
        zone_tight = tight[:n_zone]
        keep_in = f["zone_row_keep_in"]
        zone = np.zeros(self.n, dtype=bool)
        arena = np.zeros(self.n, dtype=bool)
        zone[f["zone_row_robot"][zone_tight & ~keep_in]] = True
        arena[f["zone_row_robot"][zone_tight & keep_in]] = True
        pair = np.zeros(self.n, dtype=bool)
        pair[pat.pairs[tight[n_zone:nb]].ravel()] = True
        return ActiveRows(zone=zone, arena=arena, pair=pair)

    def _enforce_limits(self, u: Array, poses: Array, frozen: NDArray[np.bool_]) -> Array:
        """Scale all velocities by one common factor if solver tolerance left a limit row
        exceeded; a common factor in (0, 1] keeps every barrier row whose class-K term is
        non-negative (the state is in the safe set)."""
        worst = 1.0
        u = u.copy()
        u[frozen] = 0.0
        for lim, robots in self._limit_groups:
            G, b = lim.rows_many(poses[robots])
            ratio = np.abs(np.einsum("kri,ki->kr", G, u[robots])) / b
            worst = max(worst, float(ratio.max(initial=0.0)))
        return u / worst


def _row_values(pat: _Pattern, vals: Array, u: Array) -> Array:
    """``A u`` for every row of the pattern (``vals`` in COO order, ``u`` ``(N,2)``)."""
    return np.bincount(pat.rows, weights=vals * u.ravel()[pat.cols], minlength=pat.n_rows)


def _group(items: list[tuple[object, int]]) -> list[tuple[object, NDArray[np.int64]]]:
    """Group robot indices by the zone or limit they share, in first-seen order: equal
    (frozen, hashable) objects form one group even when each robot has its own instance,
    so a team of N robots with one kind of limit costs one vectorised row evaluation, not
    N; unhashable objects group by identity."""
    order: dict[object, tuple[object, list[int]]] = {}
    for obj, i in items:
        try:
            key: object = (type(obj), obj)
            hash(key)
        except TypeError:
            key = id(obj)
        order.setdefault(key, (obj, []))[1].append(i)
    return [(obj, np.array(idx, dtype=np.int64)) for obj, idx in order.values()]


class Certificate:
    """An rps-style barrier certificate: a callable that returns the safe commands and keeps
    the safety filter's report of its last call in :attr:`last_result`.

    ``solve(*args)`` returns ``(safe commands, FilterResult or None)``.
    """

    def __init__(self, solve: Callable[..., tuple[Array, FilterResult | None]]) -> None:
        self._solve = solve
        self.last_result: FilterResult | None = None
        functools.update_wrapper(self, solve)

    def __call__(self, *args: object, **kwargs: object) -> Array:
        out, self.last_result = self._solve(*args, **kwargs)
        return out


def unicycle_barrier_certificate(
    flt: SafetyFilter, projection_distance: float = 0.05
) -> Certificate:
    """An rps-style certificate ``f(dxu, x) -> dxu`` around a filter for unicycles.

    ``dxu`` is the Robotarium's ``2xN`` ``[v; w]`` and ``x`` its ``3xN`` poses.  The
    commands are mapped to the velocities of the points ``projection_distance``
    ahead of the axles, filtered, and mapped back.
    """

    def certificate(dxu: Array, x: Array) -> tuple[Array, FilterResult]:
        dxu = np.asarray(dxu, dtype=np.float64)
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[0] != 3 or dxu.shape != (2, x.shape[1]):
            raise ValueError(
                f"dxu must be 2xN and x 3xN with the same N, got {dxu.shape} and {x.shape}"
            )
        poses = x.T
        u = uni_to_si(dxu.T, poses, projection_distance)
        pts = projection_points(poses, projection_distance)
        res = flt.filter(pts, u, poses)
        return si_to_uni(res.u, poses, projection_distance).T, res

    return Certificate(certificate)
