"""Barrier certificates of ``robotarium_shim.rps.utilities`` against rps.

Classic names against the PyPI rps itself.  rps stops cvxopt at reltol = feastol =
1e-2, so its answers sit up to ~1e-2 m/s away from the QP's optimum; the same rps
function re-run with cvxopt at 1e-8 gives the optimum.  Where that optimum also
satisfies the rows the shim adds (wheel limits, turn cap, octagon), the shim must
equal it (1e-5), and must be within rps's own solver error of rps's loose answer.
The shim's output must always satisfy every row rps states.

2.x names (not on PyPI) against the QP rps 2.x states, written here in cvxpy.
Robust certificates against classic rps's own rows, solved exactly: classic's
``barrier_certificates2`` imports ``quadprog``, which is not installed, its
``create_unicycle_differential_drive_barrier_certificate`` calls a ``solver2`` it
never imports, and the ``_with_boundary`` one uses the loose cvxopt; the test gives
them an exact solver (cvxpy, Clarabel) instead.
"""

import contextlib
import importlib
import io
import sys
import types
import warnings

import cvxpy as cp
import numpy as np
import pytest
import rps.utilities.barrier_certificates as rbc
from cvxopt import matrix, solvers
from hypothesis import given, settings
from hypothesis import strategies as st

from robotarium_shim.rps import defaults
from robotarium_shim.rps.utilities import barrier_certificates as sbc
from robotarium_shim.rps.utilities import barrier_certificates2 as sbc2


@pytest.fixture(autouse=True, scope="module")
def _improved_mode():
    """These are hetcov's exact certificates: the ``--improved`` mode.  The parity mode's
    rps QPs are checked against rps in ``tests/test_rps_parity_mode.py``."""
    with defaults.using(improved=True):
        yield


R_WHEEL, WMAX = 0.016, 12.5
EXACT = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
OCT = np.cos(np.pi / 8)


@contextlib.contextmanager
def cvxopt_tolerance(tol):
    old = dict(solvers.options)
    solvers.options.update(reltol=tol, feastol=tol, abstol=tol / 10, maxiters=200)
    try:
        yield
    finally:
        solvers.options.clear()
        solvers.options.update(old)


def spaced_points(rng, n, spacing, half=(1.3, 0.7)):
    pts = []
    while len(pts) < n:
        p = rng.uniform(-np.array(half), np.array(half))
        if all(np.linalg.norm(p - q) >= spacing for q in pts):
            pts.append(p)
    return np.array(pts).T


def pair_rows_ok(points, u, distance, gain, tol=1e-6):
    """rps's pair rows: -2 (p_i - p_j).(u_i - u_j) <= gain h^3."""
    n = points.shape[1]
    for i in range(n - 1):
        for j in range(i + 1, n):
            e = points[:, i] - points[:, j]
            h = e @ e - distance**2
            assert -2 * e @ (u[:, i] - u[:, j]) <= gain * h**3 + tol


def boundary_rows_ok(points, u, bounds, margin, gain, tol=1e-6):
    """rps's boundary rows: +-u <= 0.4 gain (distance to the edge - margin)^3."""
    x0, x1, y0, y1 = bounds
    x, y = points
    g = 0.4 * gain
    assert np.all(u[1] <= g * (y1 - margin - y) ** 3 + tol)
    assert np.all(-u[1] <= g * (y - y0 - margin) ** 3 + tol)
    assert np.all(u[0] <= g * (x1 - margin - x) ** 3 + tol)
    assert np.all(-u[0] <= g * (x - x0 - margin) ** 3 + tol)


def octagon(u):
    """Projections of each velocity on the eight octagon normals."""
    angles = np.arange(8) * np.pi / 4
    return np.vstack((np.cos(angles), np.sin(angles))).T @ u


def wheels(dxu, base):
    v, w = dxu
    return np.vstack(((2 * v - base * w), (2 * v + base * w))) / (2 * R_WHEEL)


def look_ahead(x, l):
    return x[:2] + l * np.vstack((np.cos(x[2]), np.sin(x[2])))


def point_velocity(dxu, x, l):
    c, s = np.cos(x[2]), np.sin(x[2])
    return np.vstack((c * dxu[0] - l * s * dxu[1], s * dxu[0] + l * c * dxu[1]))


# ------------------------------------------------------------------ classic names

