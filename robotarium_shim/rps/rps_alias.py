"""Make ``import rps...`` resolve to the shim, for one script run, and undo it afterwards.

While an :class:`RpsAlias` is installed, a finder at the front of ``sys.meta_path``
answers every import of ``rps`` or ``rps.<name>``:

============================  ==================================================
``rps``                       :mod:`robotarium_shim.rps`
``rps.robotarium``            :mod:`robotarium_shim.rps.robotarium`
``rps.robotarium_abc``        :mod:`robotarium_shim.rps.robotarium_abc`
``rps.utilities``             :mod:`robotarium_shim.rps.utilities`
``rps.utilities.<module>``    ``robotarium_shim.rps.utilities.<module>`` for the modules
                              in :data:`UTILITY_MODULES`
============================  ==================================================

Given a ``generation`` (what ``hetcov robotarium run`` does in parity mode), each of those
names is instead a view holding exactly the names that generation's rps module has
(:mod:`robotarium_shim.rps.rps_names`): a classic script importing a 2.x-only name gets
the ``ImportError`` real classic gives, and ``rps.utilities.sensors`` (2.x) or
``rps.utilities.barrier_certificates2`` (classic) exist only in their generation.

``rps.examples`` is the folder of examples the running script sits in (the nearest
folder named ``examples`` above it, given as ``examples_dir``), so an official example
that imports a helper beside it (``from rps.examples.state_estimation... import X``)
finds it; its submodules are found by the normal path search below that folder.
Any other ``rps.*`` name fails with :class:`ModuleNotFoundError` naming it.  The
``rps`` modules already in ``sys.modules`` (a real rps imported earlier) are set
aside on install and put back on uninstall, so the process is left as it was.
:meth:`RpsAlias.suspended` lifts the alias for a moment, which is how
``backend="rps"`` reaches the real package during an aliased run.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
from collections.abc import Iterator, Sequence
from types import ModuleType

UTILITY_MODULES = (
    "transformations",
    "misc",
    "controllers",
    "graph",
    "barrier_certificates",
    "barrier_certificates2",
)

_FIXED = {
    "rps": "robotarium_shim.rps",
    "rps.robotarium": "robotarium_shim.rps.robotarium",
    "rps.robotarium_abc": "robotarium_shim.rps.robotarium_abc",
    "rps.utilities": "robotarium_shim.rps.utilities",
}


def shim_module_name(name: str) -> str | None:
    """The shim module standing in for the rps module ``name`` (None if there is none)."""
    if name in _FIXED:
        return _FIXED[name]
    prefix = "rps.utilities."
    if name.startswith(prefix) and name[len(prefix) :] in UTILITY_MODULES:
        return "robotarium_shim.rps.utilities." + name[len(prefix) :]
    return None


def _is_rps(name: str) -> bool:
    return name == "rps" or name.startswith("rps.")


class _ExistingModuleLoader(importlib.abc.Loader):
    """Loads an alias by handing out the already imported shim module."""

    def __init__(self, module: ModuleType) -> None:
        self.module = module
        self.original_spec = module.__spec__

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        return self.module

    def exec_module(self, module: ModuleType) -> None:
        # the import system stamped the alias spec on the module; keep the shim's own
        module.__spec__ = self.original_spec


class _AliasFinder(importlib.abc.MetaPathFinder):
    def __init__(self, examples_dir: str | None = None, generation: str | None = None) -> None:
        self.active = True
        self.examples_dir = examples_dir
        self.generation = generation

    def find_spec(
        self,
        fullname: str,
        path: Sequence[str] | None = None,
        target: ModuleType | None = None,
    ) -> importlib.machinery.ModuleSpec | None:
        if not self.active or not _is_rps(fullname):
            return None
        if self.examples_dir is not None:
            if fullname == "rps.examples":
                spec = importlib.machinery.ModuleSpec(fullname, None, is_package=True)
                spec.submodule_search_locations = [self.examples_dir]
                return spec
            if fullname.startswith("rps.examples."):
                return None  # found below rps.examples.__path__ by the path finder
        target_name = shim_module_name(fullname)
        if self.generation is not None:
            return self._view_spec(fullname, target_name)
        if target_name is None:
            raise ModuleNotFoundError(
                f"No module named {fullname!r}: robotarium_shim provides rps, rps.robotarium, "
                f"rps.robotarium_abc and rps.utilities.{{{', '.join(UTILITY_MODULES)}}} only",
                name=fullname,
            )
        module = importlib.import_module(target_name)
        return importlib.util.spec_from_loader(fullname, _ExistingModuleLoader(module))

    def _view_spec(self, fullname: str, target_name: str | None) -> importlib.machinery.ModuleSpec:
        from robotarium_shim.rps.rps_names import module_view, modules_of

        assert self.generation is not None
        view = None if target_name is None else module_view(fullname, self.generation, target_name)
        if view is None:
            known = fullname in modules_of(self.generation)
            why = (
                "robotarium_shim does not provide it"
                if known
                else f"rps {self.generation} has no such module"
            )
            raise ModuleNotFoundError(f"No module named {fullname!r} ({why})", name=fullname)
        spec = importlib.util.spec_from_loader(
            fullname, _ViewLoader(view), is_package=hasattr(view, "__path__")
        )
        assert spec is not None
        return spec


class _ViewLoader(importlib.abc.Loader):
    """Loads a generation's view module (built ready by :func:`module_view`)."""

    def __init__(self, module: ModuleType) -> None:
        self.module = module

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        return self.module

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to run: the view is complete."""


def _take_rps_modules() -> dict[str, ModuleType]:
    taken = {k: m for k, m in sys.modules.items() if _is_rps(k)}
    for k in taken:
        del sys.modules[k]
    return taken


class RpsAlias:
    """The ``rps`` -> ``robotarium_shim`` alias; use as a context manager or install/uninstall."""

    _active: RpsAlias | None = None

    def __init__(self, examples_dir: str | None = None, generation: str | None = None) -> None:
        self._finder = _AliasFinder(examples_dir, generation)
        self._originals: dict[str, ModuleType] = {}
        self.installed = False

    def install(self) -> None:
        """Start aliasing (at most one alias at a time in a process)."""
        if RpsAlias._active is not None:
            raise RuntimeError("an rps alias is already installed in this process")
        self._originals = _take_rps_modules()
        sys.meta_path.insert(0, self._finder)
        self.installed = True
        RpsAlias._active = self

    def uninstall(self) -> None:
        """Stop aliasing and restore the ``rps`` modules that were there before; idempotent."""
        if not self.installed:
            return
        with contextlib.suppress(ValueError):
            sys.meta_path.remove(self._finder)
        _take_rps_modules()
        sys.modules.update(self._originals)
        self._originals = {}
        self.installed = False
        RpsAlias._active = None

    @contextlib.contextmanager
    def suspended(self) -> Iterator[None]:
        """Inside the block ``import rps...`` finds the real package (or the modules that
        were imported before the alias); the alias comes back afterwards."""
        aliases = _take_rps_modules()
        sys.modules.update(self._originals)
        self._finder.active = False
        try:
            yield
        finally:
            _take_rps_modules()
            sys.modules.update(aliases)
            self._finder.active = True

    def __enter__(self) -> RpsAlias:
        self.install()
        return self

    def __exit__(self, *exc: object) -> None:
        self.uninstall()


def active_alias() -> RpsAlias | None:
    """The alias installed in this process, if any."""
    return RpsAlias._active


@contextlib.contextmanager
def real_rps_importable() -> Iterator[None]:
    """A block in which ``import rps`` means the real package, aliased run or not."""
    alias = active_alias()
    if alias is None:
        yield
    else:
        with alias.suspended():
            yield
