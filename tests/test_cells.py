"""Exact cell geometry (controllers.cells): pieces, orientation, closure, the complete
pruning (against all pairs, and its lemma directly), the run-time check and fallback,
and the figures' polylines drawn from it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from controllers import cells
from controllers.cells import cell_geometry
from robotarium_shim.app.figures import cell_boundary_polylines
from tests.coverage_helpers import drop_candidate_pair

D = (-1.6, 1.6, -1.0, 1.0)
XMIN, XMAX, YMIN, YMAX = D


def psi(q, p, w):
    return ((q[:, None, :] - p[None]) ** 2).sum(-1) / w**2


def owners(q, p, w):
    return psi(q, p, w).argmin(axis=1)


@st.composite
def robot_sets(draw, nmin=2, nmax=40):
    """Robots spread or clustered, weights 3..9 with a few much lighter robots (whose small
    disk cells a coarse raster misses), some possibly outside the arena."""
    n = draw(st.integers(nmin, nmax))
    rng = np.random.default_rng(draw(st.integers(0, 2**31)))
    layout = draw(st.sampled_from(["uniform", "clustered", "outside"]))
    if layout == "uniform":
        p = np.column_stack((rng.uniform(XMIN, XMAX, n), rng.uniform(YMIN, YMAX, n)))
    elif layout == "clustered":
        centres = rng.uniform((-1.2, -0.7), (1.2, 0.7), (3, 2))
        p = centres[rng.integers(0, 3, n)] + rng.normal(0, 0.15, (n, 2))
    else:
        p = rng.uniform((-2.2, -1.5), (2.2, 1.5), (n, 2))
    dist = np.hypot(*(p[:, None] - p[None]).transpose(2, 0, 1))
    assume(np.all(dist[np.triu_indices(n, 1)] > 1e-3))
    w = rng.uniform(3.0, 9.0, n)
    light = rng.random(n) < 0.15
    w[light] = rng.uniform(0.3, 1.0, light.sum())
    return p, w


def closed_loops(pieces, tol=1e-9):
    """Chain pieces by matching end points to start points; return False if any dangles."""
    starts = np.array([bp.start for bp in pieces])
    for bp in pieces:
        if not np.any(np.hypot(*(starts - bp.end).T) <= tol):
            return False
    return True


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robot_sets())
def test_cells_are_closed_oriented_and_tile_the_arena(robots):
    p, w = robots
    geo = cell_geometry(p, w, D)
    assert geo.closure_error <= 1e-9 and geo.area_error <= 1e-9
    assert np.all(geo.areas >= -1e-12)
    area = np.zeros(len(w))
    for i in range(len(w)):
        pieces = geo.cell_boundary(i)
        assert closed_loops(pieces)
        if not pieces:
            continue
        # Shoelace over the sampled boundary (counter-clockwise => positive area).
        pts = [bp.points(0.002) for bp in pieces]
        area[i] = sum(0.5 * np.sum(q[:-1, 0] * q[1:, 1] - q[1:, 0] * q[:-1, 1]) for q in pts)
        for bp in pieces:
            if bp.kind == "arc":
                q = bp.points(0.01)
                np.testing.assert_allclose(np.hypot(*(q - bp.center).T), bp.radius, rtol=1e-9)
    np.testing.assert_allclose(area, geo.areas, atol=2e-4)
    # Ownership on a raster agrees with the exact areas.
    xs = np.linspace(XMIN, XMAX, 321)[:-1] + 0.005
    ys = np.linspace(YMIN, YMAX, 201)[:-1] + 0.005
    X, Y = np.meshgrid(xs, ys)
    q = np.column_stack((X.ravel(), Y.ravel()))
    raster = np.bincount(owners(q, p, w), minlength=len(w)) * 1e-4
    assert np.abs(raster - geo.areas).sum() <= 0.02 * 6.4 + 0.01 * len(w) * 0.01


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robot_sets(nmin=12, nmax=80))
def test_pruning_finds_every_neighbour_pair(robots):
    """Pruned candidates give exactly the all-pairs cells (neighbours, pieces and areas)."""
    p, w = robots
    pruned = cell_geometry(p, w, D, prune=True)
    full = cell_geometry(p, w, D, prune=False)
    assert pruned.pruned and not pruned.fell_back
    assert pruned.neighbors == full.neighbors
    assert pruned.candidate_pairs <= full.candidate_pairs
    np.testing.assert_allclose(pruned.areas, full.areas, atol=1e-12)
    key = np.lexsort
    a = np.column_stack((pruned.arc_inner, pruned.arc_outer, pruned.arc_s))
    b = np.column_stack((full.arc_inner, full.arc_outer, full.arc_s))
    a, b = a[key(a.T[::-1])], b[key(b.T[::-1])]
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(pruned.edge_owner, full.edge_owner)


@settings(max_examples=30, deadline=None)
@given(robot_sets(nmin=5, nmax=60))
def test_pruning_lemma_owner_is_a_member_of_its_block(robots):
    """The lemma behind the pruning: the robot owning a point is a member of its block."""
    p, w = robots
    blocks = cells._make_blocks(p, w, D)
    rng = np.random.default_rng(0)
    q = rng.uniform((XMIN, YMIN), (XMAX, YMAX), (5000, 2))
    b = cells._block_of(blocks, q, D)
    own = owners(q, p, w)
    assert np.all(np.any(blocks.cand[b] == own[:, None], axis=1))


def test_light_robots_small_disk_cells_are_not_missed():
    """docs/maths.md's trap: tiny disk cells of light robots among heavy ones (a coarse raster misses
    them).  Every one is found, with its full circle."""
    rng = np.random.default_rng(2)
    heavy = rng.uniform((XMIN, YMIN), (XMAX, YMAX), (50, 2))
    light = heavy[:10] + rng.normal(0, 0.02, (10, 2))
    p = np.vstack((heavy, light))
    w = np.concatenate((rng.uniform(6, 9, 50), np.full(10, 0.5)))
    geo = cell_geometry(p, w, D)
    full = cell_geometry(p, w, D, prune=False)
    assert geo.neighbors == full.neighbors and not geo.fell_back
    for i in range(50, 60):
        pieces = geo.cell_boundary(i)
        assert pieces and geo.areas[i] > 0
        assert math.isclose(sum(bp.sweep for bp in pieces), 2 * math.pi, rel_tol=1e-9)


def test_check_detects_a_missing_pair_and_falls_back(monkeypatch):
    """Drop one true neighbour pair from the pruned candidates: the closure check catches it
    and the cells are recomputed from all pairs."""
    rng = np.random.default_rng(4)
    p = rng.uniform((XMIN, YMIN), (XMAX, YMAX), (30, 2))
    w = rng.uniform(3, 9, 30)
    full = cell_geometry(p, w, D, prune=False)
    victim = sorted(full.neighbors)[7]
    drop_candidate_pair(monkeypatch, victim)
    broken = cells._build(*cells.validate_inputs(p, w, D), True)
    assert not cells._passes(broken)
    geo = cell_geometry(p, w, D)
    assert geo.fell_back and not geo.pruned
    assert geo.neighbors == full.neighbors
    np.testing.assert_allclose(geo.areas, full.areas, atol=1e-12)


def test_single_robot_owns_the_arena():
    geo = cell_geometry([[0.3, -0.2]], [5.0], D)
    assert geo.arc_s.shape == (0, 2) and geo.neighbors == frozenset()
    assert [bp.edge for bp in geo.cell_boundary(0)] == ["bottom", "right", "top", "left"]
    assert geo.areas[0] == pytest.approx(6.4, abs=1e-12)


def test_bad_inputs_name_the_field():
    with pytest.raises(ValueError, match="positions must have shape"):
        cell_geometry(np.zeros((3, 3)), [1, 2, 3], D)
    with pytest.raises(ValueError, match="weights must be positive"):
        cell_geometry([[0, 0], [1, 0]], [1, -2], D)
    with pytest.raises(ValueError, match="domain must be"):
        cell_geometry([[0, 0], [1, 0]], [1, 2], (1, 0, 0, 1))
    with pytest.raises(ValueError, match="robots 0 and 1 are at the same point"):
        cell_geometry([[0.5, 0.5], [0.5, 0.5]], [1, 2], D)
    geo = cell_geometry([[0, 0], [1, 0]], [1, 2], D)
    with pytest.raises(ValueError, match="i must be a robot index"):
        geo.cell_boundary(2)


@settings(max_examples=25, deadline=None)
@given(robot_sets(nmax=20))
def test_figure_polylines_lie_on_the_exact_boundaries(robots):
    """``cell_boundary_polylines`` draws the exact pieces: every point ties the two robots
    of its piece and no other robot is nearer; one polyline per shared piece."""
    p, w = robots
    lines = cell_boundary_polylines(p, w, D, spacing=0.01)
    geo = cell_geometry(p, w, D)
    assert len(lines) == geo.arc_s.shape[0]
    for k, line in enumerate(lines):
        i, j = geo.arc_inner[k], geo.arc_outer[k]
        d2 = psi(line, p, w)
        scale = d2[:, i]
        np.testing.assert_allclose(d2[:, j], scale, rtol=1e-8, atol=1e-12)
        assert np.all(d2.min(axis=1) >= scale * (1 - 1e-8) - 1e-12)
        assert np.all((line[:, 0] >= XMIN - 1e-9) & (line[:, 0] <= XMAX + 1e-9))
        assert np.all((line[:, 1] >= YMIN - 1e-9) & (line[:, 1] <= YMAX + 1e-9))


def test_broken_block_tables_fall_back(monkeypatch):
    """Blocks that lose members (some even all of them) make pieces go missing and edge
    owners undefined: the check fails and the all-pairs cells are returned."""
    rng = np.random.default_rng(8)
    p = rng.uniform((XMIN, YMIN), (XMAX, YMAX), (25, 2))
    w = rng.uniform(3, 9, 25)
    full = cell_geometry(p, w, D, prune=False)
    original = cells._members

    def forgetful(*args):
        out = original(*args)
        return np.where(np.arange(out.shape[1]) < 1, out, -1)  # keep one member per block

    monkeypatch.setattr(cells, "_members", forgetful)
    geo = cell_geometry(p, w, D)
    assert geo.fell_back
    assert geo.neighbors == full.neighbors
    np.testing.assert_allclose(geo.areas, full.areas, atol=1e-12)


@pytest.mark.parametrize("gap", [2.4e-3, 1e-5, 1e-7])
@pytest.mark.parametrize("prune", [False, True])
def test_tiny_disk_cell_far_from_the_origin(gap, prune):
    """A light robot very close to a heavier one, far from the origin: its cell is a tiny
    disk (radius ~ gap / 8).  Rounding in psi there is far above a relative 1e-12, so the
    pair's own tie must not count as a competitor (a bug hypothesis found)."""
    rng = np.random.default_rng(12)
    others = rng.uniform((XMIN, YMIN), (XMAX, YMAX), (20, 2))
    light = np.array([1.23943402, -0.40958374])
    heavy = light + gap * np.array([0.6, 0.8])
    p = np.vstack((others, light, heavy))
    w = np.concatenate((rng.uniform(3, 9, 20), [0.4583, 3.8568]))
    geo = cell_geometry(p, w, D, prune=prune)
    assert not geo.fell_back
    pieces = geo.cell_boundary(20)
    assert len(pieces) == 1 and pieces[0].neighbor == 21 and pieces[0].kind == "arc"
    assert math.isclose(pieces[0].sweep, 2 * math.pi, rel_tol=1e-12)
    r = 0.4583 * 3.8568 * gap / (3.8568**2 - 0.4583**2)
    assert math.isclose(pieces[0].radius, r, rel_tol=1e-8)
    assert math.isclose(geo.areas[20], math.pi * r * r, rel_tol=1e-6)


