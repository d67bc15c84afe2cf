"""rps 2.x's QP: hetcov's numpy transcription of cvxopt's ``coneqp`` gives cvxopt's iterate.

The oracle is cvxopt itself, called as rps 2.x calls it (``_solve_qp``: ``qp(2I, -2 vhat,
A, b)`` at ``reltol = feastol = 1e-2``, 50 iterations): on random teams the two agree to
1e-9 where cvxopt reports "optimal", and report "no solution" alike otherwise.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from robotarium_shim.rps.utilities import _rps_qp


@st.composite
def problems(draw):
    n = draw(st.integers(2, 12))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    spread = draw(st.sampled_from([0.3, 0.8, 1.4]))  # tight teams: barriers bind
    x = rng.uniform([-spread, -spread / 2], [spread, spread / 2], size=(n, 2)).T
    dxi = rng.uniform(-0.25, 0.25, size=(2, n))
    boundary = draw(st.booleans())
    pairs = _rps_qp._pair_rows(x, 0.17, 100.0, "2.x")
    blocks = [pairs]
    if boundary:
        blocks.append(
            _rps_qp._boundary_rows(x, 0.17, 100.0, np.array([-1.6, 1.6, -1.0, 1.0]), "2.x")
        )
    blocks.append(_rps_qp._octagon_rows(n, 0.2, first_full=not boundary))
    a = np.vstack([b[0] for b in blocks])
    b = np.concatenate([b[1] for b in blocks])
    return n, dxi, a, b


@settings(max_examples=60, deadline=None)
@given(problems())
def test_the_fast_qp_is_cvxopts_iterate(problem):
    n, dxi, a, b = problem
    theirs = _rps_qp.solve_qp_cvxopt(n, dxi, a, b)
    ours = _rps_qp.solve_qp(n, dxi, a, b)
    assert (ours is None) == (theirs is None)
    if theirs is not None:
        np.testing.assert_allclose(ours, theirs, atol=1e-9, rtol=0)


def test_an_infeasible_qp_has_no_solution_in_both():
    a = np.array([[1.0, 0.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.0]])
    b = np.array([-0.1, -0.1])  # x <= -0.1 and x >= 0.1
    dxi = np.zeros((2, 2))
    assert _rps_qp.solve_qp_cvxopt(2, dxi, a, b) is None
    assert _rps_qp.solve_qp(2, dxi, a, b) is None
