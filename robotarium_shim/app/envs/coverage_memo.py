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
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and bool(np.array_equal(a, b))
    if isinstance(a, GaussianMixture) and isinstance(b, GaussianMixture):
        return all(_same(x, y) for x, y in ((a.means, b.means), (a.covariances, b.covariances),
                                            (a.weights, b.weights)))  # fmt: skip
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return type(a) is type(b) and a == b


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
        if self._args is not None and _same(self._args, (args, kwargs)):
            self.hits += 1
            return self._value  # type: ignore[return-value]
        self.misses += 1
        value = coverage_state(*args, **kwargs)
        self._args, self._value = (_kept(args), _kept(kwargs)), value
        return value
