"""cvxopt's ``coneqp`` for ``min 1/2 x'Px + q'x s.t. Gx <= h`` with ``P = p I``, in numpy.

rps 2.x solves its barrier QP with ``cvxopt.solvers.qp(P, q, G, h)`` at ``reltol = feastol
= 1e-2`` and at most 50 iterations, so its answer is an interior-point iterate, not the
minimiser: reproducing rps means reproducing that iterate.  :func:`solve` runs cvxopt's
algorithm (``cvxopt/coneprog.py``, ``coneqp``, with the default ``kktsolver='chol2'`` of
``cvxopt/misc.py``, ``kkt_chol2``, for a problem whose only cone is the nonnegative
orthant and with no equality constraints) step for step: the same starting point (the
KKT solve with identity scaling, shifted into the cone), the same residuals and stopping
test, Nesterov-Todd scaling, the Mehrotra predictor-corrector with ``sigma = (1 - step +
ds'dz / gap step^2)^3``, the 0.99 step-back, and the same Cholesky reduction of the KKT
system.  The arithmetic is numpy's and LAPACK's instead of cvxopt's BLAS calls, so the
iterates agree to rounding (about 1e-15 relative), not bit for bit;
``tests/test_rps_fast_qp.py`` holds it to cvxopt on random teams and
``bench/startup.py`` to the real rps 2.x's start-ups.  It is about 10 times faster than
calling cvxopt on rps's tiny problems, whose cost is cvxopt's Python-level overhead.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dpotrf, dpotrs

STEP = 0.99
EXPON = 3


def solve(
    p: float,
    q: np.ndarray,
    g: np.ndarray,
    h: np.ndarray,
    reltol: float = 1e-2,
    feastol: float = 1e-2,
    abstol: float = 1e-7,
    maxiters: int = 50,
) -> tuple[np.ndarray, str]:
    """``(x, status)`` as cvxopt's ``qp(p I, q, G, h)`` returns them (``"optimal"`` or
    ``"unknown"``; ``"singular"`` where cvxopt raises or stops on a singular KKT matrix)."""
    m = h.shape[0]
    g = np.ascontiguousarray(g, dtype=np.float64)
    resx0 = max(1.0, math.sqrt(float(q @ q)))
    resz0 = max(1.0, math.sqrt(float(h @ h)))

    def factor(di: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        # kkt_chol2's factor: Gs = W^-1 G, S = Gs' Gs + P, Cholesky of S
        gs = g * di[:, None]
        s = gs.T @ gs
        s.flat[:: s.shape[0] + 1] += p
        c, info = dpotrf(s, lower=1, clean=0)
        return None if info != 0 else (c, gs)

    def kkt(f: tuple[np.ndarray, np.ndarray], di: np.ndarray, x: np.ndarray, z: np.ndarray) -> None:
        # kkt_chol2's solve: z := W^-T z; x += Gs' z; x := S^-1 x; z := Gs x - z
        c, gs = f
        z *= di
        x += gs.T @ z
        x[:] = dpotrs(c, x, lower=1)[0]
        z[:] = gs @ x - z

    ones = np.ones(m)
    c = factor(ones)
    if c is None:
        return np.zeros_like(q), "singular"
    x = -q.copy()
    z = h.copy()
    kkt(c, ones, x, z)
    s = -z
    nrms = math.sqrt(float(s @ s))
    ts = -float(s.min()) if m else 0.0  # max_step: max(-s), exactly
    if ts >= -1e-8 * max(nrms, 1.0):
        s += 1.0 + ts
    nrmz = math.sqrt(float(z @ z))
    tz = -float(z.min()) if m else 0.0
    if tz >= -1e-8 * max(nrmz, 1.0):
        z += 1.0 + tz
    gap = float(s @ z)
    d = di = lmbda = ws3 = None
    for iters in range(maxiters + 1):
        rx = q + p * x
        f0 = 0.5 * (float(x @ rx) + float(x @ q))
        rx += g.T @ z
        resx = math.sqrt(float(rx @ rx))
        rz = s - h
        rz += g @ x
        resz = math.sqrt(float(rz @ rz))
        pcost = f0
        dcost = f0 + float(z @ rz) - gap
        if pcost < 0.0:
            relgap: float | None = gap / -pcost
        elif dcost > 0.0:
            relgap = gap / dcost
        else:
            relgap = None
        pres = max(0.0, resz / resz0)
        dres = resx / resx0
        if (
            pres <= feastol
            and dres <= feastol
            and (gap <= abstol or (relgap is not None and relgap <= reltol))
        ) or iters == maxiters:
            return x, ("unknown" if iters == maxiters else "optimal")
        if iters == 0:
            d = np.sqrt(s / z)
            di = d**-1
            lmbda = np.sqrt(s * z)
        assert d is not None and di is not None and lmbda is not None
        lmbdasq = lmbda * lmbda
        c = factor(di)
        if c is None:
            return x, "singular"
        mu = gap / m
        sigma = eta = 0.0
        step = 1.0
        for i in (0, 1):
            ds = -lmbdasq if i == 0 or ws3 is None else -ws3 - lmbdasq
            ds = ds + sigma * mu
            dx = (-1.0 + eta) * rx
            dz = (-1.0 + eta) * rz
            # f4_no_ir: ds := lmbda o\ ds; dz -= W' ds; KKT solve; ds -= dz
            ds /= lmbda
            dz -= d * ds
            kkt(c, di, dx, dz)
            ds -= dz
            dsdz = float(ds @ dz)
            if i == 0:
                ws3 = ds * dz
            ds /= lmbda
            dz /= lmbda
            t = max(0.0, -float(ds.min()), -float(dz.min()))
            if t == 0:
                step = 1.0
            else:
                step = min(1.0, (1.0 if i == 0 else STEP) / t)
            if i == 0:
                sigma = min(1.0, max(0.0, 1.0 - step + dsdz / gap * step**2)) ** EXPON
                eta = 0.0
        x = x + step * dx
        ds *= step
        dz *= step
        ds += 1.0
        dz += 1.0
        ds *= lmbda
        dz *= lmbda
        ds = np.sqrt(ds)
        dz = np.sqrt(dz)
        d = d * ds
        d /= dz
        di = d**-1
        lmbda = ds * dz
        s = d * lmbda
        z = di * lmbda
        gap = float(lmbda @ lmbda)
    return x, "unknown"  # not reached: the loop returns at iters == maxiters
