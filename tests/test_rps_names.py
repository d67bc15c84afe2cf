"""The shim's name tables are the real packages' names, and its views serve them.

``robotarium_shim/rps/rps_names.json`` was printed by ``tests/parity/names.py`` inside
each real package; its classic part is checked here against the installed PyPI classic
rps (live), and every name of both tables must be served by the shim's per-generation
module views, except the few listed in ``utilities/DIFFERENCES.md``.
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from robotarium_shim.rps.rps_alias import RpsAlias
from robotarium_shim.rps.rps_names import modules_of, names

ROOT = Path(__file__).resolve().parents[1]

#: What the shim does not serve (utilities/DIFFERENCES.md): module -> names (None: all).
NOT_SERVED = {
    "classic": {"rps.utilities.barrier_certificates2": {"solver2"}},
    "2.x": {
        "rps.patch_creation": None,
        "rps.patch_creation.gternal_patch": None,
        "rps.utilities.sensors": None,
        "rps.utilities": {"sensors"},
        "rps.robotarium": {"simulate_distance_sensors"},
        "rps.robotarium_abc": {"GTERNALRobotPatch", "gternal_patch"},
    },
}


def test_the_classic_table_is_the_pypi_package():
    env = {**os.environ, "MPLBACKEND": "Agg"}
    env.pop("PYTHONPATH", None)
    done = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "parity" / "names.py")],
        capture_output=True, text=True, env=env, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    live = json.loads(done.stdout)
    table = names()["classic"]
    for module, entry in live["modules"].items():
        if "error" in entry:  # barrier_certificates2 needs quadprog, absent here
            continue
        assert entry == table["modules"][module], module
    assert live["robotarium"]["instance"] == table["robotarium"]["instance"]
    assert live["robotarium"]["class"] == table["robotarium"]["class"]


@pytest.mark.parametrize("generation", ["classic", "2.x"])
def test_the_views_serve_every_name_of_the_generation(generation):
    missing = {}
    with RpsAlias(generation=generation):
        for module, entry in modules_of(generation).items():
            try:
                view = importlib.import_module(module)
            except ImportError:
                missing[module] = None
                continue
            lacking = {n for n in entry["names"] if not hasattr(view, n)}
            if lacking:
                missing[module] = lacking
    assert missing == NOT_SERVED[generation]


def test_a_classic_view_refuses_2x_names_and_the_other_way_round():
    with RpsAlias(generation="classic"):
        misc = importlib.import_module("rps.utilities.misc")
        assert hasattr(misc, "at_pose") and not hasattr(misc, "create_at_pose")
        with pytest.raises(ModuleNotFoundError, match="rps classic has no such module"):
            importlib.import_module("rps.utilities.does_not_exist")
    with RpsAlias(generation="2.x"):
        misc = importlib.import_module("rps.utilities.misc")
        assert hasattr(misc, "create_at_position") and not hasattr(misc, "at_pose")
        with pytest.raises(ModuleNotFoundError):
            importlib.import_module("rps.utilities.barrier_certificates2")
