"""The Robotarium round trip: the exported submission records its run, and `hetcov robotarium
results` turns what the Robotarium returns into what `hetcov run` writes, plus a comparison
with the simulator.  Fast tier: a 40-step export run under the real PyPI rps, the files'
format and its faults; the 1000-step acceptance runs are in test_robotarium_roundtrip.py."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from robotarium_shim.app import export  # noqa: E402
from robotarium_shim.app.cli import main as cli  # noqa: E402
from robotarium_shim.app.experiment import run_experiment  # noqa: E402
from robotarium_shim.app.figures import FIGURES  # noqa: E402
from robotarium_shim.app.metrics import compute_metrics  # noqa: E402
from robotarium_shim.app.run_files import (  # noqa: E402
    EXPORT_VERSION,
    FLUSH_EVERY,
    META_FILE,
    PROGRESS_EVERY,
    SEGMENT_STEPS,
    START_MARK,
    ReturnedDataError,
    RunRecorder,
    read_returned,
    save_array,
    steps_file,
)
from robotarium_shim.app.runlog import RunLog  # noqa: E402
from robotarium_shim.app.scenario_io import load_scenario, load_scenario_with_source  # noqa: E402
from tests.parity.record_return import paper_with_steps, returned_files, run_submission  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
# the module's fixtures (one export run, one results run) are built once, on one worker
pytestmark = pytest.mark.xdist_group("robotarium-return")
RECORDED_2X = ROOT / "tests" / "parity" / "data" / "robotarium_return_2x"
STEPS = 40


@pytest.fixture(scope="module")
def short_return(tmp_path_factory) -> Path:
    """What the Robotarium returns for a 40-step run of the paper export under the PyPI rps."""
    tmp = tmp_path_factory.mktemp("short")
    export.export_robotarium(paper_with_steps(STEPS, tmp / "paper40.toml"), tmp / "submission")
    rc = run_submission(tmp / "submission", tmp / "run")
    assert rc == 0, (tmp / "run" / "stderr.txt").read_text()[-3000:]
    return returned_files(tmp / "run", tmp / "returned")


@pytest.fixture(scope="module")
def short_results(short_return, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("results") / "out"
    assert cli(["robotarium", "results", str(short_return), "--out", str(out), "--quiet"]) == 0
    return out


def copy_of(folder: Path, tmp_path: Path) -> Path:
    dest = tmp_path / "returned"
    shutil.copytree(folder, dest)
    return dest


def test_the_submission_saves_its_steps_and_prints_its_lines(short_return):
    log = (short_return / "log.txt").read_text()
    start = [line for line in log.splitlines() if line.startswith(START_MARK)]
    assert len(start) == 1 and f"export={EXPORT_VERSION}" in start[0] and "seed=0" in start[0]
    assert f"steps={STEPS}" in start[0] and "rps=classic" in start[0]
    assert "hetcov summary: completed: 40 of 40 steps" in log
    assert "controller step time (ms): median" in log and "No errors in your simulation" in log
    assert sorted(p.name for p in short_return.glob("*.npy")) == [META_FILE, steps_file(0)]
    steps = np.load(short_return / steps_file(0), allow_pickle=False)
    assert steps.shape == (STEPS,) and steps.dtype["poses"].shape == (5, 3)
    assert not steps.dtype.hasobject


def test_results_write_what_hetcov_run_writes(short_results, tmp_path):
    out = short_results
    m = json.loads((out / "metrics.json").read_text())
    ran = run_experiment(load_scenario("paper"), tmp_path / "run", steps=5, figures=False,
                         progress=False).metrics  # fmt: skip
    assert set(ran) <= set(m)  # hetcov run's keys, every one of them
    assert m["completed"] is True and m["steps"] == STEPS and m["requested_steps"] == STEPS
    assert m["collisions"] == 0 and "No errors in your simulation" in m["robotarium_report"]
    for name, _ in FIGURES:
        assert (out / name).stat().st_size > 10_000, name
    assert (out / "sim_vs_real.png").stat().st_size > 10_000
    # metrics.json is compute_metrics of trajectory.npz (the one metrics function)
    scenario = load_scenario(out / "scenario.toml")
    log = RunLog.from_arrays(np.load(out / "trajectory.npz"))
    again = compute_metrics(scenario, log, {}, 0)
    for key in ("final_rmse", "nees", "cost", "within_2sigma", "final_cost"):
        assert m[key] == again[key], key
    assert len(log.loop_time) == STEPS  # the submission's own loop times came back too


def test_sim_vs_real_is_bit_for_bit_on_the_classic_generation(short_results):
    c = json.loads((short_results / "sim_vs_real.json").read_text())
    assert c["generation"] == "classic" and c["steps"] == STEPS and c["start_offset_m"] == 0.0
    assert len(c["deviation_m"]["per_step_max"]) == STEPS
    assert len(c["deviation_m"]["per_robot_per_step"]) == 5
    assert c["deviation_m"]["max"] < 1e-3 and c["within_1mm"]
    assert c["real"]["final_rmse"] == c["sim"]["final_rmse"]
    sim = json.loads((short_results / "sim" / "metrics.json").read_text())
    assert sim["steps"] == STEPS and sim["final_rmse"] == c["sim"]["final_rmse"]


def _rewrite_meta(folder: Path, **changes) -> None:
    meta = json.loads(str(np.load(folder / META_FILE)[()]))
    meta.update(changes)
    save_array(folder / META_FILE, np.array(json.dumps(meta)))


def _truncate(folder: Path) -> None:
    path = folder / steps_file(0)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _corrupt(folder: Path) -> None:
    (folder / steps_file(0)).write_bytes(b"\x93NUMPY garbage" * 10)


def _pickled(folder: Path) -> None:
    np.save(folder / steps_file(0), np.array([{"a": 1}], dtype=object), allow_pickle=True)


def _other_log(folder: Path) -> None:
    (folder / "log.txt").write_text((RECORDED_2X / "log.txt").read_text())


def _other_steps(folder: Path) -> None:
    shutil.copy2(RECORDED_2X / steps_file(0), folder / steps_file(0))


def _no_start_line(folder: Path) -> None:
    text = (folder / "log.txt").read_text()
    (folder / "log.txt").write_text("\n".join(x for x in text.splitlines() if START_MARK not in x))


BAD = [
    ("truncated steps", _truncate, steps_file(0), "cannot be read"),
    ("corrupt steps", _corrupt, steps_file(0), "cannot be read"),
    ("pickled steps", _pickled, steps_file(0), "cannot be read"),
    ("missing steps", lambda f: (f / steps_file(0)).unlink(), steps_file(0), "missing"),
    ("missing meta", lambda f: (f / META_FILE).unlink(), META_FILE, "missing"),
    ("missing log", lambda f: (f / "log.txt").unlink(), "log.txt", "missing"),
    ("no start line", _no_start_line, "log.txt", "no 'hetcov start:' line"),
    ("log of another scenario", _other_log, "log.txt", "two different scenarios"),
    ("steps of another run", _other_steps, steps_file(0), "another run"),
    ("another export version", lambda f: _rewrite_meta(f, export_version=0), META_FILE,
     "export version 0"),
    ("edited scenario", lambda f: _rewrite_meta(f, seed=3, scenario={"x": 1}), META_FILE,
     "does not match its own hash"),
]  # fmt: skip


@pytest.mark.parametrize(("what", "spoil", "file", "says"), BAD, ids=[b[0] for b in BAD])
def test_bad_input_is_one_line_naming_the_file_and_nothing_written(
    short_return, tmp_path, capsys, what, spoil, file, says
):
    folder = copy_of(short_return, tmp_path)
    spoil(folder)
    out = tmp_path / "out"
    assert cli(["robotarium", "results", str(folder), "--out", str(out), "--quiet"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hetcov: "), captured.err
    assert str(folder / file) in lines[0] and says in lines[0], lines[0]
    assert not out.exists() and captured.out == ""


def test_a_run_of_another_scenario_than_asked_is_refused(short_return, tmp_path, capsys):
    out = tmp_path / "out"
    args = ["robotarium", "results", str(short_return), "--out", str(out), "--quiet"]
    assert cli([*args, "--scenario", "paper"]) == 2  # paper runs 1000 steps, this one 40
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"hetcov: {short_return / META_FILE}: from scenario 'paper'")
    assert "not paper" in err and not out.exists()


# ------------------------------------------------------------------ the files' format


def synthetic_log(k: int, rng: np.random.Generator, n: int = 5, m: int = 2) -> RunLog:
    """A log of ``k`` steps with the paper scenario's shapes and random values."""
    shapes = {"poses": (n, 3), "points": (n, 2), "truth": (m, 4), "estimates": (m, 4),
              "covariances": (m, 4, 4), "centroids": (n, 2), "u_nominal": (n, 2),
              "u_safe": (n, 2), "commands": (n, 2)}  # fmt: skip
    arrays = {name: rng.standard_normal((k, *shape)) for name, shape in shapes.items()}
    a = arrays["covariances"]
    arrays["covariances"] = np.einsum("kmij,kmlj->kmil", a, a) + np.eye(4)  # positive definite
    for name, shape in (("measured", (m, n)), ("zone_active", (n,)), ("arena_active", (n,)),
                        ("pair_active", (n,))):  # fmt: skip
        arrays[name] = rng.random((k, *shape)) < 0.3
    for name in ("cost", "step_time", "loop_time"):
        arrays[name] = rng.random(k)
    arrays["filter_status"] = rng.choice(["solved", "recovering", "relaxed", "braked"], k)
    return RunLog.from_arrays(arrays)


