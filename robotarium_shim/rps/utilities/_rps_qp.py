"""The barrier-certificate QPs exactly as each rps generation states and solves them (parity).

rps builds, for single integrators at positions ``x_i`` with nominal velocities ``u_i``::

    min |u - u_hat|^2   s.t.   -2 (x_i - x_j) . (u_i - u_j) <= gain h_ij^3,
                               h_ij = |x_i - x_j|^2 - D^2                       (each pair)
                               +-u_y <= 0.4 gain (edge distance - D/2)^3, +-u_x likewise
                                                                   (``_with_boundary``)
                               rps 2.x: the octagon rows a_k . u_i <= limit (cos(pi/8))

and hands it to cvxopt with rps's settings: ``reltol = feastol = 1e-2`` and at most 50
iterations, so the answer is an interior-point iterate that may violate the rows by up
to 1e-2 and is not the exact minimiser.  The unicycle certificates map commands to the
point ``projection_distance`` ahead, solve that, and map back; nothing bounds the wheel
speeds, so the Robotarium's actuator warnings come out as rps gives them.

The rows here are rps's in rps's order, with the same arithmetic, so cvxopt sees the
same problem and returns the same iterate.  Differences of the two generations: classic
scales the nominal velocities to ``magnitude_limit`` before solving and has no speed
rows, passes every QP to cvxopt whatever its status, and its unicycle certificate keeps
``safety_radius + projection_distance``; 2.x has the octagon, returns zeros with a
warning when cvxopt does not report "optimal", passes a single robot through unchanged,
and keeps ``safety_radius + 2 projection_distance``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np

from robotarium_shim.rps.utilities import _coneqp
from robotarium_shim.rps.utilities._certificates import _finite, _obstacle_points, _same_robots
from robotarium_shim.rps.utilities._checks import FloatArray, as_matrix

#: cvxopt settings both rps generations use (set there globally at import).
RPS_CVXOPT_OPTIONS = {"show_progress": False, "reltol": 1e-2, "feastol": 1e-2, "maxiters": 50}
CONEQP_OPTIONS = {"reltol": 1e-2, "feastol": 1e-2, "maxiters": 50}

_C8 = np.cos(np.pi / 8)
_S2 = 1 / np.sqrt(2)
#: rps 2.x's octagon: row directions, and whether the bound is ``limit`` or ``limit cos(pi/8)``.
_OCTAGON = np.array(
    [[1, 0], [_S2, _S2], [0, 1], [-_S2, _S2], [-1, 0], [-_S2, -_S2], [0, -1], [_S2, -_S2]]
)


def cvxopt_qp(h_matrix: FloatArray, f: FloatArray, a: FloatArray, b: FloatArray, sparse_h: bool):
    """cvxopt's ``qp(H, f, A, b)`` with rps's options; returns cvxopt's solution dict."""
    from cvxopt import matrix, solvers, sparse

    h = sparse(matrix(h_matrix)) if sparse_h else matrix(h_matrix)
    return solvers.qp(h, matrix(f), matrix(a), matrix(b), options=dict(RPS_CVXOPT_OPTIONS))


def solve_qp(n: int, vhat: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray | None:
    """rps 2.x's ``_solve_qp``: ``min |v - vhat|^2 s.t. A v <= b`` for ``n`` robots.

    ``vhat`` is ``2xn`` (or any shape with ``2n`` entries, read column-major as rps does).
    Returns the ``2xn`` solution, or None when cvxopt would fail or not report "optimal".
    The iterate is cvxopt's, computed by :mod:`._coneqp` (cvxopt's algorithm in numpy,
    the same iterate to rounding, about ten times less overhead on these small problems).
    """
    vhat = np.asarray(vhat, dtype=np.float64)
    q = -2.0 * vhat.reshape(-1, order="F")
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b)) and np.all(np.isfinite(q))):
        return None  # cvxopt's iterates would not be finite: rps 2.x gets no solution
    x, status = _coneqp.solve(2.0, q, a, b, **CONEQP_OPTIONS)
    if status != "optimal":
        return None
    return np.reshape(x, (2, n), order="F")


