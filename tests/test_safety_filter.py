"""Issue 4: the safety filter's cutoff, set-up-once behaviour, closed-loop invariants, fallbacks.

Discretisation tolerance (derived in SafetyFilter's docstring): with ``dt`` set, every row is
``grad h . u >= -min(alpha(h), (h - |grad h| delta) / dt)``, every barrier is convex in the
point, and a unicycle's point ends within ``delta = s w dt^2 / 2 (1 + w dt)`` of ``p + dt u``
(``s`` the speed bound, ``w`` the turn-rate bound).  Then ``h`` cannot go negative from one
step to the next; what remains is the solver's tolerance, ``eps`` (1e-5 m/s on the normalised
rows) times ``dt``, i.e. 3.3e-7 m per step, and it does not accumulate because the next step's
row asks for the deficit back.  The closed-loop tests allow ``TOL = 1e-6`` m.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.safety_filter import (
    ClassK,
    EllipseKeepOut,
    PairBarrier,
    RectangleKeepIn,
    SafetyFilter,
    UnicycleLimits,
    unicycle_barrier_certificate,
)
from controllers.safety_filter_cvxpy import safety_problem
from controllers.unicycle import DifferentialDriveParams, projection_points, si_to_uni, uni_to_si
from tests.episodes import run_episode

TOL = 1e-6
PARAMS = DifferentialDriveParams()
ARENA = RectangleKeepIn(-1.6, 1.6, -1.0, 1.0, ClassK(5.0, "linear"), margin=0.1)


def spread(rng, n, spacing):
    pts = []
    while len(pts) < n:
        p = rng.uniform([-1.45, -0.85], [1.45, 0.85])
        if all(np.linalg.norm(p - q) >= spacing for q in pts):
            pts.append(p)
    pts = np.array(pts)
    theta = rng.uniform(-np.pi, np.pi, n)
    return pts, np.column_stack(
        (pts - 0.05 * np.column_stack((np.cos(theta), np.sin(theta))), theta)
    )


def make_filter(n, D, beta, cutoff="auto", dt=0.033, **kwargs):
    limits = [UnicycleLimits(PARAMS)] * n
    return SafetyFilter([(ARENA,)] * n, limits, PairBarrier(D, beta, cutoff), dt=dt, **kwargs)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(2, 30), st.sampled_from(["cubic", "linear"]))
def test_dropping_far_pairs_does_not_change_the_solution(seed, n, kind):
    rng = np.random.default_rng(seed)
    D = rng.uniform(0.12, 0.3)
    pts, poses = spread(rng, n, D * 1.01)
    u_nom = 2.0 * (rng.uniform(-0.3, 0.3, 2) - pts)
    beta = ClassK(float(rng.uniform(5, 200)), kind)
    cut, full = make_filter(n, D, beta, "auto"), make_filter(n, D, beta, None)
    a, b = cut.filter(pts, u_nom, poses), full.filter(pts, u_nom, poses)
    assert a.status == b.status == "solved"
    np.testing.assert_allclose(a.u, b.u, atol=1e-4)
    assert len(cut.active_pairs(pts)) <= len(full.active_pairs(pts))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from(["cubic", "linear"]))
def test_rows_beyond_the_cutoff_hold_for_every_admissible_velocity(seed, kind):
    """The implied-cutoff argument, checked on the extreme points of the limit polytopes."""
    rng = np.random.default_rng(seed)
    D = float(rng.uniform(0.1, 0.7))
    flt = make_filter(2, D, ClassK(float(rng.uniform(1, 500)), kind))
    d = flt.cutoff * (1 + rng.uniform(0, 0.5))
    direction = rng.normal(size=2)
    direction /= np.linalg.norm(direction)
    pts = np.array([[0.0, 0.0], d * direction])
    poses = np.column_stack((pts, rng.uniform(-np.pi, np.pi, 2)))
    diff = pts[0] - pts[1]
    margin = 2 * d * flt.drifts.sum()
    bound = flt.class_k_term(flt.pair.beta, d * d - D * D, margin)
    G0, b0 = flt.limits[0].rows(poses[0])
    G1, b1 = flt.limits[1].rows(poses[1])
    worst = np.inf
    for _ in range(200):  # random admissible velocities, pushed to the limits toward each other
        u = rng.normal(size=(2, 2))
        u[0] -= diff
        u[1] += diff
        u[0] /= max(np.max(np.abs(G0 @ u[0]) / b0), 1e-12)
        u[1] /= max(np.max(np.abs(G1 @ u[1]) / b1), 1e-12)
        worst = min(worst, 2 * diff @ (u[0] - u[1]) + bound)
    assert worst >= 0
    # and one step at the speed limits straight at each other keeps the pair apart
    s = flt.max_speeds.max()
    assert d - 2 * s * 0.033 > D


def test_the_problem_is_set_up_once_and_updated_in_place():
    rng = np.random.default_rng(0)
    pts, poses = spread(rng, 8, 0.4)
    flt = make_filter(8, 0.3, ClassK(100.0))
    for _ in range(50):
        u_nom = 3.0 * (np.zeros(2) - pts)
        res = flt.filter(pts, u_nom, poses)
        vw = si_to_uni(res.u, poses, 0.05)
        poses = poses + 0.033 * np.column_stack(
            (np.cos(poses[:, 2]) * vw[:, 0], np.sin(poses[:, 2]) * vw[:, 0], vw[:, 1])
        )
        pts = projection_points(poses, 0.05)
    assert flt.setups <= 3  # pattern re-built only when a new pair comes within the cutoff
    assert flt.counts["solved"] == 50


def assert_episodes_stay_safe(seeds) -> None:
    for seed in seeds:
        r = run_episode(seed, steps=500)
        assert r.finite, seed
        assert r.worst_pair >= -TOL, (seed, r.worst_pair)
        assert r.worst_zone >= -TOL, (seed, r.worst_zone)
        assert r.worst_wheel <= 0.99 + 1e-9, (seed, r.worst_wheel)


@pytest.mark.slow
@pytest.mark.parametrize("block", range(4))
def test_random_closed_loop_episodes_stay_safe(block):
    """50 of the 200 episodes: N in 2..30, random zones and gains, adversarial nominals, 500 steps."""
    assert_episodes_stay_safe(range(50 * block, 50 * block + 50))


def test_a_few_closed_loop_episodes_stay_safe():
    """The fast tier's sample of the 200 episodes (other seeds than the slow tier's)."""
    assert_episodes_stay_safe(range(5000, 5008))


@pytest.mark.parametrize("seed", range(6))
def test_infeasible_starts_continue_report_and_recover(seed):
    r = run_episode(1000 + seed, steps=300, start_unsafe=True)
    assert r.finite
    # reported: the filter says it is recovering (or had to relax or brake)
    assert r.statuses["recovering"] + r.statuses["relaxed"] + r.statuses["braked"] > 0
    assert r.final_pair >= -TOL  # the too-close pair has separated


def test_robot_starting_inside_a_zone_is_driven_out():
    hill = EllipseKeepOut(0.7, 0.4, ClassK(500.0))
    flt = SafetyFilter(
        [(ARENA, hill)], [UnicycleLimits(PARAMS)], PairBarrier(0.6, ClassK(100.0)), dt=0.033
    )
    poses = np.array([[0.1, 0.05, 0.3]])
    relaxed = 0
    for _ in range(300):
        pts = projection_points(poses, 0.05)
        res = flt.filter(pts, np.zeros((1, 2)), poses)
        relaxed += res.status in ("recovering", "relaxed", "braked")
        vw = si_to_uni(res.u, poses, 0.05)
        poses = poses + 0.033 * np.column_stack(
            (np.cos(poses[:, 2]) * vw[:, 0], np.sin(poses[:, 2]) * vw[:, 0], vw[:, 1])
        )
    assert relaxed > 0
    assert hill.barrier(projection_points(poses, 0.05)[0])[0][0] >= 0


def test_rps_style_certificate_wraps_the_filter():
    rng = np.random.default_rng(5)
    pts, poses = spread(rng, 6, 0.5)
    flt = make_filter(6, 0.3, ClassK(100.0))
    cert = unicycle_barrier_certificate(make_filter(6, 0.3, ClassK(100.0)))
    dxu = np.vstack((rng.uniform(-0.3, 0.3, 6), rng.uniform(-4, 4, 6)))
    out = cert(dxu, poses.T)
    expected = si_to_uni(flt.filter(pts, uni_to_si(dxu.T, poses, 0.05), poses).u, poses, 0.05).T
    np.testing.assert_allclose(out, expected, atol=1e-9)
    with pytest.raises(ValueError, match="2xN"):
        cert(dxu[:, :3], poses.T)


@settings(max_examples=5, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(100, 130))
def test_working_set_of_large_teams_gives_the_full_solution(seed, n):
    """Constraint generation (N >= 100): the working-set QP's solution satisfies every row of
    every pair, and costs no more than the QP with every pair -- so it is that QP's solution
    (the problem is strictly convex)."""
    rng = np.random.default_rng(seed)
    D = 0.17
    pts, poses = lattice(rng, n)
    # a tight tolerance, so that both solutions are exact to well below what is compared
    flt = make_filter(n, D, ClassK(100.0), eps=1e-9)
    full = make_filter(n, D, ClassK(100.0), cutoff=None, eps=1e-9)
    u_nom = rng.normal(scale=0.3, size=(n, 2)) + 0.5 * (rng.uniform(-1, 1, 2) - pts)
    a = flt.filter(pts, u_nom, poses)
    assert a.status == "solved"
    assert len(flt._pattern.pairs) < len(full.active_pairs(pts)) / 3  # it did leave pairs out
    cost = lambda u: float(np.sum((u - u_nom) ** 2))  # noqa: E731
    # the reference: the all-pairs QP solved by an interior-point method to 1e-12 (OSQP's
    # own all-pairs solution can be up to its tolerance infeasible, and so cheaper).  OSQP
    # is first order: its optimum is good to about 1e-7 of the cost (seen: 3e-7 at n=127).
    best = all_pairs_optimum(full, pts, u_nom, poses)
    assert cost(a.u) <= best * (1 + 1e-6) + 1e-9
    for i, j in full.active_pairs(pts):
        d = pts[i] - pts[j]
        margin = 2 * np.linalg.norm(d) * (full.drifts[i] + full.drifts[j])
        term = full.class_k_term(full.pair.beta, d @ d - D**2, margin)
        assert 2 * d @ (a.u[i] - a.u[j]) + term >= -1e-6


@settings(max_examples=6, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(50, 130))
def test_piqp_back_end_gives_the_optimum_of_a_dense_team(seed, n):
    """PIQP (solver="auto" from 50 robots on): on a dense lattice with many binding rows its
    solution keeps every row and its cost is the interior-point reference's (Clarabel to
    1e-12) within 1e-7 relative; and it lands where OSQP at a tight tolerance lands."""
    rng = np.random.default_rng(seed)
    D = 0.17
    pts, poses = lattice(rng, n)
    flt = make_filter(n, D, ClassK(100.0), solver="auto")
    assert flt.solver == "piqp" and not flt._working_set
    u_nom = rng.normal(scale=0.3, size=(n, 2)) + 0.5 * (rng.uniform(-1, 1, 2) - pts)
    a = flt.filter(pts, u_nom, poses)
    assert a.status == "solved"
    problem, u = safety_problem(flt, pts, u_nom, poses)
    u.value = a.u
    assert max(float(np.max(c.violation())) for c in problem.constraints) <= 1e-8
    cost = float(np.sum((a.u - u_nom) ** 2))
    best = all_pairs_optimum(flt, pts, u_nom, poses)
    assert abs(cost - best) <= 1e-7 * best + 1e-10
    tight = make_filter(n, D, ClassK(100.0), solver="osqp", eps=1e-9).filter(pts, u_nom, poses)
    np.testing.assert_allclose(a.u, tight.u, atol=1e-6)


def test_auto_solver_is_osqp_for_small_teams_and_piqp_for_large_ones():
    assert make_filter(49, 0.17, ClassK(100.0), solver="auto").solver == "osqp"
    assert make_filter(50, 0.17, ClassK(100.0), solver="auto").solver == "piqp"
    with pytest.raises(ValueError, match="solver must be"):
        make_filter(5, 0.17, ClassK(100.0), solver="gurobi")


def all_pairs_optimum(flt, pts, u_nom, poses) -> float:
    """min |u - u_nom|^2 over the filter's rows with every pair (the cvxpy reference
    problem), by CLARABEL to 1e-12."""
    import cvxpy as cp

    problem, _ = safety_problem(flt, pts, u_nom, poses)
    problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    assert problem.status == "optimal"
    return float(problem.value)


def lattice(rng, n):
    s = 0.18
    rows = np.arange(-0.85, 0.85 + 1e-9, s * np.sqrt(3) / 2)
    pts = np.array(
        [(-1.45 + (j + 0.5 * (k % 2)) * s, y) for k, y in enumerate(rows) for j in range(17)]
    )
    pts = pts[np.abs(pts[:, 0]) <= 1.45]
    pts = pts[rng.choice(len(pts), n, replace=False)]
    theta = rng.uniform(-np.pi, np.pi, n)
    return pts, np.column_stack(
        (pts - 0.05 * np.column_stack((np.cos(theta), np.sin(theta))), theta)
    )


def test_active_rows_name_the_binding_zone_pair_and_arena_rows():
    """ActiveRows marks a row active exactly when it holds with equality at the solution:
    checked against the rows evaluated by hand."""
    hill = EllipseKeepOut(a=0.7, b=0.4, alpha=ClassK(500.0))
    D = 0.6
    flt = SafetyFilter(
        [(ARENA, hill), (ARENA,), (ARENA,), (ARENA,)],
        [UnicycleLimits(PARAMS)] * 4,
        PairBarrier(D, ClassK(100.0)),
        dt=0.033,
    )
    # robot 0 just outside the hill's left end driving into it; robots 1 and 2 at the safe
    # distance driving at each other; robot 3 at the arena's keep-in margin driving out.
    points = np.array([[-0.705, 0.0], [0.2, 0.7], [0.8, 0.7], [1.5, -0.6]])
    heading = np.array([0.0, 0.0, np.pi, 0.0])
    poses = np.column_stack(
        (points - 0.05 * np.column_stack((np.cos(heading), np.sin(heading))), heading)
    )
    u_nom = np.array([[0.1, 0.0], [0.1, 0.0], [-0.1, 0.0], [0.1, 0.0]])
    res = flt.filter(points, u_nom, poses)
    assert res.status == "solved"
    assert res.active.zone.tolist() == [True, False, False, False]
    assert res.active.pair.tolist() == [False, True, True, False]
    assert res.active.arena.tolist() == [False, False, False, True]
    # the same robots driving away: nothing binds
    res = flt.filter(points, -u_nom, poses)
    assert not (res.active.zone.any() or res.active.pair.any() or res.active.arena.any())