SI_CASES = {
    "create_single_integrator_barrier_certificate": {},
    "create_single_integrator_barrier_certificate_with_boundary": {"boundary": True},
    "create_single_integrator_barrier_certificate2": {},
}
UNI_CASES = {
    "create_unicycle_barrier_certificate": {},
    "create_unicycle_barrier_certificate_with_boundary": {"boundary": True},
    "create_unicycle_barrier_certificate2": {"gain": 500},
}


@pytest.mark.parametrize("name", list(SI_CASES))
@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 7), push=st.floats(0.05, 1.0))
def test_classic_single_integrator_certificates_match_rps(name, seed, n, push):
    rng = np.random.default_rng(seed)
    x = spaced_points(rng, n, 0.2)
    dxi = push * (-x + rng.normal(scale=0.4, size=x.shape))
    theirs = getattr(rbc, name)()
    ours = getattr(sbc, name)()
    loose = np.array(theirs(dxi.copy(), x.copy()))
    with cvxopt_tolerance(1e-8):
        tight = np.array(theirs(dxi.copy(), x.copy()))
    before = dxi.copy()
    got = ours(dxi, x)
    np.testing.assert_array_equal(dxi, before)  # rps scales dxi in place; the shim does not
    pair_rows_ok(x, got, 0.17, 100)
    if SI_CASES[name].get("boundary"):
        boundary_rows_ok(x, got, (-1.6, 1.6, -1.0, 1.0), 0.17 / 2, 100)
    assert ours.last_result.status == "solved"
    assert np.all(octagon(got) <= 0.2 + 1e-9)
    if np.all(octagon(tight) <= 0.2):  # the shim's extra rows: the octagon around |u| = 0.2
        np.testing.assert_allclose(got, tight, atol=1e-5)
        assert np.max(np.abs(got - loose)) <= np.max(np.abs(tight - loose)) + 1e-5


@pytest.mark.parametrize("name", list(UNI_CASES))
@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 7), speed=st.floats(0.0, 0.12))
def test_classic_unicycle_certificates_match_rps(name, seed, n, speed):
    rng = np.random.default_rng(seed)
    x = np.vstack((spaced_points(rng, n, 0.3), rng.uniform(-np.pi, np.pi, n)))
    dxu = np.vstack((rng.uniform(0, speed, n), rng.uniform(-1.5, 1.5, n)))
    theirs = getattr(rbc, name)()
    ours = getattr(sbc, name)()
    loose = np.array(theirs(dxu.copy(), x.copy()))
    with cvxopt_tolerance(1e-8):
        tight = np.array(theirs(dxu.copy(), x.copy()))
    got = ours(dxu, x)
    case = UNI_CASES[name]
    p = look_ahead(x, 0.05)
    u = point_velocity(got, x, 0.05)
    pair_rows_ok(p, u, 0.12 + 0.05, case.get("gain", 100))
    if case.get("boundary"):
        boundary_rows_ok(p, u, (-1.6, 1.6, -1.0, 1.0), 0.17 / 2, 100)
    assert np.all(np.abs(wheels(got, 0.105)) <= 0.99 * WMAX + 1e-9)
    assert np.all(np.abs(got[1]) <= np.pi + 1e-9)
    # rps's optimum satisfies the shim's extra rows in most cases; compare there
    if np.all(np.abs(wheels(tight, 0.105)) <= 0.99 * WMAX) and np.all(np.abs(tight[1]) <= np.pi):
        np.testing.assert_allclose(got, tight, atol=1e-5)
        assert np.max(np.abs(got - loose)) <= np.max(np.abs(tight - loose)) + 1e-5


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 6))
def test_unicycle_certificates_keep_the_wheels_within_limits_for_any_request(seed, n):
    rng = np.random.default_rng(seed)
    x = np.vstack((spaced_points(rng, n, 0.3), rng.uniform(-np.pi, np.pi, n)))
    dxu = np.vstack((rng.uniform(-1, 1, n), rng.uniform(-10, 10, n)))
    for f, base, pd, d, gain in [
        (sbc.create_unicycle_barrier_certificate_with_boundary(), 0.105, 0.05, 0.17, 100),
        (sbc.create_uni_barrier_certificate_with_boundary(), 0.11, 0.03, 0.18, 150),
        (sbc.create_uni_barrier_certificate(), 0.11, 0.05, 0.25, 100),
    ]:
        got = f(dxu, x)
        assert np.all(np.abs(wheels(got, base)) <= 0.99 * WMAX + 1e-9)
        pair_rows_ok(look_ahead(x, pd), point_velocity(got, x, pd), d, gain, tol=1e-6)