# --------------------------------------------------------------------------- warm start

GEOMETRY_FIELDS = ("arc_inner", "arc_outer", "arc_q0", "arc_t", "arc_n", "arc_kappa", "arc_s")
GEOMETRY_FIELDS += ("arc_start", "arc_end", "edge_owner", "edge_side", "edge_start", "edge_end")


def members_of(blocks) -> list[set[int]]:
    return [set(row[row >= 0].tolist()) for row in blocks.cand]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robot_sets(nmin=cells.PRUNE_MIN_ROBOTS, nmax=40), st.integers(0, 2**31))
def test_slack_pools_hold_the_members_of_every_placement_within_the_slack(robots, seed):
    """The warm start's lemma (module docstring): members found with slack Delta contain the
    exact members after every robot moves by up to Delta (here: to the slack's edge, in
    random directions, which is where a pool is tightest)."""
    p, w = robots
    slack = cells.warm_slack(p.shape[0], D)
    pools = members_of(cells._make_blocks(p, w, D, slack))
    rng = np.random.default_rng(seed)
    for _ in range(3):
        angle = rng.uniform(0, 2 * np.pi, p.shape[0])
        moved = p + slack * rng.uniform(0.5, 1.0, (p.shape[0], 1)) * np.column_stack(
            (np.cos(angle), np.sin(angle))
        )
        exact = members_of(cells._make_blocks(moved, w, D))
        assert all(e <= pool for e, pool in zip(exact, pools, strict=True))


