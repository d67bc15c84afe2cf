"""Run an unmodified Robotarium script against the shim (``hetcov robotarium run``).

For the duration of the run, in this process only:

* ``import rps...`` resolves to the shim (:class:`robotarium_shim.rps.rps_alias.RpsAlias`);
* new ``Robotarium`` objects default to the chosen generation and backend, and the
  ``--no-figure`` / ``--no-real-time`` overrides apply (:mod:`robotarium_shim.rps.defaults`);
* the script runs as ``__main__`` (:func:`runpy.run_path`) with its own folder first
  on ``sys.path``, that folder as the working directory, and ``sys.argv`` set to the
  script and its arguments.

Everything is restored afterwards, also when the script fails.

``generation="auto"`` reads the script's source (:mod:`robotarium_shim.rps.detect`): the
names it imports, the attributes it reads and the methods it calls that only one
generation has decide; the decision and its reason go to stderr; a script that uses
names of both is refused (:class:`GenerationError`, naming ``--generation``).  In parity
mode the ``rps`` modules then hold exactly that generation's names, and classic objects
share one error dict for the run, as classic rps's do.
"""

from __future__ import annotations

import contextlib
import os
import runpy
import sys
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from robotarium_shim.rps import defaults
from robotarium_shim.rps.detect import Detection, detect_generation
from robotarium_shim.rps.generations import GENERATIONS
from robotarium_shim.rps.rps_alias import RpsAlias


class GenerationError(ValueError):
    """The script uses names of both rps generations: ``--generation`` must choose."""


def script_generation(path: Path) -> tuple[str, Detection]:
    """The generation ``path`` is written for and the detection behind it.

    Raises:
        GenerationError: it uses names of both generations.
    """
    try:
        found = detect_generation(path.read_text(encoding="utf-8", errors="replace"), str(path))
    except SyntaxError:
        return "classic", Detection("classic")  # runpy reports the syntax error
    if found.generation is None:
        raise GenerationError(
            f"{path.name}: cannot tell which rps generation it is written for: "
            f"{found.reason}; choose one with --generation classic or --generation 2.x"
        )
    return found.generation, found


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
        GenerationError: ``generation="auto"`` and the script uses names of both.
        SystemExit: the script called ``sys.exit``; any exception the script raised.
    """
    path = Path(script).resolve()
    if not path.is_file():
        raise FileNotFoundError(f"no such Robotarium script: {script}")
    if generation == "auto":
        generation, found = script_generation(path)
        print(f"hetcov: running {path.name} as rps {generation}: {found.reason}", file=sys.stderr)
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
        classic_errors=None if improved else {},
    )
    compat = _numpy_aliases() if generation == "classic" else contextlib.nullcontext()
    alias = RpsAlias(examples_folder(path), None if improved else generation)
    with _script_context(path, argv), alias, settings, compat:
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
