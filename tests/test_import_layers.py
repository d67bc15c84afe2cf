"""The layering (docs/architecture.md): controllers/ and vehicles/ import nothing of the
application or the backends, and the commands import heavy optional packages only when
they use them."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("pymavlink", "cvxpy", "mavsdk", "dask", "distributed", "pettingzoo", "gymnasium")


def imported_modules(folder: str) -> set[str]:
    names: set[str] = set()
    for path in (ROOT / folder).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module)
            elif isinstance(node, ast.Import):
                names.update(a.name for a in node.names)
    return names


@pytest.mark.parametrize("folder", ["controllers", "vehicles"])
def test_lower_layers_import_no_application_or_backend(folder):
    bad = sorted(m for m in imported_modules(folder) if m.split(".")[0] == "robotarium_shim")
    assert bad == []


def test_controllers_import_nothing_above_them():
    bad = sorted(m for m in imported_modules("controllers") if m.split(".")[0] == "vehicles")
    assert bad == []


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--steps", "3", "--quiet", "--out", "{tmp}/run"],
        ["export", "robotarium", "--out", "{tmp}/export"],
    ],
)
def test_commands_import_no_heavy_optional_package(tmp_path, argv):
    args = [a.format(tmp=tmp_path) for a in argv]
    code = (
        "import json, sys\n"
        "from robotarium_shim.app.cli import main\n"
        f"rc = main({args!r})\n"
        f"print('MODULES', json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r})))\n"
        "sys.exit(rc)\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         timeout=300)  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    assert json.loads(run.stdout.split("MODULES ", 1)[1]) == []