def solve_qp_cvxopt(n: int, vhat: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray | None:
    """:func:`solve_qp` by cvxopt itself, as rps 2.x calls it (the reference; ``bench/startup.py
    --solver cvxopt`` and the tests compare the two)."""
    vhat = np.asarray(vhat, dtype=np.float64)
    try:
        sol = cvxopt_qp(
            2.0 * np.eye(2 * n),
            -2.0 * vhat.reshape(-1, order="F"),
            np.asarray(a, dtype=np.float64),
            np.asarray(b, dtype=np.float64),
            sparse_h=True,
        )
    except Exception:  # noqa: BLE001 - rps 2.x treats any solver failure as "no solution"
        return None
    if sol["status"] != "optimal":
        return None
    return np.reshape(np.array(sol["x"]), (2, n), order="F")


def _pair_rows(x: FloatArray, radius: float, gain: float, generation: str):
    n = x.shape[1]
    i, j = np.triu_indices(n, 1)
    diff = x[:, i] - x[:, j]
    if generation == "classic":
        h = (diff[0] * diff[0] + diff[1] * diff[1]) - np.power(radius, 2)
    else:  # rps 2.x: np.dot per pair, then a scalar cube
        h = np.array([np.dot(diff[:, k], diff[:, k]) - radius**2 for k in range(i.size)])
    a = np.zeros((i.size, 2 * n))
    rows = np.arange(i.size)
    a[rows, 2 * i] = -2 * diff[0]
    a[rows, 2 * i + 1] = -2 * diff[1]
    a[rows, 2 * j] = 2 * diff[0]
    a[rows, 2 * j + 1] = 2 * diff[1]
    if generation == "classic":
        return a, gain * np.power(h, 3)
    return a, np.array([gain * (hk**3) for hk in h])


def _boundary_rows(x: FloatArray, radius: float, gain: float, bp: FloatArray, generation: str):
    """Four rows per robot in rps's order: +y, -y, +x, -x walls."""
    n = x.shape[1]
    a = np.zeros((4 * n, 2 * n))
    b = np.zeros(4 * n)
    k = np.arange(n)
    a[4 * k, 2 * k + 1] = 1
    a[4 * k + 1, 2 * k + 1] = -1
    a[4 * k + 2, 2 * k] = 1
    a[4 * k + 3, 2 * k] = -1
    half = radius / 2
    if generation == "classic":
        low_y = -bp[2] - half + x[1]
        low_x = -bp[0] - half + x[0]
    else:
        low_y = x[1] - bp[2] - half
        low_x = x[0] - bp[0] - half
    for m in range(n):  # scalar cubes, as rps evaluates them
        b[4 * m] = 0.4 * gain * (bp[3] - half - x[1, m]) ** 3
        b[4 * m + 1] = 0.4 * gain * low_y[m] ** 3
        b[4 * m + 2] = 0.4 * gain * (bp[1] - half - x[0, m]) ** 3
        b[4 * m + 3] = 0.4 * gain * low_x[m] ** 3
    return a, b


def _octagon_rows(n: int, limit: float, first_full: bool):
    a = np.zeros((8 * n, 2 * n))
    b = np.full(8 * n, limit * _C8)
    for k in range(n):
        a[8 * k : 8 * k + 8, 2 * k : 2 * k + 2] = _OCTAGON
        if first_full:
            b[8 * k] = limit
    return a, b


def si_certificate(
    generation: str,
    safety_radius: float,
    barrier_gain: float,
    magnitude_limit: float,
    boundary_points: FloatArray | None,
    func: str,
) -> Callable[[FloatArray, FloatArray], FloatArray]:
    """rps's single-integrator certificate ``f(dxi, x)`` of ``generation`` (see the module)."""
    bp = None if boundary_points is None else np.asarray(boundary_points, dtype=np.float64)

    def barrier_certificate(dxi: FloatArray, x: FloatArray) -> FloatArray:
        dxi = np.array(as_matrix(func, "dxi", dxi, rows=2, meaning="2xN velocities"))
        x = as_matrix(func, "x", x, min_rows=2, meaning="2xN positions")[:2]
        _same_robots(func, dxi, x, "dxi", "x")
        _finite(func, dxi, x)
        n = dxi.shape[1]
        if (generation == "2.x" and n < 2) or n == 0:
            return dxi
        blocks = [_pair_rows(x, safety_radius, barrier_gain, generation)]
        if bp is not None:
            blocks.append(_boundary_rows(x, safety_radius, barrier_gain, bp, generation))
        if generation == "2.x":
            blocks.append(_octagon_rows(n, magnitude_limit, first_full=bp is None))
        else:
            norms = np.linalg.norm(dxi, 2, 0)
            fast = norms > magnitude_limit
            dxi[:, fast] *= magnitude_limit / norms[fast]
        a = np.vstack([blk[0] for blk in blocks])
        b = np.concatenate([blk[1] for blk in blocks])
        if generation == "2.x":
            vnew = solve_qp(n, dxi, a, b)
            if vnew is None:
                warnings.warn(f"{func}: QP failed. Commanding zero velocities.", stacklevel=2)
                return np.zeros((2, n))
            return vnew
        sol = cvxopt_qp(
            2 * np.identity(2 * n), -2 * dxi.reshape(2 * n, order="F"), a, b, bp is None
        )
        return np.reshape(np.array(sol["x"]), (2, n), order="F")

    return barrier_certificate


def unicycle_certificate(
    generation: str,
    si_barrier: Callable[[FloatArray, FloatArray], FloatArray],
    projection_distance: float,
    func: str,
    obstacles_allowed: bool,
) -> Callable[..., FloatArray]:
    """rps's unicycle certificate: map to the look-ahead points, ``si_barrier``, map back.

    2.x's ``_with_boundary`` version appends obstacle points as extra still robots.
    """
    from robotarium_shim.rps import defaults
    from robotarium_shim.rps.utilities.transformations import (
        create_si_to_uni_mapping,
        create_uni_to_si_dynamics,
        create_uni_to_si_mapping,
    )

    with defaults.using(generation=generation):  # that generation's maps and rounding
        if generation == "classic":
            si_to_uni, uni_to_si_states = create_si_to_uni_mapping(
                projection_distance=projection_distance, angular_velocity_limit=np.pi
            )
            uni_to_si = create_uni_to_si_dynamics(projection_distance=projection_distance)
        else:
            si_to_uni, uni_to_si_states = create_si_to_uni_mapping(
                projection_distance=projection_distance
            )
            uni_to_si = create_uni_to_si_mapping(projection_distance=projection_distance)[0]

    def barrier_unicycle(dxu: FloatArray, x: FloatArray, obstacles: object = None) -> FloatArray:
        dxu = as_matrix(func, "dxu", dxu, rows=2, meaning="2xN [v; w]")
        x = as_matrix(func, "x", x, rows=3, meaning="3xN [x; y; theta]")
        _same_robots(func, dxu, x, "dxu", "x")
        _finite(func, dxu, x)
        if obstacles is not None and not obstacles_allowed:
            raise TypeError(f"{func}: this certificate takes no obstacles")
        points = _obstacle_points(func, obstacles)
        n = dxu.shape[1]
        if (generation == "2.x" and n < 2) or n == 0:
            return np.array(dxu)
        xi = uni_to_si_states(x)
        dxi = uni_to_si(dxu, x)
        if points.shape[1] > 0:
            xi = np.hstack((xi, points))
            dxi = np.hstack((dxi, np.zeros((2, points.shape[1]))))
        if generation == "2.x":
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                safe = si_barrier(dxi, xi)
            if any("QP failed" in str(w.message) for w in caught):
                warnings.warn(
                    f"{func}: Safety QP failed. Commanding zero velocities.", stacklevel=2
                )
                return np.zeros((2, n))
        else:
            safe = si_barrier(dxi, xi)
        return si_to_uni(safe[:, :n], x)

    return barrier_unicycle
