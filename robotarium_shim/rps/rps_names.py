"""The names each real rps generation offers a script, and the module views built from them.

``rps_names.json`` (beside this file, printed by ``tests/parity/names.py`` inside a venv
with the real package) lists, for classic (PyPI ``robotarium-python-simulator``) and 2.x
(``robotarium/robotarium_python_simulator``), every module's names and star-import names
and the names of a ``Robotarium`` instance and class.  :func:`module_view` builds, for one
generation, a module holding exactly that module's names (the shim's objects under rps's
names, and the modules and functions rps's own imports leak into it, such as ``np``,
``plt`` or ``comb``), so a classic script that imports a 2.x-only name fails with the
``ImportError`` the real classic gives, and the other way round.
"""

from __future__ import annotations

import functools
import importlib
import json
from pathlib import Path
from types import ModuleType
from typing import Any

#: Names rps's modules leak through their own imports: (module, attribute or None).
LEAKED: dict[str, tuple[str, str | None]] = {
    "np": ("numpy", None),
    "plt": ("matplotlib.pyplot", None),
    "patches": ("matplotlib.patches", None),
    "math": ("math", None),
    "itertools": ("itertools", None),
    "time": ("time", None),
    "warnings": ("warnings", None),
    "random": ("random", None),
    "solvers": ("cvxopt.solvers", None),
    "solver2": ("quadprog", None),
    "comb": ("scipy.special", "comb"),
    "dot": ("cvxopt.blas", "dot"),
    "matrix": ("cvxopt", "matrix"),
    "sparse": ("cvxopt", "sparse"),
    "qp": ("cvxopt.solvers", "qp"),
    "options": ("cvxopt.solvers", "options"),
    "datetime": ("datetime", "datetime"),
    "NDArray": ("numpy.typing", "NDArray"),
    "ABC": ("abc", "ABC"),
    "abstractmethod": ("abc", "abstractmethod"),
    "Optional": ("typing", "Optional"),
    "Line2D": ("matplotlib.lines", "Line2D"),
}
#: Leaked names imported only when a script first reads them (importing pyplot is slow).
LAZY = frozenset(("plt", "patches", "Line2D", "solver2"))
PACKAGES = frozenset(("rps", "rps.utilities", "rps.patch_creation"))


@functools.cache
def names() -> dict[str, Any]:
    """The recorded name tables (``rps_names.json``)."""
    return json.loads((Path(__file__).with_name("rps_names.json")).read_text(encoding="utf-8"))


def modules_of(generation: str) -> dict[str, dict[str, list[str]]]:
    """``{module: {"names": [...], "star": [...]}}`` of ``generation``'s rps."""
    return names()[generation]["modules"]


def robotarium_names(generation: str) -> frozenset[str]:
    """Every attribute name of ``generation``'s ``Robotarium`` (instance, figure, class)."""
    r = names()[generation]["robotarium"]
    return frozenset(r["instance"]) | frozenset(r["with_figure"]) | frozenset(r["class"])


def _leaked(name: str) -> Any:
    module, attribute = LEAKED[name]
    value = importlib.import_module(module)
    return value if attribute is None else getattr(value, attribute)


def _from_utilities(attribute: str) -> Any:
    for module in ("misc", "barrier_certificates", "controllers", "transformations"):
        shim = importlib.import_module(f"robotarium_shim.rps.utilities.{module}")
        if hasattr(shim, attribute):
            return getattr(shim, attribute)
    return None


def _classes(generation: str) -> dict[str, Any]:
    from robotarium_shim.rps import robotarium

    classic, gen2 = robotarium._class_of("classic", False), robotarium._class_of("2.x", False)
    own = gen2 if generation == "2.x" else classic
    return {"Robotarium": own, "RobotariumABC": classic, "ARobotarium": gen2}


def module_view(name: str, generation: str, shim_name: str | None) -> ModuleType | None:
    """``generation``'s module ``name`` built from the shim (None: that rps has no such module).

    Names rps has and the shim does not provide are left out (``tests/test_rps_names.py``
    lists them).
    """
    table = modules_of(generation).get(name)
    if table is None:
        return None
    shim = importlib.import_module(shim_name) if shim_name else None
    view = ModuleType(name, getattr(shim, "__doc__", None))
    if shim is not None:
        view.__file__ = getattr(shim, "__file__", None)
    if name in PACKAGES:
        view.__path__ = []  # a package: its submodules come from the alias's finder
    classes = _classes(generation)
    lazy = {}
    for attribute in table["names"]:
        if attribute in classes:
            setattr(view, attribute, classes[attribute])
        elif attribute == "misc":
            continue  # rps.utilities.misc, bound by the alias (classic's robotarium modules)
        elif attribute in LAZY:
            lazy[attribute] = attribute
        elif shim is not None and hasattr(shim, attribute) and attribute not in LEAKED:
            setattr(view, attribute, getattr(shim, attribute))
        elif attribute in LEAKED:
            try:
                setattr(view, attribute, _leaked(attribute))
            except ImportError:
                continue
        elif (found := _from_utilities(attribute)) is not None:
            setattr(view, attribute, found)  # what rps's modules import from its utilities
    star = [a for a in table["star"] if a in lazy or hasattr(view, a) or a == "misc"]

    def __getattr__(attribute: str) -> Any:  # noqa: N807 - PEP 562 module attribute hook
        if attribute in lazy:
            try:
                value = _leaked(attribute)
            except ImportError:
                raise AttributeError(f"module {name!r} has no attribute {attribute!r}") from None
            setattr(view, attribute, value)
            return value
        if attribute == "misc" and "misc" in table["names"]:
            return importlib.import_module("rps.utilities.misc")
        raise AttributeError(f"module {name!r} has no attribute {attribute!r}")

    view.__getattr__ = __getattr__  # type: ignore[method-assign]
    view.__all__ = star
    return view
