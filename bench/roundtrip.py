"""Bench: what the Robotarium round trip costs (issue 22's numbers).

    python bench/roundtrip.py                 # steps file sizes and saves, run and video times
    python bench/roundtrip.py --no-video      # without the 1000-frame video

Prints one JSON object:

* ``steps_file``: per run length (1000 steps of the paper scenario's 5 robots and 2
  targets, and longer runs up to the Robotarium's 15 minutes = 27,000 steps), the count
  and size of the ``hetcov_steps_NNN.npy`` files and the median time of the save at the
  last step (``RunRecorder.flush``: the records built and written through a temporary
  file and a rename), as the exported ``main.py`` saves every 100 steps; records of a
  real 100-step run of the paper scenario, repeated;
* ``run_s`` and ``video_s``: ``hetcov run`` of 1000 steps, and writing its ``run.mp4``
  (what ``hetcov run --video`` adds), in seconds, with the video's frame count and rate
  as imageio reads them back;
* ``anchor_s``, ``anchor_end_s``: ``bench/startup.py``'s fixed numpy workload timed at the
  start and the end of the run, so timings compare across machines and loads.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import matplotlib  # noqa: E402

matplotlib.use("Agg")

from startup import anchor  # noqa: E402 - bench/startup.py's anchor, beside this file

from robotarium_shim.app.experiment import run_experiment  # noqa: E402
from robotarium_shim.app.run_files import FLUSH_EVERY, STEPS_PATTERN, RunRecorder  # noqa: E402
from robotarium_shim.app.runlog import RunLog  # noqa: E402
from robotarium_shim.app.scenario_io import load_scenario, load_scenario_with_source  # noqa: E402

LENGTHS = (1000, 9000, 27000)


def steps_file(log: RunLog, folder: Path, lengths=LENGTHS, repeats: int = 5) -> list[dict]:
    """Size of the steps files and time of the save at the last step, for runs of
    ``lengths`` steps (``RunRecorder.flush``, the last 100 steps unsaved before it)."""
    scenario, mapping = load_scenario_with_source("paper")
    base = log.arrays()
    out = []
    for k in lengths:
        run = folder / f"steps-{k}"
        run.mkdir()
        recorder = RunRecorder(run, mapping, scenario, hetcov_version="bench", generation="classic")
        recorder.log = RunLog.from_arrays({name: np.resize(a, (k, *a.shape[1:])) for name, a in
                                           base.items()})  # fmt: skip
        recorder.log.loop_time = list(recorder.log.step_time)
        recorder.flush()
        times = []
        for _ in range(repeats):
            recorder.saved = k - FLUSH_EVERY
            t0 = time.perf_counter()
            recorder.flush()
            times.append(time.perf_counter() - t0)
        sizes = [p.stat().st_size for p in run.glob(STEPS_PATTERN)]
        out.append({"steps": k, "files": len(sizes), "bytes": sum(sizes),
                    "bytes_per_step": sum(sizes) / k,
                    "save_median_ms": 1e3 * statistics.median(times)})  # fmt: skip
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-video", action="store_true")
    args = parser.parse_args(argv)
    report: dict = {"anchor_s": anchor()}
    scenario = load_scenario("paper")
    with tempfile.TemporaryDirectory(prefix="hetcov-bench-") as tmp:
        folder = Path(tmp)
        short = run_experiment(scenario, folder / "short", steps=100, figures=False,
                               progress=False)  # fmt: skip
        report["steps_file"] = steps_file(short.log, folder)
        t0 = time.perf_counter()
        run = run_experiment(scenario, folder / "run", steps=1000, progress=False)
        report["run_s"] = time.perf_counter() - t0
        if not args.no_video:
            import imageio.v2 as imageio

            from robotarium_shim.app.video import write_video

            path = folder / "run" / "run.mp4"
            t0 = time.perf_counter()
            write_video(path, scenario, run.log.arrays(), progress=False)
            report["video_s"] = time.perf_counter() - t0
            reader = imageio.get_reader(path)
            report["video"] = {"frames": reader.count_frames(),
                               "fps": reader.get_meta_data()["fps"],
                               "bytes": path.stat().st_size}  # fmt: skip
    report["anchor_end_s"] = anchor()
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
