"""Quadratic-program back ends for the safety filter.

Each back end solves ``min 1/2 x^T diag(P) x + q^T x  s.t.  lo <= A x <= hi`` for a
fixed sparsity pattern of ``A`` (COO ``rows``, ``cols``), re-used across calls with new
values:

* :class:`OsqpPattern` -- OSQP, set up once per pattern, updated in place and
  warm-started; solved to a loose tolerance and polished, and only if polishing fails
  continued to the tight tolerance.  The control loop's solver.
* :class:`PiqpPattern` -- PIQP, a sparse proximal interior-point method, set up once per
  pattern and updated in place.  For large teams: with many rows binding (a dense swarm,
  every robot at its wheel limits and many pairs at their distance) OSQP's ADMM needs
  hundreds to thousands of iterations and its polish often fails (measured on 200 robots:
  10-70 ms a solve, 3.1e-2 from the exact solution at its loose tolerance), while PIQP
  takes 17-19 iterations whatever binds (5-8 ms, 2e-6 from Clarabel's solution at tight
  tolerances).  ``solver="auto"`` picks it from ``PIQP_FROM`` robots on.
* :class:`CvxoptPattern` -- cvxopt's interior-point QP at tight tolerances.  For where
  OSQP is not installed: the Robotarium provides numpy, scipy, cvxopt and matplotlib,
  so an exported submission uses this one.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

_LOOSE_EPS = 1e-3
_POLISHED_RESIDUAL = 1e-9


@dataclass(frozen=True)
class QPResult:
    """``x`` (None when no solution), whether it is a solution, and the solver's words."""

    x: Array | None
    solved: bool
    inaccurate: bool
    status: str


class OsqpPattern:
    """One OSQP problem for one sparsity pattern."""

    def __init__(
        self, rows, cols, n_var: int, P_diag: Array, eps: float, max_iter: int = 5000
    ) -> None:
        import osqp  # imported here so that the cvxopt path never needs OSQP

        self._osqp = osqp
        self.rows, self.cols, self.n_var = rows, cols, int(n_var)
        self.P_diag = np.asarray(P_diag, dtype=np.float64)
        self.eps = float(eps)
        self.max_iter = int(max_iter)
        self.solver = None
        self.perm: NDArray[np.int64] | None = None
        self.setups = 0
        self._solved = int(osqp.SolverStatus.OSQP_SOLVED)
        self._inaccurate = int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE)

    def _setup(self, vals, lo, hi, q) -> None:
        import scipy.sparse as sp

        m = int(lo.size)
        marker = sp.csc_matrix(
            (np.arange(1, self.rows.size + 1, dtype=np.float64), (self.rows, self.cols)),
            shape=(m, self.n_var),
        )
        self.perm = (marker.data - 1).astype(np.int64)
        A = sp.csc_matrix((vals[self.perm], marker.indices, marker.indptr), shape=(m, self.n_var))
        self.solver = self._osqp.OSQP()
        self.solver.setup(
            sp.diags(self.P_diag, format="csc"), q, A, lo, hi,
            verbose=False, eps_abs=_LOOSE_EPS, eps_rel=_LOOSE_EPS, polishing=True,
            max_iter=self.max_iter, warm_starting=True,
        )  # fmt: skip
        self.setups += 1

    def solve(self, vals: Array, lo: Array, hi: Array, q: Array) -> QPResult:
        if self.solver is None:
            self._setup(vals, lo, hi, q)
        else:
            self.solver.update(q=q, l=lo, u=hi, Ax=vals[self.perm])
        res = self.solver.solve(raise_error=False)
        polished = res.info.status_polish == 1 and res.info.prim_res <= _POLISHED_RESIDUAL
        if res.info.status_val == self._solved and not polished:
            self.solver.update_settings(eps_abs=self.eps, eps_rel=self.eps)
            res = self.solver.solve(raise_error=False)
            self.solver.update_settings(eps_abs=_LOOSE_EPS, eps_rel=_LOOSE_EPS)
        finite = res.x is not None and bool(np.all(np.isfinite(res.x)))
        # "solved inaccurate" met the tolerances only 10x loosened; it is still a solution
        # when its constraint residual is as small as a solved one's must be.
        close_enough = res.info.status_val == self._inaccurate and res.info.prim_res <= self.eps
        return QPResult(
            x=res.x if finite else None,
            solved=finite and (res.info.status_val == self._solved or close_enough),
            inaccurate=finite and res.info.status_val == self._inaccurate,
            status=str(res.info.status),
        )


def _csc_layout(rows, cols, m: int, n_var: int):
    """The CSC structure of a COO pattern and the permutation from COO order to CSC order."""
    import scipy.sparse as sp

    marker = sp.csc_matrix(
        (np.arange(1, rows.size + 1, dtype=np.float64), (rows, cols)), shape=(m, n_var)
    )
    return (marker.data - 1).astype(np.int64), marker.indices, marker.indptr