def test_violated_pairs_recover_at_least_as_fast_as_rps_asks():
    x = np.array([[0.0, 0.16], [0.0, 0.0]])  # 1 cm closer than the safety radius
    dxi = np.zeros((2, 2))
    got = sbc.create_single_integrator_barrier_certificate2()(dxi, x)
    with cvxopt_tolerance(1e-8):
        tight = np.array(rbc.create_single_integrator_barrier_certificate2()(dxi.copy(), x.copy()))
    assert got[0, 0] < 0 < got[0, 1] and tight[0, 0] < 0 < tight[0, 1]
    e = x[:, 0] - x[:, 1]
    h = e @ e - 0.17**2
    assert -2 * e @ (got[:, 0] - got[:, 1]) <= 1e6 * h**3 + 1e-9  # rps's two-gain row holds
    # the sampled-data row asks to be safe again after one 0.033 s step
    assert 0.16 + 0.033 * (got[0, 1] - got[0, 0]) >= 0.17 - 1e-9


# ------------------------------------------------------------------ 2.x names


def gen2_reference(points, nominal, distance, gain, limit, bounds=None, obstacles=None, extra=None):
    """rps 2.x's single-integrator QP (all octagon faces at limit cos(pi/8)), in cvxpy;
    ``obstacles`` as static disks; ``extra(u)`` adds rows (the shim's wheel rows)."""
    n = points.shape[1]
    u = cp.Variable((2, n))
    rows = []
    for i in range(n - 1):
        for j in range(i + 1, n):
            e = points[:, i] - points[:, j]
            h = e @ e - distance**2
            rows.append(-2 * e @ (u[:, i] - u[:, j]) <= gain * h**3)
    for k in range(8):
        a = np.array([np.cos(k * np.pi / 4), np.sin(k * np.pi / 4)])
        rows.append(a @ u <= limit * OCT)
    if bounds is not None:
        x0, x1, y0, y1 = bounds
        m, g = distance / 2, 0.4 * gain
        rows += [
            u[1] <= g * (y1 - m - points[1]) ** 3,
            -u[1] <= g * (points[1] - y0 - m) ** 3,
            u[0] <= g * (x1 - m - points[0]) ** 3,
            -u[0] <= g * (points[0] - x0 - m) ** 3,
        ]
    for o in [] if obstacles is None else obstacles.T:
        for i in range(n):
            e = points[:, i] - o
            rows.append(-2 * e @ u[:, i] <= gain * (e @ e - distance**2) ** 3)
    if extra is not None:
        rows += extra(u)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(u - nominal)), rows)
    prob.solve(solver=cp.CLARABEL, **EXACT)
    assert prob.status == cp.OPTIMAL
    return u.value


@pytest.mark.parametrize("boundary", [False, True])
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 6), push=st.floats(0.05, 1.0))
def test_2x_single_integrator_certificates_solve_the_2x_qp(boundary, seed, n, push):
    rng = np.random.default_rng(seed)
    x = spaced_points(rng, n, 0.18)
    dxi = push * (-x + rng.normal(scale=0.4, size=x.shape))
    if boundary:
        f = sbc.create_si_barrier_certificate_with_boundary()
        ref = gen2_reference(x, dxi, 0.15, 100.0, 0.2, bounds=(-1.7, 1.7, -1.1, 1.1))
    else:
        f = sbc.create_si_barrier_certificate()
        ref = gen2_reference(x, dxi, 0.15, 100.0, 0.2)
    xs = np.vstack((x, np.zeros(n)))  # 2.x also accepts 3xN states
    np.testing.assert_allclose(f(dxi, xs), ref, atol=1e-5)


