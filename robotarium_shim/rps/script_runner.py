"""Run an unmodified Robotarium script against the shim (``hetcov robotarium run``).

For the duration of the run, in this process only:

* ``import rps...`` resolves to the shim (:class:`robotarium_shim.rps.rps_alias.RpsAlias`);
* new ``Robotarium`` objects default to the chosen generation and backend, and the
  ``--no-figure`` / ``--no-real-time`` overrides apply (:mod:`robotarium_shim.rps.defaults`);
* the script runs as ``__main__`` (:func:`runpy.run_path`) with its own folder first
  on ``sys.path``, that folder as the working directory, and ``sys.argv`` set to the
  script and its arguments.

Everything is restored afterwards, also when the script fails.

``generation="auto"`` looks at the script's source: one that calls ``.debug()`` (the
2.x end-of-run call; classic rps has no such method) runs as 2.x, any other as classic.
A 2.x-only constructor keyword still selects 2.x for that object.
"""

from __future__ import annotations

import contextlib
import os
import re
import runpy
import sys
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from robotarium_shim.rps import defaults
from robotarium_shim.rps.generations import GENERATIONS
from robotarium_shim.rps.rps_alias import RpsAlias

_DEBUG_CALL = re.compile(r"\.\s*debug\s*\(")


def detect_generation(source: str) -> str:
    """``"2.x"`` if ``source`` calls ``.debug(...)`` (outside comments), else ``"classic"``."""
    code = "\n".join(line.split("#", 1)[0] for line in source.splitlines())
    return "2.x" if _DEBUG_CALL.search(code) else "classic"


def examples_folder(script: Path) -> str | None:
    """The nearest folder named ``examples`` above ``script`` (what ``rps.examples`` means
    for it), or None."""
    for folder in script.parents:
        if folder.name == "examples":
            return str(folder)
    return None


@contextlib.contextmanager
def _script_context(script: Path, argv: Sequence[str]) -> Iterator[None]:
    saved_argv, saved_path, saved_cwd = sys.argv[:], sys.path[:], os.getcwd()
    folder = str(script.parent)
    sys.argv = [str(script), *argv]
    sys.path.insert(0, folder)
    os.chdir(folder)
    try:
        yield
    finally:
        os.chdir(saved_cwd)
        sys.path[:] = saved_path
        sys.argv = saved_argv


def run_script(
    script: str | os.PathLike[str],
    argv: Sequence[str] = (),
    *,
    generation: str = "auto",
    backend: str = "sim",
    backend_options: Mapping[str, Any] | None = None,
    no_figure: bool = False,
    no_real_time: bool = False,
    improved: bool = False,
) -> dict[str, Any]:
    """Run the Robotarium script ``script`` against the shim; return its globals.

    Args:
        script: path of the ``.py`` file.
        argv: arguments the script sees in ``sys.argv[1:]``.
        generation: ``"auto"`` (from the source, see the module docstring), ``"classic"``
            or ``"2.x"``: the default generation of the script's ``Robotarium`` objects.
        backend: ``"sim"``, ``"rps"`` (the real rps package) or a registered backend name.
        backend_options: keyword arguments for the backend's factory.
        no_figure: never open the Robotarium figure.
        no_real_time: never pace steps at wall-clock time.
        improved: hetcov's improved utilities instead of the generation's own behaviour
            (:mod:`robotarium_shim.rps.parity`).

    Raises:
        FileNotFoundError: no such script.
        ValueError: unknown generation.
        SystemExit: the script called ``sys.exit``; any exception the script raised.
    """
    path = Path(script).resolve()
    if not path.is_file():
        raise FileNotFoundError(f"no such Robotarium script: {script}")
    if generation == "auto":
        generation = detect_generation(path.read_text(encoding="utf-8", errors="replace"))
    if generation not in GENERATIONS:
        raise ValueError(f"generation must be 'auto', 'classic' or '2.x', got {generation!r}")
    if not isinstance(backend, str) or not backend:
        raise TypeError(f"backend must be a backend name, got {backend!r}")
    settings = defaults.using(
        generation=generation,
        backend=backend,
        backend_options=dict(backend_options or {}),
        force_no_figure=bool(no_figure),
        force_no_real_time=bool(no_real_time),
        improved=bool(improved),
    )
    compat = _numpy_aliases() if generation == "classic" else contextlib.nullcontext()
    with _script_context(path, argv), RpsAlias(examples_folder(path)), settings, compat:
        return runpy.run_path(str(path), run_name="__main__")


@contextlib.contextmanager
def _numpy_aliases() -> Iterator[None]:
    """``np.mat`` for the run of a classic script: classic rps's examples build their
    initial conditions with it, and NumPy 2 removed it (``np.asmatrix`` is the same)."""
    import numpy as np

    name = "mat"
    added = not hasattr(np, name)
    if added:
        setattr(np, name, np.asmatrix)
    try:
        yield
    finally:
        if added:
            delattr(np, name)
