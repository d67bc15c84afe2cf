"""Print, as JSON, the names a real rps package offers a script (the shim's name tables).

    python tests/parity/names.py                 # in a venv with one real rps installed

For each module of the installed rps: the names ``dir()`` lists (dunder names left out)
and the names ``from module import *`` brings.  For its ``Robotarium``: the attributes of
an instance built without a figure, the extra ones an instance with a figure has, and the
class attributes.  ``robotarium_shim/rps/rps_names.json`` holds this output for both
generations (classic: the PyPI package; 2.x: the repository's commit named there);
``tests/test_rps_names.py`` checks the classic part against the installed PyPI package.
This file imports nothing of hetcov, so it runs in a venv with only the real rps.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import json
import os
import sys

os.environ.setdefault("MPLBACKEND", "Agg")

MODULES = (
    "rps",
    "rps.robotarium",
    "rps.robotarium_abc",
    "rps.utilities",
    "rps.utilities.transformations",
    "rps.utilities.misc",
    "rps.utilities.controllers",
    "rps.utilities.graph",
    "rps.utilities.barrier_certificates",
    "rps.utilities.barrier_certificates2",
    "rps.utilities.sensors",
    "rps.patch_creation",
    "rps.patch_creation.gternal_patch",
)


def module_names(module: object) -> dict[str, list[str]]:
    names = sorted(n for n in dir(module) if not (n.startswith("__") and n.endswith("__")))
    star = getattr(module, "__all__", None)
    if star is None:
        star = [n for n in names if not n.startswith("_")]
    return {"names": names, "star": sorted(star)}


def instance_names(cls: type, figure: bool) -> list[str]:
    import numpy as np

    gen2 = hasattr(cls, "debug")
    kwargs = {"number_of_robots": 2, "show_figure": figure, "sim_in_real_time": False}
    kwargs["initial_conditions"] = np.array([[0.0, 0.5], [0.0, 0.0], [0.0, 0.0]])
    if gen2:
        kwargs["skip_initialization"] = True
    with contextlib.redirect_stdout(io.StringIO()):
        r = cls(**kwargs)
        r.get_poses()
        r.step()
    return sorted(n for n in dir(r) if not (n.startswith("__") and n.endswith("__")))


def main() -> int:
    import numpy as np

    np.random.seed(0)  # noqa: NPY002 - rps's global stream
    out: dict[str, object] = {"modules": {}}
    for name in MODULES:
        try:
            module = importlib.import_module(name)
        except ImportError as exc:
            out["modules"][name] = {"error": f"{type(exc).__name__}: {exc}"}
            continue
        out["modules"][name] = module_names(module)
    cls = importlib.import_module("rps.robotarium").Robotarium
    plain = instance_names(cls, figure=False)
    try:
        shown = instance_names(cls, figure=True)
    except TypeError as exc:  # classic rps on a matplotlib newer than 3.7 cannot draw
        shown = [f"error: {exc}"]
    out["robotarium"] = {
        "instance": plain,
        "with_figure": sorted(set(shown) - set(plain)),
        "class": sorted(n for n in dir(cls) if not (n.startswith("__") and n.endswith("__"))),
    }
    json.dump(out, sys.stdout, indent=1, sort_keys=True)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
