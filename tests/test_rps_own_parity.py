"""hetcov's own parity scripts (``tests/parity/own``) end as the real packages ended them.

Each script exercises one thing third-party scripts do that the official examples do not:
several ``Robotarium`` objects in one process (classic shares one error dict between them,
2.x does not), reading ``r._errors``, classic's live pose array and in-place clipping, an
rps 2.x script that never calls ``debug()`` or reaches it only through ``getattr``, a
script written for either generation, and 2.x start-up drives in which robots are pushed
off their poses.  The oracle is ``tests/parity/data/own_{classic,rps2}.json``, recorded
with ``tests/parity/record.py`` on the real packages (classic: the PyPI package; 2.x: the
repository's commit named in the file, with the start-up drive kept, ``--startup``).  The
lines of issue 23, per ``Robotarium`` object: the same start-up and experiment step counts
(within 1%), the same error counts, final positions within 1 cm, and the report printed
as many times as rps prints it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
PARITY = HERE / "parity"
ROOT = HERE.parent
MARK = "PARITY-RESULT "


def _cases() -> list[tuple[str, str, dict]]:
    out = []
    for folder in ("classic", "rps2"):
        data = json.loads((PARITY / "data" / f"own_{folder}.json").read_text())
        for script, real in data["examples"].items():
            out.append((folder, script, real))
    return out


CASES = _cases()


def run_in_shim(script: Path, startup: bool) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    command = [sys.executable, str(PARITY / "drive.py"), str(script), "--target", "shim"]
    done = subprocess.run(
        command + (["--startup"] if startup else []),
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith(MARK)]
    assert lines, f"no result (exit {done.returncode}): {done.stderr[-2000:]}"
    return json.loads(lines[-1][len(MARK) :])


@pytest.mark.slow
@pytest.mark.parametrize(("folder", "script", "real"), CASES, ids=[f"{f}:{s}" for f, s, _ in CASES])
def test_own_script_ends_as_the_real_rps_ends_it(folder, script, real):
    ours = run_in_shim(PARITY / "own" / folder / script, startup=folder == "rps2")
    assert ours.get("error") == real.get("error"), ours.get("traceback")
    assert ours["finished"] == real["finished"]
    assert ours["reports"] == real["reports"]  # the report printed as often as rps prints it
    assert len(ours["objects"]) == len(real["objects"])
    for mine, theirs in zip(ours["objects"], real["objects"], strict=True):
        for count in ("startup_steps", "steps"):
            assert abs(mine[count] - theirs[count]) <= 0.01 * theirs[count], (count, mine, theirs)
        assert mine["errors"] == theirs["errors"]
        gap = np.linalg.norm(
            np.array(mine["final_poses"])[:2] - np.array(theirs["final_poses"])[:2], axis=0
        )
        assert gap.max() <= 0.01, gap


def test_the_own_scripts_are_all_recorded():
    for folder in ("classic", "rps2"):
        data = json.loads((PARITY / "data" / f"own_{folder}.json").read_text())
        scripts = {p.name for p in (PARITY / "own" / folder).glob("*.py")}
        assert scripts == set(data["examples"]), folder


def _recorded_starts(per_size: int = 3) -> list[tuple[int, int, dict]]:
    data = json.loads((PARITY / "data" / "startup.json").read_text())["starts"]
    out = []
    for n, runs in sorted(data.items(), key=lambda kv: int(kv[0])):
        kept = [(s, r) for s, r in enumerate(runs) if r is not None and r.get("poses") is not None]
        out += [(int(n), seed, run) for seed, run in kept[:per_size]]
    return out


STARTS = _recorded_starts()


@pytest.mark.slow
@pytest.mark.parametrize(("n", "seed", "real"), STARTS, ids=[f"N{n}-seed{s}" for n, s, _ in STARTS])
def test_the_start_up_drive_is_rps_2x_own(n, seed, real):
    """A few of the recorded seeded start-ups (``bench/startup.py`` runs all of them): the
    same step count and the same final poses as the real rps 2.x."""
    sys.path.insert(0, str(PARITY))
    try:
        import startup as recorder
    finally:
        sys.path.remove(str(PARITY))
    ours = recorder.one_start(recorder.robotarium_class("shim"), n, seed, 30000, "shim")
    assert ours["steps"] == real["steps"]
    np.testing.assert_allclose(ours["poses"], real["poses"], atol=1e-6, rtol=0)