class PiqpPattern:
    """One PIQP problem for one sparsity pattern (``min 1/2 x^T P x + q^T x, lo <= A x <= hi``).

    Rows with both bounds infinite are written as ``0 . x`` in ``[-1, 1]`` (same pattern, no
    effect), which PIQP would otherwise zero itself and warn about on stdout.
    """

    #: PIQP's tolerances.  At 1e-9 / 1e-10 its solution of dense 50-130 robot teams lay up to
    #: 1e-5 m/s from the exact optimum (Clarabel at 1e-12); at 1e-11 / 1e-12 it lies within
    #: 4e-9, for no measurable time (an interior-point method's last iterations converge
    #: quadratically): 7.8 ms median a solve either way, over 12 such teams.
    EPS_ABS = 1e-11
    EPS_REL = 1e-12

    def __init__(self, rows, cols, n_var: int, P_diag: Array, eps: float) -> None:
        import piqp  # imported here so that the other back ends never need PIQP

        self._piqp = piqp
        self.rows, self.cols, self.n_var = np.asarray(rows), np.asarray(cols), int(n_var)
        self.P_diag = np.asarray(P_diag, dtype=np.float64)
        self.solver = None
        self.layout = None
        self.setups = 0

    def solve(self, vals: Array, lo: Array, hi: Array, q: Array) -> QPResult:
        import scipy.sparse as sp

        piqp = self._piqp
        m = int(lo.size)
        free = ~np.isfinite(lo) & ~np.isfinite(hi)
        if free.any():
            vals = np.where(free[self.rows], 0.0, vals)
            lo = np.where(free, -1.0, lo)
            hi = np.where(free, 1.0, hi)
        if self.layout is None:
            self.layout = _csc_layout(self.rows, self.cols, m, self.n_var)
        perm, indices, indptr = self.layout
        A = sp.csc_matrix((vals[perm], indices, indptr), shape=(m, self.n_var))
        if self.solver is None:
            self.solver = piqp.SparseSolver()
            st = self.solver.settings
            st.verbose = False
            st.eps_abs, st.eps_rel = self.EPS_ABS, self.EPS_REL
            self.solver.setup(sp.diags(self.P_diag, format="csc"), q, None, None, A, lo, hi)
            self.setups += 1
        else:
            self.solver.update(c=q, G=A, h_l=lo, h_u=hi)
        status = self.solver.solve()
        x = np.array(self.solver.result.x, dtype=np.float64)
        finite = bool(np.all(np.isfinite(x)))
        solved = finite and status == piqp.PIQP_SOLVED
        inaccurate = finite and status == piqp.PIQP_MAX_ITER_REACHED
        return QPResult(x if finite else None, solved, inaccurate, str(status).split(".")[-1])


class CvxoptPattern:
    """The same problem solved by cvxopt (dense matrices: meant for small teams)."""

    def __init__(self, rows, cols, n_var: int, P_diag: Array, eps: float) -> None:
        import cvxopt
        import cvxopt.solvers

        self._cvxopt = cvxopt
        self.rows, self.cols, self.n_var = rows, cols, int(n_var)
        self.P_diag = np.asarray(P_diag, dtype=np.float64)
        self.options = {
            "show_progress": False,
            "abstol": 1e-10,
            "reltol": 1e-10,
            "feastol": 1e-10,
            "maxiters": 200,
        }
        self.setups = 0

    def solve(self, vals: Array, lo: Array, hi: Array, q: Array) -> QPResult:
        cvxopt = self._cvxopt
        m = lo.size
        A = np.zeros((m, self.n_var))
        np.add.at(A, (self.rows, self.cols), vals)
        lo_rows, hi_rows = np.isfinite(lo), np.isfinite(hi)
        G = np.vstack((-A[lo_rows], A[hi_rows]))
        h = np.concatenate((-lo[lo_rows], hi[hi_rows]))
        # scale each inequality to unit norm: cvxopt's tolerances are then in common units
        norms = np.maximum(np.linalg.norm(G, axis=1), 1e-12)
        G, h = G / norms[:, None], h / norms
        P = cvxopt.matrix(np.diag(self.P_diag))
        try:
            sol = cvxopt.solvers.qp(
                P, cvxopt.matrix(q), cvxopt.matrix(G), cvxopt.matrix(h), options=self.options
            )
        except (ArithmeticError, ValueError) as exc:  # singular KKT system, rank problems
            return QPResult(None, False, False, f"cvxopt: {exc}")
        x = np.array(sol["x"]).ravel()
        finite = bool(np.all(np.isfinite(x)))
        slack = float(np.max(G @ x - h, initial=-np.inf)) if finite else np.inf
        ok = sol["status"] == "optimal" and finite
        near = finite and sol["status"] == "unknown" and slack <= 1e-7
        return QPResult(x if finite else None, ok or near, False, str(sol["status"]))


def make_pattern_solver(kind: str, rows, cols, n_var: int, P_diag: Array, eps: float):
    """The back end named ``kind`` (``"osqp"``, ``"piqp"`` or ``"cvxopt"``) for one pattern."""
    if kind == "osqp":
        return OsqpPattern(rows, cols, n_var, P_diag, eps)
    if kind == "piqp":
        return PiqpPattern(rows, cols, n_var, P_diag, eps)
    if kind == "cvxopt":
        return CvxoptPattern(rows, cols, n_var, P_diag, eps)
    raise ValueError(f"solver must be 'osqp', 'piqp' or 'cvxopt', got {kind!r}")


#: Team size from which ``solver="auto"`` uses PIQP (see the module docstring).
PIQP_FROM = 50


def resolve_solver(kind: str, n_robots: int) -> str:
    """``kind``, with ``"auto"`` resolved: PIQP from ``PIQP_FROM`` robots on if it is
    installed, else OSQP."""
    if kind != "auto":
        return kind
    if n_robots >= PIQP_FROM and importlib.util.find_spec("piqp") is not None:
        return "piqp"
    return "osqp"
