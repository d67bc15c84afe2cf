"""Process-wide defaults for new ``Robotarium`` objects, set by ``hetcov robotarium run``.

A script run by the script runner builds its ``Robotarium`` without knowing about
hetcov, so the runner's ``--generation``, ``--backend``, ``--no-figure`` and
``--no-real-time`` options reach the object through these defaults.  Arguments
given to the constructor explicitly (``generation=``, ``backend=``) still win; the
two ``force_*`` switches override the script's ``show_figure`` / ``sim_in_real_time``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from robotarium_shim.rps.generations import GENERATIONS


@dataclass(frozen=True)
class RobotariumDefaults:
    """What a ``Robotarium`` uses for arguments the script did not give.

    Attributes:
        generation: generation when the constructor's ``generation`` is ``"auto"`` and no
            2.x-only keyword was given.
        backend: backend name or factory key when the constructor gets no ``backend``.
        backend_options: keyword arguments for that backend's factory.
        force_no_figure: ignore ``show_figure=True`` (headless runs).
        force_no_real_time: ignore ``sim_in_real_time=True`` (run as fast as possible).
        improved: use hetcov's improved utilities (exact certificates with wheel limits,
            rps's bugs fixed) instead of the generation's own behaviour (``--improved``;
            see :mod:`robotarium_shim.rps.parity`).
        classic_errors: the error dict every classic ``Robotarium`` of this run shares, as
            classic rps shares one (the mutable default of ``RobotariumABC._validate``);
            ``hetcov robotarium run`` gives each run a new one.  None (outside a run, and
            under ``--improved``): each object counts its own errors.
    """

    generation: str = "classic"
    backend: str = "sim"
    backend_options: Mapping[str, Any] = field(default_factory=dict)
    force_no_figure: bool = False
    force_no_real_time: bool = False
    improved: bool = False
    classic_errors: dict | None = None

    def __post_init__(self) -> None:
        if self.generation not in GENERATIONS:
            raise ValueError(
                f"default generation must be 'classic' or '2.x', got {self.generation!r}"
            )
        if not isinstance(self.backend, str):
            raise TypeError(f"default backend must be a backend name, got {self.backend!r}")


_current = RobotariumDefaults()


def current() -> RobotariumDefaults:
    """The defaults in force now."""
    return _current


@contextlib.contextmanager
def using(**changes: Any) -> Iterator[RobotariumDefaults]:
    """Change some defaults for the duration of a ``with`` block (restored on exit)."""
    global _current
    previous = _current
    _current = replace(previous, **changes)
    try:
        yield _current
    finally:
        _current = previous
