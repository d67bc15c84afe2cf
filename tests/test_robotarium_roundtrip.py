"""Issue 22's acceptance: the Robotarium round trip simulated end to end (slow tier).

Export, run the flat folder under the real PyPI rps with only the Robotarium's libraries in a
scratch working folder (tests/parity/record_return.py), collect the .npy files with stdout as
log.txt, and run `hetcov robotarium results` on them; the same on a run of the real rps 2.x
recorded from the public repository (tests/parity/data/robotarium_return_2x, recorded by the
same script, tests/parity/README.md); a run killed after 300 steps; `hetcov run --video`.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from robotarium_shim.app.cli import main as cli  # noqa: E402
from robotarium_shim.app.figures import FIGURES  # noqa: E402
from robotarium_shim.app.metrics import compute_metrics  # noqa: E402
from robotarium_shim.app.runlog import RunLog  # noqa: E402
from robotarium_shim.app.scenario_io import load_scenario  # noqa: E402
from tests.parity.record_return import returned_files, run_submission  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RECORDED_2X = ROOT / "tests" / "parity" / "data" / "robotarium_return_2x"

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def submission(tmp_path_factory) -> tuple[Path, str]:
    """The paper export made by the command line, and what it printed (its check run and
    the experiment form)."""
    out = tmp_path_factory.mktemp("export") / "submission"
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        assert cli(["export", "robotarium", "--out", str(out)]) == 0
    return out, text.getvalue()


def results(folder: Path, out: Path, *extra: str) -> tuple[dict, dict]:
    assert cli(["robotarium", "results", str(folder), "--out", str(out), "--quiet", *extra]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    return metrics, json.loads((out / "sim_vs_real.json").read_text())


def assert_figures(out: Path) -> None:
    for name in [n for n, _ in FIGURES] + ["sim_vs_real.png"]:
        assert (out / name).stat().st_size > 10_000, name


def test_export_prints_the_experiment_form(submission):
    printed = submission[1]
    form = printed.split("the Robotarium's experiment form:\n", 1)[1].splitlines()
    assert form[0] == "  number of robots: 5" and form[2] == "  main file: main.py"
    checked = re.search(r"approximately (\d+) real seconds", printed)
    drives = re.search(r"(\d+)-(\d+) steps in 3 simulated starts", form[1])
    assert checked and drives, form[1]
    drive = int(drives.group(2))
    assert form[1].startswith(
        f"  estimated duration: {int(checked.group(1)) + drive * 0.033:.0f} s"
    )
    # the real 2.x start-up of the recorded run (unseeded) took a count of the same order
    real = re.search(
        r"took approximately ([\d.]+) real seconds", (RECORDED_2X / "log.txt").read_text()
    )
    real_drive = float(real.group(1)) / 0.033 - 300
    assert 100 < real_drive < 3 * drive


def test_classic_round_trip_under_the_pypi_rps(submission, tmp_path):
    assert run_submission(submission[0], tmp_path / "run") == 0
    returned = returned_files(tmp_path / "run", tmp_path / "returned")
    out = tmp_path / "out"
    m, c = results(returned, out)
    assert m["completed"] is True and m["steps"] == 1000 and m["collisions"] == 0
    log = RunLog.from_arrays(np.load(out / "trajectory.npz"))
    again = compute_metrics(load_scenario(out / "scenario.toml"), log, {}, m["seed"])
    assert (m["final_rmse"], m["nees"], m["cost"]) == (again["final_rmse"], again["nees"],
                                                       again["cost"])  # fmt: skip
    assert_figures(out)
    # the same controller, seed and simulator maths: the deviation at every step, < 1 mm
    assert c["generation"] == "classic" and c["start_offset_m"] == 0.0
    per_step = np.asarray(c["deviation_m"]["per_step_max"])
    assert per_step.shape == (1000,) and np.all(per_step < 1e-3)
    print(f"classic: max deviation {c['deviation_m']['max']:.3e} m")


def test_2x_round_trip_recorded_from_the_public_repository(tmp_path):
    m, c = results(RECORDED_2X, tmp_path / "out")
    assert m["completed"] is True and m["steps"] == 300 and m["collisions"] == 0
    assert m["returned"]["rps_generation"] == "2.x"
    assert "No errors or warnings in your simulation" in m["robotarium_report"]
    assert_figures(tmp_path / "out")
    assert c["generation"] == "2.x" and len(c["deviation_m"]["per_step_max"]) == 300
    assert np.all(np.isfinite(c["deviation_m"]["per_step_max"]))
    # the 2.x start-up drive stops within 5 cm of the initial poses; the twin starts there
    assert 0.0 < c["start_offset_m"] <= 0.05
    print(f"2.x: max deviation {c['deviation_m']['max']:.3e} m, start offset "
          f"{c['start_offset_m']:.4f} m")  # fmt: skip


def test_a_run_killed_after_300_steps_keeps_its_saved_steps(submission, tmp_path):
    rc = run_submission(submission[0], tmp_path / "run", kill_after_step=300)
    assert rc == -9
    returned = returned_files(tmp_path / "run", tmp_path / "returned")
    out = tmp_path / "out"
    m, c = results(returned, out, "--video")
    assert m["completed"] is False and 200 <= m["steps"] <= 300
    assert "the run stopped early" in m["error"] and m["requested_steps"] == 1000
    assert_figures(out)
    assert c["steps"] == m["steps"] and c["deviation_m"]["max"] < 1e-3
    import imageio.v2 as imageio

    assert imageio.get_reader(out / "run.mp4").count_frames() == m["steps"]


def test_hetcov_run_video_of_1000_steps(tmp_path):
    import imageio.v2 as imageio

    out = tmp_path / "o"
    assert cli(["run", "--quiet", "--video", "--out", str(out)]) == 0
    reader = imageio.get_reader(out / "run.mp4")
    assert reader.count_frames() == 1000
    meta = reader.get_meta_data()
    assert meta["fps"] == pytest.approx(1 / 0.033, abs=0.01) and meta["size"] == (1024, 640)