def test_warm_started_cells_are_the_cold_cells_and_rebuild_beyond_the_slack():
    """A random walk of 40 robots: every step's warm-started cells are the cells of a fresh
    construction, array for array; the pools are reused while every robot stays within the
    slack of where they were built, and built anew (a 'topology change' the warm start cannot
    prove away) once one robot jumps beyond it."""
    rng = np.random.default_rng(5)
    n = 40
    p = rng.uniform((XMIN + 0.1, YMIN + 0.1), (XMAX - 0.1, YMAX - 0.1), (n, 2))
    w = rng.uniform(3.0, 9.0, n)
    slack = cells.warm_slack(n, D)
    geo = cell_geometry(p, w, D)
    warm = cells.geometry_of_valid(*cells.validate_inputs(p, w, D), warm=True)
    anchors, placed = [], []
    for step in range(12):
        p = p + rng.normal(0.0, 0.15 * slack, p.shape)
        if step == 8:
            p[3] += 3.0 * slack  # beyond the slack: the pools must be rebuilt
        warm = cells.geometry_of_valid(*cells.validate_inputs(p, w, D), warm=warm)
        geo = cell_geometry(p, w, D)
        assert warm.candidates is not None and not warm.fell_back
        for f in GEOMETRY_FIELDS:
            np.testing.assert_array_equal(getattr(warm, f), getattr(geo, f), err_msg=f)
        assert warm.neighbors == geo.neighbors
        anchors.append(warm.candidates.anchor)
        placed.append(p)
    assert anchors[1] is anchors[0]  # reused while within the slack
    assert anchors[8] is not anchors[7]  # rebuilt after the jump, where the robots were then
    np.testing.assert_array_equal(anchors[8], placed[8])


def test_warm_start_needs_the_same_team_and_arena():
    rng = np.random.default_rng(2)
    p = rng.uniform((XMIN, YMIN), (XMAX, YMAX), (20, 2))
    w = rng.uniform(3.0, 9.0, 20)
    warm = cells.geometry_of_valid(*cells.validate_inputs(p, w, D), warm=True)
    cand = warm.candidates
    assert cand.covers(p, w, D)
    assert not cand.covers(p, w * 1.01, D)  # other weights
    assert not cand.covers(p[:-1], w[:-1], D)  # another team
    assert not cand.covers(p, w, (-1.7, 1.6, -1.0, 1.0))  # another arena
