"""``coverage_state`` that remembers its last result.

Each step, the environment's loop covers the posterior density at the robots' points (for
the reward, cost (17), and the logged plan), and the paper's policy covers the same density
at the same points, rebuilt from the observation, to compute (39).  Given one
:class:`CoverageMemo`, both ask it, and the second call with the same arguments, equal
entry for entry, returns the first call's result instead of computing it again.  Any other
call computes: the memo never changes a result, only whether it is computed twice.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.coverage import CoverageState, coverage_state
from controllers.density import GaussianMixture


def _kept(value: Any) -> Any:
    """``value`` as the memo keeps it: arrays copied (a caller may reuse its buffers)."""
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, list | tuple):
        return tuple(_kept(v) for v in value)
    if isinstance(value, dict):
        return {k: _kept(v) for k, v in value.items()}
    return value  # scalars, strings, None; mixtures are frozen


def _same(a: Any, b: Any) -> bool:
    """Whether two arguments are equal entry for entry (arrays by dtype, shape and values,
    mixtures by their arrays)."""
    if a is b:
        return True
    if isinstance(a, np.ndarray) and isinstance(b, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and bool((a == b).all())
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return False
    if isinstance(a, GaussianMixture) and isinstance(b, GaussianMixture):
        return all(_same(x, y) for x, y in ((a.means, b.means), (a.covariances, b.covariances),
                                            (a.weights, b.weights)))  # fmt: skip
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return type(a) is type(b) and a == b


#: Keywords that change how a result is computed, never the result: ``warm_start`` (the
#: previous step's cells; the warm-started cells are the cold-built ones,
#: tests/test_cells.py), which each caller passes from its own previous step.
RESULT_NEUTRAL = frozenset({"warm_start"})


class CoverageMemo:
    """A drop-in for :func:`~controllers.coverage.coverage_state` with a one-entry memo.

    ``hits`` and ``misses`` count the calls answered from the memo and computed.
    """

    def __init__(self) -> None:
        self._args: tuple[tuple, dict] | None = None
        self._value: CoverageState | None = None
        self.hits = 0
        self.misses = 0

    def __call__(self, *args: Any, **kwargs: Any) -> CoverageState:
        last = self._args
        compared = {k: v for k, v in kwargs.items() if k not in RESULT_NEUTRAL}
        if (
            last is not None
            and len(last[0]) == len(args)
            and last[1].keys() == compared.keys()
            and all(_same(a, b) for a, b in zip(last[0], args, strict=True))
            and all(_same(last[1][k], v) for k, v in compared.items())
        ):
            self.hits += 1
            return self._value  # type: ignore[return-value]
        self.misses += 1
        value = coverage_state(*args, **kwargs)
        self._args, self._value = (_kept(args), _kept(compared)), value
        return value

    def mixture(self, means: Any, covariances: Any) -> GaussianMixture:
        """The density the last call covered, when it has these means and covariances
        (bit for bit; then the next call's check is by identity), else a new one."""
        last = self._args[0][3] if self._args is not None and len(self._args[0]) > 3 else None
        if isinstance(last, GaussianMixture) and last.weights is not None:
            m, c = np.asarray(means, dtype=np.float64), np.asarray(covariances, dtype=np.float64)
            if _same(last.means, m) and _same(last.covariances, c) and (last.weights == 1).all():
                return last
        return GaussianMixture(means, covariances)
