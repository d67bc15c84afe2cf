"""Which behaviour the rps utilities imitate: the script's generation (default) or hetcov's.

By default (parity) every rps utility behaves as the rps generation the running script
uses, flaws included, so a local run predicts what the Robotarium reports: the barrier
certificates solve rps's own QP with rps's loose cvxopt tolerances and let wheel
commands exceed their limits, the transformations cap (classic) or do not cap (2.x)
the turn rate, the controllers use that generation's gains and formulas, and the 2.x
sensors draw their noise from ``np.random`` in rps's order.

``hetcov robotarium run --improved`` (or :func:`robotarium_shim.rps.defaults.using`
with ``improved=True``) switches to hetcov's versions under the same names: exact QPs
with the wheel limits as constraints, rps's bugs fixed, noise-free sensors.  Their
differences are listed in ``utilities/DIFFERENCES.md``.

The generation is the one ``hetcov robotarium run`` detected for the script (classic
outside a run).  A function reads the mode when its factory is called.
"""

from __future__ import annotations

from robotarium_shim.rps import defaults


def improved() -> bool:
    """True when hetcov's improved utilities are in force (``--improved``)."""
    return defaults.current().improved


def generation() -> str:
    """``"classic"`` or ``"2.x"``: the generation whose behaviour parity imitates."""
    return defaults.current().generation


def parity_generation() -> str | None:
    """The generation to imitate, or None under ``--improved``."""
    return None if improved() else generation()