def wheel_rows(x, l, base):
    """The shim's wheel rows for unicycles at poses ``x``, in point velocities."""
    c, s = np.cos(x[2]), np.sin(x[2])
    k = base / (2 * l)
    limit = 0.99 * WMAX * R_WHEEL

    def rows(u):
        out = []
        for i in range(x.shape[1]):
            e, ep = np.array([c[i], s[i]]), np.array([-s[i], c[i]])
            for g in (e - k * ep, e + k * ep):
                out += [g @ u[:, i] <= limit, -(g @ u[:, i]) <= limit]
            out += [cp.abs(ep @ u[:, i]) <= l * 0.99 * 2 * 0.2 / 0.11]
        return out

    return rows


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 5), obstacles=st.booleans())
def test_2x_unicycle_certificates_solve_the_2x_qp_with_wheel_rows(seed, n, obstacles):
    rng = np.random.default_rng(seed)
    # Start inside the safe set of both certificates, where the exact QP is what the shim
    # solves: the points 0.05 m ahead of the axles (and the obstacles) at least the larger
    # safety distance, 0.15 + 2 * 0.05, apart.  Centres 0.3 m apart let two points start
    # 0.22 m apart (hypothesis found it), inside the barrier, where the shim deliberately
    # asks for a recovering velocity instead (tests/test_safety_filter.py covers that).
    pts = spaced_points(rng, n + 2, 0.25 + 2 * 0.05 + 1e-3)
    x = np.vstack((pts[:, :n], rng.uniform(-np.pi, np.pi, n)))
    obs = pts[:, n:] if obstacles else None
    dxu = np.vstack((rng.uniform(0, 0.2, n), rng.uniform(-3, 3, n)))
    for f, l, r, gain, bounds in [
        (sbc.create_uni_barrier_certificate(), 0.05, 0.15, 100.0, None),
        (sbc.create_uni_barrier_certificate_with_boundary(), 0.03, 0.12, 150.0, (-1.6, 1.6, -1, 1)),
    ]:
        if bounds is None and obs is not None:
            with pytest.raises(TypeError, match="no obstacles"):
                f(dxu, x, obs)
            continue
        got = f(dxu, x) if obs is None else f(dxu, x, obs)
        p, u_nom = look_ahead(x, l), point_velocity(dxu, x, l)
        ref = gen2_reference(
            p,
            u_nom,
            r + 2 * l,
            gain,
            0.2,
            bounds=bounds,
            obstacles=obs,
            extra=wheel_rows(x, l, 0.11),
        )
        np.testing.assert_allclose(point_velocity(got, x, l), ref, atol=1e-5)


def test_lazy_filters_per_team_size_give_fresh_results():
    rng = np.random.default_rng(5)
    f = sbc.create_si_barrier_certificate_with_boundary()
    cases = []
    for n in (2, 4, 2, 3):
        x = spaced_points(rng, n, 0.2)
        cases.append((x, -x))
    got = [f(dxi, x) for x, dxi in cases]
    fresh = [sbc.create_si_barrier_certificate_with_boundary()(dxi, x) for x, dxi in cases]
    for a, b in zip(got, fresh, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-8)


def test_infeasible_requests_warn_and_stay_finite():
    f = sbc.create_si_barrier_certificate()
    x = np.zeros((2, 2))  # two robots in the same place: the pair row cannot be met
    with pytest.warns(RuntimeWarning, match="create_si_barrier_certificate"):
        got = f(np.zeros((2, 2)), x)
    assert np.all(np.isfinite(got)) and f.last_result.status in ("relaxed", "braked")


@pytest.mark.parametrize(
    ("call", "error", "text"),
    [
        (
            lambda: sbc.create_single_integrator_barrier_certificate(safety_radius=0.1),
            ValueError,
            "at least 0.12",
        ),
        (
            lambda: sbc.create_unicycle_barrier_certificate(magnitude_limit=0.3),
            ValueError,
            "at most 0.2",
        ),
        (lambda: sbc.create_si_barrier_certificate(barrier_gain=-1), ValueError, "barrier_gain"),
        (
            lambda: sbc.create_uni_barrier_certificate(projection_distance="x"),
            TypeError,
            "projection_distance",
        ),
        (
            lambda: sbc.create_uni_barrier_certificate_with_boundary(
                boundary_points=[0, 0.1, 0, 1]
            ),
            ValueError,
            "boundary_points",
        ),
        (
            lambda: sbc.create_si_barrier_certificate()(np.zeros((3, 2)), np.zeros((2, 2))),
            ValueError,
            "dxi",
        ),
        (
            lambda: sbc.create_uni_barrier_certificate()(np.zeros((2, 2)), np.zeros((3, 3))),
            ValueError,
            "one column",
        ),
        (
            lambda: sbc2.create_robust_barriers(max_num_robots=1)(
                np.zeros((2, 2)), np.zeros((3, 2)), np.empty(0)
            ),
            ValueError,
            "max_num_robots",
        ),
    ],
)
def test_bad_arguments(call, error, text):
    with pytest.raises(error, match=text):
        call()


# ------------------------------------------------------------------ robust certificates


