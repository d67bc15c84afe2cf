"""Every official rps example, run through the shim, reports what the real rps reported.

The oracle is ``tests/parity/data/{rps2,classic}.json``: what the real packages reported
for the examples in ``tests/parity/upstream/`` under the parity conditions of
``tests/parity/drive.py`` (seed 0, a 2.x team placed on its initial poses, not paced),
recorded by ``tests/parity/record.py`` (``tests/parity/README.md`` says from which
commits and venvs; CI has no GitHub access, so the 2.x package cannot be installed
there).  Each example runs here in a fresh interpreter, copied into a scratch folder
(some examples write files beside themselves), through ``hetcov robotarium run``'s
machinery.  The lines of issue 15:

* a run the real package finished finishes, in at most 1.5 times its steps; a run that
  failed in the real package fails with the same error (an upstream bug stays a bug);
* each error kind (collision, boundary, actuator) is zero or non-zero alike, and within
  20% where non-zero;
* the final poses agree within 1 cm, except for the examples in :data:`POSES_NOT_COMPARED`
  (each with its reason; ``utilities/DIFFERENCES.md`` has the measured gaps).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
PARITY = HERE / "parity"
ROOT = HERE.parent
MARK = "PARITY-RESULT "

#: Examples whose final poses are not held to 1 cm (their reports still are):
POSES_NOT_COMPARED = {
    # the control law feeds on noisy distance readings; the shim's rays round differently,
    # so the noise draws fall on other readings (2.0 cm apart at the end)
    ("2.x", "sensors/distance_sensor_avoidance.py"),
    # the robust differential-drive certificate is hetcov's QP in both modes (18 cm apart)
    ("classic", "barrier_certificates/uni_dd_barriers_with_boundary.py"),
}


def _cases() -> list[tuple[str, str, dict]]:
    out = []
    for generation, name in (("2.x", "rps2"), ("classic", "classic")):
        data = json.loads((PARITY / "data" / f"{name}.json").read_text())
        for example, real in data["examples"].items():
            if real.get("steps") is not None:  # the helper modules build no Robotarium
                out.append((generation, example, real))
    return out


CASES = _cases()


def run_in_shim(folder: Path, example: str) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    done = subprocess.run(
        [sys.executable, str(PARITY / "drive.py"), str(folder / example), "--target", "shim"],
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith(MARK)]
    assert lines, f"no result (exit {done.returncode}): {done.stderr[-2000:]}"
    return json.loads(lines[-1][len(MARK) :])


@pytest.fixture(scope="module")
def examples(tmp_path_factory):
    folder = tmp_path_factory.mktemp("upstream")
    for name in ("rps2", "classic"):
        shutil.copytree(PARITY / "upstream" / name, folder / name / "examples")
    return folder


@pytest.mark.slow
@pytest.mark.parametrize(
    ("generation", "example", "real"), CASES, ids=[f"{g}:{e}" for g, e, _ in CASES]
)
def test_example_reports_what_the_real_rps_reports(generation, example, real, examples):
    folder = examples / ("rps2" if generation == "2.x" else "classic") / "examples"
    ours = run_in_shim(folder, example)
    if real.get("error"):
        assert ours.get("error") == real["error"], ours.get("traceback")
        return
    assert ours.get("error") is None, ours.get("traceback")
    assert ours["finished"] == real["finished"]
    assert ours["steps"] <= 1.5 * real["steps"]
    for kind in ("collision", "boundary", "actuator"):
        theirs, mine = real["errors"][kind], ours["errors"][kind]
        assert (mine == 0) == (theirs == 0), (kind, mine, theirs)
        assert abs(mine - theirs) <= 0.2 * theirs, (kind, mine, theirs)
    if (generation, example) not in POSES_NOT_COMPARED:
        gap = np.linalg.norm(
            np.array(ours["final_poses"])[:2] - np.array(real["final_poses"])[:2], axis=0
        )
        assert gap.max() <= 0.01, gap


def test_the_recorded_data_cover_every_upstream_example():
    for name in ("rps2", "classic"):
        data = json.loads((PARITY / "data" / f"{name}.json").read_text())
        scripts = {
            p.relative_to(PARITY / "upstream" / name).as_posix()
            for p in (PARITY / "upstream" / name).rglob("*.py")
            if p.name != "__init__.py"
        }
        assert scripts == set(data["examples"]), name
        assert len(data["commit"]) == 40