def recorder_in(folder: Path) -> RunRecorder:
    scenario, mapping = load_scenario_with_source("paper")
    return RunRecorder(folder, mapping, scenario, hetcov_version="test", generation="classic")


@settings(max_examples=12, deadline=None)
@given(k=st.integers(1, 2600), flushes=st.lists(st.integers(1, 2600), max_size=6),
       seed=st.integers(0, 2**16))  # fmt: skip
def test_the_steps_files_hold_exactly_the_steps_of_the_last_save(
    k, flushes, seed, tmp_path_factory
):
    folder = tmp_path_factory.mktemp("rec")
    recorder = recorder_in(folder)
    full = synthetic_log(k, np.random.default_rng(seed))
    saved = 0
    for at in sorted({f for f in flushes if f <= k}):
        recorder.log = RunLog.from_arrays(full.arrays(), at)
        recorder.flush()
        saved = at
    names = sorted(p.name for p in folder.glob("hetcov_steps_*.npy"))
    assert names == [steps_file(i) for i in range(-(-saved // SEGMENT_STEPS))]
    records = [np.load(folder / name) for name in names]
    assert all(r.size == SEGMENT_STEPS for r in records[:-1])
    back = RunLog.from_arrays(np.concatenate(records)) if records else RunLog()
    want = full.arrays(0, saved)
    for name, values in back.arrays().items():
        np.testing.assert_array_equal(values, want[name], err_msg=name)
    assert len(back) == saved


def test_progress_lines_and_saves_every_hundred_steps(tmp_path, capsys):
    recorder = recorder_in(tmp_path)
    full = synthetic_log(250, np.random.default_rng(0))
    recorder.start()
    for k in range(1, 251):
        recorder.log = RunLog.from_arrays(full.arrays(), k)
        recorder.step_done(k)
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith(START_MARK) and recorder.saved == 200
    progress = [line for line in out if line.startswith("hetcov step ")]
    assert [line.split()[2] for line in progress] == ["100/1000:", "200/1000:"]
    assert FLUSH_EVERY == PROGRESS_EVERY == 100 and "200 steps saved" in progress[1]
    assert np.load(tmp_path / steps_file(0)).size == 200


KILLED_WRITER = textwrap.dedent(
    """
    import os, signal, sys
    import numpy as np
    sys.path.insert(0, {root!r})
    from tests.test_robotarium_results import recorder_in, synthetic_log
    from robotarium_shim.app.runlog import RunLog
    recorder = recorder_in({folder!r})
    recorder.start()
    full = synthetic_log(150, np.random.default_rng(1))
    recorder.log = RunLog.from_arrays(full.arrays(), 100)
    recorder.flush()
    real = np.lib.format.write_array
    def dies_halfway(fp, array, *args, **kwargs):
        fp.write(b"\\x93NUMPY" + b"x" * 5000)  # part of a file, then the kill
        fp.flush()
        os.kill(os.getpid(), signal.SIGKILL)
    np.lib.format.write_array = dies_halfway
    recorder.log = full
    recorder.flush()
    """
)


def test_a_kill_during_a_save_leaves_the_previous_steps(tmp_path):
    code = KILLED_WRITER.format(root=str(ROOT), folder=str(tmp_path))
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         cwd=ROOT)  # fmt: skip
    assert run.returncode == -signal.SIGKILL, run.stderr
    (tmp_path / "log.txt").write_text(run.stdout)
    assert (tmp_path / "hetcov_steps_000.tmp.npy").exists()  # the half-written file
    returned = read_returned(tmp_path)
    assert len(returned.log) == 100 and not returned.completed
    assert returned.meta["state"] == "running"


def test_a_steps_file_left_out_of_the_download_is_named(tmp_path, capsys):
    recorder = recorder_in(tmp_path)
    recorder.start()
    recorder.log = synthetic_log(1500, np.random.default_rng(2))
    recorder.meta["steps_requested"] = 1500
    recorder.finish()
    (tmp_path / "log.txt").write_text(capsys.readouterr().out)
    assert len(read_returned(tmp_path).log) == 1500 and read_returned(tmp_path).completed
    (tmp_path / steps_file(1)).unlink()
    with pytest.raises(ReturnedDataError, match=r"hetcov_steps_001.npy: missing: .* saved 1500"):
        read_returned(tmp_path)


def test_steps_files_out_of_sequence_are_refused(short_return, tmp_path):
    folder = copy_of(short_return, tmp_path)
    (folder / steps_file(0)).rename(folder / steps_file(1))
    with pytest.raises(ReturnedDataError, match=r"hetcov_steps_000.npy: missing \(there is"):
        read_returned(folder)


# ------------------------------------------------------------------ video and export form


def test_hetcov_run_video_writes_one_frame_per_step(tmp_path, capsys):
    import imageio.v2 as imageio

    out = tmp_path / "o"
    assert cli(["run", "--steps", "12", "--quiet", "--video", "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip().endswith("run.mp4")
    reader = imageio.get_reader(out / "run.mp4")
    assert reader.count_frames() == 12
    assert reader.get_meta_data()["fps"] == pytest.approx(1 / 0.033, abs=0.01)


def test_video_without_the_encoder_is_refused_before_the_run(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import fails
    out = tmp_path / "o"
    assert cli(["run", "--steps", "3", "--quiet", "--video", "--out", str(out)]) == 2
    assert "pip install 'hetcov[video]'" in capsys.readouterr().err and not out.exists()


def test_the_experiment_form_adds_the_2x_start_up_to_a_classic_check(monkeypatch):
    monkeypatch.setattr(export, "startup_drive_steps", lambda scenario: [700, 910, 1200])
    verdict = ["Your simulation will take approximately 33 real seconds when deployed on the "
               "Robotarium.", "No errors in your simulation!"]  # fmt: skip
    lines = export.experiment_form("paper", verdict)
    assert lines[0] == "  number of robots: 5" and lines[-1] == "  main file: main.py"
    assert lines[1].startswith(f"  estimated duration: {33 + 1200 * 0.033:.0f} s (33 s for 1000")
    assert "700-1200 steps in 3 simulated starts" in lines[1]
    two = ["Your simulation took approximately 65.24 real seconds to execute."]
    assert "65 s (the checking run, rps 2.x" in export.experiment_form("paper", two)[1]
    assert "at least 33 s" in export.experiment_form("paper", None)[1]