def exact_wheel_qp(P, q, G, h):
    """min 1/2 x'Px + q'x s.t. Gx <= h, solved exactly (cvxpy, Clarabel), for rps's
    wheel-speed QPs.  Scaling the objective and each row by positive factors keeps the
    solution; and as these QPs keep every wheel within |x| <= 12.5, a unit row with
    h above 12.5 sqrt(n) cannot bind, so it is dropped (Clarabel dislikes the 1e4-sized
    bounds of far-away pairs)."""
    P, q, G, h = (np.asarray(v, dtype=float) for v in (P, q, G, h))
    q, h = q.ravel(), h.ravel()
    scale = np.abs(P).max()
    P, q = P / scale, q / scale
    norms = np.linalg.norm(G, axis=1)
    G, h = G / norms[:, None], h / norms
    keep = h < 12.5 * np.sqrt(q.size) + 1.0
    x = cp.Variable(q.size)
    prob = cp.Problem(
        cp.Minimize(0.5 * cp.quad_form(x, cp.psd_wrap(P)) + q @ x), [G[keep] @ x <= h[keep]]
    )
    prob.solve(solver=cp.CLARABEL, **EXACT)
    assert prob.status == cp.OPTIMAL, prob.status
    return x.value


def quadprog_stand_in():
    """quadprog.solve_qp (min 1/2 x'Gx - a'x s.t. C'x >= b), exactly."""

    def solve_qp(G, a, C, b, meq=0):
        C = np.asarray(C, dtype=float)
        x = exact_wheel_qp(G, -np.asarray(a, dtype=float), -C.T, -np.asarray(b, dtype=float))
        return (x, None)

    module = types.ModuleType("quadprog")
    module.solve_qp = solve_qp
    return module


def cvxopt_qp_stand_in(P, q, G, h):
    """cvxopt.solvers.qp for the DD-with-boundary certificate, exactly."""
    return {"x": matrix(exact_wheel_qp(P, q, G, h)), "status": "optimal"}


@pytest.fixture(scope="module")
def rps_robust():
    """Classic rps's robust certificates on exact solvers: barrier_certificates2 imports
    quadprog (not installed), the DD certificate uses a solver2 it never imports, and the
    DD-with-boundary one calls cvxopt's qp at rps's loose tolerance."""
    stand_in = quadprog_stand_in()
    saved = {k: sys.modules.get(k) for k in ("quadprog", "rps.utilities.barrier_certificates2")}
    sys.modules["quadprog"] = stand_in
    sys.modules.pop("rps.utilities.barrier_certificates2", None)
    module = importlib.import_module("rps.utilities.barrier_certificates2")
    had_solver, qp = hasattr(rbc, "solver2"), rbc.qp
    rbc.solver2, rbc.qp = stand_in, cvxopt_qp_stand_in
    yield module
    rbc.qp = qp
    if not had_solver:
        del rbc.solver2
    for k, v in saved.items():
        if v is None:
            sys.modules.pop(k, None)
        else:
            sys.modules[k] = v


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 5), m=st.integers(0, 3))
def test_robust_certificates_match_rps(rps_robust, seed, n, m):
    rng = np.random.default_rng(seed)
    pts = spaced_points(rng, n + m, 0.35)
    x = np.vstack((pts[:, :n], rng.uniform(-np.pi, np.pi, n)))
    obs = pts[:, n:] if m else np.empty(0)
    dxu = np.vstack((rng.uniform(-0.2, 0.2, n), rng.uniform(-3, 3, n)))
    with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        theirs = np.asarray(rps_robust.create_robust_barriers()(dxu.copy(), x.copy(), obs))
        theirs_dd = np.asarray(
            rbc.create_unicycle_differential_drive_barrier_certificate()(dxu.copy(), x.copy(), obs)
        )
        theirs_b = np.asarray(
            rbc.create_unicycle_differential_drive_barrier_certificate_with_boundary()(
                dxu.copy(), x.copy()
            )
        )
    # Two independent solvers (OSQP polished, Clarabel) on QPs whose active rows can be nearly
    # dependent: agreement to 1e-4 in v (m/s) and w (rad/s); seen up to 9e-6 rad/s.
    tol = 1e-4
    np.testing.assert_allclose(sbc2.create_robust_barriers()(dxu, x, obs), theirs, atol=tol)
    got_dd = sbc.create_unicycle_differential_drive_barrier_certificate()(dxu, x, obs)
    np.testing.assert_allclose(got_dd, theirs_dd, atol=tol)
    got_b = sbc.create_unicycle_differential_drive_barrier_certificate_with_boundary()(dxu, x)
    np.testing.assert_allclose(got_b, theirs_b, atol=tol)
    assert np.all(np.abs(wheels(got_b, 0.105)) <= WMAX + 1e-7)
